"""The ``point_side`` kind: a forearm pointing to the person's left or right (the multi-robot
paper's point left/right; see :mod:`gesture_bridge.recognizers.point_side`).

Keys:

- ``direction`` (required): left or right, the person's own;
- ``arm``: same (the default, the paper's: the arm on the side pointed to), any (either
  arm, across the body too), left or right;
- ``within``: the cone's half-angle about that side, an angle in (0°, 80°] (default 40°,
  the paper's ±40°);
- ``reference``: ``sensor`` (the default: the paper's, the lateral axis of the sensor a
  person faces) or ``body`` (the person's own shoulder line);
- ``min_length``: the shortest elbow → hand segment, a length (default 150 mm);
- ``extension``: how straight the arm is, 0.5-1 (default 0.8);
- ``max_speed``: the hand's speed limit, a speed (default: none);
- the hold/release timing (a default hold of 300 ms unless the file or gesture sets one).

No overlap rule (as for ``reach``); two point_side gestures of one direction and arm are
an error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Literal, cast

from ...recognizers.point_side import (
    ARM_RULES,
    DEFAULT_POINT_TIMING,
    REFERENCES,
    ArmRule,
    PointSideRecognizer,
    PointSideSpec,
    Reference,
)
from ..reader import Reader
from ..units import did_you_mean
from .base import DEFAULT_TIMING, Definition, GestureKind, ParseContext

if TYPE_CHECKING:
    from ..model import Gesture

__all__ = ["KIND"]

_DIRECTIONS = ("left", "right")


def parse(ctx: ParseContext, d: Definition) -> PointSideSpec | None:
    r, m = ctx.reader, d.keys
    n_err = len(r.errors)
    direction = None
    if "direction" not in m:
        r.error(d.node, f"point_side {d.name!r} needs a direction: left or right")
    else:
        node = m["direction"][1]
        v = r.scalar(node)
        if v not in _DIRECTIONS:
            if not r.failed(node, v):
                r.error(node, f"direction must be left or right, got {v!r}"
                        + did_you_mean(str(v), _DIRECTIONS))
        else:
            direction = v
    arm = "same"
    if "arm" in m:
        node = m["arm"][1]
        a = r.scalar(node)
        if a not in ARM_RULES:
            if not r.failed(node, a):
                r.error(node, f"arm must be same, any, left or right, got {a!r}"
                        + did_you_mean(str(a), ARM_RULES))
        else:
            arm = a
    base = PointSideSpec(name=d.name, direction="left")
    within = base.within
    if "within" in m:
        v = r.quantity(m["within"][1], "angle", "within", 0.0, math.radians(80.0),
                       lo_open=True)
        within = v if v is not None else within
    reference = base.reference
    if "reference" in m:
        node = m["reference"][1]
        v = r.scalar(node)
        if v not in REFERENCES:
            if not r.failed(node, v):
                r.error(node, f"reference must be sensor or body, got {v!r}"
                        + did_you_mean(str(v), REFERENCES))
        else:
            reference = cast(Reference, v)
    min_length = base.min_length
    if "min_length" in m:
        v = r.quantity(m["min_length"][1], "length", "min_length", 0.02, 1.0)
        min_length = v if v is not None else min_length
    extension = base.extension
    if "extension" in m:
        v = r.number(m["extension"][1], "extension", 0.5, 1.0)
        extension = v if v is not None else extension
    max_speed = None
    if "max_speed" in m:
        max_speed = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0,
                               lo_open=True)
    if len(r.errors) > n_err or d.timing is None or direction is None:
        return None
    timing = d.timing
    if "hold" not in m and ctx.timing.hold == DEFAULT_TIMING.hold:
        timing = replace(timing, hold=DEFAULT_POINT_TIMING.hold)
    return PointSideSpec(name=d.name, direction=cast(Literal["left", "right"], direction),
                         arm=cast(ArmRule, arm), within=within, reference=reference,
                         min_length=min_length, extension=extension, max_speed=max_speed,
                         timing=timing, stop=d.stop)


def check_sides(r: Reader, gestures: Mapping[str, Gesture],
                definitions: Mapping[str, Definition]) -> None:
    """Two point_side gestures that can match the same arm pointing the same way: an error."""
    seen: list[tuple[str, PointSideSpec]] = []
    for name, g in gestures.items():
        spec = g.spec
        if not isinstance(spec, PointSideSpec):
            continue
        for other, o in seen:
            if o.direction == spec.direction and set(o.sides) & set(spec.sides):
                d = definitions.get(name)
                if d is not None:
                    r.error(d.node, f"point_side {name!r} points {spec.direction} with the "
                                    f"same arm as {other!r}: one of them would never fire")
        seen.append((name, spec))


KIND: GestureKind[PointSideSpec] = GestureKind(
    name="point_side", modality="body",
    keys=("direction", "arm", "within", "reference", "min_length", "extension", "max_speed"),
    parse=parse, recognizer=PointSideRecognizer, overlap=None, check=check_sides)
"""The point_side kind's registry entry."""
