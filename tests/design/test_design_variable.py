"""Hilbert and PD phasers, variable phaser, the paper's eq. (25) form, loop gain, JSON and C export.

Oracles: time-domain first harmonics of filtered sines, closed forms (PD, third-order lag plant),
numpy root finding on hand-interpolated coefficients, a direct-form-I loop written out here, and
the system C compiler.
"""

from __future__ import annotations

import shutil
import subprocess
import types

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402


def harmonic_phase_deg(y, n, spc):
    """Phase (deg) of the first harmonic of y at spc samples per cycle, over the samples n."""
    w = 2 * np.pi / spc
    M = np.column_stack([np.cos(w * n), -np.sin(w * n)])
    c, *_ = np.linalg.lstsq(M, y, rcond=None)
    return np.degrees(np.arctan2(c[1], c[0])), np.hypot(c[0], c[1])


# ---------------------------------------------------------------------------------------------
# Hilbert FIR phaser


@pytest.mark.parametrize("phi", [30.0, -12.0, 60.0])
def test_hilbert_phase_in_time_domain(phi):
    L = 63
    h = D.hilbert_phaser(phi, L)
    assert h.delay_samples == (L - 1) / 2
    rep = h.report(bound_deg=1.0)
    assert rep.spc_min < 4 < rep.spc_max
    n = np.arange(4000)
    for spc, inside in [(8.0, True), (0.9 * rep.spc_max, True), (1.3 * rep.spc_max, False)]:
        x = np.cos(2 * np.pi * n / spc)
        y = np.convolve(x, h.taps)[: len(n)]
        tail = n[L:]
        ph, _ = harmonic_phase_deg(y[tail], tail, spc)
        # remove the causal delay (paper: compensated by delaying the reference)
        err = (ph + 360 * h.delay_samples / spc - phi + 180) % 360 - 180
        # the report's 1-degree band, read back in time (measured 0.60 inside at 0.9 spc_max, 2.3
        # outside at 1.3 spc_max): FIR ripple, not rounding
        assert (abs(err) <= 1.0) == inside, (spc, err)


def test_hilbert_longer_is_wider_and_bad_input():
    r1 = D.hilbert_phaser(30.0, 31).report()
    r2 = D.hilbert_phaser(30.0, 127).report()
    assert r2.spc_max > 3 * r1.spc_max
    with pytest.raises(ValueError, match="numtaps.*odd"):
        D.hilbert_phaser(30.0, 32)
    with pytest.raises(ValueError, match="numtaps.*>= 3"):
        D.hilbert_phaser(30.0, 1)
    with pytest.raises(ValueError, match="window"):
        D.hilbert_phaser(30.0, 31, window="no-such-window")
    with pytest.raises(ValueError, match=r"phi_deg.*\(-90, 90\)"):
        D.hilbert_phaser(95.0, 31)


@pytest.mark.parametrize("window", ["hamming", "blackman", "hann", ("kaiser", 6.0)])
def test_hilbert_stream_matches_convolution(window):
    filters = pytest.importorskip("phaserkit.filters", reason="phaserkit.filters not merged into this branch yet")
    h = D.hilbert_phaser(-25.0, 31, window=window)
    s = h.stream()
    assert isinstance(s, filters.HilbertPhaser)
    x = np.random.default_rng(3).standard_normal(500)
    # a 31-tap sum in another order (SIMD, FMA) than np.convolve: a few tens of eps of the output's
    # peak; 1e-13 of it (~450 eps) leaves > 100x (measured 4e-16 of it); a wrong tap or window is
    # off by > 1e-3 of it
    ref = np.convolve(x, h.taps)[:500]
    assert_close_to_peak(s.process(x), ref, 1e-13, what="stream vs convolution:")
    # the window names mean the same as in filters.HilbertPhaser
    if isinstance(window, str):
        named = filters.HilbertPhaser(-25.0, 31, window=window)
        assert_close_to_peak(named.process(x), ref, 1e-13, what="named window vs convolution:")


# ---------------------------------------------------------------------------------------------
# PD phaser


