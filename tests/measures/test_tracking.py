"""Tracking measures (measures.tracking) on signals whose answers are known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import Preisach, closedloop, excite, measures

from reference import half_loop_sums  # noqa: E402


def periodic_M_a_mean(r: np.ndarray, y: np.ndarray, n: int = 100) -> list[float]:
    """Today's M_a (eq. 21 over n + 1 points, mean) of each steady loop the loop cutter gives."""
    return [lp.distance(n, mean=True) for lp in measures.steady(measures.loops(r, y, median=1))]


def random_reference(seed: int = 2, kind: str = "multisine", band=(0.2, 5.0)) -> np.ndarray:
    return excite.band_limited_random(40.0, 200.0, band, 0.8, seed=seed, kind=kind).u


# --- gain, offset, error ---------------------------------------------------------------------


@pytest.mark.parametrize("r", [
    np.sin(2 * np.pi * np.arange(2000) / 200.0),
    random_reference(),
    random_reference(kind="noise"),
])
def test_a_static_map_leaves_no_error(r):
    m = measures.tracking(r, 2.0 * r + 1.0, 200.0)
    # a least-squares fit of an exact line: rounding of the peak's order (measured 1e-16)
    assert m.gain == pytest.approx(2.0, abs=1e-12) and m.offset == pytest.approx(1.0, abs=1e-12)
    assert m.rms_error <= 1e-12 and m.peak_error <= 1e-12
    # M_a: both branches of a line meet at every level (measured 8e-15)
    assert m.n_loops > 0 and m.M_a <= 1e-10
    # nothing removed: y - r = r + 1
    assert m.raw_rms_error == pytest.approx(float(np.sqrt(np.mean((r + 1.0) ** 2))), rel=1e-12)
    assert m.raw_peak_error == pytest.approx(float(np.max(np.abs(r + 1.0))), rel=1e-12)


def test_the_gain_is_fitted_output_on_reference():
    # y = r + e with e uncorrelated to r: output-on-reference gives gain 1 and the whole of e as
    # the error; the other way (r on y) would report gain var(r) / (var(r) + var(e)) < 1
    fs = 200.0
    t = np.arange(4000) / fs
    r = np.sin(2 * np.pi * 1.0 * t)
    e = 0.5 * np.cos(2 * np.pi * 7.0 * t)  # whole periods: orthogonal to r
    m = measures.tracking(r, r + e, fs)
    assert m.gain == pytest.approx(1.0, abs=1e-12)
    assert m.rms_error == pytest.approx(0.5 / math.sqrt(2.0), rel=1e-12)
    diluted = np.var(r) / (np.var(r) + np.var(e))
    assert abs(m.gain - diluted) > 0.1


@pytest.mark.parametrize("f_err, band", [(0.25, 0), (2.0, 1), (10.0, 2), (37.0, 2)])
def test_a_known_error_sine_has_its_rms_and_peak_and_lands_in_its_band(f_err, band):
    fs = 200.0
    t = np.arange(4000) / fs  # 20 s: every tone below is on a bin
    r = np.sin(2 * np.pi * 1.0 * t)
    err = 0.01 * np.cos(2 * np.pi * f_err * t)  # cos: a sample on the peak
    m = measures.tracking(r, 1.5 * r - 0.2 + err, fs, band_hz=(0.5, 3.0))
    assert m.gain == pytest.approx(1.5, abs=1e-12) and m.offset == pytest.approx(-0.2, abs=1e-12)
    assert m.rms_error == pytest.approx(0.01 / math.sqrt(2.0), rel=1e-9)
    assert m.peak_error == pytest.approx(0.01, rel=1e-9)
    assert list(m.band_edges_hz) == [0.0, 0.5, 3.0, 100.0]
    assert m.band_rms[band] == pytest.approx(m.rms_error, rel=1e-6)
    # a tone on a bin stays within one bin of it under the periodic Hann window: the other bands
    # hold rounding only (measured below 6e-14 of the tone)
    assert np.delete(m.band_rms, band).max() <= 1e-9 * m.rms_error
    # the bands' squares sum to the error's
    assert float(np.sum(m.band_rms**2)) == pytest.approx(m.rms_error**2, rel=1e-12)


def test_the_reference_band_is_estimated_from_the_reference():
    fs = 200.0
    t = np.arange(4000) / fs  # bins of 0.05 Hz
    r = np.sin(2 * np.pi * 1.0 * t)
    m = measures.tracking(r, r + 0.01 * np.cos(2 * np.pi * 3.0 * t), fs)
    # a tone's band: its bin and the two beside it, half a bin more on each side
    assert m.band_edges_hz[1] == pytest.approx(0.925) and m.band_edges_hz[2] == pytest.approx(1.075)
    assert m.band_rms[2] == pytest.approx(m.rms_error, rel=1e-6)
    # a multisine's band: its lines (the record's grid is 0.025 Hz)
    ms = random_reference(band=(0.5, 5.0))
    edges = measures.tracking(ms, ms, fs).band_edges_hz
    assert edges[1] == pytest.approx(0.5 - 0.0125) and edges[2] == pytest.approx(5.0 + 0.0125)


