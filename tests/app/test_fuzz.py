import pytest

from hexotica.app import cli, fuzz
from hexotica.proto import Decoder, Frame


def test_fuzz_command_runs_a_frame_budget_and_reports(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["fuzz", "--seconds", "60", "--frames", "300", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "hexotica fuzz, seed 3" in out
    assert "dropped: crc" in out
    assert "frames/s" in out
    assert "no exceptions and no violations; replay with --seed 3" in out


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


@pytest.mark.parametrize("argv", [["--seconds", "0"], ["--frames", "-1"], ["--seed", "x"]])
def test_bad_arguments_are_usage_errors(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["fuzz", *argv])
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err
