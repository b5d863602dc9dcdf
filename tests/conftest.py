"""Shared fixtures: where the real recordings live, and a skip with a reason when they do not."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[1]


def data_dir() -> Path | None:
    """PHASERKIT_DATA if set, else ../shared/data beside the repository; None when absent."""
    env = os.environ.get("PHASERKIT_DATA")
    for cand in ([Path(env)] if env else []) + [_REPO.parent / "shared" / "data"]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture
def shared_data() -> Path:
    """Folder of the real recordings (see ../shared/data/README.md); skips when absent."""
    d = data_dir()
    if d is None:
        pytest.skip("real recordings not found: set PHASERKIT_DATA or place them at ../shared/data")
    return d
