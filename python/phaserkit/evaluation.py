"""Evaluation of hysteresis reduction: the loop measures of recordings, and of a design on a preset plant.

What ``phaserkit evaluate`` computes (Section VII of Cruz-Hernandez & Hayward 2001):

* :func:`record_measures` / :func:`recordings_measures`: cut each recording into loops
  (:func:`phaserkit.measures.loops`, after an optional zero-phase low-pass of the whole record)
  and give M_l and M_a per loop, and P_C (eq. 22), the worst mean M_a over the steady loops
  (the start-up part-loop measures the excitation's onset and is left out).
* :func:`compare_on_plant`: simulate a preset plant (:mod:`phaserkit.plants`) open loop and with
  a phaser (tandem, or feedback with ``gain > 0`` towards the line through the open loop's tips)
  on a grid of amplitudes x frequencies (:mod:`phaserkit.closedloop`), and give the measures
  and P_C of each, marking the points where the loop oscillates.

Every result is a frozen dataclass whose ``to_dict()`` is the JSON ``phaserkit evaluate --json``
writes for it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence

import numpy as np

from ._validate import integer

__all__ = [
    "MeasuredLoop",
    "RecordMeasures",
    "RecordingsMeasures",
    "GridPoint",
    "GridRun",
    "PlantComparison",
    "lowpassed",
    "record_measures",
    "recordings_measures",
    "compare_on_plant",
]

# A variable design may be scheduled a little inside the amplitudes it is run at (phi(A) is
# identified at amplitudes estimated from loops, within a few per cent of the nominal ones); beyond
# this its table would be clamped far outside what was identified.
_SCHEDULE_SLACK = 0.05

_PRESETS = ("sma", "piezo")


# ---------------------------------------------------------------------------- recordings


@dataclass(frozen=True)
class MeasuredLoop:
    """The measures of one loop of a recording.

    Attributes
    ----------
    start_s, stop_s : float
        The loop's span, in seconds from the record's first sample.
    amplitude : float
        Half of the input's peak-to-peak over the loop.
    freq_hz : float
        1 / the loop's period.
    M_l : float
        Loop length (:meth:`phaserkit.measures.Loop.length`).
    M_a, M_a_mean : float
        Loop distance, the sum over ``n + 1`` points (eq. 21), and that sum / ``(n + 1)``.
    startup : bool
        The record's start-up part-loop (left out of P_C).
    """

    start_s: float
    stop_s: float
    amplitude: float
    freq_hz: float
    M_l: float
    M_a: float
    M_a_mean: float
    startup: bool

    def to_dict(self) -> dict[str, Any]:
        """The loop as plain JSON values."""
        return {"start_s": self.start_s, "stop_s": self.stop_s, "amplitude": self.amplitude,
                "freq_hz": self.freq_hz, "M_l": self.M_l, "M_a": self.M_a, "M_a_mean": self.M_a_mean,
                "startup": self.startup}


@dataclass(frozen=True)
class RecordMeasures:
    """The loop measures of one recording (:func:`record_measures`).

    Attributes
    ----------
    source : str
        The record's :attr:`~phaserkit.io.Record.source`.
    fs : float
        Its sample rate in Hz.
    columns : tuple of str
        The columns it was read from (for axis labels).
    loops : tuple of MeasuredLoop
        Every loop cut, the start-up part-loop included (marked).
    P_C : float or None
        The worst mean M_a over the steady loops; None when there is none.
    cut : tuple of phaserkit.measures.Loop
        The loops as cut (from the filtered signals with ``lowpass_hz``), for drawing.
    """

    source: str
    fs: float
    columns: tuple[str, ...]
    loops: tuple[MeasuredLoop, ...]
    P_C: Optional[float]
    cut: tuple[Any, ...] = field(repr=False)

    @property
    def steady(self) -> list[MeasuredLoop]:
        """The loops that count for P_C (all but the start-up part-loop)."""
        return [lp for lp in self.loops if not lp.startup]

    def to_dict(self) -> dict[str, Any]:
        """``{"source", "loops", "P_C"}``: one entry of ``"records"`` of ``phaserkit evaluate --json``."""
        return {"source": self.source, "loops": [lp.to_dict() for lp in self.loops], "P_C": self.P_C}


@dataclass(frozen=True)
class RecordingsMeasures:
    """The loop measures of several recordings (:func:`recordings_measures`).

    Attributes
    ----------
    records : tuple of RecordMeasures
        Each recording's, in the order given.
    """

    records: tuple[RecordMeasures, ...]

    @property
    def P_C(self) -> Optional[float]:
        """The worst mean M_a over the steady loops of every record; None when there is none."""
        from . import measures

        steady = [lp.M_a_mean for rec in self.records for lp in rec.steady]
        return measures.performance(steady) if steady else None

    def to_dict(self) -> dict[str, Any]:
        """``{"records", "P_C"}``: the ``"data"`` entry of ``phaserkit evaluate --json``."""
        return {"records": [r.to_dict() for r in self.records], "P_C": self.P_C}


def _record_arg(record: Any, name: str = "record") -> Any:
    from .io import Record

    if not isinstance(record, Record):
        raise TypeError(f"{name}: expected a phaserkit.io.Record, got {type(record).__name__}")
    return record


def lowpassed(record: Any, lowpass_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """u and y of a whole record through the same zero-phase low-pass.

    A 2nd-order Butterworth run forward and backward (:func:`scipy.signal.sosfiltfilt`), before
    any loop is cut: filtering each loop from rest would add the filter's start-up jump to every
    loop, and a one-way filter would shift y against u. The paper's remedy for noise in M_l.

    Parameters
    ----------
    record : phaserkit.io.Record
        The recording.
    lowpass_hz : float
        Corner frequency in Hz, in (0, fs/2).

    Returns
    -------
    u, y : ndarray

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import evaluation, io
    >>> t = np.arange(2000) / 1000
    >>> rec = io.Record(t, np.sin(2 * np.pi * t), np.sin(2 * np.pi * t) + 0.1 * np.sin(2 * np.pi * 300 * t), 1000.0, "x")
    >>> u, y = evaluation.lowpassed(rec, 20.0)
    >>> bool(np.max(np.abs(y - u)[100:-100]) < 0.002)
    True
    """
    from scipy.signal import butter, sosfiltfilt  # type: ignore[import-untyped]

    rec = _record_arg(record)
    if isinstance(lowpass_hz, bool) or not isinstance(lowpass_hz, numbers.Real):
        raise TypeError(f"lowpass_hz: expected a real number, got {type(lowpass_hz).__name__}")
    if not (math.isfinite(lowpass_hz) and 0 < lowpass_hz < rec.fs / 2):
        raise ValueError(f"lowpass_hz: must lie in (0, {rec.fs / 2:g}) Hz (below half the sample rate), got {lowpass_hz}")
    sos = butter(2, lowpass_hz, fs=rec.fs, output="sos")
    if len(rec) <= 3 * (2 * sos.shape[0] + 1):
        raise ValueError(f"{rec.source or 'record'}: too short ({len(rec)} samples) for lowpass_hz")
    return sosfiltfilt(sos, rec.u), sosfiltfilt(sos, rec.y)


def record_measures(
    record: Any, *, n: int = 100, lowpass_hz: Optional[float] = None, min_excursion: Optional[float] = None
) -> RecordMeasures:
    """Cut a recording into loops and measure each: M_l, M_a, and P_C over the steady loops.

    Parameters
    ----------
    record : phaserkit.io.Record
        The recording (for example of a closed-loop run).
    n : int
        Segments per path for M_a (:func:`phaserkit.measures.loop_distance`), >= 1.
    lowpass_hz : float, optional
        Filter u and y of the whole record with :func:`lowpassed` before cutting loops.
    min_excursion : float, optional
        Smallest input swing that counts as a reversal (default: 10 % of the input's range).

    Returns
    -------
    RecordMeasures

    Raises
    ------
    ValueError
        When no complete loop is found.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import evaluation, io
    >>> t = np.arange(4000) / 1000
    >>> u = np.sin(2 * np.pi * 2 * t)
    >>> res = evaluation.record_measures(io.Record(t, u, np.sin(2 * np.pi * 2 * t - 0.2), 1000.0, "x"))
    >>> len(res.loops), round(res.P_C, 3)
    (7, 0.25)
    """
    from . import measures

    rec = _record_arg(record)
    n = integer(n, "n", minimum=1)
    u, y = (rec.u, rec.y) if lowpass_hz is None else lowpassed(rec, lowpass_hz)
    lps = measures.loops(u, y, min_excursion=min_excursion)
    if not lps:
        raise ValueError(f"{rec.source or 'record'}: no complete loop found (see min_excursion)")
    rows = []
    for lp in lps:
        ma = lp.distance(n)
        rows.append(MeasuredLoop(start_s=lp.start / rec.fs, stop_s=lp.stop / rec.fs, amplitude=lp.amplitude,
                                 freq_hz=rec.fs / (lp.stop - lp.start), M_l=lp.length(), M_a=ma,
                                 M_a_mean=ma / (n + 1), startup=lp.startup))
    # P_C over the steady loops: the start-up part-loop measures the excitation's onset
    steady = [r.M_a_mean for r in rows if not r.startup]
    pc = measures.performance(steady) if steady else None
    return RecordMeasures(source=rec.source, fs=float(rec.fs), columns=tuple(rec.columns), loops=tuple(rows),
                          P_C=pc, cut=tuple(lps))


def recordings_measures(
    records: Iterable[Any], *, n: int = 100, lowpass_hz: Optional[float] = None,
    min_excursion: Optional[float] = None,
) -> RecordingsMeasures:
    """:func:`record_measures` of each recording, and P_C over all their steady loops.

    Parameters
    ----------
    records : iterable of phaserkit.io.Record
        One or more recordings; each is measured before the next is taken.
    n, lowpass_hz, min_excursion
        As in :func:`record_measures`.

    Returns
    -------
    RecordingsMeasures

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import evaluation, io
    >>> t = np.arange(4000) / 1000
    >>> u = np.sin(2 * np.pi * 2 * t)
    >>> recs = [io.Record(t, u, np.sin(2 * np.pi * 2 * t - lag), 1000.0, "x") for lag in (0.1, 0.2)]
    >>> res = evaluation.recordings_measures(recs)
    >>> [round(r.P_C, 3) for r in res.records], round(res.P_C, 3)
    ([0.126, 0.25], 0.25)
    """
    from .io import Record

    if isinstance(records, (str, bytes, Record)) or not hasattr(records, "__iter__"):
        raise TypeError(f"records: expected a sequence of phaserkit.io.Record, got {type(records).__name__}")
    got = [record_measures(_record_arg(r, f"records[{k}]"), n=n, lowpass_hz=lowpass_hz, min_excursion=min_excursion)
           for k, r in enumerate(records)]
    if not got:
        raise ValueError("records: at least one record is needed")
    return RecordingsMeasures(records=tuple(got))


# ---------------------------------------------------------------------------- a design on a preset plant


@dataclass(frozen=True)
class GridPoint:
    """The measures of one simulated loop of :func:`compare_on_plant`.

    Attributes
    ----------
    amplitude, freq_hz : float
        The sine's amplitude (about the middle of the plant's input range) and frequency.
    M_l, M_a, M_a_mean : float
        Loop length, loop distance (sum over ``n + 1`` points) and that sum / ``(n + 1)``.
    oscillating : bool or None
        For the compensated loop: whether it oscillates (M_l above
        :data:`phaserkit.closedloop.OSCILLATION_RATIO` times the open loop's, or not finite);
        M_a there does not measure hysteresis. None for the open loop.
    """

    amplitude: float
    freq_hz: float
    M_l: float
    M_a: float
    M_a_mean: float
    oscillating: Optional[bool] = None

    def to_dict(self) -> dict[str, Any]:
        """The point as plain JSON values (``oscillating`` only when it was judged)."""
        out: dict[str, Any] = {"amplitude": self.amplitude, "freq_hz": self.freq_hz, "M_l": self.M_l,
                               "M_a": self.M_a, "M_a_mean": self.M_a_mean}
        if self.oscillating is not None:
            out["oscillating"] = self.oscillating
        return out


@dataclass(frozen=True)
class GridRun:
    """One controller on the grid of :func:`compare_on_plant`.

    Attributes
    ----------
    points : tuple of GridPoint
        One per (amplitude, frequency), amplitudes outermost.
    P_C : float
        The worst ``M_a_mean`` over the points (eq. 22).
    oscillating_points : int or None
        How many points oscillate (compensated run only; None for the open loop).
    cases, traces : tuple
        The simulations (:class:`phaserkit.closedloop.Case`) and their signals
        (:class:`phaserkit.closedloop.Traces`), in the order of `points`, for drawing.
    """

    points: tuple[GridPoint, ...]
    P_C: float
    oscillating_points: Optional[int] = None
    cases: tuple[Any, ...] = field(default=(), repr=False)
    traces: tuple[Any, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"points", "P_C"}`` (and ``"oscillating_points"`` when judged)."""
        out: dict[str, Any] = {"points": [p.to_dict() for p in self.points], "P_C": self.P_C}
        if self.oscillating_points is not None:
            out["oscillating_points"] = self.oscillating_points
        return out


@dataclass(frozen=True)
class PlantComparison:
    """Open loop against compensated on a preset plant (:func:`compare_on_plant`).

    Attributes
    ----------
    plant : str
        The preset's name.
    design : str or None
        The label given for the design (``phaserkit evaluate`` gives its file name).
    gain : float
        Loop gain (0: tandem).
    open_loop, compensated : GridRun
        The plant alone and with the phaser, on the same grid.
    """

    plant: str
    design: Optional[str]
    gain: float
    open_loop: GridRun
    compensated: GridRun

    def to_dict(self) -> dict[str, Any]:
        """The ``"simulation"`` entry of ``phaserkit evaluate --json``."""
        return {"plant": self.plant, "design": self.design, "gain": self.gain,
                "open_loop": self.open_loop.to_dict(), "compensated": self.compensated.to_dict()}


def _reals(x: Any, name: str) -> list[float]:
    """A non-empty sequence of real numbers, as floats (their range is checked by the caller,
    so that NaN and infinity get the caller's message)."""
    if isinstance(x, (str, bytes)) or not hasattr(x, "__iter__"):
        raise TypeError(f"{name}: expected a sequence of numbers, got {type(x).__name__}")
    out = []
    for k, v in enumerate(x):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise TypeError(f"{name}[{k}]: expected a real number, got {type(v).__name__}")
        out.append(float(v))
    if not out:
        raise ValueError(f"{name}: at least one value is needed")
    return out


def _check_schedule(design: Any, amplitudes: Sequence[float], plant: str) -> None:
    """Refuse a variable design whose scheduling range does not cover the simulated amplitudes
    (a design made for another plant, or in other units, would run clamped at one end)."""
    amps = getattr(design, "amplitudes", None)
    if amps is None or len(amps) < 2:
        return  # a fixed phaser is not scheduled
    lo, hi = float(amps[0]), float(amps[-1])
    want_lo, want_hi = min(amplitudes), max(amplitudes)
    if want_lo < lo * (1 - _SCHEDULE_SLACK) or want_hi > hi * (1 + _SCHEDULE_SLACK):
        want = f"{want_lo:.4g}" if want_lo == want_hi else f"{want_lo:.4g}-{want_hi:.4g}"
        raise ValueError(
            f"design: scheduled on amplitudes {lo:.4g}-{hi:.4g}, which do not cover the amplitudes {want} "
            f"of the {plant} plant (a design for another plant or other units?); design it from phi(A) "
            "identified on this plant"
        )


def _check_sine_grid(freqs_hz: Sequence[float], periods: int, fs: float, plant: str) -> None:
    """The frequencies and periods against the plant's sample rate, before any simulation (the
    limits of :func:`phaserkit.closedloop.sine`)."""
    from . import closedloop as cl

    for f in freqs_hz:
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"freqs_hz: must be > 0 and finite, got {f!r}")
        per = fs / f
        if per <= cl.MAX_SINE_SAMPLES and round(per) < 8:
            raise ValueError(f"freqs_hz: {f!r} Hz leaves {per:.3g} samples per period on the {plant} plant "
                             f"({fs:g} Hz); at most {fs / 8:g} Hz")
        if per > cl.MAX_SINE_SAMPLES:
            raise ValueError(f"freqs_hz: {f!r} Hz is {per:.4g} samples per period on the {plant} plant "
                             f"({fs:g} Hz); at most {cl.MAX_SINE_SAMPLES} are simulated")
    per = round(fs / min(freqs_hz))
    if periods * per > cl.MAX_SINE_SAMPLES:
        raise ValueError(f"periods: {periods} periods at {min(freqs_hz):g} Hz need {periods * per:.4g} "
                         f"samples on the {plant} plant; at most {cl.MAX_SINE_SAMPLES} are simulated")


