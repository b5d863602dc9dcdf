"""relay_basis bounds its working memory as well as its output, and never panics on a size.

Found by the fuzz target (issue 17): ``relay_basis(np.zeros(1), 4096, -1.0, 1.0)`` aborted the
process ("memory allocation of 1104076079104 bytes failed": the staircase sums are capacity x
cells, about 2 n^3 values, and only len(u) x cells was checked), and the private
``_native.relay_basis(np.zeros(0), 2**31, ...)`` raised PanicException "capacity overflow".
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from phaserkit import _native
from phaserkit.preisach import relay_basis

WORK = r"n: the basis of a {n} x {n} grid needs .* working values \(.* GiB: .* stack entries x .* cells\); at most 2\^28"


def test_a_grid_whose_working_arrays_exceed_2_gib_is_refused() -> None:
    # in a child process: before the check this aborted the interpreter
    code = (
        "import numpy as np\n"
        "from phaserkit.preisach import relay_basis\n"
        "try:\n"
        "    relay_basis(np.zeros(1), 4096, -1.0, 1.0)\n"
        "except ValueError as e:\n"
        "    print('ValueError:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ValueError: n: the basis of a 4096 x 4096 grid needs 1.38093e+11 working values (1028.88 GiB")


@pytest.mark.parametrize("n", [2**31, 2**40, 2**62, 2**64 - 1])
def test_the_native_entries_refuse_any_size_without_a_panic(n) -> None:
    for u in (np.zeros(0), np.zeros(3)):
        with pytest.raises(ValueError, match=WORK.format(n=n)):
            _native.relay_basis(u, n, 0.0, 1.0, "negative", None, None)
        with pytest.raises(ValueError, match=WORK.format(n=n)):
            _native.relay_basis_rows(u, n, 0.0, 1.0, np.zeros(0, dtype=np.int64), None)


def test_relay_basis_rows_bounds_its_work_and_its_filter_state() -> None:
    # 1447 passes the 2^20-cell check of the rows but its staircase sums would be 49 GB
    with pytest.raises(ValueError, match=WORK.format(n=1447)):
        _native.relay_basis_rows(np.zeros(3), 1447, -1.0, 1.0, np.array([0, 1]), None)
    # n = 400 fits (1.3e8 values of sums), its 80200 cells through 2000 sections would not
    sos = np.tile([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], (2000, 1))
    with pytest.raises(ValueError, match=r"sos: 2000 sections hold 2 x 2000 x 80200 values of filter state; at most 2\^28"):
        _native.relay_basis_rows(np.zeros(3), 400, -1.0, 1.0, np.array([0, 1]), sos)


def test_grids_within_the_limit_still_run() -> None:
    # n = 500: 2064 stack entries x 125250 cells, 2.6e8 values (just under 2^28)
    B = relay_basis(np.array([0.3, -0.2]), 500, -1.0, 1.0)
    assert B.shape == (2, 125250) and np.all(np.abs(B) <= 1.0)
    with pytest.raises(ValueError, match=WORK.format(n=520)):
        relay_basis(np.array([0.3]), 520, -1.0, 1.0)
