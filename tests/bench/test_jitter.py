import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hexotica import cli
from hexotica.bench import _cyclictest, jitter
from hexotica.bench._jitter_report import print_report
from hexotica.bench._jitter_samples import BenchError, Recorder, Slice, pool
from hexotica.bench._jitter_schedule import Slot, rounds_for, schedule

CYCLICTEST_OUTPUT = """\
# /dev/cpu_dma_latency set to 0us
# Histogram
000068 000001
000069 000026
000070 000003
000412 000002
# Total: 000000032
# Min Latencies: 00068
# Avg Latencies: 00170
# Max Latencies: 33547
# Histogram Overflows: 00003
# Histogram Overflow at cycle number:
# Thread 0: 00403 00406 00407
"""


def test_cyclictest_histogram_becomes_samples_with_overflows_at_the_max() -> None:
    samples, max_s = _cyclictest.parse_cyclictest(CYCLICTEST_OUTPUT)
    expected_us = [68] + [69] * 26 + [70] * 3 + [412] * 2 + [33547] * 3
    np.testing.assert_allclose(samples * 1e6, expected_us)
    assert max_s == pytest.approx(0.033547)


def test_cyclictest_without_histogram_is_an_error() -> None:
    with pytest.raises(BenchError, match="no histogram"):
        _cyclictest.parse_cyclictest("# /dev/cpu_dma_latency set to 0us\n")


def test_recorder_drift_is_the_lateness_trend_not_one_late_tick() -> None:
    rec = Recorder(1000)
    for i in range(1000):  # a loop that slips 1 us per tick, with one very late tick
        deadline = i * 1e-3
        rec.add(deadline + i * 1e-6 + (5e-3 if i == 999 else 0.0), deadline)
    result = rec.result("slipping", cpu=0.1, missed=0)
    assert result.drift == pytest.approx(999e-6, rel=0.02)
    row = result.as_dict()
    assert row["max_us"] == pytest.approx(999 + 5000)
    assert set(row) >= {
        "name",
        "p50_us",
        "p99_us",
        "p999_us",
        "max_us",
        "drift_us",
        "missed",
        "cpu_pct",
    }


def _recorded(lateness: np.ndarray, rate: float = 1000.0) -> Recorder:
    rec = Recorder(lateness.size)
    for i, late in enumerate(lateness.tolist()):
        rec.add(i / rate + late, i / rate)
    return rec


def test_one_early_stall_is_not_drift() -> None:
    # a 0.5 s absolute-deadline run: 40 us of noise, and a 35 ms stall at tick 3 that the loop
    # catches up from (lateness falls by one period per tick until it is on time again): most
    # of the first tenth is late, which fooled a first-tenth vs last-tenth comparison
    rng = np.random.default_rng(7)
    lateness = rng.uniform(20e-6, 60e-6, 500)
    lateness[3:38] += 35e-3 - np.arange(35) * 1e-3
    drift = _recorded(lateness).result("stalled", cpu=0.1, missed=0).drift
    assert drift is not None
    assert abs(drift) < 20e-6


def test_a_steady_slip_is_measured_over_the_whole_run_despite_a_stall() -> None:
    rng = np.random.default_rng(8)
    lateness = np.arange(2000) * 0.5e-6 + rng.uniform(0, 50e-6, 2000)  # 0.5 us per tick
    lateness[10:150] += 8e-3  # and a long stall early on, most of the first tenth
    drift = _recorded(lateness).result("slipping", cpu=0.1, missed=0).drift
    assert drift == pytest.approx(1999 * 0.5e-6, rel=0.05)


def test_report_checks_the_targets_against_cyclictest_of_the_same_run() -> None:
    from rich.console import Console

    doc = {
        "rate_hz": 1000.0,
        "seconds": 3.0,
        "scheduler": "SCHED_OTHER",
        "strategies": [
            {
                "name": "hexotica-precise",
                "p50_us": 4.0,
                "p99_us": 120.0,
                "p999_us": 300.0,
                "max_us": 900.0,
                "drift_us": -3.0,
                "missed": 0,
                "cpu_pct": 21.0,
                "note": "",
            },
            {
                "name": "cyclictest",
                "p50_us": 70.0,
                "p99_us": 100.0,
                "p999_us": 400.0,
                "max_us": 800.0,
                "drift_us": None,
                "missed": None,
                "cpu_pct": 1.0,
                "note": "",
            },
        ],
        "virtual_time": [],
    }
    console = Console(record=True, width=140)
    targets = print_report(console, doc)
    assert [t["ok"] for t in targets.values()] == [True, False, True, True]
    assert "MISSED" in console.export_text()


