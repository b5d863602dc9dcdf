"""`model.fit` on records with effects no library name describes: honest names, a verdict, and
the structure-agnostic stage.

Each record is the synthetic plant of test_model_synthetic.py (a relay Preisach operator, a
reversible part, a random gain and sign, white noise) with one effect of our own that none of
`model.EFFECTS` describes: mains hum with a harmonic, a mechanical vibration line, a sensor with
AC coupling, a sensor with a low-pass, a slow thermal change of the gain. Its effect-free twin is
the same plant with the same noise and no effect. What is asserted is what a user relies on:

- no library effect is claimed (its name would be a wrong physical claim);
- the held-out error comes within 1.5x of the twin's, or the verdict says "unexplained";
- where a generic component can model the effect, the held-out error falls at least 2x, and the
  component is the one of that structure;
- the twin gets nothing and "explained".
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from phaserkit import model

from test_model_synthetic import FS, _lag, excitation, hysteresis


def _plant(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, clean output, noise) of the plant."""
    rng = np.random.default_rng(seed)
    u = excitation(rng)
    gain = rng.uniform(0.5, 2.0) * rng.choice([-1.0, 1.0])
    y0 = gain * (hysteresis(rng).process(u) + rng.uniform(0.1, 0.3) * u)
    noise = 0.004 * float(np.ptp(y0)) * np.random.default_rng(seed + 1000).standard_normal(u.size)
    return u, y0, noise


def _with_effect(name: str, u: np.ndarray, y0: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed + 2000)
    t = np.arange(u.size) / FS
    span = float(np.ptp(y0))
    if name == "hum":  # 50 Hz pickup at 1.5-3 % of the span, phase at random
        return y0 + rng.uniform(0.015, 0.03) * span * np.sin(2 * np.pi * 50.0 * t + rng.uniform(0, 2 * np.pi))
    if name == "vibration":  # a floor vibration at a frequency no input line has
        f = rng.uniform(11.0, 17.0)
        return y0 + 0.015 * span * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    if name == "ac_coupling":  # first-order high-pass sensor, 8-15x below the lowest input line
        fc = 0.25 / rng.uniform(8.0, 15.0)
        a = math.exp(-2 * math.pi * fc / FS)
        return np.asarray(lfilter([(1 + a) / 2, -(1 + a) / 2], [1, -a], y0))
    if name == "sensor_lowpass":  # a sensor whose bandwidth is inside the excitation's band
        return _lag(y0, 1.0 / (2 * np.pi * rng.uniform(10.0, 20.0)), FS)
    if name == "thermal_gain":  # the gain warms up by 8-12 % along the record
        return y0 * (1.0 + rng.uniform(0.08, 0.12) * (1.0 - np.exp(-t / (0.4 * t[-1]))))
    raise KeyError(name)


def _fit_pair(name: str, seed: int) -> tuple[model.FitResult, model.FitResult]:
    u, y0, noise = _plant(seed)
    return model.fit(u, _with_effect(name, u, y0, seed) + noise, FS), model.fit(u, y0 + noise, FS)


#: effect -> the generic component that models its structure (None: no claim on which)
MODELLED_BY = {
    "hum": "spectral_lines",
    "vibration": "spectral_lines",
    "ac_coupling": "output_dynamics",
    "sensor_lowpass": "output_dynamics",
    "thermal_gain": None,
}


@pytest.mark.parametrize("name", list(MODELLED_BY))
@pytest.mark.parametrize("seed", [31, 32])
def test_unlisted_effect_is_not_named_and_is_modelled(name: str, seed: int) -> None:
    res, twin = _fit_pair(name, seed)
    info = (res.effect_names, [p.name for p in res.partial_effects], [c.structure for c in res.components],
            res.rmse_before, res.rmse_after, twin.rmse_after, res.verdict)
    # no library name is claimed for an effect it does not describe
    assert res.effect_names == (), info
    # the rule the user relies on: as good as without the effect, or said to be unexplained
    assert res.rmse_after <= 1.5 * twin.rmse_after or res.verdict == "unexplained", info
    # a generic component was needed, so the verdict cannot be "explained"
    assert res.components and res.verdict == "unexplained", info
    assert any(e.get("component") for e in res.unexplained), res.unexplained
    kind = MODELLED_BY[name]
    if kind is not None:
        assert kind in [c.name for c in res.components], info
        # the structure is there to find: at least 2x down, and near the effect-free error
        assert res.rmse_before >= 2.0 * res.rmse_after, info
        assert res.rmse_after <= 1.5 * twin.rmse_after, info
    else:
        assert res.rmse_after < res.rmse_before, info
    # the twin: nothing added, nothing left
    assert twin.effect_names == () and twin.components == () and twin.verdict == "explained", (
        twin.effect_names, twin.components, twin.unexplained)


def test_hum_line_is_reported_with_its_frequency() -> None:
    res, _ = _fit_pair("hum", 33)
    lines = [c for c in res.components if c.name == "spectral_lines"]
    assert lines, [c.structure for c in res.components]
    freqs = [ln["f_hz"] for ln in lines[0].params["lines"]]
    assert min(abs(f - 50.0) for f in freqs) < 0.01, freqs
    # the component says what share of the selection error it removed
    assert 0.2 < lines[0].share_removed <= 1.0
    d = res.to_dict()
    assert d["verdict"] == "unexplained" and d["generic"][0]["name"] == "spectral_lines"


def test_ac_coupling_is_not_called_creep() -> None:
    """AC coupling makes the output fall back during holds: the creep test fires, but a creep
    with the wrong sign is no creep (the issue measured -16 to -35 times the gain before)."""
    for seed in (34, 35):
        res, _ = _fit_pair("ac_coupling", seed)
        assert "creep" not in res.effect_names
        for rnd in res.rounds:
            c = rnd["candidates"].get("creep")
            if c is not None and c.get("rejected", "").startswith("creep"):
                assert "gain" in c["rejected"] or "monotonic" in c["rejected"]


@pytest.mark.parametrize("f1, f2, z2", [(3.0, 8.0, 0.02), (2.0, 8.0, 0.03)])
def test_a_second_mode_is_a_second_resonance(f1: float, f2: float, z2: float) -> None:
    """An effect may enter more than once: two structural modes after the hysteresis."""
    from phaserkit.model.structure import apply_sos, resonance_sos

    rng = np.random.default_rng(1)
    u = excitation(rng)
    h = hysteresis(rng).process(u) + 0.2 * u
    y = apply_sos(np.concatenate([resonance_sos(f1, 0.05, FS), resonance_sos(f2, z2, FS)]), h)
    y = y + 0.004 * float(np.ptp(y)) * rng.standard_normal(y.size)
    res = model.fit(u, y, FS)
    modes = sorted(e.params["f_hz"] for e in res.effects + res.partial_effects if e.name == "resonance")
    assert len(modes) == 2, (res.effect_names, res.rounds)
    assert abs(modes[0] - f1) < 0.05 * f1 and abs(modes[1] - f2) < 0.05 * f2, modes
    assert res.rmse_before > 5.0 * res.rmse_after
