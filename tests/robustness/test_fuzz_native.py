"""The fuzz target of the native module (fuzz_native.py beside this file), run briefly.

A fixed seed and a fixed number of cases, so every run makes the same calls; the target runs the
cases in child processes, so a crash or a hang of the extension fails this test instead of ending
pytest. Any failure is printed with its reproducer. Longer runs: ``python
tests/robustness/fuzz_native.py --seconds 600`` (a random seed each run).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FUZZ = Path(__file__).with_name("fuzz_native.py")
SEED = 20240917
# about 15-20 s of CPU (each kind of failure adds up to 2 s of shrinking)
CASES = 2000
# a cap for a much slower machine: it then runs fewer cases (the count is printed), never fails for it
SECONDS = 150.0


# Kinds of finding still open, each with what it waits for, as prefixes of the finding's kind
# ("<property> / <object> / <when>"): the test fails on any other kind, on a crash and on a hang
# (and prints these). Which kinds a fixed seed reaches varies with the machine's speed (the
# budget), so open ones are listed by what they are, not by the case that hit them. None is open:
# the last (non-finite outputs, Preisach outputs beyond the total weight and chunkings with
# subnormal weights, warnings from extreme design arguments and Preisach.uniform) were fixed by
# issue 17 item 2's bounds and the subnormal rule, and seeds 7, 8, 9 and 20240917 (150 s each)
# found none of them.
OPEN: dict = {}


def _is_open(kind: str) -> bool:
    return any(kind.startswith(p) for p in OPEN)


def _kind(header: str) -> str:
    """'FAIL 3: non-finite output / Preisach / as built (seen 10 more times)' -> the kind."""
    kind = header.split(":", 1)[1].strip()
    return kind.split(" (seen ")[0]


@pytest.mark.slow
def test_fuzz_native_finds_nothing(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(FUZZ), "--seed", str(SEED), "--cases", str(CASES), "--seconds", str(SECONDS),
         "--shrink-seconds", "2", "--save", str(tmp_path)],
        capture_output=True, text=True, timeout=SECONDS + 180,
    )
    summary = [line for line in proc.stdout.splitlines() if " calls, " in line]
    kinds = [_kind(line) for line in proc.stdout.splitlines() if line.startswith("FAIL ")]
    new_kinds = [k for k in kinds if not _is_open(k)]
    crashed = bool(summary) and " 0 crashed or hung" not in summary[0]
    if not summary or new_kinds or crashed or (proc.returncode != 0 and not kinds):
        stderr = "\n--- stderr ---\n" + proc.stderr[-5000:] if proc.stderr.strip() else ""
        pytest.fail(f"fuzz_native.py exited with status {proc.returncode}:\n{proc.stdout[-30000:]}{stderr}", pytrace=False)
