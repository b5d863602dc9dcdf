"""The streaming inverse of the Preisach operator (``Preisach.inverse`` -> ``InversePreisach``).

Exactness on densities (hypothesis over random densities with zero regions, grids, memories,
linear gains and targets: the forward operator fed the inputs gives the targets back), the
smallest input on relay sets (against a brute-force search on the relay-by-relay oracle),
clamping and its count, the streaming contract (chunking bitwise, state and pickle round trips,
copies), forward and inverse in step across chunks, and the errors.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import InversePreisach, Preisach
from reference import RelayGrid, relay_inverse

from _gil import assert_main_thread_runs_during

#: The issue's bound: P(inverse(y)) + g u == y within this fraction of the output span. The
#: error is rounding (the in-cell root and the key/input conversions), about 1e-15 of the span;
#: a target solved in the wrong cell or on the wrong branch misses by far more.
EXACT = 1e-9

seeds = st.integers(0, 2**32 - 1)


def random_density(rng, n):
    """Nonnegative weights with zero regions: random zero cells, a zero band of rows and one of
    columns (plateaus of the output along both directions)."""
    w = np.tril(rng.random((n, n)) ** 2)
    w[rng.random((n, n)) < 0.3] = 0.0
    if n > 2:
        r0 = int(rng.integers(0, n))
        w[r0 : r0 + int(rng.integers(1, max(2, n // 3))), :] = 0.0
        c0 = int(rng.integers(0, n))
        w[:, c0 : c0 + int(rng.integers(1, max(2, n // 3)))] = 0.0
    return np.tril(w)


def density_model(rng):
    n = int(rng.integers(1, 31))
    lo = float(rng.uniform(-3.0, 1.0))
    hi = lo + float(rng.uniform(0.1, 4.0))
    rev = rng.random(n) * 0.3 if rng.random() < 0.3 else None
    p = Preisach.from_density(random_density(rng, n), lo, hi, reversible=rev)
    # a random memory: the operator driven by a random input first (beyond the range at times)
    span = hi - lo
    p.process(rng.uniform(lo - 0.1 * span, hi + 0.1 * span, int(rng.integers(0, 12))))
    return p


def relay_model(rng):
    """Relays on a coarse grid of thresholds (ties between relays and with the inputs), some
    memoryless (alpha == beta), some of weight 0."""
    k = int(rng.integers(1, 25))
    x = rng.integers(-8, 9, k) / 8.0
    z = np.where(rng.random(k) < 0.2, x, rng.integers(-8, 9, k) / 8.0)
    w = np.where(rng.random(k) < 0.15, 0.0, rng.random(k))
    a, b = np.maximum(x, z), np.minimum(x, z)
    return a, b, w


def targets(rng, lo, hi, t):
    """Targets inside [lo, hi]: random jumps, slow stretches (small steps), repeats, the ends."""
    y = rng.uniform(lo, hi, t)
    slow = rng.random(t) < 0.5
    y[slow] = np.clip(np.cumsum(rng.normal(0.0, 0.002 * (hi - lo), t))[slow] + 0.5 * (lo + hi), lo, hi)
    y[rng.random(t) < 0.05] = lo
    y[rng.random(t) < 0.05] = hi
    rep = np.flatnonzero(rng.random(t) < 0.1)
    y[rep[rep > 0]] = y[rep[rep > 0] - 1]
    return y


@settings(max_examples=200, deadline=None)
@given(seed=seeds, gain=st.sampled_from([0.0, 0.0, 0.3, 5.0]))
def test_density_inverse_is_exact(seed, gain):
    """From a random memory, every target inside the reachable range is met: the forward
    operator fed the inverse's inputs returns the targets within 1e-9 of the span, with no
    clamping, inputs inside the range, and the same memory as the inverse."""
    rng = np.random.default_rng(seed)
    p = density_model(rng)
    inv = p.inverse(gain)
    lo, hi = inv.output_range
    span = hi - lo
    y = targets(rng, lo, hi, 300)
    u = inv.process(y)
    got = p.process(u) + gain * u
    err = float(np.max(np.abs(got - y)))
    # (an all-zero density has span 0 and must then give the targets, all 0, exactly)
    assert err <= EXACT * span, f"max error {err:.3g}, span {span:.3g}"
    ulo, uhi = p.input_range
    assert np.all((u >= ulo) & (u <= uhi))
    assert inv.clamped == 0
    np.testing.assert_array_equal(inv.state(), p.state())


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_chatter_merges_are_followed_exactly(seed):
    """With a chatter tolerance, reversals near an earlier extremum merge loops (the output
    jumps against the move); the inverse solves on the merged branch: exact, in step."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 30))
    p = Preisach.from_density(random_density(rng, n), -1.0, 1.0, chatter_tol=float(rng.uniform(0.01, 0.1)))
    inv = p.inverse()
    lo, hi = inv.output_range
    t = np.arange(1500)
    y = 0.5 * (lo + hi) + 0.4 * (hi - lo) * np.sin(0.07 * t) * np.exp(-t / 700) + 0.01 * (hi - lo) * rng.normal(size=t.size)
    u = inv.process(np.clip(y, lo, hi))
    assert np.max(np.abs(p.process(u) - np.clip(y, lo, hi))) <= EXACT * (hi - lo)
    np.testing.assert_array_equal(inv.state(), p.state())


