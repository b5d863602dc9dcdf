"""The paper's design procedure end to end on the built-in plants (what ``phaserkit demo`` runs).

For each preset (``plants.sma()``, ``plants.piezo()``), with no data from the user:

1. identify: stepped sine sweeps at several amplitudes about the middle of the input range; the
   first harmonic of each steady period gives gain and phase; the quasi-static lag phi(A) is the
   phase at the lowest frequency of the band (paper, design steps 1 and 2);
2. design: a fixed lead phaser of order 4 over the band whose phi is the middle of the lags
   phi(A) at the test amplitudes (the fixed lead with the smallest worst-case phase error over
   them; for the SMA, one amplitude, simply its lag), and for the piezo plant a variable phaser
   scheduled on the whole phi(A) curve (step 3);
3. choose the loop gain (step 4): the largest gain of a ladder for which the fixed-phaser loop
   shows no oscillation at the top of the band (M_l stays within 20 % of the open loop's), then
   halved (a 6 dB gain margin found by simulation, since the plant is nonlinear);
   for the piezo plant, calibrate both phasers' phi on closed-loop M_a at the conditions
   (:func:`calibrate`): the fixed lead minimising P_C, the variable phaser's lead per amplitude
   minimising M_a there among all simulated leads, the fixed one included, so that the variable
   phaser contains the fixed design and is never worse where it was calibrated;
4. evaluate open loop, fixed phaser and variable phaser at the paper's conditions and print the
   measures in the form of the paper's Tables I and II, with the paper's values beside them.

The loop structure is :mod:`phaserkit.closedloop`'s feedback with ``placement="outside"`` (the
phaser shapes the reference, the loop gain closes around the plant; docs/demo.md says why).

From Python, :func:`run` gives the same numbers as ``phaserkit demo --json``::

    >>> from phaserkit import procedure
    >>> res = procedure.run("sma", workers=2)   # doctest: +SKIP
    >>> print(res.tables[0])                    # doctest: +SKIP
    >>> res.to_dict()["tables"][0]["M_a"]       # doctest: +SKIP

``res.tables[0]`` is Table I as the demo prints it, ``res.to_dict()`` the content of its JSON.

:func:`write_report` writes the demo's HTML report (PNG figures, needs matplotlib).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from .closedloop import OSCILLATION_RATIO

__all__ = [
    "CONDITIONS",
    "PAPER_PIEZO",
    "PAPER_SMA",
    "PLANTS",
    "Calibration",
    "PlantResult",
    "ProcedureResult",
    "Setup",
    "calibrate",
    "format_table",
    "ladder_plot",
    "ladder_status",
    "ladder_table",
    "paper_setup",
    "paper_table",
    "run",
    "run_plant",
    "write_report",
]

# The paper's Tables I and II: (M_l, M_a) per condition. Piezo amplitudes are peak-to-peak.
PAPER_SMA: dict[float, dict[str, tuple[float, float]]] = {
    0.01: {"open_loop": (1.5920, 0.1818), "fixed_phaser": (1.1250, 0.0076)},
    0.05: {"open_loop": (1.5017, 0.1623), "fixed_phaser": (1.0657, 0.0163)},
    0.1: {"open_loop": (1.4227, 0.1613), "fixed_phaser": (1.0567, 0.0234)},
}
PAPER_PIEZO: dict[tuple[float, float], dict[str, tuple[float, float]]] = {
    (0.05, 6.5): {"open_loop": (33.0584, 0.6506), "fixed_phaser": (29.1440, 0.2874),
                  "variable_phaser": (29.1565, 0.2613)},
    (0.1, 4.5): {"open_loop": (22.4026, 0.3233), "fixed_phaser": (20.1199, 0.0127),
                 "variable_phaser": (20.1148, 0.0141)},
    (0.5, 3.0): {"open_loop": (14.5696, 0.2554), "fixed_phaser": (13.4192, 0.1426),
                 "variable_phaser": (13.4113, 0.0814)},
    (1.0, 1.0): {"open_loop": (4.7247, 0.5767), "fixed_phaser": (4.4669, 0.0662),
                 "variable_phaser": (4.4709, 0.0263)},
}
#: the controllers compared, in the order of the tables (the SMA has no variable phaser)
CONDITIONS = ("open_loop", "fixed_phaser", "variable_phaser")
#: the presets the procedure runs on (``plants.sma()``, ``plants.piezo()``)
PLANTS = ("sma", "piezo")
_LABEL = {"open_loop": "open loop", "fixed_phaser": "fixed phaser", "variable_phaser": "variable phaser"}
_GAIN_LADDER = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)  # loop gain times the plant's gain
# a loop longer than this times the open loop's is oscillating (one definition, in closedloop)
_CHATTER = OSCILLATION_RATIO


@dataclass(frozen=True)
class Setup:
    """What the procedure does on one plant (see docs/demo.md for the choices).

    Attributes
    ----------
    name : str
        The preset's name (``"sma"``, ``"piezo"``).
    band_hz : tuple of float
        The phasers' band (low, high), Hz.
    conditions : tuple
        The paper's test conditions: (frequency Hz, amplitude in input units, key of the paper's
        table: a frequency for Table I, (frequency, peak-to-peak amplitude) for Table II).
    ident_amplitudes, ident_freqs_hz : tuple of float
        The identification's stepped sines.
    design_amplitude : float
        Where the target line and the Bode plots are taken.
    variable : bool
        Whether a variable phaser is designed too.
    calibrate : bool
        Whether both phasers' phi are calibrated on closed-loop M_a (see :func:`calibrate`).
    integral_hz, rolloff_hz : float or None
        The loop filter's corners (:func:`phaserkit.closedloop.pi_filter`).
    settle_s : float
        Time the phasers' slowest poles need to settle: sets the periods of every run.
    amplitude_note : str
        How the amplitudes relate to the paper's (for the tables' footer).
    """

    name: str
    band_hz: tuple[float, float]
    # (frequency Hz, amplitude in input units, paper key)
    conditions: tuple[tuple[float, float, Any], ...]
    ident_amplitudes: tuple[float, ...]
    ident_freqs_hz: tuple[float, ...]
    design_amplitude: float
    variable: bool
    # calibrate the phasers' phi on closed-loop M_a at the conditions (see _calibrate)
    calibrate: bool
    integral_hz: Optional[float]
    rolloff_hz: Optional[float]
    settle_s: float
    amplitude_note: str


def paper_setup(name: str, plant: Any) -> Setup:
    """The procedure's choices for one preset: band, the paper's conditions, identification grid.

    Parameters
    ----------
    name : str
        ``"sma"`` (Table I) or anything else for the piezo plant's choices (Table II).
    plant : Plant
        The preset (``plants.sma()``, ``plants.piezo()``): its input range and nominal amplitude
        set the amplitudes.

    Returns
    -------
    Setup
    """
    lo, hi = plant.input_range
    half = 0.5 * (hi - lo)
    nominal = float(getattr(plant, "nominal_amplitude", 0.8 * half))
    if name == "sma":
        band = (0.01, 0.1)
        conds: tuple[tuple[float, float, Any], ...] = tuple((f, nominal, f) for f in (0.01, 0.05, 0.1))
        amps = tuple(float(a) for a in np.round(nominal * np.array([0.625, 0.75, 0.875, 1.0, 1.125]), 6)
                     if a <= 0.98 * half)
        return Setup(
            name, band, conds, amps, (0.01, 0.0316, 0.1), nominal, False, False,
            integral_hz=0.3, rolloff_hz=0.5, settle_s=10.0 / (2 * np.pi * band[0]),
            amplitude_note=(f"the paper gives no SMA amplitude; the preset's nominal amplitude {nominal:g} "
                            f"(of {half:g}) is used at every frequency"),
        )
    band = (0.05, 5.0)
    # Table II's amplitudes are peak-to-peak volts and the preset's input is in volts: halve them
    conds = tuple((f, app / 2.0, (f, app)) for (f, app) in PAPER_PIEZO)
    top = max(c[1] for c in conds)
    amps = tuple(sorted({0.25, 0.5, 1.0, 1.5, 2.25, top, min(nominal, 0.98 * half)}))
    return Setup(
        name, band, conds, amps, (0.05, 0.5, 5.0), nominal, True, True,
        integral_hz=None, rolloff_hz=2.0, settle_s=10.0 / (2 * np.pi * band[0]),
        amplitude_note=("Table II's amplitudes are peak-to-peak volts; the preset's input is in volts, "
                        "so the demo uses half of each (6.5 -> 3.25, 4.5 -> 2.25, 3 -> 1.5, 1 -> 0.5 V)"),
    )


def _periods(freq_hz: float, settle_s: float) -> int:
    # enough periods for the phasers' slowest poles (about 1/(2 pi f_low)) to settle, at least 3
    return int(max(3, np.ceil(settle_s * freq_hz) + 1))


@dataclass
class PlantResult:
    """Everything the procedure learned on one plant (for the tables, the JSON and the report).

    ``rows`` holds one dict per condition and controller, with keys ``plant``, ``freq_hz``,
    ``amplitude``, ``condition``, ``M_l`` and ``M_a`` (the rows of ``phaserkit demo --json``);
    ``traces`` the closed-loop runs behind them, by (condition index, controller).
    """

    setup: Setup
    fs: float
    bias: float
    ident_gain: np.ndarray  # (amplitudes, freqs)
    ident_phase_deg: np.ndarray  # (amplitudes, freqs), of y relative to u (lag negative)
    lag_deg: np.ndarray  # quasi-static lag per amplitude (positive)
    fixed_phi_deg: float
    fixed: Any
    variable: Any
    model_gain: float
    y_bias: float
    gain: float
    ladder: list[tuple[float, float, float]]  # (K, M_l, M_a_mean) at the check condition
    rows: list[dict[str, Any]] = field(default_factory=list)
    traces: dict[tuple[int, str], Any] = field(default_factory=dict)
    bode_f: Optional[np.ndarray] = None  # frequencies of the Bode plots
    bode_after: Optional[np.ndarray] = None  # fixed phaser in the loop, r to y
    bode_before: Optional[np.ndarray] = None  # open loop, u to y
    seconds: float = 0.0
    calibration: Optional["Calibration"] = None
    ladder_open_M_l: Optional[float] = None  # the open loop's M_l at the ladder's check condition
    random: Optional[Any] = None  # Table III (rivals.RandomTable): random references, inverse feedforward


_Log = Optional[Callable[[str], None]]  # a callback for messages; None: no messages


def _quiet(msg: str) -> None:
    pass


def _run(cases: list, workers: int, progress: bool, desc: str, note: Callable[[str], None],
         runner: Optional[Callable[..., list]] = None) -> list:
    """`runner` (default closedloop.run_cases) on `cases`, its RuntimeWarnings passed to `note`."""
    import warnings

    from . import closedloop as cl

    # a plant that cannot be pickled runs in this process: a note for the caller, not a warning
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        out = (runner or cl.run_cases)(cases, workers=workers, progress=progress, desc=desc)
    for w in caught:
        note(str(w.message))
    return out


def _first_harmonic(tr: Any, fs: float, f: float) -> complex:
    from . import identify

    r, y = tr.loop_ry()
    # the simulated sine has a whole number of samples per period: use its exact frequency
    fh = identify.first_harmonic(r[:-1], y[:-1], fs, fs / round(fs / f))
    return complex(fh.gain * np.exp(1j * fh.phase))


@dataclass(frozen=True)
class Calibration:
    """Closed-loop M_a of fixed leads at the conditions, and the phi each phaser takes from it.

    ``M_a[i, j]`` is the mean M_a at condition ``j`` with a fixed lead of ``phi_deg[i]`` (NaN
    where not simulated); ``open_M_a[j]`` the open loop's there. ``fixed_phi_deg`` is the fixed
    lead chosen, ``variable_phi_deg`` the variable phaser's lead per amplitude of the conditions,
    ``runs`` the number of closed-loop simulations.
    """

    phi_deg: np.ndarray
    M_a: np.ndarray
    open_M_a: np.ndarray
    fixed_phi_deg: float
    variable_phi_deg: dict[float, float]
    runs: int
    # the runs themselves, (lead, condition) -> Traces, and the open loop's per condition; the
    # evaluation reuses the fixed lead's (the same simulation) rather than running it again
    traces: dict = field(default_factory=dict, repr=False, compare=False)
    open_traces: tuple = field(default=(), repr=False, compare=False)


_CAL_POINTS = 5  # leads of the first calibration grid (plus the first-harmonic design's)
_CAL_STEPS = 2  # refinements on the spline model of M_a(phi)


def calibrate(plant: Any, st: Setup, make_ctl: Callable[[Any], Any], fs: float, phi0: float,
              lag_at: np.ndarray, workers: int = 2, progress: bool = False, *,
              note: _Log = None) -> Calibration:
    """Choose the fixed lead and the variable phaser's phi per amplitude on closed-loop M_a.

    The first-harmonic lag is where a linear plant's phase would be undone, but M_a of the closed
    loop is smallest elsewhere (by about 10 %, and by an amount that moves with frequency: the
    loop gain and its roll-off act on the loop's shape). So both phasers are tuned on the plant
    model, in the loop they will run in, on the measure they are judged by:

    - fixed: the lead minimising P_C of eq. (22) over the conditions, the worst M_a relative to
      the open loop's (a grid of leads over the lags' range, then the midpoints beside the best);
    - variable: at each amplitude of the conditions, the lead with the smallest M_a there (worst
      over the conditions at that amplitude) among every lead simulated, including the fixed one,
      after one parabolic step on that amplitude's own curve. The variable phaser therefore
      contains the fixed design as a special case and is at least as good wherever it was
      calibrated.

    Parameters
    ----------
    plant : Plant
        The plant model the loops run on.
    st : Setup
        Its conditions, band and settling time (:func:`paper_setup`).
    make_ctl : callable
        ``make_ctl(stream)``: the closed-loop controller around a phaser's stream (``None``: no
        phaser; its ``bias`` is the open loop's).
    fs : float
        Sample rate, Hz.
    phi0 : float
        The first-harmonic design's lead, degrees (simulated with the first grid).
    lag_at : ndarray
        The first-harmonic lag at each condition, degrees: sets the grid of leads.
    workers : int
        Worker processes for the simulations.
    progress : bool
        Progress bars.
    note : callable, optional
        Called with each note of the simulations (a plant run in this process); None drops them.

    Returns
    -------
    Calibration
    """
    note = note or _quiet
    from . import closedloop as cl
    from . import design

    conds = st.conditions
    nc = len(conds)
    open_runs = _run([cl.Case(plant, cl.Controller(bias=make_ctl(None).bias), a, f, periods=_periods(f, st.settle_s))
                      for f, a, _ in conds], workers, False, "", note)
    base = np.array([max(tr.measures.M_a_mean, 1e-300) for tr in open_runs])
    lo_, hi_ = float(lag_at.min()), float(lag_at.max())
    span = max(hi_ - lo_, 0.1 * max(abs(hi_), 1e-3))
    grid = np.linspace(lo_ - 0.4 * span, hi_ + 0.2 * span, _CAL_POINTS)
    table: dict[float, np.ndarray] = {}
    kept: dict[tuple[float, int], Any] = {}
    runs = 0

    def simulate(pairs: list[tuple[float, int]], desc: str) -> None:
        nonlocal runs
        pairs = [(p, j) for p, j in pairs if not np.isfinite(table.get(p, np.full(nc, np.nan))[j])]
        streams = {p: design.lead_phaser(p, st.band_hz, order=4).stream(fs) for p in {p for p, _ in pairs}}
        cases = [cl.Case(plant, make_ctl(streams[p]), conds[j][1], conds[j][0],
                         periods=_periods(conds[j][0], st.settle_s)) for p, j in pairs]
        for (p, j), tr in zip(pairs, _run(cases, workers, progress, desc, note)):
            table.setdefault(p, np.full(nc, np.nan))[j] = tr.measures.M_a_mean
            kept[(p, j)] = tr
        runs += len(pairs)

    def clean(p: float) -> float:
        return float(np.round(np.clip(p, -89.0, 89.0), 6))

    groups: dict[float, list[int]] = {}  # conditions by amplitude (what the variable phaser sees)
    for j, (_, a, _) in enumerate(conds):
        groups.setdefault(float(a), []).append(j)

    def worst(p: float, js: Any) -> float:
        v = table.get(p)
        return float(np.max(v[js] / base[js])) if v is not None and np.all(np.isfinite(v[js])) else np.inf

    everywhere = list(range(nc))
    simulate([(p, j) for p in sorted({clean(p) for p in np.r_[grid, phi0]}) for j in everywhere],
             f"{st.name}: calibrate")
    # refine on a smooth model of each condition's curve M_a(phi) / open M_a (a cubic spline
    # through the leads simulated so far): its minimax lead for the fixed phaser, its minimum
    # per amplitude for the variable one; simulate those, twice
    from scipy.interpolate import CubicSpline  # type: ignore[import-untyped]

    for _ in range(_CAL_STEPS):
        ps_all = np.array(sorted(table))
        fine = np.linspace(ps_all[0], ps_all[-1], 1201)
        model = np.empty((nc, fine.size))
        for j in everywhere:
            ps = np.array([p for p in ps_all if np.isfinite(table[p][j])])
            model[j] = CubicSpline(ps, [table[p][j] / base[j] for p in ps])(fine)
        pairs = []
        known = np.array(sorted(table))
        step = float(grid[1] - grid[0]) if grid.size > 1 else 0.1
        for js in [everywhere] + list(groups.values()):
            best = int(np.argmin(model[js].max(axis=0)))
            # at an end of the simulated range the optimum may lie beyond it: step outwards
            p = clean(fine[best] - step if best == 0 else fine[best] + step if best == fine.size - 1 else fine[best])
            if np.min(np.abs(known - p)) > 1e-3:  # not converged yet
                pairs += [(p, j) for j in js]
        if not pairs:
            break
        simulate(list(dict.fromkeys(pairs)), f"{st.name}: calibrate")
    fixed_phi = min(table, key=lambda p: worst(p, everywhere))
    variable = {}
    for a, js in groups.items():
        # ties go to the fixed lead: then the variable phaser does what the fixed one does
        variable[a] = min(table, key=lambda p: (worst(p, js), p != fixed_phi))
    phis = np.array(sorted(table))
    traces = {key: tr for key, tr in kept.items() if key[0] == fixed_phi or key[0] == variable.get(conds[key[1]][1])}
    return Calibration(phis, np.array([table[p] for p in phis]), base, float(fixed_phi), variable, runs,
                       traces, tuple(open_runs))


def run_plant(name: str, *, workers: int = 2, progress: bool = False, log: _Log = None,
              note: _Log = None) -> PlantResult:
    """The whole procedure on one preset; returns the tables' rows and what the report needs.

    Parameters
    ----------
    name : str
        ``"sma"`` or ``"piezo"`` (see :data:`PLANTS`).
    workers : int
        Worker processes for the simulations (the numbers do not depend on it).
    progress : bool
        Progress bars (tqdm) on stderr.
    log : callable, optional
        Called with a line per step (what ``phaserkit demo`` prints on stderr); None: silent.
    note : callable, optional
        Called with each note of the simulations (a plant run in this process); None drops them.

    Returns
    -------
    PlantResult
    """
    from . import closedloop as cl
    from . import design, plants

    log = log or _quiet
    note = note or _quiet
    t0 = time.perf_counter()
    plant = getattr(plants, name)()
    fs = float(plant.fs)
    lo, hi = plant.input_range
    bias = 0.5 * (lo + hi)
    st = paper_setup(name, plant)
    amps = np.array(st.ident_amplitudes)
    freqs = np.array(st.ident_freqs_hz)

    # 1. identification: stepped sines, first harmonic of the last period
    log(f"[{name}] identify: {amps.size} amplitudes x {freqs.size} frequencies, fs = {fs:g} Hz")
    open_ctl = cl.Controller(bias=bias)
    cases = [cl.Case(plant, open_ctl, float(a), float(f), periods=_periods(f, st.settle_s)) for a in amps for f in freqs]
    got = _run(cases, workers, progress, f"{name}: identify", note)
    resp = np.array([_first_harmonic(tr, fs, c.freq_hz) for tr, c in zip(got, cases)]).reshape(amps.size, freqs.size)
    gain_fh = np.abs(resp)
    phase_deg = np.degrees(np.angle(resp))
    lag = -phase_deg[:, 0]  # quasi-static: the lowest frequency of the band
    # the hysteresis-free target line through the tips of the loop at the design amplitude
    j = int(np.argmin(np.abs(amps - st.design_amplitude)))
    y_bias, model_gain = cl.target_line(got[j * freqs.size])
    for a, row in zip(amps, phase_deg):
        log(f"[{name}]   A = {a:<6g} phase " + "  ".join(f"{f:g} Hz: {p:7.2f} deg" for f, p in zip(freqs, row)))

    # 2. design
    # the fixed phaser serves every test amplitude: the lead with the smallest worst-case error
    # over them is the middle of their lags (one amplitude for the SMA: its lag)
    lag_at = np.interp([c[1] for c in st.conditions], amps, lag)
    fixed_phi = float(0.5 * (lag_at.min() + lag_at.max()))
    fixed = design.lead_phaser(float(np.clip(fixed_phi, -89.0, 89.0)), st.band_hz, order=4)
    rep = fixed.report()
    log(f"[{name}] fixed phaser: phi = {fixed_phi:.2f} deg over {st.band_hz[0]:g}-{st.band_hz[1]:g} Hz, "
        f"max phase error {rep.max_phase_error_deg:.3g} deg, gain range {rep.gain_range_db:.2f} dB")
    fixed_s = fixed.stream(fs)

    def controller(phaser: Any, k: float) -> Any:
        lf = cl.pi_filter(fs, st.integral_hz, st.rolloff_hz) if k > 0 else None
        return cl.Controller(phaser=phaser, gain=k, bias=bias, y_bias=y_bias, model_gain=model_gain,
                             u_limits=(lo, hi), loop_filter=lf, placement="outside")

    # 3. loop gain: largest non-oscillating gain of the ladder at the top of the band, halved
    f_chk = min(st.band_hz[1], max(c[0] for c in st.conditions) * 10.0, fs / 20.0)
    a_chk = max(c[1] for c in st.conditions)
    ref_open = _run([cl.Case(plant, open_ctl, a_chk, f_chk, periods=_periods(f_chk, st.settle_s))], 1, False, "", note)[0]
    ladder_cases = [cl.Case(plant, controller(fixed_s, kg / model_gain), a_chk, f_chk,
                            periods=_periods(f_chk, st.settle_s)) for kg in _GAIN_LADDER]
    ladder: list[tuple[float, float, float]] = []
    k_ok = 0.0
    for kg, c in zip(_GAIN_LADDER, ladder_cases):
        try:
            tr = _run([c], 1, False, "", note)[0]
        except ValueError:  # diverged
            ladder.append((kg / model_gain, float("inf"), float("inf")))
            break
        ladder.append((kg / model_gain, tr.measures.M_l, tr.measures.M_a_mean))
        if tr.measures.M_l > _CHATTER * ref_open.measures.M_l:
            break
        k_ok = kg / model_gain
    k = 0.5 * k_ok if k_ok > 0 else 0.5 * _GAIN_LADDER[0] / model_gain
    log(f"[{name}] loop gain K = {k:.3g} (K * plant gain = {k * model_gain:.3g}; largest steady gain at "
        f"{f_chk:g} Hz, A = {a_chk:g}: {k_ok:.3g}, halved)")

    # 3b. calibration (plants with a variable phaser): both phasers' phi on closed-loop M_a
    table_phi = np.clip(lag, -89.0, 89.0)
    calibration: Optional[Calibration] = None
    if st.calibrate:
        calibration = calibrate(plant, st, lambda ph: controller(ph, k), fs, fixed_phi, lag_at, workers,
                                progress, note=note)
        fixed_phi = calibration.fixed_phi_deg
        fixed = design.lead_phaser(float(np.clip(fixed_phi, -89.0, 89.0)), st.band_hz, order=4)
        fixed_s = fixed.stream(fs)
        # the variable table: the calibrated phi at the conditions' amplitudes, and elsewhere the
        # first-harmonic lag shifted by the calibration's correction (interpolated in amplitude)
        ca = np.array(sorted(calibration.variable_phi_deg))
        delta = np.array([calibration.variable_phi_deg[a] for a in ca]) - np.interp(ca, amps, lag)
        table_phi = np.clip(lag + np.interp(amps, ca, delta), -89.0, 89.0)
        for a in ca:
            table_phi[int(np.argmin(np.abs(amps - a)))] = calibration.variable_phi_deg[a]
        log(f"[{name}] calibrated on closed-loop M_a ({calibration.runs} runs): fixed phi = {fixed_phi:.3f} deg; "
            "variable phi " + ", ".join(f"A = {a:g}: {calibration.variable_phi_deg[a]:.3f}" for a in ca))
    variable = None
    var_s = None
    if st.variable:
        variable = design.variable_phaser(amps, table_phi, st.band_hz, order=4)
        var_s = variable.stream(fs)
        log(f"[{name}] variable phaser: phi from {table_phi.min():.2f} to {table_phi.max():.2f} deg over A = "
            f"{amps[0]:g}..{amps[-1]:g}")

    # 4. evaluation at the paper's conditions (plus the closed-loop Bode at the design amplitude)
    ctls = {"open_loop": open_ctl, "fixed_phaser": controller(fixed_s, k)}
    if var_s is not None:
        ctls["variable_phaser"] = controller(var_s, k)
    keys: list[tuple[int, str]] = []
    cases = []
    reused: dict[tuple[int, str], Any] = {}
    for i, (f, a, _) in enumerate(st.conditions):
        for cond, ctl in ctls.items():
            # the calibration already ran the open loop and the chosen fixed lead here
            if calibration is not None and cond == "open_loop":
                reused[(i, cond)] = calibration.open_traces[i]
            elif calibration is not None and cond == "fixed_phaser" and (fixed_phi, i) in calibration.traces:
                reused[(i, cond)] = calibration.traces[(fixed_phi, i)]
            else:
                keys.append((i, cond))
                cases.append(cl.Case(plant, ctl, a, f, periods=_periods(f, st.settle_s)))
    # Bode before and after, from the band's bottom to a decade above it (Fig. 14 against Fig. 16)
    bode_f = np.geomspace(st.band_hz[0], min(10.0 * st.band_hz[1], fs / 20.0), 7)
    bode_cases = [cl.Case(plant, c, float(amps[j]), float(f), periods=_periods(f, st.settle_s))
                  for c in (open_ctl, ctls["fixed_phaser"]) for f in bode_f]
    log(f"[{name}] evaluate: {len(st.conditions)} conditions x {len(ctls)} controllers"
        + (f" ({len(reused)} runs reused from the calibration)" if reused else ""))
    got = _run(cases + bode_cases, workers, progress, f"{name}: evaluate", note)
    res = PlantResult(st, fs, bias, gain_fh, phase_deg, lag, fixed_phi, fixed, variable, model_gain, y_bias, k,
                      ladder, calibration=calibration, ladder_open_M_l=float(ref_open.measures.M_l))
    done = dict(zip(keys, got[: len(cases)]))
    done.update(reused)
    for i, (f, a, _) in enumerate(st.conditions):
        for cond in ctls:
            tr = done[(i, cond)]
            res.traces[(i, cond)] = tr
            res.rows.append({"plant": name, "freq_hz": float(f), "amplitude": float(a), "condition": cond,
                             "M_l": float(tr.measures.M_l), "M_a": float(tr.measures.M_a_mean)})
    bode = [_first_harmonic(tr, fs, c.freq_hz) for tr, c in zip(got[len(cases):], bode_cases)]
    res.bode_f = bode_f
    res.bode_before = np.array(bode[: bode_f.size])
    res.bode_after = np.array(bode[bode_f.size :])
    # 5. Table III: band-limited random references, the phasers against inverse feedforward
    t3 = dict(ctls)
    if "variable_phaser" not in t3:
        # Tables I/II compare no variable phaser here (the paper's SMA table has none); Table III
        # puts every compensator side by side, so one is designed from phi(A) as identified
        t3["variable_phaser"] = controller(design.variable_phaser(amps, table_phi, st.band_hz, order=4).stream(fs), k)
    res.random = _random_table(name, plant, st, res, t3, controller, workers, progress, log, note,
                               float(freqs[0]), float(amps.max()))
    res.seconds = time.perf_counter() - t0
    return res


def _random_table(name: str, plant: Any, st: Setup, res: PlantResult, ctls: dict[str, Any],
                  controller: Callable[[Any, float], Any], workers: int, progress: bool, log: _Log,
                  note: Callable[[str], None], f_id: float, a_id: float) -> Any:
    """Table III on one preset (see :mod:`phaserkit.rivals`): the inverses from the plant, from a
    fit on an identification record and from that fit aged, then every condition on every
    random reference."""
    from . import closedloop as cl
    from . import rivals

    log = log or _quiet
    fs, bias, k = res.fs, res.bias, res.gain
    lo, hi = plant.input_range
    rs = rivals.random_setup(st.band_hz, st.design_amplitude, st.settle_s, fs)
    u_id, y_id, fs_id = rivals.identification_record(plant, f_id, a_id, bias)
    fitted, fit = rivals.fitted_inverse(u_id, y_id, fs_id)
    inverses = [rivals.plant_inverse(plant), fitted, rivals.perturbed_inverse(fit)]
    log(f"[{name}] random references: {len(rs.bands_hz)} bands x {len(rs.amplitudes)} amplitudes, "
        f"{rs.duration_s:g} s each; inverse models: plant, fitted ({fit.base['n_grid']} x {fit.base['n_grid']} "
        f"grid on a {u_id.size / fs_id:g} s record), perturbed")
    present = {"open_loop": ctls["open_loop"], "feedback": controller(None, k), "fixed_phaser": ctls["fixed_phaser"],
               "variable_phaser": ctls["variable_phaser"]}
    loop = f"loop gain K = {k:.3g} and the loop filter's corners"
    knows = {
        "open_loop": "nothing",
        "feedback": loop,
        "fixed_phaser": f"1 identified parameter, the lead phi = {res.fixed_phi_deg:.3g} deg, and the {loop}",
        "variable_phaser": (f"{len(st.ident_amplitudes)} identified parameters, phi(A) at {len(st.ident_amplitudes)} "
                            f"amplitudes, and the {loop}"),
    }

    def make(comp: Any, with_loop: bool) -> Any:
        if with_loop:
            return controller(comp, k)
        return cl.Controller(phaser=comp, bias=bias, y_bias=res.y_bias, model_gain=res.model_gain,
                             u_limits=(lo, hi), placement="outside")

    def run(cases: list, desc: str) -> list:
        return _run(cases, workers, progress, desc, note, cl.run_references)

    return rivals.run_random_table(name, plant, rs, present, inverses, make, knows, bias=bias, y_bias=res.y_bias,
                                   model_gain=res.model_gain, run=run)


@dataclass(frozen=True)
class ProcedureResult:
    """The procedure on one or both presets: what ``phaserkit demo`` prints and writes.

    Attributes
    ----------
    plants : list of PlantResult
        One per preset, in the order run.
    tables : list of str
        The measures in the layout of the paper's Table I (SMA) or II (piezo), one per preset
        (:func:`format_table`), as the demo prints them.
    seconds : float
        Wall time of the whole run.
    """

    plants: list[PlantResult]
    tables: list[str]
    seconds: float
    random_tables: tuple[str, ...] = ()

    @property
    def rows(self) -> list[dict[str, Any]]:
        """The measures, one dict per condition and controller, all presets in order: each
        preset's sine rows (Tables I and II), then its random-reference rows (Table III)."""
        return [row for r in self.plants for row in r.rows + (r.random.rows if r.random is not None else [])]

    def to_dict(self) -> dict[str, Any]:
        """The content of ``phaserkit demo --json``: ``{"tables": rows}``."""
        return {"tables": self.rows}


