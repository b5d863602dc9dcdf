"""Loop gain (design.loop_gain) against the closed form of a third-order lag plant.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D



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
