"""The hand-written stub python/phaserkit/_native.pyi matches the compiled module (mypy.stubtest)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ALLOWLIST = Path(__file__).with_name("stubtest_allowlist.txt")


def test_native_stub_matches_the_extension():
    pytest.importorskip("mypy")
    cmd = [sys.executable, "-m", "mypy.stubtest", "phaserkit._native"]
    if ALLOWLIST.exists():
        cmd += ["--allowlist", str(ALLOWLIST)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr


def test_package_type_checks():
    """The package passes mypy with the project's configuration (pyproject.toml [tool.mypy])."""
    pytest.importorskip("mypy")
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-incremental", str(root / "python" / "phaserkit")],
        capture_output=True, text=True, timeout=600, cwd=root,
    )
    assert r.returncode == 0, r.stdout + r.stderr
