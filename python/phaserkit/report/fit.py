"""The report of `phaserkit.model.fit`: its figures and its page (`fit_report`).

Figures are made and saved by :mod:`.figure` and the page written by :mod:`.page`, as every other
report's; matplotlib is imported only when a figure is drawn. `res` is a
:class:`phaserkit.model.FitResult`; `labels` are the axis labels ``(input, output)``, for example
``("u (V)", "y (um)")`` from :func:`phaserkit.report.column_labels`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .charts import loops_figure
from .figure import new_figure, save_png
from .labels import label_unit
from .page import Section, write_html

__all__ = ["fit_report", "plot_series", "plot_residuals", "holdout_loops_figure", "plot_loops", "plot_test"]

_LABELS = ("input u", "output y")
_DPI = 90  # the fit page holds a dozen figures: lighter than the other reports' 110


def _axes(size: tuple[float, float]) -> tuple[Any, Any]:
    """A new one-axes figure (`new_figure`) and its axes."""
    fig, axes = new_figure(1, 1, size)
    return fig, axes[0][0]


def _save(fig: Any, path: Path) -> str:
    """Write `fig` (`save_png`) and return the file name the page links."""
    return save_png(fig, path, dpi=_DPI).name


def _thin(n: int, target: int = 6000) -> slice:
    return slice(None, None, max(1, n // target))


def _unit(label: str) -> str:
    """`` (unit)`` of an axis label, or nothing."""
    u = label_unit(label)[1]
    return f" ({u})" if u else ""


def plot_residuals(res: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """Residual of the base and of the final model against time; the holdout shaded."""
    fig, ax = _axes((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], (res.y - res.y_base)[s], lw=0.5, label="base model")
    ax.plot(res.t[s], (res.y - res.y_model)[s], lw=0.5, label="final model")
    ax.axvspan(res.holdout_start_s, res.t[-1], color="0.9", zorder=-1, label="held out")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"residual y \u2212 model{_unit(labels[1])}")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_series(res: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """Measured output and both models' predictions against time; the holdout's start marked."""
    fig, ax = _axes((9.0, 3.4))
    s = _thin(res.t.size)
    ax.plot(res.t[s], res.y[s], lw=0.6, color="k", label="measured")
    ax.plot(res.t[s], res.y_base[s], lw=0.6, label="base")
    ax.plot(res.t[s], res.y_model[s], lw=0.6, label="final")
    ax.axvline(res.holdout_start_s, color="0.5", ls="--")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(labels[1])
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def holdout_loops_figure(res: Any, labels: tuple[str, str] = _LABELS) -> Any:
    """Output against input on the held-out part (measured, base and final model), and beside it
    the residual from the line through the measured loop's tips."""
    h = slice(res.holdout_start, None)
    u = res.u[h]
    s = _thin(u.size, 5000)
    curves = {"measured": (u[s], res.y[h][s]), "base": (u[s], res.y_base[h][s]), "final": (u[s], res.y_model[h][s])}
    fig = loops_figure([("loops on the held-out part", curves)], xlabel=labels[0], ylabel=labels[1],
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
    return _save(holdout_loops_figure(res, labels), path)


def plot_test(test: Any, path: Path, labels: tuple[str, str] = _LABELS) -> str:
    """The plot of one residual test."""
    fig, ax = _axes((5.5, 3.2))
    p = test.plot
    n = test.name
    yu = label_unit(labels[1])[1]
    uu = label_unit(labels[0])[1]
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
    elif n == "rate_map" and p:
        ax.plot(p["dy_dt"], p["r"], ".", ms=1)
        ax.set_xlabel(f"model output's rate ({yu}/s)" if yu else "model output's rate (output units/s)")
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


def fit_report(res: Any, out_dir: str | Path, *, title: str = "record", labels: tuple[str, str] = _LABELS,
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
    d = res.to_dict()
    effects = [f"{e.name}: {json.dumps(d['effect_details'][k]['params'])}" for k, e in enumerate(res.effects)] or [
        "none claimed"]
    effects += [f"{p['name']} (partial, not claimed: {p['evidence'].get('reason', '')}): {json.dumps(p['params'])}"
                for p in d["partial_effects"]]
    ratio = res.rmse_before / res.rmse_after if res.rmse_after > 0 else float("inf")
    unit = _unit(labels[1])
    orient = d.get("orientation") or "none"
    sections = [
        Section("Record", [
            f"{res.y.size} samples at {res.fs:.6g} Hz; held out from t = {res.holdout_start_s:.4g} s (read by no "
            f"fit, no choice and no stopping rule). Noise level (robust, from the base residual): {res.noise_std:.4g}{unit}.",
            f"Held-out RMSE{unit}: base {res.rmse_before:.4g}, final {res.rmse_after:.4g} ({ratio:.2f}x).",
            f"Loops of the base model: {orient} (the output {d.get('output') or 'neither'} the input"
            + ("; a phaser cancels that with a lead, phi > 0)." if d.get("output") == "lags" else
               "; a phaser cancels that with a lag, phi < 0)." if d.get("output") == "leads" else ").")]),
        _verdict_section(d),
        Section("Named effects (in order)", effects),
        _generic_section(d),
        Section("Measured and modelled", [
            "Loops: right, the residual y minus the line through the measured loop's tips (the points at the "
            "input's minimum and maximum, the hysteresis-free line), for the measurement and both models."],
            images=imgs),
        Section("Residual tests (fit part): on the base model, after the named effects, on the final model",
                tables=[(["test", "base: evidence", "named: evidence", "final: evidence", "threshold (base)",
                          "points to", "where"], _test_rows(res))],
                images=test_imgs),
    ]
    return write_html(out / "index.html", f"phaserkit fit: {title}", sections, command=command)


def _test_rows(res: Any) -> list[list[Any]]:
    """One row per test: its evidence (statistic / threshold; above 1 it fires) at each stage."""
    named = {t.name: t for t in res.tests_named}
    final = {t.name: t for t in res.tests_after}
    rows = []
    for t in res.tests_before:
        def ev(x: Any) -> str:
            if x is None:
                return "-"
            mark = " (fires)" if x.significant and not x.detail.get("report_only", False) else ""
            mark = " (report only)" if x.detail.get("report_only", False) and x.significant else mark
            return f"{x.evidence:.3g}{mark}"
        rows.append([t.name, ev(t), ev(named.get(t.name)), ev(final.get(t.name)), float(t.threshold),
                     str(t.candidate), json.dumps(t.detail.get("where", {}))])
    return rows


def _verdict_section(d: dict[str, Any]) -> Section:
    verdict = d["verdict"]
    if verdict == "explained":
        return Section("Verdict: explained", [
            "No residual test fires on the final model and the named effects needed no help: nothing the tests can "
            "see is left in the residual."])
    rows = []
    for e in d["unexplained"]:
        if "test" in e:
            after = e.get("after_generic", {})
            rows.append([f"test {e['test']}", e["statistic"], e["threshold"], e["evidence"], json.dumps(e.get("where", {})),
                         "still fires" if after.get("fires") else "removed by the generic stage" if after else ""])
        elif "component" in e:
            rows.append([f"component {e['component']}", e["statistic"], e["threshold"], e["evidence"],
                         json.dumps(e.get("where", {})), e.get("structure", "")])
        else:
            rows.append([f"partial {e['partial_effect']}", "", "", "", "", e.get("reason", "")])
    return Section("Verdict: unexplained", [
        "Structure is left that no named effect accounts for. It is listed here with its evidence; where a "
        "structure-agnostic component models it, the component is given below, with no physical claim."],
        tables=[(["what", "statistic", "threshold", "evidence", "where", "status"], rows)])


def _generic_section(d: dict[str, Any]) -> Section:
    comps = d.get("generic", [])
    if not comps:
        return Section("Structure-agnostic components", ["none kept"])
    rows = [[c["name"], c["structure"], c["share_removed"], c["selection_rmse_before"], c["selection_rmse_after"],
             json.dumps(c["params"])[:400]] for c in comps]
    return Section("Structure-agnostic components (no physical claim)", [
        "Each was chosen and sized on the selection part (the tail of the fit part) and removed the share shown of the "
        "selection part's mean square error."],
        tables=[(["component", "structure", "share removed", "selection RMSE before", "after", "parameters"], rows)])
