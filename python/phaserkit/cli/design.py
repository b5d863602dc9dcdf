"""``phaserkit design``: a fixed or variable phaser from phi (or from ``phaserkit identify``).

Writes the versioned design file of :func:`phaserkit.design.save` (JSON), prints the design's
report (phase error and gain range over the band, Bode's bound), and with ``--out`` the phaser's
phase and gain over its band as a figure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from . import files
from .errors import UserError

__all__ = ["add_parser", "build", "run"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``design`` subcommand's parser, added to argparse's subparsers."""
    p = sub.add_parser(
        "design",
        help="design a fixed or variable phaser for a lag phi over a band",
        description="Design a lead phaser (Section VI-C) adding phi degrees over a band in Hz, or a variable "
                    "phaser scheduled on phi(A) from 'phaserkit identify --json'.",
        epilog=(
            "examples:\n"
            "  phaserkit design --phi-deg 38 --band 0.01 0.1 --json sma_phaser.json\n"
            "  phaserkit design --from phi.json --band 0.05 5 --json fixed.json        # phi: middle of phi(A)\n"
            "  phaserkit design --from phi.json --band 0.05 5 --variable --json var.json --out report/\n"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--phi-deg", type=float, help="lead to add, degrees (positive = lead), in (-90, 90)")
    src.add_argument("--from", dest="from_", metavar="FILE", help="JSON written by 'phaserkit identify --json'")
    p.add_argument("--band", nargs=2, type=float, required=True, metavar=("F1", "F2"), help="band in Hz")
    p.add_argument("--order", type=int, default=4, help="filter order (default 4)")
    p.add_argument("--method", default="minimax", help="minimax (default), paper, oustaloup or matsuda")
    p.add_argument("--variable", action="store_true", help="a variable phaser on phi(A) (needs --from)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="with --from and a fixed phaser: use phi at this amplitude (default: the middle of phi(A))")
    p.add_argument("--json", metavar="FILE", help="write the design file (phaserkit.design.save)")
    p.add_argument("--out", metavar="DIR", help="write the phaser's phase and gain over its band as PNG + HTML")
    return p


def _phi_from(path: str) -> tuple[np.ndarray, np.ndarray]:
    from ..identify import LOOPS_FORMAT

    d = files.read_json(path, "identify", "--from")
    phi = d.get("phi")
    if d.get("format") != LOOPS_FORMAT or not isinstance(phi, dict):
        raise UserError(f"--from: {path}: not a 'phaserkit identify --json' file (format {d.get('format')!r})")
    try:
        amps = np.asarray(phi["amplitudes"], dtype=float)
        lag = np.asarray(phi["lag_deg"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"--from: {path}: phi needs 'amplitudes' and 'lag_deg' lists ({exc})") from None
    if amps.ndim != 1 or amps.size == 0 or amps.shape != lag.shape:
        raise UserError(f"--from: {path}: phi has {amps.size} amplitudes and {lag.size} lags; need two lists as long, at least one")
    for name, a in (("amplitudes", amps), ("lag_deg", lag)):
        bad = ~np.isfinite(a)
        if bad.any():
            raise UserError(f"--from: {path}: phi.{name}[{int(np.argmax(bad))}] is not finite")
    if np.any(amps <= 0) or np.any(np.diff(amps) <= 0):
        raise UserError(f"--from: {path}: phi.amplitudes must be positive and increasing, got {amps.tolist()}")
    if np.any(np.abs(lag) >= 90):
        k = int(np.argmax(np.abs(lag) >= 90))
        raise UserError(f"--from: {path}: phi.lag_deg[{k}] = {lag[k]!r} lies outside (-90, 90) degrees")
    return amps, lag


def build(args: argparse.Namespace) -> tuple[Any, float]:
    """The design asked for, and the phi (deg) it was made for (the middle one for a variable)."""
    from .. import design

    band = (float(args.band[0]), float(args.band[1]))
    if args.amplitude is not None and not (np.isfinite(args.amplitude) and args.amplitude > 0):
        raise UserError(f"--amplitude: must be > 0 and finite, got {args.amplitude!r}")
    if args.variable:
        if args.from_ is None:
            raise UserError("--variable needs --from FILE (phi at several amplitudes)")
        if args.amplitude is not None:
            raise UserError("--amplitude: a variable phaser covers the whole of phi(A); drop --amplitude or --variable")
        amps, lag = _phi_from(args.from_)
        if amps.size < 2:
            raise UserError(f"--from: {args.from_}: a variable phaser needs phi at two amplitudes or more, got {amps.size}")
        d = design.variable_phaser(amps, lag, band, order=args.order, method=args.method)
        return d, float(np.median(lag))
    if args.from_ is not None:
        amps, lag = _phi_from(args.from_)
        if args.amplitude is not None and not amps[0] <= args.amplitude <= amps[-1]:
            raise UserError(
                f"--amplitude: {args.amplitude:g} lies outside the identified amplitudes "
                f"[{amps[0]:g}, {amps[-1]:g}] of {args.from_} (phi(A) is not extrapolated)"
            )
        phi = (float(np.interp(args.amplitude, amps, lag)) if args.amplitude is not None
               else float(0.5 * (lag.min() + lag.max())))
    else:
        if args.amplitude is not None:
            raise UserError("--amplitude: picks phi from phi(A) and needs --from FILE")
        phi = float(args.phi_deg)
    return design.lead_phaser(phi, band, order=args.order, method=args.method), phi


def run(args: argparse.Namespace) -> int:
    """Run ``phaserkit design`` with the parsed arguments; returns the exit code."""
    from .. import design

    d, phi = build(args)
    if hasattr(d, "designs"):
        print(f"variable phaser, order {d.order}, band {d.band_hz[0]:g}-{d.band_hz[1]:g} Hz")
        print(f"{'amplitude':>10} {'phi deg':>8} {'max err deg':>11} {'gain range dB':>13}")
        for a, p_deg, one in zip(d.amplitudes, d.phi_deg, d.designs):
            r = one.report()
            print(f"{a:10.4g} {p_deg:8.3f} {r.max_phase_error_deg:11.4g} {r.gain_range_db:13.3f}")
    else:
        r = d.report()
        print(f"lead phaser, order {args.order} ({args.method}): phi = {phi:.3f} deg over "
              f"{d.band_hz[0]:g}-{d.band_hz[1]:g} Hz")
        print(f"  max phase error {r.max_phase_error_deg:.4g} deg; gain range {r.gain_range_db:.3f} dB "
              f"(Bode's bound {r.bode_bound_db:.3f} dB)")
    with files.outputs() as out:  # the design file and the report in place together, whole
        if args.json:
            out.write_text(args.json, design.to_json(d) + "\n")  # what design.save writes
        if args.out:
            from .. import report

            folder = out.folder(args.out)
            fb = np.geomspace(d.band_hz[0] / 10, d.band_hz[1] * 10, 300)
            curves = ({f"A = {a:g}": one.freqresp(fb) for a, one in zip(d.amplitudes, d.designs)}
                      if hasattr(d, "designs") else {f"phi = {phi:.2f} deg": d.freqresp(fb)})
            img = report.save_png(report.phaser_figure(fb, curves, band_hz=d.band_hz, phi_deg=phi,
                                                       title="phaser over its band (shaded)"), folder / "phaser.png")
            page = report.write_html(folder / "index.html", "phaserkit design",
                                     [report.Section("Phaser", [f"band {d.band_hz} Hz, phi {phi:.3f} deg"],
                                                     images=[img.name])],
                                     command=getattr(args, "_argv", None))
    if args.json:
        print(f"wrote {args.json}", file=sys.stderr)
    if args.out:
        print(f"wrote {Path(args.out) / page.name}", file=sys.stderr)
    return 0
