"""`model.generic.fit_generic`: each hidden generic structure is named and removed, noise adds nothing.

Each case builds ``y = y_model + structure + noise`` with `y_model` a hysteretic signal (a relay
Preisach operator of a rich excitation, from the synthetic-plant generator) and checks the kind
found, its parameters against the hidden ones, and the error on the held-out part, computed here
from ``GenericFit.y_hat`` (the stage never reads y there).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_model_synthetic import FS, _lag, _mode, excitation, hysteresis

from phaserkit.model.generic import GENERIC_KINDS, Component, GenericFit, fit_generic


def parts(T: int, holdout: float = 0.3) -> tuple[int, int]:
    """(n_train, n_fit) as `model.fit` splits a record of T samples."""
    n_fit = int(round(T * (1.0 - holdout)))
    return int(round(0.75 * n_fit)), n_fit


lag, mode = _lag, _mode  # the synthetic plants' lag and unit-DC-gain mode (impulse-invariant poles)


def plant(seed: int) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
    """(u, y_model, rng) at FS: the synthetic plants' excitation through a random relay Preisach operator."""
    rng = np.random.default_rng(seed)
    u = excitation(rng)
    y_model = rng.uniform(0.5, 2.0) * (hysteresis(rng).process(u) + rng.uniform(0.1, 0.3) * u)
    return u, y_model, rng


