"""The bilinear transform of a continuous design into second-order sections.

Used by :meth:`phaserkit.design.Phaser.sos`; public as :func:`phaserkit.design.bilinear_sos`
for any zeros, poles and gain in s (rad/s).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _validate as V
from ._response import check_roots as _roots

__all__ = ["bilinear_sos"]


def bilinear_sos(zeros: Any, poles: Any, gain: float, fs: float, f_warp_hz: float) -> np.ndarray:
    """Second-order sections of k*prod(s-z)/prod(s-p) by the bilinear transform prewarped at f_warp_hz.

    Each root r in s maps to (K + r) / (K - r) with K = w / tan(w / (2 fs)), w = 2 pi f_warp_hz;
    missing zeros go to z = -1. Real roots are sorted by magnitude and paired in that order
    (zero i with pole i, two pairs per section), so designs of the same structure give sections in
    matching order; complex roots fall back to scipy's pairing. Each section has unit gain at the
    warping frequency except the first, which carries the overall gain.

    Example
    -------
    >>> sos = bilinear_sos([-1.0], [-10.0], 10.0, 1000.0, 1.0)
    >>> sos.shape
    (1, 6)
    """
    z = _roots(zeros, "zeros")
    p = _roots(poles, "poles")
    gain = V.real(gain, "gain")
    fs = V.positive(fs, "fs")
    f_warp_hz = V.positive(f_warp_hz, "f_warp_hz")
    if len(z) > len(p):
        raise ValueError(
            f"zeros: an improper transfer function ({len(z)} zeros, {len(p)} poles) has no bilinear discretisation; add poles"
        )
    w = 2 * np.pi * f_warp_hz
    if not 0 < w < np.pi * fs:
        raise ValueError(f"f_warp_hz: must lie in (0, fs/2) = (0, {fs / 2!r}) Hz, got {f_warp_hz!r}")
    # K = w / tan(w / 2 fs) is 2 fs to rounding below w / 2 fs = 1e-8 (the next term is
    # (w / 2 fs)^2 / 3 relative), where w / 2 fs may also underflow to 0 (f_warp_hz / fs < 1e-308)
    x = w / (2 * fs)
    K = w / np.tan(x) if x >= 1e-8 else 2 * fs
    if not np.isfinite(K):
        raise ValueError(f"fs: 2 fs = {2 * fs!r} is beyond the float range (the bilinear transform's constant); "
                         f"fs must be at most {np.finfo(float).max / 2:g} Hz")
    # Every step below may overflow for roots near the float range or gains beyond it: each result
    # is checked and refused naming its argument, not warned about.
    with np.errstate(all="ignore"):
        if np.any(np.isclose(p, K)) or np.any(np.isclose(z, K)):
            raise ValueError("poles: a root at s = K maps to infinity under the bilinear transform")
        kd = gain * np.prod(K - z) / np.prod(K - p)
        zd = (K + z) / (K - z)
        pd = (K + p) / (K - p)
    for name, r, rd in (("poles", p, pd), ("zeros", z, zd)):
        with np.errstate(all="ignore"):
            both = np.stack([K + r, K - r, rd]) if len(r) else np.zeros((3, 0), complex)
        bad = ~np.all(np.isfinite(both.real) & np.isfinite(both.imag), axis=0)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"{name}[{i}]: {complex(r[i])!r} rad/s overflows the bilinear map (K + r) / (K - r) at K = {K:g} "
                "(2 fs, prewarped); roots must lie within the float range's reach of K"
            )
        lost = (rd == 1) & (r != 0)
        if lost.any():
            i = int(np.argmax(lost))
            raise ValueError(
                f"fs: {fs!r} Hz is too high for {name}[{i}] = {complex(r[i])!r} rad/s (it maps to z = 1 in double precision); "
                "lower fs or the warping frequency"
            )
    if not np.isfinite(kd):
        raise ValueError(f"gain: the discrete gain overflows ({gain!r} times the ratio of the root products); rescale the roots")
    zd = np.concatenate([zd, -np.ones(len(p) - len(z))])
    zw = np.exp(1j * w / fs)
    with np.errstate(all="ignore"):
        return _sections(z, p, zd, pd, kd, zw)


def _sections(z: np.ndarray, p: np.ndarray, zd: np.ndarray, pd: np.ndarray, kd: Any, zw: complex) -> np.ndarray:
    """The sections of the mapped roots, unit gain at `zw` each, the first carrying `kd`."""
    if np.all(z.imag == 0) and np.all(p.imag == 0):
        # order by the s-plane magnitude of the root (frequency of the corner); extra zeros at -1 last
        oz = np.concatenate([np.argsort(np.abs(z)), np.arange(len(z), len(zd))])
        zs, ps = zd[oz].real, pd[np.argsort(np.abs(p))].real
        nsec = (len(ps) + 1) // 2
        sos = np.zeros((max(nsec, 1), 6))
        sos[:, 0] = sos[:, 3] = 1.0
        for j in range(nsec):
            zz, pp = zs[2 * j : 2 * j + 2], ps[2 * j : 2 * j + 2]
            b = np.poly(zz) if len(zz) else np.array([1.0])
            a = np.poly(pp)
            sos[j, : len(b)] = b
            sos[j, 3 : 3 + len(a)] = a
    else:
        from scipy import signal

        sos = signal.zpk2sos(zd, pd, 1.0)
    # unit gain per section at the warp frequency; the first carries |kd * prod|, sign and all
    tot = complex(kd)
    for j in range(sos.shape[0]):
        hj = (sos[j, 0] + sos[j, 1] / zw + sos[j, 2] / zw**2) / (sos[j, 3] + sos[j, 4] / zw + sos[j, 5] / zw**2)
        g = abs(hj)
        if g > 0:
            sos[j, :3] /= g
            tot *= g
    sos[0, :3] *= tot.real
    if not np.all(np.isfinite(sos)):
        raise ValueError("gain: the sections overflow (non-finite coefficients); rescale the gain or the roots")
    return sos
