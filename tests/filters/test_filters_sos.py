"""SosFilter: equals scipy.signal.sosfilt, and the streaming contract."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit.filters import SosFilter
from test_filters_oracles import lead_sos, normalise, phase_gain, random_stable_sos

from _gil import assert_main_thread_runs_during  # noqa: E402
from _tolerance import EPS, assert_close_to_peak  # noqa: E402

#: SosFilter against scipy's sosfilt: both are direct form II transposed but round in their own
#: order (Rust may contract a*b+c to FMA, and vectorise differently from scipy's C). Rounding of
#: one section is a few eps of the peak, amplified by ~1/(1-|p|) <= 20 for the random poles (radius
#: <= 0.95) and ~100 for butter(8, 0.02), over up to 8 sections: 1e-12 of the output's peak (~4500
#: eps) holds on any IEEE double machine (bitwise equal on x86-64 here); a wrong coefficient or state
#: update is off by more than 1e-3 of the peak.
REL_SCIPY = 1e-12


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("n_sections", [1, 2, 4, 7])
def test_equals_scipy_sosfilt(seed, n_sections):
    rng = np.random.default_rng(seed)
    sos = random_stable_sos(rng, n_sections)
    u = rng.normal(size=5000)
    assert_close_to_peak(SosFilter(sos).process(u), ss.sosfilt(sos, u), REL_SCIPY)


def test_normalises_by_a0():
    rng = np.random.default_rng(3)
    sos = random_stable_sos(rng, 3)
    scaled = sos * np.array([2.0, -0.5, 4.0])[:, None]  # a0 = 2, -0.5, 4
    u = rng.normal(size=1000)
    f = SosFilter(scaled)
    assert_close_to_peak(f.process(u), ss.sosfilt(normalise(scaled), u), REL_SCIPY)
    # a0 / a0 is 1 to an ulp (the quantity is 1, so this tolerance is relative to it); a row left
    # unnormalised would read 2, -0.5 or 4
    assert np.allclose(f.sos[:, 3], 1.0, rtol=0.0, atol=4 * EPS)


def test_butterworth_designs():
    u = np.random.default_rng(0).normal(size=20000)
    for order, wn in [(4, 0.1), (8, 0.02), (6, [0.05, 0.2])]:
        sos = ss.butter(order, wn, btype="band" if isinstance(wn, list) else "low", output="sos")
        assert_close_to_peak(SosFilter(sos).process(u), ss.sosfilt(sos, u), REL_SCIPY)


def test_state_is_scipys_zf_and_zi():
    rng = np.random.default_rng(5)
    sos = random_stable_sos(rng, 3)
    u = rng.normal(size=400)
    f = SosFilter(sos)
    f.process(u[:250])
    _, zf = ss.sosfilt(sos, u[:250], zi=np.zeros((3, 2)))
    # the state is a running sum of the same products as the output: same bound, relative to its peak
    assert_close_to_peak(f.state(), zf, REL_SCIPY, what="state vs zf:")
    zi = ss.sosfilt_zi(sos) * 0.7
    g = SosFilter(sos)
    g.set_state(zi)
    y_ref, _ = ss.sosfilt(sos, u, zi=zi)
    assert_close_to_peak(g.process(u), y_ref, REL_SCIPY)


@settings(max_examples=30, deadline=None)
@given(cuts=st.lists(st.integers(0, 300), max_size=6), seed=st.integers(0, 1000))
def test_chunking_invariance(cuts, seed):
    rng = np.random.default_rng(seed)
    sos = random_stable_sos(rng, 2)
    u = rng.normal(size=300)
    whole = SosFilter(sos).process(u)
    f = SosFilter(sos)
    edges = [0, *sorted(cuts), 300]
    parts = [f.process(u[a:b]) for a, b in zip(edges[:-1], edges[1:])]
    assert np.array_equal(np.concatenate(parts), whole)


def test_scalar_input_gives_a_one_sample_array():
    sos = [[0.5, 0.5, 0.0, 1.0, -0.2, 0.0]]
    f, g = SosFilter(sos), SosFilter(sos)
    a = [f.process(v) for v in (1.0, 2.0, -1.0)]
    assert all(isinstance(r, np.ndarray) and r.shape == (1,) for r in a)
    assert np.array_equal(np.concatenate(a), g.process([1.0, 2.0, -1.0]))
    with pytest.raises(ValueError, match=r"x\[0\]"):
        f.process(float("nan"))


def test_one_sample_path_matches_blocks():
    rng = np.random.default_rng(8)
    sos = random_stable_sos(rng, 3)
    u = rng.normal(size=200)
    f = SosFilter(sos)
    y = np.array([f.process_sample(v) for v in u])
    assert_close_to_peak(y, ss.sosfilt(sos, u), REL_SCIPY)


def test_state_round_trip_reset_and_copies():
    rng = np.random.default_rng(9)
    sos = random_stable_sos(rng, 2)
    u = rng.normal(size=500)
    f = SosFilter(sos)
    f.process(u[:200])
    s = f.state()
    s_copy = s.copy()
    tail = f.process(u[200:])
    assert np.array_equal(s, s_copy), "state() must be a copy"
    g = SosFilter(sos)
    g.set_state(s)
    assert np.array_equal(g.process(u[200:]), tail)
    f.reset()
    assert np.array_equal(f.state(), np.zeros((2, 2)))
    assert np.array_equal(f.process(u), SosFilter(sos).process(u))


def test_pickle_keeps_coefficients_and_state():
    rng = np.random.default_rng(10)
    sos = random_stable_sos(rng, 2)
    u = rng.normal(size=300)
    f = SosFilter(sos)
    f.process(u[:100])
    g = pickle.loads(pickle.dumps(f))
    assert np.array_equal(g.process(u[100:]), f.process(u[100:]))


def test_out_buffer():
    rng = np.random.default_rng(11)
    sos = random_stable_sos(rng, 2)
    u = rng.normal(size=100)
    out = np.full(100, np.nan)
    r = SosFilter(sos).process(u, out=out)
    assert r is out
    assert np.array_equal(out, SosFilter(sos).process(u))
    with pytest.raises(ValueError, match="out"):
        SosFilter(sos).process(u, out=np.empty(99))
    with pytest.raises(ValueError, match="out"):
        SosFilter(sos).process(u, out=np.empty(100, dtype=np.float32))
    with pytest.raises(TypeError, match="out"):
        SosFilter(sos).process(u, out=[0.0] * 100)


def test_in_place_out_equals_x():
    rng = np.random.default_rng(13)
    sos = random_stable_sos(rng, 2)
    u = rng.normal(size=300)
    ref = ss.sosfilt(sos, u)
    x = u.copy()
    r = SosFilter(sos).process(x, out=x)
    assert r is x
    assert_close_to_peak(x, ref, REL_SCIPY)


def test_native_out_aliasing_is_an_error_not_a_panic():
    from phaserkit import _native

    f = _native.SosFilter(np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]))
    x = np.arange(4.0)
    with pytest.raises(ValueError, match="out"):
        f.process(x, x)


def test_empty_and_list_input():
    f = SosFilter([[1.0, 0.5, 0.0, 1.0, -0.5, 0.0]])
    assert f.process([]).shape == (0,)
    assert_close_to_peak(f.process([1.0, 0.0]), ss.sosfilt([[1.0, 0.5, 0.0, 1.0, -0.5, 0.0]], [1.0, 0.0]), REL_SCIPY)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_names_index_and_keeps_state(bad):
    rng = np.random.default_rng(12)
    sos = random_stable_sos(rng, 2)
    f = SosFilter(sos)
    f.process(rng.normal(size=50))
    before = f.state()
    u = rng.normal(size=20)
    u[13] = bad
    with pytest.raises(ValueError, match=r"x\[13\]"):
        f.process(u)
    assert np.array_equal(f.state(), before)
    with pytest.raises(ValueError, match=r"x\[0\]"):
        f.process_sample(bad)
    assert np.array_equal(f.state(), before)


def test_bad_coefficients():
    with pytest.raises(ValueError, match=r"sos\[1\].*a0"):
        SosFilter([[1, 0, 0, 1, 0, 0], [1, 0, 0, 0, 0.5, 0]])
    with pytest.raises(ValueError, match="sos"):
        SosFilter([[1, 0, 0, 1, 0]])
    with pytest.raises(ValueError, match="sos"):
        SosFilter([[1, 0, np.nan, 1, 0, 0]])
    with pytest.raises(ValueError, match="sos"):
        SosFilter(np.zeros((0, 6)))
    f = SosFilter([[1, 0, 0, 1, 0, 0]])
    with pytest.raises(ValueError, match="state"):
        f.set_state(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="state"):
        f.set_state([[np.nan, 0.0]])


def test_sign_lead_filter_leads():
    fs, f0 = 200.0, 1.0
    sos = lead_sos(40.0, f0, fs)
    _, h = ss.sosfreqz(sos, worN=[f0], fs=fs)
    expected = np.degrees(np.angle(h[0]))
    n = np.arange(4000)
    w = 2 * np.pi * f0 / fs
    y = SosFilter(sos).process(np.sin(w * n))
    ph, g = phase_gain(y, w, 2000, 4000)
    assert ph > 30.0, "a lead network must lead"
    # Read by least squares over 10 cycles after 2000 samples (the poles at 0.963 have decayed by
    # 1e-32) and the fit is exact for a pure sinusoid, so the phase (deg) and the gain (1 at f0 by
    # construction) agree to rounding, far below 1e-6 (measured 8e-12 deg, 2e-14); a filter with a
    # wrong coefficient is off by more than 0.01 deg.
    assert abs(ph - expected) < 1e-6 and abs(g - 1.0) < 1e-6


def test_decaying_input_reaches_exact_zero():
    # Poles near z = 1: without flushing, the states would spend a long time as subnormals.
    sos = ss.butter(2, 0.001, output="sos")
    u = np.zeros(400_000)
    u[:100] = 1.0
    f = SosFilter(sos)
    y = f.process(u)
    assert np.all(f.state() == 0.0)
    tiny = y[(y != 0.0)]
    assert np.all(np.abs(tiny) >= np.finfo(float).tiny), "no subnormal outputs"


def test_gil_released_during_process():
    sos = ss.butter(8, 0.1, output="sos")
    u = np.random.default_rng(0).normal(size=4_000_000)
    f = SosFilter(sos)
    assert_main_thread_runs_during(lambda: f.process(u))


def test_tampered_pickle_state_is_a_value_error():
    f = SosFilter([[1, 0, 0, 1, 0.5, 0]])
    g = object.__new__(SosFilter)
    with pytest.raises(ValueError, match=r"state: the 'args' .*missing \['sos'\]"):
        g.__setstate__({"args": {}, "state": f.state()})
    with pytest.raises(ValueError, match="state: a SosFilter pickle holds a dict"):
        g.__setstate__(None)
