from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def _in_tmp_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # every benchmark writes its JSON by default (./bench-<name>.json): keep it out of the tree
    monkeypatch.chdir(tmp_path)
