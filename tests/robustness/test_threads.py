"""Two threads on the native calls: the memory rule of docs/contracts.md ("Native memory").

* A NaN that another thread flips into the input while calls run never comes out of a call
  without a ValueError and never gets into the state: each call either raises naming the flipped
  sample or gives bit for bit what a twin processor gives for the clean input, and the state ends
  equal to the twin's. For every processor class, at lengths either side of the thresholds that
  matter (numpy releases the GIL to allocate from 128 samples on; the native call releases it from
  2048 on and works in chunks of 2048, so a NaN in a later chunk is seen after the earlier ones
  ran, and the state must be put back).
* A call cannot use memory that a call which released the GIL is writing: every native entry
  point that takes an array (the list is read from `_native.pyi`, so a new one cannot be missed)
  refuses a view of it with ValueError, at every length; memory such a call only reads may be read
  by another call but not written.

The writers are a Python thread flipping one sample (it runs whenever the GIL is free) and numpy
writing a stretch around it with the GIL released (as any native code may). A race case is
bounded by a number of calls and a fraction of a second, whichever comes first, and asserts zero
bad outcomes whatever the interleaving was. The borrow cases are deterministic: the test keeps
the GIL (a long switch interval, no call that releases it) from the moment it sees the writer's
borrow live, so the writer cannot finish meanwhile.
"""

from __future__ import annotations

import ast
import contextlib
import re
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest
from scipy import signal

import phaserkit as pk
from phaserkit import _native

REPO = Path(__file__).resolve().parents[2]
LENGTHS = (1, 100, 128, 1000, 2047, 2048, 5000, 100_000)
SOS = signal.butter(4, 0.05, output="sos")


def makers() -> dict[str, Callable[[], Any]]:
    lo, hi = signal.butter(2, 0.05, output="sos"), signal.butter(2, 0.1, output="sos")
    return {
        "SosFilter": lambda: pk.SosFilter(SOS),
        "VariablePhaser": lambda: pk.VariablePhaser([0.5, 2.5], [lo, hi], estimator="instantaneous"),
        "HilbertPhaser": lambda: pk.HilbertPhaser(30.0, 31),
        "PDPhaser": lambda: pk.PDPhaser(30.0, 1.0, 1000.0),
        "Plant": lambda: pk.plants.piezo(),
        "Preisach": lambda: pk.Preisach.gaussian(-1.0, 1.0, n=12),
        "InversePreisach": lambda: pk.Preisach.gaussian(-1.0, 1.0, n=12).inverse(linear_gain=0.1),
    }


def _input_name(name: str) -> str:
    """What a processor's `process` calls its input (errors name it)."""
    return {"Plant": "u", "Preisach": "u", "InversePreisach": "y_target"}.get(name, "x")


MAKERS = makers()


def flat_state(p: Any) -> np.ndarray:
    s = p.state()
    parts = (s.linear, s.hysteresis) if hasattr(s, "linear") else (s,)
    return np.concatenate([np.ravel(a) for a in parts if a is not None])


@contextlib.contextmanager
def nan_flipped(x: np.ndarray, clean: np.ndarray, k: int) -> Iterator[None]:
    """Two threads turning x[k] into NaN and back: one in Python, one in numpy (GIL released)."""
    a = max(0, k - 1500)
    good, bad = clean[a:].copy(), clean[a:].copy()
    bad[k - a] = np.nan
    stop = threading.Event()
    ready = threading.Barrier(3)

    def flip_one() -> None:
        ready.wait()
        i = 0
        while not stop.is_set():
            x[k] = np.nan if i & 1 else clean[k]
            i += 1

    def write_stretch() -> None:
        ready.wait()
        i = 0
        while not stop.is_set():
            np.multiply(bad if i & 1 else good, 1.0, out=x[a:])
            i += 1

    threads = [threading.Thread(target=flip_one), threading.Thread(target=write_stretch)]
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # hand the GIL over often: many interleavings per case
    for t in threads:
        t.start()
    ready.wait()
    try:
        yield
    finally:
        stop.set()
        for t in threads:
            t.join()
        sys.setswitchinterval(old)
        x[:] = clean


