"""Preset plants modelled on the two experiments of Cruz-Hernandez & Hayward (2001).

* :func:`sma`: an antagonist pair of shape-memory-alloy wires (Section VIII-A, Figs. 13-14,
  Table I): a large quasi-static lag (about 38 deg), saturation, a dead-band, slow.
* :func:`piezo`: a piezoceramic bimorph (Section VIII-B, Figs. 18-19, Table II): a small lag
  (about 1.5 to 4 deg) growing with amplitude, flat response up to a sharp resonance.

Both are y = L[u] + Gamma[u] (:class:`phaserkit.Plant`), with Gamma a Preisach operator whose
density is Gaussian in (coercive, interaction) coordinates: a relay with thresholds
(alpha, beta) has coercivity c = (alpha - beta)/2 and interaction (bias) m = (alpha + beta)/2,
and the density is proportional to exp(-(c - c0)^2 / (2 sc^2)) exp(-(m - m0)^2 / (2 sm^2))
over the limiting triangle alpha >= beta of [u_min, u_max] (``Preisach.gaussian`` with
``coercive_dist="normal"``). A density centred off m = 0 gives asymmetric loops. The
parameters were tuned by measuring the first-harmonic phase of y against a sinusoidal u (exact
DFT over whole cycles, after one settling cycle); the measured tables are in each docstring and
in docs/plant.md. Both start demagnetised (the device at rest).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from ._validate import positive
from .plant import Plant
from .preisach import Preisach

__all__ = ["sma", "piezo"]


@dataclass(frozen=True)
class _GaussianDensity:
    """A Preisach density Gaussian in (coercive, interaction) coordinates on an n x n grid."""

    u_min: float
    u_max: float
    n: int
    c0: float  # mean coercivity (input units)
    sc: float  # its spread
    m0: float  # mean interaction (bias); non-zero gives asymmetric loops
    sm: float  # its spread
    total: float  # total weight (output units)

    def operator(self) -> Preisach:
        """The operator (:meth:`Preisach.gaussian` with a normal coercivity law truncated to
        c >= 0), starting demagnetised: the device at rest, so that loops and the output at
        rest are centred on the grid's middle."""
        return Preisach.gaussian(
            self.u_min,
            self.u_max,
            self.n,
            coercive_mean=self.c0,
            coercive_std=self.sc,
            interaction_std=self.sm,
            total=self.total,
            interaction_mean=self.m0,
            coercive_dist="normal",
            initial="demagnetised",
        )


def _first_harmonic_lag_deg(
    plant: Plant, amplitude: float, f_hz: float, *, offset: float = 0.0, cycles: int = 2, settle: int = 1
) -> float:
    """Phase lag (deg, positive = lag) of y's first harmonic behind u = offset + A sin(2 pi f t).

    The period is rounded to a whole number of samples N = round(fs / f), and the DFT bin is
    taken exactly over `cycles` whole periods after `settle` periods. The plant is reset first
    and after, so the call leaves it in its initial state.
    """
    n = int(round(plant.fs / f_hz))
    if n < 8:
        raise ValueError(f"f_hz: {f_hz} Hz is too close to fs = {plant.fs} Hz (fewer than 8 samples per period)")
    k = np.arange((settle + cycles) * n)
    u = offset + amplitude * np.sin(2.0 * np.pi * k / n)
    plant.reset()
    y = plant.process(u)
    plant.reset()
    e = np.exp(-2j * np.pi * np.arange(cycles * n) / n)
    ratio = np.dot(y[settle * n :], e) / np.dot(u[settle * n :], e)
    return float(-np.degrees(np.angle(ratio)))


# --- SMA ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _SmaParams:
    # Preisach grid over the dead-banded drive (drive units); total weight in mm
    density: _GaussianDensity = _GaussianDensity(
        u_min=-0.9, u_max=0.9, n=80, c0=0.49, sc=0.2, m0=0.03, sm=0.15, total=1.0
    )
    deadband: float = 0.1  # input dead-band half-width (drive units)
    input_saturation: Tuple[float, float] = (-1.0, 1.0)
    output_saturation: Tuple[float, float] = (-0.95, 0.9)  # mm; unequal stops: asymmetric loops
    gain: float = 0.1  # linear path, mm per drive unit
    corner_hz: float = 0.05  # its first-order corner
    input_range: Tuple[float, float] = (-1.0, 1.0)
    nominal_amplitude: float = 0.8


