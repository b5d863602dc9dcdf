"""The report figures: loops with their residual panel, the gain ladder, Bode plots, the lag
against amplitude and a phaser's response. Each builder returns a new figure
(:func:`.figure.new_figure`); :func:`.figure.save_png` writes it."""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from .._validate import real
from ._arguments import as_mapping, as_pair, as_text
from .figure import new_figure
from .labels import label_unit

__all__ = [
    "RESIDUAL_CAPTION",
    "tip_line",
    "loops_figure",
    "ladder_figure",
    "bode_figure",
    "phi_figure",
    "phaser_figure",
]


def tip_line(u: Any, y: Any, *, window: float = 0.01) -> tuple[float, float]:
    """``(offset, slope)`` of the line through a loop's tips: the points at the input's minimum
    and maximum, where a hysteresis loop's branches meet (the ideal, hysteresis-free line, as
    :func:`phaserkit.closedloop.target_line`). Each tip is the mean of the samples within
    `window` (a fraction of the input's swing) of the extreme, so that one noisy sample does not
    tilt the line.

    Examples
    --------
    >>> tip_line([0.0, 1.0, 2.0, 1.0, 0.0], [0.0, 1.5, 2.0, 0.5, 0.0])
    (0.0, 1.0)
    """
    uu, yy = np.asarray(u, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if uu.shape != yy.shape:
        raise ValueError(f"u, y: expected the same length, got {uu.size} and {yy.size}")
    ok = np.isfinite(uu) & np.isfinite(yy)
    uu, yy = uu[ok], yy[ok]
    if uu.size < 2 or float(np.ptp(uu)) == 0.0:
        raise ValueError("u: no input swing to draw a line through")
    lo, hi = float(uu.min()), float(uu.max())
    w = float(window) * (hi - lo)
    a, b = uu <= lo + w, uu >= hi - w
    u0, y0, u1, y1 = uu[a].mean(), yy[a].mean(), uu[b].mean(), yy[b].mean()
    slope = float((y1 - y0) / (u1 - u0))
    return float(y0 - slope * u0), slope


#: What the residual panel beside a loop shows, for the pages that carry one.
RESIDUAL_CAPTION = ("the residual y minus the line through each loop's tips (the points at the input's minimum and "
                    "maximum, the hysteresis-free line of phaserkit.closedloop.target_line), where the loop's "
                    "opening and its reduction show even when the loops look straight")


def _residual_label(ylabel: str) -> str:
    name, unit = label_unit(ylabel)
    return f"{name} \u2212 tip line" + (f" ({unit})" if unit else "")


def loops_figure(
    panels: Sequence[Any],
    *,
    xlabel: str = "input (r or u)",
    ylabel: str = "output y",
    residual: Union[bool, str] = False,
) -> Any:
    """Input-output loops, one panel per condition, several curves per panel.

    Parameters
    ----------
    panels : sequence of (title, {label: (x, y)}) or (title, {label: (x, y)}, (xlabel, ylabel))
        For example ``[("0.01 Hz", {"open loop": (u, y), "fixed phaser": (r, y)})]``; the third
        item, when given, labels that panel's axes instead of `xlabel` and `ylabel`.
    residual : bool or "each" or "first"
        Draw beside each loop its residual from the ideal line, y minus the line through the
        loop's tips (:func:`tip_line`), against x: on nearly straight loops the opening (and its
        reduction) is visible there. ``True`` or ``"each"``: every curve against its own tips'
        line; ``"first"``: every curve against the first curve's (a measurement and its models).

    Examples
    --------
    >>> fig = loops_figure([("demo", {"line": (np.arange(3.0), np.arange(3.0))})])   # doctest: +SKIP
    """
    if panels is None or isinstance(panels, (str, bytes, Mapping)) or not hasattr(panels, "__len__"):
        raise TypeError(f"panels: expected a sequence of (title, {{label: (x, y)}}), got {type(panels).__name__}")
    as_text(xlabel, "xlabel")
    as_text(ylabel, "ylabel")
    if residual is True:
        residual = "each"
    if residual not in (False, "each", "first"):
        raise ValueError(f"residual: expected a bool, 'each' or 'first', got {residual!r}")
    checked = []
    for k, panel in enumerate(panels):
        if panel is None or isinstance(panel, (str, bytes, Mapping)) or not hasattr(panel, "__len__"):
            raise TypeError(f"panels[{k}]: expected (title, curves[, labels]), got {type(panel).__name__}")
        if len(panel) not in (2, 3):
            raise ValueError(f"panels[{k}]: expected (title, curves[, labels]), got {len(panel)} values")
        title, curves = panel[0], panel[1]
        as_text(title, f"panels[{k}][0]")
        for label, xy in as_mapping(curves, f"panels[{k}][1]", "label -> (x, y)").items():
            as_pair(xy, f"panels[{k}][1][{label!r}]", finite=False)
        labels = (xlabel, ylabel)
        if len(panel) == 3:
            labels = as_pair(panel[2], f"panels[{k}][2]", finite=False)
            as_text(labels[0], f"panels[{k}][2][0]")
            as_text(labels[1], f"panels[{k}][2][1]")
        checked.append((title, curves, labels))
    n = max(len(checked), 1)
    per = 2 if residual else 1  # axes per panel
    cols = min(n, 2 if residual else 3)
    rows = (n + cols - 1) // cols
    fig, axes = new_figure(rows, cols * per, ((4.2 if per == 1 else 3.9) * cols * per, 3.6 * rows))
    for k, (title, curves, (xl, yl)) in enumerate(checked):
        r, c = k // cols, (k % cols) * per
        ax = axes[r][c]
        for label, (x, y) in curves.items():
            ax.plot(x, y, lw=1.0, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        if not residual:
            continue
        ar = axes[r][c + 1]
        line = None
        for m, (label, (x, y)) in enumerate(curves.items()):
            xx, yy = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            try:
                if line is None or residual == "each":
                    line = tip_line(xx, yy)
            except ValueError:  # no swing: nothing to draw a line through
                continue
            ar.plot(xx, yy - (line[0] + line[1] * xx), lw=1.0, color=f"C{m % 10}", label=label)
        ar.axhline(0.0, color="0.5", lw=0.8)
        first = next(iter(curves), "")
        ar.set_title("residual from the line through the loop's tips" if residual == "each"
                     else f"residual from the line through the tips of '{first}'", fontsize=8)
        ar.set_xlabel(xl)
        ar.set_ylabel(_residual_label(yl))
        ar.grid(True, alpha=0.3)
    for k in range(len(checked), rows * cols):
        for j in range(per):
            axes[k // cols][(k % cols) * per + j].set_visible(False)
    return fig


def ladder_figure(
    gains: Sequence[float],
    m_l: Sequence[float],
    unstable: Sequence[bool],
    *,
    open_m_l: Optional[float] = None,
    threshold: Optional[float] = None,
    chosen: Optional[float] = None,
    title: str = "",
    xlabel: str = "loop gain K",
    ylabel: str = "loop length M_l",
) -> Any:
    """Loop length M_l against loop gain for a ladder of gains; unstable gains marked.

    ``unstable[i]`` marks gain ``i`` as oscillating or diverged (a red cross; a diverged run, M_l
    infinite, is drawn at the top of the axis); `open_m_l` and `threshold` draw the open loop's
    M_l and the limit beyond which a loop counts as oscillating, `chosen` the gain used.
    """
    g = np.asarray(gains, dtype=float).ravel()
    ml = np.asarray(m_l, dtype=float).ravel()
    bad = np.asarray(unstable, dtype=bool).ravel()
    if not (g.size == ml.size == bad.size) or g.size == 0:
        raise ValueError(f"gains, m_l, unstable: expected the same non-zero length, got {g.size}, {ml.size}, {bad.size}")
    as_text(title, "title")
    fig, axes = new_figure(1, 1, (6.4, 3.8))
    ax = axes[0][0]
    fin = np.isfinite(ml)
    refs = [v for v in (open_m_l, threshold) if v is not None and np.isfinite(v)]
    top = float(max([*ml[fin], *refs], default=1.0))
    ax.semilogx(g[fin], ml[fin], "-", color="0.6", lw=1)
    ok = fin & ~bad
    ax.semilogx(g[ok], ml[ok], "o", color="C0", ms=6, label="stable")
    if np.any(bad):
        shown = np.where(fin, ml, 1.08 * top)
        ax.semilogx(g[bad], shown[bad], "X", color="red", ms=11, label="UNSTABLE (oscillating or diverged)")
        for gi, yi, f in zip(g[bad], shown[bad], fin[bad]):
            ax.annotate("unstable" if f else "diverged", (gi, yi), textcoords="offset points", xytext=(-8, 8),
                        ha="right", color="red", fontsize=9, fontweight="bold")
    if open_m_l is not None:
        ax.axhline(float(open_m_l), color="k", ls="--", lw=1, label=f"open loop M_l = {float(open_m_l):.4g}")
    if threshold is not None:
        ax.axhline(float(threshold), color="red", ls=":", lw=1, label=f"oscillation limit {float(threshold):.4g}")
    if chosen is not None:
        ax.axvline(float(chosen), color="C2", ls="-.", lw=1, label=f"chosen K = {float(chosen):.3g}")
    from matplotlib.ticker import FuncFormatter, NullFormatter

    shown_all = [*ml[fin], *refs]
    if shown_all and min(shown_all) > 0 and max(shown_all) > 20 * min(shown_all):
        ax.set_yscale("log")  # an oscillating loop is often orders of magnitude longer
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())

    ax.set_xticks(g, [f"{v:.3g}" for v in g])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(as_text(xlabel, "xlabel"))
    ax.set_ylabel(as_text(ylabel, "ylabel"))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def bode_figure(
    f_hz: np.ndarray,
    responses: Mapping[str, np.ndarray],
    *,
    title: str = "",
    band_hz: Optional[tuple[float, float]] = None,
) -> Any:
    """Gain (dB) and phase (deg) of complex responses against frequency (Hz, log axis).

    ``responses`` maps a label to complex values at `f_hz` (or to a ``(f_hz, values)`` pair
    when curves have their own frequencies).
    """
    as_mapping(responses, "responses", "label -> complex response")
    as_text(title, "title")
    if band_hz is not None:
        band_hz = as_pair(band_hz, "band_hz")
    fig, axes = new_figure(2, 1, (6.4, 5.2))
    ag, ap = axes[0][0], axes[1][0]
    for label, resp in responses.items():
        if isinstance(resp, tuple):
            f, h = np.asarray(resp[0], float), np.asarray(resp[1], complex)
        else:
            f, h = np.asarray(f_hz, float), np.asarray(resp, complex)
        ag.semilogx(f, 20 * np.log10(np.abs(h)), "o-", ms=3, label=label)
        ap.semilogx(f, np.degrees(np.angle(h)), "o-", ms=3, label=label)
    for ax in (ag, ap):
        if band_hz is not None:
            ax.axvspan(band_hz[0], band_hz[1], color="0.9", zorder=0)
        ax.grid(True, which="both", alpha=0.3)
    ag.set_ylabel("gain (dB)")
    ap.set_ylabel("phase (deg)")
    ag.set_xlabel("frequency (Hz)")
    ap.set_xlabel("frequency (Hz)")
    ag.legend(fontsize=8)
    if title:
        ag.set_title(title, fontsize=10)
    return fig


def phi_figure(
    amplitudes: np.ndarray,
    lag_deg: Mapping[str, np.ndarray],
    *,
    fixed_deg: Optional[float] = None,
    variable: Optional[tuple[np.ndarray, np.ndarray]] = None,
    title: str = "",
    xlabel: str = "amplitude (half peak-to-peak, input units)",
) -> Any:
    """Identified hysteresis lag against amplitude, and the lead the phasers provide.

    ``lag_deg`` maps a label (for example a frequency) to the lag in degrees at each amplitude
    (positive = lag); ``fixed_deg`` is the fixed phaser's lead and ``variable`` its schedule.
    """
    as_mapping(lag_deg, "lag_deg", "label -> lag (deg) per amplitude")
    as_text(title, "title")
    if fixed_deg is not None:
        fixed_deg = real(fixed_deg, "fixed_deg")
    if variable is not None:
        variable = as_pair(variable, "variable", finite=False)
    fig, axes = new_figure(1, 1)
    ax = axes[0][0]
    for label, lag in lag_deg.items():
        ax.plot(amplitudes, lag, "o-", ms=4, label=f"measured lag, {label}")
    if fixed_deg is not None:
        ax.axhline(fixed_deg, color="k", ls="--", lw=1, label=f"fixed phaser lead {fixed_deg:.2f} deg")
    if variable is not None:
        ax.plot(variable[0], variable[1], "s:", color="C3", label="variable phaser lead")
    ax.set_xlabel(as_text(xlabel, "xlabel"))
    ax.set_ylabel("phase (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def phaser_figure(
    f_hz: np.ndarray,
    responses: Mapping[str, np.ndarray],
    *,
    band_hz: tuple[float, float],
    phi_deg: Optional[float] = None,
    title: str = "",
) -> Any:
    """A designed phaser's phase and gain over (and around) its band."""
    band_hz = as_pair(band_hz, "band_hz")
    if phi_deg is not None:
        phi_deg = real(phi_deg, "phi_deg")
    fig = bode_figure(f_hz, responses, title=title, band_hz=band_hz)
    if phi_deg is not None:
        ax = fig.axes[1]
        ax.axhline(phi_deg, color="k", ls="--", lw=1)
    for ax in fig.axes:
        for line in ax.get_lines():
            line.set_marker("")
    return fig
