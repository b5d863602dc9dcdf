"""How `phaserkit.model.fit` (what `phaserkit fit` runs) grows with the record's length, and how
the streamed path compares with the dense reference path.

Usage: python benches/bench_fit.py [--sizes 25000,50000,100000] [--fs 1000] [--no-piezo] [--baseline DIR]
                                   [--no-memory] [--repeats 1]

Each synthetic record is the same kind of plant at the same sample rate, made longer: a relay
Preisach operator with a reversible part, a creep, a mains-hum line and white noise, excited by
sines at several amplitudes and frequencies and by steps with holds. The piezo recording
(../shared/data/piezo_tue_150V_1Hz, or $PHASERKIT_DATA) is fitted as `phaserkit fit --columns
t_s,u_V,y_um` reads it (5 kHz, 50001 samples) and as tests/model/test_model_real.py prepares it
(averaged to 500 Hz); it is skipped when absent.

Every record is fitted by both paths in this process, alternately (the default streamed path:
the relay basis read row by row as the least squares needs it, native NNLS with Cholesky
up/down-dates; and the dense reference kept behind `model.basis._reference_path`: the whole
T x cells basis held and filtered in numpy, the NNLS refactorising at every step), on one core
(BLAS limited to one thread, as `fit` does itself). Printed: process CPU time of each (the
smallest of `--repeats` runs), their ratio, the largest difference of the predictions y_model in
units of the output's span, and the peak resident memory of each path measured in a fresh child
process (VmHWM, ru_maxrss where there is no /proc; the child's resident size after its imports, before the fit, is printed too,
since both paths share it). With --baseline, each checkout runs every record in two fresh
processes: a warm one that imports every scipy module either fit may use before the clock
starts (its CPU time is the fit's alone) and a cold one that imports only numpy and
phaserkit.model (its peak, VmHWM, is what a process fitting the record reaches, the imports the
fit makes included; "rise" is that peak less the size before the fit). Making a record imports
no scipy. Then the growth exponent of the streamed path (slope of log time
against log samples: 1 is linear). Nothing is asserted: the figures are for the README and the
issue (the machine is shared, so only ratios measured side by side mean something).
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from phaserkit import Preisach, model  # noqa: E402
from phaserkit.model import basis as _basis  # noqa: E402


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
    y = y + 0.08 * (_lag(u, k) - u)
    span = float(np.ptp(y))
    y = y + 0.02 * span * np.sin(2 * np.pi * 50.0 * t + 0.3)
    return u, y + 0.004 * span * rng.standard_normal(n)


def _lag(u: np.ndarray, k: float) -> np.ndarray:
    """``scipy.signal.lfilter([1 - k], [1, -k], u, zi=[k * u[0]])[0]`` with scipy's operations
    (direct form II transposed), so that making a record imports no scipy: the memory child
    measures what the fit itself imports."""
    b0, a1 = 1.0 - k, -k
    out = np.empty(u.size)
    z = k * float(u[0])
    for i, x in enumerate(u.tolist()):
        y = z + b0 * x
        z = x * 0.0 - y * a1
        out[i] = y
    return out


def _piezo_file() -> Optional[Path]:
    root = Path(os.environ.get("PHASERKIT_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data"))
    f = root / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz"
    return f if f.exists() else None


def load(name: str, fs: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The record `name`: 'synthetic:N', 'piezo_5kHz' or 'piezo_500Hz'."""
    if name.startswith("synthetic:"):
        u, y = record(int(name.split(":")[1]), fs)
        return u, y, fs
    f = _piezo_file()
    assert f is not None
    z = np.load(f)
    u, y = z["u_V"].astype(float), z["y_um"].astype(float)
    rate = 1.0 / float(np.median(np.diff(z["t_s"])))
    if name == "piezo_500Hz":
        # tests/model/test_model_real.py's preparation: 5 kHz averaged by 10
        m = u.size // 10 * 10
        return u[:m].reshape(-1, 10).mean(axis=1), y[:m].reshape(-1, 10).mean(axis=1), rate / 10
    return u, y, rate


