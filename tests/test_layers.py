"""The package's imports point one way: ops over plain arrays, I/O below, the command line on top."""

from __future__ import annotations

import ast

import pytest
from conftest import ROOT

PACKAGE = ROOT / "skellod_cli"


def _module_name(path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path) -> set[str]:
    """Every module `path` imports, at the top or inside a function: package modules by their
    full name (a `from pkg import sub` counts as `pkg.sub`), others by their top-level name."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES
                     else node.module for a in node.names]
        else:
            continue
        out.update(n if n.startswith("skellod_cli") else n.split(".")[0] for n in names)
    return out


GRAPH = {name: _imports(path) for name, path in MODULES.items()}


def _in(name: str, *prefixes: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_graph_sees_top_level_and_function_imports():
    assert "skellod_cli.ops.order" in GRAPH["skellod_cli.character"]
    assert "click" in GRAPH["skellod_cli.cli"]
    assert "skellod_cli.pipeline" in GRAPH["skellod_cli.cli"]  # imported inside a command


@pytest.mark.parametrize("name", [n for n in MODULES if _in(n, "skellod_cli.ops")])
def test_ops_take_arrays_and_know_nothing_of_files_sidecars_or_playback(name):
    # ops modules may use each other, the flat skeleton, the matrix math, component types and
    # the error classes
    allowed = ("skellod_cli.ops", "skellod_cli.skeleton", "skellod_cli.transform",
               "skellod_cli.components", "skellod_cli.errors")
    inside = {m for m in GRAPH[name] if m.startswith("skellod_cli")}
    assert {m for m in inside if not _in(m, *allowed)} == set()
    assert "yaml" not in GRAPH[name]


@pytest.mark.parametrize("name", [n for n in MODULES if _in(n, "skellod_cli.gltf_io")])
def test_gltf_io_depends_only_on_itself_component_types_and_the_errors(name):
    allowed = ("skellod_cli.gltf_io", "skellod_cli.components", "skellod_cli.errors")
    inside = {m for m in GRAPH[name] if m.startswith("skellod_cli")}
    assert {m for m in inside if not _in(m, *allowed)} == set()


@pytest.mark.parametrize("name", ["skellod_cli.transform", "skellod_cli.components"])
def test_math_and_constants_import_only_numpy(name):
    assert GRAPH[name] == {"__future__", "numpy"}


def test_only_the_command_line_imports_click():
    assert sorted(n for n, deps in GRAPH.items() if "click" in deps) == ["skellod_cli.cli"]


def test_no_import_cycle_between_modules():
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    cycles = []

    def visit(name, path):
        state[name] = 1
        for dep in sorted(d for d in GRAPH[name] if d in GRAPH):
            if state.get(dep) == 1:
                cycles.append(path[path.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, path + [dep])
        state[name] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [name])
    assert cycles == []
