"""Figures and HTML reports for the demo and the CLI.

Every function here imports matplotlib inside its body (``import phaserkit`` never does), draws on
a fresh figure with the Agg backend, and leaves global matplotlib settings alone. The figure
builders return the figure; :func:`save_png` writes and closes it; :func:`write_html` assembles
sections of text, tables and images into one self-contained page (images referenced by their
file names beside it).
"""

from __future__ import annotations

import datetime
import html
import re
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from ._validate import positive, real, sequence_of

__all__ = [
    "Cell",
    "Section",
    "axis_label",
    "column_labels",
    "amplitude_label",
    "label_unit",
    "tip_line",
    "command_line",
    "loops_figure",
    "ladder_figure",
    "bode_figure",
    "phi_figure",
    "phaser_figure",
    "save_png",
    "write_html",
]


def _figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (6.4, 4.2)) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg", force=False)  # no display needed; a no-op when a backend is already active
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _mapping(m: Any, name: str, what: str) -> Mapping:
    if not isinstance(m, Mapping):
        raise TypeError(f"{name}: expected a mapping of {what}, got {type(m).__name__}")
    return m


def _text(v: Any, name: str) -> str:
    if not isinstance(v, str):
        raise TypeError(f"{name}: expected a str, got {type(v).__name__}")
    return v


def _pair(v: Any, name: str, *, finite: bool = True) -> tuple:
    """A (first, second) pair; with `finite`, of finite real numbers."""
    if v is None or isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__"):
        raise TypeError(f"{name}: expected a pair (2 values), got {type(v).__name__}")
    if len(v) != 2:
        raise ValueError(f"{name}: expected a pair (2 values), got {len(v)} values")
    a, b = v[0], v[1]
    if finite:
        a, b = real(a, f"{name}[0]"), real(b, f"{name}[1]")
    return a, b


# -- axis labels --------------------------------------------------------------------------------

# a unit: atoms (an SI prefix and a unit symbol, with an optional power) joined by / * . or nothing
# ("uCcm2", "A/m", "m/s^2", "1/s"); case-sensitive, so "max" or "base" never read as units
_PREFIX = "[YZEPTGMkhdcmunpfa\u00b5\u03bc]?"
_SYMBOL = "(?:Hz|Pa|Wb|Oe|ohm|Ohm|rad|degC|deg|dB|mol|bar|psi|rpm|min|V|A|m|s|T|N|W|C|K|g|F|H|J|L|h)"
_ATOM = f"(?:{_PREFIX}{_SYMBOL}(?:\\^?-?\\d+)?|%|percent|ppm)"
_UNIT = re.compile(f"(?:1/)?{_ATOM}(?:[/*.]?{_ATOM})*")
# names that are a unit word: the quantity and its symbol
_WORDS = {
    "volt": ("voltage", "V"), "volts": ("voltage", "V"), "voltage": ("voltage", "V"),
    "amp": ("current", "A"), "amps": ("current", "A"), "ampere": ("current", "A"), "amperes": ("current", "A"),
    "second": ("time", "s"), "seconds": ("time", "s"), "sec": ("time", "s"), "secs": ("time", "s"),
    "hertz": ("frequency", "Hz"), "metre": ("position", "m"), "metres": ("position", "m"),
    "meter": ("position", "m"), "meters": ("position", "m"), "micron": ("position", "um"),
    "microns": ("position", "um"), "newton": ("force", "N"), "newtons": ("force", "N"),
    "tesla": ("flux density", "T"), "degrees": ("angle", "deg"), "percent": ("fraction", "%"),
}
# units of the preset plants (phaserkit.plants): (input, output)
PRESET_UNITS = {"sma": ("normalised drive", "mm"), "piezo": ("V", "um")}