def test_plateaus_take_the_smallest_move():
    """Mass in cells (3, 0) and (3, 3) of a 4 x 4 grid on [-1, 1]: the output is flat over
    whole cells. A target at the current output does not move the input; a target on a plateau
    is met at the plateau's near end."""
    w = np.zeros((4, 4))
    w[3, 0] = w[3, 3] = 1.0
    inv = Preisach.from_density(w, -1.0, 1.0).inverse()
    assert inv.process_sample(-2.0) == -1.0  # -W at u_min: no move
    # rising from -1 nothing switches until alpha row 3 begins at 0.5
    u = inv.process_sample(-2.0 + 1e-9)
    assert 0.5 <= u < 0.5 + 1e-6
    assert inv.process_sample(2.0) == 1.0
    # falling from 1: cell (3, 3) switches off over [0.5, 1], then 0 until column 0 at -0.5
    assert inv.process_sample(0.0) == pytest.approx(0.5, abs=1e-12)
    u_plateau = inv.input
    assert inv.process_sample(0.0) == u_plateau  # the same target again: no move
    assert inv.process_sample(-1.0) == pytest.approx(-0.75, abs=1e-12)  # half of column 0 down
    assert inv.clamped == 0


@settings(max_examples=80, deadline=None)
@given(seed=seeds)
def test_relays_give_the_smallest_input(seed):
    """Relay sets: each input equals the brute-force smallest move on the relay-by-relay oracle
    (kept in step by feeding it the same inputs); targets at reachable levels are met exactly,
    and between levels the output passes the target (rising) or falls below it (falling)."""
    rng = np.random.default_rng(seed)
    a, b, w = relay_model(rng)
    p = Preisach.from_relays(a, b, w)
    grid = RelayGrid(a, b, w)
    drive = rng.uniform(-1.2, 1.2, int(rng.integers(0, 8)))
    p.process(drive)
    grid.process(drive)
    inv = p.inverse()
    ylo, yhi = inv.output_range
    ulo, uhi = inv.input_range
    slack = 1e-12 * (yhi - ylo)
    for t in range(60):
        if rng.random() < 0.6:
            # a reachable level: the output of a probe at a random input
            y = float(p.copy().process([rng.uniform(ulo - 0.2, uhi + 0.2)])[0])
        else:
            y = float(rng.uniform(ylo, yhi))
        u0 = inv.input
        expected = relay_inverse(grid, u0, y, ulo, uhi, slack)
        u = inv.process_sample(y)
        assert u == expected, f"target {y}: {u} vs brute force {expected} (from {u0})"
        out = float(p.process([u])[0])
        assert float(grid.process([u])[0]) == pytest.approx(out, abs=1e-12 * max(1.0, yhi))
    assert inv.clamped == 0
    np.testing.assert_array_equal(inv.state(), p.state())


