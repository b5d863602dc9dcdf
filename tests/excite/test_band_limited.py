"""Band-limited random references: band, peak, crest factor, reproducibility, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import excite, identify

from _tolerance import EPS  # noqa: E402


def line_spectrum(ex: excite.Excitation) -> tuple[np.ndarray, np.ndarray]:
    """|DFT| of u - offset per bin, and the bins' frequencies in Hz."""
    x = ex.u - ex.offset
    return np.abs(np.fft.rfft(x)), np.fft.rfftfreq(x.shape[0], 1.0 / ex.fs)


def in_band(f: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    # lines on an edge count as inside (the edges below sit on lines by construction)
    return (f >= band[0] * (1 - 1e-12)) & (f <= band[1] * (1 + 1e-12))


def crest(ex: excite.Excitation) -> float:
    x = ex.u - ex.offset
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x * x)))


CASES = [  # duration_s, fs, band_hz, amplitude, offset
    (20.0, 100.0, (0.5, 5.0), 2.0, 0.0),
    (100.0, 1000.0, (0.05, 5.0), 3.25, 1.0),
    (10.0, 1000.0, (5.0, 6.0), 0.01, -4.0),
    (3.0, 64.0, (1.0, 31.0), 1.0, 0.5),
]


@pytest.mark.parametrize("duration_s, fs, band, amplitude, offset", CASES)
def test_multisine_holds_nothing_outside_the_band_and_flat_lines_inside(duration_s, fs, band, amplitude, offset):
    ex = excite.band_limited_random(duration_s, fs, band, amplitude, seed=3, offset=offset)
    mag, f = line_spectrum(ex)
    inside = in_band(f, band)
    assert inside.any()
    # outside: zero up to the rounding of an FFT over the record (measured 3e-16 to 5e-15 of the lines)
    assert np.max(mag[~inside]) <= 1e-10 * np.max(mag[inside])
    # inside: every line at one amplitude (the crest-factor rounds keep them flat)
    assert np.ptp(mag[inside]) <= 1e-9 * np.max(mag[inside])


@pytest.mark.parametrize("kind", ["multisine", "noise"])
@pytest.mark.parametrize("duration_s, fs, band, amplitude, offset", CASES)
def test_peak_is_exactly_the_amplitude_and_the_mean_the_offset(kind, duration_s, fs, band, amplitude, offset):
    ex = excite.band_limited_random(duration_s, fs, band, amplitude, seed=11, kind=kind, offset=offset)
    assert ex.u.shape == (int(round(duration_s * fs)),)
    dev = np.abs(ex.u - offset)
    # max |u - offset| == amplitude up to the rounding of adding and removing the offset
    scale = amplitude + abs(offset)
    assert abs(float(np.max(dev)) - amplitude) <= 4 * EPS * scale
    # no line at 0 Hz: the mean is the offset (summing n samples rounds at n eps of the peak)
    assert abs(float(np.mean(ex.u)) - offset) <= 1e-12 * scale


@pytest.mark.parametrize("band", [(0.5, 5.0), (0.05, 5.0), (2.0, 40.0)])
def test_noise_keeps_most_of_its_power_inside_the_band(band):
    fs = 200.0
    fractions = []
    for seed in range(3):
        ex = excite.band_limited_random(100.0, fs, band, 1.0, seed=seed, kind="noise")
        p, f = line_spectrum(ex)
        p = p**2
        fractions.append(float(np.sum(p[~in_band(f, band)]) / np.sum(p)))
    # the Butterworth skirts (-6 dB at the edges) leave a few per cent outside (measured 1.7-3.3 %)
    assert max(fractions) < 0.05
    # ... but not nothing: this is filtered noise, not a line spectrum
    assert min(fractions) > 1e-3


def test_noise_edges_are_at_minus_6_db():
    # the zero-phase Butterworth's amplitude response is 1/2 at both edges; averaged over many
    # noise lines near each edge, relative to the band's middle
    fs, band = 100.0, (2.0, 10.0)
    ex = excite.band_limited_random(2000.0, fs, band, 1.0, seed=5, kind="noise")
    mag, f = line_spectrum(ex)
    p = mag**2

    def power_near(f0: float) -> float:
        return float(np.mean(p[np.abs(f - f0) < 0.05]))

    mid = np.mean([power_near(v) for v in (4.0, 4.5, 5.0)])
    for edge in band:
        # power ratio 1/4 (-6 dB of amplitude); 200 noise lines per estimate scatter by ~7 %
        # (measured 0.234 and 0.238); a single pass (-3 dB) would give 0.5
        assert power_near(edge) / mid == pytest.approx(0.25, rel=0.25)


def test_crest_factor_is_low_for_a_wide_band_and_never_above_two():
    wide = [crest(excite.band_limited_random(100.0, 1000.0, (0.05, 5.0), 1.0, seed=s)) for s in range(4)]
    # measured 1.58-1.60 (a random-phase draw: 2.8-4.7)
    assert max(wide) <= 1.7
    noise = crest(excite.band_limited_random(100.0, 1000.0, (0.05, 5.0), 1.0, seed=0, kind="noise"))
    assert noise > 2.5 and noise > max(wide)
    # narrow bands far from 0 Hz are a carrier under an envelope (two lines beat to 2)
    for band in [(5.0, 5.1), (5.0, 6.0), (0.1, 0.2), (0.1, 0.3), (1.0, 499.0)]:
        for seed in range(3):
            ex = excite.band_limited_random(10.0, 1000.0, band, 1.0, seed=seed)
            assert crest(ex) <= 2.0 + 1e-9, (band, seed)


