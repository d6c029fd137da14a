"""Static body postures: conditions between named joints, relative to the body.

A posture is a conjunction of conditions on a skeleton in the cell frame G
(metres, +z up). Left/right/forward come from the person's own shoulder line,
never from where the camera is, so a posture means the same whatever way the
person faces:

- ``L`` (person's left) = horizontal part of ``left_shoulder - right_shoulder``,
  normalized; ``U`` = G +z; ``F`` (forward) = ``L x U``. Unknown when a shoulder
  is missing or the shoulder line is (nearly) vertical.
- Body-relative lengths: ``torso`` = ``|neck - (left_hip + right_hip)/2|``,
  ``shoulder`` = ``|left_shoulder - right_shoulder|``; a margin of ``0.15 torso``
  scales with the person.

Conditions (``a``, ``b`` joints, ``m`` a margin, default 0):

- ``above``: ``z_a - z_b > m``; ``below``: ``z_b - z_a > m``
- ``left_of``: ``(p_a - p_b) . L > m``; ``right_of``: ``(p_b - p_a) . L > m``
- ``at_height``: ``|z_a - z_b| <= tol``
- ``direction`` of the segment ``s = p_b - p_a``: ``s . axis >= |s| cos(within)``
  (and ``|s| >= min_length`` when given), axis one of up/down/left/right/
  forward/backward (body-relative except up/down).
- ``any``: at least one of its conditions.

Stillness (``max_speed``, optional per posture): the postures are *static*, so
an arm sweeping through a posture on its way to another (raising an arm
sideways passes LEFT on the way to DOWN) must not count. Each joint the
posture's conditions name must move slower than ``max_speed``, its speed
estimated as ``|p(t) - p(t0)| / (t - t0)`` with ``t0`` the newest tracked sample
at or before ``t - STILL_WINDOW`` (0.15 s: σ 10 mm noise gives ±0.1 m/s per axis
over it). The gate is unknown while a joint has no such sample.

Missing joints (``BodyFrame.joint`` would say None): a joint lost for at most
:data:`JOINT_MEMORY` keeps its last tracked position (a posture is static, and
trackers lose single joints for a few frames all the time); after that, a
condition on it is *unknown*; a conjunction is False if any part is False, else
unknown if any part is unknown; :mod:`.debounce` rides unknowns out for the
grace time.

Cost: the joints a vocabulary uses are gathered once per frame into Python
floats; every condition is a precompiled closure over slot indices, and the
body axes and scales are computed once per frame for all postures.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..frames import CANONICAL_JOINTS, LAYOUTS, BodyFrame
from .debounce import PROGRESS, ExclusiveGroup, Timing
from .events import GestureEvent, stop_first

LengthBasis = Literal["m", "torso", "shoulder"]
RELATIONS: tuple[str, ...] = ("above", "below", "left_of", "right_of", "at_height")
AXES: tuple[str, ...] = ("up", "down", "left", "right", "forward", "backward")
CONTEXT_JOINTS: tuple[str, ...] = (
    "left_shoulder", "right_shoulder", "neck", "left_hip", "right_hip")
"""Joints the body axes and body-relative lengths are computed from."""


@dataclass(frozen=True, slots=True)
class Length:
    """A length in metres or in units of the person's torso length / shoulder width."""

    value: float
    basis: LengthBasis = "m"

    def __str__(self) -> str:
        return f"{self.value:g} {self.basis}"


@dataclass(frozen=True, slots=True)
class Relation:
    """``relation`` between joints ``a`` and ``b``; ``margin`` is the tolerance for at_height."""

    relation: str
    a: str
    b: str
    margin: Length = Length(0.0)


@dataclass(frozen=True, slots=True)
class Direction:
    """Segment ``a -> b`` within ``within`` radians of ``axis``."""

    a: str
    b: str
    axis: str
    within: float
    min_length: Length | None = None


@dataclass(frozen=True, slots=True)
class AnyOf:
    """At least one of ``conditions``."""

    conditions: tuple[Condition, ...]


Condition = Relation | Direction | AnyOf


JOINT_MEMORY = 0.2
"""How long a lost joint keeps its last tracked position, seconds."""
STILL_WINDOW = 0.15
"""Window of the joint speed estimate of the stillness gate, seconds."""
STILL_STALE = 0.6
"""A joint sample history older than this (s) is dropped: the speed is unknown again."""


@dataclass(frozen=True, slots=True)
class PostureSpec:
    """One posture gesture of a vocabulary (all of ``conditions``)."""

    name: str
    conditions: tuple[Condition, ...]
    timing: Timing = field(default_factory=Timing)
    stop: bool = False
    max_speed: float | None = None
    """Stillness gate, m/s: every joint the conditions name moves slower than this."""


