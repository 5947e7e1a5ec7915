import pytest

from hexotica import cli


def test_version_prints_and_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert "hexotica" in capsys.readouterr().out


def test_unknown_command_is_usage_error_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("module", [m for m, _ in [*cli.COMMANDS.values(), *cli.BENCHES.values()]])
def test_every_registered_module_exposes_the_command_protocol(module: str) -> None:
    mod = cli._load(module)
    assert callable(mod.configure)
    assert callable(mod.run)
    # the help line is written once, in cli.COMMANDS / cli.BENCHES: no copy to drift
    assert not hasattr(mod, "HELP")


@pytest.mark.parametrize(("argv", "table"), [
    *(([name], cli.COMMANDS) for name in cli.COMMANDS),
    *((["bench", name], cli.BENCHES) for name in cli.BENCHES),
])
def test_each_command_s_help_opens_with_its_one_line(
    argv: list[str], table: dict[str, tuple[str, str]], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--help"])
    assert exc.value.code == 0
    help_line = table[argv[-1]][1]
    assert " ".join(help_line.split()) in " ".join(capsys.readouterr().out.split())
