"""The variable phaser: one lead design per amplitude, and the paper's form of it (eq. 25).

:func:`variable_phaser` gives a :class:`VariableDesign` whose designs share their structure, so
that the streaming :class:`phaserkit.filters.VariablePhaser` interpolates their sections;
:class:`PaperForm` is the paper's own form (a common numerator, denominator coefficients
polynomial in the amplitude, clamped to the range they are valid for), read by
:func:`paper_eq25` or fitted by :func:`fit_paper_form`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from .. import _validate as V
from ._arguments import check_amplitudes_phis as _amplitudes_phis
from ._arguments import check_design_band as _design_band
from ._arguments import check_estimator as _estimator_name
from ._arguments import check_fs_for_band as _fs_for_band
from ._arguments import check_interp as _interp_name
from ._arguments import check_method as _method
from ._arguments import check_order as _order
from ._placement import corners_for as _corners_for
from ._placement import normalised_roots as _normalised_roots
from ._placement import pair_phase as _pair_phase
from ._report_text import short_number as _g
from ._report_text import text_table as _text_table
from ._response import check_response as _check_response
from ._response import read_only as _ro
from .lead import Phaser

__all__ = ["VariableDesign", "VariableReport", "variable_phaser", "PaperForm", "paper_eq25", "fit_paper_form"]


def _sos_resp(sos: np.ndarray, f_hz: np.ndarray, fs: float) -> np.ndarray:
    zi = np.exp(-2j * np.pi * np.asarray(f_hz) / fs)[:, None]
    num = sos[None, :, 0] + sos[None, :, 1] * zi + sos[None, :, 2] * zi**2
    den = sos[None, :, 3] + sos[None, :, 4] * zi + sos[None, :, 5] * zi**2
    return np.prod(num / den, axis=1)


def _sos_pole_radius(sos: np.ndarray) -> float:
    r = 0.0
    for a in sos[:, 3:]:
        roots = np.roots(np.trim_zeros(a, "b")) if np.any(a[1:] != 0) else np.zeros(0)
        if len(roots):
            r = max(r, float(np.max(np.abs(roots))))
    return r


# ---------------------------------------------------------------------------------------------
# variable phaser (Section VI-C, eq. 25 generalised)


@dataclass(frozen=True)
class VariableReport:
    """Phase versus amplitude and stability of an interpolated variable phaser, at one fs.

    Attributes
    ----------
    amplitudes : the dense grid of amplitudes checked (from the first to the last design).
    phi_target_deg : phi interpolated linearly between the design amplitudes.
    phase_centre_deg : phase of the interpolated sections at the band's geometric centre.
    max_phase_error_deg : per amplitude, max |phase - target| over the band.
    gain_range_db : per amplitude, the gain range over the band.
    max_pole_radius : per amplitude, the largest pole modulus of the interpolated sections.
    stable : every interpolated filter on the grid has all poles inside the unit circle.
    """

    fs: float
    interp: str
    amplitudes: np.ndarray
    phi_target_deg: np.ndarray
    phase_centre_deg: np.ndarray
    max_phase_error_deg: np.ndarray
    gain_range_db: np.ndarray
    max_pole_radius: np.ndarray
    stable: bool

    def __str__(self) -> str:
        a = np.atleast_1d(self.amplitudes)
        err = np.atleast_1d(self.max_phase_error_deg)
        gr = np.atleast_1d(self.gain_range_db)
        rad = np.atleast_1d(self.max_pole_radius)
        rows = [
            ("fs / interpolation", f"{_g(self.fs)} Hz / {self.interp}"),
            ("stable", "yes (every pole inside the unit circle)" if self.stable else "NO: a pole on or outside the unit circle"),
        ]
        if a.size:
            rows += [
                ("amplitudes", f"{_g(a[0])} to {_g(a[-1])} ({a.size} checked)"),
                ("max phase error", f"{_g(np.max(err))} deg (at A = {_g(a[int(np.argmax(err))])})"),
                ("gain range", f"{_g(np.min(gr))} to {_g(np.max(gr))} dB"),
                ("max pole radius", f"{np.max(rad):.6f}"),
            ]
        notes = []
        if a.size:
            notes.append(f"{'A':>10} {'phi target':>11} {'phase at centre':>16} {'max err':>9} {'gain range':>11} "
                         f"{'pole radius':>12}")
            pick = np.unique(np.linspace(0, a.size - 1, min(a.size, 9)).round().astype(int))
            notes += [f"{_g(a[i]):>10} {_g(np.atleast_1d(self.phi_target_deg)[i]):>11} "
                      f"{_g(np.atleast_1d(self.phase_centre_deg)[i]):>16} {_g(err[i]):>9} {_g(gr[i]):>11} "
                      f"{rad[i]:>12.6f}" for i in pick]
            notes.append("(degrees and dB; " + (f"{pick.size} of {a.size} amplitudes shown)" if pick.size < a.size
                                               else "every amplitude shown)"))
        return _text_table("VariableReport: interpolated variable phaser", rows, notes)


@dataclass(frozen=True, eq=False)
class VariableDesign:
    """One lead design per amplitude, all with the same structure, for a variable phaser.

    Every design has `order` real pole/zero pairs; :meth:`sos_table` orders the sections of each
    design the same way (pairs by frequency, two per section), so interpolating coefficients
    between neighbouring amplitudes moves each pole and zero continuously. Linear interpolation of
    second-order sections with real poles stays stable: the stability triangle of (a1, a2) is
    convex.

    Example
    -------
    >>> v = variable_phaser([1.0, 3.0, 7.0], [1.5, 3.0, 4.0], (0.05, 5.0))
    >>> v.sos_table(1000.0).shape
    (3, 2, 6)
    """

    amplitudes: np.ndarray
    phi_deg: np.ndarray
    band_hz: Tuple[float, float]
    order: int
    method: str
    estimator: str
    interp: str
    designs: Tuple[Phaser, ...]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, VariableDesign):
            return NotImplemented
        return (
            np.array_equal(self.amplitudes, other.amplitudes)
            and np.array_equal(self.phi_deg, other.phi_deg)
            and (self.band_hz, self.order, self.method, self.estimator, self.interp)
            == (other.band_hz, other.order, other.method, other.estimator, other.interp)
            and self.designs == other.designs
        )

    __hash__ = None  # type: ignore[assignment]

    def sos_table(self, fs: float) -> np.ndarray:
        """(m, n_sections, 6) sections, one design per amplitude, matched section order."""
        return np.stack([d.sos(fs) for d in self.designs])

    def sections_at(self, amplitude: Any, fs: float, *, poly_degree: int = 2, table: Optional[np.ndarray] = None) -> np.ndarray:
        """Sections at an amplitude by this design's `interp` (clamped to the design range).

        "linear": piecewise linear in amplitude; "step": the design of the largest amplitude not
        above it; "poly": a least-squares polynomial of degree min(poly_degree, m - 1) per
        coefficient. A slow reference for the streaming filter's interpolation.
        """
        tab = self.sos_table(fs) if table is None else table
        amps = self.amplitudes
        a = float(np.clip(V.real(amplitude, "amplitude"), amps[0], amps[-1]))
        if len(amps) == 1:
            return tab[0].copy()
        if self.interp == "step":
            return tab[int(np.searchsorted(amps, a, side="right")) - 1].copy()
        if self.interp == "poly":
            deg = min(V.integer(poly_degree, "poly_degree", minimum=0), len(amps) - 1)
            flat = tab.reshape(len(amps), -1)
            coef = np.polyfit(amps, flat, deg)
            return np.array([np.polyval(coef[:, i], a) for i in range(flat.shape[1])]).reshape(tab.shape[1:])
        j = int(np.clip(np.searchsorted(amps, a, side="right") - 1, 0, len(amps) - 2))
        t = (a - amps[j]) / (amps[j + 1] - amps[j])
        return (1 - t) * tab[j] + t * tab[j + 1]

    def stream(self, fs: float, **kw: Any) -> Any:
        """The streaming `phaserkit.filters.VariablePhaser` at `fs` (extra keywords passed on)."""
        table = self.sos_table(fs)
        from .. import filters

        return filters.VariablePhaser(self.amplitudes, table, estimator=self.estimator, interp=self.interp, fs=fs, **kw)

    def report(self, fs: float, n: int = 201, *, poly_degree: int = 2) -> VariableReport:
        """Phase versus amplitude and pole radii of the interpolated sections on a dense grid."""
        fs = _fs_for_band(fs, self.band_hz)
        n = V.integer(n, "n", minimum=2)
        tab = self.sos_table(fs)
        amps = np.linspace(self.amplitudes[0], self.amplitudes[-1], n) if len(self.amplitudes) > 1 else self.amplitudes.copy()
        f = np.geomspace(self.band_hz[0], self.band_hz[1], 201)
        fc = np.sqrt(self.band_hz[0] * self.band_hz[1])
        target = np.interp(amps, self.amplitudes, self.phi_deg)
        pc, err, gr, rad = (np.empty(len(amps)) for _ in range(4))
        for i, a in enumerate(amps):
            sec = self.sections_at(a, fs, poly_degree=poly_degree, table=tab)
            h = _sos_resp(sec, np.r_[fc, f], fs)
            ph = np.degrees(np.angle(h))
            pc[i] = ph[0]
            err[i] = np.max(np.abs(ph[1:] - target[i]))
            g = 20 * np.log10(np.abs(h[1:]))
            gr[i] = g.max() - g.min()
            rad[i] = _sos_pole_radius(sec)
        return VariableReport(fs, self.interp, _ro(amps), _ro(target), _ro(pc), _ro(err), _ro(gr), _ro(rad), bool(np.all(rad < 1)))


def variable_phaser(
    amplitudes: Any,
    phi_deg: Any,
    band_hz: Tuple[float, float],
    order: int = 4,
    method: str = "minimax",
    estimator: str = "reversal",
    interp: str = "linear",
) -> VariableDesign:
    """One lead phaser per amplitude, sharing structure, for `filters.VariablePhaser`.

    Parameters
    ----------
    amplitudes : strictly increasing amplitudes (half peak-to-peak), length m.
    phi_deg : the phase (degrees, each in (-90, 90)) to add at each amplitude, length m.
    band_hz, order, method : as :func:`phaserkit.design.lead_phaser`; every amplitude gets the
        same order and method. Minimax designs are warm-started from their neighbour.
    estimator, interp : passed to the streaming filter (see docs/contracts.md).

    Example
    -------
    >>> v = variable_phaser([1.0, 7.0], [1.5, 4.0], (0.05, 5.0))
    >>> bool(v.report(1000.0, n=21).stable)
    True
    """
    amps, phis = _amplitudes_phis(amplitudes, phi_deg)
    band = _design_band(band_hz)
    n = _order(order)
    method = _method(method)
    estimator = _estimator_name(estimator)
    interp = _interp_name(interp)
    w1, w2 = 2 * np.pi * band[0], 2 * np.pi * band[1]
    designs = []
    prev: Optional[Tuple[float, Any]] = None
    for ph in phis:
        phi = np.radians(abs(float(ph)))
        start = prev[1] if (prev is not None and prev[0] == phi) else None
        zc, pc = _corners_for(phi, w1, w2, n, method, None, start)
        prev = (phi, (zc, pc))
        designs.append(Phaser(float(ph), band, *_normalised_roots(float(ph), band, zc, pc), method))
    return VariableDesign(_ro(amps), _ro(phis), band, n, method, estimator, interp, tuple(designs))


# ---------------------------------------------------------------------------------------------
# the paper's form: common numerator, denominator coefficients polynomial in x (eq. 25)


@dataclass(frozen=True, eq=False)
class PaperForm:
    """L(s, x) = N(s) / (s^n + b_{n-1}(x) s^{n-1} + ... + b_0(x)), x = |u| clamped to x_range.

    Attributes
    ----------
    numerator : N(s) coefficients, highest power first (length n+1).
    den_poly : (n, d+1) array; row i holds the polynomial in x (numpy.polyval order) of the
        coefficient of s^(n-1-i), i.e. b_{n-1}, ..., b_0 as eq. (25) lists b3, b2, b1, b0.
    x_range : (lo, hi) the amplitudes the form is valid for; x is clamped into it (eq. 25's
        quadratics peak near x = 7 and the phase falls again beyond).

    Example
    -------
    >>> f = paper_eq25()
    >>> bool(f.phase_centre_deg([7.0])[0] == f.phase_centre_deg([9.0])[0])
    True
    """

    numerator: np.ndarray
    den_poly: np.ndarray
    x_range: Tuple[float, float]
    band_hz: Tuple[float, float]

    def denominator(self, x: float) -> np.ndarray:
        """Denominator coefficients at amplitude x (clamped)."""
        xc = float(np.clip(V.real(x, "x"), *self.x_range))
        return np.r_[1.0, [np.polyval(row, xc) for row in self.den_poly]]

    def freqresp(self, f_hz: Any, x: float) -> np.ndarray:
        """Complex response at `f_hz` for amplitude x (clamped)."""
        f = V.as_1d(f_hz, "f_hz")
        den = self.denominator(x)
        s = 2j * np.pi * f
        with np.errstate(all="ignore"):
            h = np.polyval(self.numerator, s) / np.polyval(den, s)
        _check_response(h, f)
        return h

    def phase_centre_deg(self, x: Any) -> np.ndarray:
        """Phase (degrees) at the band's geometric centre for each amplitude in `x`."""
        fc = np.sqrt(self.band_hz[0] * self.band_hz[1])
        return np.array([np.degrees(np.angle(self.freqresp(fc, float(v))[0])) for v in V.as_1d(x, "x")])

    def max_pole_real(self, x: Any) -> np.ndarray:
        """Largest real part of the poles (rad/s) for each amplitude in `x`: < 0 means stable."""
        return np.array([np.max(np.roots(self.denominator(float(v))).real) for v in V.as_1d(x, "x")])


