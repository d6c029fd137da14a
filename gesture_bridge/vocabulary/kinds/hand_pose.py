"""The ``hand_pose`` kind: a static hand shape held (fingers, count, grab, pinch, speed,
flexion, palm).

Keys: ``hand``, ``extended``, ``curled``, ``count``, ``grab``, ``pinch``, ``max_speed``,
``still`` (the palm's drift over 0.2 s, a speed), ``flexion`` (per finger, a range of its
flexion θ_s = MCP + PIP + DIP from the joints, angles with units: ``{index: [110deg,
170deg]}``), ``palm`` (``top``, ``side`` or ``up``: where the palm faces), and ``after``
(only right after that gesture of the same hand) with ``within`` (a duration) and
``travel`` (a length: the fingers that differ between the two must move; see
:mod:`gesture_bridge.recognizers.sequence`). Overlap rule: a held :class:`HandProfile`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from ...frames import FINGER_NAMES
from ...recognizers import HandPoseRecognizer, HandPoseSpec
from ...recognizers.hand_pose import PALM_CLASSES
from ..reader import Node, Reader
from ..units import did_you_mean
from .base import (
    Definition,
    GestureKind,
    HandOverlap,
    HandProfile,
    ParseContext,
    parse_fingers,
    parse_hand,
)

if TYPE_CHECKING:
    from ..model import Gesture

__all__ = ["KIND", "changed_fingers"]


def changed_fingers(a: object, b: object) -> tuple[str, ...]:
    """Fingers one of two hand gestures' specs requires extended and the other curled."""
    none: frozenset[str] = frozenset()
    ea: frozenset[str] = getattr(a, "extended", none)
    ca: frozenset[str] = getattr(a, "curled", none)
    eb: frozenset[str] = getattr(b, "extended", none)
    cb: frozenset[str] = getattr(b, "curled", none)
    diff = (ea & cb) | (ca & eb)
    return tuple(f for f in FINGER_NAMES if f in diff)


def _range01(r: Reader, node: Node, what: str) -> tuple[float, float] | None:
    items = r.sequence(node, what)
    if items is None:
        return None
    if len(items) != 2:
        r.error(node, f"{what} needs a range [low, high], got {len(items)} values")
        return None
    lo, hi = r.number(items[0], what, 0.0, 1.0), r.number(items[1], what, 0.0, 1.0)
    if lo is None or hi is None:
        return None
    if lo > hi:
        r.error(node, f"{what} range [{lo:g}, {hi:g}] is empty (low > high)")
        return None
    return lo, hi


def _flexion(r: Reader, node: Node) -> tuple[tuple[int, float, float], ...] | None:
    """``flexion: {finger: [low, high]}``, angles (θ_s: 0 straight, ~245° a full curl)."""
    m = r.mapping(node, "flexion")
    if m is None:
        return None
    n_err = len(r.errors)
    out = []
    for finger, (knode, vnode) in m.items():
        if finger not in FINGER_NAMES:
            r.error(knode, f"flexion: unknown finger {finger!r} (one of "
                           f"{', '.join(FINGER_NAMES)}){did_you_mean(finger, FINGER_NAMES)}")
            continue
        what = f"flexion of the {finger}"
        items = r.sequence(vnode, what)
        if items is None:
            continue
        if len(items) != 2:
            r.error(vnode, f"{what} needs a range [low, high], got {len(items)} values")
            continue
        lo, hi = (r.quantity(n, "angle", what, -1.0, 5.5) for n in items)
        if lo is None or hi is None:
            continue
        if lo > hi:
            r.error(vnode, f"{what} range [{math.degrees(lo):g}deg, {math.degrees(hi):g}deg] "
                           "is empty (low > high)")
            continue
        out.append((FINGER_NAMES.index(finger), lo, hi))
    if not out and len(r.errors) == n_err:
        r.error(node, "flexion constrains no finger")
    return tuple(sorted(out))


def _count(r: Reader, node: Node, what: str) -> tuple[int, int] | None:
    v = r.scalar(node)
    if r.failed(node, v):
        return None
    if isinstance(v, int) and not isinstance(v, bool):
        lo = hi = v
    elif len(items := r.items(node)) == 2:
        a, b = (r.scalar(n) for n in items)
        if not (isinstance(a, int) and not isinstance(a, bool)
                and isinstance(b, int) and not isinstance(b, bool)):
            r.error(node, f"{what} must be whole numbers of fingers")
            return None
        lo, hi = a, b
    else:
        r.error(node, f"{what} must be a number of fingers (0..5) or a range [low, high]")
        return None
    if not (0 <= lo <= hi <= 5):
        r.error(node, f"{what} [{lo}, {hi}] is out of range 0..5 (or low > high)")
        return None
    return lo, hi


