"""``phaserkit demo``: the JSON schema, the report, and the reductions it must show."""

from __future__ import annotations

import json

import pytest

from phaserkit import cli, plants

KEYS = {"plant", "freq_hz", "amplitude", "condition", "M_l", "M_a"}
RANDOM_KEYS = {"plant", "reference", "band_hz", "amplitude", "condition", "model", "rms_error", "peak_error", "M_a"}
CONDITIONS = ("open_loop", "feedback", "fixed_phaser", "variable_phaser", "inverse_feedforward", "inverse_feedback")


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("demo")
    out = d / "tables.json"
    rc = cli.main(["demo", "--json", str(out), "--out", str(d / "report"), "--workers", "2", "--no-progress"])
    assert rc == 0
    return {"rows": json.loads(out.read_text())["tables"], "dir": d}


def rows_of(demo: dict, plant: str) -> dict:
    """Tables I and II's rows of a preset (the sine references)."""
    return {(r["freq_hz"], r["amplitude"], r["condition"]): r for r in demo["rows"]
            if r["plant"] == plant and "reference" not in r}


def random_rows(demo: dict, plant: str) -> dict:
    """Table III's rows of a preset by (band, amplitude, condition, model)."""
    return {(tuple(r["band_hz"]), r["amplitude"], r["condition"], r["model"]): r for r in demo["rows"]
            if r["plant"] == plant and r.get("reference") == "random"}


def test_json_has_exactly_the_schema(demo: dict) -> None:
    assert demo["rows"]
    for r in demo["rows"]:
        if r.get("reference") == "random":
            assert set(r) == RANDOM_KEYS
            continue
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



def test_table_iii_rows_cover_every_condition_and_model(demo: dict) -> None:
    for plant in ("sma", "piezo"):
        conds = set(CONDITIONS)  # every compensator on each preset (Table I has no variable phaser; Table III has)
        rows = random_rows(demo, plant)
        bands = sorted({k[0] for k in rows})
        amps = sorted({k[1] for k in rows})
        assert len(bands) == 2 and len(amps) == 2 and bands[0][0] == bands[1][0] and bands[0][1] < bands[1][1]
        for band in bands:
            for a in amps:
                got = {(k[2], k[3]) for k in rows if k[0] == band and k[1] == a}
                want = {(c, None) for c in conds if not c.startswith("inverse")}
                want |= {(c, m) for c in ("inverse_feedforward", "inverse_feedback") for m in ("plant", "fitted", "perturbed")}
                assert got == want, (plant, band, a)
        for r in rows.values():
            assert r["rms_error"] > 0 and r["peak_error"] >= r["rms_error"] and r["M_a"] >= 0


def test_table_iii_the_compensators_help_inside_the_band(demo: dict) -> None:
    """Inside the design band every compensator with feedback beats the open loop, and the
    plant's own inverse with the loop is the best (it knows the most); past the band the
    phasers' lead no longer helps."""
    for plant in ("sma", "piezo"):
        rows = random_rows(demo, plant)
        inside = min({k[0] for k in rows}, key=lambda b: b[1])
        for a in {k[1] for k in rows}:
            r = {(k[2], k[3]): v["rms_error"] for k, v in rows.items() if k[0] == inside and k[1] == a}
            for cond in ("feedback", "fixed_phaser", "inverse_feedback"):
                for key in [k for k in r if k[0] == cond]:
                    assert r[key] < r[("open_loop", None)], (plant, a, key)
            assert r[("inverse_feedback", "plant")] == min(r.values()), (plant, a)


def test_the_report_shows_table_iii(demo: dict) -> None:
    html = (demo["dir"] / "report" / "index.html").read_text()
    assert "Table III" in html
    for plant in ("sma", "piezo"):
        for png in (f"{plant}_random_error.png", f"{plant}_random_bars.png"):
            assert (demo["dir"] / "report" / png).stat().st_size > 5000
            assert png in html
