"""The users' files, for the subcommands on user data: the options that say how to read a
recording, one wording for a file that cannot be read, checked reads of recordings and JSON
files, JSON writes that refuse NaN, and the batch that puts a command's outputs in place whole
(:func:`outputs`, :mod:`phaserkit._atomic`)."""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .. import _atomic
from .errors import UserError

__all__ = ["MAX_JSON_BYTES", "add_data_options", "check_file", "check_fs", "columns", "file_problem", "load",
           "outputs", "read_json", "read_text", "write_json"]

#: The largest JSON file read (--from, --design): those files hold a few kilobytes; reading a
#: file of gigabytes whole only to refuse it would take that much memory.
MAX_JSON_BYTES = 64 << 20


def add_data_options(p: argparse.ArgumentParser) -> None:
    """Options that say how to read a recording (see :func:`phaserkit.io.load`)."""
    p.add_argument("--columns", default="t,u,y", metavar="T,U,Y",
                   help="column (or array) names for time, input and output; 'U,Y' with --fs when "
                        "there is no time column; 'TU,U,TY,Y' when the input has its own, faster "
                        "clock (averaged onto the output's) (default t,u,y)")
    p.add_argument("--fs", type=float, default=None, help="sample rate in Hz when the file has no time column")
    p.add_argument("--key", default=None, help="variable or row to read inside a MAT/NPZ file")
    p.add_argument("--min-excursion", type=float, default=None, metavar="X",
                   help="smallest input swing that counts as a reversal, in input units "
                        "(default 10%% of the input's range)")


def file_problem(path: Any, exc: Optional[OSError] = None) -> str:
    """The one wording of a file that cannot be read: '<path>: no such file', '<path>: is a
    folder, not a file', '<path>: cannot be read (permission denied)'. From the path itself, or
    from the OSError an open raised."""
    p = Path(path)
    code = exc.errno if exc is not None else None
    if code == errno.ENOENT or (exc is None and not p.exists()):
        return f"{path}: no such file" + (" (a broken link)" if p.is_symlink() else "")
    if code == errno.EISDIR or (exc is None and p.is_dir()):
        return f"{path}: is a folder, not a file"
    if code in (errno.EACCES, errno.EPERM) or (exc is None and not os.access(p, os.R_OK)):
        return f"{path}: cannot be read (permission denied)"
    if exc is not None:
        why = (exc.strerror or "").strip().lower() or "input/output error"
        return f"{path}: cannot be read ({why})"
    return ""


def check_file(path: Any, option: Optional[str] = None) -> str:
    """Refuse, before reading it, a file that is missing, a folder, or unreadable (one wording for
    every subcommand, see :func:`file_problem`); `option` ('--design', ...) prefixes the message
    when the path is an option's value. Returns `path`."""
    problem = file_problem(path)
    if not problem:
        try:
            with open(path, "rb"):
                pass
        except OSError as exc:
            problem = file_problem(path, exc)
    if problem:
        raise UserError(f"{option}: {problem}" if option else problem)
    return str(path)


def columns(text: str) -> tuple[str, ...]:
    """The names given to --columns (2 to 4, comma-separated), refused otherwise."""
    cols = tuple(c.strip() for c in text.split(",") if c.strip())
    if len(cols) not in (2, 3, 4):
        raise UserError(f"--columns: expected 'T,U,Y', 'U,Y' or 'TU,U,TY,Y' (input on its own clock), got {text!r}")
    return cols


def check_fs(fs: Optional[float]) -> Optional[float]:
    """--fs: positive and finite, and below 1 THz (a larger rate is a typing mistake, and rates
    near the float range's end break the arithmetic of the time base)."""
    if fs is None:
        return None
    if not (math.isfinite(fs) and fs > 0):
        raise UserError(f"--fs: must be > 0 and finite, got {fs!r}")
    if fs > 1e12:
        raise UserError(f"--fs: must be at most 1e12 Hz, got {fs!r}")
    return fs


def load(path: str, args: argparse.Namespace) -> Any:
    """The recording at `path` read with the data options of `args` (--fs, --columns, --key, ...)."""
    from .. import io

    check_file(path)
    return io.load(path, columns=columns(args.columns), fs=check_fs(args.fs), key=args.key)


def outputs() -> _atomic.Batch:
    """The batch of a command's outputs: ``with files.outputs() as out:`` then ``out.open(path)``,
    ``out.write_text(path, text)``, ``out.folder(path)``; every one is written to a temporary name
    beside its target and all are put in place together when the block ends (none on an error or
    a Ctrl-C). See :mod:`phaserkit._atomic` for what happens to an existing report folder."""
    return _atomic.Batch()


def write_json(path: Optional[str], payload: dict, batch: Optional[_atomic.Batch] = None) -> None:
    """`payload` as indented JSON at `path` (nothing when `path` is empty); NaN is refused. Put
    in place with `batch` (:func:`outputs`), else on its own, whole either way."""
    if path:
        try:
            text = json.dumps(payload, indent=2, default=_plain, allow_nan=False)
        except ValueError:
            # NaN and Infinity are not JSON: refuse rather than write a file other tools reject
            raise ValueError(
                f"{path}: the results hold NaN or infinite values (the data could not be analysed); "
                "nothing written"
            ) from None
        if batch is not None:
            batch.write_text(path, text + "\n")
        else:
            _atomic.write_text(path, text + "\n")


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def read_text(path: str, what: str, option: Optional[str] = None) -> str:
    """The text of a file given to `option`, checked by :func:`check_file`; a file that is not
    UTF-8 text, or is larger than MAX_JSON_BYTES (the files read as text are the JSON files), is
    refused as not being a `what` file."""
    check_file(path, option)
    lead = f"{option}: " if option else ""
    try:
        size = os.path.getsize(path)
        if size > MAX_JSON_BYTES:  # only the JSON files (--from, --design) are read whole as text
            raise UserError(f"{lead}{path}: {size / 2**20:.0f} MiB is too large for a {what} file "
                            f"(at most {MAX_JSON_BYTES >> 20} MiB)")
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{lead}{path}: not a {what} file (byte {exc.start} is not UTF-8 text)") from None
    except OSError as exc:
        raise UserError(lead + file_problem(path, exc)) from None


def read_json(path: str, what: str, option: Optional[str] = None) -> dict:
    """The JSON object in `path`, with file and format problems named after `option`."""
    lead = f"{option}: " if option else ""
    text = read_text(path, f"JSON {what}", option)
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{lead}{path}: not a JSON {what} file ({exc})") from None
    except RecursionError:  # lists or objects nested thousands deep: no file of ours is
        raise UserError(f"{lead}{path}: not a JSON {what} file (nested too deeply to read)") from None
    if not isinstance(d, dict):
        raise UserError(f"{lead}{path}: not a JSON {what} file (top level is a JSON {_json_kind(d)})")
    return d


def _json_kind(v: Any) -> str:
    return {list: "list", str: "string", bool: "true/false", type(None): "null"}.get(type(v), "number")
