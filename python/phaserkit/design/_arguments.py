"""Argument checks and limits shared by the design modules (bands, orders, methods, schedules).

Private to :mod:`phaserkit.design`: each check returns the validated value or raises a
TypeError / ValueError naming the argument, with the same wording wherever it is used.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from .. import _validate as V

__all__ = [
    "METHODS",
    "MAX_DECADES",
    "MIN_BAND_HZ",
    "MAX_BAND_HZ",
    "MIN_DESIGN_RATIO",
    "MAX_ORDER",
    "check_band",
    "check_design_band",
    "check_frequency",
    "check_order",
    "check_method",
    "check_fs_for_band",
    "check_amplitudes_phis",
    "check_estimator",
    "check_interp",
]

#: The placements of :func:`phaserkit.design.lead_phaser` (``method=``), the default first.
METHODS = ("minimax", "paper", "oustaloup", "matsuda")

# A band wider than this many decades overflows the products of the roots (and no phaser is
# designed over it); a design band narrower than MIN_DESIGN_RATIO (f2 / f1) is a single frequency:
# the placements degenerate (coincident corners) and the minimax solver's systems are singular.
MAX_DECADES = 15
MIN_DESIGN_RATIO = 1.0 + 1e-6

# Every frequency a design is made for (band edges, a PD phaser's f0 and roll-off) lies in this
# range, in Hz. The designs are scale invariant, but their products of roots, the band's centre
# sqrt(f1 f2) and the report's walk of 40 octaves either way are computed in float64: within
# 1e-12 to 1e12 Hz none of them can overflow or underflow at any order up to MAX_ORDER, far
# outside it (1e300 Hz, 1e-300 Hz) they do. No instrument the designs are for runs outside it.
MIN_BAND_HZ = 1e-12
MAX_BAND_HZ = 1e12


# Rational phasers above this order gain nothing measurable (docs/design.md: the error falls
# geometrically and is at rounding level by order 16) and their design time and memory grow
# without bound; refused rather than attempted.
MAX_ORDER = 64


def check_band(band_hz: Any, name: str = "band_hz") -> Tuple[float, float]:
    """A band (f1, f2) in Hz with 0 < f1 < f2, at most MAX_DECADES wide, both edges within
    [MIN_BAND_HZ, MAX_BAND_HZ]; errors name `name`."""
    if isinstance(band_hz, (str, bytes)) or not hasattr(band_hz, "__len__"):
        raise TypeError(f"{name}: expected a pair (f1, f2) in Hz, got {type(band_hz).__name__}")
    if len(band_hz) != 2:
        raise ValueError(f"{name}: expected a pair (f1, f2) in Hz, got {len(band_hz)} values")
    f1 = V.real(band_hz[0], f"{name}[0]")
    f2 = V.real(band_hz[1], f"{name}[1]")
    if not 0 < f1 < f2:
        raise ValueError(f"{name}: must satisfy 0 < f1 < f2 (Hz), got ({f1!r}, {f2!r})")
    decades = float(np.log10(f2) - np.log10(f1))
    if decades > MAX_DECADES:
        raise ValueError(
            f"{name}: spans {decades:.4g} decades, at most {MAX_DECADES} are allowed, got ({f1!r}, {f2!r})"
        )
    if not (MIN_BAND_HZ <= f1 and f2 <= MAX_BAND_HZ):
        raise ValueError(
            f"{name}: the band edges must lie in [{MIN_BAND_HZ:g}, {MAX_BAND_HZ:g}] Hz, got ({f1!r}, {f2!r})"
        )
    return f1, f2


def check_frequency(f_hz: Any, name: str) -> float:
    """A design frequency (Hz) in [MIN_BAND_HZ, MAX_BAND_HZ]; errors name `name`."""
    f = V.positive(f_hz, name)
    if not MIN_BAND_HZ <= f <= MAX_BAND_HZ:
        raise ValueError(f"{name}: must lie in [{MIN_BAND_HZ:g}, {MAX_BAND_HZ:g}] Hz, got {f!r}")
    return f


def check_design_band(band_hz: Any) -> Tuple[float, float]:
    """A band to design over: :func:`check_band`, and f2 / f1 >= MIN_DESIGN_RATIO."""
    f1, f2 = check_band(band_hz)
    if f2 / f1 < MIN_DESIGN_RATIO:
        raise ValueError(
            f"band_hz: too narrow to design over, f2 / f1 = {f2 / f1!r} must be >= {MIN_DESIGN_RATIO!r} "
            f"(a single frequency needs a PD phaser, design.pd_phaser), got ({f1!r}, {f2!r})"
        )
    return f1, f2


def check_order(order: Any) -> int:
    """The number of pole/zero pairs, 1 to MAX_ORDER."""
    n = V.integer(order, "order", minimum=1)
    if n > MAX_ORDER:
        raise ValueError(f"order: must be <= {MAX_ORDER}, got {n}")
    return n


def check_method(method: Any) -> str:
    """One of METHODS."""
    if method not in METHODS:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    return str(method)


def check_fs_for_band(fs: Any, band: Tuple[float, float]) -> float:
    """A sample rate (Hz) whose Nyquist frequency lies above the band."""
    fs = V.positive(fs, "fs")
    if band[1] >= fs / 2:
        raise ValueError(
            f"fs: the band's upper edge {band[1]!r} Hz must lie below the Nyquist frequency fs/2 = {fs / 2!r} Hz"
        )
    return fs


def check_amplitudes_phis(amplitudes: Any, phi_deg: Any) -> Tuple[np.ndarray, np.ndarray]:
    """A variable phaser's schedule: amplitudes >= 0 strictly increasing, one phase in (-90, 90) each."""
    amps = V.as_1d(amplitudes, "amplitudes", min_len=1)
    phis = V.as_1d(phi_deg, "phi_deg", min_len=1)
    if len(phis) != len(amps):
        raise ValueError(f"phi_deg: expected one phase per amplitude ({len(amps)} values), got {len(phis)}")
    if np.any(amps < 0):
        i = int(np.argmax(amps < 0))
        raise ValueError(f"amplitudes[{i}] is {float(amps[i])!r}; amplitudes (half peak-to-peak) must be >= 0")
    d = np.diff(amps)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise ValueError(f"amplitudes[{i}] is {float(amps[i])!r}; amplitudes must be strictly increasing (previous {float(amps[i - 1])!r})")
    for i, v in enumerate(phis):
        V.phi_deg(float(v), f"phi_deg[{i}]")
    return amps, phis


def check_estimator(est: Any) -> str:
    """An amplitude estimator of the streaming variable phaser."""
    if est not in ("instantaneous", "peak", "reversal"):
        raise ValueError(f"estimator: must be one of ('instantaneous', 'peak', 'reversal'), got {est!r}")
    return str(est)


def check_interp(interp: Any) -> str:
    """An interpolation mode of the streaming variable phaser."""
    if interp not in ("linear", "poly", "step"):
        raise ValueError(f"interp: must be one of ('linear', 'poly', 'step'), got {interp!r}")
    return str(interp)
