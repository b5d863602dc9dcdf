"""The streamed fit (native basis rows, native NNLS) against the dense reference path.

`model.fit` reads the relay basis only on the rows its least squares uses, filtered while the
native pass goes (`basis.basis_rows`), and solves the NNLS natively with Cholesky up/down-dates;
`basis._reference_path()` keeps the dense path (whole basis in numpy, NNLS refactorising) to
check it against: the same numbers, computed differently, must give the same model.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from phaserkit import _native, model
from phaserkit.model import basis as B
from phaserkit.model.structure import apply_sos, resonance_sos
from phaserkit.preisach import relay_basis

sys.path.insert(0, str(Path(__file__).parent))
from test_model_synthetic import FS, make_case  # noqa: E402


def _random_input(rng: np.random.Generator, T: int) -> np.ndarray:
    kind = rng.integers(3)
    if kind == 0:
        return np.cumsum(rng.standard_normal(T))
    if kind == 1:
        t = np.arange(T)
        return np.sin(2 * np.pi * t / rng.uniform(50, 400)) * (1 + 0.5 * np.sin(t / 97.0)) + 0.05 * rng.standard_normal(T)
    return rng.uniform(-1, 1, T)


def _random_sos(rng: np.random.Generator) -> np.ndarray:
    from scipy.signal import butter

    parts = [resonance_sos(float(rng.uniform(5, 40)), float(rng.uniform(0.02, 0.5)), 200.0) for _ in range(rng.integers(0, 3))]
    if rng.random() < 0.5:
        parts.append(butter(int(rng.integers(1, 3)), float(rng.uniform(1, 50)), btype=str(rng.choice(["low", "high"])), fs=200.0, output="sos"))
    return np.concatenate(parts) if parts else np.zeros((0, 6))


@pytest.mark.parametrize("seed", range(12))
def test_basis_rows_match_the_filtered_dense_basis(seed: int) -> None:
    rng = np.random.default_rng(seed)
    T = int(rng.integers(5, 900))
    n = int(rng.integers(1, 9))
    u = _random_input(rng, T)
    lo, hi = float(u.min()) - 1e-9, float(u.max()) + 1e-9
    sos = _random_sos(rng)
    dense = relay_basis(u, n, lo, hi)
    if len(sos):
        dense = apply_sos(sos, np.asfortranarray(dense))
    # any rows: repeated, unordered, the first and the last sample included
    rows = np.concatenate([rng.integers(0, T, size=int(rng.integers(1, 2 * T))), [0, T - 1]])
    got = B.basis_rows(u, n, lo, hi, rows, sos)
    assert got.shape == (rows.size, n * (n + 1) // 2)
    scale = max(float(np.abs(dense).max()), 1.0)
    assert np.max(np.abs(got - dense[rows])) <= 1e-12 * scale


def test_basis_rows_chunking_does_not_matter() -> None:
    """Rows asked for in pieces equal the rows asked for at once (the pass restarts from the
    record's start: no state leaks between calls)."""
    rng = np.random.default_rng(5)
    u = _random_input(rng, 700)
    lo, hi = float(u.min()) - 1e-9, float(u.max()) + 1e-9
    sos = resonance_sos(12.0, 0.05, 200.0)
    rows = np.arange(0, 700, 3)
    whole = B.basis_rows(u, 6, lo, hi, rows, sos)
    parts = np.concatenate([B.basis_rows(u, 6, lo, hi, r, sos) for r in np.array_split(rows, 7)])
    assert np.array_equal(whole, parts)


def test_relay_basis_rows_validates_its_arguments() -> None:
    u = np.linspace(-1, 1, 20)
    rows = np.arange(5, dtype=np.int64)
    with pytest.raises(ValueError, match="rows"):
        _native.relay_basis_rows(u, 3, -1.0, 1.0, np.array([-1], dtype=np.int64))
    with pytest.raises(ValueError, match="rows"):
        _native.relay_basis_rows(u, 3, -1.0, 1.0, np.array([3, 2], dtype=np.int64))
    with pytest.raises(ValueError, match="rows"):
        _native.relay_basis_rows(u, 3, -1.0, 1.0, np.array([20], dtype=np.int64))
    with pytest.raises(ValueError, match="sos"):
        _native.relay_basis_rows(u, 3, -1.0, 1.0, rows, np.ones((1, 5)))
    with pytest.raises(ValueError, match="sos"):
        _native.relay_basis_rows(u, 3, -1.0, 1.0, rows, np.array([[1.0, 0, 0, 0.0, 0, 0]]))
    with pytest.raises(ValueError, match="u"):
        _native.relay_basis_rows(np.array([0.0, np.nan]), 3, -1.0, 1.0, rows[:1])
    with pytest.raises(ValueError, match="n"):
        _native.relay_basis_rows(u, 0, -1.0, 1.0, rows)
    with pytest.raises(ValueError):
        _native.relay_basis_rows(u, 3, 1.0, -1.0, rows)
    assert _native.relay_basis_rows(u, 3, -1.0, 1.0, np.zeros(0, dtype=np.int64)).shape == (0, 6)


@pytest.mark.parametrize("seed", range(10))
def test_native_nnls_matches_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = int(rng.integers(1, 60))
    A = rng.standard_normal((p + int(rng.integers(0, 30)), p))
    H = A.T @ A + 1e-8 * np.eye(p)
    b = A.T @ rng.standard_normal(A.shape[0])
    ref = B._nnls_gram_reference(H, b)
    for x0 in (None, np.abs(rng.standard_normal(p)) * (rng.random(p) < 0.5), ref):
        got = _native.nnls_gram(H, b, x0)
        assert got is not None
        assert np.max(np.abs(got - ref)) <= 1e-9 * max(float(np.abs(ref).max()), 1.0)
        assert np.array_equal(got > 0, ref > 0) or np.max(np.abs(got - ref)) <= 1e-12


def test_native_nnls_validates_and_falls_back() -> None:
    with pytest.raises(ValueError, match="h"):
        _native.nnls_gram(np.eye(3), np.ones(2))
    with pytest.raises(ValueError, match="x0"):
        _native.nnls_gram(np.eye(2), np.ones(2), np.ones(3))
    with pytest.raises(ValueError, match="h"):
        _native.nnls_gram(np.array([[np.nan]]), np.ones(1))
    # not positive definite on the passive set: the native solver declines, the reference runs
    H = np.array([[-1.0]])
    b = np.array([1.0])
    assert _native.nnls_gram(H, b) is None
    assert np.array_equal(B.nnls_gram(H, b), B._nnls_gram_reference(H, b))


def _fit_mismatches(u: np.ndarray, y: np.ndarray, fs: float) -> list[str]:
    """Where the streamed fit and the dense reference path differ (empty when they agree: the
    same effects and components, parameters, predictions and density within 1e-9 of the span)."""
    new = model.fit(u, y, fs)
    with B._reference_path():
        ref = model.fit(u, y, fs)
    span = float(np.ptp(ref.y_model)) or 1.0
    out = []
    if not (new.uses_native_basis and ref.uses_native_basis):
        out.append("a fit did not use the native basis")
    if new.effect_names != ref.effect_names:
        out.append(f"effects {new.effect_names} vs {ref.effect_names}")
    if [c.name for c in new.components] != [c.name for c in ref.components]:
        out.append("components differ")
    for name in ("y_model", "y_base"):
        d = float(np.max(np.abs(getattr(new, name) - getattr(ref, name))))
        if not d <= 1e-9 * span:
            out.append(f"{name} differs by {d / span:.3g} of the span")
    for a, b in zip(new.effects, ref.effects):
        for k, v in a.params.items():
            w = b.params[k]
            if isinstance(v, (int, float)) or (isinstance(v, list) and v and isinstance(v[0], (int, float))):
                ok = np.allclose(np.asarray(v, float), np.asarray(w, float), rtol=1e-9, atol=1e-9 * span)
            else:
                ok = v == w
            if not ok:
                out.append(f"{a.name}.{k}: {v!r} vs {w!r}")
    # the density, in units of the output (each cell moves the output by twice its weight)
    if not np.max(np.abs(np.subtract(new.base["density"], ref.base["density"]))) <= 1e-9 * span:
        out.append("density differs")
    return out


@pytest.mark.slow
@pytest.mark.parametrize("effect,seed", [("none", 1), ("dead_time", 2), ("resonance", 3), ("creep", 4)])
def test_streamed_fit_equals_the_reference(effect: str, seed: int) -> None:
    u, y, _ = make_case(effect, seed)
    assert _fit_mismatches(u, y, FS) == []


@pytest.mark.slow
def test_streamed_fit_equals_the_reference_on_the_piezo(shared_data: Path) -> None:
    from test_model_real import _piezo

    assert _fit_mismatches(*_piezo(shared_data)) == []
