import math
import random
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hexotica.cli import main
from hexotica.control import description
from hexotica.control.body import to_body
from hexotica.control.description import DEFAULT_PHYSICS, RobotDescriptionError
from hexotica.control.kinematics import forward
from hexotica.control.mjcf import (
    LEG_ORDER,
    STAND_KEY,
    foot_name,
    joint_name,
    mjcf,
    nominal_height,
    stand_height,
    total_mass,
)
from hexotica.record.urdf import urdf

PACKAGED = Path(description.__file__).parent.parent / "data" / "robot.toml"


def _doc() -> dict[str, Any]:
    return tomllib.loads(PACKAGED.read_text())


def _random_q(desc: description.RobotDescription, rng: random.Random) -> list[float]:
    return [rng.uniform(lo, hi) for lo, hi in zip(desc.leg.joint_min, desc.leg.joint_max,
                                                   strict=True)]


def _ours(desc: description.RobotDescription, qs: dict[Any, list[float]]) -> dict[Any, Any]:
    return {i: to_body(desc, i, forward(desc.leg.geometry, q).tolist()) for i, q in qs.items()}


# -- the description's [physics] -----------------------------------------------------------


def test_a_file_without_physics_gets_the_defaults() -> None:
    doc = _doc()
    del doc["physics"]
    assert description.parse(doc).physics == DEFAULT_PHYSICS
    doc["physics"] = {"stall_torque": 3.0}
    desc = description.parse(doc)
    assert desc.physics.stall_torque == 3.0
    assert desc.physics.body_mass == DEFAULT_PHYSICS.body_mass


@pytest.mark.parametrize(("key", "value", "says"), [
    ("body_mass", 0, "physics.body_mass: expected a finite number > 0.0"),
    ("friction", "high", "physics.friction: expected a finite number"),
    ("link_mass", [0.1, 0.1], "physics.link_mass: expected an array of 3"),
    ("body_inertia", [0.001, 0.001, 0.01], "physics.body_inertia: principal moments"),
    ("foot_radius", 0.06, "physics.foot_radius: expected a finite number > 0.0 and <= 0.05"),
    ("spring", 1.0, "physics.spring: unknown key"),
])
def test_a_bad_physics_key_is_named(key: str, value: object, says: str) -> None:
    doc = _doc()
    doc["physics"][key] = value
    with pytest.raises(RobotDescriptionError, match=says.replace(".", r"\.")):
        description.parse(doc)


# -- MuJoCo --------------------------------------------------------------------------------


def test_the_mjcf_feet_match_our_forward_kinematics_in_mujoco() -> None:
    mujoco = pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")
    desc = description.load()
    model = mujoco.MjModel.from_xml_string(mjcf(desc))
    data = mujoco.MjData(model)
    assert (model.nu, model.njnt) == (18, 19)  # 18 hinges and their motors, one free joint
    assert float(sum(model.body_mass)) == pytest.approx(total_mass(desc))
    rng = random.Random(11)
    for _ in range(20):
        qs = {ident: _random_q(desc, rng) for ident in LEG_ORDER}
        data.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]  # the body frame on the world's
        for ident, q in qs.items():
            for j in range(3):
                data.qpos[model.joint(joint_name(ident, j)).qposadr[0]] = q[j]
        mujoco.mj_kinematics(model, data)
        for ident, expected in _ours(desc, qs).items():
            got = data.site(foot_name(ident)).xpos
            np.testing.assert_allclose(got, expected, atol=1e-12, err_msg=str(ident))


def test_the_stand_keyframe_puts_every_foot_on_the_floor() -> None:
    mujoco = pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")
    desc = description.load()
    model = mujoco.MjModel.from_xml_string(mjcf(desc))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(STAND_KEY).id)
    mujoco.mj_forward(model, data)
    for ident in LEG_ORDER:
        # the sphere's centre one radius above the floor
        assert data.site(foot_name(ident)).xpos[2] == pytest.approx(desc.physics.foot_radius)
    assert stand_height(desc) < nominal_height(desc)  # the walk's start-up lifts the body


