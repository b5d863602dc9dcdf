"""Loading recordings (CSV, NPZ, MAT) with exact complaints, and writing results."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from phaserkit import identify, io


def write_csv(path, header, rows, delimiter=","):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        w.writerow(header)
        for r in rows:
            w.writerow(r)
    return path


def uniform(n=50, fs=100.0):
    t = np.arange(n) / fs
    return t, np.sin(2 * np.pi * 2 * t), np.cos(2 * np.pi * 2 * t)


# ---------------------------------------------------------------------------- CSV


def test_csv_default_and_custom_columns(tmp_path):
    t, u, y = uniform()
    p = write_csv(tmp_path / "a.csv", ["t", "u", "y"], zip(t, u, y))
    r = io.load(p)
    assert isinstance(r, io.Record)
    assert np.array_equal(r.u, u) and np.array_equal(r.y, y) and np.array_equal(r.t, t)
    assert r.fs == pytest.approx(100.0)
    assert "a.csv" in r.source and len(r) == 50
    q = write_csv(tmp_path / "b.txt", ["extra", "time_s", "volts", "um"], zip(np.zeros(50), t, u, y), delimiter=";")
    r2 = io.load(q, columns=("time_s", "volts", "um"))
    assert np.array_equal(r2.y, y) and r2.columns == ("time_s", "volts", "um")
    r3 = io.load(q, columns=("volts", "um"), fs=100.0)
    assert np.array_equal(r3.t, np.arange(50) / 100.0)
    tab = tmp_path / "c.dat"
    tab.write_text("t\tu\ty\n" + "".join(f"{a}\t{b}\t{c}\n" for a, b, c in zip(t, u, y)))
    assert np.array_equal(io.load(tab).u, u)
    ws = tmp_path / "d.dat"
    ws.write_text("t u y\n" + "".join(f"{a}  {b} {c}\n" for a, b, c in zip(t, u, y)))
    assert np.array_equal(io.load(ws).y, y)


def test_csv_missing_column_lists_available(tmp_path):
    t, u, y = uniform()
    p = write_csv(tmp_path / "a.csv", ["t", "u", "out"], zip(t, u, y))
    with pytest.raises(ValueError, match=r"column 'y' not found in a.csv; available: 't', 'u', 'out'"):
        io.load(p)


def test_csv_nan_and_unparsable_name_column_and_row(tmp_path):
    t, u, y = uniform()
    rows = [list(r) for r in zip(t, u, y)]
    rows[17][2] = "nan"
    p = write_csv(tmp_path / "a.csv", ["t", "u", "y"], rows)
    with pytest.raises(ValueError, match=r"column 'y', row 17: value nan is not finite \(1 such rows\)"):
        io.load(p)
    rows[17][2] = ""
    p = write_csv(tmp_path / "b.csv", ["t", "u", "y"], rows)
    with pytest.raises(ValueError, match=r"column 'y', row 17"):
        io.load(p)
    rows[17][2] = "1.2.3"
    p = write_csv(tmp_path / "c.csv", ["t", "u", "y"], rows)
    with pytest.raises(ValueError, match=r"column 'y', row 17 \(line 19\): cannot parse '1.2.3'"):
        io.load(p)
    short = [r[:2] if i == 5 else r for i, r in enumerate(rows)]
    p = write_csv(tmp_path / "d.csv", ["t", "u", "y"], short)
    with pytest.raises(ValueError, match=r"column 'y', row 5 \(line 7\): missing value"):
        io.load(p)


def test_time_base_problems_are_located(tmp_path):
    t, u, y = uniform()
    gap = t.copy()
    gap[30:] += 0.05  # five missing samples
    with pytest.raises(ValueError, match=r"column 't', row 30: gap in the time base.*nothing is resampled"):
        io.load(write_csv(tmp_path / "g.csv", ["t", "u", "y"], zip(gap, u, y)))
    jit = t.copy()
    jit[12] += 0.003  # 30 % of a step: non-uniform, not a gap
    with pytest.raises(ValueError, match=r"column 't', row 12: non-uniform sampling"):
        io.load(write_csv(tmp_path / "j.csv", ["t", "u", "y"], zip(jit, u, y)))
    back = t.copy()
    back[20] = back[19]
    with pytest.raises(ValueError, match=r"column 't', row 20: time 0.19 does not increase"):
        io.load(write_csv(tmp_path / "b.csv", ["t", "u", "y"], zip(back, u, y)))
    # small jitter (float32 time stamps, 0.02 % of a step) is accepted, with fs from the span
    ok = t + np.where(np.arange(50) % 3 == 0, 2e-6, 0.0)
    r = io.load(write_csv(tmp_path / "ok.csv", ["t", "u", "y"], zip(ok, u, y)))
    assert r.fs == pytest.approx(49 / (ok[-1] - ok[0]))


def test_too_short_and_fs_rules(tmp_path):
    t, u, y = uniform(5)
    p = write_csv(tmp_path / "s.csv", ["t", "u", "y"], zip(t, u, y))
    with pytest.raises(ValueError, match=r"record too short: 5 samples in s.csv, at least min_samples=8"):
        io.load(p)
    assert len(io.load(p, min_samples=4)) == 5
    t, u, y = uniform()
    p = write_csv(tmp_path / "a.csv", ["t", "u", "y"], zip(t, u, y))
    with pytest.raises(ValueError, match=r"fs: 50.0 Hz disagrees with time column 't', which implies 100"):
        io.load(p, fs=50.0)
    assert io.load(p, fs=100.0).fs == 100.0
    with pytest.raises(ValueError, match=r"fs: required when columns \('u', 'y'\) name no time column"):
        io.load(p, columns=("u", "y"))
    with pytest.raises(ValueError, match=r"columns: expected 2 names"):
        io.load(p, columns=("u",))
    with pytest.raises(ValueError, match=r"key: only meaningful for NPZ and MAT"):
        io.load(p, key=3)
    with pytest.raises(FileNotFoundError, match=r"path: no such file"):
        io.load(tmp_path / "nope.csv")


# ---------------------------------------------------------------------------- NPZ and MAT


def test_npz_1d_and_2d_with_key(tmp_path):
    t, u, y = uniform()
    p = tmp_path / "a.npz"
    np.savez(p, time=t, drive=u.astype(np.float32), resp=y)
    r = io.load(p, columns=("time", "drive", "resp"))
    # float32 -> float64 is exact: the loader must return the stored float32 values bit for bit
    # (was atol=1e-7, which is float32 rounding of a unit-size signal only); and those are u to
    # float32's unit roundoff 2^-24 of its peak (measured 0.4 of it)
    assert r.u.dtype == np.float64 and np.array_equal(r.u, u.astype(np.float32).astype(np.float64))
    assert np.max(np.abs(r.u - u)) <= 2.0**-24 * np.max(np.abs(u))
    levels = np.vstack([u, 2 * u, 3 * u])
    q = tmp_path / "levels.npz"
    np.savez(q, H=levels, B=levels * 0.5)
    r2 = io.load(q, columns=("H", "B"), fs=100.0, key=2)
    # float64 stored and read back: bitwise, like the CLI-text key below (measured equal)
    assert np.array_equal(r2.u, 3 * u) and "key=2" in r2.source
    assert np.array_equal(io.load(q, columns=("H", "B"), fs=100.0, key="1").u, 2 * u)  # CLI text
    with pytest.raises(ValueError, match=r"column 'H' in levels.npz is 2-D with shape \(3, 50\).*key=<row index>"):
        io.load(q, columns=("H", "B"), fs=100.0)
    with pytest.raises(ValueError, match=r"key: row 5 out of range for column 'H' with 3 rows"):
        io.load(q, columns=("H", "B"), fs=100.0, key=5)
    bad = y.copy()
    bad[44] = np.inf
    np.savez(p, time=t, drive=u, resp=bad)
    with pytest.raises(ValueError, match=r"column 'resp', row 44: value inf is not finite"):
        io.load(p, columns=("time", "drive", "resp"))
    np.savez(p, time=t, drive=u, resp=y[:-1])
    with pytest.raises(ValueError, match=r"column 'resp' has 49 samples but column 'time' has 50"):
        io.load(p, columns=("time", "drive", "resp"))


def test_mat_variables_and_struct(tmp_path):
    from scipy.io import savemat

    t, u, y = uniform()
    p = tmp_path / "a.mat"
    savemat(p, {"Vplus": u.reshape(-1, 1), "Disp": y.reshape(-1, 1), "rig": {"time": t, "v": u, "d": y}})
    r = io.load(p, columns=("Vplus", "Disp"), fs=100.0)
    # MAT stores float64 as is: the round trip is bitwise (as in test_round_trip_any_format)
    assert np.array_equal(r.y, y)
    r2 = io.load(p, columns=("time", "v", "d"), key="rig")
    assert np.array_equal(r2.u, u) and r2.fs == pytest.approx(100.0)  # fs from the time column: rel 1e-6
    with pytest.raises(ValueError, match=r"column 'x' not found in a.mat; available: 'd', 'time', 'v'"):
        io.load(p, columns=("time", "v", "x"), key="rig")
    with pytest.raises(ValueError, match=r"key: variable 'nope' not found"):
        io.load(p, columns=("time", "v", "d"), key="nope")


# ---------------------------------------------------------------------------- writers


def test_save_json_and_csv_round_trip(tmp_path):
    fs = 100.0
    t = np.arange(700) / fs
    items = [(a * np.sin(2 * np.pi * t), a * 2 * np.sin(2 * np.pi * t - 0.1 * a)) for a in (0.5, 1.0)]
    bs = identify.bode_set(items, f_hz=1.0, fs=fs)
    lag = identify.quasistatic_phase(bs)
    pj = io.save_json(lag, tmp_path / "lag.json")
    d = json.loads(pj.read_text())
    assert d["type"] == "PhaseLag"
    # JSON and CSV write floats by repr, which reads back to the same float64: bitwise round trips
    # (measured equal; allclose's default atol=1e-8 would have hidden a writer that rounds)
    assert np.array_equal(d["phi_deg"], lag.phi_deg) and np.array_equal(d["amplitudes"], lag.amplitudes)
    pc = io.save_csv(lag, tmp_path / "lag.csv")
    back = np.genfromtxt(pc, delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert np.array_equal(back["phi"], lag.phi) and np.array_equal(back["f_lo_hz"], lag.f_lo_hz)
    pb = io.save_csv(bs, tmp_path / "bode.csv")
    back = np.genfromtxt(pb, delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert back.shape == (2,)
    assert np.array_equal(back["response_real"] + 1j * back["response_imag"], [fr.response[0] for fr in bs])
    fh = identify.first_harmonic(items[0][0], items[0][1], fs, 1.0, method="bandpass_xcorr")
    d = io.to_dict(fh)
    assert d["phase_std"] is None  # NaN becomes null
    assert d["phase_deg"] == fh.phase_deg  # the same float, not a recomputation (measured equal)
    json.dumps(d)
    with pytest.raises(TypeError, match=r"result: expected a result dataclass"):
        io.to_dict({"a": 1})


def test_csv_comment_lines_and_blank_lines_keep_row_indices(tmp_path):
    t, u, y = uniform(20)
    body = "".join(f"{a},{b},{c}\n" + ("\n" if i == 4 else "") for i, (a, b, c) in enumerate(zip(t, u, y)))
    lines = body.splitlines(keepends=True)
    lines[10] = lines[10].replace(f"{y[9]}", "oops")  # data row 9 (after the blank line)
    p = tmp_path / "c.csv"
    p.write_text("# exported by rig 3\n# units: s, V, um\nt,u,y\n" + "".join(lines))
    with pytest.raises(ValueError, match=r"column 'y', row 9 \(line 14\): cannot parse 'oops'"):
        io.load(p)
    p.write_text("# exported by rig 3\nt,u,y\n" + body)
    r = io.load(p)
    assert len(r) == 20 and np.array_equal(r.y, y)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(
    n=st.integers(8, 60),
    fs=st.floats(0.5, 5e4),
    t0=st.floats(-100.0, 100.0),
    seed=st.integers(0, 2**31 - 1),
    fmt=st.sampled_from(["csv", "npz", "mat"]),
)
def test_round_trip_any_format(tmp_path_factory, n, fs, t0, seed, fmt):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / fs
    u, y = rng.standard_normal(n) * 1e3, rng.standard_normal(n) * 1e-6
    d = tmp_path_factory.mktemp("rt")
    if fmt == "csv":
        p = write_csv(d / "r.csv", ["time", "in", "out"], ((repr(float(a)), repr(float(b)), repr(float(c))) for a, b, c in zip(t, u, y)))
    elif fmt == "npz":
        p = d / "r.npz"
        np.savez(p, time=t, **{"in": u, "out": y})
    else:
        from scipy.io import savemat

        p = d / "r.mat"
        savemat(p, {"time": t, "in": u, "out": y})
    r = io.load(p, columns=("time", "in", "out"))
    assert np.array_equal(r.u, u) and np.array_equal(r.y, y) and np.array_equal(r.t, t)
    assert r.fs == pytest.approx(fs, rel=1e-6)


def test_check_time_refuses_nonfinite_jitter_and_wrong_types() -> None:
    t = [0.0, 0.1, 0.2, 0.3]
    for bad in (float("nan"), float("inf"), 0.0, -0.1):
        with pytest.raises(ValueError, match="jitter"):
            io.check_time(t, jitter=bad)
    with pytest.raises(TypeError, match="t: "):
        io.check_time(None)
    with pytest.raises(TypeError, match="t: "):
        io.check_time("abc")
    with pytest.raises(TypeError, match="t: "):
        io.check_time(np.array([0.0, 1.0]) * 1j)
    with pytest.raises(TypeError, match="name"):
        io.check_time(t, name=None)  # type: ignore[arg-type]


def test_paths_and_columns_of_the_wrong_type_name_themselves(tmp_path) -> None:
    f = tmp_path / "r.csv"
    f.write_text("t,u,y\n" + "".join(f"{i / 10},{i % 3},{i % 2}\n" for i in range(20)))
    with pytest.raises(TypeError, match="path"):
        io.load(None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="columns"):
        io.load(f, columns=None)  # type: ignore[arg-type]
    assert len(io.load(f)) == 20
    from phaserkit.closedloop import LoopMeasures

    for write in (io.save_json, io.save_csv):
        with pytest.raises(TypeError, match="path"):
            write(LoopMeasures(1.0, 2.0, 0.5, 3), None)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [None, "abc", 1.5, np.ones((2, 2))])
def test_plots_and_reports_raise_typeerror_naming_the_argument(bad, tmp_path) -> None:
    pytest.importorskip("matplotlib")
    from phaserkit import plots, report

    with pytest.raises(TypeError, match="lag"):
        plots.phase_lag(bad)
    with pytest.raises(TypeError, match="bs"):
        plots.bode_set(bad)
    with pytest.raises(TypeError, match="responses"):
        report.bode_figure([1.0], bad)
    with pytest.raises(TypeError, match="lag_deg"):
        report.phi_figure([1.0], bad)
    with pytest.raises(TypeError, match="fig"):
        report.save_png(bad, tmp_path / "x.png")
    with pytest.raises(TypeError, match="sections"):
        report.write_html(tmp_path / "x.html", "t", bad)
    with pytest.raises(TypeError, match=r"sections\[0\]\.title"):
        report.write_html(tmp_path / "x.html", "t", [report.Section(None)])  # type: ignore[arg-type]
