"""Identification plots: Bode per amplitude, phase lag against amplitude.

matplotlib is imported inside each function, so importing this module (or phaserkit) never pulls
it in. Functions draw into axes they are given, or into a new pyplot figure from the reports' figure
helper (:func:`phaserkit.report.new_figure` with ``pyplot=True``), and return the axes; they never
change global defaults. Degrees appear here only, never in results.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from .report.figure import new_figure

__all__ = ["bode_set", "phase_lag"]

_RESPONSE_ATTRS = ("f_hz", "magnitude", "magnitude_db", "phase", "phase_std")
_LAG_ATTRS = ("amplitudes", "phi_deg", "phi_std_deg")


def _need(obj: Any, attrs: tuple, name: str, what: str) -> None:
    """TypeError naming `name` when `obj` lacks one of `attrs` (the fields read from it)."""
    missing = [a for a in attrs if not hasattr(obj, a)]
    if obj is None or isinstance(obj, (str, bytes)) or missing:
        raise TypeError(f"{name}: expected {what}, got {type(obj).__name__}")


def _responses(bs: Any) -> list:
    """The responses of a BodeSet or of a sequence of FrequencyResponse, checked."""
    if hasattr(bs, "responses"):
        responses = bs.responses
        name = "bs.responses"
    else:
        responses = bs
        name = "bs"
    if responses is None or isinstance(responses, (str, bytes)) or not hasattr(responses, "__iter__"):
        raise TypeError(
            f"bs: expected an identify.BodeSet or a sequence of identify.FrequencyResponse, got {type(bs).__name__}"
        )
    out = list(responses)
    if not out:
        raise ValueError(f"{name}: no responses to plot (empty)")
    for i, r in enumerate(out):
        _need(r, _RESPONSE_ATTRS, f"{name}[{i}]", "an identify.FrequencyResponse")
    return out


def bode_set(bs: Any, *, axes: Optional[Any] = None, db: bool = True, flat: Any = None) -> Any:
    """Magnitude and phase of every response of a `BodeSet`, one line per amplitude.

    Parameters
    ----------
    bs : identify.BodeSet or sequence of identify.FrequencyResponse
    axes : pair of matplotlib Axes, optional
        (magnitude, phase) axes to draw into; a new figure with two stacked axes otherwise.
    db : bool
        Magnitude in dB (default) or linear.
    flat : identify.PhaseLag, optional
        Shade each amplitude's flat (quasi-static) range and mark its lag on the phase axis.

    Returns
    -------
    (Axes, Axes)

    Examples
    --------
    >>> from phaserkit import plots
    >>> ax_mag, ax_ph = plots.bode_set(bs)            # doctest: +SKIP
    """
    responses = _responses(bs)
    if flat is not None:
        _need(flat, ("phi_deg", "f_lo_hz", "f_hi_hz", "__len__"), "flat", "an identify.PhaseLag or None")
    if not hasattr(bs, "amplitudes"):
        _need(responses[0], ("amplitude",), "bs[0]", "an identify.FrequencyResponse")
    amps = np.asarray(bs.amplitudes) if hasattr(bs, "amplitudes") else np.array([np.median(r.amplitude) for r in responses])
    if axes is None:
        _, grid = new_figure(2, 1, (6.4, 5.6), sharex=True, pyplot=True)
        axes = (grid[0][0], grid[1][0])
    ax_m, ax_p = axes
    for i, (a, r) in enumerate(zip(amps, responses)):
        order = np.argsort(r.f_hz)
        f = r.f_hz[order]
        mag = r.magnitude_db[order] if db else r.magnitude[order]
        (line,) = ax_m.semilogx(f, mag, "o-", ms=3, label=f"A = {a:.3g}")
        ph = np.degrees(np.unwrap(r.phase[order]))
        std = np.degrees(r.phase_std[order])
        ax_p.semilogx(f, ph, "o-", ms=3, color=line.get_color())
        if np.any(np.isfinite(std) & (std > 0)):
            ax_p.fill_between(f, ph - 2 * std, ph + 2 * std, color=line.get_color(), alpha=0.2, lw=0)
        if flat is not None and i < len(flat):
            ax_p.hlines(-flat.phi_deg[i], flat.f_lo_hz[i], flat.f_hi_hz[i], colors=line.get_color(), linestyles="--", lw=1)
    ax_m.set_ylabel("magnitude (dB)" if db else "magnitude")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (Hz)")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    if len(responses) <= 10:
        ax_m.legend(fontsize="small")
    return ax_m, ax_p


def phase_lag(lag: Any, *, ax: Optional[Any] = None, label: Optional[str] = None, band: bool = True, **line_kw: Any) -> Any:
    """Quasi-static lag phi (deg) against input amplitude, with a 2-sigma band.

    Parameters
    ----------
    lag : identify.PhaseLag
    ax : matplotlib Axes, optional
    label : str, optional
        Legend label.
    band : bool
        Draw the +-2 standard deviation band.
    **line_kw
        Passed to ``ax.plot``.

    Returns
    -------
    Axes

    Examples
    --------
    >>> from phaserkit import plots
    >>> ax = plots.phase_lag(identify.quasistatic_phase(bs))   # doctest: +SKIP
    """
    _need(lag, _LAG_ATTRS, "lag", "an identify.PhaseLag")
    if ax is None:
        _, grid = new_figure(1, 1, (6.4, 4.0), pyplot=True)
        ax = grid[0][0]
    kw: dict = {"marker": "o", "ms": 3}
    kw.update(line_kw)
    (line,) = ax.plot(lag.amplitudes, lag.phi_deg, label=label, **kw)
    if band:
        s = 2 * lag.phi_std_deg
        ax.fill_between(lag.amplitudes, lag.phi_deg - s, lag.phi_deg + s, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("input amplitude (half peak-to-peak)")
    ax.set_ylabel("phase lag phi (deg)")
    ax.grid(True, alpha=0.3)
    if label is not None:
        ax.legend(fontsize="small")
    return ax
