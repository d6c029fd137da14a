"""Recognizers: frames in G in, :class:`GestureEvent` out. Pure, incremental, no clocks.

One recognizer per gesture kind (:class:`PostureRecognizer` for body postures,
:class:`SwipeRecognizer`, :class:`HandPoseRecognizer` and :class:`PointingRecognizer`
for hands), built from
the spec dataclasses the vocabulary loader produces; :class:`GestureRecognizer`
feeds each frame to the recognizers of its modality and returns their events
with stop events first, through the :class:`SequenceGate` of the vocabulary's
``after`` rules (a gesture that only counts right after another).
"""

from __future__ import annotations

from collections.abc import Sequence

from ..frames import BodyFrame, Frame, HandFrame
from .debounce import TIME_EPS, ExclusiveGroup, Timing
from .events import GestureEvent, Modality, Phase, Recognizer, stop_first
from .hand_pose import HandPoseRecognizer, HandPoseSpec
from .pointing import PointingRecognizer, PointingSpec, finger_ray
from .posture import AnyOf, Direction, Length, PostureRecognizer, PostureSpec, Relation
from .sequence import SequenceGate, SequenceRule
from .swipe import DIRECTIONS, SwipeRecognizer, SwipeSpec

__all__ = [
    "DIRECTIONS",
    "TIME_EPS",
    "AnyOf",
    "Direction",
    "ExclusiveGroup",
    "GestureEvent",
    "GestureRecognizer",
    "HandPoseRecognizer",
    "HandPoseSpec",
    "Length",
    "Modality",
    "Phase",
    "PointingRecognizer",
    "PointingSpec",
    "PostureRecognizer",
    "PostureSpec",
    "Recognizer",
    "Relation",
    "SequenceGate",
    "SequenceRule",
    "SwipeRecognizer",
    "SwipeSpec",
    "Timing",
    "finger_ray",
    "stop_first",
]


class GestureRecognizer:
    """All recognizers of a vocabulary behind one ``feed``.

    Body frames go to the body recognizers, hand frames to the hand ones; the
    events of one frame come back with stop events first.
    """

    def __init__(self, recognizers: Sequence[Recognizer],
                 rules: Sequence[SequenceRule] = ()) -> None:
        self.recognizers = tuple(recognizers)
        self.gate = SequenceGate(rules)
        self._body = tuple(r for r in self.recognizers if r.modality == "body")
        self._hand = tuple(r for r in self.recognizers if r.modality == "hand")
        self.gestures = tuple(g for r in self.recognizers for g in r.gestures)

    def feed(self, frame: Frame) -> list[GestureEvent]:
        """Consume one frame; return the events it decides, stop events first."""
        if isinstance(frame, BodyFrame):
            group = self._body
        elif isinstance(frame, HandFrame):
            group = self._hand
        else:
            raise TypeError(f"not a frame: {type(frame).__name__}")
        if len(group) == 1:
            events = group[0].feed(frame)
        else:
            events = []
            for r in group:
                events.extend(r.feed(frame))
            events = stop_first(events)
        if isinstance(frame, HandFrame) and self.gate.rules:
            return self.gate.filter(frame, events)
        return events

    def reset(self) -> None:
        """Forget all state, as freshly built."""
        for r in self.recognizers:
            r.reset()
        self.gate.reset()
