import copy
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexotica.control import description
from hexotica.control.description import Module, RobotDescriptionError, Side


def packaged() -> dict[str, Any]:
    text = resources.files("hexotica").joinpath("data/robot.toml").read_text("utf-8")
    return tomllib.loads(text)


def test_packaged_description_loads_with_the_default_topology() -> None:
    desc = description.load()
    assert [(s.address, [(leg.module, leg.side) for leg in s.legs]) for s in desc.slaves] == [
        (1, [(Module.FRONT, Side.RIGHT), (Module.FRONT, Side.LEFT)]),
        (2, [(Module.MID, Side.RIGHT), (Module.MID, Side.LEFT)]),
        (3, [(Module.REAR, Side.RIGHT), (Module.REAR, Side.LEFT)]),
    ]
    assert desc.baud == 115200
    assert desc.control.trajectory_hz == 100.0
    assert desc.control.pd_hz == 1000.0
    # 30 cm robot, legs reaching some 17 cm
    assert desc.body_length == pytest.approx(0.30)


def test_turnaround_defaults_to_protocol_rule() -> None:
    desc = description.load()
    assert desc.turnaround_s(desc.baud) == pytest.approx(1e-3)  # 3.5 chars at 115200: 0.3 ms
    doc = packaged()
    doc["bus"]["baud"] = 9600
    assert description.parse(doc).turnaround_s(9600) == pytest.approx(3.5 * 10 / 9600)


def test_the_turnaround_counts_characters_at_the_effective_baud() -> None:
    # --baud 9600 over the packaged 115200 description: 3.5 chars are 3.65 ms, not 1 ms
    desc = description.load()
    assert desc.baud == 115200
    assert desc.turnaround_s(9600) == pytest.approx(3.6458e-3, abs=1e-7)
    assert desc.turnaround_s(19200) == pytest.approx(1.8229e-3, abs=1e-7)
    assert desc.turnaround_s(38400) == pytest.approx(1e-3)  # 0.91 ms: the 1 ms floor
    # a turnaround the file sets is used whatever the rate
    doc = packaged()
    doc["bus"]["turnaround"] = 0.025
    assert description.parse(doc).turnaround_s(9600) == pytest.approx(0.025)


def six(slave_legs: list[list[tuple[str, str]]]) -> list[dict[str, Any]]:
    return [
        {"address": i + 1, "legs": [{"module": m, "side": s} for m, s in legs]}
        for i, legs in enumerate(slave_legs)
    ]


ALL = [(m, s) for m in ("FRONT", "MID", "REAR") for s in ("RIGHT", "LEFT")]


@pytest.mark.parametrize("layout", [[[p] for p in ALL], [ALL]], ids=["six-of-one", "one-of-six"])
def test_other_valid_topologies(layout: list[list[tuple[str, str]]]) -> None:
    doc = packaged()
    doc["slaves"] = six(layout)
    desc = description.parse(doc)
    assert sum(len(s.legs) for s in desc.slaves) == 6


def mutate(path: list[str | int], value: Any) -> dict[str, Any]:
    doc = copy.deepcopy(packaged())
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (["leg", "length_1"], -0.1, "leg.length_1: expected a finite number > 0.0, got -0.1"),
        (["leg", "length_2"], "long", "leg.length_2: expected a finite number > 0.0, got 'long'"),
        (["leg", "via_points"], [[0, 0, 0]], "leg.via_points: expected an array of 4"),
        (["control", "kp"], True, "control.kp: expected a finite number >= 0.0, got True"),
        (["motors", "offset", 1], 300, "motors.offset[1]: expected an integer 1..254, got 300"),
        (["bus", "baud"], KeyError, "bus.baud: missing"),
        (["leg", "colour"], "red", "leg.colour: unknown key; allowed here: coxa, length_1"),
        (
            ["slaves", 0, "legs", 1, "side"],
            "UP",
            "slaves[0].legs[1].side: expected one of RIGHT, LEFT, got 'UP'",
        ),
        (
            ["slaves", 2, "legs", 0, "module"],
            "MIDDLE",
            "slaves[2].legs[0].module: expected one of FRONT, MID, REAR, got 'MIDDLE'",
        ),
        (["slaves", 1, "address"], 1, "slaves[1].address: 1 is used twice"),
        (["slaves", 1, "address"], 0, "slaves[1].address: expected an integer 1..255, got 0"),
        (
            ["slaves", 2, "legs", 1, "module"],
            "FRONT",
            "slaves[2].legs[1]: FRONT LEFT is already at slaves[0].legs[1]",
        ),
        (["control", "kp"], math.nan, "control.kp: expected a finite number >= 0.0, got nan"),
        (["leg", "length_1"], math.inf, "leg.length_1: expected a finite number > 0.0, got inf"),
        (["pots", "k", 1], 0.0, "pots.k[1]: expected a finite non-zero number, got 0.0"),
        (["motors", "k", 2], 0, "motors.k[2]: expected a non-zero integer -255..255, got 0"),
        (["motors", "offset", 0], 255, "motors.offset[0]: expected an integer 1..254, got 255"),
        (["leg", "joint_min", 2], 0.0, "leg.joint_min[2]: the tibia minimum must be below"),
    ],
)
def test_bad_values_name_the_key_and_the_allowed_values(
    path: list[str | int], value: Any, message: str
) -> None:
    with pytest.raises(RobotDescriptionError) as exc:
        description.parse(mutate(path, value), "my.toml")
    assert f"my.toml: {message}" in str(exc.value)


def test_a_missing_leg_in_the_topology_is_named() -> None:
    doc = packaged()
    doc["slaves"] = doc["slaves"][:2]
    with pytest.raises(RobotDescriptionError, match="no slave drives REAR RIGHT, REAR LEFT"):
        description.parse(doc)