def test_one_line_is_a_sine():
    ex = excite.band_limited_random(10.0, 100.0, (0.99, 1.01), 1.5, seed=0)
    mag, f = line_spectrum(ex)
    assert f[int(np.argmax(mag))] == pytest.approx(1.0)
    assert crest(ex) == pytest.approx(np.sqrt(2.0), rel=1e-3)


@pytest.mark.parametrize("kind", ["multisine", "noise"])
def test_reproducible_from_the_seed(kind):
    make = lambda seed: excite.band_limited_random(10.0, 100.0, (0.5, 5.0), 1.0, seed=seed, kind=kind).u  # noqa: E731
    assert np.array_equal(make(7), make(7))
    assert not np.allclose(make(7), make(8))
    # no seed: a fresh draw each time
    assert not np.allclose(make(None), make(None))
    # a Generator is used as given (so it draws on)
    g1, g2 = np.random.default_rng(4), np.random.default_rng(4)
    assert np.array_equal(make(g1), make(g2))


def test_the_excitation_describes_the_band():
    ex = excite.band_limited_random(10.0, 50.0, (0.5, 2.0), 1.0, seed=1, kind="noise", offset=2.0)
    assert ex.kind == "band_limited_random" and ex.fs == 50.0 and ex.offset == 2.0
    assert len(ex) == 500 and np.array_equal(ex.t, np.arange(500) / 50.0)
    (seg,) = ex.segments
    assert (seg.start, seg.stop, seg.settle, seg.amplitude) == (0, 500, 0, 1.0)
    assert (seg.f_hz, seg.f_end_hz, seg.kind) == (0.5, 2.0, "noise")
    assert list(ex.boundaries) == [0, 500]
    with pytest.raises(ValueError, match="kind"):
        seg.phase(ex.fs)
    # a band is not a sine: the first-harmonic Bode refuses it rather than answering at 0.5 Hz
    with pytest.raises(ValueError, match="h1"):
        identify.bode(ex.u, ex.u, ex.fs, segments=ex)


@settings(max_examples=25, deadline=None)
@given(
    duration_s=st.floats(1.0, 30.0),
    fs=st.sampled_from([50.0, 100.0, 333.0]),
    lo_frac=st.floats(0.0, 0.8),
    width_frac=st.floats(0.05, 1.0),
    amplitude=st.floats(1e-3, 1e3),
    kind=st.sampled_from(["multisine", "noise"]),
)
def test_peak_and_band_for_any_request(duration_s, fs, lo_frac, width_frac, amplitude, kind):
    nyq = fs / 2
    lo = max(lo_frac * nyq, 1.0 / duration_s)
    hi = min(lo + width_frac * (nyq - lo), 0.999 * nyq)
    if hi - lo < 1.01 / duration_s:  # a band with a line in it whatever the rounding of n
        return
    ex = excite.band_limited_random(duration_s, fs, (lo, hi), amplitude, seed=0, kind=kind)
    assert abs(float(np.max(np.abs(ex.u))) - amplitude) <= 4 * EPS * amplitude
    if kind == "multisine":
        mag, f = line_spectrum(ex)
        inside = in_band(f, (lo, hi))
        assert np.max(mag[~inside]) <= 1e-10 * np.max(mag[inside])
        assert crest(ex) <= 2.0 + 1e-9


BAD = [
    (dict(band_hz=(0.0, 5.0)), "band_hz\\[0\\]"),
    (dict(band_hz=(-1.0, 5.0)), "band_hz\\[0\\]"),
    (dict(band_hz=(1.0, 50.0)), "band_hz\\[1\\]"),
    (dict(band_hz=(1.0, 60.0)), "band_hz\\[1\\]"),
    (dict(band_hz=(5.0, 1.0)), "lower edge"),
    (dict(band_hz=(2.0, 2.0)), "lower edge"),
    (dict(band_hz=(1.0, 2.0, 3.0)), "band_hz"),
    (dict(band_hz=(1.0, float("nan"))), "band_hz\\[1\\]"),
    (dict(band_hz=(1.01, 1.05)), "no line.*0.1 Hz"),  # 10 s: a line every 0.1 Hz
    (dict(amplitude=0.0), "amplitude"),
    (dict(amplitude=-1.0), "amplitude"),
    (dict(amplitude=float("inf")), "amplitude"),
    (dict(duration_s=0.0), "duration_s"),
    (dict(duration_s=-2.0), "duration_s"),
    (dict(duration_s=0.05), "duration_s.*8"),
    (dict(duration_s=1e9), "samples"),
    (dict(fs=0.0), "fs"),
    (dict(kind="pink"), "kind.*'multisine' or 'noise'"),
    (dict(seed=-1), "seed"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_bad_arguments_raise_value_error_naming_them(change, message):
    args = dict(duration_s=10.0, fs=100.0, band_hz=(0.5, 5.0), amplitude=1.0)
    args.update(change)
    with pytest.raises(ValueError, match=message):
        excite.band_limited_random(**args)


@pytest.mark.parametrize("change, name", [
    (dict(seed=1.5), "seed"), (dict(seed="7"), "seed"), (dict(seed=True), "seed"),
    (dict(band_hz="1 5"), "band_hz"), (dict(amplitude="1"), "amplitude"), (dict(duration_s=None), "duration_s"),
])
def test_wrong_types_raise_type_error_naming_them(change, name):
    args = dict(duration_s=10.0, fs=100.0, band_hz=(0.5, 5.0), amplitude=1.0)
    args.update(change)
    with pytest.raises(TypeError, match=name):
        excite.band_limited_random(**args)
