"""Tandem and feedback simulation: against hand-written loops, and the reduction of M_a."""

from __future__ import annotations

import dataclasses
import importlib
import pickle

import numpy as np
import pytest

from _loop_standins import RelayPlant, SosPhaser, VariableGainPhaser, lead_sos  # noqa: E402  (tests/ is on the path: conftest)

from phaserkit import closedloop as cl  # noqa: E402
from phaserkit import measures  # noqa: E402

from _tolerance import assert_close_to_peak, peak  # noqa: E402

FS = 100.0
F = 0.5
PER = int(FS / F)


@pytest.fixture
def plant() -> RelayPlant:
    return RelayPlant(FS, -1.0, 1.0, n=12, linear=0.3)


def lag_deg(r: np.ndarray, y: np.ndarray) -> float:
    k = np.arange(r.size)
    e = np.exp(-2j * np.pi * k / r.size)
    return float(np.degrees(np.angle(np.sum(y * e) / np.sum(r * e))))


def test_sine_ends_with_whole_min_to_min_periods() -> None:
    r = cl.sine(2.0, 0.5, 100.0, periods=2, offset=1.0, start="min")
    assert r.shape == (401,)
    assert r[0] == pytest.approx(-1.0) and r[-1] == pytest.approx(-1.0) and r[100] == pytest.approx(3.0)
    s = cl.sine(2.0, 0.5, 100.0, periods=2, offset=1.0)  # starts at the offset, no step
    assert s.shape == (451,)
    assert s[0] == pytest.approx(1.0) and s[1] < s[0] and s[50] == pytest.approx(-1.0)
    # the same whole periods at the end; sin of arguments up to 14 rad computed from another
    # sample index rounds to ~14 eps of the amplitude: 1e-12 of the peak (3) leaves > 100x
    assert_close_to_peak(s[-401:], r, 1e-12, what="whole periods:")
    with pytest.raises(ValueError, match="samples per period"):
        cl.sine(1.0, 40.0, 100.0)
    with pytest.raises(ValueError, match="amplitude"):
        cl.sine(-1.0, 1.0, 100.0)
    with pytest.raises(ValueError, match="start"):
        cl.sine(1.0, 1.0, 100.0, start="max")


def test_open_loop_is_the_plant_alone(plant: RelayPlant) -> None:
    r = cl.sine(0.8, F, FS, periods=2)
    tr = cl.open_loop(plant, r, period=PER)
    fresh = RelayPlant(FS, -1.0, 1.0, n=12, linear=0.3)
    # the same plant code on the same input: rounding at most, relative to the output's peak
    assert_close_to_peak(tr.y, fresh.process(r), 1e-12, what="open loop:")
    np.testing.assert_array_equal(tr.u, r)
    assert tr.structure == "open"
    # measures on the last period, by the measures module itself
    lu, ly = r[-PER - 1 :], tr.y[-PER - 1 :]
    assert tr.measures.M_a == pytest.approx(measures.loop_distance(lu, ly))
    assert tr.measures.M_l == pytest.approx(measures.loop_length(lu, ly))
    assert tr.measures.M_a_mean == pytest.approx(tr.measures.M_a / 101)


def test_tandem_equals_phaser_then_plant(plant: RelayPlant) -> None:
    sos = lead_sos(20.0, 0.05, 5.0, FS)
    r = cl.sine(0.6, F, FS, periods=2, offset=0.1)
    tr = cl.tandem(plant, SosPhaser(sos), r, bias=0.1, period=PER)
    u = 0.1 + SosPhaser(sos).process(r - 0.1)
    y = RelayPlant(FS, -1.0, 1.0, n=12, linear=0.3).process(u)
    # the bias is subtracted and added back, maybe in another order: an ulp or so of the peak;
    # 1e-12 of it (a relay at a threshold would flip only for an input exactly on it)
    assert_close_to_peak(tr.u, u, 1e-12, what="tandem u:")
    assert_close_to_peak(tr.y, y, 1e-12, what="tandem y:")
    assert tr.structure == "tandem"


