import json
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench import faults
from hexotica.node.soak import ExactlyOnce, Job, Outcome


def _o(f: str, seed: int, policy: str, plant: float, failure: str | None = None) -> Outcome:
    give_up, margin = faults.POLICIES[policy]
    job = Job(f, seed, seconds=20.0, give_up=give_up, margin=margin)
    return Outcome(job, plant, plant, failure, 1, 10, 3, 3, 0, 0.01, margin, give_up,
                   ExactlyOnce(), 0.1)


def test_rows_are_shares_of_the_same_seed_and_policy_and_check_the_targets() -> None:
    outs = []
    for p in faults.POLICIES:
        outs += [_o("", 0, p, 1.0), _o("", 1, p, 0.8)]
    outs += [_o("ber=1e-3", 0, "before", 0.2, "gone"), _o("ber=1e-3", 1, "before", 0.4, "gone")]
    outs += [_o("ber=1e-3", 0, "margin", 0.5), _o("ber=1e-3", 1, "margin", 0.4)]
    outs += [_o("ber=1e-3", 0, "after", 0.95), _o("ber=1e-3", 1, "after", 0.76)]
    none, ber = faults.rows_of(outs, ["ber=1e-3"], 2)
    assert none["after"]["share"] == [1.0, 1.0]
    assert ber["before"]["share"] == [0.2, 0.5]
    assert ber["before"]["aborted"] == 2
    assert ber["after"]["share"] == [0.95, 0.95]
    assert (ber["target"], ber["meets_target"]) == (0.9, True)
    outs[-1] = _o("ber=1e-3", 1, "after", 0.76, "slave 1 did not answer")
    assert faults.rows_of(outs, ["ber=1e-3"], 2)[1]["meets_target"] is False


def test_bench_faults_runs_end_to_end_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "faults.json"
    argv = ["bench", "faults", "--seconds", "5", "--seeds", "1", "--settings", "garbage=500",
            "--workers", "0", "--json", str(out)]
    assert cli.main(argv) == 0
    assert "garbage=500" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    none, garbage = doc["rows"]
    assert none["faults"] == "none"
    assert set(garbage) >= {"before", "margin", "after", "target", "meets_target"}
    # on this seed the old rule gives a slave up; the silence window walks on
    assert garbage["before"]["aborted"] == 1
    assert garbage["after"]["aborted"] == 0
    assert garbage["meets_target"] is True
    assert doc["exactly_once_defects"] == 0
