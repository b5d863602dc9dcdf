"""Variable phaser (design.variable_phaser) and the paper's eq. (25) form (PaperForm).

Oracles: scipy.signal.freqs on each design, numpy root finding on hand-interpolated
coefficients, a direct-form-I loop written out here against the stream.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402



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
# bad inputs: ValueError / TypeError naming the argument (review findings)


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