def _split_name(name: str) -> tuple[str, Optional[str]]:
    """(quantity name, unit or None) of a column name."""
    s = name.strip()
    m = re.fullmatch(r"(.+?)\s*(?:\((.+)\)|\[(.+)\]|\{(.+)\})", s)  # "B (T)", "B[T]"
    if m:
        return m.group(1).strip(), next(g for g in m.groups()[1:] if g).strip()
    m = re.fullmatch(r"(.+?)\s+(?:/|in)\s+(\S+)", s)  # "B / T", "B in T"
    if m:
        return m.group(1), m.group(2)
    if "_" in s.strip("_"):
        head, _, tail = s.rpartition("_")
        if head and _UNIT.fullmatch(tail):  # "u_V", "y_um", "H_A/m", "t_in_s"
            return head, tail
    word = _WORDS.get(s.lower())
    if word is not None:
        return word[0], word[1]
    return s, None


def axis_label(name: Optional[str], *, unit: Optional[str] = None, quantity: Optional[str] = None) -> str:
    """An axis label from a column name: ``"u_V"`` -> ``"u (V)"``.

    Units are read from the conventions ``name_unit`` (``u_V``, ``y_um``, ``position_m``,
    ``H_A/m``), ``name (unit)``, ``name [unit]``, ``name / unit`` and unit words (``volts`` ->
    ``voltage (V)``). A name without a unit takes `unit` when given (a preset's units), else it is
    prefixed by `quantity` (``axis_label("u", quantity="input")`` -> ``"input u"``). No name at
    all gives the quantity (with `unit`).

    Examples
    --------
    >>> axis_label("y_um"), axis_label("B (T)"), axis_label("u", quantity="input")
    ('y (um)', 'B (T)', 'input u')
    """
    if name is not None and not isinstance(name, str):
        raise TypeError(f"name: expected a str or None, got {type(name).__name__}")
    if not name or not name.strip():
        base = quantity or "value"
        return f"{base} ({unit})" if unit else base
    bare, found = _split_name(name)
    if found is None:
        found = unit
    if found:
        return f"{bare} ({found})"
    return f"{quantity} {bare}" if quantity and quantity != bare else bare


def column_labels(columns: Sequence[str], units: Optional[tuple[Optional[str], Optional[str]]] = None) -> tuple[str, str]:
    """Axis labels ``(input, output)`` from a record's column names (:attr:`phaserkit.io.Record.columns`:
    ``(t, u, y)``, ``(u, y)`` or ``(t_u, u, t_y, y)``), with `units` (input, output) for names
    that carry none."""
    cols = [str(c) for c in columns] if columns is not None else []
    un, yn = {4: (1, 3), 3: (1, 2), 2: (0, 1)}.get(len(cols), (None, None))
    uu, yu = units if units is not None else (None, None)
    return (axis_label(cols[un] if un is not None else None, unit=uu, quantity="input u" if un is None else "input"),
            axis_label(cols[yn] if yn is not None else None, unit=yu, quantity="output y" if yn is None else "output"))


def amplitude_label(input_label: str) -> str:
    """The amplitude axis of an input labelled `input_label`: ``"u (V)"`` -> ``"u amplitude, half
    peak-to-peak (V)"``."""
    name, unit = label_unit(input_label)
    return f"{name} amplitude, half peak-to-peak" + (f" ({unit})" if unit else " (input units)")


