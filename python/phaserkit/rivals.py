"""Table III: the phasers against their rival, inverse-model feedforward, on band-limited random
references (what ``phaserkit demo`` adds to the paper's Tables I and II).

The paper tests its phasers on sines only and compares them with nothing; it names the rival (a
Preisach inverse as feedforward with feedback, as in Ge and Jouaneh) and leaves random references
to "future reports". Here both questions are answered on the same preset plant and the same
references, in one table: how much each compensator reduces the tracking error, and how much it
had to know.

Conditions (:data:`CONDITIONS`), all with the demo's loop (``placement="outside"``, the same loop
gain K and loop filter wherever there is feedback):

* ``open_loop``: ``u = r``;
* ``feedback``: the loop alone, no phaser;
* ``fixed_phaser`` / ``variable_phaser``: the demo's phasers in that loop (one lead phi, or
  phi(A) at the identification's amplitudes);
* ``inverse_feedforward``: ``u = inverse(y*)``, the inverse of a model of the plant applied to the
  target line ``y* = y_bias + model_gain * (r - bias)``, no feedback;
* ``inverse_feedback``: the same plus the loop's correction.

The inverse comes from three models (:data:`MODELS`): ``plant``, the plant's own Preisach
operator with the DC gain of its linear part (the best case: it knows the plant, though not its
dynamics, saturation or dead-band); ``fitted``, :func:`phaserkit.model.fit` on an identification
record of the plant (a sine whose amplitude decays over a few periods, at the lowest
identification frequency: nested loops, quasi-static); ``perturbed``, the fitted model with each
cell of its density scaled by a random factor in [0.8, 1.2] (a model that has aged).

Every run is measured by :func:`phaserkit.measures.tracking` of ``(r, y)`` after the phasers'
settling time: RMS and peak error after the best static gain and offset, and M_a on the loops the
reversals of r cut
(``M_a_mean``: the scale of Tables I and II).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

__all__ = [
    "CONDITIONS",
    "MODELS",
    "InverseModel",
    "RandomSetup",
    "RandomTable",
    "fitted_inverse",
    "format_random_table",
    "identification_record",
    "perturbed_inverse",
    "plant_inverse",
    "random_setup",
    "report_section",
    "run_random_table",
]

#: the compensators of Table III, in the table's order
CONDITIONS = ("open_loop", "feedback", "fixed_phaser", "variable_phaser", "inverse_feedforward", "inverse_feedback")
#: where the inverse comes from
MODELS = ("plant", "fitted", "perturbed")
_INVERSE = ("inverse_feedforward", "inverse_feedback")
#: the perturbation of the aged model: each density cell times a factor uniform in 1 +- this
PERTURBATION = 0.2
# Samples the fit sees at most (the identification record is averaged in blocks down to this):
# the inverse is quasi-static, and the fit's time grows with the samples.
_FIT_SAMPLES = 6000


@dataclass(frozen=True)
class RandomSetup:
    """The random references of Table III on one preset.

    Attributes
    ----------
    bands_hz : tuple of (float, float)
        Two bands: inside the phasers' design band, and one reaching a decade past its top.
    amplitudes : tuple of float
        Peak amplitudes of the references about the operating point (half and all of the
        design amplitude).
    duration_s, settle_s : float
        Length of each reference, and the leading part left out of the measures (the phasers'
        settling time).
    seed : int
        The references' seeds derive from it (reproducible tables).
    """

    bands_hz: tuple[tuple[float, float], ...]
    amplitudes: tuple[float, ...]
    duration_s: float
    settle_s: float
    seed: int = 2001


def random_setup(band_hz: tuple[float, float], design_amplitude: float, settle_s: float, fs: float) -> RandomSetup:
    """The references for a phaser band: the band's middle (from twice its bottom to half its
    top) and from there to ten times its top (at most a tenth of fs); three periods of the lowest
    frequency after `settle_s` (a few dozen reversals at the band's middle: enough for the
    measures' means, and the demo's time stays within twice that of Tables I and II)."""
    lo, hi = float(band_hz[0]), float(band_hz[1])
    f_lo = 2.0 * lo
    inside = (f_lo, max(0.5 * hi, 1.5 * f_lo))
    past = (f_lo, min(10.0 * hi, 0.1 * fs))
    amps = (0.5 * float(design_amplitude), float(design_amplitude))
    return RandomSetup((inside, past), amps, duration_s=float(settle_s) + 3.0 / f_lo, settle_s=float(settle_s))


@dataclass(frozen=True)
class InverseModel:
    """An inverse of a plant model, ready for :class:`phaserkit.closedloop.InverseFeedforward`.

    The model reads ``y = offset + P(u) + linear_gain * u``; `inverse` inverts
    ``P(u) + linear_gain * u`` (:meth:`phaserkit.Preisach.inverse`).
    """

    name: str
    inverse: Any
    offset: float
    knows: str
    parameters: int

    def compensator(self, bias: float, y_bias: float, model_gain: float) -> Any:
        """The compensator driving ``u = inverse(y*)`` in a loop with operating point `bias`."""
        from .closedloop import InverseFeedforward

        return InverseFeedforward(self.inverse, target_offset=y_bias - self.offset, target_scale=model_gain,
                                  input_offset=bias, knows=self.knows)


def _dc_gain(plant: Any) -> float:
    lin = getattr(plant, "linear", None)
    if lin is None:
        return 0.0
    num, den = (np.atleast_1d(np.asarray(c, dtype=float)) for c in lin)
    return float(num[-1] / den[-1]) if den[-1] != 0 else 0.0


def plant_inverse(plant: Any) -> InverseModel:
    """The inverse built from the plant's own operator and the DC gain of its linear part (a
    linear part with a negative DC gain is taken as none: ``P(u) + g u`` would not be monotone)."""
    h = getattr(plant, "hysteresis", None)
    if h is None:
        raise ValueError("plant: has no hysteresis operator to invert")
    g = _dc_gain(plant)
    n, cells = h.grid_size, int(h.n_cells or 0)
    what = f"a {n} x {n} density grid: {cells} cells" if n is not None else f"{cells} relays"
    knows = f"the plant's own Preisach operator ({what}) and its linear part's DC gain ({g:.3g})"
    return InverseModel("plant", h.inverse(linear_gain=max(g, 0.0)), 0.0, knows, cells + 1)


def identification_record(plant: Any, freq_hz: float, amplitude: float, bias: float, periods: int = 6
                          ) -> tuple[np.ndarray, np.ndarray, float]:
    """An open-loop record for the fit: a sine about `bias` at `freq_hz` whose amplitude decays
    linearly from `amplitude` to a quarter of it over `periods` periods (nested loops of many
    sizes), averaged in blocks to at most a few thousand samples. Returns ``(u, y, fs)``."""
    fs = float(plant.fs)
    n = int(round(periods * fs / freq_hz))
    t = np.arange(n) / fs
    env = amplitude * (1.0 - 0.75 * t / t[-1])
    u = bias + env * np.sin(2.0 * np.pi * freq_hz * t)
    p = copy.deepcopy(plant)
    p.reset()
    y = np.asarray(p.process(u), dtype=float)
    d = max(1, math.ceil(n / _FIT_SAMPLES))
    m = n // d * d
    return u[:m].reshape(-1, d).mean(axis=1), y[:m].reshape(-1, d).mean(axis=1), fs / d


def _density_inverse(base: dict[str, Any], scale: Optional[np.ndarray] = None) -> tuple[Any, float]:
    """The fitted base model's inverse: its density as an operator (times `scale` per cell)."""
    from .preisach import Preisach

    n = int(base["n_grid"])
    w = np.asarray(base["density"], dtype=float)
    if scale is not None:
        w = w * scale
    W = np.zeros((n, n))
    W[np.tril_indices(n)] = np.maximum(w, 0.0)
    if float(base["sign"]) < 0:
        raise ValueError("model: the fitted loops run clockwise (sign -1); an inverse of -P is not a Preisach inverse")
    op = Preisach.from_density(W, float(base["u_min"]), float(base["u_max"]))
    # y = offset + rev * (u - u_centre) + P(u): the constant part goes into the offset. A negative
    # reversible gain is taken as zero (fitted_inverse says so), here as in the inverse
    rev = max(float(base["reversible"]), 0.0)
    offset = float(base["offset"]) - rev * float(base["u_centre"])
    return op.inverse(linear_gain=rev), offset


