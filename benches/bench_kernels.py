"""The Rust kernels next to plain C and scipy, run side by side in one process.

    python benches/bench_kernels.py [--n 1000000] [--repeat 7] [--cc cc]

Compiles benches/c/kernels.c (plain C loops, one sample at a time, ``-O2``) into a temporary
directory, loads it with ctypes and times, on the same inputs, in the same process:

* SosFilter with 2 and 4 biquads, against the C transposed-direct-form-II cascade and
  scipy.signal.sosfilt;
* VariablePhaser of order 4 (the default linear schedule and reversal estimator of
  ``phaserkit.design.variable_phaser`` on a measured-like phi(A) curve), m = 2 and m = 9
  designs, structures df1, df2 and tdf2, against the C variable phaser (same estimator, same
  per-sample segment rule, same interpolation) and sosfilt of the same order;
* Preisach from_density 100 x 100 (against a C level stack on the grid's cells) and
  from_relays (the 5050 relays at the cell centres, against a C level stack with a binary
  search per sample) on a slow sine and on white noise.

Times are thread CPU time (``time.thread_time``), best of ``repeat`` runs, the implementations
of a row taking turns within every repeat so that both see the same load of a shared machine.
Printed: ns/sample of each and the ratios phaserkit / C and phaserkit / sosfilt (below 1:
phaserkit is faster). The C outputs are checked against phaserkit's (same arithmetic up to
rounding) except for the grid, whose C stack quantises the input to its cells. Without a C
compiler the C columns are left out.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import tempfile
import time
from typing import Callable, Dict, List, Optional

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "c", "kernels.c")

_D = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_I = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
_L, _N, _F = ctypes.c_long, ctypes.c_int, ctypes.c_double


def build_c(cc: str) -> Optional[ctypes.CDLL]:
    """Compile kernels.c with `cc -O2` into a temp dir and load it; None (with a message) if no cc."""
    exe = shutil.which(cc)
    if exe is None:
        print(f"no C compiler ({cc!r} not found): the C baselines are left out")
        return None
    tmp = tempfile.mkdtemp(prefix="phaserkit_bench_")
    lib = os.path.join(tmp, "kernels.so")
    subprocess.run([exe, "-O2", "-shared", "-fPIC", "-o", lib, SOURCE, "-lm"], check=True)
    c = ctypes.CDLL(lib)
    c.sos_df1.argtypes = [_D, _N, _D, _D, _D, _L]
    c.sos_tdf2.argtypes = [_D, _N, _D, _D, _D, _L]
    c.vp_run.argtypes = [_D, _N, _D, _D, _N, _N, _F, _D, _D, _I, _D, _D, _L]
    c.pre_relays.argtypes = [_D, _N, _D, _N, _D, _F, _F, _I, _D, _D, _D, _D, _L]
    c.pre_grid.argtypes = [_N, _D, _F, _F, _I, _D, _D, _D, _D, _L]
    for f in (c.sos_df1, c.sos_tdf2, c.vp_run, c.pre_relays, c.pre_grid):
        f.restype = None
    return c


def race(jobs: Dict[str, Callable[[], object]], repeat: int) -> Dict[str, float]:
    """Best thread CPU time of each job, the jobs taking turns in every repeat."""
    best = {k: np.inf for k in jobs}
    for _ in range(repeat):
        for k, f in jobs.items():
            t0 = time.thread_time()
            f()
            best[k] = min(best[k], time.thread_time() - t0)
    return best


def normalised(sos: np.ndarray) -> np.ndarray:
    """(n, 6) scipy rows -> (n, 5) rows (b0, b1, b2, a1, a2) with a0 = 1."""
    s = np.asarray(sos, float)
    return np.ascontiguousarray(np.concatenate([s[:, :3], s[:, 4:]], axis=1) / s[:, 3:4])


class Table:
    """Rows of the printed table: ns/sample of phaserkit, C, sosfilt and the ratios."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.rows: List[str] = []
        print(f"{'case':44s} {'phaserkit':>9s} {'C':>7s} {'sosfilt':>7s} {'pk/C':>6s} {'pk/sosfilt':>10s}  check")

    def row(self, name: str, t: Dict[str, float], check: str = "") -> None:
        ns = {k: v / self.n * 1e9 for k, v in t.items()}
        pk, c, s = ns["pk"], ns.get("c", np.nan), ns.get("sosfilt", np.nan)
        cell = lambda v, w: f"{v:{w}.2f}" if v == v else f"{'-':>{w}s}"  # noqa: E731
        print(f"{name:44s} {pk:9.2f} {cell(c, 7)} {cell(s, 7)} {cell(pk / c, 6)} {cell(pk / s, 10)}  {check}", flush=True)


