"""First harmonic, Bode and phi(A) on synthetic data with known answers.

Oracles: closed-form sines, the exact DFT of a noise-free periodic output over whole cycles
(integer samples per cycle), scipy.signal.freqz for linear filters. Never the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import phaserkit as pk
from phaserkit import excite, identify

from _tolerance import assert_close_to_peak, peak  # noqa: E402


# ---------------------------------------------------------------------------- oracles and helpers


def dft_phasor(x: np.ndarray, samples_per_cycle: int, cycles: int) -> complex:
    """Fourier coefficient at the fundamental over exactly `cycles` periods (slow and obvious)."""
    n = samples_per_cycle * cycles
    k = np.arange(n)
    return complex(2.0 / n * np.sum(x[:n] * np.exp(-2j * np.pi * k / samples_per_cycle)))


def relay_grid(n: int = 24, lo: float = -1.0, hi: float = 1.0, width: float = 0.6, bias: float = 0.8):
    """A Preisach operator from a triangular grid of relays with a smooth, peaked weight."""
    g = np.linspace(lo, hi, n)
    a, b = np.meshgrid(g, g, indexing="ij")
    m = a > b
    al, be = a[m], b[m]
    w = np.exp(-(((al - be) / width) ** 2) - ((al + be) / bias) ** 2)
    return pk.Preisach.from_relays(al, be, w)


def sine(n, fs, f, amp=1.0, phase=0.0):
    return amp * np.sin(2 * np.pi * f * np.arange(n) / fs + phase)


# ---------------------------------------------------------------------------- first_harmonic: exactness


@settings(max_examples=25, deadline=None)
@given(
    gain=st.floats(0.01, 100.0),
    phase_deg=st.floats(-170.0, 170.0),
    cycles=st.floats(1.3, 20.0),
    drift=st.floats(-1.0, 1.0),
)
def test_lsq_exact_on_sine_with_drift_and_nonwhole_cycles(gain, phase_deg, cycles, drift):
    fs, f0 = 500.0, 3.0
    n = int(cycles * fs / f0)
    t = np.arange(n) / fs
    u = np.sin(2 * np.pi * f0 * t)
    y = gain * np.sin(2 * np.pi * f0 * t + math.radians(phase_deg)) + drift * t + 0.3
    r = identify.first_harmonic(u, y, fs, f0)
    # exact up to rounding, and the rounding is that of the record's peak (drift and offset reach
    # 700x a gain of 0.01), not of the fundamental: the fitted phasor is within 1e-12 of peak(y)
    # (measured 11 eps = 2.4e-15 of it over 300 draws including the extremes, 400x below; a
    # one-sample misalignment moves it by ~4e-2 of the gain). Gain (relative) and phase (rad)
    # inherit that bound divided by the gain.
    tol = 1e-12 * peak(y)
    assert_close_to_peak(r.gain * np.exp(1j * r.phase), gain * np.exp(1j * math.radians(phase_deg)), 1e-12,
                         scale=peak(y), what="phasor:")
    assert r.gain == pytest.approx(gain, rel=tol / gain, abs=0)
    assert r.phase_deg == pytest.approx(phase_deg, rel=0, abs=math.degrees(tol / gain))
    assert r.phase == pytest.approx(math.radians(phase_deg), rel=0, abs=tol / gain)


def test_lsq_unbiased_with_strong_harmonics_nonwhole_cycles_and_drift():
    # a B-H-like output: 30 % third harmonic, 10 % fifth and second, 7.37 cycles, drift
    fs, f0 = 1000.0, 2.0
    n = int(7.37 * fs / f0)
    t = np.arange(n) / fs
    w = 2 * np.pi * f0
    u = np.sin(w * t)
    phi = math.radians(-37.0)
    y = np.sin(w * t + phi) + 0.3 * np.sin(3 * (w * t) + 0.4) + 0.1 * np.sin(5 * w * t - 1.0) + 0.1 * np.cos(2 * w * t) + 0.5 * t
    good = identify.first_harmonic(u, y, fs, f0)
    # with the harmonics and the trend in the model the fit is exact up to rounding of the record's
    # peak (the fundamental has amplitude 1): 1e-12 x peak(y) in radians (measured 1.4e-14 deg,
    # 8e-5 of the bound; the biased fit below is off by 0.14 deg)
    assert good.phase_deg == pytest.approx(-37.0, rel=0, abs=math.degrees(1e-12 * peak(y)))
    # the warning, shown: a trend without enough harmonics absorbs them and biases phi
    bad = identify.first_harmonic(u, y, fs, f0, harmonics=0)
    assert abs(bad.phase_deg + 37.0) > 0.05  # a modelling bias, in degrees (measured 0.14)
    trimmed = identify.first_harmonic(u, y, fs, f0, harmonics=0, trend=-1, trim=True)
    assert trimmed.cycles == pytest.approx(7.0)


def test_noise_limit_and_reported_std():
    # Cramer-Rao bound for the phase of a sine in white noise: sigma / A * sqrt(2 / N);
    # 1 % noise, 10 cycles at 160 samples per cycle gives about 0.02 deg
    fs, f0, cycles, sigma = 160.0, 1.0, 10, 0.01
    n = int(cycles * fs / f0)
    u = sine(n, fs, f0)
    y0 = sine(n, fs, f0, 1.0, -0.5)
    rng = np.random.default_rng(7)
    est, rep = [], []
    draws = 150
    for _ in range(draws):
        r = identify.first_harmonic(u, y0 + sigma * rng.standard_normal(n), fs, f0)
        est.append(r.phase_deg)
        rep.append(r.phase_std_deg)
    bound = math.degrees(sigma * math.sqrt(2.0 / n))
    assert bound == pytest.approx(0.02, rel=0.05)  # the comment's arithmetic (0.0203)
    # statistical: a sample std of 150 draws scatters by 1/sqrt(2 x 150) = 5.8 %, so 0.2 is 3.4
    # sigma (measured +5.8 % and -5.5 %); the mean's bound is 4 standard errors (measured 0.016 of it)
    assert np.std(est) == pytest.approx(bound, rel=0.2)
    assert np.mean(rep) == pytest.approx(np.std(est), rel=0.2)
    assert abs(np.mean(est) - math.degrees(-0.5)) < 4 * bound / math.sqrt(draws)


def test_gain_std_is_calibrated():
    fs, f0 = 200.0, 2.0
    n = 1234
    u = sine(n, fs, f0)
    y0 = sine(n, fs, f0, 3.0, -0.2)
    rng = np.random.default_rng(3)
    g, s = [], []
    for _ in range(120):
        r = identify.first_harmonic(u + 0.01 * rng.standard_normal(n), y0 + 0.05 * rng.standard_normal(n), fs, f0)
        g.append(r.gain)
        s.append(r.gain_std)
    # statistical: the sample std of 120 draws scatters by 1/sqrt(240) = 6.5 %, 0.25 is 3.9 sigma
    # (measured -2.5 %)
    assert np.mean(s) == pytest.approx(np.std(g), rel=0.25)


def test_dft_and_bandpass_xcorr_on_a_clean_long_record():
    fs, f0 = 400.0, 1.0
    n = int(40 * fs / f0)
    u = sine(n, fs, f0, 2.0)
    y = sine(n, fs, f0, 1.0, math.radians(-25.0))
    # whole cycles, no drift: the DFT is exact up to rounding; the phase in radians is the relative
    # error of the phasors (both signals are their fundamental, so that is relative to their peaks):
    # 1e-12 rad (measured 1.7e-13 deg = 3e-15 rad, 300x below; 16000-sample sums, pairwise or not)
    dft = identify.first_harmonic(u, y, fs, f0, method="dft")
    assert dft.phase_deg == pytest.approx(-25.0, rel=0, abs=math.degrees(1e-12))
    bp = identify.first_harmonic(u, y, fs, f0, method="bandpass_xcorr")
    # the paper's estimator's own bias (filter edges, parabolic peak of the cross-correlation), in
    # degrees: measured -0.198. One sample of lag is 360/400 = 0.9 deg here and the parabolic
    # peak places the lag to a fraction of a sample, so a third of a sample (0.3 deg) bounds it
    # without sitting on the value scipy's band-pass of the day gives (0.2 did, within 1 %)
    assert bp.phase_deg == pytest.approx(-25.0, abs=0.3)
    assert bp.gain == pytest.approx(0.5, rel=0.01)  # RMS ratio after the band-pass (measured 5e-4)
    assert math.isnan(bp.phase_std)


# ---------------------------------------------------------------------------- through the Preisach operator


def _preisach_record(amp, cycles_analysed, spc=200, settle=2, seed=None):
    pr = relay_grid()
    fs, f0 = float(spc), 1.0
    n_total = int((settle + cycles_analysed + 1) * spc)
    u = sine(n_total, fs, f0, amp)
    pr.reset()
    y = pr.process(u)
    return pr, fs, f0, u, y


def test_preisach_phase_rms_error_under_noise_drift_nonwhole_cycles():
    """Must show: RMS <= 0.05 deg with 1 % noise, 10 % drift, a non-whole number of cycles."""
    spc, settle = 200, 2
    _, fs, f0, u, y = _preisach_record(0.7, 11, spc, settle)
    steady_u, steady_y = u[settle * spc :], y[settle * spc :]
    truth = np.angle(dft_phasor(steady_y, spc, 10) / dft_phasor(steady_u, spc, 10))
    n = int(10.37 * spc)  # non-whole cycles
    uu, y_clean = steady_u[:n], steady_y[:n]
    span = np.ptp(y_clean)
    rng = np.random.default_rng(2026)
    errs = []
    for _ in range(60):
        yy = y_clean + 0.10 * span * np.linspace(0.0, 1.0, n) + 0.01 * span * rng.standard_normal(n)
        errs.append(identify.first_harmonic(uu, yy, fs, f0).phase - truth)
    rms_deg = math.degrees(math.sqrt(np.mean(np.square(errs))))
    # the requirement, in degrees; noise-limited (measured 0.027 with this seed)
    assert rms_deg <= 0.05, rms_deg
    # the truth is a real lag, so the test is not vacuous
    assert math.degrees(truth) < -5.0


def test_bode_set_recovers_amplitude_dependence_of_phi():
    pr = relay_grid(40)
    amps = [0.15, 0.3, 0.5, 0.75, 1.0]
    fs = 100.0
    freqs = [0.25, 0.5, 1.0]  # 400, 200, 100 samples per cycle: whole, so the DFT oracle is exact
    bs = identify.bode_set(pr, amps, freqs, fs, cycles=6, settle_cycles=2, progress=False)
    lag = identify.quasistatic_phase(bs)
    # the simulated amplitudes are the ones asked for (measured equal); relative to the largest
    assert_close_to_peak(lag.amplitudes, amps, 1e-12, what="amplitudes:")
    truth = np.zeros((len(amps), len(freqs)))
    for i, a in enumerate(amps):
        for j, f in enumerate(freqs):
            spc = int(fs / f)
            pr.reset()
            u = sine(8 * spc, fs, f, a)
            y = pr.process(u)
            truth[i, j] = -np.angle(dft_phasor(y[2 * spc :], spc, 6) / dft_phasor(u[2 * spc :], spc, 6))
    truth_deg = np.degrees(truth)
    measured = -np.array([fr.phase_deg for fr in bs])
    # degrees: the fit (with harmonics) against the DFT over the same whole cycles; the relay output
    # is a staircase whose harmonics the fit models only up to its order (measured 6.4e-4 deg, 16x
    # below 0.01; lags are 10.7 deg and more)
    assert np.max(np.abs(measured - truth_deg)) < 0.01
    # phi is the flat-range mean: inside the spread of the per-frequency truths (0.01 deg is the
    # slack of the line above; measured 0.021 deg inside without it)
    assert np.all(lag.phi_deg >= truth_deg.min(axis=1) - 0.01)
    assert np.all(lag.phi_deg <= truth_deg.max(axis=1) + 0.01)
    assert np.ptp(truth_deg.mean(axis=1)) > 3.0  # the amplitude dependence is there to recover
    # rate independence: the whole band is flat
    assert np.all(lag.n_points == 3)
    assert np.all(lag.f_lo_hz == 0.25) and np.all(lag.f_hi_hz == 1.0)


def test_quasistatic_range_stops_where_linear_dynamics_add_lag():
    from scipy import signal

    pr = relay_grid()
    fs = 200.0
    # hysteresis in parallel with a first-order low-pass at 20 Hz: the phase is flat at low f only
    b, a = signal.butter(1, 20.0, fs=fs)

    def plant(u):
        pr.reset()
        return pr.process(u) + 30.0 * signal.lfilter(b, a, u)

    freqs = [0.05, 0.1, 0.2, 0.5, 5.0, 10.0]
    bs = identify.bode_set(plant, [0.5], freqs, fs, cycles=4, settle_cycles=2, progress=False)
    lag = identify.quasistatic_phase(bs, tol_deg=0.5)
    # grid frequencies picked, not computed: rel=0.01 only tells 0.05 from 0.1 and 0.5 from 5
    assert lag.f_lo_hz[0] == pytest.approx(0.05, rel=0.01)
    assert lag.f_hi_hz[0] == pytest.approx(0.5, rel=0.01)
    assert lag.n_points[0] == 4
    fr = bs[0]
    assert np.all(fr.phase[-2:] < fr.phase[:4].min())


def test_quasistatic_phase_on_a_constructed_response():
    f = np.array([0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0])
    ph = np.radians([-9.9, -10.0, -10.1, -10.0, -13.0, -25.0, -60.0])
    fr = identify.FrequencyResponse(
        f_hz=f, response=2.0 * np.exp(1j * ph), gain_std=np.full(7, 0.01), phase_std=np.full(7, 1e-4),
        amplitude=np.full(7, 0.5), u_amplitude=np.full(7, 0.5),
    )
    lag = identify.quasistatic_phase([fr], tol_deg=0.5)
    # the equal-weight mean of -9.9, -10, -10.1, -10 (measured 10 - 1e-14); 0.05 deg is a tenth of
    # the spread, so a plateau of the wrong length fails
    assert lag.phi_deg[0] == pytest.approx(10.0, abs=0.05)
    assert lag.phase[0] == pytest.approx(-lag.phi[0])
    assert (lag.f_lo_hz[0], lag.f_hi_hz[0], lag.n_points[0]) == (0.01, 0.3, 4)
    assert lag.phi_std_deg[0] > 0
    assert lag.band_hz == (0.01, 0.3)
    lag_hi = identify.quasistatic_phase([fr], tol_deg=0.5, f_max_hz=0.05)
    assert lag_hi.n_points[0] == 2


# ---------------------------------------------------------------------------- Bode of linear systems


def _iir():
    from scipy import signal

    return signal.butter(2, 8.0, fs=100.0)


def test_bode_stepped_sine_matches_freqz():
    from scipy import signal

    b, a = _iir()
    fs = 100.0
    ex = excite.stepped_sine([0.5, 2.0], [0.3, 1.0, 3.0, 7.0, 15.0], fs, cycles=8, settle_cycles=3)
    y = signal.lfilter(b, a, ex.u)
    fr = identify.bode(ex.u, y, fs, segments=ex)
    _, h = signal.freqz(b, a, worN=fr.f_hz, fs=fs)
    assert len(fr) == 10
    # the stepped sine's error is the transient left after 3 settle cycles, relative to the
    # response's peak (|h| <= 1): measured 1.3e-5 of it at 15 Hz (1e-15 below 7 Hz), 2e-4 leaves 16x;
    # a one-sample delay would give 0.9 at 15 Hz
    assert_close_to_peak(fr.response, h, 2e-4, what="stepped sine vs freqz:")
    # the excitation's amplitudes, carried over (measured equal): relative to the largest
    assert_close_to_peak(fr.amplitude, np.repeat([0.5, 2.0], 5), 1e-12, what="amplitudes:")


def test_bode_log_sweep_sliding_matches_freqz():
    from scipy import signal

    b, a = _iir()
    fs = 100.0
    ex = excite.log_sweep(1.0, 0.5, 20.0, 120.0, fs)
    y = signal.lfilter(b, a, ex.u)
    for fr in (identify.bode(ex.u, y, fs, segments=ex, window_cycles=6), identify.bode(ex.u, y, fs, method="sliding", window_cycles=6)):
        _, h = signal.freqz(b, a, worN=fr.f_hz, fs=fs)
        assert len(fr) > 20
        assert fr.f_hz.min() < 1.0 and fr.f_hz.max() > 15.0
        # the sweep's own bias (the frequency changes inside a window), not rounding: degrees
        # (measured 0.08 and 0.43) and a relative gain error (measured 0.0018 and 0.021)
        err = np.abs(np.degrees(np.angle(fr.response / h)))
        assert np.max(err) < 1.0, np.max(err)
        assert np.allclose(np.abs(fr.response), np.abs(h), rtol=0.03, atol=0)


def test_bode_h1_with_coherence():
    from scipy import signal

    b, a = _iir()
    fs = 100.0
    rng = np.random.default_rng(5)
    u = rng.standard_normal(60000)
    y = signal.lfilter(b, a, u) + 0.01 * rng.standard_normal(u.shape[0])
    fr = identify.bode(u, y, fs, method="h1", nperseg=512, band_hz=(0.5, 20.0))
    _, h = signal.freqz(b, a, worN=fr.f_hz, fs=fs)
    assert fr.coherence is not None and np.all(fr.coherence > 0.95)
    # noise-limited (1 % output noise, 117 averages), relative to the response's peak (|h| <= 1):
    # measured 2.9e-3 of it
    assert_close_to_peak(fr.response, h, 0.02, what="H1 vs freqz:")
    assert np.all(fr.phase_std < 0.05)


# ---------------------------------------------------------------------------- bode_set on measured data


def test_bode_set_measured_pairs_mapping_and_records():
    fs, f0 = 100.0, 1.0
    items, amps, truths = [], [1.0, 0.4, 2.0], []
    for i, a in enumerate(amps):
        n = 733
        u = sine(n, fs, f0, a)
        y = sine(n, fs, f0, 3.0 * a, -0.1 * (i + 1))
        items.append((u, y))
        truths.append(-0.1 * (i + 1))
    bs = identify.bode_set(items, f_hz=f0, fs=fs)
    # fitted amplitudes of clean sines (measured 2e-16 relative); rtol, no absolute floor
    assert np.allclose(bs.amplitudes, sorted(amps), rtol=1e-3, atol=0)
    lag = identify.quasistatic_phase(bs)
    order = np.argsort(amps)
    # clean sines: the phase in radians is the relative error of the phasor, rounding only
    # (measured 6e-16 rad; 1e-12 leaves 1600x)
    assert np.allclose(lag.phi, -np.asarray(truths)[order], rtol=0, atol=1e-12)
    bs2 = identify.bode_set(dict(zip(amps, items)), f_hz=f0, fs=fs)
    assert np.array_equal(bs2.amplitudes, np.sort(amps))
    ex = excite.stepped_sine(1.0, [0.5, 2.0], fs)
    bs3 = identify.bode_set([(ex.u, 2 * ex.u, ex)], fs=fs)
    # y = 2u: doubling is exact in binary, so the ratio is 2 up to rounding (measured exactly 2)
    assert len(bs3[0]) == 2 and np.allclose(bs3[0].magnitude, 2.0, rtol=1e-12, atol=0)


def test_progress_bar_shown_and_suppressed(capsys):
    pr = relay_grid(8)
    identify.bode_set(pr, [0.5, 1.0], [1.0], 50.0, cycles=2, progress=True)
    assert "bode_set" in capsys.readouterr().err
    identify.bode_set(pr, [0.5, 1.0], [1.0], 50.0, cycles=2, progress=False)
    assert capsys.readouterr().err == ""
    # default: only on a terminal, and pytest's captured stderr is not one
    identify.bode_set(pr, [0.5, 1.0], [1.0], 50.0, cycles=2)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------------------- errors name the parameter


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(f0=60.0), r"f0: .*Nyquist"),
        (dict(f0=0.01), r"f0: the record holds 0\.\d+ cycles"),
        (dict(f0=-1.0), r"f0: must be > 0"),
        (dict(fs=0.0), r"fs: must be > 0"),
        (dict(method="fft"), r"method: expected one of"),
        (dict(harmonics=40), r"harmonics: 40 harmonics"),
        (dict(trend=-2), r"trend: must be >= -1"),
    ],
)
def test_first_harmonic_errors(kwargs, match):
    args = dict(u=sine(400, 100.0, 2.0), y=sine(400, 100.0, 2.0), fs=100.0, f0=2.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        identify.first_harmonic(**args)


def test_first_harmonic_input_errors():
    u = sine(400, 100.0, 2.0)
    y = u.copy()
    y[123] = np.nan
    with pytest.raises(ValueError, match=r"y\[123\] is .*nan"):
        identify.first_harmonic(u, y, 100.0, 2.0)
    with pytest.raises(ValueError, match=r"u and y: expected the same length, got 400 and 399"):
        identify.first_harmonic(u, u[:-1], 100.0, 2.0)
    with pytest.raises(ValueError, match=r"u: no component at f0"):
        identify.first_harmonic(np.zeros(400), u, 100.0, 2.0)
    with pytest.raises(TypeError, match=r"u: expected an array"):
        identify.first_harmonic("abc", u, 100.0, 2.0)


def test_bode_and_bode_set_errors():
    u = sine(400, 100.0, 2.0)
    with pytest.raises(ValueError, match=r"segments, f_hz"):
        identify.bode(u, u, 100.0)
    with pytest.raises(ValueError, match=r"segments\[0\]: samples \[0, 500\) outside the record of 400"):
        identify.bode(u, u, 100.0, segments=[(0, 500, 2.0)])
    with pytest.raises(ValueError, match=r"amplitudes: 2 given for 1 records"):
        identify.bode_set([(u, u)], [1.0, 2.0], f_hz=2.0, fs=100.0)
    with pytest.raises(ValueError, match=r"source\[1\]: .*y\[5\] is .*nan"):
        bad = u.copy()
        bad[5] = np.nan
        identify.bode_set([(u, u), (u, bad)], f_hz=2.0, fs=100.0)
    with pytest.raises(ValueError, match=r"fs: required for source\[0\]"):
        identify.bode_set([(u, u)], f_hz=2.0)
    with pytest.raises(ValueError, match=r"frequencies\[1\] = 80.0 Hz is not below the Nyquist"):
        identify.bode_set(relay_grid(6), [1.0], [1.0, 80.0], 100.0)
    with pytest.raises(ValueError, match=r"tol_deg: must be > 0"):
        identify.quasistatic_phase(identify.bode_set([(u, u)], f_hz=2.0, fs=100.0), tol_deg=0)


def test_bode_with_frequency_list_infers_the_stepped_layout_and_settle_s():
    from scipy import signal

    b, a = _iir()
    fs = 100.0
    freqs = [0.5, 2.0, 9.0]
    ex = excite.stepped_sine([1.0, 0.5], freqs, fs, cycles=5, settle_cycles=1, settle_s=0.5)
    # settle_s: at 9 Hz, 0.5 s is 5 cycles (more than settle_cycles=1)
    assert [s.settle - s.start for s in ex.segments[:3]] == [200, 50, 56]
    y = signal.lfilter(b, a, ex.u)
    fr = identify.bode(ex.u, y, fs, f_hz=freqs, cycles=5, settle_cycles=1, settle_s=0.5)
    ref = identify.bode(ex.u, y, fs, excitation=ex)
    # the same segments through the same code (measured equal): rounding at most, relative to the
    # peak; the amplitudes are estimated from the record (measured 1.2e-5 relative)
    assert_close_to_peak(fr.response, ref.response, 1e-12, what="inferred layout:")
    assert np.allclose(fr.amplitude, [1, 1, 1, 0.5, 0.5, 0.5], rtol=1e-3, atol=0)
    with pytest.raises(ValueError, match=r"f_hz: a stepped sine over these 3 frequencies .* but the record has"):
        identify.bode(ex.u[:-3], y[:-3], fs, f_hz=freqs, cycles=5, settle_cycles=1, settle_s=0.5)
    with pytest.raises(ValueError, match=r"segments, excitation: give one"):
        identify.bode(ex.u, y, fs, segments=ex, excitation=ex)


def test_quasistatic_phase_ignores_the_plateau_beyond_a_resonance():
    f = np.array([0.1, 0.3, 1.0, 30.0, 60.0, 100.0, 200.0, 300.0, 500.0])
    ph = np.radians([-5.0, -5.1, -5.0, -20.0, -120.0, -184.0, -185.0, -185.0, -185.1])
    n = f.shape[0]
    fr = identify.FrequencyResponse(f, np.exp(1j * ph), np.full(n, 1e-3), np.full(n, 1e-4), np.ones(n), np.ones(n))
    lag = identify.quasistatic_phase(fr)
    # the mean of 5, 5.1, 5 is 5.033 (measured); 0.05 deg tells it from the plateau with 20 deg in
    assert lag.phi_deg[0] == pytest.approx(5.03, abs=0.05)
    assert (lag.f_lo_hz[0], lag.f_hi_hz[0]) == (0.1, 1.0)


def test_longest_plateau_matches_window_by_window_search():
    """The O(n^2) plateau search picks the window the direct search over all windows picks."""
    from phaserkit.identify import _longest_plateau, _wmean

    def direct(ph, sd, ok, tol):
        best = (int(np.argmax(ok)), int(np.argmax(ok)) + 1)
        n = ph.shape[0]
        for a in range(n):
            for b in range(n, a, -1):
                if b - a < best[1] - best[0]:
                    break
                if not ok[a:b].all():
                    continue
                m, _ = _wmean(ph[a:b], sd[a:b])
                if np.all(np.abs(ph[a:b] - m) <= tol + 3 * sd[a:b]):
                    if b - a > best[1] - best[0]:
                        best = (a, b)
                    break
        return best

    rng = np.random.default_rng(7)
    for _ in range(150):
        n = int(rng.integers(1, 90))
        ph = np.cumsum(rng.normal(0, rng.uniform(0.001, 0.05), n)) + rng.uniform(-1, 1)
        sd = np.abs(rng.normal(0, rng.uniform(0, 0.02), n)) * (rng.uniform(size=n) < rng.uniform(0.5, 1.0))
        ok = rng.uniform(size=n) < rng.uniform(0.7, 1.0)
        if not ok.any():
            ok[:] = True
        tol = float(rng.uniform(0.001, 0.05))
        assert _longest_plateau(ph, sd, ok, tol) == direct(ph, sd, ok, tol)


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


def _sine_pair(n=2000, fs=1000.0, f0=5.0):
    t = np.arange(n) / fs
    return np.sin(2 * np.pi * f0 * t), 0.5 * np.sin(2 * np.pi * f0 * t - 0.3)


def test_bode_empty_f_hz():
    u, y = _sine_pair()
    with pytest.raises(ValueError, match="f_hz: expected at least 1"):
        identify.bode(u, y, 1000.0, f_hz=[])


@pytest.mark.parametrize("method", ["h1", "sliding"])
@pytest.mark.parametrize("band, err, pattern", [
    ((1.0,), ValueError, "band_hz: expected a pair"),
    ([], ValueError, "band_hz: expected a pair"),
    ((1.0, 2.0, 3.0), ValueError, "band_hz: expected a pair"),
    ("ab", TypeError, "band_hz"),
    ((float("nan"), 1.0), ValueError, r"band_hz\[0\]"),
    ((10.0, 1.0), ValueError, "band_hz: must satisfy"),
])
def test_bode_band_checked(method, band, err, pattern):
    u, y = _sine_pair()
    with pytest.raises(err, match=pattern):
        identify.bode(u, y, 1000.0, method=method, band_hz=band)


@pytest.mark.parametrize("method", ["lsq", "dft", "bandpass_xcorr"])
def test_first_harmonic_constant_and_huge_inputs(method):
    u, y = _sine_pair()
    with pytest.raises(ValueError, match="u: no component at f0 nor at any other frequency"):
        identify.first_harmonic(np.ones(2000), y, 1000.0, 5.0, method=method)
    with pytest.raises(ValueError, match=r"u\[1\] is .*e\+306; \|values\| up to 1e\+150"):
        identify.first_harmonic(u * 1e308, y, 1000.0, 5.0, method=method)
    with pytest.raises(ValueError, match=r"y\[1\]"):
        identify.first_harmonic(u, u * 1e308, 1000.0, 5.0, method=method)


def test_bode_constant_input_h1():
    with pytest.raises(ValueError, match="u: no component"):
        identify.bode(np.ones(2000), np.ones(2000), 1000.0, method="h1")


@pytest.mark.parametrize("amp, pattern", [
    (float("nan"), r"amplitudes\[0\] is nan"),
    (float("inf"), r"amplitudes\[0\] is inf"),
    (-1.0, r"amplitudes\[0\] is -1.0; amplitudes .* must be > 0"),
])
def test_bode_set_measured_amplitudes_checked(amp, pattern):
    u, y = _sine_pair()
    with pytest.raises(ValueError, match=pattern):
        identify.bode_set([(u, y)], amplitudes=[amp], f_hz=5.0, fs=1000.0)


def test_bode_set_mapping_keys_checked():
    u, y = _sine_pair()
    with pytest.raises(ValueError, match="source .*mapping's keys"):
        identify.bode_set({float("nan"): (u, y)}, f_hz=5.0, fs=1000.0)


def test_bode_sliding_infinite_harmonics():
    u = np.sin(np.linspace(0, 200, 2000))
    with pytest.raises(TypeError, match="harmonics"):
        identify.bode(u, u, 1000.0, method="sliding", harmonics=float("inf"))


def test_bode_set_sim_amplitudes_type():
    from phaserkit.filters import SosFilter

    with pytest.raises(TypeError, match="amplitudes"):
        identify.bode_set(SosFilter([[0.5, 0.5, 0, 1, 0, 0]]), "abc", [1.0], 1000.0)
