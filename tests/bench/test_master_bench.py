import json
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench import master
from hexotica.runtime import run_virtual


def test_the_limit_is_a_status_round_trip_at_115200_baud() -> None:
    period = 1 / master.LIMIT
    assert period == pytest.approx(0.955e-3 + 1e-3 + 1.649e-3, abs=1e-6)


@pytest.mark.parametrize("which", ["bare", "busmaster"])
def test_on_virtual_time_both_masters_reach_the_wire_time_limit_exactly(which: str) -> None:
    r = run_virtual(master._measure(which, 0.2, virtual=True))
    assert r["of_limit"] == pytest.approx(1.0, abs=1e-9)
    assert r["rtt_p99_us"] == pytest.approx(1e6 / master.LIMIT, abs=1e-3)


def test_the_unreachable_row_matches_the_formula() -> None:
    u = run_virtual(master._unreachable())
    assert u["first_ms"] == pytest.approx(u["formula_first_ms"], abs=1e-6)
    assert u["marked_ms"] == pytest.approx(u["formula_marked_ms"], abs=1e-6)


def test_bench_command_runs_end_to_end_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "master.json"
    assert cli.main(["bench", "master", "--seconds", "0.1", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert {(r["master"], r["loop"]) for r in results["rows"]} == {
        (m, loop) for m in ("bare", "busmaster") for loop in ("virtual", "precise", "default")
    }
    assert all(r["transactions"] >= 30 for r in results["rows"])
    assert "of limit" in capsys.readouterr().out
