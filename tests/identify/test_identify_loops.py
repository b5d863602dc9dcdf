"""phi(A) from the loops of recordings: identify.record_segments, phi_curve, from_recordings.

The library calls `phaserkit identify` makes: known lags per amplitude step are recovered, the
result's to_dict() is the CLI's JSON for the same file, and mistakes name the argument.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli, identify, io, measures


def _stepped(amps=(1.0, 2.0), lags_deg=(10.0, 20.0), f=2.0, fs=200.0, cycles=4) -> io.Record:
    """A stepped-amplitude record whose output lags by a known angle at each step."""
    parts = []
    for a, lag in zip(amps, lags_deg):
        t = np.arange(int(cycles * fs / f)) / fs
        parts.append((a * np.sin(2 * np.pi * f * t), 0.5 * a * np.sin(2 * np.pi * f * t - math.radians(lag))))
    u = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    return io.Record(np.arange(u.size) / fs, u, y, fs, "stepped", ("t", "u", "y"))


def _csv(path: Path, rec: io.Record) -> Path:
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(rec.t, rec.u, rec.y))
    path.write_text("t,u,y\n" + rows + "\n", encoding="utf-8")
    return path


def test_record_segments_recover_the_lag_of_each_step() -> None:
    res = identify.record_segments(_stepped())
    assert [s.loops for s in res.segments] == [3, 3]  # the start-up loop and the step loop left out
    np.testing.assert_allclose([s.amplitude for s in res.segments], [1.0, 2.0], rtol=0.01)
    np.testing.assert_allclose([s.lag_deg for s in res.segments], [10.0, 20.0], atol=0.05)
    assert all(s.gain == pytest.approx(0.5, rel=0.01) and s.phase_deg == -s.lag_deg for s in res.segments)
    assert len(res.loops) == len(measures.loops(_stepped().u, _stepped().y))  # every loop cut is kept
    assert [st["start_s"] for st in res.startup_loops] == [lp.start / 200.0 for lp in res.loops if lp.startup]


def test_steady_groups_split_at_an_amplitude_step() -> None:
    rec = _stepped(amps=(1.0, 1.5, 1.51), lags_deg=(5.0, 5.0, 5.0))
    groups = identify.steady_groups(measures.loops(rec.u, rec.y), rec.fs)
    # 1.5 and 1.51 lie within the 10 % tolerance: one group across that (invisible) step
    assert [len(g) for g in groups] == [3, 7]


def test_phi_curve_merges_close_amplitudes_weighted_by_loops() -> None:
    def seg(a: float, lag: float, n: int) -> identify.LoopSegment:
        return identify.LoopSegment("x", 0.0, 1.0, n, 1.0, a, 1.0, -lag, lag, 1.0, 0.1)

    phi = identify.phi_curve([seg(2.0, 20.0, 1), seg(1.0, 10.0, 3), seg(1.01, 14.0, 1)])
    assert phi.amplitudes == pytest.approx((1.0025, 2.0)) and phi.lag_deg == pytest.approx((11.0, 20.0))
    assert phi.to_dict() == {"amplitudes": list(phi.amplitudes), "lag_deg": list(phi.lag_deg),
                             "freq_hz": [1.0, 1.0]}
    assert len(identify.phi_curve([seg(1.0, 10.0, 3), seg(1.01, 14.0, 1)], tol=0.001)) == 2


def test_to_dict_is_the_cli_json(tmp_path: Path, capsys) -> None:
    f1 = _csv(tmp_path / "a.csv", _stepped())
    f2 = _csv(tmp_path / "b.csv", _stepped(amps=(0.5, 3.0), lags_deg=(4.0, 30.0)))
    out = tmp_path / "phi.json"
    assert cli.main(["identify", str(f1), str(f2), "--json", str(out)]) == 0
    capsys.readouterr()
    res = identify.from_recordings([io.load(f1), io.load(f2)])
    assert res.to_dict() == json.loads(out.read_text())
    assert res.to_dict()["format"] == identify.LOOPS_FORMAT
    assert len(res.segments) == 4 and len(res.phi) == 4


def test_mistakes_name_the_argument() -> None:
    with pytest.raises(TypeError, match=r"^record: expected a phaserkit.io.Record, got dict"):
        identify.record_segments({"u": [0.0], "y": [0.0]})
    with pytest.raises(TypeError, match=r"^records\[1\]: expected a phaserkit.io.Record, got str"):
        identify.from_recordings([_stepped(), "b.csv"])
    with pytest.raises(ValueError, match=r"^records: at least one record"):
        identify.from_recordings([])
    with pytest.raises(ValueError, match=r"^tol: must be > 0"):
        identify.phi_curve([], tol=-1.0)
    with pytest.raises(TypeError, match=r"^segments\[0\]: expected a identify.LoopSegment, got dict"):
        identify.phi_curve([{"amplitude": 1.0}])
    with pytest.raises(ValueError, match=r"^stepped: no complete loop found .*larger than min_excursion\)$"):
        identify.record_segments(_stepped(), min_excursion=100.0)
