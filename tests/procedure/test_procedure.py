"""The paper's procedure from Python (phaserkit.procedure): the numbers of `phaserkit demo`, the
calibration against a brute-force sweep."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _loop_standins import RelayPlant  # tests/ is on the path (tests/conftest.py)

import phaserkit
from phaserkit import cli, design, procedure
from phaserkit import closedloop as cl


@pytest.fixture(scope="module")
def sma(tmp_path_factory) -> dict:
    """The SMA plant by both roads: the library call and the command line (in-process)."""
    out = tmp_path_factory.mktemp("procedure") / "sma.json"
    assert cli.main(["demo", "--plant", "sma", "--json", str(out), "--workers", "2", "--no-progress"]) == 0
    return {"lib": procedure.run("sma", workers=2), "cli": json.loads(out.read_text())}


def test_run_gives_the_demo_json_exactly(sma: dict) -> None:
    """Every number of `phaserkit demo --plant sma --json`, exactly (the same simulations)."""
    lib, js = sma["lib"], sma["cli"]
    assert lib.to_dict() == js
    assert lib.rows == js["tables"]
    sine = [r for r in lib.rows if "reference" not in r]
    random = [r for r in lib.rows if r.get("reference") == "random"]
    # Tables I/II: 3 conditions x 2 controllers (the SMA's table has no variable phaser); Table III:
    # 2 bands x 2 amplitudes x (open loop, feedback, fixed and variable phaser, and 2 inverse
    # conditions x 3 models)
    assert len(sine) == 6 and len(random) == 4 * (4 + 2 * 3) and len(lib.rows) == len(sine) + len(random)


def test_run_gives_the_demo_tables(sma: dict) -> None:
    """The tables the demo prints are the library's format_table of the same results."""
    lib = sma["lib"]
    assert lib.tables == [procedure.format_table(r) for r in lib.plants]
    assert lib.tables[0].startswith("Table I - SMA actuator")
    assert [r.setup.name for r in lib.plants] == ["sma"]
    assert lib.plants[0].rows + lib.plants[0].random.rows == lib.rows


def test_procedure_is_a_lazy_module_of_the_package() -> None:
    assert phaserkit.procedure is procedure
    assert "procedure" in phaserkit.__all__
    for name in procedure.__all__:
        assert hasattr(procedure, name), name


def test_run_refuses_unknown_plants_and_workers() -> None:
    with pytest.raises(ValueError, match="^plant: "):
        procedure.run("steel")
    with pytest.raises(ValueError, match="^workers: must be >= 1, got 0"):
        procedure.run("sma", workers=0)


def test_calibration_finds_the_m_a_optimal_leads_and_variable_contains_fixed() -> None:
    """`calibrate` on a stand-in Preisach plant in tandem, against a brute-force sweep of leads."""

    fs = 100.0
    plant = RelayPlant(fs, -1.0, 1.0, n=40, linear=0.3)
    band = (0.05, 5.0)
    conds = ((0.2, 0.9, "big"), (0.5, 0.35, "small"))
    st = procedure.Setup("relay", band, conds, (0.35, 0.9), (0.2,), 0.9, True, True, None, None, 0.0, "")

    def ctl(ph):
        return cl.Controller(phaser=ph, bias=0.0)

    def m_a(phi, f, a):
        return cl.evaluate(plant, ctl(design.lead_phaser(phi, band, order=4).stream(fs)), a, f, periods=3).M_a_mean

    # first-harmonic lags of the stand-in, as the demo would start from
    lag_at = []
    for f, a, _ in conds:
        r = cl.sine(a, f, fs, periods=3)
        tr = cl.open_loop(plant, r)
        rr, yy = tr.loop_ry()
        k = np.arange(rr.size - 1)
        e = np.exp(-2j * np.pi * k / k.size)
        lag_at.append(-np.degrees(np.angle(np.sum(yy[:-1] * e) / np.sum(rr[:-1] * e))))
    lag_at = np.array(lag_at)
    phi0 = float(lag_at.mean())
    cal = procedure.calibrate(plant, st, ctl, fs, phi0, lag_at, 1, False)

    open_ma = np.array([cl.evaluate(plant, cl.Controller(), a, f, periods=3).M_a_mean for f, a, _ in conds])
    # oracle: every lead of a fine sweep over (and beyond) the calibration's range, simulated directly
    sweep = np.linspace(0.3 * lag_at.min(), 1.6 * lag_at.max(), 41)
    brute = np.array([[m_a(p, f, a) for f, a, _ in conds] for p in sweep])
    fixed = np.array([m_a(cal.fixed_phi_deg, f, a) for f, a, _ in conds])
    var = np.array([m_a(cal.variable_phi_deg[a], f, a) for f, a, _ in conds])
    # the variable phaser's lead at each amplitude is never worse than the fixed lead there ...
    assert np.all(var <= fixed), (var, fixed)
    # ... and is close to the best lead of the sweep there; the fixed lead close to the sweep's minimax
    # (2 %: the sweep's step in phi against the calibration's own search; measured 1.0023 and 0.976)
    assert np.all(var <= 1.02 * brute.min(axis=0)), (var, brute.min(axis=0))
    assert np.max(fixed / open_ma) <= 1.02 * np.min(np.max(brute / open_ma, axis=1))
    # the calibration's table is the simulation it claims to be
    i = int(np.argmin(np.abs(cal.phi_deg - cal.fixed_phi_deg)))
    # the same simulation (measured equal): relative, no absolute floor (allclose's default
    # atol=1e-8 was 1e-6 of the smaller M_a, 0.0106)
    assert np.allclose(cal.M_a[i], fixed, rtol=1e-9, atol=0)
