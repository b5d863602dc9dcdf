"""Excitation signals: segment bookkeeping, amplitudes, frequencies, continuity, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import excite

from _tolerance import assert_close_to_peak, peak  # noqa: E402


def zero_crossing_frequency(x: np.ndarray, fs: float) -> float:
    """Frequency from the spacing of upward zero crossings (linear interpolation)."""
    s = np.signbit(x)
    idx = np.nonzero(s[:-1] & ~s[1:])[0]
    tc = (idx + x[idx] / (x[idx] - x[idx + 1])) / fs
    return float((len(tc) - 1) / (tc[-1] - tc[0]))


@settings(max_examples=20, deadline=None)
@given(
    amps=st.lists(st.floats(0.01, 10.0), min_size=1, max_size=3),
    freqs=st.lists(st.floats(0.1, 20.0), min_size=1, max_size=3),
    cycles=st.integers(1, 6),
    settle=st.integers(0, 3),
    offset=st.floats(-5.0, 5.0),
)
def test_stepped_sine_segments(amps, freqs, cycles, settle, offset):
    fs = 100.0
    ex = excite.stepped_sine(amps, freqs, fs, cycles=cycles, settle_cycles=settle, offset=offset)
    assert len(ex.segments) == len(amps) * len(freqs)
    assert ex.t.shape == ex.u.shape and ex.fs == fs
    # t = n / fs: each step rounds at the size of t, so relative to the time axis's peak (measured
    # 2e-4 of 1e-12 x peak(t)); allclose's default atol=1e-8 was 1e-6 of the step
    assert_close_to_peak(np.diff(ex.t), np.full(ex.t.shape[0] - 1, 1.0 / fs), 1e-12, scale=peak(ex.t), what="time step:")
    pos = 0
    for k, s in enumerate(ex.segments):
        a, f = amps[k // len(freqs)], freqs[k % len(freqs)]
        assert s.start == pos and s.start <= s.settle < s.stop
        pos = s.stop
        assert s.amplitude == a
        # the reported frequency makes the step a whole number of cycles, close to the request
        n = s.stop - s.start
        assert s.f_hz * n / fs == pytest.approx(cycles + settle)
        # (rounding slack relative to f: measured never needed)
        assert abs(s.f_hz - f) <= f * f / (fs * (cycles + settle)) + 1e-12 * f
        assert (s.settle - s.start) == round(settle * fs / f)
        seg = ex.u[s.start : s.stop]
        assert seg[0] == pytest.approx(offset, rel=0, abs=1e-12 * (abs(offset) + a))  # sin(0) = 0: measured exact
        assert np.max(np.abs(seg - offset)) <= a * (1 + 1e-12)
        # phase() reproduces the analysed input: sin of arguments up to 2 pi x 9 cycles rounds at
        # ~eps x the argument x a, plus the offset's ulp: 1e-12 of |offset| + a leaves > 70x
        # (measured 0.014 of it); the old allclose's default rtol let 5e-5 of an offset of 5 through
        assert_close_to_peak(offset + a * np.sin(s.phase(fs)), ex.u[s.analysis], 1e-12, scale=abs(offset) + a,
                             what="phase():")
    assert pos == len(ex.u)
    assert np.array_equal(ex.boundaries[:-1], [s.start for s in ex.segments])


def test_stepped_sine_frequency_and_amplitude_measured():
    fs = 1000.0
    ex = excite.stepped_sine([0.5, 2.0], [1.3, 7.0], fs, cycles=20, settle_cycles=2, offset=1.0)
    for s in ex.segments:
        seg = ex.u[s.analysis] - 1.0
        # estimates from samples, not rounding: linearly interpolated crossings (measured 1.6e-8)
        # and the sampled peak, at most 1 - cos(pi f / fs) = 2.4e-4 below the true one at 7 Hz
        assert zero_crossing_frequency(seg, fs) == pytest.approx(s.f_hz, rel=1e-4)
        assert 0.5 * np.ptp(seg) == pytest.approx(s.amplitude, rel=1e-3)
    ex2 = excite.stepped_sine([0.5, 2.0], [1.3, 7.0], fs, order="frequency")
    assert [s.amplitude for s in ex2.segments] == [0.5, 2.0, 0.5, 2.0]


def test_stepped_sine_is_continuous():
    fs = 50.0
    ex = excite.stepped_sine([1.0, 3.0], [0.7, 2.2], fs, cycles=3)
    # a step of the sine never exceeds amplitude * 2 pi f / fs; a discontinuity would
    bound = 3.0 * 2 * math.pi * 2.3 / fs
    assert np.max(np.abs(np.diff(ex.u))) <= bound


def test_log_sweep_instantaneous_frequency():
    from scipy import signal

    fs = 200.0
    ex = excite.log_sweep([1.0, 0.3], 0.5, 20.0, 60.0, fs, settle_cycles=2)
    assert len(ex.segments) == 2
    s = ex.segments[0]
    assert s.kind == "sweep" and (s.f_hz, s.f_end_hz) == (0.5, 20.0)
    assert s.settle - s.start == round(2 * fs / 0.5)
    chirp = ex.u[s.analysis]
    # the sweep's phase reaches 2000 rad: sin of it rounds at eps x the argument (expm1 from
    # another libm moves it by an ulp or two), so relative to the phase's peak x the amplitude (1)
    # (measured equal; a one-sample shift gives errors of order 1)
    ph = s.phase(fs)
    assert_close_to_peak(np.sin(ph), chirp, 1e-12, scale=peak(ph), what="sweep phase():")
    inst = np.gradient(np.unwrap(np.angle(signal.hilbert(chirp)))) * fs / (2 * np.pi)
    n = chirp.shape[0]
    # exponential: the frequency at a fraction x of the sweep is f0 (f1/f0)^x
    for x in (0.25, 0.5, 0.75):
        i = int(x * n)
        # a Hilbert-transform estimate of the frequency, not rounding (measured 2.3e-3 at x = 0.25)
        assert np.median(inst[i - 50 : i + 50]) == pytest.approx(0.5 * 40.0**x, rel=0.02)
    # the sampled peak of the sweep (measured 3.4e-8 below)
    assert 0.5 * np.ptp(ex.u[ex.segments[1].analysis]) == pytest.approx(0.3, rel=1e-3)


def test_alternating_defaults_follow_the_paper():
    ex = excite.alternating(fs=100.0)
    # Table II of the paper: 6.5, 4.5, 3, 1 peak-to-peak at 0.05, 0.1, 0.5, 1 Hz
    # the table's values (measured equal; no absolute floor: allclose's 1e-8 is 2e-7 of 0.05 Hz);
    # the frequencies may be nudged so that each step holds whole cycles (rtol=1e-3; measured unchanged)
    assert np.allclose(2 * ex.amplitudes, [6.5, 4.5, 3.0, 1.0], rtol=1e-12, atol=0)
    assert np.allclose(ex.frequencies, [0.05, 0.1, 0.5, 1.0], rtol=1e-3, atol=0)
    assert np.all(np.diff(ex.amplitudes) < 0) and np.all(np.diff(ex.frequencies) > 0)
    assert ex.kind == "alternating"
    for s in ex.segments:
        # the sampled peak (measured exact: whole samples per quarter cycle)
        assert 0.5 * np.ptp(ex.u[s.start : s.stop]) == pytest.approx(s.amplitude, rel=1e-3)
    custom = excite.alternating([2.0, 1.0], [1.0, 2.0], fs=50.0, cycles=3, settle_cycles=0)
    assert custom.segments[0].settle == custom.segments[0].start
    assert len(custom) == 150 + 75


@pytest.mark.parametrize(
    "call, err, match",
    [
        (lambda: excite.stepped_sine([1.0, -1.0], 1.0, 100.0), ValueError, r"amplitudes\[1\] = -1.0; must be > 0"),
        (lambda: excite.stepped_sine(1.0, [1.0, 60.0], 100.0), ValueError, r"frequencies\[1\] = 60.0 Hz is not below the Nyquist"),
        (lambda: excite.stepped_sine(1.0, [1.0, 30.0], 100.0), ValueError, r"frequencies\[1\] = 30.0 Hz leaves 3.33 samples per cycle"),
        (lambda: excite.stepped_sine(1.0, 1.0, 100.0, cycles=2.5), TypeError, r"cycles: expected a whole number"),
        (lambda: excite.stepped_sine(1.0, 1.0, 100.0, cycles=0), ValueError, r"cycles: must be >= 1"),
        (lambda: excite.stepped_sine(1.0, 1.0, -100.0), ValueError, r"fs: must be > 0"),
        (lambda: excite.stepped_sine(1.0, 1.0, 100.0, order="random"), ValueError, r"order: expected"),
        (lambda: excite.stepped_sine(1.0, [], 100.0), ValueError, r"frequencies: expected a scalar or a non-empty"),
        (lambda: excite.alternating([1.0, 2.0], [1.0], fs=100.0), ValueError, r"same length, got 2 and 1"),
        (lambda: excite.log_sweep(1.0, 1.0, 1.0, 10.0, 100.0), ValueError, r"f_stop_hz: must differ"),
        (lambda: excite.log_sweep(1.0, 1.0, 80.0, 10.0, 100.0), ValueError, r"f_start_hz/f_stop_hz\[1\] = 80.0 Hz"),
        (lambda: excite.log_sweep(1.0, 1.0, 10.0, 0.01, 100.0), ValueError, r"duration_s: 0.01 s gives only 1 samples"),
        (lambda: excite.stepped_sine("big", 1.0, 100.0), TypeError, r"amplitudes: expected numbers"),
    ],
)
def test_errors_name_the_parameter(call, err, match):
    with pytest.raises(err, match=match):
        call()


# ---------------------------------------------------------------- sizes and degenerate segments


def test_huge_records_are_refused_before_allocating() -> None:
    with pytest.raises(ValueError, match="samples"):
        excite.stepped_sine(1.0, 1e-10, 100.0)  # 1.2e13 samples
    with pytest.raises(ValueError, match="cycles"):
        excite.stepped_sine(1.0, 1.0, 100.0, cycles=2**70)
    with pytest.raises(ValueError, match="settle_cycles"):
        excite.alternating((1.0,), (1.0,), 100.0, settle_cycles=10**9)
    with pytest.raises(ValueError, match="settle_s"):
        excite.stepped_sine(1.0, 1.0, 100.0, settle_s=1e300)  # was OverflowError
    with pytest.raises(ValueError, match="duration_s"):
        excite.log_sweep(1.0, 1.0, 2.0, 1e300, 1e300)  # was OverflowError
    with pytest.raises(ValueError, match="duration_s"):
        excite.log_sweep(1.0, 1.0, 2.0, 1e12, 100.0)  # was MemoryError


def test_segment_phase_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="fs"):
        excite.Segment(0, 10, 2, 1.0, 1.0, 1.0).phase(0.0)
    with pytest.raises(ValueError, match="fs"):
        excite.Segment(0, 10, 2, 1.0, 1.0, 1.0).phase(math.nan)
    with pytest.raises(ValueError, match="f_hz"):
        excite.Segment(0, 10, 2, 1.0, 0.0, 2.0, "sweep").phase(100.0)  # was ZeroDivisionError
    with pytest.raises(ValueError, match="f_end_hz"):
        excite.Segment(0, 10, 2, 1.0, 1.0, 0.0, "sweep").phase(100.0)
    with pytest.raises(ValueError, match="stop"):
        excite.Segment(0, 10**12, 0, 1.0, 1.0, 1.0).phase(100.0)
    with pytest.raises(TypeError, match="start"):
        excite.Segment(math.nan, 10, 2, 1.0, 1.0, 1.0).phase(100.0)  # type: ignore[arg-type]
    # an empty analysed part of a sweep: no samples, no division by its zero length
    assert excite.Segment(0, 10, 10, 1.0, 1.0, 2.0, "sweep").phase(100.0).shape == (0,)