def test_relay_levels_are_met_exactly_and_steps_passed():
    """Three relays: the levels -3, -1, 1, 3 (rising through alpha 0, 0.5, ...)."""
    p = Preisach.from_relays([0.5, 0.0, 0.2], [-0.5, 0.0, -0.7], [1.0, 2.0, 0.5])
    inv = p.inverse()
    # rising from negative saturation: the memoryless relay (weight 2) at 0, then 0.2, then 0.5
    assert inv.process_sample(-3.5 + 4.0) == 0.0  # level 0.5 at u = 0
    assert inv.process_sample(0.6) == 0.2  # between levels 0.5 and 1.5: the step at 0.2
    assert inv.process_sample(3.5) == 0.5
    # falling: the memoryless relay drops just below 0, the others at their betas
    assert inv.process_sample(-0.5) == np.nextafter(0.0, -1.0)
    assert inv.process_sample(-3.5) == -0.7


@pytest.mark.parametrize("kind", ["density", "relays"])
def test_out_of_reach_targets_clamp_and_count(kind):
    if kind == "density":
        p = Preisach.uniform(-2.0, 1.0, n=12, total=3.0)
    else:
        p = Preisach.from_relays([0.5, 0.2], [-0.5, -0.9], [1.0, 2.0])
    inv = p.inverse(0.5)
    (ylo, yhi), (ulo, uhi) = inv.output_range, inv.input_range
    assert ylo == pytest.approx(-p.total_weight + 0.5 * ulo) and yhi == pytest.approx(p.total_weight + 0.5 * uhi)
    u = inv.process([yhi + 1.0, yhi + 1e300, yhi - 0.1, ylo - 2.0, ylo - 1e-3, ylo])
    assert u[0] == uhi and u[1] == uhi and u[3] == ulo and u[4] == ulo and u[5] == ulo
    assert ulo < u[2] < uhi
    assert inv.clamped == 4
    # the ends themselves are reached, not clamped (within 1e-12 of the span of them)
    inv.process([yhi, yhi - 1e-14 * (yhi - ylo), ylo])
    assert inv.clamped == 4
    inv.reset()
    assert inv.clamped == 0
    np.testing.assert_array_equal(inv.state(), p.state())


@settings(max_examples=40, deadline=None)
@given(seed=seeds, kind=st.sampled_from(["density", "relays"]))
def test_any_chunking_gives_the_same_inputs_bitwise(seed, kind):
    rng = np.random.default_rng(seed)
    p = density_model(rng) if kind == "density" else Preisach.from_relays(*relay_model(rng))
    gain = float(rng.choice([0.0, 0.7]))
    lo, hi = p.inverse(gain).output_range
    y = targets(rng, lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 400)
    whole = p.inverse(gain)
    u = whole.process(y)
    chunked = p.inverse(gain)
    parts, i = [], 0
    while i < y.size:
        n = int(rng.integers(0, 40))
        if n == 1 and rng.random() < 0.5:
            parts.append(np.array([chunked.process_sample(float(y[i]))]))
        else:
            parts.append(chunked.process(y[i : i + n]))
        i += n
    np.testing.assert_array_equal(np.concatenate(parts), u)
    assert chunked.clamped == whole.clamped
    np.testing.assert_array_equal(chunked.state(), whole.state())
    # reset goes back to the operator's initial state (not the memory copied at inverse()):
    # the same as an inverse made on the operator after its own reset
    whole.reset()
    fresh = p.copy()
    fresh.reset()
    np.testing.assert_array_equal(whole.process(y), fresh.inverse(gain).process(y))


