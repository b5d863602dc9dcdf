"""Coercion and checks shared by every public entry point.

Everything that reaches the native module goes through here first: contiguous float64, the
expected number of dimensions, finite values. Messages name the argument, the offending index and
what is allowed, so the caller can fix the call without reading our code.
"""

from __future__ import annotations

import numbers
from typing import Any, Optional

import numpy as np


def real_dtype(x: Any, name: str) -> Any:
    """`x` as an array when its dtype holds real numbers; complex numbers and text (which numpy
    would cast, dropping the imaginary part or parsing the strings) raise TypeError, a masked array
    with masked values (whose mask numpy would drop, using the values under it) ValueError."""
    if isinstance(x, np.ma.MaskedArray):
        masked = np.ma.getmaskarray(x)
        if masked.any():
            first = np.unravel_index(int(np.argmax(masked)), masked.shape)
            where = first[0] if len(first) == 1 else tuple(int(i) for i in first)
            raise ValueError(
                f"{name}: a masked array with {int(masked.sum())} masked values"
                + (f" (the first at index {where})" if masked.ndim else "") + "; "
                f"masked values are not dropped or filled silently: pass {name}.filled(value) or an array without them"
            )
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array of numbers ({exc})") from None
    if a.dtype.kind == "c":
        raise TypeError(f"{name}: complex values are not accepted (pass the real part explicitly)")
    if a.dtype.kind in "USV":
        raise TypeError(f"{name}: expected an array of numbers, got dtype {a.dtype}")
    return a


def as_1d(x: Any, name: str, *, min_len: int = 0, finite: bool = True) -> np.ndarray:
    """Return `x` as a C-contiguous float64 1-D array (no copy when it already is one)."""
    if isinstance(x, (str, bytes)) or x is None:
        raise TypeError(f"{name}: expected an array of numbers, got {type(x).__name__}")
    x = real_dtype(x, name)
    try:
        a = np.ascontiguousarray(x, dtype=np.float64)
    except OverflowError:
        # a Python int of 400 digits: a number, but not a finite float
        raise ValueError(f"{name}: holds a number beyond the float range (|x| > 1.8e308); only finite values are allowed") from None
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array of numbers ({exc})") from None
    if a.ndim == 0:
        a = a.reshape(1)
    if not a.flags.aligned:
        a = a.copy()  # the native code reads aligned memory only
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {a.shape}")
    if a.shape[0] < min_len:
        raise ValueError(f"{name}: expected at least {min_len} samples, got {a.shape[0]}")
    if finite:
        check_finite(a, name)
    return a


def as_2d(x: Any, name: str, *, cols: Optional[int] = None, finite: bool = True) -> np.ndarray:
    """Return `x` as a C-contiguous float64 2-D array, optionally with a fixed column count."""
    if isinstance(x, (str, bytes)) or x is None:
        raise TypeError(f"{name}: expected a 2-D array of numbers, got {type(x).__name__}")
    x = real_dtype(x, name)
    try:
        a = np.ascontiguousarray(x, dtype=np.float64)
    except OverflowError:
        # a Python int of 400 digits: a number, but not a finite float
        raise ValueError(f"{name}: holds a number beyond the float range (|x| > 1.8e308); only finite values are allowed") from None
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a 2-D array of numbers ({exc})") from None
    if not a.flags.aligned:
        a = a.copy()  # the native code reads aligned memory only
    if a.ndim == 1 and cols is not None and a.shape[0] == cols:
        a = a.reshape(1, cols)
    if a.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array, got shape {a.shape}")
    if cols is not None and a.shape[1] != cols:
        raise ValueError(f"{name}: expected shape (n, {cols}), got {a.shape}")
    if finite:
        check_finite(a, name)
    return a


def check_finite(a: np.ndarray, name: str) -> None:
    """Raise ValueError naming the first NaN/Inf element of `a`."""
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.unravel_index(int(np.argmax(bad)), a.shape)
        where = idx[0] if len(idx) == 1 else tuple(int(i) for i in idx)
        raise ValueError(f"{name}[{where}] is {float(a[idx])!r}; only finite values are allowed")


def out_buffer(out: Any, n: int, name: str = "out") -> Optional[np.ndarray]:
    """Check a caller-supplied output buffer: writeable, C-contiguous float64 of length n."""
    if out is None:
        return None
    if not isinstance(out, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array, got {type(out).__name__}")
    if out.dtype != np.float64 or out.ndim != 1 or not out.flags.c_contiguous:
        raise ValueError(f"{name}: expected a C-contiguous 1-D float64 array, got dtype {out.dtype}, shape {out.shape}")
    if not out.flags.writeable:
        raise ValueError(f"{name}: array is read-only")
    if not out.flags.aligned:
        raise TypeError(f"{name}: expected an aligned float64 array (this one starts at an odd byte offset)")
    if out.shape[0] != n:
        raise ValueError(f"{name}: expected shape ({n},) like the input, got {out.shape}")
    return out


def _float(x: Any, name: str) -> float:
    """float(x) for a real number; one beyond the float range (an int or Fraction of 400 digits,
    which float() refuses with OverflowError) is a ValueError like any other non-finite value."""
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f"{name}: must be finite, got {type(x).__name__} beyond the float range (|x| > 1.8e308)") from None


def positive(x: Any, name: str, *, allow_zero: bool = False) -> float:
    """A finite real number > 0 (or >= 0)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name}: expected a real number, got {type(x).__name__}")
    v = _float(x, name)
    if not np.isfinite(v) or (v < 0 if allow_zero else v <= 0):
        raise ValueError(f"{name}: must be {'>= 0' if allow_zero else '> 0'} and finite, got {v!r}")
    return v


def real(x: Any, name: str) -> float:
    """A finite real number."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name}: expected a real number, got {type(x).__name__}")
    v = _float(x, name)
    if not np.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v!r}")
    return v


def integer(x: Any, name: str, *, minimum: Optional[int] = None) -> int:
    """An integer (numpy integers accepted), optionally >= minimum."""
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise TypeError(f"{name}: expected an integer, got {type(x).__name__}")
    v = int(x)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {v}")
    return v


def phi_deg(x: Any, name: str = "phi_deg") -> float:
    """A phase in degrees strictly inside (-90, 90)."""
    v = real(x, name)
    if not -90.0 < v < 90.0:
        raise ValueError(f"{name}: must lie in (-90, 90) degrees, got {v!r}")
    return v


def sequence_of(x: Any, cls: type, name: str, what: str) -> list:
    """`x` as a list whose items are all `cls` instances (`what` names the type in messages); a
    string, a non-iterable or a wrong item raises TypeError naming `name` (and the item's index)."""
    if isinstance(x, (str, bytes)) or not hasattr(x, "__iter__"):
        raise TypeError(f"{name}: expected a sequence of {what}, got {type(x).__name__}")
    items = list(x)
    for k, item in enumerate(items):
        if not isinstance(item, cls):
            raise TypeError(f"{name}[{k}]: expected a {what}, got {type(item).__name__}")
    return items
