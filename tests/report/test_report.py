"""Reports: axis units, the residual panel, tables that fit, unstable gains marked, the footer,
and the readable form of the design reports."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from phaserkit import __version__, cli, design, report  # noqa: E402
from phaserkit import procedure as demo  # noqa: E402


# -- helpers ------------------------------------------------------------------------------------


def unlabelled_axes(fig: Any) -> list[str]:
    """The visible axes of `fig` with an empty x or y label, by their title."""
    bad = []
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison:
            continue
        if not ax.get_xlabel().strip() or not ax.get_ylabel().strip():
            bad.append(f"{ax.get_title()!r}: x={ax.get_xlabel()!r} y={ax.get_ylabel()!r}")
    return bad


@pytest.fixture
def saved_figures(monkeypatch: pytest.MonkeyPatch) -> dict:
    """Every figure written (report.save_png and whatever calls it), by file name.

    Caught where every report's figure ends, matplotlib's savefig, so that it does not matter
    through which module's name a report reaches save_png."""
    from matplotlib.figure import Figure

    figs: dict = {}
    original = Figure.savefig

    def keep(fig: Any, path: Any, *args: Any, **kwargs: Any) -> Any:
        # save_png hands savefig the file object of its temporary, '.<name>.<8 hex>.tmp' beside
        # the target (phaserkit._atomic): the figure is kept under the target's name
        name = Path(getattr(path, "name", path)).name
        m = re.fullmatch(r"\.(.+)\.[0-9a-f]{8}\.tmp", name)
        figs[m.group(1) if m else name] = fig
        return original(fig, path, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figs


def loop_csv(path: Path, names: tuple[str, str, str] = ("t_s", "u_V", "y_um"), lag_deg: float = 15.0,
             f: float = 2.0, fs: float = 200.0, cycles: int = 5, amplitude: float = 2.0) -> Path:
    """A sine record whose output lags its input (an elliptic loop), written as CSV."""
    t = np.arange(int(cycles * fs / f)) / fs
    u = amplitude * np.sin(2 * np.pi * f * t)
    y = 0.5 * amplitude * np.sin(2 * np.pi * f * t - np.radians(lag_deg)) + 0.1 * u
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(t, u, y):
            fh.write(",".join(f"{v:.10g}" for v in row) + "\n")
    return path


def footer(page: str) -> str:
    m = re.search(r"<footer>(.*?)</footer>", page, re.S)
    assert m, "no footer"
    return m.group(1)


# -- axis labels --------------------------------------------------------------------------------


@pytest.mark.parametrize("name, label", [
    ("u_V", "u (V)"),
    ("y_um", "y (um)"),
    ("position_m", "position (m)"),
    ("t_s", "t (s)"),
    ("H_A/m", "H (A/m)"),
    ("B (T)", "B (T)"),
    ("B[T]", "B (T)"),
    ("B / T", "B (T)"),
    ("volts", "voltage (V)"),
    ("P_uCcm2", "P (uCcm2)"),
    ("t_in_s", "t_in (s)"),
    ("sensor_V", "sensor (V)"),
])
def test_axis_label_reads_the_unit_from_the_name(name: str, label: str) -> None:
    assert report.axis_label(name) == label


def test_axis_label_without_a_unit() -> None:
    # words that end in letters of unit symbols are not units
    assert report.axis_label("y_base") == "y_base"
    assert report.axis_label("x_max") == "x_max"
    assert report.axis_label("duty", quantity="input") == "input duty"
    assert report.axis_label("u", quantity="input") == "input u"
    # a preset's units for names without one; the name's own unit wins
    assert report.axis_label("r", unit="V") == "r (V)"
    assert report.axis_label("y_mm", unit="um") == "y (mm)"
    assert report.axis_label(None, quantity="output y") == "output y"
    assert report.axis_label("", unit="V", quantity="input") == "input (V)"


def test_column_labels_of_records() -> None:
    assert report.column_labels(("t_s", "u_V", "y_um")) == ("u (V)", "y (um)")
    assert report.column_labels(("u", "y")) == ("input u", "output y")
    assert report.column_labels(("tu_s", "duty", "ty_s", "position_m")) == ("input duty", "position (m)")
    assert report.column_labels(()) == ("input u", "output y")
    assert report.amplitude_label("u (V)") == "u amplitude, half peak-to-peak (V)"


# -- residual panel -----------------------------------------------------------------------------


def test_tip_line_goes_through_the_tips() -> None:
    th = np.linspace(0, 2 * np.pi, 401)
    u = 3.0 * np.sin(th)
    y = 1.0 + 2.0 * u + 0.3 * np.cos(th)  # an ellipse about the line y = 1 + 2 u
    off, slope = report.tip_line(u, y)
    assert off == pytest.approx(1.0, abs=0.02) and slope == pytest.approx(2.0, abs=0.01)
    with pytest.raises(ValueError):
        report.tip_line(np.ones(5), np.arange(5.0))


def test_loops_figure_has_a_residual_panel_beside_each_loop() -> None:
    th = np.linspace(0, 2 * np.pi, 401)
    u = np.sin(th)
    wide, narrow = 5.0 * u + 0.2 * np.cos(th), 5.0 * u + 0.02 * np.cos(th)
    panels = [("one", {"open": (u, wide), "closed": (u, narrow)}), ("two", {"open": (u, wide)}, ("r (V)", "y (mm)"))]
    fig = report.loops_figure(panels, xlabel="u (V)", ylabel="y (um)", residual=True)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 4  # loop, residual, loop, residual
    assert unlabelled_axes(fig) == []
    loop, res = axes[0], axes[1]
    assert loop.get_ylabel() == "y (um)" and res.get_xlabel() == "u (V)"
    assert "tip line" in res.get_ylabel() and res.get_ylabel().endswith("(um)")
    assert "tips" in res.get_title()
    assert axes[3].get_ylabel().endswith("(mm)") and axes[3].get_xlabel() == "r (V)"
    # the residual is y minus the line through the tips: the loop's opening, small for the narrow one
    lines = [ln for ln in res.get_lines() if np.asarray(ln.get_xdata()).size > 2]
    assert len(lines) == 2
    spans = [float(np.ptp(ln.get_ydata())) for ln in lines]
    assert spans[0] == pytest.approx(0.4, rel=0.02) and spans[1] == pytest.approx(0.04, rel=0.02)
    # without residual=True, one axes per loop as before
    assert len([ax for ax in report.loops_figure(panels).axes if ax.get_visible()]) == 2


# -- identify / evaluate / fit --out end to end -----------------------------------------------


def test_identify_out_labels_units_residual_and_footer(tmp_path: Path, saved_figures: dict) -> None:
    rec = loop_csv(tmp_path / "a rec.csv")
    argv = ["identify", str(rec), "--columns", "t_s,u_V,y_um", "--out", str(tmp_path / "rep")]
    assert cli.main(argv) == 0
    assert {"loops.png", "phi.png"} <= set(saved_figures)
    for name, fig in saved_figures.items():
        assert unlabelled_axes(fig) == [], name
    loops = saved_figures["loops.png"]
    assert loops.axes[0].get_xlabel() == "u (V)" and loops.axes[0].get_ylabel() == "y (um)"
    assert "tip line" in loops.axes[1].get_ylabel()
    assert "(V)" in saved_figures["phi.png"].axes[0].get_xlabel()
    page = (tmp_path / "rep" / "index.html").read_text()
    foot = footer(page)
    # the full command, quoted as a shell would need it, the version and the date
    assert shlex.join(["phaserkit", *argv]).replace("'", "&#x27;") in foot
    assert __version__ in foot and re.search(r"\d{4}-\d{2}-\d{2}", foot)
    assert "<pre" not in page and "<table>" in page
    assert "amplitude (V)" in page


def test_evaluate_out_recording_and_simulation(tmp_path: Path, saved_figures: dict) -> None:
    rec = loop_csv(tmp_path / "rec.csv")
    assert cli.main(["evaluate", str(rec), "--columns", "t_s,u_V,y_um", "--out", str(tmp_path / "rep")]) == 0
    fig = saved_figures["loops.png"]
    assert unlabelled_axes(fig) == []
    assert fig.axes[0].get_xlabel() == "u (V)" and "tip line" in fig.axes[1].get_ylabel()
    assert "M_a (mean)" in (tmp_path / "rep" / "index.html").read_text()

    saved_figures.clear()
    fixed = tmp_path / "fixed.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(fixed)]) == 0
    argv = ["evaluate", "--plant", "sma", "--design", str(fixed), "--amplitude", "0.8", "--freq", "0.1",
            "--periods", "2", "--out", str(tmp_path / "sim")]
    assert cli.main(argv) == 0
    fig = saved_figures["loops.png"]
    assert unlabelled_axes(fig) == []
    # the preset's units: the SMA's input is a normalised drive, its output in mm
    assert fig.axes[0].get_xlabel() == "r (normalised drive)" and fig.axes[0].get_ylabel() == "y (mm)"
    assert fig.axes[1].get_ylabel() == "y \u2212 tip line (mm)"
    assert shlex.join(["phaserkit", *argv]) in footer((tmp_path / "sim" / "index.html").read_text())


def test_fit_report_figures_are_labelled(tmp_path: Path, saved_figures: dict) -> None:
    """The fit report's figures, on a small fit (the CLI run of fit is tests/cli/test_cli_fit.py)."""
    from phaserkit import model

    rng = np.random.default_rng(0)
    t = np.arange(2000) / 100.0
    u = np.sin(2 * np.pi * 0.5 * t)
    y = np.tanh(2 * u) + 0.01 * rng.standard_normal(t.size)
    res = model.fit(u, y, 100.0, effects="none", n_grid=8)
    page = report.fit_report(res, tmp_path / "fit", title="rec", labels=("u (V)", "y (um)"),
                             command=["fit", "rec.csv", "--out", "fit"])
    assert {"series.png", "residuals.png", "loops.png"} <= set(saved_figures)
    for name, fig in saved_figures.items():
        assert unlabelled_axes(fig) == [], name
    loops = saved_figures["loops.png"]
    assert loops.axes[0].get_xlabel() == "u (V)" and loops.axes[1].get_ylabel() == "y \u2212 tip line (um)"
    assert saved_figures["series.png"].axes[0].get_xlabel() == "t (s)"
    assert saved_figures["residuals.png"].axes[0].get_ylabel().endswith("(um)")
    text = page.read_text()
    assert "phaserkit fit rec.csv --out fit" in footer(text)
    assert "<table>" in text and "statistic" in text


# -- tables, footer -----------------------------------------------------------------------------


def test_tables_fit_the_page(tmp_path: Path) -> None:
    long = "/a/very/long/directory/name/that/would/need/scrolling/recording_01.npz [t_s, u_V, y_um]"
    sec = report.Section("s", tables=[(["source", "x", "n"], [[long, 3.14159265, 7], ["short", 1.0e-7, 2]])])
    page = report.write_html(tmp_path / "r.html", "t", [sec], command="phaserkit x").read_text()
    assert "3.142" in page and "3.14159" not in page  # 4 significant digits
    assert "1e-07" in page
    assert f"title='{long}'" in page  # the full path on hover
    assert ">\u2026/recording_01.npz [t_s, u_V, y_um]<" in page  # the cell shows the file name
    assert "max-width:100%" in page and "overflow-x:auto" in page
    assert "<pre" not in page


def test_footer_has_the_full_command_version_and_date(tmp_path: Path) -> None:
    argv = ["demo", "--out", "/some/deep/dir with space/report", "--plant", "sma"]
    page = report.write_html(tmp_path / "r.html", "t", [report.Section("s", ["p"])], command=argv).read_text()
    foot = footer(page)
    assert "phaserkit demo --out &#x27;/some/deep/dir with space/report&#x27; --plant sma" in foot
    assert __version__ in foot and re.search(r"\d{4}-\d{2}-\d{2} \d{2}:\d{2}", foot)
    assert report.command_line(["identify", "a b.csv"]) == "phaserkit identify 'a b.csv'"


# -- demo: the gain ladder ----------------------------------------------------------------------


LADDER = [(0.25, 5.0, 0.1), (0.5, 5.1, 0.1), (1.0, 5.2, 0.1), (2.0, 9.0, 0.5)]  # the last oscillates
DIVERGED = [(0.25, 5.0, 0.1), (0.5, float("inf"), float("inf"))]


def test_ladder_status_marks_oscillation_and_divergence() -> None:
    assert demo.ladder_status(LADDER, 5.0) == ["stable", "stable", "stable", "oscillating"]
    assert demo.ladder_status(DIVERGED, 5.0) == ["stable", "diverged"]
    # 1.2 x the open loop is the limit: 6.0 is still stable, 6.01 not
    assert demo.ladder_status([(1.0, 6.0, 0.1), (2.0, 6.01, 0.1)], 5.0) == ["stable", "oscillating"]


def test_ladder_table_and_figure_mark_the_unstable_gain(tmp_path: Path) -> None:
    header, rows = demo.ladder_table(LADDER, 5.0, 1.0, 0.5)
    assert header[-1] == "status"
    marks = [r[-1] for r in rows[: len(LADDER)]]
    assert [isinstance(m, report.Cell) and m.kind == "bad" for m in marks] == [False, False, False, True]
    assert "UNSTABLE" in marks[-1].text
    assert "chosen" in rows[-1][-1]
    page = report.write_html(tmp_path / "r.html", "t", [report.Section("s", tables=[(header, rows)])],
                             command="x").read_text()
    assert "class='bad'" in page and "UNSTABLE" in page
    _, rows = demo.ladder_table(DIVERGED, 5.0, 1.0, 0.125)
    assert "diverged" in rows[1][-1].text

    fig = demo.ladder_plot(LADDER, 5.0, 0.5, title="ladder")
    assert unlabelled_axes(fig) == []
    ax = fig.axes[0]
    crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "X"]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [2.0]
    assert any("UNSTABLE" in t.get_text() for t in ax.get_legend().get_texts())
    fig = demo.ladder_plot(DIVERGED, 5.0, 0.125)
    crosses = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "X"]
    assert len(crosses) == 1 and np.isfinite(crosses[0].get_ydata()).all()  # drawn at the top of the axis
    assert any(t.get_text() == "diverged" for t in fig.axes[0].texts)
    # a ladder with no unstable gain has no cross
    fig = demo.ladder_plot(LADDER[:3], 5.0, 0.5)
    assert not [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "X"]


