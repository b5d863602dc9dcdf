"""Throughput of identify.first_harmonic against a plain lstsq on the same model, same run.

Usage: python benches/bench_identify.py
Prints samples/s of both and their ratio; the answers are compared too (they must agree).
"""

from __future__ import annotations

import time

import numpy as np

from phaserkit import identify


def baseline(u, y, fs, f0, harmonics=30, trend=1):
    """The obvious way: the full n x p design matrix and numpy.linalg.lstsq."""
    n = u.shape[0]
    th = 2 * np.pi * f0 * np.arange(n) / fs
    cols = []
    for k in range(1, harmonics + 2):
        cols += [np.cos(k * th), np.sin(k * th)]
    cols += list(np.polynomial.legendre.legvander(np.linspace(-1, 1, n), trend).T)
    X = np.column_stack(cols)
    c = np.linalg.lstsq(X, np.column_stack([u, y]), rcond=None)[0]
    return np.angle(complex(c[0, 1], -c[1, 1]) / complex(c[0, 0], -c[1, 0]))


def timeit(fn, reps):
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn()
    return (time.perf_counter() - t0) / reps, out


def main() -> None:
    rng = np.random.default_rng(0)
    print(f"{'samples':>9} {'phaserkit (Ms/s)':>17} {'lstsq (Ms/s)':>13} {'ratio':>6} {'|dphase| deg':>13}")
    for n in (2_000, 20_000, 200_000):
        fs, f0 = 1000.0, 3.7
        t = np.arange(n) / fs
        u = np.sin(2 * np.pi * f0 * t)
        y = 0.7 * np.sin(2 * np.pi * f0 * t - 0.5) + 0.2 * np.sin(6 * np.pi * f0 * t) + 0.01 * rng.standard_normal(n) + 0.1 * t
        reps = max(1, 200_000 // n)
        t_pk, fh = timeit(lambda: identify.first_harmonic(u, y, fs, f0), reps)
        t_bl, ph = timeit(lambda: baseline(u, y, fs, f0), reps)
        print(f"{n:>9} {n / t_pk / 1e6:>17.2f} {n / t_bl / 1e6:>13.2f} {t_bl / t_pk:>6.1f} {abs(np.degrees(fh.phase - ph)):>13.2e}")


if __name__ == "__main__":
    main()
