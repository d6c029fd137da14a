"""The ``reach`` kind: an extended, still arm whose head → hand half-line meets this sensor's
sphere (the multi-robot paper; see :mod:`gesture_bridge.recognizers.reach`).

Keys:

- ``arm``: any (the default: either arm), left or right;
- ``radius``: the sphere's radius around the sensor, a length (default 1 m, from the
  paper's geometry: :data:`gesture_bridge.cell.geometry.DEFAULT_REACH_RADIUS`), 5 cm-5 m;
- ``sensor``: the sensor's position ``[x, y, z]`` in the frames' coordinates, lengths
  (default the origin: frames in the sensor's own frame);
- ``extension``: how straight the arm is, shoulder-hand distance over the arm's length,
  0.5-1 (default 0.8);
- ``min_raise``: the smallest angle between the arm and the torso's downward line, an
  angle 0-150° (default 45°);
- ``max_speed``: the hand's speed limit, a speed (default 300 mm/s), or null for none;
- the hold/release timing; ``hold`` is at least 500 ms unless the gesture sets its own
  (a reach is held still ≥ 0.5 s), whatever the file's ``defaults:`` say.

No overlap rule: what a reach matches depends on where the sensor is, which the
linter's standing skeletons do not know.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import cast

from ...recognizers.hand_pose import HandSide
from ...recognizers.reach import DEFAULT_REACH_TIMING, ReachRecognizer, ReachSpec
from ..reader import Keys, Reader
from ..units import did_you_mean
from .base import Definition, GestureKind, ParseContext

__all__ = ["KIND", "parse_arm", "parse_position"]


def parse_arm(r: Reader, m: Keys) -> HandSide:
    """The ``arm`` key: any (the default), left or right."""
    if "arm" not in m:
        return "any"
    node = m["arm"][1]
    a = r.scalar(node)
    if a not in ("any", "left", "right"):
        if not r.failed(node, a):
            r.error(node, f"arm must be any, left or right, got {a!r}"
                    + did_you_mean(str(a), ("any", "left", "right")))
        return "any"
    return cast(HandSide, a)


def parse_position(r: Reader, node, what: str) -> tuple[float, float, float] | None:
    """``[x, y, z]``, three lengths (each within ±20 m)."""
    items = r.sequence(node, what)
    if items is None:
        return None
    if len(items) != 3:
        r.error(node, f"{what} needs three coordinates [x, y, z], got {len(items)}")
        return None
    xyz = [r.quantity(it, "length", what, -20.0, 20.0) for it in items]
    if any(v is None for v in xyz):
        return None
    return cast(tuple[float, float, float], tuple(float(v) for v in xyz if v is not None))


def parse(ctx: ParseContext, d: Definition) -> ReachSpec | None:
    r, m = ctx.reader, d.keys
    n_err = len(r.errors)
    arm = parse_arm(r, m)
    base = ReachSpec(name=d.name)
    radius = base.radius
    if "radius" in m:
        v = r.quantity(m["radius"][1], "length", "radius", 0.05, 5.0)
        radius = v if v is not None else radius
    sensor = base.sensor
    if "sensor" in m:
        p = parse_position(r, m["sensor"][1], "sensor")
        sensor = p if p is not None else sensor
    extension = base.extension
    if "extension" in m:
        v = r.number(m["extension"][1], "extension", 0.5, 1.0)
        extension = v if v is not None else extension
    min_raise = base.min_raise
    if "min_raise" in m:
        v = r.quantity(m["min_raise"][1], "angle", "min_raise", 0.0, math.radians(150.0))
        min_raise = v if v is not None else min_raise
    max_speed = base.max_speed
    if "max_speed" in m:
        node = m["max_speed"][1]
        if r.scalar(node) is None:
            max_speed = None
        else:
            max_speed = r.quantity(node, "speed", "max_speed", 0.0, 20.0, lo_open=True)
    if len(r.errors) > n_err or d.timing is None:
        return None
    timing = d.timing
    if "hold" not in m and timing.hold < DEFAULT_REACH_TIMING.hold:
        timing = replace(timing, hold=DEFAULT_REACH_TIMING.hold)
    return ReachSpec(name=d.name, arm=arm, radius=radius, sensor=sensor, extension=extension,
                     min_raise=min_raise, max_speed=max_speed, timing=timing, stop=d.stop)


KIND: GestureKind[ReachSpec] = GestureKind(
    name="reach", modality="body",
    keys=("arm", "radius", "sensor", "extension", "min_raise", "max_speed"),
    parse=parse, recognizer=ReachRecognizer, overlap=None)
"""The reach kind's registry entry."""