def label_unit(label: str) -> tuple[str, Optional[str]]:
    """Split an axis label ``"y (um)"`` into ``("y", "um")`` (``(label, None)`` without a unit)."""
    m = re.fullmatch(r"(.*\S)\s*\(([^()]+)\)", _text(label, "label").strip())
    return (m.group(1), m.group(2)) if m else (label, None)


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
    _text(xlabel, "xlabel")
    _text(ylabel, "ylabel")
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
        _text(title, f"panels[{k}][0]")
        for label, xy in _mapping(curves, f"panels[{k}][1]", "label -> (x, y)").items():
            _pair(xy, f"panels[{k}][1][{label!r}]", finite=False)
        labels = (xlabel, ylabel)
        if len(panel) == 3:
            labels = _pair(panel[2], f"panels[{k}][2]", finite=False)
            _text(labels[0], f"panels[{k}][2][0]")
            _text(labels[1], f"panels[{k}][2][1]")
        checked.append((title, curves, labels))
    n = max(len(checked), 1)
    per = 2 if residual else 1  # axes per panel
    cols = min(n, 2 if residual else 3)
    rows = (n + cols - 1) // cols
    fig, axes = _figure(rows, cols * per, ((4.2 if per == 1 else 3.9) * cols * per, 3.6 * rows))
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
    _text(title, "title")
    fig, axes = _figure(1, 1, (6.4, 3.8))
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
    ax.set_xlabel(_text(xlabel, "xlabel"))
    ax.set_ylabel(_text(ylabel, "ylabel"))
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
    _mapping(responses, "responses", "label -> complex response")
    _text(title, "title")
    if band_hz is not None:
        band_hz = _pair(band_hz, "band_hz")
    fig, axes = _figure(2, 1, (6.4, 5.2))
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
    _mapping(lag_deg, "lag_deg", "label -> lag (deg) per amplitude")
    _text(title, "title")
    if fixed_deg is not None:
        fixed_deg = real(fixed_deg, "fixed_deg")
    if variable is not None:
        variable = _pair(variable, "variable", finite=False)
    fig, axes = _figure(1, 1)
    ax = axes[0][0]
    for label, lag in lag_deg.items():
        ax.plot(amplitudes, lag, "o-", ms=4, label=f"measured lag, {label}")
    if fixed_deg is not None:
        ax.axhline(fixed_deg, color="k", ls="--", lw=1, label=f"fixed phaser lead {fixed_deg:.2f} deg")
    if variable is not None:
        ax.plot(variable[0], variable[1], "s:", color="C3", label="variable phaser lead")
    ax.set_xlabel(_text(xlabel, "xlabel"))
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
    band_hz = _pair(band_hz, "band_hz")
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


