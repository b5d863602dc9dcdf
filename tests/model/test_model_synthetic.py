"""`model.fit` on synthetic plants with one hidden effect each: the right effect first, 3x less error.

The generator below builds a plant the fitter never sees the structure of: a relay Preisach
operator (many relays at random thresholds, so not the fitter's grid) plus a reversible part, one
effect of each kind with seeded random parameters, white sensor noise and ADC quantisation. The
excitation is rich: sines at several amplitudes over two decades of frequency, steps with holds,
and a decaying sweep, repeated twice with different levels so that the held-out tail holds every
kind of excitation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter, sosfilt, sosfilt_zi

from phaserkit import Preisach, model

FS = 200.0


def excitation(rng: np.random.Generator, fs: float = FS) -> np.ndarray:
    """Sines (3 amplitudes x 0.25-25 Hz), steps with holds, a decaying sweep; twice."""
    parts = []
    for rep in range(2):
        lvl = rng.uniform(0.8, 1.0)
        steps_a, steps_b = [], []
        for k in range(8):
            hold = rng.uniform(1.0, 1.6)
            level = lvl * rng.uniform(-1, 1)
            (steps_a if k < 4 else steps_b).append(np.full(int(hold * fs), level))
        sines = []
        for f in (0.25, 0.8, 2.5, 8.0, 25.0):
            n_cyc = max(1, int(round(f * 0.8)))
            for amp in (0.35, 0.7, 1.0):
                tt = np.arange(int(n_cyc * fs / f)) / fs
                sines.append(lvl * amp * np.sin(2 * np.pi * f * tt))
        tt = np.arange(int(8 * fs)) / fs
        f0, f1 = 0.25, 25.0
        phase = 2 * np.pi * f0 * 8 / math.log(f1 / f0) * (np.exp(tt / 8 * math.log(f1 / f0)) - 1)
        sweep = lvl * np.exp(-tt / 4.0) * np.sin(phase)
        parts += steps_a + sines + steps_b + [sweep]
    u = np.concatenate(parts)
    # smooth the step edges a little: a real amplifier has a finite bandwidth
    a = math.exp(-2 * np.pi * 40.0 / fs)
    return np.asarray(lfilter([1 - a], [1, -a], u, zi=[a * u[0]])[0])


def hysteresis(rng: np.random.Generator) -> Preisach:
    """Many relays at random thresholds in [-1, 1], weighted by a smooth random density."""
    n = 3000
    a, b = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    alpha, beta = np.maximum(a, b), np.minimum(a, b)
    bias = rng.uniform(-0.2, 0.2)
    spread, width = rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.8)
    w = np.exp(-(((alpha + beta) / 2 - bias) / spread) ** 2 - ((alpha - beta) / width) ** 2)
    return Preisach.from_relays(alpha, beta, w / w.sum())


def _lag(x: np.ndarray, tau: float, fs: float) -> np.ndarray:
    a = math.exp(-1.0 / (tau * fs))
    return np.asarray(lfilter([1 - a], [1, -a], x, zi=[a * x[0]])[0])


def _mode(x: np.ndarray, f: float, zeta: float, fs: float) -> np.ndarray:
    from scipy.signal import zpk2sos

    # impulse-invariant poles; unit gain at DC
    w = 2 * np.pi * f
    p = np.exp((-zeta * w + 1j * w * np.sqrt(1 - zeta**2)) / fs)
    sos = zpk2sos([], [p, np.conj(p)], 1.0)
    sos[0, :3] *= np.sum(sos[0, 3:]) / np.sum(sos[0, :3])
    return np.asarray(sosfilt(sos, x, zi=sosfilt_zi(sos) * x[0])[0])


def make_case(effect: str, seed: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """(u, y, truth) for a plant with the hidden `effect` ('none' for none)."""
    rng = np.random.default_rng(seed)
    u = excitation(rng)
    t = np.arange(u.size) / FS
    gain = rng.uniform(0.5, 2.0) * rng.choice([-1.0, 1.0])
    rev = rng.uniform(0.1, 0.3)
    v = u
    truth: dict = {"effect": effect}
    if effect == "rate_dependence":
        truth["tau_s"] = tau = 1 / (2 * np.pi * rng.uniform(1.5, 4.0))
        v = _lag(u, tau, FS)
    elif effect == "dead_time":
        truth["delay_s"] = d = rng.uniform(0.03, 0.08)
        k = int(round(d * FS))
        v = np.concatenate([np.full(k, u[0]), u[:-k]])
    h = hysteresis(rng).process(v) + rev * v
    if effect == "resonance":
        truth["f_hz"] = f = rng.uniform(5.0, 12.0)
        truth["zeta"] = z = rng.uniform(0.03, 0.08)
        h = _mode(h, f, z, FS)
    y = gain * h
    span = float(np.ptp(y))
    if effect == "creep":
        taus = np.geomspace(0.3, 20.0, 4)
        truth["size"] = c = rng.uniform(0.06, 0.12)
        y = y + gain * c * sum(_lag(u, tau, FS) - u for tau in taus) / len(taus) * 5.0
    elif effect == "drift":
        truth["size"] = c = rng.uniform(0.05, 0.1) * rng.choice([-1, 1])
        y = y + c * span * (t / t[-1]) + 0.3 * c * span * np.sin(2 * np.pi * t / (3 * t[-1]))
    noise = 0.004 * span
    y = y + noise * rng.standard_normal(y.size)
    lsb = span / 2**14
    y = np.round(y / lsb) * lsb + rng.uniform(-1, 1) * 0.1 * span
    truth["noise"] = noise
    return u, y, truth


CASES = ["creep", "drift", "rate_dependence", "dead_time", "resonance"]


@pytest.mark.parametrize("effect", CASES)
@pytest.mark.parametrize("seed", [1, 2])
def test_names_hidden_effect_first_and_cuts_error(effect: str, seed: int) -> None:
    u, y, truth = make_case(effect, seed)
    res = model.fit(u, y, FS)
    assert res.effect_names, f"nothing added for hidden {effect}; rounds: {res.rounds}"
    assert res.effect_names[0] == effect, f"hidden {effect}, found {res.effect_names}; rounds: {res.rounds}"
    assert res.rmse_before >= 3.0 * res.rmse_after, (res.rmse_before, res.rmse_after, truth)
    assert res.rmse_after <= res.rmse_before


@pytest.mark.parametrize("seed", [3, 4])
def test_effect_free_data_adds_nothing(seed: int) -> None:
    u, y, truth = make_case("none", seed)
    res = model.fit(u, y, FS)
    assert res.effect_names == (), res.rounds
    # the base model reaches the noise floor on data it did not see
    assert res.rmse_before < 2.0 * truth["noise"]
