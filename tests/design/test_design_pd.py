"""PD phaser (design.pd_phaser) against its closed form.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402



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
