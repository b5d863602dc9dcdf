"""The structure-agnostic stage: generic components for what the residual of the named effects holds.

After the named effects, `fit_generic` models the residual ``r = y - y_model`` with generic
components and makes no physical claim: narrow-band lines the input does not carry
(``spectral_lines``), low-order rational filters from the input or from the model output
(``input_dynamics``, ``output_dynamics``), a static map of the input or of its rate through a
lag, an integrator or an all-pole filter (``static_map_dynamics``, Hammerstein form) and a slow
modulation of the model's gain, ``m(t) (y_model - mean) + d(t)`` with d of the same form as m
(the gain's centre is unknown) (``gain_modulation``).

Each candidate has nonlinear parameters (frequencies, poles, time constants, knots, orders) and
linear coefficients. Both are chosen on the fit part only: the coefficients by least squares on
the train part ``[0, n_train)``, the nonlinear parameters and the variant by the RMSE on the
selection part ``[n_train, n_fit)``. Selection is forward greedy: each round searches every kind
on the current residual, refits each kind's best variant together with the kept components (their
nonlinear parameters fixed) on the train part, and keeps the best one only when it lowers the
selection RMSE by the relative `margin`; among kinds within 0.5 % of the best the one with fewer
parameters wins. One backfit pass then re-searches each kept component with the others in the
model (a component added early may have bent towards a structure added later). At the end the
kept components' coefficients are refitted jointly on ``[0, n_fit)`` with their nonlinear
parameters fixed, and their contributions are computed over the whole record (filters simulated,
lines continued, spline maps clamped to the fit part's range, modulations of low order).
``y[n_fit:]`` is never read.

Cost: about 0.6-1 s of one core per round on 100 000 samples (searches regress on at most
8000 train rows; the filters run at the full rate); a call runs up to ``max_components + 1``
rounds plus the backfit pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Optional

import numpy as np

from .._search import golden_section
from .._validate import as_1d, check_finite, integer, positive, real
from .lfilter import lfilter, lfilter_zi
from .spline import spline_basis

__all__ = ["GENERIC_KINDS", "Component", "GenericFit", "fit_generic"]

GENERIC_KINDS = ("spectral_lines", "input_dynamics", "output_dynamics", "static_map_dynamics", "gain_modulation")

# Rows per least-squares fit: the regressors are simulated at the full rate, the fits use every
# k-th row beyond this many (the coefficients of a few smooth columns need no more).
_MAX_ROWS = 8000
# A variant with more parameters must beat a simpler one of the same kind by this much (relative
# selection RMSE) to be preferred: ties go to the simpler structure.
_PARSIMONY = 0.005
# Peak of a residual periodogram over its local median that counts as a narrow-band line.
_LINE_RATIO = 40.0
# Peak of the input's periodogram over its local median that counts as a line the input carries.
_INPUT_LINE_RATIO = 40.0
# Fewest cycles a line makes in the train part.
_MIN_LINE_CYCLES = 10
# Lines at up to this harmonic of one of the input's own lines belong to the model.
_INPUT_HARMONICS = 10
# An input line this far below the input's strongest one (power) carries nothing worth a model term.
_INPUT_LEVEL = 1e-4
_MAX_ORDER = 4
# Least damping ratio of a filter pole (Q <= 100), and its slowest decay as a fraction of the
# train part's duration (see `_stabilise`).
_MIN_DAMPING = 0.005
_MAX_DECAY_SHARE = 0.25


# --------------------------------------------------------------------------- public results


def _plain(x: Any) -> Any:
    """`x` with NumPy values made plain Python ones (dict keys str, non-finite floats None)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


