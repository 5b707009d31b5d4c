"""The walls of the house: each stage imports only what stands below it.

The package reads as the pipeline, one floor per stage::

    ground     validate, version, seeds, signals, fileio, threads, noise, measure, progress
    model      the static tree arrays
    contacts   capsule geometry and branch-branch contact (poses branches itself)
    trees      generator, species, presets, tree files, tree info
    geometry   the mesh policy shared by the renderer and the exporters
    wind       the wind field
    dynamics   forces, the sub-step kernels, the simulator
    leaves     leaf flutter
    scene      tree + wind + dynamics + leaves in time; scene files; clips
    outputs    render, export, analysis (read the state, never write it)
    notebook   the Jupyter helpers (videos, tables)
    cli        the command line, on the roof

This test parses every module of ``src/treesway`` with ``ast`` --
**function-level imports included** -- and asserts that no import points up a
floor, that nothing outside ``cli/`` imports ``cli/`` or argparse, the named
walls below, and that the import graph has no cycle. A function-level import
may buy lightness (GL, plots, glTF, Dask load only when a command needs them);
it may never dodge a cycle or a wall: it is counted like any other.
Importing ``a.b.c`` runs ``a.b``'s ``__init__`` too, so that counts as an
import of the package ``a.b`` as well, unless the importer lives in ``a.b``
itself (its package ran first). The root package, the library's front, is
left out: it imports every floor by design, and nothing imports it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"
PKG = "treesway"

FLOORS = [
    ("ground", ["validate", "version", "seeds", "signals", "fileio", "threads", "noise", "measure", "progress"]),
    ("model", ["model"]),
    ("contacts", ["contacts"]),
    ("trees", ["trees"]),
    ("geometry", ["geometry"]),
    ("wind", ["wind"]),
    ("dynamics", ["dynamics"]),
    ("leaves", ["leaves"]),
    ("scene", ["scene"]),
    ("outputs", ["render", "export", "analysis"]),
    ("notebook", ["notebook"]),
    ("cli", ["cli", "__main__"]),  # (``python -m treesway``: the command line's entry)
]
FLOOR_OF = {part: i for i, (_, parts) in enumerate(FLOORS) for part in parts}


def modules(src: Path = SRC) -> dict[str, tuple[Path, bool]]:
    """Every module of the package: dotted name -> (file, is a package)."""
    out = {}
    for p in sorted((src / PKG).rglob("*.py")):
        parts = list(p.relative_to(src).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (p, is_pkg)
    return out


def imports(src: Path = SRC) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (module and function level),
    and argparse as ``"argparse"``."""
    mods = modules(src)
    graph: dict[str, set[str]] = {}
    for name, (path, is_pkg) in mods.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
            for t in targets:
                if t == "argparse" or t.startswith("argparse."):
                    found.add("argparse")
                    continue
                while t not in mods and "." in t:
                    t = t.rsplit(".", 1)[0]
                if t not in mods:
                    continue
                # the module, and every package above it that the import runs (not the root, nor the
                # importer's own packages: those ran before it)
                parts = t.split(".")
                for k in range(2, len(parts) + 1):
                    above = ".".join(parts[:k])
                    if above == t or not name.startswith(above + "."):
                        found.add(above)
        found.discard(name)
        graph[name] = found
    return graph


def floor(module: str) -> int | None:
    """The floor of a module (None: the root package, the front)."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    return FLOOR_OF[parts[1]]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(n for n in graph[root] if n in graph)))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = counter
                counter += 1
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(n for n in graph[w] if n in graph))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


GRAPH = imports()


def _edges():
    return [(a, b) for a, bs in GRAPH.items() for b in sorted(bs) if b != "argparse"]


def test_every_module_has_a_floor():
    missing = sorted({m.split(".")[1] for m in GRAPH if "." in m} - set(FLOOR_OF))
    assert not missing, f"modules on no floor (add them to FLOORS in this test and to docs/layout.md): {missing}"


def test_no_import_runs_back_up():
    up = [f"{a} (floor {FLOORS[floor(a)][0]}) imports {b} (floor {FLOORS[floor(b)][0]})"
          for a, b in _edges() if floor(a) is not None and floor(b) is not None and floor(b) > floor(a)]
    assert not up, "imports that run back up a floor:\n" + "\n".join(up)


def test_no_import_cycle():
    assert not cycles(GRAPH), f"import cycles: {cycles(GRAPH)}"


def test_only_the_command_line_parses_arguments():
    def on_roof(m: str) -> bool:
        return m.startswith(f"{PKG}.cli") or m == f"{PKG}.__main__"

    bad = [a for a, bs in GRAPH.items() if not on_roof(a) and "argparse" in bs]
    assert not bad, f"argparse outside cli/: {bad}"
    bad = [f"{a} -> {b}" for a, b in _edges() if b.startswith(f"{PKG}.cli") and not on_roof(a)]
    assert not bad, f"the command line imported from below it: {bad}"


@pytest.mark.parametrize("wing, banned", [
    ("trees", ("dynamics", "scene", "render", "export", "analysis", "notebook", "cli")),
    ("contacts", ("dynamics",)),
    ("dynamics", ("render", "export", "analysis")),
    ("wind", ("render", "export", "analysis")),
    ("leaves", ("render", "export", "analysis")),
])
def test_walls(wing, banned):
    bad = [f"{a} -> {b}" for a, b in _edges()
           if a.split(".")[1:2] == [wing] and b.split(".")[1:2] and b.split(".")[1] in banned]
    assert not bad, f"{wing}/ must not import {', '.join(banned)}: {bad}"


def test_the_package_root_is_small():
    root = sorted(p.stem for p in (SRC / PKG).glob("*.py") if p.stem not in ("__init__", "__main__"))
    assert len(root) <= 14, f"{len(root)} modules at the package root: {root}"


def test_the_check_sees_a_cycle_and_an_upward_import(tmp_path):
    """The checks above can fail: on a made-up package with a function-level
    import that closes a cycle and runs up a floor, they do."""
    pkg = tmp_path / PKG
    (pkg / "trees").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "model.py").write_text("from treesway.trees import gen\n")
    (pkg / "trees" / "__init__.py").write_text("")
    (pkg / "trees" / "gen.py").write_text("def f():\n    from treesway import model\n    import argparse\n")
    g = imports(tmp_path)
    assert cycles(g) == [["treesway.model", "treesway.trees.gen"]]
    assert "treesway.trees.gen" in g["treesway.model"] and floor("treesway.model") < floor("treesway.trees.gen")
    assert "argparse" in g["treesway.trees.gen"]