def fitted_inverse(u: np.ndarray, y: np.ndarray, fs: float) -> tuple[InverseModel, Any]:
    """:func:`phaserkit.model.fit` on the record ``(u, y)`` and the inverse of its base model (the
    hysteresis part: density, offset, reversible gain). Returns the model and the fit.

    The fit is of the base model alone (``effects="none"``): an inverse of the Preisach model
    uses nothing else, and a search for further effects would only cost time."""
    from . import model

    fit = model.fit(u, y, fs, effects="none")
    inv, offset = _density_inverse(fit.base)
    cells = len(fit.base["density"])
    n = int(fit.base["n_grid"])
    knows = (f"a model fitted by model.fit to a {u.size / fs:.3g} s identification record "
             f"({n} x {n} grid: {cells} cells, offset, reversible gain)")
    rev = float(fit.base["reversible"])
    if rev < 0:
        knows += (f"; its reversible gain {rev:.3g} is taken as 0 by the inverse (with a negative one "
                  "P(u) + g u need not be monotone)")
    return InverseModel("fitted", inv, offset, knows, cells + 2), fit


def perturbed_inverse(fit: Any, seed: int = 20) -> InverseModel:
    """The fitted model with each density cell scaled by a factor uniform in 1 +- 20 % (seeded)."""
    cells = len(fit.base["density"])
    rng = np.random.default_rng(seed)
    scale = 1.0 + PERTURBATION * rng.uniform(-1.0, 1.0, cells)
    inv, offset = _density_inverse(fit.base, scale)
    knows = f"the fitted model with its {cells} density cells each off by up to +-{100 * PERTURBATION:g} % (aged)"
    return InverseModel("perturbed", inv, offset, knows, cells + 2)


