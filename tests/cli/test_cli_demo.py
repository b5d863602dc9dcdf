"""``phaserkit demo``: the JSON schema, the report, and the reductions it must show."""

from __future__ import annotations

import json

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

