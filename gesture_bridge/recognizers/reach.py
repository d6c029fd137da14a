"""Reach: an arm held out towards this robot's sensor, the head → hand half-line meeting its sphere.

The multi-robot paper (../shared/papers/multi-robot-selection-reaching.md, §III.C,
Fig. 3) classifies a gesture as reaching when the line through the head and hand
joints meets a sphere centred on the Kinect; we use the half-line from the head
through the hand so that a sensor behind the person never counts
(:func:`gesture_bridge.cell.geometry.reach_score`). The frames are in the sensor's own
frame (or any frame with the sensor at ``sensor``, the origin by default: Kinect camera
space and the default calibration's G both are): only distances to the sensor matter,
so no shared frame is needed.

One arm reaches on a frame when:

- its shoulder, elbow and hand and the head are tracked (a joint lost for at most
  :data:`~.posture.JOINT_MEMORY` keeps its last position, as for postures);
- it is extended: ``|hand − shoulder| ≥ extension · (|elbow − shoulder| + |hand − elbow|)``
  (default 0.8: a straight arm is ~0.97 with the hand's own flexion, a hand at the chest
  below 0.6);
- it is raised: the angle between shoulder → hand and the torso's downward line
  (neck → mid-hip) is at least ``min_raise`` (default 45°): an extended arm hanging at
  the side is not reaching, whatever the line through it meets;
- the half-line meets the sphere of ``radius`` (default 1 m) around ``sensor``;
- its hand is still: speed ≤ ``max_speed`` (default 0.3 m/s), the least-squares slope
  of the hand's tracked positions over the last :data:`STILL_WINDOW` (0.3 s, at least
  :data:`STILL_MIN_SAMPLES` of them spanning half of it; unknown otherwise). Not the
  posture recognizer's two-point estimate over 0.15 s: with a Kinect's hand joint noise
  (σ ≈ 15-20 mm per axis, more than the 10 mm the posture gate was sized for) two points
  0.15 s apart give ~0.3 m/s of speed from noise alone, where the slope of 9 samples over
  0.3 s gives ~0.1 m/s (σ_v = σ·√(12 / (N·T²)) per axis).

Either arm (``arm: any``, the default) or one. The gesture's raw match is True when an
allowed arm reaches, False when no arm does and every allowed arm's inputs are known,
else None (:mod:`.debounce` rides unknowns out for the grace time). Debouncing is
:class:`~.debounce.ExclusiveGroup`'s (one group for the kind's gestures), hold 0.5 s by
default (the kind's, "held still"). Events are body events whose ``side`` is the arm
(the reaching arm with the smaller score when both do) and whose confidence is the
lowest tracker confidence of that arm's joints and the head.

Score. On each ``start`` and ``hold`` the recognizer records the gesture's score: the
median of the per-frame scores (m, distance from the sensor to the half-line) of the
last ``hold`` seconds of reaching frames, robust to a frame of noise; :meth:`ReachRecognizer.score`
returns it. That is what a robot agent broadcasts to the election.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..cell.geometry import DEFAULT_REACH_RADIUS, reach_score
from ..frames import LAYOUTS, BodyFrame
from .debounce import PROGRESS, START, ExclusiveGroup, Timing
from .events import GestureEvent, stop_first
from .hand_pose import HandSide
from .posture import JOINT_MEMORY, Points, _JointMemory

__all__ = ["ARM_JOINTS", "DEFAULT_REACH_TIMING", "STILL_MIN_SAMPLES", "STILL_WINDOW",
           "ArmJoints", "HandSpeeds", "ReachRecognizer", "ReachSpec", "arm_joints"]

STILL_WINDOW = 0.3
"""Window (s) of the hands' least-squares speed estimate."""
STILL_MIN_SAMPLES = 5
"""Fewest tracked samples (spanning half the window) the speed is estimated from."""

DEFAULT_REACH_TIMING = Timing(hold=0.5, release=0.2, grace=0.3, hold_period=0.1)
"""A reach is held still for 0.5 s (issue 13); released after 0.2 s off."""

