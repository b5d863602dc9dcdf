"""The fit's stand-ins for scipy routines give scipy's numbers bit for bit (the searches must see
the same numbers to make the same choices), and the fit's process imports no scipy module for
them (tests/model/test_lfilter.py covers the row filter)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import scipy.ndimage as ndimage
import scipy.signal as signal
from scipy.interpolate import BSpline
from scipy.stats import chi2

from phaserkit.model import spectra
from phaserkit.model.generic import _breakpoints
from phaserkit.model.lfilter import lfilter_zi, sosfilt, sosfilt_zi
from phaserkit.model.spline import _spline_basis_numpy, spline_basis
from phaserkit.model.structure import apply_sos, pole_powers, resonance_sos, sos_poles


def _same_bits(got: np.ndarray, want: np.ndarray) -> None:
    """Equal bit for bit (signed zeros told apart, which assert_array_equal does not)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape and got.dtype == want.dtype, (got.shape, got.dtype, want.shape, want.dtype)
    if got.dtype.kind in "fc":
        np.testing.assert_array_equal(np.ascontiguousarray(got).view(np.uint8), np.ascontiguousarray(want).view(np.uint8))
    else:
        np.testing.assert_array_equal(got, want)


def _sos(rng: np.random.Generator, sections: int) -> np.ndarray:
    return np.concatenate([rng.normal(size=(sections, 3)), np.ones((sections, 1)), 0.4 * rng.normal(size=(sections, 2))], axis=1)


def test_sosfilt_and_its_steady_start_are_scipys() -> None:
    rng = np.random.default_rng(5)
    for i in range(120):
        sos = _sos(rng, int(rng.integers(1, 4)))
        if i % 4 == 0:
            sos[:, [2, 5]] = 0.0  # first-order sections, as the fit's filters after the hysteresis
        _same_bits(sosfilt_zi(sos), signal.sosfilt_zi(sos))
        x = rng.normal(size=int(rng.integers(1, 400))) * 10.0 ** rng.uniform(-5, 5)
        zi = signal.sosfilt_zi(sos) * x[0]
        _same_bits(sosfilt(sos, x, zi), signal.sosfilt(sos, x, zi=zi)[0])
        _same_bits(sosfilt(sos, x), signal.sosfilt(sos, x))
        X = rng.normal(size=(3, 50))
        Z = rng.normal(size=(sos.shape[0], 3, 2))
        _same_bits(sosfilt(sos, X, Z), signal.sosfilt(sos, X, axis=-1, zi=Z)[0])
        # the engine's columns (samples along axis 0), started in the steady state of x[0]
        cols = rng.normal(size=(60, 4))
        z0 = signal.sosfilt_zi(sos)
        want = signal.sosfilt(sos, cols.T, axis=-1, zi=z0[:, None, :] * cols[0][None, :, None])[0].T
        _same_bits(apply_sos(sos, cols), want)
        den = np.concatenate([[rng.uniform(0.5, 2.0)], 0.3 * rng.normal(size=int(rng.integers(1, 5)))])
        for num in ([den.sum()], rng.normal(size=int(rng.integers(1, 6)))):
            _same_bits(lfilter_zi(num, den), signal.lfilter_zi(num, den))
    with pytest.raises(ValueError, match="sos"):
        sosfilt(np.array([[1.0, 0.0, 0.0, 2.0, 0.5, 0.0]]), np.ones(5))


def test_free_response_poles_and_powers_are_scipys_and_numpys() -> None:
    rng = np.random.default_rng(6)
    for i in range(100):
        sos = _sos(rng, int(rng.integers(1, 4)))
        if i % 5 == 0:
            sos[0, 5] = 0.0
        if i % 7 == 0:
            sos[0, 3] = 0.0  # a leading zero: one pole less, its slot a pole at zero
        _same_bits(sos_poles(sos), signal.sos2zpk(sos)[1])
    k = np.arange(6000)
    for i in range(60):
        # decaying poles, the only ones free_response raises to powers
        r = rng.uniform(0.0, 0.99999) if i % 2 else rng.uniform(0.99, 1.0)
        th = rng.uniform(-3, 3) if i % 3 else 0.0
        p = complex(r * np.cos(th), r * np.sin(th))
        _same_bits(pole_powers(p, k.size), np.power(p, k))
    _same_bits(pole_powers(0j, 300), np.power(0j, np.arange(300)))
    _same_bits(pole_powers(0.5 + 0j, 50), np.power(0.5 + 0j, np.arange(50)))


def _scipy_mode(f_hz: float, zeta: float, fs: float) -> np.ndarray:
    # resonance_sos's own parameters (math, as it computes them), then scipy's design
    f_hz = min(f_hz, 0.45 * fs)
    w = 2 * math.pi * f_hz
    p = w * (-zeta + 1j * math.sqrt(max(1 - zeta * zeta, 0.0)))
    wp = 2 * fs * math.tan(w / (2 * fs))
    scale = wp / w
    z, pd, k = signal.bilinear_zpk([], [p * scale, np.conj(p) * scale], (wp) ** 2, fs)
    sos = signal.zpk2sos(z, pd, k)
    sos[0, :3] /= np.prod([np.sum(s[:3]) / np.sum(s[3:]) for s in sos])
    return np.asarray(sos)


