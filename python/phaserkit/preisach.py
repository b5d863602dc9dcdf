"""The Preisach hysteresis operator (a streaming object backed by Rust) and its relay basis.

A Preisach operator is a weighted sum of relays. Relay ``(alpha, beta)`` with ``alpha >= beta``
is +1 once the input ``u >= alpha`` and -1 once ``u <= beta``; in between it keeps its state.
The output is ``y = sum_k w_k r_k``, in ``[-W, W]`` with ``W`` the total weight.

The memory is the stack of alternating dominant input extrema (with wiping-out); the output is
evaluated through the Everett function, in O(1) amortised time per sample and without
allocation. See ``docs/preisach.md`` for the conventions (threshold ties, saturation, the stack
bound and the chatter tolerance).

Examples
--------
>>> import numpy as np
>>> from phaserkit import Preisach
>>> p = Preisach.uniform(-1.0, 1.0, n=20)
>>> y = p.process(np.sin(np.linspace(0, 4 * np.pi, 400)))
>>> bool(y.min() >= -1.0 and y.max() <= 1.0)
True
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple, Union

import numpy as np

from . import _native
from ._validate import as_1d, as_2d, integer, out_buffer, positive, real

__all__ = ["Preisach", "InversePreisach", "relay_basis", "gaussian_weights", "uniform_weights"]
# A masked array's fast path would read the values under its mask (checked as an exact type
# first: an isinstance test of a plain ndarray against np.ma costs a one-sample call ~0.1 us).
_MASKED = np.ma.MaskedArray

InitialLike = Union[str, Any]

_KINDS = ("negative", "positive", "demagnetised", "demagnetized")
_MAX_CAPACITY = _native.MAX_CAPACITY  # the core owns it (preisach::MAX_CAPACITY)
_MAX_TOTAL_WEIGHT = _native.MAX_TOTAL_WEIGHT  # likewise (preisach::MAX_TOTAL_WEIGHT)
# Largest grid size n built here (n x n cells; 4096 is 128 MB of weights) and the most entries
# relay_basis returns (T x n(n+1)/2 float64; 2**28 is 2 GB): larger requests are refused.
MAX_GRID = 4096
MAX_BASIS_ENTRIES = 1 << 28
_MAX_SUBDIVISIONS = 32


def _initial_args(initial: InitialLike, demag_steps: Optional[int]) -> Tuple[str, Optional[np.ndarray], Optional[int]]:
    """Split `initial` into the native (kind, points, steps) triple, validating it."""
    steps = None if demag_steps is None else integer(demag_steps, "demag_steps", minimum=1)
    if steps is not None and steps > _MAX_CAPACITY:
        raise ValueError(f"demag_steps: must be <= {_MAX_CAPACITY}, got {steps}")
    if isinstance(initial, str):
        if initial not in _KINDS:
            raise ValueError(
                f"initial: expected 'negative', 'positive', 'demagnetised' or an array of turning points, got {initial!r}"
            )
        return ("demagnetised" if initial.startswith("demagneti") else initial), None, steps
    return "points", as_1d(initial, "initial"), steps


class Preisach:
    """Streaming Preisach hysteresis operator.

    Build one with :meth:`from_relays`, :meth:`from_density`, :meth:`gaussian` or
    :meth:`uniform`; then :meth:`process` input blocks (the memory is carried across calls, so
    any chunking gives the same output).

    Inputs are clamped to :attr:`input_range` before they reach the memory: for a density the
    grid limits ``[u_min, u_max]`` (outside them the operator is saturated), for relays
    ``[min(beta), max(alpha)]``, outside which no relay changes.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import Preisach
    >>> p = Preisach.from_relays([0.5, 0.0], [-0.5, 0.0], [1.0, 2.0])
    >>> p.process(np.array([1.0, 0.2, -1.0, 0.2])).tolist()
    [3.0, 3.0, -3.0, 1.0]
    """

    __slots__ = ("_native", "_spec")

    def __init__(self, native: Any, spec: Optional[dict] = None) -> None:
        # Private: use the constructors below. `spec` is what pickling needs to rebuild.
        if not isinstance(native, _native.Preisach):
            raise TypeError("Preisach: use Preisach.from_relays, from_density, gaussian or uniform")
        self._native = native
        self._spec = spec

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_relays(
        cls,
        alpha: Any,
        beta: Any,
        weight: Any,
        *,
        initial: InitialLike = "negative",
        demag_steps: Optional[int] = None,
    ) -> "Preisach":
        """The discrete model: relays with thresholds ``alpha >= beta`` and weights ``>= 0``.

        Parameters
        ----------
        alpha, beta, weight : array_like, shape (K,)
            Up and down thresholds and weights of the K relays. Relay k is +1 once
            ``u >= alpha[k]`` and -1 once ``u <= beta[k]``. A relay with ``alpha == beta`` has
            no memory: it is +1 exactly when ``u >= alpha`` (the up rule wins at equality).
        initial : {"negative", "positive", "demagnetised"} or array_like, optional
            Initial state (also where :meth:`reset` returns): every relay -1 (default), every
            relay +1, AC-demagnetised (see ``docs/preisach.md``) or an input history applied
            from negative saturation (its dominant extrema are kept).
        demag_steps : int, optional
            Turning points of the demagnetising history (default ``2 (n_alpha + n_beta) + 2``).

        Returns
        -------
        Preisach

        Raises
        ------
        ValueError
            Shapes that differ, NaN/Inf, ``alpha < beta`` or negative weights (naming the
            argument and index).

        Examples
        --------
        >>> p = Preisach.from_relays([1.0], [-1.0], [1.0])
        >>> p.process([2.0, 0.0, -2.0]).tolist()
        [1.0, 1.0, -1.0]
        """
        a = as_1d(alpha, "alpha")
        b = as_1d(beta, "beta")
        w = as_1d(weight, "weight")
        nat = _native.Preisach.from_relays(a, b, w)
        spec = {"kind": "relays", "alpha": a.copy(), "beta": b.copy(), "weight": w.copy()}
        return cls._finish(nat, spec, initial, demag_steps, None, None)

    @classmethod
    def from_density(
        cls,
        weights: Any,
        u_min: float,
        u_max: float,
        *,
        reversible: Any = None,
        initial: InitialLike = "negative",
        demag_steps: Optional[int] = None,
        chatter_tol: float = 0.0,
        capacity: Optional[int] = None,
    ) -> "Preisach":
        """A piecewise-uniform density on a uniform N x N grid over ``[u_min, u_max]^2``.

        Parameters
        ----------
        weights : array_like, shape (N, N)
            ``weights[i, j]`` is the mass of cell i along alpha, j along beta; only the lower
            triangle ``i >= j`` may be non-zero. Each cell's mass is spread uniformly over its
            part with ``alpha >= beta`` (diagonal cells are triangles), so the output is
            continuous in the input.
        u_min, u_max : float
            Grid limits; inputs outside are clamped (the operator saturates).
        reversible : array_like, shape (N,), optional
            Mass on the line ``alpha = beta`` (uniform along each cell's diagonal): a
            single-valued part without memory.
        initial, demag_steps
            As in :meth:`from_relays` (default demagnetising history: ``2 N + 2`` points).
        chatter_tol : float, optional
            Extrema closer than this (input units) to the previous extremum of the same kind
            are merged (default 0: exact). Bounds the stack for endless decaying oscillations.
        capacity : int, optional
            Stack capacity in entries (default ``4 N + 64``); see ``docs/preisach.md`` for what
            happens when it is reached.

        Returns
        -------
        Preisach

        Raises
        ------
        ValueError
            Non-square weights, mass above the diagonal, negative or non-finite values,
            ``u_min >= u_max`` (naming the argument).

        Examples
        --------
        >>> import numpy as np
        >>> p = Preisach.from_density(np.tril(np.ones((10, 10))), -1.0, 1.0)
        >>> p.total_weight
        55.0
        """
        w = as_2d(weights, "weights")
        lo = real(u_min, "u_min")
        hi = real(u_max, "u_max")
        rev = None if reversible is None else as_1d(reversible, "reversible")
        nat = _native.Preisach.from_density(w, lo, hi, rev)
        spec = {
            "kind": "density",
            "weights": w.copy(),
            "u_min": lo,
            "u_max": hi,
            "reversible": None if rev is None else rev.copy(),
        }
        return cls._finish(nat, spec, initial, demag_steps, chatter_tol, capacity)

    @classmethod
    def gaussian(
        cls,
        u_min: float,
        u_max: float,
        n: int = 50,
        coercive_mean: Optional[float] = None,
        coercive_std: Optional[float] = None,
        interaction_std: Optional[float] = None,
        reversible: float = 0.0,
        total: float = 1.0,
        *,
        interaction_mean: Optional[float] = None,
        coercive_dist: str = "lognormal",
        initial: InitialLike = "negative",
        demag_steps: Optional[int] = None,
        chatter_tol: float = 0.0,
    ) -> "Preisach":
        """A Gaussian-type density in coercive/interaction coordinates (piezo, magnetic cores).

        With the coercive field ``c = (alpha - beta) / 2 >= 0`` and the interaction field
        ``m = (alpha + beta) / 2``, the density is ``f_c(c) * f_m(m)``: ``f_m`` normal,
        ``f_c`` lognormal (default) or a normal truncated to ``c >= 0`` (``"normal"``; with
        mean 0 it is half-normal). It is integrated over each grid cell and cut to the limiting
        triangle; see :func:`gaussian_weights`.

        Parameters
        ----------
        u_min, u_max : float
            Input range (grid limits). Defaults below use ``R = u_max - u_min``.
        n : int
            Grid size N.
        coercive_mean, coercive_std : float, optional
            Mean and standard deviation of c (defaults ``0.1 R`` and ``0.05 R``).
        interaction_std : float, optional
            Standard deviation of m (default ``0.15 R``).
        reversible : float
            Fraction of the total weight on ``alpha = beta`` (distributed like ``f_m``), in
            ``[0, 1]``.
        total : float
            Total weight W (the output spans ``[-W, W]``).
        interaction_mean : float, optional
            Mean of m (default: the centre of the range).
        coercive_dist : {"lognormal", "normal"}
        initial, demag_steps, chatter_tol
            As in :meth:`from_density`.

        Examples
        --------
        >>> p = Preisach.gaussian(-1.0, 1.0, n=30)
        >>> round(p.total_weight, 12)
        1.0
        """
        w, rev = gaussian_weights(
            u_min,
            u_max,
            n,
            coercive_mean=coercive_mean,
            coercive_std=coercive_std,
            interaction_mean=interaction_mean,
            interaction_std=interaction_std,
            reversible=reversible,
            total=total,
            coercive_dist=coercive_dist,
        )
        return cls.from_density(
            w,
            u_min,
            u_max,
            reversible=rev if rev.any() else None,
            initial=initial,
            demag_steps=demag_steps,
            chatter_tol=chatter_tol,
        )

    @classmethod
    def uniform(
        cls,
        u_min: float,
        u_max: float,
        n: int = 50,
        *,
        total: float = 1.0,
        reversible: float = 0.0,
        initial: InitialLike = "negative",
        demag_steps: Optional[int] = None,
    ) -> "Preisach":
        """A uniform density over the limiting triangle (total weight ``total``).

        ``reversible`` is the fraction of the weight put uniformly on ``alpha = beta``. The
        major loop of a uniform density is made of two parabolas.

        Examples
        --------
        >>> p = Preisach.uniform(0.0, 1.0, n=10, total=2.0)
        >>> round(float(p.process([1.0])[0]), 12)
        2.0
        """
        w, rev = uniform_weights(u_min, u_max, n, total=total, reversible=reversible)
        return cls.from_density(
            w, u_min, u_max, reversible=rev if rev.any() else None, initial=initial, demag_steps=demag_steps
        )

    @classmethod
    def _finish(
        cls,
        nat: Any,
        spec: dict,
        initial: InitialLike,
        demag_steps: Optional[int],
        chatter_tol: Optional[float],
        capacity: Optional[int],
    ) -> "Preisach":
        if capacity is not None:
            cap = integer(capacity, "capacity", minimum=8)
            if cap > _MAX_CAPACITY:
                raise ValueError(f"capacity: must lie in [8, {_MAX_CAPACITY}], got {cap}")
            nat.set_capacity(cap)
        if chatter_tol is not None:
            tol = real(chatter_tol, "chatter_tol")
            if tol < 0:
                raise ValueError(f"chatter_tol: must be >= 0, got {tol!r}")
            if tol > 0:
                nat.set_chatter_tol(tol)
        kind, points, steps = _initial_args(initial, demag_steps)
        if kind != "negative":
            nat.set_initial(kind, points, steps)
        return cls(nat, spec)

    # ------------------------------------------------------------------ streaming
    def process(self, u: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Run the operator over a block of inputs; the memory is carried to the next call.

        Parameters
        ----------
        u : array_like, shape (T,)
            Inputs (finite). Values outside :attr:`input_range` are clamped.
        out : ndarray, shape (T,), float64, optional
            Buffer for the output (may be ``u`` itself); returned.

        Returns
        -------
        ndarray, shape (T,)

        Raises
        ------
        ValueError
            NaN or Inf in ``u`` (naming the first bad index); the state is left as it was.

        Examples
        --------
        >>> p = Preisach.uniform(-1.0, 1.0, n=8)
        >>> y1 = p.process([0.5, -0.5]); y2 = p.process([0.25])
        >>> y1.shape, y2.shape
        ((2,), (1,))
        """
        if type(u) is not np.ndarray and isinstance(u, _MASKED):
            u = as_1d(u, "u", finite=False)
        try:
            # Fast path: a contiguous float64 1-D array goes straight to Rust, which checks
            # finiteness and the `out` buffer before touching the state.
            return self._native.process(u, out)  # type: ignore[no-any-return]
        except TypeError:
            pass
        x = as_1d(u, "u")
        buf = out_buffer(out, x.shape[0])
        return self._native.process(x, buf)  # type: ignore[no-any-return]

    def step(self, u: float) -> float:
        """One sample as a Python float (the cheapest call for sample-by-sample loops).

        Examples
        --------
        >>> Preisach.from_relays([0.0], [0.0], [1.0]).step(0.5)
        1.0
        """
        return self.process_sample(u)

    def process_sample(self, u: float) -> float:
        """One sample in, one out (the streaming vocabulary's name for :meth:`step`).

        Any real scalar: a Python float or a numpy floating scalar goes straight to the native
        call, which refuses NaN and Inf (ValueError); others (ints, fractions) are checked and
        converted first.

        Examples
        --------
        >>> Preisach.from_relays([0.0], [0.0], [1.0]).process_sample(np.float32(0.5))
        1.0
        """
        # Written out in each class rather than shared: a helper function would double the
        # cost of the call this path exists to make cheap.
        try:
            return self._native.process_sample(u)  # type: ignore[no-any-return]
        except TypeError:
            pass  # not a floating scalar: checked below (outside the handler: no chained traceback)
        return self._native.process_sample(real(u, "u"))  # type: ignore[no-any-return]

    def reset(self) -> None:
        """Return to the initial state.

        Examples
        --------
        >>> p = Preisach.uniform(-1.0, 1.0, n=4); _ = p.process([1.0]); p.reset(); p.output
        -1.0
        """
        self._native.reset()

    def state(self) -> np.ndarray:
        """A copy of the memory: the turning points, oldest first (see :meth:`memory`).

        Examples
        --------
        >>> p = Preisach.uniform(-1.0, 1.0, n=4); _ = p.process([0.8, -0.3])
        >>> q = Preisach.uniform(-1.0, 1.0, n=4); q.set_state(p.state()); q.output == p.output
        True
        """
        return np.asarray(self._native.state())

    def set_state(self, s: Any) -> None:
        """Restore a memory returned by :meth:`state` (copied; validated first).

        Raises
        ------
        ValueError
            If ``s`` is not a memory this operator can hold (turning points must alternate,
            maxima strictly decreasing and minima strictly increasing, inside the input range);
            the state is then unchanged.
        """
        self._native.set_state(as_1d(s, "state"))

    def memory(self) -> np.ndarray:
        """The current turning points (a copy), oldest first.

        The first is a maximum; they alternate; maxima strictly decrease and minima strictly
        increase; the last is the current (clamped) input. Empty in negative saturation.

        Examples
        --------
        >>> p = Preisach.uniform(-1.0, 1.0, n=4)
        >>> _ = p.process([0.9, -0.6, 0.4, 0.1]); p.memory().tolist()
        [0.9, -0.6, 0.4, 0.1]
        """
        return np.asarray(self._native.memory())

    @property
    def output(self) -> float:
        """The current output (before any input: ``-W``, or the initial state's output)."""
        return float(self._native.output())

    @property
    def total_weight(self) -> float:
        """Total weight W; the output lies in ``[-W, W]``."""
        return float(self._native.total_weight())

    @property
    def input_range(self) -> Tuple[float, float]:
        """Inputs are clamped to this ``(lo, hi)`` before they reach the memory."""
        lo, hi = self._native.input_range()
        return float(lo), float(hi)

    @property
    def grid_size(self) -> Optional[int]:
        """N for a density model, None for relays."""
        g = self._native.grid_size()
        return None if g is None else int(g)

    @property
    def n_cells(self) -> Optional[int]:
        """The model's parameters: the relays of :meth:`from_relays`, the N (N + 1) / 2 cells of
        a density; None for an operator built without a recorded model.

        Examples
        --------
        >>> Preisach.uniform(-1.0, 1.0, n=4).n_cells
        10
        """
        g = self.grid_size
        if g is not None:
            return g * (g + 1) // 2
        if self._spec is None or "weight" not in self._spec:
            return None
        return int(np.asarray(self._spec["weight"]).size)

    @property
    def capacity(self) -> int:
        """Stack capacity in entries (the bound on the memory length plus one)."""
        return int(self._native.capacity())

    @property
    def chatter_tol(self) -> float:
        """Chatter tolerance (input units); always 0 for relays."""
        return float(self._native.chatter_tol())

    # ------------------------------------------------------------------ inverse
    def inverse(self, linear_gain: float = 0.0) -> "InversePreisach":
        """The streaming inverse of ``y = P(u) + linear_gain * u`` on the current memory.

        The operator is copied with its memory as it is now; the inverse then drives its own
        copy with the inputs it produces (see :class:`InversePreisach`).

        Parameters
        ----------
        linear_gain : float, optional
            Gain g >= 0 of a linear part in parallel (default 0: the operator alone).

        Returns
        -------
        InversePreisach

        Raises
        ------
        ValueError
            ``linear_gain`` negative or not finite.

        Examples
        --------
        >>> p = Preisach.uniform(-1.0, 1.0, n=20)
        >>> inv = p.inverse()
        >>> u = inv.process([0.5, -0.2])
        >>> bool(np.allclose(p.process(u), [0.5, -0.2], atol=1e-12))
        True
        """
        g = positive(linear_gain, "linear_gain", allow_zero=True)
        return InversePreisach(_native.InversePreisach(self._native, g), self._spec)

    # ------------------------------------------------------------------ copies and pickling
    def copy(self) -> "Preisach":
        """An independent copy (same model, same memory)."""
        return Preisach(self._native.copy(), self._spec)

    def __copy__(self) -> "Preisach":
        return self.copy()

    def __deepcopy__(self, memo: dict) -> "Preisach":
        return self.copy()

    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]:
        if self._spec is None:
            raise TypeError("this Preisach object was built without a spec and cannot be pickled")
        nat = self._native
        extra = {
            "capacity": int(nat.capacity()),
            "chatter_tol": float(nat.chatter_tol()),
            "initial_memory": np.asarray(nat.initial_memory()),
        }
        return (_rebuild, (self._spec, extra, self.state()))

    def __repr__(self) -> str:
        lo, hi = self.input_range
        n = self.grid_size
        kind = "relays" if n is None else f"density {n}x{n}"
        return f"Preisach({kind} on [{lo:g}, {hi:g}], total_weight={self.total_weight:g}, memory={len(self.memory())})"


