"""Kinematics: finding the URDF, the drive vector, TCP poses and Jacobians against Pinocchio."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from decoder.kinematics import (
    ENV_ROBOT_DATA,
    RobotModel,
    UrdfNotFoundError,
    condition_number,
    find_urdf,
    robot_data_dirs,
)
from decoder.robot_config import ROBOTS_DIR, RobotConfigError, load_robot_config

ROBOTS = ["baxter", "ur5", "ur10"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return RobotModel(load_robot_config(request.param))


def variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (ROBOTS_DIR / f"{name}.yaml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- find_urdf


def test_find_urdf_finds_the_shipped_example_robot_data() -> None:
    path = find_urdf("baxter_description", "urdf/baxter.urdf")
    assert path.is_file() and path.name == "baxter.urdf"
    assert find_urdf("ur_description", "ur5_robot.urdf").name == "ur5_robot.urdf"


def test_find_urdf_error_names_every_place_searched(tmp_path: Path) -> None:
    env = {
        ENV_ROBOT_DATA: str(tmp_path / "mine"),
        "ROS_PACKAGE_PATH": str(tmp_path / "ros"),
        "AMENT_PREFIX_PATH": str(tmp_path / "ament"),
    }
    with pytest.raises(UrdfNotFoundError) as info:
        find_urdf("nao_description", "urdf/nao.urdf", env=env)
    message = str(info.value)
    assert "nao_description/urdf/nao.urdf" in message
    for expected in ("mine", "ros", "ament"):
        assert str(tmp_path / expected) in message
    assert "cmeel.prefix" in message
    assert str(Path(sys.prefix) / "share" / "example-robot-data" / "robots") in message
    assert "$GB_ROBOT_DATA" in message and "$ROS_PACKAGE_PATH" in message
    assert info.value.searched
    for path, _origin in info.value.searched:
        assert str(path) in message


def test_gb_robot_data_comes_first(tmp_path: Path) -> None:
    original = find_urdf("baxter_description", "urdf/baxter.urdf")
    copy = tmp_path / "baxter_description" / "urdf" / "baxter.urdf"
    copy.parent.mkdir(parents=True)
    shutil.copy(original, copy)
    found = find_urdf("baxter_description", "urdf/baxter.urdf", env={ENV_ROBOT_DATA: str(tmp_path)})
    assert found == copy
    assert robot_data_dirs({ENV_ROBOT_DATA: str(tmp_path)})[0] == (tmp_path, "$GB_ROBOT_DATA")


def test_ros_package_path_is_searched(tmp_path: Path) -> None:
    original = find_urdf("ur_description", "urdf/ur5_robot.urdf")
    copy = tmp_path / "share" / "ur_description" / "urdf" / "ur5_robot.urdf"
    copy.parent.mkdir(parents=True)
    shutil.copy(original, copy)
    dirs = [d for d, _ in robot_data_dirs({"ROS_PACKAGE_PATH": str(tmp_path / "share")})]
    assert tmp_path / "share" in dirs
    found = find_urdf(
        "ur_description", "urdf/ur5_robot.urdf", search_dirs=[tmp_path / "x", tmp_path / "share"]
    )
    assert found == copy


def test_model_with_an_unfindable_description_raises_the_search_error(tmp_path: Path) -> None:
    path = variant(tmp_path, "ur5", "description: ur_description", "description: nothing_here")
    with pytest.raises(UrdfNotFoundError, match="nothing_here"):
        RobotModel(load_robot_config(str(path)))


# --------------------------------------------------------------------------- drive vector


def test_drive_vector_is_node_id_order(robot: RobotModel) -> None:
    cfg = robot.config
    assert robot.drive_joints == tuple(j.name for j in cfg.actuated_joints())
    assert list(robot.node_ids) == sorted(robot.node_ids)
    for arm in robot.arms:
        idx = robot.arm_drive_indices(arm)
        assert [robot.drive_joints[i] for i in idx] == list(cfg.arms[arm].joint_names)


def test_drive_vector_round_trips_and_other_joints_stay_at_home(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    q_drive = robot.lower + (robot.upper - robot.lower) * rng.random(robot.n_drive)
    q_drive = np.clip(q_drive, -3.0, 3.0)
    q = robot.drive_to_q(q_drive)
    assert q.shape == (robot.model.nq,)
    np.testing.assert_array_equal(robot.q_to_drive(q), q_drive)
    others = np.setdiff1d(np.arange(robot.model.nq), robot.drive_q_idx)
    np.testing.assert_array_equal(q[others], robot.q_template[others])
    with pytest.raises(ValueError, match="shape"):
        robot.drive_to_q(np.zeros(robot.n_drive + 1))


def test_baxter_head_pan_is_not_a_drive_and_grippers_are() -> None:
    model = RobotModel(load_robot_config("baxter"))
    assert "head_pan" not in model.drive_joints
    assert model.n_drive == 18
    assert [model.drive_joints[i] for i in model.gripper_drive_indices("left")] == [
        "l_gripper_l_finger_joint",
        "l_gripper_r_finger_joint",
    ]
    np.testing.assert_allclose(model.velocity_limit[model.arm_drive_indices("left")][:4], 1.5)


# --------------------------------------------------------------------------- poses, Jacobians


def reference_pose(robot: RobotModel, q: np.ndarray, arm: str) -> pin.SE3:
    """base_M_tool computed with Pinocchio directly from the URDF."""
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    world_base = data.oMf[model.getFrameId(robot.config.base_frame)]
    world_tool = data.oMf[model.getFrameId(robot.config.arms[arm].tool_frame)]
    return world_base.inverse() * world_tool


def test_fk_at_home_matches_pinocchio(robot: RobotModel) -> None:
    q = robot.drive_to_q(robot.home_drive)
    for arm in robot.arms:
        xyz, quat = robot.tcp_pose(q, arm)
        ref = reference_pose(robot, q, arm)
        np.testing.assert_allclose(xyz, ref.translation, atol=1e-12)
        rot = pin.Quaternion(np.array(quat)).matrix()  # (x, y, z, w) coefficients
        np.testing.assert_allclose(rot, ref.rotation, atol=1e-12)
        assert np.linalg.norm(quat) == pytest.approx(1.0)


def test_fk_at_a_random_pose_matches_pinocchio(robot: RobotModel) -> None:
    rng = np.random.default_rng(7)
    q_drive = robot.home_drive + rng.uniform(-0.3, 0.3, robot.n_drive)
    q = robot.drive_to_q(np.clip(q_drive, robot.lower, robot.upper))
    for arm in robot.arms:
        xyz, _ = robot.tcp_pose(q, arm)
        np.testing.assert_allclose(xyz, reference_pose(robot, q, arm).translation, atol=1e-12)


def test_jacobian_matches_finite_differences_of_the_tcp_pose(robot: RobotModel) -> None:
    q0 = robot.drive_to_q(robot.home_drive)
    h = 1e-6
    for arm in robot.arms:
        jac = robot.jacobian(q0, arm)
        idx = robot.arm_drive_indices(arm)
        assert jac.shape == (6, len(idx))
        p0 = reference_pose(robot, q0, arm)
        for col, i in enumerate(idx):
            q = q0.copy()
            q[robot.drive_q_idx[i]] += h
            p1 = reference_pose(robot, q, arm)
            dp = (p1.translation - p0.translation) / h
            dw = pin.log3(p1.rotation @ p0.rotation.T) / h  # angular velocity in base axes
            np.testing.assert_allclose(jac[:3, col], dp, atol=1e-5)
            np.testing.assert_allclose(jac[3:, col], dw, atol=1e-5)


def test_home_poses_are_well_inside_limits_tool_down_and_well_conditioned(
    robot: RobotModel,
) -> None:
    q = robot.drive_to_q(robot.home_drive)
    for arm in robot.arms:
        idx = robot.arm_drive_indices(arm)
        home = robot.home_drive[idx]
        assert np.all(home - robot.lower[idx] >= 0.3)
        assert np.all(robot.upper[idx] - home >= 0.3)
        assert robot.condition(q, arm) < 10.0
        xyz, quat = robot.tcp_pose(q, arm)
        tool_z = pin.Quaternion(np.array(quat)).matrix()[:, 2]
        assert tool_z @ np.array([0.0, 0.0, -1.0]) > 0.999  # pointing down
        assert xyz[0] > 0.3  # in front of the robot


def test_baxter_arms_are_on_their_sides() -> None:
    model = RobotModel(load_robot_config("baxter"))
    q = model.q_template
    assert model.tcp_pose(q, "left")[0][1] > 0.2
    assert model.tcp_pose(q, "right")[0][1] < -0.2


def test_condition_number() -> None:
    assert condition_number(np.array([3.0, 2.0, 0.5])) == pytest.approx(6.0)
    assert condition_number(np.array([1.0, 0.0])) == float("inf")


def test_unknown_arm_is_a_key_error(robot: RobotModel) -> None:
    with pytest.raises(KeyError, match="unknown arm 'middle'"):
        robot.tcp_pose(robot.q_template, "middle")


# --------------------------------------------------------------------------- config vs model


def expect_model_error(path: Path, line_text: str, fragment: str) -> None:
    text = path.read_text(encoding="utf-8")
    line = next(n for n, t in enumerate(text.splitlines(), 1) if line_text in t)
    with pytest.raises(RobotConfigError) as info:
        RobotModel(load_robot_config(str(path)))
    assert str(info.value).startswith(f"{path}:{line}: "), str(info.value)
    assert fragment in str(info.value)


def test_a_joint_missing_from_the_urdf_is_located(tmp_path: Path) -> None:
    path = variant(tmp_path, "ur5", "name: elbow_joint,", "name: knee_joint,")
    path.write_text(path.read_text(encoding="utf-8").replace("elbow_joint", "knee_joint"))
    expect_model_error(path, "knee_joint", "no joint 'knee_joint'")


def test_a_tool_frame_missing_from_the_urdf_is_located(tmp_path: Path) -> None:
    path = variant(tmp_path, "ur5", "tool_frame: tool0", "tool_frame: flange9")
    expect_model_error(path, "flange9", "no frame 'flange9'")


def test_a_joint_that_does_not_move_the_tool_is_located(tmp_path: Path) -> None:
    path = variant(
        tmp_path, "baxter", "{name: left_w2, node_id: 17}", "{name: right_w2, node_id: 17}"
    )
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("{name: right_w2, node_id: 27}", "{name: left_w2, node_id: 27}"))
    expect_model_error(path, "{name: right_w2, node_id: 17}", "does not move tool frame")


def test_home_outside_the_limits_minus_margin_is_located(tmp_path: Path) -> None:
    path = variant(tmp_path, "baxter", "left_e1: 1.7746", "left_e1: 2.6")
    expect_model_error(path, "left_e1: 2.6", "minus the margin")


def test_base_frame_must_exist(tmp_path: Path) -> None:
    path = variant(tmp_path, "ur5", "base_frame: base", "base_frame: plinth")
    expect_model_error(path, "base_frame: plinth", "no frame 'plinth'")


def test_ur5_base_frame_is_turned_half_a_turn_from_base_link() -> None:
    model = RobotModel(load_robot_config("ur5"))
    np.testing.assert_allclose(model.base_R_world, np.diag([-1.0, -1.0, 1.0]), atol=1e-9)
