"""One person among several robots' Kinects: reach, point left/right, rest, fidget (issue 13).

The yardstick of the multi-robot paper's gestures
(../shared/papers/multi-robot-selection-reaching.md, §III-IV): a person stands in a world
frame W (metres, +z up, the floor at z = 0) with robots around, each robot carrying a
:class:`Kinect` with its own pose in W, its own noise, its own dropouts and its own chance
of never acquiring the skeleton. The person performs a list of :class:`Act` values; every
Kinect sees the same motion, in its *own* camera space (Kinect v2: +X the sensor's left, +Y
up, +Z along the optical axis, ``frame_id`` ``"kinect"``), so each robot scores in its own
frame as the paper's do. Nothing here uses the recognizers or the vocabularies.

The body is the scripted performer's (:mod:`.body`: proportional segments, the globe
convention of arm angles, minimum-jerk moves, postural sway, arm drift, wrist tremor).
What this module adds:

Reach (``Act("reach", target=...)``). The person holds an arm out so that the hand lies
on the line from their *aim origin* to the target (a Kinect's origin): the aim origin is
between the dominant eye and the reaching shoulder (a fraction ``aim_from_shoulder``
∈ [0, 0.5] of the way, drawn per person): people aim with the eyes, the arm, or between,
and the recognizer sees the head joint, not the eye, so its head → hand line misses the
target by a few centimetres to a few decimetres, as a real person's does. The elbow is
bent 0-30°, the aim has a per-reach error (``aim_error``, σ 2° by default) and drifts with
the arm. The arm angles are solved by a few fixed-point steps on the forward kinematics
(:func:`aim_arm`). Either arm (``arm``, or drawn per act).

Waver (``Act("waver", target=..., decoy=...)``): the person first reaches towards the
decoy (the other robot, or a spot beside the target) and holds it a little too short
(0.2-0.45 s), then moves on and holds the target. The label is the target's: a reach
recognizer that fires on the decoy (the arm slows into and out of it, so it may look held
for 0.5 s) selects the wrong robot for a moment, and the reach at the target must then
take the selection over.

Point (``Act("point_left")``, ``"point_right"``): the arm on that side straight out
sideways (elevation 80-100°, plane of elevation −10-20°, elbow 0-10°; the hand's own 10°
flexion comes on top), the paper's pointing. (With 75-100°, −15-25° and 0-15° the
elbow → hand line leaves the paper's ±40° cone in ~8 % of pointings when the person is
turned 15° from the sensor: that is a pointing to the front-left, not to the left.)

Rest (``"rest"``): both arms hanging. None (``"none"``): what people do that is
no gesture: a hand at the chest, on the hip, arms crossed, a forearm raised to talk, the
arm out to the side pointing at nothing below shoulder height, a hand scratching the head
(new poses every 0.5-1.5 s).

Sensors (:class:`Kinect`): Gaussian joint noise (σ ``noise``, hands 1.5×), dropped joints
(runs of ~3 frames, per-frame start chance ``dropout``), *inferred* joints (runs of ~8
frames with chance ``inferred``: the joint is reported with confidence 0.5 and an extra
4 cm error, as the SDK's inferred state), whole frames lost (``frame_drop``), and
**skeleton acquisition failure**: with probability ``acquisition_failure`` (0.10, the
paper's "roughly 10 % of interactions") the sensor never acquires the skeleton in a
performance and yields no frames at all, as the paper's Kinects that gave up after
15 s. Each sensor's frames start at its own phase of the 30 Hz clock.

Everything is drawn from ``seed``; the same acts, sensors and seed give the same frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gesture_bridge.frames import LAYOUTS, BodyFrame, GroundTruth

from .body import LAYOUT_INDEX, MASTER_JOINTS, BodyModel, body_skeleton, hand_path_length
from .motion import MINJERK_PEAK, MoveTrack, Tremor, Wander

__all__ = ["ACT_KINDS", "Act", "CellPerformer", "Kinect", "Person", "aim_arm"]

ACT_KINDS = ("reach", "waver", "point_left", "point_right", "rest", "none")
LAYOUT = "kinect_v2"
_J = {name: i for i, name in enumerate(MASTER_JOINTS)}
_HAND_ROWS = [LAYOUTS[LAYOUT].index(n) for n in (
    "HandLeft", "HandRight", "WristLeft", "WristRight", "HandTipLeft", "HandTipRight",
    "ThumbLeft", "ThumbRight")]
DROPOUT_RUN = 3.0
INFERRED_RUN = 8.0
INFERRED_ERROR = 0.04
#: Arm poses (elevation, plane, flexion ranges in degrees) that are no gesture.
NONE_POSES_DEG: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
                      ...] = (
    ((15.0, 45.0), (20.0, 75.0), (75.0, 115.0)),    # hand at the chest
    ((20.0, 40.0), (-20.0, 10.0), (80.0, 110.0)),   # hand on the hip
    ((25.0, 45.0), (80.0, 100.0), (95.0, 125.0)),   # arms crossed
    ((10.0, 35.0), (60.0, 90.0), (85.0, 110.0)),    # forearm raised, talking
    ((25.0, 45.0), (-20.0, 10.0), (0.0, 20.0)),     # arm out low to the side, at nothing
    ((120.0, 150.0), (30.0, 70.0), (110.0, 140.0)),  # hand to the head
    ((3.0, 14.0), (-10.0, 35.0), (4.0, 18.0)),      # hanging
)


@dataclass(frozen=True, slots=True)
class Kinect:
    """A robot's body sensor: pose in W and how it fails.

    ``position`` (m) is the camera origin; ``heading`` (rad) the optical axis' direction
    in the floor plane (0: +x of W), ``pitch`` (rad) its tilt up. The defaults are a
    Kinect v2 (σ 12 mm, 30 Hz) that misses the skeleton one performance in ten.
    """

    name: str
    position: tuple[float, float, float]
    heading: float
    pitch: float = 0.0
    noise: float = 0.012
    dropout: float = 0.02
    inferred: float = 0.01
    frame_drop: float = 0.01
    acquisition_failure: float = 0.10
    rate: float = 30.0

    def axes(self) -> np.ndarray:
        """Rows: the camera's +X (sensor's left), +Y (up), +Z (optical axis) in W."""
        ch, sh = math.cos(self.heading), math.sin(self.heading)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        f = np.array([cp * ch, cp * sh, sp])
        u = np.array([-sp * ch, -sp * sh, cp])
        return np.stack([np.cross(u, f), u, f])

    def to_camera(self, points_w: np.ndarray) -> np.ndarray:
        """``points_w`` (..., 3) in W → the camera space of this Kinect."""
        return (np.asarray(points_w, float) - np.asarray(self.position, float)) @ self.axes().T

    def facing(self, point_w: Sequence[float]) -> Kinect:
        """This Kinect turned to look at ``point_w`` (heading and pitch)."""
        d = np.asarray(point_w, float) - np.asarray(self.position, float)
        heading = math.atan2(d[1], d[0])
        pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
        return Kinect(self.name, self.position, heading, pitch, self.noise, self.dropout,
                      self.inferred, self.frame_drop, self.acquisition_failure, self.rate)


@dataclass(frozen=True, slots=True)
class Person:
    """Who performs, where: height (m), floor position (m) and facing angle ψ (rad) in W
    (the person's forward is (−sin ψ, cos ψ, 0), as :func:`~.body.body_skeleton` has it)."""

    height: float = 1.75
    position: tuple[float, float] = (0.0, 0.0)
    facing: float = 0.0
    aim_from_shoulder: float = 0.25
    """Where the person aims from: 0 the dominant eye, 1 the reaching shoulder."""
    aim_error: float = math.radians(2.0)
    """σ of the per-reach aim error (rad)."""
    dominant_eye: str = "right"
    tremor: float = 0.003
    drift: float = math.radians(3.0)
    """Arm angle drift amplitude (rad)."""

    def facing_point(self, point: Sequence[float]) -> Person:
        """This person turned to face ``point`` (x, y in W)."""
        dx, dy = point[0] - self.position[0], point[1] - self.position[1]
        return Person(self.height, self.position, math.atan2(-dx, dy), self.aim_from_shoulder,
                      self.aim_error, self.dominant_eye, self.tremor, self.drift)


@dataclass(frozen=True, slots=True)
class Act:
    """One thing the person does. ``target``/``decoy``: a Kinect's name or a W point."""

    kind: str
    hold: float = 1.2
    """How long the gesture is held (s; rest/none: how long they last)."""
    target: str | tuple[float, float, float] | None = None
    decoy: str | tuple[float, float, float] | None = None
    arm: str | None = None
    """``left``/``right`` for reach and waver; None: drawn."""

    def __post_init__(self) -> None:
        if self.kind not in ACT_KINDS:
            raise ValueError(f"unknown act {self.kind!r} (acts: {', '.join(ACT_KINDS)})")
        if self.kind in ("reach", "waver") and self.target is None:
            raise ValueError(f"a {self.kind} needs a target (a Kinect's name or a point)")
        if self.kind == "waver" and self.decoy is None:
            raise ValueError("a waver needs a decoy (where the person hesitates first)")
        if not (isinstance(self.hold, (int, float)) and 0.0 < self.hold <= 60.0):
            raise ValueError(f"hold must be in (0, 60] s, got {self.hold!r}")
        if self.arm not in (None, "left", "right"):
            raise ValueError(f"arm must be left or right, got {self.arm!r}")


def _arm_angles(u_b: np.ndarray, side: str) -> tuple[float, float]:
    """(elevation θ, plane φ) of an upper-arm direction in B (inverse of arm_directions)."""
    lam = 1.0 if side == "r" else -1.0
    theta = math.acos(max(-1.0, min(1.0, -float(u_b[2]))))
    phi = math.atan2(float(u_b[1]), lam * float(u_b[0]))
    return theta, phi


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit ``a`` to unit ``b`` (Rodrigues)."""
    v = np.cross(a, b)
    c = float(a @ b)
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.eye(3)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _skeleton(model: BodyModel, q: np.ndarray, person: Person) -> np.ndarray:
    """Master joints (M, 3) in W of ``q``, standing still (no sway, tremor or drift)."""
    z2 = np.zeros((1, 2))
    z3 = np.zeros((1, 3))
    return body_skeleton(model, q[None, :], sway=z2, yaw=np.array([person.facing]),
                         head_turn=z2, origin=np.asarray(person.position, float),
                         tremor_r=z3, tremor_l=z3)[0]


def aim_arm(model: BodyModel, person: Person, q: np.ndarray, side: str, target: np.ndarray,
            flexion: float, iterations: int = 8) -> np.ndarray:
    """``q`` with ``side``'s arm (``"r"``/``"l"``) aimed so that its hand lies on the line
    from the person's aim origin to ``target`` (W), the elbow bent ``flexion`` (rad).

    Fixed-point steps on the forward kinematics: the hand's reach ℓ = |hand − shoulder|
    fixes where that line meets the sphere of radius ℓ about the shoulder; the upper arm
    turns by the rotation that takes the current shoulder → hand direction there.
    """
    q = np.array(q, dtype=float)
    k = 0 if side == "r" else 3
    c, s = math.cos(person.facing), math.sin(person.facing)
    to_b = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # W → B rotation
    q[k + 2] = flexion
    eye_row = _J["r_eye" if person.dominant_eye == "right" else "l_eye"]
    t = np.asarray(target, float)
    for _ in range(iterations):
        pts = _skeleton(model, q, person)
        sh, hand = pts[_J[f"{side}_shoulder"]], pts[_J[f"{side}_hand"]]
        origin = pts[eye_row] + person.aim_from_shoulder * (sh - pts[eye_row])
        ell = float(np.linalg.norm(hand - sh))
        d = t - origin
        d /= np.linalg.norm(d)
        w = sh - origin
        b = float(d @ w)
        disc = b * b - float(w @ w) + ell * ell
        if disc < 0:  # the line passes out of reach of the shoulder: aim along it
            h_des = sh + ell * d
        else:
            h_des = origin + (b + math.sqrt(disc)) * d
        want = to_b @ (h_des - sh)
        have = to_b @ (hand - sh)
        u_b = np.array([0.0, 0.0, 0.0])
        lam = 1.0 if side == "r" else -1.0
        th, ph = q[k], q[k + 1]
        u_b[:] = (lam * math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), -math.cos(th))
        R = _rotation_between(have / np.linalg.norm(have), want / np.linalg.norm(want))
        q[k], q[k + 1] = _arm_angles(R @ u_b, side)
    return q


def _uniform_deg(rng: np.random.Generator, lo: float, hi: float) -> float:
    return math.radians(float(rng.uniform(lo, hi)))


@dataclass
class _Plan:
    model: BodyModel
    person: Person
    rng: np.random.Generator
    track: MoveTrack
    t: float
    labels: list[GroundTruth] = field(default_factory=list)

    def move(self, q: np.ndarray, speed: float, min_time: float = 0.45) -> float:
        path = hand_path_length(self.model, self.track.current, q)
        tau = max(min_time * float(self.rng.uniform(1.0, 1.3)), MINJERK_PEAK * path / speed)
        self.track.move(self.t, self.t + tau, q)
        self.t += tau
        return self.t


class CellPerformer:
    """One performance of ``acts`` by ``person``, seen by every Kinect of ``sensors``.

    :attr:`labels` holds one :class:`GroundTruth` per act (the span the gesture is held;
    ``extra["target"]`` the reach target's name or point); :meth:`frames` a Kinect's
    frames in its own camera space; :attr:`acquired` whether each Kinect found the
    skeleton in this performance (False: :meth:`frames` is empty).
    """

    def __init__(self, sensors: Sequence[Kinect], acts: Sequence[Act], *,
                 person: Person | None = None, seed: int = 0, t0: float = 0.0,
                 lead_in: float = 0.8) -> None:
        if not sensors:
            raise ValueError("a performance needs at least one Kinect")
        names = [k.name for k in sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"Kinect names must differ, got {names}")
        self.sensors = {k.name: k for k in sensors}
        self.person = person or Person()
        self.seed = int(seed)
        plan_ss, self._noise_ss, acq_ss = np.random.SeedSequence(self.seed).spawn(3)
        rng = np.random.default_rng(plan_ss)
        self.model = BodyModel.of_height(self.person.height, rng)
        acq = np.random.default_rng(acq_ss)
        self.acquired = {k.name: bool(acq.random() >= k.acquisition_failure) for k in sensors}
        self._drift = Wander.random(rng, np.full(6, self.person.drift), 6, f_lo=0.1, f_hi=0.6)
        self._sway = Wander.random(rng, 0.015, 2, f_lo=0.1, f_hi=0.4)
        self._yaw = Wander.random(rng, math.radians(2.0), 1, f_lo=0.03, f_hi=0.15)
        self._head = Wander.random(rng, np.radians([6.0, 3.0]), 2, f_lo=0.05, f_hi=0.3)
        self._tremor = (Tremor.random(rng, self.person.tremor),
                        Tremor.random(rng, self.person.tremor))
        self.start = float(t0)
        plan = _Plan(self.model, self.person, rng, MoveTrack(self._hanging(rng)), self.start)
        plan.t += lead_in
        for i, act in enumerate(acts):
            self._act(plan, act, i)
        plan.t += 0.5
        self.end = plan.t
        self.labels: list[GroundTruth] = plan.labels
        self._track = plan.track

    # --- planning -------------------------------------------------------------------
    @staticmethod
    def _hanging(rng: np.random.Generator) -> np.ndarray:
        r = [_uniform_deg(rng, 3, 12), _uniform_deg(rng, -10, 30), _uniform_deg(rng, 4, 16)]
        left = [_uniform_deg(rng, 3, 12), _uniform_deg(rng, -10, 30), _uniform_deg(rng, 4, 16)]
        return np.array(r + left)

    def _point(self, where: str | tuple[float, float, float] | None) -> np.ndarray:
        if isinstance(where, str):
            if where not in self.sensors:
                raise ValueError(f"no Kinect named {where!r} (Kinects: "
                                 f"{', '.join(self.sensors)})")
            return np.asarray(self.sensors[where].position, float)
        return np.asarray(where, float)

    def _aimed(self, plan: _Plan, target: np.ndarray, side: str) -> np.ndarray:
        rng = plan.rng
        rest = plan.track.current.copy()
        k = 3 if side == "r" else 0  # the other arm hangs
        rest[k:k + 3] = self._hanging(rng)[k:k + 3]
        err = rng.normal(0.0, self.person.aim_error, 2)
        d = target - np.array([*self.person.position, 1.5])
        az, el = math.atan2(d[1], d[0]) + err[0], math.atan2(d[2], math.hypot(d[0], d[1])) + err[1]
        r = float(np.linalg.norm(d))
        aimed = np.array([*self.person.position, 1.5]) + r * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        return aim_arm(self.model, self.person, rest, side, aimed, _uniform_deg(rng, 0, 30))

    def _act(self, plan: _Plan, act: Act, i: int) -> None:
        rng = plan.rng
        speed = float(rng.uniform(0.8, 1.6))
        extra: dict = {"act": i}
        if act.kind in ("reach", "waver"):
            side = ("r" if act.arm == "right" else "l") if act.arm else \
                ("r" if rng.random() < 0.5 else "l")
            extra.update(target=act.target, arm="right" if side == "r" else "left")
            if act.kind == "waver":
                plan.move(self._aimed(plan, self._point(act.decoy), side), speed)
                plan.t += float(rng.uniform(0.2, 0.45))
                extra["decoy"] = act.decoy
            t_on = plan.move(self._aimed(plan, self._point(act.target), side), speed)
            plan.labels.append(GroundTruth("reach", t_on, t_on + act.hold, "body", extra))
            plan.t = t_on + act.hold
            plan.move(self._hanging(rng), speed)
            plan.t += float(rng.uniform(0.3, 0.8))
        elif act.kind in ("point_left", "point_right"):
            q = self._hanging(rng)
            k = 3 if act.kind == "point_left" else 0
            q[k:k + 3] = (_uniform_deg(rng, 80, 100), _uniform_deg(rng, -10, 20),
                          _uniform_deg(rng, 0, 10))
            extra["arm"] = "left" if k == 3 else "right"
            t_on = plan.move(q, speed)
            plan.labels.append(GroundTruth(act.kind, t_on, t_on + act.hold, "body", extra))
            plan.t = t_on + act.hold
            plan.move(self._hanging(rng), speed)
            plan.t += float(rng.uniform(0.3, 0.8))
        elif act.kind == "rest":
            t_on = plan.move(self._hanging(rng), 0.8)
            plan.labels.append(GroundTruth("none", t_on, t_on + act.hold, "body",
                                           {"act": i, "what": "rest"}))
            plan.t = t_on + act.hold
        else:  # none: fidgeting, new non-gesture poses every 0.5-1.5 s
            t_on = plan.t
            end = t_on + act.hold
            while plan.t < end - 0.3:
                q = np.concatenate([self._none_pose(rng), self._none_pose(rng)])
                plan.move(q, float(rng.uniform(0.5, 1.2)), min_time=0.35)
                plan.t += float(rng.uniform(0.3, 1.2))
            plan.labels.append(GroundTruth("none", t_on, max(plan.t, end), "body",
                                           {"act": i, "what": "none"}))
            plan.t = max(plan.t, end)

    @staticmethod
    def _none_pose(rng: np.random.Generator) -> np.ndarray:
        ranges = NONE_POSES_DEG[int(rng.integers(len(NONE_POSES_DEG)))]
        return np.array([_uniform_deg(rng, lo, hi) for lo, hi in ranges])

    # --- sampling ---------------------------------------------------------------------
    def joints_world(self, times: np.ndarray) -> np.ndarray:
        """Noise-free Kinect v2 joints (F, 25, 3) in W at ``times`` (s)."""
        t = np.asarray(times, dtype=float)
        q = self._track(t) + self._drift(t)
        master = body_skeleton(
            self.model, q, sway=self._sway(t), yaw=self.person.facing + self._yaw(t)[:, 0],
            head_turn=self._head(t), origin=np.asarray(self.person.position, float),
            tremor_r=self._tremor[0](t), tremor_l=self._tremor[1](t))
        return master[:, LAYOUT_INDEX[LAYOUT]]

    def frames(self, sensor: str, *, clean: bool = False) -> list[BodyFrame]:
        """``sensor``'s body frames (Kinect v2 layout, its camera space, ``frame_id``
        ``"kinect"``). ``clean``: no noise, dropouts, lost frames or acquisition failure."""
        k = self.sensors[sensor]
        if not clean and not self.acquired[sensor]:
            return []
        idx = list(self.sensors).index(sensor)
        rng = np.random.default_rng([self.seed, idx, 7])
        phase = float(rng.uniform(0.0, 1.0)) / k.rate
        t = self.start + phase + np.arange(int((self.end - self.start - phase) * k.rate)) / k.rate
        joints = k.to_camera(self.joints_world(t))
        nf, nj, _ = joints.shape
        conf = np.ones((nf, nj))
        keep = np.ones(nf, dtype=bool)
        if not clean:
            sigma = np.full(nj, k.noise)
            sigma[_HAND_ROWS] *= 1.5
            joints = joints + rng.normal(0.0, 1.0, joints.shape) * sigma[None, :, None]
            conf = rng.uniform(0.8, 1.0, (nf, nj))
            lost = _runs(rng, nf, nj, k.dropout, DROPOUT_RUN)
            inferred = _runs(rng, nf, nj, k.inferred, INFERRED_RUN) & ~lost
            joints[inferred] += rng.normal(0.0, INFERRED_ERROR, (int(inferred.sum()), 3))
            conf[inferred] = 0.5
            joints[lost] = np.nan
            conf[lost] = 0.0
            keep = rng.random(nf) >= k.frame_drop
        return [BodyFrame(timestamp=float(t[f]), layout=LAYOUT, joints=joints[f],
                          confidence=conf[f], frame_id="kinect")
                for f in np.flatnonzero(keep)]


def _runs(rng: np.random.Generator, nf: int, nj: int, rate: float, mean_run: float
          ) -> np.ndarray:
    """(nf, nj) bool: runs of mean length ``mean_run`` frames starting with chance
    ``rate / mean_run`` per frame and joint (so about ``rate`` of the frames are in one)."""
    out = np.zeros((nf, nj), dtype=bool)
    if rate <= 0.0:
        return out
    starts = np.argwhere(rng.random((nf, nj)) < rate / mean_run)
    lengths = rng.geometric(1.0 / mean_run, len(starts))
    for (f, j), n in zip(starts, lengths, strict=True):
        out[f:f + n, j] = True
    return out
