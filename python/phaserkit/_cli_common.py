"""Helpers shared by the CLI subcommands on user data (identify, design, evaluate)."""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np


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
    from .cli import UserError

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
    from .cli import UserError

    cols = tuple(c.strip() for c in text.split(",") if c.strip())
    if len(cols) not in (2, 3, 4):
        raise UserError(f"--columns: expected 'T,U,Y', 'U,Y' or 'TU,U,TY,Y' (input on its own clock), got {text!r}")
    return cols


def check_fs(fs: Optional[float]) -> Optional[float]:
    """--fs: positive and finite, and below 1 THz (a larger rate is a typing mistake, and rates
    near the float range's end break the arithmetic of the time base)."""
    from .cli import UserError

    if fs is None:
        return None
    if not (math.isfinite(fs) and fs > 0):
        raise UserError(f"--fs: must be > 0 and finite, got {fs!r}")
    if fs > 1e12:
        raise UserError(f"--fs: must be at most 1e12 Hz, got {fs!r}")
    return fs


def load(path: str, args: argparse.Namespace) -> Any:
    from . import io

    check_file(path)
    return io.load(path, columns=columns(args.columns), fs=check_fs(args.fs), key=args.key)


def record_loops(u: np.ndarray, y: np.ndarray, min_excursion: Any = None, tol: float = 0.05) -> list[Any]:
    """The loops of a recording (:func:`phaserkit.measures.loops`). Where that finds none (it
    never cuts at the record's ends), two shapes of short lab exports still hold whole loops:
    a record that starts or ends at its minimum (within `tol` of the swing: a quasi-static ramp
    programme from rest) is cut with its ends as minima; a record of a single cycle (one period of
    a triangle or a sine: one maximum, one minimum, and ends that meet within `tol` of the swing)
    is one loop, its samples rotated to run from the minimum back to it."""
    from . import measures

    lps = measures.loops(u, y, min_excursion=min_excursion)
    if lps:
        return lps
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    lo, hi = float(np.min(u)), float(np.max(u))
    # the threshold of measures.loops: 10 % of the robust range unless given
    thr = 0.1 * float(np.subtract(*np.percentile(u, [99.0, 1.0]))) if min_excursion is None else float(min_excursion)
    if u.shape[0] < 8 or not (hi - lo >= thr > 0):
        return []
    sm = measures._median_smooth(u, 5)
    rev = measures._refine(sm, measures._reversals(sm, thr), 0.25 * thr)
    lps = _end_loops(u, y, list(rev), tol * (hi - lo))
    if lps:
        return lps
    one = _single_cycle(u, y, len(rev), tol * (hi - lo))
    return [] if one is None else [one]


def _wraps_after_last(u: np.ndarray) -> bool:
    """Whether a periodic record's last sample is the one before the wrap (period n) rather than
    a repeat of the first (period n - 1): a quadratic extrapolation one step past the end lands
    nearer u[0] than u[-1] is (quadratic, so that a record starting at a turning point, where the
    slope is nil, is told apart too)."""
    if u.shape[0] < 4:
        return False
    return bool(abs(3 * u[-1] - 3 * u[-2] + u[-3] - u[0]) < abs(u[-1] - u[0]))


def _end_loops(u: np.ndarray, y: np.ndarray, rev: list, near: float) -> list[Any]:
    """Min-to-min loops with the record's ends as minima when they lie within `near` of the
    minimum (`rev`: the confirmed reversals, modified)."""
    from . import measures

    n, lo = u.shape[0], float(np.min(u))
    if u[0] <= lo + near and (not rev or rev[0][1] == 1):
        rev.insert(0, (0, -1))
    # A record of whole periods from its minimum whose last sample precedes the wrap closes at
    # the virtual sample n (the first one's value): otherwise its last loop is one sample short.
    wraps = bool(rev) and rev[0][0] == 0 and abs(u[-1] - u[0]) <= near and _wraps_after_last(u)
    if u[-1] <= lo + near and (not rev or rev[-1][1] == 1):
        rev.append((n if wraps else n - 1, -1))
    uc, yc = (np.append(u, u[0]), np.append(y, y[0])) if wraps else (u, y)
    out = []
    for (i0, k0), (i1, _), (i2, _) in zip(rev, rev[1:], rev[2:]):
        if k0 == -1:
            seg = uc[i0 : i2 + 1]
            out.append(measures.Loop(start=i0, stop=i2, turn=i1, u=seg.copy(), y=yc[i0 : i2 + 1].copy(),
                                     amplitude=0.5 * float(np.ptp(seg))))
    return out