@pytest.mark.parametrize("phi", [30.0, -20.0])
def test_pd_closed_form(phi):
    f0 = 2.0
    pd = D.pd_phaser(phi, f0)
    f = np.array([0.2, 1.0, 2.0, 4.0, 20.0])
    r = pd.report(f_hz=f, bound_deg=1.0)
    t = np.tan(np.radians(phi))
    # the closed forms against the report's complex response (np.angle, abs): a few eps of each
    # array's peak (50 deg, 14 dB; measured 0 and 1.4e-16 of it); the old atol=1e-9 came with
    # allclose's rtol=1e-5, 5e-4 deg here. A wrong weight is off by > 1e-3 of the peak.
    assert_close_to_peak(r.phase_error_deg, np.degrees(np.arctan(t * f / f0)) - phi, 1e-12, what="phase error:")
    gain_db = 10 * np.log10(np.cos(np.radians(phi)) ** 2 + (np.sin(np.radians(phi)) * f / f0) ** 2)
    assert_close_to_peak(r.gain_db, gain_db, 1e-12, what="gain:")
    # exact at f0 by construction: rounding of phi (30 deg) is ~1e-14 deg (measured 3.6e-15)
    assert r.phase_error_deg[2] == pytest.approx(0.0, abs=1e-9)
    # band edges: atan(tan(phi) r) = phi -/+ 1 deg
    lo, hi = sorted(np.tan(np.radians([phi - np.sign(phi), phi + np.sign(phi)])) / t)
    # relative 1e-6: the edges the report solves for (measured equal to 1e-16)
    assert r.f_lo_hz == pytest.approx(lo * f0, rel=1e-6)
    assert r.f_hi_hz == pytest.approx(hi * f0, rel=1e-6)


def test_pd_rolloff_and_bad_input():
    pd = D.pd_phaser(30.0, 1.0, rolloff_hz=50.0)
    z, p, k = pd.zpk
    # relative 1e-6 (pytest.approx): closed forms, equal to rounding (measured 0 and 5e-17)
    assert len(p) == 1 and p[0] == pytest.approx(-2 * np.pi * 50)
    _, h = signal.freqs_zpk(z, p, k, worN=[2 * np.pi])
    assert h[0] == pytest.approx(pd.freqresp([1.0])[0])
    with pytest.raises(ValueError, match="f0_hz"):
        D.pd_phaser(30.0, 0.0)
    with pytest.raises(ValueError, match=r"phi_deg.*\(-90, 90\)"):
        D.pd_phaser(-90.0, 1.0)
    with pytest.raises(ValueError, match=r"fs.*Nyquist"):
        pd.stream(1.5)


# ---------------------------------------------------------------------------------------------
# variable phaser


AMPS = [1.0, 3.0, 7.0]
PHIS = [1.5, 3.0, 4.0]
PIEZO_BAND = (0.05, 5.0)


@pytest.fixture(scope="module")
def vdesign():
    return D.variable_phaser(AMPS, PHIS, PIEZO_BAND, order=4)


def test_variable_designs_hit_each_phase(vdesign):
    assert len(vdesign.designs) == 3
    for d, phi in zip(vdesign.designs, PHIS):
        _, h = signal.freqs(*d.ba, worN=2 * np.pi * np.geomspace(*PIEZO_BAND, 2001))
        # deg: the order-4 minimax optimum over two decades errs by 0.0055 deg per degree of phi
        # (measured 0.0082, 0.0165, 0.0219 for 1.5, 3, 4 deg): a property of the optimum, not of
        # rounding or the optimiser's path; a design off target is off by > 0.1 deg
        assert np.max(np.abs(np.degrees(np.angle(h)) - phi)) < 0.03
    rep = vdesign.report(200.0, n=101)
    at_table = np.searchsorted(rep.amplitudes, AMPS)
    # deg, the same design errors read at the centre (measured <= 0.022); rtol=0 so the bound is
    # the stated one (allclose's default rtol=1e-5 added 4e-5 deg)
    assert np.allclose(rep.phase_centre_deg[at_table], PHIS, rtol=0, atol=0.03)
    assert rep.stable and np.all(rep.max_pole_radius < 1)
    # between designs the phase moves monotonically with the amplitude here (deg; the smallest
    # step is 0.015, so -1e-9 only absorbs rounding of equal neighbours)
    assert np.all(np.diff(rep.phase_centre_deg) > -1e-9)


