"""Frames and decoder state as Foxglove messages: pure functions, plain JSON types out.

Scene entities are for looking at, so their coordinates are rounded to 10 µm (the raw
frame channels keep every bit); each entity lives :data:`LIFETIME_NS` unless refreshed, so
a hand that leaves the sensor leaves the picture.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from gesture_bridge.frames import LAYOUTS, BodyFrame, HandFrame

LIFETIME_NS = 250_000_000
"""How long a skeleton or hand stays drawn without a newer frame (a few frames' gap)."""

_DIGITS = 5

#: Bones drawn per body layout, by joint name.
BONES: dict[str, tuple[tuple[str, str], ...]] = {
    "coco18": (
        ("Neck", "RShoulder"), ("RShoulder", "RElbow"), ("RElbow", "RWrist"),
        ("Neck", "LShoulder"), ("LShoulder", "LElbow"), ("LElbow", "LWrist"),
        ("Neck", "RHip"), ("RHip", "RKnee"), ("RKnee", "RAnkle"),
        ("Neck", "LHip"), ("LHip", "LKnee"), ("LKnee", "LAnkle"),
        ("Neck", "Nose"), ("Nose", "REye"), ("REye", "REar"), ("Nose", "LEye"),
        ("LEye", "LEar"),
    ),
    "kinect_v2": (
        ("SpineBase", "SpineMid"), ("SpineMid", "SpineShoulder"), ("SpineShoulder", "Neck"),
        ("Neck", "Head"),
        ("SpineShoulder", "ShoulderLeft"), ("ShoulderLeft", "ElbowLeft"),
        ("ElbowLeft", "WristLeft"), ("WristLeft", "HandLeft"), ("HandLeft", "HandTipLeft"),
        ("WristLeft", "ThumbLeft"),
        ("SpineShoulder", "ShoulderRight"), ("ShoulderRight", "ElbowRight"),
        ("ElbowRight", "WristRight"), ("WristRight", "HandRight"),
        ("HandRight", "HandTipRight"), ("WristRight", "ThumbRight"),
        ("SpineBase", "HipLeft"), ("HipLeft", "KneeLeft"), ("KneeLeft", "AnkleLeft"),
        ("AnkleLeft", "FootLeft"),
        ("SpineBase", "HipRight"), ("HipRight", "KneeRight"), ("KneeRight", "AnkleRight"),
        ("AnkleRight", "FootRight"),
    ),
}
_BONE_ARRAYS = {layout: np.array([(LAYOUTS[layout].index(a), LAYOUTS[layout].index(b))
                                  for a, b in bones]) for layout, bones in BONES.items()}

BODY_COLOR = {"r": 0.2, "g": 0.8, "b": 0.3, "a": 1.0}
HAND_COLOR = {"left": {"r": 0.25, "g": 0.55, "b": 1.0, "a": 1.0},
              "right": {"r": 1.0, "g": 0.5, "b": 0.15, "a": 1.0}}
TOOL_COLOR = {"r": 0.9, "g": 0.9, "b": 0.2, "a": 1.0}
DRIVE_COLOR = {"enabled": {"r": 0.2, "g": 0.9, "b": 0.2, "a": 1.0},
               "disabled": {"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0}}
FAULT_COLOR = {"r": 1.0, "g": 0.15, "b": 0.15, "a": 1.0}
_IDENTITY_Q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY_Q}


def stamp(ns: int) -> dict:
    """A Foxglove time from nanoseconds (negative clamps to 0)."""
    ns = max(0, int(ns))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pt(p: Sequence[float]) -> dict:
    return {"x": round(float(p[0]), _DIGITS), "y": round(float(p[1]), _DIGITS),
            "z": round(float(p[2]), _DIGITS)}


def _pose(p: Sequence[float], q: Mapping[str, float] = _IDENTITY_Q) -> dict:
    return {"position": _pt(p), "orientation": dict(q)}


def _entity(ns: int, frame_id: str, entity_id: str, *, lines: list | None = None,
            spheres: list | None = None, arrows: list | None = None, texts: list | None = None,
            lifetime_ns: int = LIFETIME_NS, metadata: Mapping[str, str] | None = None) -> dict:
    return {"timestamp": stamp(ns), "frame_id": frame_id, "id": entity_id,
            "lifetime": {"sec": lifetime_ns // 1_000_000_000,
                         "nsec": lifetime_ns % 1_000_000_000},
            "frame_locked": False,
            "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
            "arrows": arrows or [], "cubes": [], "spheres": spheres or [], "cylinders": [],
            "lines": lines or [], "triangles": [], "texts": texts or [], "models": []}


def _line_list(points: list[dict], color: dict, thickness: float) -> dict:
    return {"type": 2, "pose": _ORIGIN, "thickness": thickness, "scale_invariant": False,
            "points": points, "color": color, "colors": [], "indices": []}


def _sphere(p: Sequence[float], size: float, color: dict) -> dict:
    return {"pose": _pose(p), "size": {"x": size, "y": size, "z": size}, "color": color}


def _text(p: Sequence[float], text: str, color: dict, size: float = 14.0) -> dict:
    return {"pose": _pose(p), "billboard": True, "font_size": size, "scale_invariant": True,
            "color": color, "text": text}


def _points(arr: np.ndarray) -> list[dict]:
    """Rows of an (N, 3) array as Foxglove points, rounded (one numpy call, not N)."""
    return [{"x": x, "y": y, "z": z} for x, y, z in np.round(arr, _DIGITS).tolist()]


def body_scene(frame: BodyFrame, ns: int) -> dict:
    """A ``foxglove.SceneUpdate``: the skeleton's bones (untracked joints left out) and head."""
    j = frame.joints
    ok = np.isfinite(j).all(axis=1) & (frame.confidence > 0.0)
    pairs = _BONE_ARRAYS.get(frame.layout)
    points: list[dict] = []
    if pairs is not None:
        keep = ok[pairs[:, 0]] & ok[pairs[:, 1]]
        points = _points(j[pairs[keep].reshape(-1)])
    spheres = []
    try:
        head = frame.index("head")
    except (KeyError, ValueError):
        head = None
    if head is not None and ok[head]:
        spheres.append(_sphere(j[head], 0.18, BODY_COLOR))
    entity = _entity(ns, frame.frame_id, f"body/{frame.body_id}",
                     lines=[_line_list(points, BODY_COLOR, 0.02)], spheres=spheres,
                     metadata={"layout": frame.layout})
    return {"deletions": [], "entities": [entity]}


_CHAIN = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
"""Bones of one finger in (palm, MCP, PIP, DIP, tip): palm→MCP and the three phalanges."""


def hand_scene(frame: HandFrame, ns: int) -> dict:
    """A ``foxglove.SceneUpdate``: each hand's bones (palm to each finger's MCP, then the
    phalanges), its palm and fingertips, an arrow along the palm normal. A side that is
    not in the frame is deleted."""
    entities = []
    present = set()
    for h in frame.hands:
        present.add(h.side)
        color = HAND_COLOR.get(h.side, BODY_COLOR)
        palm = h.palm_position
        chains = np.empty((5, 5, 3))  # per finger: palm, MCP, PIP, DIP, tip
        chains[:, 0] = palm
        chains[:, 1:] = [f.joints for f in h.fingers]
        points = _points(chains[:, _CHAIN.reshape(-1)].reshape(-1, 3))
        tips = [{"pose": {"position": p, "orientation": _IDENTITY_Q}, "size": _TIP, "color": color}
                for p in _points(chains[:, 4])]
        arrows = [{"pose": _pose(palm, _quat_x_to(h.palm_normal)), "shaft_length": 0.05,
                   "shaft_diameter": 0.005, "head_length": 0.015, "head_diameter": 0.012,
                   "color": color}]
        entities.append(_entity(
            ns, frame.frame_id, f"hand/{h.side}",
            lines=[_line_list(points, color, 0.006)],
            spheres=[_sphere(palm, 0.025, color), *tips], arrows=arrows,
            metadata={"grab": f"{h.grab_strength:.2f}", "pinch": f"{h.pinch_strength:.2f}",
                      "extended": str(h.extended_count)}))
    deletions = [{"timestamp": stamp(ns), "type": 0, "id": f"hand/{side}"}
                 for side in ("left", "right") if side not in present]
    return {"deletions": deletions, "entities": entities}


_TIP = {"x": 0.012, "y": 0.012, "z": 0.012}


def _quat_x_to(v: np.ndarray) -> dict:
    """The shortest rotation taking +x to ``v`` (a Foxglove arrow points along its +x)."""
    x, y, z = (float(c) for c in v)
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0 or not math.isfinite(n):
        return dict(_IDENTITY_Q)
    w = 1.0 + x / n
    if w < 1e-9:  # opposite: half a turn about z
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    qy, qz = -z / n, y / n  # axis x × u, scalar 1 + x·u, then normalized
    m = math.sqrt(qy * qy + qz * qz + w * w)
    return {"x": 0.0, "y": qy / m, "z": qz / m, "w": w / m}


def transform(ns: int, parent: str, child: str, matrix_or_pose: np.ndarray | Sequence[float]
              ) -> dict:
    """One ``foxglove.FrameTransform`` from a 4×4 matrix or an (x, y, z, qx, qy, qz, qw) pose."""
    m = np.asarray(matrix_or_pose, dtype=float)
    if m.shape == (4, 4):
        t = m[:3, 3]
        qx, qy, qz, qw = _matrix_quat(m[:3, :3])
    else:
        t = m[:3]
        qx, qy, qz, qw = (float(v) for v in m[3:7])
    return {"timestamp": stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def _matrix_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix as a unit quaternion (x, y, z, w), Shepperd's method."""
    tr = float(np.trace(r))
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4)
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2.0
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = (v[0], v[1], v[2], (r[k, j] - r[j, k]) / s)
    return tuple(float(c) for c in q)  # type: ignore[return-value]


def transforms(items: Iterable[dict]) -> dict:
    """A ``foxglove.FrameTransforms`` of the given transforms."""
    return {"transforms": list(items)}


def parse_state(fields: Sequence[tuple[str, str]]) -> dict:
    """A STATE event's fields as a ``gesture_bridge.DecoderState`` (numbers parsed; a field
    that does not parse stays only in ``fields``)."""
    raw = dict(fields)
    arms: dict[str, dict] = {}
    grippers: dict[str, list[float]] = {}
    for key, value in raw.items():
        name, dot, what = key.rpartition(".")
        if not dot or what not in ("tcp", "q", "grip"):
            continue
        try:
            numbers = [float(v) for v in value.split(",")] if value else []
        except ValueError:
            continue
        if what == "grip":
            grippers[name] = numbers
        else:
            arms.setdefault(name, {"tcp": [], "q": []})[what] = numbers
    try:
        speed: float | None = float(raw["speed"])
    except (KeyError, ValueError):
        speed = None
    return {"mode": raw.get("mode", ""), "drives": raw.get("drives", ""), "speed": speed,
            "arms": arms, "grippers": grippers, "fields": raw}


def joint_states(state: dict, ns: int) -> dict:
    """A ``foxglove.JointStates``: joint ``ARM_jK`` for each arm's K-th joint (the wire
    names no joints), gripper fingers as ``GRIPPER_fK``."""
    joints = [{"name": f"{arm}_j{k}", "position": q}
              for arm, a in state["arms"].items() for k, q in enumerate(a["q"])]
    joints += [{"name": f"{g}_f{k}", "position": q}
               for g, qs in state["grippers"].items() for k, q in enumerate(qs)]
    return {"timestamp": stamp(ns), "joints": joints}


def tool_frames(state: dict, ns: int, base: str = "base") -> list[dict]:
    """``base`` → ``ARM_tool`` transforms from each arm's tool pose."""
    return [transform(ns, base, f"{arm}_tool", a["tcp"]) for arm, a in state["arms"].items()
            if len(a["tcp"]) == 7]


def robot_scene(state: dict, ns: int, base: str = "base") -> dict:
    """A ``foxglove.SceneUpdate`` of the robot as the drives report it: a line from the base
    to each tool, the tool's position, and the drive state in words (coloured by it)."""
    drives = state["drives"]
    color = DRIVE_COLOR.get(drives, FAULT_COLOR)
    points, spheres = [], []
    for a in state["arms"].values():
        if len(a["tcp"]) == 7:
            points += (_pt((0.0, 0.0, 0.0)), _pt(a["tcp"][:3]))
            spheres.append(_sphere(a["tcp"][:3], 0.03, TOOL_COLOR))
    text = f"drives {drives}, {state['mode']}"
    if state["speed"] is not None:
        text += f", speed {state['speed']:g}"
    entity = _entity(ns, base, "robot", lines=[_line_list(points, color, 0.01)],
                     spheres=spheres, texts=[_text((0.0, 0.0, 0.3), text, color)],
                     lifetime_ns=0)
    return {"deletions": [], "entities": [entity]}


LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def log(ns: int, text: str, name: str, level: str = "info") -> dict:
    """A ``foxglove.Log`` line."""
    return {"timestamp": stamp(ns), "level": LOG_LEVELS[level], "message": text, "name": name,
            "file": "", "line": 0}


__all__ = ["BONES", "LIFETIME_NS", "body_scene", "hand_scene", "joint_states", "log",
           "parse_state", "robot_scene", "stamp", "tool_frames", "transform", "transforms"]
