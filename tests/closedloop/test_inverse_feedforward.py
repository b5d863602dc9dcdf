"""Inverse-model feedforward, the phasers' rival, in the closed loop (issue 18 items 4 and 7).

The known answer: on a pure Preisach plant the inverse built from the plant's own operator makes
the output the target exactly (feedforward alone), and the loop's correction, fed an error of
zero, changes nothing. The native loop and the Python reference loop agree bitwise with the
inverse in the compensator's place, and the maps around it do what the docstring says.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import phaserkit as pk
from phaserkit import closedloop as cl
from phaserkit import excite, measures, rivals

FS = 500.0


def _reference(seed: int, amplitude: float = 0.6, offset: float = 0.0) -> np.ndarray:
    ex = excite.band_limited_random(8.0, FS, (0.5, 10.0), amplitude, seed=seed, offset=offset)
    return np.asarray(ex.u, dtype=float)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_plants_own_inverse_makes_a_pure_preisach_plant_track_exactly(seed) -> None:
    rng = np.random.default_rng(seed)
    w = np.tril(rng.uniform(0.0, 1.0, (12, 12)))
    h = pk.Preisach.from_density(w / w.sum(), -1.0, 1.0)  # output in [-1, 1]: slopes of a few
    plant = pk.Plant(FS, h)
    # the target y* = y_bias + model_gain * (r - bias) is r itself here, kept inside the reach
    lo, hi = h.inverse().output_range
    r = _reference(seed, amplitude=0.45 * (hi - lo))
    ff = cl.InverseFeedforward(h.inverse(), knows="the plant's own operator")
    alone = cl.simulate(plant, cl.Controller(phaser=ff, placement="outside"), r, measure=False)
    assert np.max(np.abs(alone.y - r)) <= 1e-9 * (hi - lo)
    assert ff.clamped == 0
    # (a loop gain times the plant's steepest slope below 1: the one-sample delay keeps it stable)
    with_loop = cl.simulate(plant, cl.Controller(phaser=ff, gain=0.1, placement="outside"), r, measure=False)
    assert np.max(np.abs(with_loop.y - r)) <= 1e-9 * (hi - lo)
    # a model that is off leaves an error the loop then reduces
    aged = pk.Preisach.from_density(w * rng.uniform(0.8, 1.2, w.shape) / w.sum(), -1.0, 1.0)
    off = cl.InverseFeedforward(aged.inverse())
    e_ff = measures.tracking(r, cl.simulate(plant, cl.Controller(phaser=off, placement="outside"), r,
                                            measure=False).y, FS, band_hz=(0.5, 10.0))
    e_fb = measures.tracking(r, cl.simulate(plant, cl.Controller(phaser=off, gain=0.25, loop_filter=cl.pi_filter(FS, 2.0),
                                                              placement="outside"), r, measure=False).y,
                             FS, band_hz=(0.5, 10.0))
    assert e_ff.raw_rms_error > 1e-3 * (hi - lo)
    assert e_fb.raw_rms_error < 0.8 * e_ff.raw_rms_error


def test_the_maps_around_the_inverse() -> None:
    h = pk.Preisach.gaussian(-1.0, 1.0, n=20)
    ff = cl.InverseFeedforward(h.inverse(linear_gain=0.2), target_offset=0.1, target_scale=1.5, input_offset=0.25)
    x = np.linspace(-0.4, 0.4, 50)
    twin = h.inverse(linear_gain=0.2)
    np.testing.assert_array_equal(ff.process(x), twin.process(0.1 + 1.5 * x) - 0.25)
    ff.reset()
    twin.reset()
    assert ff.process_sample(0.3) == twin.process_sample(0.1 + 1.5 * 0.3) - 0.25
    s = ff.state()
    a = ff.process(x)
    ff.set_state(s)
    np.testing.assert_array_equal(ff.process(x), a)
    q = pickle.loads(pickle.dumps(ff))
    np.testing.assert_array_equal(q.process(x), copy.deepcopy(ff).process(x))
    with pytest.raises(TypeError, match="^inverse: "):
        cl.InverseFeedforward(3.0)
    with pytest.raises(TypeError, match="^knows: "):
        cl.InverseFeedforward(h.inverse(), knows=3)


@pytest.mark.parametrize("gain", [0.0, 0.4])
@pytest.mark.parametrize("with_filter", [False, True])
def test_native_and_python_loops_agree_bitwise_with_an_inverse(monkeypatch, gain, with_filter) -> None:
    h = pk.Preisach.gaussian(-1.0, 1.0, n=30, reversible=0.1)
    plant = pk.Plant(FS, h, ([1.0], [1.0 / (2 * np.pi * 20.0), 1.0]), input_saturation=(-0.9, 0.9))
    r = _reference(5, 0.5, offset=0.1)
    ff = cl.InverseFeedforward(h.inverse(linear_gain=1.0), target_offset=0.05, target_scale=0.9, input_offset=0.1)
    lf = cl.pi_filter(FS, 2.0, 20.0) if with_filter else None
    ctl = cl.Controller(phaser=ff, gain=gain, bias=0.1, y_bias=0.05, model_gain=0.9, loop_filter=lf,
                        placement="outside", u_limits=(-0.9, 0.9))
    native = cl.simulate(plant, ctl, r, measure=False)
    monkeypatch.setenv("PHASERKIT_LOOP", "python")
    python = cl.simulate(plant, ctl, r, measure=False)
    for name in ("u", "y", "v"):
        np.testing.assert_array_equal(getattr(native, name), getattr(python, name), err_msg=name)
    # the caller's objects are untouched
    assert ff.inverse.input == h.inverse(linear_gain=1.0).input


def test_run_references_measures_after_the_settling_part() -> None:
    h = pk.Preisach.gaussian(-1.0, 1.0, n=20)
    plant = pk.Plant(FS, h)
    r = _reference(7)
    cases = [cl.ReferenceCase(plant, cl.Controller(), r, settle=100, band_hz=(0.5, 10.0)),
             cl.ReferenceCase(plant, cl.Controller(phaser=cl.InverseFeedforward(h.inverse()), placement="outside"), r,
                              settle=100, band_hz=(0.5, 10.0), keep_traces=False)]
    (tr, m_open), (none, m_inv) = cl.run_references(cases, workers=1, progress=False)
    assert none is None and tr is not None
    want = measures.tracking(tr.r[100:], tr.y[100:], FS, band_hz=(0.5, 10.0))
    assert m_open.rms_error == want.rms_error and m_open.M_a == want.M_a
    assert m_inv.rms_error < 1e-9 < m_open.rms_error
    with pytest.raises(ValueError, match=r"cases\[0\].settle"):
        cl.run_references([cl.ReferenceCase(plant, cl.Controller(), r, settle=r.size)], workers=1, progress=False)


def test_simulate_without_loop_measures_gives_the_same_signals() -> None:
    plant = pk.Plant(FS, pk.Preisach.gaussian(-1.0, 1.0, n=20))
    r = _reference(3)
    a = cl.simulate(plant, cl.Controller(), r)
    b = cl.simulate(plant, cl.Controller(), r, measure=False)
    np.testing.assert_array_equal(a.y, b.y)
    assert b.loop is None and b.measures is None
    with pytest.raises(TypeError, match="^measure: "):
        cl.simulate(plant, cl.Controller(), r, measure="yes")


def test_the_fitted_inverse_is_the_fits_base_model() -> None:
    """rivals.fitted_inverse inverts exactly the base model that model.fit reports."""
    plant = pk.plants.piezo()
    u, y, fs = rivals.identification_record(plant, 0.05, 2.0, float(np.mean(plant.input_range)))
    assert u.size <= 6000 and np.ptp(u) > 3.0
    inv, fit = rivals.fitted_inverse(u, y, fs)
    b = fit.base
    n = int(b["n_grid"])
    w = np.zeros((n, n))
    w[np.tril_indices(n)] = np.asarray(b["density"])
    op = pk.Preisach.from_density(w, b["u_min"], b["u_max"])
    y_base = b["offset"] + b["reversible"] * (u - b["u_centre"]) + b["sign"] * op.process(u)
    # the base model reproduces the record (a quasi-static plant: the fit is close)
    assert np.sqrt(np.mean((y_base - y) ** 2)) < 0.05 * np.ptp(y)
    # and its inverse brings the base model to any reachable target
    target = inv.offset + np.linspace(0.3, 0.7, 40) * np.ptp(y) + np.min(y) - inv.offset
    ff = inv.compensator(0.0, 0.0, 1.0)
    u_star = ff.process(target)
    op.reset()
    y_star = b["offset"] + max(b["reversible"], 0.0) * (u_star - b["u_centre"]) + op.process(u_star)
    if b["reversible"] >= 0:
        np.testing.assert_allclose(y_star, target, atol=1e-9 * np.ptp(y))
    aged = rivals.perturbed_inverse(fit)
    assert aged.name == "perturbed" and aged.parameters == inv.parameters
    assert "+-20 %" in aged.knows


def test_random_setup_bands_amplitudes_and_length() -> None:
    st = rivals.random_setup((0.05, 5.0), 3.0, 30.0, 2000.0)
    assert st.bands_hz == ((0.1, 2.5), (0.1, 50.0))
    assert st.amplitudes == (1.5, 3.0)
    assert st.duration_s == pytest.approx(30.0 + 3.0 / 0.1)
    # the band past the design band stops at a tenth of fs
    assert rivals.random_setup((1.0, 100.0), 1.0, 1.0, 2000.0).bands_hz[1] == (2.0, 200.0)
