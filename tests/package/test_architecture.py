"""The package's import graph: no cycles, imports only down the layers of docs/architecture.md,
and no module reaching into another area's underscored names.

The graph is read from the source with `ast`, so it sees what running code would only show on some
paths: imports inside functions (the package defers scipy and matplotlib that way), relative
imports, and ``importlib.import_module("phaserkit...")`` with a literal name.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "python" / "phaserkit"
ARCHITECTURE = REPO / "docs" / "architecture.md"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_of(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the imported module (a module of the package)
    line: int
    private_names: tuple[str, ...] = ()  # underscored names taken from the target


def _modules() -> dict[str, Path]:
    mods = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    # the native extension is a module too (its stub stands for it)
    for stub in PACKAGE.rglob("*.pyi"):
        mods.setdefault(module_name(stub), stub)
    return mods


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _imports(mods: dict[str, Path]) -> list[Import]:
    found: list[Import] = []
    for mod, path in mods.items():
        if path.suffix != ".py":
            continue
        pkg = package_of(mod, path)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        aliases: dict[str, str] = {}  # local name -> module it stands for
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    origin = ".".join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module or ""
                taken: list[str] = []
                for a in node.names:
                    sub = f"{origin}.{a.name}"
                    if sub in mods:  # `from . import measures`: the submodule itself
                        found.append(Import(mod, sub, node.lineno))
                        aliases[a.asname or a.name] = sub
                    else:
                        taken.append(a.name)
                if origin in mods and (taken or not node.names):
                    priv = tuple(n for n in taken if _private(n))
                    found.append(Import(mod, origin, node.lineno, priv))
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in mods:
                        found.append(Import(mod, a.name, node.lineno))
                        if a.asname:
                            aliases[a.asname] = a.name
            elif (
                isinstance(node, ast.Call)
                and (getattr(node.func, "attr", None) or getattr(node.func, "id", None)) == "import_module"
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
                and node.args[0].value.startswith("phaserkit")
            ):
                found.append(Import(mod, node.args[0].value, node.lineno))
        # `measures._cut(...)` after `from . import measures`: a reach into private names too
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and _private(node.attr)
            ):
                found.append(Import(mod, aliases[node.value.id], node.lineno, (node.attr,)))
    return found


MODULES = _modules()
IMPORTS = _imports(MODULES)


def _ancestors(mod: str) -> set[str]:
    parts = mod.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = {m: set() for m in MODULES}
    for imp in IMPORTS:
        # A module's parent packages are initialised before it runs, so importing one of them (e.g.
        # `from . import __version__`) cannot start a cycle: Python has them already.
        if imp.target != imp.source and imp.target not in _ancestors(imp.source):
            g[imp.source].add(imp.target)
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each as a closed path."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def _layers() -> list[tuple[str, list[str]]]:
    """The rows of the layer table in docs/architecture.md, lowest first: (name, module patterns)."""
    rows = []
    text = ARCHITECTURE.read_text(encoding="utf-8")
    table = text.split("<!-- layers -->")[1].split("<!-- /layers -->")[0]
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0] or set(cells[0]) <= set("-: ") or cells[0].lower() == "layer":
            continue
        patterns = re.findall(r"`([^`]+)`", cells[1])
        rows.append((cells[0], patterns))
    return rows


def _matches(mod: str, pattern: str) -> bool:
    short = mod.removeprefix("phaserkit.") if mod != "phaserkit" else "phaserkit"
    if pattern.endswith(".*"):
        return short == pattern[:-2] or short.startswith(pattern[:-1])
    return short == pattern


def _layer_of() -> dict[str, int]:
    layers = _layers()
    where: dict[str, int] = {}
    for mod in MODULES:
        hits = [i for i, (_, pats) in enumerate(layers) if any(_matches(mod, p) for p in pats)]
        if len(hits) == 1:
            where[mod] = hits[0]
    return where


def test_the_walker_sees_deferred_and_relative_imports():
    """Guards the walker itself: known edges of different kinds must be found."""
    edges = {(i.source, i.target) for i in IMPORTS}
    # a function-level relative import (scipy-free import of the package depends on these)
    assert ("phaserkit.closedloop", "phaserkit.filters") in edges
    # `from . import __version__` is an import of the package itself
    assert any(i.target == "phaserkit" for i in IMPORTS)
    assert "phaserkit._native" in MODULES


def test_the_cycle_finder_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(g) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    cycles = _cycles(_graph())
    detail = []
    for comp in cycles:
        inner = [f"{i.source} -> {i.target} (line {i.line})" for i in IMPORTS
                 if i.source in comp and i.target in comp and i.source != i.target]
        detail.append("; ".join(sorted(set(inner))))
    assert not cycles, "import cycles:\n" + "\n".join(detail)


def test_every_module_sits_in_exactly_one_layer():
    layers = _layers()
    assert len(layers) >= 4, f"layer table not found in {ARCHITECTURE}"
    problems = []
    for mod in sorted(MODULES):
        hits = [name for name, pats in layers if any(_matches(mod, p) for p in pats)]
        if len(hits) != 1:
            problems.append(f"{mod}: in {hits or 'no layer'}")
    assert not problems, "add each module to one row of docs/architecture.md's layer table:\n" + "\n".join(problems)


def test_imports_only_go_down_the_layers():
    where = _layer_of()
    names = [n for n, _ in _layers()]
    bad = []
    for imp in IMPORTS:
        if imp.target in _ancestors(imp.source) or imp.source == imp.target:
            continue
        a, b = where.get(imp.source), where.get(imp.target)
        if a is not None and b is not None and b > a:
            bad.append(f"{imp.source} (layer {names[a]!r}) imports {imp.target} (layer {names[b]!r}), line {imp.line}")
    assert not bad, "imports that go up the layers of docs/architecture.md:\n" + "\n".join(bad)


def _visible(target: str, source: str) -> bool:
    """Whether `source` may use `target`'s underscored names: only inside target's own package."""
    pkg = target.rpartition(".")[0]
    return source == target or (pkg != "phaserkit" and (source == pkg or source.startswith(pkg + ".")))


def test_no_reach_into_private_names_of_another_area():
    """`from .measures import _cut` or `measures._cut` outside measures is refused; a private module
    (`_validate`, `design._rational`) may be used anywhere inside the package that holds it."""
    bad = []
    for imp in IMPORTS:
        if imp.private_names and not _visible(imp.target, imp.source):
            bad.append(f"{imp.source} line {imp.line} uses {', '.join(imp.private_names)} of {imp.target}")
        leaf = imp.target.rpartition(".")[2]
        if _private(leaf):
            owner = imp.target.rpartition(".")[0]
            if not (imp.source == owner or imp.source.startswith(owner + ".")):
                bad.append(f"{imp.source} line {imp.line} imports the private module {imp.target}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("pattern, mod, hit", [
    ("design.*", "phaserkit.design", True),
    ("design.*", "phaserkit.design.lead", True),
    ("design.*", "phaserkit.designer", False),
    ("measures", "phaserkit.measures", True),
    ("phaserkit", "phaserkit", True),
])
def test_layer_patterns(pattern, mod, hit):
    assert _matches(mod, pattern) is hit
