"""Whether a native call releases the GIL: the main thread must keep running during it."""

from __future__ import annotations

import threading
import time
from typing import Callable


def assert_main_thread_runs_during(call: Callable[[], object]) -> None:
    """Run `call` in a second thread while this one counts its own turns; with the GIL held for
    the whole call, this thread could not run inside the call's window (its middle 80 %)."""
    window = {}

    def work() -> None:
        t0 = time.perf_counter()
        call()
        window["t"] = (t0, time.perf_counter())

    stamps = []
    th = threading.Thread(target=work)
    th.start()
    while th.is_alive():
        stamps.append(time.perf_counter())
    th.join()
    t0, t1 = window["t"]
    margin = 0.1 * (t1 - t0)
    inside = sum(1 for s in stamps if t0 + margin < s < t1 - margin)
    assert inside > 100, f"main thread ran {inside} times during a {t1 - t0:.3f} s call"