def slow_feedback(plant, phaser, r, k, bias, y_bias, g, lim=(-np.inf, np.inf), loop_filter=None, inside=True):
    """The loop equations, written out: one sample of measurement delay."""
    y_prev = t_prev = y_bias + g * (r[0] - bias)
    ys = []
    for ri in r:
        e = t_prev - y_prev  # measurement and target of the previous sample
        t_prev = y_bias + g * (ri - bias)
        c = k * (loop_filter.process(np.array([e]))[0] if loop_filter is not None else e)
        if inside:
            u = bias + phaser.process(np.array([(ri - bias) + c]))[0]
        else:
            u = bias + phaser.process(np.array([ri - bias]))[0] + c
        u = min(max(u, lim[0]), lim[1])
        y_prev = plant.process(np.array([u]))[0]
        ys.append(y_prev)
    return np.array(ys)


@pytest.mark.parametrize(
    "k,bias,y_bias,g,placement,pi",
    [(1.5, 0.0, 0.0, 1.0, "inside", False), (0.7, 0.2, -0.1, 0.8, "inside", True),
     (0.7, 0.2, -0.1, 0.8, "outside", True), (2.0, 0.0, 0.0, 1.0, "outside", False)],
)
def test_feedback_matches_the_written_out_loop(plant: RelayPlant, k, bias, y_bias, g, placement, pi) -> None:
    sos = lead_sos(20.0, 0.05, 5.0, FS)
    # a PI with roll-off written as a plain SOS (what pi_filter builds)
    from scipy import signal

    zd, pd, kd = signal.bilinear_zpk([-2 * np.pi * 0.2], [0.0, -2 * np.pi * 5.0], 2 * np.pi * 5.0, FS)
    lf_sos = signal.zpk2sos(zd, pd, kd)
    lf = SosPhaser(lf_sos) if pi else None
    r = cl.sine(0.5, F, FS, periods=2, offset=bias)
    tr = cl.feedback(plant, SosPhaser(sos), r, k, bias=bias, y_bias=y_bias, model_gain=g, u_limits=(-0.9, 0.9),
                     loop_filter=lf, placement=placement)
    ref = slow_feedback(RelayPlant(FS, -1.0, 1.0, n=12, linear=0.3), SosPhaser(sos), r, k, bias, y_bias, g,
                        (-0.9, 0.9), SosPhaser(lf_sos) if pi else None, placement == "inside")
    # the same equations in another order (bias, gain, PI filter): rounding, relative to the peak
    assert_close_to_peak(tr.y, ref, 1e-12, what="feedback vs written-out loop:")
    assert tr.structure == "feedback"
    assert np.all(tr.u >= -0.9) and np.all(tr.u <= 0.9)


def test_compensation_reduces_hysteresis(plant: RelayPlant) -> None:
    r = cl.sine(0.8, F, FS, periods=3)
    open_ = cl.open_loop(plant, r, period=PER)
    lag = lag_deg(open_.r[open_.loop][:-1], open_.y[open_.loop][:-1])
    assert lag < -10  # the stand-in plant lags like a hysteretic transducer
    ph = SosPhaser(lead_sos(-lag, 0.05, 5.0, FS))
    tand = cl.tandem(plant, ph, r, period=PER)
    fb = cl.feedback(plant, ph, r, 2.0, period=PER)
    p_only = cl.feedback(plant, None, r, 2.0, period=PER)
    a0 = open_.measures.M_a
    assert tand.measures.M_a < 0.7 * a0
    assert fb.measures.M_a < 0.1 * a0
    assert fb.measures.M_a < 0.5 * p_only.measures.M_a  # the phaser does better than the gain alone
    # the first harmonic of y is brought in phase with r
    assert abs(lag_deg(fb.r[fb.loop][:-1], fb.y[fb.loop][:-1])) < 0.2 * abs(lag)


class Gain:
    """A static gain of 0.5: a plant without hysteresis (and without a Rust object)."""

    fs = FS

    def reset(self) -> None:
        pass

    def process(self, u, out=None):
        y = 0.5 * np.asarray(u, dtype=float)
        if out is not None:
            out[:] = y
            return out
        return y


