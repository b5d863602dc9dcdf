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

A fourth signal is not a sine at all: `band_limited_random`, the reference a user really sends a
tracking system (a random-phase multisine or filtered noise over a band), peak-limited, so that a
compensator can be judged on it with `phaserkit.measures.tracking`. Its one segment carries a band,
not a frequency, so `identify.bode` refuses it (use ``method="h1"`` there).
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

__all__ = ["Segment", "Excitation", "stepped_sine", "log_sweep", "alternating", "band_limited_random"]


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
        Frequency in Hz (the start frequency of a sweep, the band's lower edge for a random
        segment).
    f_end_hz : float
        End frequency of a sweep (the band's upper edge for a random segment); equal to `f_hz`
        for a steady step.
    kind : str
        ``"step"`` or ``"sweep"``; ``"multisine"`` or ``"noise"`` for the one segment of
        `band_limited_random` (a band of frequencies: `phase` is not defined for it).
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
        ``"stepped_sine"``, ``"log_sweep"``, ``"alternating"`` or ``"band_limited_random"``.
    offset : float
        The input value around which the sine (or the random signal) oscillates.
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


# ---------------------------------------------------------------------------- random references

_RANDOM_KINDS = ("multisine", "noise")
# Crest-factor reduction of the multisine: clip the signal at a fraction of its peak, keep the
# phases the clipped signal has at the band's lines, restore flat line amplitudes, and repeat,
# the fraction rising from 0.4 to 0.95 over the rounds (hard clipping first moves the phases far,
# light clipping then polishes: over 10 to 20 000 lines a fixed 0.8 reached 1.67-1.68 in 100
# rounds, this 1.52-1.58 in 50).
_CLIP_FIRST, _CLIP_LAST = 0.4, 0.95
_CREST_ROUNDS = 40
_SEARCH_SAMPLES_PER_CYCLE = 16
_FEW_LINES = 64
# Order of the Butterworth band-pass whose zero-phase (forward and back) response shapes the noise.
_NOISE_ORDER = 4


def _band_edges(band_hz: Any, fs: float) -> tuple[float, float]:
    from ._validate import as_1d

    b = as_1d(band_hz, "band_hz")
    if b.shape[0] != 2:
        raise ValueError(f"band_hz: expected (lo, hi) in Hz, got {b.shape[0]} values")
    lo, hi = float(b[0]), float(b[1])
    if not lo > 0.0:
        raise ValueError(f"band_hz[0] = {lo!r} Hz: the band must lie inside (0, fs/2) = (0, {fs / 2!r}) Hz")
    if not hi < fs / 2:
        raise ValueError(f"band_hz[1] = {hi!r} Hz: the band must lie inside (0, fs/2) = (0, {fs / 2!r}) Hz")
    if not lo < hi:
        raise ValueError(f"band_hz: the lower edge must be below the upper one, got ({lo!r}, {hi!r}) Hz")
    return lo, hi


def _seed(seed: Any) -> Any:
    if seed is None or isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed: expected None, a non-negative integer or a numpy Generator, got {type(seed).__name__}")
    if int(seed) < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {int(seed)}")
    return int(seed)


def _line_signal(n: int, k: np.ndarray, phasor: np.ndarray) -> np.ndarray:
    """Sum of cosines at the grid lines `k` (cycles per record) with the given unit phasors."""
    spec = np.zeros(n // 2 + 1, dtype=np.complex128)
    spec[k] = phasor
    return np.fft.irfft(spec, n)


def _crest(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x * x)))


