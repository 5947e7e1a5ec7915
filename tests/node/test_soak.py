import json
import math
from pathlib import Path
from typing import Any

import pytest

from hexotica.cli import main
from hexotica.node.slave import SlaveNode
from hexotica.node.soak import (
    ExactlyOnce,
    Job,
    Key,
    Outcome,
    campaign,
    exactly_once,
    percentile,
    run_job,
    run_jobs,
    summarise,
)
from hexotica.proto import Frame, Message, MoveLeg, ReqStatus

MOVE, STATUS = MoveLeg(0, 1, 100), ReqStatus(0)


def test_the_check_passes_matching_counts_also_when_a_seq_wraps() -> None:
    sent: dict[Key, int] = {(1, 5, MOVE): 2, (1, 6, STATUS): 1}
    check = exactly_once(sent, dict(sent), {1: {(5, MOVE): 2, (6, STATUS): 1}})
    assert check.defects == 0
    assert (check.sent, check.acknowledged, check.executed) == (3, 3, 3)


def test_the_check_flags_a_command_executed_twice() -> None:
    sent: dict[Key, int] = {(1, 5, MOVE): 1}
    check = exactly_once(sent, sent, {1: {(5, MOVE): 2}})
    assert check.double == 1
    assert check.defects == 1
    assert check.examples == ("slave 1 executed MoveLeg(leg=0, via=1, speed=100) seq 5 2 times, "
                              "sent 1",)


def test_the_check_flags_a_command_acknowledged_and_not_executed() -> None:
    sent: dict[Key, int] = {(2, 9, MOVE): 1, (2, 10, STATUS): 1}
    check = exactly_once(sent, sent, {2: {(10, STATUS): 1}})
    assert check.acknowledged_not_executed == 1
    assert check.double == 0
    assert "acknowledged MoveLeg" in check.examples[0]


def test_a_given_up_command_may_have_been_executed_without_a_defect() -> None:
    sent: dict[Key, int] = {(3, 1, MOVE): 1}
    check = exactly_once(sent, {}, {3: {(1, MOVE): 1}})
    assert check.defects == 0
    assert check.executed_not_acknowledged == 1
    # and one never executed is no defect either
    assert exactly_once(sent, {}, {3: {}}).defects == 0


def test_a_real_walk_under_noise_keeps_exactly_once() -> None:
    o = run_job(Job(faults="drop=3e-2", seed=1, seconds=2.0))
    assert o.retries > 10
    assert o.check.sent > 100
    assert o.check.defects == 0
    assert o.check.acknowledged == o.check.executed