def no_loop(r: np.ndarray) -> float:
    """Bound on M_a for a loop without hysteresis (was abs=1e-9, tied to nothing).

    M_a sums the distances of 101 point pairs (u, y) of the loop (measures.loop_distance, n = 100);
    without hysteresis each pair coincides up to the rounding of its interpolation, a few eps of
    the loop's size (the input's peak; y = 0.5 u here). 1e-12 x 101 x that size (measured
    7.3e-14 for amplitude 1, i.e. 1e-3 of the bound); a one-sample delay gives M_a > 1.
    """
    return 1e-12 * 101 * peak(r)


def test_linear_plant_has_no_loop_open_or_closed() -> None:
    # a static gain with no hysteresis: M_a is zero open loop and stays zero in feedback
    r = cl.sine(1.0, F, FS, periods=2)
    assert cl.open_loop(Gain(), r, period=PER).measures.M_a <= no_loop(r)
    tr = cl.feedback(Gain(), None, r, 1.0, model_gain=0.5, period=PER)
    assert tr.measures.M_a <= no_loop(r)
    # feedforward: y* reached exactly (measured equal); relative to the output's peak
    assert_close_to_peak(tr.y, 0.5 * r, 1e-12, what="feedforward:")


def test_any_streaming_phaser_works(plant: RelayPlant) -> None:
    small, large = lead_sos(10.0, 0.05, 5.0, FS), lead_sos(25.0, 0.05, 5.0, FS)
    ph = VariableGainPhaser(small, large, threshold=0.5)
    r = cl.sine(0.8, F, FS, periods=3)
    fb = cl.feedback(plant, ph, r, 1.0, period=PER)
    assert fb.measures.M_a < cl.open_loop(plant, r, period=PER).measures.M_a


def test_design_object_with_stream_is_accepted(plant: RelayPlant) -> None:
    class Design:  # what design.lead_phaser returns: .stream(fs) -> streaming filter
        def __init__(self) -> None:
            self.asked = []

        def stream(self, fs):
            self.asked.append(fs)
            return SosPhaser(lead_sos(20.0, 0.05, 5.0, fs))

    d = Design()
    r = cl.sine(0.8, F, FS, periods=2)
    tr = cl.tandem(plant, d, r, period=PER)
    direct = cl.tandem(plant, SosPhaser(lead_sos(20.0, 0.05, 5.0, FS)), r, period=PER)
    assert d.asked == [FS]
    np.testing.assert_allclose(tr.y, direct.y)


def test_callers_objects_are_untouched(plant: RelayPlant) -> None:
    ph = SosPhaser(lead_sos(20.0, 0.05, 5.0, FS))
    before_p, before_f = pickle.dumps(plant), pickle.dumps(ph)
    cl.feedback(plant, ph, cl.sine(0.8, F, FS, periods=1), 1.0)
    assert pickle.dumps(plant) == before_p and pickle.dumps(ph) == before_f


