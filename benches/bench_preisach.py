"""Throughput of phaserkit.Preisach next to its baselines, in one run (printed side by side).

    python benches/bench_preisach.py [--samples 2000000] [--n 100] [--repeat 5]

Baselines: scipy.signal.sosfilt with two biquads on the same samples, and a NumPy relay grid
(one relay per cell of the same N x N density, relay by relay: timed on fewer samples and
scaled). Timings are the best of `repeat` runs of thread CPU time (`time.thread_time`), which is
steadier than wall time on a shared machine, with the baseline and the Preisach runs taking turns
(so both see the same load); wall-time ratios are printed as well.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal

from phaserkit import Preisach


def best(f, repeat):
    cpu, wall = np.inf, np.inf
    for _ in range(repeat):
        t0, w0 = time.thread_time(), time.perf_counter()
        f()
        cpu = min(cpu, time.thread_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
    return cpu, wall


def relay_grid_time(alpha, beta, w, u):
    r = -np.ones(alpha.shape)
    t0 = time.thread_time()
    for x in u:
        up = x >= alpha
        r[up] = 1.0
        r[(x <= beta) & ~up] = -1.0
        _ = w @ r
    return time.thread_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2_000_000)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--grid-samples", type=int, default=2000)
    args = ap.parse_args()
    T, n = args.samples, args.n
    rng = np.random.default_rng(0)
    p = Preisach.gaussian(-1.0, 1.0, n=n)
    t = np.arange(T)
    sine = 0.9 * np.sin(2 * np.pi * t / 20000.0)  # 100 periods of 20000 samples
    noise = rng.uniform(-1.0, 1.0, T)
    sos = signal.butter(4, 0.05, output="sos")  # two biquads
    assert sos.shape == (2, 6)
    out = np.empty(T)

    # The baseline and the two inputs take turns, repeat after repeat, so that each ratio compares
    # runs made in the same minutes of a shared machine (the best of each is kept).
    jobs = {
        "sosfilt": lambda: signal.sosfilt(sos, sine),
        "slow sine": lambda: p.process(sine, out=out),
        "white noise": lambda: p.process(noise, out=out),
    }
    times = {name: (np.inf, np.inf) for name in jobs}
    for _ in range(args.repeat):
        for name, f in jobs.items():
            c, w = best(f, 1)
            times[name] = (min(times[name][0], c), min(times[name][1], w))
    c_sos, w_sos = times["sosfilt"]
    rows = []
    for name in ("slow sine", "white noise"):
        c, w = times[name]
        rows.append((name, T / c, c_sos / c, w_sos / w))
    # NumPy relay grid: one relay per cell centre with the cell's mass
    h = 2.0 / n
    i, j = np.tril_indices(n)
    W = np.asarray(p._spec["weights"]) if p._spec else None
    alpha, beta, wt = -1.0 + h * (i + 0.5), -1.0 + h * (j + 0.5), W[i, j]
    m = args.grid_samples
    c_grid = relay_grid_time(alpha, beta, wt, noise[:m]) / m  # per sample
    grid_noise = c_grid * rows[1][1]  # grid seconds per sample x Preisach samples per second
    grid_sine = c_grid * rows[0][1]

    # per-call overhead of a one-sample call
    x1 = np.array([0.3])
    q = Preisach.gaussian(-1.0, 1.0, n=n)
    calls = 100_000

    def one_calls():
        for k in range(calls):
            q.process(x1)

    def one_steps():
        for k in range(calls):
            q.step(0.3)

    c1, _ = best(one_calls, 3)
    c2, _ = best(one_steps, 3)

    print(f"Preisach {n}x{n} density, {T} samples (thread CPU time, best of {args.repeat})")
    print(f"  scipy.signal.sosfilt, 2 biquads : {T / c_sos / 1e6:8.1f} Msamples/s   (baseline)")
    for name, rate, rc, rw in rows:
        print(f"  Preisach.process, {name:<11s}: {rate / 1e6:8.1f} Msamples/s   x{rc:5.2f} sosfilt (wall x{rw:5.2f})")
    print(
        f"  NumPy relay grid ({n * (n + 1) // 2} relays)  : {1 / c_grid / 1e6:8.4f} Msamples/s   "
        f"Preisach is x{grid_sine:,.0f} faster (sine), x{grid_noise:,.0f} (noise)"
    )
    print(f"  one-sample process(ndarray) call : {c1 / calls * 1e6:8.3f} us per call")
    print(f"  one-sample step(float) call      : {c2 / calls * 1e6:8.3f} us per call")


if __name__ == "__main__":
    main()