def test_a_resonance_is_designed_as_scipy_designs_it() -> None:
    rng = np.random.default_rng(9)
    for _ in range(400):
        fs = float(rng.choice([100.0, 1000.0, 5000.0, 48000.0]))
        zeta = float(rng.choice([rng.uniform(0.001, 0.999), rng.uniform(0.9, 1.2), 1.0, 0.0]))
        f_hz = float(rng.uniform(0.01, 0.6) * fs)
        _same_bits(resonance_sos(f_hz, zeta, fs), _scipy_mode(f_hz, zeta, fs))


def test_periodogram_peaks_median_and_threshold_are_scipys() -> None:
    rng = np.random.default_rng(7)
    for n, nper in ((35001, 4375), (3000, 256), (256, 256), (2001, 1000), (999, 333)):
        x = np.cumsum(rng.normal(size=n))
        f1, p1 = signal.welch(x, fs=5000.0, nperseg=nper)
        f2, p2 = spectra.welch(x, 5000.0, nper)
        _same_bits(f2, f1)
        _same_bits(p2, p1)
    for _ in range(300):
        # rounded values make plateaus and equal neighbours (+ 0.0: no negative zero, which
        # a periodogram never holds and whose order against +0 a median leaves open)
        x = np.round(rng.normal(size=int(rng.integers(0, 60))), int(rng.integers(0, 2))) + 0.0
        want = signal.find_peaks(x)[0] if x.size else np.zeros(0, dtype=np.intp)
        _same_bits(spectra.find_peaks(x), want)
        if x.size:
            size = 2 * int(rng.integers(0, 10)) + 1
            want_m = ndimage.median_filter(x, size=size, mode="nearest")
            _same_bits(spectra.running_median(x, size), want_m)
            _same_bits(spectra._running_median_numpy(x, size), want_m)
    x = rng.exponential(size=17501)
    _same_bits(spectra.running_median(x, 401), ndimage.median_filter(x, size=401, mode="nearest"))
    with pytest.raises(ValueError, match="size"):
        spectra.running_median(x, 4)
    # a non-finite sample (no periodogram of a finite record holds one) is scipy's business
    odd = np.array([1.0, np.nan, 2.0, 0.5, 3.0])
    _same_bits(spectra.running_median(odd, 3), ndimage.median_filter(odd, size=3, mode="nearest"))
    for (q, df), v in spectra._CHI2_PPF.items():
        assert v == float(chi2.ppf(q, df))
    assert spectra.chi2_ppf(0.95, 3) == float(chi2.ppf(0.95, 3))


def test_spline_basis_is_scipys_bspline() -> None:
    rng = np.random.default_rng(8)
    for _ in range(60):
        x = rng.normal(size=int(rng.integers(1, 3000))) * rng.uniform(0.1, 100)
        for n_int in (2, 3, 5, 8):
            knots = _breakpoints(x, n_int)
            if knots is None:
                continue
            t = np.concatenate([[knots[0]] * 3, knots, [knots[-1]] * 3])
            want = BSpline(t, np.eye(t.size - 4), 3)(np.clip(x, knots[0], knots[-1])).T
            _same_bits(spline_basis(x, knots), want)
            _same_bits(_spline_basis_numpy(x, knots), want)
            # the breakpoints themselves (the right end belongs to the last interval)
            want_k = BSpline(t, np.eye(t.size - 4), 3)(knots).T
            _same_bits(spline_basis(knots, knots), want_k)


def test_a_fit_imports_no_scipy_signal_stats_interpolate_or_ndimage() -> None:
    # (a filter taken from an output-dynamics component still imports scipy.signal for its
    # design, when that path is taken: see docs/contracts.md)
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from phaserkit import Preisach, model
        fs = 200.0
        t = np.arange(6000) / fs
        u = np.sin(2 * np.pi * 0.5 * t) * (1 + 0.5 * np.sin(2 * np.pi * 0.03 * t))
        rng = np.random.default_rng(0)
        a, b = rng.uniform(-1.5, 1.5, 300), rng.uniform(-1.5, 1.5, 300)
        op = Preisach.from_relays(np.maximum(a, b), np.minimum(a, b), np.full(300, 1 / 300))
        # hysteresis, a reversible part, a line the input does not carry (the generic stage runs)
        y = op.process(u) + 0.3 * u + 0.05 * np.sin(2 * np.pi * 13.0 * t) + 0.01 * rng.standard_normal(t.size)
        res = model.fit(u, y, fs)
        assert [c.name for c in res.components] == ["spectral_lines"], res.components
        print(sorted(m for m in sys.modules if m in ("scipy.signal", "scipy.stats", "scipy.interpolate", "scipy.ndimage")))
        """
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.strip() == "[]", out.stdout
