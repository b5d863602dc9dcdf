"""Phasers from other forms: roots, coefficients, sections, python-control systems, and the
paper's published coefficients (eqs. 23 and 24).

Every function here returns a :class:`phaserkit.design.Phaser`; poles and zeros stay its stored
form, coefficient polynomials are only read.
"""

from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

from .. import _validate as V
from ._arguments import check_band as _band
from ._arguments import check_fs_for_band as _fs_for_band
from ._response import check_roots as _roots
from ._response import zpk_response as _prod_resp
from .lead import Phaser
from .lead import centre_response as _centre_response

__all__ = ["paper_phaser", "from_zpk", "from_ba", "from_sos", "from_control"]


# ---------------------------------------------------------------------------------------------
# the paper's own filters, for comparison

_PAPER: dict = {
    23: dict(b=[1, 1.9373, 0.9641, 0.1405, 0.0047], a=[1, 3.5034, 3.2466, 0.7243, 0.0560], phi_deg=38.0, band_hz=(0.01, 0.1)),
    24: dict(b=[1, 39.87, 277.65, 373.28, 73.05], a=[1, 42.88, 314.89, 447.95, 94.81], phi_deg=3.0, band_hz=(0.05, 5.0)),
}


def paper_phaser(eq: int) -> Phaser:
    """The paper's published lead phaser, eq. (23) (SMA, 38 deg, 0.01-0.1 Hz) or (24) (piezo, 3 deg).

    Kept as published (not normalised: eq. 23 is about -12 dB at its band centre). Their bands
    are in Hz with s in rad/s; read in rad/s, eq. (23)'s phase is 28 degrees off.

    Example
    -------
    >>> round(paper_phaser(23).report().max_phase_error_deg, 2)
    2.71
    """
    if eq not in _PAPER:
        raise ValueError(f"eq: the paper's lead phasers are eqs. 23 and 24, got {eq!r}")
    d = _PAPER[eq]
    return from_ba(d["b"], d["a"], d["band_hz"], phi_deg=d["phi_deg"], normalise=False, method=f"paper eq. ({eq})")


# ---------------------------------------------------------------------------------------------
# interop: scipy, python-control


def from_zpk(
    zeros: Any, poles: Any, gain: float, band_hz: Tuple[float, float], *, phi_deg: Optional[float] = None,
    normalise: bool = False, method: str = "imported",
) -> Phaser:
    """A :class:`Phaser` from continuous zeros, poles and gain (s in rad/s).

    `phi_deg` defaults to the phase at the band centre. With ``normalise=True`` the gain is
    rescaled to unit magnitude at the band's geometric centre.

    Example
    -------
    >>> ph = from_zpk([-1.0], [-2.0], 1.0, (0.1, 0.2))
    >>> ph.order
    1
    """
    band = _band(band_hz)
    z = _roots(zeros, "zeros")
    p = _roots(poles, "poles")
    k = V.real(gain, "gain")
    if k == 0:
        raise ValueError("gain: must be non-zero")
    hc = _centre_response(z, p, k, band)
    if normalise:
        k = k / abs(hc)
    if phi_deg is None:
        phi_deg = float(np.degrees(np.angle(hc)))
    return Phaser(float(phi_deg), band, z, p, k, method)


def from_ba(b: Any, a: Any, band_hz: Tuple[float, float], **kw: Any) -> Phaser:
    """A :class:`Phaser` from polynomial coefficients in s (highest power first); see :func:`from_zpk`.

    Example
    -------
    >>> from_ba([1.0, 1.0], [1.0, 2.0], (0.1, 0.2)).order
    1
    """
    b = V.as_1d(b, "b", min_len=1)
    a = V.as_1d(a, "a", min_len=1)
    if a[0] == 0:
        raise ValueError("a[0]: the leading denominator coefficient must be non-zero")
    nz = np.flatnonzero(b)
    if len(nz) == 0:
        raise ValueError("b: all coefficients are zero")
    b = b[nz[0] :]
    roots: list = []
    for name, c in (("b", b), ("a", a)):
        try:
            with np.errstate(all="ignore"):
                r: Optional[np.ndarray] = np.roots(c)
        except np.linalg.LinAlgError:
            r = None
        roots.append(r)
        if r is None or not np.all(np.isfinite(r)):
            raise ValueError(f"{name}: the roots of these coefficients overflow (their ratios are too extreme), got {c.tolist()!r}"[:300])
    return from_zpk(roots[0], roots[1], b[0] / a[0], band_hz, **kw)


def from_sos(sos: Any, fs: float, band_hz: Tuple[float, float], **kw: Any) -> Phaser:
    """Undo :meth:`Phaser.sos`: a continuous :class:`Phaser` from sections made at `fs`.

    Inverts the bilinear transform prewarped at the band's geometric centre; digital zeros at
    z = -1 (from missing analog zeros) are dropped.

    Example
    -------
    >>> from phaserkit.design import lead_phaser
    >>> ph = lead_phaser(10.0, (1.0, 10.0), order=2)
    >>> back = from_sos(ph.sos(1000.0), 1000.0, (1.0, 10.0))
    >>> bool(np.allclose(np.sort(back.poles.real), np.sort(ph.poles.real)))
    True
    """
    from scipy import signal

    band = _band(band_hz)
    fs = _fs_for_band(fs, band)
    sos = V.as_2d(sos, "sos", cols=6)
    zd, pd, _ = signal.sos2zpk(sos)
    # first-order sections carry a zero and a pole at z = 0 that cancel: drop them in pairs
    z0, p0 = np.abs(zd) < 1e-300, np.abs(pd) < 1e-300
    c = int(min(z0.sum(), p0.sum()))
    zd = np.delete(zd, np.flatnonzero(z0)[:c])
    pd = np.delete(pd, np.flatnonzero(p0)[:c])
    # zeros at z = -1 stand for analog zeros at infinity
    zd = zd[~np.isclose(zd, -1.0, rtol=0, atol=1e-9)]
    w = 2 * np.pi * np.sqrt(band[0] * band[1])
    K = w / np.tan(w / (2 * fs))
    z = K * (zd - 1) / (zd + 1)
    p = K * (pd - 1) / (pd + 1)
    # gain: match the digital response at the warp frequency, where the transform is exact
    zi = np.exp(-1j * w / fs)
    hd = np.prod((sos[:, 0] + sos[:, 1] * zi + sos[:, 2] * zi**2) / (sos[:, 3] + sos[:, 4] * zi + sos[:, 5] * zi**2))
    ha = _prod_resp(z, p, 1.0, np.array([1j * w]))[0]
    return from_zpk(z, p, float((hd / ha).real), band, **kw)


def from_control(tf: Any, band_hz: Tuple[float, float], **kw: Any) -> Phaser:
    """A :class:`Phaser` from a continuous `control.TransferFunction` (SISO, s in rad/s).

    Example
    -------
    >>> import control
    >>> from_control(control.tf([1, 1], [1, 2]), (0.1, 0.2)).order
    1
    """
    if getattr(tf, "dt", 0) not in (0, None):
        raise ValueError(f"tf: expected a continuous-time system (dt=0), got dt={tf.dt!r}")
    try:
        num = np.asarray(tf.num[0][0], dtype=float)
        den = np.asarray(tf.den[0][0], dtype=float)
    except (AttributeError, IndexError, TypeError) as exc:
        raise TypeError(f"tf: expected a SISO control.TransferFunction ({exc})") from None
    return from_ba(num, den, band_hz, **kw)
