"""A transducer with hysteresis: a linear filter in parallel with a Preisach operator.

This is the plant of eq. (3) and Fig. 6 of Cruz-Hernandez & Hayward (2001): y = L[u] + Gamma[u],
with L a linear time-invariant filter and Gamma a rate-independent Preisach operator, optionally
wrapped in saturation and dead-band stages. The per-sample loop runs in Rust
(``rust/core/src/plant.rs``); this module carries the argument handling, the docs and pickling.

Order of operations for each sample::

    u -> input saturation -> input dead-band -> v
    v -> L[v] + Gamma[v] -> w          (both branches see the same v)
    w -> output dead-band -> output saturation -> y

The linear part is continuous-time (s in rad/s) and is discretised at ``fs``; the default method
is Tustin's bilinear transform (see :class:`Plant`).
"""

from __future__ import annotations

import copy
import numbers
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from . import _native
from ._validate import as_1d, out_buffer, positive, real
from .preisach import Preisach

__all__ = ["Plant", "PlantState"]
# A masked array's fast path would read the values under its mask (checked as an exact type
# first: an isinstance test of a plain ndarray against np.ma costs a one-sample call ~0.1 us).
_MASKED = np.ma.MaskedArray

_METHODS = ("bilinear", "zoh")
# Highest order of the linear part: the core builds order x order state matrices (and a
# polynomial of such an order is numerically meaningless long before this).
MAX_ORDER = 1000


@dataclass(frozen=True)
class PlantState:
    """A full copy of a plant's memory, as returned by :meth:`Plant.state`.

    Attributes
    ----------
    linear : ndarray
        State vector of the discretised linear part (length = its order; empty without L).
    hysteresis : ndarray or None
        The Preisach memory as its turning points, oldest first (alternating dominant extrema,
        the last being the current input), or None when the plant has no hysteresis.
    """

    linear: np.ndarray
    hysteresis: Any = None


def _copy_operator(h: Preisach) -> Preisach:
    """An independent copy of a Preisach (memory and initial state included)."""
    try:
        return copy.deepcopy(h)
    except Exception:  # an operator without copy support: keep the caller's object itself
        return h


