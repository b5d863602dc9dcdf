"""Ctrl-C at any moment of a command (issue 17): exit 130 and one line on stderr, no traceback;
every output is the earlier complete file or absent, never a part; no temporary is left.

Real SIGINTs throughout: sent by the process to itself at an exact moment (the n-th write into an
output, a rename of the final step, an import of the start-up), in this process and in the program
itself (a subprocess), and a few sent to a running ``phaserkit demo``'s process group at random
moments, as a terminal's Ctrl-C is.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _cli_records import lagged_record  # tests/cli/_cli_records.py

from phaserkit import _atomic, cli

PYTHON_DIR = str(Path(cli.__file__).resolve().parents[2])  # this tree's python/, for subprocesses
EARLIER = {"r.json": "earlier report\n", "p.csv": "earlier predictions\n",
           "html/index.html": "earlier page", "html/loops.png": "earlier figure"}


def leftovers(root: Path) -> list[str]:
    """Temporaries of phaserkit._atomic anywhere under `root`."""
    return sorted(str(p.relative_to(root)) for p in root.rglob(".*") if p.name.endswith((".tmp", ".old")))


def earlier_outputs(root: Path) -> Path:
    """A folder holding the outputs of an earlier run (the report folder: only report files)."""
    root.mkdir()
    for rel, text in EARLIER.items():
        (root / rel).parent.mkdir(exist_ok=True)
        (root / rel).write_text(text)
    return root


def assert_earlier(root: Path) -> None:
    """Every output is the earlier one, whole, and the report folder holds nothing new."""
    for rel, text in EARLIER.items():
        assert (root / rel).read_text() == text, rel
    assert sorted(p.name for p in (root / "html").iterdir()) == ["index.html", "loops.png"]
    assert leftovers(root) == []


class Trip:
    """Counts the writes into output files (every one goes through phaserkit._atomic) and, at
    write number `at`, writes half of it and sends SIGINT to this process."""

    def __init__(self, at: int | None = None) -> None:
        self.at, self.count = at, 0

    def open(self, *args: Any, **kwargs: Any) -> Any:
        return _Tripping(open(*args, **kwargs), self)


class _Tripping:
    def __init__(self, fh: Any, trip: Trip) -> None:
        self._fh, self._trip = fh, trip

    def write(self, data: Any) -> int:
        self._trip.count += 1
        if self._trip.count == self._trip.at:
            self._fh.write(data[: len(data) // 2])
            self._fh.flush()
            os.kill(os.getpid(), signal.SIGINT)
        return int(self._fh.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._fh, name)


class _OsSignalling:
    """os for phaserkit._atomic, sending SIGINT at the first call of `name` (a rename of the final
    step, which Ctrl-C must not cut)."""

    def __init__(self, name: str) -> None:
        self._name, self._sent = name, False

    def __getattr__(self, attr: str) -> Any:
        real = getattr(os, attr)
        if attr != self._name:
            return real

        def call(*args: Any, **kwargs: Any) -> Any:
            if not self._sent:
                self._sent = True
                os.kill(os.getpid(), signal.SIGINT)
            return real(*args, **kwargs)

        return call


@pytest.fixture(scope="module")
def fitted() -> tuple[np.ndarray, np.ndarray, float, Any]:
    """One fit of a short drifting record: the commands below reuse it (the writes are tested)."""
    from phaserkit import model

    fs = 100.0
    t = np.arange(1000) / fs
    u = np.sin(2 * np.pi * 0.5 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.05 * t))
    y = np.tanh(2 * u) + 0.4 * t / t[-1] + 0.01 * np.random.default_rng(1).standard_normal(t.size)
    return t, u, y, model.fit(u, y, fs, effects="none", n_grid=8)


class _Demo:
    """What phaserkit.procedure.run returns, for ``demo --json`` (the procedure is not tested)."""

    tables = ["Table I (stand-in)"]
    random_tables = ("Table III (stand-in)",)
    plants: list = []

    def to_dict(self) -> dict:
        return {"tables": [{"row": k, "M_a": 0.1 * k} for k in range(500)]}


def _command(name: str, work: Path, monkeypatch: pytest.MonkeyPatch, fitted: Any) -> list[str]:
    """The argv of command `name` writing into `work`, its slow computation replaced where it is
    not what is tested, and figures written as a few chunks of bytes (matplotlib's drawing is not
    what is tested either)."""
    from matplotlib.figure import Figure

    def savefig(fig: Any, fh: Any, **kwargs: Any) -> None:
        for k in range(4):
            fh.write(b"PNG part %d;" % k * 40)

    monkeypatch.setattr(Figure, "savefig", savefig)
    out = ["--json", str(work / "r.json")]
    if name == "fit":
        from phaserkit import model

        t, u, y, res = fitted
        rec = work / "rec.csv"
        np.savetxt(rec, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="", fmt="%.12g")
        monkeypatch.setattr(model, "fit", lambda *a, **k: res)
        return ["fit", str(rec), *out, "--predictions", str(work / "p.csv"), "--out", str(work / "html")]
    if name == "identify":
        return ["identify", str(lagged_record(work)), *out, "--out", str(work / "html")]
    if name == "design":
        return ["design", "--phi-deg", "30", "--band", "0.01", "0.1", *out, "--out", str(work / "html")]
    from phaserkit import procedure

    monkeypatch.setattr(procedure, "run", lambda *a, **k: _Demo())
    return ["demo", "--plant", "sma", *out]


@pytest.mark.parametrize("name", ["fit", "identify", "design", "demo"])
def test_an_interrupt_while_writing_leaves_the_earlier_outputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str], fitted: Any,
                                                               name: str) -> None:
    # the whole run, counting its writes (and checking it succeeds with these stand-ins)
    work = earlier_outputs(tmp_path / "whole")
    argv = _command(name, work, monkeypatch, fitted)
    count = Trip()
    monkeypatch.setattr(_atomic, "open", count.open, raising=False)
    assert cli.main(argv) == 0
    capsys.readouterr()
    assert (work / "r.json").read_text() != EARLIER["r.json"] and leftovers(work) == []
    new_json = (work / "r.json").read_text()
    assert count.count >= (1 if name == "demo" else 3)
    for at in sorted({1, (count.count + 1) // 2, count.count}):
        work = earlier_outputs(tmp_path / f"at{at}")
        argv = _command(name, work, monkeypatch, fitted)
        monkeypatch.setattr(_atomic, "open", Trip(at).open, raising=False)
        assert cli.main(argv) == 130, at
        err = capsys.readouterr().err
        assert err == f"phaserkit {name}: interrupted\n", (at, err)
        assert_earlier(work)
    # Ctrl-C during the final renames is held until they are done: every output is the new one
    work = earlier_outputs(tmp_path / "renaming")
    argv = _command(name, work, monkeypatch, fitted)
    monkeypatch.setattr(_atomic, "open", open, raising=False)
    monkeypatch.setattr(_atomic, "os", _OsSignalling("replace" if name == "demo" else "rename"))
    assert cli.main(argv) == 130
    assert capsys.readouterr().err == f"phaserkit {name}: interrupted\n"
    assert (work / "r.json").read_text().replace(str(work), str(tmp_path / "whole")) == new_json
    if name != "demo":
        assert "earlier" not in (work / "html" / "index.html").read_text()
    assert leftovers(work) == []
    # the handler of SIGINT is this process's own again
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_interrupt_before_any_write_changes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str], fitted: Any) -> None:
    from phaserkit import model

    work = earlier_outputs(tmp_path / "w")
    argv = _command("fit", work, monkeypatch, fitted)

    def interrupted_fit(*args: Any, **kwargs: Any) -> Any:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)  # the handler runs as soon as the sleep is interrupted
        raise AssertionError("not interrupted")

    monkeypatch.setattr(model, "fit", interrupted_fit)
    assert cli.main(argv) == 130
    assert capsys.readouterr().err == "phaserkit fit: interrupted\n"
    assert_earlier(work)


def test_a_ctrl_c_in_a_finalizer_still_ends_the_run_in_one_line(monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A KeyboardInterrupt raised inside __del__ cannot propagate: Python would print it as
    'Exception ignored in ...' and carry on. The run reports it as the interrupt instead."""
    from phaserkit.cli import design as cli_design

    class Finalized:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10_000):  # the handler runs here, inside the finalizer
                pass

    real = cli_design.run

    def run(args: Any) -> int:
        Finalized()  # collected at once
        return real(args)

    monkeypatch.setattr(cli_design, "run", run)
    assert cli.main(["design", "--phi-deg", "30", "--band", "0.01", "0.1"]) == 130
    assert capsys.readouterr().err == "phaserkit design: interrupted\n"


