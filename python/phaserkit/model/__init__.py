"""Fit a hysteresis model to measured data, trace the residual to missing effects, report.

`fit` fits a base model -- a Preisach density on a grid by non-negative least squares on the
cell-averaged relay outputs (from the native operator), a reversible part, a gain sign and an
offset -- on the first part of the record and keeps the last `holdout` fraction unseen. It then
runs residual tests (drift, creep, rate, frequency, cross-correlation, resonance, saturation,
whiteness), fits each effect the tests point to, ranks them by the error they remove on the inner
validation part (the tail of the fit part), adds the best one and keeps it only when the held-out
RMSE drops by `margin`; it repeats until no test fires or no effect pays off.

Effects: ``creep`` (a bank of slow first-order relaxations of the input), ``drift`` (a polynomial
trend in time), ``rate_dependence`` (a first-order lag before the hysteresis: the loop widens with
frequency), ``dead_time`` (a transport delay before the hysteresis), ``resonance`` (a lightly
damped second-order mode after it) and ``saturation`` (a smooth clip of the output).

The stages are modules of this package, called in this order by :func:`fit` (:mod:`.fitting`):
:mod:`.structure` (the model and its fit engine) on :mod:`.basis` (relay basis, NNLS),
:mod:`.diagnosis` (residual tests), :mod:`.effects` (each effect's parameter search) and
:mod:`.selection` (which effects are kept); :mod:`.result` holds what `fit` returns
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
