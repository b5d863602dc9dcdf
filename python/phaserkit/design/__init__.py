"""Phaser design: from the hysteresis phase lag phi to causal filters (paper, Section VI).

A phaser is a unit-gain operator shifting every frequency by the same angle phi. It is not causal,
so it is approximated over a band of frequencies:

- :func:`lead_phaser`: a rational filter with n real zeros and n real poles (Section VI-C). The
  default ``method="minimax"`` places them for the smallest maximum phase error over the band
  (equiripple); ``"paper"``, ``"oustaloup"`` and ``"matsuda"`` are the classical placements.
- :func:`hilbert_phaser`: cos(phi) u - sin(phi) H[u] with a windowed FIR Hilbert transformer
  (Section VI-A); accurate over a range of samples per cycle, at the cost of a delay.
- :func:`pd_phaser`: cos(phi) + sin(phi) s / w0, exact at one frequency f0 (Section VI-B).
- :func:`variable_phaser`: one lead design per amplitude, sharing structure, for the streaming
  variable phaser (phi depending on the input amplitude).
- :func:`loop_gain`: the largest loop gain keeping a phase margin and the actuator's authority.

Conventions: bands in Hz, s in rad/s, phases in radians in returned objects (``_deg`` names are
degrees), positive phi is a lead. Bode's gain-phase relation forbids a causal filter of constant
phase phi with constant gain: over a band of D decades its gain must rise by about
20 * |phi| / 90 * D dB, which every report states beside the gain range reached.

Every public name is importable from here; the modules, by topic (each imports only those above
it in this list, and the private ``_arguments``, ``_response``, ``_report_text`` and
``_placement``):

- ``bilinear``: :func:`bilinear_sos`, the prewarped bilinear transform into sections.
- ``lead``: :class:`Phaser`, :class:`PhaserReport`, :func:`lead_phaser`, :data:`METHODS`,
  :func:`bode_bound_db`.
- ``conversions``: :func:`from_zpk`, :func:`from_ba`, :func:`from_sos`, :func:`from_control`,
  :func:`paper_phaser` (the paper's eqs. 23 and 24).
- ``hilbert``: :class:`HilbertDesign`, :class:`HilbertReport`, :func:`hilbert_phaser`.
- ``pd``: :class:`PDDesign`, :class:`PDReport`, :func:`pd_phaser`.
- ``variable``: :class:`VariableDesign`, :class:`VariableReport`, :func:`variable_phaser`, and
  the paper's form :class:`PaperForm`, :func:`paper_eq25`, :func:`fit_paper_form`.
- ``margins``: :class:`LoopGain`, :func:`loop_gain`.
- ``export``: :func:`to_json`, :func:`from_json`, :func:`save`, :func:`load`, :func:`c_header`.

Example
-------
>>> from phaserkit import design
>>> ph = design.lead_phaser(38.0, (0.01, 0.1), order=4)
>>> rep = ph.report()
>>> bool(rep.max_phase_error_deg < 0.01)
True
"""

from __future__ import annotations

# the limits and the file format are not in __all__ but stay reachable here, as they always were
from ._arguments import MAX_BAND_HZ, MAX_DECADES, MAX_ORDER, MIN_BAND_HZ, MIN_DESIGN_RATIO
from .bilinear import bilinear_sos
from .conversions import from_ba, from_control, from_sos, from_zpk, paper_phaser
from .export import FORMAT, FORMAT_VERSION, c_header, from_json, load, save, to_json
from .hilbert import HilbertDesign, HilbertReport, hilbert_phaser
from .lead import METHODS, Phaser, PhaserReport, bode_bound_db, lead_phaser
from .margins import LoopGain, loop_gain
from .pd import PDDesign, PDReport, pd_phaser
from .variable import PaperForm, VariableDesign, VariableReport, fit_paper_form, paper_eq25, variable_phaser

__all__ = [
    "Phaser",
    "PhaserReport",
    "HilbertDesign",
    "HilbertReport",
    "PDDesign",
    "PDReport",
    "VariableDesign",
    "VariableReport",
    "PaperForm",
    "LoopGain",
    "METHODS",
    "lead_phaser",
    "hilbert_phaser",
    "pd_phaser",
    "variable_phaser",
    "fit_paper_form",
    "paper_phaser",
    "paper_eq25",
    "loop_gain",
    "bode_bound_db",
    "from_zpk",
    "from_ba",
    "from_sos",
    "from_control",
    "to_json",
    "from_json",
    "save",
    "load",
    "c_header",
    "bilinear_sos",
]
