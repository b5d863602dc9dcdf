"""HilbertPhaser (Section VI-A) and PDPhaser (eqs. 13-15): taps, sign, angle, contract, errors."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit.filters import HilbertPhaser, PDPhaser
from test_filters_oracles import phase_gain

from _tolerance import assert_close_to_peak  # noqa: E402

# Hilbert ----------------------------------------------------------------------------------


def hilbert_oracle_taps(L, window):
    """Minus the windowed ideal taps of eq. (12), 2/(pi k) for odd k, centred on D."""
    D = (L - 1) // 2
    g = np.zeros(L)
    for i in range(L):
        k = i - D
        if k % 2:
            g[i] = -window[i] * 2.0 / (np.pi * k)
    return g


@pytest.mark.parametrize(
    "window, w",
    [
        ("hamming", lambda L: np.hamming(L)),
        ("boxcar", lambda L: np.ones(L)),
        ("hann", lambda L: ss.get_window("hann", L + 2, fftbins=False)[1:-1]),
        ("blackman", lambda L: ss.get_window("blackman", L + 2, fftbins=False)[1:-1]),
        (("kaiser", 6.0), lambda L: ss.get_window(("kaiser", 6.0), L, fftbins=False)),
    ],
)
def test_taps_are_the_windowed_ideal_taps(window, w):
    L = 31
    h = HilbertPhaser(20.0, L, window=window)
    # The windows are computed in Rust and by numpy/scipy with their own cos/Bessel routines (a
    # libm may differ by an ulp or two): 1e-13 of the largest tap (~450 eps; measured <= 3e-17 of
    # it); a wrong window or tap is off by > 1e-3 of it.
    assert_close_to_peak(h.taps, hilbert_oracle_taps(L, w(L)), 1e-13, what="taps:")
    assert h.delay == 15


def test_output_is_the_documented_sum():
    rng = np.random.default_rng(0)
    L, phi = 21, 35.0
    u = rng.normal(size=500)
    h = HilbertPhaser(phi, L)
    g = hilbert_oracle_taps(L, np.hamming(L))
    D = (L - 1) // 2
    up = np.concatenate([np.zeros(L), u])
    ref = np.array([
        np.cos(np.radians(phi)) * up[L + n - D] + np.sin(np.radians(phi)) * sum(g[k] * up[L + n - k] for k in range(L))
        for n in range(len(u))
    ])
    # a 21-tap sum in another order (SIMD, FMA): ~21 eps of the terms' size, 1e-13 of the output's
    # peak leaves > 10x (measured 1.4e-16 of it); a tap or delay off by one is off by > 1e-2
    assert_close_to_peak(h.process(u), ref, 1e-13, what="output vs the sum:")


@pytest.mark.parametrize("phi", [-60.0, -15.0, 10.0, 45.0, 80.0])
@pytest.mark.parametrize("window", ["hamming", "blackman"])
def test_sign_output_leads_the_delayed_input_by_phi(phi, window):
    L, period = 101, 16.0
    w = 2 * np.pi / period
    h = HilbertPhaser(phi, L, window=window)
    n = np.arange(3200)
    y = h.process(np.sin(w * n))
    ph, g = phase_gain(y, w, 400, 3200, delay=h.delay)
    assert np.sign(ph) == np.sign(phi)
    # Degrees and gain: what is left is the ripple of a 101-tap windowed Hilbert transformer at 1/16
    # of fs, not rounding (measured <= 0.047 deg and 0.0016 with hamming); a sign or delay error
    # is off by 2 phi or by a sample (22.5 deg).
    assert abs(ph - phi) < 0.2 and abs(g - 1.0) < 0.01


def test_eq9_sign_is_a_lag():
    # y = cos(phi) u + sin(phi) H[u] with the Hilbert transformer (H{cos} = sin) lags by phi:
    # our taps are -H, so the paper's form is our phaser with -phi.
    L, w, phi = 101, 2 * np.pi / 16.0, 30.0
    n = np.arange(3200)
    u = np.sin(w * n)
    h_taps = -HilbertPhaser(phi, L).taps  # the Hilbert transformer itself
    hu = np.convolve(u, h_taps)[: len(u)]
    D = (L - 1) // 2
    ud = np.concatenate([np.zeros(D), u[:-D]])
    paper = np.cos(np.radians(phi)) * ud + np.sin(np.radians(phi)) * hu
    ph, _ = phase_gain(paper, w, 400, 3200, delay=D)
    # the same transformer ripple as above (measured 0.041 deg); the other sign is 60 deg off
    assert abs(ph + phi) < 0.2


def test_amplitude_dependent_phi_held_equals_fixed():
    L = 41
    amps, phis = [0.5, 1.0, 2.0], [10.0, 30.0, 50.0]
    u = np.random.default_rng(1).normal(size=800)
    for a, phi in ((0.5, 10.0), (0.75, 20.0), (1.5, 40.0), (9.0, 50.0), (0.1, 10.0)):
        h = HilbertPhaser(phis, L, amplitudes=amps, estimator="reversal", hysteresis=1e9, initial_amplitude=a)
        # phi interpolated (20 = 10 + 0.25 * 40 may round differently from 20.0) then cos/sin:
        # a few eps of the output's peak (measured 1.3e-16 of it); the neighbouring design is off
        # by > 1e-2 of it
        assert_close_to_peak(h.process(u), HilbertPhaser(phi, L).process(u), 1e-13, what=f"held {a}:")
    law = HilbertPhaser(lambda a: 10.0 + 20.0 * a, L, amplitudes=[0.0, 2.0], hysteresis=1e9, initial_amplitude=1.0)
    assert_close_to_peak(law.process(u), HilbertPhaser(30.0, L).process(u), 1e-13, what="law:")


def test_amplitude_dependent_phi_follows_the_input():
    L, period = 61, 20.0
    w = 2 * np.pi / period
    n = np.arange(4000)
    h = HilbertPhaser([10.0, 40.0], L, amplitudes=[0.5, 2.0], estimator="reversal")
    y = h.process(1.25 * np.sin(w * n))
    ph, _ = phase_gain(y, w, 1000, 4000, delay=h.delay)
    # the amplitude (relative to 1.25) is read at the sampled peaks (measured exact); the phase
    # (deg) carries the 61-tap ripple (measured 0.043 deg), and the end designs are 15 deg off
    assert abs(h.amplitude - 1.25) < 0.01
    assert abs(ph - 25.0) < 0.5


# PD ---------------------------------------------------------------------------------------


def pd_oracle(u, phi_deg, f0, fs, fr, exact=True):
    wr = 2 * np.pi * fr
    b, a = ss.bilinear([wr, 0.0], [1.0, wr], fs)  # D(s) = wr s / (s + wr)
    d = ss.lfilter(b, a, u)
    _, h = ss.freqz(b, a, worN=[f0], fs=fs)
    phi = np.radians(phi_deg)
    if exact:
        beta = np.sin(phi) / h[0].imag
        alpha = np.cos(phi) - beta * h[0].real
    else:
        alpha, beta = np.cos(phi), np.sin(phi) / (2 * np.pi * f0)
    return alpha * u + beta * d


@pytest.mark.parametrize("exact", [True, False])
def test_pd_equals_its_definition(exact):
    u = np.random.default_rng(2).normal(size=1000)
    p = PDPhaser(25.0, 2.0, 500.0, rolloff_hz=30.0, exact=exact)
    # the derivative filter (pole 0.68) and the weights, in Rust and in scipy's lfilter/freqz:
    # rounding of a few eps of the output's peak (~23, measured 3e-16 of it); 1e-12 of it keeps
    # > 1000x margin, and a wrong weight or roll-off is off by > 1e-3 of it
    assert_close_to_peak(p.process(u), pd_oracle(u, 25.0, 2.0, 500.0, 30.0, exact), 1e-12, what="PD:")


@pytest.mark.parametrize("phi", [-45.0, -5.0, 5.0, 30.0, 70.0])
def test_pd_sign_and_exact_angle_at_f0(phi):
    fs, f0 = 1000.0, 3.0
    w = 2 * np.pi * f0 / fs
    n = np.arange(6000)
    p = PDPhaser(phi, f0, fs)
    y = p.process(np.sin(w * n))
    ph, g = phase_gain(y, w, 2000, 6000)
    assert np.sign(ph) == np.sign(phi)
    # The exact weights give phi and unit gain at f0 by construction; the least-squares read of
    # a settled pure sinusoid only adds rounding (measured <= 1.2e-13 deg, 1.3e-15); the paper
    # weights are off by degrees.
    assert abs(ph - phi) < 1e-6 and abs(g - 1.0) < 1e-6


def test_pd_paper_weights_are_close_but_not_exact():
    fs, f0 = 1000.0, 3.0
    p = PDPhaser(30.0, f0, fs, exact=False)
    alpha, beta = p.weights(30.0)
    # relative 1e-6 (pytest.approx): the same formula in Rust, to a few ulps; the exact weights
    # differ from these by 6% and 1%
    assert alpha == pytest.approx(np.cos(np.radians(30.0)))
    assert beta == pytest.approx(np.sin(np.radians(30.0)) / (2 * np.pi * f0))
    w = 2 * np.pi * f0 / fs
    n = np.arange(6000)
    ph, _ = phase_gain(p.process(np.sin(w * n)), w, 2000, 6000)
    assert 20.0 < ph < 30.0  # the roll-off at 10 f0 costs a few degrees


def test_pd_amplitude_dependent_phi():
    fs, f0 = 1000.0, 3.0
    w = 2 * np.pi * f0 / fs
    n = np.arange(6000)
    p = PDPhaser([5.0, 45.0], f0, fs, amplitudes=[0.2, 1.0], estimator="peak", release_s=100.0)
    y = p.process(0.6 * np.sin(w * n))
    ph, g = phase_gain(y, w, 3000, 6000)
    # the peak envelope droops between peaks (release 100 s: measured 1e-3 below 0.6), which moves
    # phi by 50 deg/0.8 per unit (measured 0.044 deg) and the gain by its residual (measured 6e-5);
    # the end designs are 20 deg off
    assert abs(p.amplitude - 0.6) < 0.01
    assert abs(ph - 25.0) < 0.6 and abs(g - 0.6) < 1e-3


# Contract and errors, both ----------------------------------------------------------------


def makers():
    return [
        lambda: HilbertPhaser(30.0, 31),
        lambda: HilbertPhaser([5.0, 40.0], 31, amplitudes=[0.2, 1.0], estimator="peak", fs=100.0, release_s=0.5),
        lambda: PDPhaser(20.0, 1.0, 100.0),
        lambda: PDPhaser([5.0, 40.0], 1.0, 100.0, amplitudes=[0.2, 1.0], estimator="reversal"),
    ]


@settings(max_examples=20, deadline=None)
@given(which=st.integers(0, 3), cuts=st.lists(st.integers(0, 400), max_size=5), seed=st.integers(0, 50))
def test_chunking_invariance(which, cuts, seed):
    make = makers()[which]
    u = np.sin(np.arange(400) * 0.1) + 0.2 * np.random.default_rng(seed).normal(size=400)
    whole = make().process(u)
    f = make()
    edges = [0, *sorted(cuts), 400]
    parts = np.concatenate([f.process(u[a:b]) for a, b in zip(edges[:-1], edges[1:])])
    assert np.array_equal(parts, whole)


@pytest.mark.parametrize("which", range(4))
def test_state_round_trip_pickle_reset_sample(which):
    make = makers()[which]
    u = np.sin(np.arange(300) * 0.1)
    f = make()
    f.process(u[:111])
    s = f.state()
    tail = f.process(u[111:])
    g = make()
    g.set_state(s)
    assert np.array_equal(g.process(u[111:]), tail)
    h = make()
    h.process(u[:111])
    assert np.array_equal(pickle.loads(pickle.dumps(h)).process(u[111:]), tail)
    f.reset()
    assert np.array_equal(f.process(u), make().process(u))
    one = make()
    # the block kernel may use FMA, the one-sample path not: a few eps of the peak (measured equal)
    assert_close_to_peak([one.process_sample(x) for x in u], make().process(u), 1e-13, what="one sample:")
    out = np.empty(300)
    assert make().process(u, out=out) is out


@pytest.mark.parametrize("which", range(4))
def test_non_finite_input_keeps_state(which):
    f = makers()[which]()
    f.process(np.sin(np.arange(50) * 0.1))
    before = f.state()
    u = np.zeros(9)
    u[4] = np.inf
    with pytest.raises(ValueError, match=r"x\[4\]"):
        f.process(u)
    assert np.array_equal(f.state(), before)


def test_errors_name_the_argument():
    for bad in (90.0, -90.0, 120.0, np.nan):
        with pytest.raises(ValueError, match="phi_deg"):
            HilbertPhaser(bad, 31)
        with pytest.raises(ValueError, match="phi_deg"):
            PDPhaser(bad, 1.0, 100.0)
    with pytest.raises(ValueError, match=r"phi_deg\[1\]"):
        HilbertPhaser([10.0, 95.0], 31, amplitudes=[0.1, 1.0])
    with pytest.raises(ValueError, match="phi_deg"):
        HilbertPhaser([10.0, 20.0], 31)  # an array needs amplitudes
    with pytest.raises(ValueError, match="phi_deg"):
        PDPhaser([10.0, 20.0, 30.0], 1.0, 100.0, amplitudes=[0.1, 1.0])
    with pytest.raises(ValueError, match="amplitudes"):
        HilbertPhaser([10.0, 20.0], 31, amplitudes=[1.0, 0.5])
    for L in (30, 1, 2):
        with pytest.raises(ValueError, match="numtaps"):
            HilbertPhaser(10.0, L)
    with pytest.raises(ValueError, match="window"):
        HilbertPhaser(10.0, 31, window="triangle-ish")
    with pytest.raises(ValueError, match="window"):
        HilbertPhaser(10.0, 31, window=np.ones(30))
    with pytest.raises(ValueError, match="f0_hz"):
        PDPhaser(10.0, 60.0, 100.0)
    with pytest.raises(ValueError, match="fs"):
        PDPhaser(10.0, 1.0, -100.0)
    with pytest.raises(ValueError, match="rolloff_hz"):
        PDPhaser(10.0, 1.0, 100.0, rolloff_hz=0.0)
    with pytest.raises(ValueError, match="estimator"):
        PDPhaser([10.0, 20.0], 1.0, 100.0, amplitudes=[0.1, 1.0], estimator="magic")


# ---------------------------------------------------------------------------------------------
# bad inputs and pickles (review findings)


@pytest.mark.parametrize("numtaps", [2**70 + 1, 10**12 + 1])
def test_hilbert_huge_numtaps_refused(numtaps):
    with pytest.raises(ValueError, match=r"numtaps: must be an odd integer in \[3, 100001\]"):
        HilbertPhaser(30.0, numtaps)


@pytest.mark.parametrize("beta", [1e3, 1e12])
def test_hilbert_kaiser_beta_range(beta):
    with pytest.raises(ValueError, match=r"window\[1\] \(kaiser beta\): must satisfy \|beta\| <= 700"):
        HilbertPhaser(30.0, 31, window=("kaiser", beta))


def test_callable_phi_pickles_as_its_table():
    h = HilbertPhaser(lambda a: 10.0 * a, 31, amplitudes=[1.0, 2.0])
    h.process(np.sin(np.arange(100) / 5.0))
    h2 = pickle.loads(pickle.dumps(h))
    np.testing.assert_array_equal(h2.phi_deg, [10.0, 20.0])
    x = np.cos(np.arange(50) / 3.0)
    np.testing.assert_array_equal(h2.process(x), h.process(x))
    p = PDPhaser(lambda a: 10.0 * a, 1.0, 1000.0, amplitudes=[1.0, 2.0])
    p2 = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(p2.process(x), p.process(x))


def test_callable_phi_returning_a_non_number():
    with pytest.raises(TypeError, match="phi_deg: the callable returned str"):
        HilbertPhaser(lambda a: "ten", 31, amplitudes=[1.0, 2.0])


@pytest.mark.parametrize("kw, name", [
    (dict(f0_hz=1e-300), "f0_hz"),
    (dict(rolloff_hz=1e-300), "rolloff_hz"),
    (dict(rolloff_hz=1e300), "rolloff_hz"),
    (dict(fs=1e300), "f0_hz"),
])
def test_pd_extreme_time_constants(kw, name):
    args = dict(phi_deg=30.0, f0_hz=1.0, fs=1000.0)
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        PDPhaser(**args)


def test_pd_non_finite_weights_refused():
    with pytest.raises(ValueError, match="f0_hz, rolloff_hz, fs: the weights"):
        PDPhaser(30.0, 1e-301, 1e-300)


@pytest.mark.parametrize("make", [lambda: HilbertPhaser(30.0, 31), lambda: PDPhaser(30.0, 1.0, 1000.0)])
def test_tampered_pickle_state(make):
    f = make()
    st = f.__getstate__()
    cls = type(f)
    for bad, pattern in [
        ({}, "keys 'args' and 'state'"),
        ({"args": st["args"]}, "keys 'args' and 'state'"),
        ({"args": None, "state": st["state"]}, "'args' of a .* must be a dict"),
        ({"args": {}, "state": st["state"]}, "missing"),
        ({"args": {**st["args"], "zz": 1}, "state": st["state"]}, "unexpected"),
    ]:
        g = object.__new__(cls)
        with pytest.raises(ValueError, match=f"state: .*{pattern}"):
            g.__setstate__(bad)
