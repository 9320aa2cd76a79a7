"""The package's modules import one another one way: no circle (docs/architecture.md).

The import graph is read from the source (every ``import`` and ``from ... import``,
module-level or inside a function, ``TYPE_CHECKING`` included), and its strongly connected
components are found (Tarjan). ``from . import x`` of a submodule ``x`` is an edge to ``x``
only (the package's ``__init__`` runs first in any case).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: Circles allowed: none. (``Trajectory.plot()`` imports :mod:`dipolarnav.plotting` when
#: called; the figures read a run by its attributes and do not import the result's module,
#: and what they share sits one layer down, in :mod:`dipolarnav.figures._scene`.)
ALLOWED: set[frozenset[str]] = set()


def modules() -> dict[str, Path]:
    out = {}
    for path in (SRC / "dipolarnav").rglob("*.py"):
        rel = path.relative_to(SRC).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                base = package[:len(package) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else [])) \
                    if node.level else (node.module or "")
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
                graph[name].update(subs)
                if target in mods and len(subs) < len(node.names):
                    graph[name].add(target)
            elif isinstance(node, ast.Import):
                graph[name].update(a.name for a in node.names if a.name in mods)
        graph[name] -= {name, "dipolarnav"}
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[frozenset[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(frozenset(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_circle():
    found = circles(import_graph())
    assert set(found) <= ALLOWED, [sorted(c) for c in found if c not in ALLOWED]


def _of_fleets(module: str) -> bool:
    return module.startswith("dipolarnav.fleet") or module.rsplit(".", 1)[-1].startswith("_fleet")


def test_the_single_vehicle_formats_know_nothing_of_fleets():
    """The run folders and sweep summaries of one vehicle import nothing of fleets
    (:mod:`dipolarnav.fleet`, the ``_fleet*`` modules): what tells the two apart
    (``load_run``, ``summarize``, ``simulate``) sits above both. (The result is one type for
    both: ``results._trajectory`` draws a fleet's run with the fleet's figures; the scenario
    file's one reader, ``scenarios._file``, reads every way of giving the vehicles, a
    generator's too: neither is among them.)"""
    graph = import_graph()
    for name in ("dipolarnav.results._run_folder",
                 "dipolarnav.experiments._sweep_folder", "dipolarnav.experiments._sweep_summary",
                 "dipolarnav.engines._simulate"):
        assert not {m for m in graph[name] if _of_fleets(m)}, name


#: The folders (and top-level modules), from the bottom up: a module imports only modules of
#: its own rank or below (docs/architecture.md, "The layers").
LAYERS = (
    {"_errors", "_progress", "_jit", "_public"},
    {"model"},
    {"laws"},
    {"scenarios"},
    {"figures"},
    {"results"},
    {"engines"},
    {"_files"},
    {"experiments"},
    {"fleet", "kinematics", "worlds", "plotting", "viewer", "cli", "__main__", ""},
)


def rank(module: str) -> int:
    """The layer of a module (``dipolarnav.<folder or module>...``; ``""`` the package)."""
    parts = module.split(".")
    part = parts[1] if len(parts) > 1 else ""
    return next((i for i, layer in enumerate(LAYERS) if part in layer), -1)


def test_every_module_sits_in_a_layer():
    assert [m for m in modules() if rank(m) < 0] == []


def test_the_layers_import_one_way_down():
    """No module imports a module of a higher layer: the folders' order is the data's, from
    the model up to the command line."""
    graph = import_graph()
    up = sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets
                if rank(b) > rank(a))
    assert up == []


def test_the_graph_finds_a_planted_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert circles(graph) == [frozenset({"a", "b", "c"})]
