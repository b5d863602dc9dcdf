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


# Kinds of finding still open, each waiting for a named part of issue 17, as prefixes of the
# finding's kind ("<property> / <object> / <when>"): the test fails on any other kind, on a crash
# and on a hang (and prints these). Which kinds a fixed seed reaches varies with the machine's
# speed (the budget), so the open ones are listed by what they are, not by the case that hit them.
OPEN = {
    "non-finite output / ": "issue 17 item 2: state, weight and parameter bounds (huge finite values overflow)",
    "output beyond the total weight / Preisach": "issue 17 item 2: unpickled weights not bounded",
    "chunking changes the output / Preisach": "subnormal weights (fuzz finding 7)",
    "design / ": "extreme design arguments warn (fuzz finding 6; RuntimeWarning only)",
    "constructor / Preisach / RuntimeWarning": "issue 17 item 2: Preisach.uniform with total near the float range",
}


def _is_open(kind: str) -> bool:
    return any(kind.startswith(p) and (not p.startswith("design / ") or kind.endswith("RuntimeWarning"))
               for p in OPEN)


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
