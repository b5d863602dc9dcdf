"""`phaserkit.model.basis`: the NNLS solver and the relay basis against slow, obvious references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from phaserkit.model.basis import fallback_relay_basis, nnls_gram, relay_matrix, smoothness_operator

from _tolerance import assert_close_to_peak  # noqa: E402


# --- the solver and the basis against slow, obvious references ---------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gram_nnls_matches_scipy_nnls(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((200, 30))
    x_true = np.maximum(rng.standard_normal(30), 0)
    b = A @ x_true + 0.5 * rng.standard_normal(200)
    ref, _ = nnls(A, b)
    got = nnls_gram(A.T @ A, A.T @ b)
    assert np.all(got >= 0)
    # A is well conditioned (cond ~2.2, so ~5 for the Gram matrix) and the NNLS optimum unique: any
    # correct solver (scipy's version or ours) lands on it to a few eps of the solution's peak
    # (measured 1e-15 of it); 1e-8 of it leaves room for scipy's stopping rule, and a wrong active
    # set moves a coefficient by > 1e-2
    assert_close_to_peak(got, ref, 1e-8, what="nnls_gram vs scipy nnls:")


def _relay_cell_average_oracle(u: np.ndarray, n: int, lo: float, hi: float, m: int) -> np.ndarray:
    """Python loop over every sub-relay of every cell: up once u >= alpha, down once u <= beta."""
    h = (hi - lo) / n
    off = (np.arange(m) + 0.5) / m
    out = []
    for i in range(n):
        for j in range(i + 1):
            col = np.zeros(u.size)
            count = 0
            for p in range(m):
                for q in range(m):
                    a, b = lo + (i + off[p]) * h, lo + (j + off[q]) * h
                    if a < b:
                        continue
                    state, count = -1.0, count + 1
                    for k, x in enumerate(u):
                        if x >= a:
                            state = 1.0
                        elif x <= b:
                            state = -1.0
                        col[k] += state
            out.append(col / count)
    return np.stack(out, axis=1)


def test_fallback_basis_matches_relay_loop() -> None:
    rng = np.random.default_rng(5)
    u = np.cumsum(rng.standard_normal(120))
    lo, hi = u.min() - 1e-9, u.max() + 1e-9
    got = fallback_relay_basis(u, 4, lo, hi, m=3)
    ref = _relay_cell_average_oracle(u, 4, lo, hi, 3)
    # columns are averages of +-1 relay states: scale 1, rounding of the averaging (measured 4e-16);
    # a relay in the wrong state moves its column by 2/9
    assert_close_to_peak(got, ref, 1e-12, scale=1.0, what="fallback basis:")


def test_basis_is_a_cell_average() -> None:
    """Every column lies in [-1, 1]; a cell the input never enters keeps its initial value."""
    t = np.arange(2000) / 100.0
    u = 0.5 * np.sin(2 * np.pi * 0.3 * t)
    A = relay_matrix(u, 8, -1.0, 1.0)
    assert A.shape == (2000, 36)
    assert A.min() >= -1 - 1e-12 and A.max() <= 1 + 1e-12
    ii, jj = np.tril_indices(8)
    top = (ii == 7) & (jj == 7)  # alpha, beta in [0.75, 1]: never switched by |u| <= 0.5
    # a cell never switched keeps -1 (scale 1; measured exact)
    assert_close_to_peak(A[:, top], np.full(A[:, top].shape, -1.0), 1e-12, scale=1.0, what="untouched cell:")
    # intermediate values occur: the output is not quantised to +-1 per cell
    inside = (np.abs(A) < 0.99).mean()
    assert inside > 0.02


def test_smoothness_operator_differences_neighbours() -> None:
    D = smoothness_operator(3)
    assert D.shape[1] == 6
    # differences of neighbours: sums of +-(entries of size 1) cancel to rounding (measured exact)
    assert_close_to_peak(D.sum(axis=1), np.zeros(D.shape[0]), 1e-12, scale=np.abs(D).max(), what="row sums:")
    assert_close_to_peak(D @ np.ones(6), np.zeros(D.shape[0]), 1e-12, scale=np.abs(D).max(), what="D 1:")