def _low_crest_multisine(n: int, k: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A flat multisine on lines `k` with random start phases and a reduced crest factor."""
    phasors = np.exp(1j * rng.uniform(0.0, 2.0 * np.pi, (_starts(k.shape[0]), k.shape[0])))
    if k.shape[0] == 1:
        return _line_signal(n, k, phasors[0])  # a sine: nothing to reduce
    # The phases are searched on a coarser period of m samples, 16 or more per cycle of the top
    # line (the signal is band-limited, so m samples hold it exactly; its peak between them is
    # at most 1 - cos(pi / 16) = 2 % higher): the cost follows the band, not the record's length.
    m = min(n, 1 << int(math.ceil(math.log2(_SEARCH_SAMPLES_PER_CYCLE * int(k[-1])))))
    best, best_cf = phasors[0], math.inf
    for start in phasors:
        x = _line_signal(m, k, start)
        for frac in np.linspace(_CLIP_FIRST, _CLIP_LAST, _CREST_ROUNDS):
            level = frac * float(np.max(np.abs(x)))
            lines = np.fft.rfft(np.clip(x, -level, level))[k]
            mag = np.abs(lines)
            # a line the clipped signal lost entirely keeps phase 0 (a measure-zero case)
            start = np.where(mag > 0, lines / np.where(mag > 0, mag, 1.0), 1.0)
            x = _line_signal(m, k, start)
            cf = _crest(x)
            if cf < best_cf:
                best, best_cf = start, cf
    return _line_signal(n, k, best)


def _starts(n_lines: int) -> int:
    # with few lines the clipping rounds can stall on a symmetric signal (two lines in phase
    # stay in phase): the best of a few random starts avoids it, cheaply, since such a band is
    # searched on a short period
    return 4 if n_lines <= _FEW_LINES else 1


def _bandpass_noise(n: int, fs: float, lo: float, hi: float, rng: np.random.Generator) -> np.ndarray:
    """White Gaussian noise through a zero-phase Butterworth band-pass, filtered circularly."""
    f = np.arange(n // 2 + 1) * (fs / n)
    gain = np.zeros_like(f)
    pos = f > 0
    # the analog band-pass Butterworth magnitude |H|^2 = 1 / (1 + x^(2 order)) with
    # x = (f^2 - lo hi) / (f (hi - lo)): |H| = 1/sqrt(2) at both edges; applied forward and back
    # (|H|^2, zero phase) as sosfiltfilt would, but on the record's own frequency grid, so the
    # record is one period of the filtered noise's steady state: no start-up transient to discard
    x = (f[pos] ** 2 - lo * hi) / (f[pos] * (hi - lo))
    with np.errstate(over="ignore"):
        gain[pos] = 1.0 / (1.0 + x ** (2 * _NOISE_ORDER))
    return np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * gain, n)


def band_limited_random(
    duration_s: float,
    fs: float,
    band_hz: Any,
    amplitude: float,
    seed: Any = None,
    kind: str = "multisine",
    *,
    offset: float = 0.0,
) -> Excitation:
    """A band-limited random reference, peak-limited to `amplitude`.

    The record holds ``n = round(duration_s * fs)`` samples; its frequency grid has a line every
    ``fs / n`` Hz (one cycle per record), and the band's lines are those ``k fs / n`` with
    ``lo <= k fs / n <= hi``.

    - ``kind="multisine"``: equal-amplitude cosines on every line of the band with random phases
      (drawn from `seed`), then a crest-factor reduction that keeps the random character: clip
      the signal (at 40 % of its peak at first, rising to 95 % over 40 rounds), keep the phases
      the clipped signal has at the band's lines, make the line amplitudes equal again, and keep
      the lowest crest factor met (the best of 4 random starts for 64 lines or fewer). Nothing is
      added outside the band: the spectrum there is zero to rounding, and the record is exactly
      periodic (it repeats without a seam). Crest factor (peak / RMS, over 20 seeds at fs = 1 kHz,
      10 s): a band starting at its first lines holds 1.43-1.62 with 4 to 1000 lines; a band far
      from 0 Hz and narrow against its centre (a carrier under an envelope, at least sqrt(2) times
      the envelope's crest factor) 1.6-1.9; bands reaching towards fs / 2 about 1.3; two lines
      1.76-1.9 (2 far from 0 Hz, where they beat); one line is a sine (1.41). It is never above
      2. The random draws it starts from have 1.8-4.9. A Schroeder-phase start would reach as low
      but is a chirp (its reversals all have one amplitude, no nested minor loops), which is not
      what a random reference is meant to test. Cost: 80 FFTs (4 x 80 with 64 lines or fewer) of
      a period that holds 16 to 32 samples per cycle of the band's top line, or of the record
      when that is shorter, then one of the record: 0.02-0.09 s for 10^5 samples, 2.6 s for
      10^6 samples with 4 * 10^5 lines.
    - ``kind="noise"``: white Gaussian noise (from `seed`) through a zero-phase band-pass, the
      magnitude of an order-4 Butterworth band-pass with its -3 dB points at the band's edges,
      applied forward and back (so -6 dB at the edges, as ``scipy.signal.sosfiltfilt`` would),
      on the record's own frequency grid: the record is one period of the filtered noise's steady
      state, with no start-up transient to discard. Its skirts leave a few per cent of the power
      outside the band (1.7-3.3 % measured with 90 to 20 000 lines); its crest factor is that of
      Gaussian noise, 3 to 5.5 with 100 lines or more (growing like ``sqrt(2 ln n)``), so at the
      same peak its RMS is about a third of the multisine's.

    Either kind is then scaled so that its largest sample is exactly at the limit:
    ``max |u - offset| == amplitude`` (to the rounding of adding `offset`); ``u`` has no line at
    0 Hz, so its mean is `offset`.

    Parameters
    ----------
    duration_s : float
        Length in seconds, > 0 (at least 8 samples); sets the frequency resolution ``1 /
        duration_s`` Hz.
    fs : float
        Sample rate in Hz.
    band_hz : (float, float)
        ``(lo, hi)`` in Hz, ``0 < lo < hi < fs / 2``, holding at least one line of the grid.
    amplitude : float
        The peak limit (half of the peak-to-peak a sine of that peak would have), > 0.
    seed : int, numpy Generator or None
        Same seed, same signal (bit for bit with the same numpy); None draws a fresh one.
    kind : {"multisine", "noise"}
    offset : float
        The value the signal moves around.

    Returns
    -------
    Excitation
        ``kind="band_limited_random"``, one `Segment` over the whole record with ``settle = 0``,
        ``amplitude``, ``f_hz, f_end_hz = band_hz`` and ``kind`` the signal's kind.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import excite
    >>> ex = excite.band_limited_random(20.0, 100.0, (0.5, 5.0), 2.0, seed=1)
    >>> len(ex.u), float(np.max(np.abs(ex.u)))
    (2000, 2.0)
    >>> bool(np.max(np.abs(ex.u)) / np.std(ex.u) < 1.8)     # crest factor
    True
    >>> np.array_equal(ex.u, excite.band_limited_random(20.0, 100.0, (0.5, 5.0), 2.0, seed=1).u)
    True
    """
    T = _positive(duration_s, "duration_s")
    fs = _positive(fs, "fs")
    lo, hi = _band_edges(band_hz, fs)
    amplitude = _positive(amplitude, "amplitude")
    seed = _seed(seed)
    if not isinstance(kind, str) or kind not in _RANDOM_KINDS:
        raise ValueError(f"kind: expected 'multisine' or 'noise', got {kind!r}")
    offset = _real(offset, "offset")
    _check_total(T * fs, f"duration_s={T!r} s at fs={fs!r} Hz")
    n = int(round(T * fs))
    if n < 8:
        raise ValueError(f"duration_s: {T!r} s gives only {n} samples at fs={fs!r} Hz; at least 8 are needed")
    df = fs / n
    # the grid's lines inside [lo, hi], edges on a line included (slack: a billionth of a line);
    # never the Nyquist line, which hi < fs / 2 excludes
    k_lo = max(1, int(math.ceil(lo / df - 1e-9)))
    k_hi = min((n - 1) // 2, int(math.floor(hi / df + 1e-9)))
    if k_hi < k_lo:
        raise ValueError(
            f"band_hz: ({lo!r}, {hi!r}) Hz holds no line of the record's frequency grid (a line every "
            f"fs / n = 1 / duration_s = {df!r} Hz); widen the band or lengthen duration_s"
        )
    rng = np.random.default_rng(seed)
    if kind == "multisine":
        x = _low_crest_multisine(n, np.arange(k_lo, k_hi + 1), rng)
    else:
        x = _bandpass_noise(n, fs, lo, hi, rng)
    u = offset + x * (amplitude / float(np.max(np.abs(x))))
    seg = Segment(0, n, 0, amplitude, lo, hi, kind)
    return Excitation(t=np.arange(n) / fs, u=u, fs=fs, segments=(seg,), kind="band_limited_random", offset=offset)
