"""`model.fit`'s three parts: nothing that decides the model reads the held-out part; loops of
either orientation.

The held-out samples of y are replaced (by noise, by a large offset, by another plant's output)
and the whole decision must stay the same: effects and their parameters, partial effects, the
generic components, the rounds, the verdict, the noise level, the tests and every fit-part
prediction, bitwise. A leak anywhere (a guard, a stopping rule, a penalty, the grid) changes one
of them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from phaserkit import model

from test_model_synthetic import FS, excitation, hysteresis, make_case


def _decisions(res: model.FitResult) -> dict:
    d = res.to_dict()
    keep = ("effects", "effect_details", "partial_effects", "generic", "rounds", "generic_rounds", "tests_before",
            "tests_named", "tests_after", "noise_std", "base", "holdout_start", "orientation", "output")
    out = {k: d[k] for k in keep}
    # the effects' evidence carries the held-out RMSE they reach: computed for the report only
    for e in out["effect_details"] + out["partial_effects"]:
        e["evidence"] = {k: v for k, v in e["evidence"].items() if not k.startswith("holdout_")}
    out["verdict"] = d["verdict"]
    out["unexplained"] = d["unexplained"]
    return out


@pytest.mark.parametrize("effect, seed", [("creep", 11), ("drift", 12), ("dead_time", 13), ("none", 14)])
@pytest.mark.parametrize("replacement", ["noise", "offset"])
def test_held_out_samples_decide_nothing(effect: str, seed: int, replacement: str) -> None:
    u, y, _ = make_case(effect, seed)
    a = model.fit(u, y, FS)
    h = a.holdout_start
    y2 = y.copy()
    rng = np.random.default_rng(seed + 100)
    span = float(np.ptp(y))
    if replacement == "noise":
        y2[h:] = 3.0 * span * rng.standard_normal(y.size - h)
    else:
        y2[h:] += 10.0 * span
    b = model.fit(u, y2, FS)
    assert _decisions(a) == _decisions(b)
    assert np.array_equal(a.y_model[:h], b.y_model[:h])
    assert np.array_equal(a.y_base[:h], b.y_base[:h])
    # the predictions over the held-out part are the model's, so they do not change either
    assert np.array_equal(a.y_model[h:], b.y_model[h:])
    # and the held-out error is the only thing that does (the check above is not vacuous)
    assert a.rmse_after != b.rmse_after


def _plant(seed: int, n_sign: float, rev: float, noise: float = 0.003) -> tuple[np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    u = excitation(rng)
    y = n_sign * hysteresis(rng).process(u) + rev * u
    span = float(np.ptp(y))
    return u, y + noise * span * rng.standard_normal(u.size), noise * span


@pytest.mark.parametrize("seed", [21, 22])
@pytest.mark.parametrize(
    "hyst_sign, rev, orientation, output",
    [
        (1.0, 0.3, "counterclockwise", "lags"),  # a transducer: the output lags
        (-1.0, 2.0, "clockwise", "leads"),  # force against displacement: the output leads
        (-1.0, -0.3, "clockwise", "lags"),  # an inverting transducer: lags, with a negative gain
    ],
)
def test_either_orientation_is_fitted(seed: int, hyst_sign: float, rev: float, orientation: str, output: str) -> None:
    u, y, noise = _plant(seed, hyst_sign, rev)
    res = model.fit(u, y, FS, effects="none")
    assert (res.base["orientation"], res.base["output"]) == (orientation, output)
    # the loops are modelled, not a line through them: near the noise floor on unseen data
    assert res.rmse_before < 2.0 * noise, (res.rmse_before, noise)
    # a line through the loops (no hysteresis) misses by far more
    n = res.holdout_start
    X = np.stack([np.ones(n), u[:n]], axis=1)
    c = np.linalg.lstsq(X, y[:n], rcond=None)[0]
    line = c[0] + c[1] * u[n:]
    assert np.sqrt(np.mean((y[n:] - line) ** 2)) > 3.0 * res.rmse_before


def _boucwen_swapped(d: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """Bouc-Wen benchmark's sine sweep below its resonance, displacement in and force out: the
    hysteretic restoring force leads the displacement (a clockwise loop)."""
    z = np.load(d / "boucwen_benchmark" / "boucwen.npz")
    n = 30000  # 40 s, 18.5-24 Hz
    return z["y_test_sinesweep_m"][:n].astype(float), z["u_test_sinesweep_N"][:n].astype(float), float(z["fs_Hz"])


def test_real_clockwise_record_is_fitted(shared_data: Path) -> None:
    u, y, fs = _boucwen_swapped(shared_data)
    res = model.fit(u, y, fs, effects="none")
    span = float(np.ptp(y))
    assert res.base["orientation"] == "clockwise" and res.base["output"] == "leads"
    # measured 2.2 % of the span (a counterclockwise model: 7.6 %)
    assert res.rmse_before < 0.04 * span