def test_variable_sections_matched_and_stable_when_interpolated(vdesign):
    fs = 200.0
    tab = vdesign.sos_table(fs)
    assert tab.shape == (3, 2, 6)
    # matched ordering: section i of neighbouring designs holds nearby poles
    for j in range(2):
        for i in range(2):
            pa = np.sort(np.roots(tab[j, i, 3:]).real)
            pb = np.sort(np.roots(tab[j + 1, i, 3:]).real)
            # pole radii (~0.8-1, the quantity's own scale): neighbours' matched poles move
            # by <= 0.0033 (measured); a mis-paired section would pair 0.82 with 0.99
            assert np.allclose(pa, pb, rtol=0, atol=0.02)
    # dense-grid stability of hand-interpolated denominators
    grid = np.linspace(AMPS[0], AMPS[-1], 301)
    for a in grid:
        for i in range(2):
            den = [1.0] + [np.interp(a, AMPS, tab[:, i, 3 + c]) for c in (1, 2)]
            assert np.max(np.abs(np.roots(den))) < 1
    mid = vdesign.sections_at(2.0, fs)
    # halfway by linear interpolation, in whatever order it is written: a few eps of the largest
    # coefficient (~2; measured equal); the other table rows differ by > 1e-3 of it
    assert_close_to_peak(mid, 0.5 * (tab[0] + tab[1]), 1e-13, what="interpolated sections:")
    assert_close_to_peak(vdesign.sections_at(100.0, fs), tab[-1], 1e-13, what="clamped sections:")


def test_variable_mixed_signs_and_poly_interp():
    v = D.variable_phaser([1.0, 3.0, 7.0], [2.0, 0.0, -3.0], PIEZO_BAND, interp="poly")
    rep = v.report(100.0, n=61)
    assert rep.stable
    # deg: the end designs' own minimax errors (measured 0.011 and 0.0165, 0.0055 deg per degree)
    assert rep.phase_centre_deg[0] == pytest.approx(2.0, abs=0.03)
    assert rep.phase_centre_deg[-1] == pytest.approx(-3.0, abs=0.03)


