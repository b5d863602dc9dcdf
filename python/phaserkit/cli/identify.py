"""``phaserkit identify DATA...``: loops, first harmonic and phi(A) from recordings.

Each file (CSV with a header row, NPZ or MAT, read by :func:`phaserkit.io.load`) is cut into
loops and its steady segments measured by :func:`phaserkit.identify.record_segments`; the
segments of all files give phi(A) (:func:`phaserkit.identify.phi_curve`). This module parses,
prints the table and writes the JSON (:meth:`phaserkit.identify.LoopIdentification.to_dict`,
which feeds ``phaserkit design --from``) and the HTML report.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from . import files

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``identify`` subcommand's parser, added to argparse's subparsers."""
    p = sub.add_parser(
        "identify",
        help="hysteresis phase lag phi(A) and loop measures from recordings",
        description="Cut recordings into loops, estimate the first-harmonic phase lag per amplitude "
                    "(phi(A)) and the loop measures M_l and M_a; write JSON for 'phaserkit design --from'.",
        epilog=(
            "examples:\n"
            "  phaserkit identify run1.csv run2.csv --json phi.json\n"
            "  phaserkit identify rec.npz --columns t_s,u_V,y_um --json phi.json --out report/\n"
            "  phaserkit identify rec.csv --columns u,y --fs 1000\n"
            "then: phaserkit design --from phi.json --band 0.05 5 --variable --json phaser.json\n"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("data", nargs="+", metavar="DATA", help="recordings (CSV, NPZ or MAT)")
    files.add_data_options(p)
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--out", metavar="DIR", help="write an HTML report with PNG figures")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``phaserkit identify`` with the parsed arguments; returns the exit code."""
    from .. import identify

    # a generator: each file is read and cut before the next is read, so a mistake is reported
    # for the first file that has one
    res = identify.from_recordings((files.load(path, args) for path in args.data), min_excursion=args.min_excursion)
    out = res.to_dict()
    segments, phi, startup = out["segments"], out["phi"], out["startup_loops"]
    print(f"{'source':<40} {'freq Hz':>9} {'ampl':>10} {'loops':>5} {'lag deg':>8} {'gain':>9} {'M_l':>9} {'M_a':>9}")
    for s in segments:
        src = s["source"] if len(s["source"]) <= 40 else "..." + s["source"][-37:]
        print(f"{src:<40} {s['freq_hz']:9.4g} {s['amplitude']:10.4g} {s['loops']:5d} {s['lag_deg']:8.3f} "
              f"{s['gain']:9.4g} {s['M_l']:9.4g} {s['M_a']:9.4g}")
    for st in startup:
        print(f"start-up part-loop left out: {st['source']} {st['start_s']:.4g}-{st['stop_s']:.4g} s")
    with files.outputs() as batch:  # the JSON and the report in place together, whole
        files.write_json(args.json, out, batch)
        if args.out:
            page = _report(batch.folder(args.out), segments, phi,
                           [(r.source, list(r.loops), r.columns) for r in res.records],
                           command=getattr(args, "_argv", None))
    if args.out:
        print(f"wrote {Path(args.out) / page.name}", file=sys.stderr)
    return 0


def _report(out: Path, segments: list[dict], phi: dict, loops_by_file: list, command: Any = None) -> Path:
    from .. import report

    panels = []
    units = set()
    for source, lps, cols in loops_by_file:
        pick = lps[:: max(1, len(lps) // 4)][:4]
        curves = {f"loop {i} (A = {lp.amplitude:.3g})": (lp.u, lp.y) for i, lp in enumerate(pick)}
        labels = report.column_labels(cols)
        units.add(labels[0])
        panels.append((Path(source.split(" ")[0]).name, curves, labels))
    u_label = units.pop() if len(units) == 1 else "input u"
    imgs = [report.save_png(report.loops_figure(panels, residual=True), out / "loops.png").name]
    amps = np.array(phi["amplitudes"])
    imgs.append(report.save_png(report.phi_figure(amps, {"first harmonic": np.array(phi["lag_deg"])},
                                                  title="phase lag against amplitude",
                                                  xlabel=report.amplitude_label(u_label)), out / "phi.png").name)
    rows = [[s["source"], s["freq_hz"], s["amplitude"], s["loops"], s["lag_deg"], s["gain"], s["M_l"], s["M_a"]]
            for s in segments]
    unit = report.label_unit(u_label)[1]
    sec = report.Section(
        "Segments",
        paragraphs=[f"Left: loops (y against u); right: {report.RESIDUAL_CAPTION}."],
        tables=[(["source", "freq (Hz)", f"amplitude ({unit or 'input units'})", "loops", "lag (deg)", "gain",
                  "M_l", "M_a"], rows)],
        images=imgs)
    return report.write_html(out / "index.html", "phaserkit identify", [sec], command=command)
