"""phaserkit.Plant: y = L[u] + Gamma[u] with saturation and dead-band, streaming.

Oracles: scipy's own discretisation (cont2discrete) run by lfilter for the linear part, a slow
relay-by-relay loop for the hysteresis, and numpy one-liners for the static stages.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from phaserkit import Plant, Preisach
from phaserkit.plant import PlantState

from _tolerance import EPS, assert_close_to_peak  # noqa: E402

FS = 200.0


# --- slow, obvious references ----------------------------------------------------------------
def relay_reference(alpha, beta, weight, u):
    """Relay k: +1 once u >= alpha_k, -1 once u <= beta_k; starts at -1."""
    r = -np.ones(len(alpha))
    y = np.empty(len(u))
    for n, x in enumerate(u):
        r[x >= alpha] = 1.0
        r[x <= beta] = -1.0
        y[n] = float(np.dot(weight, r))
    return y


def linear_reference(num, den, fs, method, u):
    b, a, _ = signal.cont2discrete((num, den), 1.0 / fs, method=method)
    return signal.lfilter(np.ravel(b), np.ravel(a), u)


def peak_of(x):
    return float(np.max(np.abs(x)))


def deadband_reference(v, lo, hi):
    return np.where(v > hi, v - hi, np.where(v < lo, v - lo, 0.0))


def random_stable(rng, order, proper="strict"):
    """A random stable real num/den of the given order (poles in a sensible band for FS)."""
    poles = []
    while len(poles) < order:
        if order - len(poles) >= 2 and rng.random() < 0.5:
            wn = rng.uniform(0.5, 60.0)
            zeta = rng.uniform(0.05, 1.0)
            re, im = -zeta * wn, wn * np.sqrt(1 - zeta**2)
            poles += [complex(re, im), complex(re, -im)]
        else:
            poles.append(-rng.uniform(0.5, 60.0))
    den = np.real(np.poly(poles))
    nz = order if proper == "bi" else int(rng.integers(0, order))
    num = rng.uniform(0.5, 2.0) * np.real(np.poly(-rng.uniform(0.5, 60.0, nz)))
    return num, den


def relays(rng, k=25, lo=-1.0, hi=1.0, shift=0.0):
    a = rng.uniform(lo, hi, k) + shift
    b = a - rng.uniform(0.0, 0.6, k)
    w = rng.uniform(0.0, 1.0, k)
    return a, b, w


def signal_with_plateau(rng, n=600):
    u = np.cumsum(rng.normal(0, 0.15, n))
    u = 1.2 * np.sin(np.linspace(0, 6 * np.pi, n)) + 0.2 * np.tanh(u)
    u[100:130] = u[100]  # a plateau
    return u


# --- the linear part against scipy -----------------------------------------------------------
def linear_reference_ss(num, den, fs, method, u):
    """scipy's discretisation in state-space form, run by dlsim (no polynomial round trip)."""
    a, b, c, d = signal.tf2ss(num, den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), 1.0 / fs, method=method)
    return signal.dlsim((ad, bd, cd, dd, 1.0 / fs), u)[1][:, 0]


@pytest.mark.parametrize("method", ["bilinear", "zoh"])
@pytest.mark.parametrize("order,proper", [(1, "strict"), (2, "strict"), (2, "bi"), (3, "strict"), (4, "bi")])
def test_linear_only_equals_scipy(method, order, proper):
    rng = np.random.default_rng(10 * order + len(method) + len(proper))
    num, den = random_stable(rng, order, proper)
    u = rng.normal(size=2000)
    y = Plant(FS, linear=(num, den), method=method).process(u)
    ref = linear_reference(num, den, FS, method, u)
    scale = np.max(np.abs(ref))
    # The (b, a) polynomial form that lfilter runs loses digits as the order grows (discrete
    # poles cluster near z = 1): 1e-10 holds to order 2; above, the state-space form of the
    # same scipy discretisation is the sharper oracle.
    assert np.max(np.abs(y - ref)) <= (1e-10 if order <= 2 else 1e-8) * scale
    ref_ss = linear_reference_ss(num, den, FS, method, u)
    # state space against state space: rounding of a few eps of the peak per step, amplified by
    # ~1/(1-|p|) <= 400 for discrete poles up to exp(-0.5/FS) = 0.9975: 1e-12 of the peak (~4500
    # eps; measured <= 5.6e-15 of it); a wrong discretisation is off by > 1e-4 of it
    assert np.max(np.abs(y - ref_ss)) <= 1e-12 * scale