def test_variable_stream():
    filters = pytest.importorskip("phaserkit.filters", reason="phaserkit.filters not merged into this branch yet")
    v = D.variable_phaser(AMPS, PHIS, PIEZO_BAND)
    s = v.stream(200.0)
    assert isinstance(s, filters.VariablePhaser)
    # a steady sine of amplitude 3 is phased like the amplitude-3 design once the estimate settles
    t = np.arange(int(200 * 40)) / 200.0
    x = 3.0 * np.sin(2 * np.pi * 0.5 * t)
    y = s.process(x)
    y_ref = signal.sosfilt(v.sos_table(200.0)[1], x)
    tail = slice(len(t) // 2, None)
    # relative to the amplitude 3: the instantaneous estimate's settling and the design's
    # interpolation (measured 1.3e-4 of it); the 1.5 or 4 deg designs would be > 2e-2 off
    assert np.max(np.abs(y[tail] - y_ref[tail])) < 0.01 * 3.0


def test_variable_non_monotonic_phi_many_amplitudes():
    # a steel-like law (lag rising then falling with amplitude, SOURCE.md of bh_nist_1021steel),
    # crossing zero: every design holds its phase, the interpolation stays stable throughout
    amps = np.linspace(0.5, 10.0, 12)
    phis = np.array([7, 15, 30, 46, 40, 35, 28, 20, 10, -5, -20, 3.0])
    v = D.variable_phaser(amps, phis, (0.02, 2.0), order=5)
    f = np.geomspace(0.02, 2.0, 801)
    for d, phi in zip(v.designs, phis):
        _, h = signal.freqs(*d.ba, worN=2 * np.pi * f)
        # deg: order-5 minimax errors up to 46 deg of phi (measured worst 0.030)
        assert np.max(np.abs(np.degrees(np.angle(h)) - phi)) < 0.1
        assert len(d.poles) == 5 and np.all(np.isreal(d.poles))
    rep = v.report(100.0, n=301)
    assert rep.stable and rep.max_pole_radius.max() < 1
    # the centre phase follows the table between neighbours (monotone segments stay monotone)
    for j in range(len(amps) - 1):
        seg = (rep.amplitudes >= amps[j]) & (rep.amplitudes <= amps[j + 1])
        lo, hi = sorted(phis[j : j + 2])
        # deg: the interpolated sections overshoot their end designs by <= 0.0032 (measured)
        assert np.all(rep.phase_centre_deg[seg] > lo - 0.5) and np.all(rep.phase_centre_deg[seg] < hi + 0.5)


@pytest.mark.parametrize("interp", ["linear", "poly", "step"])
def test_variable_report_reference_matches_stream(interp):
    # the report's interpolation (sections_at) is the one the streaming filter runs
    filters = pytest.importorskip("phaserkit.filters", reason="phaserkit.filters not merged into this branch yet")
    v = D.variable_phaser(AMPS, PHIS, PIEZO_BAND, interp=interp)
    fs = 200.0
    x = 4.0 * np.random.default_rng(5).standard_normal(600)
    s = filters.VariablePhaser(v.amplitudes, v.sos_table(fs), estimator="instantaneous", interp=interp)
    y = s.process(x)
    tab = v.sos_table(fs)
    st = np.zeros((tab.shape[1], 4))
    y_ref = np.empty(len(x))
    for t, xv in enumerate(x):
        c = v.sections_at(abs(xv), fs, table=tab)
        for i in range(tab.shape[1]):
            b0, b1, b2, a0, a1, a2 = c[i]
            out = (b0 * xv + b1 * st[i, 0] + b2 * st[i, 1] - a1 * st[i, 2] - a2 * st[i, 3]) / a0
            st[i] = [xv, st[i, 0], out, st[i, 2]]
            xv = out
        y_ref[t] = xv
    # Rust and this loop round in their own order; poles ~1.6e-3 inside z = 1 (0.05 Hz at 200 Hz)
    # amplify rounding by ~600 per section: 1e-9 of the peak; interpolating the wrong way is off
    # by > 1e-3 of it
    assert_close_to_peak(y, y_ref, 1e-9, what="stream vs sections_at loop:")


@pytest.mark.parametrize(
    "amps,phis,match",
    [
        ([1.0, 1.0, 2.0], [1, 2, 3], r"amplitudes\[1\].*strictly increasing"),
        ([3.0, 2.0], [1, 2], r"amplitudes\[1\].*strictly increasing"),
        ([1.0, 2.0], [1, 2, 3], r"phi_deg.*one phase per amplitude"),
        ([1.0, 2.0], [1, 95], r"phi_deg\[1\].*\(-90, 90\)"),
        ([-1.0, 2.0], [1, 2], r"amplitudes\[0\].*>= 0"),
    ],
)
def test_variable_bad_input(amps, phis, match):
    with pytest.raises(ValueError, match=match):
        D.variable_phaser(amps, phis, PIEZO_BAND)


def test_variable_bad_options():
    with pytest.raises(ValueError, match="interp"):
        D.variable_phaser(AMPS, PHIS, PIEZO_BAND, interp="cubic")
    with pytest.raises(ValueError, match="estimator"):
        D.variable_phaser(AMPS, PHIS, PIEZO_BAND, estimator="rms")
    with pytest.raises(ValueError, match=r"band_hz.*0 < f1 < f2"):
        D.variable_phaser(AMPS, PHIS, (5.0, 0.05))


# ---------------------------------------------------------------------------------------------
# the paper's form, eq. (25)


def test_eq25_peaks_near_seven_and_clamps():
    eq = D.paper_eq25()
    num = [1, 39.87, 277.65, 373.28, 73.05]
    xs = np.linspace(0, 14, 141)
    fc = np.sqrt(0.05 * 5.0)
    raw = []
    for x in xs:
        den = [1, -0.046 * x**2 + 0.60 * x + 41.5, -0.56 * x**2 + 7.5 * x + 298, -1.09 * x**2 + 14.9 * x + 414, -0.31 * x**2 + 4.36 * x + 84.7]
        _, h = signal.freqs(num, den, worN=[2 * np.pi * fc])
        raw.append(np.degrees(np.angle(h[0])))
    raw = np.array(raw)
    x_peak = xs[int(np.argmax(raw))]
    assert 6.3 <= x_peak <= 7.5  # the quadratics' vertices lie at 6.5 to 7.0
    assert raw[-1] < raw.max() - 1.0  # unclamped, the phase falls again
    clamped = eq.phase_centre_deg(xs)
    # the same quartics evaluated by scipy's freqs and by the library: a few eps of the phase's
    # peak (3.6 deg; measured 2e-15 of it); the allclose default rtol=1e-5 made this 3.6e-5 deg
    assert_close_to_peak(clamped[xs <= 7.0], raw[xs <= 7.0], 1e-10, what="eq. (25) phase:")
    assert np.all(clamped[xs > 7.0] == clamped[xs == 7.0][0])
    assert np.all(eq.max_pole_real(xs) < 0)


def test_fit_paper_form_reproduces_phases():
    form = D.fit_paper_form(AMPS, PHIS, PIEZO_BAND, order=4, degree=2)
    assert form.numerator.shape == (5,) and form.den_poly.shape == (4, 3)
    # deg: the least-squares quadratic form plus the designs' own errors (measured <= 0.021)
    assert np.allclose(form.phase_centre_deg(AMPS), PHIS, rtol=0, atol=0.05)
    # clamped beyond the fitted range (measured equal; relative 1e-6), stable over it
    assert form.phase_centre_deg([20.0])[0] == pytest.approx(form.phase_centre_deg([7.0])[0])
    assert np.all(form.max_pole_real(np.linspace(0, 10, 41)) < 0)


# ---------------------------------------------------------------------------------------------
# loop gain


def third_order(f, fp=1.0):
    return 1.0 / (1 + 1j * f / fp) ** 3


def test_loop_gain_margin_closed_form():
    f = np.geomspace(0.01, 100, 2000)
    lg = D.loop_gain((f, third_order(f)), None, margin_deg=45.0)
    # -3 atan(w/wp) = -135 deg at w = wp, where |P| = 2**-1.5; the loop gain is read off a
    # 2000-point log grid (relative step 4.6e-3, interpolated: measured 4e-6, 0 deg, 0 Hz, 4e-5 dB)
    assert lg.gain == pytest.approx(2**1.5, rel=1e-3)
    assert lg.limited_by == "margin"
    assert lg.phase_margin_deg == pytest.approx(45.0, abs=0.1)
    assert lg.crossover_hz == pytest.approx(1.0, rel=1e-3)
    # gain margin: phase -180 at w = wp tan(60 deg); GM = |1/(k P)| there
    gm = 20 * np.log10(abs(1 / (lg.gain * third_order(np.tan(np.radians(60))))))
    assert lg.gain_margin_db == pytest.approx(gm, abs=0.05)
    # other ways to pass the plant
    obj = types.SimpleNamespace(f_hz=f, response=third_order(f))
    # the same numbers by other routes: relative, measured equal
    assert D.loop_gain(obj, None, 45.0).gain == pytest.approx(lg.gain)
    assert D.loop_gain(third_order, None, 45.0, f_hz=f).gain == pytest.approx(lg.gain)
    # modelled plants from scipy and python-control (s in rad/s)
    wp = 2 * np.pi
    lti = signal.lti([wp**3], np.poly([-wp, -wp, -wp]))
    assert D.loop_gain(lti, None, 45.0, f_hz=f).gain == pytest.approx(lg.gain, rel=1e-9)
    control = pytest.importorskip("control", reason="python-control is an optional dependency")
    tf = control.tf([wp**3], np.poly([-wp, -wp, -wp]))
    assert D.loop_gain(tf, None, 45.0, f_hz=f).gain == pytest.approx(lg.gain, rel=1e-9)


def test_loop_gain_with_phaser_and_authority():
    f = np.geomspace(0.01, 100, 2000)
    P = third_order(f)
    ph = D.lead_phaser(30.0, (0.1, 1.0), order=3)
    free = D.loop_gain((f, P), None, 45.0)
    lead = D.loop_gain((f, P), ph, 45.0)
    assert lead.gain > free.gain  # the lead buys loop gain at the same margin
    L = ph.freqresp(f)
    cap = 3.0
    lg = D.loop_gain((f, P), ph, 45.0, authority=cap)
    assert lg.limited_by == "authority"

    def peak(k):
        return np.max(np.abs(k * L / (1 + k * L * P)))

    # relative: the authority limit solved to its tolerance (measured 1e-16); 1.01 x exceeds it by 1%
    assert peak(lg.gain) == pytest.approx(cap, rel=1e-6)
    assert peak(1.01 * lg.gain) > cap
    assert lg.command_peak == pytest.approx(cap, rel=1e-6)
    # a saturation (lo, hi) limits at the nearer side
    sat = D.loop_gain((f, P), ph, 45.0, authority=(-cap, 5.0))
    assert sat.gain == pytest.approx(lg.gain, rel=1e-9)
    # a modelled plant without f_hz: evaluated around the phaser's band
    modelled = D.loop_gain(third_order, ph, 45.0)
    # on its own frequency grid: relative 2e-3, a grid step (measured 3.8e-6)
    assert modelled.gain == pytest.approx(lead.gain, rel=2e-3)


def test_loop_gain_limited_by_the_data():
    # a first-order lag never loses its margin: the limit is where the crossover leaves the data
    f = np.geomspace(0.01, 10, 400)
    P = 1 / (1 + 1j * f)
    lg = D.loop_gain((f, P), None, 45.0)
    assert lg.limited_by == "data"
    # crossover at the last point: |k P| = 1 to rounding (measured 3e-16)
    assert abs(lg.gain * P[-1]) == pytest.approx(1.0, rel=1e-6)
    assert lg.phase_margin_deg > 90


def test_loop_gain_bad_input():
    f = np.geomspace(0.01, 100, 50)
    with pytest.raises(ValueError, match=r"margin_deg.*\(0, 180\)"):
        D.loop_gain((f, third_order(f)), None, margin_deg=0.0)
    with pytest.raises(ValueError, match="authority"):
        D.loop_gain((f, third_order(f)), None, authority=-1.0)
    with pytest.raises(ValueError, match="shape"):
        D.loop_gain((f, third_order(f)[:-1]), None)
    with pytest.raises(ValueError, match="f_hz"):
        D.loop_gain(third_order, None)
    with pytest.raises(TypeError, match="plant_response"):
        D.loop_gain(42, None)
    with pytest.raises(ValueError, match=r"authority.*lo < 0 < hi"):
        D.loop_gain((f, third_order(f)), None, authority=(1.0, 2.0))


# ---------------------------------------------------------------------------------------------
# JSON


def test_json_round_trips_every_kind(tmp_path, vdesign):
    for d in (vdesign, D.hilbert_phaser(20.0, 41, window="blackman"), D.hilbert_phaser(5.0, 21, window=("kaiser", 5.0)), D.pd_phaser(15.0, 3.0, rolloff_hz=40.0), D.paper_phaser(23)):
        p = tmp_path / "x.json"
        D.save(d, p)
        assert D.load(p) == d
    with pytest.raises(TypeError, match="design"):
        D.to_json(object())


# ---------------------------------------------------------------------------------------------
# C header, compiled by the system compiler

GCC = shutil.which("gcc") or shutil.which("cc")
needs_cc = pytest.mark.skipif(GCC is None, reason="no system C compiler (gcc/cc) on PATH")

FIXED_MAIN = r"""
#include <stdio.h>
#include "phaser_gen.h"
int main(void) {
    gen_state s; double x;
    gen_reset(&s);
    while (scanf("%lf", &x) == 1) printf("%.17g\n", gen_step(&s, x));
    return 0;
}
"""

VARIABLE_MAIN = r"""
#include <stdio.h>
#include "phaser_gen.h"
int main(void) {
    gen_state s; double a, x;
    gen_reset(&s);
    while (scanf("%lf %lf", &a, &x) == 2) printf("%.17g\n", gen_step_at(&s, a, x));
    return 0;
}
"""


def compile_and_run(tmp_path, header, main, stdin):
    (tmp_path / "phaser_gen.h").write_text(header)
    (tmp_path / "main.c").write_text(main)
    exe = tmp_path / "prog"
    subprocess.run([GCC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe), str(tmp_path / "main.c")],
                   check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], input=stdin, check=True, capture_output=True, text=True).stdout
    return np.array([float(v) for v in out.split()])


