"""Recordings in, results out.

`load` reads one input/output recording from CSV (header row), NPZ or MAT and checks it the way a
careful engineer would before trusting a phase estimate to a hundredth of a degree: finite values,
a strictly increasing and uniform time base, no gaps, enough samples. Every complaint names the
column and the row. Nothing is ever resampled or interpolated: a record that is not uniformly
sampled is refused, because silently regridding it would move the phase we are trying to measure.
The one exception is asked for by name: an input logged on its own, faster clock (four columns,
``(t_u, u, t_y, y)``) is averaged over a window centred on each output sample, which delays
nothing.

`save_json` and `save_csv` write any result of `phaserkit.identify` (frozen dataclasses with
array fields) in a form other tools can read back.
"""

from __future__ import annotations

import array
import csv
import dataclasses
import json
import math
import numbers
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Optional, Sequence, Union

import numpy as np

from . import _atomic
from ._validate import positive as _positive

__all__ = ["Record", "load", "check_time", "save_json", "save_csv", "to_dict"]

PathLike = Union[str, Path]

#: The longest line of a CSV file read, in characters: a record's line holds a few numbers, and a
#: file with no line break (or a line of gigabytes) is refused rather than read whole.
MAX_CSV_LINE = 1 << 20
# names listed when a column is not found
_LISTED = 12
#: An NPZ archive's columns are read only if they unpack to at most NPZ_EXPANSION times the
#: file's size, or to MAX_NPZ_UNPACKED bytes (whichever is larger): checked from the zip directory
#: and the arrays' headers before anything is unpacked, so that a small, highly compressed file
#: cannot take gigabytes of memory. Real records compress a few times at most. A MAT file's
#: variables are held to the same bound (counted by inflating them in pieces first).
NPZ_EXPANSION = 100
MAX_NPZ_UNPACKED = 256 << 20


