import time

import pytest

from hexotica import cli
from hexotica.cli import fuzz
from hexotica.proto import Decoder, Frame


def test_fuzz_command_runs_a_frame_budget_and_reports(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["fuzz", "--seconds", "60", "--frames", "300", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "hexotica fuzz, seed 3" in out
    assert "dropped: crc" in out
    assert "frames/s" in out
    assert "no exceptions and no violations; replay with --seed 3" in out
    assert "stopped by --frames 300 reached" in out


def test_frames_alone_drops_the_default_time_limit(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    clock = iter(range(0, 10**6, 100))  # every reading of the clock is 100 s later
    monkeypatch.setattr(time, "monotonic", lambda: float(next(clock)))
    assert cli.main(["fuzz", "--frames", "500", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "stopped by --frames 500 reached" in out


def test_the_default_time_limit_ends_a_run_and_says_so(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    clock = iter(range(0, 10**6, 4))  # 4 s per reading: the 10 s default ends after 2 batches
    monkeypatch.setattr(time, "monotonic", lambda: float(next(clock)))
    assert cli.main(["fuzz", "--seed", "6"]) == 0
    assert "stopped by --seconds 10 elapsed" in capsys.readouterr().out


def test_fuzzer_counts_every_case_and_finds_nothing_wrong_with_the_real_decoder() -> None:
    f = fuzz.Fuzzer(seed=11)
    for _ in range(3):
        f.batch(200)
    rep = f.report
    assert sum(rep.cases.values()) == 600
    assert rep.delivered >= rep.cases["intact"]
    assert rep.invalid > 0  # the forged cases reach the message layer
    assert rep.reference_checked > 0
    assert not rep.failed


def test_the_same_seed_replays_the_same_run() -> None:
    a, b = fuzz.Fuzzer(seed=5), fuzz.Fuzzer(seed=5)
    a.batch(100)
    b.batch(100)
    assert (a.report.cases, a.report.dropped, a.report.delivered) == (
        b.report.cases,
        b.report.dropped,
        b.report.delivered,
    )


class _Raising(Decoder):
    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        if b"\x07" in bytes(data):
            raise IndexError("boom")
        return super().feed(data)


class _Losing(Decoder):
    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        frames = super().feed(data)
        return [f for f in frames if hash(f) % 7]


def test_an_exception_in_the_decoder_fails_the_run_with_exit_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(fuzz, "Decoder", _Raising)
    assert cli.main(["fuzz", "--frames", "100", "--seed", "1"]) == 1
    captured = capsys.readouterr()
    assert "IndexError: boom" in captured.out
    assert "replay with --seed 1" in captured.err


def test_a_decoder_that_loses_intact_frames_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fuzz, "Decoder", _Losing)
    f = fuzz.Fuzzer(seed=2)
    f.batch(200)
    assert f.report.lost_intact > 0
    assert f.report.failed


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--seconds", "0"], "--seconds: expected a finite number > 0, got 0"),
        (["--seconds", "nan"], "--seconds: expected a finite number > 0, got nan"),
        (["--seconds", "inf"], "--seconds: expected a finite number > 0, got inf"),
        (["--frames", "-1"], "--frames: expected an integer >= 1, got -1"),
        (["--frames", "0"], "--frames: expected an integer >= 1, got 0"),
        (["--seed", "x"], "--seed: expected an integer, got 'x'"),
    ],
)
def test_bad_arguments_are_usage_errors(
    argv: list[str], said: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(fuzz.Fuzzer, "batch", lambda *_: pytest.fail("fuzzed anyway"))
    with pytest.raises(SystemExit) as exc:
        cli.main(["fuzz", *argv])
    assert exc.value.code == 2
    assert said in capsys.readouterr().err


def test_an_output_equal_to_the_intact_frame_is_taken_as_it_not_as_a_damaged_copy() -> None:
    from hexotica.proto import Quit

    f = fuzz.Fuzzer(seed=0)
    q, other = Frame(0, 136, Quit(), broadcast=True), Frame(1, 2, Quit())
    f._pending = [(other, False), (q, False), (q, True), (other, True)]
    f._account([q, other])
    assert f._pending == []
    assert f.report.accepted_corruptions == 0


def test_ctrl_c_stops_the_run_and_still_prints_the_report(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = fuzz.Fuzzer.batch
    calls = []

    def batch(self: fuzz.Fuzzer, cases: int = 200) -> None:
        calls.append(cases)
        if len(calls) > 1:
            raise KeyboardInterrupt
        real(self, cases)

    monkeypatch.setattr(fuzz.Fuzzer, "batch", batch)
    assert cli.main(["fuzz", "--seconds", "60", "--seed", "4"]) == 130
    out = capsys.readouterr().out
    assert "hexotica fuzz, seed 4" in out
    assert "interrupted; replay with --seed 4" in out
    assert "stopped by Ctrl-C" in out