def test_forward_and_inverse_stay_in_step_across_chunks():
    """A forward operator fed the inverse's inputs chunk by chunk returns the targets and holds
    the inverse's memory after every chunk; its state restores a fresh inverse."""
    p = Preisach.gaussian(-1.0, 1.0, n=50)
    p.process([0.7, -0.4, 0.3])
    inv = p.inverse()
    fwd = p.copy()
    rng = np.random.default_rng(4)
    y = 0.8 * np.sin(np.linspace(0, 30, 3000)) * p.total_weight + 0.05 * rng.normal(size=3000)
    y = np.clip(y, -0.99, 0.99)
    for k in range(0, y.size, 317):
        u = inv.process(y[k : k + 317])
        np.testing.assert_allclose(fwd.process(u), y[k : k + 317], rtol=0, atol=EXACT * 2 * p.total_weight)
        np.testing.assert_array_equal(fwd.state(), inv.state())
    other = p.inverse()
    other.set_state(fwd.state())
    np.testing.assert_array_equal(other.process(y[:100]), inv.process(y[:100]))


@pytest.mark.parametrize("kind", ["density", "relays"])
def test_state_pickle_and_copies_round_trip(kind):
    if kind == "density":
        p = Preisach.gaussian(-1.0, 1.0, n=30, initial="demagnetised")
    else:
        p = Preisach.from_relays([0.5, 0.0, 0.2], [-0.5, 0.0, -0.7], [1.0, 2.0, 0.5], initial="positive")
    inv = p.inverse(0.2)
    lo, hi = inv.output_range
    y = np.linspace(lo - 0.5, hi, 50)
    inv.process(y[:20])
    assert inv.clamped > 0
    s = inv.state()
    s_copy = s.copy()
    rest = inv.copy().process(y[20:])
    # state() is a copy: changing it changes nothing
    s[...] = 0.0
    twin = p.inverse(0.2)
    twin.set_state(s_copy)
    np.testing.assert_array_equal(twin.process(y[20:]), rest)
    for other in (pickle.loads(pickle.dumps(inv)), copy.deepcopy(inv), copy.copy(inv), inv.copy()):
        assert isinstance(other, InversePreisach)
        assert other.clamped == inv.clamped and other.linear_gain == 0.2
        np.testing.assert_array_equal(other.process(y[20:]), rest)
        # reset after a round trip goes to the operator's initial state
        other.reset()
        np.testing.assert_array_equal(other.state(), p.state())
    # the copies were independent of inv
    np.testing.assert_array_equal(inv.process(y[20:]), rest)
    # operator() is a copy holding the inverse's memory
    op, held = inv.operator(), inv.state()
    np.testing.assert_array_equal(op.state(), held)
    op.process(list(inv.input_range))
    np.testing.assert_array_equal(inv.state(), held)


def test_reset_goes_to_the_operators_initial_state_not_the_copied_memory():
    p = Preisach.uniform(-1.0, 1.0, n=10)
    p.process([0.9, -0.5])
    inv = p.inverse()
    assert inv.state().tolist() == [0.9, -0.5]
    inv.reset()
    assert inv.state().tolist() == []  # negative saturation, where p.reset() goes


def test_linear_gain_makes_the_branch_strictly_monotone():
    """With g > 0 every target in the range has exactly one input on the branch: relays are met
    exactly inside a level too, and densities with zero regions lose their plateaus."""
    p = Preisach.from_relays([0.5, 0.2], [-0.5, -0.9], [1.0, 2.0])
    inv = p.inverse(2.0)
    lo, hi = inv.output_range
    assert (lo, hi) == (-3.0 - 1.8, 3.0 + 1.0)
    # rising from u = -0.9 (P = -3) the level rises as -3 + 2u up to -2.6, where the relay of
    # alpha 0.2 jumps it to 1.4: targets on the way are met exactly, one inside the jump at 0.2
    y = np.linspace(lo, -2.6, 40, endpoint=False)
    u = inv.process(y)
    np.testing.assert_allclose(p.copy().process(u) + 2.0 * u, y, rtol=0, atol=1e-12 * (hi - lo))
    assert np.all(np.diff(u) > 0)
    assert inv.process_sample(0.0) == 0.2
    # falling back to 0.0 - 0.2 = -0.2: inside the level (-0.9, 0.2], met at u = -0.6
    assert inv.process_sample(-0.2) == pytest.approx(-0.6, abs=1e-12)
    w = np.zeros((5, 5))
    w[4, 0] = 1.0
    inv = Preisach.from_density(w, 0.0, 1.0).inverse(0.1)
    u = inv.process([-1.0 + 0.05])  # on the flat part of P: the linear part alone
    assert u[0] == pytest.approx(0.5, abs=1e-12)


