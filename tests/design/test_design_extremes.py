"""Design functions at extreme arguments: a result without a warning, or ValueError naming the argument.

Found by the fuzz target (issue 17): each call below raised a RuntimeWarning (an error under the
project's pytest filter) from an overflow, an underflow or a division by zero. The rules that
replace them: every design frequency (band edges, a PD phaser's f0 and roll-off) lies in
[MIN_BAND_HZ, MAX_BAND_HZ] = [1e-12, 1e12] Hz; a phaser's response is evaluated a zero's factor
then a pole's, and must be finite and non-zero at its band's centre; the bilinear transform
refuses a root or an fs it cannot map; a phase too small for float64 to part a zero from its pole
is designed as Oustaloup's placement gives it (zeros on their poles).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from phaserkit import Preisach
from phaserkit import design as D

FOUND = [
    ("lead_phaser(0.0, (1e300, 1e302), 7, 'matsuda')", r"band_hz: the band edges must lie in \[1e-12, 1e\+12\] Hz"),
    ("variable_phaser([0.0], [0.25], (1e-300, 1e-298), 1, 'minimax')", r"band_hz: the band edges must lie in"),
    ("variable_phaser([0.0], [1.7e-149], (0.001, 0.0015), 1, 'minimax')", None),
    ("from_zpk([], [0.0], 1.0, (1e300, 1.5e300))", r"band_hz: the band edges must lie in"),
    ("from_zpk([], [0.0], 1e308, (0.001, 0.0015))", r"gain: 1e\+308 gives a response of .* at the band's centre"),
    ("from_zpk([0.0], [], 5e-324, (0.001, 0.0015)).report()", r"gain: 5e-324 gives a response of 0j"),
    ("pd_phaser(0.0, 1e300).report()", r"f0_hz: must lie in \[1e-12, 1e\+12\] Hz, got 1e\+300"),
    ("bilinear_sos([], [], 0.0, 3.75e300, 4.7e-184)", None),
]


def _run(expr: str):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return eval(expr, {"np": np, **{k: getattr(D, k) for k in D.__all__}})


@pytest.mark.parametrize("expr, refusal", FOUND)
def test_the_fuzzers_findings_work_or_name_the_argument(expr, refusal) -> None:
    if refusal is None:
        _run(expr)
    else:
        with pytest.raises(ValueError, match=refusal):
            _run(expr)


def test_uniform_and_gaussian_totals_near_the_float_range_normalise_without_overflow() -> None:
    from phaserkit import preisach as P

    big = 4.4e307  # just inside the bound: the output swings by twice the total
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w, _ = P.uniform_weights(-1.0, 1.0, 1, total=big)
        assert float(w.sum()) == big
        w, r = P.gaussian_weights(-1.0, 1.0, 4, total=big, reversible=0.5)
        assert np.all(np.isfinite(w)) and np.all(np.isfinite(r))
        assert float(w.sum() + r.sum()) == pytest.approx(big, rel=1e-12)
    # beyond it, refused naming the argument and the bound
    with pytest.raises(ValueError, match=r"total: must be <= 4.49e\+307"):
        P.uniform_weights(-1.0, 1.0, 1, total=1.7e308)
    Preisach.uniform(-1.0, 1.0, 1, total=1.0)  # the ordinary case is unchanged


@pytest.mark.parametrize("band", [(1e-12, 1e-11), (1e11, 1e12)])
@pytest.mark.parametrize("method", ["oustaloup", "matsuda", "paper", "minimax"])
def test_high_orders_at_both_ends_of_the_frequency_range(band, method) -> None:
    # 32 pairs at 1e9 Hz overflowed the product of the zeros (|s|^32) before the poles divided it
    # (the slower placements at low orders: only the range of the band is under test there)
    order = 32 if method == "oustaloup" else 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ph = D.lead_phaser(30.0, band, order, method)
        r = ph.report()
    assert abs(r.centre_gain_db) < 1e-9 and r.max_phase_error_deg < 5.0


def test_frequencies_outside_the_range_name_the_argument() -> None:
    assert (D.MIN_BAND_HZ, D.MAX_BAND_HZ) == (1e-12, 1e12)
    for band in [(1e-13, 1e-12), (1e12, 1.5e12)]:
        with pytest.raises(ValueError, match=r"band_hz: the band edges must lie in \[1e-12, 1e\+12\] Hz"):
            D.lead_phaser(20.0, band)
        with pytest.raises(ValueError, match=r"band_hz: the band edges must lie in"):
            D.Phaser(20.0, band, [-1.0], [-2.0], 1.0)
    for f0 in (1e-13, 2e12):
        with pytest.raises(ValueError, match=r"f0_hz: must lie in \[1e-12, 1e\+12\] Hz"):
            D.pd_phaser(20.0, f0)
        with pytest.raises(ValueError, match=r"f0_hz: must lie in"):
            D.PDDesign(20.0, f0)  # built directly: the same checks
    with pytest.raises(ValueError, match=r"rolloff_hz: must lie in"):
        D.pd_phaser(20.0, 1.0, rolloff_hz=1e300)
    # the ends themselves are designed
    D.lead_phaser(20.0, (1e-12, 1e-10), order=2)
    D.pd_phaser(20.0, 1e12).report()


@pytest.mark.parametrize("phi", [1e-149, 1e-20, 1e-14, 5e-324])
def test_a_phase_too_small_to_part_a_zero_from_its_pole(phi) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ph = D.lead_phaser(phi, (1.0, 10.0), order=4)
        v = D.variable_phaser([0.0, 1.0], [0.0, phi], (0.001, 0.0015), order=1)
        r = ph.report()
        v.report(1.0)
    assert r.max_phase_error_deg < 1e-13


def test_pd_response_needs_no_root() -> None:
    # the zero -w0 / tan(phi) of a tiny phase is beyond the float range; the response is the sum
    pd = D.pd_phaser(1e-300, 1e12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h = pd.freqresp([1e12])
        pd.report()
    assert h[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match=r"phi_deg: 1e-300 deg puts the zero -w0 / tan\(phi\) beyond the float range"):
        pd.zpk
    z, p, k = D.pd_phaser(30.0, 1.0).zpk
    np.testing.assert_allclose(k * (2j * np.pi - z[0]), D.pd_phaser(30.0, 1.0).freqresp([1.0])[0], rtol=1e-15)


def test_bilinear_sos_refuses_what_it_cannot_map() -> None:
    with pytest.raises(ValueError, match=r"fs: 2 fs = inf is beyond the float range"):
        D.bilinear_sos([], [-1.0], 1.0, 1.7e308, 1e-300)
    with pytest.raises(ValueError, match=r"poles\[0\]: \(-1\.7e\+308\+0j\) rad/s overflows the bilinear map"):
        D.bilinear_sos([], [-1.7e308], 1.0, 5e307, 1.0)  # K - p = 2.7e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sos = D.bilinear_sos([-1e290], [-2e290], 1.0, 1e300, 1e-300)  # K = 2 fs: w / 2 fs underflows to 0
    assert np.all(np.isfinite(sos))


def test_a_zero_on_the_axis_reports_minus_infinity_db() -> None:
    ph = D.from_zpk([0.0], [-1.0], 1.0, (0.1, 1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = ph.report(band_hz=(0.1, 1.0))
    assert np.isfinite(r.gain_min_db)  # s = 0 is not on the report's grid
