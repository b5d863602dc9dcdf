"""Every public name has a docstring, and every example in the package's docstrings runs and
prints what it says (the examples are the first code a newcomer copies)."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import phaserkit

# __main__ modules run the command line when imported
MODULES = sorted(
    m.name for m in pkgutil.walk_packages(phaserkit.__path__, "phaserkit.") if not m.name.endswith("__main__")
)


def _public(mod):
    for name in getattr(mod, "__all__", []):
        obj = getattr(mod, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", "").startswith("phaserkit"):
            yield name, obj


@pytest.mark.parametrize("module", MODULES)
def test_docstring_examples_run(module):
    mod = importlib.import_module(module)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    failed: list[str] = []
    # the finder keeps the objects defined in `mod`: a re-exported name is checked where it lives
    for test in finder.find(mod, module):
        runner.run(test, out=failed.append)
    assert not failed, "".join(failed)


@pytest.mark.parametrize("module", [
    m for m in MODULES
    # private modules (the native one's classes are documented by their Python wrappers)
    if not any(part.startswith("_") for part in m.split(".")) and getattr(importlib.import_module(m), "__all__", None)
])
def test_public_names_have_docstrings(module):
    mod = importlib.import_module(module)
    missing = [name for name, obj in _public(mod) if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, f"{module}: no docstring for {missing}"


def test_the_doctest_check_fails_on_a_wrong_example():
    def wrong():
        """
        >>> 1 + 1
        3
        """

    test = doctest.DocTestFinder().find(wrong, "wrong", globs={})[0]
    out: list[str] = []
    assert doctest.DocTestRunner().run(test, out=out.append).failed == 1 and out