@needs_cc
def test_c_header_fixed_matches_python(tmp_path):
    ph = D.lead_phaser(38.0, (0.01, 0.1), order=5)
    fs = 20.0
    x = np.random.default_rng(7).standard_normal(3000)
    y_c = compile_and_run(tmp_path, D.c_header(ph, fs, name="gen"), FIXED_MAIN, "\n".join(repr(float(v)) for v in x))
    y_ref = signal.sosfilt(ph.sos(fs), x)
    # The C step, sosfilt and the Rust stream round in different orders (gcc contracts a*b+c into
    # FMA on aarch64, not on x86-64). The poles sit ~3e-3 inside the unit circle (0.01 Hz at 20 Hz),
    # so each section's rounding error is amplified by ~1/(1-|p|) ~ 300 over five sections: 1e-10
    # of the output's peak (~4.5e5 eps) holds on any IEEE double machine; a wrong coefficient
    # or a state update in the wrong order is off by more than 1e-3 of the peak.
    assert_close_to_peak(y_c, y_ref, 1e-10, what="C header vs sosfilt:")
    try:
        from phaserkit import filters  # noqa: F401
    except ImportError:
        return  # the stream is checked against sosfilt in test_design.py once filters lands
    assert_close_to_peak(y_c, ph.stream(fs).process(x), 1e-10, what="C header vs stream:")


