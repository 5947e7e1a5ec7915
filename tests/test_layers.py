"""Imports point downward only: cli and bench wire everything, node is the library that wires the
layers below it into nodes and the robot (and never the command line), control may use proto,
devices and runtime, and proto imports nothing of ours but the error root
(tests/proto/test_layering.py also keeps I/O out of proto)."""

import ast
from pathlib import Path

import pytest

import hexotica

ROOT = Path(hexotica.__file__).parent

#: package -> the packages of ours it may import (itself always allowed)
ALLOWED = {
    "proto": {"errors"},
    "runtime": {"errors"},
    "devices": {"errors", "proto", "runtime"},
    "control": {"errors", "proto", "runtime", "devices"},
    "node": {"errors", "proto", "runtime", "devices", "control"},
    "record": {"errors", "proto", "runtime", "devices", "control", "node"},
    "view": {"errors", "proto", "runtime", "devices", "control", "node"},
    "cli": {"errors", "proto", "runtime", "devices", "control", "node", "record", "view"},
    "bench": {"errors", "proto", "runtime", "devices", "control", "node", "record", "cli", "view"},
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
