"""Residual tests (`phaserkit.model.diagnosis`): quiet on effect-free records, firing on effects no
library name describes, a noise level that lines do not inflate, and a `where` on every test.

The plants are relay Preisach operators at random thresholds (not the fitter's grid) with a
reversible part and either gain sign; the excitations are sines at several amplitudes and
frequencies, stepped sines, steps with holds and band-limited noise; white noise of 0.1-3 % of the
output span, sometimes ADC quantisation. The full calibration (297 records up to 1e5 samples) is
in the notes of issue 14; this is a small, cheap version of it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import butter, lfilter, sosfilt

from phaserkit import Preisach, model
from phaserkit.model.diagnosis import diagnose, noise_std


def _plant(rng: np.random.Generator) -> Preisach:
    n = int(rng.integers(300, 3000))
    a, b = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    al, be = np.maximum(a, b), np.minimum(a, b)
    bias, spread, width = rng.uniform(-0.3, 0.3), rng.uniform(0.2, 0.8), rng.uniform(0.1, 1.0)
    w = np.exp(-(((al + be) / 2 - bias) / spread) ** 2 - ((al - be) / width) ** 2)
    return Preisach.from_relays(al, be, w / w.sum())


def _excitation(rng: np.random.Generator, fs: float, n: int, kind: str) -> tuple[np.ndarray, float]:
    """Input of `kind` and its lowest frequency (Hz)."""
    f_lo = max(20.0 * fs / n, 0.002 * fs)
    f_hi = min(0.05 * fs, 30 * f_lo)
    t = np.arange(n) / fs
    if kind == "sines":
        segs = [(f, a) for f in np.geomspace(f_lo, f_hi, 3) for a in (0.4, 1.0)]
        L = n // len(segs)
        u = np.concatenate([a * np.sin(2 * np.pi * f * t[:L]) for f, a in segs])
        u = np.concatenate([u, np.zeros(n - u.size)])
    elif kind == "stepped":
        env = np.repeat(np.linspace(0.2, 1.0, 6), n // 6 + 1)[:n]
        u = env * np.sin(2 * np.pi * rng.uniform(f_lo, f_hi) * t)
    elif kind == "steps":
        L = max(int(0.3 * fs), 20)
        u = np.repeat(rng.uniform(-1, 1, n // L + 1), L)[:n]
        a = math.exp(-2 * np.pi * 0.1)
        u = lfilter([1 - a], [1, -a], u, zi=[a * u[0]])[0]
    else:
        sos = butter(4, [f_lo / (fs / 2), f_hi / (fs / 2)], "bandpass", output="sos")
        u = sosfilt(sos, rng.standard_normal(n + 1000))[1000:]
        u = np.clip(u / (3 * u.std()), -1, 1)
    return np.asarray(u), f_lo


def _record(seed: int, kind: str, noise: float = -1.0, n: int = 0, fs: float = 0.0) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """(u, y, fs, lowest input frequency, noise-free output)."""
    rng = np.random.default_rng(seed)
    fs = fs or float(np.exp(rng.uniform(math.log(100), math.log(2000))))
    n = n or int(rng.integers(2000, 4000))
    u, f_lo = _excitation(rng, fs, n, kind)
    gain = rng.uniform(0.5, 2.0) * rng.choice([-1.0, 1.0])
    h = gain * (_plant(rng).process(u) + rng.uniform(0.0, 0.4) * u)
    span = float(np.ptp(h))
    lvl = noise if noise > 0 else float(np.exp(rng.uniform(math.log(0.001), math.log(0.03))))
    y = h + lvl * span * rng.standard_normal(n)
    if rng.uniform() < 0.5:
        lsb = span / 2 ** int(rng.integers(12, 17))
        y = np.round(y / lsb) * lsb
    return u, y, fs, f_lo, h


def _verdict_tests(res: model.FitResult) -> list:
    return [t for t in res.tests_before if not t.detail.get("report_only")]


KINDS = ("sines", "stepped", "steps", "random")


def test_effect_free_records_rarely_fire() -> None:
    fired = []
    for seed in range(36):
        u, y, fs, _, _ = _record(seed, KINDS[seed % 4])
        res = model.fit(u, y, fs, effects="none")
        names = [t.name for t in _verdict_tests(res) if t.significant]
        if names:
            fired.append((seed, names))
    # measured: 2.4 % of 297 calibration records (2000-1e5 samples), 3.3 % of 120 records of
    # this short kind; at most 2 of 36 (5.6 %) may fire
    assert len(fired) <= 2, fired


def _with_effect(effect: str, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    u, _, fs, f_lo, h = _record(seed, KINDS[seed % 4], noise=1e-9, n=6000, fs=1000.0)
    rng = np.random.default_rng(100 + seed)
    t = np.arange(u.size) / fs
    span = float(np.ptp(h))
    if effect == "hum":
        a = 0.02 * span
        h = h + a * np.sin(2 * np.pi * 50 * t + 1.0) + 0.4 * a * np.sin(2 * np.pi * 150 * t)
    elif effect == "thermal_gain":
        h = (h - h.mean()) * (1.0 + 0.1 * t / t[-1])
    elif effect == "ac_coupling":
        a = math.exp(-2 * np.pi * (f_lo / 10.0) / fs)
        h = lfilter([(1 + a) / 2, -(1 + a) / 2], [1, -a], h - h[0])
    elif effect == "second_mode":
        from scipy.signal import sosfilt_zi, zpk2sos

        w = 2 * np.pi * 0.15 * fs
        p = np.exp((-0.04 * w + 1j * w * math.sqrt(1 - 0.04**2)) / fs)
        sos = zpk2sos([], [p, np.conj(p)], 1.0)
        sos[0, :3] *= np.sum(sos[0, 3:]) / np.sum(sos[0, :3])
        h = sosfilt(sos, h, zi=sosfilt_zi(sos) * h[0])[0]
    elif effect == "slew_limit":
        lim = 0.3 * float(np.abs(np.diff(h)).max())
        out = np.empty_like(h)
        out[0] = h[0]
        for i in range(1, h.size):
            out[i] = out[i - 1] + min(max(h[i] - out[i - 1], -lim), lim)
        h = out
    y = h + 0.003 * span * rng.standard_normal(h.size)
    return u, y, fs


@pytest.mark.parametrize("effect", ["hum", "thermal_gain", "ac_coupling", "second_mode", "slew_limit"])
def test_unnamed_effects_fire_some_test(effect: str) -> None:
    # one record of each input kind; measured on 30 calibration records each: hum 29, AC coupling
    # 27, second mode 26, thermal gain 22, slew limit 12 (the weakest) fired a verdict test
    missed = []
    for seed in range(4):
        u, y, fs = _with_effect(effect, seed)
        res = model.fit(u, y, fs, effects="none")
        if not any(t.significant for t in _verdict_tests(res)):
            missed.append((seed, {t.name: round(t.evidence, 2) for t in _verdict_tests(res)}))
    assert len(missed) <= 2, (effect, missed)
    if effect in ("hum", "ac_coupling", "second_mode"):
        assert not missed, (effect, missed)


def test_noise_level_is_not_inflated_by_a_line() -> None:
    rng = np.random.default_rng(5)
    fs, n = 250.0, 20000
    t = np.arange(n) / fs
    sigma = 0.01
    e = sigma * rng.standard_normal(n)
    line = 0.02 * np.sin(2 * np.pi * 50 * t)  # 2 % of a unit span, twice the noise
    assert abs(noise_std(e) / sigma - 1) < 0.05
    assert abs(noise_std(e + line) / sigma - 1) < 0.05
    # the first differences alone see the line: their estimate is 1.7x too large (measured)
    d = np.diff(e + line)
    mad = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2)
    assert mad > 1.5 * sigma


def test_lines_test_finds_mains_hum_and_not_the_input() -> None:
    u, y, fs, _, h = _record(7, "sines", noise=0.003, n=8000, fs=1000.0)
    t = np.arange(u.size) / fs
    span = float(np.ptp(h))
    res_clean = model.fit(u, y, fs, effects="none")
    lines_clean = {t_.name: t_ for t_ in res_clean.tests_before}["lines"]
    assert not lines_clean.significant, lines_clean.detail
    yh = y + 0.02 * span * np.sin(2 * np.pi * 50 * t)
    res = model.fit(u, yh, fs, effects="none")
    lines = {t_.name: t_ for t_ in res.tests_before}["lines"]
    assert lines.significant and lines.candidate is None, lines.detail
    assert abs(lines.detail["lines_hz"][0] - 50.0) < 0.5, lines.detail
    assert lines.detail["where"] == {"frequency_hz": lines.detail["lines_hz"]}


def test_every_test_says_where_and_is_json_safe() -> None:
    u, y, fs, _, h = _record(3, "steps", n=3000)
    t = np.arange(u.size) / fs
    # the noise-free plant output as the model: the residual is noise and a ramp of 1/5 the span
    sigma, tests = diagnose(u, y + 0.2 * float(np.ptp(h)) * t / t[-1], h, fs, 2100)
    assert sigma > 0
    keys = {"frequency_hz", "lag_s", "time_span_s", "input_range"}
    for tt in tests:
        where = tt.detail.get("where")
        assert isinstance(where, dict) and len(where) == 1 and set(where) <= keys, (tt.name, where)
        json.dumps(tt.to_dict(), allow_nan=False)
        assert tt.significant == (tt.statistic > tt.threshold), tt.name
    by = {tt.name: tt for tt in tests}
    assert by["whiteness"].detail["report_only"] is True
    assert by["drift"].significant  # the ramp is the strongest structure of that residual
    a, b = by["drift"].detail["where"]["time_span_s"]
    assert 0.0 <= a < b <= 2100 / fs + 1e-9


def test_rate_map_test_sees_a_slew_limit() -> None:
    """The rate_map test (odd powers of the model's rate) is the one aimed at a slew-rate limit:
    on the calibration harness it fires on 13 of 30 slew records (the verdict tests together: 19,
    12 without it) and on none of the 297 effect-free ones (those rarely fire at all: see
    test_effect_free_records_rarely_fire, which counts it). Here: one of the four records."""
    fired = []
    for seed in range(4):
        u, y, fs = _with_effect("slew_limit", seed)
        res = model.fit(u, y, fs, effects="none")
        test = next(t for t in res.tests_before if t.name == "rate_map")
        fired.append(bool(test.significant))
        assert "time_span_s" in test.detail["where"]
    assert sum(fired) >= 1, fired
