"""Gestures that only count right after another: the pistol only out of a steady point.

A :class:`SequenceRule` says that gesture G of a hand may start only as the next step of
gesture A of the same hand side (a vocabulary's ``after: A`` on G). :class:`SequenceGate`
enforces it on the events the recognizers decide, with the frames beside them; it is pure
(sensor time only) and keeps per side:

1. **A just before.** G's ``start`` at ``t`` passes only if an activation of A (its
   ``start`` up to its ``end``) reached ``t − hold_G − within`` or later: G's pose began
   (about ``t − hold_G``) while A was active, or at most ``within`` after it ended.
2. **One G per A.** An activation of A licenses one G; the next G needs A to start again
   (for the pistol: the thumb goes back in, the point is steady again).
3. **A real transition** (``travel``, when given). The fingers that differ between A and G
   (extended in one, curled in the other: the thumb for POINT → PISTOL) must have moved:
   the largest displacement of their tips in palm coordinates (origin the palm centre,
   axes the hand's direction, palm normal and their cross product) between the frame of
   A's ``start`` (A held: the finger where A has it) and the frame of G's ``start`` is at
   least ``travel``. A sensor's flag
   that flips while the finger stays where it was (the Leap SDK's extended flags do, on a
   relaxed hand) is no transition.

A refused ``start`` is dropped together with the rest of that activation of G on that side
(its ``hold`` and ``progress`` events and its ``end``); :attr:`SequenceGate.refused` counts
them. Other events pass unchanged, in order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..frames import FINGER_NAMES, HandFrame
from .events import GestureEvent

__all__ = ["SequenceGate", "SequenceRule"]


@dataclass(frozen=True, slots=True)
class SequenceRule:
    """G (``gesture``) only right after A (``after``) on the same hand side."""

    gesture: str
    after: str
    hold: float
    """G's hold time, s (its start comes this long after its pose began)."""
    within: float = 0.2
    """Largest gap (s) between A's end and G's pose beginning."""
    travel: float | None = None
    """Smallest tip displacement (m, palm coordinates) of ``fingers``; None: not checked."""
    fingers: tuple[str, ...] = ()
    """The fingers that differ between A and G (names of :data:`FINGER_NAMES`)."""

    def __post_init__(self) -> None:
        if self.gesture == self.after:
            raise ValueError(f"{self.gesture} cannot follow itself")
        if not (self.hold >= 0.0 and self.within >= 0.0):
            raise ValueError("hold and within must be >= 0")
        if self.travel is not None and not (self.travel > 0.0 and self.fingers):
            raise ValueError("travel needs a positive length and the fingers that differ")
        bad = [f for f in self.fingers if f not in FINGER_NAMES]
        if bad:
            raise ValueError(f"unknown fingers {bad}")


class SequenceGate:
    """Filters the events of a hand vocabulary by its :class:`SequenceRule` values."""

    def __init__(self, rules: Sequence[SequenceRule]) -> None:
        self.rules = {r.gesture: r for r in rules}
        self._prereq = {r.after for r in rules}
        self._fingers = sorted({FINGER_NAMES.index(f) for r in rules for f in r.fingers})
        self.refused = 0
        self.reset()

    def reset(self) -> None:
        """Forget everything, as freshly built."""
        # (after, side) -> [activation number, start t, end t (inf while active)]
        self._act: dict[tuple[str, str], list[float]] = {}
        self._used: dict[tuple[str, str], float] = {}
        self._dropping: set[tuple[str, str]] = set()
        # (after, side) -> (hand id, finger tips in palm coordinates) at A's start
        self._ref: dict[tuple[str, str], tuple[int, np.ndarray]] = {}

    def _tips(self, frame: HandFrame, side: str) -> tuple[int, np.ndarray] | None:
        """(hand id, tips (K, 3) of the rules' fingers in palm coordinates) of ``side``."""
        hand = frame.hand(side)
        if hand is None or hand.confidence <= 0.0:
            return None
        d, n = hand.direction, hand.palm_normal
        basis = np.stack([d, n, np.cross(d, n)])
        rel = np.array([basis @ (hand.fingers[i].tip - hand.palm_position)
                        for i in self._fingers])
        return (hand.hand_id, rel) if np.all(np.isfinite(rel)) else None

    def _travel(self, rule: SequenceRule, frame: HandFrame, side: str) -> float:
        """Largest tip displacement (m) of ``rule``'s fingers from A's start to this frame;
        0 when either is unknown or it is another hand."""
        ref = self._ref.get((rule.after, side))
        now = self._tips(frame, side)
        if ref is None or now is None or ref[0] != now[0]:
            return 0.0
        rows = [self._fingers.index(FINGER_NAMES.index(f)) for f in rule.fingers]
        return float(np.max(np.linalg.norm(now[1][rows] - ref[1][rows], axis=1)))

    def _licensed(self, rule: SequenceRule, ev: GestureEvent) -> bool:
        """Rules 1 and 2 for an event of G at ``ev.t`` whose pose began ``hold`` before."""
        key = (rule.after, ev.side or "")
        act = self._act.get(key)
        began = ev.t - (rule.hold if ev.phase == "start" else
                        (ev.progress or 0.0) * rule.hold)
        if act is None or act[2] < began - rule.within - 1e-9:
            return False  # A was not active when G's pose began
        return self._used.get(key) != act[0]  # one G per activation of A

    def _allowed(self, rule: SequenceRule, ev: GestureEvent, frame: HandFrame) -> bool:
        key = (rule.after, ev.side or "")
        if not self._licensed(rule, ev):
            return False
        act = self._act[key]
        if rule.travel is not None and self._travel(rule, frame, ev.side or "") \
                < rule.travel - 1e-12:
            return False
        self._used[key] = act[0]
        return True

    def filter(self, frame: HandFrame, events: list[GestureEvent]) -> list[GestureEvent]:
        """The events of ``frame`` that the rules let through (see the module docstring)."""
        if not self.rules:
            return events
        out: list[GestureEvent] = []
        for ev in events:
            side = ev.side or ""
            if ev.gesture in self._prereq:
                key = (ev.gesture, side)
                if ev.phase == "start":
                    n = self._act[key][0] + 1 if key in self._act else 1.0
                    self._act[key] = [n, ev.t, math.inf]
                    if self._fingers:
                        tips = self._tips(frame, side)
                        if tips is None:
                            self._ref.pop(key, None)
                        else:
                            self._ref[key] = tips
                elif ev.phase == "end" and key in self._act:
                    self._act[key][2] = ev.t
            rule = self.rules.get(ev.gesture)
            if rule is not None:
                key = (ev.gesture, side)
                if ev.phase == "progress" and not self._licensed(rule, ev):
                    continue  # no build-up shown for a G that could not start
                if ev.phase == "start":
                    if not self._allowed(rule, ev, frame):
                        self.refused += 1
                        self._dropping.add(key)
                        continue
                    self._dropping.discard(key)
                elif key in self._dropping:
                    if ev.phase == "end":
                        self._dropping.discard(key)
                    continue
            out.append(ev)
        return out
