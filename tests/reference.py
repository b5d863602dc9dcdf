"""Slow, obviously correct oracles for the tests (never the code under test).

`RelayGrid` runs a Preisach model relay by relay, exactly as the definition reads: relay k goes to
+1 when u >= alpha[k], to -1 when u <= beta[k] (the up rule is checked first, which only matters
for alpha[k] == beta[k] == u), and keeps its state otherwise; y = sum_k weight[k] * r[k].
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np


class RelayGrid:
    """A relay-by-relay Preisach model in NumPy (O(K) per sample)."""

    def __init__(self, alpha, beta, weight, r0: Optional[np.ndarray] = None) -> None:
        self.alpha = np.asarray(alpha, dtype=float)
        self.beta = np.asarray(beta, dtype=float)
        self.weight = np.asarray(weight, dtype=float)
        self.r = -np.ones(self.alpha.shape) if r0 is None else np.array(r0, dtype=float)

    def process(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        y = np.empty(u.shape)
        for t, x in enumerate(u):
            up = x >= self.alpha
            down = (x <= self.beta) & ~up
            self.r[up] = 1.0
            self.r[down] = -1.0
            y[t] = self.weight @ self.r
        return y


def subdivided_relays(weights, u_min: float, u_max: float, m: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relays at the centres of an m x m subdivision of every cell of a density grid.

    Off-diagonal cells give their mass equally to m*m relays; a diagonal cell (a triangle) gives
    it to the sub-cells below its diagonal (weight 2/m^2) and on it (weight 1/m^2, half inside).
    As m grows the relay model converges to the piecewise-uniform density.
    """
    w = np.asarray(weights, dtype=float)
    n = w.shape[0]
    h = (u_max - u_min) / n
    off = (np.arange(m) + 0.5) / m
    p, q = np.meshgrid(off, off, indexing="ij")
    share_diag = np.where(p > q, 2.0, np.where(p == q, 1.0, 0.0)) / (m * m)
    share_off = np.full((m, m), 1.0 / (m * m))
    A, B, W = [], [], []
    for i in range(n):
        for j in range(i + 1):
            if w[i, j] == 0.0:
                continue
            share = share_diag if i == j else share_off
            keep = share > 0
            A.append((u_min + h * (i + p))[keep])
            B.append((u_min + h * (j + q))[keep])
            W.append((w[i, j] * share)[keep])
    if not A:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return np.concatenate(A), np.concatenate(B), np.concatenate(W)


def cell_relays(n: int, u_min: float, u_max: float, m: int):
    """For each grid cell (i >= j, row-major lower triangle) its subdivided unit-mass relays."""
    out = []
    for i in range(n):
        for j in range(i + 1):
            w = np.zeros((n, n))
            w[i, j] = 1.0
            out.append(subdivided_relays(w, u_min, u_max, m))
    return out


