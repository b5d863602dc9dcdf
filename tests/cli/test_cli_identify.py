"""`phaserkit identify`: phi(A) from recordings, against known lags and an independent fit."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _cli_records import lagged_record  # tests/cli/_cli_records.py

from phaserkit import cli


def test_identify_recovers_lag_per_amplitude(tmp_path: Path, capsys) -> None:
    rec = lagged_record(tmp_path)
    out = tmp_path / "phi.json"
    assert cli.main(["identify", str(rec), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "phaserkit-identify"
    phi = d["phi"]
    assert len(phi["amplitudes"]) == 2
    np.testing.assert_allclose(phi["amplitudes"], [1.0, 2.0], rtol=0.01)
    # degrees, not rounding: the segments' whole cycles are cut at detected minima, so the period
    # may be off by a sample; 0.05 deg is a fifth of the first harmonic's phase resolution there
    np.testing.assert_allclose(phi["lag_deg"], [10.0, 20.0], atol=0.05)
    np.testing.assert_allclose(phi["freq_hz"], [2.0, 2.0], rtol=0.01)  # one sample of a period
    for s in d["segments"]:
        assert s["gain"] == pytest.approx(0.5, rel=0.01)
    assert "lag deg" in capsys.readouterr().out


def test_identify_on_real_piezo(shared_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "phi.json"
    f = shared_data / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz"
    assert cli.main(["identify", str(f), "--columns", "t_s,u_V,y_um", "--json", str(out)]) == 0
    segs = json.loads(out.read_text())["segments"]
    steady = max(segs, key=lambda s: s["loops"])
    assert steady["loops"] == 5 and steady["freq_hz"] == pytest.approx(1.0, rel=1e-3)
    # an independent fit: least squares on sin/cos over the same whole cycles
    d = np.load(f)
    fs = 1.0 / float(np.median(np.diff(d["t_s"])))
    a, b = int(round(steady["start_s"] * fs)), int(round(steady["stop_s"] * fs))
    t = np.arange(b - a) / fs
    basis = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), np.ones_like(t)])
    cu = np.linalg.lstsq(basis, d["u_V"][a:b].astype(float), rcond=None)[0]
    cy = np.linalg.lstsq(basis, d["y_um"][a:b].astype(float), rcond=None)[0]
    lag = math.degrees(math.atan2(cu[1], cu[0]) - math.atan2(cy[1], cy[0]))
    # two estimators of one noisy record (0.05 um rms noise; measured 0.002 deg apart): the
    # DFT's harmonics against a 1 Hz-only fit; 0.1 deg leaves the other harmonics' leakage room
    assert steady["lag_deg"] == pytest.approx(lag, abs=0.1)
    assert 7.0 < steady["lag_deg"] < 8.0  # the folder's note: about 7.5 deg