def diff(a: np.ndarray, b: np.ndarray) -> str:
    scale = max(1.0, float(np.max(np.abs(a))))
    return f"max|diff| {float(np.max(np.abs(a - b))) / scale:.1e}"


def bench_sos(c, tab: Table, x: np.ndarray, repeat: int) -> None:
    import scipy.signal as ss

    from phaserkit.filters import SosFilter

    out, yc = np.empty_like(x), np.empty_like(x)
    for nb in (2, 4):
        sos = ss.butter(nb, [0.01, 0.05], btype="bandpass", output="sos")
        assert sos.shape == (nb, 6)
        f = SosFilter(sos)
        q = normalised(sos)
        jobs: Dict[str, Callable[[], object]] = {"pk": lambda: f.process(x, out=out), "sosfilt": lambda: ss.sosfilt(sos, x)}
        if c is not None:
            z = np.zeros(2 * nb)
            jobs["c"] = lambda: c.sos_tdf2(q, nb, z, x, yc, len(x))
        t = race(jobs, repeat)
        check = ""
        if c is not None:
            f.reset()
            z[:] = 0.0
            c.sos_tdf2(q, nb, z, x, yc, len(x))
            check = diff(f.process(x), yc)
        tab.row(f"SosFilter {nb} biquads (C: TDF-II)", t, check)


def measured_phi(amplitudes: np.ndarray) -> np.ndarray:
    """A phi(A) curve shaped like a measured one: the lead needed grows, then saturates."""
    a = np.asarray(amplitudes, float)
    return 8.0 + 30.0 * (1.0 - np.exp(-a / 2.5))


def bench_variable(c, tab: Table, x: np.ndarray, repeat: int, fs: float) -> None:
    import scipy.signal as ss

    from phaserkit.design import variable_phaser

    out, yc = np.empty_like(x), np.empty_like(x)
    for m in (2, 9):
        amps = np.linspace(0.5, 7.0, m)
        design = variable_phaser(amps, measured_phi(amps), (0.05, 5.0), order=4)
        table = design.sos_table(fs)
        n = table.shape[1]
        ref = table[-1]
        for structure in ("df1", "df2", "tdf2"):
            vp = design.stream(fs, structure=structure)
            jobs: Dict[str, Callable[[], object]] = {
                "pk": lambda: vp.process(x, out=out),
                "sosfilt": lambda: ss.sosfilt(ref, x),
            }
            if c is not None:
                d = np.ascontiguousarray(np.stack([normalised(s) for s in table]))
                sl = np.zeros_like(d)
                if m > 1:
                    sl[:-1] = (d[1:] - d[:-1]) / np.diff(amps)[:, None, None]
                code = {"df1": 0, "tdf2": 1, "df2": 2}[structure]
                hyst = 0.01 * float(amps[-1])  # the VariablePhaser default
                st, est, seg = np.zeros(4 * n), np.zeros(5), np.zeros(1, np.int32)

                def run_c() -> None:
                    st[:] = 0.0
                    est[:] = [amps[0], 0.0, 0.0, 0.0, 0.0]
                    seg[0] = 0
                    c.vp_run(amps, m, d, sl, n, code, hyst, est, st, seg, x, yc, len(x))

                jobs["c"] = run_c
            t = race(jobs, repeat)
            check = ""
            if c is not None:
                vp.reset()
                run_c()
                check = diff(vp.process(x), yc)
            tab.row(f"VariablePhaser order {2 * n}, m = {m}, {structure}", t, check)


