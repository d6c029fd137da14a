"""The ``swipe`` kind: one discrete hand stroke (see :mod:`gesture_bridge.recognizers.swipe`).

Keys: ``fingers``, ``extended``, ``hand``, ``direction`` (up/down/left/right/forward/
backward or ``[x, y, z]`` in G), and the stroke parameters ``within``, ``min_length``,
``min_speed``, ``max_duration``, ``refractory``, ``return_window``, which ``defaults:``
may also set (the Leap SDK's 150 mm and 1000 mm/s, 35° cone, 0.8 s by default). A swipe
has no hold/release timing. Overlap rule: a stroke's :class:`HandProfile` (direction cone).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ...recognizers import DIRECTIONS, SwipeRecognizer, SwipeSpec
from ..reader import Keys, Reader
from ..units import did_you_mean
from .base import (
    Definition,
    GestureKind,
    HandOverlap,
    HandProfile,
    KindDefaults,
    ParseContext,
    parse_fingers,
    parse_hand,
)

__all__ = ["DEFAULT_SWIPE", "KIND", "SWIPE_KEYS"]

DEFAULT_SWIPE = SwipeSpec(name="", direction=(1.0, 0.0, 0.0))
"""Swipe parameter defaults: the Leap SDK's 150 mm and 1000 mm/s, 35° cone, 0.8 s."""
SWIPE_KEYS = ("within", "min_length", "min_speed", "max_duration", "refractory", "return_window")
"""Stroke parameters: keys of a swipe and of ``defaults:``."""
_SWIPE_RANGE: dict[str, tuple[str, float, float, bool]] = {
    "within": ("angle", 0.0, math.pi / 2, True),
    "min_length": ("length", 0.0, 2.0, True),
    "min_speed": ("speed", 0.0, 20.0, True),
    "max_duration": ("duration", 0.0, 5.0, True),
    "refractory": ("duration", 0.0, 10.0, False),
    "return_window": ("duration", 0.0, 10.0, False),
}


def swipe_params(r: Reader, m: Keys, base: SwipeSpec = DEFAULT_SWIPE) -> SwipeSpec:
    """``base`` with the stroke parameters of ``m`` applied."""
    values: dict[str, Any] = {}
    for key in SWIPE_KEYS:
        if key in m:
            q, lo, hi, lo_open = _SWIPE_RANGE[key]
            v = r.quantity(m[key][1], q, key, lo, hi, lo_open=lo_open)
            if v is not None:
                values[key] = v
    return replace(base, **values)


def _direction(ctx: ParseContext, d: Definition) -> tuple[float, float, float] | None:
    r = ctx.reader
    dnode = d.keys["direction"][1]
    if r.is_sequence(dnode):
        vals = [r.scalar(n) for n in r.items(dnode)]
        nums = [float(v) for v in vals if isinstance(v, float)
                or (isinstance(v, int) and not isinstance(v, bool) and abs(v) < 1e300)]
        if len(vals) != 3 or len(nums) != 3:
            r.error(dnode, "direction vector must be [x, y, z] numbers")
            return None
        n = math.sqrt(sum(v * v for v in nums))
        if n < 1e-9:
            r.error(dnode, "direction vector is zero")
            return None
        return nums[0] / n, nums[1] / n, nums[2] / n
    dv = r.scalar(dnode)
    if dv not in DIRECTIONS:
        r.error(dnode, f"unknown direction {dv!r} (use {', '.join(DIRECTIONS)} or [x, y, z])"
                + did_you_mean(str(dv), DIRECTIONS))
        return None
    return DIRECTIONS[dv]


def parse(ctx: ParseContext, d: Definition) -> SwipeSpec | None:
    r, m, name = ctx.reader, d.keys, d.name
    n_err = len(r.errors)
    hand = parse_hand(r, m)
    params = swipe_params(r, m, d.defaults if d.defaults is not None else DEFAULT_SWIPE)
    if "direction" not in m:
        r.error(d.node, f"swipe {name!r} needs a direction "
                        f"({', '.join(DIRECTIONS)} or [x, y, z])")
        return None
    direction = _direction(ctx, d)
    fingers = None
    if "fingers" in m:
        fnode = m["fingers"][1]
        f = r.scalar(fnode)
        if isinstance(f, bool) or not isinstance(f, int) or not 0 <= f <= 5:
            r.error(fnode, f"fingers must be a number of extended fingers 0..5, got {f!r}")
        else:
            fingers = f
    ext = parse_fingers(r, m["extended"][1], "extended") if "extended" in m else frozenset()
    if len(r.errors) > n_err or direction is None or ext is None:
        return None
    if fingers is not None and len(ext) > fingers:
        r.error(m["extended"][1], f"swipe {name!r}: {len(ext)} fingers listed as extended "
                                  f"but fingers is {fingers}")
        return None
    return replace(params, name=name, direction=direction, fingers=fingers, extended=ext,
                   hand=hand, stop=d.stop)


def profile(s: SwipeSpec) -> HandProfile:
    count = (s.fingers, s.fingers) if s.fingers is not None else (0, 5)
    return HandProfile(hand=s.hand, extended=s.extended, curled=frozenset(), count=count,
                       min_speed=s.min_speed, direction=s.direction, within=s.within,
                       stroke=True)


KIND: GestureKind[SwipeSpec] = GestureKind(
    name="swipe", modality="hand", keys=("hand", "fingers", "extended", "direction") + SWIPE_KEYS,
    parse=parse, recognizer=SwipeRecognizer, overlap=HandOverlap(profile), timed=False,
    defaults=KindDefaults(SWIPE_KEYS, swipe_params))
