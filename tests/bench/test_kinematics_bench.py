import json
from pathlib import Path

import pytest

from hexotica import cli


def test_bench_kinematics_prints_the_table_and_writes_every_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "kinematics.json"
    assert cli.main(["bench", "kinematics", "--seconds", "0.005", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "numpy / plain-float" in printed
    res = json.loads(out.read_text())
    rows = {(r["work"], r["impl"]) for r in res["rows"]}
    assert {
        ("tick, 1 leg", "numpy"),
        ("tick, 1 leg", "plain-float"),
        ("tick, 6 legs", "numpy"),
        ("tick, 6 legs", "numpy-batched"),
        ("tick, 6 legs", "plain-float"),
        ("leg_handler, 6 legs", "controller+plant"),
        ("leg_handler_pid, 6 legs", "controller+plant"),
    } <= rows
    assert all(r["us_per_call"] > 0 for r in res["rows"])
    assert res["ratio_numpy_over_plain_1leg"] > 0
