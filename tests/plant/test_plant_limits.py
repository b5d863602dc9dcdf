"""A plant refuses inputs that would overflow its linear part, and discretisations that mean nothing.

Found by the fuzz target (issue 17): ``Plant(100.0, linear=3.0).process([1e308])`` gave inf (the
linear filters refuse |x| > LINEAR_MAX; a plant's linear part now does the same), and
``Plant(1.0, None, ([1.0], [1.0, 1e40]), method="zoh")`` ran for more than ten minutes in the
matrix exponential (a pole of 1e40 rad/s at 1 Hz); such a pole is now refused at once.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from phaserkit import Plant, Preisach, _native
from phaserkit import closedloop as cl

LIMIT = _native.LINEAR_MAX


def _plants():
    h = Preisach.from_relays([0.5, 0.2], [-0.5, 0.0], [1.0, 0.5])
    return {
        "gain": Plant(100.0, linear=3.0),
        "dynamic": Plant(100.0, h, ([1.0], [0.05, 1.0])),
    }


def test_an_input_saturation_bounds_what_the_linear_part_sees() -> None:
    # the saturation comes first: 1e308 reaches the linear part as 1.0, so it is taken
    p = Plant(100.0, linear=([1.0], [0.05, 1.0]), input_saturation=(-1.0, 1.0))
    twin = copy.deepcopy(p)
    np.testing.assert_array_equal(p.process(np.array([1e308, -1.7e308, 0.5])), twin.process(np.array([1.0, -1.0, 0.5])))


@pytest.mark.parametrize("name", list(_plants()))
@pytest.mark.parametrize("how", ["short", "block", "out", "sample", "float"])
def test_an_input_that_overflows_the_linear_part_is_refused(name, how) -> None:
    p = _plants()[name]
    p.process(np.linspace(-1.0, 1.0, 40))
    before = p.state()
    x = np.zeros(5000 if how in ("block", "out") else 7)
    x[3] = 1e308
    with pytest.raises(ValueError, match=r"u\[[03]\]: \|value\| must be <= 1e150 .*got 1e308"):
        if how == "sample":
            p.process_sample(1e308)
        elif how == "float":
            p.process(1e308)
        elif how == "out":
            p.process(x, out=np.empty_like(x))
        else:
            p.process(x)
    after = p.state()
    np.testing.assert_array_equal(after.linear, before.linear)
    # the bound itself runs, and stays finite
    y = p.process(np.array([LIMIT, -LIMIT, 0.0]))
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(p.state().linear))
    assert np.isfinite(p.process_sample(-LIMIT))


def test_hysteresis_alone_takes_any_finite_input() -> None:
    p = Plant(100.0, Preisach.from_relays([0.5], [-0.5], [1.0]))
    np.testing.assert_array_equal(p.process(np.array([1e308, -1e308])), [1.0, -1.0])
    assert p.process_sample(1.7e308) == 1.0


def test_both_loops_stop_where_the_plant_input_passes_the_limit() -> None:
    # a plant of tiny gain: its output stays far below the run-away bound while u grows past 1e150
    p = Plant(100.0, linear=1e-200)
    r = np.array([0.0, 1.0, 1e151, 1.0])
    ctl = cl.Controller(gain=1.0)
    kw = dict(gain=1.0, bias=0.0, feedforward=True, inside=True, lo=-np.inf, hi=np.inf, bound=1e300)
    u, y, v, done = _native.feedback_loop(copy.deepcopy(p)._native, None, None, r, r.copy(), **kw)
    u2, y2, v2 = cl._python_loop(copy.deepcopy(p), None, None, r, r.copy(), ctl, -np.inf, np.inf, 1e300)
    assert done == 2
    for a, b in ((u, u2), (y, y2), (v, v2)):
        np.testing.assert_array_equal(a, b)
    assert np.all(np.isnan(y[2:])) and np.all(np.isfinite(y[:2]))


@pytest.mark.parametrize("pole", [2e9, 1e35, 1e40, 1e60, 1e300])
def test_zoh_refuses_a_pole_far_beyond_nyquist(pole) -> None:
    # 1e40..1e60 hung in nalgebra's scaling and squaring; 1e35 finished, beyond 1e9 fs the
    # zero-order hold of the companion form loses accuracy (rust/core/src/plant.rs)
    with pytest.raises(ValueError, match=r"linear: has poles of about .* rad/s, .* times fs; method='zoh' takes poles up to 1e9 fs"):
        Plant(1.0, None, ([1.0], [1.0, pole]), method="zoh")
    # the bilinear transform takes it (the pole maps next to z = -1: 2 / (p T) of ripple)
    y = Plant(1.0, None, ([pole], [1.0, pole])).process(np.ones(4))
    np.testing.assert_allclose(y, 1.0, rtol=1e-8)


def test_zoh_below_the_limit_is_exact() -> None:
    # H = p / (s + p): A_d = e^(-p T), B_d = (1 - e^(-p T)) / p (C = p)
    for pole, fs in ((1e3, 1.0), (1e9, 1.0), (5.0, 10.0)):
        p = Plant(fs, None, ([pole], [1.0, pole]), method="zoh")
        q = np.exp(-pole / fs)
        y = p.process(np.ones(5))
        want = 1.0 - q ** np.arange(5)
        np.testing.assert_allclose(y, want, rtol=1e-12, atol=1e-15)
