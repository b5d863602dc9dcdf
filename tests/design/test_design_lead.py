"""Lead (rational) phaser design: targets against the paper's filters, forms, bad input.

Oracles are independent of the code under test: phases come from scipy.signal.freqs on the
polynomial form, a least-squares first harmonic of a real recording for the compensation.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402

SMA = dict(phi_deg=38.0, band_hz=(0.01, 0.1))  # paper eq. (23)
PIEZO = dict(phi_deg=3.0, band_hz=(0.05, 5.0))  # paper eq. (24)


def phase_gain(b, a, band, n=6001):
    """Phase (deg, unwrapped) and gain (dB) of b/a over a log grid of the band, via scipy."""
    f = np.geomspace(band[0], band[1], n)
    _, h = signal.freqs(b, a, worN=2 * np.pi * f)
    return np.degrees(np.unwrap(np.angle(h))), 20 * np.log10(np.abs(h))


def scores(b, a, phi, band, n=6001):
    ph, g = phase_gain(b, a, band, n)
    return float(np.max(np.abs(ph - phi))), float(g.max() - g.min())


# ---------------------------------------------------------------------------------------------
# the paper's own filters (checked by hand from the printed coefficients)


def test_paper_numbers_reproduce():
    e23, g23 = scores([1, 1.9373, 0.9641, 0.1405, 0.0047], [1, 3.5034, 3.2466, 0.7243, 0.0560], 38.0, (0.01, 0.1))
    e24, g24 = scores([1, 39.87, 277.65, 373.28, 73.05], [1, 42.88, 314.89, 447.95, 94.81], 3.0, (0.05, 5.0))
    # the paper prints these to 3-4 digits: half a unit of the last printed digit (measured
    # 0.0017, 4e-5, 4e-4 and 2.6e-4 off, on a 6001-point grid; not rounding-dependent)
    assert e23 == pytest.approx(2.71, abs=0.005) and g23 == pytest.approx(9.25, abs=0.005)
    assert e24 == pytest.approx(0.108, abs=0.001) and g24 == pytest.approx(1.415, abs=0.001)
    # eq. (23) read with its band in rad/s is far off: the band must be Hz
    ph, _ = phase_gain([1, 1.9373, 0.9641, 0.1405, 0.0047], [1, 3.5034, 3.2466, 0.7243, 0.0560], (0.01 / 6.2832, 0.1 / 6.2832))
    assert np.max(np.abs(ph - 38.0)) > 20
    r = D.paper_phaser(23).report()
    # the report's own grid (deg, dB) against the 6001-point one: measured 1e-14 apart
    assert r.max_phase_error_deg == pytest.approx(e23, abs=1e-3)
    assert r.gain_range_db == pytest.approx(g23, abs=1e-3)


# ---------------------------------------------------------------------------------------------
# targets


@pytest.mark.parametrize("case,err_max,paper_gain", [(SMA, 0.01, 9.25), (PIEZO, 0.03, 1.415)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_minimax_targets(case, err_max, paper_gain, sign):
    phi = sign * case["phi_deg"]
    ph = D.lead_phaser(phi, case["band_hz"], order=4)
    b, a = ph.ba
    err, gr = scores(b, a, phi, case["band_hz"])
    assert err <= err_max
    assert gr <= paper_gain
    # Bode: a phase held this close to phi costs at least about 20*phi/90 dB per decade
    assert gr >= 0.99 * 20 * abs(phi) / 90 * np.log10(case["band_hz"][1] / case["band_hz"][0])
    rep = ph.report()
    # the report samples the band on its own grid: the peak error it finds is within 2% of this
    # grid's (measured 5e-7 relative); the gain range is flat at its extremes (measured 2e-15)
    assert rep.max_phase_error_deg == pytest.approx(err, rel=0.02, abs=1e-6)
    assert rep.gain_range_db == pytest.approx(gr, rel=1e-3)
    assert rep.max_phase_error == pytest.approx(np.radians(rep.max_phase_error_deg))


def test_lead_structure_real_interlaced_unit_centre():
    ph = D.lead_phaser(**SMA, order=5)
    z, p, k = ph.zpk
    assert np.all(np.isreal(z)) and np.all(np.isreal(p)) and np.all(z.real < 0) and np.all(p.real < 0)
    corners = np.sort(np.r_[-z.real, -p.real])
    kinds = ["z" if c in -z.real else "p" for c in corners]
    assert kinds == ["z", "p"] * 5  # zeros below poles, interlaced
    wc = 2 * np.pi * np.sqrt(0.01 * 0.1)
    _, h = signal.freqs_zpk(z, p, k, worN=[wc])
    # the gain is normalised to 1 at the centre: rounding, relative to that 1 (measured exact)
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-12)
    lag = D.lead_phaser(-38.0, (0.01, 0.1), order=5)
    # a lag is the lead's mirror (measured equal); the corners span two decades, so each is compared
    # relative to itself (the default atol=1e-8 of allclose is dropped); rtol 1e-5 allows an
    # optimiser that converges separately for -phi, and a wrong corner is off by > 1e-2
    np.testing.assert_allclose(np.sort(lag.zeros), np.sort(ph.poles), rtol=1e-5, atol=0)
    np.testing.assert_allclose(np.sort(lag.poles), np.sort(ph.zeros), rtol=1e-5, atol=0)


def test_minimax_is_equiripple():
    phi, band, n = 38.0, (0.01, 0.1), 4
    ph = D.lead_phaser(phi, band, order=n)
    e, _ = phase_gain(*ph.ba, band, n=20001)
    e = e - phi
    # local extrema including the ends: 2n+1 alternating, all of about the same size
    d = np.diff(e)
    idx = np.r_[0, np.nonzero(d[:-1] * d[1:] < 0)[0] + 1, len(e) - 1]
    ext = e[idx]
    assert len(ext) == 2 * n + 1
    assert np.all(np.sign(ext[1:]) != np.sign(ext[:-1]))
    # relative to the ripple's size: the minimax converges to equal extrema (measured 1.4e-7 apart)
    assert np.ptp(np.abs(ext)) < 0.01 * np.max(np.abs(ext))


@pytest.mark.parametrize("case", [SMA, PIEZO])
def test_minimax_beats_every_other_method(case):
    errs = {m: D.lead_phaser(**case, order=4, method=m).report().max_phase_error_deg for m in D.METHODS}
    assert errs["minimax"] == min(errs.values())
    assert all(np.isfinite(v) for v in errs.values())


@pytest.mark.parametrize("method", ["paper", "oustaloup", "matsuda"])
@pytest.mark.parametrize("order", [2, 4, 7])
def test_other_methods_are_reasonable_leads(method, order):
    ph = D.lead_phaser(**PIEZO, order=order, method=method)
    err, _ = scores(*ph.ba, 3.0, PIEZO["band_hz"])
    # each is a usable approximation of a 3 deg lead; closed-form designs, not rounding-dependent
    # (worst measured: paper order 2, 1.32 deg)
    assert err < 1.5
    assert np.all(ph.poles.real < 0) and np.all(ph.zeros.real < 0)


def test_error_falls_with_order():
    errs = [D.lead_phaser(**SMA, order=n).report().max_phase_error_deg for n in (2, 3, 4, 5, 6)]
    assert all(b < a / 3 for a, b in zip(errs, errs[1:]))


def test_gain_cap():
    free = D.lead_phaser(**SMA, order=4).report()
    capped = D.lead_phaser(**SMA, order=4, max_gain_range_db=8.5).report()
    assert free.gain_range_db > 8.5
    # dB: the cap is met to the optimiser's constraint tolerance (measured 1.6e-13 below it); the
    # capped design's error is 0.0166 deg
    assert capped.gain_range_db <= 8.5 + 1e-6
    assert free.max_phase_error_deg < capped.max_phase_error_deg < 0.1
    # far below Bode's estimate the cap holds, at the price of the phase
    tight = D.lead_phaser(**SMA, order=2, max_gain_range_db=2.0).report()
    assert tight.gain_range_db <= 2.0 + 1e-6 and tight.max_phase_error_deg > 10
    with pytest.raises(ValueError, match="max_gain_range_db"):
        D.lead_phaser(**SMA, method="paper", max_gain_range_db=9.0)


@settings(max_examples=15, deadline=None)
@given(
    phi=st.floats(-85, 85).filter(lambda v: abs(v) > 0.05),
    f1=st.floats(1e-3, 1e3),
    decades=st.floats(0.3, 3.0),
    order=st.integers(1, 6),
)
def test_minimax_general(phi, f1, decades, order):
    band = (f1, f1 * 10**decades)
    ph = D.lead_phaser(phi, band, order=order)
    err, _ = scores(*ph.ba, phi, band, n=2001)
    # never worse than Oustaloup's distribution, and a real lead/lag
    ref = D.lead_phaser(phi, band, order=order, method="oustaloup")
    # deg: 1e-9 absorbs the rounding of the two scores when the designs coincide (order 1;
    # errors of at most tens of degrees round at ~1e-14)
    assert err <= scores(*ref.ba, phi, band, n=2001)[0] + 1e-9
    assert np.all(ph.poles.real < 0) and np.all(ph.zeros.real < 0)
    # unit gain at the centre by normalisation, relative to that 1
    assert abs(ph.freqresp(ph.centre_hz)[0]) == pytest.approx(1.0, rel=1e-9)


def test_zero_phase_is_identity_with_structure():
    ph = D.lead_phaser(0.0, (1.0, 10.0), order=3)
    assert ph.order == 3
    h = ph.freqresp(np.geomspace(0.1, 100, 50))
    # zeros equal to the poles: each factor is 1 to rounding, a few eps of the gain 1 (measured
    # 7e-16); any phase left would be > 1e-3
    assert_close_to_peak(h, np.ones_like(h), 1e-12, what="zero-phase response:")


# ---------------------------------------------------------------------------------------------
# forms: ba, freqresp; pickling and immutability


def test_ba_and_freqresp_agree_with_scipy():
    ph = D.lead_phaser(**PIEZO, order=4)
    f = np.geomspace(0.01, 50, 40)
    _, h = signal.freqs(*ph.ba, worN=2 * np.pi * f)
    # Products of factors against scipy's polynomial evaluation: positive real coefficients, no
    # cancellation on the j-axis, so a few eps of the response's peak (measured 9e-16 of it); the
    # allclose default atol=1e-8 was larger than its rtol on this gain ~1.
    assert_close_to_peak(ph.freqresp(f), h, 1e-9, what="freqresp vs freqs:")
    z, p, k = ph.zpk
    b2, a2 = signal.zpk2tf(z, p, k)
    # the polynomial expansion of the same roots (measured equal); a wrong root moves a
    # coefficient by > 1e-3 of the largest
    assert_close_to_peak(ph.ba[0], b2, 1e-12, what="b:")
    assert_close_to_peak(ph.ba[1], a2, 1e-12, what="a:")


def test_pickle_and_immutability():
    import dataclasses
    import pickle

    ph = D.lead_phaser(**SMA)
    back = pickle.loads(pickle.dumps(ph))
    assert back == ph and not back.zeros.flags.writeable
    with pytest.raises(ValueError):
        ph.zeros[0] = 1.0  # read-only: a design cannot be changed behind its report
    with pytest.raises(dataclasses.FrozenInstanceError):
        ph.gain = 2.0  # type: ignore[misc]
    z, _, _ = ph.zpk
    z[0] = 0.0  # .zpk hands out copies
    assert ph.zeros[0] != 0.0


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("phi", [90.0, -90.0, 120.0, float("nan")])
def test_bad_phi(phi):
    with pytest.raises(ValueError, match=r"phi_deg.*\(-90, 90\)|phi_deg.*finite"):
        D.lead_phaser(phi, (1.0, 10.0))


@pytest.mark.parametrize("band", [(10.0, 1.0), (1.0, 1.0), (0.0, 1.0), (-1.0, 1.0)])
def test_bad_band(band):
    with pytest.raises(ValueError, match=r"band_hz.*0 < f1 < f2"):
        D.lead_phaser(10.0, band)


def test_bad_order_method_fs():
    with pytest.raises(ValueError, match="order.*>= 1"):
        D.lead_phaser(10.0, (1.0, 10.0), order=0)
    with pytest.raises(TypeError, match="order"):
        D.lead_phaser(10.0, (1.0, 10.0), order=2.5)
    with pytest.raises(ValueError, match="method.*minimax"):
        D.lead_phaser(10.0, (1.0, 10.0), method="best")
    ph = D.lead_phaser(10.0, (1.0, 10.0))
    with pytest.raises(ValueError, match=r"fs.*Nyquist"):
        ph.sos(20.0)
    with pytest.raises(ValueError, match=r"fs.*Nyquist"):
        ph.stream(15.0)
    with pytest.raises(TypeError, match="band_hz"):
        D.lead_phaser(10.0, 5.0)
    with pytest.raises(ValueError, match=r"band_hz.*0 < f1 < f2"):
        D.Phaser(10.0, (2.0, 1.0), [-1.0], [-2.0], 1.0)
    with pytest.raises(ValueError, match="gain"):
        D.from_zpk([-1.0], [-2.0], 0.0, (1.0, 2.0))
    with pytest.raises(ValueError, match="zeros"):
        D.from_zpk([np.nan], [-2.0], 1.0, (1.0, 2.0))


# ---------------------------------------------------------------------------------------------
# real recording: a piezo actuator at 1 Hz (../shared/data/piezo_tue_150V_1Hz, SOURCE.md there)


def _h1_phase_deg(x, t, f0):
    """First-harmonic phase (deg) by least squares with an offset and a drift term."""
    M = np.column_stack([np.cos(2 * np.pi * f0 * t), -np.sin(2 * np.pi * f0 * t), np.ones_like(t), t - t.mean()])
    c, *_ = np.linalg.lstsq(M, x, rcond=None)
    return np.degrees(np.arctan2(c[1], c[0])), np.hypot(c[0], c[1])


def test_lead_phaser_removes_measured_lag_of_real_piezo(shared_data):
    d = np.load(shared_data / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz")
    t, u, y = d["t_s"], d["u_V"].astype(float), d["y_um"].astype(float)
    fs = 1.0 / np.median(np.diff(t))
    tail = t >= 6.0  # cycles after the start-up transient (excitation starts at 3.26 s)
    pu, _ = _h1_phase_deg(u[tail], t[tail], 1.0)
    py, ay = _h1_phase_deg(y[tail], t[tail], 1.0)
    lag = (pu - py + 180) % 360 - 180
    assert 6.5 < lag < 8.5  # SOURCE.md: 7.45 deg per cycle; 7.73 deg by this fit
    ph = D.lead_phaser(lag, (0.3, 3.0), order=4)
    # a linear filter after the transducer adds its phase to the first harmonic: the lead cancels the lag
    yc = signal.sosfilt(ph.sos(fs), y - y[0])
    pc, ac = _h1_phase_deg(yc[tail], t[tail], 1.0)
    # deg: the design error at 1 Hz plus the fit's noise (measured 6e-4); the uncompensated lag is 7.7
    assert abs((pc - pu + 180) % 360 - 180) < 0.05
    # unit gain at the band centre (1 Hz); the band edges would be 4% off (0.67 dB range)
    # (measured 4.6e-3 off: the design's gain ripple; physical, not rounding)
    assert ac == pytest.approx(ay, rel=1e-2)


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


@pytest.mark.parametrize("band", [(1.0, 1.0 + 1e-15), (1.0, 1.0 + 1e-9)])
@pytest.mark.parametrize("method", D.METHODS)
def test_degenerate_band_is_a_value_error(band, method):
    with pytest.raises(ValueError, match="band_hz: too narrow"):
        D.lead_phaser(30.0, band, method=method)
    with pytest.raises(ValueError, match="band_hz: too narrow"):
        D.variable_phaser([1.0, 2.0], [1.0, 2.0], band, method=method)


def test_band_of_too_many_decades_is_a_value_error():
    with pytest.raises(ValueError, match="band_hz: spans 600 decades"):
        D.lead_phaser(30.0, (1e-300, 1e300))
    with pytest.raises(ValueError, match="band_hz: spans"):
        D.bode_bound_db(38.0, (1e-300, 1e300))


@pytest.mark.parametrize("band", [(1.0,), (), (1.0, 2.0, 3.0)])
def test_band_of_wrong_length_names_band_hz(band):
    with pytest.raises(ValueError, match="band_hz: expected a pair"):
        D.lead_phaser(30.0, band)
    with pytest.raises(ValueError, match="band_hz: expected a pair"):
        D.bode_bound_db(30.0, band)


@pytest.mark.parametrize("phi", [float("nan"), float("inf")])
def test_bode_bound_db_refuses_non_finite_phi(phi):
    with pytest.raises(ValueError, match="phi_deg: must be finite"):
        D.bode_bound_db(phi, (1.0, 10.0))
    with pytest.raises(TypeError, match="phi_deg"):
        D.bode_bound_db("38", (1.0, 10.0))


def test_phaser_nested_roots_name_the_argument():
    with pytest.raises(ValueError, match="zeros: expected a 1-D array of roots"):
        D.Phaser(30.0, (1.0, 10.0), [[1.0], [2.0, 3.0]], [-1.0], 1.0)
    with pytest.raises(ValueError, match="poles: expected a 1-D array of roots"):
        D.from_zpk([-1.0], [[1.0], [2.0, 3.0]], 1.0, (1.0, 10.0))


def test_freqresp_overflow_names_the_frequency():
    # a zero's factor then a pole's: a lead's response far above its band is its high-frequency
    # gain (|s|^2 at 1e300 Hz overflowed before the poles divided it down)
    ph = D.lead_phaser(30.0, (1.0, 10.0), order=2)
    h = ph.freqresp([1.0, 1e300])
    z, p, k = ph.zpk
    assert abs(h[1]) == pytest.approx(abs(k))
    two_zeros = D.from_zpk([-1.0, -2.0], [], 1.0, (1.0, 10.0))
    with pytest.raises(ValueError, match=r"f_hz\[1\] is 1e\+300"):
        two_zeros.freqresp([1.0, 1e300])