ARM_JOINTS = ("shoulder", "elbow", "hand")


@dataclass(frozen=True, slots=True)
class ArmJoints:
    """Joint indices of one layout: head, neck, the hips and each arm's (shoulder, elbow, hand)."""

    head: int
    neck: int
    hips: tuple[int, int]
    arms: dict[str, tuple[int, int, int]]


def arm_joints(layout: str) -> ArmJoints:
    """The joints reach and point read, in ``layout`` (the hand, or the wrist where a layout
    has no hand joint)."""
    names = LAYOUTS[layout]
    probe = BodyFrame(0.0, layout, np.zeros((len(names), 3)), np.zeros(len(names)))

    def idx(*candidates: str) -> int:
        for c in candidates:
            try:
                return probe.index(c)
            except (KeyError, ValueError):
                continue
        raise ValueError(f"layout {layout} has none of {candidates}")

    arms = {side: (idx(f"{side}_shoulder"), idx(f"{side}_elbow"),
                   idx(f"{side}_hand", f"{side}_wrist")) for side in ("left", "right")}
    return ArmJoints(head=idx("head"), neck=idx("neck"),
                     hips=(idx("left_hip"), idx("right_hip")), arms=arms)


@dataclass(frozen=True, slots=True)
class ReachSpec:
    """One reach gesture (see the module docstring)."""

    name: str
    arm: HandSide = "any"
    radius: float = DEFAULT_REACH_RADIUS
    """Sphere radius around the sensor, m."""
    sensor: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The sensor's position in the frames' coordinates, m."""
    extension: float = 0.8
    min_raise: float = math.radians(45.0)
    max_speed: float | None = 0.3
    timing: Timing = field(default_factory=lambda: DEFAULT_REACH_TIMING)
    stop: bool = False

    @property
    def sides(self) -> tuple[str, ...]:
        return ("left", "right") if self.arm == "any" else (self.arm,)


def _sub(a: list[float], b: list[float]) -> tuple[float, float, float]:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def extended_and_raised(P: Points, joints: ArmJoints, side: str, extension: float,
                        min_raise: float | None) -> bool | None:
    """Is ``side``'s arm extended (and raised, when ``min_raise`` is given)? None: unknown."""
    s_i, e_i, h_i = joints.arms[side]
    s, e, h = P[s_i], P[e_i], P[h_i]
    if s is None or e is None or h is None:
        return None
    sh = _sub(h, s)
    reach = _norm(sh)
    chain = _norm(_sub(e, s)) + _norm(_sub(h, e))
    if chain <= 0.0 or reach < extension * chain:
        return False
    if min_raise is None:
        return True
    n, hl, hr = P[joints.neck], P[joints.hips[0]], P[joints.hips[1]]
    if n is None or hl is None or hr is None:
        return None
    down = (0.5 * (hl[0] + hr[0]) - n[0], 0.5 * (hl[1] + hr[1]) - n[1],
            0.5 * (hl[2] + hr[2]) - n[2])
    dn = _norm(down)
    if dn <= 0.0 or reach <= 0.0:
        return None
    c = (sh[0] * down[0] + sh[1] * down[1] + sh[2] * down[2]) / (reach * dn)
    return math.acos(max(-1.0, min(1.0, c))) >= min_raise


