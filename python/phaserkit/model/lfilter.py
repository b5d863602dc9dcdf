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

__all__ = ["lfilter"]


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
