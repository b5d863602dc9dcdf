"""Loop measures of Section VII: the length M_l, the average distance M_a, and P_C.

A hysteresis loop is the input-output trajectory ``(u(t), y(t))`` traced over one period of an
oscillating input. Hysteresis shows as two separate paths (ascending and descending); a perfect
compensator collapses them into one curve. The paper measures this in two ways:

* ``loop_length`` (M_l, eq. 17): the length of the polyline through the samples. It falls when the
  paths merge (a collapsed loop is a curve travelled twice) but its floor is unknown.
* ``loop_distance`` (M_a, eq. 21): the sum of distances between time-matched points of the two
  paths. It is zero exactly when the paths overlap.

``loops`` cuts a record into single loops at the input's reversals (the one loop cutter every
command uses; a start-up part-loop is marked and ``steady`` leaves it out), and ``performance`` is
eq. (22): the worst measure over a grid of amplitudes and frequencies.

``tracking`` measures how well an output follows any reference, periodic or not: RMS and peak
error after the best static gain and offset, the error's share below, inside and above the
reference's band, and M_a over the half-loops that the reference's reversals cut (for a sine it is
``loop_distance``'s M_a; for a random reference it is still defined).

Reference: Cruz-Hernandez and Hayward, IEEE TCST 9(1), 2001, Section VII.
"""

from __future__ import annotations

import copy
import math
import numbers
from dataclasses import dataclass, replace
from typing import Any, Callable, Optional, Sequence

import numpy as np

from ._validate import as_1d, as_2d, integer, positive

__all__ = ["Loop", "loop_length", "loop_distance", "loops", "steady", "performance", "TrackingMeasures", "tracking",
           "TRACKING_BANDS"]

# Segments per path of M_a (eq. 21) above this are refused: each costs a few float64 per point.
MAX_SEGMENTS = 1_000_000


def _pair(u: Any, y: Any, min_len: int = 2) -> tuple[np.ndarray, np.ndarray]:
    uu = as_1d(u, "u", min_len=min_len)
    yy = as_1d(y, "y", min_len=min_len)
    if uu.shape != yy.shape:
        raise ValueError(f"u and y must have the same length, got {uu.shape[0]} and {yy.shape[0]}")
    return uu, yy


def _apply_filter(filt: Any, x: np.ndarray) -> np.ndarray:
    """Run `x` through `filt`: an (n, 6) SOS array, a streaming object or a callable."""
    if hasattr(filt, "process"):
        # a fresh copy for each signal so both start from the same state
        f = copy.deepcopy(filt)
        if hasattr(f, "reset"):
            f.reset()
        return np.asarray(f.process(x), dtype=np.float64)
    if callable(filt):
        out = np.asarray(filt(x), dtype=np.float64)
        if out.shape != x.shape:
            raise ValueError(f"filter: a callable filter must keep the shape {x.shape}, got {out.shape}")
        return out
    if isinstance(filt, (str, bytes)):
        raise TypeError(f"filter: expected an (n, 6) SOS array, an object with process(), or a callable; got {type(filt).__name__}")
    try:
        sos = np.asarray(filt, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"filter: expected an (n, 6) SOS array, an object with process(), or a callable ({exc})") from None
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ValueError(
            "filter: expected an (n, 6) SOS array, an object with process(), or a callable; "
            f"got an array of shape {sos.shape}"
        )
    sos = as_2d(sos, "filter", cols=6)  # finite values only
    bad = np.nonzero(sos[:, 3] != 1.0)[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"filter[{i}, 3] is {float(sos[i, 3])!r}; SOS sections are normalised to a0 = 1")
    from scipy.signal import sosfilt  # type: ignore[import-untyped]

    return np.asarray(sosfilt(sos, x), dtype=np.float64)


def loop_length(u: Any, y: Any, *, filter: Any = None, discard: int = 0) -> float:
    """Arc-length measure M_l (eq. 17): length of the polyline through ``(u[i], y[i])``.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output samples of one loop (or any arc), in time order.
    filter : optional
        Pass ``u`` and ``y`` through the same filter before measuring, the paper's remedy for
        noise (which lengthens the polyline). Either an (n, 6) SOS array (``scipy.signal.sosfilt``),
        any object with a streaming ``process`` method (a copy is reset and used for each signal),
        or a callable ``f(x) -> array``. One filter for both signals delays both equally, so the
        input-output phase is kept.
    discard : int, default 0
        Samples dropped from the start after filtering (the filter's start-up transient).

    Returns
    -------
    float
        The length, in the units of the (u, y) plane.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 1001)
    >>> round(loop_length(np.cos(t), np.sin(t)), 4)   # unit circle
    6.2832
    """
    uu, yy = _pair(u, y)
    if filter is not None:
        uu = _apply_filter(filter, uu)
        yy = _apply_filter(filter, yy)
    d = integer(discard, "discard", minimum=0)
    if uu.shape[0] - d < 2:
        raise ValueError(f"discard: leaves {uu.shape[0] - d} samples, at least 2 are needed")
    return float(np.sum(np.hypot(np.diff(uu[d:]), np.diff(yy[d:]))))


