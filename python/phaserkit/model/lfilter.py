"""`lfilter`: `scipy.signal.lfilter` along the last axis, bit for bit, natively.

The generic stage filters thousands of regressors per fit (Steiglitz-McBride iterations, the
lags and all-pole filters of the static maps, the creep columns); scipy's loop was a sixth of the
fit's time. The native loop (`_native.lfilter_rows`, core `lfilter.rs`) repeats scipy's direct
form II transposed step for step, so the searches see the same numbers and make the same choices;
it runs several rows side by side, and it needs no import of scipy.signal.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

__all__ = ["lfilter", "sosfilt", "sosfilt_zi", "lfilter_zi"]


def lfilter(b: Any, a: Any, x: Any, zi: Optional[Any] = None) -> np.ndarray:
    """``scipy.signal.lfilter(b, a, x, axis=-1, zi=zi)`` (its first result when `zi` is given)
    for 1-D or 2-D `x`, `a` with at least two coefficients (or `a` and `b` with one each).

    `zi` holds ``m - 1`` delays per row, m = max(len(a), len(b)): shape ``(m - 1,)`` for a 1-D
    `x`, ``(rows, m - 1)`` for a 2-D one."""
    from .. import _native

    b = np.ascontiguousarray(b, dtype=np.float64).ravel()
    a = np.ascontiguousarray(a, dtype=np.float64).ravel()
    if a.size == 1 and b.size > 1:
        raise ValueError(f"b: a filter with len(a) == 1 is an FIR convolution (scipy's other path); got {b.size} coefficients")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim not in (1, 2):
        raise ValueError(f"x: expected a 1-D or 2-D array, got shape {x.shape}")
    rows = np.ascontiguousarray(x.reshape(1, -1) if x.ndim == 1 else x)
    z = None if zi is None else np.ascontiguousarray(np.asarray(zi, dtype=np.float64).reshape(rows.shape[0], -1))
    y = _native.lfilter_rows(b, a, rows, z)
    return np.asarray(y.reshape(x.shape))


def sosfilt(sos: Any, x: Any, zi: Optional[Any] = None) -> np.ndarray:
    """``scipy.signal.sosfilt(sos, x, axis=-1, zi=zi)`` (its first result when `zi` is given)
    for 1-D or 2-D `x`, natively (`_native.sosfilt_rows`: scipy's section step, bit for bit).

    `zi` holds two states per section and row: shape ``(sections, 2)`` for a 1-D `x`,
    ``(sections, rows, 2)`` (scipy's layout along the last axis) for a 2-D one."""
    from .. import _native

    sos = np.ascontiguousarray(np.atleast_2d(np.asarray(sos, dtype=np.float64)))
    x = np.asarray(x, dtype=np.float64)
    if x.ndim not in (1, 2):
        raise ValueError(f"x: expected a 1-D or 2-D array, got shape {x.shape}")
    rows = np.ascontiguousarray(x.reshape(1, -1) if x.ndim == 1 else x)
    z = None
    if zi is not None:
        zi = np.asarray(zi, dtype=np.float64)
        want = (sos.shape[0], 2) if x.ndim == 1 else (sos.shape[0], rows.shape[0], 2)
        if zi.shape != want:
            raise ValueError(f"zi: expected shape {want}, got {zi.shape}")
        # scipy's (sections, rows, 2) to the native (rows, sections, 2)
        z = np.ascontiguousarray((zi[:, None, :] if x.ndim == 1 else zi).transpose(1, 0, 2))
    y = _native.sosfilt_rows(sos, rows, z)
    return np.asarray(y.reshape(x.shape))


def lfilter_zi(b: Any, a: Any) -> np.ndarray:
    """``scipy.signal.lfilter_zi(b, a)``, the same numbers: the delay state of `lfilter` in
    the steady state of a unit step, solved from ``zi = A zi + B`` with A the companion matrix of
    the monic denominator (no import of scipy)."""
    b = np.atleast_1d(np.asarray(b, dtype=np.float64))
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    if b.ndim != 1 or a.ndim != 1:
        raise ValueError("b, a: expected 1-D coefficient arrays")
    while a.shape[0] > 1 and a[0] == 0.0:
        a = a[1:]
    if a.size < 1 or a[0] == 0.0:
        raise ValueError("a: there must be at least one nonzero coefficient")
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    n = max(a.size, b.size)
    a = np.concatenate([a, np.zeros(n - a.size)])
    b = np.concatenate([b, np.zeros(n - b.size)])
    if n == 1:
        return np.zeros(0)
    # companion matrix: first row -a[1:] / a[0], ones below the diagonal
    comp = np.zeros((n - 1, n - 1))
    comp[0, :] = -a[1:] / (1.0 * a[0:1])
    comp[np.arange(1, n - 1), np.arange(0, n - 2)] = 1
    i_minus_a = np.eye(n - 1) - comp.T
    return np.asarray(np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0]))


def sosfilt_zi(sos: Any) -> np.ndarray:
    """``scipy.signal.sosfilt_zi(sos)``, the same numbers: each section's `lfilter_zi` scaled by
    the DC gain of the sections before it."""
    sos = np.atleast_2d(np.asarray(sos, dtype=np.float64))
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ValueError(f"sos: expected shape (n_sections, 6), got {sos.shape}")
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s in range(sos.shape[0]):
        b, a = sos[s, :3], sos[s, 3:]
        zi[s, ...] = scale * lfilter_zi(b, a)
        scale *= np.sum(b) / np.sum(a)
    return zi
