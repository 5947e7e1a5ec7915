import argparse
from pathlib import Path
from typing import Any

import pytest

from hexotica import cli
from hexotica.cli.options import OutputError, check_output, write_output


def _boom(*_: Any, **__: Any) -> Any:
    pytest.fail("measured before checking the output path")


#: command line -> the function that starts the measuring (must not be reached)
RUNS: list[tuple[list[str], str, str]] = [
    (["bench", "codec", "--frames", "8", "--repeat", "1"], "hexotica.bench.codec", "measure"),
    (["bench", "jitter", "--virtual-seconds", "0"], "hexotica.bench.jitter", "_strategies"),
    (["bench", "bus"], "hexotica.bench.bus", "transaction_rate"),
    (["bench", "master"], "hexotica.bench.master", "_run_on"),
    (["bench", "kinematics"], "hexotica.bench.kinematics", "measure"),
    (["walk", "--seconds", "1"], "hexotica.cli.walk", "_walk"),
    (["master", "--port", "/dev/null"], "hexotica.cli.master", "_main"),
]


@pytest.mark.parametrize(("argv", "module", "func"), RUNS)
@pytest.mark.parametrize("where", ["dir", "parent-is-a-file"])
def test_an_unwritable_output_exits_2_before_measuring(
    argv: list[str],
    module: str,
    func: str,
    where: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import importlib

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(importlib.import_module(module), func, _boom)
    (tmp_path / "file").write_text("")
    target = tmp_path if where == "dir" else tmp_path / "file" / "x.json"
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--json", str(target)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    said = "is a directory" if where == "dir" else "cannot create directory"
    assert f"--json {target}: " in err
    assert said in err
    assert err.count("\n") == 1  # one line, no traceback


@pytest.mark.parametrize(
    "argv",
    [["bench", "jitter", "--virtual-seconds", "0", "--plot"], ["walk", "--seconds", "1", "--plot"]],
)
def test_an_unwritable_plot_exits_2_before_measuring(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from hexotica.bench import jitter
    from hexotica.cli import walk

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(jitter, "_strategies", _boom)
    monkeypatch.setattr(walk, "_walk", _boom)
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, str(tmp_path)])
    assert exc.value.code == 2
    assert "--plot" in capsys.readouterr().err


def test_an_oserror_at_write_time_is_one_line_exit_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from hexotica.bench import codec

    monkeypatch.chdir(tmp_path)

    def full(*_: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full)
    out = tmp_path / "codec.json"
    assert cli.main(["bench", "codec", "--frames", "8", "--repeat", "1", "--json", str(out)]) == 1
    assert capsys.readouterr().err == f"hexotica: cannot write {out}: No space left on device\n"
    assert codec  # imported by the run


def test_write_output_and_check_output() -> None:
    check_output(None, "--json")
    with pytest.raises(OutputError, match=r"cannot write /proc/nope/x\.json"):
        write_output(Path("/proc/nope/x.json"), "{}")
    with pytest.raises(cli.UsageError, match="cannot create directory /proc/nope"):
        check_output(Path("/proc/nope/x.json"), "--json")


def test_check_output_creates_missing_parents_as_the_write_would(tmp_path: Path) -> None:
    check_output(tmp_path / "a" / "b" / "x.json", "--json")
    assert (tmp_path / "a" / "b").is_dir()


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["bench", "codec", "--frames", "8", "--repeat", "1"], "codec"),
        (["bench", "kinematics", "--seconds", "0.01"], "kinematics"),
    ],
)
def test_a_bench_writes_its_json_by_default_and_says_where(
    argv: list[str], name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 0
    assert f"wrote bench-{name}.json" in capsys.readouterr().out
    assert json.loads((tmp_path / f"bench-{name}.json").read_text())


def test_bench_defaults_name_a_file_in_the_current_directory() -> None:
    from hexotica.bench import bus, codec, jitter, kinematics, master

    for mod, name in [(bus, "bus"), (codec, "codec"), (jitter, "jitter"),
                      (kinematics, "kinematics"), (master, "master")]:
        parser = argparse.ArgumentParser()
        mod.configure(parser)
        assert parser.parse_args([]).json == Path(f"bench-{name}.json")


@pytest.mark.parametrize(
    "argv",
    [["bench", "jitter", "--virtual-seconds", "0", "--plot"], ["walk", "--seconds", "1", "--plot"]],
)
@pytest.mark.parametrize("name", ["x.txt", "walk", "x.pgf"])
def test_a_plot_in_a_format_matplotlib_cannot_write_exits_2_before_measuring(
    argv: list[str], name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from hexotica.bench import jitter
    from hexotica.cli import walk

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(jitter, "_strategies", _boom)
    monkeypatch.setattr(walk, "_walk", _boom)
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, name])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"--plot {name}: cannot draw" in err
    assert ".png" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize("name", ["w.png", "w.SVG", "w.pdf"])
def test_check_plot_accepts_what_matplotlib_writes(name: str, tmp_path: Path) -> None:
    from hexotica.cli.options import check_plot

    check_plot(tmp_path / name)


@pytest.mark.parametrize(
    ("argv", "module", "func"),
    [
        (["bench", "kinematics", "--seconds"], "hexotica.bench.kinematics", "measure"),
        (["bench", "master", "--seconds"], "hexotica.bench.master", "_run_on"),
        (["bench", "bus", "--transactions"], "hexotica.bench.bus", "transaction_rate"),
        (["bench", "bus", "--round-trips"], "hexotica.bench.bus", "transaction_rate"),
    ],
)
@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1"])
def test_a_bench_length_that_is_not_a_finite_positive_number_exits_2(
    argv: list[str], module: str, func: str, value: str, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import importlib

    monkeypatch.setattr(importlib.import_module(module), func, _boom)
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"{argv[-1]}: expected a" in err


#: a command line with a too-long output name -> the function that starts the work
LONG_NAMES: list[tuple[list[str], str, str, str]] = [
    (["urdf", "--output"], ".urdf", "hexotica.record.urdf", "urdf"),
    (["walk", "--seconds", "1", "--json"], ".json", "hexotica.cli.walk", "_walk"),
    (["walk", "--seconds", "1", "--record"], ".mcap", "hexotica.cli.walk", "_walk"),
    (["walk", "--seconds", "1", "--plot"], ".png", "hexotica.cli.walk", "_walk"),
    (["soak", "--seeds", "1", "--json"], ".json", "hexotica.node.soak", "run_jobs"),
]


@pytest.mark.parametrize(("argv", "suffix", "module", "func"), LONG_NAMES)
def test_a_file_name_too_long_exits_2_in_one_line_before_the_work(
    argv: list[str], suffix: str, module: str, func: str, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    import importlib

    monkeypatch.setattr(importlib.import_module(module), func, _boom)
    target = tmp_path / ("a" * 300 + suffix)
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, str(target)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"{argv[-1]} {target}: File name too long" in err
    assert err.count("\n") == 1  # one line, no traceback
    assert not target.parent.joinpath("a").exists()