@dataclass(frozen=True)
class Component:
    """One generic component kept by :func:`fit_generic`.

    Attributes
    ----------
    name : str
        Its kind, one of `GENERIC_KINDS`.
    structure : str
        One plain line saying what it is, e.g. "lines at 50.02 Hz and its 3rd harmonic".
    params : dict
        JSON-safe parameters (plain floats, ints, lists, str); the linear coefficients are those of
        the final joint refit on the fit part.
    selection_rmse_before, selection_rmse_after : float
        RMSE of the residual on the selection part before and after this component was added (its
        coefficients fitted on the train part).
    share_removed : float
        Share of the selection-part mean square it removed, ``1 - after**2 / before**2``.
    """

    name: str
    structure: str
    params: dict[str, Any]
    selection_rmse_before: float
    selection_rmse_after: float
    share_removed: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict of all fields."""
        return _plain(
            {
                "name": self.name,
                "structure": self.structure,
                "params": self.params,
                "selection_rmse_before": self.selection_rmse_before,
                "selection_rmse_after": self.selection_rmse_after,
                "share_removed": self.share_removed,
            }
        )


@dataclass(frozen=True)
class GenericFit:
    """What :func:`fit_generic` returns.

    Attributes
    ----------
    components : tuple of Component
        The kept components, in the order they were added.
    y_hat : ndarray, shape (T,)
        Sum of the components' contributions over the whole record (zeros when none was kept), to
        be added to the named-effects model's prediction.
    selection_rmse_before, selection_rmse_after : float
        Selection-part RMSE of the residual before the stage and after the last kept component
        (coefficients fitted on the train part: an out-of-sample figure; after the final joint
        refit the selection part is in-sample).
    rounds : tuple of dict
        JSON-safe: for every round, every kind tried with its best variant's structure and
        selection RMSE, its variants' RMSEs, and which one was kept (if any).
    contributions : tuple of ndarray
        Each component's contribution over the whole record (they sum to `y_hat`).
    """

    components: tuple[Component, ...]
    y_hat: np.ndarray
    selection_rmse_before: float
    selection_rmse_after: float
    rounds: tuple[dict[str, Any], ...]
    contributions: tuple[np.ndarray, ...] = field(default=(), repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The kept components' kinds, in order."""
        return tuple(c.name for c in self.components)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict without the arrays."""
        return _plain(
            {
                "components": [c.to_dict() for c in self.components],
                "selection_rmse_before": self.selection_rmse_before,
                "selection_rmse_after": self.selection_rmse_after,
                "rounds": list(self.rounds),
            }
        )


# --------------------------------------------------------------------------- fitting context


@dataclass
class _Candidate:
    """A structure with its nonlinear parameters fixed: regressors over any prefix of the record."""

    kind: str
    structure: str
    build: Callable[[int], np.ndarray]  # n -> (k, n) regressors on [0, n) (causal: a prefix of the record's)
    describe: Callable[[np.ndarray], dict[str, Any]]  # coefficients -> JSON-safe params
    n_params: int
    selection_rmse: float = math.inf
    coef: np.ndarray = field(default_factory=lambda: np.zeros(0))
    variants: list[dict[str, Any]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)  # nonlinear parameters a later search reuses
    # the fit over [0, n_fit) (train coefficients) is only wanted for the few candidates kept:
    # scoring computes it on the selection part and leaves how to build it here
    _fitted: Optional[np.ndarray] = field(default=None, repr=False)
    _fit_over: Optional[Callable[[], np.ndarray]] = field(default=None, repr=False)

    @property
    def fitted(self) -> np.ndarray:
        """Contribution on [0, n_fit) (with the kept components' refitted part), train coefficients."""
        if self._fitted is None:
            if self._fit_over is None:
                return np.zeros(0)
            self._fitted = self._fit_over()
            self._fit_over = None
        return self._fitted

    def release(self) -> None:
        """Drop the fit over [0, n_fit) and what builds it (the kept regressors of its round)."""
        self._fitted, self._fit_over = None, None


_KeptSvd = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class _Context:
    """The record, its parts and the least-squares scoring shared by every kind."""

    def __init__(self, u: np.ndarray, y_model: np.ndarray, fs: float, n_train: int, n_fit: int) -> None:
        self.u, self.y_model, self.fs = u, y_model, fs
        self.T, self.n_train, self.n_fit = u.shape[0], n_train, n_fit
        self.step = max(1, -(-n_train // _MAX_ROWS))
        # one row drawn in each block of `step` (a fixed draw, independent of the data): a regular
        # stride would alias a line at a multiple of fs / step onto a constant
        jitter = np.random.default_rng(0).integers(0, self.step, size=-(-n_train // self.step))
        rows = np.arange(0, n_train, self.step) + jitter
        self.rows = rows[rows < n_train]
        self.r0 = np.zeros(n_fit)
        self._kept: Optional[np.ndarray] = None  # (p, n_fit) regressors of the kept components
        self._kept_svd: dict[str, _KeptSvd] = {}
        self.all_rows = np.arange(n_train)
        self._input_lines: Optional[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = None
        self._bases: dict[tuple[str, bytes], np.ndarray] = {}
        self._knots: dict[tuple[str, int], Optional[np.ndarray]] = {}
        self._rate: Optional[np.ndarray] = None

    def source(self, of: str) -> np.ndarray:
        """The input, or its rate (backward difference times fs, causal, 0 at the first sample)."""
        if of == "input":
            return self.u
        if self._rate is None:
            d = np.empty_like(self.u)
            d[0] = 0.0
            d[1:] = np.diff(self.u) * self.fs
            self._rate = d
        return self._rate

    def basis(self, of: str, knots: np.ndarray, n: int) -> np.ndarray:
        """(k, n) spline basis of `source(of)` on [0, n) (pointwise: any prefix is the prefix's).

        The searches reuse the bases on the fit part (cached); only the final contributions
        want them over the whole record (computed then, not kept)."""
        if n > self.n_fit:
            return _spline_basis(self.source(of)[:n], knots)
        key = (of, knots.tobytes())
        if key not in self._bases:
            self._bases[key] = _spline_basis(self.source(of)[: self.n_fit], knots)
        return self._bases[key][:, :n]

    def breakpoints(self, of: str, n_int: int) -> Optional[np.ndarray]:
        """`_breakpoints` of `source(of)` on the fit part (cached: every round and the backfit
        ask for the same few, and each is a sort of the fit part)."""
        key = (of, n_int)
        if key not in self._knots:
            self._knots[key] = _breakpoints(self.source(of)[: self.n_fit], n_int)
        k = self._knots[key]
        return None if k is None else k.copy()

    def end_rounds(self) -> None:
        """Drop what only the searches use (the kept regressors, their SVDs, the cached bases)."""
        self._kept, self._kept_svd = None, {}
        self._bases = {}

    def begin_round(self, r0: np.ndarray, kept: Optional[np.ndarray]) -> None:
        """Score the next candidates against residual `r0` jointly with the kept regressors `kept`."""
        self.r0, self._kept = r0, kept
        self._kept_svd = {}

    def _svd_of_kept(self, rows: np.ndarray, key: str) -> Optional[_KeptSvd]:
        """SVD of the kept regressors (columns scaled) on `rows`, with the residual on them and
        its part orthogonal to them: (U, sv, Vt, column scales, residual, projected residual)."""
        if self._kept is None:
            return None
        if key not in self._kept_svd:
            K = self._kept[:, rows].T
            sk = _col_scale(K)
            K = K / sk
            U, sv, Vt = _thin_svd(K)
            del K
            keep = sv > sv[0] * 1e-10
            if not keep.all():
                U, sv, Vt = U[:, keep], sv[keep], Vt[keep]
            # the residual's part the kept regressors cannot explain is the same for every candidate
            rt = self.r0[rows]
            self._kept_svd[key] = (U, sv, Vt, sk, rt, rt - U @ (U.T @ rt))
        return self._kept_svd[key]

    def score(self, cand: _Candidate, *, all_rows: bool = False) -> _Candidate:
        """Fit `cand`'s coefficients (with the kept components' ones) to the residual on the train
        part (every row with `all_rows`, else the subsample), score the fit on the selection part."""
        X = cand.build(self.n_fit)
        rows = self.all_rows if all_rows else self.rows
        r0 = self.r0
        C = X[:, rows].T
        svd = self._svd_of_kept(rows, "all" if all_rows else "sub")
        sel = slice(self.n_train, self.n_fit)
        kept = self._kept
        if kept is None or svd is None:
            coef = _lstsq(C, r0[rows])
            fitted_sel = coef @ X[:, sel]
            fit_over = _deferred_fit(coef, cand.build, self.n_fit, None, None)

        else:
            # Frisch-Waugh: fit the candidate to what the kept regressors cannot explain, then
            # the kept coefficients to the rest
            U, sv, Vt, sk, rt, rp = svd
            sc = _col_scale(C)
            Cs = C / sc
            Cp = Cs - U @ (U.T @ Cs)
            cs = np.linalg.lstsq(Cp, rp, rcond=1e-10)[0]
            ks = Vt.T @ ((U.T @ (rt - Cs @ cs)) / sv)
            coef = cs / sc
            kc = ks / sk
            fitted_sel = kc @ kept[:, sel] + coef @ X[:, sel]
            fit_over = _deferred_fit(coef, cand.build, self.n_fit, kc, kept)

        del X, C
        cand.selection_rmse = _rms(r0[sel] - fitted_sel)
        cand.coef = coef
        cand._fitted, cand._fit_over = None, fit_over
        return cand

    def input_lines(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The input's periodogram on the train part, its ratio to the local background, and its
        strong lines (Hz)."""
        if self._input_lines is None:
            freqs, ratio, P = _spectrum_ratio(self.u[: self.n_train], self.fs)
            peaks = _peaks(ratio, 2.5 * _INPUT_LINE_RATIO)
            top = peaks[np.argsort(P[peaks])[::-1][:5]]
            logr = np.log(ratio + 1e-300)
            lines = np.array([_parabolic_freq(freqs, logr, int(p)) for p in top])
            self._input_lines = (freqs, ratio, P, lines)
        return self._input_lines

    def input_carries(self, f: float) -> bool:
        """Whether the input holds a line at `f` (standing out of its background and within
        `_INPUT_LEVEL` of its strongest), or `f` is a low harmonic of one of its strongest lines."""
        freqs, ratio, P, lines = self.input_lines()
        res = self.fs / self.n_train
        near = np.abs(freqs - f) <= 1.5 * res
        if near.any():
            j = np.flatnonzero(near)[int(np.argmax(ratio[near]))]
            # a periodic input has a comb of lines everywhere; far below its main content they carry nothing
            if ratio[j] > _INPUT_LINE_RATIO and P[j] >= _INPUT_LEVEL * float(P.max()):
                return True
        for f_in in lines:
            if f_in > 0:
                k = round(f / f_in)
                if 1 <= k <= _INPUT_HARMONICS and abs(f - k * f_in) <= res:
                    return True
        return False


def _deferred_fit(
    coef: np.ndarray, build: Callable[[int], np.ndarray], n: int, kept_coef: Optional[np.ndarray], kept: Optional[np.ndarray]
) -> Callable[[], np.ndarray]:
    """How to compute a scored candidate's fit on [0, n) (its regressors rebuilt: cheaper than
    keeping every candidate's (k, n) matrix for the few that are kept)."""

    def fit() -> np.ndarray:
        own = coef @ build(n)
        return np.asarray(own if kept is None or kept_coef is None else kept_coef @ kept + own)

    return fit


def _holds_on_both_halves(before: np.ndarray, after: np.ndarray, n_train: int, n_fit: int) -> bool:
    """Whether the residual `after` is smaller than `before` on each half of the selection part."""
    mid = (n_train + n_fit) // 2
    return all(_rms(after[a:b]) < _rms(before[a:b]) for a, b in ((n_train, mid), (mid, n_fit)))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def _col_scale(A: np.ndarray) -> np.ndarray:
    """RMS of each column of `A` (1 for an all-zero column)."""
    scale = np.sqrt(np.einsum("ij,ij->j", A, A) / max(A.shape[0], 1))
    scale[~(scale > 0)] = 1.0
    return scale


def _lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares with the columns scaled to unit RMS (the regressors differ in scale by decades)."""
    scale = _col_scale(A)
    coef = np.linalg.lstsq(A / scale, b, rcond=None)[0]
    return np.asarray(coef / scale)


def _thin_svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD of a tall `A` (m, p) through a QR first (the SVD of the (p, p) triangle)."""
    m, p = A.shape
    if m <= 2 * p:
        U, sv, Vt = np.linalg.svd(A, full_matrices=False)
        return U, sv, Vt
    Q, R = np.linalg.qr(A)
    Ur, sv, Vt = np.linalg.svd(R)
    return Q @ Ur, sv, Vt


def _pick(variants: list[_Candidate]) -> _Candidate:
    """The best variant on the selection part; within `_PARSIMONY` of it, the one with fewest parameters."""
    best = min(v.selection_rmse for v in variants)
    ok = [v for v in variants if v.selection_rmse <= best * (1 + _PARSIMONY)]
    return min(ok, key=lambda v: (v.n_params, v.selection_rmse))


# --------------------------------------------------------------------------- spectral lines


def _spectrum_ratio(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hann periodogram of `x` (zero-padded 2x) over its local median: narrow lines stand out."""
    n = x.shape[0]
    nfft = 1 << max(4, int(math.ceil(math.log2(2 * n))))
    w = np.hanning(n)
    P = np.abs(np.fft.rfft((x - x.mean()) * w, nfft)) ** 2
    # local background: median over blocks of ~64 resolution bins, interpolated between block centres
    pad = nfft / n
    block = max(32, int(64 * pad))
    nb = max(1, P.size // block)
    med = np.median(P[: nb * block].reshape(nb, block), axis=1)
    centres = (np.arange(nb) + 0.5) * block
    bg = np.interp(np.arange(P.size), centres, med)
    floor = max(float(np.median(P)), 1e-300) * 1e-12
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    return freqs, P / np.maximum(bg, floor), P


def _peaks(ratio: np.ndarray, threshold: float) -> np.ndarray:
    """Indices of local maxima of `ratio` above `threshold`."""
    inner = ratio[1:-1]
    idx = np.flatnonzero((inner > threshold) & (inner >= ratio[:-2]) & (inner > ratio[2:])) + 1
    return idx


def _parabolic_freq(freqs: np.ndarray, logp: np.ndarray, k: int) -> float:
    """Frequency of the peak at bin `k` by a parabola through the log spectrum at k-1, k, k+1."""
    if k <= 0 or k >= logp.size - 1:
        return float(freqs[k])
    a, b, c = logp[k - 1], logp[k], logp[k + 1]
    den = a - 2 * b + c
    delta = 0.5 * (a - c) / den if den < 0 else 0.0
    return float(freqs[k] + max(-0.5, min(0.5, delta)) * (freqs[1] - freqs[0]))


def _line_energy(x: np.ndarray, t: np.ndarray, f0: float, harmonics: tuple[int, ...]) -> float:
    """Energy of `x` explained by cos/sin pairs at ``k * f0`` (each pair fitted exactly, the pairs
    treated as orthogonal: harmonics are many resolution bins apart)."""
    z = np.exp(2j * np.pi * f0 * t)
    n = x.shape[0]
    energy = 0.0
    zk = np.ones_like(z)
    k_prev = 0
    for k in harmonics:
        for _ in range(k - k_prev):
            zk = zk * z
        k_prev = k
        C = np.dot(x, zk)
        S2 = np.sum(zk * zk)
        gcc, gss, gcs = 0.5 * (n + S2.real), 0.5 * (n - S2.real), 0.5 * S2.imag
        v0, v1 = C.real, C.imag
        det = gcc * gss - gcs * gcs
        if det <= 1e-12 * n * n:
            continue
        energy += (gss * v0 * v0 - 2 * gcs * v0 * v1 + gcc * v1 * v1) / det
    return float(energy)


def _ordinal(k: int) -> str:
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _lines_candidate(ctx: _Context, f0: float, harmonics: tuple[int, ...]) -> _Candidate:
    fs = ctx.fs

    def build(n: int) -> np.ndarray:
        t = np.arange(n) / fs
        cols = []
        for k in harmonics:
            ph = 2 * np.pi * k * f0 * t
            cols += [np.cos(ph), np.sin(ph)]
        return np.array(cols)

    def describe(coef: np.ndarray) -> dict[str, Any]:
        lines = []
        for i, k in enumerate(harmonics):
            a, b = float(coef[2 * i]), float(coef[2 * i + 1])
            # a cos + b sin = A cos(w t + phi)
            lines.append(
                {"f_hz": k * f0, "amplitude": math.hypot(a, b), "phase_rad": math.atan2(-b, a), "harmonic": k, "fundamental_hz": f0}
            )
        return {"lines": lines}

    if harmonics == (1,):
        structure = f"a line at {f0:.4g} Hz"
    elif harmonics[0] == 1:
        rest = [_ordinal(k) for k in harmonics[1:]]
        structure = f"lines at {f0:.4g} Hz and its {', '.join(rest)} harmonic" + ("s" if len(rest) > 1 else "")
    else:
        structure = f"lines at the {', '.join(_ordinal(k) for k in harmonics)} harmonics of {f0:.4g} Hz"
    return _Candidate("spectral_lines", structure, build, describe, n_params=2 * len(harmonics) + 1)


def _spectral_lines(ctx: _Context, r: np.ndarray) -> Optional[_Candidate]:
    """The strongest group of harmonic lines in the residual that the input does not carry."""
    n, fs = ctx.n_train, ctx.fs
    x = r[:n] - r[:n].mean()
    freqs, ratio, _ = _spectrum_ratio(x, fs)
    res = fs / n
    peaks = _peaks(ratio, _LINE_RATIO)
    # a line makes at least `_MIN_LINE_CYCLES` cycles in the train part (slower, it is a trend:
    # drift or slow dynamics, and it cannot be told from one); near Nyquist it is aliasing
    peaks = peaks[(freqs[peaks] > _MIN_LINE_CYCLES * res) & (freqs[peaks] < 0.5 * fs - 3 * res)]
    if peaks.size == 0:
        return None
    peaks = peaks[np.argsort(ratio[peaks])[::-1][:24]]
    logr = np.log(ratio + 1e-300)
    found = [(_parabolic_freq(freqs, logr, int(p)), float(ratio[p])) for p in peaks]
    found = [(f, q) for f, q in found if not ctx.input_carries(f)]
    if not found:
        return None
    f_top = found[0][0]
    # the fundamental: the lowest found line of which the strongest is an integer multiple
    f0, k_top = f_top, 1
    for f, _ in found:
        m = round(f_top / f)
        if 2 <= m <= 10 and abs(f_top - m * f) <= 0.5 * res and f < f0:
            f0, k_top = f_top / m, m
    harm = {k_top}
    for f, _ in found:
        k = round(f / f0)
        if k >= 1 and abs(f - k * f0) <= (0.5 + 0.05 * k) * res and k * f0 < 0.5 * fs:
            harm.add(k)
    harmonics = tuple(sorted(harm))
    t = np.arange(n) / fs
    # the fundamental beyond the FFT bin: golden-section on the explained energy over the train part
    width = 0.5 * res / max(harmonics)
    g = golden_section(lambda f: -_line_energy(x, t, f, harmonics), f0 - width, f0 + width, iters=18)
    f0 = g.x
    variants = [ctx.score(_lines_candidate(ctx, f0, harmonics))]
    if len(harmonics) > 1:
        gk = golden_section(lambda f: -_line_energy(x, t, f, (1,)), f_top - 0.5 * res, f_top + 0.5 * res, iters=18)
        variants.append(ctx.score(_lines_candidate(ctx, gk.x, (1,))))
    best = _pick(variants)
    best.variants = [{"structure": v.structure, "selection_rmse": v.selection_rmse} for v in variants]
    return best


# --------------------------------------------------------------------------- rational filters


def _stabilise(a: np.ndarray, fs: float, sigma_min: float) -> np.ndarray:
    """Denominator with every pole stable and decaying: unstable poles reflected into the unit
    circle, each continuous equivalent s = fs ln z given a decay rate of at least `sigma_min`
    (1/s) and a damping ratio of at least `_MIN_DAMPING`.

    A pole that decays slower than that is no filter: undamped it rings on whatever the input
    holds at its frequency (that is a line, for `spectral_lines`), real and slow it is an
    integrator (the integrator variant)."""
    if a.size <= 1:
        return a
    p = np.roots(a).astype(complex)
    p[np.abs(p) < 1e-300] = 1e-300
    sp = fs * np.log(p)
    w = np.abs(sp.imag)
    floor = np.maximum(sigma_min, _MIN_DAMPING * w / math.sqrt(1.0 - _MIN_DAMPING**2))
    sigma = np.maximum(np.abs(sp.real), floor)
    p_new = np.exp((-sigma + 1j * sp.imag) / fs)
    return np.real(np.poly(p_new))


def _lags(x: np.ndarray, nb: int) -> np.ndarray:
    """(nb, n): x delayed by 0..nb-1 samples (zeros before the start: the filters start at rest)."""
    n = x.shape[0]
    out = np.zeros((nb, n))
    for k in range(nb):
        out[k, k:] = x[: n - k]
    return out


def _steiglitz_mcbride(
    x: np.ndarray, r: np.ndarray, na: int, nb: int, rows: np.ndarray, fs: float, iters: int = 5
) -> np.ndarray:
    """Denominator (na + 1 coefficients, z^-1) of r ~ B/A x + c by Steiglitz-McBride iterations on `rows`."""
    a = np.ones(1)
    rows = rows[rows >= max(na, nb)]
    both = np.stack([x, r])
    for _ in range(iters):
        # x and r through the same filter as two rows of one call (side by side natively)
        xf, rf = lfilter([1.0], a, both)
        cols = [xf[rows - k] for k in range(nb)] + [-rf[rows - k] for k in range(1, na + 1)] + [np.ones(rows.size)]
        theta = _lstsq(np.array(cols).T, rf[rows])
        sigma_min = 1.0 / (_MAX_DECAY_SHARE * x.shape[0] / fs)
        a_new = _stabilise(np.concatenate([[1.0], theta[nb : nb + na]]), fs, sigma_min)
        done = np.max(np.abs(a_new - a)) < 1e-6 if a.size == a_new.size else False
        a = a_new
        if done:
            break
    return a


def _continuous(poles: np.ndarray, fs: float) -> tuple[list[float], list[float]]:
    """Natural frequencies (Hz) and damping ratios of the continuous equivalents s = fs ln z."""
    hz, zeta = [], []
    for p in poles:
        if abs(p) < 1e-300:
            continue
        s = fs * np.log(complex(p))
        w = abs(s)
        hz.append(w / (2 * np.pi))
        zeta.append(-s.real / w if w > 0 else 1.0)
    return hz, zeta


def _filter_candidate(ctx: _Context, kind: str, x: np.ndarray, path: str, a: np.ndarray, nb: int, integrator: bool) -> _Candidate:
    """r ~ B/A x + c (x - x[0] from rest: a steady start), or r ~ B/A' * integral(x) + c."""
    fs = ctx.fs
    x0 = float(x[0])
    order = a.size - 1 + (1 if integrator else 0)

    def build(n: int) -> np.ndarray:
        v = np.cumsum(x[:n]) / fs if integrator else x[:n] - x0
        vf = lfilter([1.0], a, v) if a.size > 1 else v
        return np.vstack([_lags(vf, nb), np.ones((1, n))])

    def describe(coef: np.ndarray) -> dict[str, Any]:
        b = np.asarray(coef[:nb], dtype=float)
        a_tot = np.convolve(a, [1.0, -1.0]) if integrator else a
        b_tot = b / fs if integrator else b
        poles = np.roots(a_tot) if a_tot.size > 1 else np.zeros(0)
        hz, zeta = _continuous(poles, fs)
        out: dict[str, Any] = {
            "path": path,
            "order": order,
            "integrator": integrator,
            "b": b_tot.tolist(),
            "a": a_tot.tolist(),
            "constant": float(coef[nb]),
            "poles_hz": hz,
            "damping": zeta,
        }
        if integrator:
            # r ~ k * integral(x dt) at low frequency
            out["integral_gain_per_s"] = float(b.sum() / a.sum())
            out["dc_gain"] = None
        else:
            out["dc_gain"] = float(b.sum() / a.sum())
            out["input_reference"] = x0
        return out

    what = "the input" if path == "input" else "the model output"
    structure = f"order-{order} rational filter from {what}" + (", with an integrator" if integrator else "")
    return _Candidate(kind, structure, build, describe, n_params=nb + a.size + (1 if integrator else 0))


def _dynamics(ctx: _Context, r: np.ndarray, kind: str) -> Optional[_Candidate]:
    """The best low-order rational filter from the input (or the model output) into the residual."""
    path = "input" if kind == "input_dynamics" else "model_output"
    x = ctx.u if path == "input" else ctx.y_model
    n = ctx.n_train
    if float(np.ptp(x[: ctx.n_fit])) <= 0.0:
        return None
    max_order = min(_MAX_ORDER, max(1, n // 40))
    variants: list[_Candidate] = []
    xc = x[:n] - x[0]
    xi = np.cumsum(x[:n]) / ctx.fs
    for order in range(1, max_order + 1):
        a = _steiglitz_mcbride(xc, r[:n], order, order + 1, ctx.rows, ctx.fs)
        variants.append(ctx.score(_filter_candidate(ctx, kind, x, path, a, order + 1, False)))
        na = order - 1
        a_i = _steiglitz_mcbride(xi, r[:n], na, order, ctx.rows, ctx.fs) if na > 0 else np.ones(1)
        variants.append(ctx.score(_filter_candidate(ctx, kind, x, path, a_i, order, True)))
    best = _pick(variants)
    best.variants = [{"structure": v.structure, "selection_rmse": v.selection_rmse} for v in variants]
    return best


# --------------------------------------------------------------------------- static map (Hammerstein)


def _spline_basis(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(k, n) cubic B-spline basis on the breakpoints `knots`, `x` clamped to their range
    (scipy's BSpline numbers, computed without scipy: :mod:`.spline`)."""
    return spline_basis(x, knots)


def _breakpoints(x: np.ndarray, n_int: int) -> Optional[np.ndarray]:
    """`n_int` + 1 breakpoints at quantiles of `x` (ends at a robust range); None when degenerate."""
    lo, hi = np.quantile(x, [0.001, 0.999])
    if not hi > lo:
        return None
    q = np.quantile(x, np.linspace(0.0, 1.0, n_int + 1)[1:-1]) if n_int > 1 else np.zeros(0)
    k = np.unique(np.concatenate([[lo], np.clip(q, lo, hi), [hi]]))
    # breakpoints closer than 1 % of the range make near-empty intervals
    keep = np.concatenate([[True], np.diff(k) > 0.01 * (hi - lo)])
    k = k[keep]
    k[-1] = hi
    return k if k.size >= 2 else None


def _map_candidate(ctx: _Context, of: str, knots: np.ndarray, filt: dict[str, Any]) -> _Candidate:
    fs = ctx.fs
    kind = filt["kind"]

    def build(n: int) -> np.ndarray:
        B = ctx.basis(of, knots, n)
        if kind == "none":
            return B
        if kind == "lag":
            a = math.exp(-1.0 / (filt["tau_s"] * fs))
            return lfilter([1 - a], [1.0, -a], B, zi=a * B[:, :1])
        if kind == "integrator":
            return np.vstack([np.cumsum(B, axis=-1) / fs, np.ones((1, n))])
        # an all-pole filter with unit gain at DC: the map's values stay steady-state values
        den = np.asarray(filt["a"], dtype=float)
        zi = lfilter_zi([den.sum()], den)
        return lfilter([den.sum()], den, B, zi=np.outer(B[:, 0], zi))

    def describe(coef: np.ndarray) -> dict[str, Any]:
        nk = knots.size + 2
        c = coef[:nk]
        values = (c @ _spline_basis(knots, knots)).tolist()
        out = {"of": of, "knots": knots.tolist(), "values": values, "spline_coefficients": c.tolist(), "filter": dict(filt)}
        if kind == "integrator":
            out["constant"] = float(coef[nk])
        return out

    what = "the input" if of == "input" else "the input's rate"
    head = f"static map of {what} (cubic spline, {knots.size} knots)"
    if kind == "none":
        tail = ""
    elif kind == "lag":
        tail = f" through a first-order lag of {filt['tau_s']:.3g} s"
    elif kind == "integrator":
        tail = " through an integrator"
    else:
        tail = f" through an order-{len(filt['a']) - 1} all-pole filter"
    extra = 1 if kind == "lag" else 0
    return _Candidate("static_map_dynamics", head + tail, build, describe, n_params=knots.size + 2 + extra, info={"filter": dict(filt)})


def _static_map(ctx: _Context, r: np.ndarray, a_input: Optional[np.ndarray]) -> Optional[_Candidate]:
    """The best static map of the input (or of its rate) through a lag, an integrator or a filter."""
    fs, n_fit = ctx.fs, ctx.n_fit
    dur = ctx.n_train / fs
    variants: list[_Candidate] = []
    for of in ("input", "input_rate"):
        knots5 = ctx.breakpoints(of, 5)
        if knots5 is None:
            continue
        mine: list[_Candidate] = []
        cache: dict[float, _Candidate] = {}

        def lag_score(log_tau: float, knots: np.ndarray = knots5, of: str = of) -> float:
            tau = float(math.exp(log_tau))
            if tau not in cache:
                cache[tau] = ctx.score(_map_candidate(ctx, of, knots, {"kind": "lag", "tau_s": tau}))
            return cache[tau].selection_rmse

        lo, hi = math.log(1.0 / fs), math.log(max(dur / 5.0, 2.0 / fs))
        grid = np.linspace(lo, hi, 8)
        sc = [lag_score(float(g)) for g in grid]
        k = int(np.argmin(sc))
        golden_section(lag_score, float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)]), iters=5)
        best_lag = min(cache.values(), key=lambda c: c.selection_rmse)
        filters: list[dict[str, Any]] = [{"kind": "none"}, {"kind": "integrator"}]
        if a_input is not None and a_input.size > 1:
            filters.append({"kind": "all_pole", "a": a_input.tolist()})
        mine.append(best_lag)
        for filt in filters:
            mine.append(ctx.score(_map_candidate(ctx, of, knots5, filt)))
        # the knots for the best filter
        top = min(mine, key=lambda c: c.selection_rmse)
        filt = top.info["filter"]
        for n_int in (2, 3, 8):
            kn = ctx.breakpoints(of, n_int)
            if kn is not None and kn.size != knots5.size:
                mine.append(ctx.score(_map_candidate(ctx, of, kn, filt)))
        variants += mine
    if not variants:
        return None
    best = _pick(variants)
    best.variants = [{"structure": v.structure, "selection_rmse": v.selection_rmse} for v in variants]
    return best


# --------------------------------------------------------------------------- gain modulation


def _gain_candidate(ctx: _Context, form: str, tau_s: float = 0.0) -> _Candidate:
    fs, n_fit = ctx.fs, ctx.n_fit
    zmean = float(np.mean(ctx.y_model[:n_fit]))
    t_fit = n_fit / fs

    def shapes(t: np.ndarray) -> list[np.ndarray]:
        s = t / t_fit
        if form == "linear":
            return [np.ones_like(s), s]
        if form == "quadratic":
            return [np.ones_like(s), s, s * s]
        return [np.ones_like(s), 1.0 - np.exp(-t / tau_s)]

    def build(n: int) -> np.ndarray:
        # m(t) (y_model - mean) + d(t), d of the same form as m: the gain's centre (the plant's
        # zero) is unknown, and a gain modulated about another centre than the model's mean adds
        # d(t) = m(t) (mean - centre)
        t = np.arange(n) / fs
        z = ctx.y_model[:n] - zmean
        m = shapes(t)
        return np.array([mk * z for mk in m] + m)

    def describe(coef: np.ndarray) -> dict[str, Any]:
        ends = np.array([0.0, (n_fit - 1) / fs])
        k = coef.size // 2
        m = coef[:k] @ np.array(shapes(ends))
        out: dict[str, Any] = {
            "form": form,
            "coefficients": coef[:k].tolist(),
            "offset_coefficients": coef[k:].tolist(),
            "model_mean": zmean,
            "time_scale_s": t_fit,
        }
        if form == "exponential":
            out["tau_s"] = tau_s
        out["gain_change_over_fit_part"] = float(m[1] - m[0])
        return out

    label = {"linear": "linearly", "quadratic": "quadratically", "exponential": f"as 1 - exp(-t / {tau_s:.3g} s)"}[form]
    return _Candidate("gain_modulation", f"model gain modulated {label} in time", build, describe, n_params=2 * len(shapes(np.zeros(1))) + (1 if form == "exponential" else 0))


def _gain_modulation(ctx: _Context, r: np.ndarray) -> Optional[_Candidate]:
    if float(np.ptp(ctx.y_model[: ctx.n_fit])) <= 0.0:
        return None
    variants = [ctx.score(_gain_candidate(ctx, "linear")), ctx.score(_gain_candidate(ctx, "quadratic"))]
    dur = ctx.n_fit / ctx.fs
    cache: dict[float, _Candidate] = {}

    def exp_score(log_tau: float) -> float:
        tau = float(math.exp(log_tau))
        if tau not in cache:
            cache[tau] = ctx.score(_gain_candidate(ctx, "exponential", tau))
        return cache[tau].selection_rmse

    grid = np.linspace(math.log(dur / 50.0), math.log(2.0 * dur), 6)
    sc = [exp_score(float(g)) for g in grid]
    k = int(np.argmin(sc))
    golden_section(exp_score, float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)]), iters=5)
    variants.append(min(cache.values(), key=lambda c: c.selection_rmse))
    best = _pick(variants)
    best.variants = [{"structure": v.structure, "selection_rmse": v.selection_rmse} for v in variants]
    return best


# --------------------------------------------------------------------------- the stage


_Checked = tuple[np.ndarray, np.ndarray, np.ndarray, float, int, int, float, int, tuple[str, ...]]


def _check(u: Any, y: Any, y_model: Any, fs: Any, n_train: Any, n_fit: Any, margin: Any, max_components: Any, kinds: Any) -> _Checked:
    u = as_1d(u, "u")
    T = u.shape[0]
    y = as_1d(y, "y", finite=False)
    y_model = as_1d(y_model, "y_model")
    fs = positive(fs, "fs")
    for name, a in (("y", y), ("y_model", y_model)):
        if a.shape[0] != T:
            raise ValueError(f"{name}: expected {T} samples like u, got {a.shape[0]}")
    n_fit = integer(n_fit, "n_fit")
    n_train = integer(n_train, "n_train")
    if not 30 <= n_fit <= T:
        raise ValueError(f"n_fit: must lie in [30, {T}] (the record has {T} samples), got {n_fit}")
    if not 20 <= n_train <= n_fit - 10:
        raise ValueError(f"n_train: must lie in [20, n_fit - 10] = [20, {n_fit - 10}], got {n_train}")
    # only the fit part of y is read: the held-out part may hold anything
    check_finite(y[:n_fit], "y")
    margin = real(margin, "margin")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin: must lie in [0, 1), got {margin!r}")
    max_components = integer(max_components, "max_components", minimum=0)
    if isinstance(kinds, str) or not isinstance(kinds, Iterable):
        raise ValueError(f"kinds: expected a sequence of names from {', '.join(GENERIC_KINDS)}, got {kinds!r}")
    names = tuple(kinds)
    for i, k in enumerate(names):
        if k not in GENERIC_KINDS:
            raise ValueError(f"kinds[{i}]: unknown kind {k!r}; allowed: {', '.join(GENERIC_KINDS)}")
    return u, y, y_model, fs, n_train, n_fit, margin, max_components, names


def fit_generic(
    u: Any,
    y: Any,
    y_model: Any,
    fs: float,
    n_train: int,
    n_fit: int,
    *,
    margin: float = 0.05,
    max_components: int = 4,
    kinds: Iterable[str] = GENERIC_KINDS,
) -> GenericFit:
    """Model the residual ``y - y_model`` with generic components, chosen on the fit part only.

    Parameters
    ----------
    u : array_like, shape (T,)
        Input, finite.
    y : array_like, shape (T,)
        Measured output; only ``y[:n_fit]`` is read (it must be finite; the rest may hold anything).
    y_model : array_like, shape (T,)
        The named-effects model's prediction over the whole record, finite.
    fs : float
        Sample rate in Hz.
    n_train, n_fit : int
        The train part is ``[0, n_train)``, the selection part ``[n_train, n_fit)``;
        ``20 <= n_train <= n_fit - 10``, ``n_fit <= T``.
    margin : float
        Relative drop of the selection RMSE a component must bring to be kept, in [0, 1).
    max_components : int
        Upper bound on the number of components.
    kinds : sequence of str
        The kinds that may be tried, from `GENERIC_KINDS`.

    Returns
    -------
    GenericFit

    Raises
    ------
    ValueError
        Mismatched lengths, parts out of range, non-finite values, an unknown kind, a margin
        outside [0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit.model.generic import fit_generic
    >>> fs = 500.0
    >>> t = np.arange(10000) / fs
    >>> u = np.sin(2 * np.pi * 0.7 * t)
    >>> y_model = np.tanh(2 * u)
    >>> rng = np.random.default_rng(1)
    >>> y = y_model + 0.2 * np.sin(2 * np.pi * 50.0 * t) + 0.01 * rng.standard_normal(t.size)
    >>> g = fit_generic(u, y, y_model, fs, n_train=5250, n_fit=7000)
    >>> g.names
    ('spectral_lines',)
    >>> round(g.components[0].params["lines"][0]["f_hz"], 2)
    50.0
    """
    from .basis import blas_single_thread

    checked = _check(u, y, y_model, fs, n_train, n_fit, margin, max_components, kinds)
    u_, y_, y_model_, fs_, n_train_, n_fit_, margin_, max_components_, kinds_ = checked
    with blas_single_thread():
        # only the fit part of y goes further
        return _fit_generic(u_, y_[:n_fit_].copy(), y_model_, fs_, n_train_, n_fit_, margin_, max_components_, kinds_)


def _search(ctx: _Context, kind: str, cur: np.ndarray, a_input: Optional[np.ndarray]) -> Optional[_Candidate]:
    """The best variant of `kind` for the current residual `cur` (None when it does not apply)."""
    if kind == "spectral_lines":
        return _spectral_lines(ctx, cur)
    if kind in ("input_dynamics", "output_dynamics"):
        return _dynamics(ctx, cur, kind)
    if kind == "static_map_dynamics":
        return _static_map(ctx, cur, a_input)
    return _gain_modulation(ctx, cur)


def _stack(builds: list[Callable[[int], np.ndarray]], n: int, sizes: Optional[list[int]] = None) -> np.ndarray:
    """The regressors of several candidates on [0, n), stacked (each block freed once copied in)."""
    blocks: list[np.ndarray] = []
    for b in builds:
        blocks.append(b(n))
    out = np.empty((sum(B.shape[0] for B in blocks), n))
    i = 0
    while blocks:
        B = blocks.pop(0)
        out[i : i + B.shape[0]] = B
        if sizes is not None:
            sizes.append(B.shape[0])
        i += B.shape[0]
        del B
    return out


def _train_fit(ctx: _Context, X: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Least-squares fit of `r0` by the rows of `X` on the whole train part, over the fit part."""
    n = ctx.n_train
    return np.asarray(_lstsq(X[:, :n].T, r0[:n]) @ X)


def _fit_generic(
    u: np.ndarray, y_fit: np.ndarray, y_model: np.ndarray, fs: float, n_train: int, n_fit: int, margin: float, max_components: int, kinds: tuple[str, ...]
) -> GenericFit:
    ctx = _Context(u, y_model, fs, n_train, n_fit)
    T = u.shape[0]
    sel = slice(n_train, n_fit)
    r0 = y_fit - y_model[:n_fit]
    cur = r0.copy()
    rmse0 = _rms(r0[sel])
    kept: list[tuple[_Candidate, float, float]] = []
    rounds: list[dict[str, Any]] = []
    cands: list[_Candidate] = []
    while len(kept) < max_components:
        for old in cands:
            # the last round's candidates hold its kept regressors (to build their fits)
            old.release()
        before = _rms(cur[sel])
        if not before > 0.0:
            break
        ctx.begin_round(r0, _stack([c.build for c, _, _ in kept], n_fit) if kept else None)
        cands = []
        a_input: Optional[np.ndarray] = None
        for kind in GENERIC_KINDS:  # a fixed order: the static map reuses the input filter's poles
            if kind not in kinds:
                continue
            c = _search(ctx, kind, cur, a_input)
            if c is not None:
                cands.append(c)
                if kind == "input_dynamics":
                    a_input = _plain_denominator(c)
        # the kinds' best variants compared with their coefficients fitted on every train row (the
        # searches use a subsample; an integrator extrapolates the subsample's coefficient error)
        for c in cands:
            ctx.score(c, all_rows=True)
        record: dict[str, Any] = {
            "round": len(rounds) + 1,
            "selection_rmse_before": before,
            "candidates": [
                {"kind": c.kind, "structure": c.structure, "selection_rmse": c.selection_rmse, "variants": c.variants} for c in cands
            ],
            "kept": None,
        }
        rounds.append(record)
        if not cands:
            break
        best = _pick(cands)
        if not best.selection_rmse <= (1.0 - margin) * before:
            break
        if not _holds_on_both_halves(cur, r0 - best.fitted, n_train, n_fit):
            # a gain on one stretch of the selection part only (a transient fitted) is no
            # structure that carries on past it
            record["not_kept"] = f"{best.kind}: lowers the selection error on one half of the selection part only"
            break
        record["kept"] = best.kind
        kept.append((best, before, best.selection_rmse))
        # the kept components refitted with it (train part): the next round's residual
        cur = r0 - best.fitted
    for old in cands:
        old.release()
    del cands

    if len(kept) >= 2:
        _backfit(ctx, kept, r0, rounds)
    ctx.end_rounds()
    if not kept:
        return GenericFit((), np.zeros(T), rmse0, rmse0, tuple(_plain(r) for r in rounds), ())
    rmse_after = _rms((r0 - _train_fit(ctx, _stack([c.build for c, _, _ in kept], n_fit), r0))[sel])
    # joint refit of the linear coefficients on the whole fit part, nonlinear parameters fixed
    sizes: list[int] = []
    X = _stack([c.build for c, _, _ in kept], T, sizes)
    coef = _lstsq(X[:, :n_fit].T, r0)
    comps, contribs = [], []
    i = 0
    for (c, before, after), k in zip(kept, sizes):
        ck = coef[i : i + k]
        contribs.append(ck @ X[i : i + k])
        i += k
        share = 1.0 - (after * after) / (before * before) if before > 0 else 0.0
        comps.append(Component(c.kind, c.structure, _plain(c.describe(ck)), before, after, share))
    y_hat = np.sum(contribs, axis=0)
    return GenericFit(tuple(comps), y_hat, rmse0, rmse_after, tuple(_plain(r) for r in rounds), tuple(contribs))


def _backfit(ctx: _Context, kept: list[tuple[_Candidate, float, float]], r0: np.ndarray, rounds: list[dict[str, Any]]) -> None:
    """One pass over the kept components: re-search each one's nonlinear parameters (same kind)
    with the others in the model, and take the new variant when it lowers the selection RMSE.

    Greedy order leaves traces: a component added while a later one was still in the residual
    may have bent its poles or time constant towards it."""
    sel = slice(ctx.n_train, ctx.n_fit)
    n_fit = ctx.n_fit
    now = _rms((r0 - _train_fit(ctx, _stack([c.build for c, _, _ in kept], n_fit), r0))[sel])
    for i in range(len(kept)):
        others = [c for j, (c, _, _) in enumerate(kept) if j != i]
        Xo = _stack([c.build for c in others], n_fit)
        cur = r0 - _train_fit(ctx, Xo, r0)
        before = _rms(cur[sel])
        ctx.begin_round(r0, Xo)
        a_input = next((_plain_denominator(c) for c in others if c.kind == "input_dynamics"), None)
        c = _search(ctx, kept[i][0].kind, cur, a_input)
        if c is not None:
            ctx.score(c, all_rows=True)
        took = c is not None and c.selection_rmse < now * (1.0 - 1e-3)
        rounds.append(
            {
                "refit_of": i + 1,
                "kind": kept[i][0].kind,
                "was": kept[i][0].structure,
                "candidate": None if c is None else c.structure,
                "selection_rmse_before": now,
                "selection_rmse_candidate": None if c is None else c.selection_rmse,
                "taken": took,
            }
        )
        if c is not None:
            c.release()
        if took and c is not None:
            kept[i] = (c, before, c.selection_rmse)
            now = c.selection_rmse
        del Xo, cur


def _plain_denominator(c: _Candidate) -> Optional[np.ndarray]:
    """The denominator of an input filter without an integrator, for the static map's filters."""
    p = c.describe(c.coef)
    if p.get("integrator") or len(p["a"]) <= 1:
        return None
    return np.asarray(p["a"], dtype=float)