def _plotted(setup: RandomSetup) -> tuple[int, int]:
    """The reference whose error traces the report draws: the band inside the phasers' design
    band, at the largest amplitude (past the band every compensator's error is the plant's
    dynamics, a blur on a plot)."""
    return 0, len(setup.amplitudes) - 1


@dataclass
class RandomTable:
    """Table III on one preset: rows, the runs behind them and what each compensator knew.

    ``rows`` holds one dict per (band, amplitude, condition, model) with keys ``plant``,
    ``reference`` (``"random"``), ``band_hz``, ``amplitude``, ``condition``, ``model`` (None where
    no inverse is used), ``rms_error``, ``peak_error`` and ``M_a`` (the rows ``phaserkit demo
    --json`` adds); ``traces`` the runs by (band index, amplitude index, condition, model).
    """

    setup: RandomSetup
    rows: list[dict[str, Any]] = field(default_factory=list)
    traces: dict[tuple[int, int, str, Optional[str]], Any] = field(default_factory=dict)
    knows: dict[tuple[str, Optional[str]], str] = field(default_factory=dict)
    measures: dict[tuple[int, int, str, Optional[str]], Any] = field(default_factory=dict)


def run_random_table(name: str, plant: Any, setup: RandomSetup, controllers: dict[str, Any],
                     inverses: list[InverseModel], make: Callable[[Any, bool], Any], knows: dict[str, str], *,
                     bias: float, y_bias: float, model_gain: float, workers: int = 1, progress: bool = False,
                     run: Optional[Callable[[list, str], list]] = None) -> RandomTable:
    """Run every condition of Table III on every reference of `setup`.

    Parameters
    ----------
    controllers : dict
        The non-inverse conditions present (``open_loop``, ``feedback``, ``fixed_phaser``,
        ``variable_phaser``) and their :class:`~phaserkit.closedloop.Controller`.
    inverses : list of InverseModel
    make : callable
        ``make(compensator, feedback)``: the controller of an inverse compensator, with the demo's
        loop when `feedback` is true and without it otherwise.
    knows : dict
        What each non-inverse condition had to know (a sentence each).
    run : callable, optional
        ``run(cases, desc)`` running :class:`~phaserkit.closedloop.ReferenceCase` lists (default:
        :func:`~phaserkit.closedloop.run_references` with `workers`).
    """
    from . import closedloop as cl
    from . import excite

    fs = float(plant.fs)
    table = RandomTable(setup)
    plotted = _plotted(setup)  # the report's error traces
    settle = int(round(setup.settle_s * fs))
    keys: list[tuple[int, int, str, Optional[str]]] = []
    cases: list[Any] = []
    for bi, band in enumerate(setup.bands_hz):
        for ai, amp in enumerate(setup.amplitudes):
            ref = excite.band_limited_random(setup.duration_s, fs, band, amp, seed=setup.seed + 10 * bi + ai)
            r = bias + np.asarray(getattr(ref, "u", ref), dtype=float)
            for cond in CONDITIONS:
                if cond in _INVERSE:
                    for inv in inverses:
                        comp = inv.compensator(bias, y_bias, model_gain)
                        keys.append((bi, ai, cond, inv.name))
                        cases.append(cl.ReferenceCase(plant, make(comp, cond == "inverse_feedback"), r, settle, band_hz=band,
                                                      keep_traces=(bi, ai) == plotted and inv.name != "perturbed"))
                        loop = ", with the loop (K and its filter)" if cond == "inverse_feedback" else ""
                        table.knows[(cond, inv.name)] = f"{inv.parameters} parameters: {inv.knows}{loop}"
                elif cond in controllers:
                    keys.append((bi, ai, cond, None))
                    cases.append(cl.ReferenceCase(plant, controllers[cond], r, settle, band_hz=band,
                                                  keep_traces=(bi, ai) == plotted))
                    table.knows[(cond, None)] = knows.get(cond, "")
    if run is None:
        got = cl.run_references(cases, workers=workers, progress=progress, desc=f"{name}: random references")
    else:
        got = run(cases, f"{name}: random references")
    for key, (tr, m) in zip(keys, got):
        bi, ai, cond, model = key
        if tr is not None:
            table.traces[key] = tr
        table.measures[key] = m
        table.rows.append({
            "plant": name, "reference": "random", "band_hz": [float(v) for v in setup.bands_hz[bi]],
            "amplitude": float(setup.amplitudes[ai]), "condition": cond, "model": model,
            "rms_error": float(m.rms_error), "peak_error": float(m.peak_error), "M_a": float(m.M_a_mean),
        })
    return table


