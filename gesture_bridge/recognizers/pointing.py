"""Pointing: one finger extended, the others curled, its ray held steady.

The pointing paper (../shared/papers/pointing-gestures-linear-hri.md, §5) points
with the index finger and takes the half-line through two of its joints A, B
(eq. 2–4): ``v = B − A``, ``v̂ = v / ‖v‖``, origin at B (the front joint, so
"in front of the hand" means beyond it). :func:`finger_ray` computes it; which
finger and which two of its joints (``mcp``, ``pip``, ``dip``, ``tip``) is a
parameter of the gesture.

A pointing gesture matches one tracked hand when:

- its ``finger`` is extended and every other long finger (index, middle, ring,
  pinky, minus ``finger``) is curled;
- the thumb is curled (``thumb: curled``, the default, so the pistol, the thumb
  out, is *not* pointing), extended, or either (``any``);
- the ray is defined (both joints finite, at least :data:`MIN_SEGMENT` apart);
- ``|palm_velocity| <= max_speed`` (m/s) when given;
- when ``steadiness`` (rad) is given: over the last ``window`` seconds of this
  hand's rays (at least half a window of them), the RMS angle between each ray
  direction and their mean direction is at most ``steadiness``. A ray that
  sweeps is not (yet) pointing.

Debouncing is that of hand poses (:mod:`.debounce`): ``start`` after ``hold``,
``hold`` every ``hold_period``, ``end`` after ``release``; one exclusive group
per hand side. Event confidence is the tracker's hand confidence. The events
carry no ray: whoever needs the target (:class:`gesture_bridge.control.point_and_go.PointAndGo`)
computes it from the frames with the same :func:`finger_ray`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..frames import FINGER_NAMES, Hand, HandFrame
from .debounce import ExclusiveGroup, Timing, hand_events
from .events import GestureEvent, stop_first
from .hand_pose import SIDES, HandSide

__all__ = ["FINGER_JOINTS", "MIN_SEGMENT", "PointingRecognizer", "PointingSpec", "finger_ray"]

FINGER_JOINTS: tuple[str, ...] = ("mcp", "pip", "dip", "tip")
"""Joint names of :attr:`gesture_bridge.frames.Finger.joints`, in row order."""
MIN_SEGMENT = 0.005
"""Two joints closer than this (m) define no direction."""

ThumbRule = Literal["curled", "extended", "any"]


def finger_ray(hand: Hand, finger: str = "index", joints: tuple[str, str] = ("mcp", "tip")
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """The pointing half-line of ``hand``: (origin B, unit direction (B − A)/‖B − A‖), G, m.

    ``A, B`` are ``finger``'s joints named by ``joints`` (eq. 2–3). None when a joint is
    not finite or the two are closer than :data:`MIN_SEGMENT`.
    """
    f = hand.fingers[FINGER_NAMES.index(finger)]
    a = f.joints[FINGER_JOINTS.index(joints[0])]
    b = f.joints[FINGER_JOINTS.index(joints[1])]
    v = b - a
    n = math.sqrt(float(v @ v))
    if not (math.isfinite(n) and n >= MIN_SEGMENT) or not np.all(np.isfinite(b)):
        return None
    return b.copy(), v / n


@dataclass(frozen=True, slots=True)
class PointingSpec:
    """One pointing gesture of a vocabulary. SI units: m, m/s, s, rad."""

    name: str
    hand: HandSide = "any"
    finger: str = "index"
    joints: tuple[str, str] = ("mcp", "tip")
    """The two joints A, B of ``finger`` the ray goes through (A → B)."""
    thumb: ThumbRule = "curled"
    max_speed: float | None = None
    """Palm speed limit, m/s."""
    steadiness: float | None = None
    """Largest RMS angular deviation of the ray over ``window``, rad; None: no gate."""
    window: float = 0.3
    """Span (s) over which steadiness is measured."""
    timing: Timing = field(default_factory=Timing)
    stop: bool = False

    def __post_init__(self) -> None:
        if self.finger not in FINGER_NAMES or self.finger == "thumb":
            raise ValueError(f"pointing finger must be one of index, middle, ring, pinky, "
                             f"got {self.finger!r}")
        a, b = self.joints
        if a not in FINGER_JOINTS or b not in FINGER_JOINTS or a == b:
            raise ValueError(f"pointing joints must be two different of {FINGER_JOINTS}, "
                             f"got {self.joints!r}")
        if self.thumb not in ("curled", "extended", "any"):
            raise ValueError(f"thumb must be curled, extended or any, got {self.thumb!r}")
        if not self.window > 0.0:
            raise ValueError("window must be positive")

    @property
    def curled(self) -> frozenset[str]:
        """Fingers this gesture requires curled."""
        out = {n for n in FINGER_NAMES[1:] if n != self.finger}
        if self.thumb == "curled":
            out.add("thumb")
        return frozenset(out)

    @property
    def extended(self) -> frozenset[str]:
        """Fingers this gesture requires extended."""
        return frozenset({self.finger} | ({"thumb"} if self.thumb == "extended" else set()))

    def shape_matches(self, hand: Hand) -> bool:
        """The finger pattern and speed constraints on one hand (no ray, no steadiness)."""
        for f in hand.fingers:
            if f.name in self.extended and not f.extended:
                return False
            if f.name in self.curled and f.extended:
                return False
        if self.max_speed is not None:
            v = hand.palm_velocity
            if float(v @ v) > self.max_speed ** 2:
                return False
        return True


def angular_spread(directions: np.ndarray) -> float:
    """RMS angle (rad) between unit vectors ``directions`` (K, 3) and their mean direction."""
    m = directions.mean(axis=0)
    n = float(np.linalg.norm(m))
    if n < 1e-12:
        return math.pi
    cos = np.clip(directions @ (m / n), -1.0, 1.0)
    return float(np.sqrt(np.mean(np.arccos(cos) ** 2)))


class PointingRecognizer:
    """Recognizes a vocabulary's pointing gestures on HandFrames (G), per hand side."""

    modality = "hand"

    def __init__(self, specs: Sequence[PointingSpec]) -> None:
        self.specs = tuple(specs)
        self.gestures = tuple(s.name for s in self.specs)
        self._window = max((s.window for s in self.specs), default=0.3)
        self._side: dict[str, tuple[list[int], ExclusiveGroup]] = {}
        for side in SIDES:
            ids = [i for i, s in enumerate(self.specs) if s.hand in ("any", side)]
            self._side[side] = (ids, ExclusiveGroup([self.specs[i].timing for i in ids],
                                                    [self.specs[i].stop for i in ids]))
        # per side and ray definition: recent (t, direction), for steadiness
        self._rays: dict[tuple[str, str, tuple[str, str]], deque[tuple[float, np.ndarray]]] = {}
        self._hand_id: dict[str, int] = {}
        self._last_t = -math.inf

    def reset(self) -> None:
        for _, group in self._side.values():
            group.reset()
        self._rays.clear()
        self._hand_id.clear()
        self._last_t = -math.inf

    def _steady(self, key: tuple, spec: PointingSpec, t: float) -> bool:
        hist = self._rays.get(key)
        if not hist:
            return False
        recent = [d for (ts, d) in hist if ts >= t - spec.window - 1e-9]
        if not recent or t - next(ts for ts, _ in hist if ts >= t - spec.window - 1e-9) \
                < 0.5 * spec.window - 1e-9:
            return False
        assert spec.steadiness is not None
        return angular_spread(np.array(recent)) <= spec.steadiness

    def feed(self, frame: HandFrame) -> list[GestureEvent]:
        """Consume one hand frame; return its events, stop events first."""
        t = frame.timestamp
        if t < self._last_t:
            return []
        self._last_t = t
        events: list[GestureEvent] = []
        for side in SIDES:
            ids, group = self._side[side]
            if not ids:
                continue
            hand = frame.hand(side)
            if hand is None or hand.confidence <= 0.0:
                raws: list[bool | None] = [None] * len(ids)
                conf = 0.0
            else:
                if self._hand_id.get(side) != hand.hand_id:  # a new hand: forget old rays
                    for key in [k for k in self._rays if k[0] == side]:
                        del self._rays[key]
                    self._hand_id[side] = hand.hand_id
                raws = [self._raw(side, hand, self.specs[i], t) for i in ids]
                conf = hand.confidence
            events += hand_events(group, raws, self.specs, ids, frame, side, conf)
        return stop_first(events)

    def _raw(self, side: str, hand: Hand, spec: PointingSpec, t: float) -> bool:
        key = (side, spec.finger, spec.joints)
        ray = finger_ray(hand, spec.finger, spec.joints)
        hist = self._rays.setdefault(key, deque())
        if ray is not None and (not hist or hist[-1][0] < t):
            hist.append((t, ray[1]))
        while hist and hist[0][0] < t - self._window - 1e-9:
            hist.popleft()
        if ray is None or not spec.shape_matches(hand):
            return False
        if spec.steadiness is None:
            return True
        return self._steady(key, spec, t)
