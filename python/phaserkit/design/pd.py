"""The PD phaser, cos(phi) + sin(phi) s / w0: exact gain and phase at one frequency (paper, VI-B).

:meth:`PDDesign.report` shows how fast it leaves phi away from f0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from .. import _validate as V
from ._arguments import check_fs_for_band as _fs_for_band
from ._arguments import check_frequency as _frequency
from ._report_text import short_number as _g
from ._report_text import text_table as _text_table
from ._response import check_response as _check_response
from ._response import read_only as _ro

__all__ = ["PDDesign", "PDReport", "pd_phaser"]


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

    def __post_init__(self) -> None:
        # the checks of pd_phaser, also for a PDDesign built directly (or unpickled)
        object.__setattr__(self, "phi_deg", V.phi_deg(self.phi_deg))
        object.__setattr__(self, "f0_hz", _frequency(self.f0_hz, "f0_hz"))
        if self.rolloff_hz is not None:
            object.__setattr__(self, "rolloff_hz", _frequency(self.rolloff_hz, "rolloff_hz"))

    @property
    def zpk(self) -> Tuple[np.ndarray, np.ndarray, float]:
        """Zeros, poles and gain in s (rad/s).

        The zero lies at -w0 / tan(phi): for a phase below about 1e-290 deg it is beyond the float
        range (ValueError naming phi_deg); :meth:`freqresp` evaluates the sum form and needs none.
        """
        phi = np.radians(self.phi_deg)
        w0 = 2 * np.pi * self.f0_hz
        if phi == 0:
            z, k = np.zeros(0), 1.0
        else:
            with np.errstate(over="ignore"):
                z, k = np.array([-w0 / np.tan(phi)]), np.sin(phi) / w0
            if not np.isfinite(z[0]):
                raise ValueError(f"phi_deg: {self.phi_deg!r} deg puts the zero -w0 / tan(phi) beyond the float range; "
                                 "the zpk form needs |phi| of at least about 1e-290 deg")
        if self.rolloff_hz is None:
            return z, np.zeros(0), k
        wr = 2 * np.pi * self.rolloff_hz
        return z, np.array([-wr]), k * wr

    def freqresp(self, f_hz: Any) -> np.ndarray:
        """Complex response at `f_hz` (Hz): cos(phi) + sin(phi) j f / f0, over 1 + j f / f_r with a
        roll-off (the sum form: no root to overflow for a phase near 0)."""
        f = V.as_1d(f_hz, "f_hz")
        phi = np.radians(self.phi_deg)
        with np.errstate(all="ignore"):
            h = np.cos(phi) + np.sin(phi) * (1j * (f / self.f0_hz))
            if self.rolloff_hz is not None:
                h = h / (1.0 + 1j * (f / self.rolloff_hz))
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
        from .. import filters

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
    return PDDesign(phi_deg, f0_hz, rolloff_hz)
