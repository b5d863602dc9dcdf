"""The closed loop's speed: the native loop against the Python reference loop and sosfilt, and
the whole `phaserkit demo` with each loop, side by side in one process.

    python benches/bench_closedloop.py               # loop figures, then the demo twice (~4 min)
    python benches/bench_closedloop.py --no-demo     # loop figures only
    python benches/bench_closedloop.py --baseline ../base   # also the demo of an earlier checkout

Printed (process CPU time, best of the repeats, the implementations alternated so that a busy
moment of this shared machine hits both):

* a piezo-preset feedback loop (4th-order lead phaser outside the loop, PI filter with a
  roll-off, authority limits; what `phaserkit demo` runs), through `closedloop.simulate`:
  ns per sample natively and with the Python loop (``PHASERKIT_LOOP=python``), and the ratio to
  `scipy.signal.sosfilt` running the phaser's sections over as many samples (the issue's bar:
  at most 10x);
* the tandem connection (vectorised block calls) for scale;
* `procedure.run("both", workers=1)` (what `phaserkit demo` computes) with each loop, and the
  ratio (the issue's bar: at least 5x);
* with ``--baseline DIR`` (a checkout of an earlier phaserkit with its extension built in
  DIR/python/phaserkit), the same computation in child processes, this package and the earlier
  one alternately, twice: CPU time (user + system) of each.

Nothing is asserted: the figures are for the README and the issue.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import signal

from phaserkit import closedloop as cl
from phaserkit import design, plants, procedure


def cpu(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def python_loop(fn):
    """`fn` run with the Python reference loop forced."""

    def run():
        os.environ["PHASERKIT_LOOP"] = "python"
        try:
            return fn()
        finally:
            del os.environ["PHASERKIT_LOOP"]

    return run


def loop_figures(periods: int, repeat: int) -> None:
    p = plants.piezo()
    fs = p.fs
    lead = design.lead_phaser(7.5, (0.05, 5.0))
    ph = lead.stream(fs)
    r = cl.sine(1.5, 1.0, fs, periods=periods)
    n = r.size
    per = int(round(fs / 1.0))
    lf = cl.pi_filter(fs, 0.3, 2.0)
    ctl = cl.Controller(phaser=ph, gain=0.9, u_limits=p.input_range, placement="outside", loop_filter=lf)
    short = r[: n // 20]  # the Python loop on a twentieth: its time per sample does not depend on n
    sos = lead.sos(fs)
    t_sos = t_nat = t_py = t_tan = float("inf")
    for _ in range(repeat):
        t_sos = min(t_sos, cpu(lambda: signal.sosfilt(sos, r), 1))
        t_nat = min(t_nat, cpu(lambda: cl.simulate(p, ctl, r, period=per), 1))
        t_py = min(t_py, cpu(python_loop(lambda: cl.simulate(p, ctl, short)), 1) * n / short.size)
        t_tan = min(t_tan, cpu(lambda: cl.tandem(p, ph, r, period=per), 1))
    ns = 1e9 / n
    print(f"feedback loop, piezo preset, {n} samples (lead order {lead.order}, PI filter with roll-off, u limits)")
    print(f"  sosfilt, the phaser's sections  {t_sos * ns:9.1f} ns/sample")
    print(f"  native loop (simulate)          {t_nat * ns:9.1f} ns/sample   {t_nat / t_sos:6.2f}x sosfilt")
    print(f"  Python reference loop           {t_py * ns:9.1f} ns/sample   {t_py / t_sos:6.0f}x sosfilt, "
          f"{t_py / t_nat:5.1f}x the native loop")
    print(f"  tandem (block calls)            {t_tan * ns:9.1f} ns/sample   {t_tan / t_sos:6.2f}x sosfilt")


def demo_figures(plant: str) -> None:
    run = lambda: procedure.run(plant, workers=1, progress=False)  # noqa: E731
    t_nat = cpu(run, 1)
    t_py = cpu(python_loop(run), 1)
    t_nat = min(t_nat, cpu(run, 1))
    print(f"procedure.run({plant!r}, workers=1) (phaserkit demo's computation), CPU time")
    print(f"  native loop   {t_nat:8.1f} s")
    print(f"  Python loop   {t_py:8.1f} s   {t_py / t_nat:5.1f}x the native loop's time")


def child_cpu(python_dir: Path, plant: str) -> float:
    """CPU seconds (user + system) of `procedure.run(plant, workers=1)` in a fresh interpreter
    importing phaserkit from `python_dir`."""
    code = f"from phaserkit import procedure; procedure.run({plant!r}, workers=1, progress=False)"
    env = {**os.environ, "PYTHONPATH": str(python_dir), "OMP_NUM_THREADS": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=python_dir)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def baseline_figures(baseline: Path, plant: str) -> None:
    import phaserkit

    here = Path(phaserkit.__file__).resolve().parents[1]
    old_dir = baseline.resolve() / "python"
    if not (old_dir / "phaserkit").is_dir():
        raise SystemExit(f"--baseline: {baseline} has no python/phaserkit")
    t_new = t_old = float("inf")
    for _ in range(2):
        t_old = min(t_old, child_cpu(old_dir, plant))
        t_new = min(t_new, child_cpu(here, plant))
    print(f"procedure.run({plant!r}, workers=1) in a fresh process, CPU time (best of 2, alternated)")
    print(f"  this checkout ({here})      {t_new:8.1f} s")
    print(f"  baseline ({old_dir})  {t_old:8.1f} s   {t_old / t_new:5.1f}x this checkout's time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=100, help="periods of the 1 Hz sine (2000 samples each)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--plant", default="both", choices=("both", "sma", "piezo"))
    ap.add_argument("--no-demo", action="store_true", help="skip the demo runs")
    ap.add_argument("--baseline", type=Path, help="an earlier checkout (extension built) to time the demo of")
    args = ap.parse_args()
    loop_figures(args.periods, args.repeat)
    if not args.no_demo:
        demo_figures(args.plant)
    if args.baseline is not None:
        baseline_figures(args.baseline, args.plant)


if __name__ == "__main__":
    main()
