"""Tandem and feedback simulation of a phaser with a plant (the paper's Figs. 7 and 9).

Three connections, all taking a reference ``r`` in the plant's *input* units so that the loop
``(r, y)`` can be compared with the open-loop loop ``(u, y)`` on the same axes:

* open loop: ``u = r``;
* tandem (Fig. 7): ``u = bias + phaser(r - bias)``; the phaser's lead cancels the hysteretic lag
  between ``u`` and ``y``, so ``r`` and ``y`` come out in phase;
* feedback (Fig. 9): a loop gain closes around the phaser and the plant. With
  ``y*[n] = y_bias + model_gain * (r[n] - bias)``, the hysteresis-free target (a line), and the
  error ``e[n] = y*[n-1] - y[n-1]`` (the measurement, one sample old, against the target of the
  same instant), ``c = gain * loop_filter(e)`` (``loop_filter`` is optional: identity, or a
  streaming filter such as :func:`pi_filter`), and then either

  - ``placement="inside"``:  ``u = bias + phaser((r - bias) + c)``   (the phaser in the loop), or
  - ``placement="outside"``: ``u = bias + phaser(r - bias) + c``     (the phaser as feedforward,
    the loop gain around the plant alone).

Why these structures. Hysteresis seen as a lag phi(A) makes the path from the phaser's input to
``y`` in phase once the phaser adds phi; the feedforward ``r - bias`` then already brings ``y``
in phase with ``r`` (``gain = 0`` is exactly the tandem connection), and the loop only has to
remove what a phase shift cannot: the difference in *shape* of the ascending and descending
branches (saturation, dead-band, the branch curvature), pulling ``y`` onto the line ``y*``. With
the phaser inside the loop the loop transfer is ``K C L_pa P`` and the phaser also cancels the
lag within the loop; but a causal phaser's gain keeps rising above its band (Bode's gain-phase
relation), which caps the loop gain. Outside, the loop is ``K C P`` and can take a higher gain.
In both, the phaser's input stays on the scale of the plant input (``r - bias`` plus a small
correction), which is what a *variable* phaser's amplitude schedule is indexed by. ``bias``
(the operating point, the middle of the input range) is kept out of the phaser because a
band-limited phaser's DC gain is not one. The one-sample measurement delay breaks the algebraic
loop (the plant's output depends on its present input), as in a digital controller that reads
the sensor before it writes the actuator. Pass ``feedforward=False`` for plain error feedback
(no ``r - bias`` term).

Every simulation works on copies of the plant and phaser (reset first by default), so the
caller's objects are untouched, and accepts any phaser with a streaming ``process`` (fixed,
variable, Hilbert, PD) or a design object with ``.stream(fs)``. A phaser that delays its input
(a FIR-Hilbert phaser, attribute ``delay``) is compensated as in the paper (Section VI-A): the
reference is delayed by as much where it is compared with ``y``.

The feedback loop runs natively (rust/core/src/closedloop.rs, the GIL released) when the plant,
the phaser and the loop filter are phaserkit's own processors (:class:`~phaserkit.Plant`,
:class:`~phaserkit.Preisach`, the classes of :mod:`phaserkit.filters`); any other object makes it
run one Python iteration per sample, the reference implementation, with the same numbers.
``PHASERKIT_LOOP=python`` in the environment forces the Python loop (for comparisons).

Example
-------
>>> from phaserkit import closedloop, design, plants           # doctest: +SKIP
>>> p = plants.sma()                                           # doctest: +SKIP
>>> ph = design.lead_phaser(38.0, (0.01, 0.1)).stream(p.fs)    # doctest: +SKIP
>>> r = closedloop.sine(0.8, 0.01, p.fs, periods=3)            # doctest: +SKIP
>>> closedloop.open_loop(p, r).measures.M_a_mean               # doctest: +SKIP
>>> closedloop.tandem(p, ph, r).measures.M_a_mean              # doctest: +SKIP
>>> closedloop.feedback(p, ph, r, 2.0, placement="outside",
...                     loop_filter=closedloop.pi_filter(p.fs, 0.3, 0.5)).measures   # doctest: +SKIP
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field, replace
from typing import Any, Optional, Sequence

import numpy as np

from . import _native
from . import measures as _measures
from ._validate import as_1d, integer, positive, real, sequence_of

__all__ = [
    "Controller",
    "LoopMeasures",
    "Traces",
    "GridResult",
    "sine",
    "open_loop",
    "tandem",
    "feedback",
    "simulate",
    "evaluate",
    "grid",
    "Case",
    "run_cases",
    "pi_filter",
    "target_line",
    "InverseFeedforward",
    "ReferenceCase",
    "run_references",
]


@dataclass(frozen=True)
class LoopMeasures:
    """Measures of one loop (see :mod:`phaserkit.measures`).

    ``M_a`` is the sum of eq. (21) over ``n + 1`` points and ``M_a_mean`` that sum over ``n + 1``
    (the scale of the paper's tables).
    """

    M_l: float
    M_a: float
    M_a_mean: float
    n: int


@dataclass(frozen=True)
class Traces:
    """Signals of one simulation.

    Attributes
    ----------
    t : ndarray
        Time in seconds.
    r, u, y : ndarray
        Reference (in plant-input units), plant input, plant output.
    v : ndarray
        Phaser input (equal to ``r - bias`` in tandem, ``u`` in open loop).
    structure : str
        ``"open"``, ``"tandem"`` or ``"feedback"``.
    loop : slice
        Samples of the last complete loop of ``r`` (where :attr:`measures` are taken).
    measures : LoopMeasures or None
        M_l and M_a of ``(r, y)`` over :attr:`loop`; None when no complete loop was found.
    delay : int
        Samples by which the phaser delays the reference (0 but for FIR-Hilbert phasers); the
        loop is measured against ``r`` delayed by as much.
    """

    t: np.ndarray
    r: np.ndarray
    u: np.ndarray
    y: np.ndarray
    v: np.ndarray
    fs: float
    structure: str
    loop: Optional[slice]
    measures: Optional[LoopMeasures]
    delay: int = 0

    def loop_ry(self) -> tuple[np.ndarray, np.ndarray]:
        """The last complete loop as ``(r, y)`` arrays (empty when there is none).

        With a phaser that delays (:attr:`delay` samples, a FIR-Hilbert phaser), ``r`` is the
        reference delayed by as much, as the measures were taken.
        """
        if self.loop is None:
            return np.empty(0), np.empty(0)
        return _delayed(self.r, self.delay)[self.loop], self.y[self.loop]


@dataclass(frozen=True)
class Controller:
    """How a plant is driven: open loop, tandem phaser, or phaser with a loop gain.

    Parameters
    ----------
    phaser : object, optional
        Anything with ``process(x, out=None)``, or a design with ``.stream(fs)``. None means an
        identity (the open loop when ``gain == 0``, plain proportional feedback otherwise).
    gain : float, default 0.0
        Loop gain K (0 gives the tandem connection, Fig. 7).
    bias : float, default 0.0
        Operating point of the plant input, kept out of the phaser.
    y_bias, model_gain : float
        Target line ``y* = y_bias + model_gain * (r - bias)`` the feedback pulls towards.
    feedforward : bool, default True
        Include ``r - bias`` in the phaser input (see the module notes).
    u_limits : (float, float), optional
        Control authority: the plant input is clipped to this range.
    loop_filter : object, optional
        A streaming filter applied to the error before the gain (for example :func:`pi_filter`:
        integral action and a roll-off); None is the paper's pure loop gain.
    placement : {"inside", "outside"}
        Whether the loop correction enters before the phaser or after it (module notes).
    """

    phaser: Any = None
    gain: float = 0.0
    bias: float = 0.0
    y_bias: float = 0.0
    model_gain: float = 1.0
    feedforward: bool = True
    u_limits: Optional[tuple[float, float]] = None
    loop_filter: Any = None
    placement: str = "inside"

    def __post_init__(self) -> None:
        for name in ("gain", "bias", "y_bias", "model_gain"):
            v = real(getattr(self, name), name)
            if v != 0 and abs(v) < _TINY:
                # subnormal: zero, as the native loop's arithmetic reads it (docs/contracts.md)
                object.__setattr__(self, name, v * 0.0)
        if self.gain < 0:
            raise ValueError(f"gain: must be >= 0, got {self.gain!r}")
        if self.u_limits is not None:
            if isinstance(self.u_limits, (str, bytes)) or not hasattr(self.u_limits, "__len__"):
                raise TypeError(f"u_limits: expected (lo, hi), got {type(self.u_limits).__name__}")
            if len(self.u_limits) != 2:
                raise ValueError(f"u_limits: expected (lo, hi), got {len(self.u_limits)} values")
            lo, hi = (real(v, "u_limits") for v in self.u_limits)
            if not lo < hi:
                raise ValueError(f"u_limits: expected (lo, hi) with lo < hi, got {self.u_limits!r}")
            if _normal_or_zero(lo) != lo or _normal_or_zero(hi) != hi:
                if not _normal_or_zero(lo) < _normal_or_zero(hi):
                    raise ValueError(f"u_limits: expected (lo, hi) with lo < hi, got {self.u_limits!r} "
                                     "(subnormal limits count as 0)")
                object.__setattr__(self, "u_limits", (_normal_or_zero(lo), _normal_or_zero(hi)))
        if self.phaser is not None and not (hasattr(self.phaser, "process") or hasattr(self.phaser, "stream")):
            raise TypeError(
                f"phaser: expected an object with process(x, out=None) or stream(fs), got {type(self.phaser).__name__}"
            )
        if self.placement not in ("inside", "outside"):
            raise ValueError(f"placement: expected 'inside' or 'outside', got {self.placement!r}")
        if self.loop_filter is not None and not hasattr(self.loop_filter, "process"):
            raise TypeError(
                f"loop_filter: expected an object with process(x, out=None), got {type(self.loop_filter).__name__}"
            )
        if not self.feedforward and self.gain == 0:
            raise ValueError("feedforward=False needs gain > 0 (otherwise the plant gets no input)")

    @property
    def structure(self) -> str:
        if self.gain > 0:
            return "feedback"
        return "tandem" if self.phaser is not None else "open"


# The smallest normal float. The native loop runs under flush-to-zero and denormals-are-zero
# (x86-64, rust/core/src/denormal.rs): a subnormal operand or result is zero there. The Controller's
# parameters and the loop's signals are taken the same way, and the Python loop flushes its own
# arithmetic alike, so that both loops give the same numbers bitwise (not on a portable build,
# where the native loop computes with subnormals as they are).
_TINY = 0.0 if _native.PORTABLE else 2.2250738585072014e-308


def _normal_or_zero(v: float) -> float:
    """`v`, or a zero of its sign when it is subnormal (as flush-to-zero leaves it)."""
    return v * 0.0 if -_TINY < v < _TINY else v


def _flushed(x: np.ndarray) -> np.ndarray:
    """`x` with subnormal values set to zeros of their sign (a copy only when there are any)."""
    small = np.abs(x) < _TINY
    return np.where(small, x * 0.0, x) if small.any() else x


# A sine longer than this (10^8 samples, 800 MB per signal) is refused rather than allocated.
MAX_SINE_SAMPLES = 100_000_000

#: A compensated loop whose length M_l exceeds this times the open loop's at the same condition is
#: oscillating (or diverging): its M_a no longer measures hysteresis, however small it is. The demo
#: refuses such a loop gain; ``phaserkit evaluate`` marks such points.
OSCILLATION_RATIO = 1.2


def sine(
    amplitude: float, freq_hz: float, fs: float, *, periods: int = 3, offset: float = 0.0, start: str = "offset"
) -> np.ndarray:
    """A test input ``offset - amplitude * cos(...)`` ending with `periods` whole min-to-min periods.

    ``start="offset"`` (default) begins at the offset going down and reaches the first minimum a
    quarter period later: no step at the first sample, so filters with slow poles (a phaser's
    low band edge) start without a transient. ``start="min"`` begins at the minimum. Either way
    the record ends at a minimum, so its last ``round(fs / freq_hz) + 1`` samples are one loop
    from the input minimum up and back, matching a Preisach operator's default (negatively
    saturated) state and the convention of :func:`phaserkit.measures.loop_distance`.

    Examples
    --------
    >>> r = sine(1.0, 1.0, 100.0, periods=2)
    >>> r.shape, abs(float(r[0])) < 1e-12, float(r[25]), float(r[-101]), float(r[-1])
    ((226,), True, -1.0, -1.0, -1.0)
    """
    a = positive(amplitude, "amplitude")
    f = positive(freq_hz, "freq_hz")
    rate = positive(fs, "fs")
    p = integer(periods, "periods", minimum=1)
    if start not in ("offset", "min"):
        raise ValueError(f"start: expected 'offset' or 'min', got {start!r}")
    per = _period_samples(rate, f)
    if per < 8:
        raise ValueError(f"freq_hz: {f} Hz leaves {per} samples per period at fs={rate}; at least 8 are needed")
    if p * per > MAX_SINE_SAMPLES:
        raise ValueError(
            f"freq_hz: {f} Hz at fs={rate} needs {p * per} samples for {p} periods; at most "
            f"{MAX_SINE_SAMPLES} are simulated (raise the frequency or lower fs)"
        )
    lead = per / 4.0 if start == "offset" else 0.0
    k = np.arange(p * per + int(round(lead)) + 1, dtype=np.float64) - round(lead)
    return real(offset, "offset") - a * np.cos(2.0 * np.pi * k / per)


def _period_samples(rate: float, f: float) -> int:
    """round(rate / f), refusing a period longer than MAX_SINE_SAMPLES before converting."""
    ratio = rate / f
    if not ratio <= MAX_SINE_SAMPLES:  # also inf
        raise ValueError(
            f"freq_hz: {f} Hz at fs={rate} is {ratio:.4g} samples per period; at most {MAX_SINE_SAMPLES} are simulated"
        )
    return int(round(ratio))


def _fresh(obj: Any, name: str, reset: bool) -> tuple[Any, Any]:
    """A private copy of `obj` to simulate with, and a function undoing any use of the original.

    Copies when the object can be copied; otherwise borrows it, saving its state with
    ``state()`` and restoring it with ``set_state()`` after the run, so the caller's object ends
    as it began either way.
    """
    try:
        c = copy.deepcopy(obj)
    except Exception as exc:
        if not (hasattr(obj, "state") and hasattr(obj, "set_state")):
            raise TypeError(f"{name}: cannot be copied for simulation ({exc}) and has no state()/set_state()") from None
        saved = obj.state()
        if reset and hasattr(obj, "reset"):
            obj.reset()
        return obj, lambda: obj.set_state(saved)
    if reset and hasattr(c, "reset"):
        c.reset()
    return c, lambda: None


def _noop() -> None:
    pass


def _streaming(phaser: Any, fs: float) -> Any:
    if phaser is None or hasattr(phaser, "process"):
        return phaser
    return phaser.stream(fs)


def _plant_fs(plant: Any, fs: Optional[float]) -> float:
    if fs is not None:
        return positive(fs, "fs")
    rate = getattr(plant, "fs", None)
    if rate is None:
        raise ValueError("fs: the plant has no 'fs' attribute, pass fs= explicitly")
    return float(rate)


def _check_plant(plant: Any, name: str = "plant") -> None:
    if not hasattr(plant, "process"):
        raise TypeError(f"{name}: expected an object with process(u, out=None), got {type(plant).__name__}")


def _segments(n: Any) -> int:
    """Segments per path for M_a: an integer in [1, measures.MAX_SEGMENTS]."""
    nn = integer(n, "n", minimum=1)
    if nn > _measures.MAX_SEGMENTS:
        raise ValueError(f"n: must lie in [1, {_measures.MAX_SEGMENTS}] (segments per path for M_a), got {nn}")
    return nn


def _check_controller(controller: Any, name: str = "controller") -> None:
    if not isinstance(controller, Controller):
        raise TypeError(f"{name}: expected a closedloop.Controller, got {type(controller).__name__}")


def _last_loop(
    r: np.ndarray, y: np.ndarray, n: int, period: Optional[int], delay: int = 0
) -> tuple[Optional[slice], Optional[LoopMeasures]]:
    if period is not None:
        if period + 1 + delay > r.shape[0]:
            raise ValueError(f"period: {period} samples is longer than the record ({r.shape[0]} samples)")
        # the reference's last period ends `delay` samples before the record does
        sl = slice(r.shape[0] - period - 1, r.shape[0])
        # Cut by the one loop cutter, like every recording: the last min-to-min period is one
        # loop from end to end (measures.loops' short-record rule) and its samples are measured;
        # a reference that is not min-to-min there is measured over the period as given.
        got = _measures.loops(r[sl], y[sl], median=1)
        if len(got) == 1 and got[0].start == 0 and got[0].stop == period:
            lu, ly = got[0].u, got[0].y
        else:
            lu, ly = r[sl], y[sl]
    else:
        got = _measures.loops(r, y, median=1)
        if not got:
            return None, None
        sl = slice(got[-1].start, got[-1].stop + 1)
        lu, ly = got[-1].u, got[-1].y
        try:
            total = _measures.loop_distance(lu, ly, n)
        except ValueError:
            # the cutter's last piece of a reference that is not periodic (a random one, say) need
            # not run from an extremum to the other and back: no complete loop to measure
            # (measures.tracking measures such references)
            return None, None
        return sl, LoopMeasures(M_l=_measures.loop_length(lu, ly), M_a=total, M_a_mean=total / (n + 1), n=n)
    total = _measures.loop_distance(lu, ly, n)
    return sl, LoopMeasures(M_l=_measures.loop_length(lu, ly), M_a=total, M_a_mean=total / (n + 1), n=n)


def simulate(
    plant: Any,
    controller: Controller,
    r: Any,
    *,
    fs: Optional[float] = None,
    reset: bool = True,
    n: int = 100,
    period: Optional[int] = None,
    delay: Optional[int] = None,
    measure: bool = True,
) -> Traces:
    """Drive `plant` from reference `r` through `controller` and measure the last loop.

    Parameters
    ----------
    plant : Plant or any object with ``process(u, out=None)`` (and ``fs``)
    controller : Controller
    r : array_like
        Reference in plant-input units (for example from :func:`sine`).
    fs : float, optional
        Sample rate; default ``plant.fs``.
    reset : bool, default True
        Reset the copies of the plant and phaser before the run.
    n : int, default 100
        Segments per path for M_a.
    period : int, optional
        Samples per period of `r`: the measures are taken on the last ``period + 1`` samples
        (as made by :func:`sine`). Default: the last complete loop found by
        :func:`phaserkit.measures.loops`.
    delay : int, optional
        Samples by which the phaser delays its input; default the phaser's ``delay`` attribute
        (a FIR-Hilbert phaser's (L - 1) / 2), else 0. As in the paper (Section VI-A) the delay is
        compensated by delaying the reference: the loop is measured as ``(r[n - D], y[n])`` and
        the feedback's target uses the delayed reference. A record made for this should run D
        samples past its last period (:func:`evaluate` and :func:`run_cases` do).
    measure : bool, default True
        Find and measure the last loop. False skips it (``loop`` and ``measures`` None): for a
        reference without loops to find, such as a random one, which
        :func:`phaserkit.measures.tracking` measures instead (:func:`run_references`).

    Returns
    -------
    Traces

    Examples
    --------
    >>> from phaserkit import plants                               # doctest: +SKIP
    >>> p = plants.sma()                                           # doctest: +SKIP
    >>> tr = simulate(p, Controller(), sine(0.3, 0.05, p.fs, offset=0.5))  # doctest: +SKIP
    >>> tr.measures.M_a > 0                                        # doctest: +SKIP
    True
    """
    _check_plant(plant)
    _check_controller(controller)
    if not isinstance(measure, (bool, np.bool_)):
        raise TypeError(f"measure: expected a bool, got {type(measure).__name__}")
    rate = _plant_fs(plant, fs)
    ref = as_1d(r, "r", min_len=2)
    nn = _segments(n)
    c = controller
    lo, hi = c.u_limits if c.u_limits is not None else (-np.inf, np.inf)
    pl, restore_plant = _fresh(plant, "plant", reset)
    restore_phaser = restore_filter = _noop
    try:
        ph = _streaming(controller.phaser, rate)
        if ph is not None:
            ph, restore_phaser = _fresh(ph, "phaser", reset)
        d = _phaser_delay(ph) if delay is None else integer(delay, "delay", minimum=0)
        if d >= ref.shape[0]:
            raise ValueError(f"delay: {d} samples is not shorter than the record ({ref.shape[0]} samples)")
        if c.gain == 0:
            v = ref - c.bias
            shifted = np.array(ph.process(v), dtype=np.float64) if ph is not None else v.copy()
            u = np.clip(c.bias + shifted, lo, hi)
            y = np.array(pl.process(u), dtype=np.float64)
        else:
            lf = None
            if c.loop_filter is not None:
                lf, restore_filter = _fresh(c.loop_filter, "loop_filter", reset)
            try:
                u, y, v = _feedback_loop(pl, ph, lf, ref, c, lo, hi, d)
            finally:
                restore_filter()
    finally:
        restore_phaser()
        restore_plant()
    if not np.all(np.isfinite(y)):
        raise ValueError(f"gain: the loop diverged with gain={c.gain} (output not finite); lower the gain")
    t = np.arange(ref.shape[0]) / rate
    per = None if period is None else integer(period, "period", minimum=2)
    loop, meas = _last_loop(_delayed(ref, d), y, nn, per, d) if measure else (None, None)
    return Traces(t=t, r=ref.copy(), u=u, y=y, v=v, fs=rate, structure=c.structure, loop=loop, measures=meas,
                  delay=d)


def _delayed(x: np.ndarray, d: int) -> np.ndarray:
    """x[n - d], holding the first sample before the record starts."""
    if d <= 0:
        return x
    return np.concatenate([np.full(d, x[0]), x[:-d]])


def _phaser_delay(ph: Any) -> int:
    d = getattr(ph, "delay", 0) if ph is not None else 0
    try:
        return max(int(d), 0)
    except (TypeError, ValueError):
        return 0


def _feedback_loop(
    pl: Any, ph: Any, lf: Any, ref: np.ndarray, c: Controller, lo: float, hi: float, delay: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop of the module notes over the whole reference: natively when the plant, phaser
    and loop filter are phaserkit's own processors, else one Python iteration per sample.

    The plant output depends on the present input, so the loop cannot be vectorised without
    solving an algebraic loop; a sample of measurement delay breaks it, as in a digital
    controller. Both paths do the same arithmetic in the same order (the same numbers bitwise);
    a loop that runs away (``|y|`` past a million times the target's scale, or a processor's
    input out of its range) stops there, NaN from that sample on, reported by the caller.
    """
    target = _flushed(float(c.y_bias) + float(c.model_gain) * (_delayed(ref, delay) - float(c.bias)))
    ref = _flushed(ref)
    bound = 1e6 * (1.0 + float(np.max(np.abs(target))))
    handles = _native_handles(pl, ph, lf)
    if handles is None or os.environ.get("PHASERKIT_LOOP") == "python":
        return _python_loop(pl, ph, lf, ref, target, c, lo, hi, bound)
    plant_h, phaser_h, filter_h = handles
    affine = None
    if type(ph) is InverseFeedforward:
        affine = (ph.target_offset, ph.target_scale, ph.input_offset)
    u, y, v, _ = _native.feedback_loop(
        plant_h, phaser_h, filter_h, ref, np.ascontiguousarray(target), gain=float(c.gain), bias=float(c.bias),
        feedforward=bool(c.feedforward), inside=c.placement == "inside", lo=lo, hi=hi, bound=bound, affine=affine,
    )
    return u, y, v


def _native_handles(*objs: Any) -> Optional[tuple[Any, ...]]:
    """The native objects behind phaserkit's processors (None stays None), or None when any
    object is of another type (a user's processor, or a subclass that may override a verb):
    such a loop runs in Python."""
    from . import filters, plant, preisach

    own = (filters.SosFilter, filters.VariablePhaser, filters.HilbertPhaser, filters.PDPhaser, plant.Plant,
           preisach.Preisach, preisach.InversePreisach)
    # an inverse feedforward runs natively around phaserkit's own inverse (its maps passed apart)
    objs = tuple(o.inverse if type(o) is InverseFeedforward else o for o in objs)
    if any(o is not None and type(o) not in own for o in objs):
        return None
    return tuple(None if o is None else o._native for o in objs)


def _python_loop(
    pl: Any, ph: Any, lf: Any, ref: np.ndarray, target: np.ndarray, c: Controller, lo: float, hi: float,
    bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference implementation of the native loop (rust/core/src/closedloop.rs), run for
    processors that are not phaserkit's own: one-sample calls on preallocated buffers."""
    m = ref.shape[0]
    u = np.empty(m)
    y = np.empty(m)
    v = np.empty(m)
    k, b = float(c.gain), float(c.bias)
    ff = 1.0 if c.feedforward else 0.0
    inside = c.placement == "inside"
    limit = _native.LINEAR_MAX
    y_prev = float(target[0])  # start as if on target: no kick at the first sample
    t_prev = y_prev
    step_p = _one_sample(ph)
    step_y = _one_sample(pl)
    step_f = _one_sample(lf)
    tiny = _TINY  # every result below it is a zero of its sign, as under flush-to-zero
    for i in range(m):
        e = t_prev - y_prev
        if -tiny < e < tiny:
            e *= 0.0
        t_prev = float(target[i])
        if step_f is not None:
            if not abs(e) <= limit:
                break
            corr = k * step_f(e)
        else:
            corr = k * e
        if -tiny < corr < tiny:
            corr *= 0.0
        x = float(ref[i]) - b
        if -tiny < x < tiny:
            x *= 0.0
        x = ff * x
        if inside:
            vi = x + corr
            if -tiny < vi < tiny:
                vi *= 0.0
        else:
            vi = x
        if step_p is not None:
            if not abs(vi) <= limit:
                break
            shifted = step_p(vi)
        else:
            shifted = vi
        ui = b + shifted
        if -tiny < ui < tiny:
            ui *= 0.0
        if not inside:
            ui = ui + corr
            if -tiny < ui < tiny:
                ui *= 0.0
        if ui < lo:
            ui = lo
        elif ui > hi:
            ui = hi
        v[i] = vi
        u[i] = ui
        if not abs(ui) <= limit:
            break
        y_prev = step_y(ui)
        y[i] = y_prev
        if not abs(y_prev) < bound:
            break
    else:
        return u, y, v
    # ran away at sample i: NaN from there on, as the native loop
    y[i:] = np.nan
    u[i:] = np.nan
    v[i:] = np.nan
    return u, y, v


def _one_sample(obj: Any) -> Any:
    """A float -> float function running `obj` one sample at a time (None for no object)."""
    if obj is None:
        return None
    fast = getattr(obj, "process_sample", None)
    if fast is not None:
        return lambda x: float(fast(x))
    xin, xout = np.zeros(1), np.zeros(1)
    proc = obj.process

    def step(x: float) -> float:
        xin[0] = x
        r = proc(xin, out=xout)
        # an object that ignores out= still returns its output
        return float(xout[0] if r is None or r is xout else np.asarray(r).reshape(-1)[0])

    return step


def pi_filter(fs: float, integral_hz: Optional[float] = None, rolloff_hz: Optional[float] = None) -> Any:
    """A loop filter ``(1 + w_i / s) / (1 + s / w_r)`` as a streaming SOS filter at `fs`.

    Integral action (corner `integral_hz`) removes the slow part of the error the pure loop gain
    leaves; the first-order roll-off (corner `rolloff_hz`) keeps the loop gain down at high
    frequency, where the plant's incremental slope and a phaser's rising gain would otherwise
    make the loop oscillate. Either may be None. Discretised by the bilinear transform.

    Examples
    --------
    >>> lf = pi_filter(20.0, integral_hz=0.1, rolloff_hz=1.0)   # doctest: +SKIP
    """
    from scipy import signal  # type: ignore[import-untyped]

    from . import filters

    rate = positive(fs, "fs")
    z: list[float] = []
    p: list[float] = []
    k = 1.0
    if integral_hz is not None:
        wi = 2 * np.pi * positive(integral_hz, "integral_hz")
        z.append(-wi)  # (s + wi) / s
        p.append(0.0)
    if rolloff_hz is not None:
        fr = positive(rolloff_hz, "rolloff_hz")
        if fr >= rate / 2:
            raise ValueError(f"rolloff_hz: must be below the Nyquist frequency {rate / 2} Hz, got {fr}")
        wr = 2 * np.pi * fr
        p.append(-wr)
        k *= wr
    if not z and not p:
        return filters.SosFilter(np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]))
    zd, pd, kd = signal.bilinear_zpk(z, p, k, rate)
    return filters.SosFilter(signal.zpk2sos(zd, pd, kd))