def condition_joints(cond: Condition) -> list[str]:
    """Canonical joints a condition reads (without the body-axis context joints)."""
    if isinstance(cond, AnyOf):
        return [j for c in cond.conditions for j in condition_joints(c)]
    return [cond.a, cond.b]


def _needs_context(cond: Condition) -> bool:
    if isinstance(cond, AnyOf):
        return any(_needs_context(c) for c in cond.conditions)
    if isinstance(cond, Direction):
        return cond.axis not in ("up", "down") or (
            cond.min_length is not None and cond.min_length.basis != "m")
    return cond.relation in ("left_of", "right_of") or cond.margin.basis != "m"


# --- compilation ------------------------------------------------------------

Points = list  # list[list[float] | None], one entry per slot
Context = list  # [lx, ly, torso, shoulder], entries None when unknown
CondFn = Callable[[Points, Context], bool | None]
_CTX_SLOT = {"m": -1, "torso": 2, "shoulder": 3}


def _length_getter(length: Length) -> Callable[[Context], float | None]:
    v = length.value
    if length.basis == "m":
        return lambda ctx: v
    k = _CTX_SLOT[length.basis]

    def get(ctx: Context) -> float | None:
        s = ctx[k]
        return None if s is None else v * s
    return get


def _compile(cond: Condition, slot: dict[str, int]) -> CondFn:
    if isinstance(cond, AnyOf):
        parts = [_compile(c, slot) for c in cond.conditions]

        def any_of(P: Points, ctx: Context) -> bool | None:
            unknown = False
            for f in parts:
                r = f(P, ctx)
                if r is True:
                    return True
                if r is None:
                    unknown = True
            return None if unknown else False
        return any_of

    ia, ib = slot[cond.a], slot[cond.b]
    if isinstance(cond, Direction):
        return _compile_direction(cond, ia, ib)
    rel = cond.relation
    if cond.margin.basis == "m":
        m = cond.margin.value
        if rel == "above":
            def above(P: Points, ctx: Context) -> bool | None:
                a, b = P[ia], P[ib]
                return None if a is None or b is None else a[2] - b[2] > m
            return above
        if rel == "below":
            def below(P: Points, ctx: Context) -> bool | None:
                a, b = P[ia], P[ib]
                return None if a is None or b is None else b[2] - a[2] > m
            return below
        if rel == "at_height":
            def at_height(P: Points, ctx: Context) -> bool | None:
                a, b = P[ia], P[ib]
                return None if a is None or b is None else abs(a[2] - b[2]) <= m
            return at_height
    margin = _length_getter(cond.margin)
    sign = -1.0 if rel == "right_of" else 1.0

    def relation(P: Points, ctx: Context) -> bool | None:
        a, b = P[ia], P[ib]
        mm = margin(ctx)
        if a is None or b is None or mm is None:
            return None
        if rel == "above":
            return a[2] - b[2] > mm
        if rel == "below":
            return b[2] - a[2] > mm
        if rel == "at_height":
            return abs(a[2] - b[2]) <= mm
        lx = ctx[0]
        if lx is None:
            return None
        return sign * ((a[0] - b[0]) * lx + (a[1] - b[1]) * ctx[1]) > mm
    return relation


def _compile_direction(cond: Direction, ia: int, ib: int) -> CondFn:
    cw = math.cos(cond.within)
    min_len = _length_getter(cond.min_length) if cond.min_length is not None else None
    axis = cond.axis
    # the axis as coefficients on (lx, ly, 1): ax = c0*lx + c1*ly, ay = c2*lx + c3*ly, az = c4
    coef = {
        "up": (0, 0, 0, 0, 1.0), "down": (0, 0, 0, 0, -1.0),
        "left": (1.0, 0, 0, 1.0, 0), "right": (-1.0, 0, 0, -1.0, 0),
        "forward": (0, 1.0, -1.0, 0, 0), "backward": (0, -1.0, 1.0, 0, 0),
    }[axis]
    c0, c1, c2, c3, c4 = coef
    vertical = axis in ("up", "down")

    def direction(P: Points, ctx: Context) -> bool | None:
        a, b = P[ia], P[ib]
        if a is None or b is None:
            return None
        sx, sy, sz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        n = math.sqrt(sx * sx + sy * sy + sz * sz)
        if min_len is not None:
            ml = min_len(ctx)
            if ml is None:
                return None
            if n < ml:
                return False
        if n < 1e-6:
            return False
        if vertical:
            return sz * c4 >= n * cw
        lx, ly = ctx[0], ctx[1]
        if lx is None:
            return None
        ax = c0 * lx + c1 * ly
        ay = c2 * lx + c3 * ly
        return sx * ax + sy * ay >= n * cw
    return direction


