"""Fit a hysteresis model to measured data, trace the residual to missing effects, report.

`fit` fits a base model -- a Preisach density on a grid by non-negative least squares on the
cell-averaged relay outputs (from the native operator), a reversible part, a gain sign and an
offset -- on the first part of the record and keeps the last `holdout` fraction unseen. It then
runs residual tests (drift, creep, rate, frequency, cross-correlation, resonance, saturation,
whiteness), fits each effect the tests point to, ranks them by the error they remove on the inner
validation part (the tail of the fit part), adds the best one and keeps it only when the held-out
RMSE drops by `margin`; it repeats until no test fires or no effect pays off.

Effects: ``creep`` (a bank of slow first-order relaxations of the input), ``drift`` (a polynomial
trend in time), ``rate_dependence`` (a first-order lag before the hysteresis: the loop widens with
frequency), ``dead_time`` (a transport delay before the hysteresis), ``resonance`` (a lightly
damped second-order mode after it) and ``saturation`` (a smooth clip of the output).

Example
-------
>>> import numpy as np
>>> from phaserkit import model
>>> fs = 200.0
>>> t = np.arange(6000) / fs
>>> u = np.sin(2 * np.pi * 0.5 * t) * (1 + 0.5 * np.sin(2 * np.pi * 0.03 * t))
>>> y = np.tanh(2 * u) + 0.01 * np.random.default_rng(0).standard_normal(t.size)
>>> res = model.fit(u, y, fs, effects="none")
>>> res.rmse_after <= res.rmse_before
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence, Union

import numpy as np

from ._validate import as_1d, integer, positive, real

__all__ = ["Effect", "FitResult", "EFFECTS", "fit"]

EFFECTS = ("creep", "drift", "rate_dependence", "dead_time", "resonance", "saturation")
MIN_SAMPLES = 200
# Largest magnitude of a sample: squares and Gram matrices of the record must stay finite.
MAX_MAGNITUDE = 1e100


@dataclass(frozen=True)
class Effect:
    """An effect added to the base model.

    Attributes
    ----------
    name : str
        One of `EFFECTS`; an Effect compares equal to its name.
    params : dict
        Its fitted parameters (units in the key names: ``_s``, ``_hz``).
    evidence : dict
        What picked it: the test(s) that fired (statistic, threshold), its inner-validation RMSE
        and the held-out RMSE before and after adding it.
    """

    name: str
    params: dict[str, Any]
    evidence: dict[str, Any]

    def __eq__(self, other: object) -> bool:
        # an Effect compares equal to its name, so `res.effects[0] == "drift"` reads naturally
        if isinstance(other, str):
            return self.name == other
        if isinstance(other, Effect):
            return (self.name, self.params, self.evidence) == (other.name, other.params, other.evidence)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.name)


@dataclass(frozen=True)
class FitResult:
    """Outcome of `fit`.

    Attributes
    ----------
    effects : tuple of Effect
        Effects added, in order.
    rmse_before, rmse_after : float
        Held-out RMSE of the base model and of the final model.
    holdout_start : int
        First sample of the held-out part; ``holdout_start_s`` is its time from the first sample.
    fs : float
    t, u, y, y_base, y_model : ndarray
        Time from 0, input, measured output and both models' predictions at every sample.
    noise_std : float
        Noise level estimated from the base residual's differences.
    tests_before, tests_after : tuple of ResidualTest
        Residual tests on the base and on the final model (fit part only).
    rounds : tuple of dict
        Every candidate tried in every round with its scores (JSON-safe).
    base : dict
        The base model: grid size, input range, gain sign, penalty, offset, reversible gain,
        density weights (lower triangle, row-major) and their sum.
    uses_native_basis : bool
        Whether the cell basis came from ``phaserkit.preisach.relay_basis``.
    """

    effects: tuple[Effect, ...]
    rmse_before: float
    rmse_after: float
    holdout_start: int
    holdout_start_s: float
    fs: float
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    y_base: np.ndarray = field(repr=False)
    y_model: np.ndarray = field(repr=False)
    noise_std: float = 0.0
    tests_before: tuple[Any, ...] = field(default=(), repr=False)
    tests_after: tuple[Any, ...] = field(default=(), repr=False)
    rounds: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    base: dict[str, Any] = field(default_factory=dict, repr=False)
    uses_native_basis: bool = False

    @property
    def effect_names(self) -> tuple[str, ...]:
        """Names of the effects added, in order."""
        return tuple(e.name for e in self.effects)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe report (no per-sample arrays)."""
        return _jsonable(
            {
                "effects": list(self.effect_names),
                "rmse_before": self.rmse_before,
                "rmse_after": self.rmse_after,
                "improvement_ratio": self.rmse_before / self.rmse_after if self.rmse_after > 0 else math.inf,
                "holdout_start_s": self.holdout_start_s,
                "holdout_start": self.holdout_start,
                "fs": self.fs,
                "n_samples": int(self.y.size),
                "noise_std": self.noise_std,
                "effect_details": [{"name": e.name, "params": e.params, "evidence": e.evidence} for e in self.effects],
                "parameters": {e.name: e.params for e in self.effects},
                "evidence": {e.name: e.evidence for e in self.effects},
                "tests": {tt.name: tt.to_dict() for tt in self.tests_before},
                "tests_before": {tt.name: tt.to_dict() for tt in self.tests_before},
                "tests_after": {tt.name: tt.to_dict() for tt in self.tests_after},
                "rounds": list(self.rounds),
                "base": self.base,
                "uses_native_basis": self.uses_native_basis,
            }
        )


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _check_inputs(u: Any, y: Any, fs: Any, holdout: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    u = as_1d(u, "u")
    y = as_1d(y, "y")
    fs = positive(fs, "fs")
    holdout = real(holdout, "holdout")
    if y.shape[0] != u.shape[0]:
        raise ValueError(f"y: expected {u.shape[0]} samples like u, got {y.shape[0]}")
    for name, a in (("u", u), ("y", y)):
        big = np.abs(a) > MAX_MAGNITUDE
        if big.any():
            i = int(np.argmax(big))
            raise ValueError(f"{name}[{i}] is {float(a[i])!r}; values must lie within +-{MAX_MAGNITUDE:g} (rescale the record)")
    if not 0.0 < holdout < 0.9:
        raise ValueError(f"holdout: must lie in (0, 0.9), got {holdout!r}")
    if u.shape[0] < MIN_SAMPLES:
        raise ValueError(f"u: record too short, {u.shape[0]} samples; at least {MIN_SAMPLES} are needed")
    n_fit = int(round(u.shape[0] * (1.0 - holdout)))
    if n_fit < 0.75 * MIN_SAMPLES or u.shape[0] - n_fit < 20:
        raise ValueError(
            f"holdout: {holdout!r} leaves {n_fit} samples to fit and {u.shape[0] - n_fit} to validate; "
            f"need at least {int(0.75 * MIN_SAMPLES)} and 20"
        )
    span = float(np.ptp(u[:n_fit]))
    scale = max(float(np.max(np.abs(u))), 1e-300)
    if span <= 1e-9 * scale or span == 0.0:
        raise ValueError("u: the input is constant over the fit part; a hysteresis model needs a varying input")
    return u, y, fs, holdout


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def fit(
    u: Any,
    y: Any,
    fs: float,
    holdout: float = 0.3,
    effects: Union[str, Sequence[str]] = "auto",
    *,
    n_grid: int = 16,
    margin: float = 0.05,
    max_effects: int = 4,
) -> FitResult:
    """Fit the base model, then add the missing effects the residual points to.

    Parameters
    ----------
    u, y : array_like
        Input and measured output, same length, finite, uniformly sampled.
    fs : float
        Sample rate in Hz.
    holdout : float
        Fraction in (0, 0.9) kept at the end of the record for validation; no fit sees it.
    effects : "auto", "none" or sequence of str
        Effects that may be added: all of `EFFECTS` ("auto"), none (base model only), or the given
        subset.
    n_grid : int
        Preisach grid size (n x n, n(n+1)/2 cells).
    margin : float
        Relative drop of the held-out RMSE an effect must bring to be kept (0.05 = 5 %).
    max_effects : int
        Upper bound on the number of effects added.

    Returns
    -------
    FitResult

    Raises
    ------
    ValueError
        Too short a record, a constant input, NaN/Inf, mismatched lengths, holdout outside
        (0, 0.9), an unknown effect name.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import model
    >>> t = np.arange(4000) / 100.0
    >>> u = np.sin(2 * np.pi * 0.2 * t)
    >>> y = u + 0.3 * t / t[-1]  # a drift in time
    >>> model.fit(u, y, 100.0).effect_names[0]
    'drift'
    """
    from ._model_basis import blas_single_thread

    with blas_single_thread():
        return _fit(u, y, fs, holdout, effects, n_grid, margin, max_effects)


def _fit(
    u: Any, y: Any, fs: Any, holdout: Any, effects: Union[str, Sequence[str]], n_grid: int, margin: float, max_effects: int
) -> FitResult:
    from . import _diagnose, _effects
    from ._model_basis import uses_native_basis

    u, y, fs, holdout = _check_inputs(u, y, fs, holdout)
    if isinstance(effects, str):
        if effects == "auto":
            allowed: tuple[str, ...] = EFFECTS
        elif effects == "none":
            allowed = ()
        elif effects in EFFECTS:
            allowed = (effects,)
        else:
            raise ValueError(f"effects: expected 'auto', 'none' or names from {', '.join(EFFECTS)}; got {effects!r}")
    else:
        if effects is None or isinstance(effects, bytes) or not hasattr(effects, "__iter__"):
            raise TypeError(
                f"effects: expected 'auto', 'none' or a sequence of names from {', '.join(EFFECTS)}; got {type(effects).__name__}"
            )
        allowed = tuple(effects)
        for k, name in enumerate(allowed):
            if name not in EFFECTS:
                raise ValueError(f"effects[{k}]: unknown effect {name!r}; allowed: {', '.join(EFFECTS)}")
    if isinstance(n_grid, bool) or not isinstance(n_grid, int) or not 2 <= n_grid <= 64:
        raise ValueError(f"n_grid: expected an integer in [2, 64], got {n_grid!r}")
    margin = real(margin, "margin")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin: must lie in [0, 1), got {margin!r}")
    max_effects = integer(max_effects, "max_effects", minimum=0)

    T = u.shape[0]
    n_fit = int(round(T * (1.0 - holdout)))
    # the model is invariant to an input offset (grid on the input range; offset and reversible
    # part are free): centre the input so that large offsets (1e6 + small swing) keep precision
    u_centre = 0.5 * (float(u.min()) + float(u.max()))
    eng = _effects.Engine(u - u_centre, y, fs, n_fit, n_grid)
    base = eng.evaluate(_effects.Spec())
    eng.sign, eng.lam = base.sign, base.solution.lam
    hold = slice(n_fit, T)
    rmse_base = _rmse(y[hold], base.y_hat[hold])

    sigma, tests = _diagnose.diagnose(u, y, base.y_hat, fs, n_fit)
    tests_before = tests
    current = base
    cur_hold = rmse_base
    added: list[Effect] = []
    rounds: list[dict[str, Any]] = []
    while len(added) < max_effects:
        have = set(current.spec.effects())
        fired: dict[str, list[Any]] = {}
        for tt in tests:
            if tt.significant and tt.candidate is not None:
                fired.setdefault(tt.candidate, []).append(tt)
        # a delay and a lag before the hysteresis leave the same first-order trace: test both
        for a, b in (("rate_dependence", "dead_time"), ("dead_time", "rate_dependence")):
            if a in fired and b not in fired:
                fired[b] = list(fired[a])
        cands = [c for c in allowed if c in fired and c not in have]
        if not cands:
            break
        hints: dict[str, Any] = {}
        for tt in tests:
            hints.update(tt.detail)
        hints["lag"] = hints.get("lag_samples", 0)
        # screen every candidate cheaply, search the parameters of the most promising (up to 3,
        # those whose screening error is within 1.5x of the best one)
        screens = {c: _effects.screen_effect(eng, current.spec, c, hints) for c in cands}
        order = sorted(cands, key=lambda c: screens[c].inner_rmse)
        fits = dict(screens)
        best_screen = screens[order[0]].inner_rmse
        promising = [c for c in order if screens[c].inner_rmse <= 1.5 * best_screen][:3]
        if added:
            # after the first effect, search only what the screening already shows to pay off
            promising = [c for c in promising if screens[c].inner_rmse < current.inner_rmse * (1.0 - 0.5 * margin)]
        for c in promising:
            full = _effects.fit_effect(eng, current.spec, c, hints)
            if full.inner_rmse < fits[c].inner_rmse:
                fits[c] = full
        ranked = sorted(cands, key=lambda c: fits[c].inner_rmse)
        round_info: dict[str, Any] = {"candidates": {}, "chosen": None}
        chosen: Optional[str] = None
        for c in ranked:
            ev = fits[c]
            h = _rmse(y[hold], ev.y_hat[hold])
            ok_inner = ev.inner_rmse < current.inner_rmse * (1.0 - 0.5 * margin)
            ok_hold = h < cur_hold * (1.0 - margin)
            round_info["candidates"][c] = {
                "screen_inner_rmse": screens[c].inner_rmse,
                "inner_rmse": ev.inner_rmse,
                "holdout_rmse": h,
                "evidence": [tt.evidence for tt in fired[c]],
                "kept": bool(ok_inner and ok_hold and chosen is None),
            }
            # rank order decides; the first that pays off on both checks is kept
            if chosen is None and ok_inner and ok_hold:
                chosen = c
        round_info["chosen"] = chosen
        round_info["inner_rmse_before"] = current.inner_rmse
        round_info["holdout_rmse_before"] = cur_hold
        rounds.append(round_info)
        if chosen is None:
            break
        ev = fits[chosen]
        h = _rmse(y[hold], ev.y_hat[hold])
        evidence = {
            "tests": {tt.name: tt.to_dict() for tt in fired[chosen]},
            "inner_rmse_before": current.inner_rmse,
            "inner_rmse_after": ev.inner_rmse,
            "holdout_rmse_before": cur_hold,
            "holdout_rmse_after": h,
            "rank": 1 + ranked.index(chosen),
        }
        added.append(Effect(chosen, _effects.effect_params(ev, chosen, fs), evidence))
        current, cur_hold = ev, h
        _, tests = _diagnose.diagnose(u, y, current.y_hat, fs, n_fit)

    # the extended model must never be worse than the base on the held-out part
    if cur_hold > rmse_base:  # pragma: no cover - every kept effect lowered it; kept as a guard
        current, cur_hold, added = base, rmse_base, []
        _, tests = _diagnose.diagnose(u, y, current.y_hat, fs, n_fit)

    ii, jj = np.tril_indices(n_grid)
    base_info = {
        "n_grid": n_grid,
        "u_min": base.u_min + u_centre,
        "u_max": base.u_max + u_centre,
        "sign": base.sign,
        "penalty": base.solution.lam,
        "offset": float(base.solution.c[0]),
        "reversible": float(base.solution.c[1]),
        "density_total": float(base.solution.w.sum()),
        "density": base.solution.w.tolist(),
        "inner_rmse": base.inner_rmse,
    }
    return FitResult(
        effects=tuple(added),
        rmse_before=rmse_base,
        rmse_after=cur_hold,
        holdout_start=n_fit,
        holdout_start_s=n_fit / fs,
        fs=fs,
        t=np.arange(T) / fs,
        u=u,
        y=y,
        y_base=base.y_hat,
        y_model=current.y_hat,
        noise_std=sigma,
        tests_before=tests_before,
        tests_after=tests,
        rounds=tuple(_jsonable(r) for r in rounds),
        base=base_info,
        uses_native_basis=uses_native_basis(),
    )
