"""The few scipy routines the residual tests use, in numpy: the same numbers, no scipy import.

`phaserkit.model.fit` compares test statistics with thresholds and candidates with each other,
so a stand-in that rounded differently could turn a near tie the other way: each function here
repeats scipy's arithmetic operation for operation (tests/model/test_spectra.py checks that the
results are bitwise scipy's). What they buy: the fit's process never imports scipy.signal,
scipy.stats or scipy.ndimage (scipy.signal alone is ~70 MB resident; the piezo fit's peak was
half imports).

- `welch`: ``scipy.signal.welch(x, fs=fs, nperseg=nperseg)`` with its defaults (periodic Hann
  window, half overlap, constant detrend, one-sided density, mean of the segments).
- `find_peaks`: the indices of ``scipy.signal.find_peaks(x)`` without conditions (local maxima,
  a flat top by its middle sample).
- `running_median`: ``scipy.ndimage.median_filter(x, size, mode="nearest")`` for 1-D `x`, odd `size`.
- `chi2_ppf`: ``scipy.stats.chi2.ppf(q, df)`` (a table of the values the tests use; scipy otherwise).
"""

from __future__ import annotations

import numpy as np

__all__ = ["welch", "find_peaks", "running_median", "chi2_ppf"]


def _hann_periodic(m: int) -> np.ndarray:
    """scipy's ``get_window("hann_periodic", m)``: the symmetric cosine sum on m + 1 points
    (0.5 + 0.5 cos, from -pi to pi), the last point dropped."""
    if m == 1:
        return np.ones(1)
    fac = np.linspace(-np.pi, np.pi, m + 1)
    w = np.zeros(m + 1)
    w += 0.5 * np.cos(0 * fac)
    w += 0.5 * np.cos(1 * fac)
    return w[:-1]


def welch(x: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.welch(x, fs=fs, nperseg=nperseg)`` for a real 1-D `x` with at least
    `nperseg` samples: (frequencies, power spectral density)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if x.ndim != 1 or not 1 <= nperseg <= n:
        raise ValueError(f"x, nperseg: expected a 1-D x of at least nperseg samples, got shape {x.shape} and {nperseg}")
    noverlap = nperseg // 2
    hop = nperseg - noverlap
    win = _hann_periodic(nperseg)
    # scipy's ShortTimeFFT scaled to a density: the window times 1 / sqrt(sum(w^2) / T), the
    # sum a Python sum over the samples in order
    step = 1 / fs
    win = win * (1 / np.sqrt(sum(win.real**2 + win.imag**2) / step))
    segments = (n - noverlap) // hop
    span = segments * hop
    end = span + nperseg
    x1 = np.pad(x[: min(end, n)], [(0, max(end - n, 0))], mode="constant", constant_values=(0, 0))
    f_pts = nperseg // 2 + 1
    S = np.zeros((f_pts, segments), dtype=complex)
    for p, k in enumerate(range(0, span, hop)):
        seg = x1[k : k + nperseg]
        seg = seg - np.mean(seg, -1, keepdims=True)
        S[..., :, p] = np.fft.rfft(seg * win.conj(), n=nperseg, axis=-1)
    P = S.real**2 + S.imag**2
    P = np.moveaxis(P, 0, -1)
    P[..., 1 : -1 if nperseg % 2 == 0 else None] *= 2
    P = np.moveaxis(P, -1, 0)
    P = P.mean(axis=-1) if P.shape[-1] > 1 else np.reshape(P, P.shape[:-1])
    P = P.astype(np.result_type(x, np.complex64))
    return np.fft.rfftfreq(nperseg, step), P.real


def find_peaks(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of 1-D `x` (``scipy.signal.find_peaks(x)[0]``): a sample, or
    a run of equal samples (its middle one, rounded down), with a smaller neighbour on each side;
    never the first or last sample."""
    x = np.asarray(x, dtype=float)
    if x.size < 3:
        return np.zeros(0, dtype=np.intp)
    # runs of equal values: scipy walks the plateau to the next unequal sample
    starts = np.concatenate([[0], np.flatnonzero(x[1:] != x[:-1]) + 1])
    ends = np.concatenate([starts[1:], [x.size]]) - 1
    v = x[starts]
    peak = np.zeros(starts.size, dtype=bool)
    if starts.size >= 3:
        peak[1:-1] = (v[:-2] < v[1:-1]) & (v[2:] < v[1:-1])
    return np.asarray((starts[peak] + ends[peak]) // 2, dtype=np.intp)


def running_median(x: np.ndarray, size: int) -> np.ndarray:
    """``scipy.ndimage.median_filter(x, size=size, mode="nearest")`` for a finite 1-D `x` and an
    odd `size`: the median of an odd count is one of the samples, so it is the same number (a
    -0.0 against a +0.0 excepted, which compare equal; the periodograms it runs on hold neither
    sign of zero but +0)."""
    from .. import _native

    x = np.ascontiguousarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"x: expected a 1-D array, got shape {x.shape}")
    if size < 1 or size % 2 == 0:
        raise ValueError(f"size: expected an odd positive integer, got {size}")
    if not np.isfinite(x).all():  # pragma: no cover - a periodogram of a finite record is finite
        from scipy.ndimage import median_filter

        return np.asarray(median_filter(x, size=size, mode="nearest"))
    # natively: a sorted window slid along x (`_native.running_median`); `_running_median_numpy`
    # selects the same samples by partitions
    return np.asarray(_native.running_median(x, int(size)))


def _running_median_numpy(x: np.ndarray, size: int) -> np.ndarray:
    """`running_median` in numpy (the reference the tests hold the native one to)."""
    x = np.asarray(x, dtype=float)
    half = size // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])]) if x.size else x
    out = np.empty_like(x)
    windows = np.lib.stride_tricks.sliding_window_view(padded, size)
    block = max(1, (1 << 18) // size)  # windows per partition: ~2 MB of temporaries
    for i in range(0, x.size, block):
        w = np.array(windows[i : i + block])
        w.partition(half, axis=1)
        out[i : i + block] = w[:, half]
    return out


# scipy.stats.chi2.ppf(q, df) for the (q, df) the residual tests ask for (checked by the tests)
_CHI2_PPF = {(0.99, 20): 37.56623478662507}


def chi2_ppf(q: float, df: int) -> float:
    """``scipy.stats.chi2.ppf(q, df)``: from a table for the tests' own (q, df), else scipy."""
    key = (float(q), int(df))
    if key in _CHI2_PPF:
        return _CHI2_PPF[key]
    from scipy.stats import chi2

    return float(chi2.ppf(q, df))
