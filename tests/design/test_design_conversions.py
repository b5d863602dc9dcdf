"""Phasers from other forms (design.from_zpk, from_ba, from_sos, from_control, paper_phaser).

Oracles: scipy's polynomial evaluation and bilinear transform, python-control's evaluation.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402

SMA = dict(phi_deg=38.0, band_hz=(0.01, 0.1))  # paper eq. (23)
PIEZO = dict(phi_deg=3.0, band_hz=(0.05, 5.0))  # paper eq. (24)


# ---------------------------------------------------------------------------------------------
# interop


def test_scipy_round_trips():
    ph = D.lead_phaser(**SMA, order=4)
    back = D.from_zpk(*ph.zpk, ph.band_hz, phi_deg=38.0)
    # the same roots back: equal to rounding of the response's peak (measured equal)
    assert_close_to_peak(back.freqresp([0.03]), ph.freqresp([0.03]), 1e-12, what="from_zpk:")
    ba = D.from_ba(*ph.ba, ph.band_hz)
    # relative 1e-6 (pytest.approx): the phase at the centre of the same response (measured 3e-16)
    assert ba.phi_deg == pytest.approx(np.degrees(np.angle(ph.freqresp(ph.centre_hz)[0])))
    # from_ba finds the roots again (LAPACK eigenvalues, whose rounding depends on the build; the
    # roots are simple and well separated): 1e-8 of the response's peak (measured 1.9e-15)
    assert_close_to_peak(ba.freqresp([0.01, 0.1]), ph.freqresp([0.01, 0.1]), 1e-8, what="from_ba:")
    fs = 5.0
    s = D.from_sos(ph.sos(fs), fs, ph.band_hz)
    # Inverting the bilinear map near z = 1 amplifies rounding by ~1/(1-|z|) ~ 100; the poles span
    # two decades, so each is compared relative to itself (measured 5e-13; the default atol=1e-8
    # is dropped); a wrong prewarp moves them by > 1e-4.
    np.testing.assert_allclose(np.sort(s.poles.real), np.sort(ph.poles.real), rtol=1e-8, atol=0)
    assert_close_to_peak(s.freqresp([0.02, 0.07]), ph.freqresp([0.02, 0.07]), 1e-8, what="from_sos:")
    lti = ph.to_lti()
    _, h = signal.freqresp(lti, w=[2 * np.pi * 0.05])
    # relative 1e-6 (pytest.approx): scipy's polynomial evaluation (measured 7e-17)
    assert h[0] == pytest.approx(ph.freqresp([0.05])[0])
    # odd order: a first-order section survives the trip
    ph3 = D.lead_phaser(**PIEZO, order=3)
    assert D.from_sos(ph3.sos(100.0), 100.0, PIEZO["band_hz"]).order == 3


def test_complex_poles_discretise_and_round_trip():
    # eq. (23) has a complex pole pair: scipy's pairing path, same prewarped transform
    ph = D.paper_phaser(23)
    assert np.any(np.iscomplex(ph.poles))
    fs = 10.0
    sos = ph.sos(fs)
    wc = 2 * np.pi * ph.centre_hz
    zd, pd, kd = signal.bilinear_zpk(*ph.zpk, wc / (2 * np.tan(wc / (2 * fs))))
    f = np.geomspace(0.01, 0.1, 9)
    _, h_ref = signal.freqz_zpk(zd, pd, kd, worN=f, fs=fs)
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    # poles ~6e-3 inside z = 1 at fs = 10: rounding amplified as above (measured 5.8e-13 and
    # 7.4e-13 of the peak); a mis-paired complex section is off by > 1e-3
    assert_close_to_peak(h, h_ref, 1e-9, what="sosfreqz vs bilinear_zpk:")
    back = D.from_sos(sos, fs, ph.band_hz)
    assert_close_to_peak(back.freqresp(f), ph.freqresp(f), 1e-9, what="from_sos:")


def test_python_control_round_trip():
    control = pytest.importorskip("control", reason="python-control is an optional dependency")
    ph = D.lead_phaser(**PIEZO, order=4)
    tf = ph.to_control()
    assert isinstance(tf, control.TransferFunction)
    w = 2 * np.pi * 0.5
    # python-control evaluates the polynomials itself: relative, a few eps (measured 1.2e-16)
    assert complex(tf(1j * w)) == pytest.approx(ph.freqresp([0.5])[0], rel=1e-9)
    back = D.from_control(tf, PIEZO["band_hz"])
    # roots found again by LAPACK (build-dependent rounding): 1e-8 of the peak (measured 2.6e-15)
    assert_close_to_peak(back.freqresp([0.1, 1.0]), ph.freqresp([0.1, 1.0]), 1e-8, what="from_control:")


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


def test_from_ba_overflowing_roots_is_a_value_error():
    with pytest.raises(ValueError, match="b: the roots"):
        D.from_ba([1e-300, 1e300], [1.0, 2.0], (0.1, 0.2))
