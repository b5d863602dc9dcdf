"""Residual tests of `phaserkit.model`: which effect does the residual point to?

Every test returns a statistic and a threshold in the same unit. Thresholds are tied to

* the noise level sigma (`noise_std`: the smaller of a difference-based and a high-frequency
  spectral estimate, so that narrow-band lines do not inflate it): structure below a fifth of it
  is not worth a model component, and pure noise of that level stays below every threshold;
* the structured misfit the test leaves: the base model (a coarse Preisach grid) never represents
  a plant exactly, and its misfit, a function of the input history, projects a little on any
  regressor. An effect concentrates along its test's regressors, so a test fires only when what
  it explains is comparable to the structure it leaves (`STRUCTURE_SHARE`).

Only the fit part of the record enters the tests. Every test's ``detail`` holds a JSON-safe
``where`` entry saying where the evidence lies: ``{"frequency_hz": f}`` (a float or a list),
``{"lag_s": x}``, ``{"time_span_s": [a, b]}`` (time from the start of the record) or
``{"input_range": [a, b]}``. The whiteness test is report-only (``detail["report_only"]``): it
fires on the base model's structured misfit on most effect-free records and names no effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from .spectra import chi2_ppf, find_peaks, running_median, welch

__all__ = ["ResidualTest", "STRUCTURE_SHARE", "WORTH_MODELLING", "RESONANCE_FLOOR", "noise_std", "n_effective", "diagnose"]

# A test fires only when the RMS it explains exceeds this fraction of the structured RMS it leaves
# (measured on 297 effect-free records: see `_threshold`).
STRUCTURE_SHARE = 0.4
# Smallest explained RMS worth a model component, in units of the noise level.
WORTH_MODELLING = 0.5
# A resonance band must hold this much structure (noise units): the base model's misfit at fast
# edges leaves broadband bands of up to 1.3 sigma on effect-free records; modes left >= 1.9.
RESONANCE_FLOOR = 1.5


@dataclass(frozen=True)
class ResidualTest:
    """One residual test.

    Attributes
    ----------
    name : str
        Test name (``drift``, ``gain_drift``, ``creep``, ``rate``, ``frequency``, ``cross_correlation``,
        ``resonance``, ``saturation``, ``lines``, ``whiteness``).
    statistic, threshold : float
        The test fires when ``statistic > threshold``.
    significant : bool
    candidate : str or None
        The effect the test points to when it fires (None: no named effect describes it).
    detail : dict
        Extra scalars (lag of a peak, peak frequencies, ...) and ``where`` (see the module
        docstring), JSON-safe. ``report_only: True`` marks a test that must not decide a verdict.
    plot : dict
        Arrays for the report's plot of this test (not part of the JSON report).
    """

    name: str
    statistic: float
    threshold: float
    significant: bool
    candidate: Optional[str]
    detail: dict[str, Any] = field(default_factory=dict)
    plot: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def evidence(self) -> float:
        """statistic / threshold (above 1: significant)."""
        return float(self.statistic / self.threshold) if self.threshold > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        return {
            "statistic": float(self.statistic),
            "threshold": float(self.threshold),
            "evidence": self.evidence,
            "significant": bool(self.significant),
            "candidate": self.candidate,
            **{k: v for k, v in self.detail.items()},
        }


def _difference_std(r: np.ndarray) -> float:
    d = np.diff(r)
    mad = float(np.median(np.abs(d - np.median(d))))
    s = 1.4826 * mad / math.sqrt(2.0)
    if s <= 0:  # quantised or noise-free data: fall back on the RMS of the differences
        s = float(np.sqrt(np.mean(d * d)) / math.sqrt(2.0))
    return s


def _spectral_std(r: np.ndarray) -> float:
    """White-noise level from the median of the Hann periodogram over the upper half band.

    A periodogram bin of white noise is exponential around sigma^2 (median ln 2 sigma^2), and a
    few lines or a smooth misfit barely move a median over a quarter of the bins.
    """
    n = r.size
    if n < 64:
        return math.inf
    w = np.hanning(n)
    p = np.abs(np.fft.rfft((r - r.mean()) * w)) ** 2 / float(w @ w)
    band = p[n // 4 : n // 2]
    return float(math.sqrt(float(np.median(band)) / math.log(2.0)))


def noise_std(r: np.ndarray) -> float:
    """Robust white-noise level of `r`.

    The smaller of two estimates that both look at the fast part of the residual: the MAD of the
    first differences, and the median of the periodogram over the upper half of the band (a
    narrow-band line such as mains hum inflates the first, not the second; a slow misfit neither).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(20000) / 1000.0
    >>> e = 0.01 * rng.standard_normal(t.size) + 0.05 * np.sin(2 * np.pi * 50 * t)
    >>> round(noise_std(e), 3)
    0.01
    """
    r = np.asarray(r, dtype=float)
    s = min(_difference_std(r), _spectral_std(r))
    return max(s, 1e-300)


def n_effective(e: np.ndarray) -> float:
    """Effective number of independent samples of a coloured series (Bartlett's sum)."""
    e = e - e.mean()
    n = e.size
    m = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(e, m)
    ac = np.fft.irfft(f * np.conj(f), m)[: n // 4]
    if ac[0] <= 0:
        return float(n)
    rho = ac / ac[0]
    stop = np.flatnonzero(rho[1:] < 0.05)
    k = int(stop[0]) + 1 if stop.size else rho.size
    return float(n / max(1.0, 1.0 + 2.0 * float(rho[1:k].sum())))


def _structured_rms(mean_square: float, sigma: float) -> float:
    """RMS of what is left above white noise of level sigma."""
    return math.sqrt(max(mean_square - sigma * sigma, 0.0))


def _threshold(sigma: float, k: int, n: int, left_structure: float = 0.0) -> float:
    """Explained RMS a test needs to fire.

    White noise explains about sigma*sqrt(k/n) along k regressors: 5x that; at least
    `WORTH_MODELLING` of the noise level (smaller structure is not worth a model component); and
    `STRUCTURE_SHARE` of the structured RMS the regressors leave: the base model's misfit
    projects a little on any regressor, an effect concentrates on its own. Measured on 297
    effect-free records (notes of issue 14): a floor of 0.2 sigma alone let drift fire on 9 %
    of them, resonance on 14 %; with both rules each test fires on at most 1 %.
    """
    return max(sigma * max(WORTH_MODELLING, 5.0 * math.sqrt(k / max(n, 1))), STRUCTURE_SHARE * left_structure)


def _explained(r: np.ndarray, X: np.ndarray, keep: slice, sigma: float) -> tuple[float, float, float, np.ndarray, float]:
    """(RMS explained by X[:, keep] beyond the other columns, threshold, effective samples left,
    that explained component).

    The component is the fit on all of X minus the fit on the other columns alone: regressors
    that are nearly collinear with the others (a polynomial of an output that takes few levels)
    would otherwise show large cancelling parts. N_eff of what the regression leaves is reported,
    not used: the base model bends to mimic a missing effect and leaves coloured misfit, which
    would hide the effect.
    """
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    cols = np.ones(X.shape[1], bool)
    cols[keep] = False
    full = X @ coef
    if cols.any():
        c0, *_ = np.linalg.lstsq(X[:, cols], r, rcond=None)
        comp = full - X[:, cols] @ c0
    else:
        comp = full
    stat = float(np.sqrt(np.mean(comp**2)))
    left = r - full
    k = len(range(*keep.indices(X.shape[1])))
    rest = _structured_rms(float(np.mean(left * left)), sigma)
    return stat, _threshold(sigma, k, r.size, rest), n_effective(left), comp, rest


def _time_span(comp: np.ndarray, fs: float) -> list[float]:
    """[a, b] in s: the stretch of twentieths of the record where `comp` is largest (RMS above
    half of its largest twentieth's)."""
    nb = min(20, comp.size)
    edges = np.linspace(0, comp.size, nb + 1).astype(int)
    rms = np.array([float(np.sqrt(np.mean(comp[a:b] ** 2))) for a, b in zip(edges[:-1], edges[1:])])
    big = np.flatnonzero(rms >= 0.5 * rms.max()) if rms.max() > 0 else np.arange(nb)
    return [float(edges[big[0]] / fs), float(edges[big[-1] + 1] / fs)]


def _input_range(comp: np.ndarray, u: np.ndarray) -> list[float]:
    """[a, b]: the input values where `comp` is at least half its peak."""
    peak = float(np.max(np.abs(comp)))
    sel = np.abs(comp) >= 0.5 * peak if peak > 0 else np.ones(u.size, bool)
    return [float(u[sel].min()), float(u[sel].max())]


def _test_drift(r: np.ndarray, t: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    x = (t - t.mean()) / max(float(np.ptp(t)), 1e-300)
    X = np.stack([np.ones_like(x), x, x * x], axis=1)
    stat, thr, ne, comp, rest = _explained(r, X, slice(1, 3), sigma)
    nb = 40
    edges = np.linspace(0, r.size, nb + 1).astype(int)
    tb = np.array([t[a:b].mean() for a, b in zip(edges[:-1], edges[1:]) if b > a])
    rb = np.array([r[a:b].mean() for a, b in zip(edges[:-1], edges[1:]) if b > a])
    detail = {"n_eff": ne, "structure_left": rest, "where": {"time_span_s": _time_span(comp, fs)}}
    return ResidualTest("drift", stat, thr, stat > thr, "drift", detail, {"t": tb, "r": rb})


def _test_gain_drift(r: np.ndarray, t: np.ndarray, y_hat: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    """A gain that changes along the record (a thermal drift of the sensitivity): the residual
    follows the model output times a polynomial in time, beyond an offset drift and a fixed gain.
    No named effect models it."""
    x = (t - t.mean()) / max(float(np.ptp(t)), 1e-300)
    h = y_hat - y_hat.mean()
    X = np.stack([np.ones_like(x), x, x * x, h, x * h, x * x * h], axis=1)
    stat, thr, ne, comp, rest = _explained(r, X, slice(4, 6), sigma)
    detail = {"n_eff": ne, "structure_left": rest, "where": {"time_span_s": _time_span(comp, fs)}}
    return ResidualTest("gain_drift", stat, thr, stat > thr, None, detail)


def _holds(u: np.ndarray, fs: float) -> list[tuple[int, int, float]]:
    """Runs where the input stays put, with the size of the change that preceded each."""
    span = float(np.ptp(u))
    tol = 0.005 * span
    min_len = max(10, int(0.2 * fs))
    out = []
    i, n = 1, u.size
    while i < n:
        j = i
        while j + 1 < n and abs(u[j + 1] - u[i]) <= tol:
            j += 1
        if j - i + 1 >= min_len and i > 0:
            k = min(j - i + 1, i)
            delta = float(u[i] - u[i - k : i].mean())
            if abs(delta) > 0.02 * span:
                out.append((i, j + 1, delta))
        i = j + 1
    return out


def _test_creep(r: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    holds = _holds(u, fs)
    if not holds:
        where = {"time_span_s": [0.0, r.size / fs]}
        detail = {"holds": 0, "applicable": False, "where": where}
        return ResidualTest("creep", 0.0, _threshold(sigma, 1, r.size), False, "creep", detail)
    span = float(np.ptp(u))
    g_all, r_all, lt_all, sgn_all = [], [], [], []
    tau0 = 2.0 / fs
    for a, b, delta in holds:
        dt = np.arange(b - a) / fs
        lg = np.log1p(dt / tau0)
        g = (delta / span) * lg
        g_all.append(g - g.mean())
        r_all.append(r[a:b] - r[a:b].mean())
        lt_all.append(np.log10(dt + 1.0 / fs))
        sgn_all.append(np.full(b - a, np.sign(delta)))
    g, rr = np.concatenate(g_all), np.concatenate(r_all)
    beta = float(g @ rr / max(g @ g, 1e-300))
    stat = abs(beta) * float(np.sqrt(np.mean(g * g)))
    left = rr - beta * g
    thr = _threshold(sigma, 1, rr.size, _structured_rms(float(np.mean(left * left)), sigma))
    # the hold whose residual follows the creep law most (largest explained RMS)
    best = max(range(len(holds)), key=lambda i: abs(beta) * float(np.sqrt(np.mean(g_all[i] ** 2))))
    where = {"time_span_s": [holds[best][0] / fs, holds[best][1] / fs]}
    plot = {"log10_t": np.concatenate(lt_all), "r": rr * np.concatenate(sgn_all)}
    detail = {"holds": len(holds), "applicable": True, "where": where}
    return ResidualTest("creep", stat, thr, stat > thr, "creep", detail, plot)


def _test_rate(r: np.ndarray, y_hat: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    dy = np.gradient(y_hat) * fs
    du = np.gradient(u) * fs
    X = np.stack([np.ones_like(dy), dy], axis=1)
    stat, thr, ne, comp, rest = _explained(r, X, slice(1, 2), sigma)
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    # r ~ -tau dy/dt for a small lag tau before the hysteresis (or a delay of tau)
    tau = float(max(-coef[1], 0.0))
    sub = slice(None, None, max(1, r.size // 4000))
    detail = {"n_eff": ne, "structure_left": rest, "tau_hint_s": tau, "where": {"time_span_s": _time_span(comp, fs)}}
    return ResidualTest("rate", stat, thr, stat > thr, "rate_dependence", detail, {"du_dt": du[sub], "r": r[sub]})


def _test_frequency(r: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    """Residual RMS in windows against the dominant input frequency of each window."""
    n = r.size
    win = max(64, n // 40)
    fr, rm = [], []
    for a in range(0, n - win + 1, win):
        seg = u[a : a + win] - u[a : a + win].mean()
        if np.ptp(seg) < 0.05 * np.ptp(u):
            continue
        crossings = np.count_nonzero(np.diff(np.signbit(seg)))
        if crossings < 2:
            continue
        fr.append(crossings * fs / (2.0 * win))
        rm.append(float(np.sqrt(np.mean(r[a : a + win] ** 2))))
    if len(fr) < 4 or np.ptp(np.log(fr)) < math.log(3):
        where = {"frequency_hz": float(np.max(fr)) if fr else 0.0}
        return ResidualTest("frequency", 0.0, 1.0, False, None, {"applicable": False, "where": where})
    lf, lr = np.log10(fr), np.log10(np.maximum(rm, 1e-300))
    slope = float(np.polyfit(lf, lr, 1)[0])
    # a residual that grows with the excitation frequency (slope of log RMS per decade), and is
    # above the noise at the fastest windows: the loop widens with frequency
    top = float(np.max(rm))
    fires = slope > 0.3 and top > 2.0 * sigma
    where = {"frequency_hz": float(fr[int(np.argmax(rm))])}
    detail = {"applicable": True, "windows": len(fr), "where": where}
    return ResidualTest("frequency", slope, 0.3, fires, "rate_dependence", detail, {"f_hz": np.array(fr), "rms": np.array(rm)})


def _test_xcorr(r: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    n = r.size
    du = np.gradient(u)
    du = du - du.mean()
    rr = r - r.mean()
    L = int(min(n // 8, max(8, 10 * fs)))
    m = 1 << int(math.ceil(math.log2(2 * n)))
    c = np.fft.irfft(np.fft.rfft(rr, m) * np.conj(np.fft.rfft(du, m)), m)
    norm = float(np.linalg.norm(rr) * np.linalg.norm(du)) or 1e-300
    pos = c[: L + 1] / norm  # r[t] against du[t - k], k >= 0: the residual follows the input
    neg = c[::-1][:L] / norm
    k = int(np.argmax(np.abs(pos)))
    stat = float(abs(pos[k]))
    pk = find_peaks(np.abs(pos))
    pk = pk[np.argsort(np.abs(pos[pk]))[::-1]][:3]
    peaks = sorted({k, *(int(x) for x in pk)})
    # as an explained RMS: a correlation rho with the input rate explains rho * rms(r)
    ms = float(np.mean(rr * rr))
    rms = math.sqrt(ms)
    stat_rms = stat * rms
    left = _structured_rms(ms * (1.0 - stat * stat), sigma)
    thr = max(_threshold(sigma, 1, n, left), 4.0 / math.sqrt(n) * rms)
    lags = np.arange(-L, L + 1) / fs
    cc = np.concatenate([neg[::-1], pos])
    detail = {"rho_peak": stat, "lag_samples": k, "lag_s": k / fs, "max_lag": L, "peak_lags": peaks, "where": {"lag_s": k / fs}}
    return ResidualTest("cross_correlation", stat_rms, thr, stat_rms > thr, "dead_time", detail, {"lag_s": lags, "rho": cc})


def _test_resonance(r: np.ndarray, y_hat: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    """Where the model predicts output power, does the residual carry more (a mode)?

    The statistic is the largest ratio of residual to model power (Welch); the band around the
    peak must also hold structure (`RESONANCE_FLOOR` noise levels) and a share of all
    the structured residual comparable to what the other bands hold (`STRUCTURE_SHARE`): the
    base model's misfit at fast edges shows broadband, a mode in a band.
    """
    n = r.size
    nper = int(min(max(256, n // 8), 8192, n))
    f, pr = welch(r, fs, nper)
    _, ph = welch(y_hat - y_hat.mean(), fs, nper)
    df = float(f[1] - f[0])
    p_noise = 2.0 * sigma * sigma / fs
    ok = (ph > 10.0 * p_noise) & (f > 0)
    ratio = np.zeros_like(f)
    ratio[ok] = pr[ok] / ph[ok]
    excess = np.maximum(pr - p_noise, 0.0)
    total_structure = float(excess.sum() * df)
    stat, peaks = 0.0, []
    band_rms = 0.0
    if ok.any():
        idx = find_peaks(np.concatenate([[0.0], ratio, [0.0]]))
        idx = idx - 1
        idx = idx[np.argsort(ratio[idx])[::-1]]
        peaks = [float(f[i]) for i in idx[:3] if ratio[i] > 0]
        if idx.size:
            i0 = int(idx[0])
            stat = float(ratio[i0])
            # the band of the peak: a third of an octave either side (a mode of damping 0.08
            # spreads over about that)
            band = (f >= f[i0] / 1.26) & (f <= f[i0] * 1.26)
            band_rms = math.sqrt(float(excess[band].sum() * df))
    rest = math.sqrt(max(total_structure - band_rms * band_rms, 0.0))
    needed = max(RESONANCE_FLOOR * sigma, STRUCTURE_SHARE * rest)
    # both conditions in one statistic: the model misses more at that frequency than it predicts
    # there at all (ratio > 1), and the band holds structure worth modelling
    statistic = min(stat, band_rms / needed) if needed > 0 else stat
    detail = {
        "peaks_hz": peaks,
        "power_ratio": stat,
        "band_rms": band_rms,
        "band_rms_needed": needed,
        "structure_left": rest,
        "where": {"frequency_hz": peaks[0] if peaks else 0.0},
    }
    return ResidualTest(
        "resonance", statistic, 1.0, statistic > 1.0, "resonance", detail, {"f_hz": f, "psd_r": pr, "psd_model": ph}
    )


def _test_saturation(r: np.ndarray, y_hat: np.ndarray, u: np.ndarray, sigma: float) -> ResidualTest:
    c, h = 0.5 * (y_hat.max() + y_hat.min()), 0.5 * max(np.ptp(y_hat), 1e-300)
    x = (y_hat - c) / h
    X = np.stack([np.ones_like(x), x, x**2, x**3], axis=1)
    stat, thr, ne, comp, rest = _explained(r, X, slice(2, 4), sigma)
    sub = slice(None, None, max(1, r.size // 4000))
    detail = {"n_eff": ne, "structure_left": rest, "where": {"input_range": _input_range(comp, u)}}
    return ResidualTest("saturation", stat, thr, stat > thr, "saturation", detail, {"y_model": y_hat[sub], "r": r[sub]})


def _test_rate_map(r: np.ndarray, y_hat: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    """Residual against odd nonlinear terms of the model's rate: a slew-rate limit (or any static
    map of the rate) leaves an error that grows faster than the rate itself at the fast parts."""
    dy = np.gradient(y_hat) * fs
    x = dy / max(float(np.max(np.abs(dy))), 1e-300)
    X = np.stack([np.ones_like(x), x, x**3, x**5], axis=1)
    stat, thr, ne, comp, rest = _explained(r, X, slice(2, 4), sigma)
    sub = slice(None, None, max(1, r.size // 4000))
    detail = {"n_eff": ne, "structure_left": rest, "where": {"time_span_s": _time_span(comp, fs)}}
    return ResidualTest("rate_map", stat, thr, stat > thr, None, detail, {"dy_dt": dy[sub], "r": r[sub]})


def _local_floor(p: np.ndarray, half: int) -> np.ndarray:
    """Running median of `p` over +-half bins (the background a line stands out of)."""
    return running_median(p, 2 * half + 1)


_MAX_HARMONIC = 10


def _test_lines(r: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    """Narrow-band lines in the residual that neither the input nor its harmonics carry.

    Hann periodograms of residual and input over the fit part; a residual bin is a line when it
    stands out of the running median around it by more than the largest of that many exponential
    bins would by chance (one chance in 10^4 per record), when its amplitude (least squares at
    the peak) is worth modelling, when it persists (20 cycles at least, the same amplitude in both
    halves of the fit part), and when the input has no line at that frequency or at an integer
    fraction of it up to the tenth (a periodic input leaves its harmonics in the misfit).
    """
    n = r.size
    w = np.hanning(n)
    pr = np.abs(np.fft.rfft((r - r.mean()) * w)) ** 2
    pu = np.abs(np.fft.rfft((u - u.mean()) * w)) ** 2
    f = np.fft.rfftfreq(n, 1.0 / fs)
    half = max(8, min(200, n // 200))
    floor_r = _local_floor(pr, half) / math.log(2.0)  # median -> mean of an exponential bin
    floor_u = _local_floor(pu, half) / math.log(2.0)
    z = pr / np.maximum(floor_r, 1e-300)
    zu = pu / np.maximum(floor_u, 1e-300)
    nb = pr.size
    z_needed = math.log(nb) + math.log(1e4)
    above = np.flatnonzero((z > z_needed) & (f > 0))
    # local maxima only
    cand = [int(i) for i in above if z[i] >= z[max(i - 1, 0)] and z[i] >= z[min(i + 1, nb - 1)]]
    u_lines = np.flatnonzero((zu > z_needed) & (f >= 20.0 / (n / fs)))
    lines: list[tuple[float, float]] = []
    t = np.arange(n) / fs
    t_fit = n / fs
    tol = 2  # bins; Hann's main lobe
    for i in sorted(cand, key=lambda i: -z[i])[:20]:
        # the input's line or one of its first harmonics (the bin of the input's line is known
        # to half a bin, so the k-th harmonic to k/2 bins)
        if any(1 <= round(i / j) <= _MAX_HARMONIC and abs(i - round(i / j) * j) <= tol + 0.5 * round(i / j) for j in u_lines):
            continue
        # amplitude at the refined frequency (parabolic interpolation of the log peak)
        a, b, c = (math.log(max(pr[max(i + d, 0) if i + d < nb else nb - 1], 1e-300)) for d in (-1, 0, 1))
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den < 0 else 0.0
        fi = (i + max(-0.5, min(0.5, shift))) * fs / n
        if fi < 20.0 / t_fit:
            continue  # fewer than 20 cycles: no line, a slow misfit
        X = np.stack([np.cos(2 * np.pi * fi * t), np.sin(2 * np.pi * fi * t)], axis=1)
        rc = r - r.mean()
        coef, *_ = np.linalg.lstsq(X, rc, rcond=None)
        rms = float(np.hypot(coef[0], coef[1]) / math.sqrt(2.0))
        # a line persists: the same amplitude (within 2x) in both halves of the fit part; a misfit
        # that only resembles a line follows the excitation, which changes along the record
        halves = []
        for part in (slice(0, n // 2), slice(n // 2, n)):
            ch, *_ = np.linalg.lstsq(X[part], rc[part], rcond=None)
            halves.append(float(np.hypot(ch[0], ch[1]) / math.sqrt(2.0)))
        if min(halves) < 0.5 * max(halves):
            continue
        lines.append((fi, rms))
    lines.sort(key=lambda x: -x[1])
    stat = lines[0][1] if lines else 0.0
    thr = _threshold(sigma, 2, n)
    strong = [round(fl, 6) for fl, a in lines if a > thr][:5]
    detail = {
        "lines_hz": strong,
        "lines_rms": [float(a) for fl, a in lines if a > thr][:5],
        "where": {"frequency_hz": strong if strong else ([lines[0][0]] if lines else [])},
    }
    return ResidualTest("lines", stat, thr, stat > thr, None, detail, {"f_hz": f, "psd_r": pr, "psd_u": pu})


def _test_whiteness(r: np.ndarray, fs: float, lags: int = 20) -> ResidualTest:
    rr = r - r.mean()
    n = rr.size
    den = float(rr @ rr) or 1e-300
    rho = np.array([float(rr[k:] @ rr[:-k]) / den for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    thr = chi2_ppf(0.99, lags)
    k = int(np.argmax(np.abs(rho))) + 1
    # report-only: the base model's structured misfit makes the residual coloured on most
    # effect-free records (fired on 238 of 297), and it names no effect
    detail = {"lags": lags, "report_only": True, "where": {"lag_s": k / fs}}
    return ResidualTest("whiteness", q, thr, q > thr, None, detail, {"lag": np.arange(1, lags + 1), "rho": rho})


def diagnose(u: np.ndarray, y: np.ndarray, y_hat: np.ndarray, fs: float, n_fit: int) -> tuple[float, tuple[ResidualTest, ...]]:
    """Noise level and every residual test on the fit part ``[0, n_fit)``."""
    uf, yf, hf = u[:n_fit], y[:n_fit], y_hat[:n_fit]
    r = yf - hf
    t = np.arange(n_fit) / fs
    sigma = noise_std(r)
    tests = (
        _test_drift(r, t, fs, sigma),
        _test_gain_drift(r, t, hf, fs, sigma),
        _test_creep(r, uf, fs, sigma),
        _test_rate(r, hf, uf, fs, sigma),
        _test_frequency(r, uf, fs, sigma),
        _test_xcorr(r, uf, fs, sigma),
        _test_resonance(r, hf, fs, sigma),
        _test_saturation(r, hf, uf, sigma),
        _test_rate_map(r, hf, uf, fs, sigma),
        _test_lines(r, uf, fs, sigma),
        _test_whiteness(r, fs),
    )
    return sigma, tests
