"""Streaming phasers: fixed SOS cascades, variable (amplitude-scheduled) phasers, FIR-Hilbert and
PD phasers.

Every class here follows one streaming contract: ``process(x, out=None)`` filters a block and
carries the state across calls (any chunking of the input gives the same output),
``process_sample(u)`` is the fast one-sample path, ``reset()`` returns to the initial state,
``state()`` / ``set_state(s)`` copy the memory out and in, and instances pickle with their
state. Heavy calls release the GIL and borrow the numpy buffer.

Conventions: positive ``phi`` is a phase LEAD of the output over the input; amplitude is half of
peak-to-peak (the paper's Tables I and II are peak-to-peak: halve them); second-order sections
in scipy's ``(n, 6)`` layout ``[b0, b1, b2, a0, a1, a2]``, normalised by ``a0`` on construction.
See docs/filters.md for the estimators, the section structure and the measurements.
"""

from __future__ import annotations

import numbers
from typing import Any, Optional, Sequence

import numpy as np

from . import _native
from ._validate import real_dtype, as_1d, as_2d, integer, out_buffer, phi_deg as _phi_deg, positive, real

__all__ = ["SosFilter", "VariablePhaser", "HilbertPhaser", "PDPhaser", "ESTIMATORS", "INTERPS", "STRUCTURES", "WINDOWS"]
# A masked array's fast path would read the values under its mask (checked as an exact type
# first: an isinstance test of a plain ndarray against np.ma costs a one-sample call ~0.1 us).
_MASKED = np.ma.MaskedArray

#: Amplitude estimators accepted by the variable phasers.
ESTIMATORS = ("instantaneous", "peak", "reversal")
#: Interpolation modes of `VariablePhaser`.
INTERPS = ("linear", "poly", "step")
#: Section structures of `VariablePhaser` (docs/filters.md has the measurement behind the default).
STRUCTURES = ("df1", "df2", "tdf2")
#: Named windows of `HilbertPhaser` (also ``("kaiser", beta)`` or an array of length numtaps).
WINDOWS = ("hamming", "hann", "blackman", "boxcar")

# Default release time of the "peak" estimator, in seconds.
_DEFAULT_RELEASE_S = 1.0
# Default reversal threshold, as a fraction of the largest designed amplitude: large enough to
# ignore quantisation-level chatter, small enough to see loops far below the smallest design.
_DEFAULT_HYSTERESIS_FRACTION = 0.01


