"""Model structure of `phaserkit.model`: the base Preisach model and the effects added to it.

The fitted model is, from input u to output y::

    v = delay_d( LP_tau(u) )                      rate_dependence (LP_tau), dead_time (d)
    h = s * Gamma_W[v] + r * v + offset           base: density W >= 0 (NNLS), reversible r, sign s
    y = M_1 ... M_m [h] + sum_k c_k (LP_tk(u) - u) resonance (modes M_i, unit DC gain), creep bank
        + sum_j a_j ((t - t_c) / T)^j             drift

The sign s sets the loops' orientation: s = +1 gives loops that run counterclockwise in the
(u, y) plane (the hysteretic part lags the input), s = -1 clockwise ones (it leads); the fit
tries both (:func:`choose_sign`).

Every linear coefficient (W, r, offset, creep c_k, drift a_j) is refitted jointly by one penalised
NNLS each time the structure changes; the nonlinear parameters of an effect (tau, d, f, zeta) are
found by a one-dimensional search scored on the selection part (the tail of the fit part), so
the held-out part's output is never seen by any fit: only rows of the fit part enter the least
squares (the grid spans the whole input, the known excitation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Optional

import numpy as np

from . import basis as _basis
from .basis import LinearSolution, basis_rows, gram_blocks, relay_matrix, smoothness_operator, solve

__all__ = [
    "Spec", "Evaluation", "Engine", "choose_sign", "either_sign", "train_end", "lowpass1", "resonance_sos", "apply_sos", "free_response", "shift_rows",
]


@dataclass(frozen=True)
class Spec:
    """Structure of a model: which effects and their nonlinear parameters."""

    rate_tau_s: Optional[float] = None
    delay: int = 0
    creep_taus_s: tuple[float, ...] = ()
    drift_degree: int = 0
    modes: tuple[tuple[float, float], ...] = ()  # resonances (f_hz, zeta), in cascade
    saturation: Optional[tuple[float, float]] = None  # output limits (lo, hi) of a smooth clip
    # a structure-agnostic filter after the hysteresis (second-order sections, scipy's rows),
    # fitted jointly with it: no named effect (see phaserkit.model.fitting)
    post: tuple[tuple[float, ...], ...] = ()

    def effects(self) -> tuple[str, ...]:
        out = []
        if self.creep_taus_s:
            out.append("creep")
        if self.drift_degree:
            out.append("drift")
        if self.rate_tau_s is not None:
            out.append("rate_dependence")
        if self.delay:
            out.append("dead_time")
        out += ["resonance"] * len(self.modes)
        if self.saturation is not None:
            out.append("saturation")
        return tuple(out)


#: How many structures' A'A blocks an engine keeps (least recently used dropped).
GRAM_CACHE = 8

#: Relative drop of the selection error the other loop orientation must bring to be chosen.
SIGN_MARGIN = 0.05


def train_end(n_fit: int) -> int:
    """End of the train part: the first 75 % of the fit part (the rest is the selection part)."""
    return int(round(0.75 * n_fit))


def lowpass1(x: np.ndarray, tau_s: float, fs: float) -> np.ndarray:
    """First-order lag (exact for a held input), starting at rest on x[0]; works along axis 0."""
    from .lfilter import lfilter

    a = math.exp(-1.0 / (tau_s * fs))
    x = np.asarray(x, dtype=float)
    # each column is a row of the native filter (the same steps as scipy's lfilter along axis 0)
    rows = x.reshape(x.shape[0], -1).T
    y = lfilter([1.0 - a], [1.0, -a], rows, zi=a * rows[:, :1])
    return np.ascontiguousarray(y.T).reshape(x.shape)


def resonance_sos(f_hz: float, zeta: float, fs: float) -> np.ndarray:
    """Unit-DC-gain lightly damped mode w^2 / (s^2 + 2 zeta w s + w^2), bilinear, prewarped at f."""
    f_hz = min(f_hz, 0.45 * fs)
    w = 2 * math.pi * f_hz
    p = w * (-zeta + 1j * math.sqrt(max(1 - zeta * zeta, 0.0)))
    # prewarp so the discrete mode rings at f exactly
    wp = 2 * fs * math.tan(w / (2 * fs))
    scale = wp / w
    sos = _mode_sos(np.asarray([p * scale, np.conj(p) * scale]), (wp) ** 2, fs)
    dc = np.prod([np.sum(s[:3]) / np.sum(s[3:]) for s in sos])
    sos[0, :3] /= dc
    return np.asarray(sos)


def _mode_sos(poles: np.ndarray, k: float, fs: float) -> np.ndarray:
    """``zpk2sos(*bilinear_zpk([], poles, k, fs))`` for a pair of complex conjugate analog
    poles, with scipy's operations in scipy's order (tests/model/test_scipy_free.py checks the
    equality), so that a resonance's design imports no scipy.signal: the bilinear map
    ``(2 fs + p) / (2 fs - p)``, the two zeros at -1, the gain ``k Re(1 / prod(2 fs - p))``;
    one section, its pole the mean of the upper one and the lower one's conjugate, numerator
    and denominator by convolution. Other poles (real ones: zeta >= 1) go to scipy."""
    fs2 = 2.0 * fs
    p_z = (fs2 + poles) / (fs2 - poles)
    if poles.shape != (2,) or not (np.iscomplexobj(p_z) and np.all(p_z.imag != 0.0)):
        from scipy.signal import bilinear_zpk, zpk2sos

        return np.asarray(zpk2sos(*bilinear_zpk([], poles, k, fs)))
    k_z = k * np.real(np.prod(fs2 - np.asarray([])) / np.prod(fs2 - poles))
    # scipy's _cplxreal: the pair sorted by real part then |imag|, each conjugate pair averaged
    z_sorted = p_z[np.lexsort((abs(p_z.imag), p_z.real))]
    zp, zn = z_sorted[z_sorted.imag > 0], z_sorted[z_sorted.imag < 0]
    if zp.size != 1 or zn.size != 1 or abs(zp - zn.conj())[0] > 100 * np.finfo(float).eps * abs(zn)[0]:
        from scipy.signal import bilinear_zpk, zpk2sos

        return np.asarray(zpk2sos(*bilinear_zpk([], poles, k, fs)))
    p1 = ((zp + zn.conj()) / 2)[0]
    # numerator: zeros (-1, -1); denominator: poles (p1, conj p1), as zpk2tf builds them
    b = np.ones(1)
    for zero in (np.float64(-1.0), np.float64(-1.0)):
        b = np.convolve(b, np.stack((np.float64(1.0), -zero)), mode="full")
    b = np.multiply(np.ones(1), b)
    roots = np.asarray([p1, p1.conj()])
    a = np.ones((1,), dtype=roots.dtype)
    one = np.ones_like(roots[0])
    for zero in roots:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    a = np.asarray(np.real(a), copy=True)
    sos = np.zeros((1, 6))
    sos[0, 0:3] = b
    sos[0, 3:6] = a
    sos[0][:3] *= np.asarray(k_z).real
    return sos


def apply_sos(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """`x` (samples along axis 0, any columns) through `sos`, started in the steady state of x[0]
    (the record starts from rest, so no start-up transient enters the fit).

    scipy.signal's sosfilt and sosfilt_zi, bit for bit, natively for 1-D and 2-D `x`
    (:mod:`.lfilter`): the fit's process needs no import of scipy.signal for them."""
    from .lfilter import sosfilt, sosfilt_zi

    zi = sosfilt_zi(sos)
    x0 = np.asarray(x[0], dtype=float)
    if x.ndim == 1:
        return sosfilt(sos, x, zi * x0)
    if x.ndim == 2:
        # filter each column as a contiguous row: the engine keeps its bases column-major, so
        # x.T is a contiguous view, and the result comes back column-major too
        xt = np.asfortranarray(x).T
        return sosfilt(sos, xt, zi[:, None, :] * x0[None, :, None]).T
    from scipy.signal import sosfilt as scipy_sosfilt

    zi = zi.reshape(zi.shape + (1,) * x0.ndim) * x0[None, None, ...]
    y, _ = scipy_sosfilt(sos, x, axis=0, zi=zi)
    return np.asarray(y)