_SMA = _SmaParams()


def sma(fs: float = 20.0, *, method: str = "bilinear") -> Plant:
    """An antagonist shape-memory-alloy pair, modelled on the paper's first experiment.

    Input u: normalised differential heating drive (1 = full current in one wire, -1 in the
    other); output y: displacement in mm. The model is, in order:

    * input saturation to [-1, 1] (the drive's limits);
    * input dead-band of half-width 0.1 (too little current to start the phase transformation);
    * Gamma: a Preisach operator on [-0.8, 0.8] with a Gaussian density (64 x 64 grid),
      coercivity c0 = 0.41 +- 0.15, interaction 0.03 +- 0.10 (the offset makes the loop slightly
      asymmetric), total weight 1 mm;
    * L = 0.1 / (s / (2 pi 0.05) + 1): a small, slow thermal path, 0.1 mm per unit drive with a
      corner at 0.05 Hz;
    * output saturation to [-0.9, 0.95] mm (the mechanical stops).

    The quasi-static lag is mostly hysteretic: about 38 deg at the nominal amplitude 0.8 and
    0.01 Hz, within 37-40 deg from amplitude 0.5 to 0.9. Measured first-harmonic lag (deg) with
    the defaults (fs = 20 Hz):

    ================  =====  =====  =====  =====  =====  =====  =====  =====
    amplitude          0.3    0.4    0.5    0.6    0.7    0.8    0.9    1.0
    lag at 0.01 Hz     29.1   34.8   38.2   39.6   39.5   38.4   36.8   34.6
    ================  =====  =====  =====  =====  =====  =====  =====  =====

    ================  =====  =====  =====  =====  =====  =====  =====
    f (Hz)            0.001  0.005  0.01   0.02   0.05   0.1    0.2
    lag at A = 0.8     37.7   38.0   38.4   39.1   40.6   41.1   40.9
    ================  =====  =====  =====  =====  =====  =====  =====

    The output stops are reached from amplitude about 0.9; at 0.8 the output spans about
    -0.85 to +0.75 mm, so a closed loop should ask for less than about 0.7 mm.

    Parameters
    ----------
    fs : float
        Sample rate in Hz. Recommended: 20 Hz (the interesting band is 0.01 to 0.1 Hz; 20 Hz
        leaves room for a controller's dynamics up to a few Hz).
    method : {"bilinear", "zoh"}
        Discretisation of the linear part (see :class:`phaserkit.Plant`).

    Returns
    -------
    Plant
        With ``input_range = (-1.0, 1.0)`` and ``nominal_amplitude = 0.8``.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import plants
    >>> p = plants.sma()
    >>> t = np.arange(0, 200, 1 / p.fs)
    >>> y = p.process(0.8 * np.sin(2 * np.pi * 0.01 * t))
    >>> bool(y.max() <= 0.95 and y.min() >= -0.9)
    True
    """
    c = _SMA
    tau = 1.0 / (2.0 * np.pi * c.corner_hz)
    return Plant(
        fs,
        c.density.operator(),
        ([c.gain], [tau, 1.0]),
        input_saturation=c.input_saturation,
        input_deadband=c.deadband,
        output_saturation=c.output_saturation,
        method=method,
        input_range=c.input_range,
        nominal_amplitude=c.nominal_amplitude,
    )


# --- piezo -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _PiezoParams:
    # Preisach grid in V; total weight in um
    density: _GaussianDensity = _GaussianDensity(
        u_min=-10.0, u_max=10.0, n=100, c0=8.0, sc=6.0, m0=0.0, sm=0.3, total=1.25
    )
    gain: float = 1.0  # static gain of the linear (reversible) path, um per V
    resonance_hz: float = 100.0
    damping: float = 0.02
    input_range: Tuple[float, float] = (-7.0, 7.0)
    nominal_amplitude: float = 3.0