def _rebuild(spec: dict, extra: dict, state: np.ndarray) -> Preisach:
    """Unpickle: rebuild the model, its settings, its initial state, then its memory."""
    # a pickle is data from outside: its layout is checked before anything is built (a corrupted
    # one raised KeyError here)
    kind = spec.get("kind") if isinstance(spec, dict) else None
    keys = _SPEC_KEYS.get(kind) if isinstance(kind, str) else None
    if keys is None or set(spec) != keys:
        got = sorted(map(str, spec)) if isinstance(spec, dict) else type(spec).__name__
        raise ValueError(f"state: a Preisach pickle's spec holds 'kind' ('relays' or 'density') and its arguments, got {got}")
    if not isinstance(extra, dict) or set(extra) != _EXTRA_KEYS:
        got = sorted(map(str, extra)) if isinstance(extra, dict) else type(extra).__name__
        raise ValueError(f"state: a Preisach pickle's settings hold {sorted(_EXTRA_KEYS)}, got {got}")
    if kind == "relays":
        nat = _native.Preisach.from_relays(spec["alpha"], spec["beta"], spec["weight"])
    else:
        nat = _native.Preisach.from_density(spec["weights"], spec["u_min"], spec["u_max"], spec["reversible"])
    cap = integer(extra["capacity"], "capacity", minimum=8)
    if cap > _MAX_CAPACITY:
        raise ValueError(f"capacity: must lie in [8, {_MAX_CAPACITY}], got {cap}")
    nat.set_capacity(cap)
    tol = real(extra["chatter_tol"], "chatter_tol")
    if tol > 0:
        nat.set_chatter_tol(tol)
    init = as_1d(extra["initial_memory"], "initial")
    if init.size:
        nat.set_initial("points", init, None)
    nat.set_state(as_1d(state, "state"))
    return Preisach(nat, spec)


