"""Identification through the preset plants (plants.sma, plants.piezo): truth from the exact DFT."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phaserkit import excite, identify, plants


def true_phase(plant, amp, f, settle=3, cycles=6, offset=0.0):
    """First-harmonic phase (rad) of the noise-free steady-state output, exact DFT over whole cycles."""
    spc = int(round(plant.fs / f))
    # fs / f rounds at eps of itself: relative to the samples per cycle (measured exact for 2000)
    assert abs(spc - plant.fs / f) <= 1e-12 * spc, "the oracle needs whole samples per cycle"
    u = offset + amp * np.sin(2 * np.pi * np.arange((settle + cycles) * spc) / spc)
    plant.reset()
    y = plant.process(u)
    k = np.arange(cycles * spc)
    e = np.exp(-2j * np.pi * k / spc)
    return float(np.angle((y[settle * spc :] @ e) / (u[settle * spc :] @ e))), u, y, spc


@pytest.mark.parametrize("make, amp, f", [(plants.piezo, 3.0, 1.0), (plants.sma, 0.8, 0.01)])
def test_phase_rms_under_noise_drift_nonwhole_cycles(make, amp, f):
    plant = make()
    settle = 3
    truth, u, y, spc = true_phase(plant, amp, f, settle=settle, cycles=11)
    n = int(10.37 * spc)
    uu, yc = u[settle * spc :][:n], y[settle * spc :][:n]
    span = np.ptp(yc)
    rng = np.random.default_rng(11)
    errs = []
    for _ in range(25):
        yy = yc + 0.10 * span * np.linspace(0, 1, n) + 0.01 * span * rng.standard_normal(n)
        errs.append(identify.first_harmonic(uu, yy, plant.fs, f).phase - truth)
    rms = math.degrees(math.sqrt(np.mean(np.square(errs))))
    # the requirement, in degrees; noise-limited (measured 0.0094 piezo, 0.0076 sma)
    assert rms <= 0.05, rms
    assert math.degrees(truth) < -1.0


def test_piezo_phi_grows_with_amplitude_and_is_flat_in_frequency():
    plant = plants.piezo()
    # off the preset's 0.2 V grid, whose cells make phi(A) a staircase below about 1.5 V
    amps = [0.45, 1.3, 3.1, 6.3]
    freqs = [0.5, 1.0, 2.0, 5.0]
    bs = identify.bode_set(plant, amps, freqs, cycles=4, settle_cycles=2, noise_std=1e-3, seed=1, progress=False)
    lag = identify.quasistatic_phase(bs, tol_deg=0.3)
    truth = np.array([-math.degrees(true_phase(plant, a, 1.0)[0]) for a in amps])
    # degrees, limited by the 1e-3 noise and the flat-range mean over 4 frequencies (measured at
    # most 0.0019, 50x below); the amplitude steps are 0.92 deg and more
    assert np.all(np.abs(lag.phi_deg - truth) < 0.1), (lag.phi_deg, truth)
    assert np.all(np.diff(lag.phi_deg) > 0.2)
    assert np.all(lag.f_lo_hz == 0.5) and np.all(lag.f_hi_hz == 5.0)


def test_sma_quasistatic_lag_and_range():
    plant = plants.sma()
    amps = [0.5, 0.8]
    freqs = [0.005, 0.01, 0.02, 0.1]
    bs = identify.bode_set(plant, amps, freqs, cycles=3, settle_cycles=2, progress=False)
    assert plant.input_range == (-1.0, 1.0)
    for fr, a in zip(bs, amps):
        assert np.allclose(fr.amplitude, a, rtol=1e-12, atol=0)  # the amplitude asked for (measured equal)
    lag = identify.quasistatic_phase(bs, tol_deg=1.0)
    truth = np.array([-math.degrees(true_phase(plant, a, 0.01)[0]) for a in amps])
    # degrees: phi is the mean over the flat range (0.005 to 0.02 Hz) and the thermal path still
    # adds some lag inside it, so it differs from the 0.01 Hz truth by a modelling bias (measured
    # 0.54 at 0.5, 0.11 at 0.8; deterministic, no noise: rounding moves it by ~1e-12 deg)
    assert np.all(np.abs(lag.phi_deg - truth) < 1.0)
    # the thermal path adds lag at 0.1 Hz: the flat range stops below it
    assert np.all(lag.f_hi_hz < 0.1)
    assert np.all(lag.f_lo_hz == 0.005)


def test_alternating_signal_on_the_piezo():
    plant = plants.piezo(fs=400.0)
    ex = excite.alternating(fs=plant.fs)  # the paper's Table II conditions
    plant.reset()
    y = plant.process(ex.u)
    fr = identify.bode(ex.u, y, plant.fs, segments=ex)
    lag = -fr.phase_deg
    truth = [-math.degrees(true_phase(plant, s.amplitude, s.f_hz)[0]) for s in ex.segments]
    # degrees: the stepped segments' fit against the DFT over whole cycles (measured 2.7e-7, the
    # settling transient); no relative part
    assert np.allclose(lag, truth, rtol=0, atol=0.05)
    # the largest amplitude lags most on this plant
    assert lag[0] > lag[-1] + 0.5


def test_bode_set_refuses_an_fs_other_than_the_plants():
    with pytest.raises(ValueError, match=r"fs: 100.0 Hz differs from the plant's fs = 2000.0 Hz"):
        identify.bode_set(plants.piezo(), [1.0], [1.0], 100.0)


def test_bode_set_with_log_sweeps_on_the_piezo():
    plant = plants.piezo(fs=500.0)
    # amplitudes well above the preset's 0.2 V grid: a sweep's peaks fall between samples, and at
    # small amplitudes the grid makes the lag depend on where they fall (0.25 deg at 1.3 V)
    bs = identify.bode_set(plant, [3.1, 6.3], [0.5, 8.0], sweep_s=30.0, window_cycles=3, progress=False)
    lag = identify.quasistatic_phase(bs, tol_deg=0.3)
    truth = np.array([-math.degrees(true_phase(plant, a, 1.0)[0]) for a in (3.1, 6.3)])
    # degrees: the sliding windows on a sweep against the stepped truth at 1 Hz (measured 0.015)
    assert np.all(np.abs(lag.phi_deg - truth) < 0.15), (lag.phi_deg, truth)
    assert all(len(fr) > 10 for fr in bs)
    assert np.all(lag.f_lo_hz < 1.0) and np.all(lag.f_hi_hz > 4.0)
