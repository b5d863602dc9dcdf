"""Regenerate docs/images/bh_phi_vs_amplitude.png and print the numbers quoted in docs/identify.md.

Usage: PHASERKIT_DATA=/path/to/shared/data python docs/make_identify_figures.py
(defaults to ../shared/data beside the repository). Needs matplotlib.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from phaserkit import excite, identify, io, plots

HERE = Path(__file__).resolve().parent  # docs/scripts
IMAGES = HERE.parent / "images"


def data_dir() -> Path:
    env = os.environ.get("PHASERKIT_DATA")
    for cand in ([Path(env)] if env else []) + [HERE.parents[2] / "shared" / "data"]:
        if cand.is_dir():
            return cand
    sys.exit("real recordings not found: set PHASERKIT_DATA")


def bh_lags(path: Path) -> identify.PhaseLag:
    meta = np.load(path)
    f0 = float(meta["f_Hz"])
    fs = f0 * int(meta["samples_per_cycle"])
    recs = [io.load(path, columns=("H_Apm", "B_T"), fs=fs, key=k) for k in range(meta["H_Apm"].shape[0])]
    return identify.quasistatic_phase(identify.bode_set(recs, f_hz=f0, progress=False))


def figure(d: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, label in (("bh_1021_annealed.npz", "annealed (34 levels)"), ("bh_1021_not_annealed.npz", "not annealed (30 levels)")):
        lag = bh_lags(d / "bh_nist_1021steel" / name)
        plots.phase_lag(lag, ax=ax, label=label)
        print(f"{name}: {len(lag)} levels, A = {lag.amplitudes[0]:.1f} .. {lag.amplitudes[-1]:.1f} A/m")
        k = int(np.argmax(lag.phi_deg))
        print(f"  phi: first {lag.phi_deg[0]:.2f}, max {lag.phi_deg[k]:.2f} at {lag.amplitudes[k]:.0f} A/m, last {lag.phi_deg[-1]:.2f} deg; max std {lag.phi_std_deg.max():.4f} deg")
        for i in range(0, len(lag), 3):
            print(f"    {lag.amplitudes[i]:8.1f} A/m  {lag.phi_deg[i]:6.2f} +- {lag.phi_std_deg[i]:.4f} deg")
    ax.set_xscale("log")
    ax.set_xlabel("H amplitude (A/m, half peak-to-peak)")
    ax.set_title("1021 steel ring, 0.4 Hz: first-harmonic lag of B behind H")
    fig.tight_layout()
    out = IMAGES / "bh_phi_vs_amplitude.png"
    fig.savefig(out, dpi=110)
    print("wrote", out)


def estimator_comparison(d: Path) -> None:
    print("\nestimator comparison on real data (lag, deg)")
    rec = io.load(d / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz", columns=("t_s", "u_V", "y_um"))
    i0 = int(np.argmax(np.abs(rec.u) > 0)) + int(rec.fs)
    row = [-identify.first_harmonic(rec.u[i0:], rec.y[i0:], rec.fs, 1.0, method=m).phase_deg for m in ("lsq", "dft", "bandpass_xcorr")]
    row.append(-identify.first_harmonic(rec.u[i0:], rec.y[i0:], rec.fs, 1.0, harmonics=0).phase_deg)
    print("  piezo 150 V 1 Hz      lsq %.3f  dft %.3f  bandpass_xcorr %.3f  lsq(no harmonics) %.3f" % tuple(row))
    for name in ("tri03_TEST_800V", "tri04_TEST_1000V", "tri05_TEST_1200V", "tri06_TEST_1400V"):
        r = io.load(d / "pzt_aixacct" / f"{name}.npz", columns=("t_s", "Vplus_V", "P_uCcm2"))
        fh = identify.first_harmonic(r.u, r.y, r.fs, 1.0)
        vals = [-fh.phase_deg, fh.phase_std_deg]
        vals += [-identify.first_harmonic(r.u, r.y, r.fs, 1.0, method=m).phase_deg for m in ("dft", "bandpass_xcorr")]
        vals.append(-identify.first_harmonic(r.u, r.y, r.fs, 1.0, harmonics=0).phase_deg)
        print(f"  {name:18s} A={0.5 * np.ptp(r.u):6.1f} V  lsq %.2f +- %.3f  dft %.2f  bandpass_xcorr %.2f  lsq(no harmonics) %.2f" % tuple(vals))
    p = d / "bh_nist_1021steel" / "bh_1021_annealed.npz"
    diffs = {"dft": [], "bandpass_xcorr": [], "no_harm": []}
    for k in range(np.load(p)["H_Apm"].shape[0]):
        r = io.load(p, columns=("H_Apm", "B_T"), fs=1280.0, key=k)
        ref = identify.first_harmonic(r.u, r.y, r.fs, 0.4).phase_deg
        diffs["dft"].append(identify.first_harmonic(r.u, r.y, r.fs, 0.4, method="dft").phase_deg - ref)
        diffs["bandpass_xcorr"].append(identify.first_harmonic(r.u, r.y, r.fs, 0.4, method="bandpass_xcorr").phase_deg - ref)
        diffs["no_harm"].append(identify.first_harmonic(r.u, r.y, r.fs, 0.4, harmonics=0).phase_deg - ref)
    for k, v in diffs.items():
        print(f"  B-H annealed, 34 one-cycle rows: max |{k} - lsq| = {np.max(np.abs(v)):.3f} deg")


def synthetic_bias() -> None:
    """The paper's estimator against the default on a clean lag, by record length."""
    print("\nbandpass_xcorr bias on a clean sine, lag 30 deg, 100 samples per cycle (deg)")
    fs, f0 = 100.0, 1.0
    for cycles in (1.0, 2.5, 5.0, 10.3, 40.0):
        n = int(cycles * fs / f0)
        t = np.arange(n) / fs
        u = np.sin(2 * np.pi * f0 * t)
        y = np.sin(2 * np.pi * f0 * t - math.radians(30.0)) + 0.3 * np.sin(3 * 2 * np.pi * f0 * t)
        e_bp = -identify.first_harmonic(u, y, fs, f0, method="bandpass_xcorr").phase_deg - 30.0
        e_ls = -identify.first_harmonic(u, y, fs, f0).phase_deg - 30.0
        e_dft = -identify.first_harmonic(u, y, fs, f0, method="dft").phase_deg - 30.0
        print(f"  {cycles:5.1f} cycles: bandpass_xcorr {e_bp:+.3f}  dft {e_dft:+.3f}  lsq {e_ls:+.2e}")


