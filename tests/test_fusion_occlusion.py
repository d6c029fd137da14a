"""What one hand sensor sees of the performer's hand (gesture_bridge.sources.performer.
occlusion): the paper's finger occlusion and palm occlusion, the SDK's guess for a finger it
cannot see, and the grasp poses of Table 2 classified from θ_s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_bridge.evaluation import fusion_experiment as fe
from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.sources.performer.hand import FingerAngles, hand_geometry
from gesture_bridge.sources.performer.occlusion import (
    OcclusionConfig,
    SensorModel,
    visible_fraction,
)
from gesture_bridge.sources.performer.paper_poses import PAPER_POSES, pose_state
from gesture_bridge.tracking.fusion import finger_features

SENSORS = sim.paper_sensors()


def _state(curls, roll_deg: float) -> np.ndarray:
    st = np.zeros((1, 11))
    st[0, 2] = 0.2
    st[0, 5] = math.radians(roll_deg)
    st[0, 6:11] = curls
    return st


def _seen(curls, roll_deg: float, sensor: str) -> np.ndarray:
    return visible_fraction(hand_geometry(_state(curls, roll_deg), "right"), SENSORS[sensor])[0]


def test_a_flat_hand_facing_a_sensor_is_seen_whole():
    assert _seen([0.05, 0, 0, 0, 0], 0.0, "bottom").tolist() == [1.0] * 5
    assert _seen([0.05, 0, 0, 0, 0], 120.0, "side").tolist() == [1.0] * 5


def test_a_fist_turned_palm_up_is_hidden_from_the_bottom_by_the_palm():
    # palm occlusion (§2.1): the curled fingers are behind the back of the hand
    assert _seen([0.8, 0.95, 0.95, 0.95, 0.95], 180.0, "bottom").tolist() == [0.0] * 5
    assert _seen([0.8, 0.95, 0.95, 0.95, 0.95], 0.0, "bottom").min() >= 2 / 3


def test_a_hand_turned_on_its_side_hides_fingers_behind_one_another_from_the_bottom():
    # finger occlusion (§2.1): thumb up, the little finger below hides the index and middle;
    # the side sensor (120 deg) sees them
    bottom = _seen([0.6] * 5, 90.0, "bottom")
    side = _seen([0.6] * 5, 90.0, "side")
    assert bottom[1] == 0.0 and bottom[2] == 0.0 and bottom[4] == 1.0
    assert side[1] == 1.0 and side[2] == 1.0


def test_a_finger_the_sensor_loses_drifts_toward_the_sdks_guess():
    cfg = OcclusionConfig(noise_deg=0.0, noise_deg_90=0.0, jitter_deg=0.0, joint_noise=0.0)
    n = 110
    states = np.repeat(_state([0.8, 0.95, 0.95, 0.95, 0.95], 180.0), n, axis=0)
    states[0, 5] = 0.0  # seen once, palm down, then turned palm up: lost at once
    reported, tracked, _ = SensorModel(SENSORS["bottom"], cfg).observe(states)
    assert tracked[0].all() and not tracked[1:].any()
    prior = np.asarray(cfg.prior_curl)
    # first-order toward the prior (none of fingers 2-5 in sight) from the last seen curl
    expected = prior + (states[0, 6:11] - prior) * math.exp(-(n - 1) / (cfg.rate * cfg.tau))
    assert reported[-1, 6:11] == pytest.approx(expected, abs=0.01)


def test_hidden_fingers_are_guessed_from_the_fingers_the_sensor_sees():
    # a side grasp (hand on its side) seen from below: the little finger hides the index
    # and middle, which the SDK's hand model moves with the ring and little fingers it sees
    cfg = OcclusionConfig(noise_deg=0.0, noise_deg_90=0.0, jitter_deg=0.0, joint_noise=0.0)
    states = np.repeat(_state([0.55, 0.6, 0.6, 0.6, 0.6], 90.0), 110, axis=0)
    states[:20, 6:11] = 0.0   # open while in sight, then closed
    states[:20, 5] = 0.0
    reported, tracked, _ = SensorModel(SENSORS["bottom"], cfg).observe(states)
    assert not tracked[-1, 1] and tracked[-1, 4]
    assert reported[-1, 7] == pytest.approx(0.6, abs=0.05)
    uncoupled = OcclusionConfig(noise_deg=0.0, noise_deg_90=0.0, jitter_deg=0.0,
                                joint_noise=0.0, coupled_fingers=False)
    alone, _, _ = SensorModel(SENSORS["bottom"], uncoupled).observe(states)
    assert alone[-1, 7] == pytest.approx(uncoupled.prior_curl[1], abs=0.05)


def test_the_sdk_reports_a_hidden_curled_thumb_extended_as_in_fig_8a():
    cfg = OcclusionConfig(noise_deg=0.0, noise_deg_90=0.0, jitter_deg=0.0, joint_noise=0.0)
    states = np.repeat(_state([0.85, 0.05, 0.05, 0.75, 0.05], 150.0), 60, axis=0)
    states[:, 6] = np.linspace(0.05, 0.85, 60)  # the thumb curls while the bottom cannot see it
    frames = SensorModel(SENSORS["bottom"], cfg).frames(states, np.arange(60) / cfg.rate)
    assert frames[-1].hands[0].fingers[0].extended       # flags from the corrupted geometry
    side = SensorModel(SENSORS["side"], cfg).frames(states, np.arange(60) / cfg.rate)
    assert not side[-1].hands[0].fingers[0].extended


def test_the_papers_palm_up_grasp_is_hidden_from_the_bottom_and_seen_from_the_side():
    # the geometry of Fig. 8b: palm up (170 deg), the curled fingers lie above the palm,
    # which stands between them and the bottom sensor; the side sensor, 120 deg round,
    # looks into the palm at 50 deg and sees the little, ring and middle fingers past the
    # thumb, and of the index, behind them, only its knuckle (finger occlusion)
    pose = PAPER_POSES["PALM_UP_GRASP"]
    geom = hand_geometry(pose_state(pose), "right", angles=pose.angles())
    bottom = visible_fraction(geom, SENSORS["bottom"])[0]
    side = visible_fraction(geom, SENSORS["side"])[0]
    assert bottom[1:].tolist() == [0.0] * 4
    assert side[2:].min() >= 0.5 and side[4] == 1.0 and 0.0 < side[1] < 0.5
    # the rays: from the bottom sensor every curled fingertip is behind the palm's plane
    tips = geom.joints[0, 1:, 3]
    origin = SENSORS["bottom"][:3, 3]
    n = geom.normal[0]
    assert np.all((tips - geom.palm[0]) @ n > 0.0) and (origin - geom.palm[0]) @ n < 0.0


def test_the_sdk_guesses_every_joint_of_a_hidden_finger():
    # per joint: the reported hand of a pinch seen from below has the hidden ring finger's
    # three joints guessed from the straight fingers it sees (the four move together in
    # the SDK's model): all three drift to ~0, not a curl spread over them
    cfg = OcclusionConfig(noise_deg=0.0, noise_deg_90=0.0, jitter_deg=0.0, joint_noise=0.0)
    pose = PAPER_POSES["PINCH_THUMB_RING"]
    open_ = PAPER_POSES["OPEN_TOP"].angles().repeat(20)
    n = 220
    angles = FingerAngles(np.concatenate((open_.flexion, pose.angles().repeat(n - 20).flexion)),
                          np.concatenate((open_.abduction,
                                          pose.angles().repeat(n - 20).abduction)))
    states = np.repeat(pose_state(pose), n, axis=0)
    states[:20, 5] = 0.0
    reported, tracked, _ = SensorModel(SENSORS["bottom"], cfg).observe_angles(states, angles)
    assert tracked[0].all() and not tracked[-1, 3] and tracked[-1, 1]
    assert np.degrees(np.abs(reported.flexion[-1, 3])).max() < 2.0
    side, seen, _ = SensorModel(SENSORS["side"], cfg).observe_angles(states, angles)
    assert seen[-1, 3]
    assert side.flexion[-1, 3] == pytest.approx(angles.flexion[-1, 3], abs=1e-12)
    # the side grasp seen from below: the index and middle, hidden behind the little finger,
    # get the mean of the ring and little fingers' angles joint by joint (the wrap's larger
    # PIP than MCP), not one curl spread evenly over the joints
    grasp = PAPER_POSES["SIDE_GRASP"]
    st = np.repeat(pose_state(grasp), n, axis=0)
    held = grasp.angles().repeat(n)
    low, tr, _ = SensorModel(SENSORS["bottom"], cfg).observe_angles(st, held)
    assert not tr[-1, 1] and not tr[-1, 2] and tr[-1, 3] and tr[-1, 4]
    expected = held.flexion[-1, 3:5].mean(axis=0)
    for finger in (1, 2):
        assert low.flexion[-1, finger] == pytest.approx(expected, abs=math.radians(0.5))
    assert low.flexion[-1, 1, 1] > low.flexion[-1, 1, 0] + math.radians(8.0)


@pytest.mark.parametrize("name", list(fe.POSES))
def test_each_pose_is_classified_as_itself_and_far_from_every_pose_is_rejected(name):
    pose = fe.POSES[name]
    hand = sim.hand_frames(pose_state(pose), np.zeros(1), angles=pose.angles())[0].hands[0]
    assert fe.palm_class(hand.palm_normal) == pose.palm
    assert fe.classify(finger_features(hand)[0], pose.palm) == name
    assert fe.classify(np.full(5, 6.0), pose.palm) is None
