"""``phaserkit fit``: report files on good data, exit 2 with one line on bad input."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from phaserkit.cli import main

FS = 100.0


def _write_csv(path: Path, t: np.ndarray, u: np.ndarray, y: np.ndarray, header: str = "t,u,y") -> Path:
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header=header, comments="", fmt="%.12g")
    return path


def _drifting(n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    t = np.arange(n) / FS
    u = np.sin(2 * np.pi * 0.5 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.05 * t))
    y = np.tanh(2 * u) + 0.4 * t / t[-1] + 0.01 * rng.standard_normal(n)
    return t, u, y


def test_fit_writes_report_predictions_and_html(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t, u, y = _drifting()
    data = _write_csv(tmp_path / "rec.csv", t, u, y)
    rep, pred, out = tmp_path / "r.json", tmp_path / "p.csv", tmp_path / "html"
    code = main(["fit", str(data), "--json", str(rep), "--predictions", str(pred), "--out", str(out)])
    assert code == 0
    d = json.loads(rep.read_text())
    assert d["effects"][0] == "drift"
    assert d["rmse_after"] < d["rmse_before"]
    assert math.isclose(d["holdout_start_s"], t[int(round(0.7 * t.size))], rel_tol=1e-9)
    assert d["effect_details"][0]["evidence"]["tests"]["drift"]["significant"] is True
    with open(pred, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "y", "y_base", "y_model"]
    assert len(rows) == t.size + 1
    arr = np.array(rows[1:], dtype=float)
    # the predictions file holds 10 significant digits (%.10g) of values read from 12 (%.12g): each
    # value within 5e-10 + 5e-12 of itself, relative to itself, so rtol=1e-9 and no absolute floor
    # (measured 4.75e-10 for y, times exact; the old atol=1e-9 let a near-zero y be off by 1e-9)
    np.testing.assert_allclose(arr[:, 0], t, rtol=1e-9, atol=0)
    np.testing.assert_allclose(arr[:, 1], y, rtol=1e-9, atol=0)
    # the report's held-out errors are those of the written predictions (the slack is the text
    # rounding of a time, relative to it; a sample is 0.01 s)
    h = arr[:, 0] >= d["holdout_start_s"] * (1 - 1e-9)
    # RMSEs of predictions written to 10 digits: at worst 5e-10 x their peak (1.33) / rmse_after
    # (0.023) = 2.9e-8 relative; 1e-6 keeps 30x (measured 2.6e-10 and 2.4e-11)
    assert math.isclose(float(np.sqrt(np.mean((arr[h, 1] - arr[h, 3]) ** 2))), d["rmse_after"], rel_tol=1e-6)
    assert math.isclose(float(np.sqrt(np.mean((arr[h, 1] - arr[h, 2]) ** 2))), d["rmse_before"], rel_tol=1e-6)
    html = (out / "index.html").read_text()
    assert "drift" in html and "loops.png" in html
    assert (out / "loops.png").stat().st_size > 1000
    assert (out / "residuals.png").stat().st_size > 1000
    assert "drift" in capsys.readouterr().out


def test_fit_reads_npz_with_fs(tmp_path: Path) -> None:
    t, u, y = _drifting()
    np.savez(tmp_path / "rec.npz", u=u, y=y)
    rep, pred = tmp_path / "r.json", tmp_path / "p.csv"
    argv = ["fit", str(tmp_path / "rec.npz"), "--fs", str(FS), "--columns", "u,y", "--effects", "none"]
    code = main([*argv, "--json", str(rep), "--predictions", str(pred)])
    assert code == 0
    d = json.loads(rep.read_text())
    assert d["effects"] == [] and d["rmse_after"] == d["rmse_before"]


def _bad_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    t, u, y = _drifting()
    cases: dict[str, tuple[list[str], str]] = {}
    short = _write_csv(tmp / "short.csv", t[:50], u[:50], y[:50])
    cases["too short"] = ([str(short)], "short")
    const = _write_csv(tmp / "const.csv", t, np.full_like(u, 0.3), y)
    cases["constant input"] = ([str(const)], "constant")
    yn = y.copy()
    yn[77] = np.nan
    nan = _write_csv(tmp / "nan.csv", t, u, yn)
    cases["nan"] = ([str(nan)], "77")
    np.savez(tmp / "mismatch.npz", u=u, y=y[:-10])
    cases["mismatched lengths"] = ([str(tmp / "mismatch.npz"), "--fs", "100", "--columns", "u,y"], "")
    ok = _write_csv(tmp / "ok.csv", t, u, y)
    cases["holdout 0"] = ([str(ok), "--holdout", "0"], "holdout")
    cases["holdout 0.9"] = ([str(ok), "--holdout", "0.9"], "holdout")
    cases["holdout 1.2"] = ([str(ok), "--holdout", "1.2"], "holdout")
    cases["missing file"] = ([str(tmp / "nope.csv")], "")
    # a time column that is present is checked even when --fs is given
    cases["fs against time column"] = ([str(ok), "--fs", str(FS / 2)], "fs")
    back = _write_csv(tmp / "back.csv", t[::-1].copy(), u, y)
    cases["time reversed with fs"] = ([str(back), "--fs", str(FS)], "")
    return cases


@pytest.mark.parametrize(
    "case",
    ["too short", "constant input", "nan", "mismatched lengths", "holdout 0", "holdout 0.9", "holdout 1.2", "missing file",
     "fs against time column", "time reversed with fs"],
)
def test_bad_input_exits_2_with_one_line(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, needle = _bad_cases(tmp_path)[case]
    rep, pred = tmp_path / "r.json", tmp_path / "p.csv"
    code = main(["fit", *argv, "--json", str(rep), "--predictions", str(pred)])
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert needle.lower() in lines[0].lower()
    assert "Traceback" not in err
    assert not rep.exists() and not pred.exists()


def test_npz_without_time_column_takes_fs(tmp_path: Path) -> None:
    t, u, y = _drifting()
    np.savez(tmp_path / "rec.npz", u=u, y=y)
    rep, pred = tmp_path / "r.json", tmp_path / "p.csv"
    code = main(["fit", str(tmp_path / "rec.npz"), "--fs", str(FS), "--json", str(rep), "--predictions", str(pred)])
    assert code == 0
    assert json.loads(rep.read_text())["effects"][:1] == ["drift"]
