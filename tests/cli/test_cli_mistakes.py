"""Each subcommand's usual mistakes: exit 2 and one line 'phaserkit <cmd>: error: <message>'.

The message names the option the way it was typed (``--fs``, never the library's ``fs:``), file
problems read the same everywhere, and no traceback or Python exception class shows. Plus
``phaserkit --version``.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import phaserkit
from phaserkit import cli

# library argument names a user cannot type: a message must never start a clause with them
_LIBRARY_NAME = re.compile(
    r"(?<![-\w.])(fs|freq_hz|freqs_hz|text|amplitudes?|band_hz|phi_deg|numtaps|path|key|columns|min_samples|"
    r"jitter|min_excursion|n_grid|lowpass_hz|integral_hz|rolloff_hz|holdout|effects|workers|sos|order|periods|"
    r"gain|placement|method|band|phi)(?:\s*[:=]|\[\d)"
)
_CLASS_NAME = re.compile(r"\b[A-Z]\w*(?:Error|Exception|Warning)\b|\[Errno|Traceback|ndarray")


def _csv(path: Path, fs: float = 200.0, f: float = 2.0, cycles: int = 4) -> Path:
    t = np.arange(int(cycles * fs / f)) / fs
    u = np.sin(2 * np.pi * f * t)
    y = 0.5 * np.sin(2 * np.pi * f * t - 0.3)
    path.write_text("t,u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, u, y)) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict:
    from scipy.io import savemat

    d = tmp_path_factory.mktemp("mistakes")
    rec = _csv(d / "rec.csv")
    a = np.genfromtxt(rec, delimiter=",", names=True)
    np.savez(d / "rec.npz", t=a["t"], u=a["u"], y=a["y"])
    np.savez(d / "rows.npz", u=np.vstack([a["u"], a["u"]]), y=np.vstack([a["y"], a["y"]]))
    savemat(d / "rec.mat", {"t": a["t"], "u": a["u"], "y": a["y"]})
    savemat(d / "st.mat", {"run1": {"t": a["t"], "u": a["u"], "y": a["y"]}, "other": np.arange(3.0)})
    (d / "folder").mkdir()
    (d / "short.csv").write_text("t,u,y\n0,1,2\n0.1,1,2\n", encoding="utf-8")
    (d / "phi.json").write_text('{"format": "phaserkit-identify", "version": 1, "phi": '
                                '{"amplitudes": [1.0, 2.0], "lag_deg": [10.0, 20.0]}}\n', encoding="utf-8")
    assert cli.main(["design", "--phi-deg", "20", "--band", "0.01", "0.1", "--json", str(d / "des.json")]) == 0
    assert cli.main(["design", "--phi-deg", "20", "--band", "0.1", "10", "--json", str(d / "des10.json")]) == 0
    locked = _csv(d / "locked.csv")
    locked.chmod(0)
    return {p.name: str(p) for p in d.iterdir()} | {"dir": str(d)}


def _fill(arg: str, files: dict) -> str:
    """'{rec.csv}' -> the fixture's path (str.format would read '.csv' as an attribute)."""
    return re.sub(r"\{([^}]+)\}", lambda m: files[m.group(1)], arg)


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


