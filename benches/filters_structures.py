"""Which section structure for coefficients that change every sample? A measurement.

Usage: python benches/filters_structures.py

Compares four realisations of the same time-varying cascade (identical coefficients at every
sample, obtained by linear interpolation between designs at the amplitude estimate):
  df1     direct form I: memory = past inputs and outputs of each section
  tdf2    transposed direct form II (scipy's sosfilt): memory = partial sums b x - a y
  df2     direct form II (canonical): memory = the internal signal w = x - a w
  lattice Gray-Markel lattice-ladder (reflection coefficients k1, k2; ladder v0..v2)
Runs Python loops of all four (the native df1, df2 and tdf2 of phaserkit are checked equal to
them at the end). Prints three figures per structure:
  1. DC test: constant input, coefficients switched at random every sample among designs that
     all have unit DC gain; an ideal time-varying filter keeps y = 1. Figure: max |y - 1|.
  2. Step switch: a sine, the design switched once from A to B; figure: peak deviation from
     B's steady-state output after the switch, relative to the amplitude.
  3. Fast modulation: a sine through the instantaneous-estimator phaser (coefficients sweep
     the range twice per period); figure: RMS deviation from the quasi-static output (at every
     sample, the steady-state response of the LTI filter frozen at that sample's coefficients).
"""

from __future__ import annotations

import numpy as np
import scipy.signal as ss

from phaserkit.filters import VariablePhaser


def lead(phi_deg, f0, fs, dc_gain=False, per_section=False):
    """Lead network sections (bilinear of prod (s + w0/k)/(s + w0 k)); unit gain at f0 (at DC
    when dc_gain), carried by the first section (as zpk2sos does) or by each (per_section)."""
    w0 = 2 * np.pi * f0
    k = np.tan(np.radians(phi_deg) / 8 + np.pi / 4)
    zd, pd, kd = ss.bilinear_zpk([-w0 / k] * 4, [-w0 * k] * 4, 1.0, fs)
    sos = ss.zpk2sos(zd, pd, kd)
    f = 1e-9 if dc_gain else f0
    if per_section:
        for row in sos:
            _, h = ss.sosfreqz(row[None, :], worN=[f], fs=fs)
            row[:3] /= abs(h[0])
    else:
        _, h = ss.sosfreqz(sos, worN=[f], fs=fs)
        sos[0, :3] /= abs(h[0])
    return sos


def coeffs_linear(amps, table, a):
    a = min(max(a, amps[0]), amps[-1])
    return np.stack([[np.interp(a, amps, table[:, k, c]) for c in range(6)] for k in range(table.shape[1])])


def run(structure, u, coeff_seq):
    """Filter u with per-sample coefficients coeff_seq[n] (n_sections, 6), a0 = 1."""
    n_sec = coeff_seq[0].shape[0]
    m = np.zeros((n_sec, 4))
    y = np.empty(len(u))
    for n, x in enumerate(u):
        v = float(x)
        for k in range(n_sec):
            b0, b1, b2, _, a1, a2 = coeff_seq[n][k]
            s = m[k]
            if structure == "df1":
                out = b0 * v + b1 * s[0] + b2 * s[1] - a1 * s[2] - a2 * s[3]
                m[k] = (v, s[0], out, s[2])
            elif structure == "tdf2":
                out = b0 * v + s[0]
                m[k, 0] = b1 * v - a1 * out + s[1]
                m[k, 1] = b2 * v - a2 * out
            elif structure == "df2":
                w = v - a1 * s[0] - a2 * s[1]
                out = b0 * w + b1 * s[0] + b2 * s[1]
                m[k, 0], m[k, 1] = w, s[0]
            elif structure == "lattice":
                k2 = a2
                k1 = a1 / (1 + a2)
                v2 = b2
                v1 = b1 - v2 * a1
                v0 = b0 - v1 * k1 - v2 * a2
                # memory: g0[n-1], g1[n-1]
                f1 = v - k2 * s[1]
                f0 = f1 - k1 * s[0]
                g2 = k2 * f1 + s[1]
                g1 = k1 * f0 + s[0]
                g0 = f0
                out = v0 * g0 + v1 * g1 + v2 * g2
                m[k, 0], m[k, 1] = g0, g1
            v = out
        y[n] = v
    return y


