"""The rational (lead) phaser: n real zeros and n real poles over a band (paper, Section VI-C).

:func:`lead_phaser` designs a :class:`Phaser` by one of :data:`METHODS` (the placements live in
the private ``_placement`` module); :meth:`Phaser.report` states its phase error and gain range
beside Bode's estimate (:func:`bode_bound_db`); :meth:`Phaser.sos` discretises it with
:func:`phaserkit.design.bilinear_sos`.

Example
-------
>>> ph = lead_phaser(38.0, (0.01, 0.1), order=4)
>>> bool(ph.report().max_phase_error_deg < 0.01)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Tuple

import numpy as np

from .. import _validate as V
from ._arguments import METHODS
from ._arguments import check_band as _band
from ._arguments import check_design_band as _design_band
from ._arguments import check_fs_for_band as _fs_for_band
from ._arguments import check_method as _method
from ._arguments import check_order as _order
from ._placement import corners_for as _corners_for
from ._placement import normalised_roots as _normalised_roots
from ._report_text import short_number as _g
from ._report_text import text_table as _text_table
from ._response import check_response as _check_response
from ._response import check_roots as _roots
from ._response import freeze as _freeze
from ._response import zpk_response as _prod_resp
from .bilinear import bilinear_sos

__all__ = ["Phaser", "PhaserReport", "METHODS", "lead_phaser", "bode_bound_db"]

_GRID = 2001  # log-spaced points over the band for reports


def bode_bound_db(phi_deg: float, band_hz: Tuple[float, float]) -> float:
    """Bode's gain-phase estimate of the gain range (dB) a constant phase phi costs over a band.

    A causal minimum-phase filter whose phase is phi over the whole axis has a gain slope of
    20 * phi / 90 dB per decade, so over D decades its gain changes by 20 * |phi| / 90 * D dB.
    Inside a finite band it is an estimate, not a strict bound (the phase outside the band also
    counts), but designs that hold phi within a small error stay close to it.

    Example
    -------
    >>> round(bode_bound_db(38.0, (0.01, 0.1)), 3)
    8.444
    """
    phi = V.real(phi_deg, "phi_deg")
    f1, f2 = _band(band_hz)
    return 20.0 * abs(phi) / 90.0 * float(np.log10(f2 / f1))


@dataclass(frozen=True)
class PhaserReport:
    """How close a rational phaser comes to a constant phase over its band.

    Attributes
    ----------
    phi_deg : target phase (degrees).
    band_hz : (f1, f2) the band the figures are taken over.
    max_phase_error, max_phase_error_deg : largest |phase - phi| over the band (rad, degrees).
    phase_min_deg, phase_max_deg : extremes of the phase over the band.
    gain_min_db, gain_max_db, gain_range_db : gain extremes over the band and their difference.
    bode_bound_db : 20 * |phi| / 90 * decades, Bode's estimate of the least possible gain range.
    centre_gain_db : gain at the band's geometric centre (0 dB for normalised designs).
    """

    phi_deg: float
    band_hz: Tuple[float, float]
    max_phase_error: float
    max_phase_error_deg: float
    phase_min_deg: float
    phase_max_deg: float
    gain_min_db: float
    gain_max_db: float
    gain_range_db: float
    bode_bound_db: float
    centre_gain_db: float

    def __str__(self) -> str:
        f1, f2 = self.band_hz
        decades = float(np.log10(f2 / f1)) if f1 > 0 and f2 > f1 else float("nan")
        return _text_table(
            f"PhaserReport: phi = {_g(self.phi_deg)} deg over {_g(f1)}-{_g(f2)} Hz",
            [
                ("phi (target phase)", f"{_g(self.phi_deg)} deg"),
                ("band", f"{_g(f1)} - {_g(f2)} Hz ({decades:.3g} decade{'' if decades == 1 else 's'})"),
                ("max phase error", f"{_g(self.max_phase_error_deg)} deg ({_g(self.max_phase_error)} rad)"),
                ("phase range", f"{self.phase_min_deg:.4f} to {self.phase_max_deg:.4f} deg"),
                ("gain min / max", f"{_g(self.gain_min_db)} / {_g(self.gain_max_db)} dB"),
                ("gain range", f"{_g(self.gain_range_db)} dB"),
                ("Bode bound", f"{_g(self.bode_bound_db)} dB (least gain range possible for phi over the band)"),
                ("centre gain", f"{_g(self.centre_gain_db)} dB (at {_g(float(np.sqrt(f1 * f2)))} Hz)"),
            ],
        )


@dataclass(frozen=True, eq=False)
class Phaser:
    """A continuous rational phaser: zeros, poles and gain in s (rad/s), designed for a band.

    Built by :func:`lead_phaser` (or :func:`from_zpk`, :func:`from_ba`, ...). Poles and zeros are
    the stored form: coefficient polynomials (`ba`) are derived, never the source of truth.

    Attributes
    ----------
    phi_deg : the target phase in degrees (positive: lead).
    band_hz : (f1, f2) the design band in Hz.
    zeros, poles : roots in s (rad/s), read-only arrays (real for the built-in methods).
    gain : k in k * prod(s - z) / prod(s - p).
    method : how the design was made ("minimax", ..., or "imported").
    order : number of poles.

    Example
    -------
    >>> ph = lead_phaser(3.0, (0.05, 5.0))
    >>> ph.sos(1000.0).shape
    (2, 6)
    """

    phi_deg: float
    band_hz: Tuple[float, float]
    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    method: str = "imported"
    order: int = field(default=0)

    def __post_init__(self) -> None:
        zeros = _roots(self.zeros, "zeros")
        poles = _roots(self.poles, "poles")
        gain = V.real(self.gain, "gain")
        if gain == 0:
            raise ValueError("gain: must be non-zero")
        object.__setattr__(self, "zeros", _freeze(zeros))
        object.__setattr__(self, "poles", _freeze(poles))
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "phi_deg", V.real(self.phi_deg, "phi_deg"))
        object.__setattr__(self, "band_hz", _band(self.band_hz))
        object.__setattr__(self, "method", str(self.method))
        object.__setattr__(self, "order", int(len(poles)))
        centre_response(zeros, poles, gain, self.band_hz)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Phaser):
            return NotImplemented
        return (
            self.phi_deg == other.phi_deg
            and self.band_hz == other.band_hz
            and self.method == other.method
            and self.gain == other.gain
            and np.array_equal(self.zeros, other.zeros)
            and np.array_equal(self.poles, other.poles)
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> Any:
        # rebuild through the constructor: validation and read-only arrays survive pickling
        return (Phaser, (self.phi_deg, self.band_hz, np.array(self.zeros), np.array(self.poles), self.gain, self.method))

    # -- continuous forms
    @property
    def zpk(self) -> Tuple[np.ndarray, np.ndarray, float]:
        """(zeros, poles, gain) in s with s in rad/s, as scipy's ``zpk`` convention."""
        return self.zeros.copy(), self.poles.copy(), self.gain

    @property
    def ba(self) -> Tuple[np.ndarray, np.ndarray]:
        """(b, a) polynomial coefficients in s, highest power first (derived from the roots)."""
        b = self.gain * np.real_if_close(np.poly(self.zeros)) if len(self.zeros) else np.array([self.gain])
        a = np.real_if_close(np.poly(self.poles)) if len(self.poles) else np.array([1.0])
        return np.atleast_1d(np.asarray(b)), np.atleast_1d(np.asarray(a))

    @property
    def centre_hz(self) -> float:
        """Geometric centre of the band (Hz): the normalisation and prewarping frequency."""
        return float(np.sqrt(self.band_hz[0] * self.band_hz[1]))

    def freqresp(self, f_hz: Any) -> np.ndarray:
        """Complex response at frequencies `f_hz` (Hz), evaluated from the roots.

        Example
        -------
        >>> ph = lead_phaser(38.0, (0.01, 0.1))
        >>> round(float(abs(ph.freqresp(ph.centre_hz)[0])), 9)
        1.0
        """
        f = V.as_1d(f_hz, "f_hz")
        with np.errstate(all="ignore"):
            h = _prod_resp(self.zeros, self.poles, self.gain, 2j * np.pi * f)
        _check_response(h, f)
        return h

    def report(self, band_hz: Optional[Tuple[float, float]] = None, n: int = _GRID) -> PhaserReport:
        """Phase error and gain range over the band (or another `band_hz`), with Bode's bound."""
        band = self.band_hz if band_hz is None else _band(band_hz)
        f = np.geomspace(band[0], band[1], V.integer(n, "n", minimum=2))
        h = self.freqresp(f)
        ph = np.degrees(np.unwrap(np.angle(h)))
        # unwrap keeps continuity; bring the curve's centre into (-180, 180]
        ph -= 360.0 * np.round((ph[len(ph) // 2] - self.phi_deg) / 360.0)
        with np.errstate(divide="ignore"):
            # a zero on the axis inside the band: -inf dB there, as it is
            g = 20 * np.log10(np.abs(h))
        err = float(np.max(np.abs(ph - self.phi_deg)))
        hc = self.freqresp(np.sqrt(band[0] * band[1]))[0]
        return PhaserReport(
            phi_deg=self.phi_deg,
            band_hz=band,
            max_phase_error=float(np.radians(err)),
            max_phase_error_deg=err,
            phase_min_deg=float(ph.min()),
            phase_max_deg=float(ph.max()),
            gain_min_db=float(g.min()),
            gain_max_db=float(g.max()),
            gain_range_db=float(g.max() - g.min()),
            bode_bound_db=bode_bound_db(self.phi_deg, band),
            centre_gain_db=float(20 * np.log10(abs(hc))),
        )

    # -- discrete forms
    def sos(self, fs: float) -> np.ndarray:
        """Second-order sections (n, 6) at sample rate `fs` (Hz), scipy's layout and sign.

        Bilinear transform prewarped at the band's geometric centre, applied to each pole and
        zero; real pairs are taken in order of frequency, two pairs per section, each section
        scaled to unit gain at the centre (so that no section amplifies much more than the rest).
        """
        fs = _fs_for_band(fs, self.band_hz)
        return bilinear_sos(self.zeros, self.poles, self.gain, fs, self.centre_hz)

    def stream(self, fs: float) -> Any:
        """The streaming filter (`phaserkit.filters.SosFilter`) of :meth:`sos` at `fs`."""
        sos = self.sos(fs)
        from .. import filters

        return filters.SosFilter(sos)

    def inverse(self) -> "Phaser":
        """The reciprocal filter (zeros and poles swapped): phase -phi, gain inverted."""
        return Phaser(-self.phi_deg, self.band_hz, self.poles, self.zeros, 1.0 / self.gain, self.method)

    # -- interop
    def to_lti(self) -> Any:
        """A `scipy.signal.ZerosPolesGain` (continuous) of the design."""
        from scipy import signal

        return signal.ZerosPolesGain(self.zeros, self.poles, self.gain)

    def to_control(self) -> Any:
        """A `control.TransferFunction` (python-control, optional dependency) in s (rad/s)."""
        try:
            import control
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("to_control needs python-control: pip install 'phaserkit[control]'") from exc
        b, a = self.ba
        return control.TransferFunction(b, a)

def centre_response(zeros: np.ndarray, poles: np.ndarray, gain: float, band_hz: Tuple[float, float]) -> complex:
    """The response k * prod(s - z) / prod(s - p) at the band's geometric centre, which every
    Phaser is normalised, reported and pre-warped at: ValueError naming `gain` unless it is
    finite and non-zero in float64 (a gain of 1e308 or 5e-324 over roots near the band)."""
    wc = 2 * np.pi * np.sqrt(band_hz[0] * band_hz[1])
    hc = complex(_prod_resp(zeros, poles, gain, np.array([1j * wc]))[0])
    fc = float(np.sqrt(band_hz[0] * band_hz[1]))
    if not (np.isfinite(hc.real) and np.isfinite(hc.imag) and hc != 0):
        raise ValueError(
            f"gain: {gain!r} gives a response of {hc!r} at the band's centre ({fc:g} Hz), which float64 cannot "
            "hold; gain, zeros and poles must keep k * prod(s - z) / prod(s - p) there finite and non-zero"
        )
    return hc


def lead_phaser(
    phi_deg: float,
    band_hz: Tuple[float, float],
    order: int = 4,
    method: str = "minimax",
    *,
    max_gain_range_db: Optional[float] = None,
) -> Phaser:
    """Rational approximation of the phaser over a band (paper, Section VI-C).

    Parameters
    ----------
    phi_deg : float
        Phase to add, degrees, in (-90, 90); positive is a lead, negative a lag (the reciprocal
        of the lead design for -phi).
    band_hz : (f1, f2)
        Band in Hz, 0 < f1 < f2. (The paper's eq. (23) band "0.01-0.1" is in Hz with s in rad/s.)
    order : int
        Number of real pole/zero pairs, >= 1.
    method : {"minimax", "paper", "oustaloup", "matsuda"}
        ``"minimax"`` (default): interlaced real zeros and poles (zeros below poles for a lead)
        minimising the maximum phase error over the band, equiripple (Remez exchange started from
        the better of Oustaloup and Matsuda; SLSQP when a gain cap binds). ``"paper"``: zeros at
        geometric points spanning the band, poles a common ratio above (the structure of eq. 24).
        ``"oustaloup"``: Oustaloup's recursive distribution for s**(phi/90) over the band widened
        by the best factor. ``"matsuda"``: Matsuda-Fujii continued-fraction interpolation of the
        gain of s**(phi/90) at 2n+1 log-spaced frequencies of the band.
    max_gain_range_db : float, optional
        Minimax only: an upper bound on the gain range over the band (dB). Below Bode's estimate
        (:func:`bode_bound_db`) the phase error grows quickly.

    Returns
    -------
    Phaser
        Normalised to unit gain at the band's geometric centre.

    Example
    -------
    >>> ph = lead_phaser(-3.0, (0.05, 5.0), order=4)
    >>> bool(ph.report().max_phase_error_deg < 0.03)
    True
    """
    phi_deg = V.phi_deg(phi_deg)
    band = _design_band(band_hz)
    n = _order(order)
    method = _method(method)
    if max_gain_range_db is not None:
        max_gain_range_db = V.positive(max_gain_range_db, "max_gain_range_db")
        if method != "minimax":
            raise ValueError(f"max_gain_range_db: only the 'minimax' method takes a gain cap, got method={method!r}")
    w1, w2 = 2 * np.pi * band[0], 2 * np.pi * band[1]
    zc, pc = _corners_for(np.radians(abs(phi_deg)), w1, w2, n, method, max_gain_range_db)
    return Phaser(phi_deg, band, *_normalised_roots(phi_deg, band, zc, pc), method)