@needs_cc
def test_c_header_variable_matches_reference(tmp_path, vdesign):
    fs = 200.0
    rng = np.random.default_rng(11)
    n = 2000
    x = rng.standard_normal(n)
    amp = np.clip(np.cumsum(rng.normal(0, 0.2, n)) + 4.0, 0.0, 9.0)  # wanders past both table ends
    stdin = "\n".join(f"{float(a)!r} {float(v)!r}" for a, v in zip(amp, x))
    y_c = compile_and_run(tmp_path, D.c_header(vdesign, fs, name="gen"), VARIABLE_MAIN, stdin)
    # reference: per-sample linear interpolation of every coefficient, direct form I, written out
    tab = vdesign.sos_table(fs)
    ns = tab.shape[1]
    st = np.zeros((ns, 4))
    y_ref = np.empty(n)
    for t in range(n):
        c = np.array([[np.interp(amp[t], AMPS, tab[:, i, k]) for k in range(6)] for i in range(ns)])
        v = x[t]
        for i in range(ns):
            b0, b1, b2, a0, a1, a2 = c[i]
            out = (b0 * v + b1 * st[i, 0] + b2 * st[i, 1] - a1 * st[i, 2] - a2 * st[i, 3]) / a0
            st[i] = [v, st[i, 0], out, st[i, 2]]
            v = out
        y_ref[t] = v
    # different rounding order in C (FMA contraction on aarch64) and in numpy: 1e-10 of the peak
    # (see test_c_header_fixed_matches_python); interpolating the wrong coefficient is off by >1e-3
    assert_close_to_peak(y_c, y_ref, 1e-10, what="C header vs reference:")
    try:
        from phaserkit import filters
    except ImportError:
        return
    # the streaming filter, amplitude = |x| (instantaneous estimator), gives the same samples
    x2 = 4.0 * x
    y_c2 = compile_and_run(tmp_path, D.c_header(vdesign, fs, name="gen"), VARIABLE_MAIN,
                           "\n".join(f"{abs(float(v))!r} {float(v)!r}" for v in x2))
    s = filters.VariablePhaser(vdesign.amplitudes, tab, estimator="instantaneous", interp="linear")
    y_s = s.process(x2)
    assert_close_to_peak(y_c2, y_s, 1e-10, what="C header vs stream:")