_TITLE = {"open_loop": "open loop", "feedback": "feedback only", "fixed_phaser": "fixed phaser + loop",
          "variable_phaser": "variable phaser + loop", "inverse_feedforward": "inverse feedforward",
          "inverse_feedback": "inverse feedforward + loop"}


def format_random_table(name: str, table: RandomTable) -> str:
    """Table III as the demo prints it: per reference, RMS and peak error and M_a of each
    compensator, then what each had to know."""
    lines = [f"Table III ({name}): band-limited random references, tracking error after the best static gain and "
             "offset, M_a on the loops the reference's reversals cut"]
    head = f"{'band Hz':>14} {'A':>6}  {'compensator':<28} {'model':<10} {'RMS err':>10} {'peak err':>10} {'M_a':>10}"
    lines += [head, "-" * len(head)]
    for row in table.rows:
        band = f"{row['band_hz'][0]:g}-{row['band_hz'][1]:g}"
        lines.append(f"{band:>14} {row['amplitude']:>6g}  {_TITLE[row['condition']]:<28} {row['model'] or '-':<10} "
                     f"{row['rms_error']:>10.4g} {row['peak_error']:>10.4g} {row['M_a']:>10.4g}")
    lines.append("what each compensator had to know:")
    for (cond, model), text in table.knows.items():
        lines.append(f"  {_TITLE[cond]}{' (' + model + ')' if model else ''}: {text}")
    return "\n".join(lines)


def _label(cond: str, model: Optional[str]) -> str:
    return _TITLE[cond] + (f" ({model})" if model else "")