def test_results_are_frozen(plant: RelayPlant) -> None:
    tr = cl.open_loop(plant, cl.sine(0.8, F, FS, periods=3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        tr.fs = 1.0  # type: ignore[misc]
    # without a period the last complete loop is found by measures.loops
    assert tr.measures is not None and tr.loop is not None
    assert tr.loop.stop - tr.loop.start == PER + 1


def test_divergence_is_reported() -> None:
    class Integrator:  # y[n] = y[n-1] + u[n]: proportional feedback with K=3 is unstable
        fs = FS

        def __init__(self) -> None:
            self.acc = 0.0

        def reset(self) -> None:
            self.acc = 0.0

        def process(self, u, out=None):
            x = np.asarray(u, dtype=float)
            y = np.empty_like(x) if out is None else out
            for i, v in enumerate(x):
                self.acc += v
                y[i] = self.acc
            return y

    with pytest.raises(ValueError, match="diverged"):
        cl.feedback(Integrator(), None, cl.sine(1.0, F, FS, periods=3), 3.0, feedforward=False)


def test_bad_arguments() -> None:
    with pytest.raises(TypeError, match="phaser"):
        cl.Controller(phaser=42)
    with pytest.raises(ValueError, match="gain"):
        cl.Controller(gain=-1.0)
    with pytest.raises(ValueError, match="u_limits"):
        cl.Controller(u_limits=(1.0, 0.0))
    with pytest.raises(ValueError, match="placement"):
        cl.Controller(placement="beside")
    with pytest.raises(TypeError, match="loop_filter"):
        cl.Controller(loop_filter=3.0)
    with pytest.raises(TypeError, match="plant"):
        cl.open_loop(object(), np.zeros(10))
    class NoRate:
        def process(self, u, out=None):
            return np.asarray(u, dtype=float)

    with pytest.raises(ValueError, match="fs"):
        cl.open_loop(NoRate(), np.zeros(10))
    with pytest.raises(ValueError, match=r"r\[2\]"):
        cl.open_loop(RelayPlant(FS), [0.0, 0.1, np.nan])
    with pytest.raises(ValueError, match="gain"):
        cl.feedback(RelayPlant(FS), None, np.zeros(10), 0.0)


def test_grid_parallel_equals_serial(plant: RelayPlant) -> None:
    ctl = cl.Controller(phaser=SosPhaser(lead_sos(20.0, 0.05, 5.0, FS)), gain=1.0)
    amps, freqs = [0.4, 0.8], [0.5, 1.0]
    serial = cl.grid(plant, ctl, amps, freqs, periods=2, workers=1, progress=False)
    par = cl.grid(plant, ctl, amps, freqs, periods=2, workers=2, progress=True)
    np.testing.assert_allclose(par.M_a, serial.M_a)
    assert serial.M_a.shape == (2, 2)
    one = cl.evaluate(plant, ctl, 0.8, 1.0, periods=2)
    assert serial.M_a[1, 1] == pytest.approx(one.M_a)
    assert serial.P_a == pytest.approx(serial.M_a_mean.max())
    assert serial.structure == "feedback"
    with pytest.raises(ValueError, match=r"freqs_hz\[1\]"):
        cl.grid(plant, ctl, amps, [0.5, -1.0], workers=1, progress=False)


def _preset(name: str):
    plants = importlib.import_module("phaserkit.plants")
    return getattr(plants, name)()


@pytest.mark.parametrize("name", ["sma", "piezo"])
def test_feedback_reduces_hysteresis_on_presets(name: str) -> None:
    p = _preset(name)
    lo, hi = p.input_range
    bias, amp = 0.5 * (lo + hi), 0.35 * (hi - lo)
    f = 0.05 if p.fs < 100 else 0.5  # a few thousand samples per period
    per = int(round(p.fs / f))
    r = cl.sine(amp, f, p.fs, periods=2, offset=bias)
    open_ = cl.open_loop(p, r, period=per)
    lu, ly = open_.r[open_.loop][:-1], open_.y[open_.loop][:-1]
    g = float(np.ptp(ly) / np.ptp(lu))
    lag = lag_deg(lu - lu.mean(), ly - ly.mean())
    sos = lead_sos(min(max(-lag, 1.0), 60.0), f / 3, f * 3, p.fs)
    try:  # the native cascade when it is there (fast one-sample path), else the scipy stand-in
        from phaserkit.filters import SosFilter

        ph = SosFilter(sos)
    except ImportError:
        ph = SosPhaser(sos)
    y0 = float(np.mean(ly))
    # a modest loop gain with a roll-off well below the piezo plant's 100 Hz resonance
    fb = cl.feedback(p, ph, r, 0.5 / max(g, 1e-12), bias=bias, y_bias=y0, model_gain=g, period=per,
                     loop_filter=cl.pi_filter(p.fs, None, 4 * f), placement="outside", u_limits=(lo, hi))
    tand = cl.tandem(p, ph, r, bias=bias, period=per)
    assert tand.measures.M_a < 0.7 * open_.measures.M_a
    assert fb.measures.M_a < 0.5 * open_.measures.M_a


def test_run_cases_in_order_and_equal_to_simulate(plant: RelayPlant) -> None:
    ph = SosPhaser(lead_sos(20.0, 0.05, 5.0, FS))
    cases = [
        cl.Case(plant, cl.Controller(), 0.8, 0.5, periods=2),
        cl.Case(plant, cl.Controller(phaser=ph, gain=1.0), 0.6, 1.0, periods=2),
        cl.Case(plant, cl.Controller(phaser=ph), 0.4, 0.5, periods=2),
    ]
    par = cl.run_cases(cases, workers=2, progress=False)
    for c, tr in zip(cases, par):
        r = cl.sine(c.amplitude, c.freq_hz, FS, periods=2)
        ref = cl.simulate(plant, c.controller, r, period=int(FS / c.freq_hz))
        np.testing.assert_allclose(tr.y, ref.y)
        assert tr.measures == ref.measures
    with pytest.raises(TypeError, match=r"cases\[0\]"):
        cl.run_cases([(plant, cl.Controller())], workers=1)


def test_uncopyable_plant_is_borrowed_and_restored() -> None:
    class Sticky(RelayPlant):  # cannot be deep-copied, but has the state vocabulary
        def __deepcopy__(self, memo):
            raise TypeError("no copies")

        def state(self):
            return (self.state_up.copy(), self.zi.copy())

        def set_state(self, s):
            self.state_up, self.zi = s[0].copy(), s[1].copy()

    p = Sticky(FS, -1.0, 1.0, n=12, linear=0.3)
    p.process(np.array([0.9, 0.3]))  # some memory the simulation must not lose
    before = p.state()
    tr = cl.open_loop(p, cl.sine(0.8, F, FS, periods=2), period=PER)
    ref = cl.open_loop(RelayPlant(FS, -1.0, 1.0, n=12, linear=0.3), cl.sine(0.8, F, FS, periods=2), period=PER)
    np.testing.assert_allclose(tr.y, ref.y)  # reset before the run
    after = p.state()
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])

    class Opaque:
        fs = FS

        def __deepcopy__(self, memo):
            raise TypeError("no copies")

        def process(self, u, out=None):
            return np.asarray(u, dtype=float)

    with pytest.raises(TypeError, match="cannot be copied"):
        cl.open_loop(Opaque(), np.zeros(10))


