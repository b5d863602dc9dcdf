"""Restored states, weights and coefficients that could overflow are refused; what is accepted
stays finite.

A finite but huge filter memory (1e308 through `set_state` or a pickle) used to turn every later
output into inf and NaN, and so did Preisach weights whose total (or twice it, the output's swing)
overflows. Now every filter's `set_state` holds each memory value to a limit derived from its
coefficients (rust/core/src/headroom.rs; stated in the message), weights are held to a finite
doubled total, and constructors refuse coefficients whose gain would overflow on accepted
inputs. The property checked throughout: either a ValueError naming the argument, with the
object left as it was, or every later output and state is finite for accepted inputs (up to
1e150; the worst signs and periods for a resonance included).

Variable phasers are fuzzed with tables of nearby designs (what a design procedure gives): the
guarantee is per coefficient set, and designs far apart switched by the estimator can grow
without bound from the zero state already (docs/filters.md).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from phaserkit import Plant, Preisach
from phaserkit.closedloop import pi_filter
from phaserkit.filters import HilbertPhaser, PDPhaser, SosFilter, VariablePhaser

U = 1e150  # the largest input of a linear filter (_native.LINEAR_MAX)
SETTINGS = dict(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Finite values of every kind a hostile state holds, beside fractions of the limits.
HOSTILE = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e308, -1e308, 1.7976931348623157e308, 1e200, -1e160, 1e156, 1e150, 5e-324, -0.0, 1.0]),
)


def _resonant_sos(rng: np.random.Generator, n: int, rmax: float = 0.9995) -> np.ndarray:
    """n stable sections, poles up to radius rmax, numerators spread over 1e-3..1e3."""
    rows = []
    for _ in range(n):
        r, th = rng.uniform(0.0, rmax), rng.uniform(0.0, np.pi)
        rows.append([*(rng.normal(size=3) * 10 ** rng.uniform(-3, 3)), 1.0, -2 * r * np.cos(th), r * r])
    return np.array(rows)


def _inputs(rng: np.random.Generator, n: int = 1500) -> list:
    """Accepted inputs that drive a filter hardest: full scale, random signs, square waves."""
    out = [np.full(n, U), U * np.sign(rng.normal(size=n)), np.clip(rng.normal(size=n) * 10 ** rng.uniform(-300, 150), -U, U)]
    for period in rng.integers(2, 2000, size=3):
        out.append(U * np.sign(np.sin(2 * np.pi * (np.arange(n) + 0.5) / period)))
    return out


def _memory(f):
    s = f.state()
    return s.linear if isinstance(f, Plant) else np.ravel(s)


def _set(f, s):
    f.set_state(type(f.state())(linear=s, hysteresis=f.state().hysteresis) if isinstance(f, Plant) else s)


def _refused_or_finite(f, s, rng, offset=0):
    """set_state(s): refused naming `state` with the object unchanged, or accepted and then
    finite for the hardest accepted inputs (the state it leaves accepted again)."""
    before = _memory(f).copy()
    try:
        _set(f, s)
    except ValueError as e:
        assert str(e).startswith("state"), e
        np.testing.assert_array_equal(_memory(f), before)
        return False
    # (a phaser without an estimator checks its five values but keeps zeros there)
    np.testing.assert_array_equal(_memory(f)[offset:], np.ravel(s)[offset:])
    for x in _inputs(rng):
        y = f.process(x)
        assert np.all(np.isfinite(y)) and np.all(np.isfinite(_memory(f))), (f, s)
    _set(f, _memory(f))  # what processing leaves is a state this filter accepts
    return True


def _makers():
    amps = [0.2, 0.5, 1.0]

    def variable(rng, structure):
        # nearby designs: the same sections with poles and zeros moved by a few per cent
        n = int(rng.integers(1, 4))
        r, th = rng.uniform(0.0, 0.999, n), rng.uniform(0.0, np.pi, n)
        b = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-3, 3, (n, 1))
        tab = []
        for j in range(len(amps)):
            rj, tj = r * (1 - 0.001 * j), th * (1 + 0.02 * j)
            tab.append(np.column_stack([b * (1 + 0.05 * j), np.ones(n), -2 * rj * np.cos(tj), rj * rj]))
        est = ["instantaneous", "peak", "reversal"][int(rng.integers(3))]
        return VariablePhaser(amps, tab, estimator=est, fs=100.0, structure=structure)

    def plant(rng):
        poles = -(10 ** rng.uniform(-1, 3, int(rng.integers(1, 5))))
        zeros = -(10 ** rng.uniform(-1, 3, int(rng.integers(0, len(poles) + 1))))
        return Plant(1000.0, linear=(zeros, poles, 10 ** rng.uniform(-3, 6)))

    return {
        "sos": lambda rng: SosFilter(_resonant_sos(rng, int(rng.integers(1, 5)))),
        "variable-df1": lambda rng: variable(rng, "df1"),
        "variable-df2": lambda rng: variable(rng, "df2"),
        "variable-tdf2": lambda rng: variable(rng, "tdf2"),
        "hilbert": lambda rng: HilbertPhaser(rng.uniform(-80, 80), 2 * int(rng.integers(1, 60)) + 1),
        "pd": lambda rng: PDPhaser(rng.uniform(-80, 80), 10 ** rng.uniform(-2, 2), 1000.0, exact=bool(rng.integers(2))),
        "plant": plant,
    }


MAKERS = _makers()


def _estimator_part(data):
    """Five estimator values: valid ones mostly, hostile magnitudes sometimes."""
    amp = data.draw(st.one_of(st.floats(0.0, 10.0), HOSTILE.map(abs)))
    hi, lo = data.draw(HOSTILE), data.draw(HOSTILE)
    return [amp, hi, lo, data.draw(st.sampled_from([-1.0, 0.0, 1.0])), data.draw(st.sampled_from([0.0, 1.0]))]


@pytest.mark.parametrize("name", sorted(MAKERS))
@settings(**SETTINGS)
@given(seed=st.integers(0, 2**32 - 1), data=st.data())
def test_hostile_states_are_refused_or_stay_finite(name, seed, data):
    rng = np.random.default_rng(seed)
    f = MAKERS[name](rng)
    f.process(rng.normal(size=50))
    lim = np.asarray(f._native.state_limits())
    offset = 0 if name in ("sos", "plant") else 5
    mem = [
        data.draw(st.one_of(HOSTILE, st.floats(-1.0, 1.0).map(lambda t, m=m: t * m), st.floats(-2.0, 2.0).map(lambda t, m=m: t * m)))
        for m in lim[offset:]
    ]
    s = np.array((_estimator_part(data) if offset else []) + mem)
    if name == "sos":
        s = s.reshape(-1, 2)
    _refused_or_finite(f, s, rng, offset)


@pytest.mark.parametrize("name", sorted(MAKERS))
@settings(**SETTINGS)
@given(seed=st.integers(0, 2**32 - 1))
def test_states_at_the_limits_stay_finite(name, seed):
    # The corner of the accepted box, in a random direction, pulled in until it is accepted
    # (a fixed filter also bounds the values together): the hardest states that are accepted.
    rng = np.random.default_rng(seed)
    f = MAKERS[name](rng)
    lim = np.asarray(f._native.state_limits())
    offset = 0 if name in ("sos", "plant") else 5
    corner = lim[offset:] * rng.choice([-1.0, 1.0], size=lim.size - offset) * rng.uniform(0.5, 1.0, lim.size - offset)
    est = [1e156, -1e156, 1e156, 1.0, 1.0] if offset else []
    for scale in 0.8 ** np.arange(60):
        s = np.array(est + list(corner * scale))
        if _refused_or_finite(f, s.reshape(-1, 2) if name == "sos" else s, rng, offset):
            break
    else:
        pytest.fail(f"{name}: no state along the corner's direction accepted")


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_the_issue_s_state_of_1e308_is_refused_and_pickles_too(name):
    rng = np.random.default_rng(17)
    f = MAKERS[name](rng)
    f.process(rng.normal(size=100))
    before = _memory(f).copy()
    s = before.copy()
    s[0 if name in ("sos", "plant") else 5] = 1e308  # the first memory value, after an estimator's five
    with pytest.raises(ValueError, match=r"^state( linear)?\[\d+\]: \|value\| must be <= [0-9.e+]+ \(.*\), got 1e\+308$"):
        _set(f, s.reshape(-1, 2) if name == "sos" else s)
    np.testing.assert_array_equal(_memory(f), before)
    # unpickling goes through the same check
    if name == "plant":
        fn, args = f.__reduce__()
        *rest, state = args
        with pytest.raises(ValueError, match=r"^state linear"):
            fn(*rest, type(state)(linear=s, hysteresis=state.hysteresis))
    else:
        d = dict(f.__getstate__(), state=s.reshape(-1, 2) if name == "sos" else s)
        with pytest.raises(ValueError, match=r"^state\["):
            object.__new__(type(f)).__setstate__(d)
    # and an ordinary pickle round trip goes on bitwise
    h = pickle.loads(pickle.dumps(f))
    x = rng.normal(size=300)
    np.testing.assert_array_equal(h.process(x), f.process(x))


def test_the_issue_s_constructor_examples_are_refused():
    with pytest.raises(ValueError, match=r"^weight\[0\]: .*must be <= 4\.49e\+307.*got 1e\+308"):
        Preisach.from_relays([1.0], [0.0], [1e308])
    with pytest.raises(ValueError, match=r"^weight\[0\]: "):
        Preisach.from_relays([1.0, 2.0], [0.0, 0.0], [1.7e308, 1.7e308])
    with pytest.raises(ValueError, match=r"^weight\[1\]: the running total of the weights reaches inf"):
        Preisach.from_relays([1.0, 2.0], [0.0, 0.0], [4e307, 1.7e308])
    for exact in (True, False):
        with pytest.raises(ValueError, match=r"^f0_hz, rolloff_hz, fs: the weights .* are not finite"):
            PDPhaser(45.0, 4.995e299, 1e300, exact=exact)
    with pytest.raises(ValueError, match=r"^total: must be <= 4\.49e\+307"):
        Preisach.gaussian(0.0, 1.0, n=8, total=1e308)
    with pytest.raises(ValueError, match=r"^total: must be <= 4\.49e\+307"):
        Preisach.uniform(0.0, 1.0, n=8, total=1e308)
    with pytest.raises(ValueError, match=r"^reversible\[1\]: the running total of the reversible masses"):
        Preisach.from_density(np.eye(3), 0.0, 1.0, reversible=[1e307, 4e307, 0.0])
    with pytest.raises(ValueError, match=r"^reversible\[0\]: the running total of the cell masses and then the reversible"):
        Preisach.from_density(np.eye(3) * 1.4e307, 0.0, 1.0, reversible=[1e307, 0.0, 0.0])


@settings(**SETTINGS)
@given(
    weights=st.lists(st.one_of(st.floats(0.0, 1e308), st.sampled_from([1.7e308, 4.49e307, 2.2e307, 1.0, 0.0])), min_size=1, max_size=6),
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["relays", "density", "reversible"]),
)
def test_hostile_weights_are_refused_or_give_finite_outputs(weights, seed, kind):
    rng = np.random.default_rng(seed)
    w = np.array(weights)
    arg = {"relays": "weight", "density": "weights", "reversible": "reversible"}[kind]
    try:
        if kind == "relays":
            beta = rng.uniform(-1, 1, w.size)
            # some relays memoryless (alpha == beta), the others with a loop
            p = Preisach.from_relays(beta + rng.uniform(0, 1, w.size) * (rng.random(w.size) < 0.8), beta, w)
        elif kind == "density":
            p = Preisach.from_density(np.diag(w), -1.0, 1.0)
        else:
            p = Preisach.from_density(np.eye(w.size), -1.0, 1.0, reversible=w)
    except ValueError as e:
        assert str(e).startswith(f"{arg}[") and "must be <= 4.49e+307" in str(e), e
        with np.errstate(over="ignore"):
            assert np.sum(w) + (w.size if kind == "reversible" else 0) > 4e307
        return
    total = p.total_weight
    assert np.isfinite(2 * total)
    for u in (np.clip(rng.normal(size=500), -1, 1) * 10 ** rng.uniform(-3, 308), np.array([1e308, -1e308, 0.5, -0.5, 1e308])):
        y = p.process(u)
        assert np.all(np.isfinite(y)) and np.all(np.abs(y) <= total * (1 + 1e-12))
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(q.state(), p.state())
    y = q.process(np.array([0.3, -2.0, 2.0]))
    assert np.all(np.isfinite(y))


@settings(**SETTINGS)
@given(seed=st.integers(0, 2**32 - 1), gain_exp=st.floats(0.0, 300.0))
def test_huge_coefficients_are_refused_or_stay_finite(seed, gain_exp):
    # Constructors: a gain that would overflow on inputs up to 1e150 is refused naming the
    # coefficients; an accepted one is finite on the hardest accepted inputs.
    rng = np.random.default_rng(seed)
    g = 10.0**gain_exp
    sos = _resonant_sos(rng, int(rng.integers(1, 4)))
    sos[0, :3] *= g
    cases = [
        ("sos", lambda: SosFilter(sos)),
        ("sos_table", lambda: VariablePhaser([0.5, 1.0], [sos, sos], estimator="reversal")),
        ("linear", lambda: Plant(100.0, linear=([], [-3.0, -40.0], g))),
        ("window", lambda: HilbertPhaser(30.0, 21, window=np.full(21, g))),
    ]
    for arg, make in cases:
        try:
            f = make()
        except ValueError as e:
            assert str(e).startswith(f"{arg}: "), e
            assert g > 1e100, (arg, g, e)  # no filter of ordinary gain is refused
            continue
        for x in _inputs(rng, 800):
            y = f.process(x)
            assert np.all(np.isfinite(y)) and np.all(np.isfinite(_memory(f))), (arg, g)


def test_plant_inputs_and_stage_bounds():
    # A linear part takes inputs up to 1e150 (like the filters); saturation bounds it instead,
    # and the hysteresis alone takes any finite input. Stage bounds stay within +-1e150.
    lin = Plant(1000.0, linear=([1.0, 2.0, 3.0], [1e-3, 0.1, 1.0]))
    lin.process(np.array([0.1, 0.2]))
    before = lin.state().linear.copy()
    with pytest.raises(ValueError, match=r"^u\[1\]: \|value\| must be <= 1e150"):
        lin.process(np.array([0.0, 1e308, 0.0]))
    with pytest.raises(ValueError, match=r"^u\[0\]: "):
        lin.process_sample(-1e151)
    np.testing.assert_array_equal(lin.state().linear, before)
    assert np.all(np.isfinite(lin.process(np.array([U, -U, U]))))
    sat = Plant(1000.0, linear=([1.0, 2.0, 3.0], [1e-3, 0.1, 1.0]), input_saturation=(-1.0, 1.0), input_deadband=0.1)
    assert np.all(np.isfinite(sat.process(np.array([1e308, -1e308]))))
    hyst = Plant(1000.0, hysteresis=Preisach.uniform(-1.0, 1.0, n=5), output_deadband=(-U, -U))
    assert np.all(np.isfinite(hyst.process(np.array([1.7e308, -1.7e308]))))
    for stage in ("input_saturation", "output_saturation", "input_deadband", "output_deadband"):
        with pytest.raises(ValueError, match=f"^{stage}: bounds must lie within"):
            Plant(1000.0, linear=1.0, **{stage: (-1e200, 1e200)})


def test_estimator_values_and_initial_amplitude_are_input_scale():
    f = VariablePhaser([0.5, 1.0], [[[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]] * 2, estimator="peak", fs=100.0)
    before = f.state()
    for i in (0, 1, 2):
        s = before.copy()
        s[i] = 1e157
        with pytest.raises(ValueError, match=rf"^state\[{i}\]: \|value\| must be <= 1e\+156 \(the amplitude estimate"):
            f.set_state(s)
        np.testing.assert_array_equal(f.state(), before)
    with pytest.raises(ValueError, match=r"^initial_amplitude: must be <= 1e\+150"):
        VariablePhaser([0.5, 1.0], [[[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]] * 2, estimator="peak", fs=100.0, initial_amplitude=1e300)
    # envelopes at the limit, the widest accepted inputs: the estimate stays finite
    s = before.copy()
    s[:5] = [1e156, 1e156, -1e156, 0.0, 1.0]
    f.set_state(s)
    y = f.process(np.array([U, -U] * 50))
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(f.state()))


@pytest.mark.parametrize("structure", ["df2", "tdf2"])
def test_values_a_structure_does_not_use_must_be_zero(structure):
    f = VariablePhaser([0.5, 1.0], [[[1.0, 0.2, 0.0, 1.0, -0.5, 0.1]]] * 2, structure=structure)
    s = f.state()
    s[5 + 2] = 1.0
    with pytest.raises(ValueError, match=rf"^state\[7\]: must be 0 \(the {structure} structure"):
        f.set_state(s)


def test_marginal_filters_keep_input_scale_states():
    # An integrator (the loop filter's integral action) has no input bound on its state: it is
    # held to 1e6 times the largest input, and what the loop filter reaches round-trips. Its pole
    # may round a hair inside the unit circle (integral and roll-off together): the same.
    for f in (
        SosFilter(ss.zpk2sos(*ss.bilinear_zpk([-2 * np.pi * 0.1], [0.0], 1.0, 20.0))),
        pi_filter(20.0, integral_hz=0.1, rolloff_hz=1.0),
    ):
        f.process(np.ones(10_000))
        f.set_state(f.state())
        s = f.state()
        s[0, 0] = 2e156
        with pytest.raises(ValueError, match=r"^state\[0\]: \|value\| must be <= 1e\+156 \(this filter is not stable"):
            f.set_state(s)


# Found by the fuzz target after the bounds met the subnormal rule (seed 7). Designs with zero or
# tiny coefficients (-7.6e-286, a chain nearly cut in two) were balanced to scales 1e190 apart,
# the box of limits then looked like an overflow and shrank to 0 for values that carry inputs;
# and a subnormal coefficient (1.3e-313, zero to the arithmetic) made the limits NaN.
_FINDING_2_TABLE = bytes.fromhex(
    "2c49f9ffdbff0440544a043f91d30c406a2fc32cee0a0140000000000000f03fc17ba99730e3e43f54ef31a1ecc2c42e"
    "72b8e0a89e6812c0000000000000b03c32aff02a60d09b10000000000000f03f45d067ad6696d53f34188e2d679665be"
    "5084bf4720aee1bf3374456434a1a09574924babbc100840000000000000f03fe85c1b27b462ba3fc022f852a879b605"
    "3c8214bb52c7ff3fe72f9609dd7701c00079cacb33a1ed3f000000000000f03ff36764eab794041b0000000000000000"
    "fc4ef616e161ff3f9418704e945ec71b000000000000d03f000000000000f03f01000000000000000000000000000000"
    "08985677e3ec0b40e87474fb6267ebbff096870a19590f40000000000000f03ffd0dbe969e37e03f89d77dda8ee3c33f"
    "79e9263108acac3ff10f13fdec3913c020a055b93bcbe8bf000000000000f03fd2d3ea8d6a5a9d160000000000000000"
    "2fa3a131e20403c0000000000000f8bf0000000000001040000000000000f03f00292135b3b381bf157620bed467efbf"
    "f89e67b3a014f2bf00000000000010c055f7d4c9761a9e83000000000000f03f0451a7d18178c33f456df006a9c690b4"
    "2444227eb14b0740de68237a3322134006ff2275fb8200c0000000000000f03f86045a2dcebc32a60000000000000080"
    "0d6a2e9008c16e1484c6e7e93db213c08c37c495af9a10c0000000000000f03fa9896cf22ffde5bf7eb556d2ffb9d53f"
    "f568ab95015be99b101012cac9e0d1bf61d635d4a73ba3ad000000000000f03ff30cc36dc091eb3f12223483736603bd"
    "bd38d8975904de16dc1ca61b5e4e0740840e564f7de8febf000000000000f03fd81684ee0cfffebfdc45fa5de4c2ee3f"
    "000000000000f83fe6e8513338f511c000e377a3d2e4a0bf000000000000f03f2cb32453abd4ce3fc520108f0cf3c13f"
    "fcdf3e103e530640592d3b29d9be02c0008095c1c81f79bf000000000000f03f0c2121d85629e3bff391eab5c14cb4bf"
    "9dc8973ba9a20904ac6240e5777d0bc0422b93798ce51340000000000000f03f9f03777b241703800000000000000000"
)


def _phasers_with_tiny_coefficients():
    tiny = [[[0.0, 0.0, 0.0, 1.0, -0.0, 0.0], [0.0, 0.0, -7.632938828445395e-286, 1.0, -0.0, 0.0]],
            [[0.0, 0.0, 0.0, 1.0, -0.0, 0.0], [0.0, 0.0, 0.0, 1.0, -0.0, 0.0]]]
    table = np.frombuffer(_FINDING_2_TABLE, dtype="<f8").reshape((4, 4, 6)).copy()
    return [
        VariablePhaser([0.0, 8.308145578291434], tiny, estimator="reversal", interp="linear", structure="df1"),
        VariablePhaser([0.0, 0.9641, 5.448788592150016, 9.793226289171347], table, estimator="reversal", fs=100.0,
                       attack_s=0.0, interp="linear", structure="df1"),
    ]


@pytest.mark.parametrize("which", [0, 1])
def test_a_phaser_takes_back_its_own_state_whatever_its_coefficients(which):
    f = _phasers_with_tiny_coefficients()[which]
    f.process_sample(-95.0)
    f.process(np.random.default_rng(0).standard_normal(2048))
    s = f.state()
    f.set_state(s)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(f)).state(), s)
    # a past input (x1 of the first section) is held to the input scale at least, not to 0
    lim = np.asarray(f._native.state_limits())
    assert np.all(np.isfinite(lim)) and lim[5] >= 1e156, lim[:9]
    s[5] = 1e150
    f.set_state(s)
    y = f.process(np.full(200, U))
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(f.state()))


_SUBNORMAL_SOS = [
    [[0.0, 0.0, 0.0, 1.0, -0.0, 0.0], [0.0, 0.0, 0.0, 1.0, -0.6040139767035798, 1.34397570973e-313],
     [-0.5, 0.0, 0.0, 1.0, -0.05908809930306258, 0.0], [0.0, 0.0, 0.0, 1.0, -0.0, 0.0], [0.0, 0.0, 0.0, 1.0, -0.0, 0.0]],
    [[-1.3844679333874406, 1.6308174413651608, -1.906831490876702e-160, 1.0, -3.0371484069461875e-33, 2.3060676114539412e-66],
     [-3.6347382049141874, 5.0, -1.2581607588331057e-213, 1.0, -0.6040139767035798, 1.34397570973e-313],
     [-0.5, -1.1125369292536007e-308, 2.5835804704881005, 1.0, -0.9571525617135124, 0.05306492213546017],
     [5.960464477539063e-08, 2.4735953403631052, -4.373090226581091, 1.0, -1.2044206050774728, 0.36265724848379643],
     [-1.967957195102616, 2.220446049250313e-16, 2.022283912320332, 1.0, -0.597025007406027, 0.014145817227495132]],
]


@pytest.mark.parametrize("which", [0, 1])
def test_a_subnormal_coefficient_counts_as_zero_in_the_limits(which):
    sos = np.array(_SUBNORMAL_SOS[which])
    f = SosFilter(sos)
    zeroed = sos.copy()
    zeroed[np.abs(zeroed) < 2.2250738585072014e-308] = 0.0
    lim = np.asarray(f._native.state_limits())
    assert np.all(np.isfinite(lim)) and np.all(lim >= 1e156), lim
    np.testing.assert_array_equal(lim, np.asarray(SosFilter(zeroed)._native.state_limits()))
    f.set_state(f.state())
    f.process(np.random.default_rng(1).standard_normal(600) * 10.0)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(f)).state(), f.state())
    s = f.state()
    s[0, 0] = 1e308
    with pytest.raises(ValueError, match=r"^state\[0\]: \|value\| must be <= [0-9.]+e\+") as e:
        f.set_state(s)
    assert "nan" not in str(e.value).lower()


@pytest.mark.parametrize("a2", [2.3e-308, 1e-300, 1e-200])
def test_a_tiny_normal_coefficient_gives_finite_limits_too(a2):
    # the same cascade with a2 just above the subnormal range: a coupling the balancing scales
    # by 1e-154; the limits stay finite, hold the input scale, and a state there stays finite
    sos = np.array(_SUBNORMAL_SOS[0])
    sos[1, 5] = a2
    f = SosFilter(sos)
    lim = np.asarray(f._native.state_limits())
    assert np.all(np.isfinite(lim)) and np.all(lim >= 1e156), lim
    f.set_state(np.full((5, 2), 1e150))
    for x in (np.full(300, U), U * np.sign(np.sin(np.arange(300.0)))):
        assert np.all(np.isfinite(f.process(x))) and np.all(np.isfinite(f.state()))
