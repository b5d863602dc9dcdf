"""Physics of the Preisach operator (hypothesis): wiping-out, closed congruent minor loops, rate
independence, convergence of a density to finely subdivided relays, and the relay basis."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import Preisach
from phaserkit.preisach import relay_basis
from reference import RelayGrid, subdivided_relays

from _tolerance import assert_close_to_peak  # noqa: E402

#: Outputs are sums of weights, |y| <= W = total weight, so their rounding scales with W (see
#: test_preisach.REL): two routes to the same state agree to ~k eps of W for k cells or relays
#: (k <= 625 here); a relay in the wrong state moves y by 2 w_k, far above 1e-12 W.
REL = 1e-12

seeds = st.integers(0, 2**32 - 1)


def random_density(rng, n):
    w = np.tril(rng.random((n, n)) ** 2)
    w[rng.random((n, n)) < 0.2] = 0.0
    return np.tril(w)


def model(rng, kind):
    """A density (with or without a reversible part) or a relay model, built from rng."""
    if kind == "relays":
        k = int(rng.integers(1, 60))
        x, y = rng.uniform(-1, 1, k), rng.uniform(-1, 1, k)
        return Preisach.from_relays(np.maximum(x, y), np.minimum(x, y), rng.random(k))
    n = int(rng.integers(1, 25))
    rev = rng.random(n) if kind == "reversible" else None
    return Preisach.from_density(random_density(rng, n), -1.0, 1.0, reversible=rev)


kinds = st.sampled_from(["density", "reversible", "relays"])


def same_state(p, q, rng, kind):
    """p and q hold the same state: same memory (densities; relays may keep different values
    of extrema that no relay tells apart) and the same outputs on any continuation."""
    if kind != "relays":
        np.testing.assert_array_equal(p.memory(), q.memory())
    more = rng.uniform(-1.2, 1.2, 50)
    assert_close_to_peak(p.copy().process(more), q.copy().process(more), REL, scale=max(q.total_weight, 1e-300))


@settings(max_examples=60, deadline=None)
@given(seed=seeds, kind=kinds)
def test_wiping_out(seed, kind):
    """An input that exceeds every earlier extremum erases the memory of them: the state equals
    that of a fresh operator driven straight to the new extremum."""
    rng = np.random.default_rng(seed)
    p = model(rng, kind)
    q = p.copy()
    history = rng.uniform(-0.9, 0.9, int(rng.integers(1, 60)))
    top = float(rng.uniform(history.max(), 1.2))
    y = p.process(np.append(history, top))[-1]
    assert y == q.process(np.array([top]))[-1]
    same_state(p, q, rng, kind)
    # and downwards: after the same history again, a new minimum below all of it leaves only
    # (top, bottom) in the memory
    bottom = float(rng.uniform(-1.2, history.min() - 1e-9))
    z = p.process(np.append(history, bottom))[-1]
    zq = q.process(np.array([bottom]))[-1]
    assert abs(z - zq) <= REL * max(q.total_weight, 1e-300)
    same_state(p, q, rng, kind)


@settings(max_examples=50, deadline=None)
@given(seed=seeds, kind=kinds)
def test_minor_loops_are_closed_and_congruent(seed, kind):
    """Cycling between the same two extrema after two different histories: each loop closes on
    itself, and the two loops are congruent (equal up to a vertical shift)."""
    rng = np.random.default_rng(seed)
    p = model(rng, kind)
    lo, hi = sorted(rng.uniform(-0.6, 0.6, 2))
    if hi - lo < 1e-3:
        hi = lo + 0.1
    leg_up = np.linspace(lo, hi, 37)[1:]
    leg_dn = np.linspace(hi, lo, 29)[1:]
    cycle = np.concatenate([leg_up, leg_dn])
    paths = []
    for _ in range(2):
        q = p.copy()
        # a random history, then a dominant maximum above hi, then down to lo
        h = rng.uniform(-1, 1, int(rng.integers(0, 30)))
        q.process(np.concatenate([h, [rng.uniform(hi + 0.05, 1.0), lo]]))
        y0 = q.output
        y1 = q.process(cycle)
        y2 = q.process(cycle)
        W = max(q.total_weight, 1e-300)
        assert abs(y1[-1] - y0) <= REL * W  # closed
        assert_close_to_peak(y2, y1, REL, scale=W)  # repeats itself
        paths.append(y1 - y0)
    assert_close_to_peak(paths[0], paths[1], REL, scale=W)  # congruent


@settings(max_examples=50, deadline=None)
@given(seed=seeds, kind=kinds, factor=st.integers(2, 7))
def test_rate_independence(seed, kind, factor):
    """A time-rescaled input (each step split into `factor` monotone sub-steps, plus plateaus)
    traces the same output path: at the original instants the outputs are equal."""
    rng = np.random.default_rng(seed)
    p = model(rng, kind)
    u = rng.uniform(-1.2, 1.2, int(rng.integers(2, 80)))
    y = p.copy().process(u)
    # each step a -> b becomes factor monotone sub-steps ending exactly at b, and every sample
    # may be held for a while (time stops): the same input path, another time axis
    fine, ends = [], []
    prev = None
    for x in u:
        steps = [x] if prev is None else list(prev + (x - prev) * np.arange(1, factor) / factor) + [x]
        for v in steps:
            fine.extend([v] * int(rng.integers(1, 3)))
        ends.append(len(fine) - 1)
        prev = x
    z = p.copy().process(np.array(fine))
    W = max(p.total_weight, 1e-300)
    assert_close_to_peak(z[ends], y, REL, scale=W)


@settings(max_examples=15, deadline=None)
@given(seed=seeds, n=st.integers(1, 6))
def test_density_converges_to_subdivided_relays(seed, n):
    rng = np.random.default_rng(seed)
    w = random_density(rng, n)
    if w.sum() == 0:
        w[0, 0] = 1.0
    u = np.concatenate([rng.uniform(-1.1, 1.1, 60), np.sin(np.linspace(0, 20, 200)) * np.linspace(1, 0.2, 200)])
    y = Preisach.from_density(w, -1.0, 1.0).process(u)
    errs = []
    for m in (4, 16):
        a, b, ww = subdivided_relays(w, -1.0, 1.0, m)
        errs.append(np.max(np.abs(RelayGrid(a, b, ww).process(u) - y)))
    W = w.sum()
    # first-order convergence in the sub-cell width h / m: the error shrinks about 4x, and is
    # at most about the mass of one sub-cell row and column (doubled: y = 2 mu - W)
    # (REL * W absorbs rounding when both errors are ~0, e.g. a model whose mass sits on cells
    # the input never splits)
    assert errs[1] <= 0.5 * errs[0] + REL * W
    line = max(w[i, :].sum() + w[:, i].sum() for i in range(n))
    assert errs[1] <= 4.0 * line / 16


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=st.integers(1, 8), initial=st.sampled_from(["negative", "positive", "demagnetised", "points"]))
def test_relay_basis_reproduces_from_density(seed, n, initial):
    rng = np.random.default_rng(seed)
    w = random_density(rng, n)
    init = rng.uniform(-1, 1, 5) if initial == "points" else initial
    u = np.concatenate([rng.uniform(-1.2, 1.2, 80), 0.9 * np.sin(np.linspace(0, 12, 300))])
    B = relay_basis(u, n, -1.0, 1.0, initial=init)
    assert B.shape == (u.size, n * (n + 1) // 2)
    assert np.all(np.abs(B) <= 1 + 1e-12)  # unit cells: +-1 up to rounding of the cell's mass
    y = Preisach.from_density(w, -1.0, 1.0, initial=init).process(u)
    # scale W (was floored at 1.0, an absolute 1e-12 for light densities; W = 0 means y = 0 exactly)
    assert_close_to_peak(B @ w[np.tril_indices(n)], y, REL, scale=w.sum())


def test_relay_basis_columns_are_unit_cells():
    """Each column is the response of its own cell alone (checked against subdivided relays)."""
    n = 3
    u = np.concatenate([np.linspace(-1, 1, 40), np.linspace(1, -0.3, 30), np.linspace(-0.3, 0.5, 20)])
    B = relay_basis(u, n, -1.0, 1.0)
    for c, (i, j) in enumerate(zip(*np.tril_indices(n))):
        w = np.zeros((n, n))
        w[i, j] = 1.0
        a, b, ww = subdivided_relays(w, -1.0, 1.0, 40)
        ref = RelayGrid(a, b, ww).process(u)
        # a unit cell against 40 x 40 subdivided relays: the first-order discretisation error of
        # the sub-cell rows (physical, relative to the cell's unit mass)
        assert np.max(np.abs(B[:, c] - ref)) < 0.06