class _LayoutProgram:
    """The postures of a vocabulary compiled for one skeleton layout."""

    __slots__ = (
        "conf_slots",
        "ctx_slots",
        "gates",
        "gestures",
        "idx",
        "needs_ctx",
        "speed_slots",
    )

    def __init__(self, specs: Sequence[PostureSpec], layout: str) -> None:
        mapping = CANONICAL_JOINTS.get(layout)
        if mapping is None:
            raise ValueError(f"unknown skeleton layout {layout!r}")

        names: list[str] = []
        for s in specs:
            for c in s.conditions:
                names.extend(condition_joints(c))
        self.needs_ctx = any(_needs_context(c) for s in specs for c in s.conditions)
        if self.needs_ctx:
            names.extend(CONTEXT_JOINTS)
        uniq = list(dict.fromkeys(names))
        missing = [n for n in uniq if n not in mapping]
        if missing:
            raise ValueError(
                f"the vocabulary uses joint(s) {', '.join(missing)} that layout {layout} lacks")
        order = LAYOUTS[layout]
        self.idx = np.array([order.index(mapping[n]) for n in uniq], dtype=np.intp)
        slot = {n: i for i, n in enumerate(uniq)}
        self.ctx_slots = tuple(slot[n] for n in CONTEXT_JOINTS) if self.needs_ctx else ()
        self.gestures = [[_compile(c, slot) for c in s.conditions] for s in specs]
        self.conf_slots = [
            sorted({slot[j] for c in s.conditions for j in condition_joints(c)}) for s in specs
        ]
        self.gates: list[tuple[float, list[int]] | None] = [
            (s.max_speed, self.conf_slots[i]) if s.max_speed is not None else None
            for i, s in enumerate(specs)
        ]
        self.speed_slots = sorted({k for g in self.gates if g is not None for k in g[1]})

    def points(self, frame: BodyFrame) -> tuple[Points, list[float]]:
        rows = frame.joints[self.idx].tolist()
        conf = frame.confidence[self.idx].tolist()
        isfinite = math.isfinite
        pts = [r if c > 0.0 and isfinite(r[0] + r[1] + r[2]) else None
               for r, c in zip(rows, conf, strict=True)]
        return pts, conf

    def context(self, P: Points) -> Context:
        if not self.needs_ctx:
            return [None, None, None, None]
        ils, irs, ineck, ilh, irh = self.ctx_slots
        ls, rs = P[ils], P[irs]
        lx = ly = shoulder = torso = None
        if ls is not None and rs is not None:
            dx, dy, dz = ls[0] - rs[0], ls[1] - rs[1], ls[2] - rs[2]
            h = math.hypot(dx, dy)
            shoulder = math.sqrt(dx * dx + dy * dy + dz * dz)
            if h > 0.02:
                lx, ly = dx / h, dy / h
        neck, lh, rh = P[ineck], P[ilh], P[irh]
        if neck is not None and lh is not None and rh is not None:
            torso = math.dist(neck, ((lh[0] + rh[0]) * 0.5, (lh[1] + rh[1]) * 0.5,
                                     (lh[2] + rh[2]) * 0.5))
        return [lx, ly, torso, shoulder]


class _JointMemory:
    """Last tracked position of every slot, to bridge short dropouts (JOINT_MEMORY)."""

    __slots__ = ("last", "seen")

    def __init__(self, n: int) -> None:
        self.last: list[list[float] | None] = [None] * n
        self.seen = [-math.inf] * n

    def fill(self, P: Points, t: float) -> None:
        last, seen = self.last, self.seen
        for k, p in enumerate(P):
            if p is not None:
                last[k] = p
                seen[k] = t
            elif t - seen[k] <= JOINT_MEMORY + 1e-9:
                P[k] = last[k]


