"""The package imports cheaply and exposes exactly its public names."""

import subprocess
import sys

import phaserkit


def test_public_names_resolve():
    for name in phaserkit.__all__:
        if name == "__version__":
            continue
        assert getattr(phaserkit, name) is not None


def test_import_is_cheap():
    code = "import sys, phaserkit; print('matplotlib' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
