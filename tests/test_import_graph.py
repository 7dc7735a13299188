"""The package's import graph, built from its sources, has no cycle (imports inside functions
included)."""

from __future__ import annotations

import ast
from pathlib import Path

import mosaic

ROOT = Path(mosaic.__file__).parent


def module_name(path: Path) -> str:
    parts = ["mosaic", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The package modules ``path`` imports (``from a import b`` counts ``a.b`` when that is a
    module)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        out |= {n for n in names if n in modules}
    return out


def import_graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in ROOT.rglob("*.py")}
    # a package's __init__ re-exporting its submodules is no cycle; a submodule importing its
    # package back is
    return {m: imports_of(p, set(files)) - {m} for m, p in files.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (c := visit(d)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_the_package_has_no_import_cycle() -> None:
    graph = import_graph()
    assert len(graph) > 50 and "mosaic.registry" in graph
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_cycles() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_registry_and_config_import_nothing_heavy() -> None:
    """Everything may import the registry and the configs: they import no torch, no encoder, no data
    module."""
    graph = import_graph()
    assert graph["mosaic.registry"] == set()
    # mosaic.io: the bounded YAML/JSON reader (standard library and yaml only); no catalog: no
    # dataset's defaults
    assert graph["mosaic.config"] <= {"mosaic.fields", "mosaic.registry", "mosaic.io"}
    assert graph["mosaic.fields"] <= {"mosaic.io"}
    assert graph["mosaic.io"] == set()
