"""The package's imports go one way: no cycle anywhere in ``ftf_mj`` (module-level imports and
imports inside functions counted alike), the leaves import nothing above them, and an import
inside a function says why it is there (docs/architecture.md, "Conventions").

The graph is read from the source (``ast``), not from ``sys.modules``, so a lazy import counts
the same as one at the top. An edge A -> B is drawn for every ``import B`` / ``from B import
x`` in A (``from P import m`` names the submodule ``P.m`` when there is one), for the packages
an import from outside them runs first (``import ftf_mj.controllers.estimator`` runs
``ftf_mj/controllers/__init__.py``), for every module a package discovers and imports by itself
(``pkgutil.iter_modules(__path__)``, the domains), and for every package module named by a
string in a module that calls ``importlib.import_module`` (the CLI's subcommands).
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest
from sources import docstring_ids

import ftf_mj

PACKAGE = Path(ftf_mj.__file__).resolve().parent
ROOT = PACKAGE.parent

#: Edges in files other engineers own that still close a circle, each with its fix; the test
#: fails when one of them disappears, so that the list only shrinks.
PENDING = {
    ("ftf_mj.leaderboard.evaluate", "ftf_mj.run"):
        "leaderboard/evaluate.py: import import_modules from ftf_mj.arguments, not ftf_mj.run "
        "(ftf_mj.run -> envs.video -> leaderboard -> evaluate -> ftf_mj.run)",
}

#: The leaves and what they may import (each other only): the config schema and the override
#: engine, the graph and its schedule, the faults, the world's numpy references, the
#: distributions, the scene builders and the native ABI (layout, struct offsets, pointers).
LEAVES = ("ftf_mj.errors", "ftf_mj.config", "ftf_mj.overrides", "ftf_mj.graph", "ftf_mj.faults",
          "ftf_mj.plant", "ftf_mj.reference", "ftf_mj.dynamics", "ftf_mj.distributions",
          "ftf_mj.sim.scene", "ftf_mj.native.layout", "ftf_mj.native.common",
          "ftf_mj.native.pointers", "ftf_mj.native.mjstruct", "ftf_mj.native.plugin_abi")

#: Files whose in-function imports are other engineers' to comment (docs/architecture.md).
OTHERS = ("ftf_mj/envs/", "ftf_mj/leaderboard/", "ftf_mj/sim/loop.py", "ftf_mj/ladder.py",
          "ftf_mj/scores.py", "ftf_mj/controllers/policies.py",
          "ftf_mj/controllers/nussbaum_consensus.py", "ftf_mj/raycluster.py",
          "ftf_mj/entry.py", "ftf_mj/outputs.py")


def modules(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root`` (a package directory)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph(root: Path) -> nx.DiGraph:
    """The import graph of the package at ``root`` (see the module docstring)."""
    mods = modules(root)
    top = root.name

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = nx.DiGraph()
    graph.add_nodes_from(mods)
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_package = path.name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        targets: list[tuple[str, int]] = []
        calls_import_module = False
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets += [(a.name, node.lineno) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package, up level - 1
                    up = package.split(".")
                    base = ".".join(up[:len(up) - node.level + 1] + ([base] if base else []))
                targets += [(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base,
                             node.lineno) for a in node.names]
            elif isinstance(node, ast.Attribute) and node.attr == "import_module":
                calls_import_module = True
            elif isinstance(node, ast.Attribute) and node.attr == "iter_modules" and is_package:
                targets += [(m, node.lineno) for m in mods
                            if m.rpartition(".")[0] == name]  # a package importing its modules
        if calls_import_module:
            docs = docstring_ids(tree)
            targets += [(node.value.split(":")[0], node.lineno) for node in ast.walk(tree)
                        if isinstance(node, ast.Constant) and isinstance(node.value, str)
                        and id(node) not in docs and "." in node.value
                        and node.value.split(":")[0] in mods]
        for target, line in targets:
            if not (target == top or target.startswith(top + ".")):
                continue
            hit = resolve(target)
            if hit is None or hit == name:
                continue
            parts = hit.split(".")
            ancestors = [".".join(parts[:k]) for k in range(1, len(parts))]
            for dst in [hit] + [a for a in ancestors if not name.startswith(a + ".")]:
                if dst != name and dst in mods:  # a package an outside import runs first
                    graph.add_edge(name, dst, line=line)
    return graph


def cycles(graph: nx.DiGraph) -> list[list[str]]:
    """One cycle (as a module list) per strongly connected component with more than one
    module."""
    out = []
    for component in nx.strongly_connected_components(graph):
        if len(component) > 1:
            out.append([a for a, _ in nx.find_cycle(graph.subgraph(component))])
    return sorted(out)


def test_no_import_cycle_in_the_package():
    graph = import_graph(PACKAGE)
    assert graph.number_of_nodes() == len(list(PACKAGE.rglob("*.py")))  # the whole package
    for edge, fix in PENDING.items():
        assert graph.has_edge(*edge), f"{edge} is gone: remove it from PENDING ({fix})"
    graph.remove_edges_from(PENDING)
    found = cycles(graph)
    assert not found, "import cycles (module -> ... -> module):\n" + "\n".join(
        " -> ".join(c + c[:1]) for c in found)


def test_the_cycle_check_can_fail(tmp_path):
    """A circle through an import inside a function, a package's own discovery and a string
    named to importlib are all found; a submodule importing its sibling is not a circle."""
    pkg = tmp_path / "toy"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("import toy.b\n")
    (pkg / "b.py").write_text("def f():\n    from toy import a  # a true circle\n")
    (pkg / "sub" / "__init__.py").write_text(
        "import importlib, pkgutil\nfor m in pkgutil.iter_modules(__path__):\n"
        "    importlib.import_module(m.name)\n")
    (pkg / "sub" / "x.py").write_text("import toy.sub.y\n")
    (pkg / "sub" / "y.py").write_text("")
    (pkg / "c.py").write_text("import importlib\nNAMES = {'d': 'toy.d'}\n\n\ndef load(k):\n"
                              "    return importlib.import_module(NAMES[k])\n")
    (pkg / "d.py").write_text("import toy.c\n")
    (pkg / "e.py").write_text("import toy.sub.y\n")  # runs toy/sub/__init__.py first
    found = cycles(import_graph(pkg))
    assert sorted(map(sorted, found)) == [["toy.a", "toy.b"], ["toy.c", "toy.d"]]
    (pkg / "sub" / "x.py").write_text("import toy.e\n")  # e -> sub/__init__ -> x -> e
    assert ["toy.e", "toy.sub", "toy.sub.x"] in map(sorted, cycles(import_graph(pkg)))


@pytest.mark.parametrize("leaf", LEAVES)
def test_leaves_import_nothing_above_them(leaf):
    graph = import_graph(PACKAGE)
    above = sorted(set(nx.descendants(graph, leaf)) - set(LEAVES))
    assert not above, f"{leaf} imports (directly or not) {', '.join(above)}"


def test_imports_inside_functions_say_why():
    """An import inside a function (an optional heavy dependency, a display, a module that
    would make ``import ftf_mj`` heavy) carries a comment on its line or on the comment line
    just above its run of imports."""
    missing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(OTHERS):
            continue
        lines = path.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(lines))):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if not isinstance(node, (ast.Import, ast.ImportFrom)):
                    continue
                k = node.lineno - 1
                while k > 0 and (lines[k - 1].strip().startswith(("import ", "from "))
                                 or not lines[k - 1].strip()):
                    k -= 1  # the first import of the run (blank lines between its groups)
                if "#" in lines[node.lineno - 1] or lines[k - 1].strip().startswith("#"):
                    continue
                missing.append(f"{rel}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    assert not missing, "say why these are imported inside a function:\n" + "\n".join(missing)
