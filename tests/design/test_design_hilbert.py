"""FIR Hilbert phaser (design.hilbert_phaser): phase in time, stream against convolution, limits.

Oracles: time-domain first harmonics of filtered sines, numpy convolution.
"""

from __future__ import annotations

import numpy as np
import pytest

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
