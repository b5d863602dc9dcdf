"""`phaserkit design`: bounds on the order, design files that round-trip (fixed and from phi(A))."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _cli_records import lagged_record  # tests/cli/_cli_records.py

from phaserkit import cli


def test_design_order_and_segments_are_bounded(tmp_path: Path, capsys) -> None:
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--order", "1000000000"]) == 2
    assert "order" in capsys.readouterr().err
    rec = lagged_record(tmp_path)
    assert cli.main(["evaluate", str(rec), "--n", "100000000"]) == 2
    assert "--n" in capsys.readouterr().err


def test_design_files_round_trip(tmp_path: Path) -> None:
    from phaserkit import design

    fixed = tmp_path / "fixed.json"
    assert cli.main(["design", "--phi-deg", "38", "--band", "0.01", "0.1", "--json", str(fixed)]) == 0
    d = design.load(fixed)
    assert d == design.lead_phaser(38.0, (0.01, 0.1), order=4)
    # from identification: the middle of phi(A) for a fixed one, the whole curve for a variable one
    rec = lagged_record(tmp_path)
    phi = tmp_path / "phi.json"
    assert cli.main(["identify", str(rec), "--json", str(phi)]) == 0
    mid = tmp_path / "mid.json"
    assert cli.main(["design", "--from", str(phi), "--band", "0.5", "5", "--json", str(mid)]) == 0
    assert design.load(mid).phi_deg == pytest.approx(15.0, abs=0.05)  # phi(A)'s own accuracy, above
    var = tmp_path / "var.json"
    assert cli.main(["design", "--from", str(phi), "--band", "0.5", "5", "--variable", "--json", str(var),
                     "--out", str(tmp_path / "rep")]) == 0
    v = design.load(var)
    np.testing.assert_allclose(v.phi_deg, [10.0, 20.0], atol=0.05)
    assert (tmp_path / "rep" / "phaser.png").stat().st_size > 1000