def fit(u: np.ndarray, y: np.ndarray, fs: float, path: str) -> Any:
    if path == "reference":
        with _basis._reference_path():
            return model.fit(u, y, fs)
    return model.fit(u, y, fs)


def _peak_kib() -> int:
    """Peak resident size of this process (KiB): VmHWM on Linux, which starts afresh at exec
    (ru_maxrss is carried over from the parent at fork, so a child of a big process reads the
    parent's peak); ru_maxrss elsewhere."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _child(name: str, fs: float, path: str, save: Optional[str] = None, cold: bool = False) -> None:
    """Fit `name` once by `path`; print the resident peak before and after (KiB) and the fit's
    process CPU time (s); with `save`, write y_model there (.npy).

    Warm (the default): the modules either checkout's fit may import (scipy.signal, .stats,
    .interpolate, .ndimage) are imported first, so the CPU time is the fit's alone. Cold: nothing
    is imported beyond `phaserkit.model` and numpy, so the peak is what a fresh process fitting
    the record reaches, imports the fit makes included (what `phaserkit fit` pays)."""
    u, y, rate = load(name, fs)
    if not cold:
        import scipy.interpolate  # noqa: F401
        import scipy.ndimage  # noqa: F401
        import scipy.signal  # noqa: F401
        import scipy.stats  # noqa: F401

    before = _peak_kib()
    t0 = time.process_time()
    res = fit(u, y, rate, path)
    cpu = time.process_time() - t0
    if save:
        np.save(save, np.asarray(res.y_model, float))
    print(before, _peak_kib(), f"{cpu:.4f}", ",".join(res.effect_names) or "-")


def _run_child(name: str, fs: float, path: str, python_dir: Optional[str] = None,
               save: Optional[str] = None, cold: bool = False) -> list[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    if python_dir is not None:
        env["PYTHONPATH"] = python_dir
    cmd = [sys.executable, __file__, "--child", name, "--path", path, "--fs", str(fs)]
    if save:
        cmd += ["--save", save]
    if cold:
        cmd += ["--cold"]
    return subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout.split()


def peak_rss_mb(name: str, fs: float, path: str) -> tuple[float, float]:
    """(resident size after the imports, peak resident size) of a fresh process fitting `name`, MB."""
    out = _run_child(name, fs, path, cold=True)
    return int(out[-4]) / 1024, int(out[-3]) / 1024


def against_baseline(names: list[str], fs: float, baseline: str, repeats: int) -> None:
    """Each record fitted by the checkout at `baseline` (its python/ with its own built
    extension) and by this one, each in a fresh process, taking turns: CPU time of the fit,
    peak resident size (VmHWM) and its rise above the size after the imports, the predictions'
    largest difference in units of the span, and the effects each found."""
    import tempfile

    here = str(Path(__file__).resolve().parents[1] / "python")
    there = str(Path(baseline).resolve() / "python")
    print(f"baseline: {there}\nthis:     {here}")
    print(f"{'record':>12} {'CPU base s':>10} {'CPU this s':>10} {'base/this':>9} {'peak base':>9} {'peak this':>9} "
          f"{'ratio':>6} {'rise base':>9} {'rise this':>9} {'ratio':>6} {'dy/span':>8}  effects (base | this)")
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            best: dict[str, list[float]] = {"base": [math.inf] * 3, "this": [math.inf] * 3}
            eff = {}
            for _ in range(max(1, repeats)):
                for who, d in (("base", there), ("this", here)):
                    out = _run_child(name, fs, "streamed", d, os.path.join(tmp, f"{who}.npy"))
                    cpu = float(out[-2])
                    eff[who] = out[-1]
                    cold = _run_child(name, fs, "streamed", d, cold=True)
                    before, peak = int(cold[-4]) / 1024, int(cold[-3]) / 1024
                    if cold[-1] != out[-1]:
                        raise RuntimeError(f"{who}: the cold and warm runs found different effects")
                    b = best[who]
                    best[who] = [min(b[0], cpu), min(b[1], peak), min(b[2], peak - before)]
            yb, yt = np.load(os.path.join(tmp, "base.npy")), np.load(os.path.join(tmp, "this.npy"))
            dy = float(np.max(np.abs(yb - yt))) / (float(np.ptp(yb)) or 1.0)
            (cb, pb, rb), (ct, pt, rt) = best["base"], best["this"]
            print(f"{name.split(':')[0]:>12} {cb:>10.2f} {ct:>10.2f} {cb / ct:>9.2f} {pb:>9.0f} {pt:>9.0f} {pt / pb:>6.2f} "
                  f"{rb:>9.0f} {rt:>9.0f} {rt / rb:>6.2f} {dy:>8.1e}  {eff['base']} | {eff['this']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="25000,50000,100000")
    ap.add_argument("--fs", type=float, default=1000.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-piezo", action="store_true")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--path", default="streamed", help=argparse.SUPPRESS)
    ap.add_argument("--save", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--cold", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--baseline", default=None, metavar="DIR",
                    help="a checkout (with its extension built into DIR/python) to compare against, process by process")
    args = ap.parse_args()
    if args.child:
        _child(args.child, args.fs, args.path, args.save, args.cold)
        return
    names = [f"synthetic:{int(s)}" for s in args.sizes.split(",") if s]
    if not args.no_piezo and _piezo_file() is not None:
        names += ["piezo_500Hz", "piezo_5kHz"]
    if args.baseline:
        against_baseline(names, args.fs, args.baseline, args.repeats)
        return
    u0, y0 = record(3000, args.fs)
    model.fit(u0, y0, args.fs)  # imports and first-call costs outside the measurements
    print(f"{'record':>17} {'samples':>8} {'CPU new s':>10} {'CPU ref s':>10} {'ref/new':>8} {'dy/span':>9} "
          f"{'RSS base MB':>11} {'peak new':>9} {'peak ref':>9} {'ref/new':>8}  effects (new | ref)")
    sizes, secs = [], []
    for name in names:
        u, y, rate = load(name, args.fs)
        t_new = t_ref = math.inf
        for _ in range(max(1, args.repeats)):
            t0 = time.process_time()
            new = fit(u, y, rate, "streamed")
            t1 = time.process_time()
            ref = fit(u, y, rate, "reference")
            t2 = time.process_time()
            t_new, t_ref = min(t_new, t1 - t0), min(t_ref, t2 - t1)
        span = float(np.ptp(ref.y_model)) or 1.0
        dy = float(np.max(np.abs(new.y_model - ref.y_model))) / span
        if args.no_memory:
            mem = " " * 40
        else:
            base, m_new = peak_rss_mb(name, args.fs, "streamed")
            _, m_ref = peak_rss_mb(name, args.fs, "reference")
            mem = f"{base:>11.0f} {m_new:>9.0f} {m_ref:>9.0f} {m_ref / m_new:>8.2f}"
        eff = f"{','.join(new.effect_names) or '-'} | {','.join(ref.effect_names) or '-'}"
        print(f"{name.split(':')[0]:>17} {u.size:>8} {t_new:>10.2f} {t_ref:>10.2f} {t_ref / t_new:>8.2f} {dy:>9.1e} {mem}  {eff}")
        if name.startswith("synthetic:"):
            sizes.append(u.size)
            secs.append(t_new)
    if len(sizes) > 1:
        slope = float(np.polyfit(np.log(sizes), np.log(secs), 1)[0])
        print(f"growth exponent of the streamed path (log time against log samples): {slope:.2f}")


if __name__ == "__main__":
    main()