def save_png(fig: Any, path: Union[str, Path], dpi: int = 110) -> Path:
    """Write `fig` as PNG and release it."""
    if not hasattr(fig, "savefig"):
        raise TypeError(f"fig: expected a matplotlib Figure, got {type(fig).__name__}")
    d = positive(dpi, "dpi")
    if not 10 <= d <= 2400:
        raise ValueError(f"dpi: must lie in [10, 2400], got {d!r}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    return p


@dataclass(frozen=True)
class Section:
    """One part of an HTML report: a heading, paragraphs, tables and images (file names).

    Table cells are numbers (shown to 4 significant digits), strings (long file paths shortened,
    the whole path in the cell's tooltip) or :class:`Cell`.
    """

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[tuple[Sequence[str], Sequence[Sequence[Any]]]] = ()
    images: Sequence[str] = ()
    pre: Sequence[str] = field(default=())


@dataclass(frozen=True)
class Cell:
    """A table cell with a tooltip (`title`) and a style: ``kind="bad"`` marks it (red, bold)."""

    text: str
    title: Optional[str] = None
    kind: Optional[str] = None


_PATH_CELL = 40  # strings with a path longer than this show the file name only


def _short(text: str) -> str:
    """A long ``path [columns]`` string shortened to ``.../name [columns]``."""
    if len(text) <= _PATH_CELL or ("/" not in text and "\\" not in text):
        return text
    m = re.match(r"(\S*[/\\])([^/\\\s]+)(.*)", text)
    return f"\u2026/{m.group(2)}{m.group(3)}" if m else text


def _num(v: float) -> str:
    if np.isnan(v):
        return "\u2014"
    if np.isinf(v):
        return "\u221e" if v > 0 else "\u2212\u221e"
    return f"{v:.4g}"


def _cell(v: Any) -> str:
    if isinstance(v, Cell):
        attrs = "" if v.title is None else f" title='{html.escape(v.title)}'"
        if v.kind is not None:
            attrs += f" class='{html.escape(v.kind)}'"
        return f"<td{attrs}>{html.escape(v.text)}</td>"
    if isinstance(v, (bool, np.bool_)):
        return f"<td class='t'>{'yes' if v else 'no'}</td>"
    if isinstance(v, (float, np.floating)):
        return f"<td>{_num(float(v))}</td>"
    if isinstance(v, (int, np.integer)):
        return f"<td>{int(v)}</td>"
    text = str(v)
    short = _short(text)
    attrs = "" if short == text else f" title='{html.escape(text)}'"
    return f"<td class='t'{attrs}>{html.escape(short)}</td>"


def command_line(argv: Optional[Sequence[str]] = None) -> str:
    """The command as run, for a report's footer: ``shlex.join(["phaserkit", *argv])``
    (`argv` without the program name; ``sys.argv[1:]`` by default)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return shlex.join(["phaserkit", *(str(a) for a in args)])


_CSS = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}"
    ".tbl{max-width:100%;overflow-x:auto}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.85em;max-width:100%}"
    "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right;overflow-wrap:anywhere}"
    "td.t{text-align:left}th{background:#eee}tr:nth-child(even) td{background:#f7f7f7}"
    "td.bad{color:#b00;font-weight:bold;background:#fdd}"
    "img{max-width:100%;margin:0.5em 0}"
    "pre{background:#f6f6f6;padding:0.6em;white-space:pre-wrap;overflow-wrap:anywhere;font-size:0.85em}"
    "footer{margin-top:2em;border-top:1px solid #bbb;padding-top:0.5em;font-size:0.85em;color:#444}"
    "footer code{white-space:pre-wrap;overflow-wrap:anywhere}"
)


def write_html(path: Union[str, Path], title: str, sections: Sequence[Section], *,
               command: Union[None, str, Sequence[str]] = None) -> Path:
    """Write a plain HTML page of `sections` (images are linked by relative file name).

    The footer gives the command as run (`command`: a string, or the arguments after the
    program name; :func:`command_line` of ``sys.argv`` by default), the phaserkit version and
    the date.

    Examples
    --------
    >>> write_html("/tmp/r.html", "demo", [Section("s", ["text"])])   # doctest: +SKIP
    """
    _text(title, "title")
    sections = sequence_of(sections, Section, "sections", "report.Section")
    for k, sec in enumerate(sections):
        _text(sec.title, f"sections[{k}].title")
        for field_name in ("paragraphs", "pre", "images"):
            items = getattr(sec, field_name)
            if isinstance(items, (str, bytes)) or not hasattr(items, "__iter__"):
                raise TypeError(f"sections[{k}].{field_name}: expected a sequence of str, got {type(items).__name__}")
            for m, item in enumerate(items if hasattr(items, "__len__") else ()):  # never consume an iterator
                _text(item, f"sections[{k}].{field_name}[{m}]")
        if isinstance(sec.tables, (str, bytes)) or not hasattr(sec.tables, "__iter__"):
            raise TypeError(f"sections[{k}].tables: expected a sequence of (header, rows), got {type(sec.tables).__name__}")
        for m, table in enumerate(sec.tables if hasattr(sec.tables, "__len__") else ()):
            header, rows = _pair(table, f"sections[{k}].tables[{m}]", finite=False)
            for what, v in (("header", header), ("rows", rows)):
                if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
                    raise TypeError(f"sections[{k}].tables[{m}] {what}: expected a sequence, got {type(v).__name__}")
            for q, row in enumerate(rows if hasattr(rows, "__len__") else ()):
                if isinstance(row, (str, bytes)) or not hasattr(row, "__iter__"):
                    raise TypeError(f"sections[{k}].tables[{m}] rows[{q}]: expected a sequence of cells, got {type(row).__name__}")
    out = [
        "<!DOCTYPE html>",
        "<html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    for s in sections:
        out.append(f"<h2>{html.escape(s.title)}</h2>")
        for para in s.paragraphs:
            out.append(f"<p>{html.escape(para)}</p>")
        for block in s.pre:
            out.append(f"<pre>{html.escape(block)}</pre>")
        for header, rows in s.tables:
            out.append("<div class='tbl'><table><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
                       + "</tr>")
            for row in rows:
                out.append("<tr>" + "".join(_cell(v) for v in row) + "</tr>")
            out.append("</table></div>")
        for img in s.images:
            out.append(f"<img src='{html.escape(img)}' alt='{html.escape(img)}'>")
    if command is None:
        cmd = command_line()
    elif isinstance(command, str):
        cmd = command
    else:
        cmd = command_line(command)
    from . import __version__

    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    out.append(f"<footer>phaserkit {html.escape(__version__)} &middot; {html.escape(when)} &middot; "
               f"command: <code>{html.escape(cmd)}</code></footer>")
    out.append("</body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(out), encoding="utf-8")
    return p