class _JointSpeeds:
    """Windowed speed (m/s) of some slots, from their tracked samples (see STILL_WINDOW)."""

    __slots__ = ("hist", "slots", "speed")

    def __init__(self, slots: list[int]) -> None:
        self.slots = slots
        self.hist: dict[int, deque[tuple[float, float, float, float]]] = {
            k: deque() for k in slots}
        self.speed: dict[int, float | None] = {k: None for k in slots}

    def update(self, P: Points, t: float) -> None:
        horizon = t - STILL_WINDOW
        for k in self.slots:
            h = self.hist[k]
            p = P[k]
            if h and t - h[-1][0] > STILL_STALE:
                h.clear()
            if p is None:
                if not h or t - h[-1][0] > JOINT_MEMORY + 1e-9:
                    self.speed[k] = None
                continue  # within the joint memory: keep the last speed
            h.append((t, p[0], p[1], p[2]))
            while len(h) > 2 and h[1][0] <= horizon:
                h.popleft()
            t0, x0, y0, z0 = h[0]
            if t0 > horizon:
                self.speed[k] = None
                continue
            self.speed[k] = math.sqrt(
                (p[0] - x0) ** 2 + (p[1] - y0) ** 2 + (p[2] - z0) ** 2) / (t - t0)


def _gate(gate: tuple[float, list[int]], speeds: _JointSpeeds) -> bool | None:
    vmax, slots = gate
    unknown = False
    for k in slots:
        v = speeds.speed[k]
        if v is None:
            unknown = True
        elif v > vmax:
            return False
    return None if unknown else True


def _all(fns: list[CondFn], P: Points, ctx: Context) -> bool | None:
    unknown = False
    for f in fns:
        r = f(P, ctx)
        if r is False:
            return False
        if r is None:
            unknown = True
    return None if unknown else True


class PostureRecognizer:
    """Recognizes a vocabulary's body postures, one exclusive group for the body.

    Pure and incremental: :meth:`feed` takes BodyFrames in G in time order and
    returns the events they decide (see :mod:`.debounce` for the timing rules).
    Event confidence: the lowest tracker confidence among the joints the
    posture's conditions name, in the deciding frame.
    """

    modality = "body"

    def __init__(self, specs: Sequence[PostureSpec]) -> None:
        self.specs = tuple(specs)
        self.gestures = tuple(s.name for s in self.specs)
        self._stops = [s.stop for s in self.specs]
        self._group = ExclusiveGroup([s.timing for s in self.specs], self._stops)
        self._programs: dict[str, _LayoutProgram] = {}
        self._speeds: dict[str, _JointSpeeds] = {}
        self._memory: dict[str, _JointMemory] = {}
        self._last_t = -math.inf

    def reset(self) -> None:
        self._group.reset()
        self._speeds = {}
        self._memory = {}
        self._last_t = -math.inf

    def _program(self, layout: str) -> _LayoutProgram:
        prog = self._programs.get(layout)
        if prog is None:
            prog = self._programs[layout] = _LayoutProgram(self.specs, layout)
        return prog

    def evaluate(self, frame: BodyFrame) -> list[bool | None]:
        """Raw (undebounced) match of every posture's conditions on one frame (no stillness
        gate: that needs the frames before), in vocabulary order. Stateless."""
        prog = self._program(frame.layout)
        P, _ = prog.points(frame)
        ctx = prog.context(P)
        return [_all(fns, P, ctx) for fns in prog.gestures]

    def feed(self, frame: BodyFrame) -> list[GestureEvent]:
        """Consume one body frame (G, metres); return its events, stop events first."""
        t = frame.timestamp
        if t < self._last_t:
            return []
        self._last_t = t
        prog = self._program(frame.layout)
        P, conf = prog.points(frame)
        if prog.speed_slots:
            speeds = self._speeds.get(frame.layout)
            if speeds is None:
                speeds = self._speeds[frame.layout] = _JointSpeeds(prog.speed_slots)
            speeds.update(P, t)
        memory = self._memory.get(frame.layout)
        if memory is None:
            memory = self._memory[frame.layout] = _JointMemory(len(P))
        memory.fill(P, t)
        ctx = prog.context(P)
        raws = [_all(fns, P, ctx) for fns in prog.gestures]
        if prog.speed_slots:
            for i, gate in enumerate(prog.gates):
                if gate is not None and raws[i] is not False:
                    g = _gate(gate, speeds)
                    if g is not True:
                        raws[i] = g if g is False else None
        decisions = self._group.step(raws, t)
        if not decisions:
            return []
        events = []
        for i, phase in decisions:
            slots = prog.conf_slots[i]
            progress = self._group.fraction(i) if phase == PROGRESS else None
            c = min((conf[k] for k in slots), default=1.0)
            events.append(GestureEvent(
                gesture=self.gestures[i], phase=phase, t=t, arrival_ns=frame.arrival_ns,
                modality="body", side=None, confidence=max(0.0, min(1.0, c)),
                is_stop=self._stops[i], progress=progress))
        return stop_first(events)