def preisach_rms() -> None:
    import phaserkit as pk

    print("\nPreisach relay grid, 1 % noise, 10 % drift, 10.37 cycles, 200 draws (deg)")
    g = np.linspace(-1, 1, 24)
    a, b = np.meshgrid(g, g, indexing="ij")
    m = a > b
    w = np.exp(-(((a[m] - b[m]) / 0.6) ** 2) - ((a[m] + b[m]) / 0.8) ** 2)
    pr = pk.Preisach.from_relays(a[m], b[m], w)
    spc = 200
    u = 0.7 * np.sin(2 * np.pi * np.arange(14 * spc) / spc)
    y = pr.process(u)
    su, sy = u[2 * spc :], y[2 * spc :]
    e = np.exp(-2j * np.pi * np.arange(10 * spc) / spc)
    truth = np.angle((sy[: 10 * spc] @ e) / (su[: 10 * spc] @ e))
    n = int(10.37 * spc)
    span = np.ptp(sy[:n])
    rng = np.random.default_rng(0)
    for method in ("lsq", "dft", "bandpass_xcorr"):
        err = []
        for _ in range(200):
            yy = sy[:n] + 0.1 * span * np.linspace(0, 1, n) + 0.01 * span * rng.standard_normal(n)
            err.append(identify.first_harmonic(su[:n], yy, float(spc), 1.0, method=method).phase - truth)
        err = np.degrees(err)
        print(f"  {method:15s} rms {np.sqrt(np.mean(err ** 2)):.4f}  bias {np.mean(err):+.4f}")
    print(f"  (true lag {-math.degrees(truth):.3f} deg)")


def sweep_vs_steps() -> None:
    from scipy import signal

    print("\nlinear 2nd-order low-pass (8 Hz, fs 100 Hz): max phase error against freqz (deg)")
    b, a = signal.butter(2, 8.0, fs=100.0)
    ex = excite.stepped_sine(1.0, np.geomspace(0.3, 20, 12), 100.0)
    fr = identify.bode(ex.u, signal.lfilter(b, a, ex.u), 100.0, segments=ex)
    print(f"  stepped sine          {np.max(np.abs(np.degrees(np.angle(fr.response / signal.freqz(b, a, worN=fr.f_hz, fs=100.0)[1])))):.2e}")
    sw = excite.log_sweep(1.0, 0.5, 20.0, 120.0, 100.0)
    y = signal.lfilter(b, a, sw.u)
    for lbl, fr in (("log sweep (segments)", identify.bode(sw.u, y, 100.0, segments=sw, window_cycles=6)), ("log sweep (sliding)", identify.bode(sw.u, y, 100.0, method="sliding", window_cycles=6))):
        err = np.degrees(np.angle(fr.response / signal.freqz(b, a, worN=fr.f_hz, fs=100.0)[1]))
        print(f"  {lbl:21s} {np.max(np.abs(err)):.3f} over {len(fr)} windows")


if __name__ == "__main__":
    d = data_dir()
    figure(d)
    estimator_comparison(d)
    synthetic_bias()
    preisach_rms()
    sweep_vs_steps()
