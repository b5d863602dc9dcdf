"""Figures and HTML reports for the demo and the CLI.

Every function here imports matplotlib inside its body (``import phaserkit`` never does), draws on
a fresh figure with the Agg backend, and leaves global matplotlib settings alone. The figure
builders return the figure; :func:`save_png` writes and closes it; :func:`write_html` assembles
sections of text, tables and images into one self-contained page (images referenced by their
file names beside it).
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from ._validate import positive, real, sequence_of

__all__ = [
    "Section",
    "loops_figure",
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


def loops_figure(
    panels: Sequence[tuple[str, Mapping[str, tuple[np.ndarray, np.ndarray]]]],
    *,
    xlabel: str = "input (r or u)",
    ylabel: str = "output y",
) -> Any:
    """Input-output loops, one panel per condition, several curves per panel.

    Parameters
    ----------
    panels : sequence of (title, {label: (x, y)})
        For example ``[("0.01 Hz", {"open loop": (u, y), "fixed phaser": (r, y)})]``.

    Examples
    --------
    >>> fig = loops_figure([("demo", {"line": (np.arange(3.0), np.arange(3.0))})])   # doctest: +SKIP
    """
    if panels is None or isinstance(panels, (str, bytes, Mapping)) or not hasattr(panels, "__len__"):
        raise TypeError(f"panels: expected a sequence of (title, {{label: (x, y)}}), got {type(panels).__name__}")
    panels = list(panels)
    for k, panel in enumerate(panels):
        title, curves = _pair(panel, f"panels[{k}]", finite=False)
        _text(title, f"panels[{k}][0]")
        for label, xy in _mapping(curves, f"panels[{k}][1]", "label -> (x, y)").items():
            _pair(xy, f"panels[{k}][1][{label!r}]", finite=False)
    _text(xlabel, "xlabel")
    _text(ylabel, "ylabel")
    n = max(len(panels), 1)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = _figure(rows, cols, (4.2 * cols, 3.6 * rows))
    for k, (title, curves) in enumerate(panels):
        ax = axes[k // cols][k % cols]
        for label, (x, y) in curves.items():
            ax.plot(x, y, lw=1.0, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for k in range(len(panels), rows * cols):
        axes[k // cols][k % cols].set_visible(False)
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
    ax.set_xlabel("amplitude (half peak-to-peak, input units)")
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
    """One part of an HTML report: a heading, paragraphs, tables and images (file names)."""

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[tuple[Sequence[str], Sequence[Sequence[Any]]]] = ()
    images: Sequence[str] = ()
    pre: Sequence[str] = field(default=())


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return html.escape(str(v))


def write_html(path: Union[str, Path], title: str, sections: Sequence[Section]) -> Path:
    """Write a plain HTML page of `sections` (images are linked by relative file name).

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
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;"
        "text-align:right}th{background:#eee}img{max-width:100%;margin:0.5em 0}"
        "pre{background:#f6f6f6;padding:0.6em;overflow-x:auto}</style>",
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
            out.append("<table><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
            for row in rows:
                out.append("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>")
            out.append("</table>")
        for img in s.images:
            out.append(f"<img src='{html.escape(img)}' alt='{html.escape(img)}'>")
    out.append("</body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(out), encoding="utf-8")
    return p