def _single_cycle(u: np.ndarray, y: np.ndarray, n_rev: int, near: float) -> Optional[Any]:
    """The record as one loop when it is a single period (at most two confirmed reversals, ends
    within `near` of each other plus the step at the ends)."""
    from . import measures

    n = u.shape[0]
    # a short period's last sample may sit one step before the first
    gap = near + 1.5 * max(abs(u[1] - u[0]), abs(u[-1] - u[-2]))
    if n_rev > 2 or abs(u[-1] - u[0]) > gap:
        return None  # more than one cycle, or the ends do not meet
    # Either the last sample closes the period begun at u[0] (period n - 1) or it is the last one
    # before the wrap (period n).
    p = n if _wraps_after_last(u) else n - 1
    imin = int(np.argmin(u[:p]))
    # the cycle u[0:p], rotated to start at its minimum and closed there
    ur = np.concatenate([u[imin:p], u[: imin + 1]])
    yr = np.concatenate([y[imin:p], y[: imin + 1]])
    turn = int(np.argmax(ur))
    if turn in (0, p):
        return None  # no maximum inside: the input only ran one way
    # start/stop span one period of the record (stop = n when the period is the whole record)
    return measures.Loop(start=0, stop=p, turn=turn, u=ur, y=yr, amplitude=0.5 * float(np.ptp(ur)))


def group_loops(lps: Sequence[Any], fs: float, tol: float = 0.1) -> list[list[Any]]:
    """Consecutive loops of similar amplitude and period (within `tol`, relative) form one group.

    A stepped-amplitude record (the paper's Fig. 18) becomes one group per step, each measured
    at its own amplitude and frequency; loops that do not close (the one across a step) are left
    out.
    """
    groups: list[list[Any]] = []
    for lp in lps:
        # a loop whose two ends differ by more than `tol` of its swing spans an amplitude step:
        # it belongs to no steady segment
        if abs(lp.u[-1] - lp.u[0]) > tol * 2.0 * lp.amplitude:
            continue
        per = (lp.stop - lp.start) / fs
        if groups:
            ref = groups[-1][0]
            rper = (ref.stop - ref.start) / fs
            if abs(lp.amplitude - ref.amplitude) <= tol * ref.amplitude and abs(per - rper) <= tol * rper:
                groups[-1].append(lp)
                continue
        groups.append([lp])
    return groups


def write_json(path: Optional[str], payload: dict) -> None:
    if path:
        try:
            text = json.dumps(payload, indent=2, default=_plain, allow_nan=False)
        except ValueError:
            # NaN and Infinity are not JSON: refuse rather than write a file other tools reject
            raise ValueError(
                f"{path}: the results hold NaN or infinite values (the data could not be analysed); "
                "nothing written"
            ) from None
        Path(path).write_text(text + "\n", encoding="utf-8")


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def read_text(path: str, what: str, option: Optional[str] = None) -> str:
    """The text of a file given to `option`, checked by :func:`check_file`; a file that is not
    UTF-8 text is refused as not being a `what` file."""
    from .cli import UserError

    check_file(path, option)
    lead = f"{option}: " if option else ""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{lead}{path}: not a {what} file (byte {exc.start} is not UTF-8 text)") from None
    except OSError as exc:
        raise UserError(lead + file_problem(path, exc)) from None


def read_json(path: str, what: str, option: Optional[str] = None) -> dict:
    from .cli import UserError

    lead = f"{option}: " if option else ""
    text = read_text(path, f"JSON {what}", option)
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{lead}{path}: not a JSON {what} file ({exc})") from None
    if not isinstance(d, dict):
        raise UserError(f"{lead}{path}: not a JSON {what} file (top level is a JSON {_json_kind(d)})")
    return d


def _json_kind(v: Any) -> str:
    return {list: "list", str: "string", bool: "true/false", type(None): "null"}.get(type(v), "number")