class _Trace:
    def __init__(self, a: float, opening: float) -> None:
        th = np.linspace(0, 2 * np.pi, 200)
        self.r, self.y = a * np.sin(th), a * np.sin(th) + opening * np.cos(th)

    def loop_ry(self) -> tuple[np.ndarray, np.ndarray]:
        return self.r, self.y


def test_demo_report_figures_tables_and_marks(tmp_path: Path, saved_figures: dict) -> None:
    """write_report on a stand-in result (the full demo is tests/test_demo.py's, slow)."""
    from phaserkit import plants

    st = demo.paper_setup("sma", plants.sma())
    n_a, n_f = len(st.ident_amplitudes), len(st.ident_freqs_hz)
    res = demo.PlantResult(
        st, 20.0, 0.0, np.ones((n_a, n_f)), -38.0 * np.ones((n_a, n_f)), 38.0 * np.ones(n_a), 38.0,
        design.lead_phaser(38.0, st.band_hz), None, 1.0, 0.0, 0.5, list(LADDER), ladder_open_M_l=5.0)
    for i, (f, a, _) in enumerate(st.conditions):
        for cond, opening in (("open_loop", 0.2), ("fixed_phaser", 0.02)):
            res.traces[(i, cond)] = _Trace(a, opening)
            res.rows.append({"plant": "sma", "freq_hz": f, "amplitude": a, "condition": cond, "M_l": 1.0 + opening,
                             "M_a": opening})
    res.bode_f = np.array([0.01, 0.1])
    res.bode_before = res.bode_after = np.array([1.0 + 0.5j, 0.8 + 0.2j])
    argv = ["demo", "--plant", "sma", "--out", str(tmp_path / "rep")]
    page = demo.write_report(tmp_path / "rep", [res], [demo.format_table(res)], 1.0, command=argv).read_text()
    assert {"sma_loops.png", "sma_bode.png", "sma_phi.png", "sma_phaser.png", "sma_ladder.png"} <= set(saved_figures)
    for name, fig in saved_figures.items():
        assert unlabelled_axes(fig) == [], name
    loops = saved_figures["sma_loops.png"]
    assert loops.axes[0].get_ylabel() == "y (mm)" and "tip line" in loops.axes[1].get_ylabel()
    assert "(normalised drive)" in saved_figures["sma_phi.png"].axes[0].get_xlabel()
    assert "<pre" not in page and "Table I" in page
    assert "class='bad'" in page and "UNSTABLE" in page
    assert shlex.join(["phaserkit", *argv]) in footer(page)