STRUCTURES = ("df1", "tdf2", "df2", "lattice")


def main() -> int:
    fs, f0 = 1000.0, 1.0  # fs / f0 = 1000: poles close to z = 1, as for hysteresis phasers
    amps = np.array([0.5, 1.0, 2.0])
    phis = (5.0, 20.0, 40.0)
    rng = np.random.default_rng(0)

    # Sanity: every structure equals scipy with fixed coefficients.
    sos = lead(20.0, f0, fs)
    u = rng.normal(size=3000)
    ref = ss.sosfilt(sos, u)
    for s in STRUCTURES:
        err = np.max(np.abs(run(s, u, [sos] * len(u)) - ref)) / np.max(np.abs(ref))
        assert err < 1e-9, (s, err)

    print(f"designs: lead phasers of {phis} deg at f0 = {f0} Hz, fs = {fs} Hz, 2 sections each")
    print(f"{'structure':10s} {'1. DC, random switching':>26s} {'2. step switch A->B':>22s} {'3. fast modulation':>22s}")

    # 1. DC with random switching among unit-DC-gain designs.
    n = 20000
    settle = 5000
    pick = rng.integers(0, 3, size=n - settle)
    u_dc = np.ones(n)
    # 2. Step switch on a sine at an arbitrary phase.
    tab = np.stack([lead(p, f0, fs) for p in phis])
    t = np.arange(12000)
    w = 2 * np.pi * f0 / fs
    u_sin = np.sin(w * t)
    sw = 6137

    # 3. Fast modulation: instantaneous estimate of a sine of amplitude 2 sweeps [0.5, 2] twice a period.
    u3 = 2.0 * np.sin(w * t)

    for per_section in (False, True):
        label = "unit gain in each section" if per_section else "gain in the first section (zpk2sos)"
        print(f"-- {label}")
        dc_tab = np.stack([lead(p, f0, fs, dc_gain=True, per_section=per_section) for p in phis])
        seq = [dc_tab[0]] * settle + [dc_tab[j] for j in pick]
        tab_s = np.stack([lead(p, f0, fs, per_section=per_section) for p in phis])
        seq2 = [tab_s[0]] * sw + [tab_s[2]] * (len(t) - sw)
        steady_b = ss.sosfilt(tab_s[2], u_sin)
        seq3 = [coeffs_linear(amps, tab_s, abs(x)) for x in u3]
        quasi = np.empty(len(t))
        for i in range(len(t)):
            _, h = ss.sosfreqz(seq3[i], worN=[f0], fs=fs)
            quasi[i] = 2.0 * abs(h[0]) * np.sin(w * i + np.angle(h[0]))
        for s in STRUCTURES:
            y1 = run(s, u_dc, seq)
            e1 = np.max(np.abs(y1[settle:] - 1.0))
            y2 = run(s, u_sin, seq2)
            e2 = np.max(np.abs(y2[sw:] - steady_b[sw:]))
            y3 = run(s, u3, seq3)
            e3 = np.sqrt(np.mean((y3[4000:] - quasi[4000:]) ** 2)) / 2.0
            print(f"{s:10s} {e1:26.3e} {e2:22.3e} {e3:22.3e}")

    # The native structures agree with the loops above.
    for s in ("df1", "tdf2", "df2"):
        vp = VariablePhaser(amps, tab, estimator="instantaneous", structure=s)
        y = vp.process(u3)
        assert np.max(np.abs(y - run(s, u3, [coeffs_linear(amps, tab, abs(x)) for x in u3]))) < 1e-9, s
    print("(native df1, df2 and tdf2 checked equal to the loops above on test 3)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
