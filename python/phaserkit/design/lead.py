"""Phaser design: from the hysteresis phase lag phi to causal filters (paper, Section VI).

A phaser is a unit-gain operator shifting every frequency by the same angle phi. It is not causal,
so it is approximated over a band of frequencies:

- :func:`lead_phaser`: a rational filter with n real zeros and n real poles (Section VI-C). The
  default ``method="minimax"`` places them for the smallest maximum phase error over the band
  (equiripple); ``"paper"``, ``"oustaloup"`` and ``"matsuda"`` are the classical placements.
- :func:`hilbert_phaser`: cos(phi) u - sin(phi) H[u] with a windowed FIR Hilbert transformer
  (Section VI-A); accurate over a range of samples per cycle, at the cost of a delay.
- :func:`pd_phaser`: cos(phi) + sin(phi) s / w0, exact at one frequency f0 (Section VI-B).
- :func:`variable_phaser`: one lead design per amplitude, sharing structure, for the streaming
  variable phaser (phi depending on the input amplitude).
- :func:`loop_gain`: the largest loop gain keeping a phase margin and the actuator's authority.

Conventions: bands in Hz, s in rad/s, phases in radians in returned objects (``_deg`` names are
degrees), positive phi is a lead. Bode's gain-phase relation forbids a causal filter of constant
phase phi with constant gain: over a band of D decades its gain must rise by about
20 * |phi| / 90 * D dB, which every report states beside the gain range reached.

Example
-------
>>> from phaserkit import design
>>> ph = design.lead_phaser(38.0, (0.01, 0.1), order=4)
>>> rep = ph.report()
>>> bool(rep.max_phase_error_deg < 0.01)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from . import _lead
from . import _validate as V

__all__ = [
    "Phaser",
    "PhaserReport",
    "HilbertDesign",
    "HilbertReport",
    "PDDesign",
    "PDReport",
    "VariableDesign",
    "VariableReport",
    "PaperForm",
    "LoopGain",
    "METHODS",
    "lead_phaser",
    "hilbert_phaser",
    "pd_phaser",
    "variable_phaser",
    "fit_paper_form",
    "paper_phaser",
    "paper_eq25",
    "loop_gain",
    "bode_bound_db",
    "from_zpk",
    "from_ba",
    "from_sos",
    "from_control",
    "to_json",
    "from_json",
    "save",
    "load",
    "c_header",
    "bilinear_sos",
]

METHODS = ("minimax", "paper", "oustaloup", "matsuda")

FORMAT = "phaserkit.design"
FORMAT_VERSION = 1

_GRID = 2001  # log-spaced points over the band for reports


# ---------------------------------------------------------------------------------------------
# argument checks


def _band(band_hz: Any, name: str = "band_hz") -> Tuple[float, float]:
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
    return f1, f2


# A band wider than this many decades overflows the products of the roots (and no phaser is
# designed over it); a design band narrower than MIN_DESIGN_RATIO (f2 / f1) is a single frequency:
# the placements degenerate (coincident corners) and the minimax solver's systems are singular.
MAX_DECADES = 15
MIN_DESIGN_RATIO = 1.0 + 1e-6


def _design_band(band_hz: Any) -> Tuple[float, float]:
    f1, f2 = _band(band_hz)
    if f2 / f1 < MIN_DESIGN_RATIO:
        raise ValueError(
            f"band_hz: too narrow to design over, f2 / f1 = {f2 / f1!r} must be >= {MIN_DESIGN_RATIO!r} "
            f"(a single frequency needs a PD phaser, design.pd_phaser), got ({f1!r}, {f2!r})"
        )
    return f1, f2


# Rational phasers above this order gain nothing measurable (docs/design.md: the error falls
# geometrically and is at rounding level by order 16) and their design time and memory grow
# without bound; refused rather than attempted.
MAX_ORDER = 64


def _order(order: Any) -> int:
    n = V.integer(order, "order", minimum=1)
    if n > MAX_ORDER:
        raise ValueError(f"order: must be <= {MAX_ORDER}, got {n}")
    return n


def _method(method: Any) -> str:
    if method not in METHODS:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    return str(method)


def _fs_for_band(fs: Any, band: Tuple[float, float]) -> float:
    fs = V.positive(fs, "fs")
    if band[1] >= fs / 2:
        raise ValueError(
            f"fs: the band's upper edge {band[1]!r} Hz must lie below the Nyquist frequency fs/2 = {fs / 2!r} Hz"
        )
    return fs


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


# ---------------------------------------------------------------------------------------------
# the rational phaser


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    if a.dtype.kind == "c" and np.all(a.imag == 0):
        a = a.real.copy()
    a.setflags(write=False)
    return a


def _roots(x: Any, name: str) -> np.ndarray:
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


def _check_response(h: np.ndarray, f: np.ndarray) -> None:
    """A response that overflowed (NaN or Inf) names the first frequency where it did."""
    bad = ~(np.isfinite(h.real) & np.isfinite(h.imag))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"f_hz[{i}] is {float(f[i])!r}; the response overflows there (a pole or a frequency too far out)")


def _prod_resp(z: np.ndarray, p: np.ndarray, k: float, s: np.ndarray) -> np.ndarray:
    h = np.full(s.shape, complex(k))
    for r in z:
        h = h * (s - r)
    for r in p:
        h = h / (s - r)
    return h


def _text_table(title: str, rows: Sequence[Tuple[str, str]], notes: Sequence[str] = ()) -> str:
    """A report's readable form: a title line, then "name   value" lines aligned, then notes."""
    w = max((len(k) for k, _ in rows), default=0)
    return "\n".join([title, *(f"  {k:<{w}}  {v}" for k, v in rows), *(f"  {n}" for n in notes)])


