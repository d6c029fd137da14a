"""A kinematic hand: palm pose and finger curls in, Leap-style joints out.

Coordinates are G as hand recognizers see it (Leap frame rotated, origin at the
device): +x the user's right, +y away from the user, +z up, metres.

Hand state (11 numbers): palm position p (3, m), yaw ψ, pitch ϑ, roll ρ (rad), and a
curl c ∈ [0, 1] per finger (thumb, index, middle, ring, pinky). The curl is the one-number
special case of the finger's joint angles (:class:`FingerAngles`): per finger a flexion at
each of its three joints (MCP, PIP, DIP; for the thumb the three joints of its chain) and a
lateral (abduction) angle at its MCP; curl c is the flexions c · F_j (:data:`FLEX_PER_CURL`)
and no abduction. Given ``angles``, :func:`hand_geometry` takes the fingers from them
instead of the state's curls.
Orientation: the rest hand is palm down with the fingers pointing away from the
user, direction d₀ = +y, palm normal n₀ = −z; the pose is R = R_z(ψ) R_x(ϑ) R_y(±ρ)
(ρ > 0 turns the thumb up on either hand). Thumb-side axis t = ±(d × n), + for a
right hand, so the right thumb is at −x when palm down.

A finger starts at its MCP, offset (a, b, c) along (d, t, n) from the palm centre,
with base direction u₀ = cos(σ + α) d + sin(σ + α) t (σ the splay, α the abduction, + toward
the thumb side; the thumb also tilts toward n). Its three segments (proximal, middle, distal,
lengths ℓ₁..ℓ₃) point at cumulative flexion angles A_j = Σ_{i≤j} φ_i toward the palm (φ_i
the joint flexions; with a curl, A_j = c · Σ_{i≤j} F_i): segment j has direction
cos A_j u₀ + sin A_j m, m = unit(n − (n·u₀)u₀) (for the thumb, toward 0.55 n − 0.85 t,
across the palm: with α < 0 it opposes, its tip swinging toward the little finger). Joint
positions: MCP, PIP, DIP, tip. For fingers 2–5 the geometry gives the fusion's features back
exactly (:func:`gesture_bridge.tracking.fusion.finger_features`): θ_s = φ₁ + φ₂ + φ₃ and
θ_l = σ + α, as long as the MCP flexion stays below 90°; the thumb bends out of the plane
those features measure in, so its θ_s and θ_l are its geometry's, not its φ's sum.

Derived quantities, consistent with that geometry:
- extended: the chord MCP→tip is within 40° of u₀ (``chord_deg``: that angle, so a
  finger near 40° is one whose sensor flag flickers, see ``PerformerSpec.flicker``);
- grab strength = clip((mean curl of the four fingers − 0.05) / 0.85, 0, 1), a finger's
  curl being Σφ / Σ F (:meth:`FingerAngles.curls`) when it is given by its joints;
- pinch strength = clip(1 − (d − 0.02 s) / (0.05 s), 0, 1), d the shortest thumb-tip to
  finger-tip distance, s the hand size.
Segment lengths and MCP offsets are taken from a real Leap v6 recording
(../shared/data/leap_v6/HandSplay-110fps.json) of an adult hand (size 1).

Aiming (:func:`aim_orientation`): the yaw ψ and pitch ϑ that put a point ``P`` on the
line through two joints A → B of a finger, palm position, roll and curls given. With
``c = B − A`` and ``w = P − A`` (plus optional azimuth/elevation offsets: an aim error),
it iterates ψ ← ψ + wrap(az(w) − az(c)), ϑ ← ϑ + el(w) − el(c), az = atan2(y, x),
el = atan2(z, ‖(x, y)‖): yaw turns the chord about +z exactly and pitch lifts it almost
one-for-one; A moves only by the few-cm MCP offset, so a few iterations reach 1e-9 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "CURL_CURLED",
    "CURL_EXTENDED",
    "CURL_FLAG_EDGE",
    "CURL_FIST",
    "CURL_RELAXED",
    "CURL_THUMB_TUCKED",
    "EXTENDED_CHORD_DEG",
    "FINGERS",
    "FLEX_PER_CURL",
    "FingerAngles",
    "HandGeometry",
    "aim_orientation",
    "hand_geometry",
    "orientation",
]

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")

#: Segment lengths (proximal, middle, distal), metres, for hand size 1.
_SEG = np.array([
    [0.040, 0.031, 0.021],
    [0.042, 0.025, 0.018],
    [0.045, 0.027, 0.018],
    [0.041, 0.026, 0.018],
    [0.032, 0.018, 0.016],
])
#: MCP offsets from the palm centre along (d, t, n), metres, for hand size 1.
_MCP = np.array([
    [-0.045, 0.025, 0.008],
    [0.018, 0.024, 0.0],
    [0.022, 0.002, 0.0],
    [0.018, -0.018, 0.0],
    [0.010, -0.036, 0.002],
])
#: Splay toward the thumb side (deg) and, for the thumb, tilt toward the palm normal.
_SPLAY = np.radians([35.0, 6.0, 0.0, -6.0, -13.0])
_THUMB_TILT = np.radians(10.0)
#: Flexion per unit curl at the three joints (deg).
_FLEX = np.radians(np.array([
    [35.0, 45.0, 65.0],
    [80.0, 100.0, 65.0],
    [80.0, 100.0, 65.0],
    [80.0, 100.0, 65.0],
    [80.0, 100.0, 65.0],
]))
_CUM_FLEX = np.cumsum(_FLEX, axis=1)
FLEX_PER_CURL: np.ndarray = _FLEX.copy()
"""(5, 3) rad: the flexion of each finger's MCP, PIP and DIP per unit curl."""
FLEX_PER_CURL.flags.writeable = False

