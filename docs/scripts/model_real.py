"""Run `phaserkit.model.fit` on the real recordings and draw the plots of docs/model.md.

Usage: ``python docs/model_real.py [DATA_DIR]`` (default: $PHASERKIT_DATA or ../shared/data).
Writes docs/images/model_<record>_*.png and prints a Markdown table of the results. The data are read in
place and never copied into the repository.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable

import numpy as np

HERE = Path(__file__).resolve().parent  # docs/scripts
IMAGES = HERE.parent / "images"


def _block_mean(x: np.ndarray, k: int) -> np.ndarray:
    n = x.size // k * k
    return x[:n].reshape(-1, k).mean(axis=1)


def piezo(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """Piezo, 150 V / 1 Hz: commanded V -> displacement um; 5 kHz averaged by 5 to 1 kHz."""
    z = np.load(d / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz")
    fs = 1.0 / float(np.median(np.diff(z["t_s"])))
    return _block_mean(z["u_V"].astype(float), 5), _block_mean(z["y_um"].astype(float), 5), fs / 5


def pzt(name: str) -> Callable[[Path], tuple[np.ndarray, np.ndarray, float]]:
    """PZT: drive voltage V+ -> polarization uC/cm^2 of one aixACCT table."""

    def load(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
        z = np.load(d / "pzt_aixacct" / f"{name}.npz")
        return z["Vplus_V"].astype(float), z["P_uCcm2"].astype(float), 1.0 / float(np.median(np.diff(z["t_s"])))

    return load


def pzt_triangles(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """PZT triangles tri03..tri10 (1 Hz, 400 Hz), joined in their recorded order.

    Each table's polarization starts from the instrument's zero, so each is shifted to continue
    where the previous one ended (the tables follow each other on the same sample).
    """
    us, ys = [], []
    for k in range(3, 11):
        f = next((d / "pzt_aixacct").glob(f"tri{k:02d}_*.npz"))
        z = np.load(f)
        u, y = z["Vplus_V"].astype(float), z["P_uCcm2"].astype(float)
        if ys:
            y = y - y[0] + ys[-1][-1]
        us.append(u)
        ys.append(y)
    return np.concatenate(us), np.concatenate(ys), 400.0


def sma(name: str) -> Callable[[Path], tuple[np.ndarray, np.ndarray, float]]:
    """SMA wire: PWM duty (1 kHz, averaged over each 10 ms output period) -> position mm (100 Hz)."""

    def load(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
        z = np.load(d / "sma_flexinol_polimi" / f"sma_{name}.npz")
        t_in, duty, t_out = z["t_in_s"], z["duty"].astype(float), z["t_out_s"]
        fs = 1.0 / float(np.median(np.diff(t_out)))
        # mean duty over each output sample's period (the wire integrates the power anyway)
        c = np.concatenate([[0.0], np.cumsum(duty)])
        edges = np.searchsorted(t_in, np.concatenate([t_out - 1.0 / fs, [t_out[-1]]]))
        lo, hi = edges[:-1], np.maximum(edges[1:], edges[:-1] + 1)
        hi = np.minimum(hi, duty.size)
        lo = np.minimum(lo, hi - 1)
        u = (c[hi] - c[lo]) / (hi - lo)
        return u, 1e3 * z["position_m"].astype(float), fs

    return load


RECORDS: dict[str, tuple[str, Callable[[Path], tuple[np.ndarray, np.ndarray, float]]]] = {
    "piezo_150V_1Hz": ("piezo_tue_150V_1Hz: V -> um", piezo),
    "pzt_creep01": ("pzt_aixacct creep01 (1400/1000 V, 60 s hold): V -> uC/cm2", pzt("creep01_CREEP_1400V_1000V_60S")),
    "pzt_creep04": ("pzt_aixacct creep04 (1400/1200 V, 1355 s hold): V -> uC/cm2", pzt("creep04_CREEP_1400V_1000V_1400S")),
    "pzt_tri03_10": ("pzt_aixacct tri03-tri10 (1 Hz, 800-1400 V): V -> uC/cm2", pzt_triangles),
    "pzt_tri01": ("pzt_aixacct tri01 (0.1 Hz, 1400 V): V -> uC/cm2", pzt("tri01_TEST_0.1Hz")),
    "sma_Ramp02": ("sma_flexinol_polimi Ramp02 (triangle): duty -> mm", sma("Ramp02")),
    "sma_Step02": ("sma_flexinol_polimi Step02 (step 10-30 s): duty -> mm", sma("Step02")),
}


def main(argv: list[str]) -> int:
    from phaserkit import model
    from phaserkit.report.fit import plot_loops, plot_residuals

    d = Path(argv[1]) if len(argv) > 1 else Path(os.environ.get("PHASERKIT_DATA", HERE.parents[2] / "shared" / "data"))
    if not d.is_dir():
        print(f"no data at {d}", file=sys.stderr)
        return 2
    print("| record | samples, fs | loops | effects claimed (partial) | generic components | verdict | held-out RMSE base | final | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key, (label, load) in RECORDS.items():
        u, y, fs = load(d)
        res = model.fit(u, y, fs)
        plot_residuals(res, IMAGES / f"model_{key}_residuals.png")
        plot_loops(res, IMAGES / f"model_{key}_loops.png")
        eff = ", ".join(
            f"{e.name} ({', '.join(f'{k}={v:.3g}' for k, v in e.params.items() if isinstance(v, (int, float)))})"
            for e in res.effects
        ) or "none"
        if res.partial_effects:
            eff += " (" + ", ".join(e.name for e in res.partial_effects) + ")"
        gen = "; ".join(c.structure for c in res.components) or "none"
        print(
            f"| {label} | {u.size}, {fs:.4g} Hz | {res.base['orientation']} | {eff} | {gen} | {res.verdict} | "
            f"{res.rmse_before:.4g} | {res.rmse_after:.4g} | {res.rmse_before / res.rmse_after:.2f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