class PureDelay:
    """Output = input delayed by `delay` samples (what a FIR phaser's centre tap does)."""

    def __init__(self, delay: int) -> None:
        self.delay = delay
        self.reset()

    def reset(self) -> None:
        self.buf = np.zeros(self.delay)

    def process(self, x, out=None):
        xx = np.concatenate([self.buf, np.asarray(x, dtype=float)])
        y = xx[: len(xx) - self.delay].copy()
        self.buf = xx[len(xx) - self.delay :]
        if out is not None:
            out[:] = y
            return out
        return y


def test_phaser_delay_is_compensated_on_the_reference() -> None:
    d = PureDelay(7)
    m = cl.evaluate(Gain(), cl.Controller(phaser=d), 1.0, F, periods=2)
    assert m.M_a <= no_loop(cl.sine(1.0, F, FS, periods=2))  # delay removed: a line
    raw = cl.simulate(Gain(), cl.Controller(phaser=d), cl.sine(1.0, F, FS, periods=2), period=PER, delay=0)
    assert raw.measures.M_a > 1.0  # uncompensated, the delay opens a loop
    tr = cl.run_cases([cl.Case(Gain(), cl.Controller(phaser=d), 1.0, F, periods=2)], workers=1, progress=False)[0]
    assert tr.delay == 7
    r, y = tr.loop_ry()
    assert_close_to_peak(y, 0.5 * r, 1e-12, what="delayed loop:")  # measured equal
    # in feedback the target follows the delayed reference: a linear plant stays on it exactly
    fb = cl.evaluate(Gain(), cl.Controller(phaser=d, gain=0.5, model_gain=0.5), 1.0, F, periods=2)
    assert fb.M_a <= no_loop(cl.sine(1.0, F, FS, periods=2))