def run(plant: Union[str, Sequence[str]] = "both", *, workers: int = 2, progress: bool = False,
        log: _Log = None, note: _Log = None) -> ProcedureResult:
    """The paper's procedure on the presets: identify, design, choose the gain, evaluate.

    The same numbers as ``phaserkit demo --plant <plant> --json``.

    Parameters
    ----------
    plant : str or sequence of str
        ``"sma"``, ``"piezo"``, ``"both"`` (the two, SMA first) or a sequence of those names.
    workers : int
        Worker processes for the simulations, at least 1 (the numbers do not depend on it).
    progress : bool
        Progress bars (tqdm) on stderr.
    log : callable, optional
        Called with a line per step; None: silent.
    note : callable, optional
        Called with each note of the simulations; None drops them.

    Returns
    -------
    ProcedureResult

    Raises
    ------
    ValueError
        An unknown plant name, or fewer than one worker.
    """
    names = PLANTS if plant == "both" else (plant,) if isinstance(plant, str) else tuple(plant)
    for n in names:
        if n not in PLANTS:
            raise ValueError(f"plant: must be one of 'sma', 'piezo', 'both', got {n!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    t0 = time.perf_counter()
    from .rivals import format_random_table

    results = [run_plant(n, workers=workers, progress=progress, log=log, note=note) for n in names]
    random = tuple(format_random_table(r.setup.name, r.random) for r in results if r.random is not None)
    return ProcedureResult(results, [format_table(r) for r in results], time.perf_counter() - t0, random)


def _paper(name: str, key: Any, cond: str) -> tuple[Optional[float], Optional[float]]:
    table: dict = PAPER_SMA if name == "sma" else PAPER_PIEZO
    return table.get(key, {}).get(cond, (None, None))


@dataclass(frozen=True)
class _Entry:
    """One condition of one line of Table I/II: our measures beside the paper's."""

    first: bool  # the first condition at this frequency and amplitude
    freq_hz: float
    amplitude: float
    key: Any  # the paper's table key (a frequency, or (frequency, peak-to-peak amplitude))
    condition: str
    row: dict
    paper: tuple  # the paper's (M_l, M_a), None where it gives none
    down: str  # M_a reduction against the open loop ("" for the open loop)
    paper_down: str


def _paper_entries(res: PlantResult) -> list[_Entry]:
    """The table's entries in order, for the text table and the HTML one alike."""
    st = res.setup
    by_cond = {(r["freq_hz"], r["amplitude"], r["condition"]): r for r in res.rows}
    out: list[_Entry] = []
    for f, a, key in st.conditions:
        base = by_cond[(f, a, "open_loop")]["M_a"]
        p_base = _paper(st.name, key, "open_loop")[1]
        for j, cond in enumerate(CONDITIONS):
            row = by_cond.get((f, a, cond))
            if row is None:
                continue
            pl, pa = _paper(st.name, key, cond)
            down = "" if cond == "open_loop" else f"{base / row['M_a']:.1f}x" if row["M_a"] > 0 else "inf"
            pdown = "" if cond == "open_loop" or pa is None or p_base is None else f"{p_base / pa:.1f}x"
            out.append(_Entry(j == 0, f, a, key, cond, row, (pl, pa), down, pdown))
    return out


def format_table(res: PlantResult) -> str:
    """The measures in the layout of the paper's Table I (SMA) or II (piezo), the paper's beside.

    Parameters
    ----------
    res : PlantResult

    Returns
    -------
    str
        The table as ``phaserkit demo`` prints it (title, header, rows, two lines of notes).
    """
    st = res.setup
    title = ("Table I - SMA actuator (plants.sma())" if st.name == "sma"
             else "Table II - piezoceramic actuator (plants.piezo())")
    head = (f"{'Freq':>6} {'Amp':>6} {'Condition':<16} {'M_l':>9} {'M_a':>8} {'M_a down':>8}"
            f" | {'paper M_l':>9} {'paper M_a':>9} {'down':>6}")
    lines = [title, head, "-" * len(head)]
    for e in _paper_entries(res):
        amp = f"{e.key[1]:g}pp" if isinstance(e.key, tuple) else f"{e.amplitude:g}"
        pl, pa = e.paper
        lines.append(
            f"{(f'{e.freq_hz:g}' if e.first else ''):>6} {(amp if e.first else ''):>6} {_LABEL[e.condition]:<16} "
            f"{e.row['M_l']:9.4f} {e.row['M_a']:8.4f} {e.down:>8} | "
            f"{'' if pl is None else f'{pl:9.4f}':>9} {'' if pa is None else f'{pa:9.4f}':>9} {e.paper_down:>6}"
        )
    lines.append(
        f"M_a is the mean distance (eq. 21 / (n + 1), n = 100), the scale of the paper's values; "
        f"loops are r (input units) against y. Loop gain K = {res.gain:.3g}; fixed phaser phi = "
        f"{res.fixed_phi_deg:.2f} deg over {st.band_hz[0]:g}-{st.band_hz[1]:g} Hz."
    )
    lines.append(f"Amplitudes: {st.amplitude_note}.")
    return "\n".join(lines)


def ladder_status(ladder: list[tuple[float, float, float]], open_M_l: Optional[float],
                  chatter: float = _CHATTER) -> list[str]:
    """Per gain of the ladder: "diverged" (the run blew up: M_l infinite), "oscillating" (M_l more
    than `chatter` times the open loop's, the test that stops the ladder) or "stable".

    Parameters
    ----------
    ladder : list of (K, M_l, M_a mean)
        The gains tried (:attr:`PlantResult.ladder`).
    open_M_l : float or None
        The open loop's M_l at the ladder's condition; None: no oscillation test.
    chatter : float
        The oscillation threshold (:data:`phaserkit.closedloop.OSCILLATION_RATIO`).

    Returns
    -------
    list of str
    """
    out = []
    for _, ml, _ in ladder:
        if not np.isfinite(ml):
            out.append("diverged")
        elif open_M_l is not None and ml > chatter * open_M_l:
            out.append("oscillating")
        else:
            out.append("stable")
    return out


def ladder_table(ladder: list[tuple[float, float, float]], open_M_l: Optional[float], model_gain: float,
                 chosen: float) -> tuple[list[str], list[list[Any]]]:
    """The gain ladder as an HTML table (header, rows): unstable gains marked in the status column.

    Parameters
    ----------
    ladder, open_M_l
        As for :func:`ladder_status`.
    model_gain : float
        The plant's gain (the column K times it).
    chosen : float
        The loop gain used (the last row).

    Returns
    -------
    (list of str, list of list)
        Header and rows for :class:`phaserkit.report.Section`'s tables.
    """
    from . import report

    rows: list[list[Any]] = []
    for (kk, ml, ma), status in zip(ladder, ladder_status(ladder, open_M_l)):
        if status == "stable":
            mark: Any = "stable"
        elif status == "diverged":
            mark = report.Cell("\u2716 UNSTABLE: diverged", title="the simulation diverged", kind="bad")
        else:
            mark = report.Cell(f"\u2716 UNSTABLE: oscillating (M_l > {_CHATTER:g} \u00d7 open loop)",
                               title=f"M_l {ml:.4g} > {_CHATTER:g} x open-loop M_l {open_M_l:.4g}", kind="bad")
        rows.append([float(kk), float(kk * model_gain), float(ml), float(ma), mark])
    rows.append([report.Cell(f"{chosen:.4g}", title="the gain used: the largest stable gain, halved", kind=None),
                 float(chosen * model_gain), "", "", "chosen (largest stable gain, halved)"])
    return ["K", "K \u00d7 plant gain", "M_l", "M_a (mean)", "status"], rows


def ladder_plot(ladder: list[tuple[float, float, float]], open_M_l: Optional[float], chosen: float,
                title: str = "") -> Any:
    """The gain ladder's M_l against K (report.ladder_figure), unstable gains marked.

    Parameters
    ----------
    ladder, open_M_l
        As for :func:`ladder_status`.
    chosen : float
        The loop gain used (marked).
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from . import report

    status = ladder_status(ladder, open_M_l)
    return report.ladder_figure([g for g, _, _ in ladder], [ml for _, ml, _ in ladder],
                                [s != "stable" for s in status], open_m_l=open_M_l,
                                threshold=None if open_M_l is None else _CHATTER * open_M_l, chosen=chosen,
                                title=title)


def paper_table(res: PlantResult) -> tuple[list[str], list[list[Any]]]:
    """The measures of :func:`format_table` as an HTML table (header, rows).

    Parameters
    ----------
    res : PlantResult

    Returns
    -------
    (list of str, list of list)
        Header and rows for :class:`phaserkit.report.Section`'s tables.
    """
    st = res.setup
    rows: list[list[Any]] = []
    for e in _paper_entries(res):
        amp = f"{e.key[1]:g} pp" if isinstance(e.key, tuple) else f"{e.amplitude:g}"
        pl, pa = e.paper
        rows.append([float(e.freq_hz), amp, _LABEL[e.condition], float(e.row["M_l"]), float(e.row["M_a"]), e.down,
                     "" if pl is None else float(pl), "" if pa is None else float(pa), e.paper_down])
    from .report import PRESET_UNITS

    unit = PRESET_UNITS.get(st.name, (None, None))[0]
    return (["freq (Hz)", f"amplitude ({unit})" if unit else "amplitude", "condition", "M_l", "M_a", "M_a down",
             "paper M_l", "paper M_a", "paper down"], rows)


def write_report(out: Path, results: list[PlantResult], tables: list[str], seconds: float,
                 command: Any = None) -> Path:
    """PNG figures and index.html for the procedure's results (``phaserkit demo --out``).

    Parameters
    ----------
    out : Path
        The report's folder (made if missing).
    results : list of PlantResult
        :attr:`ProcedureResult.plants`.
    tables : list of str
        Their text tables (:attr:`ProcedureResult.tables`).
    seconds : float
        The run's time, for the page's last section.
    command : sequence of str, optional
        The arguments as run, for the page's footer.

    Returns
    -------
    Path
        The page written (``out / "index.html"``).
    """
    from . import report

    out.mkdir(parents=True, exist_ok=True)
    sections = []
    for res, table in zip(results, tables):
        st, name = res.setup, res.setup.name
        u_unit, y_unit = report.PRESET_UNITS.get(name, (None, None))
        imgs = []
        panels = []
        for i, (f, a, key) in enumerate(st.conditions):
            curves = {}
            for cond in CONDITIONS:
                tr = res.traces.get((i, cond))
                if tr is not None:
                    curves[_LABEL[cond]] = tr.loop_ry()
            amp = f"{key[1]:g} V pp" if isinstance(key, tuple) else f"A = {a:g}"
            panels.append((f"{name}: {f:g} Hz, {amp}", curves))
        fig = report.loops_figure(panels, xlabel=report.axis_label("r, open loop u", unit=u_unit),
                                  ylabel=report.axis_label("y", unit=y_unit), residual=True)
        imgs.append(report.save_png(fig, out / f"{name}_loops.png").name)
        freqs = np.array(st.ident_freqs_hz)
        bf = res.bode_f if res.bode_f is not None else freqs
        before = res.bode_before if res.bode_before is not None else np.full(bf.size, np.nan)
        after = res.bode_after if res.bode_after is not None else np.full(bf.size, np.nan)
        fig = report.bode_figure(bf, {"open loop (u to y)": before, "fixed phaser, closed loop (r to y)": after},
                                 title=f"{name}: first-harmonic response at A = {st.design_amplitude:g}"
                                       + (f" {u_unit}" if u_unit == "V" else f" ({u_unit})" if u_unit else ""),
                                 band_hz=st.band_hz)
        imgs.append(report.save_png(fig, out / f"{name}_bode.png").name)
        amps = np.array(st.ident_amplitudes)
        lagmap = {f"{f:g} Hz": -res.ident_phase_deg[:, k] for k, f in enumerate(freqs)}
        var = (amps, np.asarray(res.variable.phi_deg)) if res.variable is not None else None
        fig = report.phi_figure(amps, lagmap, fixed_deg=res.fixed_phi_deg, variable=var,
                                title=f"{name}: hysteresis lag phi(A)",
                                xlabel=report.amplitude_label(report.axis_label("u", unit=u_unit)))
        imgs.append(report.save_png(fig, out / f"{name}_phi.png").name)
        fband = np.geomspace(st.band_hz[0] / 10, st.band_hz[1] * 10, 300)
        curves = {f"fixed, {res.fixed_phi_deg:.2f} deg": res.fixed.freqresp(fband)}
        if res.variable is not None:
            for a, d in zip(res.variable.amplitudes, res.variable.designs):
                curves[f"variable at A = {a:g}"] = d.freqresp(fband)
        fig = report.phaser_figure(fband, curves, band_hz=st.band_hz, phi_deg=res.fixed_phi_deg,
                                   title=f"{name}: designed phaser over its band (shaded)")
        imgs.append(report.save_png(fig, out / f"{name}_phaser.png").name)
        fig = ladder_plot(res.ladder, res.ladder_open_M_l, res.gain,
                          title=f"{name}: loop gain ladder (fixed phaser at the top of the band)")
        imgs.append(report.save_png(fig, out / f"{name}_ladder.png").name)
        status = ladder_status(res.ladder, res.ladder_open_M_l)
        n_bad = sum(s != "stable" for s in status)
        sections.append(report.Section(
            title=f"{name}: {'Table I' if name == 'sma' else 'Table II'}",
            paragraphs=[st.amplitude_note + ".",
                        f"Loops: left, r (open loop: u) against y; right, {report.RESIDUAL_CAPTION}.",
                        f"Loop gain chosen K = {res.gain:.3g}; the ladder checked at the top of the band is below"
                        + (f" ({n_bad} unstable gain{'s' if n_bad > 1 else ''} marked \u2716 UNSTABLE: the loop "
                           f"oscillates, M_l above {_CHATTER:g} times the open loop's, or diverges)." if n_bad else
                           " (every gain of it was stable).")]
            + ([f"Phasers calibrated on closed-loop M_a ({res.calibration.runs} runs): fixed phi = "
                f"{res.calibration.fixed_phi_deg:.3f} deg (smallest P_C, the worst M_a relative to the open loop's); "
                "variable phi " + ", ".join(f"{v:.3f} deg at A = {a:g}" for a, v in
                                            sorted(res.calibration.variable_phi_deg.items()))
                + " (smallest M_a at each amplitude, the fixed lead among the candidates)."]
               if res.calibration is not None else [])
            + [table.splitlines()[0] + ". " + " ".join(table.splitlines()[-2:])],
            tables=[paper_table(res), ladder_table(res.ladder, res.ladder_open_M_l, res.model_gain, res.gain)],
            images=imgs,
        ))
    from .rivals import report_section

    for res in results:
        if res.random is not None:
            u_unit, y_unit = report.PRESET_UNITS.get(res.setup.name, (None, None))
            sections.append(report_section(res.setup.name, res.random, out, u_unit, y_unit))
    sections.append(report.Section("Run", [f"Total time {seconds:.1f} s."]))
    return report.write_html(out / "index.html", "phaserkit demo: hysteresis reduction by phase control", sections,
                             command=command)