# --- M_a on the loops the reversals cut ------------------------------------------------------


@pytest.mark.parametrize("per", [200, 400, 1000])
@pytest.mark.parametrize("phi", [0.1, 0.6])
def test_M_a_of_a_lagging_ellipse_is_the_periodic_M_a(per, phi):
    k = np.arange(6 * per + 1)
    r = -0.8 * np.cos(2 * np.pi * k / per)
    y = -1.3 * np.cos(2 * np.pi * k / per - phi) + 0.2
    m = measures.tracking(r, y, float(per))
    ref = periodic_M_a_mean(r, y)
    # a half period holds a multiple of n = 100 samples: the levels fall on samples, the same
    # points as eq. (21)'s (measured 2e-15 relative)
    assert m.M_a_mean == pytest.approx(float(np.mean(ref)), rel=1e-12)
    assert m.M_a == pytest.approx(m.M_a_mean * 101, rel=1e-15)
    # 6 periods from a minimum to a minimum: 11 reversals (the ends are none), 9 interior
    assert m.n_loops == 9
    assert np.ptp(m.loop_M_a) <= 1e-12 * m.M_a


def test_M_a_between_samples_differs_from_the_periodic_M_a_only_by_interpolation():
    per = 100  # a half period of 50 samples: levels between samples
    k = np.arange(6 * per + 1)
    r = -np.cos(2 * np.pi * k / per)
    y = -np.cos(2 * np.pi * k / per - 0.4)
    got = measures.tracking(r, y, 100.0).M_a_mean
    # measured 1.1e-3 below (interpolation at the level's crossing here, in time in eq. 21), the
    # same at every lag
    assert got == pytest.approx(float(np.mean(periodic_M_a_mean(r, y))), rel=2e-3)


@pytest.mark.parametrize("per", [200, 1000])
@pytest.mark.parametrize("make", [
    lambda: Preisach.gaussian(-1.0, 1.0, n=40),
    lambda: Preisach.uniform(-1.0, 1.0, n=30),
    lambda: Preisach.from_relays([0.5, 0.2, -0.1], [-0.4, 0.0, -0.3], [1.0, 0.5, 2.0]),  # steps in y
])
def test_M_a_of_a_sine_through_a_preisach_operator_is_the_periodic_M_a(per, make):
    p = make()
    r = closedloop.sine(0.8, 1.0, float(per), periods=6, offset=0.1)
    y = p.process(r)
    # from the second period on, every loop is the periodic one
    r, y = r[per:], y[per:]
    m = measures.tracking(r, y, float(per))
    ref = periodic_M_a_mean(r, y)
    assert m.n_loops >= 8
    assert m.M_a_mean > 0.01
    assert m.M_a_mean == pytest.approx(float(np.mean(ref)), rel=1e-12)


def test_M_a_with_a_period_off_the_sample_grid_stays_at_the_continuous_value():
    def ellipse_M_a(per: float, periods: int) -> float:
        k = np.arange(int(periods * per))
        return measures.tracking(-np.cos(2 * np.pi * k / per), -np.cos(2 * np.pi * k / per - 0.4), 1.0).M_a_mean

    continuous = ellipse_M_a(20000.0, 3)
    # measured 2.2e-4 at 137.3 samples per period (eq. 21 on the cut loops: +2.9 %)
    assert ellipse_M_a(137.3, 8) == pytest.approx(continuous, rel=5e-4)
    assert ellipse_M_a(333.3, 8) == pytest.approx(continuous, rel=2e-4)


@pytest.mark.parametrize("kind", ["multisine", "noise"])
def test_M_a_is_defined_on_a_random_reference_through_a_preisach_operator(kind):
    r = random_reference(kind=kind)
    p = Preisach.gaussian(-1.0, 1.0, n=40)
    y = p.process(r)
    m = measures.tracking(r, y, 200.0)
    assert m.n_loops > 100 and math.isfinite(m.M_a) and m.M_a_mean > 0.0
    assert m.loop_turns.shape == m.loop_spans.shape == m.loop_M_a.shape == (m.n_loops,)
    assert np.all(m.loop_spans > 0) and np.all(np.isfinite(m.loop_M_a))
    # the weighted mean of the half-loops
    assert m.M_a == pytest.approx(float(np.sum(m.loop_spans * m.loop_M_a) / np.sum(m.loop_spans)), rel=1e-12)
    # hysteresis shows: far above a single-valued curve through the same reference, whose
    # branches differ only by interpolating tanh between different samples
    # (measured 1.3e-3 of it at 40 samples per cycle of the band's top)
    flat = measures.tracking(r, np.tanh(2.0 * r), 200.0)
    assert flat.M_a_mean < 1e-2 * m.M_a_mean
    # M_a is in output units: it scales with y
    assert measures.tracking(r, 3.0 * y - 1.0, 200.0).M_a == pytest.approx(3.0 * m.M_a, rel=1e-12)


