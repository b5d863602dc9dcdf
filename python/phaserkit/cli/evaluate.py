"""``phaserkit evaluate``: the loop measures of recordings, or of a design on a preset plant.

* ``phaserkit evaluate DATA...``: cut each recording into loops and report M_l and M_a per loop,
  and P_C (eq. 22), the worst over all loops (for example a recorded closed-loop run).
* ``phaserkit evaluate --plant sma --design phaser.json --amplitude ... --freq ...``: simulate
  the preset plant open loop and with the phaser (tandem, or feedback with ``--gain``) on the
  grid of amplitudes and frequencies, and report the measures and P_C of each.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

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


def _lowpassed(rec: Any, f_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """u and y of the whole record through the same zero-phase low-pass (a 2nd-order Butterworth
    run forward and backward), before any loop is cut: filtering each loop from rest would add the
    filter's start-up jump to every loop, and a one-way filter would shift y against u."""
    from scipy.signal import butter, sosfiltfilt  # type: ignore[import-untyped]

    if not (math.isfinite(f_hz) and 0 < f_hz < rec.fs / 2):
        raise ValueError(f"--lowpass-hz: must lie in (0, {rec.fs / 2:g}) Hz (below half the sample rate), got {f_hz}")
    sos = butter(2, f_hz, fs=rec.fs, output="sos")
    if len(rec) <= 3 * (2 * sos.shape[0] + 1):
        raise ValueError(f"{rec.source}: too short ({len(rec)} samples) for --lowpass-hz")
    return sosfiltfilt(sos, rec.u), sosfiltfilt(sos, rec.y)


def _record(args: argparse.Namespace, path: str) -> tuple[Any, np.ndarray, np.ndarray, list]:
    """A recording, its (filtered) u and y, and its loops."""
    rec = files.load(path, args)
    u, y = (rec.u, rec.y) if args.lowpass_hz is None else _lowpassed(rec, args.lowpass_hz)
    from .. import measures

    lps = measures.loops(u, y, min_excursion=args.min_excursion)
    if not lps:
        raise UserError(f"{rec.source}: no complete loop found (see --min-excursion)")
    return rec, u, y, lps


def _data(args: argparse.Namespace) -> tuple[dict, list]:
    """The measures of each recording, and the (record, loops) pairs they came from (the report
    draws those loops: the records are read and cut once)."""
    from .. import measures

    results = []
    all_ma = []
    loaded = []
    for path in args.data:
        rec, _, _, lps = _record(args, path)
        loaded.append((rec, lps))
        rows = []
        for lp in lps:
            ma = lp.distance(args.n)
            rows.append({"start_s": lp.start / rec.fs, "stop_s": lp.stop / rec.fs, "amplitude": lp.amplitude,
                         "freq_hz": rec.fs / (lp.stop - lp.start), "M_l": lp.length(), "M_a": ma,
                         "M_a_mean": ma / (args.n + 1), "startup": lp.startup})
        steady = [r["M_a_mean"] for r in rows if not r["startup"]]
        all_ma.extend(steady)
        # P_C over the steady loops: the start-up part-loop measures the excitation's onset
        pc = measures.performance(steady) if steady else None
        results.append({"source": rec.source, "loops": rows, "P_C": pc})
        n_start = len(rows) - len(steady)
        print(f"{rec.source}: {len(steady)} loops" + (" (and a start-up part-loop, left out of P_C)" if n_start else ""))
        print(f"  {'start s':>9} {'ampl':>10} {'freq Hz':>9} {'M_l':>10} {'M_a mean':>10}")
        for r in rows:
            print(f"  {r['start_s']:9.3f} {r['amplitude']:10.4g} {r['freq_hz']:9.4g} {r['M_l']:10.4g} "
                  f"{r['M_a_mean']:10.4g}" + ("  start-up" if r["startup"] else ""))
        print(f"  P_C (worst M_a mean of the steady loops) = " + (f"{pc:.4g}" if pc is not None else "none (no steady loop)"))
    return {"records": results, "P_C": measures.performance(all_ma) if all_ma else None}, loaded


# A variable design may be scheduled a little inside the amplitudes it is run at (phi(A) is
# identified at amplitudes estimated from loops, within a few per cent of the nominal ones); beyond
# this its table would be clamped far outside what was identified.
_SCHEDULE_SLACK = 0.05


