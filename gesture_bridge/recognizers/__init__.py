"""Recognizers: frames in G in, :class:`GestureEvent` out. Pure, incremental, no clocks.

One recognizer per gesture kind (:class:`PostureRecognizer` for body postures,
:class:`SwipeRecognizer`, :class:`HandPoseRecognizer` and :class:`PointingRecognizer`
for hands), built from the spec dataclasses the vocabulary loader produces; which class
serves which kind is the vocabulary's kind registry
(:data:`gesture_bridge.vocabulary.kinds.KINDS`), through
:meth:`gesture_bridge.vocabulary.Vocabulary.recognizers`. :class:`GestureRecognizer`
knows no kinds: it feeds each frame to the recognizers of the frame's modality
(:data:`FRAME_MODALITY`) and returns their events with stop events first, through the
:class:`SequenceGate` of the vocabulary's ``after`` rules (a gesture that only counts
right after another).
"""

from __future__ import annotations

from collections.abc import Sequence

from ..frames import BodyFrame, HandFrame, TrackingFrame
from .debounce import TIME_EPS, ExclusiveGroup, Timing
from .events import GestureEvent, Modality, Phase, Recognizer, stop_first
from .hand_pose import HandPoseRecognizer, HandPoseSpec
from .pointing import PointingRecognizer, PointingSpec, finger_ray
from .posture import AnyOf, Direction, Length, PostureRecognizer, PostureSpec, Relation
from .sequence import SequenceGate, SequenceRule
from .swipe import DIRECTIONS, SwipeRecognizer, SwipeSpec

__all__ = [
    "DIRECTIONS",
    "FRAME_MODALITY",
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


FRAME_MODALITY: dict[type, Modality] = {BodyFrame: "body", HandFrame: "hand"}
"""The modality of each frame type: the recognizers a frame is fed to."""


class GestureRecognizer:
    """All recognizers of a vocabulary behind one ``feed``.

    Each frame goes to the recognizers of its modality (:data:`FRAME_MODALITY`: body
    frames to the body recognizers, hand frames to the hand ones); the events of one
    frame come back with stop events first.
    """

    def __init__(self, recognizers: Sequence[Recognizer],
                 rules: Sequence[SequenceRule] = ()) -> None:
        self.recognizers = tuple(recognizers)
        self.gate = SequenceGate(rules)
        groups: dict[str, list[Recognizer]] = {}
        for r in self.recognizers:
            groups.setdefault(r.modality, []).append(r)
        self._groups = {m: tuple(rs) for m, rs in groups.items()}
        self.gestures = tuple(g for r in self.recognizers for g in r.gestures)

    def feed(self, frame: TrackingFrame) -> list[GestureEvent]:
        """Consume one frame; return the events it decides, stop events first."""
        modality = FRAME_MODALITY.get(type(frame)) or next(
            (m for t, m in FRAME_MODALITY.items() if isinstance(frame, t)), None)
        if modality is None:
            raise TypeError(f"not a frame: {type(frame).__name__}")
        group = self._groups.get(modality, ())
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
