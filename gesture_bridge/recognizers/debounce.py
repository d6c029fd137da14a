"""Hold-time debouncing, release hysteresis, dropout grace and mutual exclusion.

Shared by the posture and hand-pose recognizers: they evaluate their gestures'
conditions on each frame (a tri-state *raw* match: True, False, or None when the
inputs are missing) and hand the list to an :class:`ExclusiveGroup`, which
decides the ``start``/``hold``/``end`` phases. All times are sensor time in
seconds; comparisons allow :data:`TIME_EPS` so that frame times that are exact
multiples of the hold time decide on that very frame despite float rounding.

Per gesture (hold ``H``, release ``R``, grace ``G``, hold period ``P``):

1. Effective value ``e(t)``: the raw value when known; when unknown (a missing
   joint, no hand), the last effective value while ``t - t_known <= G``, then
   False. A dropout therefore neither starts a hold timer over nor flips a
   decision unless it lasts longer than the grace time.
2. *Qualified* at ``t``: ``e`` has been True since ``t_on`` and ``t - t_on >= H``.
   *Released* at ``t``: ``e`` has been False since ``t_off`` and ``t - t_off >= R``.
3. ``start`` once qualified (the first frame at or after ``t_on + H``, so the
   decision latency is at most ``H`` plus one frame period); ``hold`` on the
   following frames where ``e`` is True, at most every ``P`` seconds (``P = 0``:
   every frame); ``end`` once released. A False spell shorter than ``R`` keeps
   the gesture active (hysteresis) and emits no ``hold`` while it lasts.

Flicker (``F``, 0 by default: off). A sensor's finger flags and speed estimates flip for a
frame or a few (the Leap SDK's extended flags do); with ``F > 0`` a False spell of at most
``F`` while a gesture builds up does not start its hold over: the hold resumes where it
was, and the time in the spell does not count towards it (``H`` is matched time). A longer
spell starts the hold over, as with ``F = 0``.

Progress (``progress``, off by default). While a gesture with ``progress`` builds up (``e``
True, not yet started), a ``progress`` decision is emitted each time its matched time
passes another 1/:data:`PROGRESS_STEPS` of ``H`` (20 %, 40 %, ... short of 100 %, which is
``start``), so a person holding a deliberate pose sees it build up;
:meth:`ExclusiveGroup.fraction` tells how far.

Mutual exclusion within a group (one group per modality, and per hand for hand
poses): at most one non-stop gesture is active. The active one stays active
while its ``e`` is True, even if another gesture also qualifies (an overlap the
linter warns about). When it is False and another gesture qualifies, it ends at
once and the other starts in the same frame (no release wait). Among several
gestures qualifying in the same frame, the one defined first in the vocabulary
wins.

Stop gestures (``stop: true``) are outside the exclusion: each is debounced by
its own hold time only, and while one is active the active non-stop gesture is
ended (in the same frame, after the stop's ``start``) and no non-stop gesture
may start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .events import GestureEvent

if TYPE_CHECKING:
    from ..frames import HandFrame

TIME_EPS = 1e-9
"""Tolerance (s) of time comparisons, far below any frame period."""


@dataclass(frozen=True, slots=True)
class Timing:
    """Debounce timing of one gesture, seconds (sensor time)."""

    hold: float = 0.2
    """How long the conditions must hold before ``start``."""
    release: float = 0.15
    """How long they must be false before ``end``."""
    grace: float = 0.25
    """How long a missing input keeps the last decision."""
    hold_period: float = 0.1
    """Minimum spacing of ``hold`` events; 0 emits one on every frame."""
    flicker: float = 0.0
    """False spells up to this long do not start the hold over (0: every one does)."""
    progress: bool = False
    """Emit ``progress`` decisions while the gesture builds up."""


START, HOLD, END, PROGRESS = "start", "hold", "end", "progress"
PROGRESS_STEPS = 5
"""``progress`` decisions come at every 1/5 (20 %) of the hold time."""


class ExclusiveGroup:
    """Debounces a fixed list of gestures and arbitrates between them.

    ``timings[i]`` and ``stops[i]`` describe gesture ``i``; :meth:`step` takes
    the raw matches in the same order and returns ``(i, phase)`` decisions, stop
    gestures' decisions first.
    """

    __slots__ = (
        "_active",
        "_credit",
        "_current",
        "_eff",
        "_flicker",
        "_last_true",
        "_grace",
        "_hold",
        "_known",
        "_last_hold",
        "_n",
        "_others",
        "_period",
        "_progress",
        "_reported",
        "_release",
        "_since",
        "_stops",
    )

    def __init__(self, timings: Sequence[Timing], stops: Sequence[bool]) -> None:
        if len(timings) != len(stops):
            raise ValueError("timings and stops must have the same length")
        self._n = len(timings)
        self._hold = [tm.hold for tm in timings]
        self._release = [tm.release for tm in timings]
        self._grace = [tm.grace for tm in timings]
        self._period = [tm.hold_period for tm in timings]
        self._flicker = [tm.flicker for tm in timings]
        self._progress = [tm.progress and not s for tm, s in zip(timings, stops, strict=True)]
        self._stops = [i for i, s in enumerate(stops) if s]
        self._others = [i for i, s in enumerate(stops) if not s]
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: nothing active, every gesture effectively False."""
        n = self._n
        self._eff = [False] * n
        self._since = [-math.inf] * n
        self._known = [-math.inf] * n
        self._active = [False] * n
        self._last_hold = [-math.inf] * n
        self._credit = [0.0] * n
        self._last_true = [-math.inf] * n
        self._reported = [0] * n
        self._current: int | None = None

    @property
    def active(self) -> list[int]:
        """Indices of the active gestures (stop gestures first)."""
        return [i for i in self._stops + self._others if self._active[i]]

    def held(self, i: int, t: float) -> float:
        """Matched time (s) towards gesture ``i``'s hold at ``t`` (0 while it is False)."""
        return self._credit[i] + (t - self._since[i]) if self._eff[i] else 0.0

    def fraction(self, i: int) -> float:
        """How far gesture ``i`` has built up at its last ``progress`` decision, 0..1."""
        return self._reported[i] / PROGRESS_STEPS

    def _qualified(self, i: int, t: float) -> bool:
        return self._eff[i] and self.held(i, t) >= self._hold[i] - TIME_EPS

    def _released(self, i: int, t: float) -> bool:
        return (not self._eff[i]) and t - self._since[i] >= self._release[i] - TIME_EPS

    def _hold_due(self, i: int, t: float, out: list[tuple[int, str]]) -> None:
        p = self._period[i]
        if p <= 0.0 or t - self._last_hold[i] >= p - TIME_EPS:
            self._last_hold[i] = t
            out.append((i, HOLD))

    def _start(self, i: int, t: float, out: list[tuple[int, str]]) -> None:
        self._active[i] = True
        self._credit[i] = 0.0
        self._reported[i] = 0
        self._last_hold[i] = t
        out.append((i, START))

    def step(self, raws: Sequence[bool | None], t: float) -> list[tuple[int, str]]:
        """Advance to sensor time ``t`` with one frame's raw matches; return decisions."""
        eff, since, known = self._eff, self._since, self._known
        for i in range(self._n):
            r = raws[i]
            if r is None:
                if t - known[i] <= self._grace[i] + TIME_EPS:
                    continue
                r = False
            else:
                known[i] = t
            if r != eff[i]:
                if not r:  # a False spell begins: bank the matched run (bridged if short)
                    self._credit[i] = (0.0 if self._active[i] or self._flicker[i] <= 0.0
                                       else self._credit[i] + self._last_true[i] - since[i])
                elif t - since[i] > self._flicker[i] + TIME_EPS:  # the spell was too long
                    self._credit[i] = 0.0
                    self._reported[i] = 0
                eff[i] = r
                since[i] = t
            if eff[i]:
                self._last_true[i] = t

        out: list[tuple[int, str]] = []
        active = self._active
        stop_active = False
        for i in self._stops:
            if active[i]:
                if eff[i]:
                    self._hold_due(i, t, out)
                elif self._released(i, t):
                    active[i] = False
                    out.append((i, END))
            elif self._qualified(i, t):
                self._start(i, t, out)
            stop_active = stop_active or active[i]

        cur = self._current
        if stop_active:
            if cur is not None:
                active[cur] = False
                self._current = None
                out.append((cur, END))
            return out

        self._arbitrate(cur, t, out)
        self._progress_due(t, out)
        return out

    def _arbitrate(self, cur: int | None, t: float, out: list[tuple[int, str]]) -> None:
        eff, active = self._eff, self._active
        if cur is not None:
            if eff[cur]:
                self._hold_due(cur, t, out)
                return
            released = self._released(cur, t)
            successor = next((j for j in self._others if j != cur and self._qualified(j, t)), None)
            if not released and successor is None:
                return
            active[cur] = False
            self._current = None
            out.append((cur, END))
            if successor is not None:
                self._current = successor
                self._start(successor, t, out)
            return
        for j in self._others:
            if self._qualified(j, t):
                self._current = j
                self._start(j, t, out)
                break

    def _progress_due(self, t: float, out: list[tuple[int, str]]) -> None:
        for i in self._others:
            if not self._progress[i] or self._active[i] or not self._eff[i]:
                continue
            hold = self._hold[i]
            step = (PROGRESS_STEPS - 1 if hold <= 0.0 else
                    min(PROGRESS_STEPS - 1, int(self.held(i, t) / hold * PROGRESS_STEPS
                                                + TIME_EPS)))
            if step > self._reported[i]:
                self._reported[i] = step
                out.append((i, PROGRESS))


def hand_events(group: ExclusiveGroup, raws: Sequence[bool | None], specs: Sequence,
                ids: Sequence[int], frame: HandFrame, side: str,
                confidence: float) -> list[GestureEvent]:
    """Step one hand's exclusive ``group`` with its matchers' ``raws`` at ``frame``; the
    phases it decides, as hand events of the specs ``specs[ids[k]]`` (name, stop)."""
    t = frame.timestamp
    conf = max(0.0, min(1.0, confidence))
    return [GestureEvent(gesture=specs[ids[k]].name, phase=phase, t=t,
                         arrival_ns=frame.arrival_ns, modality="hand", side=side,
                         confidence=conf, is_stop=specs[ids[k]].stop,
                         progress=group.fraction(k) if phase == PROGRESS else None)
            for k, phase in group.step(raws, t)]