#: A finger counts as extended when its MCP→tip chord is within this angle of u₀.
EXTENDED_CHORD_DEG = 40.0

#: Curl ranges that make a clearly extended, clearly curled, or relaxed finger.
CURL_EXTENDED = (0.0, 0.10)
CURL_CURLED = (0.78, 1.0)
CURL_FIST = (0.9, 1.0)
CURL_THUMB_TUCKED = (0.68, 1.0)
CURL_RELAXED = (0.38, 0.6)
#: Curl at which each finger's extended flag turns off (its chord at 40°), for a resting
#: hand whose flags sit on the edge.
CURL_FLAG_EDGE = np.array([0.54, 0.28, 0.29, 0.28, 0.28])


def orientation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray, side: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Direction d, palm normal n and thumb-side axis t, each (F, 3) unit vectors in G."""
    r = roll if side == "right" else -roll
    sr, cr = np.sin(r), np.cos(r)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    # R_x(pitch) R_y(roll) applied to d0 = +y and n0 = -z
    d = np.stack([np.zeros_like(cp), cp, sp], axis=1)
    n = np.stack([-sr, cr * sp, -cr * cp], axis=1)

    def rz(v: np.ndarray) -> np.ndarray:
        return np.stack([cy * v[:, 0] - sy * v[:, 1], sy * v[:, 0] + cy * v[:, 1], v[:, 2]],
                        axis=1)

    d, n = rz(d), rz(n)
    t = np.cross(d, n)
    if side == "left":
        t = -t
    return d, n, t


@dataclass(frozen=True, slots=True)
class HandGeometry:
    """Noise-free hand for F instants, G frame."""

    palm: np.ndarray
    """(F, 3) palm centre, m."""
    direction: np.ndarray
    """(F, 3) unit, palm → fingers."""
    normal: np.ndarray
    """(F, 3) unit, out of the palm."""
    joints: np.ndarray
    """(F, 5, 4, 3) MCP, PIP, DIP, tip per finger, m."""
    extended: np.ndarray
    """(F, 5) bool."""
    grab: np.ndarray
    """(F,) in [0, 1]."""
    pinch: np.ndarray
    """(F,) in [0, 1]."""
    chord_deg: np.ndarray
    """(F, 5) angle (deg) between each finger's MCP→tip chord and its base direction u₀."""


