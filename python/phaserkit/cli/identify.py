"""``phaserkit identify DATA...``: loops, first harmonic and phi(A) from recordings.

Each file (CSV with a header row, NPZ or MAT, read by :func:`phaserkit.io.load`) is cut into
loops at the input's reversals (:func:`phaserkit.measures.loops`); consecutive loops of the same
amplitude and period form a segment, and each segment gives one point of phi(A): the first
harmonic of y against u at the segment's frequency (:func:`phaserkit.identify.first_harmonic`),
with the loop measures beside it. The JSON output feeds ``phaserkit design --from``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import files
from .errors import UserError

__all__ = ["FORMAT", "VERSION", "add_parser", "group_loops", "identify_record", "phi_curve", "run"]

FORMAT = "phaserkit-identify"
VERSION = 1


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


def identify_record(rec: Any, min_excursion: Any = None) -> tuple[list[dict], list[Any]]:
    """Segments of one record: frequency, amplitude, gain, phase and measures per segment."""
    from .. import identify, measures

    lps = measures.loops(rec.u, rec.y, min_excursion=min_excursion)
    if not lps:
        raise UserError(
            f"{rec.source}: no complete loop found (the input needs at least two reversals of the "
            "same kind larger than --min-excursion)"
        )
    out = []
    groups = group_loops(lps, rec.fs)
    if not groups:
        raise UserError(f"{rec.source}: no loop closes on itself (every loop spans a change of amplitude)")
    for grp in groups:
        a, b = grp[0].start, grp[-1].stop
        per = float(np.mean([(lp.stop - lp.start) for lp in grp])) / rec.fs
        f0 = 1.0 / per
        # whole loops only: the estimate then needs no trend to absorb partial cycles
        fh = identify.first_harmonic(rec.u[a:b], rec.y[a:b], rec.fs, f0)
        out.append({
            "source": rec.source,
            "start_s": a / rec.fs,
            "stop_s": b / rec.fs,
            "loops": len(grp),
            "freq_hz": f0,
            "amplitude": float(np.median([lp.amplitude for lp in grp])),
            "gain": float(fh.gain),
            "phase_deg": float(fh.phase_deg),
            "lag_deg": -float(fh.phase_deg),
            "M_l": float(np.median([lp.length() for lp in grp])),
            "M_a": float(np.median([lp.distance(mean=True) for lp in grp])),
        })
    return out, lps


def phi_curve(segments: list[dict], tol: float = 0.02) -> dict:
    """phi(A): segments sorted by amplitude; those within `tol` (relative) of each other are
    averaged, weighted by their number of loops (a start-up loop counts once, a steady run many
    times)."""
    groups: list[list[dict]] = []
    for s in sorted(segments, key=lambda s: s["amplitude"]):
        if groups and abs(s["amplitude"] - groups[-1][0]["amplitude"]) <= tol * groups[-1][0]["amplitude"]:
            groups[-1].append(s)
        else:
            groups.append([s])

    def mean(g: list[dict], k: str) -> float:
        return float(np.average([m[k] for m in g], weights=[m["loops"] for m in g]))

    return {"amplitudes": [mean(g, "amplitude") for g in groups], "lag_deg": [mean(g, "lag_deg") for g in groups],
            "freq_hz": [mean(g, "freq_hz") for g in groups]}


def run(args: argparse.Namespace) -> int:
    """Run ``phaserkit identify`` with the parsed arguments; returns the exit code."""
    segments: list[dict] = []
    loops_by_file = []
    for path in args.data:
        rec = files.load(path, args)
        segs, lps = identify_record(rec, args.min_excursion)
        segments.extend(segs)
        loops_by_file.append((rec.source, lps, rec.fs, tuple(getattr(rec, "columns", ()))))
    phi = phi_curve(segments)
    # the start-up part-loops measures.loops marked (left out of every segment, as of evaluate's P_C)
    startup = [{"source": src, "start_s": lp.start / fs, "stop_s": lp.stop / fs}
               for src, lps, fs, _ in loops_by_file for lp in lps if lp.startup]
    print(f"{'source':<40} {'freq Hz':>9} {'ampl':>10} {'loops':>5} {'lag deg':>8} {'gain':>9} {'M_l':>9} {'M_a':>9}")
    for s in segments:
        src = s["source"] if len(s["source"]) <= 40 else "..." + s["source"][-37:]
        print(f"{src:<40} {s['freq_hz']:9.4g} {s['amplitude']:10.4g} {s['loops']:5d} {s['lag_deg']:8.3f} "
              f"{s['gain']:9.4g} {s['M_l']:9.4g} {s['M_a']:9.4g}")
    for st in startup:
        print(f"start-up part-loop left out: {st['source']} {st['start_s']:.4g}-{st['stop_s']:.4g} s")
    files.write_json(args.json, {"format": FORMAT, "version": VERSION, "segments": segments, "phi": phi,
                                  "startup_loops": startup})
    if args.out:
        _report(Path(args.out), segments, phi, [(src, lps, cols) for src, lps, _, cols in loops_by_file],
                command=getattr(args, "_argv", None))
    return 0


def _report(out: Path, segments: list[dict], phi: dict, loops_by_file: list, command: Any = None) -> None:
    from .. import report

    out.mkdir(parents=True, exist_ok=True)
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
    page = report.write_html(out / "index.html", "phaserkit identify", [sec], command=command)
    print(f"wrote {page}", file=sys.stderr)
