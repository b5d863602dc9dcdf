"""Cubic B-spline basis of the generic stage's static maps, in numpy: scipy's numbers.

``spline_basis(x, knots)`` is ``BSpline(t, eye(k), 3)(x).T`` for the clamped knot vector of the
breakpoints `knots` (each end repeated three more times) and `x` inside their range, bit for
bit: the same interval search (the last interval holds its right end) and de Boor's recursion
with scipy's operations in scipy's order (``h[n-1] += w (t_b - x)``, ``h[n] = w (x - t_a)``,
``w = hh[n-1] / (t_b - t_a)``, a zero-length knot span skipped). With the identity as
coefficients scipy's sum over the k + 1 nonzero functions adds zeros to one value, so the basis
is de Boor's values themselves. It spares the fit the import of scipy.interpolate (with its
dependencies ~50 MB resident); tests/model/test_spectra.py checks the equality.
"""

from __future__ import annotations

import numpy as np

__all__ = ["spline_basis"]

_DEGREE = 3


def spline_basis(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(len(knots) + 2, len(x)) cubic B-spline basis on the increasing breakpoints `knots`;
    `x` is clamped to their range first (natively: `_native.bspline_basis`, the recursion below
    in Rust, ~10x faster; `_spline_basis_numpy` is the same in numpy)."""
    from .. import _native

    knots = np.asarray(knots, dtype=float)
    if knots.ndim != 1 or knots.size < 2 or not np.all(np.diff(knots) > 0):
        raise ValueError(f"knots: expected at least two increasing breakpoints, got {knots!r}")
    t = np.concatenate([[knots[0]] * _DEGREE, knots, [knots[-1]] * _DEGREE])
    xc = np.ascontiguousarray(np.clip(np.asarray(x, dtype=float).ravel(), knots[0], knots[-1]))
    if not np.isfinite(xc).all():  # pragma: no cover - the fit's sources are finite
        from scipy.interpolate import BSpline

        return np.ascontiguousarray(BSpline(t, np.eye(t.size - _DEGREE - 1), _DEGREE)(xc).T)
    return np.asarray(_native.bspline_basis(t, xc))


def _spline_basis_numpy(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """`spline_basis` in numpy (the reference the tests hold the native one to)."""
    k = _DEGREE
    knots = np.asarray(knots, dtype=float)
    if knots.ndim != 1 or knots.size < 2 or not np.all(np.diff(knots) > 0):
        raise ValueError(f"knots: expected at least two increasing breakpoints, got {knots!r}")
    t = np.concatenate([[knots[0]] * k, knots, [knots[-1]] * k])
    n_basis = t.size - k - 1
    xc = np.ascontiguousarray(np.clip(np.asarray(x, dtype=float).ravel(), knots[0], knots[-1]))
    # interval ell: t[ell] <= x < t[ell + 1], ell in [k, n_basis - 1] (the right end in the last)
    ell = np.clip(np.searchsorted(t, xc, side="right") - 1, k, n_basis - 1)
    h = np.zeros((k + 1, xc.size))
    h[0] = 1.0
    for j in range(1, k + 1):
        hh = h[:j].copy()
        h[0] = 0.0
        for n in range(1, j + 1):
            xb = t[ell + n]
            xa = t[ell + n - j]
            same = xb == xa
            w = hh[n - 1] / np.where(same, 1.0, xb - xa)
            h[n - 1] = np.where(same, h[n - 1], h[n - 1] + w * (xb - xc))
            h[n] = np.where(same, 0.0, w * (xc - xa))
    out = np.zeros((n_basis, xc.size))
    cols = np.arange(xc.size)
    for a in range(k + 1):
        out[ell - k + a, cols] = h[a]
    return out