def sos_poles(sos: np.ndarray) -> np.ndarray:
    """The poles of `sos`, two slots per section, as ``scipy.signal.sos2zpk`` returns them (each
    denominator stripped of leading zeros, made monic, its roots by ``numpy.roots``; a slot a
    section leaves empty holds a pole at zero) -- without importing scipy.signal."""
    sos = np.asarray(sos, dtype=float)
    out = np.zeros(2 * sos.shape[0], dtype=complex)
    for s, row in enumerate(sos):
        den = row[3:]
        nz = np.flatnonzero(den != 0.0)
        if nz.size == 0:
            raise ValueError(f"sos[{s}]: the denominator must have a nonzero coefficient")
        den = den[nz[0]:]
        den = den / den[0]
        if den.size >= 2:
            p = np.roots(den)
            out[2 * s : 2 * s + p.size] = p
    return out


#: Powers below this exponent numpy's complex power forms by repeated multiplication; from it
#: on it is libm's cpow, which is exp(k log p) (see `pole_powers`).
_POWER_BY_MULTIPLICATION = 100


def pole_powers(p: complex, n: int) -> np.ndarray:
    """``numpy.power(p, arange(n))`` bit for bit, about 4x faster.

    numpy forms a complex power with a small integer exponent by repeated multiplication and any
    other by the C library's cpow, which is exp(k log p); the exponentials of ``k * log(p)`` are
    the same numbers without a cpow call per sample (tests/model/test_fit_speed.py checks the
    equality on this platform's numpy)."""
    k = np.arange(n)
    m = min(n, _POWER_BY_MULTIPLICATION)
    if p == 0 or n <= m:
        return np.power(complex(p), k)
    out = np.empty(n, dtype=complex)
    out[:m] = np.power(complex(p), k[:m])
    np.exp(k[m:] * np.log(np.complex128(p)), out=out[m:])
    return out