class HandSpeeds:
    """Least-squares speed (m/s) of some slots over the last :data:`STILL_WINDOW`.

    ``speed[k]`` is ``|v|`` of the straight-line fit ``p(t) ≈ p₀ + v t`` to the slot's
    tracked samples of the window; None with too few samples. A slot lost for at most
    :data:`~.posture.JOINT_MEMORY` keeps its last speed.
    """

    __slots__ = ("hist", "slots", "speed")

    def __init__(self, slots: Sequence[int]) -> None:
        self.slots = list(slots)
        self.hist: dict[int, deque[tuple[float, float, float, float]]] = {
            k: deque() for k in self.slots}
        self.speed: dict[int, float | None] = dict.fromkeys(self.slots)

    def update(self, P: Points, t: float) -> None:
        for k in self.slots:
            h = self.hist[k]
            while h and h[0][0] < t - STILL_WINDOW - 1e-9:
                h.popleft()
            p = P[k]
            if p is None:
                if not h or t - h[-1][0] > JOINT_MEMORY + 1e-9:
                    self.speed[k] = None
                continue
            h.append((t, p[0], p[1], p[2]))
            if len(h) < STILL_MIN_SAMPLES or h[-1][0] - h[0][0] < STILL_WINDOW / 2:
                self.speed[k] = None
                continue
            n = len(h)
            t0 = h[0][0]
            st = sx = sy = sz = stt = sxt = syt = szt = 0.0
            for tt, x, y, z in h:  # one pass, times relative to the oldest sample
                tt -= t0
                st += tt
                sx += x
                sy += y
                sz += z
                stt += tt * tt
                sxt += tt * x
                syt += tt * y
                szt += tt * z
            den = n * stt - st * st
            vx, vy, vz = n * sxt - st * sx, n * syt - st * sy, n * szt - st * sz
            self.speed[k] = math.sqrt(vx * vx + vy * vy + vz * vz) / den

    def still(self, k: int, max_speed: float | None) -> bool | None:
        """Joint ``k`` no faster than ``max_speed`` (True without one); None: its speed is
        not known yet."""
        if max_speed is None:
            return True
        v = self.speed[k]
        return None if v is None else v <= max_speed


class _Layout:
    """Per-layout joints, the stillness estimator over the hands and the dropout memory."""

    __slots__ = ("joints", "memory", "slots", "speeds")

    def __init__(self, layout: str) -> None:
        self.joints = arm_joints(layout)
        self.slots: list[int] = sorted({self.joints.head, self.joints.neck, *self.joints.hips,
                             *(i for arm in self.joints.arms.values() for i in arm)})
        self.memory = _JointMemory(len(LAYOUTS[layout]))
        self.speeds = HandSpeeds([arm[2] for arm in self.joints.arms.values()])


class ArmFrames:
    """The frame intake of a recognizer of arm gestures (reach, point_side): frames in time
    order only (an older one is dropped), per layout its joints, each frame's tracked
    joints with dropouts filled from the memory, and the hands' speeds updated."""

    __slots__ = ("_last_t", "_layouts")

    def __init__(self) -> None:
        self._layouts: dict[str, _Layout] = {}
        self._last_t = -math.inf

    @property
    def last_t(self) -> float:
        """The timestamp of the last frame taken (-inf before the first)."""
        return self._last_t

    def take(self, frame: BodyFrame) -> tuple[_Layout, Points, np.ndarray] | None:
        """``(layout state, points, confidences)`` of ``frame``; None for a frame older
        than the last one taken."""
        t = frame.timestamp
        if t < self._last_t:
            return None
        self._last_t = t
        lay = self._layouts.get(frame.layout)
        if lay is None:
            lay = self._layouts[frame.layout] = _Layout(frame.layout)
        P, conf = frame_points(frame, lay.slots)
        lay.speeds.update(P, t)
        lay.memory.fill(P, t)
        return lay, P, conf


def frame_points(frame: BodyFrame, slots: Sequence[int]) -> tuple[Points, np.ndarray]:
    """The tracked joints of ``frame`` at ``slots`` as lists (None: not tracked), and the
    confidences; other rows None."""
    P: Points = [None] * len(frame.joints)
    C = frame.confidence
    rows = frame.joints[slots].tolist()
    conf = C[slots].tolist()
    for k, p, c in zip(slots, rows, conf, strict=True):
        if c > 0.0 and math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2]):
            P[k] = p
    return P, C


