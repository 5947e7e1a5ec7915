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
    assert isinstance(mod.HELP, str)
    assert callable(mod.configure)
    assert callable(mod.run)