def free_response(sos: np.ndarray, n: int) -> list[np.ndarray]:
    """Columns p^k (real and imaginary parts) for the distinct poles p of `sos`, k = 0..n-1."""
    out: list[np.ndarray] = []
    for p in sos_poles(sos):
        if abs(p) >= 1.0 or p.imag < 0:
            continue  # one column pair per conjugate pair; an undecaying pole is the offset's
        z = pole_powers(complex(p), n)
        out.append(z.real.copy())
        if p.imag > 0:
            out.append(z.imag.copy())
    return out


def shift_rows(x: np.ndarray, d: int) -> np.ndarray:
    """x delayed by d samples, the first rows held at x[0] (the record started from rest)."""
    if d <= 0:
        return x
    out = np.empty_like(x)
    out[d:] = x[:-d]
    out[:d] = x[0]
    return out


@dataclass(frozen=True)
class Evaluation:
    """One fitted model structure: prediction on the whole record and its inner score."""

    spec: Spec
    y_hat: np.ndarray
    inner_rmse: float
    solution: LinearSolution
    sign: float
    u_min: float
    u_max: float
    columns: tuple[str, ...]
    train_solution: Optional[LinearSolution] = None


class Engine:
    """Holds the record and caches relay bases; evaluates model structures.

    The hysteretic columns of a structure are ``post(shift_d(modes(B_tau)))``, B_tau the relay
    basis of the pre-filtered input. The least squares reads them only on `rows`, and the
    prediction only needs them times the density, so the engine never holds them whole: the
    rows come from one native pass that filters while it goes (`basis_rows`; a delay and
    filters started in the steady state of the first sample commute, so the delay picks rows
    ``r - d``), and the prediction is the density's own operator filtered as one column. The
    dense path (the whole basis held and filtered in numpy) stays for the reference
    (`basis._reference_path`).
    """

    def __init__(self, u: np.ndarray, y: np.ndarray, fs: float, n_fit: int, n_grid: int) -> None:
        self.u, self.y, self.fs, self.n_fit, self.n_grid = u, y, fs, n_fit, n_grid
        self.T = u.shape[0]
        self.t = np.arange(self.T) / fs
        self.D = smoothness_operator(n_grid)
        self._basis: dict[Optional[float], tuple[np.ndarray, np.ndarray, float, float]] = {}
        self.sign: Optional[float] = None
        self.lam: Optional[float] = None
        self._gram: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._warm: dict[float, np.ndarray] = {}
        self._moded: Optional[tuple[tuple[Any, ...], tuple[np.ndarray, np.ndarray]]] = None
        # rows of the fit part that enter the least squares: all of them up to ~5000, else every
        # k-th (columns are always computed at the full rate, so the dynamics are not aliased;
        # fewer equations only cost a little noise averaging and make every fit k times cheaper)
        self.row_step = max(1, int(math.ceil(n_fit / 5000)))
        self.rows = np.arange(0, n_fit, self.row_step)
        # the train part [0, n_train) fits, the selection part [n_train, n_fit) scores
        self.n_train = train_end(n_fit)
        self.n_train_rows = int(np.searchsorted(self.rows, self.n_train))
        self.streamed = _basis.uses_streamed_basis()
        self._pre: dict[Optional[float], tuple[np.ndarray, float, float]] = {}
        self._rows_cache: dict[tuple[Any, ...], np.ndarray] = {}

    def pre_input(self, tau: Optional[float]) -> np.ndarray:
        return self.u if tau is None else lowpass1(self.u, tau, self.fs)

    def pre_range(self, tau: Optional[float]) -> tuple[np.ndarray, float, float]:
        """The pre-filtered input and the grid's range on it (cached per tau)."""
        key = None if tau is None else float(tau)
        if key not in self._pre:
            while len(self._pre) > 3:
                self._pre.pop(next(k for k in self._pre if k is not None))
            v = self.pre_input(tau)
            # the grid spans the whole input: the input is the known excitation (not a
            # measurement), and cells the held-out part alone reaches take their weights from
            # the smoothness penalty, never from held-out outputs
            lo, hi = float(v.min()), float(v.max())
            pad = 1e-9 * max(hi - lo, 1e-300)
            self._pre[key] = (v, lo - pad, hi + pad)
        return self._pre[key]

    def _cascade(self, spec: Spec) -> Optional[np.ndarray]:
        """The filters on the hysteretic columns, modes first, as one cascade (None: none)."""
        parts = [resonance_sos(f, z, self.fs) for f, z in spec.modes]
        if spec.post:
            parts.append(np.asarray(spec.post, dtype=float))
        return np.concatenate(parts) if parts else None

    def fit_rows(self, spec: Spec) -> np.ndarray:
        """The hysteretic columns of `spec` on the engine's rows (streamed; a few kept)."""
        key = (spec.rate_tau_s, spec.delay, spec.modes, spec.post)
        if key not in self._rows_cache:
            while len(self._rows_cache) > 2:
                self._rows_cache.pop(next(iter(self._rows_cache)))
            v, lo, hi = self.pre_range(spec.rate_tau_s)
            self._rows_cache[key] = basis_rows(
                v, self.n_grid, lo, hi, np.maximum(self.rows - spec.delay, 0), self._cascade(spec)
            )
        return self._rows_cache[key]

    def hysteretic(self, spec: Spec, w: np.ndarray) -> np.ndarray:
        """The hysteretic columns of `spec` times the density `w`, over the whole record."""
        if not self.streamed:
            return np.asarray(self.design(spec)[0] @ w)
        from ..preisach import Preisach

        v, lo, hi = self.pre_range(spec.rate_tau_s)
        W = np.zeros((self.n_grid, self.n_grid))
        W[np.tril_indices(self.n_grid)] = w
        # the basis times w is the operator of the density w (same cells, same memory rules)
        h = np.asarray(Preisach.from_density(W, lo, hi).process(v))
        if spec.modes:
            h = apply_sos(np.concatenate([resonance_sos(f, z, self.fs) for f, z in spec.modes]), h)
        h = shift_rows(h, spec.delay)
        if spec.post:
            h = apply_sos(np.asarray(spec.post, dtype=float), h)
        return h

    def basis(self, tau: Optional[float]) -> tuple[np.ndarray, np.ndarray, float, float]:
        key = None if tau is None else float(tau)
        if key not in self._basis:
            # bounded cache (a basis is T x n(n+1)/2 floats): a search visits each tau once, so
            # keep the base one and the few most recent
            while len(self._basis) > 3:
                self._basis.pop(next(k for k in self._basis if k is not None))
            v, lo, hi = self.pre_range(tau)
            # column-major: every filter of the structure runs along a column (see apply_sos)
            A = np.asfortranarray(relay_matrix(v, self.n_grid, lo, hi))
            self._basis[key] = (A, v, lo, hi)
        return self._basis[key]

    def design(self, spec: Spec) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], float, float]:
        """The dense design (hysteretic columns A over the whole record, free columns F)."""
        A, v, lo, hi = self.basis(spec.rate_tau_s)
        if spec.modes:
            key = (spec.rate_tau_s, spec.modes)
            if self._moded is not None and self._moded[0] == key:
                A, v = self._moded[1]
            else:
                sos = np.concatenate([resonance_sos(f, z, self.fs) for f, z in spec.modes])
                A, v = apply_sos(sos, A), apply_sos(sos, v)
                # the searches that follow (a delay, a filter after the modes) keep the modes:
                # filter once. A delay commutes with the modes (both start from rest on x[0])
                self._moded = (key, (A, v))
        A = shift_rows(A, spec.delay)
        if spec.post:
            A = apply_sos(np.asarray(spec.post, dtype=float), A)
        F, names = self._free(spec, v)
        return A, F, names, lo, hi

    def free_columns(self, spec: Spec) -> tuple[np.ndarray, tuple[str, ...], float, float]:
        """The free columns F of `spec` and their names, with the grid's range."""
        v, lo, hi = self.pre_range(spec.rate_tau_s)
        if spec.modes:
            v = apply_sos(np.concatenate([resonance_sos(f, z, self.fs) for f, z in spec.modes]), v)
        F, names = self._free(spec, v)
        return F, names, lo, hi

    def _free(self, spec: Spec, v: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """The free columns, `v` the pre-filtered input after the modes."""
        v = shift_rows(v, spec.delay)
        hyst_free = [v]
        if spec.post:
            hyst_free = [apply_sos(np.asarray(spec.post, dtype=float), v)]
        cols = [np.ones(self.T)] + hyst_free
        names = ["offset", "reversible"]
        if spec.creep_taus_s:
            u = self.u
            for tau in spec.creep_taus_s:
                cols.append(lowpass1(u, tau, self.fs) - u)
                names.append(f"creep_{tau:.4g}s")
        if spec.drift_degree:
            tc = 0.5 * self.t[self.n_fit - 1]
            x = (self.t - tc) / max(self.t[self.n_fit - 1], 1e-300)
            for j in range(1, spec.drift_degree + 1):
                cols.append(x**j)
                names.append(f"drift_t^{j}")
        if spec.post:
            # the filter's free response, last (the other columns are those of the structure
            # without the filter, in order): a record that did not start in the filter's steady
            # state (a sensor switched on with the record) leaves it, and it decays
            start = free_response(np.asarray(spec.post, dtype=float), self.T)
            cols += start
            names += [f"post_start_{k}" for k in range(len(start))]
        return np.stack(cols, axis=1), tuple(names)

    def evaluate(self, spec: Spec, *, lam: Any = None) -> Evaluation:
        """Fit all linear coefficients of `spec`; `lam` None: the engine's penalty ("search": pick)."""
        if self.streamed:
            F, names, lo, hi = self.free_columns(spec)
        else:
            A, F, names, lo, hi = self.design(spec)
        y = self.y
        if spec.saturation is not None:
            # fit through the inverse of the smooth clip: the model is linear before it
            y = _unclip(y, *spec.saturation)
        if self.sign is None:
            self.sign = self.covariance_sign()
        s = self.sign
        # A'A depends only on the pre-/post-hysteresis structure: creep, drift and saturation
        # fits reuse it (the sign does not change A'A)
        key = (spec.rate_tau_s, spec.delay, spec.modes, spec.post)
        rows = self.rows
        Ar = self.fit_rows(spec) if self.streamed else A[rows]
        if key in self._gram:
            self._gram[key] = self._gram.pop(key)  # most recently used last
        else:
            # a few structures in use at a time (a block is cells^2 floats: 150 kB at n_grid 16;
            # 64 of them held 19 MB of the piezo fit's peak), the least recently used dropped:
            # one recomputed is the same numbers
            while len(self._gram) >= GRAM_CACHE:
                self._gram.pop(next(iter(self._gram)))
            self._gram[key] = gram_blocks(Ar, rows.size, n_train=self.n_train_rows)
        lam_use = self.lam if lam is None else (None if lam == "search" else lam)
        sol, score, sol_train = solve(
            s * Ar, F[rows], y[rows], rows.size, self.D, lam=lam_use, AA=self._gram[key],
            n_train=self.n_train_rows, train_solution=True, warm=self._warm.get(s),
        )
        if s not in self._warm:
            # the first density found for this sign (the base model's) starts every later NNLS:
            # structures differ little in the density they need
            self._warm[s] = sol.w
        y_hat = s * (self.hysteretic(spec, sol.w) if self.streamed else A @ sol.w) + F @ sol.c
        if spec.saturation is not None:
            y_hat = _clip(y_hat, *spec.saturation)
            n_tr = self.n_train
            score = float(np.sqrt(np.mean((self.y[n_tr : self.n_fit] - y_hat[n_tr : self.n_fit]) ** 2)))
        return Evaluation(spec, y_hat, score, sol, s, lo, hi, names, sol_train)

    def parts(self, ev: Evaluation) -> tuple[np.ndarray, np.ndarray]:
        """(what `ev`'s filter after the hysteresis acts on, the rest of its prediction), both
        computed without that filter: the hysteretic and reversible parts, and the offset, creep
        and drift terms."""
        bare = replace(ev.spec, post=())
        F, names, _, _ = self.free_columns(bare)
        c = ev.solution.c[: len(names)]
        inner = ev.sign * self.hysteretic(bare, ev.solution.w) + F[:, 1] * c[1]
        return inner, F @ c - F[:, 1] * c[1]

    def covariance_sign(self) -> float:
        """The sign of the fit part's input-output covariance (+1 when it is zero)."""
        c = np.cov(self.u[: self.n_fit], self.y[: self.n_fit])[0, 1]
        return 1.0 if c >= 0 else -1.0

    def train_prediction(self, ev: Evaluation) -> np.ndarray:
        """`ev`'s structure with the coefficients fitted on the train part only, over the record.

        Its error on the selection part is out of sample, like `Evaluation.inner_rmse`: what a
        rival model fitted on the same train part is compared with.
        """
        sol = ev.train_solution or ev.solution
        F, _, _, _ = self.free_columns(ev.spec)
        y_hat = ev.sign * self.hysteretic(ev.spec, sol.w) + F @ sol.c
        if ev.spec.saturation is not None:
            y_hat = _clip(y_hat, *ev.spec.saturation)
        return np.asarray(y_hat)


def either_sign(engine: Engine, spec: Spec) -> Evaluation:
    """`spec` fitted with both signs of the hysteretic part (penalty searched); the better on the
    selection part (the engine's sign wins unless the other lowers the error by `SIGN_MARGIN`).
    The engine is left as it was."""
    keep = engine.sign if engine.sign is not None else engine.covariance_sign()
    best: Optional[Evaluation] = None
    for s in (keep, -keep):
        engine.sign = s
        ev = engine.evaluate(spec, lam="search")
        if best is None or ev.inner_rmse < (1.0 - SIGN_MARGIN) * best.inner_rmse:
            best = ev
    engine.sign = keep
    assert best is not None
    return best


def choose_sign(engine: Engine) -> Evaluation:
    """The base model with the loop orientation that predicts the selection part better.

    Both signs of the hysteretic part are fitted (penalty searched for each); the other sign
    than the covariance's must lower the selection error by `SIGN_MARGIN`, as any change of
    structure must pay: a plant with no hysteresis, or a selection part too short to tell, keeps
    the covariance's sign. Sets the engine's sign and penalty.
    """
    first = engine.covariance_sign()
    best: Optional[Evaluation] = None
    for s in (first, -first):
        engine.sign = s
        ev = engine.evaluate(Spec(), lam="search")
        if best is None or ev.inner_rmse < (1.0 - SIGN_MARGIN) * best.inner_rmse:
            best = ev
    assert best is not None
    engine.sign, engine.lam = best.sign, best.solution.lam
    return best


# --- saturation of the sensor / of the output: a smooth clip whose inverse exists inside (lo, hi)


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return c + h * np.tanh((x - c) / h)


def _unclip(y: np.ndarray, lo: float, hi: float) -> np.ndarray:
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    z = np.clip((y - c) / h, -0.999, 0.999)
    return c + h * np.arctanh(z)
