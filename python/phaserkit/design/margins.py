"""The loop gain (design step 4): the largest k for the loop k L(s) P(s) that keeps a phase margin,
a gain margin and the actuator's authority, from a measured or modelled plant response.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Callable, Optional, Tuple

import numpy as np

from .. import _validate as V
from ._arguments import check_band as _band

__all__ = ["LoopGain", "loop_gain"]


@dataclass(frozen=True)
class LoopGain:
    """The largest loop gain k for the loop k * L(s) * P(s), and the margins it leaves.

    Attributes
    ----------
    gain : min(gain_margin_limit, gain_authority_limit).
    limited_by : "margin", "authority", or "data" when the margins still hold but the gain
        crossover would leave the frequencies of the response (extend the data to go further).
    gain_margin_limit : largest k (from small gains up) keeping phase margin >= margin_deg and
        gain margin > 1 on the response given.
    gain_authority_limit : largest k keeping reference_amplitude * max |k L / (1 + k L P)| <=
        authority (inf without an authority).
    phase_margin_deg, crossover_hz : the smallest phase margin at gain `gain` and where.
    gain_margin_db, phase_crossover_hz : the smallest gain margin at `gain` and where (inf when
        the phase never reaches -180 deg on the data).
    command_peak : reference_amplitude * max |k L / (1 + k L P)|, the actuator amplitude needed.
    """

    gain: float
    limited_by: str
    gain_margin_limit: float
    gain_authority_limit: float
    phase_margin_deg: float
    crossover_hz: float
    gain_margin_db: float
    phase_crossover_hz: float
    command_peak: float
    margin_deg: float
    authority: Optional[float]


def _is_model(m: Any) -> bool:
    return hasattr(m, "linear_freqresp") or hasattr(m, "freqresp") or callable(m)


def _model_resp(m: Any, f: np.ndarray) -> np.ndarray:
    """Complex response at f (Hz) of a modelled system, whatever its library's convention."""
    mod = type(m).__module__.split(".")[0]
    if mod == "control":
        # python-control systems are called with the complex frequency s (rad/s)
        return np.asarray(m(2j * np.pi * f), dtype=complex).ravel()
    if mod == "scipy":
        # scipy.signal.lti.freqresp takes w in rad/s and returns (w, H)
        return np.asarray(m.freqresp(w=2 * np.pi * f)[1], dtype=complex)
    if hasattr(m, "linear_freqresp"):
        return np.asarray(m.linear_freqresp(f), dtype=complex)
    if hasattr(m, "freqresp"):
        return np.asarray(m.freqresp(f), dtype=complex)
    return np.asarray(m(f), dtype=complex)


def _plant_arrays(plant_response: Any, f_hz: Any) -> Tuple[np.ndarray, np.ndarray]:
    if isinstance(plant_response, tuple) and len(plant_response) == 2:
        f, h = plant_response
    elif hasattr(plant_response, "f_hz") and hasattr(plant_response, "response"):
        f, h = plant_response.f_hz, plant_response.response
    elif _is_model(plant_response):
        if f_hz is None:
            raise ValueError("f_hz: needed to evaluate a modelled plant response (a callable, a Plant or an LTI model)")
        f = V.as_1d(f_hz, "f_hz")
        h = _model_resp(plant_response, f)
    else:
        raise TypeError(
            "plant_response: expected a FrequencyResponse-like object (f_hz, response), a (f_hz, H) tuple, a callable or a Plant"
        )
    f = V.as_1d(f, "plant_response.f_hz", min_len=2)
    h = np.asarray(h, dtype=complex).ravel()
    if h.shape != f.shape:
        raise ValueError(f"plant_response: response has shape {h.shape}, f_hz has {f.shape}")
    V.check_finite(np.abs(h), "plant_response.response")
    if np.any(f <= 0):
        raise ValueError("plant_response.f_hz: frequencies must be > 0")
    o = np.argsort(f)
    return f[o], h[o]


