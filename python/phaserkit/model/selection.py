"""Forward selection of effects: which effect the residual tests point to is fitted, ranked and kept.

Each round fits every effect a fired residual test points to, ranks them by their inner-validation
error (the tail of the fit part) and keeps the best one only when it also lowers the held-out
error by the margin; the residual tests are then run again on the extended model. Rounds stop when
no test fires, no candidate pays off or `max_effects` are in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .diagnosis import ResidualTest, diagnose
from .effects import effect_params, fit_effect, screen_effect
from .result import Effect
from .structure import Engine, Evaluation

__all__ = ["Selection", "rmse", "select_effects"]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root mean square of ``a - b``."""
    return float(np.sqrt(np.mean((a - b) ** 2)))


@dataclass(frozen=True)
class Selection:
    """Outcome of `select_effects`.

    Attributes
    ----------
    final : Evaluation
        The final model (the base model when nothing was kept).
    holdout_rmse : float
        Its RMSE on the held-out part.
    effects : tuple of Effect
        Effects kept, in order.
    rounds : tuple of dict
        Every candidate tried in every round with its scores (not yet JSON-safe).
    tests : tuple of ResidualTest
        The residual tests on the final model (fit part only).
    """

    final: Evaluation
    holdout_rmse: float
    effects: tuple[Effect, ...]
    rounds: tuple[dict[str, Any], ...]
    tests: tuple[ResidualTest, ...]


def select_effects(
    engine: Engine,
    base: Evaluation,
    tests: tuple[ResidualTest, ...],
    u: np.ndarray,
    allowed: tuple[str, ...],
    *,
    margin: float,
    max_effects: int,
) -> Selection:
    """Add effects to `base` round by round while they pay off on unseen data.

    Parameters
    ----------
    engine : Engine
        The record (output, sample rate, fit part) and its cached bases.
    base : Evaluation
        The base model; `tests` are the residual tests on it.
    u : ndarray
        The record's input as given (the engine holds it centred), for the residual tests.
    allowed : tuple of str
        Effects that may be added.
    margin : float
        Relative drop of the held-out RMSE an effect must bring to be kept.
    max_effects : int
        Upper bound on the number of effects added.
    """
    y, fs, n_fit = engine.y, engine.fs, engine.n_fit
    hold = slice(n_fit, engine.T)
    rmse_base = rmse(y[hold], base.y_hat[hold])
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
        screens = {c: screen_effect(engine, current.spec, c, hints) for c in cands}
        order = sorted(cands, key=lambda c: screens[c].inner_rmse)
        fits = dict(screens)
        best_screen = screens[order[0]].inner_rmse
        promising = [c for c in order if screens[c].inner_rmse <= 1.5 * best_screen][:3]
        if added:
            # after the first effect, search only what the screening already shows to pay off
            promising = [c for c in promising if screens[c].inner_rmse < current.inner_rmse * (1.0 - 0.5 * margin)]
        for c in promising:
            full = fit_effect(engine, current.spec, c, hints)
            if full.inner_rmse < fits[c].inner_rmse:
                fits[c] = full
        ranked = sorted(cands, key=lambda c: fits[c].inner_rmse)
        round_info: dict[str, Any] = {"candidates": {}, "chosen": None}
        chosen: Optional[str] = None
        for c in ranked:
            ev = fits[c]
            h = rmse(y[hold], ev.y_hat[hold])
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
        h = rmse(y[hold], ev.y_hat[hold])
        evidence = {
            "tests": {tt.name: tt.to_dict() for tt in fired[chosen]},
            "inner_rmse_before": current.inner_rmse,
            "inner_rmse_after": ev.inner_rmse,
            "holdout_rmse_before": cur_hold,
            "holdout_rmse_after": h,
            "rank": 1 + ranked.index(chosen),
        }
        added.append(Effect(chosen, effect_params(ev, chosen, fs), evidence))
        current, cur_hold = ev, h
        _, tests = diagnose(u, y, current.y_hat, fs, n_fit)

    # the extended model must never be worse than the base on the held-out part
    if cur_hold > rmse_base:  # pragma: no cover - every kept effect lowered it; kept as a guard
        current, cur_hold, added = base, rmse_base, []
        _, tests = diagnose(u, y, current.y_hat, fs, n_fit)

    return Selection(current, cur_hold, tuple(added), tuple(rounds), tests)