def open_loop(
    plant: Any, r: Any, *, fs: Optional[float] = None, reset: bool = True, n: int = 100,
    period: Optional[int] = None,
) -> Traces:
    """The plant alone, ``u = r``; measures of the loop ``(u, y)``.

    Examples
    --------
    >>> tr = open_loop(plant, sine(1.0, 0.1, plant.fs))   # doctest: +SKIP
    """
    return simulate(plant, Controller(), r, fs=fs, reset=reset, n=n, period=period)


def tandem(
    plant: Any, phaser: Any, r: Any, *, bias: float = 0.0, fs: Optional[float] = None, reset: bool = True,
    u_limits: Optional[tuple[float, float]] = None, n: int = 100, period: Optional[int] = None,
) -> Traces:
    """Phaser then plant (Fig. 7): ``u = bias + phaser(r - bias)``, ``y = plant(u)``.

    Examples
    --------
    >>> tr = tandem(plant, phaser, sine(1.0, 0.1, plant.fs))   # doctest: +SKIP
    >>> tr.measures.M_a < open_loop(plant, tr.r).measures.M_a  # doctest: +SKIP
    True
    """
    if phaser is None:
        raise TypeError("phaser: expected a phaser, got None (use open_loop for the plant alone)")
    ctl = Controller(phaser=phaser, bias=bias, u_limits=u_limits)
    return simulate(plant, ctl, r, fs=fs, reset=reset, n=n, period=period)


