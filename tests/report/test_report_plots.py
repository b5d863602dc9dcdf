"""Identification plots draw what they are given and import matplotlib only when called."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from phaserkit import identify


def test_importing_plots_does_not_import_matplotlib():
    code = "import sys, phaserkit.plots, phaserkit.identify, phaserkit.io, phaserkit.excite; print('matplotlib' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_bode_set_and_phase_lag_plots():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from phaserkit import plots

    fs = 100.0
    items = []
    for a in (0.5, 1.0, 2.0):
        t = np.arange(1000) / fs
        u = a * np.sin(2 * np.pi * t)
        items.append((u, 2 * a * np.sin(2 * np.pi * t - 0.1 * a)))
    bs = identify.bode_set(items, f_hz=1.0, fs=fs)
    lag = identify.quasistatic_phase(bs)
    ax_m, ax_p = plots.bode_set(bs, flat=lag)
    assert len(ax_m.get_lines()) == 3 and len(ax_p.get_lines()) == 3
    ydata = ax_p.get_lines()[2].get_ydata()
    assert ydata[0] == pytest.approx(np.degrees(-0.2), rel=1e-9)  # a clean fit, relative (measured 5e-15)
    ax = plots.phase_lag(lag, label="x")
    line = ax.get_lines()[0]
    # the plot holds the values it was given, bit for bit (measured equal; no rounding between)
    assert np.array_equal(line.get_xdata(), lag.amplitudes) and np.array_equal(line.get_ydata(), lag.phi_deg)
    plt.close("all")