def _phaser_resp(phaser: Any, f: np.ndarray) -> np.ndarray:
    if phaser is None:
        return np.ones(len(f), complex)
    if _is_model(phaser):
        return _model_resp(phaser, f)
    arr = np.asarray(phaser, dtype=complex)
    if arr.shape != f.shape:
        raise ValueError(f"phaser: expected an object with freqresp(f_hz), a callable or {f.shape} responses")
    return arr


def _crossings(y: np.ndarray, level: float) -> np.ndarray:
    """Fractional indices where y crosses `level` (linear interpolation)."""
    d = y - level
    i = np.nonzero((d[:-1] > 0) != (d[1:] > 0))[0]
    return i + d[i] / (d[i] - d[i + 1])


def _margins(k: float, f: np.ndarray, G: np.ndarray):
    lf = np.log(f)
    lg = np.log(np.abs(G)) + np.log(k)
    ph = np.degrees(np.unwrap(np.angle(G)))
    pm, fc = np.inf, np.nan
    for c in _crossings(lg, 0.0):
        i = int(c)
        t = c - i
        p = ph[i] + t * (ph[min(i + 1, len(ph) - 1)] - ph[i])
        # the phase is unwrapped from the principal value at the lowest frequency, so that a
        # phase beyond -180 deg (an unstable crossing) gives a negative margin
        m = p + 180.0
        if m < pm:
            pm, fc = m, float(np.exp(lf[i] + t * (lf[min(i + 1, len(lf) - 1)] - lf[i])))
    gm, fp = np.inf, np.nan
    lo, hi = np.floor((ph.min() + 180) / 360), np.ceil((ph.max() + 180) / 360)
    for j in np.arange(lo, hi + 1):
        for c in _crossings(ph, -180.0 + 360.0 * j):
            i = int(c)
            t = c - i
            g = lg[i] + t * (lg[min(i + 1, len(lg) - 1)] - lg[i])
            v = -g * 20 / np.log(10)
            if v < gm:
                gm, fp = v, float(np.exp(lf[i] + t * (lf[min(i + 1, len(lf) - 1)] - lf[i])))
    # the loop must be below unit gain at the top of the data, or no margin can be claimed
    top_ok = lg[-1] < 0
    return pm, fc, gm, fp, top_ok


def _authority(authority: Any) -> Optional[float]:
    """The command amplitude allowed: a number, or a saturation (lo, hi) around zero."""
    if authority is None:
        return None
    if isinstance(authority, (tuple, list, np.ndarray)):
        if len(authority) != 2:
            raise ValueError(f"authority: expected a number or a saturation (lo, hi), got {len(authority)} values")
        lo, hi = V.real(authority[0], "authority[0]"), V.real(authority[1], "authority[1]")
        if not lo < 0 < hi:
            raise ValueError(f"authority: a saturation (lo, hi) must satisfy lo < 0 < hi, got ({lo!r}, {hi!r})")
        # a command symmetric about zero saturates at the nearer limit
        return min(-lo, hi)
    return V.positive(authority, "authority")