def feedback(
    plant: Any,
    phaser: Any,
    r: Any,
    gain: float,
    *,
    bias: float = 0.0,
    y_bias: float = 0.0,
    model_gain: float = 1.0,
    feedforward: bool = True,
    u_limits: Optional[tuple[float, float]] = None,
    loop_filter: Any = None,
    placement: str = "inside",
    fs: Optional[float] = None,
    reset: bool = True,
    n: int = 100,
    period: Optional[int] = None,
) -> Traces:
    """Phaser and plant inside a feedback loop with loop gain `gain` (Fig. 9).

    See the module notes for the structure; ``phaser=None`` gives proportional feedback alone
    (the baseline that shows what the phaser adds).

    Examples
    --------
    >>> tr = feedback(plant, phaser, sine(1.0, 0.1, plant.fs), gain=2.0)   # doctest: +SKIP
    """
    if positive(gain, "gain") <= 0:  # pragma: no cover - positive() raises first
        raise ValueError("gain: must be > 0")
    ctl = Controller(
        phaser=phaser, gain=gain, bias=bias, y_bias=y_bias, model_gain=model_gain, feedforward=feedforward,
        u_limits=u_limits, loop_filter=loop_filter, placement=placement,
    )
    return simulate(plant, ctl, r, fs=fs, reset=reset, n=n, period=period)


