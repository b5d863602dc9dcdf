"""The effects `phaserkit.model` can add, and the search for each one's nonlinear parameters.

For every name in `EFFECTS`, `screen_effect` takes a cheap first look (a few structures placed by
the residual tests' hints), `fit_effect` searches its parameters on the inner validation score
(:class:`.structure.Engine`), and `effect_params` reads them back in the project's units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .._search import golden_section
from .structure import Engine, Evaluation, Spec

__all__ = ["EFFECTS", "Search", "screen_effect", "fit_effect", "effect_params"]

EFFECTS = ("creep", "drift", "rate_dependence", "dead_time", "resonance", "saturation")


# --- one-dimensional searches over an effect's nonlinear parameter


@dataclass
class Search:
    """Book-keeping of a search: every structure tried with its inner score."""

    engine: Engine
    tried: dict[Spec, Evaluation] = field(default_factory=dict)

    def score(self, spec: Spec) -> float:
        if spec not in self.tried:
            self.tried[spec] = self.engine.evaluate(spec)
        return self.tried[spec].inner_rmse

    def best(self) -> Evaluation:
        return min(self.tried.values(), key=lambda e: e.inner_rmse)


def _int_search(S: "Search", make: Callable[[int], Spec], lo: int, hi: int) -> None:
    """Minimise over the integers in [lo, hi] (unimodal near the optimum): coarse grid, then
    every integer between the neighbours of the best point."""
    grid = np.unique(np.round(np.geomspace(max(lo, 1), max(hi, 1), 14)).astype(int))
    sc = [S.score(make(int(d))) for d in grid]
    k = int(np.argmin(sc))
    a, b = int(grid[max(k - 1, 0)]), int(grid[min(k + 1, len(grid) - 1)])
    while b - a > 12:  # ternary steps on integers (integer lags; the float searches are golden) until the bracket is small
        m1, m2 = a + (b - a) // 3, b - (b - a) // 3
        if S.score(make(m1)) < S.score(make(m2)):
            b = m2
        else:
            a = m1
    for d in range(a, b + 1):
        S.score(make(d))


def _with_mode(current: Spec, f_hz: float, zeta: float) -> Spec:
    """`current` with one more resonance mode (f_hz, zeta) in cascade."""
    return replace(current, modes=current.modes + ((f_hz, zeta),))


def _creep_taus(fs: float, dur: float, k: int = 6) -> tuple[float, ...]:
    tmin = max(5.0 / fs, dur / 2000.0)
    return tuple(float(x) for x in np.geomspace(tmin, dur / 2.0, k))


def screen_effect(engine: Engine, current: Spec, name: str, hint: dict[str, Any]) -> Evaluation:
    """A cheap first look at effect `name`: a few structures placed by the tests' hints."""
    S = Search(engine)
    fs, dur = engine.fs, engine.n_fit / engine.fs
    lag_s = float(hint.get("tau_hint_s", 0.0) or 0.0)
    if name == "drift":
        S.score(replace(current, drift_degree=1))
    elif name == "creep":
        S.score(replace(current, creep_taus_s=_creep_taus(fs, dur)))
    elif name == "rate_dependence":
        # the first-order hint (small lags) and a coarse look over slow ones (thermal lags)
        taus = {max(lag_s, 0.5 / fs), 2.0 * max(lag_s, 0.5 / fs)}
        taus |= {float(x) for x in np.geomspace(10.0 / fs, max(dur / 4.0, 20.0 / fs), 3)}
        for tau in sorted(taus):
            S.score(replace(current, rate_tau_s=float(tau)))
    elif name == "dead_time":
        # the delay that removes the residual is sharp when the excitation holds fast content:
        # look at every integer near the cross-correlation peaks and near the first-order hint
        centres = {int(round(lag_s * fs)), *(int(x) for x in hint.get("peak_lags", [])), int(hint.get("lag_samples", 1) or 1)}
        ds = {d for c in centres for d in range(c - 3, c + 4) if d >= 1}
        ds |= {int(x) for x in np.geomspace(2, max(engine.n_fit // 8, 3), 3)}
        for d in sorted(ds):
            S.score(replace(current, delay=current.delay + int(d)))
    elif name == "resonance":
        freqs = [f for f in hint.get("peaks_hz", []) if 0 < f < 0.45 * fs][:2] or [0.1 * fs]
        for f0 in freqs:
            for z in (0.03, 0.1):
                S.score(_with_mode(current, float(f0), z))
        if current.modes:
            # another mode beside a fitted one shows no peak of its own: look over the band
            for f0 in np.geomspace(max(2.0 / dur, 0.001 * fs), 0.4 * fs, 6):
                S.score(_with_mode(current, float(f0), 0.05))
    elif name == "saturation":
        y = engine.y[: engine.n_fit]
        span = float(np.ptp(y))
        S.score(replace(current, saturation=(float(y.min()) - 0.05 * span, float(y.max()) + 0.05 * span)))
    else:
        raise ValueError(f"effects: unknown effect {name!r}; allowed: {', '.join(EFFECTS)}")
    return S.best()


def fit_effect(engine: Engine, current: Spec, name: str, hint: dict[str, Any]) -> Evaluation:
    """Best structure `current` + effect `name`: nonlinear parameters searched on the inner score
    (penalty fixed at the engine's), then the penalty chosen again for the winner."""
    S = Search(engine)
    fs, dur = engine.fs, engine.n_fit / engine.fs
    if name == "drift":
        for deg in (1, 2):
            S.score(replace(current, drift_degree=deg))
    elif name == "creep":
        for k in (4, 6, 8):
            S.score(replace(current, creep_taus_s=_creep_taus(fs, dur, k)))
    elif name == "rate_dependence":
        lo, hi = math.log(0.5 / fs), math.log(max(dur / 4.0, 2.0 / fs))
        grid = np.linspace(lo, hi, 8)
        sc = [S.score(replace(current, rate_tau_s=float(math.exp(x)))) for x in grid]
        k = int(np.argmin(sc))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        golden_section(lambda x: S.score(replace(current, rate_tau_s=float(math.exp(x)))), a, b, 5)
    elif name == "dead_time":
        dmax = max(2, engine.n_fit // 8, int(hint.get("max_lag", 0) or 0))
        dmax = min(dmax, engine.n_fit // 4)
        _int_search(S, lambda d: replace(current, delay=current.delay + d), 1, dmax)
        # and the neighbourhoods of the cross-correlation peaks (the optimum can be one sample wide)
        for c in hint.get("peak_lags", []):
            for d in range(int(c) - 4, int(c) + 5):
                if d >= 1:
                    S.score(replace(current, delay=current.delay + d))
    elif name == "resonance":
        freqs = [f for f in hint.get("peaks_hz", []) if 0 < f < 0.45 * fs][:2]
        band = list(np.geomspace(max(2.0 / dur, 0.001 * fs), 0.4 * fs, 6))
        if not freqs:
            freqs = band
        for f0 in freqs:
            for z in (0.01, 0.05, 0.2):
                S.score(_with_mode(current, float(f0), z))
        if current.modes:
            # a further mode: one damping over the band, the golden sections below refine it
            for f0 in band:
                S.score(_with_mode(current, float(f0), 0.05))
        best_modes = S.best().spec.modes
        f0, z0 = best_modes[-1] if len(best_modes) > len(current.modes) else (freqs[0], 0.1)
        width = max(3 * z0, 0.02)
        f1 = golden_section(lambda x: S.score(_with_mode(current, float(x), z0)), f0 * (1 - width), f0 * (1 + width), 4).x
        zl = golden_section(
            lambda x: S.score(_with_mode(current, f1, float(math.exp(x)))), math.log(0.003), math.log(0.7), 5
        ).x
        z1 = float(math.exp(zl))
        width = max(2 * z1, 0.005)
        golden_section(lambda x: S.score(_with_mode(current, float(x), z1)), f1 * (1 - width), f1 * (1 + width), 3)
    elif name == "saturation":
        y = engine.y[: engine.n_fit]
        lo, hi = float(y.min()), float(y.max())
        span = hi - lo
        for m in (0.02, 0.05, 0.15, 0.4):
            S.score(replace(current, saturation=(lo - m * span, hi + m * span)))
    else:
        raise ValueError(f"effects: unknown effect {name!r}; allowed: {', '.join(EFFECTS)}")
    best = S.best()
    again = engine.evaluate(best.spec, lam="search")
    return again if again.inner_rmse < best.inner_rmse else best


def effect_params(ev: Evaluation, name: str, fs: float) -> dict[str, Any]:
    """The parameters of effect `name` in a fitted structure, in the project's units."""
    spec, sol, names = ev.spec, ev.solution, ev.columns
    coef = dict(zip(names, (float(c) for c in sol.c)))
    if name == "creep":
        return {
            "time_constants_s": list(spec.creep_taus_s),
            "coefficients": [coef[f"creep_{t:.4g}s"] for t in spec.creep_taus_s],
        }
    if name == "drift":
        return {
            "degree": spec.drift_degree,
            "coefficients": [coef[f"drift_t^{j}"] for j in range(1, spec.drift_degree + 1)],
            "note": "y += sum_j a_j ((t - t_c)/T_fit)^j, t_c = middle of the fit part",
        }
    if name == "rate_dependence":
        tau = float(spec.rate_tau_s or 0.0)
        return {"time_constant_s": tau, "corner_hz": 1.0 / (2 * math.pi * tau) if tau > 0 else math.inf}
    if name == "dead_time":
        return {"delay_samples": spec.delay, "delay_s": spec.delay / fs}
    if name == "resonance":
        # the mode this instance added: the newest one (an effect may be added more than once)
        f, z = spec.modes[-1] if spec.modes else (math.nan, math.nan)
        return {"f_hz": f, "zeta": z}
    if name == "saturation":
        lo, hi = spec.saturation or (math.nan, math.nan)
        return {"lo": lo, "hi": hi}
    raise ValueError(name)  # pragma: no cover
