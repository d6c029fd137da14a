"""The recordings' schemas and topics: Foxglove's well-known ones and gesture-bridge's own.

Every channel is JSON (message encoding ``json``) described by a JSON Schema (schema
encoding ``jsonschema``), so Foxglove and Lichtblick show every topic without a plugin.

- Foxglove's well-known schemas, vendored unchanged from the foxglove-sdk repository
  (``schemas/jsonschema``, MIT, ``schemas/LICENSE.foxglove``): ``foxglove.SceneUpdate``
  (the skeleton and the hands as scene entities, the robot's tools), ``foxglove.FrameTransforms``
  (sensor and robot placements in G, the tools' poses), ``foxglove.JointStates`` (the joint
  positions the drives report) and ``foxglove.Log`` (the controller's feedback lines and
  the decoder's events). The 3D panel draws the first two, the Log panel the last.
- gesture-bridge's own raw schemas, below: frames exactly as
  :func:`gesture_bridge.frames.frame_to_dict` writes them (the joint arrays; what
  ``replay:FILE.mcap`` reads back), gesture events, commands and their replies with rtts,
  the decoder's STATE and events, ground-truth labels.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from gesture_bridge.sources.replay import FORMAT, VERSION
from gesture_bridge.topics import BODY_GESTURES, HANDS, HANDS_GESTURES, SKELETON

_SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"

# FORMAT (the JSON Lines header's format name) names the header metadata record.
RECORDER_METADATA = "gesture-bridge/recorder"
"""Name of the metadata record the recorder writes last: counts and drops per topic."""


@dataclass(frozen=True)
class Topic:
    name: str
    schema: str
    description: str


BODY_FRAMES = Topic("/frames/body", "gesture_bridge.BodyFrame",
                    "body frames as the source gave them (replay reads these)")
HAND_FRAMES = Topic("/frames/hand", "gesture_bridge.HandFrame",
                    "hand frames as the source gave them (replay reads these)")
SKELETON_SCENE = Topic(SKELETON, "foxglove.SceneUpdate", "the skeleton as scene entities")
HANDS_SCENE = Topic(HANDS, "foxglove.SceneUpdate", "the hands as scene entities")
TF = Topic("/tf", "foxglove.FrameTransforms",
           "sensors and robot base in G; the tools in the robot base")
BODY_EVENTS = Topic(BODY_GESTURES, "gesture_bridge.GestureEvent", "body gesture events")
HAND_EVENTS = Topic(HANDS_GESTURES, "gesture_bridge.GestureEvent", "hand gesture events")
COMMANDS = Topic("/commands", "gesture_bridge.Command", "commands given to the link")
REPLIES = Topic("/replies", "gesture_bridge.Reply", "each command's reply and rtt")
DECODER_STATE = Topic("/decoder/state", "gesture_bridge.DecoderState",
                      "the decoder's STATE stream (monitor session)")
JOINT_STATES = Topic("/decoder/joint_states", "foxglove.JointStates",
                     "joint positions as the drives report them")
DECODER_EVENTS = Topic("/decoder/events", "gesture_bridge.DecoderEvent",
                       "the decoder's other events (DRIVES, DONE, STATUS, ...)")
ROBOT_SCENE = Topic("/robot", "foxglove.SceneUpdate", "the tools and the drive state")
LOG = Topic("/log", "foxglove.Log", "controller feedback and decoder events as text")
LABELS = Topic("/labels", "gesture_bridge.Label", "ground-truth spans")

FRAME_TOPICS = (BODY_FRAMES, HAND_FRAMES)
TOPICS = (BODY_FRAMES, HAND_FRAMES, SKELETON_SCENE, HANDS_SCENE, TF, BODY_EVENTS, HAND_EVENTS,
          COMMANDS, REPLIES, DECODER_STATE, JOINT_STATES, DECODER_EVENTS, ROBOT_SCENE, LOG,
          LABELS)

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_NULLABLE_NUM = {"type": ["number", "null"]}


def _obj(title: str, description: str, props: dict, required: list[str] | None = None) -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props,
            "required": list(props) if required is None else required}


_FINGER = _obj("gesture_bridge.Finger", "one finger: MCP, PIP, DIP and tip positions (m)",
               {"name": _STR, "extended": _BOOL,
                "joints": {"type": "array", "items": _VEC3, "minItems": 4, "maxItems": 4},
                "direction": _VEC3})
_HAND = _obj("gesture_bridge.Hand", "one tracked hand, metres and metres per second",
             {"side": {"enum": ["left", "right"]}, "id": _INT, "palm_position": _VEC3,
              "palm_normal": _VEC3, "direction": _VEC3, "palm_velocity": _VEC3, "grab": _NUM,
              "pinch": _NUM, "confidence": _NUM,
              "fingers": {"type": "array", "items": _FINGER, "minItems": 5, "maxItems": 5}})

OWN_SCHEMAS: dict[str, dict] = {
    "gesture_bridge.BodyFrame": _obj(
        "gesture_bridge.BodyFrame",
        "a skeleton: t is the sensor time (s), joints (N x 3, m, null where not tracked) in "
        "the order of the layout, frame_id the coordinates (G or the sensor's)",
        {"kind": {"const": "body"}, "t": _NUM, "layout": _STR, "frame_id": _STR,
         "body_id": _INT,
         "joints": {"type": "array", "items": {"type": "array", "items": _NULLABLE_NUM}},
         "confidence": {"type": "array", "items": _NUM}}),
    "gesture_bridge.HandFrame": _obj(
        "gesture_bridge.HandFrame", "0..2 hands at one instant; t is the sensor time (s)",
        {"kind": {"const": "hand"}, "t": _NUM, "frame_id": _STR,
         "hands": {"type": "array", "items": _HAND, "maxItems": 2}}),
    "gesture_bridge.GestureEvent": _obj(
        "gesture_bridge.GestureEvent", "one recognition decision",
        {"gesture": _STR, "phase": {"enum": ["start", "hold", "end", "progress"]}, "t": _NUM,
         "arrival_ns": _INT, "modality": {"enum": ["body", "hand"]},
         "side": {"type": ["string", "null"]}, "confidence": _NUM, "is_stop": _BOOL,
         "progress": _NULLABLE_NUM}),
    "gesture_bridge.Command": _obj(
        "gesture_bridge.Command",
        "a command given to the link; id is its sequence number on /commands, which its "
        "reply on /replies names",
        {"id": _INT, "line": _STR, "kind": _STR, "gesture": _STR, "t": _NUM, "origin_ns": _INT,
         "sent_ns": _INT, "pointing": _BOOL, "teleop": _BOOL}),
    "gesture_bridge.Reply": _obj(
        "gesture_bridge.Reply",
        "the fate of command `command`: the decoder's reply line (or why it has none), ok, "
        "and the round trip (link written -> reply read), ns and ms",
        {"command": _INT, "line": _STR, "reply": _STR, "ok": {"type": ["boolean", "null"]},
         "rtt_ns": {"type": ["integer", "null"]}, "rtt_ms": _NULLABLE_NUM}),
    "gesture_bridge.DecoderState": _obj(
        "gesture_bridge.DecoderState",
        "one STATE event of the decoder: mode, drives, speed override; per arm the tool pose "
        "in the base (x, y, z, qx, qy, qz, qw) and the joint positions; per gripper its "
        "fingers; fields: the event's key=value pairs as sent",
        {"mode": _STR, "drives": _STR, "speed": _NULLABLE_NUM,
         "arms": {"type": "object", "additionalProperties": _obj(
             "gesture_bridge.ArmState", "one arm",
             {"tcp": {"type": "array", "items": _NUM},
              "q": {"type": "array", "items": _NUM}})},
         "grippers": {"type": "object",
                      "additionalProperties": {"type": "array", "items": _NUM}},
         "fields": {"type": "object", "additionalProperties": _STR}}),
    "gesture_bridge.DecoderEvent": _obj(
        "gesture_bridge.DecoderEvent", "an unsolicited decoder event other than STATE",
        {"name": _STR, "fields": {"type": "object", "additionalProperties": _STR},
         "line": _STR}),
    "gesture_bridge.Label": _obj(
        "gesture_bridge.Label", "a ground-truth span (sensor seconds, end exclusive)",
        {"kind": {"const": "label"}, "gesture": _STR, "start": _NUM, "end": _NUM,
         "modality": {"enum": ["body", "hand"]}, "extra": {"type": "object"}}),
}


@cache
def schema_bytes(name: str) -> bytes:
    """The JSON Schema text of a schema name (``foxglove.*`` from the vendored files)."""
    if name in OWN_SCHEMAS:
        return json.dumps(OWN_SCHEMAS[name], separators=(",", ":")).encode()
    if name.startswith("foxglove."):
        return (_SCHEMA_DIR / f"{name}.json").read_bytes()
    raise KeyError(f"no schema {name!r}")


__all__ = ["FORMAT", "FRAME_TOPICS", "OWN_SCHEMAS", "RECORDER_METADATA", "TOPICS", "VERSION",
           "Topic", "schema_bytes"]