def _choice(value: Any, name: str, allowed: Sequence[str]) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected a string, one of {', '.join(map(repr, allowed))}; got {type(value).__name__}")
    if value not in allowed:
        raise ValueError(f"{name}: must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


class _Streaming:
    """Shared streaming face over a private native object ``self._native``."""

    _native: Any
    _args: dict
    #: the keyword arguments `_build` takes (what a pickle must hold)
    _ARGS: tuple = ()

    def process(self, x: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Filter a block of samples, carrying the state across calls.

        Parameters
        ----------
        x : array_like, shape (N,)
            Input samples (finite).
        out : ndarray, shape (N,), optional
            Writeable C-contiguous float64 buffer for the output.

        Returns
        -------
        ndarray, shape (N,)
            The output (``out`` itself when given).

        Raises
        ------
        ValueError
            If `x` holds NaN or Inf (naming the first index); the state is then unchanged.
        """
        if type(x) is not np.ndarray and isinstance(x, _MASKED):
            x = as_1d(x, "x", finite=False)
        try:
            # Fast path, one native call: a float or a C-contiguous float64 1-D array goes
            # straight to Rust, which checks `out` and finiteness before touching the state.
            # Anything else raises TypeError there: coerce, check and call again.
            return self._native.process(x, out)  # type: ignore[no-any-return]
        except TypeError:
            pass
        except ValueError:
            # Native refuses out=x (two distinct buffers needed); copy below. Others are real.
            # (numpy says empty views share no memory; the native borrow check may still see one)
            if out is None or not isinstance(out, np.ndarray) or not (out.size == 0 or np.may_share_memory(x, out)):
                raise
        a = as_1d(x, "x", finite=False)
        buf = out_buffer(out, a.shape[0])
        if buf is not None and (buf.size == 0 or np.may_share_memory(a, buf)):
            a = a.copy()  # in place (out=x): read from a copy
        return self._native.process(a, buf)  # type: ignore[no-any-return]

    def process_sample(self, u: float) -> float:
        """Filter one sample and return one output (the low-latency path for control loops).

        Any real scalar: a Python float or a numpy floating scalar goes straight to the native
        call (the same cost for ``np.float64`` as for ``float``); others (ints, fractions) are
        checked and converted first.

        Examples
        --------
        >>> f = SosFilter([[0.5, 0.5, 0.0, 1.0, 0.0, 0.0]])
        >>> f.process_sample(1.0), f.process_sample(np.float32(1.0))
        (0.5, 1.0)
        """
        try:
            return self._native.process_sample(u)  # type: ignore[no-any-return]
        except TypeError:
            pass  # not a floating scalar: checked below (outside the handler: no chained traceback)
        return self._native.process_sample(real(u, "u"))  # type: ignore[no-any-return]

    def reset(self) -> None:
        """Back to the initial state (zero memory, initial amplitude estimate)."""
        self._native.reset()

    def state(self) -> np.ndarray:
        """A copy of the memory (a flat float64 array; see the class notes for the layout)."""
        return np.asarray(self._native.state())

    def set_state(self, s: Any) -> None:
        """Restore a memory returned by `state` (validated; a bad one leaves the state as it was).

        Each value is held to a limit derived from the coefficients, so that every later output
        stays finite; a refusal states it (docs/filters.md, "What `set_state` accepts").
        """
        self._native.set_state(as_1d(np.ravel(real_dtype(s, "state")), "state"))

    def __copy__(self) -> Any:
        # A native clone: rebuilding from the constructor arguments, as a pickle round trip
        # does, redoes the design tables' checks for nothing.
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._native = self._native.copy()
        return new

    def __deepcopy__(self, memo: dict) -> Any:
        # The other attributes (constructor arguments, delay) are never changed after
        # construction, so sharing them is a deep copy.
        return self.__copy__()

    def __getstate__(self) -> dict:
        return {"args": self._args, "state": self.state()}

    def __setstate__(self, d: dict) -> None:
        # a pickle is data from outside: check its layout before building anything
        name = type(self).__name__
        if not isinstance(d, dict) or set(d) != {"args", "state"}:
            got = sorted(map(str, d)) if isinstance(d, dict) else type(d).__name__
            raise ValueError(f"state: a {name} pickle holds a dict with keys 'args' and 'state', got {got}")
        args = d["args"]
        if not isinstance(args, dict):
            raise ValueError(f"state: the 'args' of a {name} pickle must be a dict, got {type(args).__name__}")
        expected = set(self._ARGS)
        if set(args) != expected:
            missing, extra = sorted(expected - set(args)), sorted(map(str, set(args) - expected))
            raise ValueError(f"state: the 'args' of a {name} pickle are wrong (missing {missing}, unexpected {extra})")
        self._build(**args)
        self.set_state(d["state"])

    def _build(self, **kwargs: Any) -> None:  # pragma: no cover - every concrete filter defines it
        # Each subclass builds its native object from its constructor arguments (used by pickling).
        raise TypeError(f"{type(self).__name__}: a streaming filter class must define _build")

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self._args.items() if not isinstance(v, np.ndarray))
        return f"{type(self).__name__}({inner})"


class SosFilter(_Streaming):
    """A fixed cascade of second-order sections, streaming; equals ``scipy.signal.sosfilt``.

    Parameters
    ----------
    sos : array_like, shape (n, 6)
        Rows ``[b0, b1, b2, a0, a1, a2]`` (scipy's layout and sign: y = b0 x0 + b1 x1 + b2 x2
        - a1 y1 - a2 y2). Each row is normalised by its ``a0``, which must not be 0.

    Notes
    -----
    Runs in transposed direct form II with scipy's order of operations; ``state()`` has shape
    (n, 2) and is scipy's ``zi``/``zf``. States below 1e-280 are flushed to zero so that a
    decaying input never reaches the slow subnormal range.

    Examples
    --------
    >>> import numpy as np
    >>> f = SosFilter([[0.2, 0.4, 0.2, 1.0, -0.5, 0.3]])
    >>> y = f.process(np.ones(4))
    >>> y.shape
    (4,)
    """

    _ARGS = ("sos",)

    def __init__(self, sos: Any) -> None:
        self._build(sos=sos)

    def _build(self, **kw: Any) -> None:
        a = as_2d(kw["sos"], "sos", cols=6, finite=True)
        if a.shape[0] == 0:
            raise ValueError("sos: expected shape (n, 6) with n >= 1, got (0, 6)")
        self._native = _native.SosFilter(np.ascontiguousarray(a.ravel()))
        self._args = {"sos": a.copy()}

    @property
    def sos(self) -> np.ndarray:
        """The normalised sections (a0 = 1), shape (n, 6), a copy."""
        return np.asarray(self._native.sos()).reshape(-1, 6)

    @property
    def n_sections(self) -> int:
        return int(self._native.n_sections)

    def state(self) -> np.ndarray:
        """A copy of scipy's ``zi`` for this cascade, shape (n_sections, 2)."""
        return np.asarray(self._native.state()).reshape(-1, 2)

    def set_state(self, s: Any) -> None:
        """Set the (n_sections, 2) state (e.g. scipy's ``sosfilt_zi(sos) * x0``)."""
        a = as_1d(np.ravel(real_dtype(s, "state")), "state")
        if a.size != 2 * self.n_sections:
            raise ValueError(f"state: expected shape ({self.n_sections}, 2), got {a.shape}")
        super().set_state(a)


def _estimator_args(
    estimator: Any,
    amplitudes: Optional[np.ndarray],
    fs: Any,
    attack_s: Any,
    release_s: Any,
    hysteresis: Any,
    initial_amplitude: Any,
) -> dict:
    """Validate the estimator options and fill in the defaults (as plain floats)."""
    est = _choice(estimator, "estimator", ESTIMATORS)
    fs_v = None if fs is None else positive(fs, "fs")
    if est == "peak" and fs_v is None:
        raise ValueError("fs: the 'peak' estimator needs fs (Hz) to turn attack_s/release_s into samples")
    att = 0.0 if attack_s is None else positive(attack_s, "attack_s", allow_zero=True)
    rel = _DEFAULT_RELEASE_S if release_s is None else positive(release_s, "release_s", allow_zero=True)
    top = float(amplitudes[-1]) if amplitudes is not None and amplitudes.size else 0.0
    hyst = _DEFAULT_HYSTERESIS_FRACTION * abs(top) if hysteresis is None else positive(hysteresis, "hysteresis", allow_zero=True)
    if initial_amplitude is None:
        init = float(amplitudes[0]) if amplitudes is not None and amplitudes.size else 0.0
        init = max(init, 0.0)
    else:
        init = positive(initial_amplitude, "initial_amplitude", allow_zero=True)
    return {"estimator": est, "fs": fs_v, "attack_s": att, "release_s": rel, "hysteresis": hyst, "initial_amplitude": init}


def _sos_table(sos_table: Any, m: int) -> np.ndarray:
    """(m, n, 6) float64 from an array or a sequence of (n_j, 6) designs; checks equal n_j."""
    if isinstance(sos_table, np.ndarray) and sos_table.ndim == 3:
        designs = list(sos_table)
    elif isinstance(sos_table, (list, tuple)) or (isinstance(sos_table, np.ndarray) and sos_table.dtype == object):
        designs = list(sos_table)
    else:
        a = np.asarray(sos_table)
        raise ValueError(f"sos_table: expected shape (m, n_sections, 6), got {a.shape}")
    if len(designs) != m:
        raise ValueError(f"sos_table: expected {m} designs (one per amplitude), got {len(designs)}")
    rows = [as_2d(d, f"sos_table[{j}]", cols=6, finite=True) for j, d in enumerate(designs)]
    n0 = rows[0].shape[0]
    for j, r in enumerate(rows):
        if r.shape[0] != n0:
            raise ValueError(
                f"sos_table[{j}]: every design needs the same number of sections; design 0 has {n0}, "
                f"design {j} has {r.shape[0]}"
            )
    if n0 == 0:
        raise ValueError("sos_table: designs need at least one section, got 0")
    return np.ascontiguousarray(np.stack(rows))


class VariablePhaser(_Streaming):
    """A variable phaser: per sample, estimate the input amplitude, interpolate the designs, filter.

    Parameters
    ----------
    amplitudes : array_like, shape (m,)
        Strictly increasing amplitudes x_1 < ... < x_m (half of peak-to-peak, >= 0) at which the
        designs hold. The paper's tables give peak-to-peak values: halve them.
    sos_table : array_like, shape (m, n_sections, 6)
        One cascade per amplitude, scipy's layout, the same number of sections in each, with
        sections paired across designs (section k of every design describes the same pole pair).
        Every denominator must be stable.
    estimator : {"reversal", "peak", "instantaneous"}
        How the amplitude x(t) of the phaser's input is estimated (docs/filters.md):
        ``"instantaneous"`` |u(t)| (the paper's eq. 25 reading); ``"peak"`` half the distance of
        an upper and a lower envelope with `attack_s` and `release_s` (needs `fs`);
        ``"reversal"`` half the distance between the last two input reversals (the size of the
        current Preisach minor loop), a reversal being confirmed once the input has moved back by
        more than `hysteresis`.
    interp : {"linear", "poly", "step"}
        ``"linear"``: piecewise-linear in each normalised coefficient (stable by construction).
        ``"poly"``: least-squares polynomial of degree ``min(poly_degree, m - 1)`` in x of each
        section's direct-form coefficients (the paper's eq. 25 form), checked for stability over
        [x_1, x_m]. ``"step"``: the nearest lower design (x_j <= x); with two designs and the
        instantaneous estimator this is the two-level phaser of eq. (6) switching at |r| = x_2.
        In every mode x is clamped to [x_1, x_m].
    fs : float, optional
        Sample rate in Hz (needed by ``"peak"``).
    attack_s, release_s : float, optional
        Envelope time constants of ``"peak"`` in seconds (defaults 0, i.e. instant attack, and 1 s).
    initial_amplitude : float, optional
        Estimate before the input has shown one (default x_1).
    poly_degree : int
        Degree of the ``"poly"`` fit (default 2, as in eq. 25).
    hysteresis : float, optional
        Reversal threshold of ``"reversal"`` in input units (default 1% of x_m).
    structure : {"df1", "df2", "tdf2"}
        Section structure. Direct form I (default) adds no transient of its own when the
        coefficients change (a held steady state stays exact); all three run through the same
        vectorised block kernels, at about the same speed (benches/bench_kernels.py); direct form II
        stays closer to the quasi-static output when the coefficients sweep within each period
        (the instantaneous estimator); transposed direct form II (scipy's) is kept for
        comparison. docs/filters.md has the measurement.

    Attributes
    ----------
    amplitude : float
        The current amplitude estimate (before clamping).

    Notes
    -----
    ``state()`` is a flat array: 5 estimator values (estimate, two tracking values, direction,
    started flag), then (x1, x2, y1, y2) per section.

    Examples
    --------
    >>> import numpy as np
    >>> lo = [[0.9, -0.8, 0.0, 1.0, -0.85, 0.0]]
    >>> hi = [[0.8, -0.7, 0.0, 1.0, -0.75, 0.0]]
    >>> vp = VariablePhaser([0.5, 2.0], [lo, hi], estimator="instantaneous")
    >>> y = vp.process(np.sin(np.linspace(0, 20, 200)))
    >>> bool(abs(vp.amplitude - abs(np.sin(20.0))) < 1e-12)
    True
    """

    _ARGS = ("amplitudes", "sos_table", "estimator", "interp", "fs", "attack_s", "release_s", "initial_amplitude",
             "poly_degree", "hysteresis", "structure")

    def __init__(
        self,
        amplitudes: Any,
        sos_table: Any,
        *,
        estimator: str = "reversal",
        interp: str = "linear",
        fs: Optional[float] = None,
        attack_s: Optional[float] = None,
        release_s: Optional[float] = None,
        initial_amplitude: Optional[float] = None,
        poly_degree: int = 2,
        hysteresis: Optional[float] = None,
        structure: str = "df1",
    ) -> None:
        self._build(
            amplitudes=amplitudes,
            sos_table=sos_table,
            estimator=estimator,
            interp=interp,
            fs=fs,
            attack_s=attack_s,
            release_s=release_s,
            initial_amplitude=initial_amplitude,
            poly_degree=poly_degree,
            hysteresis=hysteresis,
            structure=structure,
        )

    def _build(self, **kw: Any) -> None:
        amps = as_1d(kw["amplitudes"], "amplitudes", min_len=1)
        table = _sos_table(kw["sos_table"], amps.shape[0])
        interp = _choice(kw["interp"], "interp", INTERPS)
        structure = _choice(kw["structure"], "structure", STRUCTURES)
        # the fit's degree is min(poly_degree, m - 1): clamped here, so that any int fits the native one
        degree = min(integer(kw["poly_degree"], "poly_degree", minimum=0), max(amps.shape[0] - 1, 0))
        e = _estimator_args(
            kw["estimator"], amps, kw["fs"], kw["attack_s"], kw["release_s"], kw["hysteresis"], kw["initial_amplitude"]
        )
        self._native = _native.VariablePhaser(
            amps,
            table.ravel(),
            table.shape[1],
            interp,
            degree,
            e["estimator"],
            e["fs"],
            e["attack_s"],
            e["release_s"],
            e["hysteresis"],
            e["initial_amplitude"],
            structure,
        )
        self._args = dict(kw)
        self._args["amplitudes"] = amps.copy()
        self._args["sos_table"] = table.copy()
        self.amplitudes = amps.copy()
        self.amplitudes.flags.writeable = False
        self.n_sections = int(table.shape[1])
        self.interp = interp
        self.estimator = e["estimator"]
        self.structure = structure

    @property
    def amplitude(self) -> float:
        """The current amplitude estimate of the input (half peak-to-peak, not clamped)."""
        return float(self._native.amplitude)

    @property
    def sos_table(self) -> np.ndarray:
        """The normalised designs, shape (m, n_sections, 6), a copy."""
        m = self.amplitudes.shape[0]
        return np.stack([np.asarray(self._native.design(j)).reshape(-1, 6) for j in range(m)])


def _phi_schedule(phi_deg: Any, amplitudes: Any) -> tuple:
    """(amplitudes array (possibly empty), phi_deg array) validated."""
    if amplitudes is None:
        if isinstance(phi_deg, numbers.Real) and not isinstance(phi_deg, bool):
            return np.zeros(0), np.array([_phi_deg(phi_deg)])
        p = as_1d(phi_deg, "phi_deg")
        if p.shape[0] != 1:
            raise ValueError(f"phi_deg: a scalar is needed when amplitudes is None, got shape {p.shape}")
        return np.zeros(0), np.array([_phi_deg(float(p[0]))])
    amps = as_1d(amplitudes, "amplitudes", min_len=1)
    if callable(phi_deg):
        # A law phi(amplitude) in degrees, sampled on the grid (interpolated between points).
        vals = []
        for i, a in enumerate(amps):
            v = phi_deg(float(a))
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"phi_deg: the callable returned {type(v).__name__} at amplitudes[{i}] = {a!r}; expected a number (degrees)")
            vals.append(float(v))
        phi_deg = np.array(vals)
    if isinstance(phi_deg, numbers.Real) and not isinstance(phi_deg, bool):
        p = np.full(amps.shape[0], _phi_deg(phi_deg))
    else:
        p = as_1d(phi_deg, "phi_deg")
        if p.shape[0] != amps.shape[0]:
            raise ValueError(f"phi_deg: expected shape ({amps.shape[0]},) like amplitudes, got {p.shape}")
        for i, v in enumerate(p):
            if not -90.0 < v < 90.0:
                raise ValueError(f"phi_deg[{i}]: must lie in (-90, 90) degrees, got {v!r}")
    return amps, np.ascontiguousarray(p)


# Longest FIR accepted (numtaps multiply-adds per sample; a design's report evaluates thousands of
# frequencies), refused before allocating anything. Defined here only: phaserkit.design's Hilbert
# designs check the same limits.
MAX_NUMTAPS = 100_001
# Kaiser's beta above this overflows the Bessel function I0 (every weight would be NaN).
MAX_KAISER_BETA = 700.0


def _window(window: Any, numtaps: int) -> np.ndarray:
    if isinstance(window, str):
        name = _choice(window, "window", WINDOWS + ("hanning", "rectangular"))
        if name == "hamming":
            return np.hamming(numtaps)
        if name in ("hann", "hanning"):
            # np.hanning is zero at both ends; those taps would be wasted, so use the L + 2 points
            # inside (scipy's hann(L + 2)[1:-1] convention) to keep all L taps effective.
            return np.hanning(numtaps + 2)[1:-1]
        if name == "blackman":
            return np.blackman(numtaps + 2)[1:-1]
        return np.ones(numtaps)
    if isinstance(window, tuple) and len(window) == 2 and window[0] == "kaiser":
        beta = real(window[1], "window[1] (kaiser beta)")
        if not abs(beta) <= MAX_KAISER_BETA:
            # I0(beta) overflows beyond: every weight would be NaN
            raise ValueError(f"window[1] (kaiser beta): must satisfy |beta| <= {MAX_KAISER_BETA}, got {beta!r}")
        return np.kaiser(numtaps, beta)
    w = as_1d(window, "window")
    if w.shape[0] != numtaps:
        raise ValueError(f"window: expected shape ({numtaps},) like numtaps, got {w.shape}")
    return w


class HilbertPhaser(_Streaming):
    """FIR-Hilbert phaser (paper Section VI-A): a lead of phi over the input delayed by D samples.

    y[n] = cos(phi) u[n - D] + sin(phi) (g * u)[n], with g = -w * h, h the ideal Hilbert taps of
    eq. (12) centred at D = (L - 1) / 2 and w a window. The Hilbert transformer maps cos to sin
    (a quarter-period lag), so the paper's eq. (9) with +H[u] is a lag; the minus sign here makes
    positive phi a lead.

    Parameters
    ----------
    phi_deg : float, array_like or callable
        Phase lead in degrees, in (-90, 90); an array (one per amplitude) makes phi follow the
        amplitude estimate (piecewise-linear, clamped at the ends); a callable phi(a) in degrees
        is sampled on `amplitudes`.
    numtaps : int
        Odd filter length L >= 3.
    window : str, ("kaiser", beta) or array_like
        ``"hamming"`` (default), ``"hann"``, ``"blackman"``, ``"boxcar"``, a Kaiser window, or L
        weights. Hann and Blackman use their L interior points (no zero end taps).
    amplitudes : array_like, optional
        Amplitude grid (half peak-to-peak) for an amplitude-dependent phi.
    estimator, fs, attack_s, release_s, hysteresis, initial_amplitude
        As for `VariablePhaser` (used only with `amplitudes`).

    Attributes
    ----------
    delay : int
        D = (numtaps - 1) / 2; the output leads u[n - D] by phi.

    Examples
    --------
    >>> import numpy as np
    >>> h = HilbertPhaser(30.0, 41)
    >>> n = np.arange(2000)
    >>> y = h.process(np.cos(2 * np.pi * n / 25))
    >>> h.delay
    20
    """

    _ARGS = ("phi_deg", "numtaps", "window", "amplitudes", "estimator", "fs", "attack_s", "release_s", "hysteresis",
             "initial_amplitude")

    def __init__(
        self,
        phi_deg: Any,
        numtaps: int,
        *,
        window: Any = "hamming",
        amplitudes: Any = None,
        estimator: str = "reversal",
        fs: Optional[float] = None,
        attack_s: Optional[float] = None,
        release_s: Optional[float] = None,
        hysteresis: Optional[float] = None,
        initial_amplitude: Optional[float] = None,
    ) -> None:
        self._build(
            phi_deg=phi_deg,
            numtaps=numtaps,
            window=window,
            amplitudes=amplitudes,
            estimator=estimator,
            fs=fs,
            attack_s=attack_s,
            release_s=release_s,
            hysteresis=hysteresis,
            initial_amplitude=initial_amplitude,
        )

    def _build(self, **kw: Any) -> None:
        L = integer(kw["numtaps"], "numtaps", minimum=3)
        if L > MAX_NUMTAPS:
            raise ValueError(f"numtaps: must be an odd integer in [3, {MAX_NUMTAPS}], got {L}")
        if L % 2 == 0:
            raise ValueError(f"numtaps: must be odd (the taps are centred on D = (L - 1) / 2), got {L}")
        amps, phis = _phi_schedule(kw["phi_deg"], kw["amplitudes"])
        w = np.ascontiguousarray(_window(kw["window"], L), dtype=np.float64)
        e = _estimator_args(
            kw["estimator"], amps if amps.size else None, kw["fs"], kw["attack_s"], kw["release_s"],
            kw["hysteresis"], kw["initial_amplitude"],
        )
        self._native = _native.HilbertPhaser(
            w, amps, phis, e["estimator"] if amps.size else None, e["fs"], e["attack_s"], e["release_s"],
            e["hysteresis"], e["initial_amplitude"],
        )
        self._args = dict(kw)
        if callable(kw["phi_deg"]):
            self._args["phi_deg"] = phis.copy()  # the sampled law: a callable may not pickle
        self.numtaps = L
        self.delay = int(self._native.delay)
        self.window = w
        self.phi_deg = phis if amps.size else float(phis[0])
        self.amplitudes = amps if amps.size else None

    @property
    def amplitude(self) -> float:
        """The current amplitude estimate (0 for a fixed phi)."""
        return float(self._native.amplitude)

    @property
    def taps(self) -> np.ndarray:
        """The quadrature FIR g (length numtaps), lag k at index k."""
        return np.asarray(self._native.quadrature_taps())


# PDPhaser: f0_hz and rolloff_hz at least this fraction of fs (and rolloff_hz at most fs / it);
# beyond, the discrete derivative's coefficients and the exact weights overflow or round to nothing.
_PD_MIN_RATIO = 1e-12


class PDPhaser(_Streaming):
    """PD phaser (paper eqs. 13-15): y = alpha u + beta d, d a band-limited derivative of u.

    The paper's form is alpha = cos(phi), beta = sin(phi) / w0 (w0 = 2 pi f0_hz): exact for a
    sinusoid at f0 with an ideal derivative. Here the derivative is D(s) = s / (1 + s / w_r)
    with w_r = 2 pi rolloff_hz, discretised by the bilinear transform (no prewarping). With
    ``exact=True`` (default) the weights absorb the roll-off and discretisation at f0, so the
    response at f0 is exactly exp(j phi): unit gain, lead phi. ``exact=False`` keeps the paper's
    weights.

    Parameters
    ----------
    phi_deg : float, array_like or callable
        Lead in degrees in (-90, 90); an array (one per amplitude) follows the amplitude estimate;
        a callable phi(a) in degrees is sampled on `amplitudes`.
    f0_hz : float
        The operating frequency, in (0, fs / 2).
    fs : float
        Sample rate in Hz.
    rolloff_hz : float, optional
        Corner of the derivative's first-order roll-off (default 10 f0).
    amplitudes, estimator, attack_s, release_s, hysteresis, initial_amplitude
        As for `VariablePhaser` (used only with `amplitudes`).
    exact : bool
        Correct the weights so the response at f0 is exactly exp(j phi).

    Examples
    --------
    >>> import numpy as np
    >>> p = PDPhaser(20.0, 1.0, 1000.0)
    >>> y = p.process(np.sin(2 * np.pi * np.arange(3000) / 1000.0))
    >>> bool(abs(np.max(y[2000:]) - 1.0) < 1e-3)
    True
    """

    _ARGS = ("phi_deg", "f0_hz", "fs", "rolloff_hz", "amplitudes", "estimator", "attack_s", "release_s", "hysteresis",
             "initial_amplitude", "exact")

    def __init__(
        self,
        phi_deg: Any,
        f0_hz: float,
        fs: float,
        *,
        rolloff_hz: Optional[float] = None,
        amplitudes: Any = None,
        estimator: str = "reversal",
        attack_s: Optional[float] = None,
        release_s: Optional[float] = None,
        hysteresis: Optional[float] = None,
        initial_amplitude: Optional[float] = None,
        exact: bool = True,
    ) -> None:
        self._build(
            phi_deg=phi_deg,
            f0_hz=f0_hz,
            fs=fs,
            rolloff_hz=rolloff_hz,
            amplitudes=amplitudes,
            estimator=estimator,
            attack_s=attack_s,
            release_s=release_s,
            hysteresis=hysteresis,
            initial_amplitude=initial_amplitude,
            exact=exact,
        )

    def _build(self, **kw: Any) -> None:
        fs = positive(kw["fs"], "fs")
        f0 = positive(kw["f0_hz"], "f0_hz")
        if not f0 < fs / 2:
            raise ValueError(f"f0_hz: must lie in (0, fs/2) = (0, {fs / 2}), got {f0}")
        if f0 < _PD_MIN_RATIO * fs:
            raise ValueError(
                f"f0_hz: must be >= {_PD_MIN_RATIO:g} * fs = {_PD_MIN_RATIO * fs!r} Hz (the derivative's response at f0 "
                f"would be at rounding level), got {f0!r}"
            )
        fr = 10.0 * f0 if kw["rolloff_hz"] is None else positive(kw["rolloff_hz"], "rolloff_hz")
        if not _PD_MIN_RATIO * fs <= fr <= fs / _PD_MIN_RATIO:
            raise ValueError(
                f"rolloff_hz: must lie in [{_PD_MIN_RATIO:g} * fs, {1 / _PD_MIN_RATIO:g} * fs] = "
                f"[{_PD_MIN_RATIO * fs!r}, {fs / _PD_MIN_RATIO!r}] Hz, got {fr!r}"
            )
        if not isinstance(kw["exact"], (bool, np.bool_)):
            raise TypeError(f"exact: expected a bool, got {type(kw['exact']).__name__}")
        amps, phis = _phi_schedule(kw["phi_deg"], kw["amplitudes"])
        e = _estimator_args(
            kw["estimator"], amps if amps.size else None, fs, kw["attack_s"], kw["release_s"],
            kw["hysteresis"], kw["initial_amplitude"],
        )
        self._native = _native.PDPhaser(
            f0, fs, fr, bool(kw["exact"]), amps, phis, e["estimator"] if amps.size else None,
            e["attack_s"], e["release_s"], e["hysteresis"], e["initial_amplitude"],
        )
        for v in np.unique(phis):
            if not np.all(np.isfinite(self._native.weights(float(v)))):
                raise ValueError(
                    f"f0_hz, rolloff_hz, fs: the weights for phi = {float(v)!r} deg are not finite with f0_hz={f0!r}, "
                    f"rolloff_hz={fr!r}, fs={fs!r}; bring the three closer together"
                )
        self._args = dict(kw)
        if callable(kw["phi_deg"]):
            self._args["phi_deg"] = phis.copy()  # the sampled law: a callable may not pickle
        self.fs = fs
        self.f0_hz = f0
        self.rolloff_hz = fr
        self.exact = bool(kw["exact"])
        self.phi_deg = phis if amps.size else float(phis[0])
        self.amplitudes = amps if amps.size else None

    @property
    def amplitude(self) -> float:
        """The current amplitude estimate (0 for a fixed phi)."""
        return float(self._native.amplitude)

    def weights(self, phi_deg: float) -> tuple:
        """(alpha, beta): the weights of u and of the derivative for a lead of `phi_deg`."""
        return tuple(self._native.weights(_phi_deg(phi_deg)))
