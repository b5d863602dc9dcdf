"""Excitation signals for identifying the phase lag of a hysteretic transducer.

Three signals, each returned as an `Excitation` (time, input, sample rate and the segments it is
made of), so that `phaserkit.identify.bode` knows where each step starts, how long it settles and
what frequency it carries:

- `stepped_sine`: one steady sine per (amplitude, frequency), a whole number of cycles each,
  the first `settle_cycles` of every step left out of the analysis. A Preisach operator needs one
  full cycle after an amplitude change to reach its periodic loop, the linear part a few time
  constants: settling covers both.
- `log_sweep`: an exponential chirp per amplitude (constant number of cycles per decade, the
  sweep of the paper's Siglab analyser).
- `alternating`: the paper's Fig. 18 test signal, a sine whose amplitude decreases while its
  frequency increases, step by step (defaults from its Table II: 0.05, 0.1, 0.5, 1 Hz at
  6.5, 4.5, 3, 1 peak-to-peak).

Every step starts and ends at the offset (sine phase 0), so the signal is continuous. Amplitudes
are half of peak-to-peak, frequencies in Hz.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from ._validate import integer as _integer
from ._validate import positive as _positive
from ._validate import real as _real
from .closedloop import MAX_SINE_SAMPLES as MAX_SAMPLES

__all__ = ["Segment", "Excitation", "stepped_sine", "log_sweep", "alternating"]


@dataclass(frozen=True)
class Segment:
    """One step (or sweep) of an excitation, as sample indices into its record.

    Attributes
    ----------
    start, stop : int
        The segment is ``u[start:stop]``.
    settle : int
        First sample of the part meant for analysis (``start`` plus the settling cycles).
    amplitude : float
        Half of peak-to-peak of the input in this segment.
    f_hz : float
        Frequency in Hz (the start frequency of a sweep).
    f_end_hz : float
        End frequency of a sweep; equal to `f_hz` for a steady step.
    kind : str
        ``"step"`` or ``"sweep"``.
    """

    start: int
    stop: int
    settle: int
    amplitude: float
    f_hz: float
    f_end_hz: float
    kind: str = "step"

    @property
    def analysis(self) -> slice:
        """Slice of the samples meant for analysis (settling excluded)."""
        return slice(self.settle, self.stop)

    def phase(self, fs: float) -> np.ndarray:
        """Instantaneous phase (rad) of the input's sine over the analysed samples.

        Steps count it from `start`, sweeps from the start of the chirp (`settle`), so that
        ``offset + amplitude * sin(phase)`` reproduces the analysed input.
        """
        fs = _positive(fs, "fs")
        start = _integer(self.start, "start")
        settle = _integer(self.settle, "settle")
        n = _integer(self.stop, "stop") - settle
        if not 0 <= n <= MAX_SAMPLES:
            raise ValueError(
                f"stop: the analysed part stop - settle must hold 0 to {MAX_SAMPLES} samples, got {n}"
            )
        if self.kind not in ("step", "sweep"):
            raise ValueError(f"kind: expected 'step' or 'sweep', got {self.kind!r}")
        f0 = _positive(self.f_hz, "f_hz")
        if self.kind == "step" or self.f_end_hz == self.f_hz:
            return 2.0 * np.pi * f0 * (np.arange(n) + (settle - start)) / fs
        f1 = _positive(self.f_end_hz, "f_end_hz")
        if n == 0:
            return np.zeros(0)
        t = np.arange(n) / fs
        k = math.log(f1 / f0) / (n / fs)
        return 2.0 * np.pi * f0 * np.expm1(k * t) / k


@dataclass(frozen=True)
class Excitation:
    """An excitation record: time, input and the segments it is made of.

    Attributes
    ----------
    t : ndarray
        Time in seconds, ``arange(n) / fs``.
    u : ndarray
        Input samples.
    fs : float
        Sample rate in Hz.
    segments : tuple of Segment
        In time order; contiguous.
    kind : str
        ``"stepped_sine"``, ``"log_sweep"`` or ``"alternating"``.
    offset : float
        The input value around which the sine oscillates.
    """

    t: np.ndarray
    u: np.ndarray
    fs: float
    segments: tuple
    kind: str
    offset: float = 0.0

    def __len__(self) -> int:
        return int(self.u.shape[0])

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return len(self) / self.fs

    @property
    def amplitudes(self) -> np.ndarray:
        """Amplitude of each segment."""
        return np.array([s.amplitude for s in self.segments])

    @property
    def frequencies(self) -> np.ndarray:
        """Frequency (Hz) of each segment (start frequency of sweeps)."""
        return np.array([s.f_hz for s in self.segments])

    @property
    def boundaries(self) -> np.ndarray:
        """Sample indices where segments start, plus the end: shape (len(segments) + 1,)."""
        return np.array([s.start for s in self.segments] + [self.segments[-1].stop if self.segments else 0])


# ---------------------------------------------------------------------------- helpers


def _positive_array(x: Any, name: str) -> np.ndarray:
    if isinstance(x, (str, bytes)) or x is None:
        raise TypeError(f"{name}: expected numbers, got {type(x).__name__}")
    try:
        a = np.atleast_1d(np.asarray(x, dtype=np.float64))
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected numbers, got {x!r}") from None
    if a.ndim != 1 or a.shape[0] == 0:
        raise ValueError(f"{name}: expected a scalar or a non-empty 1-D sequence, got shape {a.shape}")
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}] = {float(a[i])!r}; must be > 0 and finite")
    return a


def _cycles(x: Any, name: str, *, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise TypeError(f"{name}: expected a whole number of cycles (int), got {type(x).__name__}")
    v = int(x)
    if v < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {v}")
    if v > MAX_SAMPLES:
        raise ValueError(f"{name}: must be <= {MAX_SAMPLES} (more cycles than samples allowed in a record), got {v}")
    return v


def _check_total(n: float, what: str) -> None:
    """Refuse a record of more than MAX_SAMPLES samples before anything is allocated."""
    if not n <= MAX_SAMPLES:  # also catches inf and NaN
        raise ValueError(f"{what} need {n:.4g} samples; at most {MAX_SAMPLES} are generated")


def _check_nyquist(f: np.ndarray, fs: float, name: str) -> None:
    bad = f >= fs / 2
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}] = {float(f[i])!r} Hz is not below the Nyquist frequency fs/2 = {fs / 2!r} Hz")


def _settle_count(settle_cycles: int, settle_s: float, f: float) -> int:
    # whole cycles covering both the requested cycles and the requested time
    x = settle_s * f - 1e-9
    if not x <= MAX_SAMPLES:
        raise ValueError(f"settle_s: {settle_s!r} s is {settle_s * f:.4g} cycles at {f!r} Hz; at most {MAX_SAMPLES} are generated")
    return max(settle_cycles, int(math.ceil(x)))


def _steps_total(amps: np.ndarray, freqs: np.ndarray, fs: float, cycles: int, settle_cycles: int, settle_s: float) -> None:
    """Check the record length of `_steps` over the pairs (amps[k], freqs[k]) without building it."""
    sc = np.array([_settle_count(settle_cycles, settle_s, float(f)) for f in freqs], dtype=np.float64)
    with np.errstate(over="ignore"):
        n = float(np.sum(np.round((cycles + sc) * fs / freqs)))
    _check_total(
        n * amps.shape[0],
        f"fs={fs!r} Hz, cycles={cycles}, settle_cycles={settle_cycles}, settle_s={settle_s!r} over "
        f"{amps.shape[0] * freqs.shape[0]} steps",
    )


def _steps(pairs: Sequence[tuple], fs: float, cycles: int, settle_cycles: int, offset: float, kind: str, settle_s: float = 0.0) -> Excitation:
    pieces = []
    segs = []
    pos = 0
    for amp, f in pairs:
        sc = _settle_count(settle_cycles, settle_s, f)
        n = int(round((cycles + sc) * fs / f))
        n_settle = int(round(sc * fs / f))
        # phase runs over exactly cycles + settle cycles periods, so every step ends where the
        # next begins (at the offset) even when fs / f is not an integer
        ph = np.arange(n) * (2.0 * np.pi * (cycles + sc) / n)
        pieces.append(offset + amp * np.sin(ph))
        f_step = float(fs * (cycles + sc) / n)
        segs.append(Segment(pos, pos + n, pos + n_settle, float(amp), f_step, f_step, "step"))
        pos += n
    u = np.concatenate(pieces) if pieces else np.zeros(0)
    return Excitation(t=np.arange(u.shape[0]) / fs, u=u, fs=fs, segments=tuple(segs), kind=kind, offset=offset)


# ---------------------------------------------------------------------------- signals


def stepped_sine(
    amplitudes: Any,
    frequencies: Any,
    fs: float,
    *,
    cycles: int = 10,
    settle_cycles: int = 2,
    offset: float = 0.0,
    order: str = "amplitude",
    settle_s: float = 0.0,
) -> Excitation:
    """Stepped sine: a steady sine for every (amplitude, frequency) pair.

    Parameters
    ----------
    amplitudes : float or sequence of float
        Half of peak-to-peak, > 0.
    frequencies : float or sequence of float
        In Hz, below fs / 2.
    fs : float
        Sample rate in Hz.
    cycles : int
        Analysed cycles per step (default 10).
    settle_cycles : int
        Cycles at the start of each step left out of the analysis (default 2; at least 1 is
        needed for a hysteretic plant to reach its periodic loop after an amplitude change).
    offset : float
        Centre of the oscillation.
    order : {"amplitude", "frequency"}
        Outer loop: ``"amplitude"`` runs every frequency at the first amplitude, then the next.
    settle_s : float
        Minimum settling time in seconds (default 0): each step settles for
        ``max(settle_cycles, ceil(settle_s * f))`` cycles, so that slow linear dynamics (a thermal
        time constant) decay at high frequencies too.

    Returns
    -------
    Excitation
        One `Segment` per step. A step holds exactly ``cycles + settle_cycles`` periods; the
        frequency is adjusted (by less than ``f**2 / (fs * (cycles + settle_cycles))``) so
        that this is a whole number of samples, and reported in the segment.

    Examples
    --------
    >>> from phaserkit import excite
    >>> ex = excite.stepped_sine([0.5, 1.0], [0.1, 1.0, 10.0], fs=1000.0)
    >>> len(ex.segments)
    6
    """
    fs = _positive(fs, "fs")
    amps = _positive_array(amplitudes, "amplitudes")
    freqs = _positive_array(frequencies, "frequencies")
    _check_nyquist(freqs, fs, "frequencies")
    cycles = _cycles(cycles, "cycles", minimum=1)
    settle_cycles = _cycles(settle_cycles, "settle_cycles", minimum=0)
    offset = _real(offset, "offset")
    settle_s = _real(settle_s, "settle_s")
    if settle_s < 0:
        raise ValueError(f"settle_s: must be >= 0, got {settle_s!r}")
    _steps_total(amps, freqs, fs, cycles, settle_cycles, settle_s)
    if order == "amplitude":
        pairs = [(a, f) for a in amps for f in freqs]
    elif order == "frequency":
        pairs = [(a, f) for f in freqs for a in amps]
    else:
        raise ValueError(f"order: expected 'amplitude' or 'frequency', got {order!r}")
    per_cycle = fs / freqs
    if (per_cycle < 4).any():
        i = int(np.argmax(per_cycle < 4))
        raise ValueError(f"frequencies[{i}] = {float(freqs[i])!r} Hz leaves {per_cycle[i]:.2f} samples per cycle; at least 4 are needed")
    return _steps(pairs, fs, cycles, settle_cycles, offset, "stepped_sine", settle_s)


def alternating(
    amplitudes: Any = (3.25, 2.25, 1.5, 0.5),
    frequencies: Any = (0.05, 0.1, 0.5, 1.0),
    fs: float = 100.0,
    *,
    cycles: int = 2,
    settle_cycles: int = 1,
    offset: float = 0.0,
) -> Excitation:
    """The paper's alternating test signal: decreasing amplitude, increasing frequency (Fig. 18).

    A sine stepped through (amplitude, frequency) pairs taken in order. The defaults are those of
    the paper's Table II (0.05, 0.1, 0.5, 1 Hz at 6.5, 4.5, 3, 1 peak-to-peak, i.e. amplitudes
    3.25 ... 0.5). With decreasing amplitudes each loop nests inside the previous one, so a
    Preisach operator is on its periodic loop after the first quarter cycle of each step.

    Parameters
    ----------
    amplitudes, frequencies : sequence of float
        Same length; half of peak-to-peak and Hz.
    fs : float
        Sample rate in Hz.
    cycles, settle_cycles : int
        Cycles analysed and cycles skipped per step.
    offset : float
        Centre of the oscillation.

    Returns
    -------
    Excitation

    Examples
    --------
    >>> from phaserkit import excite
    >>> ex = excite.alternating(fs=200.0)
    >>> [round(s.f_hz, 2) for s in ex.segments]
    [0.05, 0.1, 0.5, 1.0]
    """
    fs = _positive(fs, "fs")
    amps = _positive_array(amplitudes, "amplitudes")
    freqs = _positive_array(frequencies, "frequencies")
    if amps.shape != freqs.shape:
        raise ValueError(f"amplitudes and frequencies: expected the same length, got {amps.shape[0]} and {freqs.shape[0]}")
    _check_nyquist(freqs, fs, "frequencies")
    cycles = _cycles(cycles, "cycles", minimum=1)
    settle_cycles = _cycles(settle_cycles, "settle_cycles", minimum=0)
    offset = _real(offset, "offset")
    _steps_total(np.ones(1), freqs, fs, cycles, settle_cycles, 0.0)
    return _steps(list(zip(amps, freqs)), fs, cycles, settle_cycles, offset, "alternating")


def log_sweep(
    amplitudes: Any,
    f_start_hz: float,
    f_stop_hz: float,
    duration_s: float,
    fs: float,
    *,
    offset: float = 0.0,
    settle_cycles: int = 2,
) -> Excitation:
    """Logarithmic (exponential) sine sweep, one per amplitude.

    The instantaneous frequency runs from `f_start_hz` to `f_stop_hz` exponentially over
    `duration_s`, preceded by `settle_cycles` cycles of a steady sine at `f_start_hz` (left out
    of the analysis, they put a hysteretic plant on its loop). Each sweep is one `Segment` of kind
    ``"sweep"``; its `settle` index marks the start of the chirp.

    Parameters
    ----------
    amplitudes : float or sequence of float
        Half of peak-to-peak.
    f_start_hz, f_stop_hz : float
        Start and end frequency in Hz (either order), below fs / 2.
    duration_s : float
        Duration of each chirp in seconds.
    fs : float
        Sample rate in Hz.
    offset : float
        Centre of the oscillation.
    settle_cycles : int
        Steady cycles before each chirp.

    Returns
    -------
    Excitation

    Examples
    --------
    >>> from phaserkit import excite
    >>> ex = excite.log_sweep(1.0, 0.1, 10.0, 60.0, fs=500.0)
    >>> ex.segments[0].kind
    'sweep'
    """
    fs = _positive(fs, "fs")
    amps = _positive_array(amplitudes, "amplitudes")
    f0 = _positive(f_start_hz, "f_start_hz")
    f1 = _positive(f_stop_hz, "f_stop_hz")
    if f0 == f1:
        raise ValueError(f"f_stop_hz: must differ from f_start_hz ({f0!r} Hz) for a sweep; use stepped_sine for one frequency")
    _check_nyquist(np.array([f0, f1]), fs, "f_start_hz/f_stop_hz")
    T = _positive(duration_s, "duration_s")
    settle_cycles = _cycles(settle_cycles, "settle_cycles", minimum=0)
    offset = _real(offset, "offset")
    _check_total(T * fs, f"duration_s={T!r} s at fs={fs!r} Hz")
    _check_total(
        amps.shape[0] * (T * fs + settle_cycles * fs / f0),
        f"{amps.shape[0]} sweeps of duration_s={T!r} s and settle_cycles={settle_cycles} at fs={fs!r} Hz",
    )
    n_sw = int(round(T * fs))
    if n_sw < 8:
        raise ValueError(f"duration_s: {T!r} s gives only {n_sw} samples at fs={fs!r} Hz")
    T = n_sw / fs
    k = math.log(f1 / f0) / T
    # the chirp ends wherever its phase is after T (generally not at a zero crossing): the next
    # amplitude's settling cycles absorb the step this leaves
    t = np.arange(n_sw) / fs
    chirp_phase = 2.0 * np.pi * f0 * np.expm1(k * t) / k
    n_settle = int(round(settle_cycles * fs / f0))
    settle_phase = np.arange(n_settle) * (2.0 * np.pi * settle_cycles / n_settle) if n_settle else np.zeros(0)
    pieces = []
    segs = []
    pos = 0
    for a in amps:
        ph = np.concatenate([settle_phase, chirp_phase])
        pieces.append(offset + a * np.sin(ph))
        segs.append(Segment(pos, pos + n_settle + n_sw, pos + n_settle, float(a), f0, f1, "sweep"))
        pos += n_settle + n_sw
    u = np.concatenate(pieces)
    return Excitation(t=np.arange(u.shape[0]) / fs, u=u, fs=fs, segments=tuple(segs), kind="log_sweep", offset=offset)