class InversePreisach:
    """Streaming inverse of a Preisach operator: the input that makes ``P(u) + g u`` a target.

    Made by :meth:`Preisach.inverse`. For each target ``y`` it returns the input ``u`` at which
    the output branch leaving the current memory (rising for a target above the current
    output, falling below it) reaches ``y = P(u) + g u``, and feeds that ``u`` to its own copy
    of the operator, so its memory follows the inputs it produced: a forward operator fed the
    returned inputs holds the same memory, bitwise, across any chunking. The streaming
    contract: ``process(y_target, out=None)`` carries the memory across calls (any chunking
    gives the same output bitwise), ``process_sample``, ``reset``, ``state`` / ``set_state``
    (copies), pickling; long blocks release the GIL.

    Notes
    -----
    * Densities (:meth:`Preisach.from_density`, continuous output): exact, ``P(u) + g u``
      equals the target to rounding (well within 1e-9 of the output span) for every target in
      :attr:`output_range`. On a plateau (cells without mass) the nearest input reaching the
      target is taken; a target at the current output does not move the input.
    * Relays (:meth:`Preisach.from_relays`, steps in the output): the smallest move reaching the
      target: rising, the smallest input with ``P(u) + g u >= y``; falling, the largest with
      ``P(u) + g u <= y`` (a threshold, or with ``g > 0`` a point inside a level). Levels within
      ``1e-12`` of the output span of the target count as reaching it.
    * Reachable targets: every branch ends in saturation, so from any memory the outputs
      reachable are :attr:`output_range` ``= [-W + g lo, W + g hi]`` with ``(lo, hi)`` the
      operator's :attr:`Preisach.input_range` (the grid limits, or the relay thresholds' range);
      with ``g > 0`` inputs stay in that range too. A target beyond it by more than ``1e-12`` of
      the span is clamped to the end of the input range in its direction and counted in
      :attr:`clamped`.
    * :meth:`reset` returns to the operator's initial state (where :meth:`Preisach.reset`
      returns, not the memory the inverse was made on) and zeroes :attr:`clamped`.
    * With a chatter tolerance the inverse follows the operator's merges of near-equal extrema
      (exact as well). A stack that fills up (compaction: far above the default capacity's use)
      changes the memory at a reversal in a way the inverse does not model; it stays in step
      with the forward operator, but is then off by that approximation.

    Examples
    --------
    >>> import numpy as np
    >>> p = Preisach.gaussian(-1.0, 1.0, n=40)
    >>> _ = p.process([0.8, -0.3])               # some memory
    >>> inv = p.inverse()
    >>> y = 0.4 * np.sin(np.linspace(0, 6, 200))
    >>> u = inv.process(y)
    >>> float(np.max(np.abs(p.process(u) - y))) < 1e-12
    True
    """

    __slots__ = ("_native", "_spec")

    def __init__(self, native: Any, spec: Optional[dict] = None) -> None:
        # Private: use Preisach.inverse(). `spec` is the operator's, for pickling.
        if not isinstance(native, _native.InversePreisach):
            raise TypeError("InversePreisach: use Preisach.inverse()")
        self._native = native
        self._spec = spec

    def process(self, y_target: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        """The inputs reaching a block of targets; the memory is carried to the next call.

        Parameters
        ----------
        y_target : array_like, shape (T,)
            Targets (finite). Those outside :attr:`output_range` are clamped.
        out : ndarray, shape (T,), float64, optional
            Buffer for the inputs (may be ``y_target`` itself); returned.

        Returns
        -------
        ndarray, shape (T,)
            The inputs, inside :attr:`input_range`.

        Raises
        ------
        ValueError
            NaN or Inf in ``y_target`` (naming the first bad index); the state is then unchanged.

        Examples
        --------
        >>> inv = Preisach.uniform(-1.0, 1.0, n=10).inverse()
        >>> inv.process([2.0, 1.0]).tolist(), inv.clamped
        ([1.0, 1.0], 1)
        """
        if type(y_target) is not np.ndarray and isinstance(y_target, _MASKED):
            y_target = as_1d(y_target, "y_target", finite=False)
        try:
            # Fast path: a float or a contiguous float64 1-D array goes straight to Rust, which
            # checks finiteness and `out` before touching the state.
            return self._native.process(y_target, out)  # type: ignore[no-any-return]
        except TypeError:
            pass
        except ValueError:
            # Native refuses out=y_target (two distinct buffers needed); copy below. (numpy says
            # empty views share no memory; the native borrow check may still see one)
            if out is None or not isinstance(out, np.ndarray) or not (out.size == 0 or np.may_share_memory(y_target, out)):
                raise
        a = as_1d(y_target, "y_target", finite=False)
        buf = out_buffer(out, a.shape[0])
        if buf is not None and (buf.size == 0 or np.may_share_memory(a, buf)):
            a = a.copy()
        return self._native.process(a, buf)  # type: ignore[no-any-return]

    def process_sample(self, y_target: float) -> float:
        """One target in, one input out (any real scalar; NaN and Inf raise ValueError).

        Examples
        --------
        >>> inv = Preisach.uniform(-1.0, 1.0, n=10).inverse()
        >>> inv.process_sample(1.0)
        1.0
        """
        try:
            return self._native.process_sample(y_target)  # type: ignore[no-any-return]
        except TypeError:
            pass  # not a floating scalar: checked below (outside the handler: no chained traceback)
        return self._native.process_sample(real(y_target, "y_target"))  # type: ignore[no-any-return]

    def reset(self) -> None:
        """Back to the operator's initial state; :attr:`clamped` back to 0."""
        self._native.reset()

    def state(self) -> np.ndarray:
        """A copy of the memory: the operator copy's turning points (as :meth:`Preisach.state`).

        A forward operator's state is accepted by :meth:`set_state` and vice versa.
        """
        return np.asarray(self._native.state())

    def set_state(self, s: Any) -> None:
        """Restore a memory (copied; validated as :meth:`Preisach.set_state` does).

        :attr:`clamped` is kept. A refused state raises ValueError naming ``state`` and leaves
        the inverse as it was.
        """
        self._native.set_state(as_1d(s, "state"))

    def operator(self) -> Preisach:
        """A copy of the operator the inverse drives, memory included.

        Examples
        --------
        >>> inv = Preisach.uniform(-1.0, 1.0, n=10).inverse()
        >>> u = inv.process([0.3]); round(inv.operator().output, 12)
        0.3
        """
        return Preisach(self._native.operator(), self._spec)

    @property
    def clamped(self) -> int:
        """Targets out of reach (clamped) since construction or :meth:`reset`."""
        return int(self._native.clamped)

    @property
    def linear_gain(self) -> float:
        """The gain g of ``y = P(u) + g u``."""
        return float(self._native.linear_gain)

    @property
    def input(self) -> float:
        """The current input (the last one produced; the lower input limit in negative saturation)."""
        return float(self._native.input)

    @property
    def input_range(self) -> Tuple[float, float]:
        """The operator's input range; every input produced lies in it."""
        lo, hi = self._native.input_range()
        return float(lo), float(hi)

    @property
    def output_range(self) -> Tuple[float, float]:
        """Targets reachable from any memory: ``(-W + g lo, W + g hi)``."""
        lo, hi = self._native.output_range()
        return float(lo), float(hi)

    def copy(self) -> "InversePreisach":
        """An independent copy (same memory and count)."""
        return InversePreisach(self._native.copy(), self._spec)

    def __copy__(self) -> "InversePreisach":
        return self.copy()

    def __deepcopy__(self, memo: dict) -> "InversePreisach":
        return self.copy()

    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]:
        # The operator pickles itself (model, settings, initial state, memory).
        return (_rebuild_inverse, (self.operator(), self.linear_gain, self.clamped))

    def __repr__(self) -> str:
        return f"InversePreisach(of {self.operator()!r}, linear_gain={self.linear_gain:g}, clamped={self.clamped})"


