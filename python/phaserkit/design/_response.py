"""Roots and complex responses shared by the design modules.

Private to :mod:`phaserkit.design`: read-only arrays, root validation, and the product form
k * prod(s - z) / prod(s - p) evaluated directly from the roots (never from coefficients).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["freeze", "read_only", "check_roots", "check_response", "zpk_response"]


def freeze(a: np.ndarray) -> np.ndarray:
    """A read-only copy; complex with all-zero imaginary parts becomes real."""
    a = np.array(a)
    if a.dtype.kind == "c" and np.all(a.imag == 0):
        a = a.real.copy()
    a.setflags(write=False)
    return a


def check_roots(x: Any, name: str) -> np.ndarray:
    """Roots as a 1-D complex array with finite values (TypeError / ValueError naming `name`)."""
    if isinstance(x, (str, bytes)) or x is None:
        raise TypeError(f"{name}: expected a 1-D array of roots (numbers), got {type(x).__name__}")
    try:
        r = np.atleast_1d(np.asarray(x, dtype=complex))
    except TypeError as exc:
        raise TypeError(f"{name}: expected a 1-D array of roots (numbers) ({exc})") from None
    except ValueError as exc:
        raise ValueError(f"{name}: expected a 1-D array of roots, not a nested or irregular list ({str(exc).splitlines()[0]})") from None
    if r.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of roots, got shape {r.shape}")
    bad = ~(np.isfinite(r.real) & np.isfinite(r.imag))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}] is {r[i]!r}; only finite values are allowed")
    return r


def check_response(h: np.ndarray, f: np.ndarray) -> None:
    """A response that overflowed (NaN or Inf) names the first frequency where it did."""
    bad = ~(np.isfinite(h.real) & np.isfinite(h.imag))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"f_hz[{i}] is {float(f[i])!r}; the response overflows there (a pole or a frequency too far out)")


def zpk_response(z: np.ndarray, p: np.ndarray, k: float, s: np.ndarray) -> np.ndarray:
    """k * prod(s - z) / prod(s - p) at the complex frequencies s, factor by factor.

    A zero's factor is followed by a pole's, so that a phaser's products stay near its gain (all
    zeros first would reach |s|^n: 1e300 at 32 pairs around 1e9 Hz). Computed without warnings:
    a response beyond the float range is inf (or NaN), for the caller to check.
    """
    h = np.full(s.shape, complex(k))
    with np.errstate(all="ignore"):
        for i in range(max(len(z), len(p))):
            if i < len(z):
                h = h * (s - z[i])
            if i < len(p):
                h = h / (s - p[i])
    return h


def read_only(a: Any, dtype: Any = float) -> np.ndarray:
    """A read-only copy as `dtype` (float by default)."""
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a
