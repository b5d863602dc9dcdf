"""Print the method-by-order table of docs/design.md (max phase error and gain range).

Usage: python benches/design_table.py > /tmp/table.md

Every lead-phaser method at orders 2 to 8 over the paper's two bands (eq. 23: 38 deg over
0.01-0.1 Hz; eq. 24: 3 deg over 0.05-5 Hz), beside the paper's own order-4 filters and Bode's
estimate of the least gain range. Figures come from Phaser.report() (2001 log-spaced points).
No timings: this is an accuracy table.
"""

from __future__ import annotations

from phaserkit import design as D

CASES = [
    ("eq. (23): 38 deg, 0.01-0.1 Hz", 38.0, (0.01, 0.1), 23),
    ("eq. (24): 3 deg, 0.05-5 Hz", 3.0, (0.05, 5.0), 24),
]
ORDERS = range(2, 9)


def fmt_err(v: float) -> str:
    return f"{v:.3g}"


def main() -> None:
    for title, phi, band, eq in CASES:
        paper = D.paper_phaser(eq).report()
        print(f"### {title}\n")
        print(f"Bode's estimate of the least gain range: {D.bode_bound_db(phi, band):.3f} dB. "
              f"Paper's eq. ({eq}), order 4: max phase error {paper.max_phase_error_deg:.3g} deg, "
              f"gain range {paper.gain_range_db:.3f} dB.\n")
        head = "| method | " + " | ".join(f"n={n}" for n in ORDERS) + " |"
        print("Max phase error over the band (deg):\n")
        print(head)
        print("|---" * (len(ORDERS) + 1) + "|")
        reps = {m: [D.lead_phaser(phi, band, order=n, method=m).report() for n in ORDERS] for m in D.METHODS}
        for m in D.METHODS:
            print(f"| {m} | " + " | ".join(fmt_err(r.max_phase_error_deg) for r in reps[m]) + " |")
        print(f"| paper eq. ({eq}) | " + " | ".join(fmt_err(paper.max_phase_error_deg) if n == 4 else "" for n in ORDERS) + " |")
        print("\nGain range over the band (dB):\n")
        print(head)
        print("|---" * (len(ORDERS) + 1) + "|")
        for m in D.METHODS:
            print(f"| {m} | " + " | ".join(f"{r.gain_range_db:.3f}" for r in reps[m]) + " |")
        print(f"| paper eq. ({eq}) | " + " | ".join(f"{paper.gain_range_db:.3f}" if n == 4 else "" for n in ORDERS) + " |")
        print()


if __name__ == "__main__":
    main()
