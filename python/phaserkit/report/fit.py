"""Plots and the HTML report of `phaserkit.model.fit` (matplotlib is imported here only).

Figures and the page are drawn with :mod:`phaserkit.report`'s helpers (one style for every
report). `labels` are the axis labels ``(input, output)``, for example ``("u (V)", "y (um)")``
from :func:`phaserkit.report.column_labels`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np

from . import report

_LABELS = ("input u", "output y")


def _fig(figsize: tuple[float, float] = (8.0, 3.2)) -> Any:
    fig, axes = report._figure(1, 1, figsize)
    return fig, axes[0][0]


def _save(fig: Any, path: Path) -> str:
    return report.save_png(fig, path, dpi=90).name


def _thin(n: int, target: int = 6000) -> slice:
    return slice(None, None, max(1, n // target))


def _unit(label: str) -> str:
    """`` (unit)`` of an axis label, or nothing."""
    u = report.label_unit(label)[1]
    return f" ({u})" if u else ""


def plot_residuals(res: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """Residual of the base and of the final model against time; the holdout shaded."""
    fig, ax = _fig((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], (res.y - res.y_base)[s], lw=0.5, label="base model")
    ax.plot(res.t[s], (res.y - res.y_model)[s], lw=0.5, label="final model")
    ax.axvspan(res.holdout_start_s, res.t[-1], color="0.9", zorder=-1, label="held out")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"residual y \u2212 model{_unit(labels[1])}")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_series(res: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    fig, ax = _fig((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], res.y[s], lw=0.6, color="k", label="measured")
    ax.plot(res.t[s], res.y_base[s], lw=0.6, label="base")
    ax.plot(res.t[s], res.y_model[s], lw=0.6, label="final")
    ax.axvline(res.holdout_start_s, color="0.5", ls="--")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(labels[1])
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def loops_figure(res: Any, labels: tuple[str, str] = _LABELS) -> Any:
    """Output against input on the held-out part (measured, base and final model), and beside it
    the residual from the line through the measured loop's tips."""
    h = slice(res.holdout_start, None)
    u = res.u[h]
    s = _thin(u.size, 5000)
    curves = {"measured": (u[s], res.y[h][s]), "base": (u[s], res.y_base[h][s]), "final": (u[s], res.y_model[h][s])}
    fig = report.loops_figure([("loops on the held-out part", curves)], xlabel=labels[0], ylabel=labels[1],
                              residual="first")
    # points, not lines: the held-out part may hold many loops of different amplitudes
    for ax in fig.axes:
        for k, line in enumerate(ax.get_lines()):
            if np.asarray(line.get_xdata()).size > 2:
                line.set_linestyle("")
                line.set_marker(".")
                line.set_markersize(1.5 if k == 0 else 1.0)
        if ax.get_legend() is not None:
            ax.legend(loc="best", fontsize=8, markerscale=6)
    return fig


def plot_loops(res: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """Output against input on the held-out part, and the residual from the measured tips' line."""
    return _save(loops_figure(res, labels), path)


def plot_test(test: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """The plot of one residual test."""
    fig, ax = _fig((5.5, 3.2))
    p = test.plot
    n = test.name
    yu = report.label_unit(labels[1])[1]
    uu = report.label_unit(labels[0])[1]
    ry = f"residual{_unit(labels[1])}"
    if n == "drift" and p:
        ax.plot(p["t"], p["r"], "o-", ms=3)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"residual, block means{_unit(labels[1])}")
    elif n == "creep" and p:
        ax.plot(p["log10_t"], p["r"], ".", ms=1)
        ax.set_xlabel("log10 time since the input stopped (s)")
        ax.set_ylabel(f"residual x sign of the step{_unit(labels[1])}")
    elif n == "rate" and p:
        ax.plot(p["du_dt"], p["r"], ".", ms=1)
        ax.set_xlabel(f"du/dt ({uu}/s)" if uu else "du/dt (input units/s)")
        ax.set_ylabel(ry)
    elif n == "frequency" and p:
        ax.loglog(p["f_hz"], p["rms"], "o", ms=3)
        ax.set_xlabel("dominant input frequency of the window (Hz)")
        ax.set_ylabel(f"residual RMS{_unit(labels[1])}")
    elif n == "cross_correlation" and p:
        ax.plot(p["lag_s"], p["rho"], lw=0.8)
        ax.axhline(test.detail.get("rho_peak", 0), color="0.6", ls=":")
        ax.set_xlabel("lag of the residual behind du/dt (s)")
        ax.set_ylabel("correlation (-1 to 1)")
    elif n == "resonance" and p:
        ax.loglog(p["f_hz"][1:], p["psd_r"][1:], lw=0.8, label="residual")
        ax.loglog(p["f_hz"][1:], p["psd_model"][1:], lw=0.8, label="model")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD ({yu}^2/Hz)" if yu else "PSD (output units^2/Hz)")
        ax.legend(fontsize=8)
    elif n == "saturation" and p:
        ax.plot(p["y_model"], p["r"], ".", ms=1)
        ax.set_xlabel(f"model output{_unit(labels[1])}")
        ax.set_ylabel(ry)
    elif n == "whiteness" and p:
        ax.stem(p["lag"], p["rho"])
        ax.set_xlabel("lag (samples)")
        ax.set_ylabel("autocorrelation (-1 to 1)")
    else:
        ax.text(0.5, 0.5, "not applicable to this record", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title(f"{n}: statistic {test.statistic:.3g}, threshold {test.threshold:.3g}", fontsize=9)
    return _save(fig, path)


def write_html(res: Any, out_dir: str | Path, *, title: str = "record", labels: tuple[str, str] = _LABELS,
               command: Optional[Any] = None) -> Path:
    """Write ``index.html`` and its PNG plots into `out_dir`; returns the HTML path.

    `labels`: the axis labels (input, output); `command`: the command as run, for the footer
    (see :func:`phaserkit.report.write_html`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    imgs = [plot_series(res, out / "series.png", labels), plot_residuals(res, out / "residuals.png", labels),
            plot_loops(res, out / "loops.png", labels)]
    test_imgs = [plot_test(t, out / f"test_{t.name}.png", labels) for t in res.tests_before]
    details = res.to_dict()["effect_details"]
    effects = [f"{e.name}: {json.dumps(details[k]['params'])}" for k, e in enumerate(res.effects)] or [
        "none: the base model leaves nothing a component would remove on unseen data"]
    ratio = res.rmse_before / res.rmse_after if res.rmse_after > 0 else float("inf")
    unit = _unit(labels[1])
    sections = [
        report.Section("Record", [
            f"{res.y.size} samples at {res.fs:.6g} Hz; held out from t = {res.holdout_start_s:.4g} s. Noise level "
            f"(from differences of the base residual): {res.noise_std:.4g}{unit}.",
            f"Held-out RMSE{unit}: base {res.rmse_before:.4g}, final {res.rmse_after:.4g} ({ratio:.2f}x)."]),
        report.Section("Effects added (in order)", effects),
        report.Section("Measured and modelled", [
            "Loops: right, the residual y minus the line through the measured loop's tips (the points at the "
            "input's minimum and maximum, the hysteresis-free line), for the measurement and both models."],
            images=imgs),
        report.Section("Residual tests on the base model (fit part)",
                       tables=[(["test", "statistic", "threshold", "fires", "points to"],
                                [[t.name, float(t.statistic), float(t.threshold), bool(t.significant),
                                  str(t.candidate)] for t in res.tests_before])],
                       images=test_imgs),
    ]
    return report.write_html(out / "index.html", f"phaserkit fit: {title}", sections, command=command)