@dataclass(frozen=True)
class FingerAngles:
    """The fingers' joint angles for F instants (module docstring), rad."""

    flexion: np.ndarray
    """(F, 5, 3): flexion of each finger's MCP, PIP and DIP toward the palm, thumb to pinky."""
    abduction: np.ndarray
    """(F, 5): lateral angle at the MCP added to the finger's splay, + toward the thumb side."""

    def __post_init__(self) -> None:
        flex = np.asarray(self.flexion, dtype=float)
        abd = np.asarray(self.abduction, dtype=float)
        if flex.ndim == 2:
            flex = flex[None]
        if abd.ndim == 1:
            abd = abd[None]
        if flex.shape[1:] != (5, 3) or abd.shape[1:] != (5,) or (
                flex.shape[0] != abd.shape[0] and abd.shape[0] != 1):
            raise ValueError(f"FingerAngles: flexion must be (F, 5, 3) and abduction (F, 5) "
                             f"or (1, 5), got {flex.shape} and {abd.shape}")
        if not (np.isfinite(flex).all() and np.isfinite(abd).all()):
            raise ValueError("FingerAngles: angles must be finite")
        object.__setattr__(self, "flexion", flex)
        object.__setattr__(self, "abduction", np.broadcast_to(abd, flex.shape[:2]).copy())

    @classmethod
    def from_curls(cls, curls: np.ndarray) -> FingerAngles:
        """The one-curl special case: flexions c · :data:`FLEX_PER_CURL`, no abduction."""
        c = np.clip(np.atleast_2d(np.asarray(curls, dtype=float)), 0.0, 1.0)
        return cls(c[:, :, None] * _FLEX[None], np.zeros(c.shape))

    @classmethod
    def from_degrees(cls, flexion: object, abduction: object = (0.0,) * 5) -> FingerAngles:
        """One instant from degrees: ``flexion`` (5, 3) MCP, PIP, DIP, ``abduction`` (5,)."""
        return cls(np.radians(np.asarray(flexion, dtype=float)),
                   np.radians(np.asarray(abduction, dtype=float)))

    def __len__(self) -> int:
        return int(self.flexion.shape[0])

    def curls(self) -> np.ndarray:
        """(F, 5): each finger's equivalent curl, its flexion sum over the full curl's."""
        return self.flexion.sum(axis=2) / _CUM_FLEX[None, :, 2]

    def repeat(self, n: int) -> FingerAngles:
        """An instant (F = 1) held for ``n`` instants."""
        return FingerAngles(np.repeat(self.flexion[:1], n, axis=0),
                            np.repeat(self.abduction[:1], n, axis=0))

    def blend(self, other: FingerAngles, w: np.ndarray) -> FingerAngles:
        """(1 − w) self + w other, per instant (``w`` (F,)), joint by joint."""
        w = np.asarray(w, dtype=float)
        return FingerAngles(self.flexion + w[:, None, None] * (other.flexion - self.flexion),
                            self.abduction + w[:, None] * (other.abduction - self.abduction))


