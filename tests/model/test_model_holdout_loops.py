"""FitResult.holdout_loops: the held-out part's loops, and how open the models' loops are.

What `phaserkit fit` reports as "holdout_loops": the same loops as the one cutter's on the
held-out part, the same numbers as the CLI's JSON, and mistakes naming the argument.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from phaserkit import cli, measures, model


def _lagged(n: int = 4000, fs: float = 200.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A record whose output lags its input (open loops: M_a clearly above zero)."""
    t = np.arange(n) / fs
    u = np.sin(2 * np.pi * 1.0 * t)
    y = np.tanh(2 * np.sin(2 * np.pi * 1.0 * t - 0.3)) + 0.002 * np.random.default_rng(3).standard_normal(n)
    return t, u, y


def test_holdout_loops_are_the_cutters_loops_of_the_held_out_part() -> None:
    t, u, y = _lagged()
    res = model.fit(u, y, 200.0, effects="none")
    hl = res.holdout_loops()
    h = res.holdout_start
    held = measures.steady(measures.loops(u[h:], y[h:]))
    assert hl.loops == len(held) >= 3 and hl.startup in (0, 1)
    assert hl.M_a_measured == pytest.approx(float(np.median([lp.distance(mean=True) for lp in held])), rel=1e-12)
    assert hl.M_a_base is not None and hl.M_a_model is not None and hl.M_a_measured > 0.01
    assert set(hl.to_dict()) == {"loops", "startup", "M_a_measured", "M_a_base", "M_a_model"}
    # fewer segments per path: a coarser M_a, the same loops
    assert res.holdout_loops(n=10).loops == hl.loops


def test_no_loop_leaves_out_the_medians() -> None:
    t = np.arange(3000) / 100.0
    u = np.sin(2 * np.pi * 0.02 * t)  # 0.6 of a period in all: no loop in the held-out part
    res = model.fit(u, np.tanh(2 * u), 100.0, effects="none")
    hl = res.holdout_loops()
    assert hl.loops == 0 and hl.M_a_measured is None
    assert hl.to_dict() == {"loops": 0, "startup": hl.startup}


def test_to_dict_is_the_cli_json(tmp_path: Path, capsys) -> None:
    t, u, y = _lagged()
    f = tmp_path / "rec.csv"
    np.savetxt(f, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="", fmt="%.17g")
    out = tmp_path / "r.json"
    assert cli.main(["fit", str(f), "--effects", "none", "--json", str(out),
                     "--predictions", str(tmp_path / "p.csv")]) == 0
    capsys.readouterr()
    rep = json.loads(out.read_text())
    res = model.fit(u, y, 200.0, effects="none")
    assert res.holdout_loops().to_dict() == rep["holdout_loops"]


def test_n_is_checked_by_name() -> None:
    t, u, y = _lagged(2000)
    res = model.fit(u, y, 200.0, effects="none")
    with pytest.raises(ValueError, match=r"^n: must be >= 1, got 0"):
        res.holdout_loops(n=0)
    with pytest.raises(TypeError, match=r"^n: expected an integer, got float"):
        res.holdout_loops(n=2.5)
