"""The native feedback loop against the Python loop kept as its reference, on every connection.

The two run the same arithmetic in the same order on the same processors, so they must agree
bitwise; the tolerance below (1e-12 of the output span) is the issue's bar and only matters if a
processor's one-sample verb ever rounds differently from the kernel the loop calls.
"""

from __future__ import annotations

import copy
import threading

import numpy as np
import pytest

from phaserkit import Plant, Preisach, closedloop as cl, design, filters, plants
from phaserkit import _native

from _gil import assert_main_thread_runs_during  # noqa: E402
from _loop_standins import RelayPlant, SosPhaser  # noqa: E402
from _tolerance import assert_close_to_peak  # noqa: E402


def _both(plant, ctl, r, monkeypatch, **kw):
    """The simulation natively and with the Python loop forced (PHASERKIT_LOOP=python)."""
    native = cl.simulate(plant, ctl, r, **kw)
    with monkeypatch.context() as m:
        m.setenv("PHASERKIT_LOOP", "python")
        python = cl.simulate(plant, ctl, r, **kw)
    return native, python


def _mismatches(a: cl.Traces, b: cl.Traces) -> list[str]:
    """Signals and measures where two simulations differ by more than 1e-12 of the output span."""
    span = float(np.ptp(b.y))
    out = []
    for name in ("u", "y", "v"):
        x, z = getattr(a, name), getattr(b, name)
        if x.shape != z.shape or not np.max(np.abs(x - z)) <= 1e-12 * span:
            out.append(name)
    if a.measures != b.measures:
        out.append("measures")
    return out


def _phasers(fs: float, band: tuple[float, float], amplitude: float) -> dict:
    lead = design.lead_phaser(20.0, band)
    curve_a = np.linspace(0.2, 1.0, 9) * amplitude
    var = design.variable_phaser(curve_a, np.linspace(8.0, 25.0, 9), band)
    return {
        "none": None,
        "fixed": lead.stream(fs),
        "variable": var.stream(fs),
        "hilbert": design.hilbert_phaser(20.0, 31).stream(fs),
        "pd": design.pd_phaser(20.0, band[0] * 10).stream(fs),
    }


PRESETS = ["piezo", "sma"]


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("kind", ["none", "fixed", "variable", "hilbert", "pd"])
@pytest.mark.parametrize("placement", ["inside", "outside"])
def test_every_connection_matches_the_python_loop(preset, kind, placement, monkeypatch) -> None:
    p = getattr(plants, preset)()
    lo, hi = p.input_range
    bias, amp = 0.5 * (lo + hi), 0.3 * (hi - lo)
    band = {"piezo": (0.05, 5.0), "sma": (0.01, 0.1)}[preset]  # the demo's bands
    ph = _phasers(p.fs, band, amp)[kind]
    f = 2.0 * band[0]
    r = cl.sine(amp, f, p.fs, periods=2, offset=bias)
    lf = cl.pi_filter(p.fs, 0.2 * f, 20.0 * f)
    # the target line and a loop gain on the plant's own scale, as the demo sets them
    y_bias, g = cl.target_line(cl.open_loop(p, r, period=int(round(p.fs / f))))
    for ff in (True, False):
        ctl = cl.Controller(phaser=ph, gain=0.5 / g, bias=bias, y_bias=y_bias, model_gain=g, feedforward=ff,
                            u_limits=(lo, hi), loop_filter=lf, placement=placement)
        native, python = _both(p, ctl, r, monkeypatch)
        assert _mismatches(native, python) == [], (ff, kind)
    # no authority limit (and no loop filter on the slow plant: the piezo's fast linear part
    # needs the roll-off, else any gain oscillates)
    ctl = cl.Controller(phaser=ph, gain=0.3 / g, bias=bias, y_bias=y_bias, model_gain=g, placement=placement,
                        loop_filter=lf if preset == "piezo" else None)
    assert _mismatches(*_both(p, ctl, r, monkeypatch)) == []


def test_plants_with_static_stages_and_a_bare_operator(monkeypatch) -> None:
    h = Preisach.uniform(-1.0, 1.0, n=25)
    stage = Plant(200.0, hysteresis=h, linear=([1.0], [0.02, 1.0]), input_saturation=(-0.9, 0.9),
                  input_deadband=(-0.05, 0.05), output_deadband=(-0.02, 0.03), output_saturation=(-0.8, 0.8))
    r = cl.sine(0.7, 1.0, 200.0, periods=3)
    ph = design.lead_phaser(15.0, (0.1, 10.0)).stream(200.0)
    for plant in (stage, Plant(200.0, hysteresis=h), h):
        # an SosFilter loop filter runs the monomorphic loop, another processor the dyn one
        for lf in (None, cl.pi_filter(200.0, 0.2, 20.0), design.pd_phaser(5.0, 2.0).stream(200.0)):
            ctl = cl.Controller(phaser=ph, gain=0.4, loop_filter=lf, u_limits=(-0.85, 0.85))
            assert _mismatches(*_both(plant, ctl, r, monkeypatch, fs=200.0)) == [], (type(plant).__name__, lf)


