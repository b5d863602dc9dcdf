"""Slow, obvious oracles for the streaming-filter tests (plain Python loops over the documented
equations), and checks of the oracles themselves against scipy.

Nothing here calls phaserkit: the oracles must not share code with what they check.
"""

from __future__ import annotations

import numpy as np
import scipy.signal as ss


def normalise(sos):
    """Rows divided by their a0 (scipy's sosfilt requires a0 = 1)."""
    s = np.array(sos, dtype=float)
    return s / s[:, 3:4]


def df1_loop(u, coeffs_at):
    """Direct form I cascade, coefficients chosen per sample.

    ``coeffs_at(n, u_n)`` returns the (n_sections, 6) normalised rows to use at sample n.
    """
    y = np.zeros(len(u))
    mem = None
    for n, x in enumerate(u):
        c = np.asarray(coeffs_at(n, x), dtype=float)
        if mem is None:
            mem = np.zeros((c.shape[0], 4))  # x1, x2, y1, y2
        v = float(x)
        for k in range(c.shape[0]):
            b0, b1, b2, _, a1, a2 = c[k]
            x1, x2, y1, y2 = mem[k]
            out = b0 * v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            mem[k] = (v, x1, out, y1)
            v = out
        y[n] = v
    return y


def interp_linear(amplitudes, table, a):
    """Piecewise-linear interpolation of every normalised coefficient, a clamped to the grid."""
    amps = np.asarray(amplitudes, dtype=float)
    t = np.stack([normalise(d) for d in table])
    a = min(max(a, amps[0]), amps[-1])
    out = np.empty(t.shape[1:])
    for k in range(t.shape[1]):
        for c in range(6):
            out[k, c] = np.interp(a, amps, t[:, k, c])
    return out


def interp_poly(amplitudes, table, a, degree=2):
    """Least-squares polynomial (np.polyfit) of every normalised coefficient, a clamped."""
    amps = np.asarray(amplitudes, dtype=float)
    t = np.stack([normalise(d) for d in table])
    a = min(max(a, amps[0]), amps[-1])
    d = min(degree, len(amps) - 1)
    out = np.empty(t.shape[1:])
    for k in range(t.shape[1]):
        for c in range(6):
            out[k, c] = np.polyval(np.polyfit(amps, t[:, k, c], d), a)
    out[:, 3] = 1.0  # a0 is 1 in every normalised design
    return out


def interp_step(amplitudes, table, a):
    """The nearest lower design (x_j <= a), a clamped."""
    amps = np.asarray(amplitudes, dtype=float)
    j = int(np.searchsorted(amps, a, side="right")) - 1
    return normalise(table[min(max(j, 0), len(amps) - 1)])


def phase_gain(y, u_freq_rad_per_sample, start, stop, delay=0):
    """Least-squares first harmonic of y[start:stop] against sin(w (n - delay)).

    Returns (phase in degrees, gain): y ~ g sin(w (n - delay) + phi). Positive phi is a lead.
    """
    n = np.arange(start, stop)
    w = u_freq_rad_per_sample
    A = np.column_stack([np.sin(w * (n - delay)), np.cos(w * (n - delay)), np.ones_like(n, dtype=float)])
    (p, q, _), *_ = np.linalg.lstsq(A, y[start:stop], rcond=None)
    return float(np.degrees(np.arctan2(q, p))), float(np.hypot(p, q))


def lead_sos(phi_deg, f0, fs, sections=2):
    """A digital lead network with about phi_deg of lead at f0 (bilinear transform of
    prod (s + w0/k) / (s + w0 k)), as scipy SOS, gain normalised to 1 at f0."""
    w0 = 2 * np.pi * f0
    per = np.radians(phi_deg) / (2 * sections)  # each first-order factor gives 2 atan(k) - 90 deg
    k = np.tan(per / 2 + np.pi / 4)
    z = [-w0 / k] * (2 * sections)
    p = [-w0 * k] * (2 * sections)
    zd, pd, kd = ss.bilinear_zpk(z, p, 1.0, fs)
    sos = ss.zpk2sos(zd, pd, kd)
    _, h = ss.sosfreqz(sos, worN=[f0], fs=fs)
    sos[0, :3] /= abs(h[0])
    return sos


def random_stable_sos(rng, n_sections):
    """Random sections with poles inside radius 0.95 (complex or real pairs)."""
    rows = []
    for _ in range(n_sections):
        r = rng.uniform(0.2, 0.95)
        th = rng.uniform(0.0, np.pi)
        b = rng.normal(size=3)
        rows.append([b[0], b[1], b[2], 1.0, -2 * r * np.cos(th), r * r])
    return np.array(rows)


# The oracles checked against scipy ---------------------------------------------------------


def test_df1_loop_equals_sosfilt():
    rng = np.random.default_rng(1)
    sos = random_stable_sos(rng, 3)
    u = rng.normal(size=300)
    y = df1_loop(u, lambda n, x: sos)
    ref = ss.sosfilt(sos, u)
    # direct form I in Python vs scipy's transposed form II: rounding of a few eps of the peak
    # amplified by 1/(1-|p|) <= 20 over 3 sections (measured 5e-16 of the peak); 1e-12 of it is
    # machine-independent and a wrong recursion is off by > 1e-2 of it
    assert np.max(np.abs(y - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_lead_sos_has_the_lead():
    sos = lead_sos(40.0, 1.0, 200.0)
    _, h = ss.sosfreqz(sos, worN=[1.0], fs=200.0)
    # the gain was normalised to 1 at f0 from this same freqz: rounding of the division and of
    # the re-evaluation, relative to 1 (measured 2e-14)
    assert abs(abs(h[0]) - 1.0) < 1e-12
    assert 35.0 < np.degrees(np.angle(h[0])) < 45.0


def test_phase_gain_reads_a_known_lead():
    n = np.arange(2000)
    w = 2 * np.pi / 50
    ph, g = phase_gain(0.7 * np.sin(w * n + np.radians(25.0)), w, 0, 2000)
    # exact data, well-conditioned 3-column least squares over 40 cycles: rounding only (measured
    # 2e-13 deg, 8e-16 on 0.7), whatever the LAPACK build; a wrong sign or scale is off by degrees
    assert abs(ph - 25.0) < 1e-9 and abs(g - 0.7) < 1e-12