def test_c_header_bad_name():
    with pytest.raises(ValueError, match="name"):
        D.c_header(D.lead_phaser(10.0, (1.0, 10.0)), 100.0, name="my phaser")
    with pytest.raises(ValueError, match=r"fs.*Nyquist"):
        D.c_header(D.lead_phaser(10.0, (1.0, 10.0)), 15.0)


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


@pytest.mark.parametrize("numtaps", [2**70 + 1, 10**12 + 1, 10**9 + 1])
def test_hilbert_huge_numtaps_refused_before_allocating(numtaps):
    with pytest.raises(ValueError, match=r"numtaps: must be an odd integer in \[3, 100001\]"):
        D.hilbert_phaser(30.0, numtaps)


@pytest.mark.parametrize("beta", [float("nan"), float("inf"), 1e12, 1e3])
def test_hilbert_kaiser_beta_out_of_range(beta):
    with pytest.raises(ValueError, match=r"window\[1\]"):
        D.hilbert_phaser(30.0, 31, window=("kaiser", beta))


def test_hilbert_empty_window_tuple():
    with pytest.raises(ValueError, match="window"):
        D.hilbert_phaser(30.0, 31, window=())


def test_long_hilbert_report_stays_in_memory():
    # the response is evaluated in blocks: 4000 frequencies x 100001 taps would be 6 GB at once
    r = D.hilbert_phaser(30.0, 20001).report()
    assert r.spc_min < 4 < r.spc_max