def loop_distance(u: Any, y: Any, n: int = 100, *, mean: bool = False, pairing: str = "time") -> float:
    """Average measure M_a (eq. 21): summed distance between the ascending and descending paths.

    The loop is split at its input extremum (the maximum for a loop given from a minimum up and
    back; the minimum for one given from a maximum down and back). Each path is divided time-wise
    into ``n`` equal segments, giving points ``p_0 .. p_n`` on the first path and ``q_0 .. q_n`` on
    the second, and ``M_a = sum_i |p_i - q_(n-i)|``. Points between samples are interpolated
    linearly. The measure is zero for a loop without hysteresis (both paths on one curve,
    travelled at mirrored speeds, as with a sine or triangle input).

    Parameters
    ----------
    u, y : array_like, shape (N,)
        One loop, from an input minimum up to the maximum and back (or the mirror image).
    n : int, default 100
        Number of segments per path (n + 1 points).
    mean : bool, default False
        Return the mean distance ``sum / (n + 1)`` instead of the sum, to compare across ``n``
        (this is the scale of the values in the paper's Tables I and II).
    pairing : {"time", "input"}
        ``"time"`` is eq. (21). ``"input"`` pairs each point of the first path with the point of the
        second path at the same input value (interpolated); it stays zero for a hysteresis-free
        loop even when the input rises and falls at different speeds.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 2001)
    >>> u = -np.cos(t)
    >>> loop_distance(u, 0.5 * u) < 1e-9          # a straight line: no hysteresis
    True
    >>> round(loop_distance(u, -np.cos(t - 0.3), n=100, mean=True), 3)   # a lagging ellipse
    0.373
    """
    uu, yy = _pair(u, y, min_len=3)
    nn = integer(n, "n", minimum=1)
    if nn > MAX_SEGMENTS:
        raise ValueError(f"n: must lie in [1, {MAX_SEGMENTS}] (segments per path), got {nn}")
    if pairing not in ("time", "input"):
        raise ValueError(f"pairing: expected 'time' or 'input', got {pairing!r}")
    if uu.shape[0] < 3:
        raise ValueError("u: a loop needs at least 3 samples")
    span = float(np.max(uu) - np.min(uu))
    if span == 0.0:
        raise ValueError("u: the input is constant, there is no loop to measure")
    # from a minimum the turn is the maximum; from a maximum it is the minimum
    starts_low = abs(uu[0] - np.min(uu)) <= abs(uu[0] - np.max(uu))
    k = int(np.argmax(uu) if starts_low else np.argmin(uu))
    # on a plateau at the turn (a clipped input) split at its middle, so that both paths hold
    # half of it and a hysteresis-free loop still pairs equal points
    flat = np.abs(uu - uu[k]) <= 1e-12 * span
    lo_k, hi_k = k, k
    while lo_k > 0 and flat[lo_k - 1]:
        lo_k -= 1
    while hi_k < uu.shape[0] - 1 and flat[hi_k + 1]:
        hi_k += 1
    if lo_k == 0 or hi_k == uu.shape[0] - 1:
        raise ValueError(
            "u: the input turns at its first or last sample; give one loop from an extremum "
            "to the opposite extremum and back"
        )
    # The turn rarely falls on a sample: with an even number of samples around a sine's peak it
    # lies between two. Splitting at the nearest sample would leave the two paths one sample
    # apart in time, and eq. (21)'s time-wise pairing would then see hysteresis in a straight
    # line. So the turn is located between samples (the vertex of the parabola through the
    # three samples around it, or the middle of a plateau) and both paths are resampled from
    # there, by linear interpolation in time.
    if lo_k == hi_k:
        um, u0, up = uu[k - 1], uu[k], uu[k + 1]
        curv = um - 2.0 * u0 + up
        off = 0.5 * (um - up) / curv if curv != 0.0 else 0.0
        turn = k + min(max(off, -0.5), 0.5)
    else:
        turn = 0.5 * (lo_k + hi_k)
    idx = np.arange(uu.shape[0], dtype=np.float64)
    pos_a = np.linspace(0.0, turn, nn + 1)
    pos_b = np.linspace(turn, uu.shape[0] - 1.0, nn + 1)
    pu, py = np.interp(pos_a, idx, uu), np.interp(pos_a, idx, yy)
    if pairing == "time":
        qu, qy = np.interp(pos_b, idx, uu)[::-1], np.interp(pos_b, idx, yy)[::-1]
    else:
        # the second path as a function of the input: sort by input for np.interp
        kb = int(np.floor(turn))
        ub, yb = uu[kb:], yy[kb:]
        order = np.argsort(ub, kind="stable")
        qu = pu
        qy = np.interp(pu, ub[order], yb[order])
    d = np.hypot(pu - qu, py - qy)
    total = float(np.sum(d))
    return total / (nn + 1) if mean else total


@dataclass(frozen=True)
class Loop:
    """One loop cut from a record by :func:`loops`.

    Attributes
    ----------
    start, stop : int
        Sample range ``[start, stop]`` (both included: consecutive loops share the end point).
    turn : int
        Index of the opposite reversal inside the loop (the maximum for a min-to-min loop).
    u, y : ndarray
        The loop's samples (``u[start:stop + 1]``).
    amplitude : float
        Half of the input's peak-to-peak over the loop.
    startup : bool
        The record's first loop when it does not close while the loops after it do: the
        excitation was switched on inside it (a jump at the onset), or the output left a rest
        state on a virgin curve (see :func:`loops` for the rule). It is returned so that every
        caller sees the same loops, and left out of P_C and of phi(A) (see :func:`steady`).

    For a record holding a single cycle (see :func:`loops`, ``short_records``) ``u`` and ``y`` are
    that cycle rotated to start at its minimum, not ``u[start:stop + 1]``; ``start`` and ``stop``
    then span the period, and ``stop`` may equal the record's length (the period closes on the
    first sample again).
    """

    start: int
    stop: int
    turn: int
    u: np.ndarray
    y: np.ndarray
    amplitude: float
    startup: bool = False

    def length(self, **kw: Any) -> float:
        """M_l of this loop (see :func:`loop_length`)."""
        return loop_length(self.u, self.y, **kw)

    def distance(self, n: int = 100, **kw: Any) -> float:
        """M_a of this loop (see :func:`loop_distance`)."""
        return loop_distance(self.u, self.y, n, **kw)


