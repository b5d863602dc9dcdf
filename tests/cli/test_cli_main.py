"""The dispatcher: exit codes and one-line errors for every subcommand (in-process and as a
subprocess); each subcommand's own results are in tests/cli/test_cli_<subcommand>.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _cli_records import lagged_record, write_csv  # tests/cli/_cli_records.py

from phaserkit import cli


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["identify", "/no/such/file.csv"], "no such file"),
        (["identify", "{rec}", "--columns", "a,b,c"], "'a'"),
        (["identify", "{rec}", "--columns", "onlyone"], "--columns"),
        (["identify", "{flat}"], "no complete loop"),
        (["design", "--phi-deg", "95", "--band", "0.01", "0.1"], "error: --phi-deg: must lie in (-90, 90)"),
        (["design", "--phi-deg", "30", "--band", "0.1", "0.01"], "error: --band: must satisfy"),
        (["design", "--phi-deg", "30", "--band", "0.01", "0.1", "--order", "1000"], "error: --order: must be <= 64"),
        (["design", "--from", "{rec}", "--band", "0.1", "1"], "not a JSON"),
        (["design", "--phi-deg", "30", "--band", "0.01", "0.1", "--variable"], "--variable"),
        (["evaluate"], "give recordings"),
        (["evaluate", "--plant", "sma"], "--design"),
        (["evaluate", "{rec}", "--lowpass-hz", "500"], "--lowpass-hz"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(tmp_path: Path, capsys, argv, needle) -> None:
    rec = lagged_record(tmp_path)
    flat = write_csv(tmp_path / "flat.csv", np.arange(50) / 10.0, np.zeros(50), np.zeros(50))
    argv = [a.format(rec=rec, flat=flat) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle in err


def damaged_files(tmp_path: Path) -> dict:
    """Files a user may hand over by mistake: empty, truncated, foreign formats, binary."""
    files = {
        "empty.npz": b"",
        "zipbad.npz": b"PK\x03\x04 not really a zip archive",
        "text.npz": b"t,u,y\n0,1,2\n",
        "text.mat": b"not a MATLAB file at all\n",
        "empty.mat": b"",
        "bin.csv": bytes(range(128, 256)) * 4,
    }
    out = {}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
        out[name] = tmp_path / name
    np.save(tmp_path / "one.npy", np.arange(10.0))
    (tmp_path / "one.npy").rename(tmp_path / "npy_as.npz")
    out["npy_as.npz"] = tmp_path / "npy_as.npz"
    np.savez(tmp_path / "obj.npz", u=np.array([1, "a"], dtype=object), y=np.arange(2.0))
    out["obj.npz"] = tmp_path / "obj.npz"
    return out


@pytest.mark.parametrize("name", ["empty.npz", "zipbad.npz", "text.npz", "text.mat", "empty.mat", "bin.csv", "npy_as.npz", "obj.npz"])
@pytest.mark.parametrize("command", ["identify", "evaluate"])
def test_damaged_files_exit_2_naming_the_file(tmp_path: Path, capsys, name, command) -> None:
    path = damaged_files(tmp_path)[name]
    argv = [command, str(path)] + (["--columns", "u,y", "--fs", "100"] if name == "obj.npz" else [])
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert name in err


def test_unexpected_errors_are_one_line(monkeypatch, capsys) -> None:
    """A failure the checks do not know still prints one line (exit 1), no traceback."""
    from phaserkit.cli import design as cli_design

    def boom(args):
        raise ZeroDivisionError("division by zero somewhere")

    monkeypatch.setattr(cli_design, "run", boom)
    monkeypatch.delenv("PHASERKIT_TRACEBACK", raising=False)
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "ZeroDivisionError" in err


def test_bad_usage_exit_2() -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["design", "--phi-deg", "abc", "--band", "0.1", "1"])
    assert exc.value.code == 2


def test_subprocess_exit_codes(tmp_path: Path) -> None:
    ok = subprocess.run([sys.executable, "-m", "phaserkit.cli", "identify", "--help"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "examples:" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "phaserkit.cli", "identify", str(tmp_path / "missing.npz")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "Traceback" not in bad.stderr
