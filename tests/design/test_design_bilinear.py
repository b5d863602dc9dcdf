"""Sections of a lead phaser: the prewarped bilinear transform (design.bilinear_sos), the stream.

Oracles: scipy.signal.bilinear_zpk with a prewarped rate and freqz on its result, filtering by
scipy.signal.sosfilt, a least-squares first harmonic in time.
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
# sections: sos, stream


@pytest.mark.parametrize("case,fs", [(SMA, 10.0), (PIEZO, 200.0), (PIEZO, 12.0)])
def test_sos_is_prewarped_bilinear(case, fs):
    ph = D.lead_phaser(**case, order=4)
    sos = ph.sos(fs)
    assert sos.shape == (2, 6) and np.all(sos[:, 3] == 1.0)
    fc = ph.centre_hz
    wc = 2 * np.pi * fc
    fs_warp = wc / (2 * np.tan(wc / (2 * fs)))  # scipy's bilinear uses s = 2 fs_warp (z-1)/(z+1)
    zd, pd, kd = signal.bilinear_zpk(*ph.zpk, fs_warp)
    f = np.geomspace(case["band_hz"][0], case["band_hz"][1], 30)
    _, h_ref = signal.freqz_zpk(zd, pd, kd, worN=f, fs=fs)
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    # At fs = 200 Hz the band starts at 0.05 Hz: the poles sit ~1.6e-3 inside z = 1, so the
    # rounding of the section coefficients is amplified by ~1/(1-|p|)^2 in the response (measured
    # 2.1e-11 of its peak; 1e-13 at fs = 12); a wrong prewarp is off by > 1e-4.
    assert_close_to_peak(h, h_ref, 1e-8, what="sosfreqz vs bilinear_zpk:")
    # exact at the warping frequency (relative; measured 2e-12)
    _, hc = signal.sosfreqz(sos, worN=[fc], fs=fs)
    assert hc[0] == pytest.approx(ph.freqresp(fc)[0], rel=1e-9)
    assert np.all(np.abs(signal.sos2zpk(sos)[1]) < 1)


def test_sos_odd_order_and_stream_matches_sosfilt():
    ph = D.lead_phaser(**PIEZO, order=3)
    sos = ph.sos(100.0)
    assert sos.shape == (2, 6) and sos[1, 2] == 0 and sos[1, 5] == 0
    x = np.random.default_rng(1).standard_normal(2000)
    y_ref = signal.sosfilt(sos, x)
    filters = pytest.importorskip("phaserkit.filters", reason="phaserkit.filters not merged into this branch yet")
    s = ph.stream(100.0)
    assert isinstance(s, filters.SosFilter)
    y = np.concatenate([s.process(x[:777]), s.process(x[777:])])
    # Rust and sosfilt round in their own order (FMA on aarch64); the poles sit ~3e-3 inside z = 1
    # (0.05 Hz at 100 Hz), amplifying rounding by ~300: 1e-10 of the peak, as in
    # test_design_export.test_c_header_fixed_matches_python (measured equal here)
    assert_close_to_peak(y, y_ref, 1e-10, what="stream vs sosfilt:")


def test_sos_steady_state_phase_in_time():
    # a sine through the sections leads by phi once settled (time-domain check, no frequency code)
    ph = D.lead_phaser(**PIEZO, order=4)
    fs, f0 = 200.0, 0.5
    t = np.arange(int(60 * fs)) / fs
    y = signal.sosfilt(ph.sos(fs), np.sin(2 * np.pi * f0 * t))
    tail = slice(len(t) // 2, None)
    # least-squares first harmonic of the tail
    M = np.column_stack([np.sin(2 * np.pi * f0 * t[tail]), np.cos(2 * np.pi * f0 * t[tail])])
    c, *_ = np.linalg.lstsq(M, y[tail], rcond=None)
    # deg: the design's own phase error at 0.5 Hz is 0.0165 (measured), within its 0.03 minimax bound
    assert np.degrees(np.arctan2(c[1], c[0])) == pytest.approx(3.0, abs=0.05)


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


@pytest.mark.parametrize("arg, bad, err, name", [
    (0, [[1.0], [2.0, 3.0]], ValueError, "zeros"),
    (1, [[1.0], [2.0, 3.0]], ValueError, "poles"),
    (1, [[-1.0, -2.0]], ValueError, "poles"),
    (0, [float("nan")], ValueError, r"zeros\[0\]"),
    (1, [float("inf")], ValueError, r"poles\[0\]"),
    (2, float("nan"), ValueError, "gain"),
    (3, float("inf"), ValueError, "fs"),
    (3, None, TypeError, "fs"),
    (4, float("nan"), ValueError, "f_warp_hz"),
    (0, "abc", TypeError, "zeros"),
])
def test_bilinear_sos_bad_arguments(arg, bad, err, name):
    args = [[-1.0], [-10.0], 10.0, 1000.0, 1.0]
    args[arg] = bad
    with pytest.raises(err, match=name):
        D.bilinear_sos(*args)


def test_bilinear_sos_fs_too_high_for_the_roots():
    ph = D.lead_phaser(30.0, (1.0, 10.0), order=2)
    with pytest.raises(ValueError, match="fs: .* too high"):
        ph.sos(2.0**70)
