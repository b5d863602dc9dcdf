"""Throughput of the streaming phasers against scipy.signal.sosfilt, side by side in one run.

Usage: python benches/bench_filters.py [--n 10000000] [--repeat 3]

Prints, for orders 4 and 8, the samples/s of scipy's sosfilt (fixed coefficients, the baseline)
and of phaserkit's SosFilter and VariablePhaser (per-sample amplitude estimate and linear
interpolation of every section coefficient, then direct form I), with the ratio to the
baseline; then the cost of one-sample calls of every class (and of Plant) next to np.empty(1); then the cost of an input that decays to zero (the
subnormal range) relative to a live input. Best of `repeat` runs each, in CPU time of this
process (the machine may be shared).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.signal as ss

from phaserkit import Preisach
from phaserkit.filters import HilbertPhaser, PDPhaser, SosFilter, VariablePhaser


def best(f, repeat: int) -> float:
    # CPU time of this process, best of `repeat`: on a shared machine, wall time also counts the
    # time other jobs hold the core, which would blur the ratios.
    t = []
    for _ in range(repeat):
        t0 = time.process_time()
        f()
        t.append(time.process_time() - t0)
    return min(t)


def designs(order: int) -> tuple:
    """Two stable designs of the same order (band-pass-ish lead shapes at two amplitudes)."""
    a = ss.butter(order // 2, [0.01, 0.05], btype="bandpass", output="sos")
    b = ss.butter(order // 2, [0.012, 0.06], btype="bandpass", output="sos")
    return a, b


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=10_000_000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--one-sample-only", action="store_true", help="only the one-sample call table")
    args = p.parse_args(argv)
    n = args.n
    if args.one_sample_only:
        n = min(n, 20000)
    t = np.arange(n)
    # A slow sine whose amplitude sweeps the designed range, plus a faster component so the
    # instantaneous estimate moves every sample.
    x = (1.5 + np.sin(2 * np.pi * t / 2e6)) * np.sin(2 * np.pi * t / 1000.0) + 0.05 * np.sin(0.37 * t)
    if args.one_sample_only:
        one_sample_calls(x, args.repeat)
        return 0
    out = np.empty(n)
    print(f"{n:.0e} samples, best of {args.repeat}; throughput in Msamples/s, ratio = phaserkit / scipy")
    print(f"{'case':48s} {'scipy':>8s} {'phaserkit':>10s} {'ratio':>7s}")
    for order in (4, 8):
        lo, hi = designs(order)
        ts = best(lambda: ss.sosfilt(lo, x), args.repeat)
        f = SosFilter(lo)
        tf = best(lambda: f.process(x, out=out), args.repeat)
        print(f"{'order %d fixed SosFilter' % order:48s} {n / ts / 1e6:8.1f} {n / tf / 1e6:10.1f} {ts / tf:7.2f}")
        for est in ("instantaneous", "peak", "reversal"):
            vp = VariablePhaser([0.5, 2.5], [lo, hi], estimator=est, interp="linear", fs=1000.0, release_s=2.0)
            tv = best(lambda: vp.process(x, out=out), args.repeat)
            name = f"order {order} VariablePhaser linear, {est}"
            print(f"{name:48s} {n / ts / 1e6:8.1f} {n / tv / 1e6:10.1f} {ts / tv:7.2f}")
        for interp in ("poly", "step"):
            vp = VariablePhaser([0.5, 1.5, 2.5], [lo, 0.5 * (lo + hi), hi], estimator="instantaneous", interp=interp)
            tv = best(lambda: vp.process(x, out=out), args.repeat)
            name = f"order {order} VariablePhaser {interp}, instantaneous"
            print(f"{name:48s} {n / ts / 1e6:8.1f} {n / tv / 1e6:10.1f} {ts / tv:7.2f}")

    print()
    one_sample_calls(x, args.repeat)

    print()
    print("decay to zero (subnormal range): Msamples/s on a live input vs a burst then zeros")
    m = min(n, 2_000_000)
    live = x[:m]
    burst = np.zeros(m)
    burst[:200] = np.sin(0.3 * np.arange(200))
    slow = ss.butter(2, 0.001, output="sos")  # poles near 1: states decay slowly through 1e-308
    cases = [
        ("SosFilter order 4 (poles near z = 1)", lambda: SosFilter(slow)),
        ("VariablePhaser order 4", lambda: VariablePhaser([0.5, 2.5], [slow, slow * [1, 1, 1, 1, 0.999, 0.999]], estimator="instantaneous")),
        ("HilbertPhaser 63 taps", lambda: HilbertPhaser(30.0, 63)),
        ("PDPhaser", lambda: PDPhaser(30.0, 1.0, 1000.0)),
    ]
    for label, make in cases:
        f1 = make()
        tl = best(lambda: f1.process(live, out=out[:m]), args.repeat)
        f2 = make()

        def run_burst():
            f2.reset()
            f2.process(burst, out=out[:m])

        tb = best(run_burst, args.repeat)
        # scipy for reference: its states do pass through the subnormal range.
        print(f"  {label:46s} live {m / tl / 1e6:8.1f}  decaying {m / tb / 1e6:8.1f}  ratio {tl / tb:5.2f}")
    tl = best(lambda: ss.sosfilt(slow, live), args.repeat)
    tb = best(lambda: ss.sosfilt(slow, burst), args.repeat)
    print(f"  {'(scipy sosfilt, same filter, for reference)':46s} live {m / tl / 1e6:8.1f}  decaying {m / tb / 1e6:8.1f}  ratio {tl / tb:5.2f}")
    return 0


def one_sample_calls(x: np.ndarray, repeat: int, k: int = 20000) -> None:
    """us per call of the one-sample entry points of every class, next to np.empty(1).

    np.empty(1) is the cheapest call that makes an array: the machine is shared, so read the
    figures as multiples of it (the last column) rather than as absolute times.
    """
    from phaserkit import Plant

    lo, hi = designs(4)
    objs = {
        "SosFilter order 4": SosFilter(lo),
        "VariablePhaser order 4, instantaneous": VariablePhaser([0.5, 2.5], [lo, hi], estimator="instantaneous"),
        "VariablePhaser order 4, reversal": VariablePhaser([0.5, 2.5], [lo, hi], estimator="reversal"),
        "HilbertPhaser 31 taps": HilbertPhaser(30.0, 31),
        "PDPhaser": PDPhaser(30.0, 1.0, 1000.0),
        "Plant (2nd order linear)": Plant(1000.0, linear=([1.0], [1.0, 20.0, 400.0])),
        "Preisach 100 x 100 density": Preisach.from_density(np.tril(np.ones((100, 100))), -4.0, 4.0),
    }
    xs = [float(v) for v in x[:k]]
    xs64 = list(x[:k])  # numpy float64 scalars, what iterating over an array gives
    xs32 = list(x[:k].astype(np.float32))
    one = [np.array([v]) for v in xs]
    o = np.empty(1)

    def per_call(fn) -> float:
        return best(fn, repeat) / k * 1e6

    base = per_call(lambda: [np.empty(1) for _ in xs])
    print(f"one-sample calls: us per call, best of {repeat} x {k} calls (in brackets: / np.empty(1) = {base:.3f} us)")
    cols = ("process(float)", "process(arr1)", "process(arr1, out=)", "process_sample(float)",
            "process_sample(f64)", "process_sample(f32)")
    print(f"  {'class':40s} " + " ".join(f"{c:>22s}" for c in cols))
    for label, f in objs.items():
        scalar_ok = not isinstance(f, Preisach)  # Preisach.process takes arrays only
        cells = [
            per_call(lambda: [f.process(v) for v in xs]) if scalar_ok else float("nan"),
            per_call(lambda: [f.process(v) for v in one]),
            per_call(lambda: [f.process(v, out=o) for v in one]),
        ]
        cells += [per_call(lambda: [f.process_sample(v) for v in vals]) for vals in (xs, xs64, xs32)]
        print(f"  {label:40s} " + " ".join(f"{c:13.3f} [{c / base:5.2f}]" if c == c else f"{'-':>22s}" for c in cells))
    zi = np.zeros((lo.shape[0], 2))

    def scipy_calls():
        z = zi
        for v in one:
            _, z = ss.sosfilt(lo, v, zi=z)

    c = per_call(scipy_calls)
    print(f"  {'scipy sosfilt(sos, arr1, zi=zi), for scale':40s} {'':22s} {c:13.3f} [{c / base:5.2f}]")


if __name__ == "__main__":
    raise SystemExit(main())
