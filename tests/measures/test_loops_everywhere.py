"""One loop cutter (measures.loops) for every command: the same loops from one record in
identify, evaluate, fit and the closed-loop simulation the demo runs; the start-up part-loop marked
and left out of P_C; --lowpass-hz filters the whole record once, with zero phase, before cutting."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli, closedloop, measures, plants


def _record_from_rest(seed: int, f_hz: float = 0.5, amp: float = 1.2, rest_s: float = 1.3, phase: float = -0.8,
                      periods: int = 5, noise: float = 0.0):
    """The piezo preset at rest, then a sine switched on mid-cycle, rising (a jump down, then up,
    as in the real piezo recording): the first loop runs from the onset and does not close."""
    rng = np.random.default_rng(seed)
    p = plants.piezo()
    fs = p.fs
    t = np.arange(0, rest_s + periods / f_hz, 1 / fs)
    bias = 0.5 * sum(p.input_range)
    u = np.where(t < rest_s, bias, bias + amp * np.sin(2 * np.pi * f_hz * (t - rest_s) + phase))
    y = p.process(u)
    if noise:
        y = y + noise * np.ptp(y) * rng.standard_normal(y.size)
    return t, u, y, fs


def _write_csv(path: Path, t, u, y) -> Path:
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="", fmt="%.12g")
    return path


def test_startup_part_loop_is_marked_and_only_it() -> None:
    # onsets on the rising half below the rest level: the jump is the first minimum
    for seed, phase in ((0, -1.2), (1, -0.8), (2, -0.4)):
        t, u, y, fs = _record_from_rest(seed, phase=phase)
        lps = measures.loops(u, y)
        assert len(lps) >= 4
        assert lps[0].startup, f"phase {phase}: the loop across the onset is not marked"
        assert not any(lp.startup for lp in lps[1:])
        assert measures.steady(lps) == lps[1:]
        # the steady loops close; the start-up one does not (that is what marks it)
        for lp in lps[1:]:
            assert abs(lp.y[-1] - lp.y[0]) < 0.02 * np.ptp(lp.y)


def test_closed_first_loops_are_not_marked() -> None:
    # the record cut from a run already in steady state, and onsets whose first minimum is a real
    # one (the loop from it closes: a Preisach operator's major loop wipes the rest state out)
    t, u, y, fs = _record_from_rest(3, periods=8)
    k = int((1.3 + 3 / 0.5) * fs)
    lps = measures.loops(u[k:], y[k:])
    assert len(lps) >= 3 and not any(lp.startup for lp in lps)
    for phase in (0.5, 2.2, 4.0):
        t, u, y, fs = _record_from_rest(3, phase=phase)
        lps = measures.loops(u, y)
        assert len(lps) >= 4 and not any(lp.startup for lp in lps), phase


def test_drift_opens_every_loop_alike_and_marks_none() -> None:
    # a steady record with output drift: every loop's ends are ~14 % apart, the first no more
    t = np.arange(0, 6, 0.01)
    u = np.sin(2 * np.pi * t)
    y = np.sin(2 * np.pi * t - 0.3) + 0.3 * t
    lps = measures.loops(u, y)
    assert len(lps) == 5 and not any(lp.startup for lp in lps)


def test_a_records_only_loop_is_never_marked() -> None:
    # one quasi-static cycle from rest (0 -> 1 -> 0) through a play operator: its ends are 11 %
    # of the swing apart, but it is the whole measurement
    u = np.concatenate([np.linspace(0, 1, 101), np.linspace(1, 0, 101)[1:]])
    y = np.empty_like(u)
    state, r = 0.0, 0.1
    for i, v in enumerate(u):
        state = min(max(state, v - r), v + r)
        y[i] = state
    lps = measures.loops(u, y)
    assert len(lps) == 1 and abs(y[-1] - y[0]) > 0.1 * np.ptp(y) and not lps[0].startup


def test_close_tol_is_validated() -> None:
    u = np.sin(np.linspace(0, 20, 500))
    with pytest.raises(ValueError, match="close_tol"):
        measures.loops(u, u, close_tol=-1.0)
    with pytest.raises(TypeError, match="short_records"):
        measures.loops(u, u, short_records="yes")


def test_identify_evaluate_fit_cut_the_same_loops(tmp_path: Path, capsys, monkeypatch) -> None:
    t, u, y, fs = _record_from_rest(4, f_hz=1.0, periods=6, noise=0.002)
    f = _write_csv(tmp_path / "rec.csv", t, u, y)
    want = measures.loops(u, y)
    assert want[0].startup
    cuts: list = []
    orig = measures.loops

    def spy(*a, **k):
        got = orig(*a, **k)
        cuts.append([(lp.start, lp.stop, lp.startup) for lp in got])
        return got

    monkeypatch.setattr(measures, "loops", spy)
    assert cli.main(["identify", str(f), "--json", str(tmp_path / "i.json")]) == 0
    ident = json.loads((tmp_path / "i.json").read_text())
    assert cli.main(["evaluate", str(f), "--json", str(tmp_path / "e.json")]) == 0
    ev = json.loads((tmp_path / "e.json").read_text())
    ref = [(lp.start, lp.stop, lp.startup) for lp in want]
    assert cuts[0] == ref and cuts[1] == ref  # identify, then evaluate: the one cutter, same loops
    rows = ev["data"]["records"][0]["loops"]
    assert [r["startup"] for r in rows] == [s for _, _, s in ref]
    # identify's segments hold the steady loops, and name the start-up part-loop it left out
    assert sum(s["loops"] for s in ident["segments"]) == len(ref) - 1
    assert len(ident["startup_loops"]) == 1
    assert ident["startup_loops"][0]["start_s"] == pytest.approx(want[0].start / fs, abs=2 / fs)
    # P_C is the worst steady loop: the start-up one (much more open) is left out
    steady = [r["M_a_mean"] for r in rows if not r["startup"]]
    assert ev["data"]["records"][0]["P_C"] == pytest.approx(max(steady), rel=1e-12)
    assert rows[0]["M_a_mean"] > 2 * max(steady)
    out = capsys.readouterr().out
    assert "start-up" in out
    # fit cuts its held-out loops with the same function
    n_before = len(cuts)
    assert cli.main(["fit", str(f), "--effects", "none", "--json", str(tmp_path / "f.json"),
                     "--predictions", str(tmp_path / "p.csv")]) == 0
    assert len(cuts) > n_before
    rep = json.loads((tmp_path / "f.json").read_text())
    hl, h = rep["holdout_loops"], int(rep["holdout_start"])
    # the held-out part's loops are the cutter's on that part, and their measured M_a its
    _, uf, yf = np.loadtxt(f, delimiter=",", skiprows=1).T  # what fit read (12 digits)
    held = measures.steady(orig(uf[h:], yf[h:]))
    assert cuts[n_before] == [(lp.start, lp.stop, lp.startup) for lp in orig(uf[h:], yf[h:])]
    assert hl["loops"] == len(held) >= 1
    assert hl["M_a_measured"] == pytest.approx(float(np.median([lp.distance(mean=True) for lp in held])), rel=1e-9)


def test_closed_loop_measures_the_loop_the_cutter_gives(monkeypatch) -> None:
    # the demo's measures come from closedloop; its last period goes through measures.loops too
    p = plants.piezo()
    seen: list = []
    orig = measures.loops
    monkeypatch.setattr(measures, "loops", lambda *a, **k: seen.append(orig(*a, **k)) or seen[-1])
    bias = 0.5 * sum(p.input_range)
    r = closedloop.sine(1.0, 0.5, p.fs, periods=3, offset=bias)
    tr = closedloop.simulate(p, closedloop.Controller(bias=bias), r, period=int(round(p.fs / 0.5)))
    assert seen and len(seen[-1]) == 1
    lp = seen[-1][0]
    rr, yy = tr.loop_ry()
    assert lp.u.shape == rr.shape and np.array_equal(lp.u, rr) and np.array_equal(lp.y, yy)
    total = measures.loop_distance(lp.u, lp.y, 100)
    assert tr.measures.M_a == pytest.approx(total, rel=1e-12)
    # the measures are taken on the cutter's loop: a cutter that tilted y would move them
    tilt = lambda *a, **k: [replace(g, y=g.y + np.linspace(0, 0.5, g.y.size)) for g in orig(*a, **k)]  # noqa: E731
    monkeypatch.setattr(measures, "loops", tilt)
    tr2 = closedloop.simulate(p, closedloop.Controller(bias=bias), r, period=int(round(p.fs / 0.5)))
    tilted = replace(lp, y=lp.y + np.linspace(0, 0.5, lp.y.size))
    assert tr2.measures.M_a == pytest.approx(measures.loop_distance(tilted.u, tilted.y, 100), rel=1e-12)
    assert abs(tr2.measures.M_a - tr.measures.M_a) > 0.1 * tr.measures.M_a


def test_lowpass_filters_the_whole_record_with_zero_phase(tmp_path: Path) -> None:
    # noise raises M_l (the paper's reason for the low-pass); filtering the whole record once
    # with zero phase brings each loop back to the clean loop's M_l and M_a, where filtering each
    # loop from rest added a start-up jump (M_l up) and a one-way filter a lag (M_a up)
    t, u, y, fs = _record_from_rest(5, f_hz=1.0, periods=6)
    rng = np.random.default_rng(5)
    yn = y + 0.01 * np.ptp(y) * rng.standard_normal(y.size)
    clean = measures.steady(measures.loops(u, y))
    f = _write_csv(tmp_path / "noisy.csv", t, u, yn)
    assert cli.main(["evaluate", str(f), "--json", str(tmp_path / "raw.json")]) == 0
    assert cli.main(["evaluate", str(f), "--lowpass-hz", "20", "--json", str(tmp_path / "lp.json")]) == 0
    raw = [r for r in json.loads((tmp_path / "raw.json").read_text())["data"]["records"][0]["loops"] if not r["startup"]]
    lp = [r for r in json.loads((tmp_path / "lp.json").read_text())["data"]["records"][0]["loops"] if not r["startup"]]
    ml_clean = np.median([c.length() for c in clean])
    ma_clean = np.median([c.distance(mean=True) for c in clean])
    ml_raw, ml_lp = np.median([r["M_l"] for r in raw]), np.median([r["M_l"] for r in lp])
    ma_lp = np.median([r["M_a_mean"] for r in lp])
    assert ml_raw > 1.3 * ml_clean  # the noise the filter is there for
    # 20 Hz is 20x the excitation: the filtered loops keep the clean loop's length and opening
    # (the measures' own scale: a few per cent; the noise alone moved M_l by > 30 %)
    assert abs(ml_lp - ml_clean) < 0.03 * ml_clean
    assert abs(ma_lp - ma_clean) < 0.05 * ma_clean
    # zero phase: the loops are cut where the unfiltered record's are (a one-way 20 Hz filter
    # would delay both signals by ~11 ms, 22 samples at 2 kHz)
    for a, b in zip(raw, lp):
        assert abs(a["start_s"] - b["start_s"]) <= 3 / fs


def test_lowpass_out_of_range_names_the_option(tmp_path: Path, capsys) -> None:
    t, u, y, fs = _record_from_rest(6, f_hz=1.0, periods=4)
    f = _write_csv(tmp_path / "r.csv", t, u, y)
    assert cli.main(["evaluate", str(f), "--lowpass-hz", str(fs)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lowpass-hz" in err[0]


def _variable(tmp_path: Path, amps, name: str) -> Path:
    from phaserkit import design

    v = design.variable_phaser(amps, np.linspace(1.0, 3.0, len(amps)), (0.05, 5.0))
    path = tmp_path / name
    design.save(v, path)
    return path


def test_evaluate_refuses_a_schedule_that_does_not_cover_the_amplitudes(tmp_path: Path, capsys) -> None:
    far = _variable(tmp_path, [98.0, 400.0, 983.0], "far.json")
    rc = cli.main(["evaluate", "--plant", "piezo", "--design", str(far), "--amplitude", "0.5", "3.25", "--freq", "0.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "98-983" in err[0] and "0.5-3.25" in err[0] and "--design" in err[0] and "--amplitude" in err[0]
    # partly covered (one amplitude beyond the table's top) is refused too
    part = _variable(tmp_path, [0.5, 1.0, 2.0], "part.json")
    assert cli.main(["evaluate", "--plant", "piezo", "--design", str(part), "--amplitude", "0.5", "3.25",
                     "--freq", "0.5"]) == 2
    assert "0.5-2" in capsys.readouterr().err
    # covered: runs
    ok = _variable(tmp_path, [0.5, 1.5, 3.25], "ok.json")
    assert cli.main(["evaluate", "--plant", "piezo", "--design", str(ok), "--amplitude", "0.5", "3.25",
                     "--freq", "0.5"]) == 0


def test_out_without_matplotlib_fails_first(tmp_path: Path, capsys, monkeypatch) -> None:
    t, u, y, fs = _record_from_rest(7, f_hz=1.0, periods=4)
    f = _write_csv(tmp_path / "r.csv", t, u, y)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    for argv in (["identify", str(f)], ["evaluate", str(f)], ["demo"],
                 ["fit", str(f), "--json", str(tmp_path / "j.json"), "--predictions", str(tmp_path / "p.csv")]):
        out = tmp_path / ("report_" + argv[0])
        assert cli.main(argv + ["--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "phaserkit[plot]" in err[0] and "--out" in err[0], err
        assert not out.exists()  # nothing made, nothing run
        assert not (tmp_path / "j.json").exists()
