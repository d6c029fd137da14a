"""Gesture events: what every recognizer emits and the controller consumes.

A recognizer turns frames into :class:`GestureEvent` values, nothing else. The
event carries the sensor time and the arrival time of the frame that *decided*
it, so the controller can stamp the command it sends with the latency origin
(DESIGN.md §1, §7).

Phases:

- ``start``: the gesture is recognized (a posture or hand pose has held for its
  hold time; a swipe has been completed). A swipe emits only ``start``.
- ``hold``: a started posture or hand pose still holds (at its ``hold_period``,
  see :mod:`gesture_bridge.recognizers.debounce`); hold-to-run jogs refresh on it.
- ``progress``: a posture or hand pose whose timing asks for it (``progress: true``) is
  building up towards its ``start``; :attr:`GestureEvent.progress` says how far (0..1).
  Feedback only: it decides nothing.
- ``end``: a started posture or hand pose has been false for its release time,
  or was preempted (by a stop gesture, or by another gesture of its exclusive
  group while it was already false).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

from ..frames import TrackingFrame

Phase = Literal["start", "hold", "end", "progress"]
Modality = Literal["body", "hand"]


@dataclass(frozen=True, slots=True)
class GestureEvent:
    """One recognition decision."""

    gesture: str
    """Gesture name as the vocabulary defines it (``UP``, ``SWIPE_LEFT``, ``STOP``...)."""
    phase: Phase
    t: float
    """Sensor time (s) of the frame that decided this event."""
    arrival_ns: int
    """``time.monotonic_ns()`` arrival stamp of that frame."""
    modality: Modality
    side: str | None = None
    """``left``/``right`` for hand gestures, None for body postures."""
    confidence: float = 1.0
    """0..1: tracker confidence of the inputs the decision used (see each recognizer)."""
    is_stop: bool = False
    """The gesture is marked ``stop: true``: the controller sends it ahead of anything queued."""
    progress: float | None = None
    """For ``progress`` events: the fraction of the hold time held so far (0..1)."""


class Recognizer(Protocol):
    """A pure, incremental recognizer: frames in, events out, no clocks, no I/O."""

    modality: Modality
    gestures: tuple[str, ...]
    """Names of the gestures this recognizer can emit, in vocabulary order."""

    def feed(self, frame: TrackingFrame) -> list[GestureEvent]:
        """Consume one frame of this recognizer's modality; return the events it decides.

        Stop events come first in the returned list. A frame older than the last
        one fed is ignored (returns ``[]``).
        """
        ...

    def reset(self) -> None:
        """Forget all state (as freshly built); no events are emitted for the reset."""
        ...


def stop_first(events: list[GestureEvent]) -> list[GestureEvent]:
    """``events`` with every stop event ahead of the others (stable otherwise)."""
    if len(events) < 2 or not any(e.is_stop for e in events):
        return events
    return [e for e in events if e.is_stop] + [e for e in events if not e.is_stop]
