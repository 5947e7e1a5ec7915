import argparse
import sys
from pathlib import Path

import numpy as np
import pytest

from hexotica.app import cli
from hexotica.bench import _cyclictest, jitter
from hexotica.bench._jitter_report import print_report
from hexotica.bench._jitter_samples import BenchError, Recorder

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