# -- design reports -----------------------------------------------------------------------------


def test_phaser_report_prints_a_table() -> None:
    rep = design.lead_phaser(38.0, (0.01, 0.1)).report()
    text = str(rep)
    lines = text.splitlines()
    assert len(lines) >= 8
    for word in ("phi", "band", "max phase error", "phase range", "gain min / max", "gain range", "Bode bound",
                 "centre gain"):
        assert any(line.strip().startswith(word) for line in lines), word
    assert f"{rep.max_phase_error_deg:.4g} deg" in text
    assert f"{rep.bode_bound_db:.4g} dB" in text
    # the dataclass is unchanged: repr names the fields, equality by value
    assert repr(rep).startswith("PhaserReport(phi_deg=38.0")
    assert rep == design.lead_phaser(38.0, (0.01, 0.1)).report()


def test_other_design_reports_print_tables() -> None:
    texts = [
        str(design.hilbert_phaser(30.0, 31).report()),
        str(design.pd_phaser(30.0, 1.0).report()),
        str(design.variable_phaser([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], (0.05, 5.0)).report(1000.0)),
    ]
    for text in texts:
        assert len(text.splitlines()) >= 5 and "Report(" not in text
    assert "samples per cycle" in texts[0]
    assert "phase error" in texts[1]
    assert "stable" in texts[2] and "max phase error" in texts[2]


def test_report_figures_leave_the_users_pyplot_backend_alone(tmp_path):
    """A report drawn from a session with an interactive backend must not switch it to Agg (an
    earlier figure helper called matplotlib.use('Agg'), and matplotlib >= 3.x then switched
    pyplot's backend under the user)."""
    code = (
        "import matplotlib; matplotlib.use('svg'); import matplotlib.pyplot as plt\n"
        "from phaserkit import report\n"
        "fig, ax = report.new_figure(); ax[0][0].plot([0, 1], [0, 1])\n"
        f"p = report.save_png(fig, {str(tmp_path / 'f.png')!r})\n"
        "print(matplotlib.get_backend(), open(p, 'rb').read(4) == b'\\x89PNG')\n"
    )
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["svg", "True"]