def test_bad_input_raises_and_leaves_the_state():
    p = Preisach.gaussian(-1.0, 1.0, n=20)
    inv = p.inverse()
    inv.process([0.1, -0.2])
    before, count = inv.state(), inv.clamped
    for bad, idx in (([0.1, np.nan, 0.2], 1), ([np.inf], 0), (np.array([0.0, 0.0, -np.inf]), 2)):
        with pytest.raises(ValueError, match=rf"y_target\[{idx}\]"):
            inv.process(bad)
    with pytest.raises(ValueError, match=r"y_target"):
        inv.process(np.full(5000, np.nan))  # a long block (the GIL-free path) checks first too
    with pytest.raises(ValueError, match="y_target"):
        inv.process_sample(float("nan"))
    with pytest.raises(TypeError, match="y_target"):
        inv.process_sample("0.1")
    with pytest.raises(ValueError, match="y_target"):
        inv.process(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="out"):
        inv.process([0.1, 0.2], out=np.zeros(3))
    with pytest.raises(ValueError, match="state"):
        inv.set_state([0.5, 0.6])  # not alternating dominant extrema
    with pytest.raises(ValueError, match="state"):
        inv.set_state([2.0])  # outside the range
    np.testing.assert_array_equal(inv.state(), before)
    assert inv.clamped == count
    for g in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="linear_gain"):
            p.inverse(g)
    with pytest.raises(TypeError, match="linear_gain"):
        p.inverse("1")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="Preisach.inverse"):
        InversePreisach(object())


def test_out_and_in_place():
    p = Preisach.gaussian(-1.0, 1.0, n=20)
    y = np.linspace(-0.5, 0.5, 30)
    ref = p.inverse().process(y)
    inv = p.inverse()
    buf = np.empty(30)
    assert inv.process(y, out=buf) is buf
    np.testing.assert_array_equal(buf, ref)
    inv = p.inverse()
    z = y.copy()
    inv.process(z, out=z)  # in place
    np.testing.assert_array_equal(z, ref)
    inv = p.inverse()
    np.testing.assert_array_equal(inv.process(list(y)), ref)  # coerced
    assert inv.process(np.zeros(0)).shape == (0,)


def test_gil_released_during_long_blocks():
    p = Preisach.gaussian(-1.0, 1.0, n=60)
    y = 0.9 * np.sin(np.linspace(0, 400, 1_500_000)) * p.total_weight
    inv = p.inverse()
    assert_main_thread_runs_during(lambda: inv.process(y))


@pytest.mark.parametrize("n", [0, 1, 50, 3000])
def test_in_place_targets_are_read_before_they_are_written(n) -> None:
    # out=y_target, an empty view included (found by the fuzz target: numpy says empty views
    # share no memory, the native borrow check still sees one)
    p = Preisach.gaussian(-1.0, 1.0, n=20)
    y = np.random.default_rng(n).uniform(-0.5, 0.5, n)
    want = p.inverse().process(y.copy())
    buf = y.copy()
    got = p.inverse().process(buf, out=buf)
    assert got is buf
    np.testing.assert_array_equal(got, want)
    b = np.zeros(4)
    assert p.inverse().process(b[:0], out=b[0:0]).shape == (0,)


def test_n_cells_counts_the_models_parameters() -> None:
    assert Preisach.uniform(-1.0, 1.0, n=4).n_cells == 10
    assert Preisach.from_relays([0.5, 1.0, 1.5], [0.0, 0.0, 0.5], [1.0, 1.0, 1.0]).n_cells == 3
    assert pickle.loads(pickle.dumps(Preisach.gaussian(-1.0, 1.0, n=7))).n_cells == 28