def test_a_user_processor_runs_in_python_with_the_same_numbers(monkeypatch) -> None:
    # A stand-in plant written in Python: the loop cannot run natively, and says nothing about it.
    p = RelayPlant(100.0, -1.0, 1.0, n=12, linear=0.3)
    r = cl.sine(0.8, 0.5, 100.0, periods=2)
    ph = design.lead_phaser(15.0, (0.05, 5.0)).stream(100.0)
    ctl = cl.Controller(phaser=ph, gain=0.5)
    a, b = _both(p, ctl, r, monkeypatch)
    np.testing.assert_array_equal(a.y, b.y)
    # a Python phaser with a native plant: the Python loop too, and the native one disagrees
    # with nothing (same numbers as a Plant-free stand-in would give through the same loop)
    ctl = cl.Controller(phaser=SosPhaser(design.lead_phaser(15.0, (0.05, 5.0)).sos(100.0)), gain=0.5)
    q = Plant(100.0, hysteresis=Preisach.uniform(-1.0, 1.0, n=12), linear=0.3)
    a, b = _both(q, ctl, r, monkeypatch)
    np.testing.assert_array_equal(a.y, b.y)


def test_a_subclass_is_not_taken_for_the_native_class(monkeypatch) -> None:
    class Doubling(filters.SosFilter):
        def process_sample(self, u):  # noqa: ANN001, ANN201 - a user's override
            return 2.0 * super().process_sample(u)

    sos = design.lead_phaser(15.0, (0.05, 5.0)).sos(100.0)
    p = Plant(100.0, hysteresis=Preisach.uniform(-1.0, 1.0, n=12), linear=0.3)
    r = cl.sine(0.5, 0.5, 100.0, periods=2)
    doubled = cl.simulate(p, cl.Controller(phaser=Doubling(sos), gain=0.2), r)
    plain = cl.simulate(p, cl.Controller(phaser=filters.SosFilter(sos), gain=0.2), r)
    # the override is honoured (the loop ran in Python through it)
    assert np.max(np.abs(doubled.u - plain.u)) > 0.1 * np.ptp(plain.u)


def test_runaway_loops_stop_alike(monkeypatch) -> None:
    p = plants.piezo()
    r = cl.sine(1.0, 1.0, p.fs, periods=2)
    ph = design.lead_phaser(20.0, (0.05, 5.0)).stream(p.fs)
    for lf in (None, cl.pi_filter(p.fs, 0.5, None)):
        ctl = cl.Controller(phaser=ph, gain=50.0, loop_filter=lf)
        msgs = []
        for engine in ("native", "python"):
            with monkeypatch.context() as m:
                if engine == "python":
                    m.setenv("PHASERKIT_LOOP", "python")
                with pytest.raises(ValueError, match="gain: the loop diverged") as e:
                    cl.simulate(p, ctl, r)
                msgs.append(str(e.value))
        assert msgs[0] == msgs[1]


def test_native_loop_stops_at_the_same_sample_as_the_reference() -> None:
    p = plants.piezo()
    r = cl.sine(1.0, 1.0, p.fs, periods=2)
    ph = design.lead_phaser(20.0, (0.05, 5.0)).stream(p.fs)
    target = r.copy()
    kw = dict(gain=50.0, bias=0.0, feedforward=True, inside=True, lo=-np.inf, hi=np.inf, bound=1e3)
    u, y, v, done = _native.feedback_loop(copy.deepcopy(p)._native, copy.deepcopy(ph)._native, None, r, target, **kw)
    assert 0 < done < r.size
    assert np.all(np.isnan(y[done:])) and np.all(np.isfinite(y[:done]))
    ctl = cl.Controller(phaser=ph, gain=50.0)
    u2, y2, v2 = cl._python_loop(copy.deepcopy(p), copy.deepcopy(ph), None, r, target, ctl, -np.inf, np.inf, 1e3)
    np.testing.assert_array_equal(y, y2)
    np.testing.assert_array_equal(u, u2)


