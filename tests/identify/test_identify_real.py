"""Phase lag of real recordings (../shared/data), checked against an independent least-squares fit.

The oracle below is written from scratch with numpy.linalg.lstsq on the file's own time column:
cosines and sines of the first 40 harmonics plus an offset and a linear drift. It shares no code
with phaserkit.identify, and models more harmonics than its default (30), so agreement within 0.1 deg
also says the default models enough of them for these loops.
"""

from __future__ import annotations

import numpy as np
import pytest

from phaserkit import identify, io


def oracle_lags_deg(t: np.ndarray, us: list, ys: list, f0: float, harmonics: int = 40) -> np.ndarray:
    """Lags (deg, positive when y lags u) of the first harmonic of each y relative to its u.

    All pairs share the time base `t`, so one least-squares solve handles them all.
    """
    tt = t - t[0]
    cols = [np.ones_like(tt), tt]
    for k in range(1, harmonics + 1):
        cols += [np.cos(2 * np.pi * k * f0 * tt), np.sin(2 * np.pi * k * f0 * tt)]
    X = np.column_stack(cols)
    c = np.linalg.lstsq(X, np.column_stack(list(us) + list(ys)), rcond=None)[0]
    m = len(us)
    # x ~ a cos + b sin = Re((a - j b) e^{j w t})
    pu = c[2, :m] - 1j * c[3, :m]
    py = c[2, m:] - 1j * c[3, m:]
    return -np.degrees(np.angle(py / pu))


def oracle_lag_deg(t: np.ndarray, u: np.ndarray, y: np.ndarray, f0: float, harmonics: int = 40) -> float:
    """Lag (deg, positive when y lags u) of the first harmonic of y relative to u."""
    return float(oracle_lags_deg(t, [u], [y], f0, harmonics)[0])


def test_piezo_single_loop(shared_data):
    rec = io.load(shared_data / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz", columns=("t_s", "u_V", "y_um"))
    assert rec.fs == pytest.approx(5000.0)
    # the voltage is zero until the sine starts; the first cycle is the virgin-curve transient
    i0 = int(np.argmax(np.abs(rec.u) > 0)) + int(round(rec.fs))
    u, y, t = rec.u[i0:], rec.y[i0:], rec.t[i0:]
    fh = identify.first_harmonic(u, y, rec.fs, 1.0)
    assert fh.cycles == pytest.approx(5.74, abs=0.01)  # not a whole number of cycles
    lag = -fh.phase_deg
    assert 7.0 < lag < 8.0  # "lag about 7.5 deg" (data/README)
    # degrees: two fits of one noisy record with different models (the oracle's 40 harmonics, no
    # trend) differ by their modelling, not by rounding (measured 1.5e-5 deg)
    assert lag == pytest.approx(oracle_lag_deg(t, u, y, 1.0), abs=0.1)
    assert fh.gain == pytest.approx(0.1305, rel=0.01)  # the data's value to its 4 digits (measured 6e-5)
    assert fh.phase_std_deg < 0.01


@pytest.mark.parametrize("name, levels", [("bh_1021_annealed.npz", 34), ("bh_1021_not_annealed.npz", 30)])
def test_bh_steel_lag_against_amplitude(shared_data, name, levels):
    path = shared_data / "bh_nist_1021steel" / name
    meta = np.load(path)
    f0 = float(meta["f_Hz"])
    fs = f0 * int(meta["samples_per_cycle"])
    n_levels = meta["H_Apm"].shape[0]
    assert n_levels == levels
    records = [io.load(path, columns=("H_Apm", "B_T"), fs=fs, key=k) for k in range(n_levels)]
    bs = identify.bode_set(records, f_hz=f0, progress=False)
    lag = identify.quasistatic_phase(bs)
    assert len(lag) == levels >= 30
    lags = oracle_lags_deg(records[0].t, [r.u for r in records], [r.y for r in records], f0)
    half_pp = np.array([0.5 * np.ptp(r.u) for r in records])
    order = np.argsort(half_pp)
    # amplitudes are half peak-to-peak of the input's periodic part; the samples' own half
    # peak-to-peak is larger by the noise on H (about 0.7 A/m)
    assert np.all(np.diff(lag.amplitudes) > 0)
    # (A/m, the data's noise: measured 0.45 to 0.99 A/m larger, amplitudes from 16 A/m up)
    assert np.allclose(lag.amplitudes, half_pp[order], rtol=0.01, atol=1.5)
    exp = lags[order]
    # degrees, model against model as above (measured 0.0029 and 0.0044)
    assert np.max(np.abs(lag.phi_deg - exp)) < 0.1
    # Rayleigh region, steep switching, saturation: the lag rises then falls
    k = int(np.argmax(lag.phi_deg))
    assert lag.phi_deg[0] < 12.0 and lag.phi_deg[k] > 40.0 and lag.phi_deg[-1] < lag.phi_deg[k] - 8.0
    assert 3 < k < levels - 3
    assert np.all(lag.phi_std_deg < 0.1)


def test_pzt_lag_800_to_1400_V(shared_data):
    lags, amps = [], []
    for name in ("tri03_TEST_800V", "tri04_TEST_1000V", "tri05_TEST_1200V", "tri06_TEST_1400V"):
        rec = io.load(shared_data / "pzt_aixacct" / f"{name}.npz", columns=("t_s", "Vplus_V", "P_uCcm2"))
        assert rec.fs == pytest.approx(400.0)
        fh = identify.first_harmonic(rec.u, rec.y, rec.fs, 1.0)
        # degrees, model against model (measured at most 0.005)
        assert -fh.phase_deg == pytest.approx(oracle_lag_deg(rec.t, rec.u, rec.y, 1.0), abs=0.1)
        lags.append(-fh.phase_deg)
        amps.append(0.5 * np.ptp(rec.u))
    # measured drive amplitudes sit near the commanded 800 ... 1400 V
    # the rig's own accuracy, relative (measured 0.3 to 0.4 % below); no absolute floor
    assert np.allclose(amps, [800, 1000, 1200, 1400], rtol=0.06, atol=0)
    assert np.all(np.diff(lags) > 3.0)
    assert 25.0 < lags[0] < 40.0 and 50.0 < lags[-1] < 65.0
