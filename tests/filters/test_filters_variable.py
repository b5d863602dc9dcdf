"""VariablePhaser: interpolation modes, estimators, stability, the streaming contract, errors."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit.filters import SosFilter, VariablePhaser
from test_filters_oracles import (
    df1_loop,
    interp_linear,
    interp_poly,
    interp_step,
    lead_sos,
    normalise,
    phase_gain,
    random_stable_sos,
)

from _tolerance import EPS, assert_close_to_peak  # noqa: E402

FS, F0 = 200.0, 1.0
W = 2 * np.pi * F0 / FS
AMPS = np.array([0.5, 1.0, 2.0])


def table3():
    """Three lead designs (10, 25, 45 degrees at F0), same section count."""
    return [lead_sos(p, F0, FS) for p in (10.0, 25.0, 45.0)]


def assert_close(y, ref, rel=1e-10):
    """``y`` equals ``ref`` to ``rel`` of the reference's peak (tests/_tolerance.py).

    Rust and scipy / the NumPy oracle round in their own order (FMA contraction, SIMD kernels);
    the coefficients themselves are interpolated (np.interp) or least-squares fitted (np.polyfit,
    whose rounding depends on the LAPACK build) separately from the Rust code, a relative error of
    a few hundred eps at most on 3-5 well-spread amplitudes. The poles (radius <= 0.963) amplify
    that by ~1/(1-|p|) <= 30 per section. 1e-10 of the peak (~5e5 eps) holds on any IEEE double
    machine (measured <= 1.1e-12 here, with poly); a wrong or mis-interpolated coefficient is off
    by > 1e-4.
    """
    assert_close_to_peak(y, ref, rel)


def held(amplitude, **kw):
    """A phaser whose estimate never moves: 'reversal' with an unreachable hysteresis."""
    return VariablePhaser(AMPS, table3(), estimator="reversal", hysteresis=1e9, initial_amplitude=amplitude, **kw)


# Equivalences -----------------------------------------------------------------------------


@pytest.mark.parametrize("interp", ["linear", "poly", "step"])
@pytest.mark.parametrize("estimator", ["instantaneous", "peak", "reversal"])
def test_equal_designs_equal_the_fixed_cascade(interp, estimator):
    rng = np.random.default_rng(0)
    sos = random_stable_sos(rng, 3)
    u = 3 * rng.normal(size=3000)
    vp = VariablePhaser([0.1, 1.0, 5.0], [sos, sos, sos], estimator=estimator, interp=interp, fs=100.0)
    assert_close(vp.process(u), ss.sosfilt(sos, u))


@pytest.mark.parametrize("a", [0.5, 0.8, 1.0, 1.7, 2.0])
def test_held_amplitude_equals_fixed_design_linear(a):
    u = np.random.default_rng(1).normal(size=2000)
    y = held(a).process(u)
    assert_close(y, ss.sosfilt(interp_linear(AMPS, table3(), a), u))


@pytest.mark.parametrize("a", [0.5, 0.8, 1.0, 1.7, 2.0])
def test_held_amplitude_equals_fixed_design_poly(a):
    u = np.random.default_rng(2).normal(size=2000)
    y = held(a, interp="poly").process(u)
    assert_close(y, ss.sosfilt(interp_poly(AMPS, table3(), a), u))


def test_poly_least_squares_with_more_designs_than_degree():
    phis = [5.0, 15.0, 22.0, 35.0, 40.0]
    amps = [0.2, 0.5, 1.0, 1.6, 2.4]
    tab = [lead_sos(p, F0, FS) for p in phis]
    u = np.random.default_rng(3).normal(size=1500)
    for a in (0.2, 0.7, 2.0):
        vp = VariablePhaser(amps, tab, estimator="reversal", hysteresis=1e9, initial_amplitude=a, interp="poly")
        assert_close(vp.process(u), ss.sosfilt(interp_poly(amps, tab, a, 2), u))


@pytest.mark.parametrize("a", [0.5, 0.8, 1.0, 1.999, 2.0])
def test_held_amplitude_equals_fixed_design_step(a):
    u = np.random.default_rng(4).normal(size=2000)
    y = held(a, interp="step").process(u)
    assert_close(y, ss.sosfilt(interp_step(AMPS, table3(), a), u))


def test_design_amplitude_gives_that_design():
    u = np.random.default_rng(5).normal(size=1000)
    for j, a in enumerate(AMPS):
        for interp in ("linear", "step"):
            assert_close(held(a, interp=interp).process(u), ss.sosfilt(normalise(table3()[j]), u))


def test_per_sample_linear_interpolation_matches_oracle():
    rng = np.random.default_rng(6)
    u = 2.5 * np.sin(np.arange(1500) * 0.05) + 0.2 * rng.normal(size=1500)
    tab = table3()
    y = VariablePhaser(AMPS, tab, estimator="instantaneous").process(u)
    ref = df1_loop(u, lambda n, x: interp_linear(AMPS, tab, abs(x)))
    assert_close(y, ref)


def test_per_sample_poly_matches_oracle():
    rng = np.random.default_rng(7)
    u = 2.5 * np.sin(np.arange(1000) * 0.05) + 0.2 * rng.normal(size=1000)
    tab = table3()
    y = VariablePhaser(AMPS, tab, estimator="instantaneous", interp="poly").process(u)
    ref = df1_loop(u, lambda n, x: interp_poly(AMPS, tab, abs(x)))
    assert_close(y, ref)


def test_step_with_two_designs_is_the_two_level_phaser_of_eq6():
    # eq. (6): phi_1 while |r| <= s, phi_2 beyond; designs at x_1 and x_2 = s.
    s = 1.2
    lead1, lag2 = lead_sos(30.0, F0, FS), lead_sos(-20.0, F0, FS)
    r = 2.0 * np.sin(np.arange(3000) * W) * np.linspace(0.2, 1.0, 3000)
    y = VariablePhaser([0.0, s], [lead1, lag2], estimator="instantaneous", interp="step").process(r)
    ref = df1_loop(r, lambda n, x: normalise(lead1) if abs(x) < s else normalise(lag2))
    assert_close(y, ref)
    assert np.any(np.abs(r) > s) and np.any(np.abs(r) < s)


@pytest.mark.parametrize("structure", ["df1", "df2", "tdf2"])
def test_every_structure_equals_scipy_for_equal_designs(structure):
    rng = np.random.default_rng(11)
    sos = random_stable_sos(rng, 3)
    u = rng.normal(size=2000)
    vp = VariablePhaser([0.1, 1.0], [sos, sos], estimator="instantaneous", structure=structure)
    assert_close(vp.process(u), ss.sosfilt(sos, u))


def unit_dc_sections(phi):
    sos = normalise(lead_sos(phi, F0, FS))
    for row in sos:
        row[:3] /= (row[0] + row[1] + row[2]) / (1 + row[4] + row[5])
    return sos


@pytest.mark.parametrize("structure", ["df1", "df2", "tdf2"])
def test_df1_memory_keeps_a_steady_state_across_a_coefficient_change(structure):
    # Designs whose every section has unit DC gain. At a DC steady state under design A, switch
    # to design B: the ideal output stays 1. Direct form I stores past inputs and outputs, which
    # are 1 whatever the design, so it stays exact; the other forms store partial sums that
    # depend on the coefficients and jump.
    tab = [unit_dc_sections(p) for p in (10.0, 25.0, 45.0)]
    mk = lambda a: VariablePhaser(AMPS, tab, structure=structure, hysteresis=1e9, initial_amplitude=a)  # noqa: E731
    a, b = mk(0.5), mk(2.0)
    a.process(np.ones(30000))
    # Keep b's own estimate (the first 5 state values), take a's filter memory.
    b.set_state(np.concatenate([b.state()[:5], a.state()[5:]]))
    assert b.amplitude == 2.0
    dev = np.max(np.abs(b.process(np.ones(200)) - 1.0))
    # The output level is 1, so these bounds are relative to it: direct form I keeps it to the
    # rounding of the unit-DC normalisation (measured 4e-13); the other forms jump by > 1e-2.
    if structure == "df1":
        assert dev < 1e-9
    else:
        assert dev > 1e-3


# Estimators -------------------------------------------------------------------------------


def peak_oracle(u, fs, attack_s, release_s, initial):
    ka = 1.0 if attack_s == 0 else 1 - np.exp(-1 / (attack_s * fs))
    kr = 1.0 if release_s == 0 else 1 - np.exp(-1 / (release_s * fs))
    hi, lo = u[0] + initial, u[0] - initial
    out = [max(0.0, (hi - lo) / 2)]
    for x in u[1:]:
        hi += (ka if x > hi else kr) * (x - hi)
        lo += (ka if x < lo else kr) * (x - lo)
        out.append(max(0.0, (hi - lo) / 2))
    return np.array(out)


def amplitudes_of(vp, u):
    a = []
    for x in u:
        vp.process_sample(x)
        a.append(vp.amplitude)
    return np.array(a)


def test_peak_estimator_matches_its_definition():
    rng = np.random.default_rng(8)
    u = 1.5 * np.sin(np.arange(800) * 0.07) + 0.3 + 0.05 * rng.normal(size=800)
    vp = VariablePhaser(AMPS, table3(), estimator="peak", fs=100.0, attack_s=0.02, release_s=0.5, initial_amplitude=0.1)
    est = amplitudes_of(vp, u)
    # hi += k (x - hi) contracts errors (0 < k <= 1), so Rust and the Python loop agree to a few eps
    # of the envelope's peak (measured 7e-16 of it); a wrong attack/release constant is off by > 1e-3
    assert_close_to_peak(est, peak_oracle(u, 100.0, 0.02, 0.5, 0.1), 1e-12, what="peak estimate:")


def test_reversal_estimator_reads_half_peak_to_peak():
    # A triangle wave with offset 3 and amplitude 0.8 (peak-to-peak 1.6): the estimate is 0.8.
    tri = 3.0 + 0.8 * ss.sawtooth(2 * np.pi * np.arange(2000) / 200.0, 0.5)
    vp = VariablePhaser(AMPS, table3(), estimator="reversal", hysteresis=0.01)
    est = amplitudes_of(vp, tri)
    # The triangle is sampled at its corners, so the estimate is 0.8 to rounding (measured 1e-15);
    # 1e-3 (of the amplitude) only leaves room for the hysteresis; a mis-read reversal is off by
    # a sample's step, 0.016.
    assert abs(est[-1] - 0.8) < 1e-3
    # An amplitude change is seen after the next two reversals.
    tri2 = 3.0 + 1.6 * ss.sawtooth(2 * np.pi * np.arange(2000, 2600) / 200.0, 0.5)
    est2 = amplitudes_of(vp, tri2)
    # 2e-2 is about one sample's step of the new triangle (0.032): the estimate is then exact to
    # rounding (measured 2e-15); the old amplitude would read 0.8 or 1.2.
    assert abs(est2[-1] - 1.6) < 2e-2


def test_reversal_hysteresis_rejects_chatter():
    # A slow ramp with +-0.01 chatter: no reversal larger than the threshold 0.05.
    n = np.arange(3000)
    u = 0.001 * n + 0.01 * (-1.0) ** n
    vp = VariablePhaser(AMPS, table3(), estimator="reversal", hysteresis=0.05, initial_amplitude=0.7)
    vp.process(u)
    assert vp.amplitude == 0.7
    vp0 = VariablePhaser(AMPS, table3(), estimator="reversal", hysteresis=0.0, initial_amplitude=0.7)
    vp0.process(u)
    assert vp0.amplitude != 0.7  # without hysteresis, the chatter counts as reversals


def test_instantaneous_estimator_is_abs():
    vp = VariablePhaser(AMPS, table3(), estimator="instantaneous")
    vp.process(np.array([0.3, -1.7]))
    assert vp.amplitude == 1.7


# Stability --------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    r1=st.floats(0.0, 0.999), t1=st.floats(0.0, np.pi), r2=st.floats(0.0, 0.999), t2=st.floats(0.0, np.pi),
    real=st.booleans(), lam=st.floats(0.0, 1.0),
)
def test_convex_combination_of_stable_denominators_is_stable(r1, t1, r2, t2, real, lam):
    # Two stable denominators z^2 + a1 z + a2 (complex pair, or a real pair at r1 and -r2).
    d1 = np.array([1.0, -2 * r1 * np.cos(t1), r1 * r1])
    d2 = np.array([1.0, -(r2 - r1 * 0.5), -r2 * r1 * 0.5]) if real else np.array([1.0, -2 * r2 * np.cos(t2), r2 * r2])
    assert np.all(np.abs(np.roots(d1)) < 1) and np.all(np.abs(np.roots(d2)) < 1)
    mix = (1 - lam) * d1 + lam * d2
    # The stability triangle is convex, so the mix is strictly stable; np.roots (LAPACK eigvals)
    # perturbs a double root by ~sqrt(eps) = 1.5e-8, far inside the 1e-3 the radius bound 0.999
    # leaves, so 1e-12 of slack beyond the unit circle (the quantity is a radius, ~1) is safe; an
    # unstable mix would be outside by the order of the coefficients.
    assert np.all(np.abs(np.roots(mix)) < 1 + 1e-12)


@pytest.mark.parametrize("interp", ["linear", "poly", "step"])
def test_amplitudes_outside_the_range_are_clamped_and_stable(interp):
    rng = np.random.default_rng(9)
    n = 6000
    for scale, a_ref in ((100.0, AMPS[-1]), (1e-3, AMPS[0])):
        u = scale * np.sin(np.arange(n) * W)
        vp = VariablePhaser(AMPS, table3(), estimator="reversal", interp=interp, hysteresis=scale * 1e-3)
        y = vp.process(u)
        assert np.all(np.isfinite(y))
        assert np.max(np.abs(y)) < 5 * scale
        # Once the estimate has settled, the output is that of the end design (a transient apart).
        fixed = {"linear": interp_linear, "poly": interp_poly, "step": interp_step}[interp](AMPS, table3(), a_ref)
        ref = ss.sosfilt(fixed, u)
        # relative to the input amplitude: the start-up transient has decayed (poles 0.963 over
        # 5000 samples) and what is left is rounding (measured 1.4e-12 of scale with poly, whose
        # fit rounds with the LAPACK build); a design that is not the end one is off by > 1e-2
        assert np.max(np.abs(y[-1000:] - ref[-1000:])) < 1e-6 * scale
    # Random noise far beyond the range: bounded.
    u = 1e3 * rng.normal(size=n)
    y = VariablePhaser(AMPS, table3(), estimator="instantaneous", interp=interp).process(u)
    assert np.all(np.isfinite(y)) and np.max(np.abs(y)) < 1e5


def test_constant_amplitude_sine_settles_to_the_fixed_design():
    # Sine of amplitude 1.4 sampled at its peaks: the reversal estimate is exactly 1.4.
    n = np.arange(8000)
    u = 1.4 * np.sin(2 * np.pi * n / 200.0)
    vp = VariablePhaser(AMPS, table3(), estimator="reversal")
    y = vp.process(u)
    # sin is flat at its peaks, so the argument's rounding does not reach the estimate: 1.4 to an
    # ulp or so (measured exact); the bound is relative to the amplitude, 1.4.
    assert abs(vp.amplitude - 1.4) < 1e-12
    ref = ss.sosfilt(interp_linear(AMPS, table3(), 1.4), u)
    # once settled the two differ by rounding of the interpolated design (measured 4e-14 of the
    # peak); 1e-8 of the peak leaves room for the transient of the first estimates (decayed by
    # 0.963^6000) and a wrongly interpolated design is off by > 1e-3
    assert_close_to_peak(y[-2000:], ref[-2000:], 1e-8, what="settled output:")


# Sign -------------------------------------------------------------------------------------


@pytest.mark.parametrize("interp", ["linear", "poly", "step"])
@pytest.mark.parametrize("estimator", ["reversal", "peak"])
def test_sign_positive_phi_leads(interp, estimator):
    # Designs with 10 / 25 / 45 deg of lead; a sine of amplitude 2.5, beyond the grid, so every
    # estimator (the drooping envelope too) selects the 45-degree design at x_m = 2.
    n = np.arange(6000)
    y = VariablePhaser(AMPS, table3(), estimator=estimator, interp=interp, fs=FS, release_s=50.0).process(
        2.5 * np.sin(W * n)
    )
    ph, g = phase_gain(y, W, 3000, 6000)
    _, h = ss.sosfreqz(table3()[2], worN=[F0], fs=FS)
    assert ph > 0
    # phase in degrees read by least squares over 15 settled cycles: the 45-degree design to
    # rounding (measured 1e-11 deg); the 25-degree neighbour would be 20 deg off
    assert abs(ph - np.degrees(np.angle(h[0]))) < 0.05
    # and negative phi lags
    lag = [lead_sos(-p, F0, FS) for p in (10.0, 25.0, 45.0)]
    y = VariablePhaser(AMPS, lag, estimator=estimator, interp=interp, fs=FS, release_s=50.0).process(
        0.3 * np.sin(W * n)
    )
    ph, _ = phase_gain(y, W, 3000, 6000)
    # lead_sos(-10) lags by about 10 deg (measured 10 - 3e-8); 1 deg apart from the 25-degree design
    assert ph < 0 and abs(ph + 10.0) < 1.0


# Streaming contract -----------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    cuts=st.lists(st.integers(0, 600), max_size=5),
    estimator=st.sampled_from(["instantaneous", "peak", "reversal"]),
    interp=st.sampled_from(["linear", "poly", "step"]),
    seed=st.integers(0, 100),
)
def test_chunking_invariance(cuts, estimator, interp, seed):
    rng = np.random.default_rng(seed)
    u = 2 * np.sin(np.arange(600) * 0.05) + 0.3 * rng.normal(size=600)
    kw = dict(estimator=estimator, interp=interp, fs=50.0, attack_s=0.01, release_s=0.3)
    whole = VariablePhaser(AMPS, table3(), **kw).process(u)
    vp = VariablePhaser(AMPS, table3(), **kw)
    edges = [0, *sorted(cuts), 600]
    parts = np.concatenate([vp.process(u[a:b]) for a, b in zip(edges[:-1], edges[1:])])
    assert np.array_equal(parts, whole)


@pytest.mark.parametrize("estimator", ["instantaneous", "peak", "reversal"])
def test_one_sample_calls_match_blocks(estimator):
    u = 2 * np.sin(np.arange(400) * 0.05)
    kw = dict(estimator=estimator, fs=50.0, release_s=0.3)
    whole = VariablePhaser(AMPS, table3(), **kw).process(u)
    vp = VariablePhaser(AMPS, table3(), **kw)
    one = np.array([vp.process_sample(x) for x in u])
    # The block kernel may use fused multiply-adds, the one-sample path not: equal to rounding, a
    # few eps of the peak per section amplified by 1/(1-|p|) ~ 30 (1e-12 ~ 4500 eps)
    assert_close(one, whole, 1e-12)


@pytest.mark.parametrize("estimator", ["instantaneous", "peak", "reversal"])
def test_state_round_trip_pickle_reset(estimator):
    u = 2 * np.sin(np.arange(1000) * 0.05)
    kw = dict(estimator=estimator, fs=50.0, release_s=0.3)
    vp = VariablePhaser(AMPS, table3(), **kw)
    vp.process(u[:437])
    s = vp.state()
    a = vp.amplitude
    tail = vp.process(u[437:])
    other = VariablePhaser(AMPS, table3(), **kw)
    other.set_state(s)
    assert other.amplitude == a
    assert np.array_equal(other.process(u[437:]), tail)
    vp2 = VariablePhaser(AMPS, table3(), **kw)
    vp2.process(u[:437])
    clone = pickle.loads(pickle.dumps(vp2))
    assert np.array_equal(clone.process(u[437:]), tail)
    assert clone.estimator == estimator and np.array_equal(clone.amplitudes, AMPS)
    vp.reset()
    assert np.array_equal(vp.process(u), VariablePhaser(AMPS, table3(), **kw).process(u))


def test_out_buffer_and_attributes():
    u = np.sin(np.arange(100) * 0.1)
    out = np.empty(100)
    vp = VariablePhaser(AMPS, np.stack(table3()))
    assert vp.process(u, out=out) is out
    assert np.array_equal(out, VariablePhaser(AMPS, table3()).process(u))
    assert vp.sos_table.shape == (3, 2, 6) and np.allclose(vp.sos_table[:, :, 3], 1.0, rtol=0.0, atol=4 * EPS)
    assert vp.n_sections == 2 and vp.interp == "linear" and vp.estimator == "reversal"


# Bad input --------------------------------------------------------------------------------


def test_non_finite_input_names_index_and_keeps_state():
    vp = VariablePhaser(AMPS, table3(), estimator="peak", fs=10.0)
    vp.process(np.sin(np.arange(50) * 0.2))
    before, a = vp.state(), vp.amplitude
    u = np.ones(10)
    u[7] = np.nan
    with pytest.raises(ValueError, match=r"x\[7\]"):
        vp.process(u)
    with pytest.raises(ValueError, match=r"x\[0\]"):
        vp.process_sample(np.inf)
    assert np.array_equal(vp.state(), before) and vp.amplitude == a


def test_bad_designs_name_the_argument():
    tab = table3()
    unstable = [t.copy() for t in tab]
    unstable[1][0, 4:] = [-2.1, 1.2]
    with pytest.raises(ValueError, match=r"sos_table\[1\].*unstable"):
        VariablePhaser(AMPS, unstable)
    a0 = [t.copy() for t in tab]
    a0[2][1, 3] = 0.0
    with pytest.raises(ValueError, match=r"sos_table\[2\].*a0"):
        VariablePhaser(AMPS, a0)
    ragged = [tab[0], tab[1], np.vstack([tab[2], tab[2][:1]])]
    with pytest.raises(ValueError, match=r"sos_table\[2\].*sections"):
        VariablePhaser(AMPS, ragged)
    with pytest.raises(ValueError, match="sos_table"):
        VariablePhaser(AMPS, tab[:2])
    for amps in ([0.5, 0.5, 2.0], [0.5, 2.0, 1.0]):
        with pytest.raises(ValueError, match=r"amplitudes\[\d\].*increasing"):
            VariablePhaser(amps, tab)
    with pytest.raises(ValueError, match="amplitudes"):
        VariablePhaser([-1.0, 0.5, 2.0], tab)
    with pytest.raises(ValueError, match="amplitudes"):
        VariablePhaser([0.5, np.nan, 2.0], tab)


def test_bad_options_name_the_argument():
    tab = table3()
    with pytest.raises(ValueError, match="estimator"):
        VariablePhaser(AMPS, tab, estimator="rms")
    with pytest.raises(TypeError, match="estimator"):
        VariablePhaser(AMPS, tab, estimator=3)
    with pytest.raises(ValueError, match="interp"):
        VariablePhaser(AMPS, tab, interp="cubic")
    with pytest.raises(ValueError, match="fs"):
        VariablePhaser(AMPS, tab, estimator="peak")
    with pytest.raises(ValueError, match="release_s"):
        VariablePhaser(AMPS, tab, estimator="peak", fs=10.0, release_s=-1.0)
    with pytest.raises(ValueError, match="hysteresis"):
        VariablePhaser(AMPS, tab, hysteresis=-0.1)
    with pytest.raises(ValueError, match="poly_degree"):
        VariablePhaser(AMPS, tab, interp="poly", poly_degree=-1)
    vp = VariablePhaser(AMPS, tab)
    with pytest.raises(ValueError, match="state"):
        vp.set_state(np.zeros(3))
    bad = vp.state()
    bad[3] = 0.5  # direction must be -1, 0 or 1
    with pytest.raises(ValueError, match="state"):
        vp.set_state(bad)


def test_poly_fit_that_leaves_the_triangle_is_refused():
    # a2 = 0.95, -0.9, 0.95 at x = 0, 1, 2: the quadratic through them reaches a2 = -1.8 at
    # x = 0.5, outside the stability triangle, although every design is stable.
    d = lambda a1, a2: np.array([[1.0, 0.0, 0.0, 1.0, a1, a2]])  # noqa: E731
    tab = [d(-1.9, 0.95), d(0.0, -0.9), d(1.9, 0.95)]
    with pytest.raises(ValueError, match="poly_degree"):
        VariablePhaser([0.0, 1.0, 2.0], tab, interp="poly")
    VariablePhaser([0.0, 1.0, 2.0], tab, interp="linear")  # linear is stable by construction


def test_single_design_is_a_fixed_filter():
    sos = lead_sos(20.0, F0, FS)
    u = np.random.default_rng(3).normal(size=500)
    for interp in ("linear", "poly", "step"):
        assert_close(VariablePhaser([1.0], [sos], interp=interp).process(u), SosFilter(sos).process(u))


@settings(max_examples=15, deadline=None)
@given(
    n_sections=st.integers(1, 7),
    m=st.integers(1, 4),
    interp=st.sampled_from(["linear", "poly", "step"]),
    seed=st.integers(0, 10_000),
)
def test_random_tables_match_the_oracle(n_sections, m, interp, seed):
    # Every kernel (AVX2 up to 4 sections, portable wavefront for 5-6, generic beyond) against
    # the slow loop, on random stable tables with the instantaneous estimate.
    rng = np.random.default_rng(seed)
    tab = [random_stable_sos(rng, n_sections) for _ in range(m)]
    amps = np.cumsum(rng.uniform(0.2, 1.0, size=m))
    u = amps[-1] * 1.3 * np.sin(np.arange(160) * 0.13) + 0.1 * rng.normal(size=160)
    try:
        vp = VariablePhaser(amps, tab, estimator="instantaneous", interp=interp)
    except ValueError as e:  # a poly fit may leave the stability triangle: refused, by design
        assert interp == "poly" and "poly_degree" in str(e)
        return
    oracle = {"linear": interp_linear, "poly": interp_poly, "step": interp_step}[interp]
    ref = df1_loop(u, lambda n, x: oracle(amps, tab, abs(x)))
    y = np.concatenate([vp.process(u[:97]), vp.process(u[97:])])
    # up to 7 sections with random poles up to 0.95 and up to 4 designs fitted by np.polyfit:
    # 10x the bound of assert_close for the extra sections and the fit's conditioning
    assert_close(y, ref, 1e-9)


def test_tampered_pickle_names_the_missing_args():
    vp = VariablePhaser([1.0, 2.0], [[[1, 0, 0, 1, 0, 0]]] * 2)
    st = vp.__getstate__()
    args = dict(st["args"])
    del args["sos_table"]
    g = object.__new__(VariablePhaser)
    with pytest.raises(ValueError, match=r"state: the 'args' .*missing \['sos_table'\]"):
        g.__setstate__({"args": args, "state": st["state"]})


def test_huge_poly_degree_is_clamped():
    table = [[[1, 0, 0, 1, -0.5, 0]], [[1, 0, 0, 1, -0.4, 0]]]
    a = VariablePhaser([1.0, 2.0], table, interp="poly", poly_degree=2**70, estimator="instantaneous")
    b = VariablePhaser([1.0, 2.0], table, interp="poly", poly_degree=1, estimator="instantaneous")
    x = np.sin(np.arange(200) / 7.0) * 2
    np.testing.assert_array_equal(a.process(x), b.process(x))
