"""Gesture windows: where the ``start`` event of each performed gesture label is looked for.

The window of a performed gesture label ``L`` is ``[w0, w1]`` (sensor seconds):

- ``w0`` is the start of the transition into the gesture (``L.extra["transition_start"]``,
  which the synthetic performer writes) or else ``L.start - lead``, but not before the
  previous gesture label ends. The pose often matches a little before the arm has quite
  stopped, hence the transition;
- ``w1 = L.end + slack`` (a posture's release, a swipe decided at the end of its stroke),
  but not past the next gesture's ``w0``.

So the windows of one stream are disjoint: a start is credited to one label at most.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass

from gesture_bridge.frames import GroundTruth

__all__ = ["LEAD_S", "SLACK_S", "Window", "gesture_windows", "inside", "outside_length",
           "window_start"]

SLACK_S = 0.3
"""Default slack after a gesture label's end within which its start still counts (s)."""
LEAD_S = 0.5
"""Default lead before a label's start when it carries no transition start (s)."""


@dataclass(frozen=True, slots=True)
class Window:
    """Where the start event of one performed gesture label is looked for (sensor s)."""

    label: GroundTruth
    start: float
    end: float


def window_start(label: GroundTruth, lead: float) -> float:
    """The label's transition start if it carries a valid one, else ``label.start - lead``."""
    ts = label.extra.get("transition_start") if label.extra else None
    if isinstance(ts, (int, float)) and not isinstance(ts, bool) and math.isfinite(ts) \
            and ts <= label.start:
        return float(ts)
    return label.start - lead


def gesture_windows(labels: Iterable[GroundTruth], gestures: Collection[str], *,
                    lead: float = LEAD_S, slack: float = SLACK_S) -> list[Window]:
    """Windows of the labels whose gesture is in ``gestures``, in time order, disjoint.

    ``w0 = max(transition start or start - lead, end of the previous gesture label)``,
    ``w1 = min(end + slack, w0 of the next)`` (see the module docstring).
    """
    perf = sorted((lab for lab in labels if lab.gesture in gestures), key=lambda g: g.start)
    starts: list[float] = []
    prev_end = -math.inf
    for lab in perf:
        starts.append(max(window_start(lab, lead), prev_end))
        prev_end = max(prev_end, lab.end)
    out = []
    for i, lab in enumerate(perf):
        end = lab.end + slack
        if i + 1 < len(perf):
            end = min(end, max(starts[i + 1], lab.end))
        out.append(Window(lab, starts[i], end))
    return out


def inside(t: float, windows: Sequence[Window]) -> bool:
    """``t`` falls in one of the windows (bounds included)."""
    return any(w.start <= t <= w.end for w in windows)


def outside_length(a: float, b: float, windows: Sequence[Window]) -> float:
    """Length of [a, b] not covered by the (disjoint) windows."""
    if b <= a:
        return 0.0
    covered = sum(max(0.0, min(b, w.end) - max(a, w.start)) for w in windows)
    return max(0.0, (b - a) - covered)
