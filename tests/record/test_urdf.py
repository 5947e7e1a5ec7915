import dataclasses
import io
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hexotica.cli import main
from hexotica.control import description
from hexotica.control.body import to_body
from hexotica.control.description import LegId, Module, Side
from hexotica.control.kinematics import forward
from hexotica.record import codec
from hexotica.record.names import joint_name, leg_prefix, ros_joint_name
from hexotica.record.urdf import chain, urdf
from tests.record.fakes import make_snapshot

yourdfpy = pytest.importorskip("yourdfpy")

LEGS = [LegId(m, s) for m in Module for s in Side]


def _load(text: str) -> Any:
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
            expected = to_body(desc, ident, forward(desc.leg.geometry, q).tolist())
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


def _matrix(t: dict[str, Any]) -> np.ndarray[Any, Any]:
    tr, r = t["translation"], t["rotation"]
    x, y, z, w = r["x"], r["y"], r["z"], r["w"]
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [tr["x"], tr["y"], tr["z"]]
    return m


def test_the_recordings_tf_places_every_link_where_the_urdf_does() -> None:
    desc = description.load()
    robot = _load(urdf(desc))
    joints = {j.name: j for j in chain(desc)}
    rng = random.Random(3)
    snap = make_snapshot(rng, 1.0, desc)
    assert snap.sim is not None
    # joint angles inside the limits, as the URDF loader clips to them
    lo, hi = desc.leg.joint_min, desc.leg.joint_max
    samples = tuple(dataclasses.replace(j, measured=rng.uniform(lo[i % 3], hi[i % 3]))
                    for i, j in enumerate(snap.sim.joints))
    snap = dataclasses.replace(snap, sim=dataclasses.replace(snap.sim, joints=samples))
    tf = dict(codec.snapshot_messages(snap, None, joints))["/tf"]["transforms"]
    static = codec.static_transforms(chain(desc), 1.0)["transforms"]
    frames = {t["child_frame_id"]: (t["header"]["frame_id"], _matrix(t["transform"]))
              for t in [*tf, *static]}
    assert frames["base_link"][0] == "odom"
    assert len(frames) == 1 + 18 + 6
    robot.update_cfg({ros_joint_name(j.name): j.measured for j in samples})
    for child in frames:
        if child == "base_link":
            continue
        pose, link = np.eye(4), child
        while link != "base_link":
            parent, m = frames[link]
            pose, link = m @ pose, parent
        np.testing.assert_allclose(pose, robot.get_transform(child, "base_link"), atol=1e-12,
                                   err_msg=child)