def bench_preisach(c, tab: Table, n_samples: int, repeat: int) -> None:
    from phaserkit import Preisach

    N = 100
    i, j = np.tril_indices(N)
    cc_, mm = (i - j) / N, (i + j) / (2 * N) - 0.5
    w = np.zeros((N, N))
    w[i, j] = np.exp(-((cc_ - 0.1) ** 2) / 0.005 - mm**2 / 0.05)
    h = 2.0 / N
    alpha, beta, wt = -1.0 + h * (i + 0.5), -1.0 + h * (j + 0.5), w[i, j]
    t = np.arange(n_samples)
    inputs = {
        "slow sine": 0.9 * np.sin(2 * np.pi * t / 20000.0),
        "white noise": np.random.default_rng(0).uniform(-1.0, 1.0, n_samples),
    }
    out, yc = np.empty(n_samples), np.empty(n_samples)
    grid = Preisach.from_density(w, -1.0, 1.0)
    relays = Preisach.from_relays(alpha, beta, wt)
    # C level stacks: g[ia, jb] = mass with alpha level < ia and beta level < jb.
    au, ra = np.unique(alpha, return_inverse=True)
    bu, rb = np.unique(beta, return_inverse=True)
    g_rel = np.zeros((len(au) + 1, len(bu) + 1))
    np.add.at(g_rel, (ra + 1, rb + 1), wt)
    g_rel = np.ascontiguousarray(g_rel.cumsum(0).cumsum(1))
    g_grid = np.zeros((N + 1, N + 1))
    g_grid[1:, 1:] = w
    g_grid = np.ascontiguousarray(g_grid.cumsum(0).cumsum(1))
    cap = 4 * N + 64
    key, yk, sc = np.zeros(cap, np.int32), np.zeros(cap), np.zeros(3)

    def c_reset() -> None:
        key[0], yk[0], sc[:] = 0, -float(wt.sum()), [0.0, -np.inf, -float(wt.sum())]

    for name, u in inputs.items():
        for label, p, run in (
            (
                "from_density 100x100",
                grid,
                lambda u=u: (c_reset(), c.pre_grid(N, g_grid, -1.0, 1.0, key, yk, sc, u, yc, len(u))),
            ),
            (
                "from_relays 5050",
                relays,
                lambda u=u: (
                    c_reset(),
                    c.pre_relays(au, len(au), bu, len(bu), g_rel, float(bu[0]), float(au[-1]), key, yk, sc, u, yc, len(u)),
                ),
            ),
        ):
            jobs: Dict[str, Callable[[], object]] = {"pk": lambda p=p, u=u: (p.reset(), p.process(u, out=out))}
            if c is not None:
                jobs["c"] = run
            tm = race(jobs, repeat)
            check = ""
            if c is not None and label.startswith("from_relays"):
                p.reset()
                run()
                check = diff(p.process(u), yc)
            elif c is not None:
                check = "(C quantises to cells)"
            tab.row(f"Preisach {label}, {name}", tm, check)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="samples per run")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cc", default=os.environ.get("CC", "cc"))
    ap.add_argument("--only", choices=("sos", "variable", "preisach"), default=None)
    args = ap.parse_args(argv)
    import phaserkit

    c = build_c(args.cc)
    n = args.n
    fs = 1000.0
    t = np.arange(n)
    # Amplitude sweeping the designed range (0.5 .. 7) slowly, a 1 Hz carrier at fs = 1 kHz, and
    # a little fast ripple: the reversal estimate moves every half period.
    x = (3.75 + 3.25 * np.sin(2 * np.pi * t / 2e5)) * np.sin(2 * np.pi * t / fs) + 0.02 * np.sin(0.37 * t)
    print(f"phaserkit from {os.path.dirname(phaserkit.__file__)}; {n:.0e} samples, best of {args.repeat}, thread CPU time")
    print("ns/sample; pk/C and pk/sosfilt are time ratios (below 1: phaserkit is faster)")
    tab = Table(n)
    if args.only in (None, "sos"):
        bench_sos(c, tab, x, args.repeat)
    if args.only in (None, "variable"):
        bench_variable(c, tab, x, args.repeat, fs)
    if args.only in (None, "preisach"):
        bench_preisach(c, tab, n, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
