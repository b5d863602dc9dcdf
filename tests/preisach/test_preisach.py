"""Preisach operator: exactness against the relay-by-relay reference, the streaming contract,
saturation, initial states and bad input."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import Preisach
from reference import RelayGrid

from _tolerance import assert_close_to_peak  # noqa: E402

#: The output is a sum of relay weights, |y| <= W = sum(w): its rounding scales with W, not with
#: each sample (a sample near 0 is a difference of masses of size W). Rust builds it from the
#: masses of the memory's rectangles (prefix sums over the classes) and RelayGrid as a dot product
#: (BLAS, its own order): each rounds to ~k eps of W for k relays or cells, far below 1e-12 W for
#: the sizes here; a relay in the wrong state moves y by 2 w_k, > 1e-3 W.
REL = 1e-12

LEVELS = np.linspace(-1.0, 1.0, 9)


def tie_relays(rng: np.random.Generator, k: int, levels=LEVELS):
    """Relays whose thresholds sit on a few levels (so inputs hit them exactly), some with
    alpha == beta, plus a few at arbitrary positions."""
    a = rng.choice(levels, k)
    b = rng.choice(levels, k)
    alpha, beta = np.maximum(a, b), np.minimum(a, b)
    free = rng.random(k) < 0.3
    x, y = rng.uniform(-1, 1, k), rng.uniform(-1, 1, k)
    alpha[free], beta[free] = np.maximum(x, y)[free], np.minimum(x, y)[free]
    w = rng.random(k) * rng.choice([0.0, 1.0, 3.0], k, p=[0.1, 0.6, 0.3])
    return alpha, beta, w


def tie_input(rng: np.random.Generator, t: int, levels=LEVELS):
    """Inputs on the threshold levels (and beyond them), with plateaus and repeated values."""
    vals = np.concatenate([levels * 1.0, levels * 1.3, rng.uniform(-1.2, 1.2, 5)])
    u = rng.choice(vals, t)
    runs = rng.integers(1, 4, t)  # plateaus: repeat each value 1..3 times
    return np.repeat(u, runs)[:t]


def weight(w):
    """The scale of the outputs, W = sum(w) (1e-300 when every weight is 0: then exact)."""
    return max(float(np.sum(w)), 1e-300)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 40), t=st.integers(1, 400))
def test_relays_equal_reference_in_one_call(seed, k, t):
    rng = np.random.default_rng(seed)
    a, b, w = tie_relays(rng, k)
    u = tie_input(rng, t)
    y = Preisach.from_relays(a, b, w).process(u)
    ref = RelayGrid(a, b, w).process(u)
    assert_close_to_peak(y, ref, REL, scale=weight(w))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 30), t=st.integers(2, 300))
def test_relays_equal_reference_in_chunks_state_pickle_reset(seed, k, t):
    rng = np.random.default_rng(seed)
    a, b, w = tie_relays(rng, k)
    u = tie_input(rng, t)
    ref = RelayGrid(a, b, w).process(u)
    p = Preisach.from_relays(a, b, w)
    cuts = np.sort(rng.integers(0, t + 1, rng.integers(0, 6)))
    pieces = np.split(u, cuts)
    ys = []
    for i, piece in enumerate(pieces):
        mode = i % 3
        if mode == 1:
            # continue in a fresh object restored from state()
            q = Preisach.from_relays(a, b, w)
            q.set_state(p.state())
            p = q
        elif mode == 2:
            p = pickle.loads(pickle.dumps(p))
        ys.append(p.process(piece))
    y = np.concatenate(ys)
    assert_close_to_peak(y, ref, REL, scale=weight(w))
    p.reset()
    assert_close_to_peak(p.process(u), ref, REL, scale=weight(w))


def test_relays_at_thresholds_hand_checked():
    # relay 0: (0.5, -0.5); relay 1: memoryless at 0 (up wins at u == 0); relay 2: (0, -0.5)
    p = Preisach.from_relays([0.5, 0.0, 0.0], [-0.5, 0.0, -0.5], [1.0, 10.0, 100.0])
    u = [0.0, 0.5, -0.5, 0.0, -0.4, 0.0, -0.5, -1.0]
    expected = [
        -1 + 10 + 100,  # u == alpha of relays 1, 2 switches them up
        1 + 10 + 100,  # u == alpha of relay 0
        -1 - 10 - 100,  # u == beta of relays 0 and 2
        -1 + 10 + 100,
        -1 - 10 + 100,  # relay 2 holds (-0.4 > beta)
        -1 + 10 + 100,
        -1 - 10 - 100,
        -1 - 10 - 100,
    ]
    np.testing.assert_array_equal(p.process(u), expected)
    np.testing.assert_array_equal(RelayGrid([0.5, 0.0, 0.0], [-0.5, 0.0, -0.5], [1.0, 10.0, 100.0]).process(u), expected)


def test_many_relays_blocked_table_matches_reference():
    rng = np.random.default_rng(1)
    k = 2500  # 2500 x 2500 classes exceed the full-table limit: the blocked table is used
    x, y = rng.uniform(-1, 1, k), rng.uniform(-1, 1, k)
    a, b, w = np.maximum(x, y), np.minimum(x, y), rng.random(k)
    u = np.concatenate([rng.uniform(-1.1, 1.1, 200), a[:50], b[:50]])
    rng.shuffle(u)
    assert_close_to_peak(Preisach.from_relays(a, b, w).process(u), RelayGrid(a, b, w).process(u), REL, scale=weight(w))


# ----------------------------------------------------------------------------- contract
def density(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return np.tril(rng.random((n, n)))


def test_state_is_a_copy_and_round_trips():
    p = Preisach.from_density(density(), -1.0, 1.0)
    p.process(np.array([0.9, -0.7, 0.5, -0.2, 0.1]))
    s = p.state()
    before = p.output
    s[:] = 0.0  # mutating the copy must not touch the object
    assert p.output == before
    np.testing.assert_array_equal(p.memory(), [0.9, -0.7, 0.5, -0.2, 0.1])
    q = Preisach.from_density(density(), -1.0, 1.0)
    q.set_state(p.state())
    u = np.random.default_rng(2).uniform(-1, 1, 200)
    np.testing.assert_array_equal(q.process(u), p.process(u))


def test_density_chunking_copies_pickle_are_bitwise_identical():
    rng = np.random.default_rng(3)
    u = np.concatenate([np.sin(np.linspace(0, 30, 3000)) * np.linspace(1.2, 0.1, 3000), rng.uniform(-1, 1, 500)])
    p = Preisach.gaussian(-1.0, 1.0, n=20, reversible=0.1)
    y = p.process(u)
    p.reset()
    parts = []
    for i, piece in enumerate(np.array_split(u, [1, 2, 700, 701, 2500, 3100])):
        if i == 3:
            p = copy.deepcopy(p)
        if i == 5:
            p = pickle.loads(pickle.dumps(p))
        parts.append(p.process(piece))
    np.testing.assert_array_equal(np.concatenate(parts), y)


def test_out_buffer_in_place_and_empty():
    p = Preisach.uniform(-1.0, 1.0, n=10)
    q = p.copy()
    u = np.linspace(-1, 1, 50)
    out = np.empty(50)
    r = p.process(u, out=out)
    assert r is out
    v = u.copy()
    r2 = q.process(v, out=v)  # in place
    assert r2 is v
    np.testing.assert_array_equal(v, out)
    assert p.process(np.array([])).shape == (0,)
    # lists, ints and strided arrays are accepted (coerced)
    a = p.copy().process([0.1, 0.2])
    b = p.copy().process(np.array([0.1, 5.0, 0.2, 5.0])[::2])
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("lo, hi", [(-1e308, 1e308), (0.0, 5e-324), (1.0, 1.0 + 2.2e-16)])
def test_grid_ranges_whose_keys_overflow_are_refused(lo, hi):
    """(u - u_min) N / (u_max - u_min) must stay finite: a range wider than the floats (or so
    narrow that N / width overflows) is refused, not run with NaN keys."""
    try:
        p = Preisach.uniform(lo, hi, n=4)
    except ValueError as e:
        assert "u_max" in str(e)
        return
    # a narrow range that is still representable must run and stay bounded
    y = p.process(np.array([lo, hi, lo, hi]))
    # |y| <= W, up to the rounding of the sum of masses (relative to W)
    assert np.all(np.abs(y) <= p.total_weight * (1 + 1e-12))


def test_grid_extreme_but_finite_range():
    p = Preisach.uniform(-1e307, 1e307, n=8)
    y = p.process(np.array([-1e307, 1e307, 0.0, -3e306, 5e306, 1e308, -1e308]))
    assert np.all(np.isfinite(y)) and np.all(np.abs(y) <= p.total_weight * (1 + 1e-12))


def test_out_buffer_overlapping_views():
    """Short blocks take a direct path only for an `out` disjoint from `u`; a view that overlaps
    `u` shifted by one element must still give the result computed from the original `u`."""
    rng = np.random.default_rng(4)
    for n in (2, 7, 300, 3000):
        base = rng.uniform(-1, 1, n + 1)
        ref = Preisach.uniform(-1.0, 1.0, n=12).process(base[:n].copy())
        for u_sl, o_sl in ((slice(0, n), slice(1, n + 1)), (slice(1, n + 1), slice(0, n))):
            a = base.copy()
            expect = Preisach.uniform(-1.0, 1.0, n=12).process(a[u_sl].copy())
            r = Preisach.uniform(-1.0, 1.0, n=12).process(a[u_sl], out=a[o_sl])
            np.testing.assert_array_equal(r, expect)
        np.testing.assert_array_equal(ref, Preisach.uniform(-1.0, 1.0, n=12).process(base[:n]))


def test_step_matches_process():
    p = Preisach.gaussian(-1.0, 1.0, n=15)
    q = p.copy()
    u = np.random.default_rng(4).uniform(-1.2, 1.2, 100)
    np.testing.assert_array_equal([p.step(x) for x in u], q.process(u))


def test_saturation_clamps_inputs():
    w = density()
    p = Preisach.from_density(w, -1.0, 1.0)
    q = Preisach.from_density(w, -1.0, 1.0)
    u = np.array([3.0, -7.0, 0.4, 1e300, -0.2, -1e300])
    np.testing.assert_array_equal(p.process(u), q.process(np.clip(u, -1, 1)))
    W = p.total_weight
    # positive saturation is W, the same masses summed in another order: relative to W
    assert np.isclose(Preisach.from_density(w, -1.0, 1.0).process([2.0])[0], W, rtol=1e-13, atol=0)
    assert p.input_range == (-1.0, 1.0)
    # relays: beyond [min beta, max alpha] nothing changes
    a, b, wr = [0.5, 0.2], [-0.5, 0.1], [1.0, 2.0]
    r = Preisach.from_relays(a, b, wr)
    np.testing.assert_array_equal(r.process([9.0, 0.3, -9.0]), RelayGrid(a, b, wr).process([9.0, 0.3, -9.0]))
    assert r.input_range == (-0.5, 0.5)


def test_initial_states():
    w = density(16, 5)
    w = 0.5 * (w + w.T)  # symmetric in (alpha, beta) -> (-beta, -alpha) after the flip below
    w = np.tril(w)
    # a density symmetric about alpha = -beta: flip cells (i, j) -> (n-1-j, n-1-i)
    n = w.shape[0]
    sym = np.zeros_like(w)
    for i in range(n):
        for j in range(i + 1):
            sym[i, j] = w[i, j] + w[n - 1 - j, n - 1 - i]
    neg = Preisach.from_density(sym, -1.0, 1.0)
    pos = Preisach.from_density(sym, -1.0, 1.0, initial="positive")
    dem = Preisach.from_density(sym, -1.0, 1.0, initial="demagnetised")
    W = neg.total_weight
    assert neg.output == -W
    # relative to W: positive saturation to rounding; a demagnetised state of a density symmetric
    # about alpha = -beta sits near 0 up to its staircase's last steps (physical)
    assert np.isclose(pos.output, W, rtol=1e-13, atol=0)
    assert abs(dem.output) < 0.05 * W
    assert len(dem.memory()) > 10
    pts = Preisach.from_density(sym, -1.0, 1.0, initial=[0.8, -0.4, 0.3])
    np.testing.assert_array_equal(pts.memory(), [0.8, -0.4, 0.3])
    ref = Preisach.from_density(sym, -1.0, 1.0)
    ref.process(np.array([0.8, -0.4, 0.3]))
    assert pts.output == ref.output
    # reset returns to the initial state, not to negative saturation
    pts.process(np.array([1.0, -1.0]))
    pts.reset()
    np.testing.assert_array_equal(pts.memory(), [0.8, -0.4, 0.3])
    # relays: positive saturation is every relay up
    r = Preisach.from_relays([0.5, 0.0], [-0.5, -1.0], [1.0, 2.0], initial="positive")
    assert r.output == 3.0
    np.testing.assert_array_equal(r.process([0.0, -0.5]), RelayGrid([0.5, 0.0], [-0.5, -1.0], [1.0, 2.0], [1, 1]).process([0.0, -0.5]))


def test_uniform_major_loop_is_the_analytic_parabola():
    # uniform density on the triangle over [-1, 1], total W: ascending from negative saturation
    # y = -W + 2 W ((u + 1) / 2)^2 (the area fraction with alpha <= u), exact for any grid size
    W = 3.0
    p = Preisach.uniform(-1.0, 1.0, n=7, total=W)
    u = np.linspace(-1, 1, 201)
    assert_close_to_peak(p.process(u), -W + 2 * W * ((u + 1) / 2) ** 2, REL, scale=W)
    # descending from positive saturation: y = W - 2 W ((1 - u) / 2)^2
    d = u[::-1]
    assert_close_to_peak(p.process(d), W - 2 * W * ((1 - d) / 2) ** 2, REL, scale=W)


def test_reversible_part_has_no_memory():
    n = 10
    rev = np.random.default_rng(6).random(n)
    p = Preisach.from_density(np.zeros((n, n)), -1.0, 1.0, reversible=rev)
    u = np.random.default_rng(7).uniform(-1.2, 1.2, 300)
    y = p.process(u)
    # single-valued: y depends on u only, -W + 2 * (reversible mass below u)
    cum = np.concatenate([[0.0], np.cumsum(rev)])
    x = np.clip((u + 1) / 2 * n, 0, n)
    i = np.minimum(x.astype(int), n - 1)
    expect = -rev.sum() + 2 * (cum[i] + (x - i) * rev[i])
    assert_close_to_peak(y, expect, REL, scale=rev.sum())


def test_gaussian_and_uniform_weights():
    p = Preisach.gaussian(-2.0, 2.0, n=25, total=4.0, reversible=0.25)
    # totals normalised to the requested value: rounding of a sum of 325-625 weights, relative
    assert np.isclose(p.total_weight, 4.0, rtol=1e-12, atol=0)
    h = Preisach.gaussian(-2.0, 2.0, n=25, coercive_mean=0.0, coercive_std=0.3, coercive_dist="normal")
    assert np.isclose(h.total_weight, 1.0, rtol=1e-12, atol=0)
    u = Preisach.uniform(0.0, 1.0, n=5)
    assert u.grid_size == 5 and np.isclose(u.total_weight, 1.0, rtol=1e-12, atol=0)
    # hysteresis: the ascending and descending branches differ at u = 0
    asc = p.process(np.linspace(-2, 0, 100))[-1]
    p.process(np.array([2.0]))
    desc = p.process(np.linspace(2, 0, 100))[-1]
    assert desc > asc


def test_chatter_tolerance_and_capacity_bound_the_stack():
    w = density(20, 8)
    u = np.sin(np.arange(20000) * 0.3) * np.exp(-np.arange(20000) / 4000.0)  # long decay
    exact = Preisach.from_density(w, -1.0, 1.0, capacity=100000)
    y_exact = exact.process(u)
    assert len(exact.memory()) > 1000  # the exact memory of a decay is long
    W = exact.total_weight
    errs = {}
    for tol_ in (1e-2, 3e-3):
        merged = Preisach.from_density(w, -1.0, 1.0, chatter_tol=tol_, capacity=100000)
        y = merged.process(u)
        assert len(merged.memory()) <= 2 * 2.0 / tol_ + 3
        errs[tol_] = np.max(np.abs(y - y_exact))
    # physical: merging loops narrower than tol changes y by about the mass they hold, relative to W
    assert errs[3e-3] < errs[1e-2] < 0.05 * W
    cap_errs = []
    for cap in (8, 144, 1000):
        small = Preisach.from_density(w, -1.0, 1.0, capacity=cap)
        y = small.process(u)
        assert len(small.memory()) <= cap - 1 and small.capacity == cap
        assert np.all(np.abs(y) <= W * (1 + 1e-12))  # |y| <= W up to rounding, relative to W
        cap_errs.append(np.max(np.abs(y - y_exact)))
    assert cap_errs[2] < cap_errs[1] < cap_errs[0]
    assert cap_errs[1] < 0.02 * W  # the default capacity for n = 20 is 144


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_names_index_and_keeps_state(bad):
    p = Preisach.gaussian(-1.0, 1.0, n=10)
    p.process(np.array([0.5, -0.2]))
    mem, out = p.memory(), p.output
    u = np.array([0.1, 0.3, 0.2, bad, 0.0])
    with pytest.raises(ValueError, match=r"u\[3\]"):
        p.process(u)
    with pytest.raises(ValueError, match=r"u\[3\]"):
        p.process(list(u))
    with pytest.raises(ValueError, match=r"u\[3\]"):
        p.process(u, out=np.empty(5))
    with pytest.raises(ValueError):
        p.step(bad)
    np.testing.assert_array_equal(p.memory(), mem)
    assert p.output == out


@pytest.mark.parametrize(
    "args, name",
    [
        (([0.0, 1.0], [0.5, 0.0], [1.0, 1.0]), "alpha"),  # alpha < beta
        (([1.0], [0.0], [-1.0]), "weight"),
        (([1.0, 2.0], [0.0], [1.0, 1.0]), "beta"),
        (([1.0, 2.0], [0.0, 0.0], [1.0]), "weight"),
        (([np.nan], [0.0], [1.0]), "alpha"),
        (([1.0], [0.0], [np.inf]), "weight"),
        (([[1.0]], [0.0], [1.0]), "alpha"),
    ],
)
def test_bad_relays_name_the_argument(args, name):
    with pytest.raises(ValueError, match=name):
        Preisach.from_relays(*args)


def test_bad_densities_name_the_argument():
    w = np.tril(np.ones((4, 4)))
    up = w.copy()
    up[0, 2] = 1.0
    with pytest.raises(ValueError, match=r"weights.*above the diagonal"):
        Preisach.from_density(up, 0.0, 1.0)
    with pytest.raises(ValueError, match="weights"):
        Preisach.from_density(np.ones((3, 4)), 0.0, 1.0)
    with pytest.raises(ValueError, match="weights"):
        Preisach.from_density(-w, 0.0, 1.0)
    with pytest.raises(ValueError, match="weights"):
        Preisach.from_density(np.ones(4), 0.0, 1.0)
    with pytest.raises(ValueError, match="u_max"):
        Preisach.from_density(w, 1.0, 1.0)
    with pytest.raises(ValueError, match="u_max"):
        Preisach.from_density(w, 2.0, 1.0)
    with pytest.raises(ValueError, match="u_min"):
        Preisach.from_density(w, np.nan, 1.0)
    with pytest.raises(ValueError, match="reversible"):
        Preisach.from_density(w, 0.0, 1.0, reversible=[1.0, 2.0])
    with pytest.raises(ValueError, match="reversible"):
        Preisach.from_density(w, 0.0, 1.0, reversible=[1.0, -2.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="initial"):
        Preisach.from_density(w, 0.0, 1.0, initial="sideways")
    with pytest.raises(ValueError, match="initial"):
        Preisach.from_density(w, 0.0, 1.0, initial=[0.5, np.nan])
    with pytest.raises(ValueError, match="chatter_tol"):
        Preisach.from_density(w, 0.0, 1.0, chatter_tol=-1.0)
    with pytest.raises(ValueError, match="capacity"):
        Preisach.from_density(w, 0.0, 1.0, capacity=3)
    with pytest.raises(ValueError, match="capacity"):
        Preisach.from_density(w, 0.0, 1.0, capacity=10, initial="demagnetised")
    with pytest.raises(ValueError, match="reversible"):
        Preisach.gaussian(0.0, 1.0, reversible=1.5)
    with pytest.raises(ValueError, match="coercive_dist"):
        Preisach.gaussian(0.0, 1.0, coercive_dist="cauchy")


def test_bad_state_and_out_are_refused_without_change():
    p = Preisach.uniform(-1.0, 1.0, n=6)
    p.process(np.array([0.5, -0.5]))
    mem = p.memory()
    for bad in ([0.5, 0.6], [0.2, 0.5], [2.0], [0.5, np.nan], [[0.5]]):
        with pytest.raises(ValueError, match="state"):
            p.set_state(bad)
    np.testing.assert_array_equal(p.memory(), mem)
    with pytest.raises(ValueError, match="out"):
        p.process(np.zeros(3), out=np.empty(4))
    with pytest.raises(ValueError, match="out"):
        p.process(np.zeros(3), out=np.empty(3, dtype=np.float32))
    ro = np.empty(3)
    ro.flags.writeable = False
    with pytest.raises(ValueError, match="out"):
        p.process(np.zeros(3), out=ro)
    with pytest.raises(TypeError, match="out"):
        p.process(np.zeros(3), out=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="u"):
        p.process(np.zeros((2, 2)))
    with pytest.raises(TypeError, match="u"):
        p.process("abc")
    np.testing.assert_array_equal(p.memory(), mem)


_junk = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), max_size=5),
    st.lists(st.lists(st.floats(-2, 2), min_size=1, max_size=3), max_size=3),
)


@settings(max_examples=150, deadline=None)
@given(a=_junk, b=_junk, c=_junk, d=_junk)
def test_nothing_a_caller_sends_panics(a, b, c, d):
    """Random junk gives ValueError/TypeError or a result, never a crash or another error."""
    p = Preisach.uniform(-1.0, 1.0, n=4)
    calls = [
        lambda: Preisach.from_relays(a, b, c),
        lambda: Preisach.from_density(a, b, c),
        lambda: Preisach.from_density(np.tril(np.ones((2, 2))), 0.0, 1.0, reversible=a, initial=d if d is not None else "negative"),
        lambda: p.process(a, out=b if isinstance(b, np.ndarray) else None),
        lambda: p.set_state(a),
        lambda: p.step(a),
        lambda: Preisach.gaussian(0.0, 1.0, n=3, coercive_mean=a, coercive_std=b),
    ]
    outcomes = []
    for call in calls:
        try:
            call()
            outcomes.append("accepted")
        except (ValueError, TypeError):  # anything else (or a panic) propagates and fails the test
            outcomes.append("refused")
    assert len(outcomes) == len(calls)


def test_huge_grids_are_refused_before_allocating() -> None:
    from phaserkit import preisach

    for n in (10**9, 2**70):
        with pytest.raises(ValueError, match="n: must lie in"):
            Preisach.gaussian(-1.0, 1.0, n)
        with pytest.raises(ValueError, match="n: must lie in"):
            Preisach.uniform(-1.0, 1.0, n)
        with pytest.raises(ValueError, match="n: must lie in"):
            preisach.relay_basis([0.0], n, -1.0, 1.0)  # 2**70 was OverflowError
    with pytest.raises(ValueError, match="n: "):
        preisach.relay_basis(np.zeros(100), 4000, -1.0, 1.0)  # an 800M-entry basis
    with pytest.raises(ValueError, match="subdivisions"):
        preisach.gaussian_weights(-1.0, 1.0, 10, subdivisions=10**9)


def test_gaussian_weights_blockwise_equals_the_full_broadcast() -> None:
    # the weights are built a block of rows at a time; the reference is the one-shot
    # n x s x n x s broadcast it replaced
    from phaserkit import preisach

    n, s, lo, hi = 37, 5, -1.0, 2.0
    w, _ = preisach.gaussian_weights(lo, hi, n, subdivisions=s, coercive_dist="normal", coercive_mean=0.3,
                                     coercive_std=0.4, interaction_mean=0.2, interaction_std=0.5)
    pts = lo + (hi - lo) / n * (np.arange(n)[:, None] + (np.arange(s)[None, :] + 0.5) / s)
    a, b = pts[:, :, None, None], pts[None, None, :, :]
    c, m = (a - b) / 2, (a + b) / 2
    dens = np.where(c >= 0, np.exp(-0.5 * ((np.maximum(c, 0) - 0.3) / 0.4) ** 2), 0.0)
    dens = dens * np.exp(-0.5 * ((m - 0.2) / 0.5) ** 2) * np.where(c > 0, 1.0, np.where(c == 0, 0.5, 0.0))
    ref = np.tril(dens.sum(axis=(1, 3)))
    ref *= 1.0 / ref.sum()
    # every weight is a sum of 25 positive terms scaled to total 1, in blocks or at once: relative
    # error a few eps per weight, so each is compared relative to itself (all are > 0 where the
    # reference is; zeros above the diagonal are exact)
    np.testing.assert_allclose(w, ref, rtol=1e-12, atol=0)
