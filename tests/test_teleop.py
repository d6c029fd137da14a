"""Teleoperation maths of the Leap/UR10 paper (gesture_bridge.control.teleop), without a robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_bridge.control import teleop as t


def rot(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def test_the_paper_preset_maps_its_worked_example_to_its_stated_target():
    palm = np.array([29.7574, 175.155, 40.302])  # mm, the paper's §4
    target = t.paper_map().position(palm)
    np.testing.assert_allclose(target, [0.2687, 0.1983, 0.7677], atol=1e-4)  # 4 decimals, y cut
    np.testing.assert_allclose(target, [40.302 / 150, 29.7574 / 150, 175.155 / 150 - 0.4])


def test_the_axis_map_is_a_proper_rotation():
    m = t.LEAP_TO_ROBOT
    np.testing.assert_allclose(m @ m.T, np.eye(3))
    assert np.linalg.det(m) == pytest.approx(1.0)


def test_fit_maps_the_interaction_box_inside_the_robot_box_centre_on_centre():
    lo, hi = np.array([0.3, -0.3, 0.1]), np.array([0.7, 0.3, 0.5])
    w = t.fit_map(lo, hi)
    corners = [t.INTERACTION_BOX_CENTRE_MM + t.INTERACTION_BOX_SIZE_MM / 2 * np.array(s)
               for s in np.ndindex(2, 2, 2) for s in [np.array(s) * 2 - 1]]
    mapped = np.array([w.position(c) for c in corners])
    assert np.all(mapped >= lo - 1e-12) and np.all(mapped <= hi + 1e-12)
    np.testing.assert_allclose(w.position(t.INTERACTION_BOX_CENTRE_MM), (lo + hi) / 2)
    # one axis touches the robot box: the scale is the largest that fits
    assert np.any(np.isclose(mapped.max(axis=0) - mapped.min(axis=0), hi - lo))
    with pytest.raises(ValueError, match="must exceed"):
        t.fit_map(hi, lo)


def test_hand_axes_are_minus_normal_minus_direction_and_their_cross_product():
    normal, direction = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])  # flat, forward
    r = t.hand_rotation(normal, direction)
    np.testing.assert_allclose(r, np.eye(3), atol=1e-12)  # hand frame = Leap frame
    r = t.hand_rotation(np.array([0.1, -1.0, 0.05]), np.array([0.02, 0.1, -1.0]))
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="parallel"):
        t.hand_rotation(direction, direction)


def test_the_tool_turns_with_the_hand_in_robot_axes():
    hand0 = np.eye(3)
    hand = rot("y", 0.4)  # about the Leap's vertical axis
    tool0 = rot("x", math.pi)  # pointing down
    tool = t.tool_rotation(hand0, hand, tool0)
    np.testing.assert_allclose(tool, rot("z", 0.4) @ tool0, atol=1e-12)  # robot's vertical


@pytest.mark.parametrize("alpha, beta, gamma", [
    (0.3, 0.2, 1.1), (5.0, -1.2, 0.4), (2.0, 1.0, 6.0), (1.0, math.pi / 2, 0.5),
    (4.0, -math.pi / 2, 2.5), (0.0, 0.0, 0.0),
])
def test_paper_euler_angles_rebuild_the_rotation_also_at_the_gimbal_lock(alpha, beta, gamma):
    r = rot("y", alpha) @ rot("x", beta) @ rot("z", gamma)
    a, b, g = t.paper_euler(r)
    np.testing.assert_allclose(rot("y", a) @ rot("x", b) @ rot("z", g), r, atol=1e-9)
    assert -math.pi / 2 <= b <= math.pi / 2 and 0 <= a < 2 * math.pi and 0 <= g < 2 * math.pi


def test_grip_opening_follows_the_grab_with_a_dead_band_at_both_ends():
    assert t.grip_opening(0.0, 0.08) == 0.08 and t.grip_opening(0.03, 0.08) == 0.08
    assert t.grip_opening(1.0, 0.08) == 0.0 and t.grip_opening(0.97, 0.08) == 0.0
    assert t.grip_opening(0.5, 0.08) == pytest.approx(0.04)


def test_the_clutch_moves_relative_to_the_engage_pose_and_halts_a_lost_hand():
    c = t.Clutch(t.paper_map(), grace_s=0.3, open_width=0.08)
    assert c.on_frame(0.0, np.zeros(3), np.eye(3)) is None  # not engaged
    tool_p, tool_r = np.array([0.5, 0.1, 0.4]), rot("x", math.pi)
    c.engage(0.0, np.array([0.0, 200.0, 0.0]), np.eye(3), tool_p, tool_r)
    out = c.on_frame(0.01, np.array([15.0, 200.0, 0.0]), np.eye(3), grab=0.5)
    np.testing.assert_allclose(out.position, tool_p + [0.0, 0.1, 0.0])  # 15 mm → 0.1 m on y
    np.testing.assert_allclose(out.rotation, tool_r)
    assert out.grip == pytest.approx(0.04)
    # re-grip the air: disengage, move the hand back, engage again at the new tool pose
    c.disengage()
    c.engage(0.1, np.array([0.0, 200.0, 0.0]), np.eye(3), out.position, tool_r)
    again = c.on_frame(0.11, np.array([15.0, 200.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(again.position, tool_p + [0.0, 0.2, 0.0])
    assert c.on_frame(0.3, None, None) is None  # within the grace time
    assert c.on_frame(0.5, None, None) == "halt"
    assert not c.engaged and c.on_frame(0.6, None, None) is None
