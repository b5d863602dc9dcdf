"""Slow, obvious stand-ins for a plant and a phaser, for the closed-loop and CLI tests.

They follow the streaming contract (process(x, out=None), reset, state carried across calls,
picklable) with plain numpy and scipy, so the closed-loop code can be tested before (and
independently of) the native plant and filters.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from scipy import signal


class RelayPlant:
    """y = sum of relays (a discrete Preisach operator) + an optional first-order linear part.

    Relays switch up at alpha and down at beta (beta < alpha), all start down. Weights are
    uniform over a triangle of thresholds inside [lo, hi].
    """

    def __init__(self, fs: float, lo: float = -1.0, hi: float = 1.0, n: int = 12, linear: float = 0.0,
                 pole_hz: float = 5.0) -> None:
        self.fs = fs
        self.input_range = (lo, hi)
        grid = np.linspace(lo, hi, n + 1)
        mids = 0.5 * (grid[1:] + grid[:-1])
        a, b = np.meshgrid(mids, mids, indexing="ij")
        keep = a > b
        self.alpha, self.beta = a[keep], b[keep]
        self.weight = np.full(self.alpha.size, (hi - lo) / self.alpha.size)
        self.linear = linear
        # the linear part: a first-order low-pass, bilinear, with its own state
        self._b, self._a = signal.bilinear([2 * math.pi * pole_hz], [1.0, 2 * math.pi * pole_hz], fs)
        self.reset()

    def reset(self) -> None:
        self.state_up = np.zeros(self.alpha.size, dtype=bool)
        self.zi = np.zeros(1)

    def process(self, u: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        x = np.asarray(u, dtype=np.float64).reshape(-1)
        y = np.empty_like(x) if out is None else out
        lo = self.input_range[0]
        for i, v in enumerate(x):
            self.state_up |= v >= self.alpha
            self.state_up &= ~(v <= self.beta)
            # relays output +-1/2 around the middle, so the loop is centred on the input range
            y[i] = float(np.sum(self.weight[self.state_up])) + lo
        if self.linear:
            lin, self.zi = signal.lfilter(self._b, self._a, x, zi=self.zi)
            y += self.linear * lin
        return y


class SosPhaser:
    """A fixed SOS cascade with carried state (what filters.SosFilter promises)."""

    def __init__(self, sos: np.ndarray) -> None:
        self.sos = np.asarray(sos, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        self.zi = np.zeros((self.sos.shape[0], 2))

    def process(self, x: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        xx = np.asarray(x, dtype=np.float64).reshape(-1)
        y, self.zi = signal.sosfilt(self.sos, xx, zi=self.zi)
        if out is not None:
            out[:] = y
            return out
        return y


def lead_sos(phi_deg: float, f_lo: float, f_hi: float, fs: float, sections: int = 3) -> np.ndarray:
    """A cascade of first-order leads spread log-evenly over [f_lo, f_hi], unit gain at the centre.

    Each section (s + z)/(s + p) with p = q z gives a maximum lead asin((q-1)/(q+1)) at sqrt(z p);
    spreading several keeps the phase near phi over the band (a crude phaser).
    """
    per = math.radians(phi_deg) / sections
    q = (1 + math.sin(per)) / (1 - math.sin(per))
    centres = np.geomspace(f_lo, f_hi, sections)
    z_all, p_all = [], []
    for fc in centres:
        wc = 2 * math.pi * fc
        z_all.append(-wc / math.sqrt(q))
        p_all.append(-wc * math.sqrt(q))
    zd, pd, kd = signal.bilinear_zpk(z_all, p_all, 1.0, fs)
    fc = math.sqrt(f_lo * f_hi)
    _, h = signal.freqz_zpk(zd, pd, kd, worN=[fc], fs=fs)
    kd = kd / abs(h[0])
    return signal.zpk2sos(zd, pd, kd)


class VariableGainPhaser:
    """A toy amplitude-scheduled processor: picks one of two SOS cascades by the running peak.

    Enough to check that the closed loop drives anything with a streaming process().
    """

    def __init__(self, small: np.ndarray, large: np.ndarray, threshold: float) -> None:
        self.small, self.large, self.threshold = SosPhaser(small), SosPhaser(large), threshold
        self.reset()

    def reset(self) -> None:
        self.small.reset()
        self.large.reset()
        self.peak = 0.0

    def process(self, x: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        xx = np.asarray(x, dtype=np.float64).reshape(-1)
        a, b = self.small.process(xx), self.large.process(xx)
        y = np.empty_like(xx) if out is None else out
        for i, v in enumerate(xx):
            self.peak = max(abs(v), 0.999 * self.peak)
            y[i] = b[i] if self.peak > self.threshold else a[i]
        return y