def _check_schedule(d: Any, args: argparse.Namespace) -> None:
    """Refuse a variable design whose scheduling range does not cover the simulated amplitudes
    (a design made for another plant, or in other units, would run clamped at one end)."""
    amps = getattr(d, "amplitudes", None)
    if amps is None or len(amps) < 2:
        return  # a fixed phaser is not scheduled
    lo, hi = float(amps[0]), float(amps[-1])
    want_lo, want_hi = min(args.amplitude), max(args.amplitude)
    if want_lo < lo * (1 - _SCHEDULE_SLACK) or want_hi > hi * (1 + _SCHEDULE_SLACK):
        want = f"{want_lo:.4g}" if want_lo == want_hi else f"{want_lo:.4g}-{want_hi:.4g}"
        raise UserError(
            f"--design: {args.design} is scheduled on amplitudes {lo:.4g}-{hi:.4g}, which do not cover "
            f"--amplitude {want} of the {args.plant} plant (a design for another plant or "
            "other units?); design it from phi(A) identified on this plant"
        )


def _simulate(args: argparse.Namespace) -> tuple[dict, list]:
    from .. import closedloop as cl
    from .. import design, plants

    if args.design is None or args.amplitude is None or args.freq is None:
        raise UserError("--plant needs --design FILE, --amplitude A... and --freq F...")
    if not (math.isfinite(args.gain) and args.gain >= 0):
        raise UserError(f"--gain: must be finite and >= 0 (0: tandem), got {args.gain}")
    if args.periods < 2:
        raise UserError(f"--periods: must be >= 2, got {args.periods}")
    plant = getattr(plants, args.plant)()
    d = _design_file(args.design)
    lo, hi = plant.input_range
    bias = 0.5 * (lo + hi)
    for a in args.amplitude:
        if not 0 < a <= 0.5 * (hi - lo):
            raise UserError(f"--amplitude: {a} is outside (0, {0.5 * (hi - lo)}] for the {args.plant} plant")
    _check_schedule(d, args)
    _check_sine_grid(args, plant.fs)
    for opt, v in (("--integral-hz", args.integral_hz), ("--rolloff-hz", args.rolloff_hz)):
        # pi_filter's corners: positive and below the plant's Nyquist frequency (the integral
        # corner above it would give NaN sections)
        if v is not None and math.isfinite(v) and v >= plant.fs / 2:
            raise UserError(f"{opt}: must be below the {args.plant} plant's Nyquist frequency {plant.fs / 2:g} Hz, got {v!r}")
    try:
        ph = d.stream(plant.fs)
    except ValueError as exc:
        # the design's band must fit under the plant's Nyquist frequency: a property of the file
        why = str(exc).split(": ", 1)[-1].replace("fs/2 = ", "")
        raise UserError(f"--design: {args.design}: cannot run on the {args.plant} plant ({plant.fs:g} Hz): {why}") from None
    ctl_open = cl.Controller(bias=bias)
    if args.gain > 0:
        # the target line through the tips of the open loop at the largest amplitude
        a_max, f_min = max(args.amplitude), min(args.freq)
        tr = cl.run_cases([cl.Case(plant, ctl_open, a_max, f_min, periods=2)], workers=1, progress=False)[0]
        y_bias, g = cl.target_line(tr)
        lf = None
        if args.integral_hz is not None or args.rolloff_hz is not None:
            lf = cl.pi_filter(plant.fs, args.integral_hz, args.rolloff_hz)
        ctl = cl.Controller(phaser=ph, gain=args.gain, bias=bias, y_bias=y_bias, model_gain=g, u_limits=(lo, hi),
                            loop_filter=lf, placement=args.placement)
    else:
        ctl = cl.Controller(phaser=ph, bias=bias, u_limits=(lo, hi))
    out: dict = {"plant": args.plant, "design": args.design, "gain": args.gain}
    traces = []
    for label, c in (("open_loop", ctl_open), ("compensated", ctl)):
        cases = [cl.Case(plant, c, float(a), float(f), periods=args.periods, n=args.n)
                 for a in args.amplitude for f in args.freq]
        got = cl.run_cases(cases, workers=1, progress=False)
        rows = []
        for cs, tr in zip(cases, got):
            m = tr.measures
            assert m is not None  # a sine of whole periods always closes a loop
            rows.append({"amplitude": cs.amplitude, "freq_hz": cs.freq_hz, "M_l": m.M_l, "M_a": m.M_a,
                         "M_a_mean": m.M_a_mean})
        out[label] = {"points": rows, "P_C": float(max(r["M_a_mean"] for r in rows))}
        traces.append((label, cases, got))
    # a loop gain that makes the loop oscillate shrinks M_a to nothing while M_l explodes: mark it
    # (the demo's test, closedloop.OSCILLATION_RATIO), rather than report a huge reduction
    n_osc = 0
    for o, c in zip(out["open_loop"]["points"], out["compensated"]["points"]):
        c["oscillating"] = bool(not math.isfinite(c["M_l"]) or c["M_l"] > cl.OSCILLATION_RATIO * o["M_l"])
        n_osc += c["oscillating"]
    out["compensated"]["oscillating_points"] = n_osc
    print(f"{args.plant} plant, design {args.design}, loop gain {args.gain:g}")
    print(f"  {'ampl':>8} {'freq Hz':>8} {'open M_a':>10} {'comp M_a':>10} {'down':>7}")
    for o, c in zip(out["open_loop"]["points"], out["compensated"]["points"]):
        down = o["M_a_mean"] / c["M_a_mean"] if c["M_a_mean"] > 0 else float("inf")
        tail = (f"  UNSTABLE: oscillating (M_l {c['M_l']:.4g} > {cl.OSCILLATION_RATIO:g} x open loop {o['M_l']:.4g})"
                if c["oscillating"] else f" {down:6.1f}x")
        print(f"  {o['amplitude']:8.4g} {o['freq_hz']:8.4g} {o['M_a_mean']:10.4g} {c['M_a_mean']:10.4g}{tail}")
    print(f"  P_C open {out['open_loop']['P_C']:.4g}, compensated {out['compensated']['P_C']:.4g}")
    if n_osc:
        print(f"  the loop oscillates at {n_osc} of {len(out['compensated']['points'])} points: lower --gain "
              "(or add --rolloff-hz); M_a there does not measure hysteresis")
    return out, traces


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


