"""A forward-kinematic standing human: arm angles in, named joint positions in G out.

Body-local frame B: origin on the floor between the feet, +x the person's right,
+y the direction they face, +z up, metres. The person stands in G on the floor
(z = 0) at ``distance`` in front of the origin, facing it (plus a yaw offset):
p_G = R_z(ψ) (p_B + sway) + (x₀, y₀, 0), with R_z(ψ) taking +y_B to the facing
direction. Segment lengths are fractions of standing height H after Drillis &
Contini (1966): upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, shoulder height
0.818 H, biacromial width 0.259 H, hip joint height 0.53 H, knee 0.285 H, ankle 0.039 H.

Arm pose per arm, the globe convention of shoulder motion:
- elevation θ: 0 hanging down, 90° horizontal, 180° straight up;
- plane of elevation φ: 0 in the frontal plane (sideways, outwards), 90° forward;
- elbow flexion β: 0 straight.
Upper-arm direction u = (λ sinθ cosφ, sinθ sinφ, −cosθ) with λ = +1 right, −1 left.
The elbow bends toward w = unit(r − (r·u)u), r = forward + ½·medial, so the
forearm direction is f = cos β·u + sin β·w (forward when the arm hangs, medial when
it points forward). The hand continues the forearm with a 10° flexion toward w.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "LAYOUT_INDEX",
    "MASTER_JOINTS",
    "ArmPose",
    "BodyModel",
    "arm_directions",
    "body_skeleton",
    "hand_path_length",
    "sample_arm_pose",
    "still_skeleton",
]

#: Every point the model computes. The first 18 are the COCO/OpenPose order.
MASTER_JOINTS: tuple[str, ...] = (
    "nose", "neck", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist",
    "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "r_eye", "l_eye", "r_ear",
    "l_ear",
    "head", "spine_base", "spine_mid", "neck_kinect", "spine_shoulder",
    "r_hand", "r_hand_tip", "r_thumb", "l_hand", "l_hand_tip", "l_thumb", "r_foot", "l_foot",
)
_J = {name: i for i, name in enumerate(MASTER_JOINTS)}

#: Rows of the master array that make each layout, in the layout's own order
#: (gesture_bridge.frames.LAYOUTS).
LAYOUT_INDEX: dict[str, np.ndarray] = {
    "coco18": np.arange(18),
    "kinect_v2": np.array([_J[n] for n in (
        "spine_base", "spine_mid", "neck_kinect", "head",
        "l_shoulder", "l_elbow", "l_wrist", "l_hand",
        "r_shoulder", "r_elbow", "r_wrist", "r_hand",
        "l_hip", "l_knee", "l_ankle", "l_foot",
        "r_hip", "r_knee", "r_ankle", "r_foot",
        "spine_shoulder", "l_hand_tip", "l_thumb", "r_hand_tip", "r_thumb",
    )]),
}

#: Master rows moved by wrist tremor (full) and elbow (a third).
TREMOR_FULL = {"r": [_J[n] for n in ("r_wrist", "r_hand", "r_hand_tip", "r_thumb")],
               "l": [_J[n] for n in ("l_wrist", "l_hand", "l_hand_tip", "l_thumb")]}
TREMOR_ELBOW = {"r": _J["r_elbow"], "l": _J["l_elbow"]}

_HEAD_ROWS = [_J[n] for n in ("nose", "r_eye", "l_eye", "r_ear", "l_ear", "head")]
_WRIST_FLEX = np.radians(10.0)


@dataclass(frozen=True, slots=True)
class BodyModel:
    """Segment lengths and fixed joint positions of one person, metres (frame B)."""

    height: float
    upper_arm: float
    forearm: float
    hand: float
    shoulder_half: float
    shoulder_z: float
    #: (M, 3) rest positions of the points that do not depend on the arms (B frame).
    rest: np.ndarray

    @classmethod
    def of_height(cls, height: float, rng: np.random.Generator | None = None) -> BodyModel:
        """Proportional model of a person ``height`` tall; ``rng`` adds ±3 % individuality."""
        def j() -> float:
            return 1.0 + (float(rng.uniform(-0.03, 0.03)) if rng is not None else 0.0)

        h = float(height)
        sh_half, sh_z = 0.129 * h * j(), 0.818 * h
        hip_half = 0.055 * h * j()
        rest = np.zeros((len(MASTER_JOINTS), 3))

        def put(name: str, x: float, y: float, z: float) -> None:
            rest[_J[name]] = (x * h, y * h, z * h)

        put("head", 0.0, 0.005, 0.925)
        put("nose", 0.0, 0.055, 0.915)
        put("r_eye", 0.018, 0.045, 0.936)
        put("l_eye", -0.018, 0.045, 0.936)
        put("r_ear", 0.043, 0.0, 0.925)
        put("l_ear", -0.043, 0.0, 0.925)
        put("neck_kinect", 0.0, -0.005, 0.852)
        put("spine_shoulder", 0.0, -0.01, 0.812)
        put("spine_mid", 0.0, -0.012, 0.67)
        put("spine_base", 0.0, -0.005, 0.53)
        rest[_J["r_hip"]] = (hip_half, 0.0, 0.52 * h)
        rest[_J["l_hip"]] = (-hip_half, 0.0, 0.52 * h)
        put("r_knee", 0.058, 0.012, 0.285)
        put("l_knee", -0.058, 0.012, 0.285)
        put("r_ankle", 0.062, -0.005, 0.039)
        put("l_ankle", -0.062, -0.005, 0.039)
        put("r_foot", 0.068, 0.07, 0.012)
        put("l_foot", -0.068, 0.07, 0.012)
        rest[_J["r_shoulder"]] = (sh_half, 0.0, sh_z)
        rest[_J["l_shoulder"]] = (-sh_half, 0.0, sh_z)
        return cls(height=h, upper_arm=0.186 * h * j(), forearm=0.146 * h * j(),
                   hand=0.108 * h * j(), shoulder_half=sh_half, shoulder_z=sh_z, rest=rest)


@dataclass(frozen=True, slots=True)
class ArmPose:
    """One arm's posture, radians (see the module docstring)."""

    elevation: float
    plane: float
    flexion: float

    def as_array(self) -> np.ndarray:
        return np.array([self.elevation, self.plane, self.flexion])


