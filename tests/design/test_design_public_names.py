"""The public names of phaserkit.design: the same list since before design/ was a package.

The names are written out here (design.py's __all__ when design was one module, plus the
names it re-imported), so that a rename or a lost re-export fails here and not in a user's code.
"""

from __future__ import annotations

import subprocess
import sys

import phaserkit.design

PUBLIC = [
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

# reachable as attributes before the split, though not in __all__
LIMITS = {"MAX_DECADES": 15, "MAX_ORDER": 64, "MIN_DESIGN_RATIO": 1.0 + 1e-6, "FORMAT": "phaserkit.design", "FORMAT_VERSION": 1}


def test_all_is_the_public_names_and_each_imports():
    assert sorted(phaserkit.design.__all__) == sorted(PUBLIC)
    assert len(phaserkit.design.__all__) == len(set(phaserkit.design.__all__))
    ns: dict = {}
    exec("from phaserkit.design import *", ns)
    for name in PUBLIC:
        obj = getattr(phaserkit.design, name)
        assert ns[name] is obj
        # a function or class, not a submodule of the same name shadowing it
        assert not isinstance(obj, type(sys)), name
    for name, value in LIMITS.items():
        assert getattr(phaserkit.design, name) == value


def test_import_of_design_is_cheap():
    code = "import sys, phaserkit.design; print('scipy' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
