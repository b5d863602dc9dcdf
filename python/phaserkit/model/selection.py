"""Forward selection of effects: which effect the residual tests point to is fitted, ranked and kept.

Each round fits every effect a fired residual test points to and ranks them by their error on
the selection part (the tail of the fit part, fitted on the part before it); the best one that
lowers that error by the margin enters the model. The residual tests are then run again on the
extended model. Rounds stop when no test fires, no candidate pays off or `max_effects` are in.
The held-out part is read by nothing here: it is scored once, at the end, by the caller.

An effect that enters is *claimed* (named in the result) only when the name is honest:

- its parameters make physical sense (`nonsense` says why not: such a candidate is dropped);
- after adding it, the tests that pointed to it fall below their thresholds and no other test
  starts firing;
- no structure-agnostic component (the `rival`, fitted on the same train part) explains the
  residual clearly better than it does.

Otherwise it stays in the model as *partial*: reported under its name with the reason, not
claimed, and the generic stage and the verdict take over what it leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from .diagnosis import ResidualTest, diagnose
from .effects import effect_params, fit_effect, screen_effect
from .result import Effect
from .structure import Engine, Evaluation

__all__ = ["Selection", "REPEATABLE", "RIVAL_TOLERANCE", "rmse", "fired_tests", "nonsense", "select_effects"]

#: Effects that may enter more than once (a second structural mode).
REPEATABLE = frozenset({"resonance"})
#: A named effect is claimed only when its selection RMSE is within this factor of what the best
#: structure-agnostic component reaches on the same residual.
RIVAL_TOLERANCE = 1.2

Rival = Callable[[np.ndarray], tuple[float, Optional[str]]]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root mean square of ``a - b``."""
    return float(np.sqrt(np.mean((a - b) ** 2)))


def fired_tests(tests: tuple[ResidualTest, ...]) -> list[ResidualTest]:
    """The tests that fire and count for a verdict (report-only tests left out)."""
    return [tt for tt in tests if tt.significant and not tt.detail.get("report_only", False)]


@dataclass(frozen=True)
class Selection:
    """Outcome of `select_effects`.

    Attributes
    ----------
    final : Evaluation
        The final model (the base model when nothing was kept).
    effects : tuple of Effect
        Effects claimed, in order.
    partial : tuple of Effect
        Effects in the model that could not be claimed (``evidence["reason"]`` says why).
    rounds : tuple of dict
        Every candidate tried in every round with its scores (not yet JSON-safe).
    tests : tuple of ResidualTest
        The residual tests on the final model (fit part only).
    stages : tuple of (str, Evaluation)
        Each effect that entered, in order, with the model it made (for the report's trace).
    """

    final: Evaluation
    effects: tuple[Effect, ...]
    partial: tuple[Effect, ...]
    rounds: tuple[dict[str, Any], ...]
    tests: tuple[ResidualTest, ...]
    stages: tuple[tuple[str, Evaluation], ...] = ()


def _gain(u: np.ndarray, y_hat: np.ndarray) -> float:
    """Least-squares slope of the model's output against the input (fit part)."""
    du = u - u.mean()
    return float(du @ (y_hat - y_hat.mean()) / max(float(du @ du), 1e-300))


