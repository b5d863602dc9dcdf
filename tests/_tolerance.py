"""Tolerances scaled to the quantity compared.

Two computations of the same float64 result that differ in operation order (another compiler, a
fused multiply-add on aarch64, a SIMD width, a BLAS build) agree to a few units of rounding of the
*largest* value involved, not of each sample: a sample near zero carries the absolute rounding error
of the peak around it. So the tests compare ``max |actual - expected|`` with ``rel`` times the peak
(or another scale the caller names), and each call site says why its ``rel`` is what it is.
"""

from __future__ import annotations

import numpy as np

#: float64 unit roundoff; tolerances below are written as multiples of it where that is the reason.
EPS = float(np.finfo(np.float64).eps)


def peak(x) -> float:
    """Largest magnitude of ``x`` (the scale of its rounding errors)."""
    a = np.asarray(x)
    return float(np.max(np.abs(a))) if a.size else 0.0


def assert_close_to_peak(actual, expected, rel: float, *, scale: float | None = None, what: str = "") -> None:
    """Assert ``max |actual - expected| <= rel * scale``; ``scale`` defaults to the peak of ``expected``.

    The message gives the error, the scale and their ratio, so a failure says how far it is from
    the bound rather than which sample crossed it.
    """
    # complex values (frequency responses) are compared by the modulus of the difference
    dt = complex if np.iscomplexobj(actual) or np.iscomplexobj(expected) else float
    a = np.asarray(actual, dtype=dt)
    e = np.asarray(expected, dtype=dt)
    assert a.shape == e.shape, f"{what} shapes differ: {a.shape} vs {e.shape}"
    assert np.array_equal(np.isfinite(a), np.isfinite(e)), f"{what} non-finite entries differ"
    s = peak(e[np.isfinite(e)]) if scale is None else float(scale)
    fin = np.isfinite(e)
    err = float(np.max(np.abs(a[fin] - e[fin]))) if fin.any() else 0.0
    assert err <= rel * s, f"{what} max error {err:.3g} > {rel:.3g} x scale {s:.3g} (ratio {err / s if s else np.inf:.3g})"