@dataclass(frozen=True)
class Record:
    """One uniformly sampled input/output recording.

    Attributes
    ----------
    t : ndarray
        Time in seconds, one per sample (from the file's time column, or ``arange(n) / fs``).
    u, y : ndarray
        Input and output samples (float64).
    fs : float
        Sample rate in Hz (from ``fs=`` or from the time column: ``(n - 1) / (t[-1] - t[0])``).
    source : str
        Where the data came from (file, columns, key), for reports.
    columns : tuple of str
        The column names read, in the order (t, u, y), (u, y) or (t_u, u, t_y, y).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    fs: float
    source: str
    columns: tuple = ()

    def __len__(self) -> int:
        return int(self.u.shape[0])

    @property
    def duration(self) -> float:
        """Length of the record in seconds (n / fs)."""
        return len(self) / self.fs


def _path(path: Any) -> Path:
    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise TypeError(f"path: expected a str or pathlib.Path, got {type(path).__name__}")
    return Path(path)


def load(
    path: PathLike,
    *,
    columns: Sequence[str] = ("t", "u", "y"),
    fs: Optional[float] = None,
    key: Any = None,
    min_samples: int = 8,
    jitter: float = 0.01,
    delimiter: Optional[str] = None,
) -> Record:
    """Load an input/output recording from a CSV, NPZ or MAT file.

    Parameters
    ----------
    path : str or Path
        ``.csv``/``.txt``/``.dat`` (text with one header row of column names), ``.npz`` (numpy
        archive, one array per column) or ``.mat`` (MATLAB, one variable per column).
    columns : sequence of str
        Names of the (time, input, output) columns, or of (input, output) only, in which case
        `fs` is required. Default ``("t", "u", "y")``. Four names ``(t_u, u, t_y, y)``: the input
        on its own clock (uniform and at least as fast as the output's), averaged over the window
        of one output period centred on each output time (no delay added; clipped to the input's
        span at the ends); the record is then on the output's clock. Output times outside the
        input's span are refused.
    fs : float, optional
        Sample rate in Hz. Required without a time column; with one, it must agree with it.
    key : str or int, optional
        For MAT files, the name of a struct variable whose fields are the columns. For NPZ and MAT
        files whose columns are 2-D (one row per recording, e.g. one row per amplitude level),
        an integer row index selecting one recording (digits as text, "15", are read as one).
        A 2-D column without `key` is an error.
    min_samples : int
        Records shorter than this are refused (default 8).
    jitter : float
        Largest tolerated deviation of a time step from the nominal step, as a fraction of it
        (default 0.01). Larger deviations are reported as non-uniform sampling, steps above 1.5
        nominal steps as gaps.
    delimiter : str, optional
        CSV delimiter; guessed from the header line when omitted (comma, semicolon, tab or
        white space).

    Returns
    -------
    Record

    Raises
    ------
    ValueError
        Naming the column and row of a NaN/Inf or unparsable value, a missing column (listing the
        available ones), a non-increasing or non-uniform time base, a gap, a too-short record, or
        an `fs` that disagrees with the time column.
    FileNotFoundError
        When `path` does not exist.

    Examples
    --------
    >>> rec = io.load("rig.csv", columns=("time_s", "volts", "um"))   # doctest: +SKIP
    >>> rec = io.load("bh.npz", columns=("H_Apm", "B_T"), fs=1280.0, key=15)   # doctest: +SKIP
    """
    p = _path(path)
    if not p.exists():
        raise FileNotFoundError(f"path: no such file {str(p)!r}")
    if columns is None or isinstance(columns, (str, bytes)) or not hasattr(columns, "__iter__"):
        raise TypeError(f"columns: expected a sequence of 2, 3 or 4 column names, got {type(columns).__name__}")
    names = tuple(columns)
    if len(names) not in (2, 3, 4) or not all(isinstance(c, str) for c in names):
        raise ValueError(f"columns: expected 2 names (u, y), 3 names (t, u, y) or 4 (t_u, u, t_y, y), got {columns!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"columns: names must be distinct, got {names!r}")
    if fs is not None:
        fs = _positive(fs, "fs")
    if len(names) == 2 and fs is None:
        raise ValueError(f"fs: required when columns {names!r} name no time column")
    if isinstance(min_samples, bool) or not isinstance(min_samples, numbers.Integral) or min_samples < 2:
        raise ValueError(f"min_samples: must be an integer >= 2, got {min_samples!r}")
    jitter = _positive(jitter, "jitter")

    suffix = p.suffix.lower()
    # a row index typed on a command line arrives as text ("15")
    row_like = isinstance(key, str) and key.strip().lstrip("-").isdigit()

    def read(cols: tuple) -> dict:
        if suffix == ".npz":
            return _read_npz(p, cols, int(key) if row_like else key)
        if suffix == ".mat":
            return _read_mat(p, cols, key)
        if key is not None:
            raise ValueError(f"key: only meaningful for NPZ and MAT files, got {key!r} for {p.name}")
        return _read_csv(p, cols, delimiter)

    if len(names) == 4:
        if fs is not None:
            raise ValueError("fs: not taken with four columns (t_u, u, t_y, y): both clocks come from the file")
        return _two_clocks(read(names), names, p, key, min_samples, jitter)

    try:
        raw = read(names)
    except ValueError as exc:
        # With fs given, a file without the time column is fine: the time base comes from fs.
        if not (fs is not None and len(names) == 3 and f"column {names[0]!r} not found" in str(exc)):
            raise
        names = names[1:]
        raw = read(names)

    n = None
    for name in names:
        a = raw[name]
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise ValueError(
                f"column {name!r} has {a.shape[0]} samples but column {names[0]!r} has {n}; "
                "all columns must have the same length"
            )
        _finite_column(a, name)
    assert n is not None
    if n < min_samples:
        raise ValueError(f"record too short: {n} samples in {p.name}, at least min_samples={min_samples} needed")

    if len(names) == 3:
        t = raw[names[0]]
        fs_t = check_time(t, name=names[0], jitter=jitter)
        if fs is not None and abs(fs_t - fs) > 1e-6 * fs + jitter * fs / n:
            raise ValueError(
                f"fs: {fs!r} Hz disagrees with time column {names[0]!r}, which implies {fs_t!r} Hz; "
                "give one or the other"
            )
        fs_out = fs_t if fs is None else fs
        u, y = raw[names[1]], raw[names[2]]
    else:
        assert fs is not None
        fs_out = fs
        t = np.arange(n, dtype=np.float64) / fs
        u, y = raw[names[0]], raw[names[1]]
    src = f"{p} [{', '.join(names)}]" + (f" key={key!r}" if key is not None else "")
    return Record(t=t, u=u, y=y, fs=float(fs_out), source=src, columns=names)


def _finite_column(a: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"column {name!r}, row {i}: value {float(a[i])!r} is not finite ({int(bad.sum())} such rows)")


def _two_clocks(raw: dict, names: tuple, p: Path, key: Any, min_samples: int, jitter: float) -> Record:
    """(t_u, u, t_y, y): u averaged over one output period centred on each t_y."""
    raw = dict(raw)
    for a, b in ((names[0], names[1]), (names[2], names[3])):
        # In a CSV the slower pair's columns end early, their cells blank (NaN): drop the
        # trailing rows where both the time and the value are missing (and only those).
        have = np.isfinite(raw[a]) | np.isfinite(raw[b]) if raw[a].shape == raw[b].shape else None
        if have is not None and not have.all():
            last = int(np.nonzero(have)[0][-1]) + 1 if have.any() else 0
            raw[a], raw[b] = raw[a][:last], raw[b][:last]
    tu, u, ty, y = (raw[c] for c in names)
    for a, b in ((names[0], names[1]), (names[2], names[3])):
        if raw[a].shape[0] != raw[b].shape[0]:
            raise ValueError(f"column {b!r} has {raw[b].shape[0]} samples but its time column {a!r} has {raw[a].shape[0]}")
    for c in names:
        _finite_column(raw[c], c)
    if ty.shape[0] < min_samples:
        raise ValueError(f"record too short: {ty.shape[0]} output samples in {p.name}, at least min_samples={min_samples} needed")
    if tu.shape[0] < 2:
        raise ValueError(f"column {names[1]!r}: at least 2 input samples needed, got {tu.shape[0]}")
    fs_u = check_time(tu, name=names[0], jitter=jitter)
    fs_y = check_time(ty, name=names[2], jitter=jitter)
    if fs_u < fs_y * (1 - jitter):
        raise ValueError(
            f"column {names[0]!r}: the input's clock ({fs_u:.6g} Hz) is slower than the output's ({fs_y:.6g} Hz); "
            "four columns average a faster input onto the output's clock"
        )
    half = 0.5 / fs_y
    du = 0.5 / fs_u  # each input sample holds for its own period, centred on its time
    lo_t, hi_t = tu[0] - du, tu[-1] + du
    # an output time must lie inside the input's span; its window is clipped to the span (the
    # first and last samples of records that start and end together)
    outside = (ty < lo_t) | (ty > hi_t)
    if outside.any():
        i = int(np.argmax(outside))
        raise ValueError(
            f"column {names[2]!r}, row {i}: output time {float(ty[i])!r} s has no input around it "
            f"({names[0]!r} spans {float(tu[0])!r} to {float(tu[-1])!r} s); trim the record"
        )
    # Exact average of the piecewise-constant input over [t - half, t + half]: the integral of the
    # hold signal from its running sum, evaluated at both window ends.
    edges = np.concatenate([[lo_t], 0.5 * (tu[1:] + tu[:-1]), [hi_t]])
    area = np.concatenate([[0.0], np.cumsum(u * np.diff(edges))])

    def integral(x: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, u.shape[0] - 1)
        return area[k] + u[k] * (x - edges[k])

    a, b = np.maximum(ty - half, lo_t), np.minimum(ty + half, hi_t)
    ua = (integral(b) - integral(a)) / (b - a)
    src = f"{p} [{', '.join(names)}]" + (f" key={key!r}" if key is not None else "")
    return Record(t=ty.copy(), u=ua, y=y, fs=float(fs_y), source=src, columns=names)


def check_time(t: Any, *, name: str = "t", jitter: float = 0.01) -> float:
    """Check that a time column is strictly increasing and uniform; return its sample rate in Hz.

    Parameters
    ----------
    t : array_like
        Time stamps in seconds.
    name : str
        Column name used in messages.
    jitter : float
        Tolerated deviation of a step from the nominal one, as a fraction of it.

    Returns
    -------
    float
        ``(n - 1) / (t[-1] - t[0])``.

    Raises
    ------
    ValueError
        At the first offending row: non-increasing time, a gap (step > 1.5 nominal steps) or
        non-uniform sampling (deviation above `jitter`).

    Examples
    --------
    >>> from phaserkit import io
    >>> io.check_time([0.0, 0.1, 0.2, 0.3])
    10.0
    """
    if not isinstance(name, str):
        raise TypeError(f"name: expected a column name (str), got {type(name).__name__}")
    jitter = _positive(jitter, "jitter")
    if t is None or isinstance(t, (str, bytes)):
        raise TypeError(f"t: expected an array of time stamps, got {type(t).__name__}")
    try:
        a = np.asarray(t)
        if a.dtype.kind in "cUSV":  # complex (numpy would drop the imaginary part) or text
            raise TypeError(f"dtype {a.dtype}")
        a = a.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"t: expected an array of real time stamps ({exc})") from None
    if a.ndim != 1 or a.shape[0] < 2:
        raise ValueError(f"column {name!r}: expected at least 2 time stamps, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"column {name!r}, row {i}: time {float(a[i])!r} is not finite")
    d = np.diff(a)
    nonpos = d <= 0
    if nonpos.any():
        i = int(np.argmax(nonpos)) + 1
        raise ValueError(
            f"column {name!r}, row {i}: time {float(a[i])!r} does not increase (previous row {float(a[i - 1])!r}); "
            "sort the record or remove duplicated rows"
        )
    # the median step is immune to a few gaps, so it names them correctly
    step = float(np.median(d))
    gap = d > 1.5 * step
    if gap.any():
        i = int(np.argmax(gap)) + 1
        raise ValueError(
            f"column {name!r}, row {i}: gap in the time base, step {float(d[i - 1])!r} s after t={float(a[i - 1])!r} s "
            f"where the nominal step is {step!r} s ({int(gap.sum())} gaps); nothing is resampled, "
            "split the record at the gaps"
        )
    dev = np.abs(d - step) > jitter * step
    if dev.any():
        i = int(np.argmax(dev)) + 1
        raise ValueError(
            f"column {name!r}, row {i}: non-uniform sampling, step {float(d[i - 1])!r} s deviates from the "
            f"nominal {step!r} s by more than jitter={jitter} of it ({int(dev.sum())} such steps); "
            "nothing is resampled"
        )
    return float((a.shape[0] - 1) / (a[-1] - a[0]))


# ---------------------------------------------------------------------------- readers


def _column_1d(a: Any, name: str, key: Any, source: str) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"column {name!r} in {source}: not numeric (dtype {np.asarray(a).dtype})") from None
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)  # a row or column vector (MATLAB's n x 1): one recording, whatever the key
    elif arr.ndim == 2:
        if isinstance(key, bool) or not isinstance(key, numbers.Integral):
            raise ValueError(
                f"column {name!r} in {source} is 2-D with shape {arr.shape} (one row per recording): "
                "pass key=<row index>"
            )
        k = int(key)
        if not -arr.shape[0] <= k < arr.shape[0]:
            raise ValueError(f"key: row {k} out of range for column {name!r} with {arr.shape[0]} rows")
        arr = arr[k]
    elif arr.ndim != 1:
        raise ValueError(f"column {name!r} in {source}: expected 1-D data, got shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _has_rows(a: Any) -> bool:
    """Whether a column holds one row per recording (2-D, neither dimension 1)."""
    shape = np.shape(a)
    return len(shape) == 2 and min(shape) > 1


def _row_key_used(key: Any, columns: dict, source: str) -> None:
    """A row index with no column of rows to index is a mistake, not something to ignore."""
    if isinstance(key, numbers.Integral) and not isinstance(key, bool) and not any(_has_rows(a) for a in columns.values()):
        raise ValueError(
            f"key: row {int(key)}: the columns read from {source} hold a single recording each "
            "(none has one row per recording), there is no row to choose"
        )


def _holds(names: Iterable[str]) -> str:
    return ", ".join(names) or "nothing"


def _unwrap(v: Any) -> Any:
    """A MAT variable without the 1 x 1 object arrays scipy wraps structs in."""
    while isinstance(v, np.ndarray) and v.dtype == object and v.size == 1:
        v = v.reshape(-1)[0]
    return v


def _is_struct(v: Any) -> bool:
    return hasattr(_unwrap(v), "_fieldnames")


def _describe(v: Any) -> str:
    """One MAT variable for a listing: 'run1 (struct: t, u, y)', 'u (1 x 800)'."""
    s = _unwrap(v)
    if hasattr(s, "_fieldnames"):
        return f"struct: {_holds(s._fieldnames)}"
    shape = np.shape(s)
    return " x ".join(str(d) for d in shape) if shape else "a number"


def _missing(name: str, available: Sequence[str], source: str) -> ValueError:
    # a header row of thousands of names (or one name of megabytes) is not echoed whole
    shown = [_shown(str(a)) for a in available[:_LISTED]]
    more = f" and {len(available) - _LISTED} more" if len(available) > _LISTED else ""
    avail = ", ".join(shown) + more or "none"
    return ValueError(f"column {_shown(name)} not found in {source}; available: {avail}")


def _unreadable(p: Path, kind: str, exc: BaseException) -> ValueError:
    why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if "allow_pickle" in why:
        # numpy's guess for data that is neither a zip archive nor a .npy array
        why = "neither a zip archive of arrays nor .npy data"
    return ValueError(f"path: {p.name} is not a readable {kind} file ({why})")


def _read_npz(p: Path, names: Sequence[str], key: Any) -> dict:
    try:
        archive = np.load(p, allow_pickle=False)
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        # empty or truncated files, other formats under an .npz name, pickled objects
        raise _unreadable(p, "NPZ", exc) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"path: {p.name} holds a single .npy array, not an NPZ archive of named columns")
    with archive as z:
        files = list(z.files)
        if key is not None and (isinstance(key, bool) or not isinstance(key, numbers.Integral)):
            # an NPZ file has no containers: its key can only be a row index
            raise ValueError(
                f"key: no array {key!r} in {p.name} (in an NPZ file it can only be a row number, for columns "
                f"holding one row per recording); the file holds: {_holds(files)}"
            )
        for name in names:
            if name not in files:
                raise _missing(name, files, p.name)
        # every column's size from the headers, before any is unpacked
        size = p.stat().st_size
        unpacked = sum(_npz_member_cost(z.zip, name, p) for name in names)
        if unpacked > max(MAX_NPZ_UNPACKED, NPZ_EXPANSION * size):
            raise ValueError(
                f"path: {p.name}: the columns {', '.join(map(repr, names))} would unpack to {unpacked / 2**20:.0f} MiB "
                f"from a {size / 2**20:.1f} MiB file, refused before unpacking (at most {NPZ_EXPANSION}x the file's "
                f"size or {MAX_NPZ_UNPACKED >> 20} MiB)"
            )
        out, shapes = {}, {}
        for name in names:
            try:
                a = z[name]
            except ValueError as exc:  # object arrays (they would need pickle)
                raise ValueError(f"column {name!r} in {p.name}: not a numeric array ({exc})") from None
            out[name] = _column_1d(a, name, key, p.name)
            shapes[name] = a
        _row_key_used(key, shapes, p.name)
    return out


def _npz_member_cost(archive: zipfile.ZipFile, name: str, p: Path) -> int:
    """The bytes that reading column `name` of an NPZ archive takes (as float64), from the zip
    directory and the array's .npy header alone, before anything is unpacked. An array whose
    header claims more data than its member holds is refused (numpy would allocate it first)."""
    members = set(archive.namelist())
    member = f"{name}.npy" if f"{name}.npy" in members else name
    info = archive.getinfo(member)
    try:
        with archive.open(info) as fh:
            if fh.read(6) != b"\x93NUMPY":
                return info.file_size  # not .npy data: numpy reads the member as bytes
            fh.seek(0)
            version = np.lib.format.read_magic(fh)
            read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read_header(fh)
            header = fh.tell()
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise _unreadable(p, "NPZ", exc) from None
    if dtype.hasobject:
        return 0  # refused by numpy without pickle, before any allocation
    count = math.prod(shape)
    if count * dtype.itemsize > info.file_size - header:
        raise ValueError(
            f"column {name!r} in {p.name}: its header claims shape {shape} of {dtype} ({count * dtype.itemsize} "
            f"bytes), more than the archive holds for it ({info.file_size - header} bytes): a damaged file"
        )
    return count * max(dtype.itemsize, 8)  # converted to float64 when read


def _mat_unpacked(p: Path, limit: int) -> int:
    """The bytes a MAT v5 file's data elements unpack to, counted up to just past `limit`: the
    compressed ones (miCOMPRESSED, zlib) are inflated in pieces and counted, never held, so that
    a small, highly compressed file is refused before scipy inflates it whole. 0 for files that
    are not MAT v5 (v4 files are not compressed; scipy refuses the others)."""
    import struct
    import zlib

    with open(p, "rb") as fh:
        head = fh.read(128)
        if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
            return 0
        order = "<" if head[126:128] == b"IM" else ">"
        total = 0
        while total <= limit:
            tag = fh.read(8)
            if len(tag) < 8:
                break
            kind, nbytes = struct.unpack(order + "II", tag)
            if kind != 15:  # not compressed: its size is in the file already
                total += nbytes
                fh.seek(nbytes + (-nbytes) % 8, 1)
                continue
            inflate, left = zlib.decompressobj(), nbytes
            while left > 0 and total <= limit:
                piece = fh.read(min(left, 1 << 16))
                if not piece:
                    break
                left -= len(piece)
                data = inflate.decompress(piece, 1 << 16)
                while data and total <= limit:
                    total += len(data)
                    data = inflate.decompress(inflate.unconsumed_tail, 1 << 16)
            fh.seek(left, 1)
    return total


def _read_mat(p: Path, names: Sequence[str], key: Any) -> dict:
    import zlib

    from scipy.io import loadmat  # type: ignore[import-untyped]  # scipy only when a MAT file is read

    size = p.stat().st_size
    limit = max(MAX_NPZ_UNPACKED, NPZ_EXPANSION * size)
    try:
        unpacked = _mat_unpacked(p, limit)
    except (OSError, zlib.error) as exc:
        raise _unreadable(p, "MAT", exc) from None
    if unpacked > limit:
        raise ValueError(
            f"path: {p.name}: its variables unpack to more than {limit / 2**20:.0f} MiB from a {size / 2**20:.1f} MiB "
            f"file, refused before unpacking (at most {NPZ_EXPANSION}x the file's size or {MAX_NPZ_UNPACKED >> 20} MiB)"
        )
    try:
        m = loadmat(str(p), squeeze_me=False, struct_as_record=False)
    except NotImplementedError:
        raise ValueError(
            f"{p.name}: MATLAB v7.3 (HDF5) files are not read by scipy.io.loadmat; save with -v7 "
            "or export the columns to NPZ/CSV"
        ) from None
    except Exception as exc:  # scipy's MatReadError, truncated or foreign files
        raise _unreadable(p, "MAT", exc) from None
    row_key = key
    container: Any = {k: v for k, v in m.items() if not k.startswith("__")}
    if isinstance(key, str) and key not in container and key.strip().lstrip("-").isdigit():
        row_key = key = int(key)
    if isinstance(key, str):
        listing = "; ".join(f"{k} ({_describe(v)})" for k, v in sorted(container.items()))
        if key not in container:
            raise ValueError(f"key: variable {key!r} not found in {p.name}; the file holds: {listing or 'nothing'}")
        s = _unwrap(container[key])
        if not hasattr(s, "_fieldnames"):
            structs = [k for k, v in sorted(container.items()) if _is_struct(v)]
            raise ValueError(
                f"key: variable {key!r} in {p.name} is not a struct of columns (it is {_describe(s)}); "
                + (f"its structs: {_holds(structs)}" if structs else
                   "the file has no struct: name its variables as columns, without a key")
            )
        container = {f: getattr(s, f) for f in s._fieldnames}
        row_key = None
    out = {}
    for name in names:
        if name not in container:
            err = _missing(name, sorted(container), p.name)
            nested = [k for k, v in sorted(container.items()) if _is_struct(v)]
            if nested:
                # a struct's fields are read with key=<its name>; a struct inside one is not
                err = ValueError(f"{err}; " + "; ".join(f"{k} is a struct ({_describe(container[k])[8:]})" for k in nested)
                                 + (", read with its name as key" if key is None else
                                    ", nested inside the struct: nested structs are not read, save one level"))
            raise err
        out[name] = _column_1d(container[name], name, row_key, p.name)
    _row_key_used(row_key, {n: container[n] for n in names}, p.name)
    return out


def _read_csv(p: Path, names: Sequence[str], delimiter: Optional[str]) -> dict:
    try:
        return _read_csv_text(p, names, delimiter)
    except UnicodeDecodeError as exc:
        raise ValueError(f"path: {p.name} is not a text (CSV) file: byte {exc.start} is not UTF-8") from None


def _read_csv_text(p: Path, names: Sequence[str], delimiter: Optional[str]) -> dict:
    with open(p, newline="", encoding="utf-8-sig") as fh:
        lines = _bounded_lines(fh, p)
        header_line = next(lines, "")
        line_no = 1
        # leading comment lines (instrument exports often start with some) precede the header
        while header_line.lstrip().startswith("#"):
            header_line = next(lines, "")
            line_no += 1
        if not header_line.strip():
            raise ValueError(f"{p.name}: empty file or empty header row; a header row of column names is required")
        if delimiter is None:
            delimiter = _guess_delimiter(header_line)
        rows: Any
        try:
            if delimiter == " ":
                header = header_line.split()
                rows = (line.split() for line in lines)
            else:
                header = next(csv.reader([header_line], delimiter=delimiter))
                rows = csv.reader(lines, delimiter=delimiter)
        except csv.Error as exc:
            raise ValueError(f"{p.name}, line {line_no}: not readable as a CSV header row ({exc})") from None
        header = [h.strip() for h in header]
        idx = {}
        for name in names:
            if name not in header:
                raise _missing(name, header, p.name)
            idx[name] = header.index(name)
        # values kept as packed doubles (8 bytes each, not a Python float object per value), so
        # that memory stays near the size of the columns read
        cols: dict = {name: array.array("d") for name in names}
        k = -1
        try:
            for k, row in enumerate(rows):
                line = line_no + 1 + k
                if not row or all(not c.strip() for c in row):
                    continue  # blank lines carry no sample; a missing sample shows in the time check
                r = len(cols[names[0]])  # data row index: the index into the returned arrays
                if len(row) > len(header):
                    raise ValueError(
                        f"row {r} (line {line}) of {p.name}: {len(row)} fields, but the header row names {len(header)} "
                        "columns (a value with no column)"
                    )
                for name in names:
                    j = idx[name]
                    if j >= len(row):
                        raise ValueError(f"column {name!r}, row {r} (line {line}): missing value (row has {len(row)} fields)")
                    cell = row[j].strip()
                    try:
                        v = float(cell) if cell else math.nan
                    except ValueError:
                        raise ValueError(
                            f"column {name!r}, row {r} (line {line}): cannot parse {_shown(cell)} as a number"
                        ) from None
                    cols[name].append(v)
        except csv.Error as exc:  # a quoted field left open, or one larger than csv's field limit
            raise ValueError(f"{p.name}, line {line_no + 2 + k}: not readable as CSV ({exc})") from None
    return {name: np.frombuffer(v, dtype=np.float64) if len(v) else np.zeros(0) for name, v in cols.items()}


def _bounded_lines(fh: Any, p: Path) -> Iterator[str]:
    """The lines of `fh`, refusing one longer than MAX_CSV_LINE characters before it is read
    whole (a file without line breaks, a sparse file of zero bytes)."""
    n = 0
    while True:
        line = fh.readline(MAX_CSV_LINE + 1)
        if not line:
            return
        n += 1
        if len(line) > MAX_CSV_LINE:
            raise ValueError(
                f"{p.name}, line {n}: more than {MAX_CSV_LINE} characters without a line break "
                "(a CSV record has one row of values a line)"
            )
        yield line


def _shown(text: str, limit: int = 40) -> str:
    """`text` quoted for a message, cut to `limit` characters (a cell may be a megabyte long)."""
    return repr(text) if len(text) <= limit else repr(text[: limit - 3] + "...")


def _guess_delimiter(line: str) -> str:
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return " "


# ---------------------------------------------------------------------------- writers


def to_dict(result: Any) -> dict:
    """A JSON-ready dictionary of a result dataclass.

    Arrays become lists, complex values split into ``<name>_real`` and ``<name>_imag``, nested
    results (tuples of dataclasses) become lists of dictionaries, properties such as ``phase_deg``
    are included.

    Examples
    --------
    >>> d = io.to_dict(identify.first_harmonic(u, y, fs, f0))   # doctest: +SKIP
    """
    if not dataclasses.is_dataclass(result) or isinstance(result, type):
        raise TypeError(f"result: expected a result dataclass, got {type(result).__name__}")
    out: dict = {"type": type(result).__name__}
    items = [(f.name, getattr(result, f.name)) for f in dataclasses.fields(result)]
    for name in dir(type(result)):
        if isinstance(getattr(type(result), name, None), property) and not name.startswith("_"):
            items.append((name, getattr(result, name)))
    for name, v in items:
        _put(out, name, v)
    return out


def _put(out: dict, name: str, v: Any) -> None:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        out[name] = to_dict(v)
    elif isinstance(v, (tuple, list)) and v and all(dataclasses.is_dataclass(e) for e in v):
        out[name] = [to_dict(e) for e in v]
    elif isinstance(v, np.ndarray) or isinstance(v, (complex, np.complexfloating, float, int, np.number)):
        a = np.asarray(v)
        if np.iscomplexobj(a):
            out[f"{name}_real"] = _jsonable(a.real)
            out[f"{name}_imag"] = _jsonable(a.imag)
        else:
            out[name] = _jsonable(a)
    elif isinstance(v, (str, bool)) or v is None:
        out[name] = v
    elif isinstance(v, (tuple, list)):
        out[name] = [_jsonable(np.asarray(e)) if not isinstance(e, str) else e for e in v]
    else:
        out[name] = str(v)


def _jsonable(a: np.ndarray) -> Any:
    # NaN is not JSON; null says "not available" to every reader
    if a.ndim == 0:
        x = a.item()
        if isinstance(x, float) and not math.isfinite(x):
            return None
        return x
    return [_jsonable(e) for e in a]


def save_json(result: Any, path: PathLike) -> Path:
    """Write a result (see `to_dict`) as JSON; NaN becomes null. Returns the path.

    Examples
    --------
    >>> io.save_json(identify.quasistatic_phase(bs), "phi.json")   # doctest: +SKIP
    """
    d = to_dict(result)
    p = _path(path)
    _atomic.write_text(p, json.dumps(d, indent=2) + "\n")
    return p


def save_csv(result: Any, path: PathLike) -> Path:
    """Write the array fields of a result as CSV columns (scalar fields repeat on every row).

    Complex arrays are split into ``_real`` and ``_imag`` columns. Results holding several
    responses (a `BodeSet`) are written in long form, one row per (amplitude, frequency), with an
    ``amplitude`` column. Returns the path.

    Examples
    --------
    >>> io.save_csv(identify.bode_set(plant, [0.5, 1.0], [0.1, 1.0], fs=100.0), "bode.csv")   # doctest: +SKIP
    """
    d = to_dict(result)
    p = _path(path)
    tables = []
    nested = [k for k, v in d.items() if isinstance(v, list) and v and isinstance(v[0], dict)]
    if nested:
        key = nested[0]
        amps = d.get("amplitudes", [None] * len(d[key]))
        for a, sub in zip(amps, d[key]):
            tables.append(({"amplitude": a}, sub))
    else:
        tables.append(({}, d))
    header: list = []
    rows: list = []
    for extra, tab in tables:
        arrays = {
            k: v for k, v in tab.items()
            if isinstance(v, list) and k not in extra and not (v and isinstance(v[0], (dict, list, str)))
        }
        lengths = {len(v) for v in arrays.values()}
        if len(lengths) > 1:
            n = max(lengths, key=lambda m: sum(len(v) == m for v in arrays.values()))
            arrays = {k: v for k, v in arrays.items() if len(v) == n}
        n = len(next(iter(arrays.values()))) if arrays else 1
        # scalars (method, tolerances, ...) repeat on every row: plain CSV, no side channel
        scalars = {k: v for k, v in tab.items() if k != "type" and k not in extra and not isinstance(v, (list, dict))}
        cols = list(extra) + list(arrays) + list(scalars)
        if not header:
            header = cols
        for i in range(n):
            rows.append([extra[c] if c in extra else arrays[c][i] if c in arrays else scalars.get(c) for c in header])
    with _atomic.replacing(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows:
            w.writerow(["" if v is None else repr(float(v)) if isinstance(v, float) else v for v in row])
    return p