@pytest.mark.parametrize("x", [float("nan"), float("inf"), "abc", None])
def test_paper_form_refuses_bad_amplitudes(x):
    f = D.paper_eq25()
    err = ValueError if isinstance(x, float) else TypeError
    with pytest.raises(err, match="x"):
        f.denominator(x)
    with pytest.raises(err, match="x"):
        f.freqresp([1.0], x)
    with pytest.raises(err, match="x"):
        f.phase_centre_deg([1.0, x] if isinstance(x, float) else x)
    with pytest.raises(err, match="x"):
        f.max_pole_real([x] if isinstance(x, float) else x)


def test_paper_form_overflowing_frequency():
    with pytest.raises(ValueError, match=r"f_hz\[1\]"):
        D.paper_eq25().freqresp([1.0, 1e300], 1.0)


def test_sections_at_poly_degree_inf():
    v = D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2, interp="poly")
    with pytest.raises(TypeError, match="poly_degree"):
        v.sections_at(2.0, 1000.0, poly_degree=float("inf"))


def _json_without(obj, key):
    import json

    d = json.loads(D.to_json(obj))
    del d[key]
    return json.dumps(d)


@pytest.mark.parametrize("obj, key", [
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "phi_deg"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "zeros"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "gain"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "method"),
    (lambda: D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2), "designs"),
    (lambda: D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2), "band_hz"),
    (lambda: D.hilbert_phaser(30.0, 31), "numtaps"),
    (lambda: D.pd_phaser(30.0, 1.0), "f0_hz"),
])
def test_from_json_missing_key_names_it(obj, key):
    with pytest.raises(ValueError, match=rf"text\.{key}: missing"):
        D.from_json(_json_without(obj(), key))


def test_from_json_ill_typed_fields():
    import json

    d = json.loads(D.to_json(D.lead_phaser(30.0, (1.0, 10.0), order=2)))
    with pytest.raises(ValueError, match=r"text\.zeros: expected a list of \[real, imag\] pairs"):
        D.from_json(json.dumps({**d, "zeros": [[1, 2], [3]]}))
    with pytest.raises(TypeError, match=r"text\.gain"):
        D.from_json(json.dumps({**d, "gain": None}))
    v = json.loads(D.to_json(D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2)))
    with pytest.raises(ValueError, match=r"text\.designs: expected a list of 2 designs"):
        D.from_json(json.dumps({**v, "designs": v["designs"][:1]}))
    broken = {**v, "designs": [dict(v["designs"][0]), v["designs"][1]]}
    del broken["designs"][0]["poles"]
    with pytest.raises(ValueError, match=r"text\.designs\[0\]\.poles: missing"):
        D.from_json(json.dumps(broken))
    with pytest.raises(TypeError, match="text"):
        D.from_json(None)