def race(step: Callable[[int], bool], least_s: float = 0.15, most_s: float = 2.0, most_calls: int = 100_000) -> dict[str, int]:
    """`step(i)` (True: the call gave a result, False: it was refused) for `least_s` seconds
    and on until one gave a result (at most `most_s` seconds or `most_calls` calls): the counts.
    Time only bounds the work; what the test asserts does not depend on it."""
    done = {"ok": 0, "refused": 0}
    start = time.monotonic()
    i = 0
    while i < most_calls:
        elapsed = time.monotonic() - start
        if elapsed > most_s or (elapsed > least_s and done["ok"] > 0):
            break
        done["ok" if step(i) else "refused"] += 1
        i += 1
    return done


@pytest.mark.parametrize("n", LENGTHS)
@pytest.mark.parametrize("name", sorted(MAKERS))
def test_a_nan_flipped_during_calls_never_comes_through(name: str, n: int) -> None:
    make = MAKERS[name]
    p, twin = make(), make()
    clean = np.random.default_rng(n).uniform(-0.9, 0.9, n)
    warm = np.random.default_rng(1).uniform(-0.9, 0.9, 300)
    p.process(warm)
    twin.process(warm)
    x, o = clean.copy(), np.empty(n)
    k = n - 1  # in the last chunk: read after the others ran
    arg = _input_name(name)
    wrong, odd_errors = [], []

    def step(i: int) -> bool:
        try:
            y = p.process(x, out=o) if i & 1 else p.process(x)
        except ValueError as e:
            if f"{arg}[{k}]" not in str(e):
                odd_errors.append(str(e))
            return False
        if not np.array_equal(y, twin.process(clean)):
            wrong.append(i)
        return True

    with nan_flipped(x, clean, k):
        done = race(step)
    assert not wrong, f"{len(wrong)} of {done['ok']} calls gave something else than the clean input's output"
    assert not odd_errors, odd_errors[:3]
    assert done["ok"] > 0, done
    np.testing.assert_array_equal(flat_state(p), flat_state(twin))
    np.testing.assert_array_equal(p.process(clean), twin.process(clean))


def _basis_calls() -> dict[str, tuple[Callable[[np.ndarray], Any], int]]:
    """Stateless entry points whose input is flipped: (call on the input, its length)."""
    rows = np.array([0, 5, 700, 2999], dtype=np.int64)
    sos = np.asarray(signal.butter(2, 0.1, output="sos"))
    g = np.random.default_rng(2).normal(size=(40, 40))
    h = g @ g.T + 40 * np.eye(40)
    b = np.random.default_rng(3).normal(size=40)
    plant = pk.plants.piezo()
    kw = dict(gain=0.1, bias=0.0, feedforward=True, inside=True, lo=-7.0, hi=7.0, bound=1e9)
    return {
        "relay_basis": (lambda u: _native.relay_basis(u, 4, -1.0, 1.0), 3000),
        "relay_basis_rows": (lambda u: _native.relay_basis_rows(u, 4, -1.0, 1.0, rows, sos), 3000),
        "nnls_gram": (lambda hv: _native.nnls_gram(hv.reshape(40, 40), b), 1600),
        "lfilter_rows": (lambda x: _native.lfilter_rows(np.array([0.2, 0.1]), np.array([1.0, -0.7, 0.1]), x.reshape(3, 1000)), 3000),
        "sosfilt_rows": (lambda x: _native.sosfilt_rows(sos, x.reshape(3, 1000)), 3000),
        "running_median": (lambda x: _native.running_median(x, 7), 3000),
        "bspline_basis": (lambda x: _native.bspline_basis(np.array([-1.0] * 4 + [0.0] + [1.0] * 4), x), 3000),
        "feedback_loop": (lambda r: _native.feedback_loop(plant._native.copy(), None, None, r, 0.5 * np.ones(r.size), **kw)[:3], 5000),
    }


@pytest.mark.parametrize(
    "name", ["relay_basis", "relay_basis_rows", "nnls_gram", "lfilter_rows", "sosfilt_rows", "running_median", "bspline_basis", "feedback_loop"]
)
def test_a_nan_flipped_into_a_functions_input_never_comes_through(name: str) -> None:
    call, n = _basis_calls()[name]
    if name == "nnls_gram":
        g = np.random.default_rng(2).normal(size=(40, 40))
        clean = np.ravel(g @ g.T + 40 * np.eye(40))
    else:
        clean = np.random.default_rng(4).uniform(-0.9, 0.9, n)
    expect = call(clean)
    x = clean.copy()
    wrong = []

    def step(i: int) -> bool:
        try:
            got = call(x)
        except ValueError:
            return False
        pairs = zip(got, expect) if isinstance(got, tuple) else [(got, expect)]
        if not all(np.array_equal(a, e) for a, e in pairs):
            wrong.append(i)
        return True

    with nan_flipped(x, clean, n - 1):
        done = race(step)
    assert not wrong, f"{len(wrong)} of {done['ok']} results differ from the clean input's"
    assert done["ok"] > 0, done


