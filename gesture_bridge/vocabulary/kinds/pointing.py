"""The ``pointing`` kind: a finger ray held steady (see :mod:`gesture_bridge.recognizers.pointing`).

Keys: ``hand``, ``finger`` (index, middle, ring or pinky; default index), ``joints``
(the two joints of that finger the ray goes through, ``[mcp, tip]`` by default; any
two of mcp, pip, dip, tip), ``thumb`` (curled — the default, so the pistol is not
pointing —, extended or any), ``max_speed``, ``steadiness`` (an angle: the largest RMS
wobble of the ray over ``window``, default 300 ms), and the hold/release timing.
Overlap rule: a held :class:`HandProfile` (the finger pattern the ray implies).
"""

from __future__ import annotations

import math
from typing import cast

from ...frames import FINGER_NAMES
from ...recognizers import PointingRecognizer, PointingSpec
from ...recognizers.pointing import FINGER_JOINTS, ThumbRule
from ..units import did_you_mean
from .base import Definition, GestureKind, HandOverlap, HandProfile, ParseContext, parse_hand

__all__ = ["KIND"]


def parse(ctx: ParseContext, d: Definition) -> PointingSpec | None:
    r, m = ctx.reader, d.keys
    n_err = len(r.errors)
    hand = parse_hand(r, m)
    finger = "index"
    if "finger" in m:
        fnode = m["finger"][1]
        f = r.scalar(fnode)
        if f not in FINGER_NAMES or f == "thumb":
            r.error(fnode, f"pointing finger must be index, middle, ring or pinky, got {f!r}"
                    + did_you_mean(str(f), FINGER_NAMES[1:]))
        else:
            finger = f
    joints = ("mcp", "tip")
    if "joints" in m:
        jnode = m["joints"][1]
        items = r.sequence(jnode, "joints")
        if items is not None:
            names = [r.scalar(it) for it in items]
            bad = [(it, j) for it, j in zip(items, names, strict=True) if j not in FINGER_JOINTS]
            if len(items) != 2:
                r.error(jnode, f"joints needs two joints [a, b] of the finger, got {len(items)}")
            elif bad:
                it, j = bad[0]
                r.error(it, f"unknown finger joint {j!r}" + did_you_mean(str(j), FINGER_JOINTS)
                        + f" (joints: {', '.join(FINGER_JOINTS)})")
            elif names[0] == names[1]:
                r.error(jnode, f"joints [{names[0]}, {names[1]}] is one joint twice: a ray "
                               "needs two")
            else:
                joints = (names[0], names[1])
    thumb: ThumbRule = "curled"
    if "thumb" in m:
        tnode = m["thumb"][1]
        tv = r.scalar(tnode)
        if tv not in ("curled", "extended", "any"):
            r.error(tnode, f"thumb must be curled, extended or any, got {tv!r}")
        else:
            thumb = cast(ThumbRule, tv)
    vmax = None
    if "max_speed" in m:
        vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
    steadiness = None
    if "steadiness" in m:
        steadiness = r.quantity(m["steadiness"][1], "angle", "steadiness", 0.0, math.pi / 2,
                                lo_open=True)
    window = 0.3
    if "window" in m:
        w = r.quantity(m["window"][1], "duration", "window", 0.0, 5.0, lo_open=True)
        window = w if w is not None else window
    if len(r.errors) > n_err or d.timing is None:
        return None
    return PointingSpec(name=d.name, hand=hand, finger=finger, joints=joints, thumb=thumb,
                        max_speed=vmax, steadiness=steadiness, window=window, timing=d.timing,
                        stop=d.stop)


def profile(s: PointingSpec) -> HandProfile:
    return HandProfile(hand=s.hand, extended=s.extended, curled=s.curled, max_speed=s.max_speed)


KIND: GestureKind[PointingSpec] = GestureKind(
    name="pointing", modality="hand",
    keys=("hand", "finger", "joints", "thumb", "max_speed", "steadiness", "window"),
    parse=parse, recognizer=PointingRecognizer, overlap=HandOverlap(profile))
