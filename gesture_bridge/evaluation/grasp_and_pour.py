"""The multi-Leap paper's grasp-and-pour (§4.2, Fig. 10), demonstrated by the performer's hand
before the paper's two simulated sensors, and taught as a task program (issue 12 item 6).

The performer's right hand (:func:`gesture_bridge.sources.performer.hand.hand_geometry`,
state: palm position, yaw, pitch, roll, and the fingers' joint angles: the paper's poses,
:mod:`gesture_bridge.sources.performer.paper_poses`) goes through :data:`KEYFRAMES`: from
each pose to the next in ``move`` s (a cosine ease in position, roll and joint angles), then holds
it ``hold`` s (the paper's pause on a key point, "normally bigger than 0.1 s"). Each sensor
sees it through the occlusion model (:class:`gesture_bridge.sources.performer.occlusion.
SensorModel`, in G with its calibration applied; ``side_error``, a rigid error of the side
sensor's calibration: its frames mapped by it), both fused on a 110 Hz tick
(:class:`~gesture_bridge.tracking.fusion.HandFusion`), the key points extracted
(:func:`gesture_bridge.control.demonstration.key_points`) and mapped onto Baxter's right arm
by eq. 2 (:data:`BAXTER_MAP`), and the program made
(:func:`gesture_bridge.control.demonstration.program_from_key_points`).

The truth of a key point is the pose held (its keyframe), mapped by the same eq. 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesture_bridge.control.demonstration import (
    KeyPoint,
    KeyPointConfig,
    TeachingMap,
    hand_rotation,
    key_points,
    program_from_key_points,
)
from gesture_bridge.control.program import Program
from gesture_bridge.sources.performer.hand import FingerAngles
from gesture_bridge.sources.performer.paper_poses import PAPER_POSES
from gesture_bridge.tracking.calibration import transform_frame
from gesture_bridge.tracking.cell import axis_rotation
from gesture_bridge.tracking.fusion import HandFusion

from . import two_sensors as sim

__all__ = ["BAXTER_MAP", "KEYFRAMES", "TASKS", "Keyframe", "Teaching", "demonstration",
           "teach"]

OPEN = PAPER_POSES["OPEN_SIDE"].angles()
"""The open hand's joint angles (the paper's locating gesture)."""
SIDE = PAPER_POSES["SIDE_GRASP"].angles()
"""The side grasp's joint angles (:data:`gesture_bridge.sources.performer.paper_poses.
PAPER_POSES`: the fingers wrap the cup)."""


@dataclass(frozen=True, slots=True)
class Keyframe:
    """A pose the hand moves to in ``move`` s and holds for ``hold`` s (G, m, degrees)."""

    task: str
    position: tuple[float, float, float]
    roll_deg: float
    fingers: FingerAngles
    """The fingers' joint angles (one instant)."""
    move: float
    hold: float
    gesture: str | None
    """What the paper's classifier should recognize there (None for the rest pose)."""


_AT = (0.0, 0.02, 0.17)
_UP = (0.0, 0.02, 0.22)

KEYFRAMES: tuple[Keyframe, ...] = (
    Keyframe("rest", (0.0, -0.04, 0.19), 0.0, OPEN, 0.0, 0.4, None),
    Keyframe("locate", _AT, 100.0, OPEN, 0.8, 0.4, "OPEN_SIDE"),
    Keyframe("grasp", _AT, 100.0, SIDE, 0.5, 0.4, "SIDE_GRASP"),
    Keyframe("lift", _UP, 100.0, SIDE, 0.7, 0.4, "SIDE_GRASP"),
    Keyframe("pour", _UP, 30.0, SIDE, 0.9, 0.5, "GRASP_TOP"),
    Keyframe("put down", _AT, 100.0, SIDE, 0.9, 0.4, "SIDE_GRASP"),
    Keyframe("release", _AT, 100.0, OPEN, 0.5, 0.5, "OPEN_SIDE"),
)
"""The demonstration: locating to the side of the cup (the palm rolled 100°, facing it, the
side sensor's good view), grasping it from the side, lifting it, pouring (a wrist roll of 70°
toward the bottom sensor, §4.2: "while slowly turning the cup to pour ... the fingers can be
better detected by S_B"), putting it down, letting go. (At 60° both sensors see the palm at
the same angle, and the fused grasp was rejected in 6 of 8 seeds; at 100° none of 8.)"""
TASKS: tuple[str, ...] = tuple(k.task for k in KEYFRAMES[1:])
"""The task names of the taught program, one per key point."""

G_TO_BAXTER = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
"""ᴿR_L: the demonstrator stands behind the robot, facing as it does: G's +y (away from the
user) is Baxter's +x (forward), G's +x (the user's right) Baxter's −y (its right)."""

HAND_TO_TOOL = np.eye(4)
HAND_TO_TOOL[:3, :3] = axis_rotation("y", math.radians(-80.0)) @ axis_rotation("z", math.pi / 2)
"""ᴴT_tool of :data:`BAXTER_MAP`: the tool turned −80° about the hand direction and a quarter
turn about its own z from the hand's frame, so that the side grasp (the palm rolled 100°) has
Baxter's gripper 20° from straight down, and every MOVE of the demonstration, on the straight
Cartesian paths the decoder plans, stays inside the right arm's joint limits and away from its
singularities from its home (found by planning the taught program: the hand's own axes,
identity, or a half turn about z, have the right wrist's w2 or w1 pass a limit on the way to
the side grasp, or the path meet a singularity)."""

BAXTER_MAP = TeachingMap.overlay((0.0, 0.02, 0.17), (0.65, -0.30, -0.10), G_TO_BAXTER,
                                 hand_to_tool=HAND_TO_TOOL)
"""Eq. 2 for the demonstration: T = R (Baxter's base), K = I, and the cup's place in the
demonstration workspace (:data:`KEYFRAMES`' locate point, G) laid onto a point in front of
Baxter's right gripper (B)."""


def _states(rate: float) -> tuple[np.ndarray, np.ndarray, FingerAngles,
                                   list[tuple[float, Keyframe]]]:
    """(times, states (F, 11), the fingers' joint angles (F instants), [(end of each hold,
    its keyframe)])."""
    rows: list[np.ndarray] = []
    ends: list[tuple[float, Keyframe]] = []

    def state(k: Keyframe) -> np.ndarray:
        s = np.zeros(11 + 20)
        s[0:3] = k.position
        s[5] = math.radians(k.roll_deg)
        s[6:11] = np.clip(k.fingers.curls()[0], 0.0, 1.0)
        s[11:26] = k.fingers.flexion[0].ravel()
        s[26:31] = k.fingers.abduction[0]
        return s

    prev = state(KEYFRAMES[0])
    for k in KEYFRAMES:
        goal = state(k)
        n_move = int(round(k.move * rate))
        for i in range(1, n_move + 1):
            w = 0.5 - 0.5 * math.cos(math.pi * i / n_move)
            rows.append(prev + w * (goal - prev))
        rows.extend(goal.copy() for _ in range(int(round(k.hold * rate))))
        ends.append((len(rows) / rate, k))
        prev = goal
    full = np.array(rows)
    fingers = FingerAngles(full[:, 11:26].reshape(-1, 5, 3), full[:, 26:31])
    return np.arange(len(rows)) / rate, full[:, :11], fingers, ends


@dataclass(frozen=True)
class Teaching:
    """One demonstration and what it taught."""

    points: list[KeyPoint]
    """The key points extracted from the fused hand."""
    truth: list[tuple[np.ndarray, np.ndarray]]
    """The tool pose of each held keyframe after the rest (ᴿp, ᴿR), by the same eq. 2."""
    program: Program
    frames: int
    """Frames of each sensor."""

    def errors(self) -> list[tuple[float, float]]:
        """(mm, deg) of each key point from its keyframe's truth (key points in order)."""
        out = []
        for kp, (pos, rot) in zip(self.points, self.truth, strict=False):
            r = kp.tool_rotation @ rot.T
            ang = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))))
            out.append((float(np.linalg.norm(kp.tool_position - pos)) * 1000.0, ang))
        return out


def demonstration(seed: int = 0, rate: float = 110.0, side_error: np.ndarray | None = None,
                  ) -> tuple[np.ndarray, dict, list[tuple[float, Keyframe]]]:
    """(times, {sensor: its frames in G}, [(end of hold, keyframe)]) of one demonstration."""
    from gesture_bridge.sources.performer.occlusion import OcclusionConfig, SensorModel

    times, states, fingers, ends = _states(rate)
    rng = np.random.default_rng(seed)
    cfg = OcclusionConfig(rate=rate)
    views = {name: SensorModel(t, cfg, rng=rng).frames(states, times, fingers)
             for name, t in sim.paper_sensors().items()}
    if side_error is not None:
        views["side"] = [transform_frame(f, side_error, "G") for f in views["side"]]
    return times, views, ends


def teach(seed: int = 0, *, side_error: np.ndarray | None = None,
          mapping: TeachingMap = BAXTER_MAP, arm: str = "right",
          config: KeyPointConfig | None = None) -> Teaching:
    """Demonstrate (:func:`demonstration`), fuse, extract the key points and make the program."""
    times, views, ends = demonstration(seed, side_error=side_error)
    fusion = HandFusion(sim.paper_sensors())
    points = key_points(views, times, fusion, mapping, config)
    truth = []
    for _, k in ends[1:]:
        st = np.zeros((1, 11))
        st[0, 0:3] = k.position
        st[0, 5] = math.radians(k.roll_deg)
        hand = sim.hand_frames(st, np.zeros(1), angles=k.fingers)[0].hands[0]
        truth.append(mapping.to_robot(np.asarray(k.position), hand_rotation(hand)))
    program = program_from_key_points(points, arm=arm, name="grasp_and_pour", robot="baxter",
                                      tasks=TASKS)
    return Teaching(points, truth, program, len(times))
