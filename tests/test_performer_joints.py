"""The performer's hand joint by joint (issue 12 item 5): per-joint flexion and abduction,
the one-curl hand as its special case, and the multi-Leap paper's poses built from them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.sources.performer.hand import (
    FLEX_PER_CURL,
    FingerAngles,
    hand_geometry,
)
from gesture_bridge.sources.performer.paper_poses import (
    PAPER_POSES,
    TABLE_1,
    TABLE_2,
    pose_state,
    tip_gap,
)
from gesture_bridge.tracking.fusion import finger_features

SPLAY = np.radians([35.0, 6.0, 0.0, -6.0, -13.0])


def _states(rng: np.random.Generator, n: int) -> np.ndarray:
    st = np.zeros((n, 11))
    st[:, 0:3] = rng.uniform(-0.05, 0.05, (n, 3)) + [0.0, 0.0, 0.2]
    st[:, 3:6] = rng.uniform(-1.5, 1.5, (n, 3))
    st[:, 6:11] = rng.uniform(0.0, 1.0, (n, 5))
    return st


@pytest.mark.parametrize("side", ["right", "left"])
def test_joint_angles_come_back_through_the_fusions_features(side):
    rng = np.random.default_rng(3)
    n = 40
    st = _states(rng, n)
    flex = np.radians(rng.uniform(-5.0, 85.0, (n, 5, 3)))   # MCP below 90 deg
    abd = np.radians(rng.uniform(-20.0, 20.0, (n, 5)))
    angles = FingerAngles(flex, abd)
    frames = sim.hand_frames(st, np.arange(n) / 110.0, side=side, angles=angles)
    for k, f in enumerate(frames):
        theta_s, theta_l = finger_features(f.hands[0])
        # fingers 2-5 bend in the plane the features measure in: exact
        assert theta_s[1:] == pytest.approx(flex[k, 1:].sum(axis=1), abs=1e-9)
        assert theta_l[1:] == pytest.approx(SPLAY[1:] + abd[k, 1:], abs=1e-9)
    # the thumb curls across the palm, out of that plane: its features are its geometry's,
    # but they still grow with its flexion and its abduction
    base = FingerAngles.from_degrees([[10, 10, 10]] + [[0, 0, 0]] * 4, [0] * 5)
    more = FingerAngles.from_degrees([[30, 30, 30]] + [[0, 0, 0]] * 4, [0] * 5)
    st1 = st[:1]
    a = finger_features(sim.hand_frames(st1, np.zeros(1), side, base)[0].hands[0])[0][0]
    b = finger_features(sim.hand_frames(st1, np.zeros(1), side, more)[0].hands[0])[0][0]
    assert b > a + math.radians(30.0)


def test_one_curl_per_finger_is_the_special_case():
    rng = np.random.default_rng(4)
    st = _states(rng, 30)
    curls = st[:, 6:11]
    by_curl = hand_geometry(st, "right")
    angles = FingerAngles.from_curls(curls)
    by_joints = hand_geometry(st, "right", angles=angles)
    assert np.abs(by_joints.joints - by_curl.joints).max() < 1e-12
    assert (by_joints.extended == by_curl.extended).all()
    assert by_joints.grab == pytest.approx(by_curl.grab, abs=1e-12)
    assert angles.curls() == pytest.approx(curls, abs=1e-12)
    assert angles.flexion[:, :, :] == pytest.approx(curls[:, :, None] * FLEX_PER_CURL[None])
    # one instant of angles is held for every state
    held = hand_geometry(st, "right", angles=FingerAngles.from_curls(curls[:1]))
    last = np.concatenate((st[-1, :6], curls[0]))[None]
    assert held.joints[-1] == pytest.approx(hand_geometry(last, "right").joints[0], abs=1e-12)


def test_bad_joint_angles_are_refused_with_their_shapes():
    with pytest.raises(ValueError, match=r"flexion must be \(F, 5, 3\)"):
        FingerAngles(np.zeros((1, 4, 3)), np.zeros((1, 5)))
    with pytest.raises(ValueError, match="finite"):
        FingerAngles(np.full((1, 5, 3), np.nan), np.zeros((1, 5)))
    with pytest.raises(ValueError, match="3 instants of angles for 2 states"):
        hand_geometry(np.zeros((2, 11)), "right",
                      angles=FingerAngles(np.zeros((3, 5, 3)), np.zeros((3, 5))))


def _geom(name: str, roll_deg: float | None = None):
    pose = PAPER_POSES[name]
    st = pose_state(pose)
    if roll_deg is not None:
        st[0, 5] = math.radians(roll_deg)
    return hand_geometry(st, "right", angles=pose.angles())


def test_the_papers_poses_are_the_shapes_of_its_figures():
    assert set(TABLE_2) == {"SIDE_GRASP", "PALM_UP_GRASP", "PINCH_THUMB_RING"}
    assert {"OPEN_TOP", "OPEN_SIDE", "GRASP_TOP"} <= set(TABLE_1)
    # Fig. 8c: the thumb opposes (abducted toward the little finger) and meets the ring
    # finger, whose joints flex unequally; the other three fingers are straight
    pinch = PAPER_POSES["PINCH_THUMB_RING"]
    assert pinch.abduction[0] < 0.0
    assert len(set(pinch.flexion[3])) == 3 and pinch.flexion[3][1] > pinch.flexion[3][0]
    assert tip_gap(pinch, 3) < 0.005
    assert min(tip_gap(pinch, f) for f in (1, 2, 4)) > 0.03
    g = _geom("PINCH_THUMB_RING")
    assert g.extended[0].tolist() == [False, True, True, False, True]
    # Fig. 8a: the side grasp wraps a cup: the fingers bent at every joint, MCP and DIP less
    # than PIP, the thumb spread to the cup's other side, not extended, not touching them
    side = PAPER_POSES["SIDE_GRASP"]
    for mcp, pip, dip in side.flexion[1:]:
        assert 30.0 <= mcp < pip and dip < pip
    assert side.abduction[0] > 0.0 and min(tip_gap(side, f) for f in range(1, 5)) > 0.03
    g = _geom("SIDE_GRASP")
    assert not g.extended[0].any()
    assert g.normal[0] @ np.array([-1.0, 0.0, 0.0]) > 0.99   # on its side, palm to the left
    # Fig. 8b: a full fist, palm up, the thumb along the cup it grasps
    g = _geom("PALM_UP_GRASP")
    assert not g.extended[0, 1:].any() and g.grab[0] > 0.95
    assert g.normal[0][2] == pytest.approx(-math.cos(math.radians(170.0)))  # palm up, 170 deg
    assert not _geom("HALF_GRASP_UP").extended[0, 1:].any()
    assert _geom("OPEN_TOP").extended[0].all()


def test_every_pose_is_told_apart_from_the_others_of_its_palm_class():
    from gesture_bridge.evaluation import fusion_experiment as fe

    for name, pose in PAPER_POSES.items():
        hand = sim.hand_frames(pose_state(pose), np.zeros(1), angles=pose.angles())[0].hands[0]
        assert fe.palm_class(hand.palm_normal) == pose.palm
        theta_s = finger_features(hand)[0]
        assert fe.classify(theta_s, pose.palm) == name
        # one finger misread by more than the tolerance: no longer that pose (Fig. 8a)
        wrong = theta_s.copy()
        wrong[0] += math.radians(fe.FINGER_TOL_DEG + 5.0) * (1 if wrong[0] < 1.0 else -1)
        assert fe.classify(wrong, pose.palm) != name
