"""`fit`: check the record, fit the base model, add the effects the residual points to.

The record is split once: the first ``1 - holdout`` of it is the fit part (its tail is the inner
validation part that ranks candidates, see :mod:`.basis`), the last `holdout` fraction is seen by
no fit and decides only whether an effect is kept (:mod:`.selection`).
"""

from __future__ import annotations

from typing import Any, Sequence, Union

import numpy as np

from .._validate import as_1d, integer, positive, real
from .basis import blas_single_thread, uses_native_basis
from .diagnosis import diagnose
from .effects import EFFECTS
from .result import FitResult, jsonable
from .selection import rmse, select_effects
from .structure import Engine, Spec

__all__ = ["MIN_SAMPLES", "MAX_MAGNITUDE", "fit"]

MIN_SAMPLES = 200
# Largest magnitude of a sample: squares and Gram matrices of the record must stay finite.
MAX_MAGNITUDE = 1e100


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
    with blas_single_thread():
        return _fit(u, y, fs, holdout, effects, n_grid, margin, max_effects)


def _fit(
    u: Any, y: Any, fs: Any, holdout: Any, effects: Union[str, Sequence[str]], n_grid: int, margin: float, max_effects: int
) -> FitResult:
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
    eng = Engine(u - u_centre, y, fs, n_fit, n_grid)
    base = eng.evaluate(Spec())
    eng.sign, eng.lam = base.sign, base.solution.lam
    hold = slice(n_fit, T)
    rmse_base = rmse(y[hold], base.y_hat[hold])

    sigma, tests_before = diagnose(u, y, base.y_hat, fs, n_fit)
    sel = select_effects(eng, base, tests_before, u, allowed, margin=margin, max_effects=max_effects)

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
        effects=sel.effects,
        rmse_before=rmse_base,
        rmse_after=sel.holdout_rmse,
        holdout_start=n_fit,
        holdout_start_s=n_fit / fs,
        fs=fs,
        t=np.arange(T) / fs,
        u=u,
        y=y,
        y_base=base.y_hat,
        y_model=sel.final.y_hat,
        noise_std=sigma,
        tests_before=tests_before,
        tests_after=sel.tests,
        rounds=tuple(jsonable(r) for r in sel.rounds),
        base=base_info,
        uses_native_basis=uses_native_basis(),
    )
