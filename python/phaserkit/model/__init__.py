"""Fit a hysteresis model to measured data, trace the residual to missing effects, report.

`fit` splits the record in three parts read one way: a train part that fits coefficients, a
selection part (the tail of the fit part) that makes every choice, and the last `holdout`
fraction, which nothing that decides the model reads; its error is computed once, for the report.
It fits a base model -- a Preisach density on a grid by non-negative least squares on the
cell-averaged relay outputs (from the native operator), a reversible part, an offset and the loop
orientation (counterclockwise: the output lags; clockwise: it leads) -- then runs residual tests
(drift, gain drift, creep, rate, frequency, cross-correlation, resonance, saturation, rate map,
lines, whiteness), fits each effect the tests point to, adds the best one when it lowers the
selection RMSE by `margin`, and repeats. A name is claimed only when the tests and its
parameters support it (otherwise it is reported as partial). Structure-agnostic components
(:mod:`.generic`: spectral lines, rational filters from the input or the model output or after
the hysteresis, static maps, gain modulation) model what is left, and :mod:`.verdict` says
whether the residual is ``"explained"`` or ``"unexplained"``.

Effects: ``creep`` (a bank of slow first-order relaxations of the input), ``drift`` (a polynomial
trend in time), ``rate_dependence`` (a first-order lag before the hysteresis: the loop widens with
frequency), ``dead_time`` (a transport delay before the hysteresis), ``resonance`` (a lightly
damped second-order mode after it; may enter more than once) and ``saturation`` (a smooth clip
of the output).

The stages are modules of this package, called in this order by :func:`fit` (:mod:`.fitting`):
:mod:`.structure` (the model and its fit engine) on :mod:`.basis` (relay basis, NNLS),
:mod:`.diagnosis` (residual tests), :mod:`.effects` (each effect's parameter search),
:mod:`.selection` (which effects enter and which names are claimed), :mod:`.generic` (the
structure-agnostic stage) and :mod:`.verdict`; :mod:`.result` holds what `fit` returns
(:class:`FitResult`, whose :meth:`~FitResult.holdout_loops` measures the held-out loops).

Example
-------
>>> import numpy as np
>>> from phaserkit import model
>>> fs = 200.0
>>> t = np.arange(6000) / fs
>>> u = np.sin(2 * np.pi * 0.5 * t) * (1 + 0.5 * np.sin(2 * np.pi * 0.03 * t))
>>> y = np.tanh(2 * u) + 0.01 * np.random.default_rng(0).standard_normal(t.size)
>>> res = model.fit(u, y, fs, effects="none")
>>> res.rmse_after <= res.rmse_before
True
"""

from __future__ import annotations

from .effects import EFFECTS
# the record limits are not in __all__ (as before) but stay reachable as phaserkit.model.MIN_SAMPLES, ...
from .fitting import MAX_MAGNITUDE, MIN_SAMPLES, fit  # noqa: F401
from .result import Effect, FitResult, HoldoutLoops

__all__ = ["Effect", "FitResult", "HoldoutLoops", "EFFECTS", "fit"]
