"""Print the other figures quoted in docs/design.md (everything but the method-by-order table).

Usage: python benches/design_figures.py

Rounding cost of polynomial coefficients, Hilbert and PD accuracy, the variable phaser's report,
the paper's eq. (25) and the loop-gain closed form. Accuracy figures only, no timings.
"""

from __future__ import annotations

import numpy as np

from phaserkit import design as D


def main() -> None:
    print("## rounding the order-4 minimax designs' coefficients")
    for phi, band in ((38.0, (0.01, 0.1)), (3.0, (0.05, 5.0))):
        ph = D.lead_phaser(phi, band)
        b, a = ph.ba
        for dec in (4, 2):
            r = D.from_ba(np.round(b / b[0], dec), np.round(a, dec), band, phi_deg=phi).report()
            print(f"phi {phi}: exact {ph.report().max_phase_error_deg:.3g} deg, {dec} decimals {r.max_phase_error_deg:.3g} deg")

    print("\n## Hilbert phaser, phi = 30 deg")
    for L in (31, 63, 127):
        for w in ("hamming", "blackman"):
            for bound in (1.0, 0.1):
                r = D.hilbert_phaser(30.0, L, window=w).report(bound)
                print(f"{L:4d} {w:9s} bound {bound:4.1f} deg: {r.spc_min:.2f} to {r.spc_max:.1f} samples/cycle, "
                      f"max gain error {r.max_gain_error_db:.3f} dB, delay {r.delay_samples:.0f}")

    print("\n## PD phaser, phi = 30 deg, f0 = 1 Hz")
    r = D.pd_phaser(30.0, 1.0).report(bound_deg=1.0)
    print("f/f0:", r.f_hz, "error deg:", np.round(r.phase_error_deg, 2), "gain dB:", np.round(r.gain_db, 2))
    print(f"within 1 deg: {r.f_lo_hz:.4f} to {r.f_hi_hz:.4f} Hz")

    print("\n## variable phaser, amplitudes (1, 3, 7), phi (1.5, 3, 4) deg, 0.05-5 Hz, fs = 200 Hz")
    for interp in ("linear", "poly", "step"):
        v = D.variable_phaser([1.0, 3.0, 7.0], [1.5, 3.0, 4.0], (0.05, 5.0), interp=interp)
        rep = v.report(200.0)
        print(f"{interp:6s}: stable {rep.stable}, max pole radius {rep.max_pole_radius.max():.5f}, "
              f"max error {rep.max_phase_error_deg.max():.3f} deg, centre phase {rep.phase_centre_deg[0]:.2f} "
              f"to {rep.phase_centre_deg[-1]:.2f} deg")
    form = D.fit_paper_form([1.0, 3.0, 7.0], [1.5, 3.0, 4.0], (0.05, 5.0))
    print("paper form at the amplitudes:", np.round(form.phase_centre_deg([1.0, 3.0, 7.0]), 3))

    print("\n## eq. (25): centre phase vs x, unclamped and clamped at 7")
    eq = D.paper_eq25()
    raw = D.PaperForm(eq.numerator, eq.den_poly, (0.0, 1e9), eq.band_hz)
    xs = np.array([0.0, 1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0])
    print("x:", xs)
    print("raw:", np.round(raw.phase_centre_deg(xs), 3))
    print("clamped:", np.round(eq.phase_centre_deg(xs), 3))
    print("max pole real part over 0..14:", raw.max_pole_real(np.linspace(0, 14, 57)).max())

    print("\n## loop gain, P = 1/(1 + s/wp)^3, fp = 1 Hz, margin 45 deg")
    f = np.geomspace(0.01, 100, 2000)
    P = 1 / (1 + 1j * f) ** 3
    for name, ph in (("no phaser", None), ("30 deg lead, 0.1-1 Hz, order 3", D.lead_phaser(30.0, (0.1, 1.0), order=3))):
        lg = D.loop_gain((f, P), ph, 45.0)
        print(f"{name}: k = {lg.gain:.4f} ({lg.limited_by}), PM {lg.phase_margin_deg:.2f} deg at {lg.crossover_hz:.3f} Hz, "
              f"GM {lg.gain_margin_db:.2f} dB")


if __name__ == "__main__":
    main()
