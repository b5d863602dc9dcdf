"""The FIR Hilbert phaser, cos(phi) u - sin(phi) H[u] with a windowed transformer (paper, VI-A).

Its accuracy is stated in samples per cycle (:meth:`HilbertDesign.report`), the only scale an FIR
knows; the causal filter lags by (numtaps - 1) / 2 samples. The limits on the length and on
Kaiser's beta are those of the streaming filter, :class:`phaserkit.filters.HilbertPhaser`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Tuple, Union

import numpy as np

from .. import _validate as V
from ..filters import MAX_KAISER_BETA, MAX_NUMTAPS
from ._report_text import short_number as _g
from ._report_text import text_table as _text_table
from ._response import read_only as _ro

__all__ = ["HilbertDesign", "HilbertReport", "hilbert_phaser"]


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
        from .. import filters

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