def paper_eq25(x_max: float = 7.0) -> PaperForm:
    """The paper's variable phaser, eq. (25) (piezo, 0.05-5 Hz), clamped to 0 <= x <= x_max.

    The vertices of its four quadratics lie at x = 6.5 to 7.0: beyond, the phase would fall as
    the amplitude grows, so x is clamped at `x_max` (default 7).
    """
    num = np.array([1, 39.87, 277.65, 373.28, 73.05])
    den = np.array([[-0.046, 0.60, 41.5], [-0.56, 7.5, 298], [-1.09, 14.9, 414], [-0.31, 4.36, 84.7]])
    return PaperForm(_ro(num), _ro(den), (0.0, V.positive(x_max, "x_max")), (0.05, 5.0))


def fit_paper_form(
    amplitudes: Any, phi_deg: Any, band_hz: Tuple[float, float], order: int = 4, degree: int = 2
) -> PaperForm:
    """Fit the paper's form: a common numerator, denominator coefficients polynomial in x.

    The numerator is that of the minimax design for the mean phase; for each amplitude the poles
    alone are then fitted (least squares on the phase error over the band), and each denominator
    coefficient is fitted by a polynomial of degree min(degree, m - 1) in the amplitude.
    Coefficient polynomials are what the paper stores; prefer :func:`variable_phaser`, whose
    sections interpolate poles and zeros directly.

    Example
    -------
    >>> f = fit_paper_form([1.0, 3.0, 7.0], [1.5, 3.0, 4.0], (0.05, 5.0))
    >>> f.den_poly.shape
    (4, 3)
    """
    from scipy.optimize import least_squares

    amps, phis = _amplitudes_phis(amplitudes, phi_deg)
    band = _design_band(band_hz)
    n = _order(order)
    deg = V.integer(degree, "degree", minimum=0)
    w1, w2 = 2 * np.pi * band[0], 2 * np.pi * band[1]
    phi_mid = float(np.mean(phis))
    zc0, pc0 = _corners_for(np.radians(abs(phi_mid)), w1, w2, n, "minimax", None)
    base = Phaser(phi_mid, band, *_normalised_roots(phi_mid, band, zc0, pc0), "minimax")
    zc = np.sort(-base.zeros.real)
    lw = np.linspace(np.log(w1), np.log(w2), 200)
    dens = []
    lp0 = np.log(np.sort(-base.poles.real))
    for ph in phis:
        target = np.radians(float(ph))

        def resid(lp: np.ndarray) -> np.ndarray:
            return _pair_phase(lw, np.log(zc), np.sort(lp)) - target

        lp = np.sort(least_squares(resid, lp0, xtol=1e-14, ftol=1e-14).x)
        lp0 = lp
        dens.append(np.real(np.poly(-np.exp(lp)))[1:])
    dens_arr = np.array(dens)  # (m, n): b_{n-1} .. b_0 per amplitude
    d = min(deg, len(amps) - 1)
    den_poly = np.array([np.polyfit(amps, dens_arr[:, i], d) for i in range(n)])
    return PaperForm(_ro(np.real(np.poly(-zc))), _ro(den_poly), (float(amps[0]), float(amps[-1])), band)