@pytest.mark.parametrize("method", ["bilinear", "zoh"])
def test_zpk_equals_num_den(method):
    z = [-3.0]
    p = [-1.0, -2.0 + 20j, -2.0 - 20j]
    k = 40.0
    num, den = signal.zpk2tf(z, p, k)
    u = np.random.default_rng(1).normal(size=500)
    y1 = Plant(FS, linear=(z, p, k), method=method).process(u)
    y2 = Plant(FS, linear=(num, den), method=method).process(u)
    ref = linear_reference(num, den, FS, method, u)
    # zpk and its polynomial form give the same discretisation to rounding of the expansion; lfilter
    # on (b, a) loses digits as in test_linear_only_equals_scipy (order 3, a lightly damped pair):
    # 1e-12 and 1e-10 of the peak; a wrong pole is off by > 1e-3 of it
    assert_close_to_peak(y1, y2, 1e-12, scale=np.max(np.abs(ref)), what="zpk vs num/den:")
    assert_close_to_peak(y1, ref, 1e-10, what="zpk vs lfilter:")


@pytest.mark.parametrize("method", ["bilinear", "zoh"])
def test_integrator_and_unstable_pole(method):
    # Marginally stable and unstable L are allowed (an integrator is a common actuator model).
    u = np.random.default_rng(14).normal(size=400)
    for num, den in (([2.0], [1.0, 0.0]), ([1.0, 1.0], [1.0, -0.5])):
        y = Plant(FS, linear=(num, den), method=method).process(u)
        ref = linear_reference(num, den, FS, method, u)
        # relative to the peak (the unstable pole grows by e over the record): lfilter's (b, a)
        # rounding, as above
        assert np.max(np.abs(y - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_pure_gain_in_every_form():
    u = np.linspace(-1, 1, 7)
    for lin in (2.5, ([2.5], [1.0]), ([5.0], [2.0]), ([], [], 2.5), ([0.0, 2.5], [1.0])):
        # one product (5/2 is exact): an ulp of the peak, 2.5
        assert_close_to_peak(Plant(FS, linear=lin).process(u), 2.5 * u, 4 * EPS, what=f"{lin}:")


def test_scipy_lti_accepted():
    sys = signal.lti([1.0, 2.0], [1.0, 3.0, 5.0])
    u = np.random.default_rng(2).normal(size=300)
    ref = linear_reference([1.0, 2.0], [1.0, 3.0, 5.0], FS, "bilinear", u)
    # lfilter's (b, a) form, as in test_linear_only_equals_scipy: 1e-10 of the peak
    assert_close_to_peak(Plant(FS, linear=sys).process(u), ref, 1e-10, what="lti:")


def test_improper_raises():
    with pytest.raises(ValueError, match="linear.*improper"):
        Plant(FS, linear=([1.0, 0.0], [1.0]))
    with pytest.raises(ValueError, match="linear.*improper"):
        Plant(FS, linear=([1.0, 2.0, 3.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="linear.*improper"):
        Plant(FS, linear=([-1.0, -2.0], [-3.0], 1.0))


def test_linear_freqresp():
    num, den = [3.0, 1.0], [1.0, 0.8, 100.0]
    f = np.array([0.01, 0.5, 1.59, 3.0, 20.0])
    for method in ("bilinear", "zoh"):
        p = Plant(FS, linear=(num, den), method=method)
        _, h = signal.freqs(num, den, worN=2 * np.pi * f)
        # the same polynomials evaluated by scipy: a few eps of the response's peak (resonance
        # at 1.59 Hz; measured below 1e-15 of it); a wrong coefficient is off by > 1e-3
        assert_close_to_peak(p.linear_freqresp(f), h, 1e-12, what="continuous response:")
        b, a, _ = signal.cont2discrete((num, den), 1 / FS, method=method)
        _, hd = signal.freqz(np.ravel(b), np.ravel(a), worN=f, fs=FS)
        # discrete: poles 1 - 0.4/FS... near z = 1 and (b, a) from cont2discrete (its own
        # matrix exponential for zoh) amplify rounding by ~1e3: 1e-9 of the peak
        assert_close_to_peak(p.linear_freqresp(f, discrete=True), hd, 1e-9, what="discrete response:")
    pa = Plant(FS, Preisach.from_relays([0.5], [-0.5], [1.0]))
    assert np.all(pa.linear_freqresp(f) == 0)
    # a pure gain: 2 exactly up to rounding (relative, rtol 1e-7, atol 0)
    np.testing.assert_allclose(Plant(FS, linear=2.0).linear_freqresp(f, discrete=True), 2.0)


# --- composition -----------------------------------------------------------------------------
def test_preisach_only_equals_the_operator_and_the_relays():
    rng = np.random.default_rng(3)
    a, b, w = relays(rng)
    u = signal_with_plateau(rng)
    y = Plant(FS, Preisach.from_relays(a, b, w)).process(u)
    # |y| <= sum(w): sums of weights round relative to it (see test_preisach.REL)
    assert_close_to_peak(y, Preisach.from_relays(a, b, w).process(u), 1e-12, scale=w.sum(), what="operator:")
    assert_close_to_peak(y, relay_reference(a, b, w, u), 1e-12, scale=w.sum(), what="relays:")


@pytest.mark.parametrize("shift", [0.0, 0.4])
def test_parallel_sum(shift):
    rng = np.random.default_rng(4)
    a, b, w = relays(rng, shift=shift)
    num, den = random_stable(rng, 2)
    u = signal_with_plateau(rng)
    y = Plant(FS, Preisach.from_relays(a, b, w), (num, den)).process(u)
    ref = relay_reference(a, b, w, u) + linear_reference(num, den, FS, "bilinear", u)
    # the linear part's lfilter rounding (order 2, 1e-10 of the peak as above) dominates
    assert_close_to_peak(y, ref, 1e-10, what="parallel sum:")


def test_offset_density_gives_asymmetric_loop():
    # Relays all biased upwards: a symmetric input gives an output that is not odd.
    a = np.array([0.6, 0.8, 0.7])
    b = np.array([0.1, 0.3, -0.1])
    w = np.ones(3)
    u = 1.0 * np.sin(np.linspace(0, 4 * np.pi, 401))
    y = Plant(FS, Preisach.from_relays(a, b, w)).process(u)
    # sums of three unit weights: exact to rounding of sum(w) = 3 (atol was tied to nothing)
    assert_close_to_peak(y, relay_reference(a, b, w, u), 1e-12, scale=w.sum(), what="relays:")
    # Switch-up happens late (u >= 0.6..0.8), switch-down early (u <= 0.3..-0.1).
    up = np.argmax(y[200:] > 0) + 200
    assert u[up] >= 0.6


# --- static stages, each alone and in the documented order ----------------------------------
U = np.linspace(-3, 3, 121)


def test_input_saturation():
    y = Plant(FS, linear=1.0, input_saturation=(-1.0, 2.0)).process(U)
    np.testing.assert_array_equal(y, np.clip(U, -1.0, 2.0))


def test_output_saturation():
    y = Plant(FS, linear=2.0, output_saturation=(-1.5, 0.5)).process(U)
    np.testing.assert_array_equal(y, np.clip(2.0 * U, -1.5, 0.5))


@pytest.mark.parametrize("db,lo,hi", [(0.5, -0.5, 0.5), ((-0.2, 0.7), -0.2, 0.7), (0.0, 0.0, 0.0)])
def test_deadbands(db, lo, hi):
    y = Plant(FS, linear=1.0, input_deadband=db).process(U)
    # one subtraction (and a gain), maybe in another order: an ulp or two of the peak (3 and 9)
    assert_close_to_peak(y, deadband_reference(U, lo, hi), 4 * EPS, scale=peak_of(U), what="input dead-band:")
    y = Plant(FS, linear=3.0, output_deadband=db).process(U)
    assert_close_to_peak(y, deadband_reference(3.0 * U, lo, hi), 4 * EPS, scale=3 * peak_of(U), what="output dead-band:")


def test_stage_order_with_both_branches():
    rng = np.random.default_rng(5)
    a, b, w = relays(rng, k=15)
    num, den = [2.0], [0.05, 1.0]
    u = 2.5 * np.sin(np.linspace(0, 8 * np.pi, 800)) + 0.3 * rng.normal(size=800)
    p = Plant(
        FS,
        Preisach.from_relays(a, b, w),
        (num, den),
        input_saturation=(-1.5, 1.2),
        input_deadband=(-0.1, 0.2),
        output_deadband=0.3,
        output_saturation=(-4.0, 3.0),
    )
    v = deadband_reference(np.clip(u, -1.5, 1.2), -0.1, 0.2)  # what both branches see
    s = relay_reference(a, b, w, v) + linear_reference(num, den, FS, "bilinear", v)
    ref = np.clip(deadband_reference(s, -0.3, 0.3), -4.0, 3.0)
    # the linear branch's lfilter rounding (1e-10 of the peak, as above) passes through the static
    # stages (slopes 0 or 1); the absolute 1e-10 was tied to nothing
    assert_close_to_peak(p.process(u), ref, 1e-10, scale=peak_of(s), what="stage order:")
    assert p.input_saturation == (-1.5, 1.2) and p.output_deadband == (-0.3, 0.3)


# --- streaming contract ----------------------------------------------------------------------
def make_plant(rng=None):
    rng = rng or np.random.default_rng(6)
    a, b, w = relays(rng, k=20)
    return Plant(
        FS,
        Preisach.from_relays(a, b, w),
        ([1.0, 4.0], [1.0, 2.0, 40.0]),
        input_saturation=(-1.4, 1.4),
        input_deadband=0.05,
        output_saturation=(-3.0, 3.0),
    )


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(0, 600), max_size=8), seed=st.integers(0, 2**16))
def test_chunking_invariance(cuts, seed):
    u = signal_with_plateau(np.random.default_rng(seed))
    whole = make_plant().process(u)
    p = make_plant()
    parts = [p.process(c) for c in np.split(u, sorted(cuts))]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_state_round_trip_and_copies():
    rng = np.random.default_rng(7)
    u = signal_with_plateau(rng)
    p = make_plant()
    p.process(u[:250])
    s = p.state()
    tail = p.process(u[250:])
    # The returned state is a copy: neither processing nor editing it touches the other.
    s_again = p.state()
    assert not np.array_equal(s_again.linear, s.linear)
    s.linear.copy()  # still usable
    p.set_state(s)
    np.testing.assert_array_equal(p.process(u[250:]), tail)
    # A second plant of the same structure takes the state too.
    q = make_plant()
    q.set_state(s)
    np.testing.assert_array_equal(q.process(u[250:]), tail)
    # Editing the state object afterwards does not reach into the plant.
    q.set_state(s)
    s.linear[:] = 99.0
    np.testing.assert_array_equal(q.process(u[250:]), tail)


def test_reset_returns_to_initial():
    u = signal_with_plateau(np.random.default_rng(8))
    p = make_plant()
    first = p.process(u)
    p.reset()
    np.testing.assert_array_equal(p.process(u), first)


def test_pickling_mid_stream():
    u = signal_with_plateau(np.random.default_rng(9))
    p = make_plant()
    p.process(u[:300])
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(q.process(u[300:]), p.process(u[300:]))
    q.reset()
    np.testing.assert_array_equal(q.process(u), make_plant().process(u))
    assert q.input_deadband == (-0.05, 0.05) and q.fs == FS
    s = pickle.loads(pickle.dumps(p.state()))
    assert isinstance(s, PlantState)
    np.testing.assert_array_equal(s.linear, p.state().linear)
    np.testing.assert_array_equal(s.hysteresis, p.state().hysteresis)


def test_a_pickle_whose_state_lost_a_field_is_refused():
    # fuzz finding (seed 9): one flipped bit renamed the PlantState's "linear" in the pickle, and
    # unpickling raised AttributeError from set_state; now a ValueError, as for any bad state
    p = make_plant()
    b = pickle.dumps(p, 5)
    i = b.index(b"\x06linear")
    bad = b[: i + 1] + b"n" + b[i + 2:]
    with pytest.raises(ValueError, match=r"^state: a PlantState without its linear field"):
        pickle.loads(bad)


def test_linear_only_and_hysteresis_only_state():
    u = signal_with_plateau(np.random.default_rng(10))
    for p in (Plant(FS, linear=([1.0], [1.0, 1.0])), Plant(FS, Preisach.from_relays([0.3], [-0.2], [1.0]))):
        p.process(u[:100])
        s = p.state()
        tail = p.process(u[100:])
        p.set_state(s)
        np.testing.assert_array_equal(p.process(u[100:]), tail)
        np.testing.assert_array_equal(pickle.loads(pickle.dumps(p)).process(u[:5]), p.process(u[:5]))


def test_out_buffer_and_empty():
    u = signal_with_plateau(np.random.default_rng(11))
    ref = make_plant().process(u)
    buf = np.full(len(u), np.nan)
    p = make_plant()
    r = p.process(u, out=buf)
    assert r is buf
    np.testing.assert_array_equal(buf, ref)
    assert p.process(np.array([])).shape == (0,)
    # In place: out may be the input itself.
    q = make_plant()
    x = u.copy()
    assert q.process(x, out=x) is x
    np.testing.assert_array_equal(x, ref)
    # The native layer refuses aliasing instead of panicking.
    with pytest.raises(ValueError, match="out"):
        make_plant()._native.process(x, x)
    with pytest.raises(ValueError, match="out"):
        p.process(u, out=np.zeros(3))


def test_the_operator_handed_in_is_copied():
    h = Preisach.from_relays([0.3], [-0.3], [1.0])
    p = Plant(FS, h)
    h.process(np.array([1.0]))  # moving the original does not move the plant's copy
    assert p.process(np.array([0.0]))[0] == -1.0
    copy = p.hysteresis
    copy.process(np.array([1.0]))
    assert p.process(np.array([0.0]))[0] == -1.0


# --- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_names_index_and_leaves_state(bad):
    u = signal_with_plateau(np.random.default_rng(12))
    p = make_plant()
    twin = make_plant()
    p.process(u[:100])
    twin.process(u[:100])
    x = u[100:200].copy()
    x[37] = bad
    with pytest.raises(ValueError, match=r"u\[37\]"):
        p.process(x)
    np.testing.assert_array_equal(p.process(u[100:]), twin.process(u[100:]))


def test_constructor_errors():
    h = Preisach.from_relays([0.3], [-0.3], [1.0])
    with pytest.raises(ValueError, match="hysteresis"):
        Plant(FS)
    with pytest.raises(ValueError, match="fs"):
        Plant(-1.0, h)
    with pytest.raises(ValueError, match="fs"):
        Plant(np.nan, h)
    with pytest.raises(TypeError, match="hysteresis"):
        Plant(FS, hysteresis="relay")
    with pytest.raises(ValueError, match="method"):
        Plant(FS, h, method="euler")
    with pytest.raises(ValueError, match="input_saturation"):
        Plant(FS, h, input_saturation=(1.0, -1.0))
    with pytest.raises(TypeError, match="output_saturation"):
        Plant(FS, h, output_saturation=1.0)
    with pytest.raises(ValueError, match="input_deadband"):
        Plant(FS, h, input_deadband=-0.1)
    with pytest.raises(ValueError, match="output_deadband"):
        Plant(FS, h, output_deadband=(0.5, 0.1))
    with pytest.raises(ValueError, match="linear den"):
        Plant(FS, linear=([1.0], [0.0, 0.0]))
    with pytest.raises(ValueError, match=r"linear den\[1\]"):
        Plant(FS, linear=([1.0], [1.0, np.nan]))
    with pytest.raises(ValueError, match="conjugate"):
        Plant(FS, linear=([], [-1.0 + 2j], 1.0))
    with pytest.raises(ValueError, match="linear"):
        Plant(FS, linear=([1.0],))
    with pytest.raises(TypeError, match="linear"):
        Plant(FS, linear="1/s")
    with pytest.raises(ValueError, match="bilinear"):
        Plant(1.0, linear=([1.0], [1.0, -2.0]))  # pole at s = 2 fs: Tustin is singular


def test_bad_state_changes_nothing():
    u = signal_with_plateau(np.random.default_rng(13))
    p = make_plant()
    twin = make_plant()
    p.process(u[:50])
    twin.process(u[:50])
    good = p.state()
    with pytest.raises(ValueError, match="state linear"):
        p.set_state(PlantState(linear=np.zeros(5), hysteresis=good.hysteresis))
    with pytest.raises(ValueError, match="state linear"):
        p.set_state(PlantState(linear=np.array([np.nan, 0.0]), hysteresis=good.hysteresis))
    with pytest.raises(ValueError, match="hysteresis"):
        p.set_state(PlantState(linear=good.linear, hysteresis=None))
    with pytest.raises(ValueError, match="state"):
        p.set_state(PlantState(linear=good.linear, hysteresis=np.array([0.1, 0.5])))  # not a memory
    with pytest.raises(ValueError, match="state hysteresis"):
        p.set_state(PlantState(linear=good.linear, hysteresis=np.array([np.nan])))
    with pytest.raises(TypeError):
        p.set_state("state")
    np.testing.assert_array_equal(p.process(u[50:]), twin.process(u[50:]))


def test_bad_linear_parts_and_intervals_name_themselves() -> None:
    with pytest.raises(ValueError, match="linear den"):
        Plant(100.0, linear=([1.0], np.ones(10**5)))  # the core would allocate order**2 matrices
    with pytest.raises(TypeError, match="linear zeros"):
        Plant(100.0, linear=("a", [-1.0], 1.0))
    with pytest.raises(TypeError, match="input_saturation"):
        Plant(100.0, linear=1.0, input_saturation={"lo": -1, "hi": 1})  # was KeyError
    with pytest.raises(TypeError, match="output_deadband"):
        Plant(100.0, linear=1.0, output_deadband={"lo": -1, "hi": 1})


def test_linear_freqresp_on_a_pole_is_infinite_without_errors() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = Plant(100.0, linear=([1.0], [1.0, 0.0]), method="zoh")  # an integrator, pole at z = 1
        h = p.linear_freqresp([0.0, 1.0], discrete=True)  # was LinAlgError
        assert not np.isfinite(h[0]) and np.isfinite(h[1])
        hc = Plant(100.0, linear=([1.0], [1.0, 0.0])).linear_freqresp([0.0, 1.0])  # was a RuntimeWarning
        assert not np.isfinite(hc[0]) and np.isfinite(hc[1])