def loop_gain(
    plant_response: Any,
    phaser: Any = None,
    margin_deg: float = 45.0,
    authority: Optional[float] = None,
    *,
    reference_amplitude: float = 1.0,
    band_hz: Optional[Tuple[float, float]] = None,
    f_hz: Any = None,
) -> LoopGain:
    """Largest loop gain keeping a phase margin and the actuator's authority (paper, step 4).

    The loop is u = k L (r - y), y = P u. From a measured or modelled response of P, the gain
    limit for stability is the largest k, growing from small gains, for which every gain
    crossover of k L P has a phase margin >= `margin_deg`, every phase crossover a gain margin
    > 0 dB, and the loop gain is below one at the highest frequency of the data (an open-loop
    stable plant is assumed: the data cannot show unstable poles). The authority limit is the
    largest k for which the command stays within `authority` for a reference of amplitude
    `reference_amplitude` at every frequency of the data (or of `band_hz`):
    reference_amplitude * |k L / (1 + k L P)| <= authority.

    Parameters
    ----------
    plant_response : `identify.FrequencyResponse`-like (``f_hz``, ``response``), a ``(f_hz, H)``
        tuple, or a model: a callable ``H(f_hz)``, a `Plant` (its ``linear_freqresp``), an object
        with ``freqresp(f_hz)`` (a `Phaser`), a python-control system or a `scipy.signal.lti`.
    phaser : a model as above (a `Phaser`, `PDDesign`, a python-control system, ...), or None (1).
    margin_deg : required phase margin, in (0, 180) degrees.
    authority : the largest command amplitude the actuator allows (same units as u), a
        saturation (lo, hi) with lo < 0 < hi (the nearer limit counts), or None.
    f_hz : frequencies for a modelled plant; by default three decades either side of the
        phaser's band (below the plant's Nyquist frequency when it has an ``fs``).

    Example
    -------
    >>> import numpy as np
    >>> f = np.geomspace(0.01, 100, 400)
    >>> P = 1 / (1 + 1j * f / 1.0) ** 3
    >>> lg = loop_gain((f, P), None, margin_deg=45)
    >>> bool(abs(lg.phase_margin_deg - 45) < 0.5)
    True
    """
    if f_hz is None and not hasattr(plant_response, "f_hz") and not isinstance(plant_response, tuple):
        band = getattr(phaser, "band_hz", None)
        if band is not None:
            # a modelled plant: three decades either side of the phaser's band, below Nyquist
            hi = band[1] * 1e3
            fs = getattr(plant_response, "fs", None)
            if isinstance(fs, numbers.Real) and float(fs) > 0:
                hi = min(hi, 0.49 * float(fs))
            f_hz = np.geomspace(band[0] * 1e-3, hi, 3000)
    f, P = _plant_arrays(plant_response, f_hz)
    md = V.real(margin_deg, "margin_deg")
    if not 0 < md < 180:
        raise ValueError(f"margin_deg: must lie in (0, 180) degrees, got {md!r}")
    ua = _authority(authority)
    ra = V.positive(reference_amplitude, "reference_amplitude")
    L = _phaser_resp(phaser, f)
    G = L * P
    if np.any(np.abs(G) == 0):
        raise ValueError("plant_response: the loop response is zero at some frequency")
    sel = np.ones(len(f), bool)
    if band_hz is not None:
        b = _band(band_hz)
        sel = (f >= b[0]) & (f <= b[1])
        if not sel.any():
            raise ValueError(f"band_hz: no frequency of the response lies in {b}")

    def margin_ok(k: float) -> bool:
        pm, _, gm, _, top = _margins(k, f, G)
        return bool(top and pm >= md and gm > 0)

    def command(k: float) -> float:
        return float(ra * np.max(np.abs(k * L[sel] / (1 + k * G[sel]))))

    def auth_ok(k: float) -> bool:
        return ua is None or command(k) <= ua

    mags = np.abs(G)
    grid = np.geomspace(1e-3 / mags.max(), 1e3 / mags.min(), 600)

    def limit(ok: Callable[[float], bool]) -> float:
        prev = None
        for k in grid:
            if not ok(k):
                if prev is None:
                    return 0.0
                a, c = np.log(prev), np.log(k)
                for _ in range(60):
                    m = 0.5 * (a + c)
                    if ok(np.exp(m)):
                        a = m
                    else:
                        c = m
                return float(np.exp(a))
            prev = k
        return float(grid[-1]) if ok is not auth_ok else np.inf

    k_m = limit(margin_ok)
    k_a = np.inf if ua is None else limit(auth_ok)
    k = min(k_m, k_a)
    by = "margin" if k_m <= k_a else "authority"
    if by == "margin" and k_m > 0:
        # just above the limit: did a margin fail, or did the crossover leave the data?
        pm1, _, gm1, _, top1 = _margins(k_m * (1 + 1e-6), f, G)
        if pm1 >= md and gm1 > 0 and not top1:
            by = "data"
    pm, fc, gm, fp, _ = _margins(k, f, G) if k > 0 else (np.inf, np.nan, np.inf, np.nan, True)
    return LoopGain(float(k), by, k_m, float(k_a), float(pm), float(fc), float(gm), float(fp),
                    command(k) if k > 0 else 0.0, md, ua)
