"""Soak: 10^9 samples through each streaming processor, memory and speed printed per tenth.

    nice -n 19 python benches/soak.py                       # every object, 1e9 samples each
    python benches/soak.py --samples 1e8 --only sos,relays  # fewer samples, some objects

The objects (what a lab PC runs for hours): ``sos`` the order-4 lead phaser of the SMA demo as a
SosFilter; ``variable`` a VariablePhaser of order 4 over 9 designed amplitudes (reversal
estimator); ``hilbert`` a 41-tap HilbertPhaser whose phi follows the amplitude; ``pd`` a
PDPhaser with an amplitude schedule; ``plant`` the piezo preset (a 100 x 100 Gaussian Preisach
density plus its linear part); ``density`` a 100 x 100 Gaussian Preisach; ``relays`` a Preisach
of 5050 relays.

Each is fed blocks of the sizes a control loop or a recording hands over (64 to 8192 samples,
about 2500 on average, across the short-block and GIL-release limits of the binding, every
tenth block into an ``out=`` buffer) of a signal that exercises the memory: noise plus sines
whose amplitude and offset wander from block to block (nested minor loops, saturation and
wiping-out for a Preisach memory, an amplitude estimate that keeps moving). Sprinkled in, every
few hundred blocks: a ``state()``/``set_state()`` round trip, 64 ``process_sample`` calls, a
pickle round trip of the object, a ``reset()``.

Printed per tenth of the samples: the samples done, VmRSS (from /proc/self/status), the
throughput of that tenth in Msamples/s of process CPU time (wall-clock in brackets: the machine
may be shared), the length of the state (a Preisach stack must stay bounded) and the non-finite
outputs seen. At the end, per object: RSS growth from the end of the first tenth to the end of the
last, and the last tenth's throughput against the first; growth beyond ``--rss-tolerance-mb`` or
a slowdown beyond ``--slowdown`` is flagged (exit status 1), and so is any non-finite output.
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
import time
from typing import Any, Callable

import numpy as np

import phaserkit as pk
from phaserkit import design, plants

# block sizes and how often each comes (a loop at 1-10 kHz hands over 64-1000 samples, a
# recording or a replay thousands)
BLOCKS = np.array([64, 100, 128, 256, 1000, 2047, 2048, 4096, 8192])
WEIGHTS = np.array([2, 1, 2, 2, 3, 1, 1, 3, 3], dtype=float)
BASE = 1 << 20  # samples of the pre-computed signal the blocks are cut from


def vm_rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def objects() -> dict:
    """name -> (make, amplitude of the signal fed to it, offset)."""
    fs = 100.0
    amps = np.linspace(0.5, 2.5, 9)

    def variable() -> Any:
        d = design.variable_phaser(amps, np.linspace(10.0, 40.0, 9), (0.05, 5.0), order=4)
        return d.stream(fs)

    def relays() -> Any:
        rng = np.random.default_rng(5)
        a, b = rng.uniform(-1.0, 1.0, (2, 5050))
        return pk.Preisach.from_relays(np.maximum(a, b), np.minimum(a, b), rng.uniform(0.0, 1.0, 5050))

    piezo_lo, piezo_hi = plants.piezo().input_range
    return {
        "sos": (lambda: design.lead_phaser(38.0, (0.01, 0.1), order=4).stream(1.0), 1.0, 0.0),
        "variable": (variable, 3.0, 0.0),
        "hilbert": (lambda: pk.HilbertPhaser(np.linspace(5.0, 30.0, 5), 41, amplitudes=np.linspace(0.5, 2.5, 5)), 3.0,
                    0.0),
        "pd": (lambda: pk.PDPhaser(np.linspace(5.0, 30.0, 5), 1.0, fs, amplitudes=np.linspace(0.5, 2.5, 5)), 3.0, 0.0),
        "plant": (plants.piezo, 0.6 * (piezo_hi - piezo_lo), 0.5 * (piezo_lo + piezo_hi)),
        "density": (lambda: pk.Preisach.gaussian(-1.0, 1.0, n=100), 1.2, 0.0),
        "relays": (relays, 1.2, 0.0),
    }


def base_signal(rng: np.random.Generator) -> np.ndarray:
    """Noise plus sines of several periods, amplitude-modulated: peak about 1."""
    t = np.arange(BASE, dtype=np.float64)
    x = 0.15 * rng.standard_normal(BASE)
    for period, mod in ((50.0, 3000.0), (700.0, 40000.0), (9000.0, 250000.0)):
        x += 0.3 * np.sin(2 * np.pi * t / period) * np.sin(2 * np.pi * t / mod) ** 2
    return x / np.max(np.abs(x))


def soak(name: str, make: Callable[[], Any], amplitude: float, offset: float, samples: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    base = base_signal(rng)
    obj = make()
    sizes = rng.choice(BLOCKS, size=1 << 16, p=WEIGHTS / WEIGHTS.sum())
    offs = rng.integers(0, BASE - int(BLOCKS.max()), size=1 << 16)
    buf = np.empty(int(BLOCKS.max()))
    out = np.empty(int(BLOCKS.max()))
    tenth = samples // 10
    done, k, bad = 0, 0, 0
    gain, shift = 1.0, 0.0
    rows = []
    print(f"{name}: {samples:.3g} samples, signal amplitude {amplitude:g} around {offset:g}", flush=True)
    print(f"  {'tenth':>5s} {'samples':>10s} {'VmRSS MB':>9s} {'Msamples/s':>11s} {'(wall)':>8s} {'state':>6s} {'non-finite':>10s}")
    for part in range(10):
        goal = samples if part == 9 else (part + 1) * tenth
        c0, w0, d0 = time.process_time(), time.perf_counter(), done
        while done < goal:
            j = k & 0xFFFF
            n = int(min(sizes[j], goal - done))
            # the amplitude and the offset wander: minor loops inside minor loops, sometimes
            # past the range (saturation, wiping out)
            gain = min(max(gain * math.exp(0.05 * rng.standard_normal()), 0.02), 1.5)
            shift = 0.98 * shift + 0.02 * rng.standard_normal()
            x = buf[:n]
            np.multiply(base[offs[j]:offs[j] + n], amplitude * gain, out=x)
            x += offset + amplitude * 0.3 * shift
            if k % 10 == 9:
                y = obj.process(x, out=out[:n])
            else:
                y = obj.process(x)
            if not math.isfinite(float(np.sum(y))):
                bad += int(np.count_nonzero(~np.isfinite(y)))
            done += n
            k += 1
            if k % 397 == 0:  # a state round trip: the same object must go on unchanged
                obj.set_state(obj.state())
            if k % 509 == 0:
                for v in x[:64]:
                    if not math.isfinite(obj.process_sample(float(v))):
                        bad += 1
                done += 64
            if k % 7919 == 0:
                obj = pickle.loads(pickle.dumps(obj))
            if k % 10007 == 0:
                obj.reset()
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        st = obj.state()
        st_len = len(np.ravel(st.linear)) + (0 if st.hysteresis is None else len(st.hysteresis)) \
            if hasattr(st, "linear") else len(np.ravel(st))
        row = {"done": done, "rss": vm_rss_mb(), "rate": (done - d0) / max(cpu, 1e-9) / 1e6,
               "wall": (done - d0) / max(wall, 1e-9) / 1e6, "state": st_len, "bad": bad}
        rows.append(row)
        print(f"  {part + 1:5d} {done:10.3e} {row['rss']:9.1f} {row['rate']:11.1f} {row['wall']:8.1f} {st_len:6d} "
              f"{bad:10d}", flush=True)
    return {"name": name, "rows": rows}


def main(argv: Any = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=float, default=1e9, help="samples per object (default 1e9)")
    p.add_argument("--only", default=None, help="comma-separated objects (default: all): " + ", ".join(objects()))
    p.add_argument("--rss-tolerance-mb", type=float, default=10.0, help="RSS growth flagged beyond this (default 10)")
    p.add_argument("--slowdown", type=float, default=0.3,
                   help="flag a last tenth slower than (1 - this) x the first (default 0.3)")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    objs = objects()
    names = list(objs) if args.only is None else [s.strip() for s in args.only.split(",")]
    unknown = [n for n in names if n not in objs]
    if unknown:
        p.error(f"--only: unknown object(s) {', '.join(unknown)}; choose from {', '.join(objs)}")
    samples = int(args.samples)
    if samples < 10:
        p.error("--samples: at least 10")
    print(f"soak: {samples:.3g} samples per object; throughput in process CPU time (wall in brackets); "
          f"start VmRSS {vm_rss_mb():.1f} MB", flush=True)
    results = []
    t0 = time.perf_counter()
    for i, name in enumerate(names):
        make, amp, off = objs[name]
        results.append(soak(name, make, amp, off, samples, args.seed + i))
    print(f"\nsummary ({time.perf_counter() - t0:.0f} s): RSS and throughput, last tenth against the first")
    failed = False
    for r in results:
        first, last = r["rows"][0], r["rows"][-1]
        growth = last["rss"] - first["rss"]
        ratio = last["rate"] / first["rate"]
        flags = []
        if growth > args.rss_tolerance_mb:
            flags.append(f"RSS GREW by {growth:.1f} MB")
        if ratio < 1.0 - args.slowdown:
            flags.append(f"SLOWDOWN to {ratio:.2f}x")
        if last["bad"]:
            flags.append(f"{last['bad']} NON-FINITE outputs")
        failed |= bool(flags)
        print(f"  {r['name']:9s} RSS {first['rss']:7.1f} -> {last['rss']:7.1f} MB ({growth:+.1f}), "
              f"{first['rate']:6.1f} -> {last['rate']:6.1f} Msamples/s ({ratio:.2f}x)  "
              + ("; ".join(flags) if flags else "ok"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