def test_unreachable_via_point_is_rejected_on_load(tmp_path: Path) -> None:
    text = resources.files("hexotica").joinpath("data/robot.toml").read_text("utf-8")
    bad = tmp_path / "robot.toml"
    bad.write_text(text.replace("[ 0.10,  0.03, -0.08 ]", "[ 0.30,  0.03, -0.08 ]", 1))
    with pytest.raises(RobotDescriptionError, match=r"leg.via_points\[0\]: not reachable.*too far"):
        description.load(bad)


def test_unreadable_and_malformed_files_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(RobotDescriptionError, match="cannot read"):
        description.load(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[leg\n")
    with pytest.raises(RobotDescriptionError, match="not valid TOML"):
        description.load(broken)


def test_leg_ids_for_a_slave_and_the_legs_override() -> None:
    desc = description.load()
    assert [(i.module, i.side) for i in description.leg_ids_for(desc, 3)] == [
        (Module.REAR, Side.RIGHT),
        (Module.REAR, Side.LEFT),
    ]
    ids = description.leg_ids_for(desc, 2, 3)
    assert [(i.module, i.side) for i in ids] == [
        (Module.MID, Side.RIGHT),
        (Module.MID, Side.LEFT),
        (Module.MID, Side.RIGHT),
    ]
    assert len(description.leg_ids_for(desc, 1, 1)) == 1
    with pytest.raises(RobotDescriptionError, match="--legs"):
        description.leg_ids_for(desc, 42)


def numeric_paths(node: Any, path: list[str | int]) -> list[list[str | int]]:
    """Every number in a TOML document, as the key path that reaches it."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in numeric_paths(v, [*path, k])]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in numeric_paths(v, [*path, i])]
    return [path] if isinstance(node, int | float) and not isinstance(node, bool) else []


NUMERIC = numeric_paths(packaged(), [])


def dotted(path: list[str | int]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(NUMERIC), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_any_non_finite_number_is_a_one_line_error_naming_its_key(
    path: list[str | int], value: float
) -> None:
    with pytest.raises(RobotDescriptionError) as exc:
        description.parse(mutate(path, value), "my.toml")
    message = str(exc.value)
    assert message.startswith(f"my.toml: {dotted(path)}: expected ")
    assert "\n" not in message


def test_every_number_of_the_description_is_covered() -> None:
    # the property above samples from these: the packaged description holds 81 numbers
    assert len(NUMERIC) == 81
    assert ["physics", "body_inertia", 2] in NUMERIC
    assert ["slaves", 0, "address"] in NUMERIC
    assert ["pots", "k", 2] in NUMERIC


def test_a_value_error_while_building_becomes_the_description_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise ValueError("point is not finite")

    monkeypatch.setattr(description, "inverse", refuse)
    with pytest.raises(RobotDescriptionError, match=r"^my.toml: leg.via_points: point is not fin"):
        description.parse(packaged(), "my.toml")


def packaged_text() -> str:
    return resources.files("hexotica").joinpath("data/robot.toml").read_text("utf-8")


def test_a_tolerance_as_large_as_half_the_stroke_is_refused_naming_the_key() -> None:
    with pytest.raises(RobotDescriptionError) as exc:
        description.parse(mutate(["leg", "in_position_tolerance"], 0.03), "my.toml")
    said = "my.toml: leg.in_position_tolerance: expected at most 0.0075 m"
    assert str(exc.value).startswith(said)


def test_the_largest_tolerance_allowed_still_loads() -> None:
    closest = 0.03  # lift and lower of the packaged via points
    doc = mutate(["leg", "in_position_tolerance"], description.TOLERANCE_FRACTION * closest)
    assert description.parse(doc).leg.in_position_tolerance == pytest.approx(0.0075)


@pytest.mark.parametrize("copy_to", [1, 2, 3])
def test_coincident_via_points_are_refused_before_anything_divides_by_a_path(copy_to: int) -> None:
    doc = packaged()
    doc["leg"]["via_points"][copy_to] = list(doc["leg"]["via_points"][copy_to - 1])
    with pytest.raises(RobotDescriptionError) as exc:
        description.parse(doc, "my.toml")
    assert str(exc.value).startswith(
        f"my.toml: leg.via_points[{copy_to}]: 0 mm from leg.via_points[{copy_to - 1}]"
    )


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"# caf\xe9\n", r"^bad.toml: not UTF-8 text: byte 0xe9 at line 1"),
        (bytes(range(256)), r"^bad.toml: not UTF-8 text: byte 0x80 at line 2"),
        (b"x = " + b"[" * 100_000 + b"]" * 100_000, r"^bad.toml: not valid TOML: .*nested too"),
        (b" " * (description.MAX_FILE_BYTES + 1), r"^bad.toml: larger than 1 MiB"),
    ],
    ids=["latin-1", "binary", "deep", "huge"],
)
def test_files_that_are_not_a_description_are_one_line_errors_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, content: bytes, message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.toml").write_bytes(content + packaged_text().encode())
    with pytest.raises(RobotDescriptionError, match=message) as exc:
        description.load("bad.toml")
    assert "\n" not in str(exc.value)


def test_an_endless_device_is_read_only_up_to_the_bound() -> None:
    with pytest.raises(RobotDescriptionError, match=r"^/dev/zero: larger than 1 MiB"):
        description.load("/dev/zero")


def test_a_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + packaged_text().encode())
    assert description.load(bom).leg == description.load().leg


def test_a_robot_file_without_bus_give_up_gets_the_default() -> None:
    from hexotica.proto.wire import DEFAULT_GIVE_UP

    doc = packaged()
    del doc["bus"]["give_up"]
    assert description.parse(doc).give_up == DEFAULT_GIVE_UP
