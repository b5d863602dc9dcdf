"""Recordings written for the CLI tests: a CSV writer, and a stepped-amplitude record of known lags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def write_csv(path: Path, t: np.ndarray, u: np.ndarray, y: np.ndarray) -> Path:
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, u, y))
    path.write_text("t,u,y\n" + rows + "\n", encoding="utf-8")
    return path


def lagged_record(tmp_path: Path, amps=(1.0, 2.0), lags_deg=(10.0, 20.0), f=2.0, fs=200.0, cycles=4) -> Path:
    """A stepped-amplitude record whose output lags by a known angle at each step."""
    t_all, u_all, y_all = [], [], []
    t0 = 0.0
    for a, lag in zip(amps, lags_deg):
        n = int(cycles * fs / f)
        t = t0 + np.arange(n) / fs
        u_all.append(a * np.sin(2 * np.pi * f * t))
        y_all.append(0.5 * a * np.sin(2 * np.pi * f * t - math.radians(lag)))
        t_all.append(t)
        t0 = t[-1] + 1 / fs
    return write_csv(tmp_path / "rec.csv", np.concatenate(t_all), np.concatenate(u_all), np.concatenate(y_all))
