"""`model.fit` on the real recordings (../shared/data): the extended model never loses to the base.

Skips with a reason when the recordings are absent (see conftest's `shared_data`). The records
and their preparation are those of docs/model.md (docs/scripts/model_real.py draws its plots).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from phaserkit import model


def _block_mean(x: np.ndarray, k: int) -> np.ndarray:
    n = x.size // k * k
    return x[:n].reshape(-1, k).mean(axis=1)


def _piezo(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
    z = np.load(d / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz")
    fs = 1.0 / float(np.median(np.diff(z["t_s"])))
    # 5 kHz averaged by 10 to 500 Hz: the 1 Hz loop keeps 500 samples per cycle
    return _block_mean(z["u_V"].astype(float), 10), _block_mean(z["y_um"].astype(float), 10), fs / 10


def _pzt(d: Path, name: str) -> tuple[np.ndarray, np.ndarray, float]:
    z = np.load(d / "pzt_aixacct" / f"{name}.npz")
    return z["Vplus_V"].astype(float), z["P_uCcm2"].astype(float), 1.0 / float(np.median(np.diff(z["t_s"])))


def _pzt_triangles(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
    us, ys = [], []
    for k in range(3, 11):
        z = np.load(next((d / "pzt_aixacct").glob(f"tri{k:02d}_*.npz")))
        u, y = z["Vplus_V"].astype(float), z["P_uCcm2"].astype(float)
        if ys:  # each table's polarization restarts at the instrument's zero
            y = y - y[0] + ys[-1][-1]
        us.append(u)
        ys.append(y)
    return np.concatenate(us), np.concatenate(ys), 400.0


def _sma(d: Path, name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Duty (1 kHz) averaged over each 10 ms period of the position samples (100 Hz)."""
    z = np.load(d / "sma_flexinol_polimi" / f"sma_{name}.npz")
    t_in, duty, t_out = z["t_in_s"], z["duty"].astype(float), z["t_out_s"]
    fs = 1.0 / float(np.median(np.diff(t_out)))
    c = np.concatenate([[0.0], np.cumsum(duty)])
    edges = np.searchsorted(t_in, np.concatenate([t_out - 1.0 / fs, [t_out[-1]]]))
    hi = np.minimum(np.maximum(edges[1:], edges[:-1] + 1), duty.size)
    lo = np.minimum(edges[:-1], hi - 1)
    return (c[hi] - c[lo]) / (hi - lo), 1e3 * z["position_m"].astype(float), fs


CASES = {
    "piezo_150V_1Hz": _piezo,
    "pzt_creep01": lambda d: _pzt(d, "creep01_CREEP_1400V_1000V_60S"),
    "pzt_creep04": lambda d: _pzt(d, "creep04_CREEP_1400V_1000V_1400S"),
    "pzt_tri03_10": _pzt_triangles,
    "sma_Ramp02": lambda d: _sma(d, "Ramp02"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_extended_model_never_worse_than_base(name: str, shared_data: Path) -> None:
    u, y, fs = CASES[name](shared_data)
    res = model.fit(u, y, fs)
    assert res.rmse_after <= res.rmse_before
    h = slice(res.holdout_start, None)
    # the reported RMSE is this formula on these arrays (measured equal): relative, with no
    # absolute floor (isclose's default atol=1e-8 is tied to no unit of y)
    assert np.isclose(res.rmse_after, np.sqrt(np.mean((res.y[h] - res.y_model[h]) ** 2)), rtol=1e-12, atol=0)
    for e in res.effects:  # every effect kept paid for itself on the held-out part
        assert e.evidence["holdout_rmse_after"] < e.evidence["holdout_rmse_before"]
    if name == "pzt_creep04":
        # P integrates a leakage current over the 1355 s hold: a trend in time (SOURCE.md) is
        # the first effect to enter; a change of gain along the hold explains more than a pure
        # trend (the generic stage's rival), so the name may stay partial
        assert res.rounds[0]["chosen"] == "drift"
        assert res.rmse_before > 10 * res.rmse_after
    if name == "sma_Ramp02":
        # the wire's thermal lag and dead time (SOURCE.md) come before the hysteresis
        assert set(res.effect_names) & {"rate_dependence", "dead_time"}
        assert res.rmse_after < 0.8 * res.rmse_before