def evaluate(
    plant: Any, controller: Controller, amplitude: float, freq_hz: float, *, periods: int = 3,
    fs: Optional[float] = None, n: int = 100,
) -> LoopMeasures:
    """Measures of the last loop for a sine of `amplitude` about ``controller.bias`` at `freq_hz`.

    Examples
    --------
    >>> m = evaluate(plant, Controller(), 0.2, 0.05)   # doctest: +SKIP
    """
    _check_plant(plant)
    _check_controller(controller)
    rate = _plant_fs(plant, fs)
    _segments(n)
    tr = _sine_run(plant, controller, amplitude, freq_hz, rate, periods, n)
    if tr.measures is None:  # pragma: no cover - a sine of >= 2 periods always has a loop
        raise ValueError("no complete loop in the simulation; raise periods")
    return tr.measures


@dataclass(frozen=True)
class GridResult:
    """Measures over an amplitude x frequency grid (rows: amplitudes, columns: frequencies).

    ``P_l`` and ``P_a`` are eq. (22)'s worst case of ``M_l`` and ``M_a_mean`` over the grid.
    """

    amplitudes: np.ndarray
    freqs_hz: np.ndarray
    M_l: np.ndarray
    M_a: np.ndarray
    M_a_mean: np.ndarray
    P_l: float
    P_a: float
    structure: str = field(default="open")


