"""Plots and the HTML report of `phaserkit.model.fit` (matplotlib is imported here only)."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np


def _fig(figsize: tuple[float, float] = (8.0, 3.2)) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize, layout="constrained")


def _save(fig: Any, path: Path) -> str:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def _thin(n: int, target: int = 6000) -> slice:
    return slice(None, None, max(1, n // target))


def plot_residuals(res: Any, path: Path) -> str:
    """Residual of the base and of the final model against time; the holdout shaded."""
    fig, ax = _fig((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], (res.y - res.y_base)[s], lw=0.5, label="base model")
    ax.plot(res.t[s], (res.y - res.y_model)[s], lw=0.5, label="final model")
    ax.axvspan(res.holdout_start_s, res.t[-1], color="0.9", zorder=-1, label="held out")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("residual y - model")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_series(res: Any, path: Path) -> str:
    fig, ax = _fig((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], res.y[s], lw=0.6, color="k", label="measured")
    ax.plot(res.t[s], res.y_base[s], lw=0.6, label="base")
    ax.plot(res.t[s], res.y_model[s], lw=0.6, label="final")
    ax.axvline(res.holdout_start_s, color="0.5", ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_loops(res: Any, path: Path) -> str:
    """Output against input on the held-out part: measured, base and final model."""
    fig, ax = _fig((5.5, 4.4))
    h = slice(res.holdout_start, None)
    u = res.u[h]
    s = _thin(u.size, 5000)
    ax.plot(u[s], res.y[h][s], ".", ms=1.5, color="k", label="measured")
    ax.plot(u[s], res.y_base[h][s], ".", ms=1.0, label="base")
    ax.plot(u[s], res.y_model[h][s], ".", ms=1.0, label="final")
    ax.set_xlabel("input u")
    ax.set_ylabel("output y")
    ax.set_title("loops on the held-out part", fontsize=9)
    ax.legend(loc="best", fontsize=8, markerscale=6)
    return _save(fig, path)


def plot_test(test: Any, path: Path) -> str:
    """The plot of one residual test."""
    fig, ax = _fig((5.5, 3.2))
    p = test.plot
    n = test.name
    if n == "drift" and p:
        ax.plot(p["t"], p["r"], "o-", ms=3)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("residual, block means")
    elif n == "creep" and p:
        ax.plot(p["log10_t"], p["r"], ".", ms=1)
        ax.set_xlabel("log10 time since the input stopped (s)")
        ax.set_ylabel("residual x sign of the step")
    elif n == "rate" and p:
        ax.plot(p["du_dt"], p["r"], ".", ms=1)
        ax.set_xlabel("du/dt (1/s)")
        ax.set_ylabel("residual")
    elif n == "frequency" and p:
        ax.loglog(p["f_hz"], p["rms"], "o", ms=3)
        ax.set_xlabel("dominant input frequency of the window (Hz)")
        ax.set_ylabel("residual RMS")
    elif n == "cross_correlation" and p:
        ax.plot(p["lag_s"], p["rho"], lw=0.8)
        ax.axhline(test.detail.get("rho_peak", 0), color="0.6", ls=":")
        ax.set_xlabel("lag of the residual behind du/dt (s)")
        ax.set_ylabel("correlation")
    elif n == "resonance" and p:
        ax.loglog(p["f_hz"][1:], p["psd_r"][1:], lw=0.8, label="residual")
        ax.loglog(p["f_hz"][1:], p["psd_model"][1:], lw=0.8, label="model")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("PSD")
        ax.legend(fontsize=8)
    elif n == "saturation" and p:
        ax.plot(p["y_model"], p["r"], ".", ms=1)
        ax.set_xlabel("model output")
        ax.set_ylabel("residual")
    elif n == "whiteness" and p:
        ax.stem(p["lag"], p["rho"])
        ax.set_xlabel("lag (samples)")
        ax.set_ylabel("autocorrelation")
    else:
        ax.text(0.5, 0.5, "not applicable to this record", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title(f"{n}: statistic {test.statistic:.3g}, threshold {test.threshold:.3g}", fontsize=9)
    return _save(fig, path)


def write_html(res: Any, out_dir: str | Path, *, title: str = "record") -> Path:
    """Write ``index.html`` and its PNG plots into `out_dir`; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    imgs = {
        "series": plot_series(res, out / "series.png"),
        "residuals": plot_residuals(res, out / "residuals.png"),
        "loops": plot_loops(res, out / "loops.png"),
    }
    test_imgs = [(t, plot_test(t, out / f"test_{t.name}.png")) for t in res.tests_before]
    esc = html.escape
    rows = "".join(
        f"<tr><td>{esc(t.name)}</td><td>{t.statistic:.4g}</td><td>{t.threshold:.4g}</td>"
        f"<td>{'yes' if t.significant else 'no'}</td><td>{esc(str(t.candidate))}</td></tr>"
        for t in res.tests_before
    )
    eff = "".join(
        f"<li><b>{esc(e.name)}</b>: <code>{esc(json.dumps(res.to_dict()['effect_details'][k]['params']))}</code></li>"
        for k, e in enumerate(res.effects)
    ) or "<li>none: the base model leaves nothing a component would remove on unseen data</li>"
    ratio = res.rmse_before / res.rmse_after if res.rmse_after > 0 else float("inf")
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>phaserkit fit: {esc(title)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:auto}} td,th{{padding:2px 8px}}
img{{max-width:100%}} table{{border-collapse:collapse}} tr:nth-child(even){{background:#f3f3f3}}</style></head><body>
<h1>phaserkit fit: {esc(title)}</h1>
<p>{res.y.size} samples at {res.fs:.6g} Hz; held out from t = {res.holdout_start_s:.4g} s.
Noise level (from differences of the base residual): {res.noise_std:.4g}.</p>
<p><b>Held-out RMSE</b>: base {res.rmse_before:.4g}, final {res.rmse_after:.4g} ({ratio:.2f}x).</p>
<h2>Effects added (in order)</h2><ul>{eff}</ul>
<h2>Measured and modelled</h2><img src="{imgs['series']}"><img src="{imgs['residuals']}"><img src="{imgs['loops']}">
<h2>Residual tests on the base model (fit part)</h2>
<table><tr><th>test</th><th>statistic</th><th>threshold</th><th>fires</th><th>points to</th></tr>{rows}</table>
{''.join(f'<img src="{p}">' for _, p in test_imgs)}
</body></html>"""
    path = out / "index.html"
    path.write_text(body, encoding="utf-8")
    return path