def fast_plant(seed: int, fs: float, seconds: float) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
    """A plant sampled fast enough for mains hum and its 3rd harmonic: slow sines with a slow
    amplitude modulation (no line of the input near 50 Hz or 150 Hz)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    f1, f2 = rng.uniform(0.2, 0.5), rng.uniform(1.0, 2.5)
    u = 0.8 * np.sin(2 * np.pi * f1 * t + rng.uniform(0, 2 * np.pi)) * (1 + 0.3 * np.sin(2 * np.pi * 0.05 * t))
    u = u + 0.2 * np.sin(2 * np.pi * f2 * t)
    return u, hysteresis(rng).process(u) + 0.2 * u, rng


def held_rmse(y: np.ndarray, y_model: np.ndarray, g: GenericFit, n_fit: int) -> tuple[float, float]:
    """Held-out RMSE of the residual before and after the generic components."""
    h = slice(n_fit, None)
    before = float(np.sqrt(np.mean((y[h] - y_model[h]) ** 2)))
    after = float(np.sqrt(np.mean((y[h] - y_model[h] - g.y_hat[h]) ** 2)))
    return before, after


def check_result(g: GenericFit, T: int) -> None:
    """What every result must satisfy: shapes, JSON-safe records, contributions summing to y_hat."""
    assert g.y_hat.shape == (T,) and np.all(np.isfinite(g.y_hat))
    json.dumps(g.to_dict())
    assert len(g.contributions) == len(g.components)
    if g.components:
        assert np.allclose(np.sum(g.contributions, axis=0), g.y_hat)
    for c in g.components:
        assert isinstance(c, Component) and c.name in GENERIC_KINDS
        assert c.selection_rmse_after < c.selection_rmse_before
        assert math.isclose(c.share_removed, 1 - c.selection_rmse_after**2 / c.selection_rmse_before**2)
    assert g.selection_rmse_after <= g.selection_rmse_before


# --------------------------------------------------------------------------- spectral lines


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_mains_hum_with_third_harmonic_is_one_line_component(seed: int) -> None:
    fs = 1000.0
    u, y_model, rng = fast_plant(seed, fs, 30.0)
    t = np.arange(u.size) / fs
    f0 = rng.uniform(49.9, 50.1)
    span = float(np.ptp(y_model))
    amp = rng.uniform(0.02, 0.05) * span
    noise = 0.004 * span
    hum = amp * np.cos(2 * np.pi * f0 * t + rng.uniform(0, 6)) + 0.5 * amp * np.cos(2 * np.pi * 3 * f0 * t + rng.uniform(0, 6))
    y = y_model + hum + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, fs, n_train, n_fit)
    check_result(g, u.size)
    assert g.names == ("spectral_lines",), g.rounds
    lines = g.components[0].params["lines"]
    assert sorted(ln["harmonic"] for ln in lines) == [1, 3]
    assert abs(lines[0]["fundamental_hz"] - f0) < 0.01
    for ln in lines:
        assert abs(ln["f_hz"] - ln["harmonic"] * f0) < 0.01 * ln["harmonic"]
    amps = {ln["harmonic"]: ln["amplitude"] for ln in lines}
    assert amps[1] == pytest.approx(amp, rel=0.05) and amps[3] == pytest.approx(0.5 * amp, rel=0.05)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after < 1.3 * noise, (before, after, noise)


@pytest.mark.parametrize("seed", [4, 5])
def test_off_nominal_mains_line_at_49_7_hz(seed: int) -> None:
    fs = 1000.0
    u, y_model, rng = fast_plant(seed, fs, 30.0)
    t = np.arange(u.size) / fs
    span = float(np.ptp(y_model))
    noise = 0.004 * span
    y = y_model + rng.uniform(0.02, 0.05) * span * np.sin(2 * np.pi * 49.7 * t + rng.uniform(0, 6)) + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, fs, n_train, n_fit)
    check_result(g, u.size)
    assert g.names == ("spectral_lines",), g.rounds
    (line,) = g.components[0].params["lines"]
    assert abs(line["f_hz"] - 49.7) < 0.01
    assert held_rmse(y, y_model, g, n_fit)[1] < 1.3 * noise


def test_a_line_the_input_carries_is_not_a_spectral_line() -> None:
    # the input holds a 50 Hz tone and the residual a scaled copy of it: that is the model's
    # business (a gain at the input's own frequency), not an external line
    fs = 1000.0
    u, y_model, rng = fast_plant(6, fs, 30.0)
    t = np.arange(u.size) / fs
    u = u + 0.05 * np.sin(2 * np.pi * 50.0 * t)
    span = float(np.ptp(y_model))
    y = y_model + 0.5 * (u - u.mean()) * 0.05 * span + 0.3 * span * 0.05 * np.sin(2 * np.pi * 50.0 * t) + 0.004 * span * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, fs, n_train, n_fit)
    check_result(g, u.size)
    assert "spectral_lines" not in g.names, g.rounds
    for r in g.rounds:
        for c in r.get("candidates", []):
            if c["kind"] == "spectral_lines":
                assert "50 Hz" not in c["structure"] and "49.9" not in c["structure"], c


# --------------------------------------------------------------------------- dynamics


@pytest.mark.parametrize("seed", [1, 2])
def test_second_order_mode_of_the_model_output_is_output_dynamics(seed: int) -> None:
    u, y_model, rng = plant(seed)
    f, zeta, c = rng.uniform(5.0, 12.0), rng.uniform(0.03, 0.08), rng.uniform(0.1, 0.3)
    noise = 0.004 * float(np.ptp(y_model))
    y = y_model + c * (mode(y_model, f, zeta, FS) - y_model) + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    check_result(g, u.size)
    assert g.names[:1] == ("output_dynamics",), g.rounds
    p = g.components[0].params
    assert p["path"] == "model_output" and p["order"] >= 2 and not p["integrator"]
    # the mode is among the poles
    assert min(abs(hz - f) for hz in p["poles_hz"]) < 0.02 * f, (p["poles_hz"], f)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after * 2.0 <= before, (before, after)
    assert after < 1.3 * noise


@pytest.mark.parametrize("seed", [3, 4])
def test_first_order_lag_of_the_input_is_input_dynamics(seed: int) -> None:
    u, y_model, rng = plant(seed)
    tau = rng.uniform(0.05, 0.5)
    span = float(np.ptp(y_model))
    noise = 0.004 * span
    y = y_model + rng.uniform(0.05, 0.15) * span * lag(u, tau, FS) + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    check_result(g, u.size)
    assert g.names == ("input_dynamics",), g.rounds
    p = g.components[0].params
    assert p["path"] == "input" and not p["integrator"]
    # the slowest pole is the lag's corner
    assert min(p["poles_hz"]) == pytest.approx(1 / (2 * np.pi * tau), rel=0.1)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after * 2.0 <= before and after < 1.3 * noise, (before, after, noise)


@pytest.mark.parametrize("seed", [5, 6])
def test_accumulating_path_is_input_dynamics_with_an_integrator(seed: int) -> None:
    u, y_model, rng = plant(seed)
    span = float(np.ptp(y_model))
    noise = 0.004 * span
    k = rng.uniform(0.02, 0.05) * span * rng.choice([-1.0, 1.0])
    y = y_model + k * np.cumsum(u) / FS + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    check_result(g, u.size)
    assert g.names == ("input_dynamics",), g.rounds
    p = g.components[0].params
    assert p["integrator"] and p["integral_gain_per_s"] == pytest.approx(k, rel=0.05)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after * 2.0 <= before and after < 1.3 * noise, (before, after, noise)


# --------------------------------------------------------------------------- static map, gain


@pytest.mark.parametrize("seed", [7, 8])
def test_static_cubic_of_the_input_through_a_lag_is_static_map_dynamics(seed: int) -> None:
    u, y_model, rng = plant(seed)
    tau = rng.uniform(0.05, 0.3)
    span = float(np.ptp(y_model))
    noise = 0.004 * span
    y = y_model + rng.uniform(0.15, 0.3) * span * lag(u**3, tau, FS) + noise * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    check_result(g, u.size)
    assert g.names[:1] == ("static_map_dynamics",), g.rounds
    p = g.components[0].params
    assert p["of"] == "input" and p["filter"]["kind"] == "lag"
    assert p["filter"]["tau_s"] == pytest.approx(tau, rel=0.2)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after * 2.0 <= before and after < 1.3 * noise, (before, after, noise)


@pytest.mark.parametrize("seed", [9, 10])
def test_slow_gain_ramp_is_gain_modulation(seed: int) -> None:
    u, y_model, rng = plant(seed)
    T = u.size
    ramp = 1.0 + 0.1 * np.arange(T) / (T - 1)  # 1 -> 1.1 over the record
    noise = 0.004 * float(np.ptp(y_model))
    centre = float(np.mean(y_model))
    y = centre + ramp * (y_model - centre) + noise * rng.standard_normal(T)
    n_train, n_fit = parts(T)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    check_result(g, T)
    assert g.names == ("gain_modulation",), g.rounds
    change = g.components[0].params["gain_change_over_fit_part"]
    assert change == pytest.approx(0.1 * (n_fit - 1) / (T - 1), rel=0.15)
    before, after = held_rmse(y, y_model, g, n_fit)
    assert after * 2.0 <= before and after < 1.3 * noise, (before, after, noise)


# --------------------------------------------------------------------------- no structure, no leak


def test_white_noise_adds_no_component_over_many_seeds() -> None:
    added = []
    for seed in range(100, 122):
        u, y_model, rng = plant(seed)
        y = y_model + 0.004 * float(np.ptp(y_model)) * rng.standard_normal(u.size)
        n_train, n_fit = parts(u.size)
        g = fit_generic(u, y, y_model, FS, n_train, n_fit)
        check_result(g, u.size)
        if g.components:
            added.append((seed, g.names))
    assert not added


@pytest.mark.parametrize("junk", ["random", "huge", "nan"])
def test_held_out_output_is_never_read(junk: str) -> None:
    u, y_model, rng = plant(11)
    t = np.arange(u.size) / FS
    span = float(np.ptp(y_model))
    y = y_model + 0.03 * span * np.sin(2 * np.pi * 37.3 * t) + 0.1 * span * lag(u, 0.2, FS) + 0.004 * span * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit)
    assert g.components
    y2 = y.copy()
    tail = y2[n_fit:]
    tail[:] = {"random": rng.standard_normal(tail.size) * 1e3, "huge": 1e90, "nan": np.nan}[junk]
    g2 = fit_generic(u, y2, y_model, FS, n_train, n_fit)
    assert [c.to_dict() for c in g2.components] == [c.to_dict() for c in g.components]
    assert np.array_equal(g2.y_hat, g.y_hat)
    assert g2.rounds == g.rounds


def test_kinds_and_max_components_limit_the_search() -> None:
    u, y_model, rng = plant(12)
    span = float(np.ptp(y_model))
    y = y_model + 0.1 * span * lag(u, 0.2, FS) + 0.004 * span * rng.standard_normal(u.size)
    n_train, n_fit = parts(u.size)
    g0 = fit_generic(u, y, y_model, FS, n_train, n_fit, max_components=0)
    assert g0.components == () and not np.any(g0.y_hat)
    g = fit_generic(u, y, y_model, FS, n_train, n_fit, kinds=("gain_modulation", "spectral_lines"))
    assert set(g.names) <= {"gain_modulation", "spectral_lines"}
    for r in g.rounds:
        assert {c["kind"] for c in r["candidates"]} <= {"gain_modulation", "spectral_lines"}


# --------------------------------------------------------------------------- bad inputs


def _good() -> dict:
    u, y_model, rng = plant(13)
    n_train, n_fit = parts(u.size)
    return dict(u=u, y=y_model + 0.01 * rng.standard_normal(u.size), y_model=y_model, fs=FS, n_train=n_train, n_fit=n_fit)


def _with(key: str, value) -> dict:  # type: ignore[no-untyped-def]
    kw = _good()
    kw[key] = value(kw) if callable(value) else value
    return kw


@pytest.mark.parametrize(
    "key, value, name",
    [
        ("y", lambda kw: kw["y"][:-1], "y"),
        ("y_model", lambda kw: kw["y_model"][:-5], "y_model"),
        ("u", lambda kw: np.where(np.arange(kw["u"].size) == 7, np.nan, kw["u"]), "u"),
        ("y", lambda kw: np.where(np.arange(kw["y"].size) == 3, np.inf, kw["y"]), "y"),
        ("y_model", lambda kw: np.where(np.arange(kw["u"].size) == kw["u"].size - 1, np.nan, kw["y_model"]), "y_model"),
        ("fs", 0.0, "fs"),
        ("fs", float("nan"), "fs"),
        ("n_fit", lambda kw: kw["u"].size + 1, "n_fit"),
        ("n_fit", 10, "n_fit"),
        ("n_train", lambda kw: kw["n_fit"], "n_train"),
        ("n_train", 5, "n_train"),
        ("margin", 1.0, "margin"),
        ("max_components", -1, "max_components"),
        ("kinds", ("spectral_lines", "wobble"), "kinds"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(key: str, value, name: str) -> None:  # type: ignore[no-untyped-def]
    kw = _with(key, value)
    extra = {k: kw.pop(k) for k in ("margin", "max_components", "kinds") if k in kw}
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        fit_generic(**kw, **extra)