@pytest.mark.parametrize("relative", [0.002, 0.02, 0.2])
def test_half_loops_match_the_sample_by_sample_oracle(relative, monkeypatch):
    # a random reference with ripple: branches that wiggle below the cut's hysteresis
    r = random_reference(seed=5)[:3000]
    r = r + 0.01 * np.sin(2 * np.pi * np.arange(r.shape[0]) / 7.0)
    y = Preisach.from_relays([0.5, 0.2, -0.1, 0.3], [-0.4, 0.0, -0.3, 0.25], [1.0, 0.5, 2.0, 0.7]).process(r)
    thr = relative * float(np.ptp(np.percentile(r, [1.0, 99.0])))
    rev = measures._reversals(r, thr)
    expect = half_loop_sums(r, y, rev, 20)
    if relative >= 0.02:  # the ripple's small reversals stay inside branches: first passages matter
        assert any(np.any(np.diff(r[i0 : i1 + 1]) * k < 0) for (i0, _), (i1, k) in zip(rev, rev[1:]))
    # small batches, so that the half-loops are measured over several of them
    monkeypatch.setattr(measures, "_BATCH_SAMPLES", 200)
    m = measures.tracking(r, y, 200.0, n=20, relative=relative)
    assert m.n_loops == len(expect) > 0
    assert list(m.loop_turns) == [i for i, _, _ in expect]
    np.testing.assert_allclose(m.loop_spans, [s for _, s, _ in expect], rtol=1e-14, atol=0)
    # the same arithmetic, vectorised: rounding (measured 2e-16 relative)
    np.testing.assert_allclose(m.loop_M_a, [v for _, _, v in expect], rtol=1e-13, atol=0)


def test_a_wiggle_below_the_hysteresis_does_not_cut_a_loop():
    per = 400
    k = np.arange(6 * per + 1)
    r = -np.cos(2 * np.pi * k / per)
    y = -np.cos(2 * np.pi * k / per - 0.4)
    wiggly = r + 0.004 * np.sin(2 * np.pi * k / 9.0)  # reversals of ~0.008 near the tips
    m, mw = measures.tracking(r, y, 1.0), measures.tracking(wiggly, y, 1.0)
    assert mw.n_loops == m.n_loops
    assert mw.M_a_mean == pytest.approx(m.M_a_mean, rel=0.02)
    # with no hysteresis in the cut every wiggle is a reversal
    assert measures.tracking(wiggly, y, 1.0, min_excursion=1e-6).n_loops > 5 * m.n_loops


def test_no_half_loop_without_three_reversals():
    r = np.linspace(-1.0, 1.0, 500)  # a ramp: no reversal
    m = measures.tracking(r, r**3, 100.0)
    assert m.n_loops == 0 and math.isnan(m.M_a) and math.isnan(m.M_a_mean)
    assert m.loop_M_a.shape == (0,)
    d = m.to_dict()
    assert d["M_a"] is None and d["M_a_mean"] is None and d["n_loops"] == 0
    json.dumps(d, allow_nan=False)


def test_to_dict_is_plain_json():
    r = random_reference()
    m = measures.tracking(r, Preisach.gaussian(-1.0, 1.0, n=20).process(r), 200.0)
    d = json.loads(json.dumps(m.to_dict(), allow_nan=False))
    assert d["bands"] == ["below", "inside", "above"] == list(measures.TRACKING_BANDS)
    assert d["band_rms"] == [float(v) for v in m.band_rms] and d["M_a_mean"] == m.M_a_mean
    assert d["n_loops"] == m.n_loops == len(d["loop_M_a"])


@settings(max_examples=15, deadline=None)
@given(a=st.floats(-5.0, 5.0).filter(lambda v: abs(v) > 0.05), b=st.floats(-3.0, 3.0), seed=st.integers(0, 3))
def test_a_static_map_of_the_output_moves_the_measures_with_it(a, b, seed):
    r = random_reference(seed=seed)[:2000]
    y = Preisach.gaussian(-1.0, 1.0, n=20).process(r)
    m, ma = measures.tracking(r, y, 200.0), measures.tracking(r, a * y + b, 200.0)
    assert ma.gain == pytest.approx(a * m.gain, rel=1e-9)
    assert ma.offset == pytest.approx(a * m.offset + b, abs=1e-9 * (1 + abs(b)))
    assert ma.rms_error == pytest.approx(abs(a) * m.rms_error, rel=1e-9)
    assert ma.M_a == pytest.approx(abs(a) * m.M_a, rel=1e-9)
    np.testing.assert_allclose(ma.band_rms, abs(a) * m.band_rms, rtol=1e-8, atol=1e-12 * m.rms_error)


