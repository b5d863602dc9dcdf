"""The command line on hostile input (issue 17): exit 2 and one short line each, memory bounded
by the record's size (peak RSS of the program measured in a subprocess), never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli
from phaserkit.cli import dispatch

PYTHON_DIR = str(Path(cli.__file__).resolve().parents[2])
LONGEST = dispatch.MAX_MESSAGE + len("phaserkit identify: error: ")
# the program with numpy imported takes some 40 MB; the files below are 300 MB (read whole before)
RSS_BOUND = 150 << 20

# `python -m phaserkit`, writing the process's peak RSS at exit to the file PEAK_RSS names. Read
# from /proc (VmHWM, this process's own): a child's ru_maxrss would include the RSS of the process
# it was forked from (here, pytest's).
_MEASURED = """
import atexit, os, runpy, sys

def peak():
    with open("/proc/self/status") as fh:
        kib = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
    with open(os.environ["PEAK_RSS"], "w") as out:
        out.write(str(kib * 1024))

atexit.register(peak)
sys.argv[0] = "phaserkit"
runpy.run_module("phaserkit", run_name="__main__", alter_sys=True)
"""

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="peak RSS is read from /proc (Linux)")


def run_measured(args: list[str], cwd: Path) -> tuple[int, str, int]:
    """`python -m phaserkit ARGS`: exit code, stderr and peak RSS in bytes."""
    env = {**os.environ, "PYTHONPATH": PYTHON_DIR, "PEAK_RSS": str(cwd / "peak.txt")}
    env.pop("PHASERKIT_TRACEBACK", None)
    r = subprocess.run([sys.executable, "-c", _MEASURED, *args], cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, timeout=120)
    return r.returncode, r.stderr, int((cwd / "peak.txt").read_text())


def one_short_line(err: str) -> str:
    assert err.count("\n") == 1 and err.endswith("\n") and "Traceback" not in err, err[:500]
    assert len(err) - 1 <= LONGEST, len(err)
    return err


def test_a_sparse_file_of_zero_bytes_is_refused_at_its_first_megabyte(tmp_path: Path) -> None:
    """(A 2 GB one took exit 1, 'field larger than field limit', at 4.1 GB RSS.)"""
    with open(tmp_path / "nul.csv", "wb") as fh:
        fh.truncate(300 << 20)
    with open(tmp_path / "line.csv", "wb") as fh:  # a header, then one line of 300 MB
        fh.write(b"t,u,y\n")
        fh.truncate(300 << 20)
    for name, line in (("nul.csv", 1), ("line.csv", 2)):
        rc, err, rss = run_measured(["identify", name], tmp_path)
        assert rc == 2, err[:500]
        assert one_short_line(err) == (f"phaserkit identify: error: {name}, line {line}: more than 1048576 "
                                       "characters without a line break (a CSV record has one row of values a line)\n")
        assert rss < RSS_BOUND, (name, rss)


def test_an_npz_bomb_is_refused_before_it_is_unpacked(tmp_path: Path) -> None:
    """(A 2 MB one reached 1.9 GB RSS before it was refused.) 3 arrays of 100 MB of zeros in 1.3 MB."""
    with zipfile.ZipFile(tmp_path / "bomb.npz", "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name in ("t", "u", "y"):
            with z.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                          "shape": (12_500_000,)})
                for _ in range(25):
                    fh.write(bytes(4_000_000))
    rc, err, rss = run_measured(["identify", "bomb.npz"], tmp_path)
    assert rc == 2
    assert one_short_line(err).startswith("phaserkit identify: error: bomb.npz: the columns 't', 'u', 'y' would "
                                          "unpack to 286 MiB from a 1.2 MiB file, refused before unpacking")
    assert rss < RSS_BOUND, rss


def test_deeply_nested_and_huge_json_files_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)  # exit 1 (RecursionError) before
    assert cli.main(["design", "--from", str(deep), "--band", "0.1", "1"]) == 2
    assert one_short_line(capsys.readouterr().err).endswith(
        f"error: --from: {deep}: not a JSON identify file (nested too deeply to read)\n")
    assert cli.main(["evaluate", "--plant", "sma", "--design", str(deep), "--amplitude", "1", "--freq", "0.1"]) == 2
    assert one_short_line(capsys.readouterr().err).endswith(
        f"error: --design: {deep}: not a JSON design file (nested too deeply to read)\n")
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as fh:
        fh.truncate(100 << 20)  # sparse: refused by its size, never read
    assert cli.main(["design", "--from", str(huge), "--band", "0.1", "1"]) == 2
    assert one_short_line(capsys.readouterr().err).endswith(
        f"error: --from: {huge}: 100 MiB is too large for a JSON identify file (at most 64 MiB)\n")


def test_a_file_without_line_breaks_is_not_echoed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """(A 200 MB one was echoed whole as the header of the error line.)"""
    (tmp_path / "big.csv").write_text("x" * (3 << 20))
    (tmp_path / "small.csv").write_text("x" * 500_000)  # under the line limit: a header of one name
    assert cli.main(["identify", str(tmp_path / "big.csv")]) == 2
    assert "big.csv, line 1: more than 1048576 characters" in one_short_line(capsys.readouterr().err)
    assert cli.main(["fit", str(tmp_path / "small.csv"), "--json", str(tmp_path / "r.json"),
                     "--predictions", str(tmp_path / "p.csv")]) == 2
    err = one_short_line(capsys.readouterr().err)
    assert err.startswith("phaserkit fit: error: --columns: column 't' not found in small.csv; available: 'xxx")


def test_a_row_with_an_extra_field_is_refused_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(200) / 100.0
    rows = [f"{a!r},{float(np.sin(6 * a))!r},{float(np.cos(6 * a))!r}" for a in t.tolist()]
    rows[50] += ",7"
    (tmp_path / "x.csv").write_text("t,u,y\n" + "\n".join(rows) + "\n")  # accepted silently before
    assert cli.main(["identify", str(tmp_path / "x.csv")]) == 2
    assert one_short_line(capsys.readouterr().err) == (
        "phaserkit identify: error: row 50 (line 52) of x.csv: 4 fields, but the header row names 3 columns "
        "(a value with no column)\n")


def test_native_messages_print_floats_in_g_and_are_cut(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """The extension once printed floats in full decimal (1e300 in 301 digits: a 632-character
    message); it writes them short now, and the command line writes any such number with %g."""
    from phaserkit import _native
    from phaserkit.cli import design as cli_design

    with pytest.raises(ValueError) as info:
        _native.Preisach.from_density(np.array([[1.0]]), 1e300, -1e300, None)
    assert str(info.value) == "u_max: must be > u_min (-1e+300 <= 1e+300)"
    # a message in the old form (another extension, an older build): the CLI still shortens it
    native = ValueError("u_max: must be > u_min (-1" + "0" * 300 + " <= 1" + "0" * 300 + ")")

    def build(args: object) -> None:
        raise native

    monkeypatch.setattr(cli_design, "build", build)
    assert cli.main(["design", "--phi-deg", "30", "--band", "0.01", "0.1"]) == 2
    assert one_short_line(capsys.readouterr().err) == (
        "phaserkit design: error: u_max: must be > u_min (-1e+300 <= 1e+300)\n")
    long = ValueError("x: " + "a very long reason, " * 40)
    monkeypatch.setattr(cli_design, "build", lambda args: (_ for _ in ()).throw(long))
    assert cli.main(["design", "--phi-deg", "30", "--band", "0.01", "0.1"]) == 2
    err = one_short_line(capsys.readouterr().err)
    cut = err[len("phaserkit design: error: "):-1]
    assert cut.endswith("...") and dispatch.MAX_MESSAGE - 3 <= len(cut) <= dispatch.MAX_MESSAGE


def test_python_reprs_are_left_as_they_are() -> None:
    for text in ("got 0.30000000000000004", "got 1e-05", "got 1234567890123456.0", "got 0.00012345678901234567",
                 "run_1234567890123456789012345.csv"):
        assert dispatch._readable(text) == text
    assert dispatch._readable("got -0." + "0" * 299 + "1 and " + "17" + "0" * 307) == "got -1e-300 and 1.7e+308"