def _median_smooth(u: np.ndarray, width: int) -> np.ndarray:
    if width <= 1 or u.shape[0] < width:
        return u
    h = width // 2
    padded = np.pad(u, h, mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(padded, 2 * h + 1)
    return np.median(win, axis=1)


def _reversals(u: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """Indices of confirmed extrema as (index, +1 for a maximum / -1 for a minimum).

    A reversal is confirmed only once the input has moved `threshold` away from the running
    extremum, so noise and small wiggles below the threshold never cut a loop. On a plateau the
    extremum is placed at the plateau's middle (between the first and the last sample at the
    extreme value).

    Each swing is found with whole-array operations (:func:`_track`), so a long smooth record
    costs a few numpy calls per reversal rather than a Python step per sample (the closed loop
    cuts every period it measures). tests/reference.py keeps the sample-by-sample form; the two
    agree exactly.
    """
    out: list[tuple[int, int]] = []
    # the start: the first sample `threshold` above the running minimum or below the running
    # maximum sets the first direction (a rise wins a tie, as the scan did)
    run_min, run_max = np.minimum.accumulate(u), np.maximum.accumulate(u)
    rise, fall = u - run_min >= threshold, run_max - u >= threshold
    first = np.flatnonzero(rise | fall)
    if not first.size:
        return out
    i = int(first[0])
    if rise[i]:
        direction, lo_i = 1, int(np.argmin(u[: i + 1]))  # the first sample at the minimum
        # the first extremum is a reversal only if the input came down to it from at least
        # `threshold` above (not the record's start or a rest plateau)
        if np.max(u[: lo_i + 1]) - u[lo_i] >= threshold:
            out.append((lo_i, -1))
    else:
        direction, hi_i = -1, int(np.argmax(u[: i + 1]))
        if u[hi_i] - np.min(u[: hi_i + 1]) >= threshold:
            out.append((hi_i, 1))
    i += 1
    # follow maxima of u (direction 1) or of -u (direction -1): one tracker for both kinds
    w = {1: u, -1: -u}
    ext_i = ext_last = i - 1
    while True:
        j, ext_i, ext_last = _track(w[direction], i, ext_i, ext_last, threshold)
        if j < 0:
            return out
        out.append(((ext_i + ext_last) // 2, direction))
        direction = -direction
        ext_i = ext_last = j
        i = j + 1


def _track(w: np.ndarray, i: int, ext_i: int, ext_last: int, threshold: float) -> tuple[int, int, int]:
    """From sample `i` on, follow the running maximum of `w` (reached first at `ext_i`, last at
    `ext_last`) until a sample lies `threshold` below it: returns that sample's index (-1 when the
    record ends first) and the maximum's first and last index. Blocks grow from 256 samples, so a
    swing of m samples costs O(log m) numpy calls."""
    n = w.shape[0]
    ext_v = w[ext_i]
    k = 256
    while i < n:
        seg = w[i : i + k]
        run = np.maximum(np.maximum.accumulate(seg), ext_v)
        hit = np.flatnonzero(run - seg >= threshold)
        end = int(hit[0]) if hit.size else seg.shape[0]
        if end > 0:
            m = run[end - 1]
            eq = np.flatnonzero(seg[:end] == m)
            if m > ext_v:  # a new maximum: its first and last sample
                ext_v, ext_i, ext_last = m, i + int(eq[0]), i + int(eq[-1])
            elif eq.size:  # the maximum again (a plateau, or a return to it)
                ext_last = i + int(eq[-1])
        if hit.size:
            return i + end, ext_i, ext_last
        i += seg.shape[0]
        k = min(2 * k, 1 << 16)
    return -1, ext_i, ext_last


def _refine(u: np.ndarray, rev: list[tuple[int, int]], band: float) -> list[tuple[int, int]]:
    """Place each reversal at the middle of the samples within `band` of its extremum.

    Near a smooth extremum noise moves the arg-max by many samples; the first and last samples
    that come within `band` of the extreme value, searched between the neighbouring reversals,
    bracket the turn symmetrically (and a plateau's ends bracket the plateau).
    """
    out: list[tuple[int, int]] = []
    for j, (i, kind) in enumerate(rev):
        lo = rev[j - 1][0] + 1 if j > 0 else 0
        hi = rev[j + 1][0] if j + 1 < len(rev) else u.shape[0]
        seg = u[lo:hi]
        near = np.nonzero(seg >= u[i] - band)[0] if kind == 1 else np.nonzero(seg <= u[i] + band)[0]
        out.append(((lo + int(near[0]) + lo + int(near[-1])) // 2, kind) if near.size else (i, kind))
    return out


def loops(
    u: Any,
    y: Any,
    *,
    min_excursion: Optional[float] = None,
    relative: float = 0.1,
    start: str = "min",
    median: int = 5,
    short_records: bool = True,
    close_tol: float = 0.1,
) -> list[Loop]:
    """Cut a record into loops at the input's reversals: the one loop cutter of phaserkit.

    ``phaserkit identify``, ``evaluate``, ``fit`` and ``demo`` (through
    :mod:`phaserkit.closedloop`) all cut their loops here, so one record gives the same loops
    everywhere.

    A reversal (a maximum or a minimum of the input) counts only when the input then moves away
    from it by at least ``min_excursion``; noise, plateaus and glitches below that size never cut a
    loop. Reversals are located on a median-smoothed copy of the input (which removes isolated
    glitches), and on a plateau at its middle. Each returned loop runs from one reversal of the
    ``start`` kind to the next, through one reversal of the other kind; partial loops at the ends
    of the record are dropped (except in the short records below).

    Short lab exports often hold no loop between two interior reversals; with ``short_records``
    (min-to-min loops only) two shapes are still cut: a record that starts or ends at its minimum
    (within 5 % of the swing: a quasi-static ramp programme from rest) is cut with its ends as
    minima, and a record of a single cycle (one period of a triangle or a sine: ends that meet) is
    one loop, its samples rotated to run from the minimum back to it.

    The first loop is marked ``startup`` when it does not close while the later ones do: its
    input ends, or its output ends, lie further apart than ``close_tol`` of the loop's swing, and
    more than twice as far apart (relative to the swing) as the median of the later loops' (the
    excitation began inside it, or the output left a rest state on a virgin curve). A drift that
    opens every loop alike marks none, and a record's only loop is never marked (nothing steady
    to compare it with: it is the measurement). Later loops are never marked: one that spans a
    change of amplitude is a transition, not a start-up. Use :func:`steady` to drop it.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output record.
    min_excursion : float, optional
        Smallest input excursion that confirms a reversal, in input units. Default: ``relative``
        times the input's robust range (1st to 99th percentile).
    relative : float, default 0.1
        Used when ``min_excursion`` is not given.
    start : {"min", "max"}
        Loops from minimum to minimum (up then down, the paper's convention) or max to max.
    median : int, default 5
        Width of the median filter used to locate reversals (1 disables it).
    short_records : bool, default True
        Cut single cycles and ramp programmes from rest when no interior loop is found.
    close_tol : float, default 0.1
        How far apart (a fraction of the loop's input and output swings) the first loop's ends
        may lie before it is marked ``startup``.

    Returns
    -------
    list of Loop

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 3.5, 0.001)     # minima at 0.75, 1.75 and 2.75 s
    >>> u = np.sin(2 * np.pi * t) + 0.01 * np.random.default_rng(0).standard_normal(t.size)
    >>> [round(lp.start / 1000, 2) for lp in loops(u, u)]
    [0.75, 1.75]
    >>> u = np.where(t < 0.9, 0.0, np.sin(2 * np.pi * t))   # at rest, then a sine from 0.9 s
    >>> [(round(lp.start / 1000, 2), lp.startup) for lp in loops(u, u)]
    [(0.91, True), (1.75, False)]
    """
    uu, yy = _pair(u, y, min_len=3)
    if start not in ("min", "max"):
        raise ValueError(f"start: expected 'min' or 'max', got {start!r}")
    if not isinstance(short_records, (bool, np.bool_)):
        raise TypeError(f"short_records: expected True or False, got {type(short_records).__name__}")
    w = integer(median, "median", minimum=1)
    tol = positive(close_tol, "close_tol")
    if min_excursion is None:
        lo, hi = np.percentile(uu, [1.0, 99.0])
        thr = positive(relative, "relative") * float(hi - lo)
        if thr <= 0.0:
            return []
    else:
        thr = positive(min_excursion, "min_excursion")
    sm = _median_smooth(uu, w)
    rev = _refine(sm, _reversals(sm, thr), 0.25 * thr)
    want = -1 if start == "min" else 1
    result = [_loop(uu, yy, i0, i1, i2) for (i0, k0), (i1, _), (i2, _) in zip(rev, rev[1:], rev[2:]) if k0 == want]
    if not result and short_records and start == "min":
        result = _short_record_loops(uu, yy, list(rev), thr)
    if len(result) >= 2:
        first, later = _gap(result[0]), float(np.median([_gap(lp) for lp in result[1:]]))
        if first > tol and first > 2.0 * later:
            result[0] = replace(result[0], startup=True)
    return result


def steady(lps: Sequence[Loop]) -> list[Loop]:
    """The loops of :func:`loops` without the start-up part-loop (the ones P_C is taken over)."""
    return [lp for lp in lps if not lp.startup]


def _loop(u: np.ndarray, y: np.ndarray, i0: int, i1: int, i2: int) -> Loop:
    seg = u[i0 : i2 + 1]
    return Loop(start=i0, stop=i2, turn=i1, u=seg.copy(), y=y[i0 : i2 + 1].copy(),
                amplitude=0.5 * float(np.max(seg) - np.min(seg)))


def _gap(lp: Loop) -> float:
    """How far a loop is from closing: the larger of its input's and its output's end-to-end
    distance, each relative to its swing."""
    su, sy = float(np.ptp(lp.u)), float(np.ptp(lp.y))
    gap_u = abs(float(lp.u[-1] - lp.u[0])) / su if su > 0 else 0.0
    gap_y = abs(float(lp.y[-1] - lp.y[0])) / sy if sy > 0 else 0.0
    return max(gap_u, gap_y)


# a record's end counts as its minimum within this fraction of the swing (short records)
_END_TOL = 0.05


def _short_record_loops(u: np.ndarray, y: np.ndarray, rev: list, thr: float) -> list[Loop]:
    """Loops of a record too short for two interior minima (see :func:`loops`)."""
    lo, hi = float(np.min(u)), float(np.max(u))
    if u.shape[0] < 8 or not (hi - lo >= thr > 0):
        return []
    near = _END_TOL * (hi - lo)
    got = _end_loops(u, y, list(rev), near)
    if got:
        return got
    one = _single_cycle(u, y, len(rev), near)
    return [] if one is None else [one]


def _wraps_after_last(u: np.ndarray) -> bool:
    """Whether a periodic record's last sample is the one before the wrap (period n) rather than
    a repeat of the first (period n - 1): a quadratic extrapolation one step past the end lands
    nearer u[0] than u[-1] is (quadratic, so that a record starting at a turning point, where the
    slope is nil, is told apart too)."""
    if u.shape[0] < 4:
        return False
    return bool(abs(3 * u[-1] - 3 * u[-2] + u[-3] - u[0]) < abs(u[-1] - u[0]))


def _end_loops(u: np.ndarray, y: np.ndarray, rev: list, near: float) -> list[Loop]:
    """Min-to-min loops with the record's ends as minima when they lie within `near` of the
    minimum (`rev`: the confirmed reversals, modified)."""
    n, lo = u.shape[0], float(np.min(u))
    if u[0] <= lo + near and (not rev or rev[0][1] == 1):
        rev.insert(0, (0, -1))
    # A record of whole periods from its minimum whose last sample precedes the wrap closes at
    # the virtual sample n (the first one's value): otherwise its last loop is one sample short.
    wraps = bool(rev) and rev[0][0] == 0 and abs(u[-1] - u[0]) <= near and _wraps_after_last(u)
    if u[-1] <= lo + near and (not rev or rev[-1][1] == 1):
        rev.append((n if wraps else n - 1, -1))
    uc, yc = (np.append(u, u[0]), np.append(y, y[0])) if wraps else (u, y)
    return [_loop(uc, yc, i0, i1, i2) for (i0, k0), (i1, _), (i2, _) in zip(rev, rev[1:], rev[2:]) if k0 == -1]


def _single_cycle(u: np.ndarray, y: np.ndarray, n_rev: int, near: float) -> Optional[Loop]:
    """The record as one loop when it is a single period (at most two confirmed reversals, ends
    within `near` of each other plus the step at the ends)."""
    n = u.shape[0]
    # a short period's last sample may sit one step before the first
    gap = near + 1.5 * max(abs(u[1] - u[0]), abs(u[-1] - u[-2]))
    if n_rev > 2 or abs(u[-1] - u[0]) > gap:
        return None  # more than one cycle, or the ends do not meet
    # Either the last sample closes the period begun at u[0] (period n - 1) or it is the last one
    # before the wrap (period n).
    p = n if _wraps_after_last(u) else n - 1
    imin = int(np.argmin(u[:p]))
    # the cycle u[0:p], rotated to start at its minimum and closed there
    ur = np.concatenate([u[imin:p], u[: imin + 1]])
    yr = np.concatenate([y[imin:p], y[: imin + 1]])
    turn = int(np.argmax(ur))
    if turn in (0, p):
        return None  # no maximum inside: the input only ran one way
    # start/stop span one period of the record (stop = n when the period is the whole record)
    return Loop(start=0, stop=p, turn=turn, u=ur, y=yr, amplitude=0.5 * float(np.ptp(ur)))


def performance(
    measure: Any,
    amplitudes: Optional[Sequence[float]] = None,
    freqs_hz: Optional[Sequence[float]] = None,
) -> float:
    """P_C of eq. (22): the worst (largest) measure over amplitudes and frequencies.

    Eq. (22) takes the maximum over an amplitude sweep at fixed frequency and over a frequency
    sweep at fixed amplitude; on a full grid that is the maximum over the grid.

    Parameters
    ----------
    measure : array_like or callable
        Either measures already computed (any shape, e.g. (n_amplitudes, n_frequencies); NaN
        entries are ignored), or a callable ``measure(amplitude, freq_hz) -> float`` evaluated on
        the grid ``amplitudes x freqs_hz``.
    amplitudes, freqs_hz : sequence of float, optional
        The grid, required with a callable.

    Returns
    -------
    float

    Examples
    --------
    >>> performance([[0.1, 0.3], [0.2, 0.05]])
    0.3
    >>> performance(lambda a, f: a * f, amplitudes=[1, 2], freqs_hz=[0.1, 1.0])
    2.0
    """
    if callable(measure):
        if amplitudes is None or freqs_hz is None:
            raise ValueError("amplitudes and freqs_hz are required when measure is a callable")
        amps = as_1d(amplitudes, "amplitudes", min_len=1)
        fs = as_1d(freqs_hz, "freqs_hz", min_len=1)
        grid = np.empty((amps.size, fs.size))
        for i, a in enumerate(amps):
            for j, f in enumerate(fs):
                v = measure(float(a), float(f))
                ok = isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))
                if isinstance(v, np.ndarray):
                    ok = v.ndim == 0 and v.dtype.kind in "fiu"
                if not ok:
                    raise TypeError(f"measure: the callable must return a real number, got {type(v).__name__} at "
                                    f"amplitude {float(a)!r}, frequency {float(f)!r} Hz")
                grid[i, j] = float(v)
    else:
        if measure is None or isinstance(measure, (str, bytes)):
            raise TypeError(f"measure: expected an array of measures or a callable, got {type(measure).__name__}")
        try:
            raw = np.asarray(measure)
            if raw.dtype.kind in "cUSV":
                raise TypeError(f"dtype {raw.dtype}")
            grid = raw.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"measure: expected an array of real measures or a callable ({exc})") from None
    if grid.size == 0:
        raise ValueError("measure: no values to take the worst of")
    if np.all(np.isnan(grid)):
        raise ValueError("measure: every value is NaN")
    if np.any(np.isinf(grid)):
        idx = tuple(int(i) for i in np.argwhere(np.isinf(grid))[0])
        raise ValueError(f"measure{list(idx)} is infinite")
    return float(np.nanmax(grid))


MeasureFn = Callable[[float, float], float]


# ---------------------------------------------------------------------------- tracking

#: The three bands of `TrackingMeasures.band_rms`, in order.
TRACKING_BANDS = ("below", "inside", "above")

# The reference's band, when not given: the bins between these quantiles of its (Hann-windowed)
# power, so that a tone's band is its own bin and its neighbours, and a multisine's its lines.
_BAND_QUANTILE = 1e-3


@dataclass(frozen=True)
class TrackingMeasures:
    """How well an output follows a reference (:func:`tracking`).

    Attributes
    ----------
    rms_error, peak_error : float
        RMS and largest magnitude of the error ``e = y - (gain * r + offset)``, in output units.
    gain, offset : float
        The best static map from reference to output: least squares of ``y`` on ``gain * r +
        offset``.
    raw_rms_error, raw_peak_error : float
        The same of ``y - r``, nothing removed (for a loop meant to give ``y == r``).
    band_edges_hz : ndarray, shape (4,)
        ``[0, lo, hi, fs / 2]``: the bands ``below`` (0 to lo), ``inside`` (lo to hi) and
        ``above`` (hi to fs / 2) the reference's band.
    band_rms : ndarray, shape (3,)
        The RMS error in each of those bands (see :data:`TRACKING_BANDS`); their squares sum to
        ``rms_error ** 2``.
    M_a : float
        The reversal-cut M_a: eq. (21)'s sum over ``n + 1`` points per half-loop, averaged over the
        half-loops weighted by their input span (NaN when the reference has fewer than three
        reversals).
    M_a_mean : float
        ``M_a / (n + 1)``, the scale of the paper's tables (and of ``phaserkit demo``'s M_a).
    n_loops : int
        Number of half-loops measured (one per interior reversal).
    loop_turns : ndarray of int
        The sample of each half-loop's reversal.
    loop_spans : ndarray
        Each half-loop's common input span (its weight in `M_a`).
    loop_M_a : ndarray
        Each half-loop's eq. (21) sum.
    n : int
        Segments per path (``n + 1`` points per half-loop).
    """

    rms_error: float
    peak_error: float
    gain: float
    offset: float
    raw_rms_error: float
    raw_peak_error: float
    band_edges_hz: np.ndarray
    band_rms: np.ndarray
    M_a: float
    M_a_mean: float
    n_loops: int
    loop_turns: np.ndarray
    loop_spans: np.ndarray
    loop_M_a: np.ndarray
    n: int

    def to_dict(self) -> dict[str, Any]:
        """The measures as plain JSON values (arrays as lists, NaN as None)."""
        def num(v: float) -> Optional[float]:
            return None if not np.isfinite(v) else float(v)

        return {
            "rms_error": num(self.rms_error), "peak_error": num(self.peak_error), "gain": num(self.gain),
            "offset": num(self.offset), "raw_rms_error": num(self.raw_rms_error),
            "raw_peak_error": num(self.raw_peak_error), "band_edges_hz": [float(v) for v in self.band_edges_hz],
            "bands": list(TRACKING_BANDS), "band_rms": [float(v) for v in self.band_rms],
            "M_a": num(self.M_a), "M_a_mean": num(self.M_a_mean), "n_loops": self.n_loops,
            "loop_turns": [int(v) for v in self.loop_turns], "loop_spans": [float(v) for v in self.loop_spans],
            "loop_M_a": [float(v) for v in self.loop_M_a], "n": self.n,
        }


def _hann_power(x: np.ndarray) -> np.ndarray:
    """One-sided power per bin of the Hann-windowed record (relative values only)."""
    # the periodic Hann window: a tone on a bin stays in that bin and its two neighbours
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(x.shape[0]) / x.shape[0])
    return np.abs(np.fft.rfft(x * w)) ** 2


def _reference_band(r: np.ndarray, fs: float) -> tuple[float, float]:
    p = _hann_power(r - np.mean(r))
    cum = np.cumsum(p)
    total = float(cum[-1])
    df = fs / r.shape[0]
    if not total > 0.0:
        return 0.0, fs / 2
    k_lo = int(np.searchsorted(cum, _BAND_QUANTILE * total))
    k_hi = int(np.searchsorted(cum, (1.0 - _BAND_QUANTILE) * total))
    # half a bin beyond the outer bins, so that the edges fall between bins
    return max(0.0, (k_lo - 0.5) * df), min(fs / 2, (k_hi + 0.5) * df)


def _pow2_scale(x: np.ndarray) -> float:
    """A power of two within a factor 2 of max |x| (1 for an all-zero x)."""
    top = float(np.max(np.abs(x)))
    return math.ldexp(1.0, math.frexp(top)[1] - 1) if top > 0.0 else 1.0


def _tracking_band(band_hz: Any, fs: float) -> tuple[float, float]:
    b = as_1d(band_hz, "band_hz")
    if b.shape[0] != 2:
        raise ValueError(f"band_hz: expected (lo, hi) in Hz, got {b.shape[0]} values")
    lo, hi = float(b[0]), float(b[1])
    if not 0.0 <= lo < hi <= fs / 2:
        raise ValueError(f"band_hz: expected 0 <= lo < hi <= fs/2 = {fs / 2!r} Hz, got ({lo!r}, {hi!r})")
    return lo, hi


# Half-loops are measured in batches of at most this many samples of branch (two complex and a
# few float arrays each), so that a long record costs time, not memory.
_BATCH_SAMPLES = 1 << 22


def _outward(
    r: np.ndarray, y: np.ndarray, turn: np.ndarray, far: np.ndarray, kind: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The branches from each `turn` to its `far` reversal, read outward from the turn, end to end.

    Returns (first sample of each branch in the arrays, the reading's distance from the turn's
    input ``w >= 0``, y along it, segment keys ``h + 1j * max(w so far)``). The keys hold each
    branch's running maximum of w without a loop: numpy orders complex numbers by real part, then
    imaginary part, so a running maximum over ``h + 1j * w`` restarts at every branch and
    ``searchsorted`` on it finds, exactly, a level's first passage in a given branch.
    """
    length = np.abs(far - turn) + 1
    first = np.concatenate(([0], np.cumsum(length)[:-1]))
    h = np.repeat(np.arange(turn.shape[0]), length)
    step = np.arange(h.shape[0]) - first[h]
    idx = turn[h] + step * np.sign(far - turn)[h]
    w = (r[turn][h] - r[idx]) * kind[h]
    keys = np.maximum.accumulate(h + 1j * w)
    return first, w, y[idx], keys


def _first_passage(first: np.ndarray, w: np.ndarray, y: np.ndarray, keys: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """y where each branch first reaches each of its levels (`levels`: shape (branches, points),
    each row within its branch's reach), linearly interpolated between the two samples around the
    crossing. A branch that wiggles (a reversal smaller than the cut's hysteresis) is read at its
    first passage: the wiggle's return is not a second value of the branch."""
    h = np.repeat(np.arange(levels.shape[0]), levels.shape[1])
    lv = levels.ravel()
    last = np.append(first[1:], w.shape[0]) - 1
    k = np.minimum(np.searchsorted(keys, h + 1j * lv, side="left"), last[h])
    km = np.maximum(k - 1, first[h])
    dw = w[k] - w[km]
    frac = np.divide(lv - w[km], dw, out=np.ones_like(lv), where=dw > 0)
    return (y[km] + np.clip(frac, 0.0, 1.0) * (y[k] - y[km])).reshape(levels.shape)


def _no_half_loops() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    empty = np.zeros(0)
    return empty.astype(np.int64), empty, empty


def _half_loop_grid(rev: list[tuple[int, int]], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reversals' indices and kinds as arrays, and the levels' shape: points spaced as a sine
    sweeping the span visits them in equal time steps, so that for a sine this is eq. (21)'s
    time-wise pairing itself."""
    idx = np.array([i for i, _ in rev], dtype=np.int64)
    kind = np.array([k for _, k in rev], dtype=np.float64)
    return idx, kind, 0.5 * (1.0 - np.cos(np.pi * np.arange(n + 1) / n))


def _half_loops(r: np.ndarray, y: np.ndarray, rev: list[tuple[int, int]], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each interior reversal's half-loop: (turn index, common span, eq. (21) sum), natively
    (rust/core/src/halfloops.rs: each branch walked once, its first passages a merge with the
    ascending levels; the same arithmetic per level as :func:`_half_loops_numpy`, the reference,
    the sum over levels taken in order)."""
    if len(rev) < 3:
        return _no_half_loops()
    from . import _native

    idx, kind, shape = _half_loop_grid(rev, n)
    spans, sums = _native.half_loops(np.ascontiguousarray(r), np.ascontiguousarray(y), idx, kind, shape)
    keep = spans > 0.0
    return idx[1:-1][keep], spans[keep], sums[keep]


def _half_loops_numpy(r: np.ndarray, y: np.ndarray, rev: list[tuple[int, int]], n: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_half_loops` in numpy (whole-array operations per batch of half-loops): the
    reference the native walk is tested against."""
    if len(rev) < 3:
        return _no_half_loops()
    idx, kind, shape = _half_loop_grid(rev, n)
    turns, spans, sums = [], [], []
    t = 1
    while t < idx.shape[0] - 1:
        # a batch of turns t .. u - 1 holding at most _BATCH_SAMPLES samples of branch
        cost = np.cumsum(idx[t + 1 :] - idx[t - 1 : -2])
        u = t + max(1, int(np.searchsorted(cost, _BATCH_SAMPLES, side="right")))
        turn, k = idx[t:u], kind[t:u]
        back = _outward(r, y, turn, idx[t - 1 : u - 1], k)  # the branch arriving, read backwards
        fwd = _outward(r, y, turn, idx[t + 1 : u + 1], k)  # the branch leaving
        span = np.minimum(np.maximum.reduceat(back[1], back[0]), np.maximum.reduceat(fwd[1], fwd[0]))
        levels = span[:, None] * shape[None, :]
        d = np.abs(_first_passage(*back, levels) - _first_passage(*fwd, levels))
        keep = span > 0.0
        turns.append(turn[keep])
        spans.append(span[keep])
        sums.append(np.sum(d, axis=1)[keep])
        t = u
    return np.concatenate(turns), np.concatenate(spans), np.concatenate(sums)


# The reference's part of tracking (scale, reversal hysteresis, reversals) for the last
# reference seen: a comparison of compensators measures many outputs against one reference,
# and this part is a third of the cost. Reused only for an exactly equal reference.
_LAST_REFERENCE: list[Any] = []


def _reference_part(rr: np.ndarray, rel: float, excursion: Optional[float]) -> tuple[float, np.ndarray, float, list]:
    key = (rel, excursion)
    if _LAST_REFERENCE:
        r0, key0, part = _LAST_REFERENCE
        if key0 == key and r0.shape == rr.shape and np.array_equal(r0, rr):
            return part  # type: ignore[no-any-return]
    sr = _pow2_scale(rr)
    rs = rr / sr
    if excursion is None:
        lo_p, hi_p = np.percentile(rs, [1.0, 99.0])
        thr = rel * float(hi_p - lo_p)
    else:
        thr = excursion / sr
    rev = _reversals(rs, thr) if thr > 0.0 else []
    part = (sr, rs, thr, rev)
    _LAST_REFERENCE[:] = [rr.copy(), key, part]
    return part


def tracking(
    r: Any,
    y: Any,
    fs: float,
    *,
    band_hz: Any = None,
    n: int = 100,
    min_excursion: Optional[float] = None,
    relative: float = 0.02,
) -> TrackingMeasures:
    """Tracking measures of output `y` against reference `r`, for any reference.

    **Error.** The best static gain and offset are removed first: ``gain`` and ``offset`` are
    the least-squares fit ``y ~ gain * r + offset`` and the error is ``e = y - (gain * r +
    offset)``, in output units. The fit goes this way (output on reference) because the reference
    is known exactly and the output carries the error: least squares puts the residual on the
    variable that has it. Fitting ``r ~ y`` instead would shrink the gain by the error's
    variance (regression dilution) and report part of the error as a gain. What is left is what
    no static calibration can remove: lag (no time shift is removed, a lag is tracking error and
    what a phaser takes away), hysteresis, dynamics and noise. ``raw_rms_error`` and
    ``raw_peak_error`` keep the error ``y - r`` with nothing removed.

    **Bands.** The error's power is split between three bands: below, inside and above the
    reference's band. ``band_hz`` gives that band; by default it is estimated from `r`: the bins
    between the 0.1 % and 99.9 % quantiles of its power, widened by half a bin (a sine's band is
    its bin and the two beside it; a multisine's, its lines). The shares come from a
    Hann-windowed periodogram of ``e``, which keeps a tone's power within two bins of it (a
    rectangular window leaks 1/f tails across the bands); they are scaled so that the squares of
    ``band_rms`` sum to ``rms_error ** 2``. The window weights the middle of the record more than
    its ends, so the shares undercount an error confined to its first or last few per cent (its
    RMS is still in ``rms_error``).

    **M_a on reversal-cut loops.** :func:`loop_distance` measures one closed loop of a periodic
    input, split at its turn. A random reference has no closed loops, but each of its reversals
    still turns one branch into the next; this measure is taken there:

    1. The reversals of ``r`` are its extrema confirmed by a move of at least ``min_excursion``
       away from them (a hysteresis of the cut; default ``relative`` times the reference's
       1st-99th percentile range), as in :func:`loops` but on ``r`` itself, not median-smoothed
       (a reference is noise-free). Branches run from one reversal to the next; the record's
       ends are not reversals, so the part before the first and after the last is left out.
    2. At each interior reversal the branch arriving and the branch leaving form a half-loop.
       Both are read outward from the turn over their common input span (from the turn's input
       to the nearer of the two far reversals), at ``n + 1`` input levels spaced as a sine
       sweeping that span in equal time steps. A branch that wiggles below the cut's hysteresis
       is read where it first reaches each level.
    3. The half-loop's value is eq. (21)'s sum of the output distances at those levels (the
       paths are paired at equal input, so the distance is the output difference).
    4. ``M_a`` is the mean of the half-loops' values weighted by their spans (a small reversal
       of a random reference weighs little, as its thin minor loop deserves); ``M_a_mean`` divides
       by ``n + 1``. With fewer than three reversals there is no half-loop and both are NaN.

    For a sine the levels are exactly the input values of eq. (21)'s time-wise points and every
    half-loop is a loop split at its turn, so ``M_a`` is :func:`loop_distance`'s: to rounding when
    a half period holds a multiple of ``n`` samples; where the points fall between samples the two
    interpolate differently (this one at a level's crossing, eq. (21) at a fraction of the time),
    and at coarse sampling, where the output near a turn is far from linear in the input, eq.
    (21)'s points are the nearer to the continuous value: on a lagging ellipse this M_a is 1.3e-3
    (relative) below it at 100 samples per period and 5.8e-3 at 50, eq. (21) 2.5e-4 and 1.2e-3
    (the two differ by 1.1e-3 and 4.6e-3). When a period is not a whole number of samples, the
    loops that
    :func:`loops` cuts start up to half a sample from the true minimum, which eq. (21)'s
    time-wise pairing reads as hysteresis (measured on a lagging ellipse: +2.9 % at 137.3 samples
    per period, +0.1 % at 1000.7); reading from the turn in input, this measure stays within
    4e-4 of the continuous value there. M_a is measured on ``y`` as given, not on the
    gain-corrected output, like the loop measures.

    Cost: a few numpy passes over the record, the reversals, and one native walk of the
    half-loops' branches (rust/core/src/halfloops.rs); on 1.24e5 samples 18 ms with 231
    reversals and 40 ms with 4664 (the numpy walk kept as the reference took 100 and 237 ms),
    finding the reversals included only for a new reference: the reference's part is reused when
    the next call measures another output against an equal reference.

    Parameters
    ----------
    r, y : array_like, shape (N,)
        Reference and output, N >= 3, same length, finite; ``r`` not constant.
    fs : float
        Sample rate in Hz.
    band_hz : (float, float), optional
        The reference's band, ``0 <= lo < hi <= fs / 2``; default: estimated from ``r``.
    n : int, default 100
        Segments per path (``n + 1`` points per half-loop), as in :func:`loop_distance`.
    min_excursion : float, optional
        The reversals' hysteresis in reference units (> 0).
    relative : float, default 0.02
        Used when ``min_excursion`` is not given: that fraction of the reference's robust range.

    Returns
    -------
    TrackingMeasures

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(4000) / 1000.0
    >>> r = np.sin(2 * np.pi * t)
    >>> m = tracking(r, 2.0 * r + 1.0, 1000.0)
    >>> round(m.gain, 12), round(m.offset, 12), m.rms_error < 1e-12
    (2.0, 1.0, True)
    >>> m = tracking(r, np.sin(2 * np.pi * t - 0.3), 1000.0)      # a lagging ellipse
    >>> round(m.M_a_mean, 3), m.n_loops
    (0.373, 6)
    """
    rr = as_1d(r, "r", min_len=3)
    yy = as_1d(y, "y", min_len=3)
    if rr.shape != yy.shape:
        raise ValueError(f"r and y must have the same length, got {rr.shape[0]} and {yy.shape[0]}")
    rate = positive(fs, "fs")
    nn = integer(n, "n", minimum=1)
    if nn > MAX_SEGMENTS:
        raise ValueError(f"n: must lie in [1, {MAX_SEGMENTS}] (segments per path), got {nn}")
    if np.ptp(rr) == 0.0:
        raise ValueError("r: the reference is constant; tracking needs a reference that moves")
    rel = positive(relative, "relative")
    excursion = None if min_excursion is None else positive(min_excursion, "min_excursion")

    # A power-of-two scale for each signal: exact, and no square, sum or difference below can
    # overflow or underflow whatever their sizes; the results are scaled back.
    sy = _pow2_scale(yy)
    ys = yy / sy
    sr, rs, thr, rev = _reference_part(rr, rel, excursion)
    lo, hi = _reference_band(rs, rate) if band_hz is None else _tracking_band(band_hz, rate)

    # the static map, on centred signals (one pass, no normal equations to lose digits in)
    # (sums of products, not np.dot: a BLAS dot may start threads, which cost 10 ms per call on
    # a loaded machine, and its result depends on the library's kernel and thread count)
    dr, dy = rs - np.mean(rs), ys - np.mean(ys)
    g = float(np.sum(dr * dy) / np.sum(dr * dr))
    gain = g * (sy / sr)
    offset = (float(np.mean(ys)) - g * float(np.mean(rs))) * sy
    e = dy - g * dr
    rms = float(np.sqrt(np.mean(e * e)))
    s = max(sr, sy)
    raw = ys * (sy / s) - rs * (sr / s)

    p = _hann_power(e)
    f = np.arange(p.shape[0]) * (rate / rr.shape[0])
    parts = np.array([np.sum(p[f < lo]), np.sum(p[(f >= lo) & (f <= hi)]), np.sum(p[f > hi])])
    total = float(np.sum(parts))
    band_rms = rms * np.sqrt(parts / total) if total > 0.0 else np.zeros(3)

    turns, spans, sums = _half_loops(rs, ys, rev, nn)
    m_a = float(np.sum(spans * sums) / np.sum(spans)) * sy if spans.size else float("nan")
    with np.errstate(over="ignore"):  # an eq. (21) sum of outputs near 1e308 is inf, honestly
        loop_sums = sums * sy
    return TrackingMeasures(
        rms_error=rms * sy, peak_error=float(np.max(np.abs(e))) * sy, gain=gain, offset=offset,
        raw_rms_error=float(np.sqrt(np.mean(raw * raw))) * s,
        raw_peak_error=float(np.max(np.abs(raw))) * s,
        band_edges_hz=np.array([0.0, lo, hi, rate / 2]), band_rms=band_rms * sy, M_a=m_a,
        M_a_mean=m_a / (nn + 1), n_loops=int(turns.shape[0]), loop_turns=turns, loop_spans=spans * sr,
        loop_M_a=loop_sums, n=nn,
    )
