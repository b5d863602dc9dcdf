"""Cost of the Preisach inverse next to the forward operator, in one run (printed side by side).

    python benches/bench_inverse.py [--samples 1000000] [--n 100 [50 200 ...]] [--repeat 5]

The same 100 x 100 Gaussian density as bench_preisach.py (`--n` takes several grid sizes, one
table each, so that the ratio is seen to hold beyond one size). Two targets spanning 90 % of the
output range: a slow sine (period 20000 samples) and band-limited noise (white noise through a
4th-order Butterworth low-pass at 0.02 of the sample rate); and, the hardest case, white noise
(a reversal and a long move nearly every sample). The inverse turns each target into
inputs u; the forward operator is timed on those same inputs (the same trajectory through the
memory), so the ratio is the cost of inverting a sample over the cost of evaluating it. The same
three targets then go to the discrete counterpart of the density: one relay per cell at its
centre, with the cell's mass (5050 relays; an inverse that returns thresholds). Timings
are the best of `repeat` runs of thread CPU time (`time.thread_time`, steadier than wall time on a
shared machine), the forward and inverse runs taking turns so both see the same load; each run
starts from the same memory (a copy). The exactness of the run is printed too: the largest
|P(u) - y| over the output span.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal

from phaserkit import Preisach
from phaserkit.preisach import gaussian_weights


def relays_of(n: int) -> Preisach:
    """One relay per cell of `Preisach.gaussian(-1, 1, n)`'s density, at the cell's centre."""
    w, _ = gaussian_weights(-1.0, 1.0, n)
    i, j = np.tril_indices(n)
    h = 2.0 / n
    return Preisach.from_relays(-1.0 + h * (i + 0.5), -1.0 + h * (j + 0.5), w[i, j])


def cpu(f) -> float:
    t0 = time.thread_time()
    f()
    return time.thread_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--n", type=int, nargs="+", default=[100])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for n in args.n:
        run(n, args.samples, args.repeat)


def run(n: int, T: int, repeat: int) -> None:
    p = Preisach.gaussian(-1.0, 1.0, n=n)
    w = p.total_weight
    t = np.arange(T)
    rng = np.random.default_rng(0)
    noise = signal.sosfilt(signal.butter(4, 0.04, output="sos"), rng.normal(size=T))
    targets = {
        "slow sine": 0.9 * w * np.sin(2 * np.pi * t / 20000.0),
        "band-limited noise": 0.9 * w * noise / np.max(np.abs(noise)),
        # beyond the two: a jump across the range nearly every sample
        "white noise": rng.uniform(-0.9 * w, 0.9 * w, T),
    }
    print(f"Preisach {n}x{n} density and its {n * (n + 1) // 2} relays, {T} samples (thread CPU time, best of {repeat})")
    print(f"  {'target':<28s} {'forward ns/sample':>18s} {'inverse ns/sample':>18s} {'ratio':>7s} {'max |P(u)-y|/span':>18s}")
    relays = relays_of(n)
    cases = [(name, p, y) for name, y in targets.items()]
    cases += [(f"relays: {name}", relays, y * relays.total_weight / w) for name, y in targets.items()]
    for name, op, y in cases:
        u = op.copy().inverse().process(y)
        out = np.empty(T)
        best_f, best_i = np.inf, np.inf
        for _ in range(repeat):
            fwd = op.copy()
            best_f = min(best_f, cpu(lambda: fwd.process(u, out=out)))  # noqa: B023 (called at once)
            inv = op.copy().inverse()
            best_i = min(best_i, cpu(lambda: inv.process(y, out=out)))  # noqa: B023
        # relays: the output is a step function, the targets fall between its levels
        err = float(np.max(np.abs(op.copy().process(u) - y))) / (2 * op.total_weight)
        err_s = f"{err:18.2e}" if op.grid_size is not None else f"{'(steps)':>18s}"
        print(
            f"  {name:<28s} {best_f / T * 1e9:18.2f} {best_i / T * 1e9:18.2f} {best_i / best_f:6.2f}x {err_s}"
        )


if __name__ == "__main__":
    main()