def arm_directions(side: str, theta: np.ndarray, phi: np.ndarray, beta: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper-arm direction u, bend direction w, forearm direction f, each (F, 3) in B."""
    lam = 1.0 if side == "r" else -1.0
    st = np.sin(theta)
    u = np.stack([lam * st * np.cos(phi), st * np.sin(phi), -np.cos(theta)], axis=1)
    r = np.array([-0.5 * lam, 1.0, 0.0])
    w = r[None, :] - (u @ r)[:, None] * u
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    f = np.cos(beta)[:, None] * u + np.sin(beta)[:, None] * w
    return u, w, f


_Range = tuple[float, float]
_POSE_RANGES_DEG: dict[str, tuple[_Range, _Range, _Range]] = {
    # kind: (elevation, plane, flexion) ranges in degrees
    "up": ((153.0, 177.0), (-12.0, 28.0), (0.0, 18.0)),
    "side": ((80.0, 100.0), (-8.0, 14.0), (0.0, 14.0)),
    "down": ((3.0, 13.0), (-10.0, 30.0), (2.0, 12.0)),
    "idle": ((3.0, 14.0), (-10.0, 35.0), (4.0, 18.0)),
    "over_sensor": ((20.0, 32.0), (75.0, 95.0), (70.0, 90.0)),
}

#: Natural arm postures that are none of the gestures (for ``random``): reaching
#: forward, arm half raised in front or low to the side, hand at the chest or hip.
_RANDOM_REGIONS_DEG = (
    ((30.0, 100.0), (70.0, 95.0), (0.0, 80.0)),
    ((20.0, 55.0), (-10.0, 60.0), (0.0, 60.0)),
    ((0.0, 25.0), (-10.0, 40.0), (0.0, 40.0)),
    ((15.0, 45.0), (20.0, 75.0), (70.0, 115.0)),
)


def sample_arm_pose(kind: str, rng: np.random.Generator) -> ArmPose:
    """A natural instance of an arm posture kind (``up``, ``side``, ``down``, ``idle``,
    ``over_sensor``, ``random``), drawn uniformly within its ranges."""
    if kind == "random":
        ranges = _RANDOM_REGIONS_DEG[int(rng.integers(len(_RANDOM_REGIONS_DEG)))]
    else:
        ranges = _POSE_RANGES_DEG[kind]
    e, p, f = (np.radians(rng.uniform(lo, hi)) for lo, hi in ranges)
    return ArmPose(float(e), float(p), float(f))


def _shoulders(model: BodyModel, theta_r: np.ndarray, theta_l: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder positions (F, 3) in B; a raised arm lifts and draws in its shoulder."""
    out = []
    for side, theta in (("r", theta_r), ("l", theta_l)):
        x = np.clip((theta - np.pi / 2) / (np.pi / 2), 0.0, 1.0)
        lift = x * x * (3.0 - 2.0 * x)
        lam = 1.0 if side == "r" else -1.0
        s = np.empty((theta.size, 3))
        s[:, 0] = lam * (model.shoulder_half - 0.008 * model.height * lift)
        s[:, 1] = 0.0
        s[:, 2] = model.shoulder_z + 0.018 * model.height * lift
        out.append(s)
    return out[0], out[1]


def _arm_chain(model: BodyModel, side: str, shoulder: np.ndarray, q: np.ndarray
               ) -> dict[str, np.ndarray]:
    theta, phi, beta = q[:, 0], q[:, 1], q[:, 2]
    u, w, f = arm_directions(side, theta, phi, beta)
    elbow = shoulder + model.upper_arm * u
    wrist = elbow + model.forearm * f
    hb = beta + _WRIST_FLEX
    hdir = np.cos(hb)[:, None] * u + np.sin(hb)[:, None] * w
    thumb_side = -np.sin(hb)[:, None] * u + np.cos(hb)[:, None] * w
    return {
        "elbow": elbow, "wrist": wrist,
        "hand": wrist + 0.40 * model.hand * hdir,
        "hand_tip": wrist + 0.95 * model.hand * hdir,
        "thumb": wrist + 0.45 * model.hand * hdir + 0.22 * model.hand * thumb_side,
    }


def hand_path_length(model: BodyModel, q0: np.ndarray, q1: np.ndarray, n: int = 16) -> float:
    """Longest path of either hand tip (m), the fastest point of the arm, for a straight
    move in angle space from q0 to q1.

    ``q`` is the 6-vector (θ_r, φ_r, β_r, θ_l, φ_l, β_l), radians.
    """
    s = np.linspace(0.0, 1.0, n)[:, None]
    q = q0[None, :] + (q1 - q0)[None, :] * s
    sr, sl = _shoulders(model, q[:, 0], q[:, 3])
    best = 0.0
    for side, sh, qa in (("r", sr, q[:, 0:3]), ("l", sl, q[:, 3:6])):
        wr = _arm_chain(model, side, sh, qa)["hand_tip"]
        best = max(best, float(np.linalg.norm(np.diff(wr, axis=0), axis=1).sum()))
    return best


def still_skeleton(model: BodyModel, upper: dict[str, np.ndarray], fore: dict[str, np.ndarray]
                   ) -> np.ndarray:
    """All master joints in B, (F, M, 3) metres: ``model`` standing still, head straight,
    each arm (``"r"``, ``"l"``) with its upper arm along ``upper[side]`` and its forearm
    along ``fore[side]`` ((F, 3) unit vectors in B), the hand continuing the forearm.

    For poses given as segment directions rather than angles (the vocabulary linter's
    grid); shoulders (lifted with the arm's elevation), neck and the hand's points as
    :func:`body_skeleton` places them.
    """
    u = {s: np.atleast_2d(np.asarray(upper[s], float)) for s in "rl"}
    f = {s: np.atleast_2d(np.asarray(fore[s], float)) for s in "rl"}
    nf = u["r"].shape[0]
    pts = np.broadcast_to(model.rest, (nf, *model.rest.shape)).copy()
    theta = {s: np.arccos(np.clip(-u[s][:, 2], -1.0, 1.0)) for s in "rl"}
    sr, sl = _shoulders(model, theta["r"], theta["l"])
    pts[:, _J["neck"]] = 0.5 * (sr + sl)
    for side, sh in (("r", sr), ("l", sl)):
        elbow = sh + model.upper_arm * u[side]
        wrist = elbow + model.forearm * f[side]
        for part, p in (("shoulder", sh), ("elbow", elbow), ("wrist", wrist),
                        ("hand", wrist + 0.40 * model.hand * f[side]),
                        ("hand_tip", wrist + 0.95 * model.hand * f[side]),
                        ("thumb", wrist + 0.45 * model.hand * f[side])):
            pts[:, _J[f"{side}_{part}"]] = p
    return pts


def body_skeleton(model: BodyModel, q: np.ndarray, *, sway: np.ndarray, yaw: np.ndarray,
                  head_turn: np.ndarray, origin: np.ndarray,
                  tremor_r: np.ndarray, tremor_l: np.ndarray) -> np.ndarray:
    """All master joints in G, (F, M, 3) metres.

    ``q`` (F, 6) arm angles (rad); ``sway`` (F, 2) horizontal displacement at the top of
    the head (B frame, m), scaled linearly with height above the ankles; ``yaw`` (F,)
    facing angle ψ (rad); ``head_turn`` (F, 2) head yaw and pitch (rad); ``origin`` (2,)
    floor position in G; ``tremor_*`` (F, 3) hand displacements in G (m).
    """
    nf = q.shape[0]
    pts = np.broadcast_to(model.rest, (nf, *model.rest.shape)).copy()
    sr, sl = _shoulders(model, q[:, 0], q[:, 3])
    pts[:, _J["r_shoulder"]] = sr
    pts[:, _J["l_shoulder"]] = sl
    pts[:, _J["neck"]] = 0.5 * (sr + sl)
    for side, sh, qa in (("r", sr, q[:, 0:3]), ("l", sl, q[:, 3:6])):
        chain = _arm_chain(model, side, sh, qa)
        for part, p in chain.items():
            pts[:, _J[f"{side}_{part}"]] = p

    # head: turn (about z) and nod (about x) around the top of the neck
    pivot = model.rest[_J["neck_kinect"]]
    rel = pts[:, _HEAD_ROWS] - pivot
    cy, sy = np.cos(head_turn[:, 0])[:, None], np.sin(head_turn[:, 0])[:, None]
    cp, sp = np.cos(head_turn[:, 1])[:, None], np.sin(head_turn[:, 1])[:, None]
    x, y, z = rel[..., 0], rel[..., 1], rel[..., 2]
    y, z = cp * y - sp * z, sp * y + cp * z
    x, y = cy * x - sy * y, sy * x + cy * y
    pts[:, _HEAD_ROWS] = np.stack([x, y, z], axis=-1) + pivot

    # postural sway: an inverted pendulum about the ankles
    z_a = 0.039 * model.height
    k = np.clip((pts[..., 2] - z_a) / (model.height - z_a), 0.0, None)
    pts[..., 0] += sway[:, 0:1] * k
    pts[..., 1] += sway[:, 1:2] * k

    # into G: rotate about z by ψ, translate to the floor position
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    gx = c * pts[..., 0] - s * pts[..., 1] + origin[0]
    gy = s * pts[..., 0] + c * pts[..., 1] + origin[1]
    out = np.stack([gx, gy, pts[..., 2]], axis=-1)

    for side, trem in (("r", tremor_r), ("l", tremor_l)):
        out[:, TREMOR_FULL[side]] += trem[:, None, :]
        out[:, TREMOR_ELBOW[side]] += trem / 3.0
    return out
