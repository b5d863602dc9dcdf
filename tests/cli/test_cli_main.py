"""The CLI on user data: exit codes, one-line errors, JSON outputs (in-process and one subprocess)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli


def write_csv(path: Path, t: np.ndarray, u: np.ndarray, y: np.ndarray) -> Path:
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, u, y))
    path.write_text("t,u,y\n" + rows + "\n", encoding="utf-8")
    return path


def lagged_record(tmp_path: Path, amps=(1.0, 2.0), lags_deg=(10.0, 20.0), f=2.0, fs=200.0, cycles=4) -> Path:
    """A stepped-amplitude record whose output lags by a known angle at each step."""
    t_all, u_all, y_all = [], [], []
    t0 = 0.0
    for a, lag in zip(amps, lags_deg):
        n = int(cycles * fs / f)
        t = t0 + np.arange(n) / fs
        u_all.append(a * np.sin(2 * np.pi * f * t))
        y_all.append(0.5 * a * np.sin(2 * np.pi * f * t - math.radians(lag)))
        t_all.append(t)
        t0 = t[-1] + 1 / fs
    return write_csv(tmp_path / "rec.csv", np.concatenate(t_all), np.concatenate(u_all), np.concatenate(y_all))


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


def test_design_order_and_segments_are_bounded(tmp_path: Path, capsys) -> None:
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--order", "1000000000"]) == 2
    assert "order" in capsys.readouterr().err
    rec = lagged_record(tmp_path)
    assert cli.main(["evaluate", str(rec), "--n", "100000000"]) == 2
    assert "--n" in capsys.readouterr().err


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


def test_design_files_round_trip(tmp_path: Path) -> None:
    from phaserkit import design

    fixed = tmp_path / "fixed.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(fixed)]) == 0
    d = design.load(fixed)
    assert d == design.lead_phaser(38.0, (0.01, 0.1), order=4)
    # from identification: the middle of phi(A) for a fixed one, the whole curve for a variable one
    rec = lagged_record(tmp_path)
    phi = tmp_path / "phi.json"
    assert cli.main(["identify", str(rec), "--json", str(phi)]) == 0
    mid = tmp_path / "mid.json"
    assert cli.main(["design", "--from", str(phi), "--band", "0.5", "5", "--json", str(mid)]) == 0
    assert design.load(mid).phi_deg == pytest.approx(15.0, abs=0.05)  # phi(A)'s own accuracy, above
    var = tmp_path / "var.json"
    assert cli.main(["design", "--from", str(phi), "--band", "0.5", "5", "--variable", "--json", str(var),
                     "--out", str(tmp_path / "rep")]) == 0
    v = design.load(var)
    np.testing.assert_allclose(v.phi_deg, [10.0, 20.0], atol=0.05)
    assert (tmp_path / "rep" / "phaser.png").stat().st_size > 1000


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


def test_subprocess_exit_codes(tmp_path: Path) -> None:
    ok = subprocess.run([sys.executable, "-m", "phaserkit.cli", "identify", "--help"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "examples:" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "phaserkit.cli", "identify", str(tmp_path / "missing.npz")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "Traceback" not in bad.stderr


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