def compare_on_plant(
    plant: str,
    design: Any,
    amplitudes: Sequence[float],
    freqs_hz: Sequence[float],
    *,
    gain: float = 0.0,
    integral_hz: Optional[float] = None,
    rolloff_hz: Optional[float] = None,
    placement: str = "outside",
    periods: int = 4,
    n: int = 100,
    design_name: Optional[str] = None,
) -> PlantComparison:
    """Simulate a preset plant open loop and with a phaser on a grid of amplitudes x frequencies.

    Each point drives the plant with a sine of the amplitude about the middle of its input range
    (:class:`phaserkit.closedloop.Case`) and measures the last period. With ``gain == 0`` the
    phaser runs in tandem (before the plant); with ``gain > 0`` in feedback towards the line
    through the tips of the open loop at the largest amplitude and lowest frequency
    (:func:`phaserkit.closedloop.target_line`), with an optional loop filter
    (:func:`phaserkit.closedloop.pi_filter`). A compensated point whose loop length exceeds
    :data:`phaserkit.closedloop.OSCILLATION_RATIO` times the open loop's is marked oscillating:
    there M_a shrinks to nothing while the loop is unstable.

    Parameters
    ----------
    plant : {"sma", "piezo"}
        The preset (:mod:`phaserkit.plants`).
    design : phaser design
        From :mod:`phaserkit.design` (or :func:`phaserkit.design.from_json`); a variable design
        must be scheduled over the amplitudes (within 5 %).
    amplitudes : sequence of float
        Amplitudes (half peak-to-peak, input units), each in (0, half the input range].
    freqs_hz : sequence of float
        Frequencies in Hz, at least 8 samples per period at the plant's rate.
    gain : float
        Loop gain, finite and >= 0 (0: tandem).
    integral_hz, rolloff_hz : float, optional
        Loop filter corners (feedback only), below the plant's Nyquist frequency.
    placement : {"outside", "inside"}
        Loop correction after the phaser (outside) or before it.
    periods : int
        Periods simulated per point, >= 2.
    n : int
        Segments per path for M_a, >= 1.
    design_name : str, optional
        A label for the design in the result (``phaserkit evaluate`` gives the file name).

    Returns
    -------
    PlantComparison

    Examples
    --------
    >>> from phaserkit import design, evaluation
    >>> ph = design.lead_phaser(38.0, (0.01, 0.1))
    >>> res = evaluation.compare_on_plant("sma", ph, [0.8], [0.02], periods=2)
    >>> res.compensated.P_C < 0.2 * res.open_loop.P_C
    True
    """
    from . import closedloop as cl
    from . import plants

    if not isinstance(plant, str) or plant not in _PRESETS:
        raise ValueError(f"plant: expected one of {', '.join(map(repr, _PRESETS))}, got {plant!r}")
    if not callable(getattr(design, "stream", None)):
        raise TypeError(f"design: expected a phaser design (from phaserkit.design), got {type(design).__name__}")
    if isinstance(gain, bool) or not isinstance(gain, numbers.Real):
        raise TypeError(f"gain: expected a real number, got {type(gain).__name__}")
    if not (math.isfinite(gain) and gain >= 0):
        raise ValueError(f"gain: must be finite and >= 0 (0: tandem), got {gain}")
    periods = integer(periods, "periods")
    if periods < 2:
        raise ValueError(f"periods: must be >= 2, got {periods}")
    n = integer(n, "n", minimum=1)
    if placement not in ("outside", "inside"):
        raise ValueError(f"placement: expected 'outside' or 'inside', got {placement!r}")
    amps = _reals(amplitudes, "amplitudes")
    freqs = _reals(freqs_hz, "freqs_hz")
    p = getattr(plants, plant)()
    lo, hi = p.input_range
    bias = 0.5 * (lo + hi)
    for a in amps:
        if not 0 < a <= 0.5 * (hi - lo):
            raise ValueError(f"amplitudes: {a} is outside (0, {0.5 * (hi - lo)}] for the {plant} plant")
    _check_schedule(design, amps, plant)
    _check_sine_grid(freqs, periods, p.fs, plant)
    for name, v in (("integral_hz", integral_hz), ("rolloff_hz", rolloff_hz)):
        # pi_filter's corners: positive and below the plant's Nyquist frequency (the integral
        # corner above it would give NaN sections); pi_filter checks the rest
        if isinstance(v, numbers.Real) and math.isfinite(v) and v >= p.fs / 2:
            raise ValueError(f"{name}: must be below the {plant} plant's Nyquist frequency {p.fs / 2:g} Hz, got {v!r}")
    try:
        ph = design.stream(p.fs)
    except ValueError as exc:
        # the design's band must fit under the plant's Nyquist frequency: a property of the design
        why = str(exc).split(": ", 1)[-1].replace("fs/2 = ", "")
        raise ValueError(f"design: cannot run on the {plant} plant ({p.fs:g} Hz): {why}") from None
    ctl_open = cl.Controller(bias=bias)
    if gain > 0:
        # the target line through the tips of the open loop at the largest amplitude
        a_max, f_min = max(amps), min(freqs)
        tr = cl.run_cases([cl.Case(p, ctl_open, a_max, f_min, periods=2)], workers=1, progress=False)[0]
        y_bias, g = cl.target_line(tr)
        lf = None
        if integral_hz is not None or rolloff_hz is not None:
            lf = cl.pi_filter(p.fs, integral_hz, rolloff_hz)
        ctl = cl.Controller(phaser=ph, gain=gain, bias=bias, y_bias=y_bias, model_gain=g, u_limits=(lo, hi),
                            loop_filter=lf, placement=placement)
    else:
        ctl = cl.Controller(phaser=ph, bias=bias, u_limits=(lo, hi))
    runs = []
    for c in (ctl_open, ctl):
        cases = [cl.Case(p, c, float(a), float(f), periods=periods, n=n) for a in amps for f in freqs]
        got = cl.run_cases(cases, workers=1, progress=False)
        pts = []
        for cs, t in zip(cases, got):
            m = t.measures
            assert m is not None  # a sine of whole periods always closes a loop
            pts.append(GridPoint(amplitude=cs.amplitude, freq_hz=cs.freq_hz, M_l=m.M_l, M_a=m.M_a,
                                 M_a_mean=m.M_a_mean))
        runs.append((pts, cases, got))
    (o_pts, o_cases, o_got), (c_pts, c_cases, c_got) = runs
    # a loop gain that makes the loop oscillate shrinks M_a to nothing while M_l explodes: mark it
    # (the demo's test, closedloop.OSCILLATION_RATIO), rather than report a huge reduction
    marked = [GridPoint(c.amplitude, c.freq_hz, c.M_l, c.M_a, c.M_a_mean,
                        oscillating=bool(not math.isfinite(c.M_l) or c.M_l > cl.OSCILLATION_RATIO * o.M_l))
              for o, c in zip(o_pts, c_pts)]
    open_run = GridRun(points=tuple(o_pts), P_C=float(max(q.M_a_mean for q in o_pts)),
                       cases=tuple(o_cases), traces=tuple(o_got))
    comp_run = GridRun(points=tuple(marked), P_C=float(max(q.M_a_mean for q in marked)),
                       oscillating_points=sum(bool(q.oscillating) for q in marked),
                       cases=tuple(c_cases), traces=tuple(c_got))
    return PlantComparison(plant=plant, design=design_name, gain=gain, open_loop=open_run, compensated=comp_run)