def test_a_motor_gives_the_stall_torque_at_zero_speed_and_none_at_no_load_speed() -> None:
    mujoco = pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")
    desc = description.load()
    model = mujoco.MjModel.from_xml_string(mjcf(desc))
    data = mujoco.MjData(model)
    act = model.actuator("mid_left_femur").id
    dof = model.joint("mid_left_femur").dofadr[0]
    data.ctrl[act] = 1.0
    for speed, torque in ((0.0, desc.physics.stall_torque), (desc.plant.no_load_speed, 0.0),
                          (0.5 * desc.plant.no_load_speed, 0.5 * desc.physics.stall_torque)):
        data.qvel[:] = 0.0
        data.qvel[dof] = speed
        mujoco.mj_forward(model, data)
        assert data.actuator_force[act] == pytest.approx(torque, abs=1e-9)


# -- pybullet -------------------------------------------------------------------------------


def test_the_urdf_feet_match_our_forward_kinematics_in_pybullet(tmp_path: Path) -> None:
    pybullet = pytest.importorskip("pybullet", reason="pybullet is not installed")
    desc = description.load()
    path = tmp_path / "hexotica.urdf"
    path.write_text(urdf(desc))
    client = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(str(path), physicsClientId=client)  # at the origin, unrotated
        index = {pybullet.getJointInfo(robot, k, physicsClientId=client)[1].decode(): k
                 for k in range(pybullet.getNumJoints(robot, physicsClientId=client))}
        link = {pybullet.getJointInfo(robot, k, physicsClientId=client)[12].decode(): k
                for k in index.values()}
        masses = [pybullet.getDynamicsInfo(robot, k, physicsClientId=client)[0]
                  for k in [-1, *index.values()]]
        assert sum(masses) == pytest.approx(total_mass(desc))
        rng = random.Random(12)
        for _ in range(10):
            qs = {ident: _random_q(desc, rng) for ident in LEG_ORDER}
            for ident, q in qs.items():
                for j in range(3):
                    pybullet.resetJointState(robot, index[joint_name(ident, j)], q[j],
                                             physicsClientId=client)
            for ident, expected in _ours(desc, qs).items():
                state = pybullet.getLinkState(robot, link[foot_name(ident)],
                                              computeForwardKinematics=True,
                                              physicsClientId=client)
                np.testing.assert_allclose(state[4], expected, atol=1e-6, err_msg=str(ident))
    finally:
        pybullet.disconnect(client)


def test_every_urdf_link_has_an_inertial_and_the_solid_ones_a_collision() -> None:
    import xml.etree.ElementTree as ET

    desc = description.load()
    robot = ET.fromstring(urdf(desc))
    links = robot.findall("link")
    assert all(link.find("inertial") is not None for link in links)
    mass = sum(float(m.get("value", "nan")) for m in robot.iterfind("link/inertial/mass"))
    assert mass == pytest.approx(total_mass(desc))
    solid = {link.get("name") for link in links if link.find("collision") is not None}
    # the body, 6 x femur, tibia and foot (a coxa of length 0 is a stub with no volume)
    assert len(solid) == 1 + 6 * 3
    efforts = {float(lim.get("effort", "nan")) for lim in robot.iter("limit")}
    assert efforts == {desc.physics.stall_torque}


# -- the command ----------------------------------------------------------------------------


def test_hexotica_mjcf_writes_a_model_mujoco_loads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "hexotica.xml"
    assert main(["mjcf", "--output", str(out)]) == 0
    assert main(["mjcf"]) == 0
    assert capsys.readouterr().out == out.read_text()
    mujoco = pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")
    model = mujoco.MjModel.from_xml_path(str(out))
    assert math.isclose(model.opt.timestep, 0.001)


def test_hexotica_mjcf_refuses_a_directory_and_a_bad_description(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["mjcf", "--output", str(tmp_path)])
    assert exc.value.code == 2
    assert "--output" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(PACKAGED.read_text().replace("friction = 0.8", "friction = -1"))
    assert main(["mjcf", "--robot", str(bad)]) == 1
    assert "physics.friction" in capsys.readouterr().err
