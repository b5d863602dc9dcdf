"""Every public name of the interfaces before issue 16's restructuring is still importable where it
was: the modules that became packages (design, model, report, cli) re-export what they held.

The list was taken from the release before the move (c41ec39): each public module's ``__all__`` plus
its other public module-level names (classes, functions, upper-case constants defined in phaserkit).
It is written out here, not computed, so that a name dropped later fails this test.
"""

from __future__ import annotations

import importlib

import pytest

EARLIER = {
    "phaserkit": [
        "HilbertPhaser",
        "PDPhaser",
        "Plant",
        "Preisach",
        "SosFilter",
        "VariablePhaser",
        "__version__",
        "closedloop",
        "design",
        "excite",
        "filters",
        "identify",
        "io",
        "measures",
        "model",
        "plants",
        "plots",
        "report",
    ],
    "phaserkit.plants": [
        "Plant",
        "Preisach",
        "piezo",
        "positive",
        "sma",
    ],
    "phaserkit.filters": [
        "ESTIMATORS",
        "HilbertPhaser",
        "INTERPS",
        "MAX_NUMTAPS",
        "PDPhaser",
        "STRUCTURES",
        "SosFilter",
        "VariablePhaser",
        "WINDOWS",
        "as_1d",
        "as_2d",
        "integer",
        "out_buffer",
        "positive",
        "real",
    ],
    "phaserkit.design": [
        "FORMAT",
        "FORMAT_VERSION",
        "HilbertDesign",
        "HilbertReport",
        "LoopGain",
        "MAX_DECADES",
        "MAX_ORDER",
        "METHODS",
        "MIN_DESIGN_RATIO",
        "PDDesign",
        "PDReport",
        "PaperForm",
        "Phaser",
        "PhaserReport",
        "VariableDesign",
        "VariableReport",
        "bilinear_sos",
        "bode_bound_db",
        "c_header",
        "fit_paper_form",
        "from_ba",
        "from_control",
        "from_json",
        "from_sos",
        "from_zpk",
        "hilbert_phaser",
        "lead_phaser",
        "load",
        "loop_gain",
        "paper_eq25",
        "paper_phaser",
        "pd_phaser",
        "save",
        "to_json",
        "variable_phaser",
    ],
    "phaserkit.excite": [
        "Excitation",
        "MAX_SAMPLES",
        "Segment",
        "alternating",
        "log_sweep",
        "stepped_sine",
    ],
    "phaserkit.identify": [
        "BodeSet",
        "FirstHarmonic",
        "FrequencyResponse",
        "PhaseLag",
        "as_1d",
        "bode",
        "bode_set",
        "first_harmonic",
        "integer",
        "quasistatic_phase",
    ],
    "phaserkit.io": [
        "Record",
        "check_time",
        "load",
        "save_csv",
        "save_json",
        "to_dict",
    ],
    "phaserkit.measures": [
        "Loop",
        "MAX_SEGMENTS",
        "as_1d",
        "as_2d",
        "integer",
        "loop_distance",
        "loop_length",
        "loops",
        "performance",
        "positive",
        "steady",
    ],
    "phaserkit.closedloop": [
        "Case",
        "Controller",
        "GridResult",
        "LoopMeasures",
        "MAX_SINE_SAMPLES",
        "OSCILLATION_RATIO",
        "Traces",
        "as_1d",
        "evaluate",
        "feedback",
        "grid",
        "integer",
        "open_loop",
        "pi_filter",
        "positive",
        "real",
        "run_cases",
        "sequence_of",
        "simulate",
        "sine",
        "tandem",
        "target_line",
    ],
    "phaserkit.model": [
        "EFFECTS",
        "Effect",
        "FitResult",
        "MAX_MAGNITUDE",
        "MIN_SAMPLES",
        "fit",
    ],
    "phaserkit.plots": [
        "bode_set",
        "phase_lag",
    ],
    "phaserkit.report": [
        "Cell",
        "PRESET_UNITS",
        "RESIDUAL_CAPTION",
        "Section",
        "amplitude_label",
        "axis_label",
        "bode_figure",
        "column_labels",
        "command_line",
        "label_unit",
        "ladder_figure",
        "loops_figure",
        "phaser_figure",
        "phi_figure",
        "save_png",
        "tip_line",
        "write_html",
    ],
    "phaserkit.preisach": [
        "MAX_BASIS_ENTRIES",
        "MAX_GRID",
        "Preisach",
        "as_1d",
        "as_2d",
        "gaussian_weights",
        "integer",
        "out_buffer",
        "real",
        "relay_basis",
        "uniform_weights",
    ],
    "phaserkit.plant": [
        "MAX_ORDER",
        "Plant",
        "PlantState",
        "Preisach",
        "as_1d",
        "out_buffer",
        "positive",
        "real",
    ],
    "phaserkit.cli": [
        "UserError",
        "build_parser",
        "main",
        "version",
    ],
}


