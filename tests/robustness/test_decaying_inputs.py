"""Chunking invariance where a response decays through the tiny-number range.

Block calls used to flush states below 1e-280 at 256-sample boundaries of each call while one-sample
calls flushed every sample, so an impulse response cut into chunks differed (at the 1e-281 level)
from the same response in one call. On x86-64 every path now runs with flush-to-zero and
denormals-are-zero and nothing else, so the outputs are the same for any chunking, bit for bit.
"""

from __future__ import annotations

import pickle
import platform

import numpy as np
import pytest
import scipy.signal as ss

from phaserkit import Plant
from phaserkit.filters import HilbertPhaser, PDPhaser, SosFilter, VariablePhaser

from phaserkit import _native

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in ("x86_64", "amd64") or _native.PORTABLE,
    reason="off x86-64, and in a build with the `portable` feature, tiny states are flushed per "
    "block chunk (no flush-to-zero guard; documented in docs/filters.md)",
)

FS, F0 = 200.0, 1.0


def _lead(phi_deg: float) -> np.ndarray:
    a = np.tan(np.radians(phi_deg) / 2 + np.pi / 4)
    w = 2 * np.pi * F0
    b, d = ss.bilinear([1.0, w / a], [1.0, w * a], FS)
    return np.asarray(ss.tf2sos(b, d))


MAKERS = {
    "sos": lambda: SosFilter(ss.butter(4, 0.2, output="sos")),
    "sos8": lambda: SosFilter(ss.cheby1(8, 1.0, 0.3, output="sos")),
    "variable": lambda: VariablePhaser([0.5, 1.0, 2.0], [_lead(p) for p in (10.0, 25.0, 45.0)], estimator="instantaneous"),
    "hilbert": lambda: HilbertPhaser(20.0, 31),
    "pd": lambda: PDPhaser(10.0, F0, FS),
    "plant": lambda: Plant(FS, linear=([], [-20.0, -30.0], 600.0)),
}


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_decaying_response_is_the_same_for_any_chunking(name):
    rng = np.random.default_rng(3)
    n, kick = 40000, 35000
    x = np.zeros(n)
    x[:5] = rng.normal(size=5)
    x[kick] = 1e-200  # a tiny kick into an already tiny state
    one = MAKERS[name]()
    y1 = one.process(x)
    chunked = MAKERS[name]()
    cuts = np.sort(rng.choice(np.arange(1, n), size=60, replace=False))
    y2 = np.concatenate([chunked.process(c) for c in np.split(x, cuts)])
    single = MAKERS[name]()
    step = getattr(single, "process_sample", None) or (lambda v: single.process(v)[0])
    y3 = np.array([step(float(v)) for v in x])
    np.testing.assert_array_equal(y1, y2)
    if name == "variable":
        # process_sample is plain arithmetic, the block path fused (docs/filters.md): to rounding.
        # The rounding is relative to the state's size, i.e. the recent outputs, not to each sample
        # (a per-sample rtol fails at a zero crossing; a peak-relative one sees nothing of the tail):
        # 1e-12 of the largest |y| over the last 64 samples (measured 4.1e-15 of it, 0.004 of the
        # bound; where that is 0 the paths must agree exactly)
        w = 64
        env = np.max(np.lib.stride_tricks.sliding_window_view(np.pad(np.abs(y1), (w, 0)), w + 1), axis=1)
        err = np.abs(y3 - y1)
        assert np.all(err <= 1e-12 * env), f"{name}: max error / local peak {np.max(err[env > 0] / env[env > 0]):.3g}"
    else:
        np.testing.assert_array_equal(y1, y3)
    assert pickle.dumps(one.state()) == pickle.dumps(chunked.state())
    assert np.all(np.isfinite(y1))
    # the response did decay through the tiny range before the kick (else the test shows nothing)
    tail = np.abs(y1[kick - 2000 : kick])
    assert np.all(tail < 1e-250), f"{name}: the response had not decayed ({tail.max():.3g})"