@pytest.mark.pure_only
def test_the_check_finds_the_double_executions_of_a_slave_without_its_seq_cache(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    reply_to = SlaveNode._reply_to  # both reading paths (stream and callbacks) go through it

    def forgetful(self: SlaveNode, frame: Frame) -> Message | None:
        self._cache = None  # every retry is executed again
        return reply_to(self, frame)

    monkeypatch.setattr(SlaveNode, "_reply_to", forgetful)
    o = run_job(Job(faults="drop=3e-2", seed=1, seconds=2.0))
    assert o.check.double > 0
    assert o.check.defects == o.check.double


def _outcome(faults: str, seed: int, plant: float, failure: str | None = None,
             retries: int = 0) -> Outcome:
    return Outcome(Job(faults, seed), plant, plant, failure, 1, 10, retries, retries, 0, 0.01,
                   0.002, 0.5, ExactlyOnce(), 0.1)


def test_distances_are_relative_to_the_same_seeds_baseline() -> None:
    outs = [_outcome("", 0, 1.0), _outcome("", 1, 0.5),
            _outcome("ber=1e-3", 0, 0.9, retries=4), _outcome("ber=1e-3", 1, 0.25, "gone", 8)]
    none, ber = summarise(outs)
    assert (none.faults, none.walks, none.median_relative) == ("none", 2, 1.0)
    assert ber.relative == [0.9, 0.5]
    assert ber.median_relative == pytest.approx(0.7)
    assert ber.p5_relative == pytest.approx(0.5 + 0.05 * 0.4)
    assert (ber.aborted, ber.retries_total, ber.retries_median) == (1, 12, 6)
    assert ber.failures == ["seed 1: gone"]
    # without its baseline a walk has no relative distance
    (lone,) = summarise([_outcome("drop=1e-2", 3, 0.4)])
    assert math.isnan(lone.median_relative)


def test_percentile_interpolates_between_ranks() -> None:
    assert percentile([3.0, 1.0, 2.0], 50) == 2.0
    assert percentile([0.0, 10.0], 5) == pytest.approx(0.5)
    assert math.isnan(percentile([], 50))


def test_a_campaign_puts_each_seeds_baseline_first() -> None:
    jobs = campaign(["ber=1e-3", "ber=1e-3", "drop=1e-2"], range(2), seconds=1.0)
    assert [(j.faults, j.seed) for j in jobs] == [
        ("", 0), ("ber=1e-3", 0), ("drop=1e-2", 0), ("", 1), ("ber=1e-3", 1), ("drop=1e-2", 1)]
    assert {j.seconds for j in jobs} == {1.0}
    assert jobs[1].policy == jobs[0]


def test_soak_runs_a_small_campaign_in_worker_processes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "soak.json"
    argv = ["soak", "--seeds", "2", "--seconds", "2.5", "--faults", "drop=1e-2", "--workers", "2",
            "--json", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "drop=1e-2" in text
    doc = json.loads(out.read_text())
    assert [s["faults"] for s in doc["settings"]] == ["none", "drop=1e-2"]
    assert [s["walks"] for s in doc["settings"]] == [2, 2]
    assert all(s["check"]["defects"] == 0 for s in doc["settings"])
    assert doc["settings"][0]["median_relative"] == 1.0
    assert len(doc["walks"]) == 4
    # the same seeds replay exactly in this process
    seed1 = run_job(Job("drop=1e-2", 1, seconds=2.5))
    walk = next(w for w in doc["walks"] if (w["faults"], w["seed"]) == ("drop=1e-2", 1))
    assert walk["plant_distance_m"] == seed1.plant_distance_m


def test_soak_runs_the_same_campaign_on_a_dask_cluster() -> None:
    distributed = pytest.importorskip("distributed")
    jobs = campaign(["drop=1e-2"], range(2), seconds=1.0)
    seen: list[Outcome] = []
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster:
        outs = run_jobs(jobs, dask=cluster.scheduler_address, progress=seen.append)
    assert len(seen) == 4
    assert [o.job for o in outs] == jobs
    local = run_jobs(jobs)
    assert [o.plant_distance_m for o in outs] == [o.plant_distance_m for o in local]
    assert all(o.check.defects == 0 for o in outs)


@pytest.mark.parametrize(
    ("argv", "complaint"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--faults", "ber=2"], "--faults 'ber=2': fault ber must be a probability"),
        (["--faults", "nope=1"], "--faults 'nope=1': bad fault"),
        (["--seconds", "nan"], "--seconds"),
        (["--workers", "-1"], "--workers"),
        (["--plot", "x.txt"], "--plot x.txt: the name must end in one of"),
    ],
)
def test_bad_options_exit_2(argv: list[str], complaint: str,
                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["soak", *argv])
    assert info.value.code == 2
    assert complaint in capsys.readouterr().err


def test_dask_without_the_extra_exits_2(monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    real = importlib.util.find_spec

    def find_spec(name: str, *args: Any) -> Any:
        return None if name == "distributed" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    with pytest.raises(SystemExit) as info:
        main(["soak", "--dask", "tcp://127.0.0.1:8786"])
    assert info.value.code == 2
    assert "pip install 'hexotica[dask]'" in capsys.readouterr().err

