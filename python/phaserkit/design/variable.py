"""Hilbert, PD and variable phasers, the paper's eq. (25) form, loop gain, JSON and C export.

Private: the public names are re-exported by :mod:`phaserkit.design`.
"""

from __future__ import annotations

import json
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Tuple, Union

import numpy as np

from . import _lead
from . import _validate as V
from .design import (
    FORMAT,
    _g,
    _text_table,
    FORMAT_VERSION,
    Phaser,
    _band,
    _check_response,
    _corners_for,
    _design_band,
    _fs_for_band,
    _method,
    _normalised,
    _order,
    _prod_resp,
)


def _ro(a: Any, dtype: Any = float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


def _interp_name(interp: Any) -> str:
    if interp not in ("linear", "poly", "step"):
        raise ValueError(f"interp: must be one of ('linear', 'poly', 'step'), got {interp!r}")
    return str(interp)


def _estimator_name(est: Any) -> str:
    if est not in ("instantaneous", "peak", "reversal"):
        raise ValueError(f"estimator: must be one of ('instantaneous', 'peak', 'reversal'), got {est!r}")
    return str(est)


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
# Hilbert FIR phaser (Section VI-A)

# Longest FIR accepted (the streaming filter costs numtaps multiply-adds per sample; the report
# evaluates thousands of frequencies): far beyond any use, refused before allocating.
MAX_NUMTAPS = 100_001
# Kaiser's beta above this overflows the Bessel function I0 (every weight would be NaN).
MAX_KAISER_BETA = 700.0


@dataclass(frozen=True)
class HilbertReport:
    """Accuracy of a FIR Hilbert phaser, in samples per cycle (the only scale an FIR knows).

    Attributes
    ----------
    bound_deg : the phase-error bound the range is stated for.
    spc_min, spc_max : the contiguous range of samples per cycle (around 4, a quarter of fs)
        over which |phase error| <= bound_deg once the delay is removed.
    max_gain_error_db : largest |gain| (dB) over that range.
    delay_samples : (numtaps - 1) / 2, the lag of the causal filter: at N samples per cycle it
        costs 360 * delay / N degrees unless the reference is delayed as much (paper, VI-A).
    """

    phi_deg: float
    numtaps: int
    window: Union[str, Tuple[Any, ...]]
    bound_deg: float
    spc_min: float
    spc_max: float
    max_gain_error_db: float
    delay_samples: float

    def __str__(self) -> str:
        return _text_table(
            f"HilbertReport: phi = {_g(self.phi_deg)} deg, {self.numtaps} taps, window {self.window!r}",
            [
                ("phi (target phase)", f"{_g(self.phi_deg)} deg"),
                ("taps / window", f"{self.numtaps} / {self.window!r}"),
                (f"|phase error| <= {_g(self.bound_deg)} deg",
                 f"from {_g(self.spc_min)} to {_g(self.spc_max)} samples per cycle"),
                ("max gain error there", f"{_g(self.max_gain_error_db)} dB"),
                ("delay", f"{_g(self.delay_samples)} samples (360 * delay / N deg at N samples per cycle)"),
            ],
        )


@dataclass(frozen=True, eq=False)
class HilbertDesign:
    """y[n] = cos(phi) u[n-d] - sin(phi) H[u][n-d]: a windowed FIR Hilbert phaser (lead for phi > 0).

    With H{cos} = sin, eq. (9)'s plus sign is a lag; the minus sign here makes phi > 0 a lead.

    Example
    -------
    >>> h = hilbert_phaser(30.0, 31)
    >>> h.delay_samples
    15.0
    """

    phi_deg: float
    numtaps: int
    window: Union[str, Tuple[Any, ...]]
    taps: np.ndarray
    weights: np.ndarray

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HilbertDesign):
            return NotImplemented
        return (self.phi_deg, self.numtaps, self.window) == (other.phi_deg, other.numtaps, other.window) and np.array_equal(self.taps, other.taps)

    __hash__ = None  # type: ignore[assignment]

    @property
    def delay_samples(self) -> float:
        """Group delay of the causal filter, (numtaps - 1) / 2 samples."""
        return (self.numtaps - 1) / 2.0

    def freqresp_spc(self, spc: Any, *, remove_delay: bool = True) -> np.ndarray:
        """Complex response at `spc` samples per cycle (delay removed by default)."""
        spc = V.as_1d(spc, "spc")
        if np.any(spc < 2):
            raise ValueError("spc: samples per cycle must be >= 2 (the Nyquist limit)")
        w = 2 * np.pi / spc
        k = np.arange(self.numtaps)
        # in blocks of frequencies: the (frequencies x taps) matrix stays a few MB for long filters
        rows = max(1, (1 << 18) // self.numtaps)
        h = np.concatenate([np.exp(-1j * np.outer(w[i : i + rows], k)) @ self.taps for i in range(0, len(w), rows)]) if len(w) else np.zeros(0, complex)
        return h * np.exp(1j * w * self.delay_samples) if remove_delay else h

    def freqresp(self, f_hz: Any, fs: float) -> np.ndarray:
        """Complex response at `f_hz` for sample rate `fs` (delay included: the causal filter)."""
        fs = V.positive(fs, "fs")
        f = V.as_1d(f_hz, "f_hz")
        return self.freqresp_spc(fs / np.maximum(f, 1e-300), remove_delay=False)

    def report(self, bound_deg: float = 1.0) -> HilbertReport:
        """Range of samples per cycle over which |phase error| <= `bound_deg` (delay removed)."""
        b = V.positive(bound_deg, "bound_deg")

        def errs(log_spc: np.ndarray) -> np.ndarray:
            h = self.freqresp_spc(np.exp(log_spc))
            return np.abs(np.degrees(np.angle(h * np.exp(-1j * np.radians(self.phi_deg))))) - b

        def err(log_spc: float) -> float:
            return float(errs(np.array([log_spc]))[0])

        grid = np.linspace(np.log(2.0), np.log(1e6), 4000)
        e = errs(grid)
        i0 = int(np.argmin(np.abs(grid - np.log(4.0))))
        if e[i0] > 0:
            return HilbertReport(self.phi_deg, self.numtaps, self.window, b, np.nan, np.nan, np.nan, self.delay_samples)
        lo = i0
        while lo > 0 and e[lo - 1] <= 0:
            lo -= 1
        hi = i0
        while hi < len(grid) - 1 and e[hi + 1] <= 0:
            hi += 1

        def edge(a: float, c: float) -> float:
            # a inside (err <= 0), c outside: bisect
            for _ in range(50):
                m = 0.5 * (a + c)
                if err(m) <= 0:
                    a = m
                else:
                    c = m
            return a

        u_lo = grid[lo] if lo == 0 else edge(grid[lo], grid[lo - 1])
        u_hi = grid[hi] if hi == len(grid) - 1 else edge(grid[hi], grid[hi + 1])
        spc = np.exp(np.linspace(u_lo, u_hi, 400))
        g = 20 * np.log10(np.abs(self.freqresp_spc(spc)))
        return HilbertReport(self.phi_deg, self.numtaps, self.window, b, float(np.exp(u_lo)), float(np.exp(u_hi)),
                             float(np.max(np.abs(g))), self.delay_samples)

    def stream(self, fs: Optional[float] = None) -> Any:
        """The streaming `phaserkit.filters.HilbertPhaser` (an FIR needs no sample rate)."""
        from . import filters

        # the weights, not the name: the stream then has exactly these taps
        return filters.HilbertPhaser(self.phi_deg, self.numtaps, window=np.array(self.weights))


def hilbert_phaser(phi_deg: float, numtaps: int, window: Union[str, Tuple[Any, ...]] = "hamming") -> HilbertDesign:
    """FIR Hilbert phaser of odd length `numtaps` with a window (paper, Section VI-A).

    Parameters
    ----------
    phi_deg : phase in (-90, 90) degrees, positive a lead.
    numtaps : odd length L >= 3; the causal filter lags by (L - 1) / 2 samples.
    window : a `scipy.signal.get_window` name or (name, parameter) tuple, symmetric, e.g.
        "hamming" (default), "blackman", ("kaiser", 8.0). Hann and Blackman use the L interior
        points of an L + 2 window (no zero end taps), as `filters.HilbertPhaser` does.

    Example
    -------
    >>> r = hilbert_phaser(30.0, 63).report(bound_deg=1.0)
    >>> bool(r.spc_min < 4 < r.spc_max)
    True
    """
    from scipy import signal

    phi = V.phi_deg(phi_deg)
    L = V.integer(numtaps, "numtaps", minimum=3)
    if L > MAX_NUMTAPS:
        raise ValueError(f"numtaps: must be an odd integer in [3, {MAX_NUMTAPS}], got {L}")
    if L % 2 == 0:
        raise ValueError(f"numtaps: must be odd (a type III Hilbert transformer), got {L}")
    if isinstance(window, list):
        window = tuple(window)  # from JSON
    if not isinstance(window, (str, tuple)):
        raise TypeError(f"window: expected a window name or a (name, parameter) tuple, got {type(window).__name__}")
    if isinstance(window, tuple):
        if len(window) == 0 or not isinstance(window[0], str):
            raise ValueError(f"window: expected a window name or a (name, parameter, ...) tuple, got {window!r}")
        for j, v in enumerate(window[1:], start=1):
            V.real(v, f"window[{j}]")
        if window[0] == "kaiser" and len(window) == 2 and not abs(window[1]) <= MAX_KAISER_BETA:
            raise ValueError(f"window[1] (kaiser beta): must satisfy |beta| <= {MAX_KAISER_BETA}, got {window[1]!r}")
    try:
        with np.errstate(all="ignore"):
            if window in ("hann", "hanning", "blackman"):
                # these are zero at both ends: take the L interior points of L + 2, as
                # phaserkit.filters.HilbertPhaser does, so that no tap is wasted
                win = signal.get_window("hann" if window == "hanning" else window, L + 2, fftbins=False)[1:-1]
            else:
                win = signal.get_window(window, L, fftbins=False)
    except (ValueError, TypeError, IndexError) as exc:
        raise ValueError(f"window: {exc}") from None
    if not np.all(np.isfinite(win)):
        raise ValueError(f"window: {window!r} gives non-finite weights (a window parameter out of range)")
    d = (L - 1) // 2
    k = np.arange(L) - d
    hil = np.zeros(L)
    odd = k % 2 != 0
    # the ideal transformer -j sgn(w): h[k] = 2 / (pi k) for odd k (paper, eq. 12)
    hil[odd] = 2.0 / (np.pi * k[odd])
    taps = -np.sin(np.radians(phi)) * hil * win
    taps[d] += np.cos(np.radians(phi))
    return HilbertDesign(phi, L, window, _ro(taps), _ro(win))


# ---------------------------------------------------------------------------------------------
# PD phaser (Section VI-B)


@dataclass(frozen=True)
class PDReport:
    """Accuracy of a PD phaser away from its design frequency.

    Attributes
    ----------
    bound_deg : the phase-error bound of the band below.
    f_lo_hz, f_hi_hz : the contiguous band around f0 where |phase error| <= bound_deg.
    f_hz, phase_error_deg, gain_db : the error and gain at the frequencies asked for.
    """

    phi_deg: float
    f0_hz: float
    bound_deg: float
    f_lo_hz: float
    f_hi_hz: float
    f_hz: np.ndarray
    phase_error_deg: np.ndarray
    gain_db: np.ndarray

    def __str__(self) -> str:
        f = np.atleast_1d(self.f_hz)
        rows = [
            ("phi (target phase)", f"{_g(self.phi_deg)} deg at f0 = {_g(self.f0_hz)} Hz"),
            (f"|phase error| <= {_g(self.bound_deg)} deg", f"{_g(self.f_lo_hz)} - {_g(self.f_hi_hz)} Hz"),
        ]
        notes = []
        if f.size:
            notes.append(f"{'f (Hz)':>10} {'phase error (deg)':>18} {'gain (dB)':>10}")
            pick = np.unique(np.linspace(0, f.size - 1, min(f.size, 12)).round().astype(int))
            notes += [f"{_g(f[i]):>10} {_g(np.atleast_1d(self.phase_error_deg)[i]):>18} "
                      f"{_g(np.atleast_1d(self.gain_db)[i]):>10}" for i in pick]
            if pick.size < f.size:
                notes.append(f"({pick.size} of {f.size} frequencies shown)")
        return _text_table("PDReport: PD phaser (exact phase and gain at f0 only)", rows, notes)


@dataclass(frozen=True)
class PDDesign:
    """cos(phi) + sin(phi) s / w0 (paper, eq. 13): exact gain and phase at f0 only.

    `rolloff_hz` adds a first-order pole 1 / (1 + s / (2 pi f_r)) to make it proper.

    Example
    -------
    >>> pd = pd_phaser(30.0, 1.0)
    >>> round(float(np.degrees(np.angle(pd.freqresp(1.0)[0]))), 9)
    30.0
    """

    phi_deg: float
    f0_hz: float
    rolloff_hz: Optional[float] = None

    @property
    def zpk(self) -> Tuple[np.ndarray, np.ndarray, float]:
        """Zeros, poles and gain in s (rad/s)."""
        phi = np.radians(self.phi_deg)
        w0 = 2 * np.pi * self.f0_hz
        if phi == 0:
            z, k = np.zeros(0), 1.0
        else:
            z, k = np.array([-w0 / np.tan(phi)]), np.sin(phi) / w0
        if self.rolloff_hz is None:
            return z, np.zeros(0), k
        wr = 2 * np.pi * self.rolloff_hz
        return z, np.array([-wr]), k * wr

    def freqresp(self, f_hz: Any) -> np.ndarray:
        """Complex response at `f_hz` (Hz)."""
        f = V.as_1d(f_hz, "f_hz")
        z, p, k = self.zpk
        with np.errstate(all="ignore"):
            h = _prod_resp(z, p, k, 2j * np.pi * f)
        _check_response(h, f)
        return h

    def report(self, f_hz: Any = None, bound_deg: float = 1.0) -> PDReport:
        """Phase error and gain at `f_hz` (default: f0 x [0.1, 0.5, 1, 2, 10]), and the band within `bound_deg`."""
        b = V.positive(bound_deg, "bound_deg")
        f = self.f0_hz * np.array([0.1, 0.5, 1.0, 2.0, 10.0]) if f_hz is None else V.as_1d(f_hz, "f_hz")

        def err(lf: float) -> float:
            return abs(np.degrees(np.angle(self.freqresp(np.exp(lf))[0])) - self.phi_deg) - b

        l0 = np.log(self.f0_hz)

        def edge(direction: float) -> float:
            # walk out in octaves until outside (or 6 decades), then bisect
            a = l0
            for _ in range(40):
                c = a + direction * np.log(2.0)
                if err(c) > 0:
                    break
                a = c
            else:
                return np.exp(a)
            for _ in range(60):
                m = 0.5 * (a + c)
                if err(m) <= 0:
                    a = m
                else:
                    c = m
            return float(np.exp(a))

        if err(l0) > 0:
            lo = hi = np.nan
        else:
            lo, hi = edge(-1.0), edge(1.0)
        h = self.freqresp(f)
        return PDReport(self.phi_deg, self.f0_hz, b, lo, hi, _ro(f),
                        _ro(np.degrees(np.angle(h)) - self.phi_deg), _ro(20 * np.log10(np.abs(h))))

    def stream(self, fs: float) -> Any:
        """The streaming `phaserkit.filters.PDPhaser` at sample rate `fs`."""
        fs = _fs_for_band(fs, (self.f0_hz * 0.5, self.f0_hz))
        from . import filters

        return filters.PDPhaser(self.phi_deg, self.f0_hz, fs, rolloff_hz=self.rolloff_hz)


def pd_phaser(phi_deg: float, f0_hz: float, *, rolloff_hz: Optional[float] = None) -> PDDesign:
    """PD approximation of the phaser, exact at `f0_hz` (paper, Section VI-B).

    Away from f0 the phase is atan(tan(phi) f / f0): with phi = 30 deg it is already about 16 deg
    at f0 / 2 and 49 deg at 2 f0 (see :meth:`PDDesign.report`).

    Example
    -------
    >>> r = pd_phaser(30.0, 1.0).report(bound_deg=1.0)
    >>> bool(r.f_lo_hz < 1.0 < r.f_hi_hz)
    True
    """
    phi = V.phi_deg(phi_deg)
    f0 = V.positive(f0_hz, "f0_hz")
    fr = None if rolloff_hz is None else V.positive(rolloff_hz, "rolloff_hz")
    return PDDesign(phi, f0, fr)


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
        from . import filters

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


def _amplitudes_phis(amplitudes: Any, phi_deg: Any) -> Tuple[np.ndarray, np.ndarray]:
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
        designs.append(_normalised(float(ph), band, zc, pc, method))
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
    base = _normalised(phi_mid, band, zc0, pc0, "minimax")
    zc = np.sort(-base.zeros.real)
    lw = np.linspace(np.log(w1), np.log(w2), 200)
    dens = []
    lp0 = np.log(np.sort(-base.poles.real))
    for ph in phis:
        target = np.radians(float(ph))

        def resid(lp: np.ndarray) -> np.ndarray:
            return _lead.pair_phase(lw, np.log(zc), np.sort(lp)) - target

        lp = np.sort(least_squares(resid, lp0, xtol=1e-14, ftol=1e-14).x)
        lp0 = lp
        dens.append(np.real(np.poly(-np.exp(lp)))[1:])
    dens_arr = np.array(dens)  # (m, n): b_{n-1} .. b_0 per amplitude
    d = min(deg, len(amps) - 1)
    den_poly = np.array([np.polyfit(amps, dens_arr[:, i], d) for i in range(n)])
    return PaperForm(_ro(np.real(np.poly(-zc))), _ro(den_poly), (float(amps[0]), float(amps[-1])), band)


# ---------------------------------------------------------------------------------------------
# loop gain (design step 4)


@dataclass(frozen=True)
class LoopGain:
    """The largest loop gain k for the loop k * L(s) * P(s), and the margins it leaves.

    Attributes
    ----------
    gain : min(gain_margin_limit, gain_authority_limit).
    limited_by : "margin", "authority", or "data" when the margins still hold but the gain
        crossover would leave the frequencies of the response (extend the data to go further).
    gain_margin_limit : largest k (from small gains up) keeping phase margin >= margin_deg and
        gain margin > 1 on the response given.
    gain_authority_limit : largest k keeping reference_amplitude * max |k L / (1 + k L P)| <=
        authority (inf without an authority).
    phase_margin_deg, crossover_hz : the smallest phase margin at gain `gain` and where.
    gain_margin_db, phase_crossover_hz : the smallest gain margin at `gain` and where (inf when
        the phase never reaches -180 deg on the data).
    command_peak : reference_amplitude * max |k L / (1 + k L P)|, the actuator amplitude needed.
    """

    gain: float
    limited_by: str
    gain_margin_limit: float
    gain_authority_limit: float
    phase_margin_deg: float
    crossover_hz: float
    gain_margin_db: float
    phase_crossover_hz: float
    command_peak: float
    margin_deg: float
    authority: Optional[float]


def _is_model(m: Any) -> bool:
    return hasattr(m, "linear_freqresp") or hasattr(m, "freqresp") or callable(m)


def _model_resp(m: Any, f: np.ndarray) -> np.ndarray:
    """Complex response at f (Hz) of a modelled system, whatever its library's convention."""
    mod = type(m).__module__.split(".")[0]
    if mod == "control":
        # python-control systems are called with the complex frequency s (rad/s)
        return np.asarray(m(2j * np.pi * f), dtype=complex).ravel()
    if mod == "scipy":
        # scipy.signal.lti.freqresp takes w in rad/s and returns (w, H)
        return np.asarray(m.freqresp(w=2 * np.pi * f)[1], dtype=complex)
    if hasattr(m, "linear_freqresp"):
        return np.asarray(m.linear_freqresp(f), dtype=complex)
    if hasattr(m, "freqresp"):
        return np.asarray(m.freqresp(f), dtype=complex)
    return np.asarray(m(f), dtype=complex)


def _plant_arrays(plant_response: Any, f_hz: Any) -> Tuple[np.ndarray, np.ndarray]:
    if isinstance(plant_response, tuple) and len(plant_response) == 2:
        f, h = plant_response
    elif hasattr(plant_response, "f_hz") and hasattr(plant_response, "response"):
        f, h = plant_response.f_hz, plant_response.response
    elif _is_model(plant_response):
        if f_hz is None:
            raise ValueError("f_hz: needed to evaluate a modelled plant response (a callable, a Plant or an LTI model)")
        f = V.as_1d(f_hz, "f_hz")
        h = _model_resp(plant_response, f)
    else:
        raise TypeError(
            "plant_response: expected a FrequencyResponse-like object (f_hz, response), a (f_hz, H) tuple, a callable or a Plant"
        )
    f = V.as_1d(f, "plant_response.f_hz", min_len=2)
    h = np.asarray(h, dtype=complex).ravel()
    if h.shape != f.shape:
        raise ValueError(f"plant_response: response has shape {h.shape}, f_hz has {f.shape}")
    V.check_finite(np.abs(h), "plant_response.response")
    if np.any(f <= 0):
        raise ValueError("plant_response.f_hz: frequencies must be > 0")
    o = np.argsort(f)
    return f[o], h[o]


def _phaser_resp(phaser: Any, f: np.ndarray) -> np.ndarray:
    if phaser is None:
        return np.ones(len(f), complex)
    if _is_model(phaser):
        return _model_resp(phaser, f)
    arr = np.asarray(phaser, dtype=complex)
    if arr.shape != f.shape:
        raise ValueError(f"phaser: expected an object with freqresp(f_hz), a callable or {f.shape} responses")
    return arr


def _crossings(y: np.ndarray, level: float) -> np.ndarray:
    """Fractional indices where y crosses `level` (linear interpolation)."""
    d = y - level
    i = np.nonzero((d[:-1] > 0) != (d[1:] > 0))[0]
    return i + d[i] / (d[i] - d[i + 1])


def _margins(k: float, f: np.ndarray, G: np.ndarray):
    lf = np.log(f)
    lg = np.log(np.abs(G)) + np.log(k)
    ph = np.degrees(np.unwrap(np.angle(G)))
    pm, fc = np.inf, np.nan
    for c in _crossings(lg, 0.0):
        i = int(c)
        t = c - i
        p = ph[i] + t * (ph[min(i + 1, len(ph) - 1)] - ph[i])
        # the phase is unwrapped from the principal value at the lowest frequency, so that a
        # phase beyond -180 deg (an unstable crossing) gives a negative margin
        m = p + 180.0
        if m < pm:
            pm, fc = m, float(np.exp(lf[i] + t * (lf[min(i + 1, len(lf) - 1)] - lf[i])))
    gm, fp = np.inf, np.nan
    lo, hi = np.floor((ph.min() + 180) / 360), np.ceil((ph.max() + 180) / 360)
    for j in np.arange(lo, hi + 1):
        for c in _crossings(ph, -180.0 + 360.0 * j):
            i = int(c)
            t = c - i
            g = lg[i] + t * (lg[min(i + 1, len(lg) - 1)] - lg[i])
            v = -g * 20 / np.log(10)
            if v < gm:
                gm, fp = v, float(np.exp(lf[i] + t * (lf[min(i + 1, len(lf) - 1)] - lf[i])))
    # the loop must be below unit gain at the top of the data, or no margin can be claimed
    top_ok = lg[-1] < 0
    return pm, fc, gm, fp, top_ok


def _authority(authority: Any) -> Optional[float]:
    """The command amplitude allowed: a number, or a saturation (lo, hi) around zero."""
    if authority is None:
        return None
    if isinstance(authority, (tuple, list, np.ndarray)):
        if len(authority) != 2:
            raise ValueError(f"authority: expected a number or a saturation (lo, hi), got {len(authority)} values")
        lo, hi = V.real(authority[0], "authority[0]"), V.real(authority[1], "authority[1]")
        if not lo < 0 < hi:
            raise ValueError(f"authority: a saturation (lo, hi) must satisfy lo < 0 < hi, got ({lo!r}, {hi!r})")
        # a command symmetric about zero saturates at the nearer limit
        return min(-lo, hi)
    return V.positive(authority, "authority")


def loop_gain(
    plant_response: Any,
    phaser: Any = None,
    margin_deg: float = 45.0,
    authority: Optional[float] = None,
    *,
    reference_amplitude: float = 1.0,
    band_hz: Optional[Tuple[float, float]] = None,
    f_hz: Any = None,
) -> LoopGain:
    """Largest loop gain keeping a phase margin and the actuator's authority (paper, step 4).

    The loop is u = k L (r - y), y = P u. From a measured or modelled response of P, the gain
    limit for stability is the largest k, growing from small gains, for which every gain
    crossover of k L P has a phase margin >= `margin_deg`, every phase crossover a gain margin
    > 0 dB, and the loop gain is below one at the highest frequency of the data (an open-loop
    stable plant is assumed: the data cannot show unstable poles). The authority limit is the
    largest k for which the command stays within `authority` for a reference of amplitude
    `reference_amplitude` at every frequency of the data (or of `band_hz`):
    reference_amplitude * |k L / (1 + k L P)| <= authority.

    Parameters
    ----------
    plant_response : `identify.FrequencyResponse`-like (``f_hz``, ``response``), a ``(f_hz, H)``
        tuple, or a model: a callable ``H(f_hz)``, a `Plant` (its ``linear_freqresp``), an object
        with ``freqresp(f_hz)`` (a `Phaser`), a python-control system or a `scipy.signal.lti`.
    phaser : a model as above (a `Phaser`, `PDDesign`, a python-control system, ...), or None (1).
    margin_deg : required phase margin, in (0, 180) degrees.
    authority : the largest command amplitude the actuator allows (same units as u), a
        saturation (lo, hi) with lo < 0 < hi (the nearer limit counts), or None.
    f_hz : frequencies for a modelled plant; by default three decades either side of the
        phaser's band (below the plant's Nyquist frequency when it has an ``fs``).

    Example
    -------
    >>> import numpy as np
    >>> f = np.geomspace(0.01, 100, 400)
    >>> P = 1 / (1 + 1j * f / 1.0) ** 3
    >>> lg = loop_gain((f, P), None, margin_deg=45)
    >>> bool(abs(lg.phase_margin_deg - 45) < 0.5)
    True
    """
    if f_hz is None and not hasattr(plant_response, "f_hz") and not isinstance(plant_response, tuple):
        band = getattr(phaser, "band_hz", None)
        if band is not None:
            # a modelled plant: three decades either side of the phaser's band, below Nyquist
            hi = band[1] * 1e3
            fs = getattr(plant_response, "fs", None)
            if isinstance(fs, numbers.Real) and float(fs) > 0:
                hi = min(hi, 0.49 * float(fs))
            f_hz = np.geomspace(band[0] * 1e-3, hi, 3000)
    f, P = _plant_arrays(plant_response, f_hz)
    md = V.real(margin_deg, "margin_deg")
    if not 0 < md < 180:
        raise ValueError(f"margin_deg: must lie in (0, 180) degrees, got {md!r}")
    ua = _authority(authority)
    ra = V.positive(reference_amplitude, "reference_amplitude")
    L = _phaser_resp(phaser, f)
    G = L * P
    if np.any(np.abs(G) == 0):
        raise ValueError("plant_response: the loop response is zero at some frequency")
    sel = np.ones(len(f), bool)
    if band_hz is not None:
        b = _band(band_hz)
        sel = (f >= b[0]) & (f <= b[1])
        if not sel.any():
            raise ValueError(f"band_hz: no frequency of the response lies in {b}")

    def margin_ok(k: float) -> bool:
        pm, _, gm, _, top = _margins(k, f, G)
        return bool(top and pm >= md and gm > 0)

    def command(k: float) -> float:
        return float(ra * np.max(np.abs(k * L[sel] / (1 + k * G[sel]))))

    def auth_ok(k: float) -> bool:
        return ua is None or command(k) <= ua

    mags = np.abs(G)
    grid = np.geomspace(1e-3 / mags.max(), 1e3 / mags.min(), 600)

    def limit(ok: Callable[[float], bool]) -> float:
        prev = None
        for k in grid:
            if not ok(k):
                if prev is None:
                    return 0.0
                a, c = np.log(prev), np.log(k)
                for _ in range(60):
                    m = 0.5 * (a + c)
                    if ok(np.exp(m)):
                        a = m
                    else:
                        c = m
                return float(np.exp(a))
            prev = k
        return float(grid[-1]) if ok is not auth_ok else np.inf

    k_m = limit(margin_ok)
    k_a = np.inf if ua is None else limit(auth_ok)
    k = min(k_m, k_a)
    by = "margin" if k_m <= k_a else "authority"
    if by == "margin" and k_m > 0:
        # just above the limit: did a margin fail, or did the crossover leave the data?
        pm1, _, gm1, _, top1 = _margins(k_m * (1 + 1e-6), f, G)
        if pm1 >= md and gm1 > 0 and not top1:
            by = "data"
    pm, fc, gm, fp, _ = _margins(k, f, G) if k > 0 else (np.inf, np.nan, np.inf, np.nan, True)
    return LoopGain(float(k), by, k_m, float(k_a), float(pm), float(fc), float(gm), float(fp),
                    command(k) if k > 0 else 0.0, md, ua)


# ---------------------------------------------------------------------------------------------
# JSON design files


def _roots_out(r: np.ndarray) -> list:
    r = np.asarray(r)
    return [[float(v.real), float(v.imag)] for v in r.astype(complex)]


def _field(d: Any, key: str, where: str) -> Any:
    """d[key] of a design file's object, or ValueError naming the missing field."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object with the design's fields, got {type(d).__name__}")
    if key not in d:
        raise ValueError(f"{where}.{key}: missing from the design file (fields present: {', '.join(map(repr, d)) or 'none'})")
    return d[key]


def _text_field(d: Any, key: str, where: str) -> str:
    v = _field(d, key, where)
    if not isinstance(v, str):
        raise TypeError(f"{where}.{key}: expected a string, got {type(v).__name__}")
    return v


def _roots_in(v: Any, name: str) -> np.ndarray:
    if not isinstance(v, list) or not all(isinstance(r, list) and len(r) == 2 for r in v):
        raise ValueError(f"{name}: expected a list of [real, imag] pairs, got {json.dumps(v)[:80]}")
    a = np.zeros((len(v), 2))
    for i, (re, im) in enumerate(v):
        a[i] = V.real(re, f"{name}[{i}][0]"), V.real(im, f"{name}[{i}][1]")
    r = a[:, 0] + 1j * a[:, 1]
    return r.real.copy() if np.all(a[:, 1] == 0) else r


def _lead_dict(p: Phaser) -> dict:
    return {"phi_deg": p.phi_deg, "band_hz": list(p.band_hz), "method": p.method, "gain": p.gain,
            "zeros": _roots_out(p.zeros), "poles": _roots_out(p.poles)}


def _lead_from(d: Any, where: str = "text") -> Phaser:
    def f(k: str) -> Any:
        return _field(d, k, where)

    return Phaser(V.real(f("phi_deg"), f"{where}.phi_deg"), _band(f("band_hz"), f"{where}.band_hz"),
                  _roots_in(f("zeros"), f"{where}.zeros"), _roots_in(f("poles"), f"{where}.poles"),
                  V.real(f("gain"), f"{where}.gain"), _text_field(d, "method", where))


def to_json(design: Any) -> str:
    """A versioned JSON text of a design; :func:`from_json` gives back an equal object.

    Floats are written with 17 significant digits (Python's repr), so roots round-trip exactly.

    Example
    -------
    >>> ph = lead_phaser(38.0, (0.01, 0.1))
    >>> from_json(to_json(ph)) == ph
    True
    """
    head = {"format": FORMAT, "version": FORMAT_VERSION}
    if isinstance(design, Phaser):
        body = {"kind": "lead", **_lead_dict(design)}
    elif isinstance(design, VariableDesign):
        body = {"kind": "variable", "amplitudes": design.amplitudes.tolist(), "phi_deg": design.phi_deg.tolist(),
                "band_hz": list(design.band_hz), "order": design.order, "method": design.method,
                "estimator": design.estimator, "interp": design.interp,
                "designs": [_lead_dict(p) for p in design.designs]}
    elif isinstance(design, HilbertDesign):
        body = {"kind": "hilbert", "phi_deg": design.phi_deg, "numtaps": design.numtaps, "window": design.window}
    elif isinstance(design, PDDesign):
        body = {"kind": "pd", "phi_deg": design.phi_deg, "f0_hz": design.f0_hz, "rolloff_hz": design.rolloff_hz}
    else:
        raise TypeError(f"design: expected a Phaser, VariableDesign, HilbertDesign or PDDesign, got {type(design).__name__}")
    return json.dumps({**head, **body}, indent=1)


def from_json(text: str) -> Any:
    """Read a design written by :func:`to_json` (checks the format name and version)."""
    if not isinstance(text, (str, bytes, bytearray)):
        raise TypeError(f"text: expected the JSON text of a design (str), got {type(text).__name__}")
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"text: not a JSON design file ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"text: not a {FORMAT} file (format field {d.get('format') if isinstance(d, dict) else None!r})")
    if d.get("version") != FORMAT_VERSION:
        raise ValueError(f"version: this phaserkit reads design files of version {FORMAT_VERSION}, got {d.get('version')!r}")
    kind = d.get("kind")
    if kind == "lead":
        return _lead_from(d)
    if kind == "variable":
        amps, phis = _amplitudes_phis(_field(d, "amplitudes", "text"), _field(d, "phi_deg", "text"))
        band = _band(_field(d, "band_hz", "text"), "text.band_hz")
        order = _order(_field(d, "order", "text"))
        method = _method(_field(d, "method", "text"))
        estimator = _estimator_name(_field(d, "estimator", "text"))
        interp = _interp_name(_field(d, "interp", "text"))
        items = _field(d, "designs", "text")
        if not isinstance(items, list) or len(items) != len(amps):
            got = f"{len(items)} designs" if isinstance(items, list) else type(items).__name__
            raise ValueError(f"text.designs: expected a list of {len(amps)} designs (one per amplitude), got {got}")
        designs = tuple(_lead_from(p, f"text.designs[{j}]") for j, p in enumerate(items))
        for j, p in enumerate(designs):
            if p.order != order:
                raise ValueError(f"text.designs[{j}]: has {p.order} poles, the file's order is {order}")
        return VariableDesign(_ro(amps), _ro(phis), band, order, method, estimator, interp, designs)
    if kind == "hilbert":
        w = _field(d, "window", "text")
        return hilbert_phaser(_field(d, "phi_deg", "text"), _field(d, "numtaps", "text"), window=tuple(w) if isinstance(w, list) else w)
    if kind == "pd":
        return pd_phaser(_field(d, "phi_deg", "text"), _field(d, "f0_hz", "text"), rolloff_hz=d.get("rolloff_hz"))
    raise ValueError(f"kind: unknown design kind {kind!r} (lead, variable, hilbert, pd)")


def save(design: Any, path: Union[str, Path]) -> None:
    """Write :func:`to_json` of `design` to `path`."""
    Path(path).write_text(to_json(design) + "\n", encoding="utf-8")


def load(path: Union[str, Path]) -> Any:
    """Read a design file written by :func:`save`."""
    return from_json(Path(path).read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------------------
# C header for an embedded controller


def _c_num(v: float) -> str:
    s = repr(float(v))
    return s if ("e" in s or "." in s or "inf" in s or "nan" in s) else s + ".0"


def _c_rows(sos: np.ndarray, indent: str) -> str:
    return ",\n".join(indent + "{" + ", ".join(_c_num(v) for v in row) + "}" for row in sos)


def c_header(design: Any, fs: float, name: str = "phaser") -> str:
    """C99 header text with the sections (and a variable phaser's tables) and a step function.

    The cascade runs in direct form I (state: the last two inputs and outputs of each section),
    which tolerates coefficients that change every sample, as the variable phaser's do. For a
    :class:`VariableDesign`, ``NAME_coeffs(amplitude, sos)`` interpolates the table linearly
    (clamped) and ``NAME_step_at(&st, amplitude, x)`` filters one sample at that amplitude;
    estimating the amplitude is left to the controller.

    Example
    -------
    >>> text = c_header(lead_phaser(38.0, (0.01, 0.1)), 100.0, name="sma")
    >>> "sma_step" in text
    True
    """
    if not isinstance(name, str) or not name.isidentifier() or not name.isascii():
        raise ValueError(f"name: must be a C identifier, got {name!r}")
    up = name.upper()
    if isinstance(design, Phaser):
        sos = design.sos(fs)
        tables = None
    elif isinstance(design, VariableDesign):
        tables = design.sos_table(fs)
        sos = tables[0]
    else:
        raise TypeError(f"design: expected a Phaser or VariableDesign, got {type(design).__name__}")
    ns = sos.shape[0]
    out = [
        f"/* {name}: phaser sections generated by phaserkit.design (format {FORMAT_VERSION}).",
        f" * fs = {_c_num(fs)} Hz; sections b0 b1 b2 a0 a1 a2 with y = b0 x0 + b1 x1 + b2 x2 - a1 y1 - a2 y2. */",
        f"#ifndef {up}_H",
        f"#define {up}_H",
        "",
        f"#define {up}_NSEC {ns}",
        f"#define {up}_FS {_c_num(fs)}",
        "",
        f"typedef struct {{ double x1[{up}_NSEC], x2[{up}_NSEC], y1[{up}_NSEC], y2[{up}_NSEC]; }} {name}_state;",
        "",
        f"static void {name}_reset({name}_state *s)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {up}_NSEC; ++i) {{ s->x1[i] = s->x2[i] = s->y1[i] = s->y2[i] = 0.0; }}",
        "}",
        "",
        "/* one sample through the cascade with the given sections (direct form I) */",
        f"static double {name}_step_with({name}_state *s, const double sos[{up}_NSEC][6], double x)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {up}_NSEC; ++i) {{",
        "        const double *c = sos[i];",
        "        double y = (c[0] * x + c[1] * s->x1[i] + c[2] * s->x2[i] - c[4] * s->y1[i] - c[5] * s->y2[i]) / c[3];",
        "        s->x2[i] = s->x1[i]; s->x1[i] = x;",
        "        s->y2[i] = s->y1[i]; s->y1[i] = y;",
        "        x = y;",
        "    }",
        "    return x;",
        "}",
        "",
    ]
    if tables is None:
        out += [
            f"static const double {name}_sos[{up}_NSEC][6] = {{",
            _c_rows(sos, "    "),
            "};",
            "",
            f"static double {name}_step({name}_state *s, double x) {{ return {name}_step_with(s, {name}_sos, x); }}",
            "",
        ]
    else:
        m = tables.shape[0]
        blocks = ",\n".join("    {\n" + _c_rows(t, "        ") + "\n    }" for t in tables)
        out += [
            f"#define {up}_NAMP {m}",
            f"static const double {name}_amplitudes[{up}_NAMP] = {{{', '.join(_c_num(a) for a in design.amplitudes)}}};",
            f"static const double {name}_table[{up}_NAMP][{up}_NSEC][6] = {{",
            blocks,
            "};",
            "",
            "/* sections at an amplitude: linear interpolation between the designs, clamped */",
            f"static void {name}_coeffs(double a, double sos[{up}_NSEC][6])",
            "{",
            "    int j = 0, i, c;",
            "    double t;",
            f"    if ({up}_NAMP == 1 || a <= {name}_amplitudes[0]) {{ j = 0; t = 0.0; }}",
            f"    else if (a >= {name}_amplitudes[{up}_NAMP - 1]) {{ j = {up}_NAMP - 2; t = 1.0; }}",
            "    else {",
            f"        while (j < {up}_NAMP - 2 && a >= {name}_amplitudes[j + 1]) ++j;",
            f"        t = (a - {name}_amplitudes[j]) / ({name}_amplitudes[j + 1] - {name}_amplitudes[j]);",
            "    }",
            f"    for (i = 0; i < {up}_NSEC; ++i)",
            "        for (c = 0; c < 6; ++c)",
            f"            sos[i][c] = {up}_NAMP == 1 ? {name}_table[0][i][c]",
            f"                : (1.0 - t) * {name}_table[j][i][c] + t * {name}_table[j + 1][i][c];",
            "}",
            "",
            f"static double {name}_step_at({name}_state *s, double amplitude, double x)",
            "{",
            f"    double sos[{up}_NSEC][6];",
            f"    {name}_coeffs(amplitude, sos);",
            f"    return {name}_step_with(s, (const double (*)[6])sos, x);",
            "}",
            "",
        ]
    out += [f"#endif /* {up}_H */", ""]
    return "\n".join(out)


from .design import lead_phaser  # noqa: E402,F401  (used in docstring examples)
