"""Imports point downward only: cli and bench wire everything, node is the library that wires the
layers below it into nodes and the robot (and never the command line), control may use proto,
devices and runtime, devices and runtime are siblings over proto (a device gets its clock
injected; the leaf hexotica.virtual_clock, like hexotica.errors, any layer but proto may name),
and proto imports nothing of ours but the error root
(tests/proto/test_layering.py also keeps I/O out of proto). No two modules import each other,
directly or round a circle, whether at the top, inside a function or for type checking only."""

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

import hexotica

ROOT = Path(hexotica.__file__).parent

#: package -> the packages of ours it may import (itself always allowed)
ALLOWED = {
    "proto": {"errors"},
    "runtime": {"errors", "virtual_clock"},
    "devices": {"errors", "proto", "virtual_clock"},
    "control": {"errors", "proto", "runtime", "devices", "virtual_clock"},
    "node": {"errors", "proto", "runtime", "devices", "control", "virtual_clock"},
    "record": {"errors", "proto", "runtime", "devices", "control", "node", "virtual_clock"},
    "view": {"errors", "proto", "runtime", "devices", "control", "node", "virtual_clock"},
    "cli": {"errors", "proto", "runtime", "devices", "control", "node", "record", "view",
            "virtual_clock"},
    "bench": {"errors", "proto", "runtime", "devices", "control", "node", "record", "cli", "view",
              "virtual_clock"},
}


def _ours_imported(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "hexotica" and len(parts) > 1:
                found.add(parts[1])
    return found


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_only_the_layers_below_it(package: str) -> None:
    bad = {
        str(path.relative_to(ROOT)): sorted(used - ALLOWED[package] - {package})
        for path in sorted((ROOT / package).rglob("*.py"))
        if (used := _ours_imported(path)) - ALLOWED[package] - {package}
    }
    assert bad == {}


def test_every_package_is_listed() -> None:
    packages = {p.name for p in ROOT.iterdir() if (p / "__init__.py").exists()}
    assert packages == set(ALLOWED)


#: circles known and being cut, each with where: an entry must still be a circle (so it goes
#: when the cut lands), and no other circle may appear
KNOWN_CIRCLES: dict[frozenset[str], str] = {}


def _modules() -> dict[str, Path]:
    mods = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = path
    return mods


def _imported_modules(path: Path, mods: dict[str, Path]) -> Iterator[str]:
    """The modules of ours ``path`` imports anywhere in it (``from pkg import sub`` names the
    submodule when there is one, else the package)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name in mods)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in mods:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                yield sub if sub in mods else node.module


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: set(_imported_modules(p, mods)) - {m} for m, p in mods.items()}


def import_circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Every set of modules that import each other round a circle (Tarjan's strongly
    connected components of more than one module)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = {stack.pop()}
            while v not in component:
                component.add(stack.pop())
            if len(component) > 1:
                circles.append(frozenset(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_no_module_imports_another_that_imports_it_back() -> None:
    circles = import_circles(import_graph())
    assert [sorted(c) for c in circles if c not in KNOWN_CIRCLES] == []
    assert [KNOWN_CIRCLES[c] for c in KNOWN_CIRCLES if c not in circles] == [], \
        "a known circle has been cut: remove it from KNOWN_CIRCLES"


def test_the_circle_check_finds_circles_of_any_length() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"},
             "g": {"a"}}
    assert sorted(sorted(c) for c in import_circles(graph)) == [["a", "b", "c"], ["e", "f"]]


def test_the_graph_sees_type_checking_and_function_level_imports(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text(
        "from typing import TYPE_CHECKING\n"
        "from hexotica.devices import seeds, BusFaults\n"
        "if TYPE_CHECKING:\n"
        "    from hexotica.devices.sim_joint import SimJoint\n"
        "def f() -> None:\n"
        "    import hexotica.proto.wire\n"
    )
    assert set(_imported_modules(source, _modules())) == {
        "hexotica.devices.seeds", "hexotica.devices", "hexotica.devices.sim_joint",
        "hexotica.proto.wire"}
    graph = import_graph()
    # the circle issue 15 cut: adc names the joint for its fast path's type, and the joint
    # imports the counts' leaf, not adc
    assert "hexotica.devices.sim_joint" in graph["hexotica.devices.adc"]
    assert "hexotica.devices.adc" not in graph["hexotica.devices.sim_joint"]