# (argv with {file} placeholders, text the message must hold: the option, or the file)
_SIM = ["--plant", "sma", "--design", "{des.json}", "--amplitude", "0.8"]
_FIT = ["--json", "{dir}/o.json", "--predictions", "{dir}/p.csv"]
MISTAKES = {
    "demo": [
        (["--workers", "0"], "--workers"),
        (["--workers", "-1"], "--workers"),
        (["--workers", "x"], "--workers"),
        (["--plant", "foo"], "--plant"),
        (["--json", "{folder}"], "--json"),
        (["--out", "{rec.csv}"], "--out"),
        (["--bogus"], "--bogus"),
    ],
    "identify": [
        (["{dir}/nope.csv"], "nope.csv: no such file"),
        (["{folder}"], "folder: is a folder, not a file"),
        (["."], ".: is a folder, not a file"),
        (["{locked.csv}"], "locked.csv: cannot be read (permission denied)"),
        (["{rec.csv}", "--fs", "0"], "--fs"),
        (["{rec.csv}", "--fs", "-1"], "--fs"),
        (["{rec.csv}", "--fs", "nan"], "--fs"),
        (["{rec.csv}", "--fs", "inf"], "--fs"),
        (["{rec.csv}", "--fs", "1e308"], "--fs"),
        (["{rec.csv}", "--fs", "x"], "--fs"),
        (["{rec.csv}", "--fs", "50"], "--fs"),  # disagrees with the time column
        (["{rec.csv}", "--columns", "u,y"], "--fs"),  # no time column and no --fs
        (["{rec.csv}", "--columns", "u,y", "--fs", "1e308"], "--fs"),
        (["{rec.csv}", "--columns", "a,b,c"], "--columns: column 'a' not found"),
        (["{rec.csv}", "--columns", "onlyone"], "--columns"),
        (["{rec.csv}", "--columns", "t,u,u"], "--columns"),
        (["{rec.csv}", "--columns", "a,b,c,d,e"], "--columns"),
        (["{rec.csv}", "--min-excursion", "0"], "--min-excursion"),
        (["{rec.csv}", "--min-excursion", "nan"], "--min-excursion"),
        (["{rec.csv}", "--min-excursion", "1e308"], "--min-excursion"),
        (["{rec.csv}", "--key", "foo"], "--key"),  # a CSV has no keys
        (["{rec.npz}", "--key", "foo"], "--key: no array 'foo' in rec.npz"),
        (["{rec.npz}", "--key", "3"], "--key: row 3"),
        (["{rows.npz}", "--columns", "u,y", "--fs", "50"], "--key"),  # rows but no --key
        (["{rows.npz}", "--columns", "u,y", "--fs", "50", "--key", "5"], "--key: row 5"),
        (["{rec.mat}", "--key", "foo"], "--key: variable 'foo' not found"),
        (["{rec.mat}", "--key", "1"], "--key: row 1"),
        (["{st.mat}", "--key", "other"], "--key: variable 'other'"),
        (["{st.mat}"], "--key"),  # the columns are inside a struct
        (["{short.csv}"], "short.csv"),
        (["{rec.csv}", "--bogus"], "--bogus"),
    ],
    "design": [
        (["--phi-deg", "nan", "--band", "0.1", "10"], "--phi-deg"),
        (["--phi-deg", "inf", "--band", "0.1", "10"], "--phi-deg"),
        (["--phi-deg", "1e308", "--band", "0.1", "10"], "--phi-deg"),
        (["--phi-deg", "95", "--band", "0.1", "10"], "--phi-deg"),
        (["--phi-deg", "x", "--band", "0.1", "10"], "--phi-deg"),
        (["--phi-deg", "20", "--band", "0", "10"], "--band"),
        (["--phi-deg", "20", "--band", "-1", "10"], "--band"),
        (["--phi-deg", "20", "--band", "nan", "10"], "--band (1st value)"),
        (["--phi-deg", "20", "--band", "0.1", "inf"], "--band (2nd value)"),
        (["--phi-deg", "20", "--band", "0.1", "1e308"], "--band"),
        (["--phi-deg", "20", "--band", "1", "1"], "--band"),
        (["--phi-deg", "20", "--band", "0.1"], "--band"),
        (["--phi-deg", "20", "--band", "0.1", "10", "3"], "unrecognized arguments: 3"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--order", "0"], "--order"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--order", "-1"], "--order"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--order", "1000"], "--order"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--order", "2.5"], "--order"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--method", "foo"], "--method"),
        (["--band", "0.1", "10"], "--phi-deg"),
        (["--from", "{dir}/nope.json", "--band", "0.1", "10"], "--from: "),
        (["--from", "{folder}", "--band", "0.1", "10"], "is a folder, not a file"),
        (["--from", "{locked.csv}", "--band", "0.1", "10"], "cannot be read (permission denied)"),
        (["--from", "{rec.csv}", "--band", "0.1", "10"], "--from: "),
        (["--from", "{rec.npz}", "--band", "0.1", "10"], "--from: "),
        (["--from", "{des.json}", "--band", "0.1", "10"], "--from: "),
        (["--from", "{phi.json}", "--band", "0.1", "10", "--amplitude", "nan"], "--amplitude"),
        (["--from", "{phi.json}", "--band", "0.1", "10", "--amplitude", "0"], "--amplitude"),
        (["--from", "{phi.json}", "--band", "0.1", "10", "--amplitude", "5"], "--amplitude"),
        (["--from", "{phi.json}", "--band", "0.1", "10", "--variable", "--order", "0"], "--order"),
        (["--phi-deg", "20", "--band", "0.1", "10", "--variable"], "--variable"),
    ],
    "evaluate": [
        ([], "DATA"),
        (["{dir}/nope.csv"], "nope.csv: no such file"),
        (["{folder}"], "is a folder, not a file"),
        (["{locked.csv}"], "cannot be read (permission denied)"),
        (["{rec.csv}", "--n", "0"], "--n"),
        (["{rec.csv}", "--n", "x"], "--n"),
        (["{rec.csv}", "--n", "100000000"], "--n"),
        (["{rec.csv}", "--lowpass-hz", "0"], "--lowpass-hz"),
        (["{rec.csv}", "--lowpass-hz", "nan"], "--lowpass-hz"),
        (["{rec.csv}", "--lowpass-hz", "1e308"], "--lowpass-hz"),
        (["{rec.csv}", "--fs", "0"], "--fs"),
        (["{rec.csv}", "--columns", "u,y"], "--fs"),
        (["{rec.csv}", "--columns", "t,u,z"], "--columns: column 'z' not found"),
        (["{rec.csv}", "--key", "1"], "--key"),
        (["{rec.npz}", "--key", "foo"], "--key: no array 'foo'"),
        (["{rec.csv}", "--gain", "1"], "--gain"),  # a simulation option without --plant
        (["--plant", "foo"], "--plant"),
        (["--plant", "sma"], "--design"),
        (["--plant", "sma", "--design", "{dir}/nope.json", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (["--plant", "sma", "--design", "{folder}", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (["--plant", "sma", "--design", "{rec.csv}", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (["--plant", "sma", "--design", "{rec.npz}", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (["--plant", "sma", "--design", "{phi.json}", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (["--plant", "sma", "--design", "{des10.json}", "--amplitude", "0.8", "--freq", "0.1"], "--design: "),
        (_SIM[:-1] + ["0", "--freq", "0.1"], "--amplitude"),
        (_SIM[:-1] + ["nan", "--freq", "0.1"], "--amplitude"),
        (_SIM[:-1] + ["1e308", "--freq", "0.1"], "--amplitude"),
        (_SIM[:-1] + ["x", "--freq", "0.1"], "--amplitude"),
        (_SIM + ["--freq", "0"], "--freq"),
        (_SIM + ["--freq", "-1"], "--freq"),
        (_SIM + ["--freq", "nan"], "--freq"),
        (_SIM + ["--freq", "inf"], "--freq"),
        (_SIM + ["--freq", "1e308"], "--freq"),
        (_SIM + ["--freq", "1e-308"], "--freq"),
        (_SIM + ["--freq", "x"], "--freq"),
        (_SIM + ["--freq", "0.1", "--gain", "-1"], "--gain"),
        (_SIM + ["--freq", "0.1", "--gain", "nan"], "--gain"),
        (_SIM + ["--freq", "0.1", "--gain", "1", "--integral-hz", "0"], "--integral-hz"),
        (_SIM + ["--freq", "0.1", "--gain", "1", "--integral-hz", "1e308"], "--integral-hz"),
        (_SIM + ["--freq", "0.1", "--gain", "1", "--rolloff-hz", "inf"], "--rolloff-hz"),
        (_SIM + ["--freq", "0.1", "--gain", "1", "--rolloff-hz", "1e308"], "--rolloff-hz"),
        (_SIM + ["--freq", "0.1", "--periods", "0"], "--periods"),
        (_SIM + ["--freq", "0.1", "--periods", "100000000000"], "--periods"),
        (_SIM + ["--freq", "0.1", "--placement", "foo"], "--placement"),
    ],
    "fit": [
        (["{dir}/nope.csv"] + _FIT, "nope.csv: no such file"),
        (["{folder}"] + _FIT, "is a folder, not a file"),
        (["{locked.csv}"] + _FIT, "cannot be read (permission denied)"),
        (["{rec.csv}"] + _FIT + ["--fs", "0"], "--fs"),
        (["{rec.csv}"] + _FIT + ["--fs", "nan"], "--fs"),
        (["{rec.csv}"] + _FIT + ["--fs", "1e308"], "--fs"),
        (["{rec.csv}"] + _FIT + ["--columns", "u,y"], "--fs"),
        (["{rec.csv}"] + _FIT + ["--columns", "a,b,c"], "--columns: column 'a' not found"),
        (["{rec.csv}"] + _FIT + ["--columns", "a"], "--columns"),
        (["{rec.csv}"] + _FIT + ["--key", "foo"], "--key"),
        (["{rec.npz}"] + _FIT + ["--key", "foo"], "--key: no array 'foo'"),
        (["{rec.mat}"] + _FIT + ["--key", "foo"], "--key: variable 'foo' not found"),
        (["{rec.csv}"] + _FIT + ["--holdout", "0"], "--holdout"),
        (["{rec.csv}"] + _FIT + ["--holdout", "nan"], "--holdout"),
        (["{rec.csv}"] + _FIT + ["--holdout", "x"], "--holdout"),
        (["{rec.csv}"] + _FIT + ["--effects", "foo"], "--effects"),
        (["{rec.csv}"] + _FIT + ["--n-grid", "0"], "--n-grid"),
        (["{rec.csv}"] + _FIT + ["--n-grid", "100000000"], "--n-grid"),
        (["{short.csv}"] + _FIT, "short.csv"),
        (["{rec.csv}", "--json", "{dir}/o.json"], "--predictions"),
        (["{rec.csv}", "--predictions", "{dir}/p.csv", "--json", "{folder}"], "--json"),
    ],
}
CASES = [pytest.param(cmd, argv, needle, id=f"{cmd}:{' '.join(argv) or '(nothing)'}")
         for cmd, table in MISTAKES.items() for argv, needle in table]


@pytest.mark.parametrize("cmd,argv,needle", CASES)
def test_mistake_is_one_line_exit_2(files, capsys, monkeypatch, cmd, argv, needle) -> None:
    if "{locked.csv}" in argv and os.geteuid() == 0:
        # root reads a chmod 000 file: let the permission check see what a user's process would
        locked = _fill("{locked.csv}", files)
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, *a, **k: False if str(p) == locked else real_access(p, mode, *a, **k))
    argv = [cmd] + [_fill(a, files) for a in argv]
    rc, out, err = _run(argv, capsys)
    assert rc == 2, (rc, out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), err
    line = lines[0]
    assert line.startswith(f"phaserkit {cmd}: error: ") and len(line) > len(f"phaserkit {cmd}: error: ") + 3, line
    msg = line[len(f"phaserkit {cmd}: error: "):]
    assert not _CLASS_NAME.search(msg), msg
    assert not _LIBRARY_NAME.search(msg), msg
    assert not re.search(r"(?<![-\w])argument\b", msg), msg  # argparse's 'argument --fs:' reworded
    assert needle in msg, msg


def test_file_problems_read_the_same_everywhere(files, capsys) -> None:
    """A missing file and a folder give the same words in every subcommand that reads files."""
    missing, folder = files["dir"] + "/nope.csv", files["folder"]
    argvs = {
        "identify": lambda f: ["identify", f],
        "evaluate": lambda f: ["evaluate", f],
        "fit": lambda f: ["fit", f, "--json", files["dir"] + "/o.json", "--predictions", files["dir"] + "/p.csv"],
        "design --from": lambda f: ["design", "--from", f, "--band", "0.1", "10"],
        "evaluate --design": lambda f: ["evaluate", "--plant", "sma", "--design", f, "--amplitude", "0.8",
                                        "--freq", "0.1"],
    }
    for name, make in argvs.items():
        for path, words in ((missing, "no such file"), (folder, "is a folder, not a file")):
            rc, _, err = _run(make(path), capsys)
            prefix = "--from: " if "--from" in name else "--design: " if "--design" in name else ""
            assert rc == 2 and err.split(": error: ", 1)[1] == f"{prefix}{path}: {words}\n", (name, err)


def test_translation_of_library_messages() -> None:
    """The central translation itself: leading library names become options, indices ordinals."""
    import argparse

    from phaserkit.cli import dispatch

    ns = argparse.Namespace(command="evaluate")
    assert dispatch._option_names("freq_hz: must be > 0, got 0.0", ns) == "--freq: must be > 0, got 0.0"
    assert dispatch._option_names("path: x.npz is not a readable NPZ file", ns) == "x.npz is not a readable NPZ file"
    assert dispatch._option_names("fs: required when columns ('u', 'y') name no time column", ns) == (
        "--fs: required when --columns 'u,y' names no time column")
    ns = argparse.Namespace(command="design")
    assert dispatch._option_names("band_hz[1]: must be finite", ns) == "--band (2nd value): must be finite"
    assert dispatch._option_names("phi_deg: must lie in (-90, 90)", ns) == "--phi-deg: must lie in (-90, 90)"
    # a name the subcommand has no option for is left alone (not turned into a made-up option)
    assert dispatch._option_names("holdout: bad", ns) == "holdout: bad"


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert re.fullmatch(r"phaserkit \d+\.\d+\S*\n", out), out
    assert out.split()[1] == cli.version()


def test_version_matches_pyproject() -> None:
    text = (Path(__file__).resolve().parents[2] / "pyproject.toml").read_text(encoding="utf-8")
    m = re.search(r'^\[project\][^\[]*?^version\s*=\s*"([^"]+)"', text, re.M | re.S)
    assert m is not None
    assert phaserkit.__version__ == m.group(1)


def test_version_without_metadata(monkeypatch) -> None:
    """Not installed (a source tree on PYTHONPATH): the package's own __version__."""
    import importlib.metadata as md

    def missing(name: str) -> str:
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(md, "version", missing)
    assert cli.version() == phaserkit.__version__


def test_subprocess_version_and_one_line() -> None:
    import subprocess

    env = dict(os.environ, PYTHONPATH=str(Path(phaserkit.__file__).resolve().parents[1]))
    ok = subprocess.run([sys.executable, "-m", "phaserkit", "--version"], capture_output=True, text=True, env=env)
    assert ok.returncode == 0 and ok.stdout.startswith("phaserkit ")
    bad = subprocess.run([sys.executable, "-m", "phaserkit", "identify", "."], capture_output=True, text=True, env=env)
    assert bad.returncode == 2 and bad.stderr == "phaserkit identify: error: .: is a folder, not a file\n"


def test_held_back_warnings_are_shown_once_with_their_count(tmp_path, capsys, recwarn, monkeypatch) -> None:
    # a computation that warns at every sample (a Python loop whose gain overflowed printed
    # 17,000 identical pairs of lines): the result is printed, then each distinct warning once
    # with its count. The loops run natively now and no longer warn, so the warnings come from a
    # stand-in wrapped around the evaluation.
    import warnings

    from phaserkit import design, evaluation

    real = evaluation.compare_on_plant

    def warning_every_sample(*args, **kwargs):
        for _ in range(17_000):
            warnings.warn("overflow encountered in scalar multiply", RuntimeWarning, stacklevel=1)
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluation, "compare_on_plant", warning_every_sample)
    d = tmp_path / "v.json"
    design.save(design.variable_phaser([0.5, 1.5, 3.25], [1.0, 2.0, 3.0], (0.05, 5.0)), d)
    rc = cli.main(["evaluate", "--plant", "piezo", "--design", str(d), "--amplitude", "0.5", "--freq", "0.5",
                   "--gain", "1e308", "--periods", "2"])
    assert rc == 0 and "P_C" in capsys.readouterr().out
    # under pytest, showwarning records rather than prints: what would be printed is recwarn
    shown = [str(w.message) for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert 1 <= len(shown) <= 3 and "times)" in shown[0], shown[:5]
