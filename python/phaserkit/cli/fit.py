"""``phaserkit fit DATA``: fit the base model, add the missing effects, report before and after.

Writes the JSON report (``--json``), the predictions CSV ``t,y,y_base,y_model`` (``--predictions``)
and, with ``--out DIR``, an HTML report with plots. Data is read by `phaserkit.io.load` (CSV with
a ``t,u,y`` header by default, NPZ, MAT).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from . import files
from .errors import UserError

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``fit`` subcommand's parser, added to argparse's subparsers."""
    p = subparsers.add_parser(
        "fit",
        help="fit a hysteresis model, diagnose the residual, add missing effects",
        description=(
            "Fit a Preisach model (plus reversible part, gain, offset; loops of either orientation) on the "
            "first part of a record, trace the residual to missing effects (creep, drift, rate dependence, "
            "dead time, resonance, saturation), add those that lower the error on a selection part, model "
            "what is left with structure-agnostic components, and give a verdict (explained/unexplained). "
            "The held-out end of the record is read only to report the error."
        ),
        epilog=(
            "examples:\n"
            "  phaserkit fit rec.csv --json report.json --predictions pred.csv\n"
            "  phaserkit fit rec.npz --columns t_s,u_V,y_um --holdout 0.3 --json r.json --predictions p.csv --out report/\n"
            "  phaserkit fit rec.csv --columns u,y --fs 1000 --effects drift,creep --json r.json --predictions p.csv"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("data", metavar="DATA", help="record: CSV with header t,u,y (default), NPZ or MAT")
    p.add_argument("--fs", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    p.add_argument("--holdout", type=float, default=0.3, help="fraction kept unseen at the end, in (0, 0.9)")
    p.add_argument(
        "--columns",
        default=None,
        help="names of the time, input and output columns/keys (default t,u,y; with --fs and no t column: u,y; "
        "'tu,u,ty,y' when the input has its own, faster clock: averaged onto the output's)",
    )
    p.add_argument("--key", default=None, help="variable or row to read inside a MAT/NPZ file")
    p.add_argument("--effects", default="auto", help="'auto', 'none' or a comma-separated list of effects")
    p.add_argument("--n-grid", type=int, default=16, help="Preisach grid size (default 16)")
    p.add_argument("--json", required=True, metavar="REPORT", help="JSON report to write")
    p.add_argument("--predictions", required=True, metavar="PRED", help="CSV t,y,y_base,y_model to write")
    p.add_argument("--out", default=None, metavar="DIR", help="directory for an HTML report with plots")
    return p


def _load(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray, float]:
    cols = tuple(c.strip() for c in (args.columns or "t,u,y").split(","))
    if len(cols) not in (2, 3, 4) or not all(cols):
        raise UserError(
            f"--columns: expected 't,u,y', 'u,y' (then --fs) or 'tu,u,ty,y' (input on its own clock), got {args.columns!r}"
        )
    if len(cols) == 4 and args.fs is not None:
        raise UserError("--fs: not taken with four columns (tu,u,ty,y): both clocks come from the file")
    files.check_fs(args.fs)
    path = Path(files.check_file(args.data))
    from .. import io

    kw: dict[str, Any] = {"columns": cols, "fs": args.fs}
    if args.key is not None:
        kw["key"] = args.key
    # A record without a time column takes the rate given with --fs (io.load drops a
    # missing time column then); a time column that is present is always checked.
    rec = io.load(str(path), **kw)
    return np.asarray(rec.u, float), np.asarray(rec.y, float), float(rec.fs)


def run(args: argparse.Namespace) -> int:
    """Run ``phaserkit fit`` with the parsed arguments; returns the exit code."""
    from .. import model

    if not 0.0 < args.holdout < 0.9:
        raise UserError(f"--holdout: must lie in (0, 0.9), got {args.holdout!r}")
    eff: Any = args.effects
    if eff not in ("auto", "none"):
        eff = tuple(e.strip() for e in eff.split(",") if e.strip())
    u, y, fs = _load(args)
    res = model.fit(u, y, fs, holdout=args.holdout, effects=eff, n_grid=args.n_grid)
    report = res.to_dict()
    report["data"] = str(args.data)
    report["holdout_loops"] = res.holdout_loops().to_dict()
    table = np.column_stack([res.t, res.y, res.y_base, res.y_model])
    # the report, the predictions and the HTML report appear together, each whole, when all are
    # written (an interrupt or an error leaves the earlier ones)
    with files.outputs() as out:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with out.open(args.json) as fh:
            json.dump(report, fh, indent=2, allow_nan=False)
        Path(args.predictions).parent.mkdir(parents=True, exist_ok=True)
        with out.open(args.predictions) as fh:
            np.savetxt(fh, table, delimiter=",", header="t,y,y_base,y_model", comments="", fmt="%.10g")
        if args.out:
            from .. import report as rep
            from ..report import fit_report

            cols = tuple(c.strip() for c in (args.columns or "t,u,y").split(","))
            fit_report(res, out.folder(args.out), title=Path(args.data).name, labels=rep.column_labels(cols),
                       command=getattr(args, "_argv", None))
    names = ", ".join(res.effect_names) or "none"
    print(
        f"effects: {names}; held-out RMSE {res.rmse_before:.4g} -> {res.rmse_after:.4g} "
        f"({res.rmse_before / res.rmse_after if res.rmse_after > 0 else float('inf'):.2f}x); "
        f"verdict: {_verdict_text(report)}"
    )
    hl = report["holdout_loops"]
    if hl["loops"]:
        print(f"held-out loops: {hl['loops']} (M_a mean, median over loops: measured {hl['M_a_measured']:.4g}, "
              f"base {hl['M_a_base']:.4g}, final {hl['M_a_model']:.4g})")
    return 0


def _verdict_text(report: dict[str, Any]) -> str:
    """``explained``, or ``unexplained (what is left)`` naming the tests, components and partial effects."""
    if report["verdict"] == "explained":
        return "explained"
    left = []
    for e in report["unexplained"]:
        if "test" in e:
            left.append(f"{e['test']} test {e['evidence']:.3g}x")
        elif "component" in e:
            left.append(f"{e['component']} component")
        else:
            left.append(f"{e['partial_effect']} partial")
    return f"unexplained ({', '.join(left)})"
