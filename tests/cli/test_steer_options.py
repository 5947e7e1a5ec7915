"""The command lines refuse a turn outside drive()'s envelope before they start (exit 2, one
line naming the limit), as Robot.drive would refuse it."""

from __future__ import annotations

import pytest

from hexotica.cli import main


@pytest.mark.parametrize(("argv", "said"), [
    (["walk", "--turn", "0.3", "--seconds", "1"], "Robot.limits.pivot_clearance"),
    (["walk", "--gait", "wave", "--turn", "0.05", "--seconds", "1"], "Robot.limits.foot_speed"),
    (["master", "--port", "loop://", "--turn", "0.3"], "Robot.limits.pivot_clearance"),
])
def test_a_turn_outside_the_envelope_is_a_usage_error(argv: list[str], said: str,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--speed/--turn" in err[0]
    assert said in err[0]
