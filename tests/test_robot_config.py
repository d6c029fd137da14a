"""Robot config loading: the shipped configs, strict validation, errors located at file:line."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from decoder.robot_config import (
    ROBOTS_DIR,
    LinearPrimitive,
    Primitives,
    RobotConfigError,
    load_robot_config,
    quat_xyzw_to_matrix,
    shipped_robots,
)

BAXTER_YAML = (ROBOTS_DIR / "baxter.yaml").read_text(encoding="utf-8")


def line_of(text: str, needle: str) -> int:
    """1-based line of the first line of ``text`` containing ``needle``."""
    for number, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return number
    raise AssertionError(f"{needle!r} not in text")


def write_variant(tmp_path: Path, old: str, new: str, text: str = BAXTER_YAML) -> Path:
    assert old in text, old
    path = tmp_path / "robot.yaml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def expect_error(path: Path, line: int, *fragments: str) -> RobotConfigError:
    with pytest.raises(RobotConfigError) as info:
        load_robot_config(str(path))
    err = info.value
    assert str(err).startswith(f"{path}:{line}: "), str(err)
    assert err.line == line
    for fragment in fragments:
        assert fragment in err.message, (fragment, err.message)
    return err


def test_shipped_robots_are_baxter_and_ur5() -> None:
    assert set(shipped_robots()) >= {"baxter", "ur5", "ur10"}


def test_baxter_config_loads_with_the_issue_defaults() -> None:
    cfg = load_robot_config("baxter")
    assert cfg.name == "baxter"
    assert list(cfg.arms) == ["left", "right"]
    assert cfg.arms["left"].tool_frame == "left_gripper"
    assert cfg.arms["right"].tool_frame == "right_gripper"
    assert all(len(arm.joints) == 7 for arm in cfg.arms.values())
    assert set(cfg.grippers) == {"left", "right"}
    assert cfg.servo_rate_hz == 500
    assert cfg.default_speed_override == pytest.approx(0.20)
    assert cfg.limits.max_linear_speed == pytest.approx(0.25)
    assert cfg.limits.joint_position_margin == pytest.approx(0.1)
    assert (cfg.singularity.decelerate, cfg.singularity.halt) == (17.0, 30.0)
    assert "table" in cfg.user_frames
    assert cfg.limits.acceleration_of("left_w0") == 8.0
    assert cfg.limits.acceleration_of("left_s0") == 4.0
    assert cfg.drives.following_error_window > 0 and cfg.drives.lag_time_constant > 0


def test_ur5_config_loads() -> None:
    cfg = load_robot_config("ur5")
    assert list(cfg.arms) == ["arm"]
    assert cfg.arms["arm"].tool_frame == "tool0"
    assert cfg.grippers == {}
    assert cfg.model.description == "ur_description"


@pytest.mark.parametrize("name", ["baxter", "ur5", "ur10"])
def test_every_actuated_joint_has_a_unique_node_id_and_the_drive_order_is_node_id_order(
    name: str,
) -> None:
    cfg = load_robot_config(name)
    joints = cfg.actuated_joints()
    ids = [j.node_id for j in joints]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert all(1 <= i <= 127 for i in ids)
    names = {j.name for j in joints}
    expected = {n for a in cfg.arms.values() for n in a.joint_names}
    expected |= {n for g in cfg.grippers.values() for n in g.joint_names}
    assert names == expected


def test_a_config_loads_from_a_path(tmp_path: Path) -> None:
    path = tmp_path / "copy.yaml"
    path.write_text(BAXTER_YAML, encoding="utf-8")
    cfg = load_robot_config(str(path))
    assert cfg.source == path
    assert cfg.where("arms", "left", "tool_frame") == (
        f"{path}:{line_of(BAXTER_YAML, 'tool_frame: left_gripper')}"
    )


def test_unknown_shipped_name_lists_the_shipped_ones() -> None:
    with pytest.raises(RobotConfigError, match="no shipped robot config named 'nao'.*baxter"):
        load_robot_config("nao")


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(RobotConfigError, match="cannot read robot config"):
        load_robot_config(str(tmp_path / "absent.yaml"))


def test_unknown_top_level_key_gives_file_and_line(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "base_frame: base\n", "base_frame: base\ncolour: red\n")
    expect_error(path, line_of(BAXTER_YAML, "base_frame: base") + 1, "unknown key 'colour'")


def test_unknown_nested_key_gives_file_and_line(tmp_path: Path) -> None:
    path = write_variant(
        tmp_path, "  halt_distance: 0.05", "  halt_distance: 0.05\n  max_jerk: 3.0"
    )
    line = line_of(BAXTER_YAML, "halt_distance: 0.05") + 1
    expect_error(path, line, "limits: unknown key 'max_jerk'")


def test_unknown_key_in_a_joint_entry(tmp_path: Path) -> None:
    path = write_variant(
        tmp_path, "{name: left_e0, node_id: 13}", "{name: left_e0, node_id: 13, gear: 100}"
    )
    expect_error(path, line_of(BAXTER_YAML, "name: left_e0"), "unknown key 'gear'")


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        ("node_id: 13}", "node_id: 200}", ("arms.left.joints[2].node_id", "1..127", "200")),
        ("node_id: 13}", "node_id: 12}", ("node_id 12 is already used at line",)),
        ("node_id: 13}", "node_id: thirteen}", ("expected an integer",)),
        ("default_speed_override: 0.20", "default_speed_override: 1.5", ("<= 1",)),
        ("max_linear_speed: 0.25", "max_linear_speed: -0.25", ("must be > 0",)),
        ("max_linear_speed: 0.25", "max_linear_speed: fast", ("expected a number",)),
        ("servo_rate_hz: 500", "servo_rate_hz: 0", ("must be > 0",)),
        ("  left_e1: 1.7746", "  left_e1: .inf", ("finite",)),
        ("halt: 30.0", "halt: 12.0", ("must be greater than decelerate",)),
        ("  table:\n", "  tool:\n", ("built-in frame",)),
        ("  left:\n    tool_frame", "  both:\n    tool_frame", ("reserved",)),
        ("  left:\n    tool_frame", "  left-arm:\n    tool_frame", ("must start with a letter",)),
        (
            "open: [0.020833, -0.020833]     # m, the URDF's finger travel",
            "open: [0.02]",
            ("expected 2 numbers",),
        ),
        (
            "quat: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]",
            "quat: [0.0, 0.0, 0.5, 0.5]",
            ("unit norm",),
        ),
        ("xyz: [0.60, 0.0, -0.25]", "xyz: [0.60, 0.0]", ("expected 3 numbers",)),
        ("tool_frame: left_gripper", "tool_frame: [left_gripper]", ("non-empty string",)),
        ("      - {name: left_s0, node_id: 11}", "      - left_s0", ("expected a mapping",)),
    ],
)
def test_bad_value_gives_file_and_line(
    tmp_path: Path, old: str, new: str, fragments: tuple[str, ...]
) -> None:
    path = write_variant(tmp_path, old, new)
    first = old.strip().splitlines()[0]
    line = line_of(BAXTER_YAML, first)
    if old.startswith("  left:\n"):
        line = line_of(BAXTER_YAML, "tool_frame: left_gripper") - 1
    expect_error(path, line, *fragments)


def test_duplicate_key_is_an_error(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "  left_s1: 0.3133\n", "  left_s1: 0.3133\n  left_s1: 0.2\n")
    expect_error(path, line_of(BAXTER_YAML, "  left_s1: 0.3133") + 1, "duplicate key 'left_s1'")


def test_missing_required_key_is_an_error(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "base_frame: base\n", "")
    with pytest.raises(RobotConfigError, match="missing key 'base_frame'"):
        load_robot_config(str(path))


def test_home_must_give_every_arm_joint(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "  right_w2: -2.3308\n", "")
    expect_error(path, line_of(BAXTER_YAML, "head_pan: 0.0"), "missing arm joint 'right_w2'")


def test_gripper_of_an_unknown_arm_is_an_error(tmp_path: Path) -> None:
    text = BAXTER_YAML.replace("grippers:\n  left:\n", "grippers:\n  middle:\n", 1)
    path = tmp_path / "robot.yaml"
    path.write_text(text, encoding="utf-8")
    expect_error(path, line_of(BAXTER_YAML, "grippers:") + 1, "'middle' is not an arm")


def test_limits_of_an_unknown_joint_is_an_error(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "    left_w0: 8.0", "    left_w9: 8.0")
    expect_error(path, line_of(BAXTER_YAML, "    left_w0: 8.0"), "'left_w9' is not an arm")


def test_invalid_yaml_gives_file_and_line(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "servo_rate_hz: 500", "servo_rate_hz: [500")
    with pytest.raises(RobotConfigError) as info:
        load_robot_config(str(path))
    assert str(info.value).startswith(f"{path}:")
    assert "invalid YAML" in str(info.value)


def without_primitives(text: str = BAXTER_YAML) -> str:
    """The config text with its ``primitives:`` section (and the comment above it) cut."""
    start = text.index("# Task primitives")
    return text[:start]


def test_scalar_joint_acceleration(tmp_path: Path) -> None:
    text = BAXTER_YAML
    start = text.index("  joint_acceleration:")
    end = text.index("  max_linear_speed:")
    text = text[:start] + "  joint_acceleration: 2.5\n" + text[end:]
    path = tmp_path / "robot.yaml"
    path.write_text(text, encoding="utf-8")
    cfg = load_robot_config(str(path))
    assert cfg.limits.acceleration_of("left_w0") == 2.5


def test_shipped_primitives_are_loaded() -> None:
    prim = load_robot_config("baxter").primitives
    assert prim.approach == LinearPrimitive("base", (0.0, 0.0, -1.0), 0.06, 1.0)
    assert prim.move_away.axis == (0.0, 0.0, 1.0)
    assert prim.insert.frame == "dashboard" and prim.insert.speed < prim.approach.speed
    assert prim.extract.axis == (-1.0, 0.0, 0.0)
    assert prim.rotate.angle == pytest.approx(math.radians(20.0), abs=1e-4)
    assert prim.rotate.pivot == "midpoint"
    assert prim.grip.speed == 1.0
    ur5 = load_robot_config("ur5").primitives
    assert ur5.rotate.pivot == "base" and ur5.insert.frame == "fixture"


def test_primitives_default_when_absent_and_partial_sections_keep_defaults(
    tmp_path: Path,
) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(without_primitives(), encoding="utf-8")
    assert load_robot_config(str(path)).primitives == Primitives()
    path.write_text(
        without_primitives() + "primitives:\n  rotate: {angle: 0.5}\n  insert: {distance: 0.03}\n",
        encoding="utf-8",
    )
    prim = load_robot_config(str(path)).primitives
    assert prim.rotate == dataclasses.replace(Primitives().rotate, angle=0.5)
    assert prim.insert == dataclasses.replace(Primitives().insert, distance=0.03)
    assert prim.approach == Primitives().approach
    path.write_text(without_primitives() + "primitives:\n", encoding="utf-8")
    assert load_robot_config(str(path)).primitives == Primitives()


def test_primitive_axis_is_normalised_within_tolerance(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(
        without_primitives() + "primitives:\n  approach: {axis: [0, 0.6, -0.8000001]}\n",
        encoding="utf-8",
    )
    axis = load_robot_config(str(path)).primitives.approach.axis
    assert math.isclose(math.hypot(*axis), 1.0, abs_tol=1e-12)


@pytest.mark.parametrize(
    ("section", "fragments"),
    [
        ("primitives: [a, b]", ("primitives: expected a mapping",)),
        ("primitives:\n  twirl: {angle: 1}", ("unknown key 'twirl'", "approach")),
        ("primitives:\n  approach: {axis: [0, 0, -1], lenght: 0.1}", ("unknown key 'lenght'",)),
        ("primitives:\n  approach: {axis: [0, 0, -2]}", ("unit vector", "norm 2")),
        ("primitives:\n  approach: {axis: [0, -1]}", ("expected 3 numbers",)),
        ("primitives:\n  approach: {distance: 0}", ("approach.distance: must be > 0",)),
        ("primitives:\n  approach: {distance: 3.0}", ("<= 2 m",)),
        ("primitives:\n  insert: {speed: 1.5}", ("insert.speed: must be <= 1",)),
        ("primitives:\n  insert: {frame: shelf}", ("unknown frame 'shelf'", "dashboard")),
        ("primitives:\n  insert: {frame: tool}", ("unknown frame 'tool'",)),
        ("primitives:\n  rotate: {angle: 4.0}", ("rotate.angle: must be <= 3.14159",)),
        ("primitives:\n  rotate: {pivot: torso}", ("pivot must be one of midpoint, base",)),
        ("primitives:\n  grip: {speed: 0}", ("grip.speed: must be > 0",)),
    ],
)
def test_bad_primitives_give_file_and_line(
    tmp_path: Path, section: str, fragments: tuple[str, ...]
) -> None:
    head = without_primitives()
    path = tmp_path / "robot.yaml"
    path.write_text(head + section + "\n", encoding="utf-8")
    lines = section.splitlines()
    line = len(head.splitlines()) + len(lines)
    expect_error(path, line, *fragments)


def test_urdf_path_is_relative_to_the_yaml_file(tmp_path: Path) -> None:
    from decoder.kinematics import find_urdf

    urdf = find_urdf("ur_description", "urdf/ur5_robot.urdf")
    (tmp_path / "models").mkdir()
    shutil.copy(urdf, tmp_path / "models" / "my_ur5.urdf")
    text = (ROBOTS_DIR / "ur5.yaml").read_text(encoding="utf-8")
    text = text.replace(
        "  description: ur_description\n  urdf: urdf/ur5_robot.urdf",
        "  urdf: models/my_ur5.urdf",
    )
    path = tmp_path / "ur5_local.yaml"
    path.write_text(text, encoding="utf-8")
    cfg = load_robot_config(str(path))
    assert cfg.model.description is None
    assert cfg.model.urdf_path == (tmp_path / "models" / "my_ur5.urdf").resolve()

    path.write_text(text.replace("my_ur5.urdf", "missing.urdf"), encoding="utf-8")
    expect_error(path, line_of(text, "urdf: models/my_ur5.urdf"), "does not exist")


def test_user_frame_rotation_is_the_quaternion_matrix() -> None:
    table = load_robot_config("baxter").user_frames["table"]
    rot = table.rotation
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    # 90° about z: the table's x axis is the base's y axis
    np.testing.assert_allclose(rot[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    half = math.radians(20.0) / 2
    rx = quat_xyzw_to_matrix((math.sin(half), 0.0, 0.0, math.cos(half)))
    c, s = math.cos(2 * half), math.sin(2 * half)
    np.testing.assert_allclose(rx, [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-12)


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ("node_id: 13}", "node_id: !!int abc}", "node_id: bad !!int value 'abc'"),
        ("max_linear_speed: 0.25", "max_linear_speed: !!float x", "bad !!float value 'x'"),
        ("servo_rate_hz: 500", "servo_rate_hz: !!bool maybe", "bad !!bool value 'maybe'"),
        ("base_frame: base", "base_frame: !frame base", "bad !frame value 'base'"),
        ("  left_s1: 0.3133", "  left_s1: !!python/name:os.system", "bad !!python/name"),
    ],
)
def test_a_value_yaml_cannot_construct_gives_file_and_line(
    tmp_path: Path, old: str, new: str, fragment: str
) -> None:
    path = write_variant(tmp_path, old, new)
    expect_error(path, line_of(BAXTER_YAML, old.strip()), fragment)


def test_a_byte_that_is_not_utf8_gives_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    line = line_of(BAXTER_YAML, "servo_rate_hz: 500")
    data = BAXTER_YAML.encode().replace(b"servo_rate_hz: 500", b"servo_rate_hz: 5\xff00", 1)
    path.write_bytes(data)
    expect_error(path, line, "not UTF-8")


def test_errors_in_independent_sections_are_all_reported(tmp_path: Path) -> None:
    text = BAXTER_YAML.replace("max_linear_speed: 0.25", "max_linear_speed: !!float x", 1)
    text = text.replace("halt: 30.0", "halt: 12.0", 1)
    path = tmp_path / "robot.yaml"
    path.write_text(text, encoding="utf-8")
    err = expect_error(path, line_of(BAXTER_YAML, "max_linear_speed: 0.25"), "bad !!float")
    assert f"{path}:{line_of(BAXTER_YAML, 'halt: 30.0')}: " in err.message
    assert "must be greater than decelerate" in err.message
