"""``phaserkit demo``: the paper's design procedure end to end on the built-in plants.

Parses the options, runs :func:`phaserkit.procedure.run` (which says what the procedure does),
prints the paper's Tables I and II, and writes the JSON rows (``--json``) and the HTML report
(``--out``, :func:`phaserkit.procedure.write_report`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from . import files
from .errors import UserError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``demo`` subcommand's parser, added to `sub` (argparse's subparsers)."""
    p = sub.add_parser(
        "demo",
        help="the whole design procedure on the built-in SMA and piezo plants",
        description=(
            "Identify phi(A) on the preset plants, design fixed (and variable) phasers, choose the "
            "loop gain, and evaluate the paper's loop measures at the conditions of its Tables I and II."
        ),
        epilog=(
            "examples:\n"
            "  phaserkit demo\n"
            "  phaserkit demo --plant sma --json tables.json\n"
            "  phaserkit demo --out report/        # HTML report with PNG figures\n"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--plant", choices=("sma", "piezo", "both"), default="both", help="which preset (default both)")
    p.add_argument("--json", metavar="FILE", help="write the tables as JSON to FILE")
    p.add_argument("--out", metavar="DIR", help="write an HTML report with PNG figures to DIR")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def run(args: argparse.Namespace) -> int:
    """Run the procedure on the chosen presets, print the tables, write the files asked for."""
    from .. import procedure

    if args.workers < 1:
        raise UserError(f"--workers: must be >= 1, got {args.workers}")
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"{time.perf_counter() - t0:6.1f}s {msg}", file=sys.stderr, flush=True)

    noted: set[str] = set()

    def note(msg: str) -> None:  # each note once (the same one comes from every batch of runs)
        if msg not in noted:
            noted.add(msg)
            print(f"note: {msg}", file=sys.stderr)

    res = procedure.run(args.plant, workers=args.workers, progress=not args.no_progress, log=log, note=note)
    seconds = time.perf_counter() - t0
    for t in (*res.tables, *res.random_tables):
        print(t)
        print()
    print(f"demo finished in {seconds:.1f} s ({args.workers} worker processes)")
    with files.outputs() as out:  # both files in place together, whole, once written
        if args.json:
            out.write_text(args.json, json.dumps(res.to_dict(), indent=2) + "\n")
        if args.out:
            page = procedure.write_report(out.folder(args.out), res.plants, res.tables, seconds,
                                          command=getattr(args, "_argv", None))
    if args.json:
        log(f"wrote {args.json}")
    if args.out:
        log(f"wrote {Path(args.out) / page.name}")
    return 0