@pytest.mark.parametrize("module", sorted(EARLIER))
def test_earlier_public_names_still_import(module):
    mod = importlib.import_module(module)
    missing = [n for n in EARLIER[module] if not hasattr(mod, n)]
    assert not missing, f"{module} lost {missing}"


EARLIER_ALL = {
    "phaserkit": ['HilbertPhaser', 'PDPhaser', 'Plant', 'Preisach', 'SosFilter', 'VariablePhaser', '__version__', 'closedloop', 'design', 'excite', 'filters', 'identify', 'io', 'measures', 'model', 'plants', 'plots', 'report'],
    "phaserkit.plants": ['piezo', 'sma'],
    "phaserkit.filters": ['ESTIMATORS', 'HilbertPhaser', 'INTERPS', 'PDPhaser', 'STRUCTURES', 'SosFilter', 'VariablePhaser', 'WINDOWS'],
    "phaserkit.design": ['HilbertDesign', 'HilbertReport', 'LoopGain', 'METHODS', 'PDDesign', 'PDReport', 'PaperForm', 'Phaser', 'PhaserReport', 'VariableDesign', 'VariableReport', 'bilinear_sos', 'bode_bound_db', 'c_header', 'fit_paper_form', 'from_ba', 'from_control', 'from_json', 'from_sos', 'from_zpk', 'hilbert_phaser', 'lead_phaser', 'load', 'loop_gain', 'paper_eq25', 'paper_phaser', 'pd_phaser', 'save', 'to_json', 'variable_phaser'],
    "phaserkit.excite": ['Excitation', 'Segment', 'alternating', 'log_sweep', 'stepped_sine'],
    "phaserkit.identify": ['BodeSet', 'FirstHarmonic', 'FrequencyResponse', 'PhaseLag', 'bode', 'bode_set', 'first_harmonic', 'quasistatic_phase'],
    "phaserkit.io": ['Record', 'check_time', 'load', 'save_csv', 'save_json', 'to_dict'],
    "phaserkit.measures": ['Loop', 'loop_distance', 'loop_length', 'loops', 'performance', 'steady'],
    "phaserkit.closedloop": ['Case', 'Controller', 'GridResult', 'LoopMeasures', 'Traces', 'evaluate', 'feedback', 'grid', 'open_loop', 'pi_filter', 'run_cases', 'simulate', 'sine', 'tandem', 'target_line'],
    "phaserkit.model": ['EFFECTS', 'Effect', 'FitResult', 'fit'],
    "phaserkit.plots": ['bode_set', 'phase_lag'],
    "phaserkit.report": ['Cell', 'Section', 'amplitude_label', 'axis_label', 'bode_figure', 'column_labels', 'command_line', 'label_unit', 'ladder_figure', 'loops_figure', 'phaser_figure', 'phi_figure', 'save_png', 'tip_line', 'write_html'],
}


@pytest.mark.parametrize("module", sorted(EARLIER_ALL))
def test_all_still_lists_the_earlier_names(module):
    """`from phaserkit.X import *` still brings what it brought, and everything listed resolves."""
    mod = importlib.import_module(module)
    listed = set(getattr(mod, "__all__", []))
    assert not set(EARLIER_ALL[module]) - listed, f"{module}.__all__ lost {set(EARLIER_ALL[module]) - listed}"
    assert all(hasattr(mod, n) for n in listed)


def test_cli_entry_point_and_error_type():
    from phaserkit.cli import UserError, build_parser, main, version
    from phaserkit.cli.errors import UserError as E

    assert UserError is E and callable(main) and callable(build_parser) and isinstance(version(), str)
