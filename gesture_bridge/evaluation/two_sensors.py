"""Two hand sensors looking at one ground-truth hand: the minimal simulation that the
self-calibration and fusion tests and ``tools/eval_fusion.py`` share.

The hand is the performer's kinematic hand (:func:`gesture_bridge.sources.performer.hand.
hand_geometry`, G coordinates); each sensor sees it through its ``T_G_sensor`` with
Gaussian joint noise (``noise``, m, per coordinate): both sensors see every joint. What a
sensor sees of a hand that turns (joints hidden by fingers or palm, noise growing with the
palm angle) is :mod:`gesture_bridge.sources.performer.occlusion`.

The paper's geometry (../shared/papers/multi-leapmotion-fusion.md, §2.3; reading notes
1.1 b): the bottom sensor B is a Leap at the origin of G (``LEAP_TO_G``), the side sensor S
sits at ᴮP_S = (−173, 300, 0) mm rotated R_z(−120°) in B's Leap coordinates
(:data:`PAPER_B_T_S`), so its +y reaches the shared workspace centre (0, 200, 0) mm of B.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gesture_bridge.frames import Finger, Hand, HandFrame
from gesture_bridge.sources.performer.hand import FINGERS, FingerAngles, hand_geometry
from gesture_bridge.tracking.calibration import LEAP_TO_G, transform_frame
from gesture_bridge.tracking.cell import axis_rotation

__all__ = ["PAPER_B_T_S", "calibration_motion", "calibration_views", "hand_frames",
           "paper_sensors", "rigid", "view"]


def rigid(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The 4×4 of a 3×3 rotation and a translation (m)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


#: ᴮT_S of the paper's 120° set-up, Leap coordinates of B, metres.
PAPER_B_T_S: np.ndarray = rigid(axis_rotation("z", math.radians(-120.0)),
                                np.array([-0.173, 0.300, 0.0]))


def paper_sensors() -> dict[str, np.ndarray]:
    """``T_G_sensor`` of the paper's two sensors, ``{"bottom": ..., "side": ...}``."""
    return {"bottom": LEAP_TO_G.copy(), "side": LEAP_TO_G @ PAPER_B_T_S}


def hand_frames(states: np.ndarray, times: np.ndarray, side: str = "right",
                angles: FingerAngles | None = None) -> list[HandFrame]:
    """Noise-free frames in G of the performer's hand in ``states`` (F, 11) at ``times``
    (its fingers from ``angles``, joint by joint, when given; else the states' curls)."""
    geom = hand_geometry(np.atleast_2d(states), side, angles=angles)
    out = []
    for k, t in enumerate(times):
        joints = geom.joints[k]
        fdir = joints[:, 3] - joints[:, 2]
        fdir = fdir / np.linalg.norm(fdir, axis=1, keepdims=True)
        fingers = tuple(Finger(name=FINGERS[i], extended=bool(geom.extended[k, i]),
                               joints=joints[i].copy(), direction=fdir[i]) for i in range(5))
        hand = Hand(side=side, palm_position=geom.palm[k].copy(),  # type: ignore[arg-type]
                    palm_normal=geom.normal[k].copy(), direction=geom.direction[k].copy(),
                    palm_velocity=np.zeros(3), grab_strength=float(geom.grab[k]),
                    fingers=fingers, pinch_strength=float(geom.pinch[k]), hand_id=1)
        out.append(HandFrame(timestamp=float(t), hands=(hand,)))
    return out


def view(frame: HandFrame, t_g_sensor: np.ndarray, *, noise: float = 0.0,
         rng: np.random.Generator | None = None, frame_id: str = "leap",
         clock_offset: float = 0.0) -> HandFrame:
    """``frame`` (G) as a sensor at ``t_g_sensor`` reports it: in its own coordinates, with
    N(0, ``noise``²) on every joint and palm coordinate, its clock ``clock_offset`` s ahead."""
    out = transform_frame(frame, np.linalg.inv(t_g_sensor), frame_id)
    out.timestamp = frame.timestamp + clock_offset
    if noise > 0.0:
        rng = rng if rng is not None else np.random.default_rng()
        for h in out.hands:
            h.palm_position = h.palm_position + rng.normal(0.0, noise, 3)
            for f in h.fingers:
                f.joints = f.joints + rng.normal(0.0, noise, f.joints.shape)
    return out


def calibration_motion(seconds: float = 5.0, rate: float = 110.0, *, roll_deg: float = 30.0,
                       travel: float = 0.06, turn_deg: float = 20.0) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """(times, states (F, 11)) of the paper's calibration: a flat hand, rolled ``roll_deg``
    toward the side sensor, moved slowly through the shared view (±``travel``/2 m about
    (0, 0, 0.2) m of G, Lissajous) and turned ±``turn_deg``/2 in roll and yaw."""
    t = np.arange(0.0, seconds, 1.0 / rate)
    w = 2.0 * math.pi / max(seconds, 1e-9)
    h = travel / 2.0
    states = np.zeros((t.size, 11))
    states[:, 0] = h * np.sin(w * t)
    states[:, 1] = h * np.sin(1.7 * w * t)
    states[:, 2] = 0.2 + 0.6 * h * np.sin(2.3 * w * t)
    a = math.radians(turn_deg) / 2.0
    states[:, 3] = a * np.sin(1.3 * w * t)
    states[:, 4] = 0.3 * a * np.sin(0.9 * w * t)
    states[:, 5] = math.radians(roll_deg) + a * np.sin(1.9 * w * t)
    states[:, 6:11] = 0.05
    return t, states


def calibration_views(seconds: float = 3.0, *, noise: float = 0.001, outliers: float = 0.0,
                      seed: int = 1, offset: float = 0.0,
                      motion: tuple[np.ndarray, np.ndarray] | None = None,
                      shape: Callable[[HandFrame], None] | None = None,
                      ) -> tuple[list[HandFrame], list[HandFrame], np.ndarray, int]:
    """(bottom frames, side frames, the true ᴮT_S, number of outliers) of the paper's set-up
    watching one hand: :func:`calibration_motion` (or ``motion``: (times, states)), each
    truth frame passed to ``shape`` first if given, both views with ``noise`` (m), the side's
    clock ``offset`` s ahead, and a fraction ``outliers`` of the side's frames replaced by a
    grossly wrong view (a random rigid error of 0.3–2.5 rad and σ 0.1 m, 10 mm noise)."""
    rng = np.random.default_rng(seed)
    t, states = motion if motion is not None else calibration_motion(seconds)
    truth = hand_frames(states, t)
    if shape is not None:
        for f in truth:
            shape(f)
    sensors = paper_sensors()
    a = [view(f, sensors["bottom"], noise=noise, rng=rng) for f in truth]
    b = [view(f, sensors["side"], noise=noise, rng=rng, clock_offset=offset) for f in truth]
    bad = rng.random(len(b)) < outliers
    for k in np.flatnonzero(bad):
        wrong = rigid(axis_rotation(rng.normal(size=3), rng.uniform(0.3, 2.5)),
                      rng.normal(0.0, 0.1, 3))
        b[k] = view(truth[k], sensors["side"] @ wrong, noise=0.01, rng=rng,
                    clock_offset=offset)
    return a, b, PAPER_B_T_S.copy(), int(bad.sum())
