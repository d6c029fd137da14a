"""Point left / point right: a forearm held out sideways (the multi-robot paper, §III.C, Fig. 4).

The paper classifies the elbow → hand line by its angle α to the Kinect's x axis:
within ±40° of one side or the other, with the angles to the y and z axes both in
50°-130° (:func:`gesture_bridge.cell.geometry.point_side`). "Left" is the person's
left; which way that is depends on ``reference``:

- ``sensor`` (the default, the paper's): the lateral axis of the frame as a person facing
  the sensor sees it: −x in Kinect camera space (``frame_id`` ``"kinect"``: +x is the
  sensor's left, the person's right), +x in G (the default calibration's G, +z up, a
  person facing the sensor, as the performer and
  :data:`~gesture_bridge.tracking.calibration.KINECT_TO_G` have it);
- ``body``: the person's own left, the horizontal part (about the frame's up: +y in
  camera space, +z in G) of right shoulder → left shoulder; the same whichever way the
  person faces.

One arm points ``direction`` on a frame when its elbow and hand are tracked (with the
posture recognizer's dropout memory), elbow → hand is at least ``min_length`` (default
0.15 m) long and within ``within`` (default 40°) of that side, the arm is extended
(``extension``, default 0.8, as for reach: a forearm across the belly is no pointing) and,
when ``max_speed`` is given, the hand is that still.

Which arm (``arm``): ``same`` (the default, the paper's rule, which is per arm: the left
arm points left, the right arm right, so each side is made with the arm on that side),
``any`` (either arm, across the body too) or ``left``/``right``. ``same`` matters on real
data: in tests/data/kinect_v2/Ges03_drawlines.csv a right arm drawing a line sweeps across
the body, straight and slowing to turn, within 31° of the person's left for 0.3 s; with
``any`` that is a point left. Debouncing,
event side (the pointing arm) and confidence as for :mod:`.reach`; default timing hold
0.3 s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..cell.geometry import DEFAULT_POINT_ANGLE, point_side
from ..frames import BodyFrame
from .debounce import PROGRESS, ExclusiveGroup, Timing
from .events import GestureEvent, stop_first
from .posture import Points
from .reach import ArmFrames, ArmJoints, extended_and_raised

__all__ = ["ARM_RULES", "DEFAULT_POINT_TIMING", "REFERENCES", "PointSideRecognizer",
           "PointSideSpec", "person_left"]

DEFAULT_POINT_TIMING = Timing(hold=0.3, release=0.2, grace=0.3, hold_period=0.1)
REFERENCES: tuple[str, ...] = ("sensor", "body")
Reference = Literal["sensor", "body"]
ArmRule = Literal["same", "any", "left", "right"]
ARM_RULES: tuple[str, ...] = ("same", "any", "left", "right")
_MIN_SEGMENT = 0.15


@dataclass(frozen=True, slots=True)
class PointSideSpec:
    """One point-left or point-right gesture (see the module docstring)."""

    name: str
    direction: Literal["left", "right"]
    arm: ArmRule = "same"
    within: float = DEFAULT_POINT_ANGLE
    reference: Reference = "sensor"
    min_length: float = _MIN_SEGMENT
    extension: float = 0.8
    max_speed: float | None = None
    timing: Timing = field(default_factory=lambda: DEFAULT_POINT_TIMING)
    stop: bool = False

    @property
    def sides(self) -> tuple[str, ...]:
        if self.arm == "same":
            return (self.direction,)
        return ("left", "right") if self.arm == "any" else (self.arm,)


def _up(frame_id: str) -> np.ndarray:
    return np.array([0.0, 1.0, 0.0]) if frame_id == "kinect" else np.array([0.0, 0.0, 1.0])


def person_left(frame_id: str, reference: str, P: Points, joints: ArmJoints
                ) -> np.ndarray | None:
    """The person's left (unit vector) in the frame's coordinates; None: unknown."""
    if reference == "sensor":
        return np.array([-1.0, 0.0, 0.0]) if frame_id == "kinect" else np.array([1.0, 0.0, 0.0])
    ls, rs = P[joints.arms["left"][0]], P[joints.arms["right"][0]]
    if ls is None or rs is None:
        return None
    v = np.subtract(ls, rs)
    up = _up(frame_id)
    v = v - (v @ up) * up
    n = float(np.linalg.norm(v))
    return v / n if n > 0.05 else None


class PointSideRecognizer:
    """Recognizes a vocabulary's point-left/point-right gestures (one exclusive group)."""

    modality = "body"

    def __init__(self, specs: Sequence[PointSideSpec]) -> None:
        self.specs = tuple(specs)
        self.gestures = tuple(s.name for s in self.specs)
        self._stops = [s.stop for s in self.specs]
        self.reset()

    def reset(self) -> None:
        self._group = ExclusiveGroup([s.timing for s in self.specs], self._stops)
        self._frames = ArmFrames()
        self._side: list[str | None] = [None] * len(self.specs)

    def arm_points(self, spec: PointSideSpec, left: np.ndarray | None, P: Points,
                   joints: ArmJoints, side: str, speeds) -> bool | None:
        """Does ``side``'s arm point ``spec.direction`` on this frame? None: unknown."""
        ext = extended_and_raised(P, joints, side, spec.extension, None)
        if ext is not True:
            return ext
        _, e_i, h_i = joints.arms[side]
        e, h = P[e_i], P[h_i]
        if e is None or h is None or left is None:
            return None
        if math.dist(e, h) < spec.min_length:
            return False
        if point_side(e, h, spec.within, left) != spec.direction:
            return False
        return speeds.still(h_i, spec.max_speed)

    def feed(self, frame: BodyFrame) -> list[GestureEvent]:
        """Consume one body frame; return its events, stop events first."""
        taken = self._frames.take(frame)
        if taken is None:
            return []
        lay, P, conf = taken
        t = frame.timestamp
        raws: list[bool | None] = []
        lefts: dict[str, np.ndarray | None] = {}
        for i, spec in enumerate(self.specs):
            if spec.reference not in lefts:
                lefts[spec.reference] = person_left(frame.frame_id, spec.reference, P,
                                                    lay.joints)
            raw: bool | None = False
            for side in spec.sides:
                r = self.arm_points(spec, lefts[spec.reference], P, lay.joints, side,
                                    lay.speeds)
                if r is True:
                    raw = True
                    self._side[i] = side
                    break
                if r is None:
                    raw = None
            raws.append(raw)
        decisions = self._group.step(raws, t)
        if not decisions:
            return []
        events = []
        for i, phase in decisions:
            side = self._side[i]
            c = 1.0
            if side is not None:
                c = min(float(conf[k]) for k in lay.joints.arms[side])
            events.append(GestureEvent(
                gesture=self.gestures[i], phase=phase, t=t, arrival_ns=frame.arrival_ns,
                modality="body", side=side, confidence=max(0.0, min(1.0, c)),
                is_stop=self._stops[i],
                progress=self._group.fraction(i) if phase == PROGRESS else None))
        return stop_first(events)