# --- borrows --------------------------------------------------------------------------------

BIG = 4_000_000


@contextlib.contextmanager
def gil_kept() -> Iterator[None]:
    """This thread keeps the GIL until it blocks or calls something that releases it."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1000.0)
    try:
        yield
    finally:
        sys.setswitchinterval(old)


def _refused_by_registry(f: Callable[[], Any]) -> bool:
    try:
        f()
    except ValueError as e:
        return "this array" in str(e)
    return False


@contextlib.contextmanager
def another_call_using(buf: np.ndarray, writes: bool) -> Iterator[None]:
    """A second thread runs long native calls on `buf` (into it as `out`, or from it as the
    input) back to back with the GIL released; the body runs while one of them is live."""
    worker = _native.SosFilter(np.ascontiguousarray(SOS.ravel()))
    src = np.ones(buf.size)
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set():
            worker.process(src, buf) if writes else worker.process(buf, None)

    probe_filter = _native.SosFilter(np.ascontiguousarray(SOS.ravel()))
    # A read is refused only while a call writes `buf`; a write while any call uses it. Both
    # probes take the registry's answer without releasing the GIL when refused.
    probe = (lambda: probe_filter.set_state(buf[:4])) if writes else (lambda: probe_filter.process(np.zeros(4096), buf[:4096]))
    t = threading.Thread(target=run)
    with gil_kept():
        t.start()
        try:
            for _ in range(10_000):
                if _refused_by_registry(probe):
                    break
                time.sleep(0)  # let the worker take the GIL and start a call
            else:
                pytest.fail("the worker's call was never seen live")
            yield
            # the body released nothing: the same call is still live
            assert _refused_by_registry(probe)
        finally:
            stop.set()
            time.sleep(0)
    t.join()


def _stub_array_parameters() -> set[tuple[str, str, str]]:
    """(class or "", function, parameter) of every parameter of `_native` typed as an array."""
    tree = ast.parse((REPO / "python" / "phaserkit" / "_native.pyi").read_text(encoding="utf-8"))
    found = set()

    def visit(owner: str, fn: ast.FunctionDef) -> None:
        for a in fn.args.args + fn.args.kwonlyargs:
            if a.annotation is not None and re.search(r"NDArray|_F64", ast.unparse(a.annotation)):
                found.add((owner, fn.name, a.arg))

    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            visit("", node)
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    visit(node.name, item)
    return found


def _entry_points(v: Callable[..., np.ndarray]) -> dict[tuple[str, str, str], Callable[[], Any]]:
    """A call of every native entry point with one array argument a view `v(shape)` of memory in
    use by another call (the other arguments valid; objects built beforehand, since building
    them may release the GIL)."""
    nat = {name: make()._native for name, make in MAKERS.items()}
    f6 = np.ascontiguousarray(SOS.ravel())
    amp, phi = np.array([0.5, 2.0]), np.array([20.0, 40.0])
    tab = np.concatenate([f6, f6])
    win = np.hamming(31)
    est = (0.0, 0.0, 0.0, 0.0)
    ones = np.ones(3)
    r = np.linspace(0.0, 1.0, 50)
    h, b = np.eye(3), np.ones(3)
    loop = dict(gain=1.0, bias=0.0, feedforward=True, inside=True, lo=-1.0, hi=1.0, bound=1e3)
    pre = nat["Preisach"]
    hl_idx, hl_kind, hl_shape = np.array([0, 20, 40]), np.array([-1.0, 1.0, -1.0]), np.linspace(0.0, 1.0, 3)
    calls: dict[tuple[str, str, str], Callable[[], Any]] = {
        ("SosFilter", "__new__", "sos"): lambda: _native.SosFilter(v(12)),
        ("VariablePhaser", "__new__", "amplitudes"): lambda: _native.VariablePhaser(v(2), tab, 2, "linear", 2, "instantaneous", None, *est, "df1"),
        ("VariablePhaser", "__new__", "table"): lambda: _native.VariablePhaser(amp, v(24), 2, "linear", 2, "instantaneous", None, *est, "df1"),
        ("HilbertPhaser", "__new__", "window"): lambda: _native.HilbertPhaser(v(31), amp, phi, "instantaneous", None, *est),
        ("HilbertPhaser", "__new__", "amplitudes"): lambda: _native.HilbertPhaser(win, v(2), phi, "instantaneous", None, *est),
        ("HilbertPhaser", "__new__", "phi_deg"): lambda: _native.HilbertPhaser(win, amp, v(2), "instantaneous", None, *est),
        ("PDPhaser", "__new__", "amplitudes"): lambda: _native.PDPhaser(1.0, 1000.0, 100.0, False, v(2), phi, "instantaneous", *est),
        ("PDPhaser", "__new__", "phi_deg"): lambda: _native.PDPhaser(1.0, 1000.0, 100.0, False, amp, v(2), "instantaneous", *est),
        ("Plant", "set_state", "linear"): lambda: nat["Plant"].set_state(v(2), nat["Plant"].state()[1]),
        ("Plant", "set_state", "hysteresis"): lambda: nat["Plant"].set_state(np.zeros(2), v(2)),
        ("Preisach", "from_relays", "alpha"): lambda: _native.Preisach.from_relays(v(3), -ones, ones),
        ("Preisach", "from_relays", "beta"): lambda: _native.Preisach.from_relays(ones, v(3), ones),
        ("Preisach", "from_relays", "weight"): lambda: _native.Preisach.from_relays(ones, -ones, v(3)),
        ("Preisach", "from_density", "weights"): lambda: _native.Preisach.from_density(v(3, 3), -1.0, 1.0),
        ("Preisach", "from_density", "reversible"): lambda: _native.Preisach.from_density(np.eye(3), -1.0, 1.0, v(3)),
        ("Preisach", "set_initial", "points"): lambda: pre.set_initial("points", v(1)),
        ("Preisach", "set_state", "points"): lambda: pre.set_state(v(1)),
        ("InversePreisach", "set_state", "points"): lambda: nat["InversePreisach"].set_state(v(1)),
        ("", "relay_basis", "u"): lambda: _native.relay_basis(v(10), 3, -1.0, 1.0),
        ("", "relay_basis", "points"): lambda: _native.relay_basis(r, 3, -1.0, 1.0, "points", v(1)),
        ("", "relay_basis_rows", "u"): lambda: _native.relay_basis_rows(v(10), 3, -1.0, 1.0, np.array([1])),
        ("", "relay_basis_rows", "rows"): lambda: _native.relay_basis_rows(r, 3, -1.0, 1.0, v(2).view(np.int64)),
        ("", "relay_basis_rows", "sos"): lambda: _native.relay_basis_rows(r, 3, -1.0, 1.0, np.array([1]), v(1, 6)),
        ("", "relay_basis_rows", "points"): lambda: _native.relay_basis_rows(r, 3, -1.0, 1.0, np.array([1]), None, "points", v(1)),
        ("", "half_loops", "r"): lambda: _native.half_loops(v(50), r, hl_idx, hl_kind, hl_shape),
        ("", "half_loops", "y"): lambda: _native.half_loops(r, v(50), hl_idx, hl_kind, hl_shape),
        ("", "half_loops", "idx"): lambda: _native.half_loops(r, r, v(3).view(np.int64), hl_kind, hl_shape),
        ("", "half_loops", "kind"): lambda: _native.half_loops(r, r, hl_idx, v(3), hl_shape),
        ("", "half_loops", "shape"): lambda: _native.half_loops(r, r, hl_idx, hl_kind, v(3)),
        ("", "nnls_gram", "h"): lambda: _native.nnls_gram(v(3, 3), b),
        ("", "nnls_gram", "b"): lambda: _native.nnls_gram(h, v(3)),
        ("", "nnls_gram", "x0"): lambda: _native.nnls_gram(h, b, v(3)),
        ("", "lfilter_rows", "b"): lambda: _native.lfilter_rows(v(1), np.array([1.0, -0.5]), np.ones((2, 5))),
        ("", "lfilter_rows", "a"): lambda: _native.lfilter_rows(np.ones(1), v(2), np.ones((2, 5))),
        ("", "lfilter_rows", "x"): lambda: _native.lfilter_rows(np.ones(1), np.array([1.0, -0.5]), v(2, 5)),
        ("", "lfilter_rows", "zi"): lambda: _native.lfilter_rows(np.ones(1), np.array([1.0, -0.5]), np.ones((2, 5)), v(2, 1)),
        ("", "sosfilt_rows", "sos"): lambda: _native.sosfilt_rows(v(1, 6), np.ones((2, 5))),
        ("", "sosfilt_rows", "x"): lambda: _native.sosfilt_rows(np.array([[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]), v(2, 5)),
        ("", "sosfilt_rows", "zi"): lambda: _native.sosfilt_rows(np.array([[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]), np.ones((2, 5)), v(2, 1, 2)),
        ("", "bspline_basis", "t"): lambda: _native.bspline_basis(v(10), np.zeros(3)),
        ("", "bspline_basis", "x"): lambda: _native.bspline_basis(np.array([0.0] * 4 + [1.0] * 4), v(5)),
        ("", "running_median", "x"): lambda: _native.running_median(v(20), 3),
        ("", "feedback_loop", "reference"): lambda: _native.feedback_loop(nat["Plant"], None, None, v(50), r, **loop),
        ("", "feedback_loop", "target"): lambda: _native.feedback_loop(nat["Plant"], None, None, r, v(50), **loop),
    }
    for name in ("SosFilter", "VariablePhaser", "HilbertPhaser", "PDPhaser"):
        calls[(name, "set_state", "s")] = lambda q=nat[name]: q.set_state(v(q.state().size))
    for name, q in nat.items():
        x = _input_name(name)
        for n in (1, 100, 1000, 4096):
            calls[(name, "process", x, n)] = lambda q=q, n=n: q.process(v(n), None)  # type: ignore[index]
            calls[(name, "process", "out", n)] = lambda q=q, n=n: q.process(np.ones(n), v(n))  # type: ignore[index]
    return calls


def test_every_array_parameter_of_the_native_module_is_covered() -> None:
    covered = {key[:3] for key in _entry_points(lambda *s: np.zeros(s))}
    assert covered == _stub_array_parameters()


def test_memory_another_call_is_writing_is_refused_everywhere() -> None:
    buf = np.zeros(BIG)
    offset = iter(range(0, BIG, 10_000))

    def view(*shape: int) -> np.ndarray:
        start = next(offset)
        return buf[start : start + int(np.prod(shape))].reshape(shape)

    calls = _entry_points(view)
    accepted = []
    with another_call_using(buf, writes=True):
        for key, call in calls.items():
            if not _refused_by_registry(call):
                accepted.append(key)
    assert not accepted, accepted


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_out_into_memory_another_call_uses_is_refused_at_every_length(name: str) -> None:
    make = MAKERS[name]
    p, twin = make(), make()
    buf = np.zeros(BIG)
    for writes in (True, False):
        results = {}
        with another_call_using(buf, writes=writes):
            for n in (1, 100, 1000, 4096):
                results[("out", n)] = _refused_by_registry(lambda: p.process(np.ones(n), out=buf[:n]))
            # reading memory another call only reads is allowed (a shared borrow); short reads
            # only, which keep the GIL, so the other call is still live when they run
            for n in () if writes else (1, 100, 1000):
                results[("read", n)] = not _refused_by_registry(lambda: twin.process(buf[:n]) is p.process(buf[:n]))
        assert all(results.values()), {k: v for k, v in results.items() if not v}
    # the refused calls left the state alone (the twin ran only the reads both ran)
    np.testing.assert_array_equal(flat_state(p), flat_state(twin))


def test_the_gil_is_let_go_in_counted_places_only() -> None:
    """`blocks.rs` counts the calls that let go of the GIL (`without_gil`, and `zeros`: numpy
    lets go of it to allocate), which the short-block path relies on: no other file of the
    binding may call `allow_threads` or make a 1-D array of zeros to write into itself."""
    src = REPO / "rust" / "py" / "src"
    pattern = re.compile(r"allow_threads|PyArray1(::<f64>)?::zeros")
    users = sorted(p.name for p in src.glob("*.rs") if pattern.search(p.read_text(encoding="utf-8")))
    assert users == ["blocks.rs"]