def _g(v: float, digits: int = 4) -> str:
    v = float(v)
    return "0" if v != 0 and abs(v) < 1e-12 else f"{v:.{digits}g}"  # rounding noise of a nil value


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
        from . import filters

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
    K = w / np.tan(w / (2 * fs))
    if np.any(np.isclose(p, K)) or np.any(np.isclose(z, K)):
        raise ValueError("poles: a root at s = K maps to infinity under the bilinear transform")
    with np.errstate(over="ignore", invalid="ignore"):
        kd = gain * np.prod(K - z) / np.prod(K - p)
    zd = (K + z) / (K - z)
    pd = (K + p) / (K - p)
    for name, r, rd in (("poles", p, pd), ("zeros", z, zd)):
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


def _corners_for(phi: float, w1: float, w2: float, n: int, method: str, max_gain_range_db: Optional[float], start: Optional[_lead.Corners] = None):
    if phi == 0.0:
        # no phase wanted: coincident poles and zeros keep the structure (for interpolation)
        z, _ = _lead.oustaloup_corners(0.0, w1, w2, n)
        return z, z.copy()
    if method == "oustaloup":
        return _lead.oustaloup(phi, w1, w2, n)
    if method == "matsuda":
        c = _lead.matsuda(phi, w1, w2, n)
        if _lead.valid(c) is None:
            raise ValueError(
                f"method: Matsuda's continued fraction has non-real or right-half-plane roots for phi = "
                f"{np.degrees(phi):.4g} deg over this band at order {n}; use 'minimax' or 'oustaloup'"
            )
        return c
    if method == "paper":
        return _lead.paper_like(phi, w1, w2, n)
    cands = [_lead.oustaloup(phi, w1, w2, n), _lead.matsuda(phi, w1, w2, n)]
    if start is not None:
        cands.append(start)
    ok = [c for c in cands if _lead.valid(c) is not None]
    st = min(ok, key=lambda c: _lead.max_phase_error(c, phi, w1, w2, 801))
    return _lead.minimax(phi, w1, w2, n, st, max_gain_range_db)


def _normalised(phi_deg: float, band: Tuple[float, float], zc: np.ndarray, pc: np.ndarray, method: str) -> Phaser:
    # corners are positive numbers: roots are at s = -corner. Lead for phi >= 0, reciprocal for a lag.
    z, p = -np.asarray(zc, dtype=float), -np.asarray(pc, dtype=float)
    if phi_deg < 0:
        z, p = p, z
    wc = 2 * np.pi * np.sqrt(band[0] * band[1])
    k = 1.0 / abs(_prod_resp(z, p, 1.0, np.array([1j * wc]))[0])
    return Phaser(phi_deg, band, np.sort(z)[::-1], np.sort(p)[::-1], k, method)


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
    return _normalised(phi_deg, band, zc, pc, method)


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
    wc = 2 * np.pi * np.sqrt(band[0] * band[1])
    hc = _prod_resp(z, p, k, np.array([1j * wc]))[0]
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


from ._design_more import (  # noqa: E402  (they build on the classes above)
    HilbertDesign,
    HilbertReport,
    LoopGain,
    PaperForm,
    PDDesign,
    PDReport,
    VariableDesign,
    VariableReport,
    c_header,
    fit_paper_form,
    from_json,
    hilbert_phaser,
    load,
    loop_gain,
    paper_eq25,
    pd_phaser,
    save,
    to_json,
    variable_phaser,
)