def nonsense(name: str, params: dict[str, Any], *, gain: float, span: float) -> Optional[str]:
    """Why `params` of effect `name` make no physical sense, or None when they do.

    Creep continues a step in its own direction and is a fraction of the static response: its
    coefficients must sum to the gain's sign and stay below the gain. A drift must stay within
    twice the output's span over the fit part.
    """
    if name == "creep":
        # after a unit step of the input the bank adds g(t) = sum_k c_k (1 - exp(-t / tau_k)):
        # creep continues the step in the gain's direction, monotonically, by a fraction of it
        c = np.asarray(params["coefficients"], float)
        taus = np.asarray(params["time_constants_s"], float)
        t = np.concatenate([[0.0], np.geomspace(taus.min() / 10.0, 2.0 * taus.max(), 400)])
        g = (c[None, :] * -np.expm1(-t[:, None] / taus[None, :])).sum(axis=1) * np.sign(gain or 1.0)
        total = float(g[-1])
        if total <= 0:
            return f"creep would move the output {abs(total):.3g} against the step's direction (gain {gain:.3g})"
        if total > abs(gain):
            return f"creep would add {total / abs(gain):.3g} times the static gain after a step: creep is a fraction of it"
        back = float(np.sum(np.maximum(-np.diff(g), 0.0)))
        if back > 0.25 * total:
            # a bank whose terms cancel each other is a band filter, not a relaxation after a step
            return f"the creep response after a step is not monotonic (it moves back {back / total:.3g} times its rise)"
    if name == "resonance":
        z = float(params["zeta"])
        if z > 0.5:
            return f"a mode with damping {z:.3g} has no resonant peak: a lag, not a resonance"
        if z <= 0.004:
            return f"the mode's damping {z:.3g} sits at the search's bound: an undamped ringing fitted, not a mode"
    if name == "drift":
        x = np.linspace(-0.5, 0.5, 101)
        trend = sum(a * x ** (j + 1) for j, a in enumerate(params["coefficients"]))
        if float(np.ptp(trend)) > 2.0 * span:
            return f"the drift spans {float(np.ptp(trend)) / span:.3g} times the output's span over the fit part"
    return None


def _fired_by_candidate(tests: tuple[ResidualTest, ...], have: set[str]) -> dict[str, list[ResidualTest]]:
    fired: dict[str, list[ResidualTest]] = {}
    for tt in tests:
        if tt.significant and tt.candidate is not None:
            fired.setdefault(tt.candidate, []).append(tt)
    # a delay and a lag before the hysteresis leave the same first-order trace: test both
    for a, b in (("rate_dependence", "dead_time"), ("dead_time", "rate_dependence")):
        if a in fired and b not in fired:
            fired[b] = list(fired[a])
    # a second mode beside a fitted one leaves the trace of a lag or a delay (its phase), not a
    # peak of its own: a dynamic test then points to another mode too
    if "resonance" in have and "resonance" not in fired:
        dyn = fired.get("rate_dependence", []) + [t for t in fired.get("dead_time", []) if t not in fired.get("rate_dependence", [])]
        if dyn:
            fired["resonance"] = dyn
    return fired


def _honesty(own: set[str], risen: set[str], final: tuple[ResidualTest, ...]) -> Optional[str]:
    """Why the final tests do not support an effect's name, or None.

    `own`: the tests that pointed to the effect; `risen`: those that started firing when it
    entered. Judged on the model with every named effect in, so that two effects that mask each
    other's traces (two modes, creep and a delay) are judged together.
    """
    fires = fired_tests(final)
    still = [tt for tt in fires if tt.name in own]
    if still:
        return "its own test still fires: " + ", ".join(f"{tt.name} ({tt.evidence:.3g}x threshold)" for tt in still)
    up = [tt for tt in fires if tt.name in risen]
    if up:
        return "another test started firing with it: " + ", ".join(f"{tt.name} ({tt.evidence:.3g}x threshold)" for tt in up)
    return None