def test_native_loop_checks_its_arguments() -> None:
    p = plants.sma()
    r = np.linspace(0.0, 1.0, 50)
    kw = dict(gain=1.0, bias=0.0, feedforward=True, inside=True, lo=-1.0, hi=1.0, bound=1e3)
    with pytest.raises(ValueError, match="target"):
        _native.feedback_loop(p._native, None, None, r, r[:-1], **kw)
    bad = r.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match=r"reference\[7\]"):
        _native.feedback_loop(p._native, None, None, bad, r, **kw)
    with pytest.raises(ValueError, match="u_limits"):
        _native.feedback_loop(p._native, None, None, r, r, **{**kw, "lo": 1.0})
    with pytest.raises(TypeError, match="compensator: expected a native processor"):
        _native.feedback_loop(p._native, object(), None, r, r, **kw)
    # one object in two places would be two mutable borrows: refused, nothing runs
    f = filters.SosFilter([[0.5, 0.5, 0.0, 1.0, 0.0, 0.0]])
    before = f.state()
    with pytest.raises(RuntimeError, match="borrow"):
        _native.feedback_loop(p._native, f._native, f._native, r, r, **kw)
    np.testing.assert_array_equal(f.state(), before)


def test_the_loop_releases_the_gil() -> None:
    p = plants.piezo()
    r = cl.sine(1.0, 1.0, p.fs, periods=300)  # ~0.6 M samples: long enough to be seen
    ph = design.lead_phaser(20.0, (0.05, 5.0)).stream(p.fs)
    assert_main_thread_runs_during(
        lambda: _native.feedback_loop(p._native, ph._native, None, r, 0.1 * r, gain=0.01, bias=0.0, feedforward=True,
                                      inside=True, lo=-7.0, hi=7.0, bound=1e9)
    )


def test_a_second_thread_cannot_use_a_processor_the_loop_holds() -> None:
    p = plants.piezo()
    r = cl.sine(1.0, 1.0, p.fs, periods=300)
    ph = design.lead_phaser(20.0, (0.05, 5.0)).stream(p.fs)
    started = threading.Event()
    errors: list[str] = []
    refused = []

    def work() -> None:
        started.set()
        _native.feedback_loop(p._native, ph._native, None, r, 0.1 * r, gain=0.01, bias=0.0, feedforward=True,
                              inside=True, lo=-7.0, hi=7.0, bound=1e9)

    th = threading.Thread(target=work)
    th.start()
    started.wait()
    while th.is_alive():
        try:
            ph.process_sample(0.1)
        except RuntimeError as exc:  # "Already borrowed": the loop's borrow is seen
            refused.append(str(exc))
        except Exception as exc:  # pragma: no cover - would be a wrong kind of refusal
            errors.append(repr(exc))
    th.join()
    assert not errors
    assert refused, "no call was refused while the loop ran"


SCALARS = [1.0, np.float64(1.0), np.float32(1.0), np.float16(1.0), np.longdouble(1.0), 1, np.int64(1)]


def _processors() -> dict:
    h = Preisach.uniform(-1.0, 1.0, n=8)
    return {
        "SosFilter": filters.SosFilter([[0.5, 0.5, 0.0, 1.0, -0.2, 0.0]]),
        "VariablePhaser": design.variable_phaser([0.2, 0.6, 1.0], [10.0, 15.0, 20.0], (0.1, 10.0)).stream(100.0),
        "HilbertPhaser": design.hilbert_phaser(20.0, 15).stream(100.0),
        "PDPhaser": design.pd_phaser(20.0, 1.0).stream(100.0),
        "Preisach": h,
        "Plant": Plant(100.0, hysteresis=h, linear=([1.0], [0.1, 1.0])),
    }


@pytest.mark.parametrize("name", list(_processors()))
def test_process_sample_takes_any_real_scalar(name) -> None:
    ref = _processors()[name]
    x = np.array([0.3, -0.2, 0.7, 1.0])
    want = np.array([copy.deepcopy(ref).process(x)[-1]])
    for s in SCALARS:
        obj = copy.deepcopy(ref)
        for v in x[:-1]:
            obj.process_sample(v)
        got = obj.process_sample(s)
        assert type(got) is float
        assert_close_to_peak(np.array([got]), want, 1e-15, what=f"{name} {type(s).__name__}:")
    obj = copy.deepcopy(ref)
    obj.process(x[:2])
    twin = copy.deepcopy(obj)
    for bad, exc in ((np.float32("nan"), ValueError), (float("inf"), ValueError), (True, TypeError),
                     ("1.0", TypeError), (None, TypeError), (np.array([1.0, 2.0]), TypeError)):
        with pytest.raises(exc):
            obj.process_sample(bad)
    # refused samples left the memory as it was
    np.testing.assert_array_equal(obj.process(x), twin.process(x))
