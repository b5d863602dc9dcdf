"""Helpers shared by the CLI subcommands on user data (identify, design, evaluate)."""

from __future__ import annotations

import argparse
import json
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


def columns(text: str) -> tuple[str, ...]:
    from .cli import UserError

    cols = tuple(c.strip() for c in text.split(",") if c.strip())
    if len(cols) not in (2, 3, 4):
        raise UserError(f"--columns: expected 'T,U,Y', 'U,Y' or 'TU,U,TY,Y' (input on its own clock), got {text!r}")
    return cols


def load(path: str, args: argparse.Namespace) -> Any:
    from . import io

    return io.load(path, columns=columns(args.columns), fs=args.fs, key=args.key)


def record_loops(u: np.ndarray, y: np.ndarray, min_excursion: Any = None) -> list[Any]:
    """The loops of a recording: :func:`phaserkit.measures.loops` (short records included, the
    start-up part-loop marked), the one cutter every subcommand uses."""
    from . import measures

    return measures.loops(u, y, min_excursion=min_excursion)


def group_loops(lps: Sequence[Any], fs: float, tol: float = 0.1) -> list[list[Any]]:
    """Consecutive loops of similar amplitude and period (within `tol`, relative) form one group.

    A stepped-amplitude record (the paper's Fig. 18) becomes one group per step, each measured
    at its own amplitude and frequency; loops that do not close (the one across a step) are left
    out.
    """
    groups: list[list[Any]] = []
    for lp in lps:
        if lp.startup:
            continue  # the start-up part-loop (measures.loops marks it) is no steady segment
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


def read_json(path: str, what: str) -> dict:
    from .cli import UserError

    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not a JSON {what} file ({exc})") from None
    if not isinstance(d, dict):
        raise UserError(f"{path}: not a JSON {what} file (top level is {type(d).__name__})")
    return d
