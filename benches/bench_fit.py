"""How `phaserkit.model.fit` (what `phaserkit fit` runs) grows with the record's length.

Usage: python benches/bench_fit.py [--sizes 25000,50000,100000,200000] [--fs 1000]

Each record is the same kind of plant at the same sample rate, made longer: a relay Preisach
operator with a reversible part, a creep, a mains-hum line and white noise, excited by sines at
several amplitudes and frequencies and by steps with holds. The fit runs in this process on one
core (BLAS limited to one thread, as `fit` does itself). Printed: the process CPU time, seconds
per 10^4 samples, what was found, and the growth exponent (the slope of log time against log
samples: 1 is linear). Nothing is asserted: the figures are for the README and the issue.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from phaserkit import Preisach, model  # noqa: E402


def record(n: int, fs: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """`n` samples of the plant described above."""
    rng = np.random.default_rng(seed)
    parts: list[np.ndarray] = []
    total = 0
    while total < n:
        for f in (0.5, 2.0, 8.0, 20.0):
            amp = rng.uniform(0.3, 1.0)
            tt = np.arange(int(3 * fs / f if f < 2 else 2 * fs)) / fs
            parts.append(amp * np.sin(2 * np.pi * f * tt))
        parts.append(np.full(int(1.5 * fs), rng.uniform(-1, 1)))
        total = sum(p.size for p in parts)
    u = np.concatenate(parts)[:n]
    a, b = rng.uniform(-1, 1, 2000), rng.uniform(-1, 1, 2000)
    op = Preisach.from_relays(np.maximum(a, b), np.minimum(a, b), np.full(2000, 1 / 2000))
    y = op.process(u) + 0.3 * u
    t = np.arange(n) / fs
    # creep: a slow relaxation after every change of the input
    k = math.exp(-1.0 / (2.0 * fs))
    from scipy.signal import lfilter

    y = y + 0.08 * (lfilter([1 - k], [1, -k], u, zi=[k * u[0]])[0] - u)
    span = float(np.ptp(y))
    y = y + 0.02 * span * np.sin(2 * np.pi * 50.0 * t + 0.3)
    return u, y + 0.004 * span * rng.standard_normal(n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="25000,50000,100000,200000")
    ap.add_argument("--fs", type=float, default=1000.0)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'samples':>8} {'CPU s':>8} {'s per 1e4':>10} {'effects':>20} {'generic':>40} verdict")
    secs = []
    for n in sizes:
        u, y = record(n, args.fs)
        t0 = time.process_time()
        res = model.fit(u, y, args.fs)
        dt = time.process_time() - t0
        secs.append(dt)
        gen = ",".join(c.name for c in res.components) or "-"
        print(f"{n:>8} {dt:>8.2f} {dt / n * 1e4:>10.3f} {','.join(res.effect_names) or '-':>20} {gen:>40} {res.verdict}")
    if len(sizes) > 1:
        slope = float(np.polyfit(np.log(sizes), np.log(secs), 1)[0])
        print(f"growth exponent (log time against log samples): {slope:.2f}")


if __name__ == "__main__":
    main()
