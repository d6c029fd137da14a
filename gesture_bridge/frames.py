"""Tracking frames: what every source yields and every recognizer reads.

SI units inside (metres, seconds, radians). Sources convert at their boundary
(Leap reports millimetres). Every frame carries the sensor's timestamp and the
local arrival time (``time.monotonic_ns()``), so latency is measurable at every
stage (DESIGN.md §1, §7).

Coordinates: each frame says which coordinate frame its positions are in
(``frame_id``): the sensor's own (``"kinect"``, ``"leap"``) or the cell frame
``"G"`` once a calibration has been applied.

Conventions for body skeletons expressed in G by the synthetic performer and
by calibrated sources: +z up, and the person's own left/right (a joint named
``LShoulder`` is the person's left shoulder, whatever the camera sees).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Union

import numpy as np

# --- skeleton layouts -------------------------------------------------------

#: COCO / OpenPose 18-keypoint body layout, as the body-gesture paper's tracker.
COCO18: tuple[str, ...] = (
    "Nose", "Neck",
    "RShoulder", "RElbow", "RWrist",
    "LShoulder", "LElbow", "LWrist",
    "RHip", "RKnee", "RAnkle",
    "LHip", "LKnee", "LAnkle",
    "REye", "LEye", "REar", "LEar",
)

#: Kinect for Windows v2 JointType order (25 joints).
KINECT_V2_25: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)

LAYOUTS: dict[str, tuple[str, ...]] = {"coco18": COCO18, "kinect_v2": KINECT_V2_25}

#: Layout-independent joint names that vocabularies use, mapped per layout.
#: A vocabulary says ``left_wrist``; the recognizer finds it in whatever layout
#: the frame has.
CANONICAL_JOINTS: dict[str, dict[str, str]] = {
    "coco18": {
        "head": "Nose", "neck": "Neck",
        "left_shoulder": "LShoulder", "left_elbow": "LElbow", "left_wrist": "LWrist",
        "right_shoulder": "RShoulder", "right_elbow": "RElbow", "right_wrist": "RWrist",
        "left_hip": "LHip", "right_hip": "RHip",
        "left_knee": "LKnee", "right_knee": "RKnee",
        "left_ankle": "LAnkle", "right_ankle": "RAnkle",
    },
    "kinect_v2": {
        "head": "Head", "neck": "Neck", "spine_base": "SpineBase", "spine_mid": "SpineMid",
        "spine_shoulder": "SpineShoulder",
        "left_shoulder": "ShoulderLeft", "left_elbow": "ElbowLeft", "left_wrist": "WristLeft",
        "left_hand": "HandLeft", "left_hand_tip": "HandTipLeft", "left_thumb": "ThumbLeft",
        "right_shoulder": "ShoulderRight", "right_elbow": "ElbowRight",
        "right_wrist": "WristRight", "right_hand": "HandRight",
        "right_hand_tip": "HandTipRight", "right_thumb": "ThumbRight",
        "left_hip": "HipLeft", "right_hip": "HipRight",
        "left_knee": "KneeLeft", "right_knee": "KneeRight",
        "left_ankle": "AnkleLeft", "right_ankle": "AnkleRight",
        "left_foot": "FootLeft", "right_foot": "FootRight",
    },
}

#: Canonical joints present in every layout: what a portable vocabulary may name.
PORTABLE_JOINTS: frozenset[str] = frozenset(
    set.intersection(*(set(m) for m in CANONICAL_JOINTS.values()))
)


@dataclass(slots=True)
class BodyFrame:
    """One skeleton from a body tracker.

    ``joints`` is an (N, 3) float array in ``frame_id`` coordinates, metres, in
    the order of ``LAYOUTS[layout]``. ``confidence`` is (N,) in [0, 1]; a joint
    that is not tracked has confidence 0 and NaN coordinates, never a zero
    position.
    """

    timestamp: float
    """Sensor time of the frame, seconds (monotonic within one source)."""
    layout: str
    joints: np.ndarray
    confidence: np.ndarray
    arrival_ns: int = 0
    """Local ``time.monotonic_ns()`` when the frame reached us."""
    frame_id: str = "G"
    body_id: int = 0
    kind: Literal["body"] = "body"

    def index(self, name: str) -> int:
        """Index of a joint given by its layout name or its canonical name."""
        names = LAYOUTS[self.layout]
        canon = CANONICAL_JOINTS[self.layout].get(name)
        return names.index(canon if canon is not None else name)

    def joint(self, name: str) -> np.ndarray | None:
        """Position of a joint (metres), or None when it is not tracked."""
        i = self.index(name)
        if self.confidence[i] <= 0.0 or not np.all(np.isfinite(self.joints[i])):
            return None
        return self.joints[i]


FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(slots=True)
class Finger:
    """One finger of a tracked hand.

    ``joints`` is a (4, 3) array: metacarpophalangeal (MCP), proximal
    interphalangeal (PIP), distal interphalangeal (DIP) and tip positions,
    metres, in the hand frame's ``frame_id`` coordinates (Leap: mcp, pip, dip,
    tip positions).
    """

    name: str
    extended: bool
    joints: np.ndarray
    direction: np.ndarray
    """Unit vector, tip direction."""

    @property
    def tip(self) -> np.ndarray:
        return self.joints[3]


@dataclass(slots=True)
class Hand:
    """One tracked hand (Leap-style), metres and metres per second."""

    side: Literal["left", "right"]
    palm_position: np.ndarray
    palm_normal: np.ndarray
    """Unit vector out of the palm."""
    direction: np.ndarray
    """Unit vector from the palm toward the fingers."""
    palm_velocity: np.ndarray
    grab_strength: float
    """0 open hand .. 1 fist."""
    fingers: tuple[Finger, ...]
    """In FINGER_NAMES order: thumb, index, middle, ring, pinky."""
    pinch_strength: float = 0.0
    confidence: float = 1.0
    hand_id: int = 0

    def finger(self, name: str) -> Finger:
        return self.fingers[FINGER_NAMES.index(name)]

    @property
    def extended_count(self) -> int:
        return sum(1 for f in self.fingers if f.extended)


def mirrored_hand(hand: Hand, x0: float = 0.0, id_offset: int = 1_000_000,
                  extended: Sequence[bool] | None = None) -> Hand:
    """``hand`` reflected in the plane x = ``x0`` of its frame: the other side, ``hand_id``
    + ``id_offset``; ``extended`` (five flags) replaces the fingers' flags when given."""
    m = np.array([-1.0, 1.0, 1.0])
    shift = np.array([2.0 * x0, 0.0, 0.0])
    flags = list(extended) if extended is not None else [f.extended for f in hand.fingers]
    return Hand(
        side="left" if hand.side == "right" else "right",
        palm_position=hand.palm_position * m + shift, palm_normal=hand.palm_normal * m,
        direction=hand.direction * m, palm_velocity=hand.palm_velocity * m,
        grab_strength=hand.grab_strength,
        fingers=tuple(Finger(name=f.name, extended=bool(e), joints=f.joints * m + shift,
                             direction=f.direction * m)
                      for f, e in zip(hand.fingers, flags, strict=True)),
        pinch_strength=hand.pinch_strength, confidence=hand.confidence,
        hand_id=hand.hand_id + id_offset)


