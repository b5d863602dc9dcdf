"""Derivative-free one-dimensional search on a bracket (golden-section).

Private: shared by the numerics that need a cheap 1-D minimisation of a function that is
unimodal enough on a known interval (the design's placement searches; the model's structure
search can use it too). Nothing here imports scipy.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

__all__ = ["GoldenSection", "golden_section"]

# 1 / golden ratio: each step keeps this fraction of the bracket and reuses one evaluation
_RATIO = (math.sqrt(5.0) - 1) / 2


class GoldenSection(NamedTuple):
    """The outcome of :func:`golden_section`.

    Attributes
    ----------
    lo, hi : the final bracket (the minimiser lies inside for a unimodal function).
    x, fx : the better of the two interior points evaluated last and its value (the smaller
        value; the upper point on a tie).
    """

    lo: float
    hi: float
    x: float
    fx: float

    @property
    def midpoint(self) -> float:
        """The centre of the final bracket, 0.5 * (lo + hi)."""
        return 0.5 * (self.lo + self.hi)


def golden_section(fun: Callable[[float], float], lo: float, hi: float, iters: int = 60) -> GoldenSection:
    """Minimise `fun` on [lo, hi] by golden-section search, in exactly ``iters + 2`` evaluations.

    The two interior points lo + (1 - r)(hi - lo) and lo + r (hi - lo), r = (sqrt(5) - 1) / 2,
    are evaluated first; each of the `iters` steps then drops the part of the bracket beyond the
    worse point (the lower one is kept when fun(c) < fun(d), else the upper one) and evaluates one
    new point. The sequence of evaluations depends only on the comparisons, so a caller that
    records every evaluation (a cache of scores) sees the same points each time.

    Parameters
    ----------
    fun : the objective, called with floats inside (lo, hi).
    lo, hi : the bracket, lo < hi.
    iters : number of reduction steps (the bracket shrinks by r ** iters); 60 reaches rounding
        level for brackets of order one.

    Returns
    -------
    GoldenSection
        The final bracket (``.midpoint`` is its centre) and the best interior point with its value.

    Example
    -------
    >>> r = golden_section(lambda x: (x - 1.0) ** 2, 0.0, 3.0)
    >>> round(r.midpoint, 9), round(r.x, 6)
    (1.0, 1.0)
    """
    a, b = lo, hi
    c, d = b - _RATIO * (b - a), a + _RATIO * (b - a)
    fc, fd = fun(c), fun(d)
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _RATIO * (b - a)
            fc = fun(c)
        else:
            a, c, fc = c, d, fd
            d = a + _RATIO * (b - a)
            fd = fun(d)
    x, fx = (c, fc) if fc < fd else (d, fd)
    return GoldenSection(a, b, x, fx)
