"""The preset plants: documented lags, ranges, saturation, dead-band and resonance.

The lag oracle here is a least-squares fit of y on (sin, cos, 1) over whole periods after a
settling period, written independently of the presets' own DFT helper.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from phaserkit import Plant, plants
from phaserkit.plants import _first_harmonic_lag_deg


def lag_deg(plant, amplitude, f_hz, periods=2, settle=1):
    """First-harmonic lag of y behind u = A sin(2 pi f t), by linear least squares."""
    n = int(round(plant.fs / f_hz))
    t = np.arange((settle + periods) * n) / plant.fs
    w = 2 * np.pi * plant.fs / n  # the frequency actually sampled (whole samples per period)
    u = amplitude * np.sin(w * t)
    plant.reset()
    y = plant.process(u)[settle * n :]
    tt = t[settle * n :]
    basis = np.column_stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt)])
    (s, c, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    # y1 = s sin + c cos = R sin(w t + phase): phase = atan2(c, s); lag = -phase.
    return -np.degrees(np.arctan2(c, s))


@pytest.fixture(scope="module")
def sma():
    return plants.sma()


@pytest.fixture(scope="module")
def piezo():
    return plants.piezo(fs=1000.0)


# --- SMA -------------------------------------------------------------------------------------
def test_sma_quasistatic_lag_about_38_deg(sma):
    a = sma.nominal_amplitude
    lag = lag_deg(sma, a, 0.01)
    # deg, the preset's documented ~38 (measured 38.39); physics of the preset, not rounding
    assert 35.0 <= lag <= 41.0
    # Mostly hysteretic: nearly the same at a tenth of the frequency (the linear path is slow
    # and small), and the helper agrees with this oracle.
    # deg: the slow linear path adds 0.66 deg at 0.01 Hz (measured); the two fits of the same
    # record agree to rounding (measured 2e-14 deg), 0.05 allows another fit window's leakage
    assert abs(lag_deg(sma, a, 0.001) - lag) < 2.0
    assert abs(_first_harmonic_lag_deg(sma, a, 0.01) - lag) < 0.05


def test_sma_lag_stays_large_over_its_range(sma):
    lags = [lag_deg(sma, a, 0.02) for a in (0.5, 0.6, 0.7, 0.8, 0.9)]
    assert min(lags) > 30.0 and max(lags) < 45.0  # deg (measured 37.4 to 40.7)


def test_sma_ranges_saturation_and_deadband(sma):
    lo, hi = sma.input_range
    assert lo <= -sma.nominal_amplitude and sma.nominal_amplitude <= hi
    # Output saturation: driving beyond the range never moves the output past the stops.
    t = np.arange(0, 300, 1 / sma.fs)
    sma.reset()
    y = sma.process(3.0 * np.sin(2 * np.pi * 0.01 * t))
    s_lo, s_hi = sma.output_saturation
    # clipped at the stops: equal (relative 1e-6 via pytest.approx; measured exact)
    assert y.max() == pytest.approx(s_hi) and y.min() == pytest.approx(s_lo)
    # Dead-band: after the slow linear path settles, inputs inside the band leave y constant.
    sma.reset()
    sma.process(np.full(int(200 * sma.fs), 0.0))
    d = sma.input_deadband[1]
    y = sma.process(0.9 * d * np.sin(2 * np.pi * 0.05 * t[:2000]))
    # y ~ 0.15 held constant (measured ptp 0): 1e-9 leaves only the settled linear path's tail
    # (relative to y, ~7e-9); outside the band it moves by 0.076
    assert np.ptp(y) < 1e-9
    # ...while the same wiggle just outside the band moves it.
    y = sma.process((d + 0.2) * np.sin(2 * np.pi * 0.05 * t[:2000]))
    assert np.ptp(y) > 0.05  # physical, measured 0.076: 0.2 beyond the band, through the slope
    sma.reset()


def test_sma_loop_is_asymmetric(sma):
    t = np.arange(0, 300, 1 / sma.fs)
    sma.reset()
    y = sma.process(0.8 * np.sin(2 * np.pi * 0.01 * t))[int(100 * sma.fs) :]
    sma.reset()
    assert abs(y.max() + y.min()) > 0.02  # not odd-symmetric about 0 (measured 0.105)


# --- piezo -----------------------------------------------------------------------------------
def test_piezo_lag_grows_with_amplitude(piezo):
    amps = [0.5, 1.0, 2.0, 3.0, 4.5, 6.5, 7.0]
    lags = np.array([lag_deg(piezo, a, 1.0) for a in amps])
    assert np.all(np.diff(lags) > 0), lags
    # deg, the preset's documented lags (measured 1.57, 4.05, 0.95; physics, not rounding)
    assert 1.0 <= lags[1] <= 2.0  # amplitude 1
    assert 3.4 <= lags[-1] <= 4.6  # amplitude 7 (a 1:7 ratio, as in the paper's Fig. 19)
    assert lags[0] > 0.3


def test_piezo_input_range_covers_table_ii(piezo):
    lo, hi = piezo.input_range
    for a in (6.5, 4.5, 3.0, 1.0):  # read as amplitudes (the larger reading)
        assert lo <= -a and a <= hi


def test_piezo_is_rate_independent_in_its_band():
    p = plants.piezo(fs=200.0, resonance_hz=60.0)  # cheaper, same hysteresis
    l_slow = lag_deg(p, 3.0, 0.05)
    l_mid = lag_deg(p, 3.0, 1.0)
    assert abs(l_slow - l_mid) < 0.1  # deg (measured 0.033: the linear part's phase at 1 Hz)


def test_piezo_flat_then_sharp_resonance(piezo):
    f = np.array([0.05, 1.0, 5.0])
    h = piezo.linear_freqresp(f)
    # flat band: |h| = 1 within 1% (relative, measured 2.5e-3 at 5 Hz, the resonance's skirt)
    np.testing.assert_allclose(np.abs(h), 1.0, rtol=0.01)
    ff = np.linspace(20, 400, 3801)
    mag = np.abs(piezo.linear_freqresp(ff))
    f_peak = ff[np.argmax(mag)]
    assert 50.0 <= f_peak <= 300.0 and f_peak >= 10 * 5.0
    assert mag.max() > 10.0  # lightly damped
    # The simulated plant shows it too: a small sine at the peak is amplified.
    t = np.arange(int(0.6 * piezo.fs)) / piezo.fs
    piezo.reset()
    y = piezo.process(0.05 * np.sin(2 * np.pi * f_peak * t))
    piezo.reset()
    assert np.abs(y[len(y) // 2 :]).max() > 0.05 * 8  # measured 1.5 x this (ringing still builds)


# --- both ------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [plants.sma, plants.piezo])
def test_presets_follow_the_streaming_contract(make):
    p = make()
    assert isinstance(p, Plant)
    assert p.hysteresis is not None and p.linear is not None
    rng = np.random.default_rng(0)
    lo, hi = p.input_range
    u = np.clip(np.cumsum(rng.normal(0, 0.02 * (hi - lo), 3000)), lo, hi)
    whole = p.process(u)
    p.reset()
    a = p.process(u[:1234])
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(np.concatenate([a, q.process(u[1234:])]), whole)
    assert q.input_range == p.input_range and q.nominal_amplitude == p.nominal_amplitude


@pytest.mark.parametrize("make,fs", [(plants.sma, 5.0), (plants.piezo, 5000.0)])
def test_presets_take_fs_and_method(make, fs):
    p = make(fs=fs, method="zoh")
    assert p.fs == fs and p.method == "zoh"
    with pytest.raises(ValueError, match="fs"):
        make(fs=-1.0)


def test_piezo_options():
    p = plants.piezo(resonance_hz=200.0, damping=0.1)
    f = np.linspace(100, 300, 2001)
    mag = np.abs(p.linear_freqresp(f))
    # Hz: the grid step is 0.1 (measured 0.01 off); the peak of a second-order resonance,
    # relative, flat at its top (measured 1.3e-7)
    assert abs(f[np.argmax(mag)] - 200.0 * np.sqrt(1 - 2 * 0.1**2)) < 0.5
    assert mag.max() == pytest.approx(1 / (2 * 0.1 * np.sqrt(1 - 0.1**2)), rel=1e-3)
    for bad in ({"resonance_hz": -1.0}, {"damping": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            plants.piezo(**bad)