# --- errors ----------------------------------------------------------------------------------

R = np.sin(np.linspace(0.0, 12.0, 300))


@pytest.mark.parametrize("args, kw, message", [
    ((R, R[:-1], 100.0), {}, "same length"),
    ((R, np.where(np.arange(300) == 7, np.nan, R), 100.0), {}, r"y\[7\]"),
    ((np.where(np.arange(300) == 3, np.inf, R), R, 100.0), {}, r"r\[3\]"),
    ((np.full(300, 2.0), R, 100.0), {}, "r: the reference is constant"),
    ((R[:2], R[:2], 100.0), {}, "at least 3"),
    ((R, R, 0.0), {}, "fs"),
    ((R, R, -5.0), {}, "fs"),
    ((R, R, 100.0), {"n": 0}, "n"),
    ((R, R, 100.0), {"n": measures.MAX_SEGMENTS + 1}, "n"),
    ((R, R, 100.0), {"band_hz": (3.0, 1.0)}, "band_hz"),
    ((R, R, 100.0), {"band_hz": (1.0, 60.0)}, "band_hz"),
    ((R, R, 100.0), {"band_hz": (-1.0, 2.0)}, "band_hz"),
    ((R, R, 100.0), {"band_hz": (1.0,)}, "band_hz"),
    ((R, R, 100.0), {"min_excursion": 0.0}, "min_excursion"),
    ((R, R, 100.0), {"relative": -0.1}, "relative"),
    ((np.ones((3, 100)), np.ones((3, 100)), 100.0), {}, "1-D"),
])
def test_bad_input_raises_value_error_naming_it(args, kw, message):
    with pytest.raises(ValueError, match=message):
        measures.tracking(*args, **kw)


@pytest.mark.parametrize("args, kw, name", [
    (("abc", R, 100.0), {}, "r"),
    ((R, None, 100.0), {}, "y"),
    ((R, R + 1j, 100.0), {}, "y"),
    ((R, R, "100"), {}, "fs"),
    ((R, R, 100.0), {"n": 2.5}, "n"),
])
def test_wrong_types_raise_type_error_naming_them(args, kw, name):
    with pytest.raises(TypeError, match=name):
        measures.tracking(*args, **kw)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_native_half_loops_are_the_numpy_reference(seed) -> None:
    """measures._half_loops (rust/core/src/halfloops.rs) against _half_loops_numpy: the same turns
    and spans bitwise, the sums to the summation order."""
    from phaserkit import excite

    rng = np.random.default_rng(seed)
    band = [(0.5, 5.0), (0.5, 80.0), (0.1, 2.0), (1.0, 200.0)][seed]
    r = excite.band_limited_random(6.0, 1000.0, band, 1.0, seed=seed, kind=("multisine", "noise")[seed % 2]).u
    y = np.roll(r, 7) + 0.02 * rng.standard_normal(r.size)  # a lag, noise: wiggles below the cut
    rev = measures._reversals(r, 0.02 * np.ptp(r))
    for n in (1, 7, 100):
        a = measures._half_loops(r, y, rev, n)
        b = measures._half_loops_numpy(r, y, rev, n)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_allclose(a[2], b[2], rtol=1e-13, atol=0)
        assert a[0].size > 10


def test_the_native_half_loops_refuse_what_they_cannot_walk() -> None:
    from phaserkit import _native

    r = np.sin(np.linspace(0, 12, 200))
    idx, kind, shape = np.array([0, 50, 100], dtype=np.int64), np.array([-1.0, 1.0, -1.0]), np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match=r"^idx\[2\]: expected ascending"):
        _native.half_loops(r, r, np.array([0, 50, 50]), kind, shape)
    with pytest.raises(ValueError, match=r"^idx\[2\]: expected ascending sample indices in \[0, 200\)"):
        _native.half_loops(r, r, np.array([0, 50, 200]), kind, shape)
    with pytest.raises(ValueError, match=r"^y\[3\] is not finite"):
        _native.half_loops(r, np.where(np.arange(200) == 3, np.nan, r), idx, kind, shape)
    with pytest.raises(ValueError, match="^kind: "):
        _native.half_loops(r, r, idx, kind[:2], shape)
    with pytest.raises(ValueError, match="^shape: "):
        _native.half_loops(r, r, idx, kind, np.array([0.0, 2.0]))
    spans, sums = _native.half_loops(r, r, idx, kind, shape)
    assert spans.shape == (1,) and abs(sums[0]) < 1e-15  # y follows r: no hysteresis (to rounding)
