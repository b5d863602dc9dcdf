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


# Kinds of finding still open on this branch, each waiting for a named part of issue 17: the
# test fails on any other kind (and prints these). Take a line out when its fix lands.
OPEN = {
    "non-finite output / Plant / as built": "issue 17 item 2 (state bounds; a Plant takes any finite input)",
    "non-finite output / Preisach / after an accepted state": "issue 17 item 2 (weights and states bounds)",
    "non-finite output / Preisach / as built": "issue 17 item 2 (weights whose sum is not finite)",
    "chunking changes the output / Preisach / as built": "subnormal weights flushed per core call (fuzz finding 7)",
    "output beyond the total weight / Preisach / process after a mutated pickle": "issue 17 item 2 (unpickled weights)",
    "non-finite output / SosFilter / after an accepted state": "issue 17 item 2 (state bounds)",
    "design / lead / RuntimeWarning": "extreme band edges warn in design (fuzz finding 6)",
    "non-finite output / PDPhaser / as built": "issue 17 item 2 (PDPhaser exact=False)",
    "constructor / Preisach / RuntimeWarning": "issue 17 item 2 (Preisach.uniform with total near the float range)",
}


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
    new_kinds = [k for k in kinds if k not in OPEN]
    crashed = bool(summary) and " 0 crashed or hung" not in summary[0]
    if not summary or new_kinds or crashed or (proc.returncode != 0 and not kinds):
        stderr = "\n--- stderr ---\n" + proc.stderr[-5000:] if proc.stderr.strip() else ""
        pytest.fail(f"fuzz_native.py exited with status {proc.returncode}:\n{proc.stdout[-30000:]}{stderr}", pytrace=False)
