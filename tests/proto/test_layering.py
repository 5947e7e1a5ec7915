import ast
from pathlib import Path

import pytest

import hexotica.proto

MODULES = sorted(Path(hexotica.proto.__file__).parent.glob("*.py"))
SANS_IO_FORBIDDEN = {
    "asyncio",
    "logging",
    "time",
    "socket",
    "serial",
    "serial_asyncio",
    "threading",
}


def _imports(path: Path) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


@pytest.mark.parametrize("path", MODULES, ids=[p.name for p in MODULES])
def test_proto_imports_nothing_of_ours_but_errors_and_no_io(path: Path) -> None:
    for name in _imports(path):
        top = name.split(".")[0]
        if top == "hexotica":
            assert name == "hexotica.errors" or name.startswith("hexotica.proto"), name
        assert top not in SANS_IO_FORBIDDEN, name
