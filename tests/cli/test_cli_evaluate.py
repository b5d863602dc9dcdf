"""`phaserkit evaluate`: loop measures of recordings and of a design on a preset plant."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from _cli_records import lagged_record  # tests/cli/_cli_records.py

from phaserkit import cli


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--freq", "0"], "--freq:"),
        (["--freq", "nan"], "--freq:"),
        (["--freq", "1e-9"], "at most"),
        (["--freq", "0.1", "--gain", "-1"], "--gain"),
        (["--freq", "0.1", "--gain", "nan"], "--gain"),
        (["--freq", "0.1", "--periods", "0"], "--periods"),
    ],
)
def test_evaluate_preset_bad_numbers_exit_2(tmp_path: Path, capsys, extra, needle) -> None:
    des = tmp_path / "d.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(des)]) == 0
    capsys.readouterr()
    assert cli.main(["evaluate", "--plant", "sma", "--design", str(des), "--amplitude", "0.8"] + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle in err


def test_evaluate_recording_json(tmp_path: Path) -> None:
    from phaserkit import measures

    rec = lagged_record(tmp_path, amps=(1.0,), lags_deg=(15.0,), cycles=6)
    out = tmp_path / "m.json"
    assert cli.main(["evaluate", str(rec), "--json", str(out)]) == 0
    d = json.loads(out.read_text())["data"]
    loops = d["records"][0]["loops"]
    assert len(loops) == 5
    # an ellipse u = sin, y = 0.5 sin(. - 15 deg): M_a has a closed form (see test_measures)
    expected = sum(2 * 0.5 * math.sin(math.radians(15)) * math.sin(i * math.pi / 100) for i in range(101)) / 101
    for lp in loops:
        # the closed form is for a continuous ellipse: sampling and the cut at a detected minimum
        # (a sample either side) move M_a by ~1 %
        assert lp["M_a_mean"] == pytest.approx(expected, rel=0.02)
    assert d["P_C"] == pytest.approx(max(lp["M_a_mean"] for lp in loops), rel=1e-12)  # the same numbers
    del measures


def test_evaluate_design_on_preset_reduces_m_a(tmp_path: Path) -> None:
    ph = tmp_path / "p.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(ph)]) == 0
    out = tmp_path / "e.json"
    assert cli.main(["evaluate", "--plant", "sma", "--design", str(ph), "--amplitude", "0.8", "--freq", "0.02",
                     "--json", str(out), "--periods", "2"]) == 0
    sim = json.loads(out.read_text())["simulation"]
    assert sim["compensated"]["P_C"] < 0.2 * sim["open_loop"]["P_C"]


def test_evaluate_marks_an_oscillating_loop_gain(tmp_path: Path, capsys) -> None:
    # a loop gain far above the demo's ladder makes the SMA loop oscillate: M_a falls to ~0 while
    # M_l grows 300x; evaluate marks the point instead of reporting a 1e14x reduction
    ph = tmp_path / "p.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(ph)]) == 0
    out = tmp_path / "e.json"
    argv = ["evaluate", "--plant", "sma", "--design", str(ph), "--amplitude", "0.5", "--freq", "0.05",
            "--periods", "2", "--json", str(out)]
    assert cli.main(argv + ["--gain", "50"]) == 0
    comp = json.loads(out.read_text())["simulation"]["compensated"]
    assert comp["oscillating_points"] == 1 and comp["points"][0]["oscillating"]
    assert "UNSTABLE" in capsys.readouterr().out
    # a gain the ladder accepts is not marked
    assert cli.main(argv + ["--gain", "1"]) == 0
    comp = json.loads(out.read_text())["simulation"]["compensated"]
    assert comp["oscillating_points"] == 0 and "UNSTABLE" not in capsys.readouterr().out