_PIEZO = _PiezoParams()


def piezo(
    fs: float = 2000.0,
    *,
    method: str = "bilinear",
    resonance_hz: Optional[float] = None,
    damping: Optional[float] = None,
) -> Plant:
    """A piezoceramic bimorph, modelled on the paper's second experiment.

    Input u: drive voltage in V (the paper's test amplitudes are 1 to 6.5); output y: tip
    displacement in um, static gain about 1 um/V. The model:

    * L = k w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) with k = 1 um/V, w_n = 2 pi 100 rad/s,
      zeta = 0.02: flat up to a sharp resonance (peak about 28 dB) at 100 Hz, more than a decade
      above the 0.05 to 5 Hz operating band;
    * Gamma: a Preisach operator on [-10, 10] V, Gaussian density (100 x 100 grid) with
      coercivity 6 +- 8 V, interaction 0 +- 0.5 V, total weight 1.4 um: symmetric loops whose
      lag grows with amplitude (small loops are nearly reversible);
    * no saturation or dead-band within the input range.

    The lag grows roughly as the square root of the amplitude: about 1.5 deg at 1 V and 4 deg
    at 7 V (the paper's 1:7 inputs), flat in frequency over the operating band. Measured
    first-harmonic lag (deg) with the defaults (fs = 2000 Hz):

    ================  =====  =====  =====  =====  =====  =====  =====  =====
    amplitude (V)      0.25   0.5    1      2      3      4.5    6.5    7
    lag at 1 Hz        0.52   0.95   1.57   2.25   2.72   3.29   3.91   4.05
    ================  =====  =====  =====  =====  =====  =====  =====  =====

    ================  =====  =====  =====  =====  =====  =====  =====  =====
    f (Hz)             0.05   0.1    0.5    1      2      5      10     20
    lag at A = 3 V     2.70   2.70   2.71   2.72   2.74   2.79   2.90   3.18
    ================  =====  =====  =====  =====  =====  =====  =====  =====

    At the paper's Table II conditions (0.05 Hz, 6.5), (0.1, 4.5), (0.5, 3), (1.0, 1.0) the lag
    is 3.89, 3.27, 2.71, 1.57 deg reading A as amplitude, or 2.79, 2.34, 1.93, 0.95 deg reading
    it as peak-to-peak; both readings lie inside the input range.

    Parameters
    ----------
    fs : float
        Sample rate in Hz. Recommended: 2000 Hz (20 samples per resonance period; the bilinear
        transform then puts the resonance 0.8 % low; raise fs for more accuracy).
    method : {"bilinear", "zoh"}
        Discretisation of the linear part.
    resonance_hz : float, optional
        Move the resonance (default 100 Hz).
    damping : float, optional
        Its damping ratio zeta (default 0.02, a peak of 1/(2 zeta) = 25). Feedback around this
        plant needs a loop roll-off well below the resonance, as on the real device.

    Returns
    -------
    Plant
        With ``input_range = (-7.0, 7.0)`` and ``nominal_amplitude = 3.0``.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import plants
    >>> p = plants.piezo()
    >>> t = np.arange(0, 2, 1 / p.fs)
    >>> y = p.process(3.0 * np.sin(2 * np.pi * 1.0 * t))
    >>> bool(2.5 < y[1000:].max() < 4.5)
    True
    """
    c = _PIEZO
    f_n = c.resonance_hz if resonance_hz is None else positive(resonance_hz, "resonance_hz")
    zeta = c.damping if damping is None else positive(damping, "damping")
    wn = 2.0 * np.pi * f_n
    lin = ([c.gain * wn**2], [1.0, 2.0 * zeta * wn, wn**2])
    return Plant(
        fs,
        c.density.operator(),
        lin,
        method=method,
        input_range=c.input_range,
        nominal_amplitude=c.nominal_amplitude,
    )
