"""The fit's verdict: is the residual explained by the named effects, and which way do loops run?

`judge` says ``"explained"`` only when no residual test fires on the final model and nothing was
needed beyond the named effects the tests supported; every test that fired after the named
effects, every generic component and every effect that could not be claimed is listed in
``unexplained`` with its evidence. `orientation` reads the base model's sign as the loops'
direction, which tells a phaser design whether the plant asks for a lead or a lag.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .diagnosis import ResidualTest

__all__ = ["VERDICTS", "judge", "orientation"]

VERDICTS = ("explained", "unexplained")


def _test_entry(tt: ResidualTest) -> dict[str, Any]:
    return {
        "test": tt.name,
        "statistic": float(tt.statistic),
        "threshold": float(tt.threshold),
        "evidence": tt.evidence,
        "where": tt.detail.get("where", {}),
        "points_to": tt.candidate,
    }


def _fires(tt: ResidualTest) -> bool:
    return bool(tt.significant) and not tt.detail.get("report_only", False)


def judge(
    tests_named: Sequence[ResidualTest],
    tests_final: Sequence[ResidualTest],
    components: Sequence[Any],
    partial: Sequence[Any],
    *,
    margin: float,
) -> tuple[str, list[dict[str, Any]]]:
    """The verdict and the list of what is left unexplained.

    Parameters
    ----------
    tests_named : sequence of ResidualTest
        Residual tests on the model with the named effects (before the generic stage).
    tests_final : sequence of ResidualTest
        Residual tests on the final model (after the generic stage).
    components : sequence of Component
        Generic components kept (structure no named effect accounts for).
    partial : sequence of Effect
        Effects in the model that could not be claimed.
    margin : float
        The fit's margin (what a generic component had to remove to be kept).

    Returns
    -------
    verdict : str
        ``"explained"`` or ``"unexplained"``.
    unexplained : list of dict
        One entry per test that fired on the named-effects model or fires on the final model
        (``test``, ``statistic``, ``threshold``, ``evidence``, ``where``, and ``after_generic``:
        the same test on the final model), per generic component (``component``) and per
        partial effect (``partial_effect``).
    """
    final = {tt.name: tt for tt in tests_final}
    out: list[dict[str, Any]] = []
    seen = set()
    for tt in tests_named:
        if _fires(tt) and tt.name not in seen:
            e = _test_entry(tt)
            f = final.get(tt.name)
            if f is not None:
                e["after_generic"] = {"statistic": float(f.statistic), "evidence": f.evidence, "fires": _fires(f)}
            out.append(e)
            seen.add(tt.name)
    for tt in tests_final:
        if _fires(tt) and tt.name not in seen:
            out.append({**_test_entry(tt), "after_generic": {"statistic": float(tt.statistic), "evidence": tt.evidence, "fires": True}})
    for c in components:
        before, after = c.selection_rmse_before, c.selection_rmse_after
        removed = math.sqrt(max(before * before - after * after, 0.0))
        needed = before * math.sqrt(max(1.0 - (1.0 - margin) ** 2, 0.0))
        out.append({
            "component": c.name,
            "structure": c.structure,
            "statistic": removed,
            "threshold": needed,
            "evidence": removed / needed if needed > 0 else math.inf,
            "where": c.params.get("where", {}) if isinstance(c.params, dict) else {},
            "share_removed": c.share_removed,
        })
    for e in partial:
        out.append({"partial_effect": e.name, "reason": e.evidence.get("reason", "")})
    return ("unexplained" if out else "explained"), out


def orientation(sign: float, density_total: float, u: np.ndarray, y_hat: np.ndarray) -> dict[str, Any]:
    """Which way the base model's loops run in the (u, y) plane, and whether the output lags.

    ``"counterclockwise"`` (sign +1: the hysteretic part lags the input) or ``"clockwise"``
    (sign -1: it leads), ``"none"`` when the fitted density is zero (no loop at all). The output
    lags when the hysteretic part has the sign of the overall slope (a phaser cancels it with a
    lead, phi > 0) and leads otherwise (a lag cancels it, phi < 0).
    """
    if not density_total > 0:
        return {"orientation": "none", "output": "neither"}
    du = u - u.mean()
    slope = float(du @ (y_hat - y_hat.mean()))
    lags = sign * slope > 0 if slope != 0 else sign > 0
    return {
        "orientation": "counterclockwise" if sign > 0 else "clockwise",
        "output": "lags" if lags else "leads",
    }