# ------------------------------------------------------------------ the program, in a subprocess

def _program(driver: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run `driver` (Python source that ends by running ``python -m phaserkit``) with `args`."""
    env = {**os.environ, "PYTHONPATH": PYTHON_DIR}
    env.pop("PHASERKIT_TRACEBACK", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(driver), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


# SIGINT when a module's import starts (given by INTERRUPT_AT_IMPORT), then `python -m phaserkit`
_AT_IMPORT = """
    import os, runpy, signal, sys

    class Interrupt:
        def find_spec(self, name, path=None, target=None):
            if name == os.environ["INTERRUPT_AT_IMPORT"]:
                sys.meta_path.remove(self)
                os.kill(os.getpid(), signal.SIGINT)
            return None

    sys.meta_path.insert(0, Interrupt())
    sys.argv[0] = "phaserkit"
    runpy.run_module("phaserkit", run_name="__main__", alter_sys=True)
"""


@pytest.mark.parametrize("module", ["phaserkit.cli.dispatch", "numpy", "phaserkit.design", "matplotlib"])
def test_an_interrupt_during_the_start_up_imports_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              module: str) -> None:
    """The subcommands (the dispatcher's import), numpy, the design code (imported when the
    design is computed) and matplotlib (imported to check --out before any work)."""
    monkeypatch.setenv("INTERRUPT_AT_IMPORT", module)
    r = _program(_AT_IMPORT, ["design", "--phi-deg", "30", "--band", "0.01", "0.1", "--json", "d.json",
                              "--out", "rep"], tmp_path)
    assert (r.returncode, r.stderr) == (130, "phaserkit design: interrupted\n")
    assert list(tmp_path.iterdir()) == []


# SIGINT at write number INTERRUPT_AT_WRITE into an output (real figures), then the program
_AT_WRITE = """
    import os, runpy, signal, sys
    from phaserkit import _atomic

    at, count = int(os.environ["INTERRUPT_AT_WRITE"]), [0]

    class Tripping:
        def __init__(self, fh):
            self._fh = fh
        def write(self, data):
            count[0] += 1
            if count[0] == at:
                self._fh.write(data[: len(data) // 2])
                os.kill(os.getpid(), signal.SIGINT)
            return self._fh.write(data)
        def __getattr__(self, name):
            return getattr(self._fh, name)

    _atomic.open = lambda *a, **k: Tripping(open(*a, **k))
    sys.argv[0] = "phaserkit"
    runpy.run_module("phaserkit", run_name="__main__", alter_sys=True)
"""


def test_the_program_interrupted_while_it_writes_a_figure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = earlier_outputs(tmp_path / "w")
    monkeypatch.setenv("INTERRUPT_AT_WRITE", "3")  # the json is written in one call: the 3rd is in the PNG
    r = _program(_AT_WRITE, ["design", "--phi-deg", "30", "--band", "0.01", "0.1", "--json", "r.json",
                             "--out", "html"], work)
    assert (r.returncode, r.stderr) == (130, "phaserkit design: interrupted\n")
    assert_earlier(work)


def test_ctrl_c_to_a_running_demo_at_random_moments(tmp_path: Path) -> None:
    """As a terminal does: SIGINT to the demo's whole process group (its worker processes too),
    at a random moment after it has started work (its first progress line), up to its end."""
    env = {**os.environ, "PYTHONPATH": PYTHON_DIR}
    rng = random.Random()
    seed = rng.randrange(10**6)
    rng.seed(seed)
    outcomes = []
    for k in range(3):
        work = tmp_path / f"run{k}"
        work.mkdir()
        (work / "t.json").write_text("earlier\n")
        p = subprocess.Popen([sys.executable, "-m", "phaserkit", "demo", "--plant", "sma", "--json", "t.json",
                              "--no-progress"], cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             start_new_session=True)
        assert p.stderr is not None
        first = p.stderr.readline()  # the demo has started its work
        delay = rng.uniform(0.0, 3.0)
        time.sleep(delay)
        try:
            os.killpg(p.pid, signal.SIGINT)
        except ProcessLookupError:  # already done
            pass
        out, err = p.communicate(timeout=120)
        # the demo's own lines: progress, notes and 'wrote t.json' once the file is in place
        lines = [ln for ln in (first.decode() + err.decode()).splitlines()
                 if "s [sma]" not in ln and not ln.startswith("note: ")]
        why = f"seed {seed}, run {k}, delay {delay:.3f} s: rc {p.returncode}, stderr {lines}"
        assert "Traceback" not in err.decode(), why
        assert p.returncode in (0, 130), why
        text = (work / "t.json").read_text()
        if p.returncode == 130:
            assert lines[-1] == "phaserkit demo: interrupted", why
            if text == "earlier\n":
                assert len(lines) == 1, why
            else:  # interrupted after the file was put in place: whole, and said so
                assert json.loads(text)["tables"] and [ln.split("s ", 1)[1] for ln in lines[:-1]] == ["wrote t.json"], why
        else:
            assert json.loads(text)["tables"], why
        assert leftovers(work) == [], why
        outcomes.append(p.returncode)
    print(f"seed {seed}: exit codes {outcomes}")


def test_importing_installs_no_handler_and_the_names_agree() -> None:
    code = ("import signal, phaserkit, phaserkit.cli, phaserkit.io, phaserkit.report, phaserkit._atomic\n"
            "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler\n")
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "PYTHONPATH": PYTHON_DIR})
    from phaserkit.cli import dispatch

    assert cli.COMMANDS == tuple(m.__name__.rsplit(".", 1)[1] for m in dispatch._SUBCOMMANDS)