def _rebuild_inverse(op: Preisach, linear_gain: float, clamped: int) -> InversePreisach:
    """Unpickle: the inverse of the rebuilt operator (its memory is the inverse's), its count."""
    if not isinstance(op, Preisach):
        raise TypeError(f"state: an InversePreisach pickle holds a Preisach, got {type(op).__name__}")
    inv = op.inverse(linear_gain)
    inv._native.set_clamped(integer(clamped, "clamped", minimum=0))
    return inv


# what a pickle's spec and settings hold (Preisach.__reduce__ writes them)
_SPEC_KEYS = {"relays": {"kind", "alpha", "beta", "weight"}, "density": {"kind", "weights", "u_min", "u_max", "reversible"}}
_EXTRA_KEYS = {"capacity", "chatter_tol", "initial_memory"}


# ---------------------------------------------------------------------- densities
def _check_range(u_min: float, u_max: float) -> Tuple[float, float]:
    lo = real(u_min, "u_min")
    hi = real(u_max, "u_max")
    if not lo < hi:
        raise ValueError(f"u_max: must be > u_min, got u_min={lo!r}, u_max={hi!r}")
    return lo, hi


def _grid_n(n: Any, name: str = "n") -> int:
    v = integer(n, name, minimum=1)
    if v > MAX_GRID:
        raise ValueError(f"{name}: must lie in [1, {MAX_GRID}] (the grid has n x n cells), got {v}")
    return v


