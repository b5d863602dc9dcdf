"""`fit`: check the record, fit the base model, add the effects the residual points to.

The record is split once into three parts, read in one direction:

- the fit part, the first ``1 - holdout`` of the record, whose first three quarters (the train
  part) fit every coefficient;
- the selection part, the last quarter of the fit part, which scores every candidate: penalties,
  loop orientation, effects and their parameters, the generic components and their orders, the
  stopping rules (the final coefficients are then refitted on the whole fit part);
- the held-out part, the last `holdout` fraction, which nothing that decides the model reads: its
  error is computed once, at the end, for the report.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import math
from dataclasses import fields, replace

import numpy as np

from .._validate import as_1d, integer, positive, real
from .basis import blas_single_thread, uses_native_basis
from .diagnosis import diagnose
from .effects import EFFECTS
from .generic import GENERIC_KINDS, Component, GenericFit, fit_generic
from .result import Effect, FitResult, jsonable
from .selection import Rival, Selection, fired_tests, rmse, select_effects
from .structure import Engine, Evaluation, Spec, choose_sign, either_sign, train_end
from .verdict import judge, orientation

__all__ = ["MIN_SAMPLES", "MAX_MAGNITUDE", "fit"]

MIN_SAMPLES = 200
# Largest magnitude of a sample: squares and Gram matrices of the record must stay finite.
MAX_MAGNITUDE = 1e100


def _check_inputs(u: Any, y: Any, fs: Any, holdout: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    u = as_1d(u, "u")
    y = as_1d(y, "y")
    fs = positive(fs, "fs")
    holdout = real(holdout, "holdout")
    if y.shape[0] != u.shape[0]:
        raise ValueError(f"y: expected {u.shape[0]} samples like u, got {y.shape[0]}")
    for name, a in (("u", u), ("y", y)):
        big = np.abs(a) > MAX_MAGNITUDE
        if big.any():
            i = int(np.argmax(big))
            raise ValueError(f"{name}[{i}] is {float(a[i])!r}; values must lie within +-{MAX_MAGNITUDE:g} (rescale the record)")
    if not 0.0 < holdout < 0.9:
        raise ValueError(f"holdout: must lie in (0, 0.9), got {holdout!r}")
    if u.shape[0] < MIN_SAMPLES:
        raise ValueError(f"u: record too short, {u.shape[0]} samples; at least {MIN_SAMPLES} are needed")
    n_fit = int(round(u.shape[0] * (1.0 - holdout)))
    if n_fit < 0.75 * MIN_SAMPLES or u.shape[0] - n_fit < 20:
        raise ValueError(
            f"holdout: {holdout!r} leaves {n_fit} samples to fit and {u.shape[0] - n_fit} to validate; "
            f"need at least {int(0.75 * MIN_SAMPLES)} and 20"
        )
    span = float(np.ptp(u[:n_fit]))
    scale = max(float(np.max(np.abs(u))), 1e-300)
    if span <= 1e-9 * scale or span == 0.0:
        raise ValueError("u: the input is constant over the fit part; a hysteresis model needs a varying input")
    return u, y, fs, holdout


def fit(
    u: Any,
    y: Any,
    fs: float,
    holdout: float = 0.3,
    effects: Union[str, Sequence[str]] = "auto",
    *,
    n_grid: int = 16,
    margin: float = 0.05,
    max_effects: int = 4,
    generic: bool = True,
) -> FitResult:
    """Fit the base model, then add the missing effects the residual points to.

    Parameters
    ----------
    u, y : array_like
        Input and measured output, same length, finite, uniformly sampled.
    fs : float
        Sample rate in Hz.
    holdout : float
        Fraction in (0, 0.9) kept at the end of the record for validation; no fit sees it.
    effects : "auto", "none" or sequence of str
        Effects that may be added: all of `EFFECTS` ("auto"), none (base model only: no generic
        stage either), or the given subset.
    n_grid : int
        Preisach grid size (n x n, n(n+1)/2 cells).
    margin : float
        Relative drop of the selection RMSE an effect or a generic component must bring to enter
        (0.05 = 5 %).
    max_effects : int
        Upper bound on the number of effects added.
    generic : bool
        Run the structure-agnostic stage (:mod:`.generic`) after the named effects, and let it
        contest their names (ignored with ``effects="none"``).

    Returns
    -------
    FitResult

    Raises
    ------
    ValueError
        Too short a record, a constant input, NaN/Inf, mismatched lengths, holdout outside
        (0, 0.9), an unknown effect name.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import model
    >>> t = np.arange(4000) / 100.0
    >>> u = np.sin(2 * np.pi * 0.2 * t)
    >>> noise = 0.002 * np.random.default_rng(0).standard_normal(t.size)
    >>> y = u + 0.3 * t / t[-1] + noise  # a drift in time, measured with noise
    >>> res = model.fit(u, y, 100.0)
    >>> res.effect_names, res.verdict
    (('drift',), 'explained')
    """
    with blas_single_thread():
        return _fit(u, y, fs, holdout, effects, n_grid, margin, max_effects, generic)


def _fit(
    u: Any, y: Any, fs: Any, holdout: Any, effects: Union[str, Sequence[str]], n_grid: int, margin: float,
    max_effects: int, generic: bool,
) -> FitResult:
    u, y, fs, holdout = _check_inputs(u, y, fs, holdout)
    if isinstance(effects, str):
        if effects == "auto":
            allowed: tuple[str, ...] = EFFECTS
        elif effects == "none":
            allowed = ()
        elif effects in EFFECTS:
            allowed = (effects,)
        else:
            raise ValueError(f"effects: expected 'auto', 'none' or names from {', '.join(EFFECTS)}; got {effects!r}")
    else:
        if effects is None or isinstance(effects, bytes) or not hasattr(effects, "__iter__"):
            raise TypeError(
                f"effects: expected 'auto', 'none' or a sequence of names from {', '.join(EFFECTS)}; got {type(effects).__name__}"
            )
        allowed = tuple(effects)
        for k, name in enumerate(allowed):
            if name not in EFFECTS:
                raise ValueError(f"effects[{k}]: unknown effect {name!r}; allowed: {', '.join(EFFECTS)}")
    if isinstance(n_grid, bool) or not isinstance(n_grid, int) or not 2 <= n_grid <= 64:
        raise ValueError(f"n_grid: expected an integer in [2, 64], got {n_grid!r}")
    margin = real(margin, "margin")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin: must lie in [0, 1), got {margin!r}")
    max_effects = integer(max_effects, "max_effects", minimum=0)
    if not isinstance(generic, (bool, np.bool_)):
        raise TypeError(f"generic: expected True or False, got {type(generic).__name__}")
    use_generic = bool(generic) and not (isinstance(effects, str) and effects == "none")

    T = u.shape[0]
    n_fit = int(round(T * (1.0 - holdout)))
    # a selection part over which the input only rises or only falls cannot tell a filter after
    # the hysteresis from a bent hysteresis: the joint filters are searched only when it turns
    turns = _selection_turns(u, n_fit)
    skipped: tuple[dict[str, Any], ...] = () if turns else (
        {"skipped": "filters after the hysteresis: the selection part holds no turn of the input to validate them on"},)
    # the model is invariant to an input offset (grid on the input range; offset and reversible
    # part are free): centre the input so that large offsets (1e6 + small swing) keep precision
    u_centre = 0.5 * (float(u.min()) + float(u.max()))

    def named_stage(y_used: np.ndarray) -> tuple[Engine, Evaluation, float, tuple[Any, ...], Selection]:
        """Base model and named effects on the record with output `y_used`."""
        eng = Engine(u - u_centre, y_used, fs, n_fit, n_grid)
        base = choose_sign(eng)
        sigma, tests = diagnose(u, y_used, base.y_hat, fs, n_fit)
        rival: Optional[Rival] = None
        if use_generic:
            def rival(y_train: np.ndarray) -> tuple[float, Optional[str]]:
                # one generic component on the residual of a model fitted on the train part: its
                # selection RMSE is out of sample, like the named candidates' inner RMSE
                g = fit_generic(u, y_used, y_train, fs, eng.n_train, n_fit, margin=margin, max_components=1)
                return g.selection_rmse_after, (g.components[0].name if g.components else None)
        sel = select_effects(eng, base, tests, u, allowed, margin=margin, max_effects=max_effects, rival=rival)
        return eng, base, sigma, tests, sel

    eng, base, sigma, tests_before, sel = named_stage(y)
    y_base = base.y_hat
    components: tuple[Any, ...] = ()
    generic_rounds: tuple[dict[str, Any], ...] = ()
    y_model = sel.final.y_hat
    tests_after = sel.tests
    def gen_kinds(lines_found: tuple[Component, ...]) -> tuple[str, ...]:
        # once lines are taken out of the record, they are not searched again
        return tuple(k for k in GENERIC_KINDS if not (lines_found and k == "spectral_lines"))

    tests_first: tuple[Any, ...] = ()  # tests on the named model before the lines were taken out
    if use_generic:
        y_used, y_lines = y, np.zeros(T)
        line_comps: tuple[Component, ...] = ()
        gen = fit_generic(u, y, sel.final.y_hat, fs, eng.n_train, n_fit, margin=margin)
        lines = [k for k, c in enumerate(gen.components) if c.name == "spectral_lines"]
        if lines:
            # lines the input does not carry are no part of the plant, but they disturb the named
            # effects' searches (and the noise level): take them out and fit the plant again
            y_lines = np.sum([gen.contributions[k] for k in lines], axis=0)
            tests_first = sel.tests
            line_comps = tuple(gen.components[k] for k in lines)
            generic_rounds = gen.rounds
            y_used = y - y_lines
            eng, _, sigma, _, sel = named_stage(y_used)
            gen = fit_generic(u, y_used, sel.final.y_hat, fs, eng.n_train, n_fit, margin=margin,
                              kinds=gen_kinds(line_comps))
        routes = [(sel.final, gen)]
        if sel.partial:
            # the generic stage takes over what a partial effect claims: try the model without the
            # partial effects too, and keep the better on the selection part
            bare = eng.evaluate(_claimed_spec(sel), lam="search")
            routes.append((bare, fit_generic(u, y_used, bare.y_hat, fs, eng.n_train, n_fit, margin=margin,
                                             kinds=gen_kinds(line_comps))))
        best_route: Optional[tuple[float, np.ndarray, GenericFit, tuple[Component, ...]]] = None
        for core, g in routes:
            option: tuple[float, np.ndarray, GenericFit, tuple[Component, ...]] = (_score(core, g), core.y_hat, g, ())
            if turns and (fired_tests(sel.tests) or g.components):
                # structure is left: dynamics after the hysteresis, fitted jointly with it
                option = _joint_output(eng, core, g, u, y_used, fs, n_fit, margin)
            if best_route is None or option[0] < best_route[0]:
                best_route = option
        assert best_route is not None
        _, y_core, gen, joint = best_route
        components = line_comps + joint + gen.components
        generic_rounds = generic_rounds + gen.rounds
        y_model = y_lines + y_core + gen.y_hat
        if components:
            _, tests_after = diagnose(u, y, y_model, fs, n_fit)
    tests_named = sel.tests
    y_named = sel.final.y_hat
    generic_rounds = skipped + generic_rounds
    verdict, unexplained = judge(tests_first + tests_named, tests_after, components, sel.partial, margin=margin)

    # the held-out part, read once, for the report: nothing above saw it
    hold = slice(n_fit, T)
    rmse_base = rmse(y[hold], y_base[hold])
    rmse_after = rmse(y[hold], y_model[hold])
    effects_out, partial_out = _trace_holdout(sel.effects, sel.partial, sel.stages, y_base, y[hold], hold)

    base_info = {
        "n_grid": n_grid,
        # y_base = offset + reversible * (u - u_centre) + sign * P(u), P the density's operator
        # on [u_min, u_max] (from_density, initial state "negative")
        "u_centre": u_centre,
        "u_min": base.u_min + u_centre,
        "u_max": base.u_max + u_centre,
        "sign": base.sign,
        "penalty": base.solution.lam,
        "offset": float(base.solution.c[0]),
        "reversible": float(base.solution.c[1]),
        "density_total": float(base.solution.w.sum()),
        "density": base.solution.w.tolist(),
        "inner_rmse": base.inner_rmse,
        **orientation(base.sign, float(base.solution.w.sum()), u[:n_fit], base.y_hat[:n_fit]),
    }
    return FitResult(
        effects=effects_out,
        rmse_before=rmse_base,
        rmse_after=rmse_after,
        holdout_start=n_fit,
        holdout_start_s=n_fit / fs,
        fs=fs,
        t=np.arange(T) / fs,
        u=u,
        y=y,
        y_base=y_base,
        y_model=y_model,
        noise_std=sigma,
        tests_before=tests_before,
        tests_after=tests_after,
        rounds=tuple(jsonable(r) for r in sel.rounds),
        base=base_info,
        uses_native_basis=uses_native_basis(),
        verdict=verdict,
        unexplained=tuple(jsonable(e) for e in unexplained),
        partial_effects=partial_out,
        components=components,
        tests_named=tests_named,
        generic_rounds=tuple(jsonable(r) for r in generic_rounds),
        y_named=y_named,
    )


def _selection_turns(u: np.ndarray, n_fit: int) -> bool:
    """Whether the input turns inside the selection part (an extremum inside it, 5 % of the fit
    part's input span beyond both of its ends)."""
    part = u[train_end(n_fit):n_fit]
    span = float(np.ptp(u[:n_fit]))
    if part.size < 3 or span <= 0:
        return False
    ends = (float(part[0]), float(part[-1]))
    return float(part.max()) - max(ends) > 0.05 * span or min(ends) - float(part.min()) > 0.05 * span


def _claimed_spec(sel: Selection) -> Spec:
    """The final structure with only the claimed effects: the partial ones' changes undone."""
    claimed = {e.evidence["step"] for e in sel.effects}
    spec, prev = Spec(), Spec()
    for step, (_, ev) in enumerate(sel.stages):
        now = ev.spec
        if step in claimed:
            changes = {}
            for f in fields(Spec):
                a, b = getattr(prev, f.name), getattr(now, f.name)
                if a == b:
                    continue
                if f.name == "modes":
                    changes["modes"] = spec.modes + b[len(a):]
                elif f.name == "delay":
                    changes["delay"] = spec.delay + b - a
                else:
                    changes[f.name] = b
            spec = replace(spec, **changes)
        prev = now
    return spec


def _score(ev: Evaluation, gen: GenericFit) -> float:
    """Selection RMSE of a named model plus its generic components (out of sample for the last stage)."""
    return gen.selection_rmse_after if gen.components else ev.inner_rmse


def _output_filter(params: dict[str, Any]) -> tuple[tuple[float, ...], ...]:
    """The filter ``1 + B/A`` an output-dynamics component ``r = B/A [y_model]`` makes of the model."""
    from scipy.signal import tf2sos

    b, a = np.asarray(params["b"], float), np.asarray(params["a"], float)
    n = max(a.size, b.size)
    num = np.pad(a, (0, n - a.size)) + np.pad(b, (0, n - b.size))
    return tuple(tuple(float(x) for x in row) for row in tf2sos(num, np.pad(a, (0, n - a.size))))


class _FilterProxy:
    """Selection RMSE of ``y ~ a F[inner] + b rest + c + F's free response``, fitted on the train
    part: a cheap stand-in for refitting the whole model behind the filter F."""

    def __init__(self, eng: Engine, inner: np.ndarray, rest: np.ndarray, post: tuple[tuple[float, ...], ...]) -> None:
        self.eng, self.inner, self.rest, self.post = eng, inner, rest, post
        step = max(1, eng.n_fit // 20000)
        # every row (step 1): slices, the same rows without a gathered copy each score
        self.train: Union[slice, np.ndarray] = slice(0, eng.n_train) if step == 1 else np.arange(0, eng.n_train, step)
        self.sel: Union[slice, np.ndarray] = slice(eng.n_train, eng.n_fit) if step == 1 else np.arange(eng.n_train, eng.n_fit, step)

    def score(self, post: tuple[tuple[float, ...], ...]) -> float:
        from .structure import apply_sos, free_response

        sos = np.asarray(self.post + post, dtype=float)
        n = self.eng.n_fit
        cols = [apply_sos(sos, self.inner[:n]), self.rest[:n], np.ones(n)] + free_response(sos, n)
        X = np.stack(cols, axis=1)
        y = self.eng.y[:n]
        coef = np.linalg.lstsq(X[self.train], y[self.train], rcond=None)[0]
        e = y[self.sel] - X[self.sel] @ coef
        return float(np.sqrt(np.mean(e * e)))


def _first_order(kind: str, f_hz: float, fs: float) -> tuple[tuple[float, ...], ...]:
    """A first-order high-pass or low-pass at `f_hz` (matched pole), as one second-order section."""
    a = math.exp(-2.0 * math.pi * f_hz / fs)
    if kind == "high_pass":
        b = (0.5 * (1 + a), -0.5 * (1 + a), 0.0)
    else:
        b = (1.0 - a, 0.0, 0.0)
    return ((*b, 1.0, -a, 0.0),)


def _joint_output(
    eng: Engine, named: Evaluation, gen: GenericFit, u: np.ndarray, y_used: np.ndarray, fs: float, n_fit: int,
    margin: float,
) -> tuple[float, np.ndarray, GenericFit, tuple[Component, ...]]:
    """Linear dynamics after the hysteresis, fitted jointly with it (an output-error structure).

    A filter found from the model output into the residual was fitted against a hysteresis that
    had bent to mimic it (an AC-coupled sensor, a slow sensor, a second mode). Fitted jointly,
    with the sign of the hysteretic part chosen again, the pair predicts what the two stages in
    turn cannot. Candidates: a first-order high-pass and low-pass (corner searched) and the
    filter ``1 + B/A`` of an output-dynamics component ``r = B/A [y_model]``. Kept only when it
    lowers the named model's selection RMSE by the margin and, with the generic components
    fitted again on top of it, beats the two stages in turn on the selection part. Returns the
    selection score, the core model's prediction, the generic components on top of it and the
    joint component (none when the stages in turn are kept).
    """
    from .._search import golden_section

    dur = n_fit / fs
    tried: dict[tuple[tuple[float, ...], ...], Evaluation] = {}

    def full(post: tuple[tuple[float, ...], ...]) -> Evaluation:
        if post not in tried:
            tried[post] = either_sign(eng, replace(named.spec, post=named.spec.post + post))
        return tried[post]

    names: dict[tuple[tuple[float, ...], ...], str] = {}
    # the slowest corner whose time constant the selection part spans: a slower filter acts on
    # the held-out part by extrapolation alone, which no part the fit reads can validate
    sel_s = (n_fit - eng.n_train) / fs
    lo, hi = math.log(max(1.0 / (2.0 * math.pi * sel_s), 0.5 / dur, 1e-6 * fs)), math.log(0.25 * fs)
    for kind in ("high_pass", "low_pass"):
        # the corner is searched on a one-column proxy (the filter acting on the current
        # hysteretic output, coefficients refitted), then the whole model is refitted at it;
        # twice, the second time on the hysteresis refitted behind the filter
        cur = named
        for _ in range(2):
            inner, rest = eng.parts(cur)
            proxy = _FilterProxy(eng, inner, rest, named.spec.post)
            grid = np.linspace(lo, hi, 9)
            sc = [proxy.score(_first_order(kind, math.exp(x), fs)) for x in grid]
            k = int(np.argmin(sc))
            found = golden_section(lambda x: proxy.score(_first_order(kind, math.exp(x), fs)),
                                   grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)], 10).x
            post = _first_order(kind, math.exp(found), fs)
            cur = full(post)
        # and the corner refined on the whole model near the proxy's, with the sign found there
        corners: dict[tuple[tuple[float, ...], ...], float] = {post: found}

        def refit(x: float, kind: str = kind, sign: float = cur.sign) -> float:
            post = _first_order(kind, math.exp(x), fs)
            corners[post] = x
            if post not in tried:
                keep_sign, eng.sign = eng.sign, sign
                tried[post] = eng.evaluate(replace(named.spec, post=named.spec.post + post), lam="search")
                eng.sign = keep_sign
            return tried[post].inner_rmse

        golden_section(refit, max(found - 0.5, lo), found + 0.5, 5)
        post = min(corners, key=lambda p: tried[p].inner_rmse)
        names[post] = f"first-order {kind.replace('_', '-')} at {math.exp(corners[post]):.4g} Hz after the hysteresis"
    for c in gen.components:
        if c.name == "output_dynamics" and not c.params.get("integrator") and "b" in c.params:
            post = _output_filter(c.params)
            full(post)
            names[post] = f"order-{2 * len(post)} rational filter after the hysteresis"
    best_post = min(names, key=lambda p: tried[p].inner_rmse)
    ev = tried[best_post]
    keep: tuple[float, np.ndarray, GenericFit, tuple[Component, ...]] = (_score(named, gen), named.y_hat, gen, ())
    if not ev.inner_rmse < named.inner_rmse * (1.0 - margin):
        return keep
    # and on both halves of the selection part (train-part fits, out of sample): a filter that
    # only bends one stretch of it carries on badly past it
    y = eng.y
    mid = (eng.n_train + n_fit) // 2
    p_new, p_old = eng.train_prediction(ev), eng.train_prediction(named)
    for a, b in ((eng.n_train, mid), (mid, n_fit)):
        if not rmse(y[a:b], p_new[a:b]) < rmse(y[a:b], p_old[a:b]):
            return keep
    g2 = fit_generic(u, y_used, ev.y_hat, fs, eng.n_train, n_fit, margin=margin)
    if not _score(ev, g2) < keep[0]:
        return keep
    before = named.inner_rmse
    comp = Component(
        name="output_dynamics",
        structure=names[best_post] + ", fitted jointly with it",
        params={"sos": [list(r) for r in best_post], "joint": True, "path": "after_hysteresis",
                "sign": ev.sign},
        selection_rmse_before=before,
        selection_rmse_after=ev.inner_rmse,
        share_removed=1.0 - (ev.inner_rmse / before) ** 2 if before > 0 else 0.0,
    )
    return _score(ev, g2), ev.y_hat, g2, (comp,)


def _trace_holdout(
    effects: tuple[Effect, ...], partial: tuple[Effect, ...], stages: tuple[tuple[str, Any], ...],
    y_base: np.ndarray, y_hold: np.ndarray, hold: slice,
) -> tuple[tuple[Effect, ...], tuple[Effect, ...]]:
    """The effects with the held-out RMSE before and after each entered, for the report only."""
    before = rmse(y_hold, y_base[hold])
    out: dict[int, Effect] = {}
    pool = list(effects) + list(partial)
    for (_, ev), eff in zip(stages, sorted(pool, key=lambda e: e.evidence["step"])):
        after = rmse(y_hold, ev.y_hat[hold])
        out[id(eff)] = Effect(eff.name, eff.params, {**eff.evidence, "holdout_rmse_before": before, "holdout_rmse_after": after})
        before = after
    return tuple(out[id(e)] for e in effects), tuple(out[id(e)] for e in partial)
