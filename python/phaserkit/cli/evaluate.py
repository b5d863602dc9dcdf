"""``phaserkit evaluate``: the loop measures of recordings, or of a design on a preset plant.

* ``phaserkit evaluate DATA...``: cut each recording into loops and report M_l and M_a per loop,
  and P_C (eq. 22), the worst over all loops (for example a recorded closed-loop run).
* ``phaserkit evaluate --plant sma --design phaser.json --amplitude ... --freq ...``: simulate
  the preset plant open loop and with the phaser (tandem, or feedback with ``--gain``) on the
  grid of amplitudes and frequencies, and report the measures and P_C of each.

The computations are :mod:`phaserkit.evaluation`'s (:func:`~phaserkit.evaluation.record_measures`,
:func:`~phaserkit.evaluation.compare_on_plant`); this module parses, words the design file's
problems as its own, prints the tables and writes the JSON and the HTML report.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from . import files
from .errors import UserError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``evaluate`` subcommand's parser, added to argparse's subparsers."""
    p = sub.add_parser(
        "evaluate",
        help="loop measures M_l, M_a and P_C of recordings or of a design on a preset plant",
        description="Measure hysteresis loops (Section VII): per loop M_l and M_a, and P_C, the worst over "
                    "loops (or over an amplitude x frequency grid when simulating a design on a preset plant).",
        epilog=(
            "examples:\n"
            "  phaserkit evaluate closed_loop_run.csv --json measures.json\n"
            "  phaserkit evaluate rec.npz --columns t_s,u_V,y_um --lowpass-hz 50\n"
            "  phaserkit evaluate --plant sma --design sma_phaser.json --amplitude 0.8 --freq 0.01 0.05 0.1\n"
            "  phaserkit evaluate --plant piezo --design var.json --gain 0.9 --rolloff-hz 2 --amplitude 0.5 1.5 3.25 --freq 0.5\n"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("data", nargs="*", metavar="DATA", help="recordings (CSV, NPZ or MAT)")
    files.add_data_options(p)
    p.add_argument("--n", type=int, default=100, help="segments per path for M_a (default 100)")
    p.add_argument("--lowpass-hz", type=float, default=None,
                   help="filter u and y of the whole record with the same zero-phase low-pass (2nd-order "
                        "Butterworth, forward and backward) before cutting loops (the paper's remedy for noise in M_l)")
    sim = p.add_argument_group("simulation of a design on a preset plant")
    sim.add_argument("--plant", choices=("sma", "piezo"), help="preset plant to simulate")
    sim.add_argument("--design", metavar="FILE", help="design file from 'phaserkit design --json'")
    sim.add_argument("--amplitude", type=float, nargs="+", help="amplitudes (half peak-to-peak, input units)")
    sim.add_argument("--freq", type=float, nargs="+", help="frequencies in Hz")
    sim.add_argument("--gain", type=float, default=0.0, help="loop gain (0: tandem, the default)")
    sim.add_argument("--integral-hz", type=float, default=None, help="loop filter: integral corner in Hz")
    sim.add_argument("--rolloff-hz", type=float, default=None, help="loop filter: first-order roll-off in Hz")
    sim.add_argument("--placement", choices=("outside", "inside"), default="outside",
                     help="loop correction after the phaser (outside, default) or before it")
    sim.add_argument("--periods", type=int, default=4, help="periods simulated per point (default 4)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--out", metavar="DIR", help="write an HTML report with PNG figures")
    return p


def _data(args: argparse.Namespace) -> Any:
    """The measures of each recording (:func:`phaserkit.evaluation.record_measures`), printed as
    each is measured."""
    from .. import evaluation

    results = []
    for path in args.data:
        res = evaluation.record_measures(files.load(path, args), n=args.n, lowpass_hz=args.lowpass_hz,
                                         min_excursion=args.min_excursion)
        results.append(res)
        pc = res.P_C
        n_start = len(res.loops) - len(res.steady)
        print(f"{res.source}: {len(res.steady)} loops" + (" (and a start-up part-loop, left out of P_C)" if n_start else ""))
        print(f"  {'start s':>9} {'ampl':>10} {'freq Hz':>9} {'M_l':>10} {'M_a mean':>10}")
        for r in res.loops:
            print(f"  {r.start_s:9.3f} {r.amplitude:10.4g} {r.freq_hz:9.4g} {r.M_l:10.4g} "
                  f"{r.M_a_mean:10.4g}" + ("  start-up" if r.startup else ""))
        print(f"  P_C (worst M_a mean of the steady loops) = " + (f"{pc:.4g}" if pc is not None else "none (no steady loop)"))
    return evaluation.RecordingsMeasures(records=tuple(results))


def _simulate(args: argparse.Namespace) -> Any:
    """The design on the preset plant (:func:`phaserkit.evaluation.compare_on_plant`), printed."""
    from .. import closedloop as cl
    from .. import evaluation

    if args.design is None or args.amplitude is None or args.freq is None:
        raise UserError("--plant needs --design FILE, --amplitude A... and --freq F...")
    # checked before the design file is read (the library checks them again)
    if not (math.isfinite(args.gain) and args.gain >= 0):
        raise UserError(f"--gain: must be finite and >= 0 (0: tandem), got {args.gain}")
    if args.periods < 2:
        raise UserError(f"--periods: must be >= 2, got {args.periods}")
    d = _design_file(args.design)
    try:
        res = evaluation.compare_on_plant(args.plant, d, args.amplitude, args.freq, gain=args.gain,
                                          integral_hz=args.integral_hz, rolloff_hz=args.rolloff_hz,
                                          placement=args.placement, periods=args.periods, n=args.n,
                                          design_name=args.design)
    except ValueError as exc:
        raise _design_problem(exc, args.design) from None
    out = res.to_dict()
    print(f"{args.plant} plant, design {args.design}, loop gain {args.gain:g}")
    print(f"  {'ampl':>8} {'freq Hz':>8} {'open M_a':>10} {'comp M_a':>10} {'down':>7}")
    for o, c in zip(out["open_loop"]["points"], out["compensated"]["points"]):
        down = o["M_a_mean"] / c["M_a_mean"] if c["M_a_mean"] > 0 else float("inf")
        tail = (f"  UNSTABLE: oscillating (M_l {c['M_l']:.4g} > {cl.OSCILLATION_RATIO:g} x open loop {o['M_l']:.4g})"
                if c["oscillating"] else f" {down:6.1f}x")
        print(f"  {o['amplitude']:8.4g} {o['freq_hz']:8.4g} {o['M_a_mean']:10.4g} {c['M_a_mean']:10.4g}{tail}")
    print(f"  P_C open {out['open_loop']['P_C']:.4g}, compensated {out['compensated']['P_C']:.4g}")
    n_osc = out["compensated"]["oscillating_points"]
    if n_osc:
        print(f"  the loop oscillates at {n_osc} of {len(out['compensated']['points'])} points: lower --gain "
              "(or add --rolloff-hz); M_a there does not measure hysteresis")
    return res


def _design_problem(exc: ValueError, path: str) -> Exception:
    """The library's complaints about the design ('design: ...') as problems of the file given to
    --design; any other error as it is (the dispatcher words its argument as an option)."""
    msg = str(exc)
    if not msg.startswith("design: "):
        return exc
    why = msg[len("design: "):]
    if why.startswith("scheduled on"):
        return UserError(f"--design: {path} is " + why.replace("do not cover the amplitudes ", "do not cover --amplitude ", 1))
    return UserError(f"--design: {path}: {why}")


def _design_file(path: str) -> Any:
    """The design file given to --design, with file and format problems named as its own."""
    from .. import design

    text = files.read_text(path, "JSON design", "--design")
    try:
        return design.from_json(text)
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        # from_json names its argument 'text' (and 'text.designs[0]' ...); here that is the file
        where, _, why = msg.partition(": ")
        field = where[len("text."):] if where.startswith("text.") else "" if where == "text" else where
        raise UserError(f"--design: {path}: " + (f"field {field}: " if field else "") + why) from None


def run(args: argparse.Namespace) -> int:
    """Run ``phaserkit evaluate`` with the parsed arguments; returns the exit code."""
    if not args.data and args.plant is None:
        raise UserError("give recordings (DATA...) or --plant with --design")
    if args.plant is None:
        # simulation options without a plant to simulate would be ignored silently
        given = [name for name, v, default in (
            ("--design", args.design, None), ("--amplitude", args.amplitude, None), ("--freq", args.freq, None),
            ("--gain", args.gain, 0.0), ("--integral-hz", args.integral_hz, None),
            ("--rolloff-hz", args.rolloff_hz, None), ("--placement", args.placement, "outside"),
            ("--periods", args.periods, 4)) if v != default]
        if given:
            raise UserError(f"{', '.join(given)}: simulation options, used only with --plant")
    elif not args.data and args.lowpass_hz is not None:
        raise UserError("--lowpass-hz: filters recordings (DATA...) before cutting loops; the simulation does not use it")
    if args.n < 1:
        raise UserError(f"--n: must be >= 1, got {args.n}")
    if args.n > 100_000:
        raise UserError(f"--n: must be <= 100000 segments per path, got {args.n}")
    payload: dict = {}
    traces: list = []
    loaded: list = []
    if args.data:
        data = _data(args)
        payload["data"] = data.to_dict()
        loaded = [(r, list(r.cut)) for r in data.records]
    if args.plant is not None:
        sim = _simulate(args)
        payload["simulation"] = sim.to_dict()
        traces = [(label, list(run.cases), list(run.traces))
                  for label, run in (("open_loop", sim.open_loop), ("compensated", sim.compensated))]
    with files.outputs() as batch:  # the JSON and the report in place together, whole
        files.write_json(args.json, payload, batch)
        if args.out:
            page = _report(batch.folder(args.out), args, payload, traces, loaded)
    if args.out:
        print(f"wrote {Path(args.out) / page.name}", file=sys.stderr)
    return 0


def _report(out: Path, args: argparse.Namespace, payload: dict, traces: list, loaded: list) -> Path:
    from .. import closedloop as cl
    from .. import report

    caption = f"Left: loops; right: {report.RESIDUAL_CAPTION}."
    command = getattr(args, "_argv", None)
    sections = []
    if args.data:
        panels: list = []
        rows = []
        units = set()
        for path, res, (rec, lps) in zip(args.data, payload["data"]["records"], loaded):
            lps = lps[:4]  # the loops measured (filtered with --lowpass-hz)
            labels = report.column_labels(rec.columns)
            units.add(report.label_unit(labels[0])[1] or "input units")
            panels.append((Path(path).name, {f"loop {i}" + (" (start-up)" if lp.startup else ""): (lp.u, lp.y)
                                             for i, lp in enumerate(lps)}, labels))
            rows += [[res["source"], r["start_s"], r["amplitude"], r["freq_hz"], r["M_l"], r["M_a_mean"],
                      "start-up: left out of P_C" if r["startup"] else ""]
                     for r in res["loops"]]
        img = report.save_png(report.loops_figure(panels, residual=True), out / "loops.png")
        pc = payload["data"]["P_C"]
        sections.append(report.Section(
            "Loops", paragraphs=[caption, "P_C (worst mean M_a over the steady loops) = "
                                 + (f"{pc:.4g}." if pc is not None else "none (no steady loop).")],
            tables=[(["source", "start (s)", f"amplitude ({units.pop() if len(units) == 1 else 'input units'})",
                      "freq (Hz)", "M_l", "M_a (mean)", "note"], rows)],
            images=[img.name]))
    if traces:
        sim = payload["simulation"]
        u_unit, y_unit = report.PRESET_UNITS.get(args.plant, (None, None))
        labels = (report.axis_label("r", unit=u_unit, quantity="reference"),
                  report.axis_label("y", unit=y_unit, quantity="output"))
        panels = []
        for k, cs in enumerate(traces[0][1]):
            curves = {label.replace("_", " "): got[k].loop_ry() for label, _, got in traces}
            panels.append((f"A = {cs.amplitude:g}, {cs.freq_hz:g} Hz", curves))
        name = "sim_loops.png" if args.data else "loops.png"
        img = report.save_png(report.loops_figure(panels, xlabel=labels[0], ylabel=labels[1], residual=True),
                              out / name)
        rows = [[o["amplitude"], o["freq_hz"], o["M_l"], c["M_l"], o["M_a_mean"], c["M_a_mean"],
                 report.Cell("\u2716 UNSTABLE: oscillating", kind="bad",
                             title=f"M_l {c['M_l']:.4g} > {cl.OSCILLATION_RATIO:g} x open-loop M_l {o['M_l']:.4g}")
                 if c.get("oscillating") else
                 o["M_a_mean"] / c["M_a_mean"] if c["M_a_mean"] > 0 else float("inf")]
                for o, c in zip(sim["open_loop"]["points"], sim["compensated"]["points"])]
        sections.append(report.Section(
            f"Simulation: {args.plant} plant, design {args.design}, loop gain {args.gain:g}",
            paragraphs=[caption + " Open loop: u against y; compensated: r against y.",
                        f"P_C open loop {sim['open_loop']['P_C']:.4g}, compensated {sim['compensated']['P_C']:.4g}."],
            tables=[([f"amplitude ({u_unit or 'input units'})", "freq (Hz)", "open M_l", "comp. M_l", "open M_a", "comp. M_a", "M_a down (x)"],
                     rows)],
            images=[img.name]))
    return report.write_html(out / "index.html", "phaserkit evaluate", sections, command=command)
