"""``phaserkit demo``: the JSON schema, the report, and the reductions it must show."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaserkit import cli, plants

KEYS = {"plant", "freq_hz", "amplitude", "condition", "M_l", "M_a"}


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("demo")
    out = d / "tables.json"
    rc = cli.main(["demo", "--json", str(out), "--out", str(d / "report"), "--workers", "2", "--no-progress"])
    assert rc == 0
    return {"rows": json.loads(out.read_text())["tables"], "dir": d}


def rows_of(demo: dict, plant: str) -> dict:
    return {(r["freq_hz"], r["amplitude"], r["condition"]): r for r in demo["rows"] if r["plant"] == plant}


def test_json_has_exactly_the_schema(demo: dict) -> None:
    assert demo["rows"]
    for r in demo["rows"]:
        assert set(r) == KEYS
        assert r["plant"] in ("sma", "piezo")
        assert r["condition"] in ("open_loop", "fixed_phaser", "variable_phaser")
        assert r["M_l"] > 0 and r["M_a"] >= 0
    sma = rows_of(demo, "sma")
    assert sorted({k[0] for k in sma}) == [0.01, 0.05, 0.1]
    assert {k[2] for k in sma} == {"open_loop", "fixed_phaser"}
    piezo = rows_of(demo, "piezo")
    # Table II's pairs, amplitudes halved (peak-to-peak -> amplitude)
    assert sorted({(k[0], k[1]) for k in piezo}) == [(0.05, 3.25), (0.1, 2.25), (0.5, 1.5), (1.0, 0.5)]
    assert {k[2] for k in piezo} == {"open_loop", "fixed_phaser", "variable_phaser"}


def test_sma_m_a_falls_at_least_24x_at_001hz(demo: dict) -> None:
    sma = rows_of(demo, "sma")
    a = 0.8
    ratio = sma[(0.01, a, "open_loop")]["M_a"] / sma[(0.01, a, "fixed_phaser")]["M_a"]
    assert ratio >= 24.0  # the paper: 0.1818 -> 0.0076
    for f in (0.05, 0.1):
        assert sma[(f, a, "fixed_phaser")]["M_a"] < 0.2 * sma[(f, a, "open_loop")]["M_a"]


def test_piezo_phasers_reduce_m_a_everywhere(demo: dict) -> None:
    piezo = rows_of(demo, "piezo")
    for (f, a, cond), r in piezo.items():
        if cond != "open_loop":
            assert r["M_a"] < 0.5 * piezo[(f, a, "open_loop")]["M_a"], (f, a, cond)


def test_piezo_variable_phaser_not_worse_than_fixed(demo: dict) -> None:
    piezo = rows_of(demo, "piezo")
    compared = 0
    for (f, a, cond), r in piezo.items():
        if cond == "variable_phaser":
            fixed = piezo[(f, a, "fixed_phaser")]["M_a"]
            # strictly: the target, no slack for ties
            assert r["M_a"] <= fixed, (f, a, r["M_a"], fixed)
            compared += 1
    assert compared == 4


def test_report_has_page_and_figures(demo: dict) -> None:
    rep = demo["dir"] / "report"
    page = (rep / "index.html").read_text()
    for name in ("sma", "piezo"):
        for kind in ("loops", "bode", "phi", "phaser"):
            png = rep / f"{name}_{kind}.png"
            assert png.stat().st_size > 2000
            assert png.name in page
    assert "Table I" in page and "Table II" in page


def test_demo_bad_usage() -> None:
    assert cli.main(["demo", "--workers", "0"]) == 2
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo", "--plant", "steel"])
    assert exc.value.code == 2


def test_calibration_finds_the_m_a_optimal_leads_and_variable_contains_fixed() -> None:
    """`_calibrate` on a stand-in Preisach plant in tandem, against a brute-force sweep of leads."""
    import numpy as np

    from phaserkit.cli import demo
    from phaserkit import closedloop as cl
    from phaserkit import design

    from _loop_standins import RelayPlant  # tests/ is on the path (tests/conftest.py)

    fs = 100.0
    plant = RelayPlant(fs, -1.0, 1.0, n=40, linear=0.3)
    band = (0.05, 5.0)
    conds = ((0.2, 0.9, "big"), (0.5, 0.35, "small"))
    st = demo.Setup("relay", band, conds, (0.35, 0.9), (0.2,), 0.9, True, True, None, None, 0.0, "")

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
    cal = demo._calibrate(plant, st, ctl, fs, phi0, lag_at, 1, False)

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
