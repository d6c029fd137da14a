"""Teaching by demonstration: key points of the fused hand, mapped into the robot's frame by
the multi-Leap paper's eq. 2, and the task program they make (issue 12 item 6; the paper's
§2.4 and §3.2, ../shared/papers/multi-leapmotion-fusion.md; reading notes 1.1 d, f, 1.3).

Pure and incremental like :class:`~gesture_bridge.tracking.fusion.HandFusion`: fused frames
and the caller's clock in, :class:`KeyPoint` values out; nothing here sleeps, reads a clock or
does I/O, and nothing imports the decoder's kinematics.

**Eq. 2** (:class:`TeachingMap`): ᴸT_R = K · ᵀT_I⁻¹ · ᵀT_R, with L the demonstrator's
manipulation frame, R the robot's, T the teaching frame shown on screen that joins them. The
paper defines neither I nor K. Read here (the reading notes' suggestion, 1.3):

- **I is L**: ᵀT_I is ᵀT_L, the demonstrator's frame in the teaching frame. L is G of the
  hand sensors (where the fused hand is), R the robot base B; T is any frame both are placed
  in (:meth:`TeachingMap.overlay` takes T = R and lays a point of the demonstration
  workspace onto a point of the robot's);
- **K = diag(k, k, k, 1)**, a uniform scale of the demonstration workspace: k demonstrator
  metres per robot metre (k = 2: a hand moving 20 cm moves the tool 10 cm). It multiplies
  on the left, in L's coordinates, so it scales about L's origin; ᴸT_R then maps robot
  coordinates to demonstrator ones, and a hand point goes the other way, by its inverse:
  ``p_R = (ᴸT_R)⁻¹ p_L = ᵀT_R⁻¹ · ᵀT_L · K⁻¹ · p_L``. K has no rotation: on an
  orientation, ᴸT_R's rotation part is the rigid ᵀT_L⁻¹ ᵀT_R (a scaled rotation is no
  rotation), so ``ᴿR_H = (ᵀT_R⁻¹ ᵀT_L)_R · ᴸR_H``.

The hand's frame H: origin the palm centre, z the palm normal n (made ⟂ d), y the hand
direction d (palm → fingers), x = d × n. The tool pose is ᴿT_tool = ᴿT_H · ᴴT_tool, with
``hand_to_tool`` ᴴT_tool (default identity: the gripper's approach axis z along the palm
normal, as the paper's Table 1 maps a hand to its gripper, palm facing the object; its jaws
closing along d, fingers against thumb). So a flat hand, palm down, is the tool pointing
down: today's MOVE without an orientation.

**Key points** (:class:`KeyPointExtractor`): §3.2, "the critical information are the gestures
and positions on an array of key points. The hand naturally has a short pause (normally
bigger than 0.1 s) on these key points ... after an action is finished". An element action
of the fused hand is stable → dynamic → stable, and its end is a key point:

- the fingers' element actions are the fusion's (its public output): a fused element action
  of a finger's θ_s (:attr:`HandFusion.actions <gesture_bridge.tracking.fusion.HandFusion.
  actions>`: it starts when the first sensor leaves STABLE and ends when the last returns,
  Fig. 7b) makes the hand dynamic when it changed the fused value by ``finger_change_deg``
  (10°) or more (a sensor's status flickering for a frame in a hold changes nothing); and
  no key point is taken while any feature of either sensor is not STABLE
  (:meth:`HandFusion.statuses <gesture_bridge.tracking.fusion.HandFusion.statuses>`), i.e.
  while a fused action is under way;
- *extended here*: the palm's. A lift or a pour moves the palm with the fingers still, so
  the paper's finger features never see it. The palm's speed and turn rate are measured
  over the last ``dwell`` s (the paper's pause, 0.1 s), as the change between the means of
  its older and newer halves (positions' mean; orientations' chordal mean, the rotation
  nearest their sum), which averages the noise of single frames out; the palm moves above
  ``move_mm_s`` or ``move_deg_s`` (20 mm/s, 20°/s) and pauses below ``pause_mm_s`` and
  ``pause_deg_s`` (5 mm/s, 5°/s), in between neither (a hysteresis: a slow start of a
  motion is no pause, the slow end of one is not yet its key point). Speeds, not the
  fingers' 5-frame variance: they do not depend on the frame rate, and a pour slower than
  the ~130°/s that 0.0008 rad² in 5 frames at 110 Hz allows still counts as motion; and a
  hand moving slower than 20 mm/s and 20°/s throughout is no action;
- the hand is dynamic when either is; when it pauses again (the fingers STABLE and the palm
  pausing over a ``dwell``), the key point is taken: the palm pose averaged over that
  dwell, mapped by eq. 2, and the **gesture** recognized on the fused θ_s averaged over it
  (``recognize``, default :func:`paper_gesture`: the pose of vocabularies/paper_grasps.yaml
  whose every finger's flexion range holds it, palm facing its way, or none; what
  ``tools/eval_fusion.py`` and a controller with that vocabulary recognize). A hand lost counts as
  motion. A key point that repeats the last one (the same gesture, within ``repeat_mm`` and
  ``repeat_deg``: a twitch, not an action) is dropped; so is the first pause, the hand at
  rest before the demonstration (no action ended there), which the next one is compared with.

**The program** (:func:`program_from_key_points`): each key point is one task of a
:class:`~gesture_bridge.control.program.Program` (the one program format): ``MOVE arm=A X Y
Z QX QY QZ QW`` to its tool pose, then, when its gesture changes the gripper
(:data:`GRASPS` close it, :data:`OPEN_HANDS` open it, any other or a reject leaves it), a
``GRIP``; the first key point's GRIP goes before its MOVE (the gripper's state is unknown
and nothing is held yet), every later one after (close once there; open only once the
object is put down).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from decoder import protocol as p
from gesture_bridge.control.program import Program
from gesture_bridge.control.teleop import matrix_to_quat
from gesture_bridge.errors import GestureBridgeError
from gesture_bridge.frames import Hand, HandFrame
from gesture_bridge.tracking.calibration import CalibrationError, validate_rigid
from gesture_bridge.tracking.fusion import HandFusion, Status, finger_features

__all__ = [
    "GRASPS",
    "OPEN_HANDS",
    "DemonstrationError",
    "KeyPoint",
    "KeyPointConfig",
    "KeyPointExtractor",
    "TeachingMap",
    "grip_action",
    "hand_rotation",
    "key_points",
    "paper_gesture",
    "pose_error",
    "program_from_key_points",
]

GRASPS = frozenset({"SIDE_GRASP", "GRASP_TOP", "PALM_UP_GRASP", "PINCH_THUMB_RING",
                    "PINCH_THUMB_INDEX", "PINCH_THUMB_MIDDLE"})
"""Gestures that close the gripper (the paper's grasps and pinches)."""
OPEN_HANDS = frozenset({"OPEN_TOP", "OPEN_SIDE", "OPEN_UP"})
"""Gestures that open it (the locating gestures of Table 1)."""


class DemonstrationError(GestureBridgeError, ValueError):
    """A teaching map or key-point set-up that cannot be used; the message says which value."""


# --- eq. 2 --------------------------------------------------------------------------------

def _rigid(m: object, what: str) -> np.ndarray:
    try:
        return validate_rigid(m, where=what)
    except CalibrationError as e:
        raise DemonstrationError(str(e)) from None


def hand_rotation(hand: Hand) -> np.ndarray:
    """ᴸR_H of a hand (columns x = d × n, y = d, z = n, n made ⟂ d), its frame's axes in L."""
    d = np.asarray(hand.direction, dtype=float)
    d = d / np.linalg.norm(d)
    n = np.asarray(hand.palm_normal, dtype=float)
    n = n - float(n @ d) * d
    n = n / np.linalg.norm(n)
    return np.column_stack([np.cross(d, n), d, n])


@dataclass(frozen=True)
class TeachingMap:
    """Eq. 2 with its K read as diag(k, k, k, 1) (module docstring), and the hand → tool offset."""

    t_teach_demo: np.ndarray
    """ᵀT_L (4×4, m): the demonstrator's frame L (G of the hand sensors) in the teaching frame."""
    t_teach_robot: np.ndarray
    """ᵀT_R (4×4, m): the robot base R in the teaching frame."""
    k: float = 1.0
    """K = diag(k, k, k, 1): demonstrator metres per robot metre."""
    hand_to_tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    """ᴴT_tool (4×4, robot metres): the tool in the hand's frame H."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_teach_demo", _rigid(self.t_teach_demo, "TeachingMap ᵀT_L"))
        object.__setattr__(self, "t_teach_robot",
                           _rigid(self.t_teach_robot, "TeachingMap ᵀT_R"))
        object.__setattr__(self, "hand_to_tool",
                           _rigid(self.hand_to_tool, "TeachingMap hand_to_tool"))
        if not (isinstance(self.k, int | float) and math.isfinite(self.k) and self.k > 0.0):
            raise DemonstrationError(f"TeachingMap k must be a finite number > 0, got {self.k!r}")

    @classmethod
    def overlay(cls, demo_point: Sequence[float], robot_point: Sequence[float],
                rotation: np.ndarray, *, k: float = 1.0,
                hand_to_tool: np.ndarray | None = None) -> TeachingMap:
        """T = R, and ᵀT_L such that ``demo_point`` (m, in L) maps to ``robot_point`` (m, in R)
        with L's axes turned by ``rotation`` (ᴿR_L) and scaled by K."""
        r = np.asarray(rotation, dtype=float)
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = np.asarray(robot_point, dtype=float) - r @ np.asarray(demo_point, float) / k
        return cls(t, np.eye(4), k, np.eye(4) if hand_to_tool is None else hand_to_tool)

    @property
    def l_t_r(self) -> np.ndarray:
        """ᴸT_R = K · ᵀT_L⁻¹ · ᵀT_R, eq. 2 as printed (an affine 4×4 when k ≠ 1)."""
        return np.diag([self.k, self.k, self.k, 1.0]) @ np.linalg.inv(self.t_teach_demo) \
            @ self.t_teach_robot

    def to_robot(self, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray,
                                                                            np.ndarray]:
        """(ᴿp_tool (3,), ᴿR_tool (3×3)) of a hand at ``position`` (m) with axes ``rotation``
        (ᴸR_H), both in L."""
        p_r = (np.linalg.inv(self.l_t_r) @ np.append(np.asarray(position, float), 1.0))[:3]
        rigid = np.linalg.inv(self.t_teach_robot) @ self.t_teach_demo
        r_h = rigid[:3, :3] @ np.asarray(rotation, dtype=float)
        return p_r + r_h @ self.hand_to_tool[:3, 3], r_h @ self.hand_to_tool[:3, :3]


# --- key points ---------------------------------------------------------------------------

def paper_gesture(theta_s: np.ndarray, rotation: np.ndarray) -> str | None:
    """The paper's gesture of a hand (:func:`gesture_bridge.evaluation.fusion_experiment.
    classify`: the pose of vocabularies/paper_grasps.yaml that fits its θ_s and palm, or
    None), from its θ_s (5,) and its axes ᴸR_H (the palm normal is the z column)."""
    from gesture_bridge.evaluation.fusion_experiment import classify, palm_class

    return classify(np.asarray(theta_s, dtype=float), palm_class(rotation[:, 2]))


@dataclass(frozen=True, slots=True)
class KeyPointConfig:
    """Parameters of :class:`KeyPointExtractor` (module docstring)."""

    dwell: float = 0.1
    """s: the pause a key point needs (the paper's "normally bigger than 0.1 s"), and the
    window the palm's speed is measured over."""
    move_mm_s: float = 20.0
    """The palm is moving above this speed, mm/s ..."""
    move_deg_s: float = 20.0
    """... or above this turn rate, deg/s."""
    pause_mm_s: float = 5.0
    """It pauses below this speed (mm/s) ..."""
    pause_deg_s: float = 5.0
    """... and below this turn rate (deg/s) (between the two: neither; the state holds)."""
    repeat_mm: float = 2.0
    """A key point with the last one's gesture within this distance (mm) ..."""
    repeat_deg: float = 2.0
    """... and this angle (deg) of it repeats it and is dropped."""
    finger_change_deg: float = 10.0
    """A fused element action of a finger counts when it changed the fused value by at least
    this much (deg): a sensor's status flickering for a frame in a hold is none."""

    def __post_init__(self) -> None:
        for name in ("dwell", "move_mm_s", "move_deg_s", "pause_mm_s", "pause_deg_s",
                     "repeat_mm", "repeat_deg", "finger_change_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise DemonstrationError(f"KeyPointConfig.{name} must be a finite number > 0, "
                                         f"got {v!r}")
        for pause, move in (("pause_mm_s", "move_mm_s"), ("pause_deg_s", "move_deg_s")):
            if getattr(self, pause) > getattr(self, move):
                raise DemonstrationError(f"KeyPointConfig.{pause} ({getattr(self, pause)!r}) "
                                         f"must not exceed {move} ({getattr(self, move)!r})")


@dataclass(frozen=True)
class KeyPoint:
    """The end of one element action of the fused hand (module docstring)."""

    t: float
    """Caller's clock when the hand had been stable for a dwell, s."""
    gesture: str | None
    """The gesture recognized there; None: rejected (no pose of the vocabulary is near)."""
    position: np.ndarray
    """Palm centre in L, m (mean over the dwell)."""
    rotation: np.ndarray
    """ᴸR_H, the hand's axes in L (chordal mean over the dwell)."""
    theta_s: np.ndarray
    """Fused θ_s (5,), rad (mean over the dwell)."""
    tool_position: np.ndarray
    """ᴿp_tool, m: eq. 2 applied."""
    tool_rotation: np.ndarray
    """ᴿR_tool."""

    @property
    def tool_quat(self) -> np.ndarray:
        """ᴿR_tool as ``(qx, qy, qz, qw)``, qw ≥ 0 (the protocol's order)."""
        return matrix_to_quat(self.tool_rotation)


def _chordal_mean(rotations: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius) the sum of ``rotations`` (N, 3, 3)."""
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    return u @ np.diag([1.0, 1.0, float(np.linalg.det(u @ vt))]) @ vt


def _angle(r: np.ndarray) -> float:
    """The rotation angle of ``r`` (rad)."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0)))


class KeyPointExtractor:
    """Fused frames in, :class:`KeyPoint` values out (module docstring).

    ``fusion``: the :class:`HandFusion` whose fused frames are pushed (its sensors' statuses
    are the fingers' element actions); ``mapping``: eq. 2; ``side``: the demonstrating hand;
    ``recognize(θ_s, ᴸR_H)``: the gesture (default :func:`paper_gesture`).
    """

    def __init__(self, fusion: HandFusion, mapping: TeachingMap,
                 config: KeyPointConfig | None = None, *, side: str = "right",
                 recognize: Callable[[np.ndarray, np.ndarray], str | None] = paper_gesture,
                 ) -> None:
        if side not in ("left", "right"):
            raise DemonstrationError(f"side must be left or right, got {side!r}")
        self.fusion = fusion
        self.mapping = mapping
        self.config = config if config is not None else KeyPointConfig()
        self.side = side
        self.recognize = recognize
        self._window: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._since: float | None = None
        """When the current unbroken run of frames of the hand began (caller's clock)."""
        self._actions_seen = 0
        """How many of ``fusion.actions`` were looked at."""
        self._moving = False
        self._reference: tuple[str | None, np.ndarray, np.ndarray] | None = None
        """(gesture, position, ᴸR_H) of the last key point, or of the first pause before
        any (the hand at rest before the demonstration): a pause like it is no key point."""
        self.last: KeyPoint | None = None
        self.points: list[KeyPoint] = []
        """Every key point so far, oldest first."""

    def _fingers_stable(self) -> bool:
        for sensor in self.fusion.names:
            st = self.fusion.statuses(sensor, self.side)
            if st is not None and bool(np.any(st != Status.STABLE)):
                return False
        return True

    def push(self, frame: HandFrame, now: float) -> KeyPoint | None:
        """Take the fused ``frame`` at the caller's time ``now`` (s); the key point it ends, if
        any (also appended to :attr:`points`)."""
        hand = frame.hand(self.side)
        if hand is None:
            self._window.clear()
            self._since = None
            self._moving = True
            return None
        if self._since is None:
            self._since = now
        rot = hand_rotation(hand)
        self._window.append((now, np.asarray(hand.palm_position, dtype=float).copy(), rot,
                             finger_features(hand)[0]))
        cfg = self.config
        while self._window and self._window[0][0] < now - cfg.dwell:
            self._window.popleft()
        actions = self.fusion.actions
        if len(actions) < self._actions_seen:   # the caller drained them
            self._actions_seen = 0
        limit = math.radians(cfg.finger_change_deg)
        for a in actions[self._actions_seen:]:
            if a.side == self.side and a.feature.startswith("theta_s") \
                    and abs(a.end_value - a.start_value) >= limit:
                self._moving = True
        self._actions_seen = len(actions)
        if not self._fingers_stable():
            return None
        times = np.array([w[0] for w in self._window])
        pos = np.array([w[1] for w in self._window])
        rots = np.array([w[2] for w in self._window])
        older = times < 0.5 * (times[0] + times[-1])
        if older.all() or not older.any():
            return None          # one frame so far: no speed yet
        dt = float(times[~older].mean() - times[older].mean())
        speed = float(np.linalg.norm(pos[~older].mean(axis=0) - pos[older].mean(axis=0))) / dt
        turn = _angle(_chordal_mean(rots[~older]) @ _chordal_mean(rots[older]).T) / dt
        if speed * 1000.0 > cfg.move_mm_s or math.degrees(turn) > cfg.move_deg_s:
            self._moving = True
            return None
        if speed * 1000.0 >= cfg.pause_mm_s or math.degrees(turn) >= cfg.pause_deg_s:
            return None
        paused = now - self._since >= cfg.dwell - 1e-9
        if not paused or not (self._moving or self._reference is None):
            return None
        self._moving = False
        centre = pos.mean(axis=0)
        mean_rot = _chordal_mean(rots)
        theta_s = np.nanmean(np.array([w[3] for w in self._window]), axis=0)
        gesture = self.recognize(theta_s, mean_rot)
        ref = self._reference
        if ref is None or (ref[0] == gesture
                           and float(np.linalg.norm(ref[1] - centre)) <= cfg.repeat_mm / 1000.0
                           and _angle(ref[2] @ mean_rot.T) <= math.radians(cfg.repeat_deg)):
            if ref is None:
                self._reference = (gesture, centre, mean_rot)
            return None
        self._reference = (gesture, centre, mean_rot)
        tool_p, tool_r = self.mapping.to_robot(centre, mean_rot)
        point = KeyPoint(t=now, gesture=gesture, position=centre, rotation=mean_rot,
                         theta_s=theta_s, tool_position=tool_p, tool_rotation=tool_r)
        self.last = point
        self.points.append(point)
        return point


def key_points(views: dict[str, Sequence[HandFrame]], times: Sequence[float],
               fusion: HandFusion, mapping: TeachingMap, config: KeyPointConfig | None = None,
               *, side: str = "right",
               recognize: Callable[[np.ndarray, np.ndarray], str | None] = paper_gesture,
               ) -> list[KeyPoint]:
    """The key points of a demonstration: for each time of ``times``, each sensor's frame of
    ``views`` (frames in G, one per time) into ``fusion`` (:meth:`HandFusion.update`), one
    fused frame (:meth:`HandFusion.fused`, a tick) into a :class:`KeyPointExtractor`."""
    ex = KeyPointExtractor(fusion, mapping, config, side=side, recognize=recognize)
    for k, now in enumerate(times):
        for name, frames in views.items():
            fusion.update(name, frames[k], float(now))
        ex.push(fusion.fused(float(now)), float(now))
    return ex.points


# --- the program --------------------------------------------------------------------------

def grip_action(gesture: str | None) -> str | None:
    """``close`` for a grasp (:data:`GRASPS`), ``open`` for an open hand (:data:`OPEN_HANDS`),
    None for any other gesture or a reject (the gripper stays as it is)."""
    if gesture in GRASPS:
        return "close"
    if gesture in OPEN_HANDS:
        return "open"
    return None


def _move_line(point: KeyPoint, arm: str, speed: float) -> str:
    x, y, z = (round(float(v), 6) for v in point.tool_position)
    q = point.tool_quat
    quat = tuple(round(float(v), 7) for v in q / np.linalg.norm(q))
    return p.format_request(p.Move(arm=arm, x=x, y=y, z=z, quat=quat, speed=speed))  # type: ignore[arg-type]


def program_from_key_points(points: Sequence[KeyPoint], *, arm: str, name: str = "demonstration",
                            robot: str = "", tasks: Sequence[str] = (),
                            speed: float = 1.0) -> Program:
    """The task program of ``points`` (module docstring): task ``tasks[i]`` (default ``Key
    point i+1``) holds key point i's MOVE (its tool pose, positions to 1 µm, the quaternion
    to 1e-7) and GRIP, each operation with the gesture recognized there (``-``: rejected)."""
    prog = Program(name=name, robot=robot)
    gripper: str | None = None
    for i, point in enumerate(points):
        task = tasks[i] if i < len(tasks) else f"Key point {i + 1}"
        gesture = point.gesture or ""
        move = _move_line(point, arm, speed)
        action = grip_action(point.gesture)
        grip = None
        if action is not None and action != gripper:
            grip = p.format_request(p.Grip(arm=arm, action=action))
            gripper = action
        if grip is not None and i == 0:
            prog.add(task, grip, gesture)
        prog.add(task, move, gesture)
        if grip is not None and i > 0:
            prog.add(task, grip, gesture)
    return prog


def pose_error(position: np.ndarray, rotation: np.ndarray, tcp: Sequence[float]
               ) -> tuple[float, float]:
    """(mm, deg) between a pose and a STATE ``ARM.tcp`` (x, y, z, qx, qy, qz, qw)."""
    from gesture_bridge.control.teleop import quat_to_matrix

    xyz = np.asarray(tcp[:3], dtype=float)
    r = quat_to_matrix(np.asarray(tcp[3:7], dtype=float))
    return (float(np.linalg.norm(xyz - np.asarray(position, float))) * 1000.0,
            math.degrees(_angle(r @ np.asarray(rotation, float).T)))
