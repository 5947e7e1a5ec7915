import io
import math
import random
from pathlib import Path

import numpy as np
import pytest

from hexotica.cli import main
from hexotica.control import description
from hexotica.control.body import to_body
from hexotica.control.description import LegId, Module, Side
from hexotica.control.kinematics import forward
from hexotica.record.names import joint_name, leg_prefix
from hexotica.record.urdf import urdf

yourdfpy = pytest.importorskip("yourdfpy")

LEGS = [LegId(m, s) for m in Module for s in Side]


def _load(text: str) -> "yourdfpy.URDF":
    return yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)


def _random_q(desc: description.RobotDescription, rng: random.Random) -> list[float]:
    return [rng.uniform(lo, hi) for lo, hi in zip(desc.leg.joint_min, desc.leg.joint_max,
                                                   strict=True)]


@pytest.mark.parametrize("source", [None, "coxa"])
def test_urdf_foot_matches_the_kinematics_and_body_frame_for_every_leg(
    source: str | None, tmp_path: Path
) -> None:
    desc = description.load()
    if source == "coxa":  # a coxa offset must land on the femur axis, on both sides
        text = (Path(description.__file__).parent.parent / "data" / "robot.toml").read_text()
        path = tmp_path / "robot.toml"
        path.write_text(text.replace("coxa = 0.0 ", "coxa = 0.02 "))
        desc = description.load(path)
        assert desc.leg.geometry.coxa == 0.02
    robot = _load(urdf(desc))
    rng = random.Random(7)
    for _ in range(20):
        qs = {ident: _random_q(desc, rng) for ident in LEGS}
        robot.update_cfg({joint_name(i, j): q[j] for i, q in qs.items() for j in range(3)})
        for ident, q in qs.items():
            expected = to_body(desc, ident, forward(desc.leg.geometry, q))
            got = robot.get_transform(f"{leg_prefix(ident)}_foot", "base_link")[:3, 3]
            np.testing.assert_allclose(got, expected, atol=1e-12, err_msg=str(ident))


def test_a_positive_coxa_angle_swings_every_foot_forward() -> None:
    desc = description.load()
    robot = _load(urdf(desc))
    feet = {}
    for q0 in (0.0, 0.3):
        robot.update_cfg({joint_name(i, j): (q0, 0.2, -1.0)[j] for i in LEGS for j in range(3)})
        feet[q0] = {i: robot.get_transform(f"{leg_prefix(i)}_foot", "base_link")[:3, 3]
                    for i in LEGS}
    for ident in LEGS:
        assert feet[0.3][ident][0] > feet[0.0][ident][0] + 0.01, ident


def test_urdf_joints_carry_the_description_limits() -> None:
    desc = description.load()
    robot = _load(urdf(desc))
    names = [joint_name(i, j) for i in LEGS for j in range(3)]
    assert sorted(robot.actuated_joint_names) == sorted(names)
    for ident in LEGS:
        for j in range(3):
            limit = robot.joint_map[joint_name(ident, j)].limit
            assert limit.lower == desc.leg.joint_min[j]
            assert limit.upper == desc.leg.joint_max[j]
            assert limit.velocity == desc.leg.max_joint_speed
    body = robot.link_map["base_link"].visuals[0].geometry.box.size
    np.testing.assert_allclose(body[:2], [desc.body_length, desc.body_width])
    assert math.isfinite(float(body[2]))


def test_hexotica_urdf_writes_the_file_and_stdout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "robot.urdf"
    assert main(["urdf", "--output", str(out)]) == 0
    assert main(["urdf"]) == 0
    printed = capsys.readouterr().out
    assert printed == out.read_text()
    assert len(_load(printed).actuated_joint_names) == 18


def test_hexotica_urdf_refuses_a_directory_and_a_bad_description(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["urdf", "--output", str(tmp_path)])
    assert exc.value.code == 2
    assert "--output" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[body]\nlength = -1\n")
    assert main(["urdf", "--robot", str(bad)]) == 1
    assert "bad.toml" in capsys.readouterr().err