@pytest.mark.parametrize(
    "argv", [["--rate", "0"], ["--seconds", "-1"], ["--rate", "fast"], ["--fifo", "200"]]
)
def test_bad_arguments_exit_2_with_a_message(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "jitter", *argv])
    assert exc.value.code == 2
    assert "--" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--rate", "30000"], "--rate: expected a finite number > 0 and <= 20000, got 30000"),
        (["--rate", "nan"], "--rate: expected a finite number > 0"),
        (["--seconds", "inf"], "--seconds: expected a finite number > 0, got inf"),
        (["--seconds", "1e8"], "at most 2,000,000 are recorded"),
        (["--rate", "0.5", "--seconds", "0.01"], "at least 2 are needed"),
        (["--virtual-seconds", "-0.5"], "--virtual-seconds: expected a finite number >= 0"),
        (["--virtual-seconds", "nan"], "--virtual-seconds: expected a finite number >= 0"),
        (["--fifo", "0"], "--fifo: expected an integer >= 1 and <= 99, got 0"),
        (["--slice", "0"], "--slice: expected a finite number > 0, got 0"),
        (["--slice", "nan"], "--slice: expected a finite number > 0"),
        (["--slice", "inf"], "--slice: expected a finite number > 0, got inf"),
        (["--slice", "-1"], "--slice: expected a finite number > 0"),
        (["--slice", "0.001"], "at least 2 are needed (raise --slice or --rate)"),
    ],
)
def test_every_option_is_checked_before_measuring_and_exits_2(
    argv: list[str], said: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(jitter, "_strategies", lambda: pytest.fail("measured anyway"))
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "jitter", *argv])
    assert exc.value.code == 2
    assert said in capsys.readouterr().err


@pytest.mark.parametrize("text", ["0", "0.00", "0e0", "0.5"])
def test_virtual_seconds_accepts_zero_in_any_spelling(text: str) -> None:
    parser = argparse.ArgumentParser()
    jitter.configure(parser)
    assert parser.parse_args(["--virtual-seconds", text]).virtual_seconds == float(text)


def test_virtual_section_counts_every_simulated_tick_of_each_case() -> None:
    rows = jitter._virtual_throughput(0.2)
    assert [r["ticks"] for r in rows] == [200, 200, 200]
    assert all(r["ticks_per_s"] > 0 for r in rows)


def test_configure_defaults() -> None:
    parser = argparse.ArgumentParser()
    jitter.configure(parser)
    args = parser.parse_args([])
    assert (args.rate, args.seconds, args.plot) == (1000.0, 3.0, None)
    assert args.json == Path("bench-jitter.json")


def test_plot_without_matplotlib_is_refused_before_measuring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setattr(jitter, "_strategies", lambda: pytest.fail("measured anyway"))
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "jitter", "--plot", str(tmp_path / "j.png")])
    assert exc.value.code == 2
    assert "hexotica[plots]" in capsys.readouterr().err


# -- the interleaved schedule and pooling (synthetic slices only) ------------------------------


@pytest.mark.parametrize(
    ("rate", "seconds", "slice_s", "rounds"),
    [
        (1000.0, 3.0, 0.25, 12),
        (1000.0, 3.0, 0.3, 10),
        (1000.0, 1.0, 0.4, 3),
        (1000.0, 0.2, 5.0, 1),
        (10.0, 0.5, 0.1, 2),
    ],
)
def test_schedule_gives_each_strategy_all_its_ticks(
    rate: float, seconds: float, slice_s: float, rounds: int
) -> None:
    slots = schedule(4, rate, seconds, slice_s)
    assert rounds_for(rate, seconds, slice_s) == rounds
    for k in range(4):
        ticks = [s.ticks for s in slots if s.strategy == k]
        assert len(ticks) == rounds
        assert sum(ticks) == round(rate * seconds)  # exactly one continuous run's worth
        assert max(ticks) - min(ticks) <= 1
        assert min(ticks) >= 2


def test_schedule_interleaves_every_strategy_once_per_round_in_shuffled_order() -> None:
    slots = schedule(5, 1000.0, 3.0, 0.25)
    assert [s.round for s in slots] == sorted(s.round for s in slots)  # rounds run in order
    orders = [[s.strategy for s in slots if s.round == r] for r in range(12)]
    assert all(sorted(order) == list(range(5)) for order in orders)
    assert len({tuple(order) for order in orders}) > 1  # shuffled, not one fixed order
    assert schedule(5, 1000.0, 3.0, 0.25) == slots  # seeded: the same every run
    assert schedule(5, 1000.0, 3.0, 0.25, seed=1) != slots


def _slice(lateness: np.ndarray, **kw: Any) -> Slice:
    fields: dict[str, Any] = {
        "slope": 0.0,
        "span": (lateness.size - 1) * 1e-3,
        "missed": 0,
        "cpu_s": 0.1,
        "wall_s": 1.0,
    }
    return Slice(lateness, **(fields | kw))


def test_pooled_percentiles_are_numpys_over_the_concatenated_samples() -> None:
    rng = np.random.default_rng(3)
    parts = [rng.exponential(100e-6, n) for n in (250, 251, 249)]
    parts[1][17] = 0.12  # one slice met a 120 ms stall
    row = pool("x", [_slice(p) for p in parts]).as_dict()
    every = np.concatenate(parts) * 1e6
    for key, q in (("p50_us", 50), ("p99_us", 99), ("p999_us", 99.9)):
        assert row[key] == round(float(np.percentile(every, q)), 2)
    assert row["max_us"] == round(float(every.max()), 2)
    assert row["ticks"] == 750


