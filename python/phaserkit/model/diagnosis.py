"""Residual tests of `phaserkit.model`: which effect does the residual point to?

Every test returns a statistic and a threshold in the same unit. Thresholds are tied to the noise
level sigma, estimated from the first differences of the residual (robust MAD; the smooth model
error barely shows in differences at the sampling rate, the white measurement noise does), and to
the number of samples, so that pure noise of that level stays below them. Only the fit part of the
record enters the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

__all__ = ["ResidualTest", "noise_std", "n_effective", "diagnose"]


@dataclass(frozen=True)
class ResidualTest:
    """One residual test.

    Attributes
    ----------
    name : str
        Test name (``drift``, ``creep``, ``rate``, ``frequency``, ``cross_correlation``,
        ``resonance``, ``saturation``, ``whiteness``).
    statistic, threshold : float
        The test fires when ``statistic > threshold``.
    significant : bool
    candidate : str or None
        The effect the test points to when it fires (None for report-only tests).
    detail : dict
        Extra scalars (lag of a peak, peak frequencies, ...), JSON-safe.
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


def noise_std(r: np.ndarray) -> float:
    """Robust white-noise level of `r` from its first differences."""
    d = np.diff(r)
    mad = float(np.median(np.abs(d - np.median(d))))
    s = 1.4826 * mad / math.sqrt(2.0)
    if s <= 0:  # quantised or noise-free data: fall back on the RMS of the differences
        s = float(np.sqrt(np.mean(d * d)) / math.sqrt(2.0))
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


def _explained(r: np.ndarray, X: np.ndarray, keep: slice, sigma: float) -> tuple[float, float, float]:
    """(RMS explained by X[:, keep], threshold, effective samples).

    See `_threshold`; N_eff of what the regression leaves is reported, not used: the base model
    bends to mimic a missing effect and leaves coloured misfit, which would hide the effect.
    """
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    stat = float(np.sqrt(np.mean((X[:, keep] @ coef[keep]) ** 2)))
    left = r - X @ coef
    k = len(range(*keep.indices(X.shape[1])))
    return stat, _threshold(sigma, k, r.size), n_effective(left)


def _threshold(sigma: float, k: int, n: int) -> float:
    """Explained RMS a test needs to fire, tied to the white-noise level sigma.

    White noise explains about sigma*sqrt(k/n) along k regressors: 5x that, and at least a fifth
    of the noise level (smaller structure is not worth a model component). Tests that fire on
    model misfit rather than on an effect are caught afterwards: the effect must also lower the
    inner-validation and held-out errors.
    """
    return sigma * max(0.2, 5.0 * math.sqrt(k / max(n, 1)))


def _test_drift(r: np.ndarray, t: np.ndarray, sigma: float) -> ResidualTest:
    x = (t - t.mean()) / max(float(np.ptp(t)), 1e-300)
    X = np.stack([np.ones_like(x), x, x * x], axis=1)
    stat, thr, ne = _explained(r, X, slice(1, 3), sigma)
    nb = 40
    edges = np.linspace(0, r.size, nb + 1).astype(int)
    tb = np.array([t[a:b].mean() for a, b in zip(edges[:-1], edges[1:]) if b > a])
    rb = np.array([r[a:b].mean() for a, b in zip(edges[:-1], edges[1:]) if b > a])
    return ResidualTest("drift", stat, thr, stat > thr, "drift", {"n_eff": ne}, {"t": tb, "r": rb})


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
        return ResidualTest("creep", 0.0, _threshold(sigma, 1, r.size), False, "creep", {"holds": 0, "applicable": False})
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
    thr = _threshold(sigma, 1, rr.size)
    plot = {"log10_t": np.concatenate(lt_all), "r": rr * np.concatenate(sgn_all)}
    return ResidualTest("creep", stat, thr, stat > thr, "creep", {"holds": len(holds), "applicable": True}, plot)