@dataclass(slots=True)
class HandFrame:
    """0..2 hands from a hand tracker at one instant."""

    timestamp: float
    hands: tuple[Hand, ...]
    arrival_ns: int = 0
    frame_id: str = "G"
    kind: Literal["hand"] = "hand"

    def hand(self, side: str) -> Hand | None:
        for h in self.hands:
            if h.side == side:
                return h
        return None


TrackingFrame = Union[BodyFrame, HandFrame]


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """A labelled span from a synthetic performer or an annotated recording."""

    gesture: str
    """Gesture name as the performer's script says it (e.g. ``UP``), or ``idle``."""
    start: float
    end: float
    """Sensor-time span in seconds, end exclusive."""
    modality: Literal["body", "hand"] = "body"
    extra: dict = field(default_factory=dict)


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` normalized; a zero vector stays zero."""
    n = float(math.sqrt(float(np.dot(v, v))))
    return v / n if n > 0.0 else v


# --- JSON Lines (record / replay) ------------------------------------------

def frame_to_dict(frame: TrackingFrame) -> dict:
    """A frame as plain JSON types; inverse of :func:`frame_from_dict`."""
    if isinstance(frame, BodyFrame):
        joints = [[None if not math.isfinite(c) else float(c) for c in j] for j in frame.joints]
        return {
            "kind": "body", "t": frame.timestamp, "layout": frame.layout,
            "frame_id": frame.frame_id, "body_id": frame.body_id,
            "joints": joints, "confidence": [float(c) for c in frame.confidence],
        }
    return {
        "kind": "hand", "t": frame.timestamp, "frame_id": frame.frame_id,
        "hands": [
            {
                "side": h.side, "id": h.hand_id, "palm_position": h.palm_position.tolist(),
                "palm_normal": h.palm_normal.tolist(), "direction": h.direction.tolist(),
                "palm_velocity": h.palm_velocity.tolist(), "grab": h.grab_strength,
                "pinch": h.pinch_strength, "confidence": h.confidence,
                "fingers": [
                    {"name": f.name, "extended": f.extended, "joints": f.joints.tolist(),
                     "direction": f.direction.tolist()}
                    for f in h.fingers
                ],
            }
            for h in frame.hands
        ],
    }


def frame_from_dict(d: dict, arrival_ns: int = 0) -> TrackingFrame:
    """Build a frame from :func:`frame_to_dict` output. Raises KeyError/ValueError if malformed."""
    kind = d["kind"]
    if kind == "body":
        layout = d["layout"]
        if layout not in LAYOUTS:
            raise ValueError(f"unknown skeleton layout {layout!r}")
        joints = np.array(
            [[math.nan if c is None else float(c) for c in j] for j in d["joints"]], dtype=float
        )
        if joints.shape != (len(LAYOUTS[layout]), 3):
            raise ValueError(f"layout {layout} needs {len(LAYOUTS[layout])} joints, "
                             f"got {joints.shape}")
        return BodyFrame(
            timestamp=float(d["t"]), layout=layout, joints=joints,
            confidence=np.array(d["confidence"], dtype=float), arrival_ns=arrival_ns,
            frame_id=d.get("frame_id", "G"), body_id=int(d.get("body_id", 0)),
        )
    if kind == "hand":
        hands = []
        for h in d["hands"]:
            fingers = tuple(
                Finger(name=f["name"], extended=bool(f["extended"]),
                       joints=np.array(f["joints"], dtype=float),
                       direction=np.array(f["direction"], dtype=float))
                for f in h["fingers"]
            )
            hands.append(Hand(
                side=h["side"], palm_position=np.array(h["palm_position"], dtype=float),
                palm_normal=np.array(h["palm_normal"], dtype=float),
                direction=np.array(h["direction"], dtype=float),
                palm_velocity=np.array(h["palm_velocity"], dtype=float),
                grab_strength=float(h["grab"]), fingers=fingers,
                pinch_strength=float(h.get("pinch", 0.0)),
                confidence=float(h.get("confidence", 1.0)), hand_id=int(h.get("id", 0)),
            ))
        return HandFrame(timestamp=float(d["t"]), hands=tuple(hands), arrival_ns=arrival_ns,
                         frame_id=d.get("frame_id", "G"))
    raise ValueError(f"unknown frame kind {kind!r}")
