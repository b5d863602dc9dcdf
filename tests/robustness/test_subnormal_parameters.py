"""Subnormal numbers count as zero on every path (docs/contracts.md, "Subnormal numbers").

Found by the fuzz target (issue 17): the processors compute under flush-to-zero and
denormals-are-zero (x86-64), which read a subnormal parameter as 0, while validation, a state's
replay and the Python reference loop read it exactly. A pickle round trip was refused, an output
changed after ``set_state(state())``, a chunked run differed from one block, and the native loop
and the Python loop differed. Parameters are now flushed to zero when taken, and a plant checks
and replays states under the same guard as it processes.
"""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from phaserkit import Plant, Preisach, _native
from phaserkit import closedloop as cl

TINY = 2.2250738585072014e-308  # the smallest normal float


def test_a_subnormal_threshold_survives_a_pickle_round_trip() -> None:
    h = Preisach.from_relays([1.0], [2.225073858507203e-309], [1.0])
    assert h.input_range == (0.0, 1.0)  # the subnormal lower threshold is taken as 0
    p = Plant(10.0, h)
    p.process_sample(0.0)
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(q.state().hysteresis, p.state().hysteresis)
    x = np.sin(np.arange(30) * 0.4)
    np.testing.assert_array_equal(q.process(x), p.process(x))


def test_subnormal_weights_give_the_same_output_after_set_state() -> None:
    q = Plant(10.0, Preisach.from_density(np.tril(np.ones((4, 4))) * 5e-324, -1000.0, -998.0))
    x = np.array([0.5, -1.0, 3.0])
    y0 = q.process(x)
    q.set_state(q.state())
    np.testing.assert_array_equal(q.process(x), y0)
    np.testing.assert_array_equal(y0, 0.0)
    assert q.hysteresis.total_weight == 0.0


def test_subnormal_weights_give_the_same_output_in_any_chunking() -> None:
    # the fixed-seed fuzz run's case: a density of 5e-324 weights, one block against chunks
    w = np.tril(np.random.default_rng(425).uniform(0.0, 1.0, (12, 12))) * 5e-324
    rev = np.array([1, 0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 1]) * 5e-324
    p = Preisach.from_density(w, -1.0, 1.0, reversible=rev)
    q = p.copy()
    x = np.random.default_rng(27138).standard_normal(4577)
    x /= np.max(np.abs(x))
    y = p.process(x)
    parts = [q.process(x[a:b]) for a, b in zip([0, 316, 356, 641, 1802, 4360, 4444], [316, 356, 641, 1802, 4360, 4444, 4577])]
    np.testing.assert_array_equal(np.concatenate(parts), y)


def test_subnormal_controller_parameters_are_zero_in_both_loops(monkeypatch) -> None:
    c = cl.Controller(gain=0.1, bias=2.2250738585e-313, feedforward=False, u_limits=(-1e-310, 1.0))
    if not _native.PORTABLE:
        assert c.bias == 0.0 and c.u_limits == (-0.0, 1.0)
    p = Plant(10.0, linear=0.0, output_saturation=(0.0, 1e-6))
    r = np.sin(np.arange(40) * 0.3)
    native = cl.simulate(p, c, r)
    monkeypatch.setenv("PHASERKIT_LOOP", "python")
    python = cl.simulate(p, c, r)
    for k in "uyv":
        assert getattr(native, k).tobytes() == getattr(python, k).tobytes(), k


@pytest.mark.skipif(_native.PORTABLE, reason="a portable build has no flush-to-zero: the loops keep subnormals alike")
def test_the_python_loop_flushes_its_own_arithmetic_like_the_native_loop(monkeypatch) -> None:
    # results below the smallest normal float inside the loop: a reference of tiny normal values
    # whose differences and products are subnormal, and a subnormal reference sample
    p = Plant(10.0, linear=([1.0], [0.1, 1.0]))
    r = np.array([0.0, 3 * TINY, 2.5 * TINY, 1e-310, TINY, -2 * TINY, 0.0, 1.0, 0.5, 0.0])
    for placement in ("inside", "outside"):
        c = cl.Controller(gain=0.3, model_gain=0.7, bias=1.5 * TINY, placement=placement)
        native = cl.simulate(p, c, r)
        with monkeypatch.context() as m:
            m.setenv("PHASERKIT_LOOP", "python")
            python = cl.simulate(p, c, r)
        for k in "uyv":
            assert getattr(native, k).tobytes() == getattr(python, k).tobytes(), (placement, k)
        assert not np.any((np.abs(native.u) < TINY) & (native.u != 0))