class InverseFeedforward:
    """An inverse model of the plant in the compensator's place: the rival of the phasers.

    ``process(x)`` returns ``inverse(target_offset + target_scale * x) - input_offset``, so that a
    :class:`Controller` with ``phaser=InverseFeedforward(...)`` and ``placement="outside"`` drives
    ``u = inverse(y*) + c``: the inverse of the hysteresis applied to the target
    ``y* = y_bias + model_gain * (r - bias)`` (use ``target_offset = y_bias - model_offset``,
    ``target_scale = model_gain``, ``input_offset = bias``, where the model reads
    ``y = model_offset + P(u) + linear_gain * u`` and `inverse` inverts ``P(u) + linear_gain * u``),
    plus the loop's correction ``c`` (none with ``gain = 0``: feedforward alone). This is inverse
    feedforward as in Ge and Jouaneh, with the same feedback as the phasers get.

    Parameters
    ----------
    inverse : InversePreisach
        From :meth:`phaserkit.Preisach.inverse`, or anything with the streaming verbs.
    target_offset, target_scale, input_offset : float
        The affine maps around it (see above).
    knows : str
        What the compensator had to know (for reports): for example "the plant's own operator
        (5050 cells)" or "a fitted model (136 cells, from a 400 s record)".

    The streaming contract of the processors: ``process(x, out=None)``, ``process_sample``,
    ``reset``, ``state``/``set_state`` (the inverse's), pickling and copies.
    """

    def __init__(self, inverse: Any, *, target_offset: float = 0.0, target_scale: float = 1.0,
                 input_offset: float = 0.0, knows: str = "") -> None:
        if not hasattr(inverse, "process"):
            raise TypeError(f"inverse: expected an object with process(y, out=None), got {type(inverse).__name__}")
        self.inverse = inverse
        self.target_offset = real(target_offset, "target_offset")
        self.target_scale = real(target_scale, "target_scale")
        self.input_offset = real(input_offset, "input_offset")
        if not isinstance(knows, str):
            raise TypeError(f"knows: expected a str, got {type(knows).__name__}")
        self.knows = knows

    def process(self, x: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        xa = as_1d(x, "x")
        u = np.asarray(self.inverse.process(self.target_offset + self.target_scale * xa), dtype=np.float64)
        u = u - self.input_offset
        if out is None:
            return u
        if not isinstance(out, np.ndarray) or out.shape != u.shape or out.dtype != np.float64:
            raise ValueError(f"out: expected a float64 array of shape {u.shape}")
        out[...] = u
        return out

    def process_sample(self, x: float) -> float:
        t = self.target_offset + self.target_scale * real(x, "x")
        return float(self.inverse.process_sample(t)) - self.input_offset

    def reset(self) -> None:
        self.inverse.reset()

    def state(self) -> Any:
        return self.inverse.state()

    def set_state(self, s: Any) -> None:
        self.inverse.set_state(s)

    @property
    def clamped(self) -> int:
        """Targets the inverse could not reach (clamped to its input range), since its reset."""
        return int(getattr(self.inverse, "clamped", 0))

    def __repr__(self) -> str:
        return (f"InverseFeedforward({self.inverse!r}, target_offset={self.target_offset!r}, "
                f"target_scale={self.target_scale!r}, input_offset={self.input_offset!r})")


@dataclass(frozen=True)
class ReferenceCase:
    """One simulation for :func:`run_references`: `controller` on `plant` driven by the
    reference `r` (any signal, in plant-input units: a band-limited random one, say).

    The run's last ``len(r) - settle`` samples are what :func:`run_references` measures (the
    samples before let the phaser's and the loop filter's slow poles settle); `band_hz`, the
    reference's band when known, sets the bands of the error's spectrum. With ``keep_traces``
    false only the measures come back (long references in many conditions: the traces would
    all be sent back from the worker processes and held)."""

    plant: Any
    controller: Controller
    r: np.ndarray
    settle: int = 0
    fs: Optional[float] = None
    band_hz: Optional[tuple[float, float]] = None
    keep_traces: bool = True


def _run_reference(case: ReferenceCase) -> tuple[Optional[Traces], Any]:
    tr = simulate(case.plant, case.controller, case.r, fs=case.fs, measure=False)
    keep = slice(case.settle, None)
    m = _measures.tracking(tr.r[keep], tr.y[keep], tr.fs, band_hz=case.band_hz)
    return (tr if case.keep_traces else None), m


def run_references(
    cases: Sequence[ReferenceCase], *, workers: Optional[int] = None, progress: bool = True,
    desc: str = "simulating",
) -> list[tuple[Optional[Traces], Any]]:
    """Run simulations on arbitrary references in parallel processes: for each case its
    :class:`Traces` (None where the case does not keep them) and
    :func:`phaserkit.measures.tracking` of ``(r, y)`` after ``settle`` samples, in the order of
    `cases`.

    Examples
    --------
    >>> from phaserkit import excite                                              # doctest: +SKIP
    >>> r = 0.5 + excite.band_limited_random(100.0, p.fs, (0.02, 0.05), 0.3, seed=1)  # doctest: +SKIP
    >>> tr, m = run_references([ReferenceCase(p, Controller(bias=0.5), r)], workers=1)[0]  # doctest: +SKIP
    >>> m.rms_error                                                                # doctest: +SKIP
    """
    cases = sequence_of(cases, ReferenceCase, "cases", "closedloop.ReferenceCase")
    for i, c in enumerate(cases):
        _check_plant(c.plant, f"cases[{i}].plant")
        _check_controller(c.controller, f"cases[{i}].controller")
        n = as_1d(c.r, f"cases[{i}].r", min_len=2).shape[0]
        if not 0 <= integer(c.settle, f"cases[{i}].settle", minimum=0) <= n - 2:
            raise ValueError(f"cases[{i}].settle: must leave at least 2 samples of the {n}, got {c.settle}")
    return _parallel(_run_reference, list(cases), workers, progress, desc)


def _grid_case(args: tuple[Any, Controller, float, float, int, Optional[float], int]) -> LoopMeasures:
    plant, ctl, a, f, periods, fs, n = args
    return evaluate(plant, ctl, a, f, periods=periods, fs=fs, n=n)


@dataclass(frozen=True)
class Case:
    """One simulation for :func:`run_cases`: a sine of `amplitude` about ``controller.bias``."""

    plant: Any
    controller: Controller
    amplitude: float
    freq_hz: float
    periods: int = 3
    fs: Optional[float] = None
    n: int = 100
    start: str = "offset"


def _run_case(case: Case) -> Traces:
    rate = _plant_fs(case.plant, case.fs)
    return _sine_run(case.plant, case.controller, case.amplitude, case.freq_hz, rate, case.periods, case.n,
                     case.start)


def target_line(traces: Traces) -> tuple[float, float]:
    """``(y_bias, model_gain)`` of the line through the tips of a simulated loop.

    A hysteresis-free response would pass through the loop's extremes (where the ascending and
    descending branches meet), so the line through them, measured open loop at the operating
    amplitude, is the natural target ``y* = y_bias + model_gain * (r - bias)`` of
    :func:`feedback` (``bias`` the middle of the input swing).

    Examples
    --------
    >>> y_bias, g = target_line(open_loop(plant, sine(0.8, 0.01, plant.fs)))   # doctest: +SKIP
    """
    if not isinstance(traces, Traces):
        raise TypeError(f"traces: expected closedloop.Traces (from a simulation), got {type(traces).__name__}")
    r, y = traces.loop_ry()
    if r.size < 2 or float(np.ptp(r)) == 0.0:
        raise ValueError("traces: no loop with an input swing to draw a line through")
    return float(0.5 * (y.max() + y.min())), float(np.ptp(y) / np.ptp(r))


def _sine_run(plant: Any, ctl: Controller, amplitude: float, freq_hz: float, rate: float, periods: int, n: int,
              start: str = "offset") -> Traces:
    """Simulate a sine of whole periods, run on by the phaser's delay so the delayed reference's
    last period is complete."""
    per = _period_samples(rate, positive(freq_hz, "freq_hz"))
    ph = _streaming(ctl.phaser, rate)
    d = _phaser_delay(ph)
    extra = -(-d // per) if d else 0  # whole periods to cover the delay
    r = sine(amplitude, freq_hz, rate, periods=periods + extra, offset=ctl.bias, start=start)
    if d:
        r = r[: r.shape[0] - extra * per + d]
    return simulate(plant, replace(ctl, phaser=ph) if ph is not ctl.phaser else ctl, r, fs=rate, n=n,
                    period=per, delay=d)


def _quiet_worker() -> None:
    """The start of a worker process of `_parallel`: Ctrl-C is its parent's to handle."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _parallel(fn: Any, jobs: list, workers: Optional[int], progress: bool, desc: str) -> list:
    """Map `fn` over `jobs` in worker processes (in order), with an optional progress bar."""
    nw = workers if workers is not None else min(os.cpu_count() or 1, max(len(jobs), 1))
    nw = min(integer(nw, "workers", minimum=1), max(len(jobs), 1))  # no more processes than jobs
    bar = None
    if progress:
        from tqdm.auto import tqdm  # type: ignore[import-untyped]

        bar = tqdm(total=len(jobs), desc=desc, leave=False)
    out: list = [None] * len(jobs)
    if nw > 1 and len(jobs) > 1:
        import pickle
        import warnings

        try:  # workers need picklable jobs; otherwise run here rather than fail half-way
            pickle.dumps(jobs[0])
        except Exception as exc:
            warnings.warn(f"cannot send the simulation to worker processes ({exc}); running in this process",
                          RuntimeWarning, stacklevel=3)
            nw = 1
    try:
        if nw == 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                out[i] = fn(job)
                if bar is not None:
                    bar.update(1)
        else:
            import signal
            from concurrent.futures import ProcessPoolExecutor, as_completed

            # A Ctrl-C in a terminal reaches every process of its group: the workers ignore it
            # (_quiet_worker) and this process stops the pool. They start with SIGINT blocked (a
            # signal mask passes through fork and exec) until they ignore it, so that one arriving
            # while they start cannot print a traceback either.
            masked = hasattr(signal, "pthread_sigmask")
            blocked = masked and signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
            pool = ProcessPoolExecutor(max_workers=nw, initializer=_quiet_worker)
            try:
                try:
                    if masked:
                        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
                    futs = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
                finally:
                    if masked and not blocked:
                        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
                for fut in as_completed(futs):
                    out[futs[fut]] = fut.result()
                    if bar is not None:
                        bar.update(1)
            except BaseException:
                # interrupted, or a case failed: the cases not started are dropped, not run first
                pool.shutdown(wait=True, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
    finally:
        if bar is not None:
            bar.close()
    return out


def run_cases(
    cases: Sequence[Case], *, workers: Optional[int] = None, progress: bool = True, desc: str = "simulating"
) -> list[Traces]:
    """Run several simulations in parallel processes; results in the order of `cases`.

    Each case drives its plant with ``sine(amplitude, freq_hz, fs, periods, offset=bias)`` and
    measures the last period. Plants and controllers must be picklable.

    Examples
    --------
    >>> out = run_cases([Case(plant, Controller(), 0.5, 0.1)], workers=1)   # doctest: +SKIP
    """
    cases = sequence_of(cases, Case, "cases", "closedloop.Case")
    for i, c in enumerate(cases):
        _check_plant(c.plant, f"cases[{i}].plant")
        _check_controller(c.controller, f"cases[{i}].controller")
    return _parallel(_run_case, list(cases), workers, progress, desc)


def grid(
    plant: Any,
    controller: Controller,
    amplitudes: Sequence[float],
    freqs_hz: Sequence[float],
    *,
    periods: int = 3,
    fs: Optional[float] = None,
    n: int = 100,
    workers: Optional[int] = None,
    progress: bool = True,
) -> GridResult:
    """Evaluate `controller` on every (amplitude, frequency) pair, in parallel processes.

    Parameters
    ----------
    plant, controller
        Must be picklable (they are sent to worker processes).
    amplitudes, freqs_hz : sequence of float
        Half peak-to-peak amplitudes about ``controller.bias``, and frequencies in Hz.
    workers : int, optional
        Worker processes; default ``min(os.cpu_count(), cases)``. 1 runs in this process.
    progress : bool, default True
        Show a tqdm progress bar on stderr.

    Returns
    -------
    GridResult

    Examples
    --------
    >>> res = grid(plant, Controller(), [0.1, 0.2], [0.01, 0.1], workers=2)   # doctest: +SKIP
    >>> res.M_a.shape                                                         # doctest: +SKIP
    (2, 2)
    """
    _check_plant(plant)
    _check_controller(controller)
    _plant_fs(plant, fs)
    integer(periods, "periods", minimum=1)
    _segments(n)
    amps = as_1d(amplitudes, "amplitudes", min_len=1)
    freqs = as_1d(freqs_hz, "freqs_hz", min_len=1)
    for name, arr in (("amplitudes", amps), ("freqs_hz", freqs)):
        bad = np.nonzero(arr <= 0)[0]
        if bad.size:
            raise ValueError(f"{name}[{int(bad[0])}] is {arr[bad[0]]!r}; must be > 0")
    cases = [(i, j) for i in range(amps.size) for j in range(freqs.size)]
    jobs = [(plant, controller, float(amps[i]), float(freqs[j]), periods, fs, n) for i, j in cases]
    got = _parallel(_grid_case, jobs, workers, progress, f"grid ({controller.structure})")
    results = dict(zip(cases, got))
    shape = (amps.size, freqs.size)
    ml, ma, mm = np.empty(shape), np.empty(shape), np.empty(shape)
    for (i, j), m in results.items():
        ml[i, j], ma[i, j], mm[i, j] = m.M_l, m.M_a, m.M_a_mean
    return GridResult(
        amplitudes=amps, freqs_hz=freqs, M_l=ml, M_a=ma, M_a_mean=mm,
        P_l=_measures.performance(ml), P_a=_measures.performance(mm), structure=controller.structure,
    )
