"""Identification from measured data: first harmonic, Bode per amplitude, phase lag phi(A).

Steps 1 and 2 of the paper's design procedure (Cruz-Hernandez & Hayward 2001, Sec. VIII): measure
the Bode plot of the transducer at several input amplitudes and read the phase lag in the
quasi-static range, where a rate-independent hysteresis shifts the whole low-frequency phase plot
by a constant angle.

From recordings cut into loops (what ``phaserkit identify`` runs): :func:`record_segments` groups
each record's steady loops into segments of one amplitude and period and measures each segment's
first harmonic and loop measures; :func:`phi_curve` merges segments into phi(A);
:func:`from_recordings` does both for several records.

Estimators of the first harmonic (`first_harmonic`):

``method="lsq"`` (default)
    Least squares of u and y on cos/sin at f0 and its first K harmonics plus a Legendre
    polynomial trend. Unbiased on records that are not a whole number of cycles (the regressors
    need not be orthogonal), on drift (the trend) and on harmonics (modelled, so the trend cannot
    absorb them: hysteresis loops of real materials carry 10-30 % of harmonics, and a trend
    fitted without them leaks harmonic power into the fundamental when the record is not whole
    cycles). Standard deviations from the residual covariance (white-noise assumption). With
    white noise this reaches the Cramer-Rao bound: for a sine of amplitude A in noise of
    standard deviation sigma over N samples, std(phase) = sigma / A * sqrt(2 / N).
``method="dft"``
    The plain Fourier coefficient over the largest whole number of cycles in the record (rounded
    to samples). Exact on periodic, drift-free records of whole cycles; biased by drift and by a
    non-integer number of samples per cycle. Kept as a baseline.
``method="bandpass_xcorr"``
    The paper's estimator: a narrow Butterworth band-pass around f0 applied forwards and
    backwards to both signals, then the lag of the peak of their cross-correlation (refined by a
    parabola through the three samples around it) gives the phase, the ratio of RMS values the
    gain. Its biases (measured in docs/identify.md): the filter's edge transients on short
    records, sub-sample interpolation of the peak, harmonics and drift that leak through the
    filter skirt, and amplitude-dependent delay when the band-pass is not exactly centred.
"""

from __future__ import annotations

import math
import numbers
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Optional, Sequence, Union

import numpy as np

from ._validate import as_1d
from ._validate import integer
from ._validate import positive as _pos
from ._validate import sequence_of as _seq_of

__all__ = [
    "FirstHarmonic",
    "FrequencyResponse",
    "BodeSet",
    "PhaseLag",
    "first_harmonic",
    "bode",
    "bode_set",
    "quasistatic_phase",
    "LOOPS_FORMAT",
    "LOOPS_FORMAT_VERSION",
    "LoopSegment",
    "RecordSegments",
    "PhiCurve",
    "LoopIdentification",
    "steady_groups",
    "record_segments",
    "phi_curve",
    "from_recordings",
]

_METHODS = ("lsq", "dft", "bandpass_xcorr")
# harmonics modelled by default besides the first: measured loops (B-H at saturation, PZT under a
# triangle) carry harmonics that decay like 1/k^2; 15 left a 0.1 deg bias on a 1.0025-cycle record
_DEFAULT_HARMONICS = 30


# ---------------------------------------------------------------------------- results


@dataclass(frozen=True)
class FirstHarmonic:
    """First-harmonic estimate of y relative to u at one frequency.

    Attributes
    ----------
    f_hz : float
        The analysed frequency.
    response : complex
        Y1 / U1, ratio of the first-harmonic phasors.
    gain : float
        ``abs(response)``.
    phase : float
        ``angle(response)`` in radians, in (-pi, pi]; negative when y lags u.
    gain_std, phase_std : float
        Standard deviations (phase in radians); nan when the method gives none.
    u_amplitude, y_amplitude : float
        Amplitudes of the first harmonics of u and y.
    u_phasor, y_phasor : complex
        First-harmonic phasors, ``x(t) ~ Re(X e^{j 2 pi f t})`` with t = 0 at the first sample.
    cycles : float
        Number of cycles of f0 in the record (n * f0 / fs).
    harmonics : int
        Harmonics modelled (lsq), else 0.
    residual_rms : float
        RMS of the output residual after the fit (lsq), else nan.
    method : str
    u_half_pp : float
        Half of the peak-to-peak of the input's periodic part: of its fitted harmonic model on a
        fine grid (lsq; immune to noise and to peaks falling between samples), else of the samples.
    """

    f_hz: float
    response: complex
    gain_std: float
    phase_std: float
    u_amplitude: float
    y_amplitude: float
    u_phasor: complex
    y_phasor: complex
    cycles: float
    harmonics: int
    residual_rms: float
    method: str
    u_half_pp: float = math.nan

    @property
    def gain(self) -> float:
        """Magnitude of the response (units of y per unit of u)."""
        return float(abs(self.response))

    @property
    def phase(self) -> float:
        """Phase of y relative to u in radians (a lag is negative)."""
        return float(np.angle(self.response))

    @property
    def phase_deg(self) -> float:
        """Phase in degrees."""
        return math.degrees(self.phase)

    @property
    def phase_std_deg(self) -> float:
        """Phase standard deviation in degrees."""
        return math.degrees(self.phase_std)