def test_pool_sums_missed_and_cpu_and_takes_the_median_slope_over_the_run() -> None:
    z = np.zeros(100)
    slices = [
        _slice(z, slope=1e-4, span=0.5, missed=2, cpu_s=0.1, wall_s=0.5),
        _slice(z, slope=3e-4, span=0.5, missed=0, cpu_s=0.2, wall_s=0.5),
        _slice(z, slope=0.5, span=0.5, missed=5, cpu_s=0.3, wall_s=1.0, spin_s=0.2, margin=2e-4),
    ]
    result = pool("x", slices, "n")
    assert result.missed == 7
    assert result.cpu == pytest.approx(0.6 / 2.0)
    assert result.drift == pytest.approx(3e-4 * 1.5)  # the outlier slice's slope is ignored
    assert result.note == "n; margin 200us spin 10%"
    assert pool("c", [_slice(z, slope=None, missed=None)]).as_dict()["drift_us"] is None
    assert pool("c", [_slice(z, missed=None), _slice(z, missed=3)]).missed is None


def test_recorder_slice_fits_the_slope_within_the_slice() -> None:
    rec = _recorded(np.arange(500) * 2e-6)  # 2 us per 1 ms tick: a slope of 2e-3
    part = rec.slice(cpu_s=0.01, wall_s=0.5, missed=0)
    assert part.slope == pytest.approx(2e-3, rel=0.01)
    assert part.span == pytest.approx(0.499)


def test_interleaved_run_follows_the_schedule_and_pools_per_strategy() -> None:
    calls: list[tuple[str, int]] = []

    def fake(name: str, late: float) -> Any:
        def run_slice(rate: float, ticks: int, fifo: int | None) -> Slice:
            calls.append((name, ticks))
            return _slice(np.full(ticks, late))

        return run_slice

    plans = [("a", fake("a", 1e-6), ""), ("b", fake("b", 2e-6), "note b")]
    slots = schedule(2, 1000.0, 1.0, 0.25)
    seen: list[Slot] = []
    results = jitter._run_interleaved(plans, slots, 1000.0, None, seen.append)
    assert seen == slots
    assert calls == [("ab"[s.strategy], s.ticks) for s in slots]
    assert [(r.name, r.lateness.size, r.note) for r in results] == [
        ("a", 1000, ""),
        ("b", 1000, "note b"),
    ]
    assert results[1].as_dict()["p99_us"] == 2.0


def test_json_keeps_its_shape_and_says_how_it_was_scheduled(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def fake(rate: float, ticks: int, fifo: int | None) -> Slice:
        return _slice(np.linspace(1e-6, 9e-6, ticks))

    names = ["absolute-default-loop", "hexotica-precise", "cyclictest"]
    monkeypatch.setattr(jitter, "_strategies", lambda: [(n, fake, "") for n in names])
    out = tmp_path / "j.json"
    argv = ["--seconds", "1", "--slice", "0.4", "--virtual-seconds", "0", "--json", str(out)]
    assert cli.main(["bench", "jitter", *argv]) == 0
    doc = json.loads(out.read_text())
    assert doc["rate_hz"] == 1000.0
    assert doc["seconds"] == 1.0
    assert doc["schedule"]["slices"] == 3
    assert doc["schedule"]["slice_s"] == pytest.approx(1 / 3, abs=1e-6)
    assert [s["name"] for s in doc["strategies"]] == names
    keys = {"name", "p50_us", "p99_us", "p999_us", "max_us", "drift_us", "missed", "cpu_pct"}
    assert all(keys <= set(s) for s in doc["strategies"])
    assert all(s["ticks"] == 1000 for s in doc["strategies"])
    assert "hexotica-precise p99_us <= cyclictest p99_us" in capsys.readouterr().out


def test_cyclictest_runs_per_slice_and_falls_back_without_mlockall_once(tmp_path: Path) -> None:
    log = tmp_path / "args"
    exe = tmp_path / "cyclictest"
    exe.write_text(
        "#!/bin/sh\n"
        f'echo "$@" >> {log}\n'
        'case " $* " in *" -m "*) echo "mlockall: denied" >&2; exit 1;; esac\n'
        f"cat <<'END'\n{CYCLICTEST_OUTPUT}END\n"
    )
    exe.chmod(0o755)
    run_slice = _cyclictest.Cyclictest(str(exe))
    parts = [run_slice(1000.0, 32, None) for _ in range(2)]
    assert all(p.lateness.size == 35 and p.slope is None for p in parts)
    assert parts[0].span == pytest.approx(0.031)
    calls = log.read_text().splitlines()
    assert len(calls) == 3
    assert "-m" in calls[0].split()
    assert all("-l32" in c.split() and "-i1000" in c.split() for c in calls)