def hand_geometry(state: np.ndarray, side: str, size: float = 1.0,
                  angles: FingerAngles | None = None) -> HandGeometry:
    """Evaluate the hand model for states (F, 11) (see the module docstring); with
    ``angles`` (F instants, or one held) the fingers come from their joint angles and the
    state's curls are unused."""
    state = np.atleast_2d(state)
    p = state[:, 0:3]
    d, n, t = orientation(state[:, 3], state[:, 4], state[:, 5], side)
    nf = state.shape[0]
    if angles is None:
        curls = np.clip(state[:, 6:11], 0.0, 1.0)
        cum = None
        splay = None
    else:
        if len(angles) not in (1, nf):
            raise ValueError(f"hand_geometry: {len(angles)} instants of angles for {nf} states")
        cum = np.broadcast_to(np.cumsum(angles.flexion, axis=2), (nf, 5, 3))
        curls = np.clip(np.broadcast_to(angles.curls(), (nf, 5)), 0.0, 1.0)
        splay = _SPLAY[None, :] + np.broadcast_to(angles.abduction, (nf, 5))
    joints = np.empty((nf, 5, 4, 3))
    extended = np.empty((nf, 5), dtype=bool)
    chord_deg = np.empty((nf, 5))
    cos_thr = np.cos(np.radians(EXTENDED_CHORD_DEG))
    for i in range(5):
        a, b, c = _MCP[i] * size
        base = p + a * d + b * t + c * n
        if splay is None:
            u0 = np.cos(_SPLAY[i]) * d + np.sin(_SPLAY[i]) * t
        else:
            u0 = np.cos(splay[:, i])[:, None] * d + np.sin(splay[:, i])[:, None] * t
        if i == 0:
            u0 = np.cos(_THUMB_TILT) * u0 + np.sin(_THUMB_TILT) * n
            toward = 0.55 * n - 0.85 * t
        else:
            toward = n
        m = toward - np.sum(toward * u0, axis=1, keepdims=True) * u0
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        joints[:, i, 0] = base
        pos = base
        for j in range(3):
            ang = curls[:, i] * _CUM_FLEX[i, j] if cum is None else cum[:, i, j]
            seg = np.cos(ang)[:, None] * u0 + np.sin(ang)[:, None] * m
            pos = pos + _SEG[i, j] * size * seg
            joints[:, i, j + 1] = pos
        chord = joints[:, i, 3] - base
        cos_c = np.sum(chord * u0, axis=1) / np.linalg.norm(chord, axis=1)
        extended[:, i] = cos_c >= cos_thr
        chord_deg[:, i] = np.degrees(np.arccos(np.clip(cos_c, -1.0, 1.0)))
    grab = np.clip((curls[:, 1:].mean(axis=1) - 0.05) / 0.85, 0.0, 1.0)
    tips = joints[:, :, 3]
    dmin = np.linalg.norm(tips[:, 1:] - tips[:, 0:1], axis=2).min(axis=1)
    pinch = np.clip(1.0 - (dmin - 0.02 * size) / (0.05 * size), 0.0, 1.0)
    return HandGeometry(palm=p.copy(), direction=d, normal=n, joints=joints,
                        extended=extended, grab=grab, pinch=pinch, chord_deg=chord_deg)


def _az_el(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.arctan2(v[:, 1], v[:, 0]), np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))


def aim_orientation(state: np.ndarray, aim: np.ndarray, side: str, size: float = 1.0, *,
                    finger: int = 1, joints: tuple[int, int] = (0, 3),
                    offset: np.ndarray | None = None, iterations: int = 30,
                    tol: float = 1e-10) -> np.ndarray:
    """Yaw and pitch (F, 2), rad, aiming ``finger``'s joints[0] → joints[1] line at ``aim``.

    ``state`` (F, 11) gives the palm position, roll and curls (its yaw and pitch are the
    starting guess); ``aim`` (F, 3) or (3,) is the point in G; ``offset`` (F, 2) adds an
    azimuth/elevation error (rad) to the aimed direction. Finger 1 is the index, joints
    0..3 are MCP, PIP, DIP, tip. Iterates until the correction is below ``tol`` rad.
    """
    st = np.array(np.atleast_2d(state), dtype=float)
    target = np.broadcast_to(np.asarray(aim, dtype=float), (st.shape[0], 3))
    for _ in range(iterations):
        g = hand_geometry(st, side, size)
        a = g.joints[:, finger, joints[0]]
        az_c, el_c = _az_el(g.joints[:, finger, joints[1]] - a)
        az_w, el_w = _az_el(target - a)
        if offset is not None:
            az_w = az_w + offset[:, 0]
            el_w = el_w + offset[:, 1]
        d_az = np.angle(np.exp(1j * (az_w - az_c)))
        d_el = el_w - el_c
        st[:, 3] += d_az
        st[:, 4] = np.clip(st[:, 4] + d_el, -1.45, 1.45)
        if max(float(np.max(np.abs(d_az), initial=0.0)),
               float(np.max(np.abs(d_el), initial=0.0))) < tol:
            break
    return st[:, 3:5].copy()
