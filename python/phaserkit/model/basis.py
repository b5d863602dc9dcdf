"""Relay basis and the penalised non-negative least-squares solver behind `phaserkit.model`.

The Preisach output is linear in the density, so a density on an n x n grid is fitted by NNLS on
the matrix of cell outputs (one column per cell of the lower triangle). The cell outputs come from
the native operator: `phaserkit.preisach.relay_basis` (or the binding `_native.relay_basis`
behind it) when it exists; otherwise `fallback_relay_basis` runs one native
`Preisach.from_relays` per cell with a small lattice of sub-relays, which approximates the cell
average (quantised to 1/m^2 of a cell, m sub-relays per side).

The fit reads the basis through `basis_rows` (the rows its least squares uses, of the basis
filtered along time, computed in one native pass without the `T x cells` matrix) and solves the
NNLS natively (`nnls_gram`: the active set's Cholesky factor updated, not refactorised). The
dense path (today's until issue 19: the whole basis held and filtered in numpy, the NNLS
refactorising its passive set at every step) stays behind the private switch
`_reference_path()`, for the tests and benches/bench_fit.py that compare the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import contextlib
from collections.abc import Iterator

import numpy as np

__all__ = [
    "relay_matrix",
    "basis_rows",
    "uses_streamed_basis",
    "fallback_relay_basis",
    "uses_native_basis",
    "smoothness_operator",
    "LinearSolution",
    "Gram",
    "nnls_gram",
    "LAMBDAS",
    "gram_blocks",
    "solve",
    "blas_single_thread",
]


def _native_relay_basis() -> Any:
    """The native cell basis: the public wrapper if it exists, else the binding itself."""
    try:
        from .. import preisach as _p

        f = getattr(_p, "relay_basis", None)
        if f is not None:
            return f
    except ImportError:  # pragma: no cover - the package always ships preisach.py
        pass
    from .. import _native

    return getattr(_native, "relay_basis", None)


def fallback_relay_basis(u: np.ndarray, n: int, u_min: float, u_max: float, m: int = 4) -> np.ndarray:
    """Cell-averaged relay outputs from one native relay Preisach per cell (sub-relay lattice)."""
    from .. import _native

    h = (u_max - u_min) / n
    off = (np.arange(m) + 0.5) / m  # sub-relay positions inside a cell, in cell units
    cols = []
    for i in range(n):
        for j in range(i + 1):
            ga, gb = np.meshgrid(u_min + (i + off) * h, u_min + (j + off) * h, indexing="ij")
            keep = ga >= gb  # diagonal cells are triangles
            a, b = ga[keep], gb[keep]
            w = np.full(a.shape[0], 1.0 / a.shape[0])
            op = _native.Preisach.from_relays(  # type: ignore[attr-defined]
                np.ascontiguousarray(a), np.ascontiguousarray(b), w
            )
            cols.append(np.asarray(op.process(u)))
    return np.stack(cols, axis=1)


def relay_matrix(u: np.ndarray, n: int, u_min: float, u_max: float) -> np.ndarray:
    """T x n(n+1)/2 matrix of cell outputs in [-1, 1] (native when available)."""
    native = _native_relay_basis()
    u = np.ascontiguousarray(u, dtype=np.float64)
    if native is not None:
        return np.ascontiguousarray(native(u, n, u_min, u_max))
    return fallback_relay_basis(u, n, u_min, u_max)


#: The dense reference path instead of the streamed one (see `_reference_path`).
_REFERENCE = False


@contextlib.contextmanager
def _reference_path() -> Iterator[None]:
    """Run `model.fit` on the dense reference path inside the block: the whole basis held and
    filtered in numpy, and the NNLS that refactorises its passive set at every step (the path
    before issue 19, kept to check and time the streamed one against)."""
    global _REFERENCE
    keep, _REFERENCE = _REFERENCE, True
    try:
        yield
    finally:
        _REFERENCE = keep


def uses_streamed_basis() -> bool:
    """True when the fit reads the basis through `basis_rows` (native, not the reference path)."""
    from .. import _native

    return not _REFERENCE and hasattr(_native, "relay_basis_rows") and uses_native_basis()


def basis_rows(
    u: np.ndarray, n: int, u_min: float, u_max: float, rows: np.ndarray, sos: Optional[np.ndarray] = None
) -> np.ndarray:
    """Rows `rows` of ``apply_sos(sos, relay_matrix(u, n, u_min, u_max))``, without the matrix.

    One native pass along `u` filters every cell's output by the cascade `sos` (scipy's rows;
    each section started in the steady state of its first input, as `apply_sos` starts the
    cascade) and keeps the rows asked for, so memory is ``len(rows) x cells``, not
    ``T x cells``. `rows` may repeat and come in any order.
    """
    from .. import _native

    rows = np.asarray(rows, dtype=np.int64)
    uniq, inv = np.unique(rows, return_inverse=True)
    cascade = None if sos is None or len(sos) == 0 else np.ascontiguousarray(sos, dtype=np.float64)
    out = _native.relay_basis_rows(np.ascontiguousarray(u, dtype=np.float64), n, u_min, u_max, uniq, cascade)
    return out if uniq.size == rows.size and np.array_equal(uniq, rows) else out[inv.reshape(-1)]


def uses_native_basis() -> bool:
    """True when `phaserkit.preisach.relay_basis` (the native cell basis) is available."""
    return _native_relay_basis() is not None


def smoothness_operator(n: int) -> np.ndarray:
    """First differences between neighbouring cells of the lower-triangular grid."""
    idx = -np.ones((n, n), dtype=int)
    ii, jj = np.tril_indices(n)
    idx[ii, jj] = np.arange(ii.size)
    rows = []
    for i, j in zip(ii, jj):
        for di, dj in ((1, 0), (0, 1)):
            a, b = i + di, j + dj
            if a < n and b <= a:
                r = np.zeros(ii.size)
                r[idx[i, j]] = 1.0
                r[idx[a, b]] = -1.0
                rows.append(r)
    return np.array(rows) if rows else np.zeros((0, ii.size))


@dataclass(frozen=True)
class LinearSolution:
    """Result of `solve`: non-negative weights `w`, free coefficients `c`, chosen penalty."""

    w: np.ndarray
    c: np.ndarray
    lam: float


class Gram:
    """Normal equations of one row set: A'A, A'F, F'F, A'y, F'y, y'y."""

    def __init__(self, A: np.ndarray, F: np.ndarray, y: np.ndarray, AA: Optional[np.ndarray] = None) -> None:
        self.AA = A.T @ A if AA is None else AA
        self.AF = A.T @ F
        self.FF = F.T @ F
        self.Ay = A.T @ y
        self.Fy = F.T @ y
        self.yy = float(y @ y)
        self.n = y.shape[0]

    def __add__(self, other: "Gram") -> "Gram":
        g = object.__new__(Gram)
        for k in ("AA", "AF", "FF", "Ay", "Fy", "yy", "n"):
            setattr(g, k, getattr(self, k) + getattr(other, k))
        return g


def _step_back(x: np.ndarray, s: np.ndarray, idx: np.ndarray, passive: np.ndarray) -> np.ndarray:
    """Lawson-Hanson's backtracking step: from `x` towards the unconstrained solution `s` of the
    passive set `idx` as far as every weight stays >= 0; the weights that reach zero leave the
    passive set (`passive` is updated in place)."""
    neg = idx[s[idx] <= 0]
    alpha = float(np.min(x[neg] / np.maximum(x[neg] - s[neg], 1e-300)))
    x = x + alpha * (s - x)
    passive &= x > 1e-15 * max(float(x.max()), 1e-300)
    x[~passive] = 0.0
    return x


def nnls_gram(H: np.ndarray, b: np.ndarray, maxiter: int = 0, x0: Optional[np.ndarray] = None) -> np.ndarray:
    """min x'Hx - 2b'x subject to x >= 0, H symmetric positive definite (active set on the Gram).

    The native solver (`phaserkit._native.nnls_gram`: Lawson-Hanson on the Gram, the passive
    set's Cholesky factor updated as indices enter and leave); the same steps as
    `_nnls_gram_reference`, which runs instead on the reference path or when a passive set is
    not numerically positive definite (it then solves that set by least squares). `x0`: a warm
    start (the support of a nearby problem's solution, e.g. the previous penalty's).
    """
    from .. import _native

    native = getattr(_native, "nnls_gram", None)
    if native is not None and not _REFERENCE:
        x = native(
            np.ascontiguousarray(H, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64),
            None if x0 is None else np.ascontiguousarray(x0, dtype=np.float64), maxiter,
        )
        if x is not None:
            return np.asarray(x)
    return _nnls_gram_reference(H, b, maxiter, x0)


def _nnls_gram_reference(H: np.ndarray, b: np.ndarray, maxiter: int = 0, x0: Optional[np.ndarray] = None) -> np.ndarray:
    """`nnls_gram` in numpy, its sub-problems refactorised at every step (the reference).

    The Lawson-Hanson iteration written on the normal equations (Bro and de Jong's form), so a
    T x p problem costs p x p work per step once the Gram matrix is formed. `x0`: a warm start
    (the support of a nearby problem's solution, e.g. the previous penalty's): the iteration
    starts from that passive set, made feasible, instead of from zero; the optimum is the same
    (the problem is strictly convex), reached in far fewer steps.
    """
    from scipy.linalg import cho_factor, cho_solve

    def sub_solve(idx: np.ndarray) -> np.ndarray:
        # Cholesky (LAPACK potrf) rather than numpy.linalg.solve: small systems, and the
        # threaded getrf of some BLAS builds is 50x slower on a busy machine
        Hs = H[np.ix_(idx, idx)]
        try:
            return np.asarray(cho_solve(cho_factor(Hs, check_finite=False), b[idx], check_finite=False))
        except np.linalg.LinAlgError:
            return np.asarray(np.linalg.lstsq(Hs, b[idx], rcond=None)[0])

    p = b.shape[0]
    x = np.zeros(p)
    passive = np.zeros(p, dtype=bool)
    tol = 1e-12 * max(float(np.abs(b).max()), 1e-300) * max(p, 1)
    grad = b.copy()
    maxiter = maxiter or 3 * p + 30
    if x0 is not None and np.any(x0 > 0):
        passive = np.asarray(x0 > 0).copy()
        x = np.where(passive, x0, 0.0)
        # make the start feasible: solve on the passive set, step back towards x0 while any
        # weight would go negative, dropping those (as the inner loop below does)
        while passive.any():
            idx = np.flatnonzero(passive)
            s = np.zeros(p)
            s[idx] = sub_solve(idx)
            if s[idx].min() > 0:
                x = s
                break
            x = _step_back(x, s, idx, passive)
        grad = b - H @ x
    for _ in range(maxiter):
        free = ~passive & (grad > tol)
        if not free.any():
            break
        j = int(np.argmax(np.where(free, grad, -np.inf)))
        passive[j] = True
        while True:
            idx = np.flatnonzero(passive)
            s = np.zeros(p)
            s[idx] = sub_solve(idx)
            if s[idx].min() > 0:
                break
            x = _step_back(x, s, idx, passive)
            if not passive.any():
                s = np.zeros(p)
                break
        x = s
        grad = b - H @ x
    return np.maximum(x, 0.0)


def _solve_gram(g: Gram, DD: np.ndarray, lam: float, warm: Optional[np.ndarray] = None) -> LinearSolution:
    p, q = g.AA.shape[0], g.FF.shape[0]
    ridge_f = 1e-12 * (np.trace(g.FF) / max(q, 1) + 1e-300)
    FFi = np.linalg.inv(g.FF + ridge_f * np.eye(q)) if q else np.zeros((0, 0))
    # eliminate the free columns exactly: residual projected off span(F)
    G = g.AA - g.AF @ FFi @ g.AF.T
    b = g.Ay - g.AF @ FFi @ g.Fy
    scale = np.trace(G) / max(p, 1) + 1e-300
    H = G + lam * scale * DD + 1e-9 * scale * np.eye(p)
    w = nnls_gram(0.5 * (H + H.T), b, x0=warm)
    c = FFi @ (g.Fy - g.AF.T @ w) if q else np.zeros(0)
    return LinearSolution(w=w, c=c, lam=lam)


def _sse(g: Gram, s: LinearSolution) -> float:
    w, c = s.w, s.c
    v = (
        g.yy
        - 2 * (w @ g.Ay + c @ g.Fy)
        + w @ g.AA @ w
        + 2 * w @ g.AF @ c
        + c @ g.FF @ c
    )
    return max(float(v), 0.0)


LAMBDAS = (1e-7, 1e-5, 1e-3, 1e-2, 1e-1, 1.0)


def gram_blocks(A: np.ndarray, n_fit: int, val_frac: float = 0.25, *, n_train: Optional[int] = None) -> tuple[np.ndarray, np.ndarray]:
    """A'A over the inner train rows and over the selection rows (see `solve`)."""
    n_tr = int(round(n_fit * (1 - val_frac))) if n_train is None else n_train
    return A[:n_tr].T @ A[:n_tr], A[n_tr:n_fit].T @ A[n_tr:n_fit]


def solve(
    A: np.ndarray,
    F: np.ndarray,
    y: np.ndarray,
    n_fit: int,
    D: np.ndarray,
    *,
    lam: Optional[float] = None,
    val_frac: float = 0.25,
    AA: Optional[tuple[np.ndarray, np.ndarray]] = None,
    n_train: Optional[int] = None,
    train_solution: bool = False,
    warm: Optional[np.ndarray] = None,
) -> Any:
    """Fit ``y ~ A w + F c`` (w >= 0) on rows ``[0, n_fit)``; penalty chosen on the tail of that part.

    The tail (the selection part) is the last `val_frac` of the rows, or the rows from `n_train`
    on. Returns the solution refitted on all of ``[0, n_fit)`` and the selection RMSE of the
    chosen penalty fitted on the train rows (the score used to compare candidate models without
    touching the held-out part); with ``train_solution=True`` also that train-only solution.
    `AA` optionally gives the two A'A blocks (train, selection) already computed; `warm` a
    density to start the NNLS from (same answer, fewer steps).
    """
    n_tr = int(round(n_fit * (1 - val_frac))) if n_train is None else n_train
    aa_tr, aa_va = AA if AA is not None else (None, None)
    g_tr = Gram(A[:n_tr], F[:n_tr], y[:n_tr], aa_tr)
    g_va = Gram(A[n_tr:n_fit], F[n_tr:n_fit], y[n_tr:n_fit], aa_va)
    DD = D.T @ D
    best: tuple[float, float, Optional[LinearSolution]] = (np.inf, LAMBDAS[0], None)
    prev = warm
    for lm in (LAMBDAS if lam is None else (lam,)):
        s = _solve_gram(g_tr, DD, lm, prev)
        prev = s.w
        e = _sse(g_va, s)
        if e < best[0] or best[2] is None:
            best = (e, lm, s)
    assert best[2] is not None
    s = _solve_gram(g_tr + g_va, DD, best[1], best[2].w)
    score = float(np.sqrt(best[0] / max(g_va.n, 1)))
    return (s, score, best[2]) if train_solution else (s, score)


def blas_single_thread() -> Any:
    """Context manager: run the BLAS single-threaded inside `model.fit`, restore it afterwards.

    The fit does thousands of small products (p ~ 100-300); a threaded OpenBLAS spends more time
    waking and spinning its threads than computing (measured 10-50x slower on a loaded 2-core
    machine). `threadpoolctl` finds whichever BLAS numpy and scipy loaded.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")