def select_effects(
    engine: Engine,
    base: Evaluation,
    tests: tuple[ResidualTest, ...],
    u: np.ndarray,
    allowed: tuple[str, ...],
    *,
    margin: float,
    max_effects: int,
    rival: Optional[Rival] = None,
) -> Selection:
    """Add effects to `base` round by round while they pay off on the selection part.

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
        Relative drop of the selection RMSE an effect must bring to enter.
    max_effects : int
        Upper bound on the number of effects added (claimed and partial).
    rival : callable, optional
        ``rival(y_train) -> (rmse, name)``: the selection RMSE the best structure-agnostic
        component reaches on top of a model whose train-part prediction is `y_train`, and its
        name. None: no comparison.
    """
    y, fs, n_fit = engine.y, engine.fs, engine.n_fit
    uf = u[:n_fit]
    span = float(np.ptp(y[:n_fit])) or 1.0
    current = base
    added: list[Effect] = []
    partial: list[Effect] = []
    rounds: list[dict[str, Any]] = []
    stages: list[tuple[str, Evaluation]] = []
    entered: list[tuple[str, dict[str, Any], dict[str, Any], set[str], set[str], Optional[str]]] = []
    while len(stages) < max_effects:
        have = set(current.spec.effects())
        fired = _fired_by_candidate(tests, have)
        cands = [c for c in allowed if c in fired and (c not in have or c in REPEATABLE)]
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
        if stages:
            # after the first effect, search only what the screening already shows to pay off
            promising = [c for c in promising if screens[c].inner_rmse < current.inner_rmse * (1.0 - 0.5 * margin)]
        for c in promising:
            full = fit_effect(engine, current.spec, c, hints)
            if full.inner_rmse < fits[c].inner_rmse:
                fits[c] = full
        ranked = sorted(cands, key=lambda c: fits[c].inner_rmse)
        round_info: dict[str, Any] = {"candidates": {}, "chosen": None, "inner_rmse_before": current.inner_rmse}
        gain = _gain(uf, current.y_hat[:n_fit])
        chosen: Optional[str] = None
        new_tests: tuple[ResidualTest, ...] = ()
        params: dict[str, Any] = {}
        for c in ranked:
            ev = fits[c]
            info: dict[str, Any] = {
                "screen_inner_rmse": screens[c].inner_rmse,
                "inner_rmse": ev.inner_rmse,
                "evidence": [tt.evidence for tt in fired[c]],
                "kept": False,
            }
            round_info["candidates"][c] = info
            if chosen is not None:
                continue
            if not ev.inner_rmse < current.inner_rmse * (1.0 - margin):
                info["rejected"] = f"lowers the selection RMSE by less than {margin:.0%}"
                continue
            params = effect_params(ev, c, fs)
            why = nonsense(c, params, gain=gain, span=span)
            if why is not None:
                info["rejected"] = why
                continue
            chosen = c
            info["kept"] = True
        round_info["chosen"] = chosen
        rounds.append(round_info)
        if chosen is None:
            break
        ev = fits[chosen]
        _, new_tests = diagnose(u, y, ev.y_hat, fs, n_fit)
        was = {tt.name for tt in fired_tests(tests)}
        risen = {tt.name for tt in fired_tests(new_tests)} - was
        rival_rmse, rival_name = (math.nan, None)
        beaten: Optional[str] = None
        if rival is not None:
            rival_rmse, rival_name = rival(engine.train_prediction(current))
            if ev.inner_rmse > RIVAL_TOLERANCE * rival_rmse:
                beaten = (
                    f"a structure-agnostic component ({rival_name}) explains the residual better: selection RMSE "
                    f"{rival_rmse:.4g} against {ev.inner_rmse:.4g}"
                )
        evidence: dict[str, Any] = {
            "tests": {tt.name: tt.to_dict() for tt in fired[chosen]},
            "inner_rmse_before": current.inner_rmse,
            "inner_rmse_after": ev.inner_rmse,
            "rank": 1 + ranked.index(chosen),
            "step": len(stages),
        }
        if rival is not None and not math.isnan(rival_rmse):
            evidence["rival"] = {"name": rival_name, "inner_rmse": rival_rmse}
        entered.append((chosen, params, evidence, {tt.name for tt in fired[chosen]}, risen, beaten))
        current, tests = ev, new_tests
        stages.append((chosen, ev))

    # names are judged once every named effect is in (see `_honesty`)
    for name, params, evidence, own, risen, beaten in entered:
        reason = beaten or _honesty(own, risen, tests)
        evidence["tests_after"] = {tt.name: tt.to_dict() for tt in tests if tt.name in own}
        if reason is None:
            added.append(Effect(name, params, evidence))
        else:
            partial.append(Effect(name, params, {**evidence, "reason": reason}))
        rounds[evidence["step"]]["claimed"] = reason is None
        if reason is not None:
            rounds[evidence["step"]]["reason"] = reason

    return Selection(current, tuple(added), tuple(partial), tuple(rounds), tests, tuple(stages))
