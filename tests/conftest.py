"""Shared fixtures: where the real recordings live, and a skip with a reason when they do not."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[1]

# Tests live in one folder per package area (tests/design/, tests/model/, ...); the shared helpers
# (_tolerance, reference, _loop_standins) stay here, so this folder is put on the path for all of them.
_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)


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
