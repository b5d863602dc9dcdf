"""What `phaserkit.model.fit` returns: the effects added and the fit's outcome, JSON-safe.

`Effect`, `FitResult` and `HoldoutLoops` (what :meth:`FitResult.holdout_loops` returns) are
re-exported as ``phaserkit.model.Effect``, ... ; `jsonable` turns a report (nested dicts, NumPy scalars and arrays,
infinities) into values `json.dump` accepts with ``allow_nan=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from .._validate import integer

__all__ = ["Effect", "FitResult", "HoldoutLoops", "jsonable"]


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
class HoldoutLoops:
    """The held-out part's loops and how open the models' loops are (:meth:`FitResult.holdout_loops`).

    Attributes
    ----------
    loops : int
        Steady loops cut from the held-out part (the start-up part-loop left out).
    startup : int
        Start-up part-loops left out (0 or 1).
    M_a_measured, M_a_base, M_a_model : float or None
        Median over those loops of the mean loop distance M_a of the measured output, of the
        base model's and of the final model's; None when no steady loop was cut.
    """

    loops: int
    startup: int
    M_a_measured: Optional[float] = None
    M_a_base: Optional[float] = None
    M_a_model: Optional[float] = None

    def to_dict(self) -> dict[str, Any]:
        """``{"loops", "startup"}`` and, when there are loops, the three medians (the
        ``"holdout_loops"`` entry of ``phaserkit fit --json``)."""
        out: dict[str, Any] = {"loops": self.loops, "startup": self.startup}
        if self.loops:
            out.update(M_a_measured=self.M_a_measured, M_a_base=self.M_a_base, M_a_model=self.M_a_model)
        return out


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
        density weights (lower triangle, row-major) and their sum, and ``u_centre``:
        ``y_base = offset + reversible * (u - u_centre) + sign * P(u)`` with ``P`` the operator
        ``Preisach.from_density(W, u_min, u_max)`` of that density.
    uses_native_basis : bool
        Whether the cell basis came from ``phaserkit.preisach.relay_basis``.
    verdict : str
        ``"explained"`` when no residual test fires on the final model and the named effects
        needed no help, ``"unexplained"`` otherwise (:func:`.verdict.judge`).
    unexplained : tuple of dict
        What is left: the tests that still fired after the named effects (statistic, threshold,
        evidence, where), the generic components and the partial effects.
    partial_effects : tuple of Effect
        Effects in the model whose name the tests do not support (``evidence["reason"]``).
    components : tuple of Component
        Structure-agnostic components of the residual (:mod:`.generic`), in order.
    tests_named : tuple of ResidualTest
        Residual tests on the model with the named effects, before the generic stage.
    generic_rounds : tuple of dict
        Every generic candidate tried, per round (JSON-safe).
    y_named : ndarray or None
        The prediction of the model with the named effects only (`y_model` adds the components).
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
    verdict: str = "explained"
    unexplained: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    partial_effects: tuple[Effect, ...] = ()
    components: tuple[Any, ...] = ()
    tests_named: tuple[Any, ...] = field(default=(), repr=False)
    generic_rounds: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    y_named: Optional[np.ndarray] = field(default=None, repr=False)

    @property
    def effect_names(self) -> tuple[str, ...]:
        """Names of the effects added, in order."""
        return tuple(e.name for e in self.effects)

    def holdout_loops(self, n: int = 100) -> HoldoutLoops:
        """The held-out part's loops and the median M_a of the measured, base and final outputs over them.

        The loops are cut by :func:`phaserkit.measures.loops` (as every command cuts them) from
        the held-out input; the same cuts serve each output, so the three medians compare how
        open the models' loops are against the measured ones. Reported only: the fit never sees
        it (the held-out part decides nothing).

        Parameters
        ----------
        n : int
            Segments per path for M_a (:func:`phaserkit.measures.loop_distance`), >= 1.

        Returns
        -------
        HoldoutLoops

        Examples
        --------
        >>> import numpy as np
        >>> from phaserkit import model
        >>> t = np.arange(6000) / 200.0
        >>> u = np.sin(2 * np.pi * 0.5 * t)
        >>> hl = model.fit(u, np.tanh(2 * u), 200.0, effects="none").holdout_loops()
        >>> hl.loops, hl.startup
        (4, 0)
        """
        from .. import measures

        n = integer(n, "n", minimum=1)
        h = slice(self.holdout_start, None)
        u = np.asarray(self.u[h], float)
        if u.shape[0] < 3:
            return HoldoutLoops(loops=0, startup=0)
        # the cuts depend on u alone: the same loops for every output (a short record's single
        # cycle is rotated, so its samples come from the cutter, not by index); the measured
        # output's marks the start-up loop
        measured, base, final = (measures.loops(u, np.asarray(y[h], float))
                                 for y in (self.y, self.y_base, self.y_model))
        keep = [i for i, lp in enumerate(measured) if not lp.startup]
        if not keep:
            return HoldoutLoops(loops=0, startup=len(measured))

        def median(got: list) -> float:
            return float(np.median([got[i].distance(n, mean=True) for i in keep]))

        return HoldoutLoops(loops=len(keep), startup=len(measured) - len(keep), M_a_measured=median(measured),
                            M_a_base=median(base), M_a_model=median(final))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe report (no per-sample arrays; see :meth:`holdout_loops` for the held-out loops)."""
        return jsonable(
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
                "verdict": self.verdict,
                "unexplained": list(self.unexplained),
                "orientation": self.base.get("orientation"),
                "output": self.base.get("output"),
                "partial_effects": [{"name": e.name, "params": e.params, "evidence": e.evidence} for e in self.partial_effects],
                "generic": [c.to_dict() for c in self.components],
                "tests_named": {tt.name: tt.to_dict() for tt in self.tests_named},
                "generic_rounds": list(self.generic_rounds),
            }
        )


def jsonable(x: Any) -> Any:
    """`x` with NumPy values made plain, dict keys made str and infinities spelt 'inf'/'-inf' (NaN: None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x
