"""CLI options that used to be ignored or clamped silently, and outputs checked before any work."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli


def _run(capsys, argv: list[str]) -> tuple[int, str]:
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


def _phi_file(tmp_path: Path, amps, lags, name: str = "phi.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps({"format": "phaserkit-identify", "version": 1, "segments": [],
                             "phi": {"amplitudes": amps, "lag_deg": lags, "freq_hz": [1.0] * len(amps)}}))
    return p


def _rec(tmp_path: Path) -> Path:
    t = np.arange(800) / 200.0
    u = np.sin(2 * np.pi * t)
    y = np.sin(2 * np.pi * t - 0.2)
    p = tmp_path / "rec.csv"
    p.write_text("t,u,y\n" + "\n".join(f"{a!r},{b!r},{c!r}" for a, b, c in zip(t.tolist(), u.tolist(), y.tolist())) + "\n")
    return p


@pytest.mark.parametrize("extra, needle", [
    (["--gain", "0.5"], "--gain"),
    (["--design", "d.json"], "--design"),
    (["--freq", "1"], "--freq"),
    (["--periods", "8"], "--periods"),
])
def test_simulation_options_without_a_plant_are_refused(tmp_path, capsys, extra, needle) -> None:
    rc, err = _run(capsys, ["evaluate", str(_rec(tmp_path)), *extra])
    assert rc == 2 and needle in err and len(err.splitlines()) == 1


def test_lowpass_without_recordings_is_refused(tmp_path, capsys) -> None:
    rc, err = _run(capsys, ["evaluate", "--plant", "sma", "--design", "d.json", "--amplitude", "1",
                            "--freq", "0.1", "--lowpass-hz", "3"])
    assert rc == 2 and "--lowpass-hz" in err


def test_outputs_are_checked_before_the_work(tmp_path, capsys) -> None:
    missing_data = str(tmp_path / "no_such_file.csv")
    rc, err = _run(capsys, ["identify", missing_data, "--json", str(tmp_path / "nope" / "phi.json")])
    assert rc == 2 and "--json" in err and "no such folder" in err  # not the missing data file
    rc, err = _run(capsys, ["identify", str(_rec(tmp_path)), "--json", str(tmp_path)])
    assert rc == 2 and "--json" in err and "folder" in err
    afile = tmp_path / "plain.txt"
    afile.write_text("x")
    rc, err = _run(capsys, ["identify", str(_rec(tmp_path)), "--out", str(afile)])
    assert rc == 2 and "--out" in err
    # a report folder that does not exist yet is fine
    assert cli.main(["identify", str(_rec(tmp_path)), "--out", str(tmp_path / "new" / "report")]) == 0


@pytest.mark.parametrize("amps, lags, needle", [
    ([1.0, float("nan")], [5.0, 6.0], "amplitudes[1]"),
    ([2.0, 1.0], [5.0, 6.0], "increasing"),
    ([1.0, 2.0], [5.0, 95.0], "lag_deg[1]"),
    ([[1.0, 2.0]], [[5.0, 6.0]], "two lists"),
])
def test_malformed_phi_files_are_refused(tmp_path, capsys, amps, lags, needle) -> None:
    p = _phi_file(tmp_path, amps, lags)
    rc, err = _run(capsys, ["design", "--from", str(p), "--band", "0.1", "10"])
    assert rc == 2 and needle in err


def test_amplitude_must_lie_in_phi_of_a(tmp_path, capsys) -> None:
    p = _phi_file(tmp_path, [1.0, 2.0, 3.0], [5.0, 10.0, 20.0])
    rc, err = _run(capsys, ["design", "--from", str(p), "--band", "0.1", "10", "--amplitude", "5"])
    assert rc == 2 and "--amplitude" in err and "[1, 3]" in err
    out = tmp_path / "d.json"
    assert cli.main(["design", "--from", str(p), "--band", "0.1", "10", "--amplitude", "2.5", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["phi_deg"] == pytest.approx(15.0)
    rc, err = _run(capsys, ["design", "--phi-deg", "10", "--band", "0.1", "10", "--amplitude", "2"])
    assert rc == 2 and "--amplitude" in err and "--from" in err
    rc, err = _run(capsys, ["design", "--from", str(p), "--band", "0.1", "10", "--variable", "--amplitude", "2"])
    assert rc == 2 and "--amplitude" in err
