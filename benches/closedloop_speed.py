"""Throughput of the closed-loop simulations, against baselines run in the same process.

    python benches/closedloop_speed.py

Prints samples per second of: the tandem connection (vectorised: one block call per object),
the feedback loop (one-sample calls), and a naive feedback loop that allocates a fresh
one-element array per call (the baseline), with the ratios between them.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from phaserkit import closedloop as cl
from phaserkit import design, plants


def rate(fn, n: int, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return n / best


def main() -> None:
    p = plants.piezo()
    fs = p.fs
    ph = design.lead_phaser(2.0, (0.05, 5.0)).stream(fs)
    r = cl.sine(1.5, 1.0, fs, periods=10)
    n = r.size
    ctl = cl.Controller(phaser=ph, gain=0.9, u_limits=p.input_range, placement="outside",
                        loop_filter=cl.pi_filter(fs, None, 2.0))

    def naive() -> None:
        pl, f = copy.deepcopy(p), copy.deepcopy(ph)
        pl.reset()
        f.reset()
        y_prev = 0.0
        for ri in r:
            u = f.process(np.array([ri]))[0] + 0.9 * (ri - y_prev)
            y_prev = pl.process(np.array([u]))[0]

    tandem = rate(lambda: cl.tandem(p, ph, r), n)
    loop = rate(lambda: cl.simulate(p, ctl, r), n)
    base = rate(naive, n, repeat=1)
    print(f"samples: {n}")
    print(f"tandem (vectorised)       {tandem:12.0f} samples/s")
    print(f"feedback (one-sample)     {loop:12.0f} samples/s   {loop / base:5.2f}x the naive loop")
    print(f"naive feedback (baseline) {base:12.0f} samples/s")
    print(f"tandem / feedback         {tandem / loop:12.1f}x")


if __name__ == "__main__":
    main()
