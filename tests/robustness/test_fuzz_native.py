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


@pytest.mark.slow
def test_fuzz_native_finds_nothing(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(FUZZ), "--seed", str(SEED), "--cases", str(CASES), "--seconds", str(SECONDS),
         "--shrink-seconds", "2", "--save", str(tmp_path)],
        capture_output=True, text=True, timeout=SECONDS + 180,
    )
    summary = [line for line in proc.stdout.splitlines() if " calls, " in line]
    if proc.returncode != 0 or not summary or " 0 failures" not in summary[0]:
        stderr = "\n--- stderr ---\n" + proc.stderr[-5000:] if proc.stderr.strip() else ""
        pytest.fail(f"fuzz_native.py exited with status {proc.returncode}:\n{proc.stdout[-30000:]}{stderr}", pytrace=False)