def _total(x: float) -> float:
    """The total weight of a parametric density: > 0 and small enough that twice it is finite."""
    tot = real(x, "total")
    if tot <= 0:
        raise ValueError(f"total: must be > 0, got {tot!r}")
    if not tot <= _MAX_TOTAL_WEIGHT:
        raise ValueError(
            f"total: must be <= {_MAX_TOTAL_WEIGHT:.3g} (the output swings by twice the total weight when every relay "
            f"switches, which must stay finite), got {tot!r}"
        )
    return tot


def _fraction(x: float, name: str) -> float:
    v = real(x, name)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: must lie in [0, 1] (a fraction of the total weight), got {v!r}")
    return v


def _sub_points(n: int, lo: float, hi: float, s: int) -> np.ndarray:
    """Sub-cell midpoints along one axis: shape (n, s)."""
    h = (hi - lo) / n
    return lo + h * (np.arange(n)[:, None] + (np.arange(s)[None, :] + 0.5) / s)


def _normal_pdf(x: np.ndarray, mu: float, sd: float) -> np.ndarray:
    return np.exp(-0.5 * ((x - mu) / sd) ** 2)


def gaussian_weights(
    u_min: float,
    u_max: float,
    n: int = 50,
    *,
    coercive_mean: Optional[float] = None,
    coercive_std: Optional[float] = None,
    interaction_mean: Optional[float] = None,
    interaction_std: Optional[float] = None,
    reversible: float = 0.0,
    total: float = 1.0,
    coercive_dist: str = "lognormal",
    subdivisions: int = 8,
) -> Tuple[np.ndarray, np.ndarray]:
    """Cell masses of the Gaussian-type density of :meth:`Preisach.gaussian`.

    Each cell's mass is the density integrated over its part with ``alpha >= beta`` (midpoint
    rule on ``subdivisions``^2 sub-cells; diagonal sub-cells count half), normalised so the
    grid holds ``total * (1 - reversible)`` and the diagonal ``total * reversible``.

    Returns
    -------
    weights : ndarray, shape (n, n)
        Lower-triangular cell masses.
    reversible : ndarray, shape (n,)
        Mass on ``alpha = beta`` per cell.

    Examples
    --------
    >>> w, r = gaussian_weights(-1.0, 1.0, 10, reversible=0.2)
    >>> round(float(w.sum()), 12), round(float(r.sum()), 12)
    (0.8, 0.2)
    """
    lo, hi = _check_range(u_min, u_max)
    n = _grid_n(n)
    s = integer(subdivisions, "subdivisions", minimum=1)
    if s > _MAX_SUBDIVISIONS:
        raise ValueError(f"subdivisions: must lie in [1, {_MAX_SUBDIVISIONS}], got {s}")
    rng = hi - lo
    cm = 0.1 * rng if coercive_mean is None else real(coercive_mean, "coercive_mean")
    cs = 0.05 * rng if coercive_std is None else real(coercive_std, "coercive_std")
    mm = 0.5 * (lo + hi) if interaction_mean is None else real(interaction_mean, "interaction_mean")
    ms = 0.15 * rng if interaction_std is None else real(interaction_std, "interaction_std")
    if cs <= 0:
        raise ValueError(f"coercive_std: must be > 0, got {cs!r}")
    if ms <= 0:
        raise ValueError(f"interaction_std: must be > 0, got {ms!r}")
    rev_frac = _fraction(reversible, "reversible")
    tot = _total(total)
    if coercive_dist == "lognormal":
        if cm <= 0:
            raise ValueError(f"coercive_mean: must be > 0 for a lognormal, got {cm!r}")
        ratio = cs / cm
        if not 1e-6 <= ratio <= 1e6:
            raise ValueError(
                f"coercive_std: the ratio coercive_std / coercive_mean must lie in [1e-6, 1e6] for a lognormal, got {ratio!r}"
            )
        sig2 = math.log1p(ratio**2)
        mu_ln = math.log(cm) - 0.5 * sig2

        def f_c(c: np.ndarray) -> np.ndarray:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.exp(-((np.log(c) - mu_ln) ** 2) / (2 * sig2)) / c
            return np.where(c > 0, v, 0.0)

    elif coercive_dist == "normal":
        if cm < 0:
            raise ValueError(f"coercive_mean: must be >= 0, got {cm!r}")

        def f_c(c: np.ndarray) -> np.ndarray:
            return np.where(c >= 0, _normal_pdf(c, cm, cs), 0.0)

    else:
        raise ValueError(f"coercive_dist: expected 'lognormal' or 'normal', got {coercive_dist!r}")

    pts = _sub_points(n, lo, hi, s)  # (n, s)
    # a[i, p], b[j, q] -> density on (i, p, j, q), a block of alpha rows at a time (only the
    # columns j <= i the lower triangle keeps): about 2**20 sub-cells per block, so the
    # temporaries stay a few MB instead of several n x s x n x s arrays
    w = np.zeros((n, n))
    rows = max(1, (1 << 20) // (s * s * n))
    # extreme parameters underflow to 0 (then "no mass" below) rather than warn
    with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
        for i0 in range(0, n, rows):
            i1 = min(i0 + rows, n)
            a = pts[i0:i1, :, None, None]
            b = pts[None, None, :i1, :]
            c = (a - b) / 2.0
            m = (a + b) / 2.0
            dens = f_c(np.maximum(c, 0.0)) * _normal_pdf(m, mm, ms)
            share = np.where(c > 0, 1.0, np.where(c == 0, 0.5, 0.0))
            w[i0:i1, :i1] = (dens * share).sum(axis=(1, 3))
    w = np.tril(w)
    if not np.all(np.isfinite(w)):
        raise ValueError("gaussian: the parameters give a non-finite density; check coercive_* and interaction_*")
    grid_total = tot * (1.0 - rev_frac)
    if w.sum() <= 0 and grid_total > 0:
        raise ValueError("gaussian: the density has no mass on the grid; widen the parameters or the range")
    # shares of the mass first, then the mass (grid_total / w.sum() overflows for a total near the
    # float range or a density of little mass)
    w = w / w.sum() * grid_total if w.sum() > 0 else w
    rev = np.zeros(n)
    if rev_frac > 0:
        with np.errstate(over="ignore", under="ignore"):
            rv = _normal_pdf(pts, mm, ms).sum(axis=1)
        if not rv.sum() > 0:
            raise ValueError("reversible: the interaction density has no mass on the grid; widen interaction_std")
        rev = rv / rv.sum() * (tot * rev_frac)
    return w, rev


def uniform_weights(
    u_min: float, u_max: float, n: int = 50, *, total: float = 1.0, reversible: float = 0.0
) -> Tuple[np.ndarray, np.ndarray]:
    """Cell masses of a uniform density over the limiting triangle (and a uniform diagonal).

    Examples
    --------
    >>> w, r = uniform_weights(0.0, 1.0, 3)
    >>> w * 4.5
    array([[0.5, 0. , 0. ],
           [1. , 0.5, 0. ],
           [1. , 1. , 0.5]])
    """
    _check_range(u_min, u_max)
    n = _grid_n(n)
    rev_frac = _fraction(reversible, "reversible")
    tot = _total(total)
    w = np.tril(np.ones((n, n))) - 0.5 * np.eye(n)
    # shares of the total first, then the total: total / w.sum() would overflow for a total near
    # the float range (1.7e308 / 0.5 at n = 1)
    w = w / w.sum() * (tot * (1.0 - rev_frac))
    rev = np.full(n, tot * rev_frac / n)
    return w, rev


# ---------------------------------------------------------------------- basis
def relay_basis(
    u: Any,
    n: int,
    u_min: float,
    u_max: float,
    *,
    initial: InitialLike = "negative",
    demag_steps: Optional[int] = None,
) -> np.ndarray:
    """Outputs of every unit-mass cell of an n x n density grid along the input ``u``.

    Column c is the output of cell (i, j), ``i >= j``, taken in row-major order of the lower
    triangle (``np.tril_indices(n)``), with unit mass spread as in
    :meth:`Preisach.from_density`. Hence
    ``relay_basis(u, n, lo, hi) @ W[np.tril_indices(n)]`` equals
    ``Preisach.from_density(W, lo, hi).process(u)`` (up to rounding) for any lower-triangular
    ``W``: a linear model for fitting densities (e.g. NNLS).

    Parameters
    ----------
    u : array_like, shape (T,)
        Inputs (finite); clamped to ``[u_min, u_max]``.
    n : int
        Grid size.
    u_min, u_max : float
        Grid limits.
    initial, demag_steps
        Initial state, as in :meth:`Preisach.from_density`.

    Returns
    -------
    ndarray, shape (T, n (n + 1) / 2)
        Entries in ``[-1, 1]``.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.sin(np.linspace(0, 6, 50))
    >>> B = relay_basis(u, 4, -1.0, 1.0)
    >>> W = np.tril(np.ones((4, 4)))
    >>> y = Preisach.from_density(W, -1.0, 1.0).process(u)
    >>> bool(np.allclose(B @ W[np.tril_indices(4)], y))
    True
    """
    x = as_1d(u, "u")
    n = _grid_n(n)
    lo, hi = _check_range(u_min, u_max)
    entries = x.shape[0] * (n * (n + 1) // 2)
    if entries > MAX_BASIS_ENTRIES:
        raise ValueError(
            f"n: {n} gives {n * (n + 1) // 2} cells, a {x.shape[0]} x {n * (n + 1) // 2} basis of {entries} "
            f"entries; at most {MAX_BASIS_ENTRIES} are built (lower n or pass fewer samples u)"
        )
    kind, points, steps = _initial_args(initial, demag_steps)
    return np.asarray(_native.relay_basis(x, n, lo, hi, kind, points, steps))
