"""identify/evaluate on short lab exports: a single cycle, or ramps that start at the minimum.

`measures.loops` never cuts at a record's ends, so these used to stop with "no complete loop
found": one period of a triangle per file (the PZT tri* tables, each B-H level), or a ramp
programme from rest (the SLAC magnet's run 3).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli


def _csv(path: Path, u: np.ndarray, y: np.ndarray, fs: float) -> Path:
    t = np.arange(u.shape[0]) / fs
    path.write_text("t,u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, u, y)) + "\n")
    return path


def _identify(tmp_path: Path, rec: Path) -> dict:
    out = tmp_path / "phi.json"
    assert cli.main(["identify", str(rec), "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("seed", range(6))
def test_single_cycle_recovers_the_lag(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(seed)
    fs, f = 400.0, 1.0
    per = int(fs / f)
    # one period from a random phase, with or without the sample that closes it
    n = per + int(rng.integers(0, 2))
    th = 2 * np.pi * f * np.arange(n) / fs + rng.uniform(0, 2 * np.pi)
    a, lag, gain = rng.uniform(0.5, 3.0), rng.uniform(5.0, 60.0), rng.uniform(0.1, 2.0)
    u = a * np.sin(th)
    y = gain * a * np.sin(th - math.radians(lag))
    d = _identify(tmp_path, _csv(tmp_path / "one.csv", u, y, fs))
    (seg,) = d["segments"]
    assert seg["loops"] == 1
    assert seg["lag_deg"] == pytest.approx(lag, abs=0.3)
    assert seg["amplitude"] == pytest.approx(a, rel=0.01)
    assert seg["freq_hz"] == pytest.approx(f, rel=0.01)


def test_ramps_from_the_minimum_are_cut_at_the_ends(tmp_path: Path) -> None:
    # 0 -> 1 -> 0 -> 1 -> 0 in straight ramps, a lagging output: two loops, from rest to rest
    fs = 100.0
    ramp = np.linspace(0.0, 1.0, 51)
    u = np.concatenate([ramp, ramp[::-1][1:], ramp[1:], ramp[::-1][1:]])
    th = np.pi * np.arange(u.shape[0]) / 50
    y = u + 0.05 * np.sin(th)  # the output opens a loop
    rec = _csv(tmp_path / "ramps.csv", u, y, fs)
    d = _identify(tmp_path, rec)
    assert sum(s["loops"] for s in d["segments"]) == 2
    assert cli.main(["evaluate", str(rec)]) == 0


def test_a_record_without_a_closed_loop_still_exits_2(tmp_path: Path, capsys) -> None:
    # up, half-way down, up again beyond: no loop closes; and one monotone ramp
    u = np.concatenate([np.linspace(0, 1, 50), np.linspace(1, 0.5, 25), np.linspace(0.5, 1.5, 50)])
    for name, uu in (("open.csv", u), ("ramp.csv", np.linspace(0, 1, 200))):
        rec = _csv(tmp_path / name, uu, uu**2, 100.0)
        assert cli.main(["identify", str(rec)]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_bh_rows_match_the_published_lags(tmp_path: Path, shared_data: Path) -> None:
    # each row of the NIST B-H file is one 0.4 Hz period at one amplitude; SOURCE.md lists the
    # first-harmonic lag of B behind H for five of them
    src = shared_data / "bh_nist_1021steel" / "bh_1021_annealed.npz"
    table = {0: 7.1, 9: 24.8, 15: 45.9, 24: 37.4, 33: 28.3}
    for row, lag in table.items():
        out = tmp_path / f"bh{row}.json"
        args = ["identify", str(src), "--columns", "H_Apm,B_T", "--key", str(row), "--fs", "1280", "--json", str(out)]
        assert cli.main(args) == 0
        (seg,) = json.loads(out.read_text())["segments"]
        assert seg["lag_deg"] == pytest.approx(lag, abs=0.1), row


def test_pzt_triangles_lag_grows_with_amplitude(tmp_path: Path, shared_data: Path) -> None:
    d = shared_data / "pzt_aixacct"
    files = [d / f for f in ("tri03_TEST_800V.npz", "tri04_TEST_1000V.npz", "tri05_TEST_1200V.npz", "tri06_TEST_1400V.npz")]
    out = tmp_path / "pzt.json"
    assert cli.main(["identify", *map(str, files), "--columns", "t_s,Vplus_V,P_uCcm2", "--json", str(out)]) == 0
    phi = json.loads(out.read_text())["phi"]
    assert len(phi["amplitudes"]) == 4
    assert np.all(np.diff(phi["lag_deg"]) > 5.0)  # 34 -> 44 -> 54 -> 60 deg (SOURCE.md: 32-57)
    assert 25.0 < phi["lag_deg"][0] < 40.0 and 50.0 < phi["lag_deg"][-1] < 65.0


@pytest.mark.parametrize("start", [0.0, math.pi / 2, -math.pi / 2, math.pi, 2.0])
@pytest.mark.parametrize("n", [40, 200])
@pytest.mark.parametrize("repeat", [False, True])
def test_single_period_from_any_phase_has_its_exact_length(tmp_path: Path, start: float, n: int, repeat: bool) -> None:
    # one period of n samples from any phase, turning points included, with or without the
    # sample that repeats the first: the loop must span exactly n samples (one short moves the lag)
    m = n + int(repeat)
    th = 2 * np.pi * np.arange(m) / n + start
    d = _identify(tmp_path, _csv(tmp_path / "p.csv", np.sin(th), 0.7 * np.sin(th - math.radians(20.0)), float(n)))
    (seg,) = d["segments"]
    assert seg["freq_hz"] == pytest.approx(1.0, rel=1e-9)  # n samples at fs = n: measured exact
    # a clean whole period: exact up to rounding, and the phase in radians is the phasor's relative
    # error: 1e-10 rad (measured 8.6e-15 rad over these 20 cases; a fit with many harmonics on 40
    # samples is not well conditioned, hence the room); one sample short moves the lag by degrees
    assert seg["lag_deg"] == pytest.approx(20.0, rel=0, abs=math.degrees(1e-10))
