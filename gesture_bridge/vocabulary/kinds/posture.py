"""The ``posture`` kind: a body posture held, a list of joint conditions (``all:``).

Conditions: ``above``/``below``/``left_of``/``right_of`` ``[a, b]`` with ``margin``,
``at_height`` with ``within``, ``direction: {segment, axis, within, min_length}`` and
``any: [...]`` (see :mod:`gesture_bridge.recognizers.posture`). Lengths are metres or
body-relative (``0.1 torso``, ``0.5 shoulder``). Overlap rule: every posture is
evaluated on the linter's grid of standing skeletons (:mod:`..skeletons`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

from ...frames import CANONICAL_JOINTS
from ...recognizers import AnyOf, Direction, Length, PostureRecognizer, PostureSpec, Relation
from ...recognizers.posture import AXES, RELATIONS, Condition, LengthBasis
from ..reader import Keys, Node, Reader
from ..skeletons import skeleton_frames
from ..units import QuantityError, did_you_mean, fmt
from .base import Definition, GestureKind, GroupOverlap, ParseContext

__all__ = ["KIND"]


def parse(ctx: ParseContext, d: Definition) -> PostureSpec | None:
    r = ctx.reader
    m = d.keys
    if "all" not in m:
        r.error(d.node, f"posture {d.name!r} needs 'all:' (a list of conditions)")
        return None
    node = m["all"][1]
    items = r.sequence(node, "all")
    if items is None:
        return None
    if not items:
        r.error(node, f"posture {d.name!r} has no conditions")
        return None
    conds = [_condition(ctx, it) for it in items]
    vmax = None
    if "max_speed" in m:
        vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
        if vmax is None:
            return None
    ok = [c for c in conds if c is not None]
    if len(ok) < len(conds) or d.timing is None:
        return None
    return PostureSpec(name=d.name, conditions=tuple(ok), timing=d.timing, stop=d.stop,
                       max_speed=vmax)


def _body_length(r: Reader, node: Node, what: str, lo_m: float, hi_m: float) -> Length | None:
    try:
        q = r.quantity_value(node, "body length")
    except QuantityError as e:
        r.error(node, f"{e}, in {what}")
        return None
    if q is None:
        return None
    v, unit = q
    basis = cast(LengthBasis, unit if unit in ("torso", "shoulder") else "m")
    # body units: a torso is ~0.5 m and a shoulder width ~0.4 m; allow generous ranges
    lo, hi = (lo_m, hi_m) if basis == "m" else (lo_m * 4.0, hi_m * 4.0)
    if not lo <= v <= hi:
        shown = f"{lo:g} {basis}, {hi:g} {basis}" if basis != "m" else \
            f"{fmt(lo, 'length')}, {fmt(hi, 'length')}"
        r.error(node, f"{what} {r.scalar(node)} is out of range [{shown}]")
        return None
    return Length(v, basis)


def _joint(ctx: ParseContext, node: Node) -> str | None:
    r = ctx.reader
    j = r.scalar(node)
    if not isinstance(j, str):
        r.error(node, f"a joint must be a name, got {j!r}")
        return None
    if j in ctx.joints:
        return j
    every = set().union(*(set(v) for v in CANONICAL_JOINTS.values()))
    if j in every:
        where = [lay for lay, v in CANONICAL_JOINTS.items() if j in v]
        if ctx.layout is None:
            r.error(node, f"joint {j!r} is not in every layout (declare layout: "
                          f"{' or '.join(where)})")
        else:
            r.error(node, f"joint {j!r} is not in layout {ctx.layout}")
        return None
    r.error(node, f"unknown joint {j!r}" + did_you_mean(j, sorted(ctx.joints)))
    return None


def _joint_pair(ctx: ParseContext, node: Node, what: str) -> tuple[str, str] | None:
    r = ctx.reader
    items = r.sequence(node, what)
    if items is None:
        return None
    if len(items) != 2:
        r.error(node, f"{what} needs two joints [a, b], got {len(items)}")
        return None
    a, b = _joint(ctx, items[0]), _joint(ctx, items[1])
    if a is None or b is None:
        return None
    if a == b:
        r.error(node, f"{what} compares {a!r} with itself")
        return None
    return a, b


def _condition(ctx: ParseContext, node: Node) -> Condition | None:
    r = ctx.reader
    m = r.mapping(node, "a condition")
    if m is None:
        return None
    kinds = [k for k in m if k in RELATIONS or k in ("direction", "any")]
    if not kinds:
        r.error(node, "a condition needs one of " + ", ".join(RELATIONS + ("direction", "any"))
                + (did_you_mean(next(iter(m)), RELATIONS + ("direction", "any")) if m else ""))
        return None
    if len(kinds) > 1:
        r.error(m[kinds[1]][0], f"a condition has both {kinds[0]!r} and {kinds[1]!r} "
                                f"(write them as two conditions)")
        return None
    rel = kinds[0]
    vnode = m[rel][1]
    if rel == "any":
        r.keys(m, ("any",), "an 'any' condition")
        items = r.sequence(vnode, "any")
        if items is None:
            return None
        if len(items) < 2:
            r.error(vnode, "'any' needs at least two conditions")
            return None
        subs = [_condition(ctx, it) for it in items]
        ok = [s for s in subs if s is not None]
        if len(ok) < len(subs):
            return None
        return AnyOf(tuple(ok))
    if rel == "direction":
        r.keys(m, ("direction",), "a direction condition",
               " (within/min_length go inside direction: {...})")
        return _direction(ctx, vnode)
    if rel == "at_height":
        r.keys(m, ("at_height", "within"), f"an {rel!r} condition")
        tol: Length | None = Length(0.25, "torso")
        if "within" in m:
            tol = _body_length(r, m["within"][1], "within", 0.0, 1.0)
            if tol is not None and tol.value <= 0.0:
                r.error(m["within"][1], "within must be positive")
                tol = None
        pair = _joint_pair(ctx, vnode, rel)
        if pair is None or tol is None:
            return None
        return Relation("at_height", pair[0], pair[1], tol)
    return _relation(ctx, rel, m, vnode)


def _relation(ctx: ParseContext, rel: str, m: Keys, vnode: Node) -> Relation | None:
    r = ctx.reader
    r.keys(m, (rel, "margin"), f"a {rel!r} condition")
    margin: Length | None = Length(0.0)
    if "margin" in m:
        margin = _body_length(r, m["margin"][1], "margin", -1.0, 1.0)
    pair = _joint_pair(ctx, vnode, rel)
    if pair is None or margin is None:
        return None
    return Relation(rel, pair[0], pair[1], margin)


def _direction(ctx: ParseContext, node: Node) -> Direction | None:
    r = ctx.reader
    m = r.mapping(node, "direction")
    if m is None:
        return None
    r.keys(m, ("segment", "axis", "within", "min_length"), "direction")
    ok = True
    for req in ("segment", "axis", "within"):
        if req not in m:
            r.error(node, f"direction needs {req!r}")
            ok = False
    if not ok:
        return None
    pair = _joint_pair(ctx, m["segment"][1], "segment")
    axis_node = m["axis"][1]
    axis = r.scalar(axis_node)
    if axis not in AXES:
        r.error(axis_node, f"unknown axis {axis!r} (use {', '.join(AXES)})"
                + did_you_mean(str(axis), AXES))
        axis = None
    within = r.quantity(m["within"][1], "angle", "within", 0.0, math.pi, lo_open=True)
    min_length = None
    if "min_length" in m:
        min_length = _body_length(r, m["min_length"][1], "min_length", 0.0, 2.0)
        if min_length is None:
            return None
    if pair is None or axis is None or within is None:
        return None
    return Direction(pair[0], pair[1], axis, within, min_length)


def overlapping_pairs(specs: Sequence[PostureSpec], layout: str | None
                      ) -> list[tuple[int, int, str]]:
    """Pairs of postures that both hold on one skeleton of the linter's grid.

    Every posture is evaluated on every skeleton of
    :func:`~gesture_bridge.vocabulary.skeletons.skeleton_frames` (in the vocabulary's
    layout) with the same compiled conditions the recognizer uses. The grid may miss an
    overlap narrower than its spacing or one that depends on the legs or head, which
    stand still.
    """
    if len(specs) < 2:
        return []
    rec = PostureRecognizer(specs)
    n = len(specs)
    found: dict[tuple[int, int], str] = {}
    pairs = n * (n - 1) // 2
    for desc, frame in skeleton_frames(layout or "coco18"):
        raws = rec.evaluate(frame)
        hits = [i for i, v in enumerate(raws) if v is True]
        if len(hits) < 2:
            continue
        for a in range(len(hits)):
            for b in range(a + 1, len(hits)):
                found.setdefault((hits[a], hits[b]), desc)
        if len(found) == pairs:
            break
    return [(i, j, f"e.g. {desc}") for (i, j), desc in sorted(found.items())]


KIND: GestureKind[PostureSpec] = GestureKind(
    name="posture", modality="body", keys=("all", "max_speed"), parse=parse,
    recognizer=PostureRecognizer, overlap=GroupOverlap(overlapping_pairs))
