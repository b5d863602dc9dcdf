"""Finite inputs too large for a linear filter are refused before the state changes.

A finite 1e308 used to overflow the state of SosFilter, VariablePhaser, HilbertPhaser and PDPhaser
to inf and then NaN (inf - inf) for good. Inputs above 1e150 in magnitude now raise ValueError
naming the argument and the index, and leave the state as it was; everything up to the bound runs.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss

from phaserkit.filters import HilbertPhaser, PDPhaser, SosFilter, VariablePhaser

FS, F0 = 200.0, 1.0
LIMIT = 1e150


def _lead(phi_deg: float) -> np.ndarray:
    # a first-order lead at F0, bilinear: enough for a table of designs
    a = np.tan(np.radians(phi_deg) / 2 + np.pi / 4)
    w = 2 * np.pi * F0
    z, p = w / a, w * a
    b, d = ss.bilinear([1.0, z], [1.0, p], FS)
    sos = ss.tf2sos(b, d)
    return np.asarray(sos)


def _filters():
    return [
        SosFilter(ss.butter(4, 0.1, output="sos")),
        VariablePhaser([0.5, 1.0, 2.0], [_lead(p) for p in (10.0, 25.0, 45.0)], estimator="instantaneous"),
        HilbertPhaser(20.0, 31),
        PDPhaser(10.0, F0, FS),
    ]


def _warm(f, rng):
    f.process(rng.normal(size=300))
    return f.state().copy()


@pytest.mark.parametrize("k", range(4))
@pytest.mark.parametrize("how", ["block", "short", "sample", "out"])
def test_huge_finite_input_is_refused_and_state_kept(k, how):
    rng = np.random.default_rng(k)
    f = _filters()[k]
    before = _warm(f, rng)
    x = rng.normal(size=5000 if how != "short" else 7)
    x[3] = 1e308
    with pytest.raises(ValueError, match=r"x\[0\]" if how == "sample" else r"x\[3\]"):
        if how == "sample":
            f.process_sample(1e308)
        elif how == "out":
            f.process(x, out=np.empty_like(x))
        else:
            f.process(x)
    np.testing.assert_array_equal(f.state(), before)
    # and the filter goes on as if the bad call never happened
    g = _filters()[k]
    _warm(g, np.random.default_rng(k))
    y = rng.normal(size=50)
    np.testing.assert_array_equal(f.process(y), g.process(y))
    assert np.all(np.isfinite(f.state()))


@pytest.mark.parametrize("k", range(4))
def test_inputs_up_to_the_bound_run(k):
    f = _filters()[k]
    x = np.zeros(64)
    x[5] = LIMIT
    x[9] = -LIMIT
    y = f.process(x)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(f.state()))