def _check_sine_grid(args: argparse.Namespace, fs: float) -> None:
    """--freq and --periods against the plant's sample rate, before any simulation (the limits
    of :func:`phaserkit.closedloop.sine`)."""
    from .. import closedloop as cl

    for f in args.freq:
        if not (math.isfinite(f) and f > 0):
            raise UserError(f"--freq: must be > 0 and finite, got {f!r}")
        per = fs / f
        if per <= cl.MAX_SINE_SAMPLES and round(per) < 8:
            raise UserError(f"--freq: {f!r} Hz leaves {per:.3g} samples per period on the {args.plant} plant "
                            f"({fs:g} Hz); at most {fs / 8:g} Hz")
        if per > cl.MAX_SINE_SAMPLES:
            raise UserError(f"--freq: {f!r} Hz is {per:.4g} samples per period on the {args.plant} plant "
                            f"({fs:g} Hz); at most {cl.MAX_SINE_SAMPLES} are simulated")
    per = round(fs / min(args.freq))
    if args.periods * per > cl.MAX_SINE_SAMPLES:
        raise UserError(f"--periods: {args.periods} periods at {min(args.freq):g} Hz need {args.periods * per:.4g} "
                        f"samples on the {args.plant} plant; at most {cl.MAX_SINE_SAMPLES} are simulated")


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
        payload["data"], loaded = _data(args)
    if args.plant is not None:
        payload["simulation"], traces = _simulate(args)
    files.write_json(args.json, payload)
    if args.out:
        _report(Path(args.out), args, payload, traces, loaded)
    return 0


def _report(out: Path, args: argparse.Namespace, payload: dict, traces: list, loaded: list) -> None:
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
            labels = report.column_labels(tuple(getattr(rec, "columns", ())))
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
    page = report.write_html(out / "index.html", "phaserkit evaluate", sections, command=command)
    print(f"wrote {page}", file=sys.stderr)
