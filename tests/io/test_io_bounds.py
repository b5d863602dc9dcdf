"""io.load on hostile files (issue 17): memory bounded by the record, not by what a file claims;
short messages; a CSV row with a value beyond the header's columns refused, naming the row."""

from __future__ import annotations

import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from phaserkit import io


def _record(path: Path, extra: str = "") -> Path:
    t = np.arange(20) / 10.0
    rows = [f"{a!r},{float(np.sin(a))!r},{float(np.cos(a))!r}" for a in t.tolist()]
    rows[3] += extra
    path.write_text("t,u,y\n" + "\n".join(rows) + "\n")
    return path


def test_a_row_with_a_value_beyond_the_header_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^row 3 \(line 5\) of x\.csv: 4 fields, but the header row names 3 columns"):
        io.load(_record(tmp_path / "x.csv", extra=",7"))
    # an empty extra field (a trailing delimiter) is one too
    with pytest.raises(ValueError, match=r"^row 3 \(line 5\) of x\.csv: 4 fields"):
        io.load(_record(tmp_path / "x.csv", extra=","))
    assert len(io.load(_record(tmp_path / "x.csv"))) == 20


def test_a_line_longer_than_the_limit_is_refused_before_it_is_read_whole(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(io, "MAX_CSV_LINE", 1000)
    nul = tmp_path / "nul.csv"
    with open(nul, "wb") as fh:
        fh.truncate(10**6)  # zero bytes, no line break (sparse: no disk)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"^nul\.csv, line 1: more than 1000 characters without a line break"):
            io.load(nul)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100_000, peak  # the 1000 characters read, not the 10^6 of the line
    long_row = tmp_path / "row.csv"
    long_row.write_text("t,u,y\n0,1,2\n" + "1," * 600 + "\n")
    with pytest.raises(ValueError, match=r"^row\.csv, line 3: more than 1000 characters"):
        io.load(long_row)


def test_messages_do_not_echo_a_long_header_or_cell(tmp_path: Path) -> None:
    one = tmp_path / "one.csv"
    one.write_text("x" * 100_000)  # no line break, under the limit: taken as a header of one name
    with pytest.raises(ValueError) as e:
        io.load(one)
    assert len(str(e.value)) < 150 and str(e.value).startswith("column 't' not found in one.csv; available: 'xxx")
    many = tmp_path / "many.csv"
    many.write_text(",".join(f"c{k}" for k in range(5000)) + "\n" + ",".join("1" * 5000) + "\n")
    with pytest.raises(ValueError, match=r"available: 'c0', 'c1', .* and 4988 more$"):
        io.load(many)
    cell = tmp_path / "cell.csv"
    cell.write_text("t,u,y\n" + "9" * 50 + "z,1,2\n")
    with pytest.raises(ValueError) as e:
        io.load(cell)
    assert len(str(e.value)) < 120 and "cannot parse '99999" in str(e.value)


def test_csv_errors_are_value_errors_naming_the_line(tmp_path: Path) -> None:
    big = tmp_path / "field.csv"
    big.write_text('t,u,y\n0,1,2\n1,"' + "x" * 200_000 + '",2\n')  # a field above csv's own limit
    with pytest.raises(ValueError, match=r"^field\.csv, line 3: not readable as CSV \(field larger than field limit"):
        io.load(big)


def _bomb(path: Path, n: int, names: tuple = ("t", "u", "y"), claim: int | None = None) -> Path:
    """An NPZ of zeros (deflated: tiny on disk) whose arrays hold n doubles; with `claim`, the .npy
    headers claim that many while the members hold n (a damaged or hostile archive)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name in names:
            with z.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array_header_1_0(
                    fh, {"descr": "<f8", "fortran_order": False, "shape": (claim or n,)})
                fh.write(bytes(8 * n))
    return path


def test_an_npz_bomb_is_refused_from_its_headers_before_unpacking(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(io, "MAX_NPZ_UNPACKED", 1 << 20)  # 1 MiB floor: the bomb below can be small
    bomb = _bomb(tmp_path / "bomb.npz", n=400_000)  # 3 x 3.2 MB of zeros in a 10 kB file
    assert bomb.stat().st_size * io.NPZ_EXPANSION < 3 * 3_200_000
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"^path: bomb\.npz: the columns 't', 'u', 'y' would unpack to 9 MiB "
                                             r"from a 0\.0 MiB file, refused before unpacking \(at most 100x"):
            io.load(bomb)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, peak  # not one of the 3.2 MB arrays was allocated
    # the same arrays stored uncompressed expand nothing: read
    t = np.arange(400_000) / 100.0
    np.savez(tmp_path / "plain.npz", t=t, u=np.sin(t), y=np.cos(t))
    assert len(io.load(tmp_path / "plain.npz")) == 400_000
    # and compressed as a real record is (a few times at most)
    np.savez_compressed(tmp_path / "real.npz", t=t, u=np.sin(t), y=np.cos(t))
    assert len(io.load(tmp_path / "real.npz")) == 400_000


def test_an_npz_header_claiming_more_than_its_member_holds_is_refused(tmp_path: Path) -> None:
    liar = _bomb(tmp_path / "liar.npz", n=10, claim=10**12)  # numpy would allocate 8 TB first
    with pytest.raises(ValueError, match=r"^column 't' in liar\.npz: its header claims shape \(1000000000000,\) "
                                         r"of float64 .* more than the archive holds for it \(80 bytes\)"):
        io.load(liar)


def test_a_mat_bomb_is_refused_before_scipy_inflates_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from scipy.io import savemat

    monkeypatch.setattr(io, "MAX_NPZ_UNPACKED", 1 << 20)  # 1 MiB floor: the bomb below can be small
    z = np.zeros(400_000)
    savemat(tmp_path / "bomb.mat", {"t": z, "u": z, "y": z}, do_compression=True)
    assert (tmp_path / "bomb.mat").stat().st_size * io.NPZ_EXPANSION < 3 * 3_200_000
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"^path: bomb\.mat: its variables unpack to more than 1 MiB from a "
                                             r"0\.0 MiB file, refused before unpacking"):
            io.load(tmp_path / "bomb.mat")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, peak  # inflated in pieces and counted, not held
    # a real record, compressed or not, is read
    t = np.arange(400_000) / 100.0
    for compress in (False, True):
        savemat(tmp_path / "real.mat", {"t": t, "u": np.sin(t), "y": np.cos(t)}, do_compression=compress)
        assert len(io.load(tmp_path / "real.mat")) == 400_000
