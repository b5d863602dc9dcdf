"""`phaserkit.model.fit`: input checks, the fit on small records, the report's shape (the solver and
the basis: test_model_basis.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from phaserkit import model

from _tolerance import assert_close_to_peak  # noqa: E402


def _record(n: int = 3000, fs: float = 100.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    u = np.sin(2 * np.pi * 0.5 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.05 * t))
    y = np.tanh(2 * u) + 0.3 * u + 0.01 * rng.standard_normal(n)
    return u, y


# --- bad input: ValueError naming the argument --------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"u": np.sin(np.arange(50.0)), "y": np.zeros(50)}, "too short"),
        ({"u": np.ones(3000)}, "constant"),
        ({"y": np.zeros(2999)}, "y: expected 3000 samples"),
        ({"holdout": 0.0}, "holdout"),
        ({"holdout": 0.9}, "holdout"),
        ({"holdout": -0.2}, "holdout"),
        ({"holdout": 1.5}, "holdout"),
        ({"fs": 0.0}, "fs"),
        ({"effects": "wobble"}, "effects"),
        ({"effects": ["drift", "wobble"]}, r"effects\[1\]"),
    ],
)
def test_bad_input_raises_value_error(kwargs: dict, match: str) -> None:
    u, y = _record()
    args = {"u": u, "y": y, "fs": 100.0, "holdout": 0.3}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        model.fit(args.pop("u"), args.pop("y"), args.pop("fs"), **args)


@pytest.mark.parametrize("which", ["u", "y"])
def test_nan_is_named_with_its_index(which: str) -> None:
    u, y = _record()
    bad = (u if which == "u" else y).copy()
    bad[123] = np.nan
    with pytest.raises(ValueError, match=rf"{which}\[123\]"):
        model.fit(bad if which == "u" else u, bad if which == "y" else y, 100.0)


def test_input_arrays_are_left_untouched() -> None:
    u, y = _record()
    u0, y0 = u.copy(), y.copy()
    model.fit(u, y, 100.0, effects="none")
    assert np.array_equal(u, u0) and np.array_equal(y, y0)


# --- the fit ------------------------------------------------------------------------------------


def test_base_model_reproduces_a_preisach_plant_on_unseen_data() -> None:
    from phaserkit import Preisach

    rng = np.random.default_rng(2)
    fs = 100.0
    t = np.arange(5000) / fs
    u = np.sin(2 * np.pi * 0.4 * t) * (0.3 + 0.7 * np.abs(np.sin(2 * np.pi * 0.021 * t)))
    a, b = rng.uniform(-1, 1, 2000), rng.uniform(-1, 1, 2000)
    op = Preisach.from_relays(np.maximum(a, b), np.minimum(a, b), np.full(2000, 1 / 2000))
    y = 2.0 * op.process(u) + 0.5 * u + 0.3
    noise = 0.01
    y = y + noise * rng.standard_normal(u.size)
    res = model.fit(u, y, fs, effects="none")
    span = float(np.ptp(y))
    assert res.rmse_before < 0.02 * span
    assert res.effects == ()
    assert res.rmse_after == res.rmse_before
    # the prediction is the model's, not the data: its error is not zero
    assert res.rmse_before > 0.5 * noise


def test_negative_gain_is_fitted() -> None:
    u, y = _record()
    res = model.fit(u, -y, 100.0, effects="none")
    pos = model.fit(u, y, 100.0, effects="none")
    assert res.rmse_before < 0.05
    # both signs are tried on the selection part: the mirrored record gets the mirrored model
    assert res.base["sign"] == -pos.base["sign"]
    assert_close_to_peak(res.y_base, -pos.y_base, 1e-9, what="mirrored record:")


def test_report_is_json_with_the_promised_keys() -> None:
    u, y = _record()
    t = np.arange(u.size) / 100.0
    res = model.fit(u, y + 0.4 * t / t[-1], 100.0)
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    for key in ("effects", "rmse_before", "rmse_after", "holdout_start_s", "effect_details", "tests_before", "tests_after"):
        assert key in d
    assert d["effects"] == list(res.effect_names)
    assert "drift" in d["effects"]
    assert math.isclose(d["holdout_start_s"], res.holdout_start / 100.0)
    for name in ("drift", "creep", "rate", "cross_correlation", "resonance", "whiteness"):
        assert {"statistic", "threshold", "significant"} <= set(d["tests_before"][name])
    det = d["effect_details"][0]
    assert det["name"] == "drift" and "params" in det and "evidence" in det
    assert det["evidence"]["holdout_rmse_after"] < det["evidence"]["holdout_rmse_before"]
    # holdout RMSE is recomputable from the predictions
    h = slice(res.holdout_start, None)
    assert math.isclose(res.rmse_after, float(np.sqrt(np.mean((res.y[h] - res.y_model[h]) ** 2))), rel_tol=1e-9)
    assert math.isclose(res.rmse_before, float(np.sqrt(np.mean((res.y[h] - res.y_base[h]) ** 2))), rel_tol=1e-9)


def test_holdout_is_not_seen_by_the_fit() -> None:
    """Changing the held-out output changes no prediction."""
    u, y = _record()
    r1 = model.fit(u, y, 100.0, effects="none")
    y2 = y.copy()
    y2[r1.holdout_start :] += 5.0
    r2 = model.fit(u, y2, 100.0, effects="none")
    # the fit does not see the held-out part: equal (measured bitwise), 1e-9 of the prediction's
    # peak allows a reordered sum; a leak of the +5 shift would move predictions by > 1e-2
    assert_close_to_peak(r1.y_base, r2.y_base, 1e-9, what="held-out change:")


def test_effects_argument_restricts_the_candidates() -> None:
    u, y = _record()
    t = np.arange(u.size) / 100.0
    yd = y + 0.4 * t / t[-1]
    only_drift = model.fit(u, yd, 100.0, effects=("drift",))
    assert only_drift.effect_names == ("drift",)
    assert only_drift.effects[0] == "drift" and only_drift.effects[0] != "creep"
    only_res = model.fit(u, yd, 100.0, effects=("resonance",))
    assert "drift" not in only_res.effect_names
    assert only_res.rmse_after <= only_res.rmse_before
    assert model.fit(u, yd, 100.0, effects="none").effect_names == ()


def test_large_input_offset_changes_nothing() -> None:
    u, y = _record()
    a = model.fit(u, y, 100.0, effects="none")
    b = model.fit(u + 1e6, y, 100.0, effects="none")
    # u + 1e6 rounds u to ulp(1e6) = 1.2e-10 (1.2e-10 of its peak 1), which the fitted model
    # passes on to y (measured 1.5e-10 of y's peak); 1e-6 of the peak leaves margin for a sample
    # that switches a relay one step later, and an offset not removed ruins the fit entirely
    assert_close_to_peak(a.y_base, b.y_base, 1e-6, what="offset input:")


def test_fit_argument_types_and_limits_name_themselves() -> None:
    u, y = _record()
    for bad in (None, 5):
        with pytest.raises(TypeError, match="effects"):
            model.fit(u, y, 100.0, effects=bad)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="max_effects"):
        model.fit(u, y, 100.0, max_effects=float("nan"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_effects"):
        model.fit(u, y, 100.0, max_effects=-1)
    with pytest.raises(ValueError, match=r"u\[1\]"):
        model.fit(1e300 * np.sin(np.arange(600) / 10), np.sin(np.arange(600) / 10), 100.0, effects="none")