def _test_rate(r: np.ndarray, y_hat: np.ndarray, u: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    dy = np.gradient(y_hat) * fs
    du = np.gradient(u) * fs
    X = np.stack([np.ones_like(dy), dy], axis=1)
    stat, thr, ne = _explained(r, X, slice(1, 2), sigma)
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    # r ~ -tau dy/dt for a small lag tau before the hysteresis (or a delay of tau)
    tau = float(max(-coef[1], 0.0))
    sub = slice(None, None, max(1, r.size // 4000))
    return ResidualTest(
        "rate", stat, thr, stat > thr, "rate_dependence", {"n_eff": ne, "tau_hint_s": tau}, {"du_dt": du[sub], "r": r[sub]}
    )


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
        return ResidualTest("frequency", 0.0, 1.0, False, None, {"applicable": False})
    lf, lr = np.log10(fr), np.log10(np.maximum(rm, 1e-300))
    slope = float(np.polyfit(lf, lr, 1)[0])
    # a residual that grows with the excitation frequency (slope of log RMS per decade), and is
    # above the noise at the fastest windows: the loop widens with frequency
    top = float(np.max(rm))
    fires = slope > 0.3 and top > 2.0 * sigma
    return ResidualTest(
        "frequency", slope, 0.3, fires, "rate_dependence", {"applicable": True, "windows": len(fr)}, {"f_hz": np.array(fr), "rms": np.array(rm)}
    )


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
    neg = c[::-1][: L] / norm
    k = int(np.argmax(np.abs(pos)))
    stat = float(abs(pos[k]))
    from scipy.signal import find_peaks

    pk, _ = find_peaks(np.abs(pos))
    pk = pk[np.argsort(np.abs(pos[pk]))[::-1]][:3]
    peaks = sorted({k, *(int(x) for x in pk)})
    # as an explained RMS: a correlation rho with the input rate explains rho * rms(r)
    rms = float(np.sqrt(np.mean(rr * rr)))
    stat_rms = stat * rms
    thr = max(_threshold(sigma, 1, n), 4.0 / math.sqrt(n) * rms)
    lags = np.arange(-L, L + 1) / fs
    cc = np.concatenate([neg[::-1], pos])
    return ResidualTest(
        "cross_correlation",
        stat_rms,
        thr,
        stat_rms > thr,
        "dead_time",
        {"rho_peak": stat, "lag_samples": k, "lag_s": k / fs, "max_lag": L, "peak_lags": peaks},
        {"lag_s": lags, "rho": cc},
    )


def _test_resonance(r: np.ndarray, y_hat: np.ndarray, fs: float, sigma: float) -> ResidualTest:
    from scipy.signal import welch

    n = r.size
    nper = int(min(max(256, n // 8), 8192, n))
    f, pr = welch(r, fs=fs, nperseg=nper)
    _, ph = welch(y_hat - y_hat.mean(), fs=fs, nperseg=nper)
    p_noise = 2.0 * sigma * sigma / fs
    ok = (ph > 10.0 * p_noise) & (f > 0)
    ratio = np.zeros_like(f)
    ratio[ok] = pr[ok] / ph[ok]
    stat = float(ratio.max()) if ok.any() else 0.0
    peaks = []
    if ok.any():
        from scipy.signal import find_peaks

        idx, _ = find_peaks(ratio)
        idx = idx[np.argsort(ratio[idx])[::-1]]
        peaks = [float(f[i]) for i in idx[:3] if ratio[i] > 0]
    thr = 1.0  # the model misses more at that frequency than it predicts there at all
    return ResidualTest(
        "resonance", stat, thr, stat > thr, "resonance", {"peaks_hz": peaks}, {"f_hz": f, "psd_r": pr, "psd_model": ph}
    )


def _test_saturation(r: np.ndarray, y_hat: np.ndarray, sigma: float) -> ResidualTest:
    c, h = 0.5 * (y_hat.max() + y_hat.min()), 0.5 * max(np.ptp(y_hat), 1e-300)
    x = (y_hat - c) / h
    X = np.stack([np.ones_like(x), x, x**2, x**3], axis=1)
    stat, thr, ne = _explained(r, X, slice(2, 4), sigma)
    sub = slice(None, None, max(1, r.size // 4000))
    return ResidualTest("saturation", stat, thr, stat > thr, "saturation", {"n_eff": ne}, {"y_model": y_hat[sub], "r": r[sub]})


def _test_whiteness(r: np.ndarray, lags: int = 20) -> ResidualTest:
    from scipy.stats import chi2

    rr = r - r.mean()
    n = rr.size
    den = float(rr @ rr) or 1e-300
    rho = np.array([float(rr[k:] @ rr[:-k]) / den for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    thr = float(chi2.ppf(0.99, lags))
    return ResidualTest("whiteness", q, thr, q > thr, None, {"lags": lags}, {"lag": np.arange(1, lags + 1), "rho": rho})


def diagnose(u: np.ndarray, y: np.ndarray, y_hat: np.ndarray, fs: float, n_fit: int) -> tuple[float, tuple[ResidualTest, ...]]:
    """Noise level and every residual test on the fit part ``[0, n_fit)``."""
    uf, yf, hf = u[:n_fit], y[:n_fit], y_hat[:n_fit]
    r = yf - hf
    t = np.arange(n_fit) / fs
    sigma = noise_std(r)
    tests = (
        _test_drift(r, t, sigma),
        _test_creep(r, uf, fs, sigma),
        _test_rate(r, hf, uf, fs, sigma),
        _test_frequency(r, uf, fs, sigma),
        _test_xcorr(r, uf, fs, sigma),
        _test_resonance(r, hf, fs, sigma),
        _test_saturation(r, hf, sigma),
        _test_whiteness(r),
    )
    return sigma, tests