def _poly_from_roots(roots: Any, name: str) -> np.ndarray:
    if roots is None or isinstance(roots, (str, bytes)):
        raise TypeError(f"linear {name}: expected an array of roots, got {type(roots).__name__}")
    try:
        r = np.atleast_1d(np.asarray(roots, dtype=np.complex128))
    except (TypeError, ValueError) as exc:
        raise TypeError(f"linear {name}: expected an array of roots ({exc})") from None
    if r.ndim != 1:
        raise ValueError(f"linear {name}: expected a 1-D array of roots, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        i = int(np.argmax(~np.isfinite(r)))
        raise ValueError(f"linear {name}[{i}] is {r[i]!r}; only finite values are allowed")
    if r.size == 0:
        return np.array([1.0])
    # A real polynomial needs complex roots in conjugate pairs.
    scale = max(1.0, float(np.max(np.abs(r))))
    if not np.allclose(np.sort_complex(r), np.sort_complex(r.conj()), rtol=0.0, atol=1e-9 * scale):
        raise ValueError(f"linear {name}: complex values must come in conjugate pairs, got {r!r}")
    return np.real(np.poly(r)).astype(np.float64)


def _parse_linear(linear: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """(num, den) in s, highest power first, from None, a gain, (num, den), (z, p, k) or an lti."""
    if linear is None:
        return None
    if isinstance(linear, bool):
        raise TypeError("linear: expected (num, den), (z, p, k), a gain or None, got bool")
    if isinstance(linear, numbers.Real):
        k = real(linear, "linear")
        return np.array([k]), np.array([1.0])
    if hasattr(linear, "to_tf") and getattr(linear, "dt", None) is None:
        tf = linear.to_tf()  # a continuous scipy.signal.lti
        return _parse_linear((tf.num, tf.den))
    if not isinstance(linear, (tuple, list)):
        raise TypeError(f"linear: expected (num, den), (z, p, k), a gain or None, got {type(linear).__name__}")
    if len(linear) == 2:
        num = as_1d(linear[0], "linear num", min_len=1)
        den = as_1d(linear[1], "linear den", min_len=1)
    elif len(linear) == 3:
        z, p, k = linear
        k = real(k, "linear k")
        num = k * _poly_from_roots(z, "zeros")
        den = _poly_from_roots(p, "poles")
    else:
        raise ValueError(f"linear: expected (num, den) or (z, p, k), got a sequence of length {len(linear)}")
    if not np.any(den != 0.0):
        raise ValueError("linear den: must have a non-zero coefficient")
    for name, c in (("linear num", num), ("linear den", den)):
        if c.shape[0] > MAX_ORDER + 1:
            raise ValueError(
                f"{name}: {c.shape[0]} coefficients (order {c.shape[0] - 1}); at most order {MAX_ORDER} is "
                "supported (give high orders as a product of low-order plants)"
            )
    return num.copy(), den.copy()


def _interval(v: Any, name: str) -> Optional[Tuple[float, float]]:
    if v is None:
        return None
    if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__") or len(v) != 2:
        raise TypeError(f"{name}: expected (lo, hi), got {v!r}")
    lo, hi = real(v[0], f"{name}[0]"), real(v[1], f"{name}[1]")
    if not lo < hi:
        raise ValueError(f"{name}: needs lo < hi, got ({lo!r}, {hi!r})")
    return lo, hi


def _deadband(v: Any, name: str) -> Optional[Tuple[float, float]]:
    if v is None:
        return None
    if isinstance(v, numbers.Real) and not isinstance(v, bool):
        d = positive(v, name, allow_zero=True)
        return -d, d
    if isinstance(v, (str, bytes, bool, Mapping)) or not hasattr(v, "__len__") or len(v) != 2:
        raise TypeError(f"{name}: expected a half-width d >= 0 or (lo, hi), got {v!r}")
    lo, hi = real(v[0], f"{name}[0]"), real(v[1], f"{name}[1]")
    if not lo <= hi:
        raise ValueError(f"{name}: needs lo <= hi, got ({lo!r}, {hi!r})")
    return lo, hi


class Plant:
    """A transducer model y = L[u] + Gamma[u] with saturation and dead-band, streaming.

    Parameters
    ----------
    fs : float
        Sample rate in Hz.
    hysteresis : Preisach or None
        The rate-independent part Gamma. The plant takes its own copy, memory included: that
        memory is the plant's initial state (what :meth:`reset` returns to). None: linear only.
    linear : tuple, float, scipy lti or None
        The linear part L in continuous time, s in rad/s: ``(num, den)`` (polynomial
        coefficients, highest power first) or ``(z, p, k)`` (zeros and poles in rad/s, complex
        ones in conjugate pairs), a plain number for a pure gain, or a continuous
        ``scipy.signal.lti``. L must be proper (no more zeros than poles), else ValueError.
        None: no linear path.
    input_saturation, output_saturation : (lo, hi) or None
        Clip the input before both branches / the output after the sum to [lo, hi], lo < hi.
    input_deadband, output_deadband : float, (lo, hi) or None
        Dead-band: a half-width d >= 0 (the band [-d, d]) or a band (lo, hi), lo <= hi. Inside
        the band the stage outputs 0; outside it outputs the distance past the nearer edge
        (v - hi above, v - lo below), so it is continuous with unit slope outside the band.
    method : {"bilinear", "zoh"}
        Discretisation of L. ``"bilinear"`` (Tustin, default) substitutes
        s = 2 fs (z - 1)/(z + 1): it keeps L's direct feedthrough, so the linear branch is not
        delayed relative to the instantaneous Preisach branch (a phase measurement of the sum
        sees the hysteretic lag, not a discretisation artefact); stable maps to stable; the
        response equals L at the warped frequency 2 fs tan(pi f/fs)/(2 pi), relative error about
        (pi f/fs)^2/3 (0.3 % at fs/10), so keep resonances well below fs/10 or raise fs.
        ``"zoh"`` (zero-order hold) is exact at the samples for a piecewise-constant input (a
        DAC), but a strictly proper L then has no feedthrough and lags half a sample.
    input_range : (lo, hi) or None
        The intended input range (documentation for callers; presets set it). Not enforced.
    nominal_amplitude : float or None
        A representative input amplitude (half peak-to-peak), set by the presets.

    Notes
    -----
    Order of operations: input saturation -> input dead-band -> (L and Gamma in parallel) ->
    sum -> output dead-band -> output saturation. Asymmetric loops come from the operator's
    density (an offset or skewed density) or from asymmetric stage bounds.

    The linear part is realised in controllable canonical form and run in state space, in
    float64; very high orders or widely spread poles are better given as a product of
    low-order plants.

    Examples
    --------
    >>> import numpy as np
    >>> from phaserkit import Plant
    >>> p = Plant(1000.0, linear=([1.0], [1e-3, 1.0]))     # first-order low-pass, 159 Hz
    >>> y = p.process(np.ones(5))
    >>> bool(np.all(np.diff(y) > 0))
    True
    """

    def __init__(
        self,
        fs: float,
        hysteresis: Optional[Preisach] = None,
        linear: Any = None,
        *,
        input_saturation: Any = None,
        input_deadband: Any = None,
        output_saturation: Any = None,
        output_deadband: Any = None,
        method: str = "bilinear",
        input_range: Any = None,
        nominal_amplitude: Optional[float] = None,
    ) -> None:
        fs = positive(fs, "fs")
        if hysteresis is not None and not isinstance(hysteresis, Preisach):
            raise TypeError(f"hysteresis: expected a phaserkit.Preisach or None, got {type(hysteresis).__name__}")
        if not isinstance(method, str):
            raise TypeError(f"method: expected a string, got {type(method).__name__}")
        if method not in _METHODS:
            raise ValueError(f"method: must be one of {_METHODS}, got {method!r}")
        ba = _parse_linear(linear)
        if ba is None and hysteresis is None:
            raise ValueError("hysteresis: a plant needs a linear part, a hysteresis operator or both (both are None)")
        self._in_sat = _interval(input_saturation, "input_saturation")
        self._in_db = _deadband(input_deadband, "input_deadband")
        self._out_sat = _interval(output_saturation, "output_saturation")
        self._out_db = _deadband(output_deadband, "output_deadband")
        self.input_range = _interval(input_range, "input_range")
        self.nominal_amplitude = None if nominal_amplitude is None else positive(nominal_amplitude, "nominal_amplitude")
        self._linear = ba
        self._native = _native.Plant(
            fs,
            None if hysteresis is None else hysteresis._native,
            None if ba is None else ba[0].tolist(),
            None if ba is None else ba[1].tolist(),
            method=method,
            input_saturation=self._in_sat,
            input_deadband=self._in_db,
            output_deadband=self._out_db,
            output_saturation=self._out_sat,
        )
        # The operator as handed in (the plant's initial hysteresis memory), kept as a private
        # copy for pickling and for the `hysteresis` attribute, which hands out further copies.
        self._hyst = None if hysteresis is None else _copy_operator(hysteresis)

    # --- attributes -------------------------------------------------------------------------
    @property
    def fs(self) -> float:
        """Sample rate in Hz."""
        return float(self._native.fs)

    @property
    def method(self) -> str:
        """Discretisation of the linear part: ``"bilinear"`` or ``"zoh"``."""
        return str(self._native.method)

    @property
    def hysteresis(self) -> Optional[Preisach]:
        """A copy of the plant's Preisach operator in its initial memory (None without one)."""
        if self._hyst is None:
            return None
        return _copy_operator(self._hyst)

    @property
    def linear(self) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """The continuous linear part as ``(num, den)`` in s (rad/s), or None."""
        if self._linear is None:
            return None
        return self._linear[0].copy(), self._linear[1].copy()

    @property
    def input_saturation(self) -> Optional[Tuple[float, float]]:
        """Input saturation (lo, hi), or None."""
        return self._in_sat

    @property
    def input_deadband(self) -> Optional[Tuple[float, float]]:
        """Input dead-band as (lo, hi), or None."""
        return self._in_db

    @property
    def output_saturation(self) -> Optional[Tuple[float, float]]:
        """Output saturation (lo, hi), or None."""
        return self._out_sat

    @property
    def output_deadband(self) -> Optional[Tuple[float, float]]:
        """Output dead-band as (lo, hi), or None."""
        return self._out_db

    @property
    def order(self) -> int:
        """Order (number of states) of the discretised linear part; 0 for a gain or none."""
        return int(self._native.order)

    # --- streaming ---------------------------------------------------------------------------
    def process(self, u: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Run the plant over the samples `u`; state carries over to the next call.

        Parameters
        ----------
        u : array_like
            Input samples (1-D, finite; at most 1e150 in magnitude when a linear part takes
            them without an input saturation, as for the filters). NaN, Inf or a larger value
            raises ValueError naming the first bad index, and the plant is left as it was.
        out : ndarray, optional
            A writeable C-contiguous float64 buffer of len(u) to write into (returned).

        Returns
        -------
        ndarray
            The output samples.

        Examples
        --------
        >>> import numpy as np
        >>> from phaserkit import Plant
        >>> p = Plant(100.0, linear=2.0, output_saturation=(-1.0, 1.0))
        >>> p.process([0.25, 1.0]).tolist()
        [0.5, 1.0]
        """
        if type(u) is not np.ndarray and isinstance(u, _MASKED):
            u = as_1d(u, "u", finite=False)
        try:
            # Fast path, one native call: a float or a C-contiguous float64 1-D array goes
            # straight to Rust, which checks `out` and every sample (naming the first non-finite
            # index) before touching the state. Anything else raises TypeError there: coerce,
            # check and call again.
            return self._native.process(u, out)  # type: ignore[return-value]  # always an array now
        except TypeError:
            pass
        except ValueError:
            # Native refuses out=u (two distinct buffers needed); copy below. Others are real.
            # (numpy says empty views share no memory; the native borrow check may still see one)
            if out is None or not isinstance(out, np.ndarray) or not (out.size == 0 or np.may_share_memory(u, out)):
                raise
        x = as_1d(u, "u", finite=False)
        buf = out_buffer(out, x.shape[0])
        if buf is not None and (buf.size == 0 or np.may_share_memory(x, buf)):
            x = x.copy()  # in place (out=u): read from a copy
        return self._native.process(x, buf)  # type: ignore[return-value]

    def process_sample(self, u: float) -> float:
        """One sample in, one out: the cheapest call for sample-by-sample loops.

        Any real scalar: a Python float or a numpy floating scalar goes straight to the native
        call; others (ints, fractions) are checked and converted first. NaN or Inf raises
        ValueError and leaves the plant as it was.

        Examples
        --------
        >>> from phaserkit import Plant
        >>> p = Plant(100.0, linear=2.0, output_saturation=(-1.0, 1.0))
        >>> p.process_sample(0.25), p.process_sample(np.float64(1.0))
        (0.5, 1.0)
        """
        # Written out in each class rather than shared: a helper function would double the
        # cost of the call this path exists to make cheap.
        try:
            return self._native.process_sample(u)  # type: ignore[no-any-return]
        except TypeError:
            pass  # not a floating scalar: checked below (outside the handler: no chained traceback)
        return self._native.process_sample(real(u, "u"))  # type: ignore[no-any-return]

    def reset(self) -> None:
        """Back to the initial state: linear state zero, Preisach memory as handed in."""
        self._native.reset()

    def state(self) -> PlantState:
        """A copy of the plant's memory (see :class:`PlantState`).

        Examples
        --------
        >>> import numpy as np
        >>> from phaserkit import Plant, Preisach
        >>> p = Plant(100.0, Preisach.from_relays([0.5], [-0.5], [1.0]), ([1.0], [1.0, 1.0]))
        >>> s = p.state()
        >>> y1 = p.process(np.linspace(0, 1, 5))
        >>> p.set_state(s)
        >>> bool(np.array_equal(p.process(np.linspace(0, 1, 5)), y1))
        True
        """
        x, h = self._native.state()
        return PlantState(linear=x, hysteresis=h)

    def set_state(self, s: PlantState) -> None:
        """Restore a state from :meth:`state` of a plant of the same structure (a copy is taken).

        Raises ValueError (and changes nothing) when the state does not fit this plant: wrong
        linear length, non-finite values, a linear state beyond what inputs can give it (the
        limit, derived from the discretised coefficients, is in the message; docs/plant.md),
        turning points that are not a memory of this operator, or hysteresis present on one side
        only.
        """
        if not isinstance(s, PlantState):
            raise TypeError(f"s: expected a PlantState, got {type(s).__name__}")
        # A PlantState from a damaged pickle can lack its fields (its __dict__ is restored as
        # stored): refused like any other state that does not fit.
        if "linear" not in vars(s):
            raise ValueError("state: a PlantState without its linear field (from a damaged pickle?)")
        x = as_1d(s.linear, "state linear")
        if x.shape[0] != self.order:
            raise ValueError(f"state linear: expected shape ({self.order},), got {x.shape}")
        if (s.hysteresis is None) != (self._hyst is None):
            has = "has no" if s.hysteresis is None else "has a"
            mine = "has a" if self._hyst is not None else "has no"
            raise ValueError(f"state: {has} hysteresis memory but this plant {mine} Preisach operator")
        h = None if s.hysteresis is None else as_1d(s.hysteresis, "state hysteresis")
        self._native.set_state(x, h)

    # --- analysis ----------------------------------------------------------------------------
    def linear_freqresp(self, f_hz: Any, *, discrete: bool = False) -> np.ndarray:
        """Complex frequency response of the linear part L alone.

        Parameters
        ----------
        f_hz : array_like
            Frequencies in Hz (1-D or scalar, finite).
        discrete : bool
            False (default): the continuous L(j 2 pi f) as given. True: the discretised filter
            the plant actually runs, at z = exp(j 2 pi f / fs).

        Returns
        -------
        ndarray of complex
            One value per frequency; zeros when the plant has no linear part.

        Examples
        --------
        >>> from phaserkit import Plant
        >>> p = Plant(1000.0, linear=([1.0], [1.0, 1.0]))
        >>> float(round(abs(p.linear_freqresp([1 / (2 * 3.141592653589793)])[0]) ** 2, 6))
        0.5
        """
        f = as_1d(f_hz, "f_hz")
        if self._linear is None:
            return np.zeros(f.shape, dtype=np.complex128)
        if not discrete:
            s = 2j * np.pi * f
            num, den = self._linear
            with np.errstate(divide="ignore", invalid="ignore"):  # at a pole: infinite, as it is
                return np.polyval(num, s) / np.polyval(den, s)
        mats = self._native.discrete_linear()
        assert mats is not None  # a plant with a linear part always has its matrices
        a, b, c, d = mats
        z = np.exp(2j * np.pi * f / self.fs)
        n = a.shape[0]
        if n == 0:
            return np.full(f.shape, d, dtype=np.complex128)
        m = z[:, None, None] * np.eye(n) - a[None, :, :]
        rhs = np.broadcast_to(b.astype(np.complex128), (f.size, n))[..., None]
        try:
            return np.linalg.solve(m, rhs)[..., 0] @ c + d
        except np.linalg.LinAlgError:
            pass
        # a frequency exactly on a pole of the discrete filter: the response is infinite there
        out = np.full(f.shape, np.inf, dtype=np.complex128)
        for k in range(f.size):
            try:
                out[k] = np.linalg.solve(m[k], rhs[k])[:, 0] @ c + d
            except np.linalg.LinAlgError:
                pass
        return out

    # --- pickling ----------------------------------------------------------------------------
    def __copy__(self) -> "Plant":
        # The native clone shares the operator's tables (rebuilding them, as a pickle round trip
        # does, costs milliseconds for a 100 x 100 density: more than a long simulation).
        new = object.__new__(Plant)
        new.__dict__.update(self.__dict__)
        new._native = self._native.copy()
        return new

    def __deepcopy__(self, memo: dict) -> "Plant":
        # Every other attribute is read-only after construction, so sharing it is a deep copy.
        return self.__copy__()

    def __reduce__(self) -> Any:
        kwargs = dict(
            input_saturation=self._in_sat,
            input_deadband=self._in_db,
            output_saturation=self._out_sat,
            output_deadband=self._out_db,
            method=self.method,
            input_range=self.input_range,
            nominal_amplitude=self.nominal_amplitude,
        )
        return (_restore, (self.fs, self._hyst, self.linear, kwargs, self.state()))

    def __repr__(self) -> str:
        lin = "None" if self._linear is None else f"order {self.order}"
        hyst = "None" if self._hyst is None else "Preisach"
        return f"Plant(fs={self.fs!r}, hysteresis={hyst}, linear={lin}, method={self.method!r})"


def _restore(fs: float, h0: Optional[Preisach], linear: Any, kwargs: Dict[str, Any], state: PlantState) -> Plant:
    p = Plant(fs, h0, linear, **kwargs)
    p.set_state(state)
    return p
