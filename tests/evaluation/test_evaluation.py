"""phaserkit.evaluation: the loop measures of recordings, and a design on a preset plant.

The library calls `phaserkit evaluate` makes: their to_dict() is the CLI's JSON for the same
input, P_C leaves the start-up part-loop out, the oscillating points are marked, and mistakes
raise ValueError/TypeError naming the argument.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli, closedloop, design, evaluation, io, measures


def _record(lag: float = 0.2, fs: float = 1000.0, noise: float = 0.0) -> io.Record:
    t = np.arange(int(4 * fs)) / fs
    u = np.sin(2 * np.pi * 2 * t)
    y = np.sin(2 * np.pi * 2 * t - lag) + noise * np.random.default_rng(1).standard_normal(t.size)
    return io.Record(t, u, y, fs, "rec", ("t", "u", "y"))


def _csv(path: Path, rec: io.Record) -> Path:
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(rec.t, rec.u, rec.y))
    path.write_text("t,u,y\n" + rows + "\n", encoding="utf-8")
    return path


def test_record_measures_are_the_cutters_loops() -> None:
    rec = _record()
    res = evaluation.record_measures(rec, n=50)
    lps = measures.loops(rec.u, rec.y)
    assert len(res.loops) == len(res.cut) == len(lps)
    for got, lp in zip(res.loops, lps):
        assert got.M_a == pytest.approx(lp.distance(50), rel=1e-12) and got.M_a_mean == pytest.approx(got.M_a / 51)
        assert got.freq_hz == pytest.approx(2.0, rel=0.01) and got.startup == lp.startup
    assert res.P_C == pytest.approx(max(lp.M_a_mean for lp in res.steady), rel=1e-12)


def test_lowpass_removes_noise_with_zero_phase() -> None:
    noisy = _record(noise=0.02)
    raw, lp = evaluation.record_measures(noisy), evaluation.record_measures(noisy, lowpass_hz=20.0)
    clean = evaluation.record_measures(_record())
    ml = lambda r: float(np.median([x.M_l for x in r.steady]))  # noqa: E731
    assert ml(raw) > 1.3 * ml(clean) and abs(ml(lp) - ml(clean)) < 0.03 * ml(clean)
    u, y = evaluation.lowpassed(noisy, 20.0)
    assert u.shape == noisy.u.shape and np.max(np.abs(u - noisy.u)[200:-200]) < 1e-3  # no shift of u


def test_recordings_measures_to_dict_is_the_cli_json(tmp_path: Path, capsys) -> None:
    f1 = _csv(tmp_path / "a.csv", _record(0.1))
    f2 = _csv(tmp_path / "b.csv", _record(0.3, noise=0.01))
    for extra, kw in (([], {}), (["--lowpass-hz", "30", "--n", "40"], {"lowpass_hz": 30.0, "n": 40})):
        out = tmp_path / "e.json"
        assert cli.main(["evaluate", str(f1), str(f2), "--json", str(out)] + extra) == 0
        capsys.readouterr()
        res = evaluation.recordings_measures([io.load(f1), io.load(f2)], **kw)
        assert {"data": res.to_dict()} == json.loads(out.read_text())
        assert res.P_C == max(r.P_C for r in res.records)


def test_compare_on_plant_to_dict_is_the_cli_json(tmp_path: Path, capsys) -> None:
    path = tmp_path / "p.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(path)]) == 0
    out = tmp_path / "e.json"
    assert cli.main(["evaluate", "--plant", "sma", "--design", str(path), "--amplitude", "0.5", "0.8",
                     "--freq", "0.05", "--periods", "2", "--gain", "1", "--rolloff-hz", "0.5",
                     "--json", str(out)]) == 0
    capsys.readouterr()
    ph = design.from_json(path.read_text())
    res = evaluation.compare_on_plant("sma", ph, [0.5, 0.8], [0.05], gain=1.0, rolloff_hz=0.5, periods=2,
                                      design_name=str(path))
    assert {"simulation": res.to_dict()} == json.loads(out.read_text())
    assert res.compensated.oscillating_points == 0 and res.open_loop.oscillating_points is None
    assert len(res.open_loop.traces) == len(res.open_loop.cases) == 2
    assert res.compensated.P_C < res.open_loop.P_C


def test_an_oscillating_loop_is_marked() -> None:
    ph = design.lead_phaser(38.0, (0.01, 0.1))
    res = evaluation.compare_on_plant("sma", ph, [0.5], [0.05], gain=50.0, periods=2)
    (o,), (c,) = res.open_loop.points, res.compensated.points
    assert c.oscillating and res.compensated.oscillating_points == 1
    assert not math.isfinite(c.M_l) or c.M_l > closedloop.OSCILLATION_RATIO * o.M_l
    assert o.oscillating is None and "oscillating" not in o.to_dict()


def test_mistakes_name_the_argument() -> None:
    ph = design.lead_phaser(38.0, (0.01, 0.1))
    with pytest.raises(ValueError, match=r"^amplitudes: 5.0 is outside \(0, 1.0\] for the sma plant$"):
        evaluation.compare_on_plant("sma", ph, [0.5, 5.0], [0.05])
    with pytest.raises(TypeError, match=r"^amplitudes\[0\]: expected a real number, got str"):
        evaluation.compare_on_plant("sma", ph, ["0.5"], [0.05])
    with pytest.raises(ValueError, match=r"^freqs_hz: must be > 0 and finite, got -1.0$"):
        evaluation.compare_on_plant("sma", ph, [0.5], [-1.0])
    with pytest.raises(ValueError, match=r"^gain: must be finite and >= 0"):
        evaluation.compare_on_plant("sma", ph, [0.5], [0.05], gain=-1.0)
    with pytest.raises(ValueError, match=r"^periods: must be >= 2, got 1$"):
        evaluation.compare_on_plant("sma", ph, [0.5], [0.05], periods=1)
    with pytest.raises(ValueError, match=r"^plant: expected one of 'sma', 'piezo', got 'pzt'$"):
        evaluation.compare_on_plant("pzt", ph, [0.5], [0.05])
    with pytest.raises(TypeError, match=r"^design: expected a phaser design"):
        evaluation.compare_on_plant("sma", object(), [0.5], [0.05])
    var = design.variable_phaser([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], (0.05, 5.0))
    with pytest.raises(ValueError, match=r"^design: scheduled on amplitudes 1-3, which do not cover the amplitudes 0.5"):
        evaluation.compare_on_plant("piezo", var, [0.5], [0.5])
    with pytest.raises(ValueError, match=r"^design: cannot run on the sma plant \(20 Hz\)"):
        evaluation.compare_on_plant("sma", design.lead_phaser(10.0, (100.0, 4000.0)), [0.5], [0.05])
    with pytest.raises(ValueError, match=r"^lowpass_hz: must lie in \(0, 500\) Hz"):
        evaluation.record_measures(_record(), lowpass_hz=600.0)
    with pytest.raises(TypeError, match=r"^record: expected a phaserkit.io.Record, got ndarray"):
        evaluation.record_measures(np.zeros(10))
    with pytest.raises(ValueError, match=r"^n: must be >= 1, got 0$"):
        evaluation.record_measures(_record(), n=0)
    with pytest.raises(ValueError, match=r"^rec: no complete loop found \(see min_excursion\)$"):
        evaluation.record_measures(_record(), min_excursion=10.0)
    with pytest.raises(TypeError, match=r"^records\[1\]: expected a phaserkit.io.Record, got str"):
        evaluation.recordings_measures([_record(), "b.csv"])