def reversals_by_sample(u: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """measures._reversals written sample by sample (the form it had before its blocks): the
    reference the blocked form must equal exactly.

    Indices of confirmed extrema as (index, +1 for a maximum / -1 for a minimum).

    A reversal is confirmed only once the input has moved `threshold` away from the running
    extremum, so noise and small wiggles below the threshold never cut a loop. On a plateau the
    extremum is placed at the plateau's middle.
    """
    out: list[tuple[int, int]] = []
    direction = 0
    ext_i = 0
    ext_v = u[0]
    ext_last = 0  # last index still at the extremum value (for plateaus)
    lo_i, lo_v, hi_i, hi_v = 0, u[0], 0, u[0]
    for i in range(1, u.shape[0]):
        v = u[i]
        if direction == 0:
            if v < lo_v:
                lo_i, lo_v = i, v
            if v > hi_v:
                hi_i, hi_v = i, v
            if v - lo_v >= threshold and lo_i < i:
                direction, ext_i, ext_v, ext_last = 1, i, v, i
                # the first extremum is a reversal only if the input came down to it from
                # at least `threshold` above (not the record's start or a rest plateau)
                if np.max(u[: lo_i + 1]) - lo_v >= threshold:
                    out.append((lo_i, -1))
                hi_i, hi_v = i, v
            elif hi_v - v >= threshold and hi_i < i:
                direction, ext_i, ext_v, ext_last = -1, i, v, i
                if hi_v - np.min(u[: hi_i + 1]) >= threshold:
                    out.append((hi_i, 1))
            continue
        if direction == 1:
            if v > ext_v:
                ext_i, ext_v, ext_last = i, v, i
            elif v == ext_v:
                ext_last = i
            elif ext_v - v >= threshold:
                out.append(((ext_i + ext_last) // 2, 1))
                direction, ext_i, ext_v, ext_last = -1, i, v, i
        else:
            if v < ext_v:
                ext_i, ext_v, ext_last = i, v, i
            elif v == ext_v:
                ext_last = i
            elif v - ext_v >= threshold:
                out.append(((ext_i + ext_last) // 2, -1))
                direction, ext_i, ext_v, ext_last = 1, i, v, i
    return out


def relay_inverse(grid: RelayGrid, u0: float, y: float, lo: float, hi: float, slack: float) -> float:
    """The smallest move of a relay model's input from ``u0`` that brings its output to ``y``,
    by trying every input where the output can change, in order (``grid`` is left as it was).

    Rising (``y`` above the current output by more than ``slack``): the output changes only where
    a relay switches up, at an ``alpha``; the answer is the first such input above ``u0`` (or
    ``hi``) whose output is ``>= y - slack``. Falling: relays switch down at ``u <= beta``, and a
    relay with ``alpha == beta`` (up exactly when ``u >= alpha``) just below its threshold; the
    answer is the first of those below ``u0`` (or ``lo``) whose output is ``<= y + slack``. Out of
    reach: ``hi`` or ``lo``. Within ``slack`` of the current output: ``u0``.
    """
    y0 = float(grid.weight @ grid.r)
    if abs(y - y0) <= slack:
        return u0
    rising = y > y0
    if rising:
        cands = sorted({float(a) for a in grid.alpha if a > u0} | {hi})
    else:
        memoryless = grid.alpha == grid.beta
        downs = {float(b) for b in grid.beta[~memoryless]} | {float(np.nextafter(a, -np.inf)) for a in grid.alpha[memoryless]}
        cands = sorted({c for c in downs if lo <= c < u0} | {lo}, reverse=True)
    for c in cands:
        probe = RelayGrid(grid.alpha, grid.beta, grid.weight, grid.r)
        out = float(probe.process([c])[-1])
        if (out >= y - slack) if rising else (out <= y + slack):
            return c
    return hi if rising else lo

def half_loop_sums(r: np.ndarray, y: np.ndarray, reversals: list[tuple[int, int]], n: int) -> list[tuple[int, float, float]]:
    """measures.tracking's half-loop M_a written out level by level, sample by sample.

    For each interior reversal (index i1 between i0 and i2): both branches are walked outward
    from the turn; a level's value on a branch is y interpolated between the sample before and
    the sample at which the branch first gets that far from the turn's input. The levels are
    span * (1 - cos(pi j / n)) / 2, j = 0..n, span the nearer far end; the sum is over
    |y_in - y_out|. Returns (i1, span, sum) per half-loop.
    """
    out = []
    for (i0, _), (i1, kind), (i2, _) in zip(reversals, reversals[1:], reversals[2:]):
        paths = []
        for far in (i0, i2):
            step = 1 if far > i1 else -1
            ks = list(range(i1, far + step, step))
            paths.append(([(r[i1] - r[k]) * kind for k in ks], [y[k] for k in ks]))
        span = min(max(w) for w, _ in paths)
        if not span > 0:
            continue
        total = 0.0
        for j in range(n + 1):
            level = span * 0.5 * (1.0 - math.cos(math.pi * j / n))
            vals = []
            for w, yy in paths:
                m = 0
                while w[m] < level:
                    m += 1
                if m == 0:
                    vals.append(yy[0])
                else:
                    frac = (level - w[m - 1]) / (w[m] - w[m - 1]) if w[m] > w[m - 1] else 1.0
                    frac = min(max(frac, 0.0), 1.0)
                    vals.append(yy[m - 1] + frac * (yy[m] - yy[m - 1]))
            total += abs(vals[0] - vals[1])
        out.append((i1, span, total))
    return out