def test_hilbert_phaser_in_tandem_reduces_hysteresis(plant: RelayPlant) -> None:
    filters = pytest.importorskip("phaserkit.filters", reason="native filters not built")
    r = cl.sine(0.8, F, FS, periods=3)
    open_ = cl.open_loop(plant, r, period=PER)
    lag = -lag_deg(open_.r[open_.loop][:-1], open_.y[open_.loop][:-1])
    h = filters.HilbertPhaser(lag, 41)
    m = cl.evaluate(plant, cl.Controller(phaser=h), 0.8, F, periods=3)
    assert m.M_a < 0.7 * open_.measures.M_a


def test_target_line_through_the_tips(plant: RelayPlant) -> None:
    tr = cl.open_loop(plant, cl.sine(0.8, F, FS, periods=2, offset=0.1), period=PER)
    r, y = tr.loop_ry()
    y_bias, g = cl.target_line(tr)
    # the line meets the loop at its two extremes
    i, k = int(np.argmin(r)), int(np.argmax(r))
    # a line through two points, evaluated at them: rounding of the output's size (measured exact)
    assert y_bias + g * (r[k] - 0.1) == pytest.approx(y.max(), abs=1e-12 * peak(y))
    assert y_bias + g * (r[i] - 0.1) == pytest.approx(y.min(), abs=1e-12 * peak(y))
    empty = dataclasses.replace(tr, loop=None)
    with pytest.raises(ValueError, match="no loop"):
        cl.target_line(empty)


# ---------------------------------------------------------------- bad arguments name themselves


@pytest.mark.parametrize("bad", [None, "abc", 1.5])
def test_objects_of_the_wrong_type_raise_typeerror_naming_them(plant: RelayPlant, bad: object) -> None:
    r = cl.sine(0.8, F, FS, periods=2)
    with pytest.raises(TypeError, match="controller"):
        cl.evaluate(plant, bad, 0.8, F, periods=2)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="plant"):
        cl.evaluate(bad, cl.Controller(), 0.8, F, fs=FS)
    with pytest.raises(TypeError, match="controller"):
        cl.grid(plant, bad, [0.8], [F], workers=1, progress=False)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="traces"):
        cl.target_line(bad)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="cases"):
        cl.run_cases(bad, workers=1, progress=False)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"cases\[0\]\.controller"):
        cl.run_cases([cl.Case(plant, bad, 0.8, F)], workers=1, progress=False)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"cases\[0\]\.plant"):
        cl.run_cases([cl.Case(bad, cl.Controller(), 0.8, F, fs=FS)], workers=1, progress=False)
    with pytest.raises(TypeError, match="u_limits"):
        cl.tandem(plant, SosPhaser(lead_sos(20.0, 0.05, 5.0, FS)), r, u_limits=1.5)  # type: ignore[arg-type]


def test_huge_sizes_raise_valueerror_before_allocating(plant: RelayPlant) -> None:
    r = cl.sine(0.8, F, FS, periods=2)
    for n in (10**9, 2**70):
        with pytest.raises(ValueError, match="n: must lie in"):
            cl.simulate(plant, cl.Controller(), r, n=n)
        with pytest.raises(ValueError, match="n: must lie in"):
            cl.evaluate(plant, cl.Controller(), 0.8, F, periods=2, n=n)
        with pytest.raises(ValueError, match="n: must lie in"):
            cl.grid(plant, cl.Controller(), [0.8], [F], n=n, workers=1, progress=False)
    with pytest.raises(ValueError, match="freq_hz"):
        cl.sine(1.0, 1e-300, 1e300)  # inf samples per period: was OverflowError
    with pytest.raises(ValueError, match="freq_hz"):
        cl.sine(1.0, 1e-10, 100.0)  # 1e12 samples
    with pytest.raises(ValueError, match="u_limits"):
        cl.Controller(u_limits=(0.0, 1.0, 2.0))  # type: ignore[arg-type]