def parse(ctx: ParseContext, d: Definition) -> HandPoseSpec | None:
    r, m, name = ctx.reader, d.keys, d.name
    n_err = len(r.errors)
    hand = parse_hand(r, m)
    ext = parse_fingers(r, m["extended"][1], "extended") if "extended" in m else frozenset()
    curl = parse_fingers(r, m["curled"][1], "curled") if "curled" in m else frozenset()
    count = _count(r, m["count"][1], "count") if "count" in m else None
    grab = _range01(r, m["grab"][1], "grab") if "grab" in m else None
    pinch = _range01(r, m["pinch"][1], "pinch") if "pinch" in m else None
    vmax = None
    if "max_speed" in m:
        vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
    still = None
    if "still" in m:
        still = r.quantity(m["still"][1], "speed", "still", 0.0, 5.0, lo_open=True)
    after = r.string(m["after"][1], "after") if "after" in m else None
    flexion = _flexion(r, m["flexion"][1]) if "flexion" in m else ()
    palm = r.string(m["palm"][1], "palm") if "palm" in m else None
    if palm is not None and palm not in PALM_CLASSES:
        r.error(m["palm"][1], f"palm must be one of {', '.join(PALM_CLASSES)}, got {palm!r}"
                + did_you_mean(palm, PALM_CLASSES))
    within, travel = 0.2, None
    for key in ("within", "travel"):
        if key in m and "after" not in m:
            r.error(m[key][0], f"{key} is for a pose that follows another (give after: "
                               "GESTURE)")
    if "within" in m:
        w = r.quantity(m["within"][1], "duration", "within", 0.0, 5.0)
        within = w if w is not None else within
    if "travel" in m:
        travel = r.quantity(m["travel"][1], "length", "travel", 0.0, 0.3, lo_open=True)
    if len(r.errors) > n_err or ext is None or curl is None or d.timing is None:
        return None
    if not (ext or curl or count or grab or pinch or flexion):
        r.error(d.node, f"hand pose {name!r} constrains nothing (give extended, curled, count, "
                        "grab, pinch or flexion)")
        return None
    both = ext & curl
    if both:
        r.error(d.node, f"hand pose {name!r}: {', '.join(sorted(both))} both extended and "
                        "curled")
        return None
    if count is not None and (len(ext) > count[1] or 5 - len(curl) < count[0]):
        r.error(m["count"][1], f"hand pose {name!r}: count {list(count)} contradicts "
                               f"extended/curled")
        return None
    return HandPoseSpec(name=name, hand=hand, extended=ext, curled=curl, count=count, grab=grab,
                        pinch=pinch, max_speed=vmax, timing=d.timing, stop=d.stop, still=still,
                        after=after, within=within, travel=travel, flexion=flexion or (),
                        palm=palm)


def check_after(r: Reader, gestures: Mapping[str, Gesture],
                definitions: Mapping[str, Definition]) -> None:
    """``after: A`` names another, non-stop hand pose or pointing gesture of this file;
    with ``travel`` the two differ in at least one finger."""
    for name, g in gestures.items():
        spec = g.spec
        d = definitions.get(name)
        if not isinstance(spec, HandPoseSpec) or spec.after is None or d is None \
                or "after" not in d.keys:
            continue
        node = d.keys["after"][1]
        a = gestures.get(spec.after)
        if a is None:
            r.error(node, f"after {spec.after!r}: no such gesture"
                    + did_you_mean(str(spec.after), gestures))
        elif a.name == name:
            r.error(node, f"gesture {name!r} cannot follow itself")
        elif a.kind not in ("hand_pose", "pointing") or a.stop or g.stop:
            r.error(node, f"after {a.name!r}: a pose can only follow a non-stop hand "
                          "pose or pointing gesture, and not be a stop itself")
        elif spec.travel is not None and not changed_fingers(a.spec, spec):
            r.error(node, f"travel: {a.name!r} and {name!r} differ in no finger "
                          "(travel measures the fingers one extends and the other curls)")


def profile(s: HandPoseSpec) -> HandProfile:
    return HandProfile(hand=s.hand, extended=s.extended, curled=s.curled,
                       count=s.count or (0, 5), grab=s.grab, pinch=s.pinch,
                       max_speed=s.max_speed, flexion=s.flexion, palm=s.palm)


KIND: GestureKind[HandPoseSpec] = GestureKind(
    name="hand_pose", modality="hand",
    keys=("hand", "extended", "curled", "count", "grab", "pinch", "max_speed", "still", "after",
          "within", "travel", "flexion", "palm"),
    parse=parse, recognizer=HandPoseRecognizer, overlap=HandOverlap(profile), check=check_after)
