"""Figures and HTML reports for the demo and the CLI: one reporting layer.

Every report (identify, demo, evaluate, design, fit) makes its figures with
:func:`new_figure` and writes them with :func:`save_png` (:mod:`.figure`), and assembles its page
of sections -- paragraphs, tables, images -- with :func:`write_html` (:mod:`.page`), which adds the
footer (command as run, version, date).

Every function here imports matplotlib inside its body (``import phaserkit`` never does), draws on
a fresh figure with the Agg backend, and leaves global matplotlib settings alone. The figure
builders return the figure; :func:`save_png` writes it; :func:`write_html` assembles sections of
text, tables and images into one self-contained page (images referenced by their file names
beside it).

Modules: :mod:`.figure` (the house figure), :mod:`.page` (the HTML writer), :mod:`.labels` (axis
labels from column names), :mod:`.charts` (loops, ladder, Bode, lag and phaser figures) and
:mod:`.fit` (the report of :func:`phaserkit.model.fit`, :func:`fit_report`).
"""

from __future__ import annotations

from .charts import RESIDUAL_CAPTION, bode_figure, ladder_figure, loops_figure, phaser_figure, phi_figure, tip_line
from .figure import new_figure, save_png
from .fit import fit_report
from .labels import PRESET_UNITS, amplitude_label, axis_label, column_labels, label_unit
from .page import Cell, Section, command_line, write_html

__all__ = [
    "Cell",
    "Section",
    "axis_label",
    "column_labels",
    "amplitude_label",
    "label_unit",
    "tip_line",
    "command_line",
    "loops_figure",
    "ladder_figure",
    "bode_figure",
    "phi_figure",
    "phaser_figure",
    "save_png",
    "write_html",
    "new_figure",
    "fit_report",
    "PRESET_UNITS",
    "RESIDUAL_CAPTION",
]
