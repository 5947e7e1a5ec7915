"""``--view HOST:PORT`` is tried before anything starts: an address the view cannot serve on is
exit 2 naming ``--view``, before the robot (or the port to the slaves) is set up."""

from __future__ import annotations

import socket

import pytest

from hexotica import cli


@pytest.fixture
def no_robot(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kw: object) -> None:
        raise AssertionError("the robot was set up before --view was checked")

    monkeypatch.setattr("hexotica.cli.walk._walk", refuse)  # (RobotSim may be compiled)
    monkeypatch.setattr("hexotica.devices.open_serial", refuse)
    monkeypatch.setattr("hexotica.cli.drive.open_robot", refuse)


def _usage(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    return err


COMMANDS = [["walk", "--realtime"], ["master", "--port", "loop://"], ["drive", "--script", "q"]]


@pytest.mark.usefixtures("no_robot")
@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: c[0])
def test_an_ipv4_mapped_view_address_is_refused_before_the_robot_is_set_up(
        command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage([*command, "--view", "[::ffff:127.0.0.1]:0"], capsys)
    assert "--view [::ffff:127.0.0.1]:0: cannot serve there" in err
    assert "give the IPv4 one, 127.0.0.1:0" in err


@pytest.mark.usefixtures("no_robot")
@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: c[0])
def test_a_view_port_in_use_is_refused_before_the_robot_is_set_up(
        command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        err = _usage([*command, "--view", f"127.0.0.1:{port}"], capsys)
    assert f"--view 127.0.0.1:{port}: cannot serve there" in err


def test_a_loopback_address_other_than_127_0_0_1_passes_the_check() -> None:
    import argparse

    from hexotica.cli.viewing import check_view

    try:
        with socket.socket() as probe:
            probe.bind(("127.0.0.2", 0))
    except OSError:
        pytest.skip("127.0.0.2 is not usable here")
    args = argparse.Namespace(view="127.0.0.2:0")
    check_view(args)
    assert args.view == ("127.0.0.2", 0)
