#!/usr/bin/env python3
"""Fuzz target for the native module, through phaserkit's public Python API.

Hypothesis builds processors (SosFilter, VariablePhaser, HilbertPhaser, PDPhaser, Plant, Preisach
from relays, a density, the Gaussian and uniform presets) from random and hostile arguments and
drives each with a random sequence of calls: ``process`` (odd dtypes, strides, unaligned and
read-only buffers, lengths around the short-block and GIL-release limits, NaN, inf, subnormal and
huge values, ``out=`` buffers good and bad), ``process_sample`` (every kind of scalar),
``reset``, ``state``/``set_state`` (real and mutated states), pickle round trips and byte-mutated
pickles, copies and chunked runs. Other cases run ``relay_basis``, ``closedloop.simulate`` on
small random loops (native loop against the Python reference loop), the design functions with
random arguments, and the private native entry points with arguments the Python layer would
never pass.

Properties checked on every call:

* it returns, or raises ValueError or TypeError (the private native entry points may also raise
  OverflowError, pyo3's refusal of an int that does not fit, and RuntimeError when one object is
  lent twice to the feedback loop); never another exception, never a ``PanicException``, never a
  crash or a hang; a RuntimeWarning from phaserkit's code is an error, as under pytest
  (pyproject's ``filterwarnings``);
* an accepted block gives a float64 output of the input's length, finite for every processor
  whose coefficients are stable (and after an accepted ``set_state`` or unpickling: a state the
  processor takes must not make it overflow), written into ``out`` when given and equal bit for
  bit to the plain call's; non-finite input is refused, valid input accepted;
* a refused call leaves ``state()`` unchanged (bit for bit); an accepted ``set_state(s)`` makes
  ``state()`` give back s (a phaser with a fixed phi ignores the estimator's five values);
* streaming: any chunking gives the same output and state bit for bit, ``state()`` then
  ``set_state()`` replays the same output, a pickle round trip or a copy continues identically,
  ``process_sample`` agrees with ``process`` (bit for bit for the Preisach operator).

The cases run in a child process: a crash (segfault, abort, a Rust panic that aborts) or a hang
(nothing done for 60 s) is a failed child, reported with the calls of the case that
was running, and the parent starts a new child for the rest of the budget. Each failure is
printed with a standalone reproducer (the preamble below followed by the case's calls, which end
in the ``assert`` that failed); the first occurrence of each kind is shrunk by Hypothesis and
later ones are only counted.

Usage::

    python tests/robustness/fuzz_native.py --seconds 60          # a random seed (printed)
    python tests/robustness/fuzz_native.py --seed 7 --cases 3000  # the same cases every run
    python tests/robustness/fuzz_native.py --only Preisach,native --stats  # some kinds; outcome counts

Prints the calls, cases and failures; exit status 1 when anything failed. ``--save DIR`` keeps
the reproducers (default: a temporary folder, printed). tests/robustness/test_fuzz_native.py
runs it briefly under pytest.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import os
import pickle
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

# The reproducers a failure prints start with this text, and the fuzzer runs the same text: the
# helpers a reproducer calls are the code that made the failing case.
PREAMBLE = r'''
import copy
import os
import pickle
import struct
from decimal import Decimal
from fractions import Fraction

import numpy as np

import phaserkit as pk
import phaserkit.plant
import phaserkit.preisach
from phaserkit import _native, closedloop, design
from phaserkit.plant import PlantState

nan, inf = float("nan"), float("inf")


def inverse_of(op, g, warm):
    """The inverse of operator `op` after `warm` short blocks of memory, linear gain `g`."""
    if warm:
        op.process(np.random.default_rng(warm).uniform(-2.0, 2.0, 7 * warm))
    return op.inverse(linear_gain=g)


def sig(kind, n, seed=0, scale=1.0, at=()):
    """n samples of peak |scale| (noise, sine, sweep, steps, ramp or zeros), then the
    (index, value) pairs of `at` written over them (index modulo n)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float64)
    if kind == "noise":
        x = rng.standard_normal(n)
    elif kind == "sine":
        x = np.sin(2 * np.pi * t / (5 + seed % 300))
    elif kind == "sweep":
        # a decaying sine plus noise: nested minor loops for a Preisach memory, moving estimators
        x = np.sin(2 * np.pi * t / (7 + seed % 60)) * np.linspace(1.0, 0.0, n) ** 2 + 0.05 * rng.standard_normal(n)
    elif kind == "steps":
        x = np.repeat(rng.uniform(-1.0, 1.0, n // 16 + 1), 16)[:n]
    elif kind == "ramp":
        x = np.linspace(-1.0, 1.0, n)
    else:
        x = np.zeros(n)
    x = x / max(1.0, float(np.max(np.abs(x), initial=0.0))) * scale
    for i, v in at:
        if n:
            x[i % n] = v
    return x


def unaligned(x):
    """x copied into memory that starts one byte into its buffer (numpy flags it unaligned)."""
    a = np.ndarray(shape=(len(x),), dtype=np.float64, buffer=bytearray(8 * len(x) + 1), offset=1)
    a[:] = x
    return a


def ro(x):
    a = np.array(x, copy=True)
    a.flags.writeable = False
    return a


def lay(x, how):
    """The float64 array x as another dtype, layout or Python type (what a caller may pass)."""
    first = float(x[0]) if len(x) else 0.0
    with np.errstate(all="ignore"):
        return {
            "f32": lambda: x.astype(np.float32), "f16": lambda: x.astype(np.float16),
            "i64": lambda: x.astype(np.int64), "u8": lambda: x.astype(np.uint8), "bool": lambda: x.astype(bool),
            "ld": lambda: x.astype(np.longdouble), "obj": lambda: x.astype(object), "list": lambda: x.tolist(),
            "strided": lambda: np.repeat(x, 2)[::2], "rev": lambda: x[::-1].copy()[::-1],
            "unaligned": lambda: unaligned(x), "ro": lambda: ro(x), "2d": lambda: x.reshape(-1, 1),
            "scalar": lambda: first, "np64": lambda: np.float64(first), "0d": lambda: np.array(first),
            "c128": lambda: x.astype(np.complex128), "str": lambda: x.astype(str),
            "bigint": lambda: x.tolist()[:-1] + [10**400],
        }[how]()


def mutate(b, edits):
    """The bytes b with edits applied in order: ("flip", i, bit), ("set", i, byte), ("del", i, k),
    ("ins", i, hex), ("cut", i) (truncate) or ("f64", i, value) (8 bytes: a little-endian double);
    positions modulo the current length."""
    b = bytearray(b)
    for e in edits:
        i = e[1] % max(len(b), 1)
        if e[0] == "flip" and b:
            b[i] ^= 1 << e[2]
        elif e[0] == "set" and b:
            b[i] = e[2]
        elif e[0] == "del":
            del b[i:i + e[2]]
        elif e[0] == "ins":
            b[i:i] = bytes.fromhex(e[2])
        elif e[0] == "cut":
            del b[i:]
        elif e[0] == "f64":
            b[i:i + 8] = struct.pack("<d", e[2])
    return bytes(b)


def attempt(f, allowed=(ValueError, TypeError)):
    """f(), or the exception it raised when that is one of `allowed`."""
    try:
        return f()
    except allowed as e:
        return e


def snap(o):
    """The memory of a processor as bytes (bitwise comparison, NaN included)."""
    s = o.state()
    parts = [s.linear, s.hysteresis] if isinstance(s, PlantState) else [s]
    if isinstance(o, pk.Preisach):
        parts.append(o.output)
    return tuple(None if p is None else np.asarray(p, dtype=np.float64).tobytes() for p in parts)


def fin(y):
    return bool(np.all(np.isfinite(np.asarray(y, dtype=np.float64))))


def fin_state(o):
    """Every number of o.state() finite."""
    s = o.state()
    parts = [s.linear, s.hysteresis] if isinstance(s, PlantState) else [s]
    return all(p is None or fin(p) for p in parts)


def same(a, b):
    """Equal shape and bits."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
'''

exec(compile(PREAMBLE, "<fuzz_native preamble>", "exec"), globals())

# Names the preamble defines (for linters and readers).
np: Any
pk: Any

HOSTILE = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 1.7976931348623157e308, 1e300, -1e200,
           1.0000000000000002e150, 1e150, 1e100, 1e-300, 5e-324, -0.0, 0.0, 2.2250738585072014e-308]
SIG_KINDS = ["noise", "sine", "sweep", "steps", "ramp", "zeros"]
# around the short-block (128) and GIL-release (2048) limits of the binding
LENGTHS = [0, 1, 2, 3, 5, 17, 127, 128, 129, 1000, 2047, 2048, 2049, 4096, 5000]
LAYOUTS = ["f32", "f16", "i64", "u8", "bool", "ld", "obj", "list", "strided", "rev", "unaligned", "ro", "2d",
           "scalar", "np64", "0d", "c128", "str", "bigint"]
MUST_REFUSE = {"2d", "c128", "str", "bigint"}
# the layouts whose refusal of finite values within bounds would be a mistake
PLAIN = {"c", "f32", "i64", "strided", "rev", "unaligned", "ro", "scalar", "np64", "0d", "list", "ld"}
PROCESSORS = ["SosFilter", "VariablePhaser", "HilbertPhaser", "PDPhaser", "Preisach", "InversePreisach", "Plant"]
# the processors whose state is a Preisach memory (turning points: no fixed shape, exact one-sample path)
MEMORY_KINDS = ("Preisach", "InversePreisach")
LINEAR_MAX = 1e150  # phaserkit._native.LINEAR_MAX, read again at start-up
CASE_TIMEOUT_S = 60.0
SHRINK_SECONDS = 6.0
ROUND_EXAMPLES = 150


# ---------------------------------------------------------------------------------------- code
def lit(v: Any) -> str:
    """Python source that rebuilds v (floats exact, NaN and inf by name, arrays with their dtype)."""
    if isinstance(v, bool) or v is None or isinstance(v, (str, bytes)):
        return repr(v)
    if isinstance(v, float) and type(v) is float:
        return "nan" if v != v else ("inf" if v == float("inf") else ("-inf" if v == float("-inf") else repr(v)))
    if isinstance(v, int) and type(v) is int:
        return repr(v)
    if isinstance(v, np.generic):
        if isinstance(v, np.floating) and type(v) is not np.float64:
            return f"np.{type(v).__name__}({lit(float(v))})"
        return f"np.{type(v).__name__}({lit(v.item())})"
    if isinstance(v, tuple):
        return f"({lit(v[0])},)" if len(v) == 1 else "(" + ", ".join(lit(x) for x in v) + ")"
    if isinstance(v, list):
        return "[" + ", ".join(lit(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{lit(k)}: {lit(x)}" for k, x in v.items()) + "}"
    if isinstance(v, np.ndarray):
        if v.size > 48 and v.dtype.kind in "fiub":
            data = np.ascontiguousarray(v).tobytes().hex()
            return f"np.frombuffer(bytes.fromhex({data!r}), dtype={v.dtype.str!r}).reshape({v.shape!r}).copy()"
        return f"np.array({lit(v.tolist())}, dtype={v.dtype.str!r})" + (
            f".reshape({v.shape!r})" if v.ndim != 1 or v.size == 0 else "")
    return repr(v)


@dataclass
class A:
    """An argument: its value and the source that rebuilds it in a reproducer."""

    v: Any
    c: str
    # for a signal: the float64 1-D array the call must see, or None when the call must refuse it
    flat: Any = None
    layout: str = "c"


def arg(v: Any) -> A:
    return A(v, lit(v))


# ------------------------------------------------------------------------------------ findings
class Finding(Exception):
    """A property that failed; one subclass per signature so Hypothesis shrinks each on its own."""

    sig: tuple = ()


_FINDING_TYPES: dict = {}


def finding(sig: tuple, message: str) -> Finding:
    cls = _FINDING_TYPES.get(sig)
    if cls is None:
        cls = _FINDING_TYPES[sig] = type(f"Finding{len(_FINDING_TYPES)}", (Finding,), {"sig": sig})
    return cls(message)


class _StopRound(BaseException):
    """Ends a Hypothesis round early (shrinking past its time, or the budget spent)."""


@dataclass
class Record:
    sig: tuple
    message: str
    lines: list
    count: int = 1


class Stats:
    def __init__(self) -> None:
        self.calls = 0
        self.cases = 0
        self.best: dict = {}  # signature -> smallest failing case seen (this round)
        self.reported: dict = {}  # signature -> occurrences after it was reported
        self.round_failed_at: Optional[float] = None
        self.outcomes: dict = {}  # (call signature, "ok" / exception type) -> count
        self.deadline = float("inf")
        self.progress: Optional[Callable[[], None]] = None  # writes the counts for the parent
        self.kinds: list = []  # the case kinds drawn from, repeated by weight
        self.stopping = False  # a _StopRound was raised (Hypothesis may then complain instead)
        self.shrink_s = SHRINK_SECONDS  # time given to Hypothesis to shrink a round's failures


STATS = Stats()


@dataclass
class Outcome:
    ok: bool
    value: Any = None
    exc: Optional[BaseException] = None


class Case:
    """The calls of one case: run, recorded as source lines (also to a file, for crashes)."""

    def __init__(self, fd: Optional[int]) -> None:
        self.lines: list = []
        self.fd = fd
        self.n = 0
        if fd is not None:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)

    def emit(self, line: str) -> None:
        self.lines.append(line)
        if self.fd is not None:
            os.write(self.fd, (line + "\n").encode())

    def var(self, prefix: str) -> str:
        self.n += 1
        return f"{prefix}{self.n}"

    def bind(self, prefix: str, a: A) -> A:
        """Give a value a name in the reproducer (so later lines can refer to it)."""
        name = self.var(prefix)
        self.emit(f"{name} = {a.c}")
        return A(a.v, name, a.flat, a.layout)

    def call(self, code: str, fn: Callable[[], Any], sig: tuple, allowed: tuple = (ValueError, TypeError),
             name: Optional[str] = None) -> Outcome:
        """Run fn (the code `code`); ValueError/TypeError (or `allowed`) is a refusal, anything
        else a finding under `sig`."""
        STATS.calls += 1
        exc: Optional[BaseException] = None
        target = f"{name} = " if name else ""
        allowed_code = "" if allowed == (ValueError, TypeError) else f", {lit_types(allowed)}"
        self.emit(f"{target}attempt(lambda: {code}{allowed_code})")
        try:
            value = fn()
        except (KeyboardInterrupt, _StopRound):
            raise
        except BaseException as e:  # noqa: BLE001 - a PanicException is a BaseException
            exc = e
        key = "/".join(map(str, sig)) + " " + ("ok" if exc is None else type(exc).__name__)
        STATS.outcomes[key] = STATS.outcomes.get(key, 0) + 1
        if exc is None:
            return Outcome(True, value)
        if isinstance(exc, allowed):
            return Outcome(False, exc=exc)
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=-3))
        self.emit(f"# raised {type(exc).__name__}: {_short(str(exc))}")
        raise finding(sig + (type(exc).__name__,), f"{code}\nraised {type(exc).__name__}: {_short(str(exc))}\n{tb}")

    def check(self, cond: bool, code: str, sig: tuple, message: str) -> None:
        """A property; when it fails, the reproducer ends with `assert code` (which fails too)."""
        if not cond:
            self.emit(f"assert {code}")
            raise finding(sig, message)


def lit_types(ts: tuple) -> str:
    return "(" + ", ".join(t.__name__ for t in ts) + ("," if len(ts) == 1 else "") + ")"


def _short(s: str, n: int = 300) -> str:
    s = s.replace("\n", " ")
    return s if len(s) <= n else s[:n] + "..."


# ---------------------------------------------------------------------------------- strategies
from hypothesis import HealthCheck, Phase, Verbosity, given, settings  # noqa: E402
from hypothesis import seed as hypothesis_seed  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

anyfloat = st.one_of(st.floats(width=64), st.sampled_from(HOSTILE))
WEIRD = st.one_of(
    anyfloat, st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.text(max_size=3),
    st.sampled_from([[], [1.0, 2.0], (1.0,), {}, b"x", 1j, "hamming", "reversal", "linear"]),
)


def pick(data: Any, options: list, label: str = "") -> Any:
    return data.draw(st.sampled_from(options), label=label or None)


def draw_signal(data: Any, *, max_len: int = 5000, hostile: bool = True, layouts: bool = True,
                scale: Optional[float] = None) -> A:
    """A block of samples: an explicit short list or a recipe, in some dtype/layout."""
    if hostile and data.draw(st.integers(0, 5)) == 0:
        vals = data.draw(st.lists(anyfloat, max_size=10))
        x = np.array(vals, dtype=np.float64)
        code = f"np.array({lit(vals)}, dtype=float)"
    else:
        kind = pick(data, SIG_KINDS)
        n = data.draw(st.one_of(st.sampled_from([n for n in LENGTHS if n <= max_len]), st.integers(0, max_len)))
        seed = data.draw(st.integers(0, 2**16))
        if scale is None:
            options = [1.0, 1e-3, 10.0, 1e3]
            sc = pick(data, options + [1e-300, 1e120, 1e150, 1e200, 1e308]) if hostile else pick(data, options)
        else:
            sc = scale
        at: list = []
        if hostile and data.draw(st.integers(0, 3)) == 0:
            at = data.draw(st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(HOSTILE)), max_size=2))
        x = sig(kind, n, seed, sc, tuple(at))
        code = f"sig({kind!r}, {n}, {seed}, {lit(sc)}" + (f", {lit(at)})" if at else ")")
    how = data.draw(st.one_of(st.just("c"), st.sampled_from(LAYOUTS))) if layouts else "c"
    if how == "c":
        return A(x, code, x.copy(), "c")
    v = lay(x, how)
    return A(v, f"lay({code}, {how!r})", expected_input(x, how), how)


def expected_input(x: np.ndarray, how: str) -> Optional[np.ndarray]:
    """The float64 1-D array a call must see for lay(x, how); None when it must be refused."""
    if how in MUST_REFUSE:
        return None
    v = lay(x, how)
    with np.errstate(all="ignore"):
        return np.atleast_1d(np.asarray(v, dtype=np.float64)).reshape(-1).copy()


def valid_signal(data: Any, max_len: int = 3000, scale: float = 1.0) -> A:
    return draw_signal(data, max_len=max_len, hostile=False, layouts=False, scale=scale)


def draw_scalar(data: Any) -> A:
    """One sample for process_sample: every kind of scalar a caller may pass."""
    f = data.draw(st.one_of(st.floats(-10, 10), anyfloat))
    how = pick(data, ["float", "float", "f32", "f16", "np64", "ld", "int", "bigint", "fraction", "decimal", "bool",
                      "str", "none", "complex", "array1", "i64"])
    if how == "float":
        return A(f, lit(f))
    with np.errstate(all="ignore"):
        if how in ("f32", "f16", "np64", "ld"):
            t = {"f32": np.float32, "f16": np.float16, "np64": np.float64, "ld": np.longdouble}[how]
            return A(t(f), f"np.{t.__name__}({lit(f)})")
    if how == "int":
        k = data.draw(st.integers(-(2**63), 2**63))
        return A(k, repr(k))
    if how == "bigint":
        return A(10**400, "10**400")
    if how == "i64":
        k = data.draw(st.integers(-(2**63), 2**63 - 1))
        return A(np.int64(k), f"np.int64({k})")
    if how == "fraction":
        from fractions import Fraction

        a, b = data.draw(st.integers(-(10**30), 10**30)), data.draw(st.integers(1, 10**6))
        return A(Fraction(a, b), f"Fraction({a}, {b})")
    if how == "decimal":
        from decimal import Decimal

        s = pick(data, ["1.5", "NaN", "1e400", "-0"])
        return A(Decimal(s), f"Decimal({s!r})")
    if how == "array1":
        return A(np.array([f]), f"np.array([{lit(f)}])")
    return A({"bool": True, "str": "0.5", "none": None, "complex": 1j}[how],
             {"bool": "True", "str": "'0.5'", "none": "None", "complex": "1j"}[how])


def scalar_expect(a: A) -> Optional[float]:
    """The float a one-sample call must see, or None when it must be refused."""
    from decimal import Decimal
    from fractions import Fraction

    v = a.v
    if isinstance(v, (bool, str, complex, Decimal, np.ndarray)) or v is None:
        return None
    if isinstance(v, np.integer):
        return float(v)
    if isinstance(v, int):
        return float(v) if abs(v) < 2**1023 else None
    if isinstance(v, (float, np.floating, Fraction)):
        return float(v)
    return None


# --------------------------------------------------------------------------- processor builders
@dataclass
class Obj:
    """A processor under test and what the checks may expect of it."""

    var: str
    v: Any
    kind: str
    bounded: bool  # finite output for finite accepted input (stable coefficients)
    limit: float  # largest input magnitude it must take
    tags: set = field(default_factory=set)  # how its state got there: "set_state", "unpickled"

    def where(self) -> str:
        """How the state got there, for grouping findings: as built (and run) or as set."""
        return "after an accepted state" if self.tags & {"set_state", "mutated pickle"} else "as built"


def stable_sections(data: Any, n: int, max_radius: float = 0.995) -> np.ndarray:
    rows = []
    for _ in range(n):
        if data.draw(st.booleans()):
            r = data.draw(st.floats(0.0, max_radius))
            th = data.draw(st.floats(0.0, float(np.pi)))
            a1, a2 = -2.0 * r * np.cos(th), r * r
        else:
            p1 = data.draw(st.floats(-max_radius, max_radius))
            p2 = data.draw(st.floats(-max_radius, max_radius))
            a1, a2 = -(p1 + p2), p1 * p2
        b = [data.draw(st.floats(-5.0, 5.0)) for _ in range(3)]
        g = pick(data, [1.0, 2.5, -1.0, 1e-3, 1e3])  # a0 != 1: normalised by the constructor
        rows.append([g * b[0], g * b[1], g * b[2], g, g * a1, g * a2])
    return np.array(rows, dtype=np.float64)


def hostile_kwargs(data: Any, kw: dict) -> bool:
    """Sometimes replace one argument by a weird value; True when it did (then nothing is
    expected of the object but exceptions of the allowed types)."""
    if not kw or data.draw(st.integers(0, 9)) != 0:
        return False
    k = pick(data, sorted(kw))
    kw[k] = data.draw(WEIRD)
    return True


def amplitude_grid(data: Any, m: int) -> list:
    a0 = pick(data, [0.0, 0.1, 0.5, 1e-3, 1e3])
    steps = data.draw(st.lists(st.floats(1e-3, 10.0), min_size=m, max_size=m))
    return [float(v) for v in a0 + np.cumsum([0.0] + steps[1:])]


def estimator_kwargs(data: Any, peak_needs_fs: bool = True) -> dict:
    kw: dict = {"estimator": pick(data, ["reversal", "peak", "instantaneous"])}
    if kw["estimator"] == "peak" or data.draw(st.booleans()):
        kw["fs"] = pick(data, [100.0, 1000.0, 1e-3, 1e6])
    for k in ("attack_s", "release_s", "hysteresis", "initial_amplitude"):
        if data.draw(st.integers(0, 3)) == 0:
            kw[k] = pick(data, [0.0, 0.01, 1.0, 1e3, 1e6])
    return kw


def kwcode(kw: dict) -> str:
    return ", ".join(f"{k}={lit(v)}" for k, v in kw.items())


def build_processor(case: Case, data: Any, kind: str) -> Optional[Obj]:
    """Draw constructor arguments, construct (a refusal ends the case), return the object."""
    bounded, limit = True, LINEAR_MAX
    if kind == "SosFilter":
        n = data.draw(st.integers(1, 6))
        if data.draw(st.integers(0, 9)) == 0:
            sos = np.array(data.draw(st.lists(anyfloat, min_size=1, max_size=18)), dtype=np.float64)
            bounded = False
        else:
            sos = stable_sections(data, n)
        code = f"pk.SosFilter({lit(sos)})"
        make = lambda: pk.SosFilter(sos)  # noqa: E731
    elif kind == "VariablePhaser":
        m = data.draw(st.integers(1, 4))
        ns = data.draw(st.integers(1, 6))
        amps = amplitude_grid(data, m)
        table = np.stack([stable_sections(data, ns) for _ in range(m)])
        kw = estimator_kwargs(data)
        kw["interp"] = pick(data, ["linear", "poly", "step"])
        kw["structure"] = pick(data, ["df1", "df2", "tdf2"])
        if kw["interp"] == "poly":
            kw["poly_degree"] = data.draw(st.integers(0, 4))
        bounded = not hostile_kwargs(data, kw)
        code = f"pk.VariablePhaser({lit(amps)}, {lit(table)}, {kwcode(kw)})"
        make = lambda: pk.VariablePhaser(amps, table, **kw)  # noqa: E731
    elif kind == "HilbertPhaser":
        numtaps = data.draw(st.one_of(st.sampled_from([3, 5, 11, 31, 101, 301]), st.integers(1, 120)))
        kw = {}
        if data.draw(st.booleans()):
            m = data.draw(st.integers(1, 4))
            kw["amplitudes"] = amplitude_grid(data, m)
            phi: Any = data.draw(st.lists(st.floats(-89.9, 89.9), min_size=m, max_size=m))
            kw.update(estimator_kwargs(data))
        else:
            phi = data.draw(st.floats(-89.99, 89.99))
        win = data.draw(st.one_of(st.sampled_from(["hamming", "hann", "blackman", "boxcar", "hanning", "rectangular"]),
                                  st.tuples(st.just("kaiser"), st.floats(-700.0, 700.0))))
        if data.draw(st.integers(0, 5)) == 0:
            win = [float(v) for v in np.random.default_rng(numtaps).uniform(-2.0, 2.0, numtaps)]
        kw["window"] = win
        bounded = not hostile_kwargs(data, kw)
        code = f"pk.HilbertPhaser({lit(phi)}, {numtaps}, {kwcode(kw)})"
        make = lambda: pk.HilbertPhaser(phi, numtaps, **kw)  # noqa: E731
    elif kind == "PDPhaser":
        fs = pick(data, [1.0, 100.0, 1000.0, 1e6, 1e-3, 1e300])
        f0 = fs * pick(data, [1e-13, 1e-12, 1e-6, 0.01, 0.1, 0.25, 0.49, 0.4995, 0.4999999])
        kw = {"exact": data.draw(st.booleans())}
        if data.draw(st.booleans()):
            kw["rolloff_hz"] = fs * pick(data, [1e-12, 1e-6, 0.1, 1.0, 10.0, 1e6, 1e12, 1e13])
        if data.draw(st.integers(0, 2)) == 0:
            m = data.draw(st.integers(1, 4))
            kw["amplitudes"] = amplitude_grid(data, m)
            phi = data.draw(st.lists(st.floats(-89.9, 89.9), min_size=m, max_size=m))
            kw.update({k: v for k, v in estimator_kwargs(data).items() if k != "fs"})
        else:
            phi = data.draw(st.floats(-89.99, 89.99))
        bounded = not hostile_kwargs(data, kw)
        code = f"pk.PDPhaser({lit(phi)}, {lit(f0)}, {lit(fs)}, {kwcode(kw)})"
        make = lambda: pk.PDPhaser(phi, f0, fs, **kw)  # noqa: E731
    elif kind == "Preisach":
        code, make = preisach_recipe(data, small=False)
        limit = float("inf")
    elif kind == "InversePreisach":
        # the inverse of an operator with some memory: targets of any finite size (clamped)
        pcode, pmake = preisach_recipe(data, small=False)
        g = pick(data, [0.0, 0.0, 1e-300, 0.1, 1.0, 1e6, 1e300])
        warm = data.draw(st.integers(0, 3))
        code = f"inverse_of({pcode}, {lit(g)}, {warm})"
        make = lambda: inverse_of(pmake(), g, warm)  # noqa: E731
        limit = float("inf")
    else:
        code, make, bounded = plant_recipe(data)
        limit = float("inf")
    var = case.var("p")
    out = case.call(code, make, ("constructor", kind), name=var)
    if not out.ok:
        return None
    if kind == "Plant" and out.value.linear is not None and out.value.input_saturation is None:
        # a linear part takes what the linear filters take; an input saturation (applied first)
        # bounds what it sees, so any finite input is taken then, as by hysteresis alone
        limit = LINEAR_MAX
    return Obj(var, out.value, kind, bounded, limit)


def preisach_recipe(data: Any, small: bool) -> tuple:
    how = pick(data, ["relays", "density", "gaussian", "uniform"])
    kw: dict = {}
    if data.draw(st.integers(0, 2)) == 0:
        init = pick(data, ["positive", "demagnetised", "points", "negative"])
        if init == "points":
            kw["initial"] = data.draw(st.lists(st.floats(-3.0, 3.0), max_size=6))
        else:
            kw["initial"] = init
            if init == "demagnetised" and data.draw(st.booleans()):
                kw["demag_steps"] = data.draw(st.integers(1, 40))
    if how == "relays":
        k = data.draw(st.integers(1, 8 if small else 40))
        pairs = data.draw(st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=k, max_size=k))
        swap = data.draw(st.integers(0, 9)) != 0
        alpha = [max(p) if swap else p[0] for p in pairs]
        beta = [min(p) if swap else p[1] for p in pairs]
        w = data.draw(st.lists(st.one_of(st.floats(0.0, 10.0), st.sampled_from([1e300, 1e308, 1.7e308, 5e-324])),
                               min_size=k, max_size=k))
        code = f"pk.Preisach.from_relays({lit(alpha)}, {lit(beta)}, {lit(w)}{', ' + kwcode(kw) if kw else ''})"
        return code, lambda: pk.Preisach.from_relays(alpha, beta, w, **kw)
    lo = pick(data, [-1.0, 0.0, -1e3, -1e-3, 5.0])
    hi = lo + pick(data, [2.0, 1e-9, 1e3, 1.0])
    n = data.draw(st.integers(1, 8 if small else 24))
    if how == "density":
        seed = data.draw(st.integers(0, 999))
        scale = pick(data, [1.0, 1e-3, 1e300, 1e308 / (n * n), 5e-324])
        if data.draw(st.integers(0, 3)) == 0:
            kw["reversible"] = [float(v) for v in np.random.default_rng(seed + 1).uniform(0, 1, n) * scale]
        if data.draw(st.integers(0, 3)) == 0:
            kw["chatter_tol"] = pick(data, [0.0, 1e-6, 0.1, 10.0])
        if data.draw(st.integers(0, 3)) == 0:
            kw["capacity"] = data.draw(st.integers(8, 300))
        wcode = f"np.tril(np.random.default_rng({seed}).uniform(0.0, 1.0, ({n}, {n}))) * {lit(scale)}"
        weights = np.tril(np.random.default_rng(seed).uniform(0.0, 1.0, (n, n))) * scale
        code = f"pk.Preisach.from_density({wcode}, {lit(lo)}, {lit(hi)}{', ' + kwcode(kw) if kw else ''})"
        return code, lambda: pk.Preisach.from_density(weights, lo, hi, **kw)
    if how == "gaussian":
        for k in ("coercive_mean", "coercive_std", "interaction_std", "interaction_mean"):
            if data.draw(st.integers(0, 2)) == 0:
                kw[k] = data.draw(st.one_of(st.floats(-1.0, 3.0), st.sampled_from([1e-300, 1e300])))
        if data.draw(st.integers(0, 2)) == 0:
            kw["reversible"] = data.draw(st.floats(0.0, 1.0))
        if data.draw(st.integers(0, 3)) == 0:
            kw["total"] = pick(data, [1e-300, 1e300, 1.7e308, 3.0])
        if data.draw(st.integers(0, 3)) == 0:
            kw["coercive_dist"] = pick(data, ["normal", "lognormal"])
        code = f"pk.Preisach.gaussian({lit(lo)}, {lit(hi)}, {n}{', ' + kwcode(kw) if kw else ''})"
        return code, lambda: pk.Preisach.gaussian(lo, hi, n, **kw)
    if data.draw(st.integers(0, 2)) == 0:
        kw["total"] = pick(data, [1e-300, 1e300, 1.7e308, 3.0])
    code = f"pk.Preisach.uniform({lit(lo)}, {lit(hi)}, {n}{', ' + kwcode(kw) if kw else ''})"
    return code, lambda: pk.Preisach.uniform(lo, hi, n, **kw)


def stable_linear(data: Any, fs: float) -> tuple:
    """(z, p, k) of a stable, proper continuous part with a DC gain in [-5, 5] (rad/s)."""
    order = data.draw(st.integers(1, 4))
    poles: list = []
    while len(poles) < order:
        w = 2 * np.pi * fs * data.draw(st.floats(1e-4, 0.3))
        if order - len(poles) >= 2 and data.draw(st.booleans()):
            zeta = data.draw(st.floats(0.05, 0.99))
            re, im = -zeta * w, w * np.sqrt(1 - zeta * zeta)
            poles += [complex(re, im), complex(re, -im)]
        else:
            poles.append(-w)
    nz = data.draw(st.integers(0, order))
    zeros = [-2 * np.pi * fs * data.draw(st.floats(1e-4, 0.3)) for _ in range(nz)]
    g = data.draw(st.floats(-5.0, 5.0))
    k = g * float(np.real(np.prod([-p for p in poles]) / np.prod([-z for z in zeros]))) if zeros else \
        g * float(np.real(np.prod([-p for p in poles])))
    return [float(z) for z in zeros], [complex(p) if isinstance(p, complex) else float(p) for p in poles], k


def plant_recipe(data: Any) -> tuple:
    fs = pick(data, [10.0, 1000.0, 1e5])
    hyst_code, hyst = "None", None
    if data.draw(st.booleans()):
        hc, hm = preisach_recipe(data, small=True)
        try:
            hyst = hm()
            hyst_code = hc
        except Exception:  # noqa: BLE001 - this constructor is fuzzed (and its failures reported) on its own
            hyst = None
    lin: Any = None
    shape = pick(data, ["zpk", "gain", "none", "ba"])
    if shape == "zpk" or (shape == "none" and hyst is None):
        lin = stable_linear(data, fs)
    elif shape == "gain":
        lin = data.draw(st.floats(-5.0, 5.0))
    elif shape == "ba":
        z, p, k = stable_linear(data, fs)
        lin = ([float(c) for c in k * np.atleast_1d(np.real(np.poly(z)))], [float(c) for c in np.real(np.poly(p))])
    kw: dict = {"method": pick(data, ["bilinear", "zoh"])}
    for name in ("input_saturation", "output_saturation"):
        if data.draw(st.integers(0, 2)) == 0:
            lo = data.draw(st.floats(-10.0, 0.0))
            kw[name] = (lo, lo + data.draw(st.floats(1e-6, 20.0)))
    for name in ("input_deadband", "output_deadband"):
        if data.draw(st.integers(0, 3)) == 0:
            kw[name] = data.draw(st.floats(0.0, 1.0))
    bounded = not hostile_kwargs(data, kw)
    code = f"pk.Plant({lit(fs)}, {hyst_code}, {lit(lin)}, {kwcode(kw)})"
    return code, (lambda: pk.Plant(fs, hyst, lin, **kw)), bounded


# ------------------------------------------------------------------------ streaming operations
def snapshot(case: Case, ob: Obj) -> tuple:
    name = case.var("s")
    case.emit(f"{name} = snap({ob.var})")
    return name, snap(ob.v)


def clone(case: Case, ob: Obj, how: str = "deepcopy") -> Obj:
    name = case.var("t")
    code = {"deepcopy": f"copy.deepcopy({ob.var})", "copy": f"copy.copy({ob.var})",
            "method": f"{ob.var}.copy()"}[how]
    out = case.call(code, lambda: {"deepcopy": lambda: __import__("copy").deepcopy(ob.v),
                                   "copy": lambda: __import__("copy").copy(ob.v),
                                   "method": lambda: ob.v.copy()}[how](), ("copy", ob.kind), name=name)
    if not out.ok:
        raise finding(("copy refused", ob.kind), f"{code} raised {out.exc!r}")
    return Obj(name, out.value, ob.kind, ob.bounded, ob.limit, set(ob.tags))


def check_output(case: Case, ob: Obj, y: Any, yname: str, n: int, what: str) -> None:
    case.check(isinstance(y, np.ndarray) and y.dtype == np.float64 and y.shape == (n,),
               f"{yname}.dtype == np.float64 and {yname}.shape == ({n},)", ("output shape", ob.kind, what),
               f"{ob.kind}.{what}: expected a float64 array of shape ({n},), got "
               f"{type(y).__name__} {getattr(y, 'dtype', '')} {getattr(y, 'shape', '')}")
    if ob.bounded and not fin(y):
        case.check(False, f"fin({yname})", ("non-finite output", ob.kind, ob.where()),
                   f"{ob.kind}.{what} ({ob.where()}): finite input, non-finite output "
                   f"{_short(repr(y[~np.isfinite(y)][:4]))}")
    if ob.bounded:
        case.check(fin_state(ob.v), f"fin_state({ob.var})", ("non-finite output", ob.kind, ob.where()),
                   f"{ob.kind}.{what} ({ob.where()}): the state is no longer finite")
    if ob.kind == "InversePreisach" and n:
        lo, hi = ob.v.input_range
        case.check(bool(np.all((y >= lo) & (y <= hi))), f"np.all(({yname} >= {ob.var}.input_range[0]) & "
                   f"({yname} <= {ob.var}.input_range[1]))", ("inverse outside its input range", ob.kind, what),
                   f"InversePreisach.{what}: inputs outside the operator's range {lo!r}..{hi!r}")
    if ob.kind == "Preisach":
        w = ob.v.total_weight
        if np.isfinite(w):
            case.check(bool(np.all(np.abs(y) <= w * (1 + 1e-9) + 1e-300)),
                       f"np.all(np.abs({yname}) <= {ob.var}.total_weight * (1 + 1e-9) + 1e-300)",
                       ("output beyond the total weight", ob.kind, what), "Preisach output outside [-W, W]")


def require_finite_state(case: Case, ob: Obj) -> bool:
    """A stable processor's state must be finite; checked before the properties that need it, so a
    state that overflowed is reported as what it is (not as a refused pickle or round trip). False
    for an unstable one whose state overflowed (nothing is promised then: skip the property)."""
    if fin_state(ob.v):
        return True
    case.check(not ob.bounded, f"fin_state({ob.var})", ("non-finite output", ob.kind, ob.where()),
               f"{ob.kind} ({ob.where()}): the state is not finite")
    return False


def op_process(case: Case, ob: Obj, data: Any) -> None:
    x = case.bind("x", draw_signal(data))
    n_in = len(x.flat) if x.flat is not None else None
    outs = ["none", "none", "good", "same", "overlap", "short", "f32", "ro", "strided", "2d", "list", "unaligned"]
    how = pick(data, outs)
    if how in ("same", "overlap") and x.layout != "c":
        how = "good"
    n = len(x.v) if x.layout == "c" else (n_in if n_in is not None else 1)
    buf: Any = None
    if how == "good":
        buf = case.bind("o", A(np.full(n, 7.0), f"np.full({n}, 7.0)"))
    elif how == "same":
        buf = x
    elif how == "overlap":
        # x becomes the first n values of a 2n buffer and out the n values from its middle
        big = case.bind("b", A(np.concatenate([x.v, np.zeros(n)]), f"np.concatenate([{x.c}, np.zeros({n})])"))
        x = A(big.v[:n], f"{big.c}[:{n}]", x.flat, "c")
        buf = A(big.v[n // 2:n // 2 + n], f"{big.c}[{n // 2}:{n // 2 + n}]")
    elif how != "none":
        m = n + 1 if how == "short" else n
        make = {"short": (lambda: np.empty(m), f"np.empty({m})"),
                "f32": (lambda: np.empty(m, np.float32), f"np.empty({m}, np.float32)"),
                "ro": (lambda: ro(np.empty(m)), f"ro(np.empty({m}))"),
                "strided": (lambda: np.empty(2 * m)[::2], f"np.empty({2 * m})[::2]"),
                "2d": (lambda: np.empty((m, 1)), f"np.empty(({m}, 1))"),
                "list": (lambda: [0.0] * m, f"[0.0] * {m}"),
                "unaligned": (lambda: unaligned(np.empty(m)), f"unaligned(np.empty({m}))")}[how]
        buf = case.bind("o", A(make[0](), make[1]))
    sname, before = snapshot(case, ob)
    twin = clone(case, ob) if (x.layout != "c" or buf is not None) else None
    yname = case.var("y")
    code = f"{ob.var}.process({x.c}" + (f", out={buf.c})" if buf is not None else ")")
    r = case.call(code, lambda: ob.v.process(x.v, out=None if buf is None else buf.v), ("process", ob.kind),
                  name=yname)
    flat = x.flat
    if not r.ok:
        case.check(snap(ob.v) == before, f"snap({ob.var}) == {sname}", ("refused call changed the state", ob.kind,
                   "process"), f"{code} raised {r.exc!r} but changed the state")
        valid = (flat is not None and x.layout in PLAIN and fin(flat) and bool(np.all(np.abs(flat) <= ob.limit))
                 and how in ("none", "good", "same", "overlap"))
        if valid:
            case.check(False, f"not isinstance({yname}, Exception)  # refused: {_short(repr(r.exc), 120)}",
                       ("valid input refused", ob.kind, x.layout, how), f"{code} refused valid input: {r.exc!r}")
        return
    y = r.value
    if flat is None:
        case.check(False, f"isinstance({yname}, Exception)", ("must-refuse input accepted", ob.kind, x.layout),
                   f"{code}: a {x.layout} input was accepted")
        return
    case.check(fin(flat), f"isinstance({yname}, Exception)  # non-finite input",
               ("non-finite input accepted", ob.kind, x.layout), f"{code}: non-finite input accepted")
    case.check(bool(np.all(np.abs(flat) <= ob.limit)), f"isinstance({yname}, Exception)  # input above {ob.limit:g}",
               ("input above the bound accepted", ob.kind), f"{code}: input above {ob.limit:g} accepted")
    check_output(case, ob, y, yname, len(flat), "process")
    if buf is not None and how in ("good", "same", "overlap"):
        case.check(y is buf.v, f"{yname} is {buf.c}", ("out not returned", ob.kind, how),
                   f"{code}: returned a new array, not out")
    if twin is not None:
        ty = case.var("y")
        tr = case.call(f"{twin.var}.process({lit(flat)})", lambda: twin.v.process(flat.copy()), ("process", ob.kind),
                       name=ty)
        case.check(tr.ok and same(y, tr.value) and snap(twin.v) == snap(ob.v),
                   f"same({yname}, {ty}) and snap({twin.var}) == snap({ob.var})",
                   ("layout or out changes the output", ob.kind, x.layout, how),
                   f"{code}: differs from the plain float64 call")


def op_sample(case: Case, ob: Obj, data: Any) -> None:
    a = draw_scalar(data)
    sname, before = snapshot(case, ob)
    yname = case.var("y")
    code = f"{ob.var}.process_sample({a.c})"
    r = case.call(code, lambda: ob.v.process_sample(a.v), ("process_sample", ob.kind), name=yname)
    want = scalar_expect(a)
    if not r.ok:
        case.check(snap(ob.v) == before, f"snap({ob.var}) == {sname}",
                   ("refused call changed the state", ob.kind, "process_sample"), f"{code} changed the state")
        if want is not None and np.isfinite(want) and abs(want) <= ob.limit and ob.bounded:
            case.check(False, f"not isinstance({yname}, Exception)", ("valid sample refused", ob.kind, type(a.v).__name__),
                       f"{code} refused a valid sample: {r.exc!r}")
        return
    y = r.value
    case.check(want is not None and bool(np.isfinite(want)) and abs(want) <= ob.limit,
               f"isinstance({yname}, Exception)  # this sample must be refused",
               ("bad sample accepted", ob.kind, type(a.v).__name__), f"{code}: accepted")
    case.check(isinstance(y, float), f"isinstance({yname}, float)", ("process_sample type", ob.kind),
               f"{code} returned {type(y).__name__}")
    if ob.bounded:
        case.check(bool(np.isfinite(y)), f"np.isfinite({yname})", ("non-finite output", ob.kind, ob.where()),
                   f"{code} ({ob.where()}): non-finite output {y!r}")


def op_reset(case: Case, ob: Obj, data: Any) -> None:
    case.call(f"{ob.var}.reset()", ob.v.reset, ("reset", ob.kind))
    ob.tags.clear()


def op_roundtrip(case: Case, ob: Obj, data: Any) -> None:
    """state(), a block, set_state() back, the same block: the same output bit for bit."""
    if not require_finite_state(case, ob):
        return
    x = case.bind("x", valid_signal(data))
    st_name = case.var("st")
    s = case.call(f"{ob.var}.state()", ob.v.state, ("state", ob.kind), name=st_name).value
    y1 = case.var("y")
    r1 = case.call(f"{ob.var}.process({x.c})", lambda: ob.v.process(x.v), ("process", ob.kind), name=y1)
    r = case.call(f"{ob.var}.set_state({st_name})", lambda: ob.v.set_state(s), ("set_state", ob.kind), name="_")
    case.check(r.ok, f"not isinstance(_, Exception)  # set_state refused its own state: {_short(repr(r.exc), 100)}",
               ("own state refused", ob.kind, ob.where()), f"set_state(state()) refused: {r.exc!r}")
    y2 = case.var("y")
    r2 = case.call(f"{ob.var}.process({x.c})", lambda: ob.v.process(x.v), ("process", ob.kind), name=y2)
    case.check(r1.ok == r2.ok and (not r1.ok or same(r1.value, r2.value)), f"same({y1}, {y2})",
               ("state round trip", ob.kind), "after set_state(state()) the same block gives another output")


def mutated_state(data: Any, s: np.ndarray) -> tuple:
    """A hostile variant of a flat state; returns (value, code)."""
    how = pick(data, ["put", "put", "scale", "len", "rand", "dtype", "2d", "swap"])
    s = np.array(s, dtype=np.float64).copy()
    n = s.shape[0]
    with np.errstate(all="ignore"):
        if how == "put" and n:
            i = data.draw(st.integers(0, n - 1))
            s[i] = data.draw(st.one_of(st.sampled_from(HOSTILE), st.floats(-1e3, 1e3)))
        elif how == "scale":
            s = s * 10.0 ** data.draw(st.integers(-320, 308))
        elif how == "len":
            d = data.draw(st.integers(-3, 3))
            s = s[:max(n + d, 0)] if d < 0 else np.concatenate([s, np.zeros(d)])
        elif how == "rand":
            s = np.random.default_rng(data.draw(st.integers(0, 999))).standard_normal(n) * \
                pick(data, [1.0, 1e3, 1e100, 1e150, 1e200, 1e300])
        elif how == "dtype":
            t = pick(data, ["float32", "int64", "complex128", "str", "object"])
            v = s.astype(t)
            return v, f"{lit(s)}.astype({t!r})"
        elif how == "2d":
            return s.reshape(1, -1), f"{lit(s)}.reshape(1, -1)"
        elif how == "swap" and n >= 2:
            i, j = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, n - 1))
            s[[i, j]] = s[[j, i]]
    return s, lit(s)


def op_set_state(case: Case, ob: Obj, data: Any) -> None:
    """A hostile state: refused with the state kept, or accepted and then it must not overflow."""
    s0 = ob.v.state()
    plant = hasattr(s0, "linear")
    if plant:
        part = "hysteresis" if s0.hysteresis is not None and data.draw(st.booleans()) else "linear"
        v, c = mutated_state(data, getattr(s0, part))
        other = s0.hysteresis if part == "linear" else s0.linear
        kw = {part: v, ("hysteresis" if part == "linear" else "linear"): other}
        value: Any = PlantState(**kw)
        code = f"PlantState({part}={c}, {'hysteresis' if part == 'linear' else 'linear'}={lit(other)})"
    else:
        value, code = mutated_state(data, np.ravel(s0))
        if ob.kind == "SosFilter" and data.draw(st.booleans()) and np.asarray(value).ndim == 1 \
                and np.asarray(value).dtype.kind == "f" and np.asarray(value).size % 2 == 0:
            value, code = np.asarray(value).reshape(-1, 2), f"{code}.reshape(-1, 2)"
    sname, before = snapshot(case, ob)
    r = case.call(f"{ob.var}.set_state({code})", lambda: ob.v.set_state(value), ("set_state", ob.kind))
    if not r.ok:
        case.check(snap(ob.v) == before, f"snap({ob.var}) == {sname}",
                   ("refused call changed the state", ob.kind, "set_state"), "set_state refused but changed the state")
        return
    ob.tags.add("set_state")
    # a state taken is the state kept: state() gives back what was set, bit for bit
    given = value.linear if plant else value
    got = ob.v.state().linear if plant else ob.v.state()
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        want = np.ravel(np.asarray(given, dtype=np.float64))
    # (a phaser with a fixed phi has no estimator: its 5 estimator values are taken and ignored)
    skip = 5 if ob.kind in ("HilbertPhaser", "PDPhaser") and ob.v.amplitudes is None else 0
    if ob.kind not in MEMORY_KINDS and want.shape == np.ravel(got).shape:
        case.check(same(np.ravel(got)[skip:], want[skip:]), f"same(np.ravel({ob.var}.state(){'.linear' if plant else ''}), "
                   f"np.ravel(np.asarray({code}{'.linear' if plant else ''}, dtype=float)))",
                   ("set_state then state differs", ob.kind), "state() is not what set_state took")
    x = case.bind("x", valid_signal(data, max_len=300))
    yname = case.var("y")
    r = case.call(f"{ob.var}.process({x.c})", lambda: ob.v.process(x.v), ("process", ob.kind), name=yname)
    if r.ok:
        check_output(case, ob, r.value, yname, len(x.flat), "process after set_state")
    elif ob.bounded:
        case.check(False, f"not isinstance({yname}, Exception)", ("valid input refused", ob.kind, "after set_state"),
                   f"after an accepted set_state a valid block is refused: {r.exc!r}")


def op_pickle(case: Case, ob: Obj, data: Any) -> None:
    if not require_finite_state(case, ob):
        return
    proto = data.draw(st.integers(0, pickle.HIGHEST_PROTOCOL))
    q = case.var("q")
    r = case.call(f"pickle.loads(pickle.dumps({ob.var}, {proto}))", lambda: pickle.loads(pickle.dumps(ob.v, proto)),
                  ("pickle", ob.kind), name=q)
    if not r.ok:
        case.check(False, f"not isinstance({q}, Exception)", ("pickle refused", ob.kind, ob.where()),
                   f"pickle round trip raised {r.exc!r}")
        return
    qo = Obj(q, r.value, ob.kind, ob.bounded, ob.limit, set(ob.tags) | {"unpickled"})
    continue_equal(case, ob, qo, data, "pickle round trip")


def continue_equal(case: Case, ob: Obj, other: Obj, data: Any, what: str) -> None:
    case.check(snap(other.v) == snap(ob.v), f"snap({other.var}) == snap({ob.var})", (what, ob.kind, "state"),
               f"{what}: another state")
    x = case.bind("x", valid_signal(data, max_len=2500))
    y1, y2 = case.var("y"), case.var("y")
    r1 = case.call(f"{ob.var}.process({x.c})", lambda: ob.v.process(x.v), ("process", ob.kind), name=y1)
    r2 = case.call(f"{other.var}.process({x.c})", lambda: other.v.process(x.v), ("process", ob.kind), name=y2)
    case.check(r1.ok == r2.ok and (not r1.ok or same(r1.value, r2.value)), f"same({y1}, {y2})", (what, ob.kind, "output"),
               f"{what}: another output")


def op_copy(case: Case, ob: Obj, data: Any) -> None:
    if not require_finite_state(case, ob):
        return
    how = pick(data, ["deepcopy", "copy"] + (["method"] if ob.kind in MEMORY_KINDS else []))
    continue_equal(case, ob, clone(case, ob, how), data, f"{how}")


class _Recording(pickle.Unpickler):
    """Records the globals a pickle refers to."""

    def __init__(self, f: Any) -> None:
        super().__init__(f)
        self.seen: set = set()

    def find_class(self, module: str, name: str) -> Any:
        self.seen.add((module, name))
        return super().find_class(module, name)


class _Restricted(pickle.Unpickler):
    """Loads only the globals the unmutated pickle used (a mutation cannot name another)."""

    def __init__(self, f: Any, allowed: set) -> None:
        super().__init__(f)
        self.allowed = allowed

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in self.allowed:
            raise pickle.UnpicklingError(f"fuzz: global {module}.{name} not in the original pickle")
        return super().find_class(module, name)


def _phaserkit_frame(exc: BaseException) -> Optional[str]:
    """The innermost phaserkit function an exception passed through (None: none did)."""
    root = str(Path(pk.__file__).parent)
    name = None
    tb = exc.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.startswith(root):
            name = f"{Path(tb.tb_frame.f_code.co_filename).stem}.{tb.tb_frame.f_code.co_name}"
        tb = tb.tb_next
    return name


def config_of(o: Any) -> bytes:
    """What a processor was built from (its constructor arguments), as bytes to compare."""
    if hasattr(o, "_args"):
        return pickle.dumps(o._args, 4)
    if hasattr(o, "_spec"):
        return pickle.dumps(o._spec, 4)
    red = o.__reduce__()
    return pickle.dumps(red[1][:4], 4)


def op_mutated_pickle(case: Case, ob: Obj, data: Any) -> None:
    if not require_finite_state(case, ob):
        return
    import io

    proto = data.draw(st.integers(2, pickle.HIGHEST_PROTOCOL))
    b = pickle.dumps(ob.v, proto)
    rec = _Recording(io.BytesIO(b))
    try:
        rec.load()
    except (ValueError, TypeError) as e:
        case.check(False, f"not isinstance(pickle.loads(pickle.dumps({ob.var}, {proto})), Exception)",
                   ("pickle refused", ob.kind, ob.where()), f"pickle round trip raised {e!r}")
    edits: list = []
    state_bytes = np.ascontiguousarray(np.ravel(ob.v.state() if not hasattr(ob.v.state(), "linear")
                                                else ob.v.state().linear), dtype=np.float64).tobytes()
    pos = b.find(state_bytes) if len(state_bytes) >= 8 else -1
    for _ in range(data.draw(st.integers(1, 3))):
        kind = pick(data, ["state", "flip", "set", "del", "ins", "cut", "f64"] if pos >= 0 else
                    ["flip", "set", "del", "ins", "cut", "f64"])
        i = data.draw(st.integers(0, len(b) - 1))
        if kind == "state":
            k = data.draw(st.integers(0, len(state_bytes) // 8 - 1))
            edits.append(("f64", pos + 8 * k, data.draw(st.sampled_from(HOSTILE))))
        elif kind == "flip":
            edits.append(("flip", i, data.draw(st.integers(0, 7))))
        elif kind == "set":
            edits.append(("set", i, data.draw(st.integers(0, 255))))
        elif kind == "del":
            edits.append(("del", i, data.draw(st.integers(1, 8))))
        elif kind == "ins":
            edits.append(("ins", i, data.draw(st.binary(min_size=1, max_size=8)).hex()))
        elif kind == "cut":
            edits.append(("cut", i))
        else:
            edits.append(("f64", i, data.draw(st.sampled_from(HOSTILE))))
    mb = mutate(b, edits)
    q = case.var("q")
    code = f"pickle.loads(mutate(pickle.dumps({ob.var}, {proto}), {lit(edits)}))"
    STATS.calls += 1
    case.emit(f"{q} = attempt(lambda: {code}, Exception)")
    err: Optional[BaseException] = None
    try:
        import io as _io

        loaded = _Restricted(_io.BytesIO(mb), rec.seen).load()
    except (KeyboardInterrupt, _StopRound):
        raise
    except BaseException as e:  # noqa: BLE001
        err = e
    if err is not None:
        where = _phaserkit_frame(err)
        bad = type(err).__name__ == "PanicException" or (where is not None and not isinstance(err, (ValueError, TypeError)))
        case.check(not bad, f"isinstance({q}, (ValueError, TypeError)) or not raised_in_phaserkit",
                   ("mutated pickle", ob.kind, type(err).__name__, where or "-"),
                   f"{code} raised {type(err).__name__} in {where}: {_short(str(err))}")
        return
    if type(loaded) is not type(ob.v) or not hasattr(loaded, "_native"):
        return  # another object, or one the pickle never built (its __setstate__ skipped)
    try:
        same_config = config_of(loaded) == config_of(ob.v)
    except Exception:  # noqa: BLE001 - arguments that no longer pickle: another configuration
        same_config = False
    qo = Obj(q, loaded, ob.kind, ob.bounded and same_config, ob.limit, {"mutated pickle"})
    x = case.bind("x", valid_signal(data, max_len=300))
    yname = case.var("y")
    r = case.call(f"{q}.process({x.c})", lambda: loaded.process(x.v), ("process after a mutated pickle", ob.kind),
                  name=yname)
    if r.ok:
        check_output(case, qo, r.value, yname, len(x.flat), "process after a mutated pickle")


def op_chunks(case: Case, ob: Obj, data: Any) -> None:
    """One block against the same block in random chunks (and sample by sample): bit for bit."""
    if not require_finite_state(case, ob):
        return
    x = case.bind("x", valid_signal(data, max_len=6000, scale=pick(data, [1.0, 1e3, 1e-3])))
    n = len(x.v)
    cuts = sorted(set(data.draw(st.lists(st.integers(0, n), max_size=6))))
    twin = clone(case, ob)
    yname = case.var("y")
    r = case.call(f"{ob.var}.process({x.c})", lambda: ob.v.process(x.v), ("process", ob.kind), name=yname)
    if not r.ok:
        if ob.bounded:
            case.check(False, f"not isinstance({yname}, Exception)", ("valid input refused", ob.kind, "chunks"),
                       f"a valid block was refused: {r.exc!r}")
        return
    check_output(case, ob, r.value, yname, n, "process")
    edges = [0, *cuts, n]
    pname = case.var("parts")
    rp = case.call(f"[{twin.var}.process({x.c}[a:b]) for a, b in zip({edges[:-1]!r}, {edges[1:]!r})]",
                   lambda: [twin.v.process(x.v[a:b]) for a, b in zip(edges[:-1], edges[1:])], ("process", ob.kind),
                   name=pname)
    STATS.calls += len(edges) - 2
    case.check(rp.ok, f"not isinstance({pname}, Exception)", ("valid input refused", ob.kind, "chunk"),
               f"a chunk of a valid block was refused: {rp.exc!r}")
    whole = np.concatenate(rp.value)
    case.check(same(r.value, whole) and snap(twin.v) == snap(ob.v),
               f"same({yname}, np.concatenate({pname})) and snap({twin.var}) == snap({ob.var})",
               ("chunking changes the output", ob.kind, ob.where()), f"chunks {edges} differ from one block")
    if n <= 300 and data.draw(st.booleans()):
        one = clone(case, ob)
        case.call(f"{one.var}.set_state({twin.var}.state())", lambda: one.v.set_state(twin.v.state()),
                  ("set_state", ob.kind))
        ys = case.var("ys")
        x2 = case.bind("x", valid_signal(data, max_len=300))
        rs = case.call(f"np.array([{one.var}.process_sample(float(v)) for v in {x2.c}], dtype=float)",
                       lambda: np.array([one.v.process_sample(float(v)) for v in x2.v], dtype=float),
                       ("process_sample", ob.kind), name=ys)
        STATS.calls += max(len(x2.v) - 1, 0)
        case.check(rs.ok, f"not isinstance({ys}, Exception)", ("valid sample refused", ob.kind, "chunks"),
                   f"a valid sample was refused: {rs.exc!r}")
        ys_v = rs.value
        yb = case.var("y")
        rb = case.call(f"{twin.var}.process({x2.c})", lambda: twin.v.process(x2.v), ("process", ob.kind), name=yb)
        if rb.ok:
            check_output(case, ob, rb.value, yb, len(x2.v), "process")
        if ob.bounded:
            case.check(fin(ys_v), f"fin({ys})", ("non-finite output", ob.kind, ob.where()),
                       f"{ob.kind}.process_sample ({ob.where()}): non-finite output")
        if ob.kind in MEMORY_KINDS:
            case.check(rb.ok and same(ys_v, rb.value), f"same({ys}, {yb})", ("one-sample path differs", ob.kind),
                       "process_sample differs from process")
        elif ob.bounded and rb.ok and len(ys_v):
            # fused multiply-adds round differently (docs/filters.md): equal to rounding, relative to
            # the output's peak, or to the input's when the output is itself rounding noise
            peak = max(float(np.max(np.abs(rb.value))), 1e-3 * float(np.max(np.abs(x2.v))), 1e-300)
            dev = float(np.max(np.abs(ys_v - rb.value))) / peak
            case.check(dev <= 1e-6, f"np.max(np.abs({ys} - {yb})) <= 1e-6 * max(np.max(np.abs({yb})), "
                       f"1e-3 * np.max(np.abs({x2.c})))",
                       ("one-sample path differs", ob.kind), f"process_sample differs from process by {dev:.3g} of the peak")


OPS = {
    "process": op_process, "sample": op_sample, "reset": op_reset, "roundtrip": op_roundtrip,
    "set_state": op_set_state, "pickle": op_pickle, "mutated_pickle": op_mutated_pickle, "chunks": op_chunks,
    "copy": op_copy,
}
OP_NAMES = ["process", "process", "process", "sample", "set_state", "set_state", "chunks", "roundtrip", "pickle",
            "mutated_pickle", "copy", "reset"]


def processor_case(case: Case, data: Any, kind: str) -> None:
    ob = build_processor(case, data, kind)
    if ob is None:
        return
    for _ in range(data.draw(st.integers(1, 8))):
        OPS[pick(data, OP_NAMES)](case, ob, data)


# ------------------------------------------------------------------------------- other cases
def small_phaser(data: Any, fs: float) -> tuple:
    """(make, code) of a phaser for a loop: a processor, a design or None."""
    what = pick(data, ["none", "sos", "variable", "hilbert", "pd", "design"])
    if what == "none":
        return (lambda: None), "None"
    if what == "sos":
        sos = stable_sections(data, data.draw(st.integers(1, 3)), 0.98)
        return (lambda: pk.SosFilter(sos)), f"pk.SosFilter({lit(sos)})"
    if what == "variable":
        amps = amplitude_grid(data, 2)
        table = np.stack([stable_sections(data, 2, 0.98) for _ in range(2)])
        est = pick(data, ["reversal", "instantaneous"])
        return ((lambda: pk.VariablePhaser(amps, table, estimator=est)),
                f"pk.VariablePhaser({lit(amps)}, {lit(table)}, estimator={est!r})")
    if what == "hilbert":
        phi, L = data.draw(st.floats(-60.0, 60.0)), pick(data, [5, 11, 21])
        return (lambda: pk.HilbertPhaser(phi, L)), f"pk.HilbertPhaser({lit(phi)}, {L})"
    if what == "pd":
        phi, r = data.draw(st.floats(-60.0, 60.0)), pick(data, [0.001, 0.01, 0.1])
        return (lambda: pk.PDPhaser(phi, r * fs, fs)), f"pk.PDPhaser({lit(phi)}, {lit(r * fs)}, {lit(fs)})"
    phi = data.draw(st.floats(-40.0, 40.0))
    band = (fs * 1e-4, fs * 1e-2)
    return ((lambda: design.lead_phaser(phi, band, order=2, method="oustaloup")),
            f"design.lead_phaser({lit(phi)}, {lit(band)}, order=2, method='oustaloup')")


def simulate_case(case: Case, data: Any) -> None:
    code, make, _ = plant_recipe(data)
    pv = case.var("p")
    r = case.call(code, make, ("constructor", "Plant"), name=pv)
    if not r.ok:
        return
    plant = Obj(pv, r.value, "Plant", True, float("inf"))
    make_ph, phc = small_phaser(data, plant.v.fs)
    phv = case.var("ph")
    rph = case.call(phc, make_ph, ("constructor", "loop phaser"), name=phv)
    if not rph.ok:
        return
    ph = rph.value
    kw: dict = {"phaser": ph, "gain": pick(data, [0.0, 0.0, 0.1, 0.5, 1.0, 2.0, 5.0, 50.0]),
                "bias": data.draw(st.floats(-1.0, 1.0)), "feedforward": True,
                "placement": pick(data, ["inside", "outside"])}
    codes = {"phaser": phv}
    if kw["gain"] > 0 and data.draw(st.integers(0, 3)) == 0:
        kw["feedforward"] = False
    if data.draw(st.booleans()):
        lo = data.draw(st.floats(-5.0, 0.0))
        kw["u_limits"] = (lo, lo + data.draw(st.floats(0.01, 10.0)))
    if kw["gain"] > 0 and data.draw(st.booleans()):
        fs = plant.v.fs
        ih = pick(data, [None, fs * 1e-3, fs * 1e-2])
        rh = pick(data, [None, fs * 0.01, fs * 0.2])
        lv = case.var("lf")
        rl = case.call(f"closedloop.pi_filter({lit(fs)}, {lit(ih)}, {lit(rh)})", lambda: closedloop.pi_filter(fs, ih, rh),
                       ("pi_filter",), name=lv)
        if not rl.ok:
            return
        kw["loop_filter"] = rl.value
        codes["loop_filter"] = lv
    ctl_code = "closedloop.Controller(" + ", ".join(f"{k}={codes.get(k, lit(v))}" for k, v in kw.items()) + ")"
    cv = case.var("c")
    rc = case.call(ctl_code, lambda: closedloop.Controller(**kw), ("Controller",), name=cv)
    if not rc.ok:
        return
    ref = case.bind("r", valid_signal(data, max_len=1500, scale=pick(data, [0.5, 1.0, 3.0])))
    nseg = data.draw(st.integers(1, 120))
    spn, sp = snapshot(case, plant)
    sph = None if not hasattr(ph, "state") else snap(ph)
    if sph is not None:
        case.emit(f"sph = snap({phv})")
    tv = case.var("tr")
    call = f"closedloop.simulate({pv}, {cv}, {ref.c}, n={nseg})"
    os.environ.pop("PHASERKIT_LOOP", None)
    r1 = case.call(call, lambda: closedloop.simulate(plant.v, rc.value, ref.v, n=nseg), ("simulate",), name=tv)
    case.check(snap(plant.v) == sp and (sph is None or snap(ph) == sph),
               f"snap({pv}) == {spn}" + (f" and snap({phv}) == sph" if sph is not None else ""),
               ("simulate changed the caller's objects",), "simulate changed the plant's or the phaser's state")
    if not r1.ok:
        return
    tr = r1.value
    m = len(ref.v)
    case.check(all(getattr(tr, k).shape == (m,) for k in ("u", "y", "v")) and fin(tr.y),
               f"{tv}.y.shape == ({m},) and fin({tv}.y)", ("simulate output",), "simulate: bad traces")
    if kw["gain"] > 0:
        case.emit("os.environ['PHASERKIT_LOOP'] = 'python'")
        os.environ["PHASERKIT_LOOP"] = "python"
        try:
            tv2 = case.var("tr")
            r2 = case.call(call, lambda: closedloop.simulate(plant.v, rc.value, ref.v, n=nseg), ("simulate",), name=tv2)
        finally:
            os.environ.pop("PHASERKIT_LOOP", None)
            case.emit("del os.environ['PHASERKIT_LOOP']")
        case.check(r2.ok and all(same(getattr(tr, k), getattr(r2.value, k)) for k in ("u", "y", "v")),
                   f"all(same(getattr({tv}, k), getattr({tv2}, k)) for k in 'uyv')",
                   ("native loop differs from the Python loop",), "the native loop and the Python loop differ")


def relay_basis_case(case: Case, data: Any) -> None:
    x = case.bind("x", draw_signal(data, max_len=300))
    n = data.draw(st.one_of(st.integers(1, 12), st.sampled_from([0, -1, 4096, 4097, 10**6, 2**62, 2**64])))
    lo = pick(data, [-1.0, 0.0, 2.0, -1e300, float("nan")])
    hi = lo + pick(data, [2.0, 1e-12, 0.0, -1.0, 1e308])
    init = pick(data, ["negative", "positive", "demagnetised", "bogus", [0.5, -0.2], [0.1, 0.5]])
    bname = case.var("B")
    code = f"pk.preisach.relay_basis({x.c}, {n}, {lit(lo)}, {lit(hi)}, initial={lit(init)})"
    r = case.call(code, lambda: pk.preisach.relay_basis(x.v, n, lo, hi, initial=init), ("relay_basis",), name=bname)
    if not r.ok:
        return
    B = r.value
    flat = x.flat
    case.check(flat is not None and fin(flat), f"isinstance({bname}, Exception)  # must refuse this input",
               ("relay_basis accepted bad input", x.layout), "relay_basis accepted non-finite or 2-D input")
    cells = n * (n + 1) // 2
    case.check(B.shape == (len(flat), cells) and fin(B) and bool(np.all(np.abs(B) <= 1.0)),
               f"{bname}.shape == ({len(flat)}, {cells}) and fin({bname}) and np.all(np.abs({bname}) <= 1)",
               ("relay_basis output",), f"relay_basis: shape {B.shape}, entries outside [-1, 1] or not finite")
    if n > 64 or not len(flat):
        return
    W = np.tril(np.random.default_rng(n).uniform(0.0, 1.0, (n, n)))
    pr = case.call(f"pk.Preisach.from_density(np.tril(np.random.default_rng({n}).uniform(0.0, 1.0, ({n}, {n}))), "
                   f"{lit(lo)}, {lit(hi)}, initial={lit(init)}).process({lit(flat)})",
                   lambda: pk.Preisach.from_density(W, lo, hi, initial=init).process(flat), ("relay_basis",))
    if pr.ok and len(flat) and n <= 64:
        dev = float(np.max(np.abs(B @ W[np.tril_indices(n)] - pr.value)))
        case.check(dev <= 1e-9 * max(1.0, float(W.sum())), "np.allclose(B @ W[np.tril_indices(n)], y)",
                   ("relay_basis disagrees with from_density",), f"relay_basis @ w differs by {dev:.3g}")


def design_case(case: Case, data: Any) -> None:
    what = pick(data, ["lead", "lead", "hilbert", "pd", "variable", "zpk", "bilinear", "loop_gain"])
    phi = data.draw(st.one_of(st.floats(-89.0, 89.0), st.sampled_from([0.0, 90.0, -90.0, 89.999, float("nan")])))
    f1 = pick(data, [1e-3, 0.01, 1.0, 100.0, 1e-300, 1e300])
    band = (f1, f1 * pick(data, [1.5, 10.0, 100.0, 1e5, 1e20, 1.0, 0.5]))
    fs = band[1] * pick(data, [2.5, 10.0, 1000.0, 1.5, 1e6])
    if what == "lead":
        order = data.draw(st.integers(0, 8))
        method = pick(data, ["minimax", "paper", "oustaloup", "matsuda", "bogus"])
        kw = {}
        if method == "minimax" and data.draw(st.integers(0, 3)) == 0:
            kw["max_gain_range_db"] = data.draw(st.floats(-1.0, 40.0))
        code = f"design.lead_phaser({lit(phi)}, {lit(band)}, {order}, {method!r}{', ' + kwcode(kw) if kw else ''})"
        make: Callable[[], Any] = lambda: design.lead_phaser(phi, band, order, method, **kw)  # noqa: E731
    elif what == "hilbert":
        L = data.draw(st.one_of(st.sampled_from([3, 5, 31, 101]), st.integers(-1, 60)))
        win = pick(data, ["hamming", "hann", "blackman", "boxcar", ("kaiser", 8.0), "bogus"])
        code = f"design.hilbert_phaser({lit(phi)}, {L}, {lit(win)})"
        make = lambda: design.hilbert_phaser(phi, L, win)  # noqa: E731
    elif what == "pd":
        ro_hz = pick(data, [None, band[1], band[0] * 0.5, 1e300])
        code = f"design.pd_phaser({lit(phi)}, {lit(band[0])}, rolloff_hz={lit(ro_hz)})"
        make = lambda: design.pd_phaser(phi, band[0], rolloff_hz=ro_hz)  # noqa: E731
    elif what == "variable":
        m = data.draw(st.integers(1, 3))
        amps = amplitude_grid(data, m)
        phis = data.draw(st.lists(st.floats(-80.0, 80.0), min_size=m, max_size=m))
        order = data.draw(st.integers(1, 3))
        method = pick(data, ["minimax", "oustaloup", "matsuda"])
        code = f"design.variable_phaser({lit(amps)}, {lit(phis)}, {lit(band)}, {order}, {method!r})"
        make = lambda: design.variable_phaser(amps, phis, band, order, method)  # noqa: E731
    elif what == "zpk":
        z = data.draw(st.lists(st.floats(-1e3, 1e3), max_size=4))
        p = data.draw(st.lists(st.floats(-1e3, 1e3), max_size=4))
        k = data.draw(anyfloat)
        code = f"design.from_zpk({lit(z)}, {lit(p)}, {lit(k)}, {lit(band)})"
        make = lambda: design.from_zpk(z, p, k, band)  # noqa: E731
    elif what == "bilinear":
        z = data.draw(st.lists(st.floats(-1e6, 1e6), max_size=4))
        p = data.draw(st.lists(st.floats(-1e6, 1e6), max_size=4))
        k, fw = data.draw(anyfloat), data.draw(st.floats(0.0, fs))
        code = f"design.bilinear_sos({lit(z)}, {lit(p)}, {lit(k)}, {lit(fs)}, {lit(fw)})"
        make = lambda: design.bilinear_sos(z, p, k, fs, fw)  # noqa: E731
    else:
        f = np.geomspace(1e-2, 1e2, 50)
        tau = data.draw(st.floats(1e-3, 10.0))
        order = data.draw(st.integers(1, 4))
        P = 1.0 / (1.0 + 1j * f * tau) ** order
        margin = data.draw(st.floats(-10.0, 200.0))
        auth = pick(data, [None, 1.0, (-1.0, 2.0), 0.0, -1.0])
        code = (f"design.loop_gain((np.geomspace(1e-2, 1e2, 50), 1.0 / (1.0 + 1j * np.geomspace(1e-2, 1e2, 50) * "
                f"{lit(tau)}) ** {order}), None, {lit(margin)}, {lit(auth)})")
        make = lambda: design.loop_gain((f, P), None, margin, auth)  # noqa: E731
    dv = case.var("d")
    r = case.call(code, make, ("design", what), name=dv)
    if not r.ok or what in ("loop_gain",):
        return
    d = r.value
    if what == "bilinear":
        case.check(fin(d) and d.ndim == 2 and d.shape[1] == 6, f"fin({dv})", ("design output", what),
                   "bilinear_sos: non-finite or misshapen sections")
        return
    if data.draw(st.integers(0, 4)) == 0 and hasattr(d, "report"):
        case.call(f"{dv}.report({lit(fs) if what == 'variable' else ''})",
                  lambda: d.report(fs) if what == "variable" else d.report(), ("design report", what))
    sv = case.var("f")
    r = case.call(f"{dv}.stream({lit(fs)})", lambda: d.stream(fs), ("design stream", what), name=sv)
    if not r.ok:
        return
    x = case.bind("x", valid_signal(data, max_len=500))
    yv = case.var("y")
    ry = case.call(f"{sv}.process({x.c})", lambda: r.value.process(x.v), ("design stream process", what), name=yv)
    if ry.ok and what in ("lead", "hilbert", "pd", "variable"):  # (from_zpk takes any gain, poles on the axis)
        case.check(fin(ry.value), f"fin({yv})", ("design stream output", what), "a designed filter gave non-finite output")
    if what in ("lead", "zpk") and data.draw(st.booleans()):
        jv = case.var("j")
        rj = case.call(f"design.from_json(design.to_json({dv}))", lambda: design.from_json(design.to_json(d)),
                       ("design json", what), name=jv)
        case.check(rj.ok and same(np.asarray(rj.value.zeros), np.asarray(d.zeros)) and
                   same(np.asarray(rj.value.poles), np.asarray(d.poles)),
                   f"same({jv}.zeros, {dv}.zeros) and same({jv}.poles, {dv}.poles)", ("design json round trip", what),
                   "to_json/from_json changed the design")
        case.call(f"design.c_header({dv}, {lit(fs)})", lambda: design.c_header(d, fs), ("design c_header", what))


def native_case(case: Case, data: Any) -> None:
    """The private native entry points with arguments the Python layer would not pass."""
    N = _native
    # pyo3's refusals of what only a direct caller can pass: an int that does not fit
    # (OverflowError); one object passed twice (the borrow check's RuntimeError, see below)
    allowed = (ValueError, TypeError, OverflowError)
    extra: tuple = ()

    def arr(max_size: int = 20) -> A:
        vals = data.draw(st.lists(st.one_of(st.floats(-3.0, 3.0), anyfloat), max_size=max_size))
        a = np.array(vals, dtype=np.float64)
        if data.draw(st.integers(0, 5)) == 0:
            return A(np.repeat(a, 2)[::2], f"np.repeat({lit(a)}, 2)[::2]")
        return A(a, lit(a))

    size = st.one_of(st.integers(0, 8), st.sampled_from([-1, 2**31, 2**32 + 1, 2**62, 2**64]))
    which = pick(data, ["sos", "variable", "hilbert", "pd", "relays", "density", "basis", "rows", "nnls", "plant",
                        "loop"])
    fl = lambda: A(data.draw(anyfloat), "")  # noqa: E731
    word = lambda: A(pick(data, ["x", "", "linear", "reversal", "df1", "points"]), "")  # noqa: E731
    sz = lambda: A(data.draw(size), "")  # noqa: E731

    def one_bad(good: list, bad: list) -> list:
        """The arguments of a valid call, with (half of the time) one replaced by a hostile one."""
        k = data.draw(st.integers(-len(good), len(good) - 1))
        args = list(good)
        if k >= 0:
            args[k] = bad[k]()
        return [a if a.c else A(a.v, lit(a.v)) for a in args]

    if which in ("sos", "variable", "hilbert", "pd", "relays"):
        if which == "sos":
            good = [arg(stable_sections(data, data.draw(st.integers(1, 4))).ravel())]
            bad = [lambda: arr(24)]
            cls: Any = N.SosFilter
        elif which == "variable":
            ns = data.draw(st.integers(1, 3))
            table = np.stack([stable_sections(data, ns) for _ in range(2)]).ravel()
            good = [arg(np.array([0.5, 2.0])), arg(table), arg(ns), arg("linear"), arg(1), arg("reversal"), arg(None),
                    arg(0.0), arg(1.0), arg(0.01), arg(0.5), arg("df1")]
            bad = [lambda: arr(5), lambda: arr(40), sz, word, sz, word, fl, fl, fl, fl, fl, word]
            cls = N.VariablePhaser
        elif which == "hilbert":
            good = [arg(np.hamming(11)), arg(np.zeros(0)), arg(np.array([30.0])), arg(None), arg(None), arg(0.0), arg(1.0),
                    arg(0.0), arg(0.0)]
            bad = [lambda: arr(12), lambda: arr(4), lambda: arr(4), word, fl, fl, fl, fl, fl]
            cls = N.HilbertPhaser
        elif which == "pd":
            good = [arg(1.0), arg(100.0), arg(10.0), arg(True), arg(np.zeros(0)), arg(np.array([20.0])), arg(None),
                    arg(0.0), arg(1.0), arg(0.0), arg(0.0)]
            bad = [fl, fl, fl, lambda: A(data.draw(WEIRD), ""), lambda: arr(4), lambda: arr(4), word, fl, fl, fl, fl]
            cls = N.PDPhaser
        else:
            good = [arg(np.array([1.0, 0.5])), arg(np.array([-1.0, 0.0])), arg(np.array([1.0, 2.0]))]
            bad = [lambda: arr(6)] * 3
            cls = N.Preisach.from_relays
        args = one_bad(good, bad)
        cname = {"relays": "Preisach.from_relays", "sos": "SosFilter", "variable": "VariablePhaser",
                 "hilbert": "HilbertPhaser", "pd": "PDPhaser"}[which]
        code = f"_native.{cname}({', '.join(a.c for a in args)})"
        make = lambda: cls(*(a.v for a in args))  # noqa: E731
    elif which == "density":
        n = data.draw(st.integers(0, 5))
        m = data.draw(st.integers(0, 5))
        w = np.abs(np.random.default_rng(n * 7 + m).standard_normal((n, m)))
        lo, hi = data.draw(anyfloat), data.draw(anyfloat)
        rev = arr(6) if data.draw(st.booleans()) else A(None, "None")
        code = (f"_native.Preisach.from_density(np.abs(np.random.default_rng({n * 7 + m}).standard_normal(({n}, {m}))), "
                f"{lit(lo)}, {lit(hi)}, {rev.c})")
        make = lambda: N.Preisach.from_density(w, lo, hi, rev.v)  # noqa: E731
    elif which in ("basis", "rows"):
        u = arr(30)
        n = data.draw(size)
        lo, hi = data.draw(anyfloat), data.draw(anyfloat)
        kind = pick(data, ["negative", "positive", "demagnetised", "points", "x"])
        pts = arr(6) if kind == "points" or data.draw(st.booleans()) else A(None, "None")
        steps = data.draw(st.one_of(st.none(), size))
        if which == "basis":
            code = f"_native.relay_basis({u.c}, {n}, {lit(lo)}, {lit(hi)}, {kind!r}, {pts.c}, {lit(steps)})"
            make = lambda: N.relay_basis(u.v, n, lo, hi, kind, pts.v, steps)  # noqa: E731
        else:
            rows = data.draw(st.lists(st.integers(-3, 40), max_size=6))
            sos = pick(data, [None, "ok", "bad"])
            sv = None if sos is None else (np.array([[1.0, 0.5, 0.0, 1.0, -0.5, 0.0]]) if sos == "ok" else np.ones((2, 5)))
            code = (f"_native.relay_basis_rows({u.c}, {n}, {lit(lo)}, {lit(hi)}, np.array({rows!r}, dtype=np.int64), "
                    f"{lit(sv)}, {kind!r}, {pts.c}, {lit(steps)})")
            make = lambda: N.relay_basis_rows(u.v, n, lo, hi, np.array(rows, dtype=np.int64), sv, kind, pts.v,  # noqa
                                              steps)
    elif which == "nnls":
        p = data.draw(st.integers(0, 6))
        q = p if data.draw(st.integers(0, 4)) else data.draw(st.integers(0, 6))
        seed = data.draw(st.integers(0, 99))
        h = np.random.default_rng(seed).standard_normal((q, q))
        h = h @ h.T if data.draw(st.booleans()) else h
        b = arr(p) if data.draw(st.integers(0, 3)) == 0 else A(np.ones(p), f"np.ones({p})")
        x0 = A(None, "None") if data.draw(st.booleans()) else arr(6)
        it = data.draw(size)
        hcode = f"np.random.default_rng({seed}).standard_normal(({q}, {q}))"
        code = f"_native.nnls_gram({hcode}, {b.c}, {x0.c}, {it})"
        make = lambda: N.nnls_gram(h, b.v, x0.v, it)  # noqa: E731
    elif which == "plant":
        num = data.draw(st.lists(anyfloat, max_size=5))
        den = data.draw(st.lists(st.one_of(st.floats(-10.0, 10.0), anyfloat), max_size=5))
        fs = data.draw(anyfloat)
        method = pick(data, ["bilinear", "zoh", "x"])
        sat = pick(data, [None, (-1.0, 1.0), (1.0, -1.0), (float("nan"), 1.0)])
        code = (f"_native.Plant({lit(fs)}, None, {lit(num)}, {lit(den)}, method={method!r}, input_saturation={lit(sat)}, "
                f"output_deadband={lit(sat)})")
        make = lambda: N.Plant(fs, None, num, den, method=method, input_saturation=sat, output_deadband=sat)  # noqa
    else:
        # the loop with processors of every kind, one object passed twice (a borrow conflict),
        # mismatched lengths, any gain and bounds
        objs = {"plant": "pk.Plant(100.0, linear=([1.0], [0.01, 1.0]))", "sos": "pk.SosFilter([[0.5, 0.5, 0.0, 1.0, 0.0, 0.0]])",
                "pre": "pk.Preisach.uniform(-1.0, 1.0, 5)", "pd": "pk.PDPhaser(20.0, 1.0, 100.0)", "none": "None"}
        roles = [pick(data, ["plant", "pre", "sos"]), pick(data, ["sos", "pd", "none", "pre", "plant"]),
                 pick(data, ["none", "sos", "pd", "plant"])]
        shared = pick(data, ["no", "no", "01", "12", "02"])
        names = []
        made: dict = {}
        for i, role in enumerate(roles):
            if shared != "no" and str(i) == shared[1] and roles[int(shared[0])] != "none":
                names.append(names[int(shared[0])])
                continue
            nm = case.var("o")
            case.emit(f"{nm} = {objs[role]}")
            made[nm] = None if role == "none" else eval(objs[role])
            names.append(nm)
        handles = [None if made[nm] is None else made[nm]._native for nm in names]
        n1, n2 = data.draw(st.integers(0, 40)), data.draw(st.integers(0, 40))
        gain, lo, hi, bound = (data.draw(st.one_of(st.floats(-5.0, 5.0), anyfloat)) for _ in range(4))
        ff, inside = data.draw(st.booleans()), data.draw(st.booleans())
        ref, tgt = sig("sine", n1, 3), sig("sine", n2, 4)
        hc = ", ".join(f"None if {nm} is None else {nm}._native" for nm in names)
        code = (f"_native.feedback_loop({hc}, sig('sine', {n1}, 3), sig('sine', {n2}, 4), gain={lit(gain)}, bias=0.0, "
                f"feedforward={ff}, inside={inside}, lo={lit(lo)}, hi={lit(hi)}, bound={lit(bound)})")
        make = lambda: _native.feedback_loop(*handles, ref, tgt, gain=gain, bias=0.0, feedforward=ff,  # noqa: E731
                                             inside=inside, lo=lo, hi=hi, bound=bound)
        if shared != "no":
            extra = (RuntimeError,)  # "Already borrowed": the one object cannot be lent twice
    ov = case.var("n")
    r = case.call(code, make, ("native", which), allowed=allowed + extra, name=ov)
    if not r.ok or which not in ("sos", "variable", "hilbert", "pd", "relays", "density", "plant"):
        return
    obj = r.value
    x = arr(40)
    for name, fn in (("process", lambda: obj.process(x.v)), ("process_sample", lambda: obj.process_sample(0.5)),
                     ("state", obj.state), ("reset", obj.reset), ("copy", obj.copy)):
        case.call(f"{ov}.{name}({x.c if name == 'process' else ('0.5' if name == 'process_sample' else '')})", fn,
                  ("native method", which, name), allowed=allowed)
    if which in ("relays", "density"):
        cap = data.draw(size)
        case.call(f"{ov}.set_capacity({cap})", lambda: obj.set_capacity(cap), ("native method", which, "set_capacity"),
                  allowed=allowed)
        tol = data.draw(anyfloat)
        case.call(f"{ov}.set_chatter_tol({lit(tol)})", lambda: obj.set_chatter_tol(tol),
                  ("native method", which, "set_chatter_tol"), allowed=allowed)
        kind = pick(data, ["negative", "positive", "demagnetised", "points", "x"])
        pts, steps = arr(8), data.draw(st.one_of(st.none(), size))
        case.call(f"{ov}.set_initial({kind!r}, {pts.c}, {lit(steps)})", lambda: obj.set_initial(kind, pts.v, steps),
                  ("native method", which, "set_initial"), allowed=allowed)
        s = arr(8)
        case.call(f"{ov}.set_state({s.c})", lambda: obj.set_state(s.v), ("native method", which, "set_state"),
                  allowed=allowed)
        case.call(f"{ov}.process({x.c})", lambda: obj.process(x.v), ("native method", which, "process"), allowed=allowed)
    elif which != "plant":
        s = arr(40)
        case.call(f"{ov}.set_state({s.c})", lambda: obj.set_state(s.v), ("native method", which, "set_state"),
                  allowed=allowed)


# ---------------------------------------------------------------------------------- the child
OTHER = {"simulate": simulate_case, "relay_basis": relay_basis_case, "design": design_case, "native": native_case}
# how often each kind of case comes, in a hundred
WEIGHTS = {**{k: 13 for k in PROCESSORS}, "simulate": 6, "relay_basis": 4, "design": 5, "native": 7}


def run_case(data: Any, fd: Optional[int]) -> None:
    if time.monotonic() > STATS.deadline or (
            STATS.round_failed_at is not None and time.monotonic() - STATS.round_failed_at > STATS.shrink_s):
        STATS.stopping = True
        raise _StopRound
    STATS.cases += 1
    if STATS.cases % 25 == 0 and STATS.progress is not None:
        STATS.progress()
    case = Case(fd)
    # the watchdog, re-armed at every case and left armed between them: a stall anywhere (a call,
    # Hypothesis between cases) ends the child with a traceback of where it was
    faulthandler.dump_traceback_later(CASE_TIMEOUT_S, exit=True)
    try:
        kind = STATS.kinds[data.draw(st.integers(0, len(STATS.kinds) - 1), label="case kind")]
        if kind in PROCESSORS:
            processor_case(case, data, kind)
        else:
            OTHER[kind](case, data)
    except Finding as f:
        record(f.sig, str(f), case.lines)
        if f.sig in STATS.reported:
            STATS.reported[f.sig] += 1
            return
        if STATS.round_failed_at is None:
            STATS.round_failed_at = time.monotonic()
        raise
    except _StopRound:
        raise
    except Exception as e:  # a mistake in this fuzzer: reported like a finding, so it gets fixed
        if type(e).__name__ in ("Frozen", "StopTest") or type(e).__module__.startswith("hypothesis"):
            raise
        sig = ("fuzzer error", type(e).__name__, traceback.extract_tb(e.__traceback__)[-1].lineno)
        record(sig, traceback.format_exc(), case.lines)
        if sig in STATS.reported:
            return
        STATS.round_failed_at = STATS.round_failed_at or time.monotonic()
        raise


def record(sig: tuple, message: str, lines: list) -> None:
    if sig in STATS.reported:
        return
    best = STATS.best.get(sig)
    if best is None or len("".join(lines)) < len("".join(best.lines)):
        STATS.best[sig] = Record(sig, message, list(lines), (best.count + 1) if best else 1)
    else:
        best.count += 1


def child_main(args: argparse.Namespace) -> int:
    global LINEAR_MAX
    out = Path(args.child)
    resource.setrlimit(resource.RLIMIT_AS, (args.memory_gb << 30, args.memory_gb << 30))
    faulthandler.enable()
    warnings.simplefilter("ignore")
    # the project's rule (pyproject's filterwarnings): a RuntimeWarning from phaserkit is an error
    warnings.filterwarnings("error", category=RuntimeWarning, module=r"phaserkit\..*")
    LINEAR_MAX = float(pk._native.LINEAR_MAX)
    fd = os.open(out / "case.py", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    findings = open(out / "findings.jsonl", "a")
    known = out / "reported.json"
    if known.exists():
        for s in json.loads(known.read_text()):
            STATS.reported[tuple(s)] = 0
    # modules the cases import lazily, imported before the clock starts (on a loaded machine the
    # first scipy.signal import can take longer than the watchdog's limit)
    import scipy.signal  # noqa: F401

    design.lead_phaser(30.0, (0.1, 10.0), order=2)
    closedloop.pi_filter(100.0, 1.0, 10.0)
    STATS.deadline = time.monotonic() + max(0.0, args.until - time.time())
    STATS.shrink_s = args.shrink_seconds
    only = WEIGHTS if args.only is None else args.only.split(",")
    STATS.kinds = [k for k in WEIGHTS if k in only for _ in range(WEIGHTS[k])]

    def write_progress() -> None:
        tmp = out / "progress.tmp"
        tmp.write_text(json.dumps({"calls": STATS.calls, "cases": STATS.cases, "outcomes": STATS.outcomes,
                                   "repeats": {"|".join(map(str, k)): v for k, v in STATS.reported.items()}}))
        tmp.replace(out / "progress.json")

    STATS.progress = write_progress
    rnd = 0
    while STATS.cases < args.cases and time.monotonic() < STATS.deadline:
        n = max(1, min(ROUND_EXAMPLES, args.cases - STATS.cases))
        STATS.round_failed_at = None
        STATS.stopping = False
        STATS.best = {}

        @hypothesis_seed(args.seed * 1_000_003 + rnd)
        @settings(max_examples=n, deadline=None, database=None, derandomize=False, report_multiple_bugs=True,
                  suppress_health_check=list(HealthCheck), phases=[Phase.generate, Phase.shrink],
                  verbosity=Verbosity.quiet, print_blob=False)
        @given(st.data())
        def fuzz(data: Any) -> None:
            run_case(data, fd)

        try:
            fuzz()
        except _StopRound:
            pass
        except BaseException as e:  # noqa: BLE001 - the findings are in STATS.best
            if not STATS.best and not STATS.stopping:
                STATS.best[("fuzzer error", type(e).__name__)] = Record(
                    ("fuzzer error", type(e).__name__), "".join(traceback.format_exception(e))[-3000:], [])
        for sig, rec in STATS.best.items():
            if sig in STATS.reported:
                continue
            STATS.reported[sig] = 0
            findings.write(json.dumps({"sig": list(map(str, sig)), "message": rec.message, "lines": rec.lines,
                                       "count": rec.count}) + "\n")
            findings.flush()
        write_progress()
        rnd += 1
    faulthandler.cancel_dump_traceback_later()
    return 0


# --------------------------------------------------------------------------------- the parent
def parent_main(args: argparse.Namespace) -> int:
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(1, 10**6)
    save = Path(args.save) if args.save else Path(tempfile.mkdtemp(prefix="fuzz_native-"))
    save.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="fuzz_native-work-"))
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONFAULTHANDLER="1")
    env.pop("PHASERKIT_LOOP", None)
    t0 = time.monotonic()
    calls = cases = children = crashes = 0
    results: list = []
    repeats: dict = {}
    outcomes: dict = {}
    reported: list = []
    budget = f"{args.seconds:g} s" + (f" or {args.cases} cases" if args.cases < 10**9 else "")
    print(f"fuzz_native: seed {seed}, budget {budget}" + (f", kinds {args.only}" if args.only else ""), flush=True)
    while True:
        left_s = args.seconds - (time.monotonic() - t0)
        left_cases = args.cases - cases
        if left_s <= 0.5 or left_cases <= 0:
            break
        (work / "reported.json").write_text(json.dumps(reported))
        for f in ("findings.jsonl", "progress.json", "case.py"):
            (work / f).unlink(missing_ok=True)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(work), "--seed", str(seed + 7919 * children),
               "--until", f"{time.time() + left_s:.3f}", "--cases", str(left_cases), "--memory-gb", str(args.memory_gb)]
        if args.only:
            cmd += ["--only", args.only]
        cmd += ["--shrink-seconds", str(args.shrink_seconds)]
        children += 1
        try:
            proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  timeout=left_s + 2 * CASE_TIMEOUT_S + 60)
            rc, err = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired as e:
            rc, err = None, (e.stderr or b"").decode(errors="replace") if isinstance(e.stderr, bytes) else (e.stderr or "")
        prog = json.loads((work / "progress.json").read_text()) if (work / "progress.json").exists() else {}
        calls += prog.get("calls", 0)
        cases += prog.get("cases", 0)
        for k, v in prog.get("outcomes", {}).items():
            outcomes[k] = outcomes.get(k, 0) + v
        for k, v in prog.get("repeats", {}).items():
            repeats[k] = repeats.get(k, 0) + v
        if (work / "findings.jsonl").exists():
            for line in (work / "findings.jsonl").read_text().splitlines():
                rec = json.loads(line)
                results.append(rec)
                reported.append(rec["sig"])
        if rc == 0:
            continue
        # the child died: a crash, a hang (faulthandler's timeout exits 1 after dumping) or worse
        crashes += 1
        lines = (work / "case.py").read_text().splitlines() if (work / "case.py").exists() else []
        if rc is None:
            what = "hang (the child did not finish)"
        elif rc < 0:
            what = f"crash: signal {signal.Signals(-rc).name}"
        elif "Timeout (" in err:
            what = f"hang: nothing done for {CASE_TIMEOUT_S:g} s"
        else:
            what = f"child exited with status {rc}"
        calls_run = [m.group(1) for m in (re.search(r"attempt\(lambda: ([\w.]+)\(", ln) for ln in lines) if m]
        sig = ["crash", what, calls_run[-1] if calls_run else "-"]
        if sig in reported:
            key = "|".join(sig)
            repeats[key] = repeats.get(key, 0) + 1
            continue
        reported.append(sig)
        results.append({"sig": sig, "message": f"{what}\n--- stderr (last lines) ---\n"
                        + "\n".join(err.strip().splitlines()[-25:]), "lines": lines, "count": 1})
        # a fresh seed for the next child, so it does not run into the same case at once
    elapsed = time.monotonic() - t0
    shutil.rmtree(work, ignore_errors=True)
    if not results and not args.save:
        shutil.rmtree(save, ignore_errors=True)
    print(f"fuzz_native: {calls} calls, {cases} cases, {len(results)} failures in {elapsed:.1f} s "
          f"({children} child process{'es' if children != 1 else ''}, {crashes} crashed or hung)", flush=True)
    if args.stats:
        print("calls by kind and outcome:")
        for k in sorted(outcomes):
            print(f"  {outcomes[k]:8d}  {k}")
    for i, rec in enumerate(results, 1):
        path = save / f"finding-{i}.py"
        key = "|".join(rec["sig"])
        more = repeats.get(key, 0)
        path.write_text(f"# {' / '.join(rec['sig'])}\n# " + rec["message"].replace("\n", "\n# ") + "\n" + PREAMBLE +
                        "\n" + "\n".join(rec["lines"]) + "\n")
        print(f"\nFAIL {i}: {' / '.join(rec['sig'])}" + (f" (seen {more} more times)" if more else ""))
        print("  " + rec["message"].strip().replace("\n", "\n  ")[:4000])
        print(f"  reproducer: {path} (the preamble, then these calls):")
        body = rec["lines"][-60:]
        if len(rec["lines"]) > 60:
            print(f"    ... {len(rec['lines']) - 60} earlier lines in the file")
        for ln in body:
            print("    " + (ln if len(ln) <= 400 else ln[:400] + " ..."))
    return 1 if results else 0


def main(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0, help="time budget (default 60)")
    p.add_argument("--cases", type=int, default=10**9, help="stop after this many cases (with --seed: reproducible)")
    p.add_argument("--seed", type=int, default=None, help="Hypothesis seed (default: random, printed)")
    p.add_argument("--save", default=None, help="folder for the reproducers (default: a new temporary folder)")
    p.add_argument("--shrink-seconds", type=float, default=SHRINK_SECONDS,
                   help=f"time to shrink each round's failures to small reproducers (default {SHRINK_SECONDS:g})")
    p.add_argument("--memory-gb", type=int, default=4, help="address-space limit of the child (GiB)")
    p.add_argument("--only", default=None, help="comma-separated case kinds (default: all): " + ", ".join(WEIGHTS))
    p.add_argument("--stats", action="store_true", help="print how many calls of each kind returned or raised what")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--until", type=float, default=0.0, help=argparse.SUPPRESS)  # the child's deadline (epoch s)
    args = p.parse_args(argv)
    if args.only is not None:
        bad = [k for k in args.only.split(",") if k not in WEIGHTS]
        if bad:
            p.error(f"--only: unknown case kind(s) {', '.join(bad)}; choose from {', '.join(WEIGHTS)}")
    if args.child:
        return child_main(args)
    return parent_main(args)


if __name__ == "__main__":
    sys.exit(main())
