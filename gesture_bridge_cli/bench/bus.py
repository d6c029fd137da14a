"""Watching the decoder's bus from outside: a python-can listener that records when each
drive's setpoint leaves rest and stops, and the map of bus stamps onto the monotonic clock.

Bus stamps are ``time.time()`` (python-can's virtual bus stamps a frame at send; over
gblink the stamp is taken in the drive process and carried to every client);
:class:`ClockMap` maps them to ``time.monotonic_ns`` with an offset measured at start.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from . import MeasurementError

__all__ = ["Capture", "ClockMap", "SetpointProbe", "Transition"]


# --- clocks -------------------------------------------------------------------------


@dataclass(frozen=True)
class ClockMap:
    """Maps ``time.time()`` seconds (python-can bus stamps) to ``time.monotonic_ns``.

    ``offset_ns = wall_ns − monotonic_ns`` measured as the tightest of several bracketed
    readings; ``uncertainty_ns`` is half that bracket. ``monotonic = wall·1e9 − offset``.
    """

    offset_ns: int
    uncertainty_ns: int

    @classmethod
    def measure(cls, samples: int = 200, *, wall: Callable[[], int] = time.time_ns,
                mono: Callable[[], int] = time.monotonic_ns) -> ClockMap:
        """The offset from the tightest of ``samples`` readings mono, wall, mono."""
        if samples < 1:
            raise ValueError(f"ClockMap.measure: samples must be ≥ 1, got {samples}")
        best: tuple[int, int] | None = None
        for _ in range(samples):
            m0 = mono()
            w = wall()
            m1 = mono()
            span = m1 - m0
            if best is None or span < best[0]:
                best = (span, w - (m0 + m1) // 2)
        assert best is not None
        return cls(offset_ns=best[1], uncertainty_ns=best[0] // 2 + 1)

    def to_monotonic_ns(self, wall_s: float) -> int:
        """A ``time.time()`` stamp (s) on the monotonic clock (ns)."""
        return round(wall_s * 1e9) - self.offset_ns


# --- the bus listener ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Transition:
    """A drive's setpoint started (``moving``) or stopped changing, seen on the bus."""

    bus_ns: int
    """Bus stamp of the RPDO1 (monotonic ns, via :class:`ClockMap`)."""
    seen_ns: int
    """monotonic_ns when the listener callback saw it."""
    node_index: int
    """Index into the decoder's ``node_ids`` (= drive-vector index)."""
    moving: bool
    """True: this RPDO1's target differs from the previous one of the node (it left rest)."""
    tick: int
    """Number of SYNC frames seen before it: the servo tick it belongs to."""


@dataclass
class Capture:
    """What the bus showed between :meth:`SetpointProbe.begin` and :meth:`~SetpointProbe.end`.

    ``changes``: (tick, node index, bus ns) of every RPDO1 whose target changed;
    ``actuals``: (tick, positions in counts per node) of every complete TPDO1 set, taken
    at each SYNC (the drives' answers to the previous SYNC); ``incomplete_sets``: SYNCs
    at which not every drive had reported since the last set.
    """

    changes: list[tuple[int, int, int]] = field(default_factory=list)
    actuals: list[tuple[int, tuple[int, ...]]] = field(default_factory=list)
    incomplete_sets: int = 0


class SetpointProbe:
    """python-can listener on the decoder's channel: setpoint transitions and tick counts.

    Always records :class:`Transition` values (rest → moving and moving → rest of each
    node's RPDO1 target); between :meth:`begin` and :meth:`end` also a :class:`Capture`.
    Called on the notifier thread; the main thread reads the lists (append-only) and
    swaps captures under a lock. Kept lean: every frame of the bus passes through it.
    """

    def __init__(self, node_ids: Sequence[int], clock_map: ClockMap, *,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        from decoder.can import frames

        n = len(node_ids)
        self._rpdo = {frames.COB_RPDO1 + node: i for i, node in enumerate(node_ids)}
        self._tpdo = {frames.COB_TPDO1 + node: i for i, node in enumerate(node_ids)}
        self._sync_id = frames.COB_SYNC
        self._decode = frames.decode_pdo1
        self._map = clock_map
        self._clock = clock
        self.n = n
        self.targets: list[int | None] = [None] * n
        self.moving = [False] * n
        self.actual: list[int] = [0] * n
        self._fresh = [False] * n
        self._fresh_count = 0
        self.ticks = 0
        """SYNC frames seen."""
        self.rpdos = 0
        self.transitions: list[Transition] = []
        self.bad_frames = 0
        self._capture: Capture | None = None
        self._lock = threading.Lock()

    # main thread -------------------------------------------------------------------

    def begin(self) -> None:
        """Start a capture (the current one, if any, is dropped)."""
        with self._lock:
            self._capture = Capture()

    def end(self) -> Capture:
        """End the capture and return it; MeasurementError if none was begun."""
        with self._lock:
            cap, self._capture = self._capture, None
        if cap is None:
            raise MeasurementError("SetpointProbe.end without begin")
        return cap

    # notifier thread ---------------------------------------------------------------

    def __call__(self, msg: Any) -> None:
        aid = msg.arbitration_id
        i = self._rpdo.get(aid)
        if i is not None:
            try:
                _, target = self._decode(msg.data)
            except ValueError:
                self.bad_frames += 1
                return
            self.rpdos += 1
            last = self.targets[i]
            self.targets[i] = target
            changed = last is not None and target != last
            cap = self._capture
            if changed and cap is not None:
                cap.changes.append((self.ticks, i, self._map.to_monotonic_ns(msg.timestamp)))
            if changed != self.moving[i]:
                self.moving[i] = changed
                self.transitions.append(Transition(self._map.to_monotonic_ns(msg.timestamp),
                                                   self._clock(), i, changed, self.ticks))
            return
        i = self._tpdo.get(aid)
        if i is not None:
            try:
                _, position = self._decode(msg.data)
            except ValueError:
                self.bad_frames += 1
                return
            self.actual[i] = position
            if not self._fresh[i]:
                self._fresh[i] = True
                self._fresh_count += 1
            return
        if aid == self._sync_id:
            cap = self._capture
            if cap is not None:
                if self._fresh_count == self.n:
                    cap.actuals.append((self.ticks, tuple(self.actual)))
                else:
                    cap.incomplete_sets += 1
            self._fresh = [False] * self.n
            self._fresh_count = 0
            self.ticks += 1
