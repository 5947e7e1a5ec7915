"""One home per concept: the modules that need a limit, a formula or an algorithm import it
from the one place that writes it (STYLE.md), rather than keeping a copy that can drift."""

import math

import pytest

from hexotica import cli, proto
from hexotica.control import body, gait, stability
from hexotica.node import bus_master, soak
from hexotica.runtime import stats
from hexotica.view import frames


def test_the_foot_speed_limit_is_the_move_leg_schema_s_everywhere() -> None:
    assert vars(gait)["MAX_SPEED"] is proto.MAX_SPEED
    assert body.MAX_FOOT_SPEED == proto.MAX_SPEED / 1000.0


@pytest.mark.parametrize("command", ["walk", "master"])
def test_the_command_line_refuses_a_speed_past_the_schema_s_limit(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [command, "--speed", str(proto.MAX_SPEED + 1)]
    if command == "master":
        argv[1:1] = ["--port", "loop://"]
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert f"1..{proto.MAX_SPEED} mm/s" in capsys.readouterr().err


def test_one_percentile_serves_the_tasks_the_master_and_the_soak() -> None:
    assert soak.percentile is stats.percentile
    ms = bus_master.MasterStats()
    values = [0.004, 0.001, 0.003, 0.002, 0.010]
    for v in values:
        ms.record_rtt(v)
    for q in (0, 5, 50, 99, 100):
        assert ms.rtt(q) == stats.percentile(values, q)
    assert math.isnan(bus_master.MasterStats().rtt(50))
    assert math.isnan(stats.percentile([], 50))
    with pytest.raises(ValueError, match=r"0\.\.100"):
        stats.percentile(values, 101)


def test_one_convex_hull_serves_the_stability_margin_and_the_live_view() -> None:
    assert vars(frames)["hull_indices"] is stability.hull_indices
    pts = [(0.0, 0.0), (1.0, 0.0), (0.5, 0.2), (1.0, 1.0), (0.0, 1.0), (0.5, 0.0)]
    assert stability.hull_indices(pts) == [0, 1, 3, 4]
    assert stability.convex_hull(pts) == [pts[i] for i in (0, 1, 3, 4)]
    assert stability.convex_hull([(1.0, 1.0), (1.0, 1.0)]) == [(1.0, 1.0)]