@dataclass(frozen=True)
class FrequencyResponse:
    """An empirical frequency response (one input amplitude).

    Attributes
    ----------
    f_hz : ndarray
        Frequencies in Hz.
    response : ndarray of complex
        Output over input at each frequency.
    gain_std, phase_std : ndarray
        Standard deviations of gain and phase (rad); nan where not available.
    coherence : ndarray or None
        Magnitude-squared coherence (H1 estimates only).
    amplitude : ndarray
        Input amplitude (half of peak-to-peak) at each point: nominal for generated excitations,
        measured otherwise.
    u_amplitude : ndarray
        Measured first-harmonic amplitude of the input at each point.
    method : str
    """

    f_hz: np.ndarray
    response: np.ndarray
    gain_std: np.ndarray
    phase_std: np.ndarray
    amplitude: np.ndarray
    u_amplitude: np.ndarray
    coherence: Optional[np.ndarray] = None
    method: str = "lsq"

    def __len__(self) -> int:
        return int(self.f_hz.shape[0])

    @property
    def magnitude(self) -> np.ndarray:
        """``abs(response)``."""
        return np.abs(self.response)

    @property
    def phase(self) -> np.ndarray:
        """Phase in radians, in (-pi, pi] (negative for a lag)."""
        return np.angle(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase in degrees (for plots and reports)."""
        return np.degrees(self.phase)

    @property
    def magnitude_db(self) -> np.ndarray:
        """20 log10 of the magnitude."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(self.magnitude)


@dataclass(frozen=True)
class BodeSet:
    """Empirical frequency responses at several input amplitudes.

    Attributes
    ----------
    amplitudes : ndarray
        One amplitude (half of peak-to-peak) per response, as given or measured.
    responses : tuple of FrequencyResponse
    source : str
        What was measured (plant name, files), for reports.
    """

    amplitudes: np.ndarray
    responses: tuple
    source: str = ""

    def __len__(self) -> int:
        return len(self.responses)

    def __getitem__(self, i: int) -> FrequencyResponse:
        return self.responses[i]

    def __iter__(self):
        return iter(self.responses)


@dataclass(frozen=True)
class PhaseLag:
    """Quasi-static phase lag per amplitude: the input of ``design.lead_phaser``/``variable_phaser``.

    Attributes
    ----------
    amplitudes : ndarray
        Input amplitudes (half of peak-to-peak), increasing.
    phi : ndarray
        Phase lag in radians, positive when the output lags the input: the lead a phaser must
        provide. ``phase == -phi`` is the measured phase of the plant.
    phi_std : ndarray
        Standard deviation of `phi` (rad).
    gain : ndarray
        Mean gain over the flat range.
    f_lo_hz, f_hi_hz : ndarray
        Frequency range over which the phase is flat (within `tol_deg`) at each amplitude.
    n_points : ndarray of int
        Number of frequencies in that range.
    tol_deg : float
        Flatness tolerance used.

    Examples
    --------
    >>> lag = identify.quasistatic_phase(bs)                                  # doctest: +SKIP
    >>> design.variable_phaser(lag.amplitudes, lag.phi_deg, band_hz=(lag.f_lo_hz.max(), lag.f_hi_hz.min()))  # doctest: +SKIP
    """

    amplitudes: np.ndarray
    phi: np.ndarray
    phi_std: np.ndarray
    gain: np.ndarray
    f_lo_hz: np.ndarray
    f_hi_hz: np.ndarray
    n_points: np.ndarray
    tol_deg: float

    def __len__(self) -> int:
        return int(self.amplitudes.shape[0])

    @property
    def phi_deg(self) -> np.ndarray:
        """Lag in degrees (positive for a lag)."""
        return np.degrees(self.phi)

    @property
    def phi_std_deg(self) -> np.ndarray:
        """Standard deviation of the lag in degrees."""
        return np.degrees(self.phi_std)

    @property
    def phase(self) -> np.ndarray:
        """Measured phase of the plant in radians (negative for a lag), ``-phi``."""
        return -self.phi

    @property
    def band_hz(self) -> tuple:
        """The frequency range flat at every amplitude, ``(max f_lo, min f_hi)``; may be empty."""
        return (float(np.max(self.f_lo_hz)), float(np.min(self.f_hi_hz)))


# ---------------------------------------------------------------------------- validation


# Largest |sample| accepted: the fits sum squares of the data, which must stay finite.
_MAX_ABS = 1e150


def _pair(u: Any, y: Any, min_len: int = 4) -> tuple:
    uu = as_1d(u, "u", min_len=min_len)
    yy = as_1d(y, "y", min_len=min_len)
    if uu.shape != yy.shape:
        raise ValueError(f"u and y: expected the same length, got {uu.shape[0]} and {yy.shape[0]}")
    for name, a in (("u", uu), ("y", yy)):
        big = np.abs(a) > _MAX_ABS
        if big.any():
            i = int(np.argmax(big))
            raise ValueError(f"{name}[{i}] is {float(a[i])!r}; |values| up to {_MAX_ABS:g} are allowed (rescale the data)")
    if uu.shape[0] and np.all(uu == uu[0]):
        raise ValueError(f"u: no component at f0 nor at any other frequency: the input is constant ({float(uu[0])!r} everywhere)")
    return uu, yy


def _band_arg(band_hz: Any, name: str = "band_hz") -> tuple:
    """A frequency band (lo, hi) in Hz with 0 <= lo < hi, both finite."""
    if isinstance(band_hz, (str, bytes)) or not hasattr(band_hz, "__len__"):
        raise TypeError(f"{name}: expected a pair (f_lo, f_hi) in Hz, got {type(band_hz).__name__}")
    if len(band_hz) != 2:
        raise ValueError(f"{name}: expected a pair (f_lo, f_hi) in Hz, got {len(band_hz)} values")
    lo = _pos(band_hz[0], f"{name}[0]", allow_zero=True)
    hi = _pos(band_hz[1], f"{name}[1]")
    if not lo < hi:
        raise ValueError(f"{name}: must satisfy f_lo < f_hi (Hz), got ({lo!r}, {hi!r})")
    return lo, hi


# ---------------------------------------------------------------------------- first harmonic


def first_harmonic(
    u: Any,
    y: Any,
    fs: float,
    f0: float,
    *,
    method: str = "lsq",
    harmonics: Optional[int] = None,
    trend: int = 1,
    trim: bool = False,
    bandwidth: float = 0.2,
    filter_order: int = 2,
) -> FirstHarmonic:
    """First-harmonic gain and phase of y relative to u at f0.

    Parameters
    ----------
    u, y : array_like
        Input and output, same length, uniformly sampled at `fs`.
    fs : float
        Sample rate in Hz.
    f0 : float
        Frequency of the excitation in Hz (at least one cycle in the record, below fs / 2).
    method : {"lsq", "dft", "bandpass_xcorr"}
        See the module docstring. ``"lsq"`` is unbiased on non-whole cycles, drift and harmonics.
    harmonics : int, optional
        ``lsq``: harmonics of f0 modelled besides the first (default: up to 30, fewer when they
        would reach fs / 2 or leave fewer than two samples per parameter). An explicit value whose harmonics exceed fs / 2 is an error.
    trend : int
        ``lsq``: degree of the polynomial trend (0 = offset only, 1 = linear drift; default 1;
        -1 for none).
    trim : bool
        ``lsq``: analyse only the largest whole number of cycles (from the start).
    bandwidth : float
        ``bandpass_xcorr``: relative half-width of the band-pass, edges at f0 / (1 + bandwidth)
        and f0 * (1 + bandwidth).
    filter_order : int
        ``bandpass_xcorr``: order of the Butterworth prototype (the band-pass has twice it).

    Returns
    -------
    FirstHarmonic
        ``.gain``, ``.phase`` (rad; a lag is negative), ``.phase_deg``, ``.phase_std``,
        ``.gain_std``.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import identify
    >>> fs, f0 = 1000.0, 2.0
    >>> t = np.arange(5300) / fs
    >>> u = np.sin(2 * np.pi * f0 * t)
    >>> y = 0.5 * np.sin(2 * np.pi * f0 * t - np.radians(30)) + 0.1 * t
    >>> round(identify.first_harmonic(u, y, fs, f0).phase_deg, 6)
    -30.0
    """
    fs = _pos(fs, "fs")
    f0 = _pos(f0, "f0")
    if f0 >= fs / 2:
        raise ValueError(f"f0: {f0!r} Hz is not below the Nyquist frequency fs/2 = {fs / 2!r} Hz")
    uu, yy = _pair(u, y)
    n = uu.shape[0]
    cycles = n * f0 / fs
    if cycles < 1.0 - 1e-9:
        raise ValueError(
            f"f0: the record holds {cycles:.3f} cycles of {f0!r} Hz ({n} samples at fs={fs!r} Hz); at least one is needed"
        )
    if method == "lsq":
        return _fh_lsq(uu, yy, fs, f0, harmonics, trend, trim)
    if method == "dft":
        return _fh_dft(uu, yy, fs, f0)
    if method == "bandpass_xcorr":
        return _fh_bandpass_xcorr(uu, yy, fs, f0, bandwidth, filter_order)
    raise ValueError(f"method: expected one of {_METHODS}, got {method!r}")


def _max_harmonics(f0: float, fs: float) -> int:
    # the highest harmonic index k whose frequency k*f0 stays clearly below Nyquist
    return max(1, int(math.floor((0.5 * fs - 1e-9 * fs) / f0)))


def _block_rows(n_harm: int) -> int:
    """Samples per block of the harmonic fit.

    Small enough that each matrix product stays under OpenBLAS's threading threshold (about
    2.6e5 multiply-adds): on a loaded machine its threads cost 10-30x more than they save for
    these thin products. Memory stays bounded for long records as a side effect.
    """
    return max(256, 120_000 // (2 * n_harm + 2))


def _powers(theta: np.ndarray, m: int) -> np.ndarray:
    """exp(j k theta) for k = 0..m, by repeated multiplication (far cheaper than m exponentials;
    the rounding error grows like k * eps, harmless for the few dozen harmonics we model)."""
    z = np.exp(1j * theta)
    E = np.empty((theta.shape[0], m + 1), dtype=complex)
    E[:, 0] = 1.0
    if m:
        np.cumprod(np.broadcast_to(z[:, None], (theta.shape[0], m)), axis=1, out=E[:, 1:])
    return E


def _harmonic_fit(theta: np.ndarray, n_harm: int, trend: int, data: np.ndarray) -> tuple:
    """Least squares of each column of `data` on cos/sin(k theta), k = 1..n_harm, + Legendre trend.

    Returns (coef, rss, sigma2, cov_ab): coefficients ordered (cos 1, sin 1, ..., cos K, sin K,
    P_0 .. P_trend), residual sums of squares, residual variances, and the (cos 1, sin 1) block of
    (X^T X)^-1.

    The normal matrix is assembled from sums of complex exponentials instead of from the n x p
    design matrix: cos(k t) cos(l t) = (cos((k-l) t) + cos((k+l) t)) / 2 and the like reduce every
    entry to S_m = sum exp(j m theta), m = 0..2K, and to sums of the trend polynomials times
    exp(j k theta). That is O(n K) work instead of O(n K^2), in blocks, so long records with many
    harmonics stay cheap.
    """
    n = theta.shape[0]
    K = n_harm
    d = trend + 1
    x_full = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    S = np.zeros(2 * K + 1, dtype=complex)
    T = np.zeros((d, K), dtype=complex)
    PP = np.zeros((d, d))
    Ed = np.zeros((K, data.shape[1]), dtype=complex)
    Pd = np.zeros((d, data.shape[1]))
    rows = _block_rows(K)
    for i0 in range(0, n, rows):
        E = _powers(theta[i0 : i0 + rows], 2 * K)
        S += E.sum(axis=0)
        # real view (re, im interleaved) of harmonics 1..K: real BLAS products, no complex ones,
        # which are an order of magnitude slower here
        Ev = E.view(np.float64)[:, 2 : 2 * K + 2]
        block = data[i0 : i0 + rows]
        ed = block.T @ Ev
        Ed += (ed[:, 0::2] + 1j * ed[:, 1::2]).T
        if d:
            P = np.polynomial.legendre.legvander(x_full[i0 : i0 + rows], trend)
            tv = P.T @ Ev
            T += tv[:, 0::2] + 1j * tv[:, 1::2]
            PP += P.T @ P
            Pd += P.T @ block
    k = np.arange(1, K + 1)
    diff = k[:, None] - k[None, :]
    S_diff = np.where(diff >= 0, S[np.abs(diff)], np.conj(S[np.abs(diff)]))
    S_sum = S[k[:, None] + k[None, :]]
    p = 2 * K + d
    G = np.zeros((p, p))
    G[0 : 2 * K : 2, 0 : 2 * K : 2] = 0.5 * (S_diff + S_sum).real  # cos k . cos l
    G[1 : 2 * K : 2, 1 : 2 * K : 2] = 0.5 * (S_diff - S_sum).real  # sin k . sin l
    CS = 0.5 * (S_sum - S_diff).imag  # cos k . sin l
    G[0 : 2 * K : 2, 1 : 2 * K : 2] = CS
    G[1 : 2 * K : 2, 0 : 2 * K : 2] = CS.T
    if d:
        G[2 * K :, 0 : 2 * K : 2] = T.real
        G[2 * K :, 1 : 2 * K : 2] = T.imag
        G[0 : 2 * K : 2, 2 * K :] = T.real.T
        G[1 : 2 * K : 2, 2 * K :] = T.imag.T
        G[2 * K :, 2 * K :] = PP
    Xd = np.zeros((p, data.shape[1]))
    Xd[0 : 2 * K : 2] = Ed.real
    Xd[1 : 2 * K : 2] = Ed.imag
    Xd[2 * K :] = Pd
    dg = np.sqrt(np.diag(G))
    if dg.min() <= 0:
        raise ValueError("the least-squares basis has an all-zero column; lower harmonics or trend")
    Gs = G / np.outer(dg, dg)
    try:
        ok = float(np.min(np.diag(np.linalg.cholesky(Gs)))) ** 2 > 1e-10
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        raise ValueError(
            "the least-squares basis is rank deficient (too few samples per cycle for the harmonics "
            "requested, or a trend degree too high for the record); lower harmonics or trend"
        )
    Ginv = np.linalg.inv(Gs) / np.outer(dg, dg)
    coef = Ginv @ Xd
    # residuals in a second pass: exact, where d^T d - coef^T X^T d would cancel on clean data
    rss = np.zeros(data.shape[1])
    # Re(sum_k (a_k - j b_k) e^{j k theta}) = sum_k a_k cos + b_k sin, as one real product
    w = np.empty((2 * K, data.shape[1]))
    w[0::2] = coef[0 : 2 * K : 2]
    w[1::2] = coef[1 : 2 * K : 2]
    for i0 in range(0, n, rows):
        fit = _powers(theta[i0 : i0 + rows], K).view(np.float64)[:, 2:] @ w
        if d:
            fit += np.polynomial.legendre.legvander(x_full[i0 : i0 + rows], trend) @ coef[2 * K :]
        rss += ((data[i0 : i0 + rows] - fit) ** 2).sum(axis=0)
    dof = n - p
    sigma2 = rss / dof if dof > 0 else np.full(data.shape[1], np.nan)
    return coef, rss, sigma2, Ginv[:2, :2]


def _polar_std(a: float, b: float, cov: np.ndarray) -> tuple:
    """Std of |Y| and angle(Y) for Y = a - j b with covariance `cov` of (a, b)."""
    r2 = a * a + b * b
    if r2 == 0:
        return math.inf, math.inf
    r = math.sqrt(r2)
    g_phase = np.array([b / r2, -a / r2])
    g_mag = np.array([a / r, b / r])
    return float(math.sqrt(max(g_mag @ cov @ g_mag, 0.0))), float(math.sqrt(max(g_phase @ cov @ g_phase, 0.0)))


def _fh_lsq(u: np.ndarray, y: np.ndarray, fs: float, f0: float, harmonics: Optional[int], trend: Any, trim: bool) -> FirstHarmonic:
    trend = integer(trend, "trend", minimum=-1)
    kmax = _max_harmonics(f0, fs)
    if harmonics is None:
        n_harm = min(_DEFAULT_HARMONICS + 1, kmax)
    else:
        n_harm = integer(harmonics, "harmonics", minimum=0) + 1
        if n_harm > kmax:
            raise ValueError(
                f"harmonics: {n_harm - 1} harmonics of f0={f0!r} Hz reach {n_harm * f0!r} Hz, above fs/2 = {fs / 2!r} Hz; "
                f"at most {kmax - 1} fit"
            )
    if trim:
        m = int(math.floor(u.shape[0] * f0 / fs + 1e-9))
        n_keep = int(round(m * fs / f0))
        u, y = u[:n_keep], y[:n_keep]
    n = u.shape[0]
    # keep the fit determined: at least twice as many samples as parameters
    while n_harm > 1 and 2 * n_harm + trend + 1 > n // 2:
        n_harm -= 1
    if 2 * n_harm + trend + 1 >= n:
        raise ValueError(f"u, y: {n} samples are too few for a first harmonic with a trend of degree {trend}")
    phase = 2.0 * np.pi * f0 * np.arange(n) / fs
    coef, rss, sigma2, cov_ab = _harmonic_fit(phase, n_harm, trend, np.column_stack([u, y]))
    au, bu = coef[0, 0], coef[1, 0]
    ay, by = coef[0, 1], coef[1, 1]
    U1 = complex(au, -bu)
    Y1 = complex(ay, -by)
    if abs(U1) == 0:
        raise ValueError(f"u: no component at f0={f0!r} Hz (first-harmonic amplitude 0); check f0 and the input column")
    su_mag, su_ph = _polar_std(au, bu, sigma2[0] * cov_ab)
    sy_mag, sy_ph = _polar_std(ay, by, sigma2[1] * cov_ab)
    H = Y1 / U1
    g = abs(H)
    gain_std = g * math.sqrt((sy_mag / abs(Y1)) ** 2 + (su_mag / abs(U1)) ** 2) if abs(Y1) > 0 else math.nan
    phase_std = math.sqrt(sy_ph**2 + su_ph**2)
    return FirstHarmonic(
        f_hz=f0,
        response=complex(H),
        gain_std=float(gain_std),
        phase_std=float(phase_std),
        u_amplitude=abs(U1),
        y_amplitude=abs(Y1),
        u_phasor=U1,
        y_phasor=Y1,
        cycles=n * f0 / fs,
        harmonics=n_harm - 1,
        residual_rms=float(np.sqrt(rss[1] / n)),
        method="lsq",
        u_half_pp=_model_half_pp(coef[0 : 2 * n_harm : 2, 0], coef[1 : 2 * n_harm : 2, 0]),
    )


def _model_half_pp(a: np.ndarray, b: np.ndarray) -> float:
    """Half peak-to-peak over one period of sum_k a_k cos(k t) + b_k sin(k t)."""
    # at 64 (K + 1) equispaced points: one inverse FFT (the direct sum is K times slower)
    n = 64 * (a.shape[0] + 1)
    spec = np.zeros(n, dtype=complex)
    spec[1 : a.shape[0] + 1] = a - 1j * b
    x = (np.fft.ifft(spec) * n).real
    return 0.5 * float(x.max() - x.min())


def _fh_dft(u: np.ndarray, y: np.ndarray, fs: float, f0: float) -> FirstHarmonic:
    m = int(math.floor(u.shape[0] * f0 / fs + 1e-9))
    n = int(round(m * fs / f0))
    n = min(n, u.shape[0])
    e = np.exp(-2j * np.pi * f0 * np.arange(n) / fs)
    U1 = complex(2.0 / n * (u[:n] @ e))
    Y1 = complex(2.0 / n * (y[:n] @ e))
    if abs(U1) == 0:
        raise ValueError(f"u: no component at f0={f0!r} Hz (first-harmonic amplitude 0)")
    return FirstHarmonic(
        f_hz=f0, response=Y1 / U1, gain_std=math.nan, phase_std=math.nan, u_amplitude=abs(U1), y_amplitude=abs(Y1),
        u_phasor=U1, y_phasor=Y1, cycles=n * f0 / fs, harmonics=0, residual_rms=math.nan, method="dft",
        u_half_pp=_half_pp(u[:n]),
    )


def _fh_bandpass_xcorr(u: np.ndarray, y: np.ndarray, fs: float, f0: float, bandwidth: Any, order: Any) -> FirstHarmonic:
    from scipy import signal  # type: ignore[import-untyped]

    bw = _pos(bandwidth, "bandwidth")
    order = integer(order, "filter_order", minimum=1)
    lo, hi = f0 / (1.0 + bw), f0 * (1.0 + bw)
    if hi >= fs / 2:
        raise ValueError(f"bandwidth: band-pass upper edge {hi!r} Hz reaches fs/2 = {fs / 2!r} Hz; narrow it")
    sos = signal.butter(order, [lo, hi], btype="bandpass", fs=fs, output="sos")
    n = u.shape[0]
    padlen = min(n - 1, 3 * (2 * sos.shape[0] + 1))
    # forwards and backwards: zero phase, so the filter itself adds no delay to either signal
    uf = signal.sosfiltfilt(sos, u - u.mean(), padlen=padlen)
    yf = signal.sosfiltfilt(sos, y - y.mean(), padlen=padlen)
    L = int(math.ceil(0.5 * fs / f0))
    full = signal.correlate(yf, uf, mode="full", method="fft")
    lags = np.arange(-(n - 1), n)
    overlap = n - np.abs(lags)
    sel = np.abs(lags) <= min(L, n - 2)
    r = full[sel] / overlap[sel]  # unbiased: equal weight per lag despite the shrinking overlap
    lg = lags[sel]
    k = int(np.argmax(r))
    delta = 0.0
    if 0 < k < r.shape[0] - 1:
        den = r[k - 1] - 2 * r[k] + r[k + 1]
        if den != 0:
            delta = 0.5 * (r[k - 1] - r[k + 1]) / den
    tau = (lg[k] + delta) / fs
    ph = -2.0 * np.pi * f0 * tau
    ph = (ph + np.pi) % (2 * np.pi) - np.pi
    ru = float(np.sqrt(np.mean(uf**2)))
    ry = float(np.sqrt(np.mean(yf**2)))
    if ru == 0:
        raise ValueError(f"u: no component at f0={f0!r} Hz after the band-pass")
    g = ry / ru
    U1 = complex(ru * math.sqrt(2.0), 0.0)
    return FirstHarmonic(
        f_hz=f0, response=complex(g * np.exp(1j * ph)), gain_std=math.nan, phase_std=math.nan,
        u_amplitude=ru * math.sqrt(2.0), y_amplitude=ry * math.sqrt(2.0), u_phasor=U1,
        y_phasor=complex(U1 * g * np.exp(1j * ph)), cycles=n * f0 / fs, harmonics=0, residual_rms=math.nan,
        method="bandpass_xcorr", u_half_pp=_half_pp(u),
    )


# ---------------------------------------------------------------------------- Bode


def _segments_of(segments: Any, n: int, fs: float) -> list:
    from .excite import Excitation, Segment

    if isinstance(segments, Excitation):
        segs = list(segments.segments)
    else:
        segs = []
        for i, s in enumerate(segments):
            if isinstance(s, Segment):
                segs.append(s)
            else:
                try:
                    start, stop, f = s
                except (TypeError, ValueError):
                    raise TypeError(f"segments[{i}]: expected a Segment or a (start, stop, f_hz) tuple, got {s!r}") from None
                segs.append(Segment(int(start), int(stop), int(start), math.nan, float(f), float(f), "step"))
    for i, s in enumerate(segs):
        if s.kind not in ("step", "sweep"):
            # a band-limited random segment carries a band, not a sine: a first harmonic at its
            # lower edge would be a wrong answer given silently
            raise ValueError(
                f"segments[{i}]: a {s.kind!r} segment carries the band {s.f_hz!r}-{s.f_end_hz!r} Hz, not a "
                "sine; estimate its response with method='h1' (band_hz=...)"
            )
        if not 0 <= s.start <= s.settle < s.stop <= n:
            raise ValueError(f"segments[{i}]: samples [{s.settle}, {s.stop}) outside the record of {n} samples")
    return segs


def _half_pp(x: np.ndarray) -> float:
    return 0.5 * float(np.max(x) - np.min(x))


def _pack(points: list, method: str, coherence: Optional[np.ndarray] = None) -> FrequencyResponse:
    arr = lambda key: np.array([p[key] for p in points], dtype=float)  # noqa: E731
    return FrequencyResponse(
        f_hz=arr("f"),
        response=np.array([p["H"] for p in points], dtype=complex),
        gain_std=arr("gs"),
        phase_std=arr("ps"),
        amplitude=arr("amp"),
        u_amplitude=arr("ua"),
        coherence=coherence,
        method=method,
    )


def bode(
    u: Any,
    y: Any,
    fs: float,
    *,
    segments: Any = None,
    f_hz: Any = None,
    method: Optional[str] = None,
    window_cycles: float = 4.0,
    step_cycles: Optional[float] = None,
    nperseg: Optional[int] = None,
    band_hz: Optional[tuple] = None,
    excitation: Any = None,
    cycles: int = 10,
    settle_cycles: int = 2,
    settle_s: float = 0.0,
    **fh_kwargs: Any,
) -> FrequencyResponse:
    """Empirical frequency response of y over u.

    Four ways, chosen by the arguments:

    - ``segments`` (an `excite.Excitation`, a sequence of `excite.Segment` or of
      ``(start, stop, f_hz)`` tuples): one first-harmonic estimate per steady step (settling
      excluded); sweep segments are cut into sliding windows.
    - ``f_hz`` scalar: the whole record as one step at that frequency.
    - ``f_hz`` a sequence: the record is taken to be ``excite.stepped_sine(A, f_hz, fs,
      cycles=cycles, settle_cycles=settle_cycles, settle_s=settle_s)`` for one or more amplitudes
      (amplitude order); its length must match that layout exactly.
    - ``method="sliding"``: a sweep without known segments; the instantaneous phase of u (from
      its analytic signal) defines windows of `window_cycles` cycles, and u and y are fitted on
      cos/sin of that phase and its harmonics in each.
    - ``method="h1"``: Welch H1 estimate ``P_uy / P_uu`` with coherence, at the FFT bins in
      `band_hz` (``nperseg`` samples per segment).

    Parameters
    ----------
    u, y : array_like
        Input and output.
    fs : float
        Sample rate in Hz.
    segments, f_hz, method, window_cycles, step_cycles, nperseg, band_hz
        See above. ``method`` otherwise names the first-harmonic estimator (default ``"lsq"``).
    excitation : excite.Excitation, optional
        Same as ``segments=excitation``.
    cycles, settle_cycles, settle_s
        The stepped-sine layout assumed when `f_hz` is a sequence and no segments are given.
    **fh_kwargs
        Passed to `first_harmonic` (``harmonics``, ``trend``, ...).

    Returns
    -------
    FrequencyResponse

    Examples
    --------
    >>> from phaserkit import excite, identify
    >>> ex = excite.stepped_sine(1.0, [0.1, 1.0, 10.0], fs=200.0)
    >>> fr = identify.bode(ex.u, 2.0 * ex.u, ex.fs, segments=ex)
    >>> np.allclose(fr.magnitude, 2.0)
    True
    """
    fs = _pos(fs, "fs")
    uu, yy = _pair(u, y)
    if band_hz is not None:
        band_hz = _band_arg(band_hz)
    if method == "h1":
        return _bode_h1(uu, yy, fs, nperseg, band_hz)
    if method == "sliding":
        return _bode_sliding(uu, yy, fs, None, window_cycles, step_cycles, band_hz, fh_kwargs)
    fh_method = "lsq" if method is None else method
    if fh_method not in _METHODS:
        raise ValueError(f"method: expected 'h1', 'sliding' or one of {_METHODS}, got {method!r}")
    if segments is None:
        segments = excitation
    elif excitation is not None:
        raise ValueError("segments, excitation: give one of them, not both")
    if segments is None:
        if f_hz is None:
            raise ValueError("segments, f_hz: give the excitation's segments, a frequency f_hz, or method='h1'/'sliding'")
        if np.ndim(f_hz) > 0:
            fa = as_1d(f_hz, "f_hz", min_len=1)
            if fa.shape[0] > 1:
                segments = _stepped_layout(uu.shape[0], fs, fa, cycles, settle_cycles, settle_s)
                return bode(uu, yy, fs, segments=segments, method=fh_method, **fh_kwargs)
            f_hz = float(fa[0])
        f = _pos(f_hz, "f_hz")
        fh = first_harmonic(uu, yy, fs, f, method=fh_method, **fh_kwargs)
        return _pack([{"f": f, "H": fh.response, "gs": fh.gain_std, "ps": fh.phase_std, "amp": fh.u_half_pp, "ua": fh.u_amplitude}], fh_method)
    points = []
    for i, s in enumerate(_segments_of(segments, uu.shape[0], fs)):
        a = s.analysis
        amp = s.amplitude if math.isfinite(s.amplitude) else _half_pp(uu[a])
        if s.kind == "sweep":
            fr = _bode_sliding(uu[a], yy[a], fs, s, window_cycles, step_cycles, band_hz, fh_kwargs)
            for j in range(len(fr)):
                points.append({"f": fr.f_hz[j], "H": fr.response[j], "gs": fr.gain_std[j], "ps": fr.phase_std[j], "amp": amp, "ua": fr.u_amplitude[j]})
            continue
        try:
            fh = first_harmonic(uu[a], yy[a], fs, s.f_hz, method=fh_method, **fh_kwargs)
        except ValueError as exc:
            raise ValueError(f"segments[{i}] (f={s.f_hz!r} Hz, samples {s.settle}:{s.stop}): {exc}") from None
        if not math.isfinite(s.amplitude):
            amp = fh.u_half_pp
        points.append({"f": s.f_hz, "H": fh.response, "gs": fh.gain_std, "ps": fh.phase_std, "amp": amp, "ua": fh.u_amplitude})
    return _pack(points, fh_method)


def _stepped_layout(n: int, fs: float, f_hz: Any, cycles: Any, settle_cycles: Any, settle_s: Any) -> list:
    from . import excite

    one = excite.stepped_sine(1.0, f_hz, fs, cycles=cycles, settle_cycles=settle_cycles, settle_s=settle_s)
    per = len(one)
    if n % per:
        raise ValueError(
            f"f_hz: a stepped sine over these {len(one.segments)} frequencies with cycles={cycles}, "
            f"settle_cycles={settle_cycles} has {per} samples per amplitude, but the record has {n} "
            "(not a multiple); pass the excitation's segments instead"
        )
    segs = []
    for m in range(n // per):
        for s in one.segments:
            segs.append(excite.Segment(s.start + m * per, s.stop + m * per, s.settle + m * per, math.nan, s.f_hz, s.f_end_hz, "step"))
    return segs


def _bode_sliding(u, y, fs, seg, window_cycles, step_cycles, band_hz, fh_kwargs) -> FrequencyResponse:
    wc = _pos(window_cycles, "window_cycles")
    sc = wc / 2 if step_cycles is None else _pos(step_cycles, "step_cycles")
    harmonics = fh_kwargs.get("harmonics", None)
    if harmonics is not None:
        harmonics = integer(harmonics, "harmonics", minimum=0)
    trend = integer(fh_kwargs.get("trend", 1), "trend", minimum=-1)
    n = u.shape[0]
    if seg is not None:
        theta = seg.phase(fs)[:n]
        edge = 0
    else:
        from scipy import signal  # type: ignore[import-untyped]

        # the analytic signal's phase is the sweep's phase; its first and last cycle are
        # distorted by the transform's edge effects and are dropped below
        theta = np.unwrap(np.angle(signal.hilbert(u - u.mean())))
        if theta[-1] < theta[0]:
            theta = -theta
        edge = 1
    total = (theta[-1] - theta[0]) / (2 * np.pi)
    if total < wc + 2 * edge:
        raise ValueError(f"window_cycles: the sweep holds {total:.2f} cycles, fewer than one window of {wc} (+{2 * edge} edge cycles)")
    points = []
    c = float(edge)
    while c + wc <= total - edge + 1e-9:
        i0 = int(np.searchsorted(theta, theta[0] + 2 * np.pi * c))
        i1 = int(np.searchsorted(theta, theta[0] + 2 * np.pi * (c + wc)))
        c += sc
        if i1 - i0 < 8:
            continue
        th = theta[i0:i1] - theta[i0]
        f_mean = (th[-1] / (2 * np.pi)) * fs / max(i1 - i0 - 1, 1)
        n_harm = min(_DEFAULT_HARMONICS + 1, _max_harmonics(f_mean, fs)) if harmonics is None else int(harmonics) + 1
        n_harm = max(1, min(n_harm, _max_harmonics(f_mean, fs)))
        while n_harm > 1 and 2 * n_harm + trend + 1 > (i1 - i0) // 2:
            n_harm -= 1
        coef, _, sigma2, cov_ab = _harmonic_fit(th, n_harm, trend, np.column_stack([u[i0:i1], y[i0:i1]]))
        U1 = complex(coef[0, 0], -coef[1, 0])
        Y1 = complex(coef[0, 1], -coef[1, 1])
        if abs(U1) == 0:
            continue
        su_m, su_p = _polar_std(coef[0, 0], coef[1, 0], sigma2[0] * cov_ab)
        sy_m, sy_p = _polar_std(coef[0, 1], coef[1, 1], sigma2[1] * cov_ab)
        H = Y1 / U1
        gs = abs(H) * math.sqrt((sy_m / abs(Y1)) ** 2 + (su_m / abs(U1)) ** 2) if abs(Y1) > 0 else math.nan
        points.append({"f": f_mean, "H": H, "gs": gs, "ps": math.hypot(su_p, sy_p), "amp": _half_pp(u[i0:i1]), "ua": abs(U1)})
    fr = _pack(points, "sliding")
    if band_hz is not None:
        lo, hi = band_hz
        keep = (fr.f_hz >= lo) & (fr.f_hz <= hi)
        fr = FrequencyResponse(fr.f_hz[keep], fr.response[keep], fr.gain_std[keep], fr.phase_std[keep], fr.amplitude[keep], fr.u_amplitude[keep], None, "sliding")
    return fr


def _bode_h1(u, y, fs, nperseg, band_hz) -> FrequencyResponse:
    from scipy import signal  # type: ignore[import-untyped]

    n = u.shape[0]
    nps = min(n, 1024) if nperseg is None else integer(nperseg, "nperseg", minimum=8)
    if nps > n:
        raise ValueError(f"nperseg: {nps} exceeds the record length {n}")
    f, puu = signal.welch(u, fs=fs, nperseg=nps, detrend="linear")
    _, puy = signal.csd(u, y, fs=fs, nperseg=nps, detrend="linear")
    _, pyy = signal.welch(y, fs=fs, nperseg=nps, detrend="linear")
    lo, hi = (f[1], f[-1]) if band_hz is None else (float(band_hz[0]), float(band_hz[1]))
    keep = (f >= lo) & (f <= hi) & (puu > 0)
    if not keep.any():
        raise ValueError(f"band_hz: no FFT bin with input power in [{lo}, {hi}] Hz (bin spacing {fs / nps!r} Hz)")
    # scipy's csd(x, y) is conj(X) Y, so H1 = P_uy / P_uu with that convention
    H = puy[keep] / puu[keep]
    coh = np.abs(puy[keep]) ** 2 / (puu[keep] * pyy[keep])
    n_avg = max(1, 2 * n // nps - 1)
    # Bendat & Piersol: std of the phase of H1 ~ sqrt(1 - coh) / sqrt(2 n_avg coh)
    with np.errstate(divide="ignore", invalid="ignore"):
        ps = np.sqrt((1 - coh) / (2 * n_avg * coh))
    amp = np.sqrt(2 * puu[keep] * fs / nps)
    return FrequencyResponse(f[keep], H, np.abs(H) * ps, ps, np.full(H.shape, _half_pp(u)), amp, coh, "h1")


# ---------------------------------------------------------------------------- Bode sets


def _progress(it: Iterable, total: int, enabled: Optional[bool], desc: str) -> Iterable:
    if enabled is None:
        enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not enabled:
        return it
    try:
        from tqdm.auto import tqdm  # type: ignore[import-untyped]
    except ImportError:  # tqdm is a dependency, but a progress bar is never worth failing for
        return it
    return tqdm(it, total=total, desc=desc, leave=False)


def _is_system(x: Any) -> bool:
    return hasattr(x, "process") or (callable(x) and not isinstance(x, (list, tuple, dict, np.ndarray)))


def bode_set(
    source: Any,
    amplitudes: Any = None,
    f_hz: Any = None,
    fs: Optional[float] = None,
    *,
    segments: Any = None,
    cycles: int = 10,
    settle_cycles: int = 2,
    settle_s: float = 0.0,
    offset: Optional[float] = None,
    noise_std: float = 0.0,
    seed: Any = None,
    progress: Optional[bool] = None,
    method: str = "lsq",
    sweep_s: Optional[float] = None,
    window_cycles: float = 4.0,
    **fh_kwargs: Any,
) -> BodeSet:
    """Frequency responses at several input amplitudes, simulated or measured.

    Two uses:

    - ``bode_set(plant, amplitudes, f_hz, fs)``: `plant` has ``process(u)`` (and optionally
      ``reset()``, ``fs``) or is a callable ``y = plant(u)``. For each amplitude the plant is
      reset, driven by ``excite.stepped_sine([A], f_hz, fs, cycles, settle_cycles, offset)``
      (offset: the centre of ``plant.input_range`` when it has one, else 0), optional white noise
      of `noise_std` is added to the output, and `bode` reads each step.
    - ``bode_set(records, amplitudes=None, f_hz=..., fs=...)``: measured data, one item per
      amplitude: an ``io.Record``, a ``(u, y)`` pair (or a (2, n) array), or ``(u, y, segments)`` with the
      excitation's segments. Items without segments are one step at `f_hz` (a scalar, or one
      frequency per item). A mapping ``{amplitude: item}`` gives the amplitudes; otherwise they are
      `amplitudes` or, when omitted, half the peak-to-peak of each measured input.

    Parameters
    ----------
    source : plant, callable, sequence or mapping
        See above.
    amplitudes : sequence of float, optional
        Input amplitudes (half of peak-to-peak).
    f_hz : float or sequence of float
        Frequencies in Hz.
    fs : float, optional
        Sample rate (default ``plant.fs`` or ``Record.fs``).
    segments : Excitation or sequence, optional
        Measured data: the segments shared by every item (when not given per item).
    cycles, settle_cycles, settle_s, offset, noise_std, seed
        Simulation only: see `excite.stepped_sine`; `seed` seeds the noise.
    progress : bool, optional
        Show a tqdm progress bar over amplitudes (default: only when stderr is a terminal).
    method : str
        First-harmonic estimator (see `first_harmonic`).
    sweep_s : float, optional
        Simulation only: drive each amplitude with ``excite.log_sweep`` from ``min(f_hz)`` to
        ``max(f_hz)`` over `sweep_s` seconds instead of a stepped sine, read in sliding windows of
        `window_cycles` cycles.
    window_cycles : float
        Window length for sweeps.
    **fh_kwargs
        Passed to `first_harmonic` (``harmonics``, ``trend``, ...).

    Returns
    -------
    BodeSet
        Sorted by increasing amplitude.

    Examples
    --------
    >>> pr = Preisach.from_relays(a, b, w)                                      # doctest: +SKIP
    >>> bs = identify.bode_set(pr, [0.2, 0.5, 1.0], [0.1, 0.3, 1.0], fs=200.0)   # doctest: +SKIP
    >>> identify.quasistatic_phase(bs).phi_deg                                   # doctest: +SKIP
    """
    if _is_system(source):
        sweep = None if sweep_s is None else (_pos(sweep_s, "sweep_s"), _pos(window_cycles, "window_cycles"))
        return _bode_set_sim(source, amplitudes, f_hz, fs, cycles, settle_cycles, settle_s, offset, noise_std, seed, progress, method, fh_kwargs, sweep)
    if sweep_s is not None:
        raise ValueError("sweep_s: only for simulating a plant; measured sweeps carry their own segments")
    return _bode_set_measured(source, amplitudes, f_hz, fs, segments, progress, method, fh_kwargs)


def _bode_set_sim(plant, amplitudes, f_hz, fs, cycles, settle_cycles, settle_s, offset, noise_std, seed, progress, method, fh_kwargs, sweep=None) -> BodeSet:
    from . import excite

    if amplitudes is None or f_hz is None:
        raise ValueError("amplitudes, f_hz: both are required to simulate a plant")
    plant_fs = getattr(plant, "fs", None)
    if fs is None:
        fs = plant_fs
        if fs is None:
            raise ValueError("fs: required (the plant has no fs attribute)")
    fs = _pos(fs, "fs")
    if plant_fs is not None and abs(float(plant_fs) - fs) > 1e-9 * fs:
        # the plant would run at its own rate while the analysis assumed another: every
        # frequency would be wrong, so refuse rather than resample
        raise ValueError(f"fs: {fs!r} Hz differs from the plant's fs = {float(plant_fs)!r} Hz; omit fs or build the plant at {fs!r} Hz")
    amps = as_1d(amplitudes, "amplitudes", min_len=1)
    if offset is None:
        rng_in = getattr(plant, "input_range", None)
        offset = 0.5 * (float(rng_in[0]) + float(rng_in[1])) if rng_in is not None else 0.0
    noise = float(noise_std)
    if not math.isfinite(noise) or noise < 0:
        raise ValueError(f"noise_std: must be >= 0 and finite, got {noise_std!r}")
    rng = np.random.default_rng(seed)
    run: Callable = plant.process if hasattr(plant, "process") else plant
    def make(a: Any) -> Any:
        if sweep is None:
            return excite.stepped_sine(a, f_hz, fs, cycles=cycles, settle_cycles=settle_cycles, offset=offset, settle_s=settle_s)
        fa = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return excite.log_sweep(a, float(fa.min()), float(fa.max()), sweep[0], fs, offset=offset, settle_cycles=settle_cycles)

    # validate the whole grid before simulating anything
    make(amps)
    order = np.argsort(amps, kind="stable")
    responses = []
    kw = dict(fh_kwargs)
    if sweep is not None:
        kw["window_cycles"] = sweep[1]
    for i in _progress(order, len(order), progress, "bode_set"):
        ex = make(amps[i])
        if hasattr(plant, "reset"):
            plant.reset()
        y = np.asarray(run(ex.u), dtype=float)
        if y.shape != ex.u.shape:
            raise ValueError(f"plant: returned shape {y.shape} for an input of shape {ex.u.shape}")
        if noise > 0:
            y = y + rng.normal(0.0, noise, y.shape)
        responses.append(bode(ex.u, y, fs, segments=ex, method=method, **kw))
    return BodeSet(amplitudes=amps[order], responses=tuple(responses), source=type(plant).__name__)


def _bode_set_measured(source, amplitudes, f_hz, fs, segments, progress, method, fh_kwargs) -> BodeSet:
    from .io import Record

    if isinstance(source, dict):
        keys = list(source.keys())
        items = [source[k] for k in keys]
        amps_given: Optional[np.ndarray] = as_1d(keys, "source (the mapping's keys, the amplitudes)")
        if amplitudes is not None:
            raise ValueError("amplitudes: not allowed with a mapping {amplitude: record}, whose keys are the amplitudes")
    else:
        if isinstance(source, (str, bytes)) or not hasattr(source, "__len__"):
            raise TypeError(f"source: expected a plant, a callable, a sequence of records or a mapping, got {type(source).__name__}")
        items = list(source)
        amps_given = None if amplitudes is None else as_1d(amplitudes, "amplitudes")
    m = len(items)
    if m == 0:
        raise ValueError("source: no records given")
    if amps_given is not None and amps_given.shape[0] != m:
        raise ValueError(f"amplitudes: {amps_given.shape[0]} given for {m} records")
    if amps_given is not None and np.any(amps_given <= 0):
        i = int(np.argmax(amps_given <= 0))
        raise ValueError(f"amplitudes[{i}] is {float(amps_given[i])!r}; amplitudes (half peak-to-peak) must be > 0")
    if f_hz is not None:
        fa = as_1d(f_hz, "f_hz", min_len=1)
        if fa.shape[0] not in (1, m):
            raise ValueError(f"f_hz: expected one frequency or one per record ({m}), got {fa.shape[0]}")
        freqs = np.broadcast_to(fa, (m,))
    else:
        freqs = None
    amps = np.zeros(m)
    responses = []
    for i in _progress(range(m), m, progress, "bode_set"):
        it = items[i]
        segs = segments
        if isinstance(it, Record):
            u, y, fs_i = it.u, it.y, it.fs
        elif isinstance(it, np.ndarray) and it.ndim == 2 and it.shape[0] == 2:
            u, y = it[0], it[1]
            fs_i = fs
        elif isinstance(it, (tuple, list)) and len(it) in (2, 3):
            if isinstance(it[0], Record):
                u, y, fs_i = it[0].u, it[0].y, it[0].fs
                segs = it[1]
            else:
                u, y = it[0], it[1]
                fs_i = fs
                if len(it) == 3:
                    segs = it[2]
        else:
            raise TypeError(f"source[{i}]: expected a Record, (u, y) or (u, y, segments), got {type(it).__name__}")
        if fs is not None:
            fs_i = fs
        if fs_i is None:
            raise ValueError(f"fs: required for source[{i}] (a (u, y) pair carries no sample rate)")
        try:
            uu, yy = _pair(u, y)
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"source[{i}]: {exc}") from None
        try:
            if segs is not None:
                fr = bode(uu, yy, fs_i, segments=segs, method=method, **fh_kwargs)
            else:
                if freqs is None:
                    raise ValueError("f_hz: required for records without segments")
                fr = bode(uu, yy, fs_i, f_hz=float(freqs[i]), method=method, **fh_kwargs)
        except ValueError as exc:
            raise ValueError(f"source[{i}]: {exc}") from None
        amps[i] = amps_given[i] if amps_given is not None else float(np.median(fr.amplitude))
        if amps_given is not None:
            fr = FrequencyResponse(fr.f_hz, fr.response, fr.gain_std, fr.phase_std, np.full(len(fr), amps[i]), fr.u_amplitude, fr.coherence, fr.method)
        responses.append(fr)
    order = np.argsort(amps, kind="stable")
    return BodeSet(amplitudes=amps[order], responses=tuple(responses[j] for j in order), source="measured")


# ---------------------------------------------------------------------------- phi(A)


def quasistatic_phase(
    bode_set: Any,
    *,
    tol_deg: float = 1.0,
    f_max_hz: Optional[float] = None,
) -> PhaseLag:
    """Quasi-static phase lag per amplitude, with the frequency range where the phase is flat.

    At each amplitude the frequencies are sorted and the longest run of consecutive points whose
    phases all lie within ``tol_deg + 3 * phase_std`` of their weighted mean, and within 90 deg of
    zero (a hysteretic lag is less than 90 deg; this keeps the flat phase beyond a resonance out),
    is taken as the flat range (on ties the lowest in frequency); `phi` is the inverse-variance weighted mean lag over
    it, `phi_std` the larger of its formal standard error and the scatter of the run over
    sqrt(n). A single frequency is its own flat range.

    Parameters
    ----------
    bode_set : BodeSet or sequence of FrequencyResponse
    tol_deg : float
        Flatness tolerance in degrees (default 1).
    f_max_hz : float, optional
        Ignore frequencies above this (e.g. the resonance of the linear part).

    Returns
    -------
    PhaseLag
        ``amplitudes``, ``phi`` (rad, positive = lag), ``phi_deg``, ``phi_std``, ``f_lo_hz``,
        ``f_hi_hz``: pass ``lag.amplitudes, lag.phi_deg`` to ``design.variable_phaser``.

    Examples
    --------
    >>> lag = identify.quasistatic_phase(bs)                                 # doctest: +SKIP
    >>> float(lag.phi_deg[-1])                                               # doctest: +SKIP
    """
    if isinstance(bode_set, BodeSet):
        amps = np.asarray(bode_set.amplitudes, dtype=float)
        resps = list(bode_set.responses)
    elif isinstance(bode_set, FrequencyResponse):
        resps = [bode_set]
        amps = np.array([float(np.median(bode_set.amplitude))])
    else:
        resps = list(bode_set)
        if not all(isinstance(r, FrequencyResponse) for r in resps):
            raise TypeError("bode_set: expected a BodeSet or a sequence of FrequencyResponse")
        amps = np.array([float(np.median(r.amplitude)) for r in resps])
    tol = math.radians(_pos(tol_deg, "tol_deg"))
    out: dict = {k: [] for k in ("phi", "std", "gain", "lo", "hi", "n")}
    for i, r in enumerate(resps):
        f = np.asarray(r.f_hz, dtype=float)
        keep = np.isfinite(f) & np.isfinite(r.response)
        if f_max_hz is not None:
            keep &= f <= _pos(f_max_hz, "f_max_hz")
        if not keep.any():
            raise ValueError(f"bode_set[{i}] (amplitude {float(amps[i])!r}): no frequency left" + (f" at or below f_max_hz={f_max_hz!r}" if f_max_hz is not None else ""))
        idx = np.argsort(f[keep], kind="stable")
        ff = f[keep][idx]
        ph = np.unwrap(np.angle(r.response[keep][idx]))
        sd = np.asarray(r.phase_std, dtype=float)[keep][idx]
        sd = np.where(np.isfinite(sd), sd, 0.0)
        g = np.abs(r.response[keep][idx])
        # a quasi-static hysteretic lag lies within (0, 90) deg; the plateau beyond a resonance
        # (near -180 deg) is flat too and must not win by having more points
        ok = np.abs(ph) < np.pi / 2 + tol
        if not ok.any():
            ok[:] = True
        a, b = _longest_plateau(ph, sd, ok, tol)
        m, se = _wmean(ph[a:b], sd[a:b])
        if b - a > 1:
            se = max(se, float(np.std(ph[a:b], ddof=1)) / math.sqrt(b - a))
        # lags are reported in (-pi, pi]
        m = (m + np.pi) % (2 * np.pi) - np.pi
        out["phi"].append(-m)
        out["std"].append(se)
        out["gain"].append(float(np.mean(g[a:b])))
        out["lo"].append(ff[a])
        out["hi"].append(ff[b - 1])
        out["n"].append(b - a)
    order = np.argsort(amps, kind="stable")
    pick = lambda k, dt=float: np.asarray(out[k], dtype=dt)[order]  # noqa: E731
    return PhaseLag(
        amplitudes=amps[order], phi=pick("phi"), phi_std=pick("std"), gain=pick("gain"),
        f_lo_hz=pick("lo"), f_hi_hz=pick("hi"), n_points=pick("n", int), tol_deg=float(tol_deg),
    )


def _longest_plateau(ph: np.ndarray, sd: np.ndarray, ok: np.ndarray, tol: float) -> tuple:
    """The longest run [a, b) of frequencies, all `ok`, whose phases all lie within tol + 3 sd of
    their mean (weighted by 1/sd^2 when every sd > 0, as `_wmean`); the first one of that length.

    For each start the means and the bounds of every window are running sums, maxima and minima
    (O(n) per start, O(n^2) in all: the Bouc-Wen sweep's 3567 points took minutes window by
    window)."""
    n = ph.shape[0]
    first = int(np.argmax(ok))
    best = (first, first + 1)
    lo, hi = ph - (tol + 3 * sd), ph + (tol + 3 * sd)
    pos = sd > 0
    w = np.where(pos, 1.0 / np.where(pos, sd, 1.0) ** 2, 0.0)
    # end of the run of ok points that starts at each index
    end = np.empty(n, dtype=np.int64)
    e = n
    for i in range(n - 1, -1, -1):
        if not ok[i]:
            e = i
        end[i] = e
    for a in range(n):
        e = int(end[a])
        if not ok[a] or e - a <= best[1] - best[0]:
            continue
        k = np.arange(1, e - a + 1)
        sw, swx = np.cumsum(w[a:e]), np.cumsum(w[a:e] * ph[a:e])
        plain = np.cumsum(ph[a:e]) / k
        weighted = np.cumsum(~pos[a:e]) == 0
        m = np.where(weighted, swx / np.where(weighted, sw, 1.0), plain)
        good = (np.maximum.accumulate(lo[a:e]) <= m) & (m <= np.minimum.accumulate(hi[a:e]))
        good[0] = True  # one point is its own mean
        top = int(np.flatnonzero(good)[-1]) + 1
        if top > best[1] - best[0]:
            best = (a, a + top)
    return best


def _wmean(x: np.ndarray, sd: np.ndarray) -> tuple:
    if x.shape[0] and np.all(sd > 0):
        w = 1.0 / sd**2
        return float(np.sum(w * x) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))
    return float(np.mean(x)), 0.0 if x.shape[0] == 1 else float(np.std(x, ddof=1) / math.sqrt(x.shape[0]))


# ---------------------------------------------------------------------------- phi(A) from the loops of recordings

# The JSON of :meth:`LoopIdentification.to_dict` (``phaserkit identify --json``), read back by
# ``phaserkit design --from``.
LOOPS_FORMAT = "phaserkit-identify"
LOOPS_FORMAT_VERSION = 1


@dataclass(frozen=True)
class LoopSegment:
    """Consecutive steady loops of one amplitude and period in a record, and their first harmonic.

    Attributes
    ----------
    source : str
        The record it came from (:attr:`phaserkit.io.Record.source`).
    start_s, stop_s : float
        Its span in the record, in seconds from the first sample (whole loops).
    loops : int
        Number of loops in it.
    freq_hz : float
        1 / the mean loop period.
    amplitude : float
        Median amplitude (half of peak-to-peak) of its loops.
    gain, phase_deg : float
        First harmonic of y against u over the segment at `freq_hz` (:func:`first_harmonic`);
        ``lag_deg = -phase_deg``, positive when y lags u.
    M_l, M_a : float
        Median over its loops of the loop length and of the mean loop distance
        (:meth:`phaserkit.measures.Loop.length`, ``Loop.distance(mean=True)``).
    """

    source: str
    start_s: float
    stop_s: float
    loops: int
    freq_hz: float
    amplitude: float
    gain: float
    phase_deg: float
    lag_deg: float
    M_l: float
    M_a: float

    def to_dict(self) -> dict[str, Any]:
        """The segment as plain JSON values (one entry of ``"segments"`` of ``phaserkit identify --json``)."""
        return {"source": self.source, "start_s": self.start_s, "stop_s": self.stop_s, "loops": self.loops,
                "freq_hz": self.freq_hz, "amplitude": self.amplitude, "gain": self.gain,
                "phase_deg": self.phase_deg, "lag_deg": self.lag_deg, "M_l": self.M_l, "M_a": self.M_a}


@dataclass(frozen=True)
class RecordSegments:
    """One record cut into loops, and the steady segments of :func:`record_segments`.

    Attributes
    ----------
    source : str
        The record's :attr:`~phaserkit.io.Record.source`.
    fs : float
        Its sample rate in Hz.
    columns : tuple of str
        The columns it was read from (for axis labels).
    segments : tuple of LoopSegment
        The steady segments, in the record's order.
    loops : tuple of phaserkit.measures.Loop
        Every loop cut (:func:`phaserkit.measures.loops`), the start-up part-loop included.
    """

    source: str
    fs: float
    columns: tuple[str, ...]
    segments: tuple[LoopSegment, ...]
    loops: tuple[Any, ...] = field(repr=False)

    @property
    def startup_loops(self) -> list[dict[str, Any]]:
        """The start-up part-loops left out of every segment: ``{"source", "start_s", "stop_s"}``."""
        return [{"source": self.source, "start_s": lp.start / self.fs, "stop_s": lp.stop / self.fs}
                for lp in self.loops if lp.startup]


@dataclass(frozen=True)
class PhiCurve:
    """phi(A) from loop segments (:func:`phi_curve`): lag per amplitude, increasing amplitude.

    Attributes
    ----------
    amplitudes, lag_deg, freq_hz : tuple of float
        Amplitude, lag (degrees, positive for a lag) and frequency of each point.
    """

    amplitudes: tuple[float, ...]
    lag_deg: tuple[float, ...]
    freq_hz: tuple[float, ...]

    def __len__(self) -> int:
        return len(self.amplitudes)

    def to_dict(self) -> dict[str, list[float]]:
        """``{"amplitudes", "lag_deg", "freq_hz"}`` as lists (``"phi"`` of ``phaserkit identify --json``)."""
        return {"amplitudes": list(self.amplitudes), "lag_deg": list(self.lag_deg), "freq_hz": list(self.freq_hz)}


@dataclass(frozen=True)
class LoopIdentification:
    """phi(A) and loop measures of several records (:func:`from_recordings`).

    Attributes
    ----------
    records : tuple of RecordSegments
        Each record's loops and segments, in the order given.
    phi : PhiCurve
        :func:`phi_curve` of all their segments.
    """

    records: tuple[RecordSegments, ...]
    phi: PhiCurve

    @property
    def segments(self) -> list[LoopSegment]:
        """Every record's segments, record after record."""
        return [s for rec in self.records for s in rec.segments]

    @property
    def startup_loops(self) -> list[dict[str, Any]]:
        """Every record's start-up part-loops (see :attr:`RecordSegments.startup_loops`)."""
        return [st for rec in self.records for st in rec.startup_loops]

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``phaserkit identify --json`` (format :data:`LOOPS_FORMAT`), which
        ``phaserkit design --from`` reads."""
        return {"format": LOOPS_FORMAT, "version": LOOPS_FORMAT_VERSION,
                "segments": [s.to_dict() for s in self.segments], "phi": self.phi.to_dict(),
                "startup_loops": self.startup_loops}


def steady_groups(loops: Sequence[Any], fs: float, tol: float = 0.1) -> list[list[Any]]:
    """Consecutive loops of similar amplitude and period (within `tol`, relative) form one group.

    A stepped-amplitude record (the paper's Fig. 18) becomes one group per step, each measured
    at its own amplitude and frequency. The start-up part-loop and the loops that do not close
    (the one across a step: its ends differ by more than `tol` of its swing) are left out.

    Parameters
    ----------
    loops : sequence of phaserkit.measures.Loop
        Loops from :func:`phaserkit.measures.loops`, in the record's order.
    fs : float
        Sample rate in Hz.
    tol : float
        Relative tolerance on amplitude and period, > 0.

    Returns
    -------
    list of list of Loop

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import identify, measures
    >>> t = np.arange(4000) / 1000
    >>> u = np.where(t < 2, 1.0, 2.0) * np.sin(2 * np.pi * 2 * t)
    >>> [len(g) for g in identify.steady_groups(measures.loops(u, u), 1000.0)]
    [3, 3]
    """
    from .measures import Loop

    loops = _seq_of(loops, Loop, "loops", "phaserkit.measures.Loop")
    fs = _pos(fs, "fs")
    tol = _pos(tol, "tol")
    groups: list[list[Any]] = []
    for lp in loops:
        if lp.startup:
            continue  # the start-up part-loop (measures.loops marks it) is no steady segment
        # a loop whose two ends differ by more than `tol` of its swing spans an amplitude step:
        # it belongs to no steady segment
        if abs(lp.u[-1] - lp.u[0]) > tol * 2.0 * lp.amplitude:
            continue
        per = (lp.stop - lp.start) / fs
        if groups:
            ref = groups[-1][0]
            rper = (ref.stop - ref.start) / fs
            if abs(lp.amplitude - ref.amplitude) <= tol * ref.amplitude and abs(per - rper) <= tol * rper:
                groups[-1].append(lp)
                continue
        groups.append([lp])
    return groups


def record_segments(record: Any, *, min_excursion: Optional[float] = None) -> RecordSegments:
    """Cut a record into loops, group the steady ones, and measure each group's first harmonic.

    The record is cut at its input's reversals (:func:`phaserkit.measures.loops`, the one loop
    cutter); consecutive loops of the same amplitude and period form a segment
    (:func:`steady_groups`), and each segment gives one point of phi(A): the first harmonic of y
    against u at the segment's frequency (:func:`first_harmonic` over its whole loops), with the
    median loop measures M_l and M_a beside it. What ``phaserkit identify`` runs on each file.

    Parameters
    ----------
    record : phaserkit.io.Record
        The recording (from :func:`phaserkit.io.load`, or built from arrays).
    min_excursion : float, optional
        Smallest input swing that counts as a reversal (default: 10 % of the input's range).

    Returns
    -------
    RecordSegments

    Raises
    ------
    ValueError
        When no complete loop is found, or when every loop spans a change of amplitude.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import identify, io
    >>> t = np.arange(4000) / 1000
    >>> u = np.sin(2 * np.pi * 2 * t)
    >>> rec = io.Record(t, u, np.sin(2 * np.pi * 2 * t - np.radians(10)), 1000.0, "demo")
    >>> [round(s.lag_deg, 3) for s in identify.record_segments(rec).segments]
    [10.0]
    """
    from . import measures
    from .io import Record

    if not isinstance(record, Record):
        raise TypeError(f"record: expected a phaserkit.io.Record, got {type(record).__name__}")
    source = record.source or "record"
    lps = measures.loops(record.u, record.y, min_excursion=min_excursion)
    if not lps:
        raise ValueError(
            f"{source}: no complete loop found (the input needs at least two reversals of the "
            "same kind larger than min_excursion)"
        )
    groups = steady_groups(lps, record.fs)
    if not groups:
        raise ValueError(f"{source}: no loop closes on itself (every loop spans a change of amplitude)")
    out = []
    for grp in groups:
        a, b = grp[0].start, grp[-1].stop
        per = float(np.mean([(lp.stop - lp.start) for lp in grp])) / record.fs
        f0 = 1.0 / per
        # whole loops only: the estimate then needs no trend to absorb partial cycles
        fh = first_harmonic(record.u[a:b], record.y[a:b], record.fs, f0)
        out.append(LoopSegment(
            source=record.source,
            start_s=a / record.fs,
            stop_s=b / record.fs,
            loops=len(grp),
            freq_hz=f0,
            amplitude=float(np.median([lp.amplitude for lp in grp])),
            gain=float(fh.gain),
            phase_deg=float(fh.phase_deg),
            lag_deg=-float(fh.phase_deg),
            M_l=float(np.median([lp.length() for lp in grp])),
            M_a=float(np.median([lp.distance(mean=True) for lp in grp])),
        ))
    return RecordSegments(source=record.source, fs=float(record.fs), columns=tuple(record.columns),
                          segments=tuple(out), loops=tuple(lps))


def phi_curve(segments: Sequence[LoopSegment], tol: float = 0.02) -> PhiCurve:
    """phi(A) from loop segments: sorted by amplitude, those within `tol` (relative) of each other averaged.

    The average is weighted by the segments' numbers of loops (a start-up segment counts once, a
    steady run many times).

    Parameters
    ----------
    segments : sequence of LoopSegment
        From :func:`record_segments` (of one or several records).
    tol : float
        Relative amplitude tolerance within which segments are merged, > 0.

    Returns
    -------
    PhiCurve

    Examples
    --------
    >>> from phaserkit import identify
    >>> seg = lambda a, lag, n: identify.LoopSegment("x", 0, 1, n, 1.0, a, 1.0, -lag, lag, 1.0, 0.1)
    >>> identify.phi_curve([seg(2.0, 20.0, 1), seg(1.0, 10.0, 3), seg(1.01, 14.0, 1)]).lag_deg
    (11.0, 20.0)
    """
    segments = _seq_of(segments, LoopSegment, "segments", "identify.LoopSegment")
    tol = _pos(tol, "tol")
    groups: list[list[LoopSegment]] = []
    for s in sorted(segments, key=lambda s: s.amplitude):
        if groups and abs(s.amplitude - groups[-1][0].amplitude) <= tol * groups[-1][0].amplitude:
            groups[-1].append(s)
        else:
            groups.append([s])

    def mean(g: list[LoopSegment], k: str) -> float:
        return float(np.average([getattr(m, k) for m in g], weights=[m.loops for m in g]))

    return PhiCurve(amplitudes=tuple(mean(g, "amplitude") for g in groups),
                    lag_deg=tuple(mean(g, "lag_deg") for g in groups),
                    freq_hz=tuple(mean(g, "freq_hz") for g in groups))


def from_recordings(records: Iterable[Any], *, min_excursion: Optional[float] = None) -> LoopIdentification:
    """phi(A) and loop measures from recordings: :func:`record_segments` of each, :func:`phi_curve` of all.

    What ``phaserkit identify DATA...`` computes; :meth:`LoopIdentification.to_dict` is its JSON,
    the input of ``phaserkit design --from``.

    Parameters
    ----------
    records : iterable of phaserkit.io.Record
        One or more recordings (:func:`phaserkit.io.load`). Each is cut before the next is
        taken, so a generator that reads files reports a mistake in the first file that has one.
    min_excursion : float, optional
        Smallest input swing that counts as a reversal (see :func:`record_segments`).

    Returns
    -------
    LoopIdentification

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import identify, io
    >>> t = np.arange(4000) / 1000
    >>> u = np.where(t < 2, 1.0, 2.0) * np.sin(2 * np.pi * 2 * t)
    >>> y = np.where(t < 2, 1.0, 2.0) * np.sin(2 * np.pi * 2 * t - np.where(t < 2, 0.1, 0.2))
    >>> res = identify.from_recordings([io.Record(t, u, y, 1000.0, "demo")])
    >>> [round(a, 2) for a in res.phi.amplitudes], [round(x, 2) for x in res.phi.lag_deg]
    ([1.0, 2.0], [5.73, 11.46])
    """
    from .io import Record

    if isinstance(records, (str, bytes, Record)) or not hasattr(records, "__iter__"):
        raise TypeError(f"records: expected a sequence of phaserkit.io.Record, got {type(records).__name__}")
    got = []
    for k, rec in enumerate(records):
        if not isinstance(rec, Record):
            raise TypeError(f"records[{k}]: expected a phaserkit.io.Record, got {type(rec).__name__}")
        got.append(record_segments(rec, min_excursion=min_excursion))
    if not got:
        raise ValueError("records: at least one record is needed")
    return LoopIdentification(records=tuple(got), phi=phi_curve([s for g in got for s in g.segments]))
