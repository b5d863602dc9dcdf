"""Placement of the real poles and zeros of a rational (lead) phaser.

Private numerics behind :func:`phaserkit.design.lead_phaser` (and the variable phaser's designs,
one per amplitude): :func:`corners_for` picks the placement of a method, :func:`normalised_roots`
turns the corners into roots with unit gain at the band's centre. Everything here works on *corner
frequencies* in rad/s: a pair (z, p) stands for the factor (s + z) / (s + p), whose phase at
angular frequency w is atan(w/z) - atan(w/p). A lead has z < p. Positions are handled as natural
logarithms, because the phase of a pair is a function of log(w) - log(corner) only: the problem is
translation invariant on a log axis and well conditioned there.

Every method designs a *lead* for |phi|; a lag is the reciprocal filter (zeros and poles swapped),
whose phase error is the same with the opposite sign.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from .._search import golden_section
from ._response import zpk_response

__all__ = [
    "Corners",
    "corners_for",
    "normalised_roots",
    "pair_phase",
    "pair_log_gain",
    "max_phase_error",
    "oustaloup_corners",
    "oustaloup",
    "paper_like",
    "matsuda",
    "valid",
    "minimax",
]

Corners = Tuple[np.ndarray, np.ndarray]  # (zeros, poles) as positive corner frequencies, rad/s


def _atan_exp(u: np.ndarray) -> np.ndarray:
    # atan(exp(u)) = pi/4 + atan(tanh(u/2)): no overflow for corners far outside the band
    return np.arctan(np.tanh(0.5 * u))


def pair_phase(lw: np.ndarray, lz: np.ndarray, lp: np.ndarray) -> np.ndarray:
    """Phase (rad) of prod (s+z)/(s+p) at log-frequencies lw, corners given as logs."""
    lw = np.asarray(lw, dtype=float)[:, None]
    return (_atan_exp(lw - lz[None, :]) - _atan_exp(lw - lp[None, :])).sum(axis=1)


def _pair_phase_jac(lw: np.ndarray, lz: np.ndarray, lp: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    # d/da atan(exp(u - a)) = -1 / (2 cosh(u - a))
    lw = np.asarray(lw, dtype=float)[:, None]
    dz = -0.5 / np.cosh(np.clip(lw - lz[None, :], -700, 700))
    dp = 0.5 / np.cosh(np.clip(lw - lp[None, :], -700, 700))
    return dz, dp


def pair_log_gain(lw: np.ndarray, lz: np.ndarray, lp: np.ndarray) -> np.ndarray:
    """Natural log of |prod (jw+z)/(jw+p)| at log-frequencies lw."""
    lw = np.asarray(lw, dtype=float)[:, None]
    # log|jw + z| = log(z) + 0.5 log(1 + (w/z)^2), written with logaddexp to stay finite
    gz = 0.5 * np.logaddexp(2 * lz[None, :], 2 * lw)
    gp = 0.5 * np.logaddexp(2 * lp[None, :], 2 * lw)
    return (gz - gp).sum(axis=1)


def max_phase_error(corners: Corners, phi: float, w1: float, w2: float, n: int = 4001) -> float:
    """Largest |phase - phi| (rad) on a dense log grid of [w1, w2]."""
    lw = np.linspace(np.log(w1), np.log(w2), n)
    lz, lp = np.log(corners[0]), np.log(corners[1])
    return float(np.max(np.abs(pair_phase(lw, lz, lp) - phi)))


# ---------------------------------------------------------------------------------------------
# closed-form placements


def oustaloup_corners(alpha: float, wb: float, wh: float, n: int) -> Corners:
    """Oustaloup's recursive distribution of n pairs over [wb, wh] for s**alpha (0 <= alpha < 1).

    The n cells of equal log width each hold one zero and one pole, placed symmetrically about
    the cell's centre with a separation of alpha cells: the average slope is then alpha * 20
    dB/decade and the phase alpha * 90 degrees.
    """
    k = np.arange(n, dtype=float)
    lr = np.log(wh / wb) / n
    lz = np.log(wb) + lr * (k + 0.5 - 0.5 * alpha)
    lp = np.log(wb) + lr * (k + 0.5 + 0.5 * alpha)
    return np.exp(lz), np.exp(lp)


def oustaloup(phi: float, w1: float, w2: float, n: int, widen: Optional[float] = None) -> Corners:
    """Oustaloup placement over the band widened by `widen` on each side.

    Without `widen`, the widening factor (1 to 100) that minimises the maximum phase error over
    [w1, w2] is found by a golden-section search: the plain recursive distribution over the band
    itself loses half of the phase at the band edges.
    """
    alpha = phi / (np.pi / 2)
    if widen is not None:
        return oustaloup_corners(alpha, w1 / widen, w2 * widen, n)

    def err(lwid: float) -> float:
        wid = np.exp(lwid)
        return max_phase_error(oustaloup_corners(alpha, w1 / wid, w2 * wid, n), phi, w1, w2, 801)

    lwid = golden_section(err, 0.0, np.log(100.0)).midpoint
    wid = float(np.exp(lwid))
    return oustaloup_corners(alpha, w1 / wid, w2 * wid, n)


def paper_like(phi: float, w1: float, w2: float, n: int) -> Corners:
    """Zeros at n geometric points spanning the band, poles fitted for phi (paper, Section VI-C).

    The paper puts "the n zeros" in the operational range and determines the poles "to achieve a
    phase angle centred around phi"; eq. (24) has this shape. Here the zeros are fixed at n
    geometric points from w1 to w2 and the poles are fitted by least squares on the phase error
    over the band, starting from a common zero-to-pole ratio found by a 1-D search.
    """
    from scipy.optimize import least_squares

    z = np.array([np.sqrt(w1 * w2)]) if n == 1 else np.geomspace(w1, w2, n)
    lz = np.log(z)

    def err(lrho: float) -> float:
        return max_phase_error((z, np.exp(lz + lrho)), phi, w1, w2, 801)

    lrho = golden_section(err, 0.0, np.log(1e4) + 2 * np.log(w2 / w1)).midpoint
    lw = np.linspace(np.log(w1), np.log(w2), 40 * n)
    res = least_squares(lambda lp: pair_phase(lw, lz, lp) - phi, lz + lrho, xtol=1e-12, ftol=1e-12)
    lp = np.sort(res.x)
    if max_phase_error((z, np.exp(lp)), phi, w1, w2, 801) > err(lrho):
        lp = lz + lrho
    return z, np.exp(lp)


def matsuda(phi: float, w1: float, w2: float, n: int) -> Corners:
    """Matsuda-Fujii continued fraction interpolating |(jw)^alpha| = w^alpha at 2n+1 points.

    The gain of s**alpha is interpolated at 2n+1 logarithmically spaced real frequencies of the
    band (on the normalised axis s/wc, for conditioning); the continued fraction of depth 2n is a
    rational function of degree n over n whose roots are the zeros and poles.
    """
    alpha = phi / (np.pi / 2)
    wc = np.sqrt(w1 * w2)
    x = np.geomspace(w1 / wc, w2 / wc, 2 * n + 1)
    nan = np.full(n, np.nan)
    # inverse differences: v_0 = f, v_{k+1}(x) = (x - x_k) / (v_k(x) - v_k(x_k)). A phase so small
    # that x**alpha rounds to 1 at two points (1e-14 deg over a decade) divides by zero: the
    # fraction does not exist there, which callers see as NaN corners (not a warning).
    v = x**alpha
    a = np.empty(2 * n + 1)
    with np.errstate(all="ignore"):
        for k in range(2 * n + 1):
            a[k] = v[k]
            v[k + 1 :] = (x[k + 1 :] - x[k]) / (v[k + 1 :] - a[k])
        if not np.all(np.isfinite(a)):
            return nan, nan
        # fold the fraction from the bottom: R = a_k + (s - x_k) / R_{k+1}, as num/den polynomials
        num, den = np.array([a[2 * n]]), np.array([1.0])
        for k in range(2 * n - 1, -1, -1):
            num, den = np.polyadd(a[k] * num, np.polymul([1.0, -x[k]], den)), num
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den)) and num[0] != 0 and den[0] != 0):
        return nan, nan
    zr, pr = np.roots(num), np.roots(den)
    if np.any(np.abs(zr.imag) > 1e-9 * np.abs(zr)) or np.any(np.abs(pr.imag) > 1e-9 * np.abs(pr)):
        return nan, nan  # not a real lead: callers check with valid()
    zr, pr = np.sort(-zr.real), np.sort(-pr.real)
    return zr * wc, pr * wc


# ---------------------------------------------------------------------------------------------
# the placement of a method, and the roots it gives


def corners_for(
    phi: float, w1: float, w2: float, n: int, method: str, max_gain_range_db: Optional[float],
    start: Optional[Corners] = None,
) -> Corners:
    """Corners (zeros, poles) of a lead for |phi| (rad) over [w1, w2] (rad/s) by `method`.

    phi = 0 gives coincident zeros and poles (the structure kept, for interpolation). "minimax"
    starts from the better of Oustaloup and Matsuda (and `start`, a neighbouring design, if given).
    """
    if phi == 0.0:
        # no phase wanted: coincident poles and zeros keep the structure (for interpolation)
        z, _ = oustaloup_corners(0.0, w1, w2, n)
        return z, z.copy()
    if method == "oustaloup":
        return oustaloup(phi, w1, w2, n)
    if method == "matsuda":
        c = matsuda(phi, w1, w2, n)
        if valid(c) is None:
            raise ValueError(
                f"method: Matsuda's continued fraction has non-real or right-half-plane roots for phi = "
                f"{np.degrees(phi):.4g} deg over this band at order {n}; use 'minimax' or 'oustaloup'"
            )
        return c
    if method == "paper":
        return paper_like(phi, w1, w2, n)
    cands = [oustaloup(phi, w1, w2, n), matsuda(phi, w1, w2, n)]
    if start is not None:
        cands.append(start)
    ok = [c for c in cands if valid(c) is not None]
    if not ok:
        # phi too small for float64 to hold a zero apart from its pole (1e-149 deg; 1e-5 deg over
        # the narrowest band at order 64): Oustaloup's placement, the zeros on their poles, as
        # method="oustaloup" gives; its phase error is phi itself
        return cands[0]
    st = min(ok, key=lambda c: max_phase_error(c, phi, w1, w2, 801))
    return minimax(phi, w1, w2, n, st, max_gain_range_db)


def normalised_roots(
    phi_deg: float, band: Tuple[float, float], zc: np.ndarray, pc: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, float]:
    """(zeros, poles, gain) in s of the corners `zc`, `pc` (rad/s), unit gain at the band's centre.

    Roots are sorted in decreasing order (the smallest corner last); a lag (phi_deg < 0) is the
    reciprocal of the lead, zeros and poles swapped.
    """
    # corners are positive numbers: roots are at s = -corner. Lead for phi >= 0, reciprocal for a lag.
    z, p = -np.asarray(zc, dtype=float), -np.asarray(pc, dtype=float)
    if phi_deg < 0:
        z, p = p, z
    wc = 2 * np.pi * np.sqrt(band[0] * band[1])
    g = abs(zpk_response(z, p, 1.0, np.array([1j * wc]))[0])
    if not (np.isfinite(g) and g > 0):
        # a zero and a pole per factor keep it near 1 for any band check_band allows
        raise ValueError(f"band_hz: the design's gain at the band's centre is {g!r} in float64; "
                         f"got ({band[0]!r}, {band[1]!r})")
    return np.sort(z)[::-1], np.sort(p)[::-1], 1.0 / g


# ---------------------------------------------------------------------------------------------
# minimax refinement


def _interleave(z: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.column_stack([np.log(z), np.log(p)]).ravel()


def _split(x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    return x[0::2], x[1::2]


def valid(c: Corners) -> Optional[np.ndarray]:
    """Interlaced log-corners of a lead design, or None (non-positive, non-finite, not interlaced)."""
    z, p = np.asarray(c[0], dtype=float), np.asarray(c[1], dtype=float)
    if len(z) != len(p) or not (np.all(np.isfinite(z)) and np.all(np.isfinite(p)) and np.all(z > 0) and np.all(p > 0)):
        return None
    return _canonical(_interleave(z, p))


def _canonical(x: np.ndarray) -> Optional[np.ndarray]:
    """Sort zeros and poles separately; None unless they interlace z1 < p1 < z2 < ... (a lead).

    Newton steps may swap the labels of two zeros; the rational function is the same, so only
    the sorted sets matter.
    """
    if not np.all(np.isfinite(x)):
        return None
    lz, lp = np.sort(x[0::2]), np.sort(x[1::2])
    y = np.column_stack([lz, lp]).ravel()
    return y if np.all(np.diff(y) > 0) else None


def _gain_range(x: np.ndarray, l1: float, l2: float) -> float:
    g = pair_log_gain(np.array([l1, l2]), *_split(x))
    return float(abs(g[1] - g[0]))


def _true_err(x: np.ndarray, phi: float, l1: float, l2: float) -> float:
    lw = np.linspace(l1, l2, 4001)
    return float(np.max(np.abs(pair_phase(lw, *_split(x)) - phi)))


def minimax(
    phi: float,
    w1: float,
    w2: float,
    n: int,
    start: Corners,
    max_gain_range_db: Optional[float] = None,
) -> Corners:
    """Corners minimising the maximum |phase - phi| over [w1, w2], interlaced z1<p1<z2<p2<...

    First a Remez exchange on the 2n log-corners: solve error(u_i) = (-1)^i E at 2n+1 reference
    log-frequencies by Newton, move the references to the extrema of the error, repeat until the
    ripple is level (the references start at Chebyshev nodes of the log band). When that fails
    (it can at high orders and tiny phases, where the Jacobian is nearly singular), or when a gain
    cap is set and the equiripple design exceeds it, an SLSQP solve on the same variables plus an
    auxiliary level t (minimise t subject to -t <= error <= t on a log grid, interlacing, and the
    gain cap) takes over. The best valid candidate, measured on a dense grid, is returned.
    """
    l1, l2 = np.log(w1), np.log(w2)
    x0 = valid(start)
    if x0 is None:
        raise RuntimeError("minimax: the starting design is not an interlaced lead")
    cap = None if max_gain_range_db is None else max_gain_range_db * np.log(10) / 20
    cands = [x0]
    # Newton on the levelled equations is ill-conditioned (cond ~1e12 at order 8) and may not
    # find the optimum from every start: Oustaloup distributions over the band widened by a
    # factor 3, 1 or 1.5 each way are tried next (found the most reliable in a sweep of phi,
    # band widths and orders up to 10)
    alpha = phi / (np.pi / 2)
    tries = [x0] + [valid(oustaloup_corners(alpha, w1 / f, w2 * f, n)) for f in (3.0, 1.0, 1.5)]
    for st in tries:
        xr = _remez(st, phi, l1, l2, n) if st is not None else None
        if xr is not None:
            cands.append(xr)
            if _true_err(xr, phi, l1, l2) < 0.5 * _true_err(x0, phi, l1, l2):
                break
    if len(cands) == 1 and (l2 - l1) >= 0.25 * np.log(10):
        xc = _continuation(phi, w1, w2, n)
        if xc is not None:
            cands.append(xc)
    best = min(cands, key=lambda x: _true_err(x, phi, l1, l2))
    if _true_err(best, phi, l1, l2) > 0.5 * _true_err(x0, phi, l1, l2) or (cap is not None and _gain_range(best, l1, l2) > cap):
        # without a cap one start is enough (the best so far); with one, the Remez optimum may be
        # infeasible while the start is not, so try both
        starts = [best] if cap is None else [x0, best]
        for sx in {id(c): c for c in starts}.values():
            xs = _slsqp(sx, phi, l1, l2, n, cap)
            if xs is not None:
                cands.append(xs)
                if cap is None:
                    xr = _remez(xs, phi, l1, l2, n)
                    if xr is not None:
                        cands.append(xr)
    ok = [x for x in cands if cap is None or _gain_range(x, l1, l2) <= cap * (1 + 1e-9)]
    if not ok:
        lo = min(_gain_range(x, l1, l2) for x in cands) * 20 / np.log(10)
        raise ValueError(
            f"max_gain_range_db: no design found within {max_gain_range_db} dB; the lowest gain range "
            f"reached was {lo:.4g} dB (Bode's bound is {20 * abs(np.degrees(phi)) / 90 * (l2 - l1) / np.log(10):.4g} dB)"
        )
    best = min(ok, key=lambda x: _true_err(x, phi, l1, l2))
    return _split(np.exp(best))


def _continuation(phi: float, w1: float, w2: float, n: int) -> Optional[np.ndarray]:
    """Remez at a phase where it converges, then in eight steps towards phi, each warm-started.

    The last resort before SLSQP; it rescues phases near 90 deg with many pairs (89.9 deg, 10 pairs
    over a decade: 1e-12 deg instead of the Oustaloup start's 0.63 deg).
    """
    l1, l2 = np.log(w1), np.log(w2)
    for p0 in np.radians([45.0, 20.0, 5.0]):
        x = None
        for f in (3.0, 1.0, 1.5):
            st = valid(oustaloup_corners(p0 / (np.pi / 2), w1 / f, w2 * f, n))
            x = _remez(st, p0, l1, l2, n) if st is not None else None
            if x is not None:
                break
        if x is None:
            continue
        for t in np.linspace(0.0, 1.0, 9)[1:]:
            x = _remez(x, p0 + (phi - p0) * t, l1, l2, n)
            if x is None:
                break
        if x is not None:
            return x
    return None


def _levelled(x: np.ndarray, pts: np.ndarray, sgn: np.ndarray, phi: float, n: int, E: float):
    """Damped Newton on e(pts; x) - sgn * E = 0: 2n+1 equations in the 2n corners and E."""
    for _ in range(60):
        F = pair_phase(pts, *_split(x)) - phi - sgn * E
        dz, dp = _pair_phase_jac(pts, *_split(x))
        J = np.empty((2 * n + 1, 2 * n + 1))
        J[:, 0:-1:2], J[:, 1:-1:2], J[:, -1] = dz, dp, -sgn
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return None, E
        if not np.all(np.isfinite(step)):
            return None, E
        # large steps in log-corners overshoot: 0.3 is about a third of an octave
        m = np.max(np.abs(step[:-1]))
        if m > 0.3:
            step *= 0.3 / m
        # backtrack while the step would break the interlacing (poles and zeros crossing)
        for _ in range(30):
            xn = _canonical(x + step[:-1])
            if xn is not None:
                break
            step *= 0.5
        else:
            return None, E
        x = xn
        E = E + step[-1]
        if np.max(np.abs(F)) < 1e-15:
            break
    F = pair_phase(pts, *_split(x)) - phi - sgn * E
    if np.max(np.abs(F)) > 1e-3 * abs(E) + 1e-14:
        return None, E  # not converged: let the caller try another start
    return x, E


def _remez(x: np.ndarray, phi: float, l1: float, l2: float, n: int, iters: int = 20) -> Optional[np.ndarray]:
    i = np.arange(2 * n + 1)
    pts = 0.5 * (l1 + l2) - 0.5 * (l2 - l1) * np.cos(np.pi * i / (2 * n))
    sgn = (-1.0) ** i
    E = 0.0
    best, best_err = None, np.inf
    for _ in range(iters):
        xn, E = _levelled(x, pts, sgn, phi, n, E)
        if xn is None:
            break
        xc = _canonical(xn)
        if xc is None:
            break
        x = xc
        err = _true_err(x, phi, l1, l2)
        if err < best_err:
            best, best_err = x.copy(), err
        new = _extrema(x, phi, l1, l2, n)
        if new is None:
            break
        pts = new
        e = pair_phase(pts, *_split(x)) - phi
        sgn = np.sign(e)
        if np.ptp(np.abs(e)) <= 1e-6 * np.max(np.abs(e)):
            break
    return best


def _extrema(x: np.ndarray, phi: float, l1: float, l2: float, n: int) -> Optional[np.ndarray]:
    """2n+1 alternating extrema of the error on [l1, l2] (log-frequencies), or None."""
    lw = np.linspace(l1, l2, 200 * n + 1)
    e = pair_phase(lw, *_split(x)) - phi
    de = np.diff(e)
    inner = np.nonzero(de[:-1] * de[1:] <= 0)[0] + 1
    idx = np.concatenate([[0], inner, [len(e) - 1]])
    pts, vals = [], []
    h = lw[1] - lw[0]
    for k in idx:
        u = lw[k]
        if 0 < k < len(e) - 1:
            # vertex of the parabola through the three samples: the grid is only 1/200 of a cell
            den = e[k - 1] - 2 * e[k] + e[k + 1]
            if den != 0:
                u = lw[k] + 0.5 * h * (e[k - 1] - e[k + 1]) / den
        pts.append(u)
        vals.append(e[k])
    # one point per run of equal sign, the largest in magnitude
    sel_p, sel_v = [pts[0]], [vals[0]]
    for u, v in zip(pts[1:], vals[1:]):
        if np.sign(v) == np.sign(sel_v[-1]):
            if abs(v) > abs(sel_v[-1]):
                sel_p[-1], sel_v[-1] = u, v
        else:
            sel_p.append(u)
            sel_v.append(v)
    while len(sel_p) > 2 * n + 1:
        # drop the smaller end: the rest still alternates
        if abs(sel_v[0]) < abs(sel_v[-1]):
            sel_p.pop(0)
            sel_v.pop(0)
        else:
            sel_p.pop()
            sel_v.pop()
    if len(sel_p) != 2 * n + 1:
        return None
    return np.clip(np.array(sel_p), l1, l2)


def _slsqp(x0: np.ndarray, phi: float, l1: float, l2: float, n: int, cap: Optional[float]) -> Optional[np.ndarray]:
    """min t s.t. |error| <= t on a log grid, interlacing, optional gain cap (natural-log units)."""
    from scipy.optimize import minimize

    # The QP of each iteration grows as (grid points) x (2n)^2: above 20 pairs the grid stops at 400
    # points and the iterations at 30, which keeps order 64 to seconds (the error there is already
    # far below any measurement: 3e-7 deg at 32 pairs over three decades)
    lw = np.linspace(l1, l2, max(60, min(20 * n, 400)))
    e0 = float(np.max(np.abs(pair_phase(lw, *_split(x0)) - phi)))
    # t is scaled so that SLSQP works with numbers of order one
    scale = max(e0, 1e-12)

    def cons(y: np.ndarray) -> np.ndarray:
        x, t = y[:-1], y[-1] * scale
        e = pair_phase(lw, *_split(x)) - phi
        parts = [(t - e) / scale, (t + e) / scale, np.diff(x)]
        if cap is not None:
            parts.append(np.array([cap - _gain_range(x, l1, l2)]))
        return np.concatenate(parts)

    def cons_jac(y: np.ndarray) -> np.ndarray:
        x = y[:-1]
        dz, dp = _pair_phase_jac(lw, *_split(x))
        de = np.empty((len(lw), 2 * n))
        de[:, 0::2], de[:, 1::2] = dz, dp
        de /= scale
        ones = np.ones((len(lw), 1))
        rows = [np.hstack([-de, ones]), np.hstack([de, ones])]
        d = np.zeros((2 * n - 1, 2 * n + 1))
        k = np.arange(2 * n - 1)
        d[k, k], d[k, k + 1] = -1.0, 1.0
        rows.append(d)
        if cap is not None:
            ends = np.array([l1, l2])[:, None]
            xz, xp = _split(x)
            # d/da 0.5*log(e^{2a} + e^{2u}) = 1 / (1 + e^{2(u - a)})
            sz = 1.0 / (1.0 + np.exp(np.clip(2 * (ends - xz[None, :]), -700, 700)))
            sp = 1.0 / (1.0 + np.exp(np.clip(2 * (ends - xp[None, :]), -700, 700)))
            dg = np.zeros(2 * n + 1)
            dg[0:-1:2] = -(sz[1] - sz[0])
            dg[1:-1:2] = sp[1] - sp[0]
            rows.append(dg[None, :])
        return np.vstack(rows)

    y0 = np.concatenate([x0, [e0 / scale]])
    res = minimize(
        lambda y: y[-1],
        y0,
        jac=lambda y: np.r_[np.zeros(2 * n), 1.0],
        constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
        method="SLSQP",
        options={"maxiter": 100 if n <= 16 else 30, "ftol": 1e-12},
    )
    return _canonical(res.x[:-1])