class ReachRecognizer:
    """Recognizes a vocabulary's reach gestures (one exclusive group). Pure and incremental."""

    modality = "body"

    def __init__(self, specs: Sequence[ReachSpec]) -> None:
        self.specs = tuple(specs)
        self.gestures = tuple(s.name for s in self.specs)
        self._stops = [s.stop for s in self.specs]
        self._sensor = [tuple(float(c) for c in s.sensor) for s in self.specs]
        self.reset()

    def reset(self) -> None:
        self._group = ExclusiveGroup([s.timing for s in self.specs], self._stops)
        self._frames = ArmFrames()
        self._history: list[deque[tuple[float, float]]] = [deque() for _ in self.specs]
        self._scores: list[float | None] = [None] * len(self.specs)
        self._side: list[str | None] = [None] * len(self.specs)

    def score(self, gesture: str) -> float | None:
        """The score (m) recorded at ``gesture``'s last start/hold: the median distance of
        its last ``hold`` seconds of reaching frames. None before its first start."""
        return self._scores[self.gestures.index(gesture)]

    def current_score(self, gesture: str) -> float | None:
        """The score (m) of the last frame fed: the median distance over the current run of
        reaching frames (at most ``hold`` seconds of it), None when that frame did not
        reach (or its inputs were unknown). What an agent reports for every frame it sees
        (:meth:`gesture_bridge.cell.election.CellAgent.on_skeleton`)."""
        i = self.gestures.index(gesture)
        h = self._history[i]
        if not h or h[-1][0] != self._frames.last_t:
            return None
        return statistics.median(d for _, d in h)

    def arm_score(self, spec: ReachSpec, sensor: tuple[float, float, float], P: Points,
                  joints: ArmJoints, side: str, speeds: HandSpeeds) -> float | None | bool:
        """``side``'s score on this frame (a float), False if it does not reach, None: unknown."""
        ok = extended_and_raised(P, joints, side, spec.extension, spec.min_raise)
        if ok is not True:
            return ok
        head, hand = P[joints.head], P[joints.arms[side][2]]
        if head is None or hand is None:
            return None
        sx, sy, sz = sensor
        d = reach_score((head[0] - sx, head[1] - sy, head[2] - sz),
                        (hand[0] - sx, hand[1] - sy, hand[2] - sz), spec.radius)
        if d is None:
            return False
        still = speeds.still(joints.arms[side][2], spec.max_speed)
        return d if still else still

    def feed(self, frame: BodyFrame) -> list[GestureEvent]:
        """Consume one body frame; return its events, stop events first."""
        taken = self._frames.take(frame)
        if taken is None:
            return []
        lay, P, conf = taken
        t = frame.timestamp
        raws: list[bool | None] = []
        for i, spec in enumerate(self.specs):
            best: tuple[float, str] | None = None
            unknown = False
            for side in spec.sides:
                s = self.arm_score(spec, self._sensor[i], P, lay.joints, side, lay.speeds)
                if s is None:
                    unknown = True
                elif s is not False and (best is None or s < best[0]):
                    best = (float(s), side)
            if best is not None:
                h = self._history[i]
                h.append((t, best[0]))
                while h and h[0][0] < t - spec.timing.hold - 1e-9:
                    h.popleft()
                raws.append(True)
                self._side[i] = best[1]
            else:
                self._history[i].clear()
                raws.append(None if unknown else False)
        decisions = self._group.step(raws, t)
        if not decisions:
            return []
        events = []
        for i, phase in decisions:
            side = self._side[i]
            if phase != PROGRESS and self._history[i]:
                self._scores[i] = statistics.median(d for _, d in self._history[i])
            elif phase == START:
                self._scores[i] = None
            c = 1.0
            if side is not None:
                rows = (lay.joints.head, *lay.joints.arms[side])
                c = min(float(conf[k]) for k in rows)
            events.append(GestureEvent(
                gesture=self.gestures[i], phase=phase, t=t, arrival_ns=frame.arrival_ns,
                modality="body", side=side, confidence=max(0.0, min(1.0, c)),
                is_stop=self._stops[i],
                progress=self._group.fraction(i) if phase == PROGRESS else None))
        return stop_first(events)
