"""Speed of the pieces of `model.fit`: native cell basis against the sub-relay fallback.

Usage: ``python docs/model_bench.py``. Prints times and their ratio, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np


def _best(f, repeat: int = 3) -> float:  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def main() -> None:
    from phaserkit import _native
    from phaserkit.model.basis import fallback_relay_basis as _fallback_relay_basis

    rng = np.random.default_rng(0)
    for T, n in ((10_000, 16), (50_000, 16), (20_000, 24)):
        u = np.cumsum(rng.standard_normal(T))
        lo, hi = float(u.min()), float(u.max())
        t_nat = _best(lambda: _native.relay_basis(u, n, lo, hi))
        t_fb = _best(lambda: _fallback_relay_basis(u, n, lo, hi, m=4), repeat=1)
        print(
            f"T={T:6d} n={n}: native relay_basis {t_nat * 1e3:8.1f} ms "
            f"({T / t_nat / 1e6:6.2f} Msamples/s), per-cell relay fallback {t_fb * 1e3:8.1f} ms, ratio {t_fb / t_nat:6.1f}x"
        )


if __name__ == "__main__":
    main()
