"""io.load with four columns (t_u, u, t_y, y): an input logged on its own, faster clock.

The input is averaged over one output period centred on each output time (the exact average of the
held input), so the phase between input and output is not moved; the SMA recordings of
../shared/data are stored this way (duty at 1 kHz, position at 100 Hz).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli, identify, io

from _tolerance import EPS, assert_close_to_peak, peak  # noqa: E402


def _npz(path: Path, **cols: np.ndarray) -> Path:
    np.savez(path, **cols)
    return path


def _record(tmp_path: Path, f: float = 0.5, lag_deg: float = 20.0, fs_u: float = 1000.0, fs_y: float = 50.0):
    t_u = np.arange(int(8 / f * fs_u)) / fs_u
    t_y = np.arange(1, int(8 / f * fs_y) - 1) / fs_y  # inside the input's span
    u = np.sin(2 * np.pi * f * t_u)
    y = 2.0 * np.sin(2 * np.pi * f * t_y - math.radians(lag_deg))
    return _npz(tmp_path / "two.npz", tu=t_u, u=u, ty=t_y, y=y), t_u, u, t_y


def test_input_is_averaged_onto_the_output_clock(tmp_path: Path) -> None:
    p, t_u, u, t_y = _record(tmp_path)
    rec = io.load(p, columns=("tu", "u", "ty", "y"))
    assert rec.fs == pytest.approx(50.0)
    np.testing.assert_array_equal(rec.t, t_y)
    # each value is the mean of the held input over the window: 19 whole holds and two halves
    k = int(np.argmin(np.abs(t_u - t_y[10])))
    want = (0.5 * u[k - 10] + u[k - 9 : k + 10].sum() + 0.5 * u[k + 10]) / 20
    # the loader takes the difference of a running integral, the oracle sums the window: rounding,
    # relative to the input's peak (measured 1.1e-16 of it; a window one input sample off moves
    # the mean by ~1e-3)
    assert_close_to_peak(rec.u[10], want, 1e-12, scale=peak(u), what="window mean:")


@pytest.mark.parametrize("lag", [5.0, 30.0, 60.0])
def test_averaging_moves_no_phase(tmp_path: Path, lag: float) -> None:
    p, *_ = _record(tmp_path, lag_deg=lag)
    rec = io.load(p, columns=("tu", "u", "ty", "y"))
    fh = identify.first_harmonic(rec.u, rec.y, rec.fs, 0.5)
    # a window ending at each output time would add 360 f T / 2 = 1.8 deg of lag here; a centred
    # one adds none, so 0.02 deg (degrees: a physical bound) is 90x below that (measured 4e-14 deg)
    assert -fh.phase_deg == pytest.approx(lag, abs=0.02)


def test_two_clock_errors_name_the_column(tmp_path: Path) -> None:
    t = np.arange(100) / 10.0
    slow = _npz(tmp_path / "slow.npz", tu=t[::4], u=np.sin(t[::4]), ty=t, y=np.sin(t))
    with pytest.raises(ValueError, match="'tu'.*slower"):
        io.load(slow, columns=("tu", "u", "ty", "y"))
    beyond = _npz(tmp_path / "beyond.npz", tu=t, u=np.sin(t), ty=t[::2] + 5.0, y=np.sin(t[::2]))
    with pytest.raises(ValueError, match="'ty', row"):
        io.load(beyond, columns=("tu", "u", "ty", "y"))
    ragged = _npz(tmp_path / "ragged.npz", tu=t, u=np.sin(t[:-1]), ty=t[::2], y=np.sin(t[::2]))
    with pytest.raises(ValueError, match="'u'"):
        io.load(ragged, columns=("tu", "u", "ty", "y"))
    ok = _npz(tmp_path / "ok.npz", tu=t, u=np.sin(t), ty=t[2:-2:2], y=np.sin(t[2:-2:2]))
    with pytest.raises(ValueError, match="fs"):
        io.load(ok, columns=("tu", "u", "ty", "y"), fs=10.0)


def test_cli_takes_four_columns(tmp_path: Path) -> None:
    p, *_ = _record(tmp_path, lag_deg=25.0)
    out = tmp_path / "phi.json"
    assert cli.main(["identify", str(p), "--columns", "tu,u,ty,y", "--json", str(out)]) == 0


def test_sma_ramp_reads_on_the_position_clock(shared_data: Path) -> None:
    src = shared_data / "sma_flexinol_polimi" / "sma_Ramp02.npz"
    rec = io.load(src, columns=("t_in_s", "duty", "t_out_s", "position_m"))
    z = np.load(src)
    assert rec.fs == pytest.approx(100.0, rel=1e-9)
    assert len(rec) == z["t_out_s"].shape[0]
    duty = z["duty"].astype(float)
    # means stay in range, up to rounding. Each mean is the difference of a running integral over
    # the whole record divided by the window: each of the ~fs_u/fs_y + 2 additions inside a window
    # rounds at eps x the integral's size (A = 7 duty-seconds here), so the bound is that
    # count x eps x A / window, not a fixed 1e-12 (which a longer record would exceed). Measured
    # 1.5e-14 above the top (a mean of values <= max exceeding it), 0.008 of the bound (1.9e-12).
    fs_u = 1.0 / float(np.median(np.diff(z["t_in_s"])))
    area = float(np.sum(np.abs(duty))) / fs_u
    tol = (fs_u / rec.fs + 2) * EPS * area * rec.fs
    assert duty.min() - tol <= rec.u.min() and rec.u.max() <= duty.max() + tol


def test_csv_with_a_shorter_output_clock_column(tmp_path: Path) -> None:
    # one table, two clocks: the slower pair's cells are blank after it ends
    t_u = np.arange(400) / 1000.0
    t_y = np.arange(1, 39) / 100.0
    lines = ["tu,u,ty,y"]
    for k in range(t_u.shape[0]):
        ty = f"{float(t_y[k])!r},{float(np.cos(t_y[k]))!r}" if k < t_y.shape[0] else ","
        lines.append(f"{float(t_u[k])!r},{float(np.cos(t_u[k]))!r},{ty}")
    p = tmp_path / "two.csv"
    p.write_text("\n".join(lines) + "\n")
    rec = io.load(p, columns=("tu", "u", "ty", "y"))
    assert len(rec) == t_y.shape[0] and rec.fs == pytest.approx(100.0)
    # a 10 ms box average of cos is cos x sin(T/2)/(T/2), 1 - T^2/24 = 4.2e-6 of the peak below it
    # (measured 4.25e-6, 0.21 of the bound); a window one input sample (1 ms) off moves it by ~2e-4
    assert_close_to_peak(rec.u, np.cos(t_y), 2e-5, what="box average:")
    # a blank inside a column is still an error naming it
    bad = lines.copy()
    bad[5] = bad[5].split(",", 2)[0] + ",," + bad[5].split(",", 2)[2]
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(ValueError, match="'u', row 4"):
        io.load(p, columns=("tu", "u", "ty", "y"))