def report_section(name: str, table: RandomTable, out: Any, u_unit: Optional[str] = None,
                   y_unit: Optional[str] = None) -> Any:
    """The demo report's section for Table III: the tracking error of every compensator on the
    widest, largest reference against time, a bar chart of the RMS errors on every reference,
    and the table (figures written into the folder `out`)."""
    from . import report

    st = table.setup
    bi, ai = _plotted(st)
    band = st.bands_hz[bi]
    fig, axes = report.new_figure(1, 1, (8.0, 4.2))
    ax = axes[0][0]
    for (b, a, cond, model), tr in table.traces.items():
        if (b, a) != (bi, ai):
            continue
        m = table.measures[(b, a, cond, model)]
        # the last period of the band's lowest frequency (the whole record is a blur)
        keep = slice(max(int(round(st.settle_s * tr.fs)), len(tr.r) - int(round(tr.fs / band[0]))), None)
        e = tr.y[keep] - (m.gain * tr.r[keep] + m.offset)
        ax.plot(tr.t[keep], e, lw=0.9, label=_label(cond, model))
    ax.set_title(f"{name}: tracking error, random reference {band[0]:g}-{band[1]:g} Hz, A = {st.amplitudes[ai]:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(report.axis_label("error after the best static gain and offset", unit=y_unit))
    ax.legend(fontsize=7, ncol=2)
    traces_png = report.save_png(fig, out / f"{name}_random_error.png").name

    refs = [(b, a) for b in range(len(st.bands_hz)) for a in range(len(st.amplitudes))]
    labels = list(dict.fromkeys(_label(r["condition"], r["model"]) for r in table.rows))
    fig, axes = report.new_figure(1, 1, (8.0, 4.2))
    ax = axes[0][0]
    width = 0.8 / max(len(labels), 1)
    for j, lab in enumerate(labels):
        vals = []
        for b, a in refs:
            hit = [r for r in table.rows if _label(r["condition"], r["model"]) == lab
                   and r["band_hz"] == [float(v) for v in st.bands_hz[b]] and r["amplitude"] == float(st.amplitudes[a])]
            vals.append(hit[0]["rms_error"] if hit else np.nan)
        ax.bar(np.arange(len(refs)) + (j - 0.5 * (len(labels) - 1)) * width, vals, width, label=lab)
    ax.set_xticks(np.arange(len(refs)))
    ax.set_xticklabels([f"{st.bands_hz[b][0]:g}-{st.bands_hz[b][1]:g} Hz\nA = {st.amplitudes[a]:g}" for b, a in refs],
                       fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel(report.axis_label("RMS tracking error", unit=y_unit))
    ax.set_title(f"{name}: Table III, RMS error of each compensator on each random reference")
    ax.legend(fontsize=6, ncol=2)
    bars_png = report.save_png(fig, out / f"{name}_random_bars.png").name

    head = ["band (Hz)", "A", "compensator", "model", "RMS error", "peak error", "M_a"]
    rows = [[f"{r['band_hz'][0]:g}-{r['band_hz'][1]:g}", r["amplitude"], _TITLE[r["condition"]], r["model"] or "-",
             r["rms_error"], r["peak_error"], r["M_a"]] for r in table.rows]
    knows = [[_label(c, m), t] for (c, m), t in table.knows.items()]
    return report.Section(
        title=f"{name}: Table III, random references",
        paragraphs=[
            f"Band-limited random references (random-phase multisines, peak {', '.join(f'{a:g}' for a in st.amplitudes)} "
            f"about the operating point, {st.duration_s:g} s, the first {st.settle_s:g} s left out) through every "
            "compensator: the phasers and the loop as in Tables I and II, and inverse-model feedforward (the inverse "
            "of the plant's own operator, of a fitted model, and of that model aged), alone and with the same loop. "
            "Errors are after the best static gain and offset; M_a is taken on the loops the reference's reversals cut.",
            "Error traces: the band inside the phasers' design band at the largest amplitude, its last period "
            "of the lowest frequency (the aged model's trace left out); bars: RMS error on every reference "
            "(log scale).",
        ],
        tables=[(head, rows), (["compensator", "what it had to know"], knows)],
        images=[traces_png, bars_png],
    )
