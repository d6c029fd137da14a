"""The controller side of the drive bus: a CANopen master for CiA 402 drives.

:class:`DriveBus` commands a set of drives (numbered nodes, positions in rad or m) over
any python-can bus and learns their state only from what they send: TPDO1 (statusword
and actual position), heartbeats and EMCY. It knows nothing about robots.

Threads. The servo thread calls :meth:`DriveBus.write_setpoints` and :meth:`DriveBus.sync`
every tick; any thread may call :meth:`DriveBus.disable_all` (STOP) and a worker thread
:meth:`DriveBus.enable`. All transmissions share one lock, so the frames of a tick are
never interleaved with a STOP, and the master remembers the commanded controlword per
node: after ``disable_all`` every later setpoint frame carries "disable voltage" until
``enable`` succeeds, so a racing tick cannot re-enable a drive (and a CiA 402 drive in
SWITCH_ON_DISABLED ignores "enable operation" anyway). Frames are received by a
python-can Notifier thread that decodes them into caches under a second lock and then
calls the user callbacks; a small heartbeat-consumer thread reports nodes whose
heartbeat is overdue.

Bring-up. :meth:`DriveBus.start` (and recovery, through :meth:`DriveBus.configure_nodes`)
first configures the nodes over SDO with canopen (:mod:`decoder.can.bringup`): one
short-lived thread per node sends its SDO requests under the same transmit lock, and the
Notifier listener hands the SDO responses (0x580 + n) to them; the caller blocks until
all are done. Only SYNC, PDOs, NMT and the broadcast disable are hand-written.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Self

import can
import numpy as np

from decoder.can import frames
from decoder.can.bringup import BringUp, BringUpError, BringUpSettings, Identity
from decoder.can.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DISABLED_STATES,
    Cia402State,
    state_from_statusword,
)
from decoder.can.frames import DBC_PATH, PDO1_STRUCT, NmtCommand, NmtState
from decoder.can.link import open_bus, send_frames
from decoder.errors import DecoderError

log = logging.getLogger(__name__)

__all__ = ["DBC_PATH", "DriveBus", "DriveError"]

EmcyCallback = Callable[[int, int, int, bytes], None]
"""``on_emcy(node, code, register, data)``: data is the 5 manufacturer bytes."""
StateChangeCallback = Callable[[int, Cia402State, Cia402State], None]
"""``on_state_change(node, old, new)``."""
NodeLostCallback = Callable[[int], None]
"""``on_node_lost(node)``: its heartbeat is overdue."""

_SEND_ERRORS = (can.CanError, OSError)
"""What a send can raise: python-can's errors, or a plain OSError from a connection-based
transport (python-can-remote's websocket to a drive process that died)."""
_I32_MAX_SI = frames.I32_MAX * frames.POSITION_UNIT
_I32_MIN_SI = frames.I32_MIN * frames.POSITION_UNIT


class DriveError(DecoderError, RuntimeError):
    """The drives did not do what was asked; the message names the nodes and states."""


class _LinkWatch(can.Listener):
    """Ends a Notifier's receive thread quietly when its bus fails.

    python-can's Notifier calls ``on_error`` when ``bus.recv`` raises (python-can-remote:
    the drive process at the other end of the websocket died); without a handler the
    thread dies printing a traceback, and a handler that only returns would spin on the
    dead bus. This one stops the loop (Notifier's ``_stopped`` flag: ``Notifier.stop``
    would also stop the bus logger) and leaves ``Notifier.exception`` set, which the
    heartbeat monitor sees and reopens the bus. Runs in the Notifier thread.
    """

    def __init__(self, notifier: can.Notifier) -> None:
        self.notifier = notifier

    def on_message_received(self, msg: can.Message) -> None:
        pass

    def on_error(self, exc: Exception) -> None:
        if not hasattr(self.notifier, "_stopped"):
            raise NotImplementedError  # unknown python-can: let the thread end as it would
        self.notifier._stopped = True


class DriveBus:
    """CANopen master for CiA 402 drives in cyclic synchronous position mode.

    Arguments:

    - ``node_ids``: the drives, 1..127, unique; every array is in this order.
    - ``interface``, ``channel``, ``**bus_kwargs``: passed to ``can.Bus`` (``virtual`` /
      ``gb0`` by default; e.g. ``socketcan`` / ``can0``).
    - ``log_path``: if given, every frame on the bus, sent or received, is recorded with
      ``can.Logger`` (format by suffix: ``.log`` candump, ``.asc``, ``.blf``, ...). The bus
      is then opened with ``receive_own_messages=True`` so the log has both directions.
    - ``heartbeat_period``: the drives' heartbeat producer period, s; a node silent for
      more than ``heartbeat_timeout`` (default ``3 * heartbeat_period``) is reported lost.
    - ``clock``: monotonic seconds, for arrival stamps and heartbeat ages.
    - ``rpdo_refresh``: :meth:`write_setpoints` sends a node's RPDO1 only when its
      controlword or target changed, or after this many ticks without one (50: 0.1 s at
      500 Hz), so that a robot holding still does not fill the bus with repeats while a
      lost frame still heals. RPDO1 is event-driven (transmission type 0xFF, no event
      timer, in the EDS): a CiA 402 drive in CSP holds the last target it latched.
    - ``on_emcy``, ``on_state_change``, ``on_node_lost``: callbacks, also settable as
      attributes. They run in the bus threads: keep them short and never block.

    "Disabled" means the drive reports NOT_READY_TO_SWITCH_ON, SWITCH_ON_DISABLED or
    FAULT (:data:`decoder.can.cia402.DISABLED_STATES`): voltage off, brake holding.
    """

    bringup: BringUpSettings | None = BringUpSettings()
    """How :meth:`start` brings the nodes up over SDO (:meth:`configure_nodes`): by default
    against the shipped EDS of the simulated drive. Set it (an instance attribute) before
    :meth:`start`; None: no SDO at all, for drives configured by other means."""
    _bringup: BringUp | None = None  # created by configure_nodes()

    def __init__(
        self,
        node_ids: Sequence[int],
        interface: str = "virtual",
        channel: str = "gb0",
        log_path: str | Path | None = None,
        *,
        heartbeat_period: float = 0.1,
        heartbeat_timeout: float | None = None,
        rpdo_refresh: int = 50,
        clock: Callable[[], float] = time.monotonic,
        on_emcy: EmcyCallback | None = None,
        on_state_change: StateChangeCallback | None = None,
        on_node_lost: NodeLostCallback | None = None,
        **bus_kwargs: object,
    ) -> None:
        ids = list(node_ids)
        if not ids:
            raise ValueError("DriveBus needs at least one node id")
        for k, node in enumerate(ids):
            frames.check_node_id(node, f"DriveBus node_ids[{k}]")
        duplicates = sorted({n for n in ids if ids.count(n) > 1})
        if duplicates:
            raise ValueError(f"DriveBus: duplicate node ids {duplicates}")
        if not heartbeat_period > 0:
            raise ValueError(f"heartbeat_period must be > 0 s, got {heartbeat_period!r}")
        self.node_ids: tuple[int, ...] = tuple(ids)
        self.interface = interface
        self.channel = channel
        self.log_path = Path(log_path) if log_path is not None else None
        self.heartbeat_period = heartbeat_period
        self.heartbeat_timeout = (3.0 * heartbeat_period if heartbeat_timeout is None
                                  else heartbeat_timeout)
        """Seconds of silence after which the heartbeat consumer reports a node lost."""
        self.on_emcy = on_emcy
        self.on_state_change = on_state_change
        self.on_node_lost = on_node_lost
        self._clock = clock
        self._bus_kwargs = dict(bus_kwargs)
        self._index = {node: i for i, node in enumerate(ids)}
        n = len(ids)

        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._writer: can.Listener | None = None
        self._monitor: threading.Thread | None = None
        self._monitor_stop = threading.Event()

        # Transmit side, under _tx_lock.
        self._tx_lock = threading.Lock()
        self._controlwords = [CW_DISABLE_VOLTAGE] * n
        self._targets = [0] * n  # counts
        self._rpdo_ids = [frames.COB_RPDO1 + node for node in ids]
        self._rpdo_refresh = rpdo_refresh
        self._last_rpdo: list[tuple[int, int] | None] = [None] * n  # (controlword, counts)
        self._rpdo_age = [0] * n  # ticks since that was sent
        self._power_epoch = 0  # bumped by disable_all(); aborts a running enable()
        self._sync_seq = 0
        self._sync_message = frames.encode_sync()

        # Receive side, under _rx (a Condition on its own lock).
        self._rx = threading.Condition(threading.Lock())
        self._statuswords: list[int | None] = [None] * n
        self._states: list[Cia402State | None] = [None] * n
        self._positions = [math.nan] * n  # rad or m
        self._tpdo_seq = [-1] * n  # value of _sync_seq when the last TPDO arrived
        self._tpdo_count = [0] * n  # TPDO1s heard per node (unanswered_syncs)
        self._answer_base: tuple[int, list[int]] = (0, [0] * n)
        self.feedback_seq = 0
        """TPDO1s received (any node): what the drives report changes only when it does.
        A plain counter, read without the lock (STATE's cache key)."""
        self._heartbeat_at: list[float | None] = [None] * n
        self._nmt: list[NmtState | None] = [None] * n
        self._faults: dict[int, int] = {}
        self._lost: set[int] = set()
        self._rejoin_pending: set[int] = set()  # lost, rebooted or reconnected: enable() restarts
        self._started_at = 0.0
        self._bad_frames = 0

    # lifecycle -------------------------------------------------------------------------

    def start(self, timeout: float = 2.0) -> Self:
        """Open the bus, bring every node up over SDO (:meth:`configure_nodes`, unless
        :attr:`bringup` is None), NMT-start every node and wait until each has sent a TPDO1.

        Afterwards positions and states are known, and every drive has been sent
        "disable voltage" (the master starts with the drives off; call :meth:`enable`).
        Raises DriveError naming the nodes that did not answer within ``timeout`` s (the
        bring-up waits :attr:`bringup`'s SDO timeout per transfer and names the nodes that
        are missing or not the EDS's drive).
        """
        if self._bus is not None:
            raise DriveError("DriveBus already started")
        kwargs = dict(self._bus_kwargs)
        if self.log_path is not None:
            kwargs.setdefault("receive_own_messages", True)
        try:
            self._bus = open_bus(self.interface, self.channel, **kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise DriveError(f"cannot open CAN bus {self._where()}: {exc}") from exc
        listeners: list[can.Listener | Callable[[can.Message], None]] = [self._on_message]
        try:
            if self.log_path is not None:
                self._writer = can.Logger(self.log_path)
                listeners.append(self._writer)
            self._notifier = can.Notifier(self._bus, listeners, timeout=0.1)
            self._started_at = self._clock()
            if self.bringup is not None:
                self.configure_nodes(self.node_ids)
            self._await_first_tpdos(timeout)
            with self._rx:
                positions = list(self._positions)
            with self._tx_lock:
                self._targets = [frames.to_counts(x) for x in positions]
            self.disable_all()
        except BaseException:
            self._shutdown()
            raise
        self._monitor_stop.clear()
        self._monitor = threading.Thread(
            target=self._monitor_heartbeats,
            name=f"drive-bus-heartbeat-{self.channel}",
            daemon=True,
        )
        self._monitor.start()
        return self

    def close(self) -> None:
        """Disable every drive, put the nodes in PRE-OPERATIONAL (PDOs off, heartbeats
        and EMCY on, as a restarted master expects them), stop the threads, close the bus
        and the log. Idempotent."""
        if self._bus is None:
            return
        try:
            self.disable_all()
            self.wait_all_disabled(0.25)
            with self._tx_lock:
                for node in self.node_ids:
                    self._send(frames.encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, node))
        except DriveError as exc:
            log.warning("DriveBus.close on %s: %s", self._where(), exc)
        finally:
            self._shutdown()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # SDO bring-up ----------------------------------------------------------------------

    def configure_nodes(self, node_ids: Iterable[int]) -> dict[int, Identity]:
        """Bring these nodes up over SDO (:mod:`decoder.can.bringup`), all in parallel.

        Sends them NMT "enter PRE-OPERATIONAL" (a powered drive disables), then per node:
        device type and identity checked against :attr:`bringup`'s EDS, mode of operation
        8 set and read back, the RPDO1 / TPDO1 mappings written per CiA 301, and the
        producer heartbeat time 0x1017 = ``heartbeat_period``. The nodes stay
        PRE-OPERATIONAL: NMT-start them afterwards (:meth:`start` does).

        Blocks until every node is done (expedited SDO: a few ms per node) and returns
        each node's identity; raises DriveError naming every node that failed and why (a
        missing node: "no SDO answer"). A no-op returning {} when :attr:`bringup` is None.
        Called by :meth:`start` and by recovery for rebooted nodes, from any thread but
        the bus receiver's (which carries the SDO responses).
        """
        settings = self.bringup
        if settings is None:
            return {}
        ids = list(node_ids)
        unknown = [n for n in ids if n not in self._index]
        if unknown:
            raise ValueError(f"configure_nodes: nodes {unknown} are not on this DriveBus "
                             f"({list(self.node_ids)})")
        heartbeat_ms = round(self.heartbeat_period * 1000)
        with self._tx_lock:
            self._require_started()
            bringup = self._bringup
            if (bringup is None or bringup.settings != settings
                    or bringup.heartbeat_ms != heartbeat_ms):
                try:
                    bringup = BringUp(self._send_sdo, settings, heartbeat_ms=heartbeat_ms,
                                      where=self._where())
                except ValueError as exc:
                    raise DriveError(f"drive bring-up on {self._where()}: {exc}") from exc
                self._bringup = bringup
            for node in ids:
                self._send(frames.encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, node))
        try:
            return bringup.configure(ids)
        except BringUpError as exc:
            raise DriveError(str(exc)) from exc

    @property
    def bringup_seconds(self) -> float:
        """Wall time of the last :meth:`configure_nodes`, s (0 before any)."""
        return self._bringup.last_seconds if self._bringup is not None else 0.0

    def _send_sdo(self, message: can.Message) -> None:
        """Send an SDO request of the bring-up threads, under the transmit lock."""
        with self._tx_lock:
            self._send(message)

    # power -----------------------------------------------------------------------------

    def enable(self, timeout: float = 1.0) -> None:
        """Bring every drive to OPERATION_ENABLED, waiting on the statuswords they report.

        Faulted nodes get a fault reset first (0x00 then 0x80, a rising edge of bit 7);
        then every node not yet enabled gets shutdown (0x06) → READY_TO_SWITCH_ON,
        switch on (0x07) → SWITCHED_ON, enable operation (0x0F) → OPERATION_ENABLED,
        each step awaited. The drives hold their actual position on enable: the servo
        loop must continue from :meth:`actual_positions`.

        Nodes that came back (rebooted: a boot-up was heard; lost and heard again; or
        every node after the bus was reopened) or whose heartbeat reports an NMT state
        other than OPERATIONAL are brought back first: configured (if the master has an
        SDO bring-up), NMT-started, and their first TPDO1 awaited, so the sequence runs on
        what they report now (a restarted drive process comes back PRE-OPERATIONAL).
        Their SDO bring-up is bounded by its own per-transfer timeout, not ``timeout``.

        Blocks up to ``timeout`` s in all. Raises DriveError naming each node that did
        not get there and the state it reports, after disabling every drive again (no
        partial enable is left standing); naming the nodes whose heartbeat is lost; or
        if :meth:`disable_all` is called meanwhile (which wins).
        """
        deadline = time.monotonic() + timeout
        with self._tx_lock:
            self._require_started()
            epoch = self._power_epoch
        try:
            self._enable(epoch, deadline)
        except DriveError as exc:
            if epoch == self._power_epoch:  # a partial enable is not left standing
                try:
                    self.disable_all()
                except DriveError as also:
                    if self._link_error() is not None:
                        raise exc from None  # its message already says the bus is down
                    raise DriveError(f"{exc}; and {also}") from exc
            raise

    def _enable(self, epoch: int, deadline: float) -> None:
        deadline = self._rejoin(epoch, deadline)
        states = self._known_states()
        faulted = [i for i, s in enumerate(states) if s is Cia402State.FAULT]
        if faulted:
            self._command(faulted, CW_DISABLE_VOLTAGE, epoch)
            self._command(faulted, CW_FAULT_RESET, epoch)
            self._await(faulted, Cia402State.SWITCH_ON_DISABLED, "fault reset", epoch, deadline)
        # A node we last commanded off is pending whatever its cached state says: right
        # after disable_all() the cache may still hold OPERATION_ENABLED from before the
        # drive answered. Shutdown (0x06) is valid from both states (CiA 402 transitions 2
        # and 8), so the full sequence brings it up either way.
        with self._tx_lock:
            commanded = list(self._controlwords)
        pending = [
            i for i, s in enumerate(self._known_states())
            if s is not Cia402State.OPERATION_ENABLED or commanded[i] != CW_ENABLE_OPERATION
        ]
        for controlword, goal, step in (
            (CW_SHUTDOWN, Cia402State.READY_TO_SWITCH_ON, "shutdown"),
            (CW_SWITCH_ON, Cia402State.SWITCHED_ON, "switch on"),
            (CW_ENABLE_OPERATION, Cia402State.OPERATION_ENABLED, "enable operation"),
        ):
            if not pending:
                break
            self._command(pending, controlword, epoch)
            self._await(pending, goal, step, epoch, deadline)
        with self._tx_lock:  # every node, even those enabled before, now runs on 0x0F
            if epoch == self._power_epoch:
                self._controlwords = [CW_ENABLE_OPERATION] * len(self.node_ids)
        self.count_answers_from_now()

    def disable_all(self) -> None:
        """STOP (category 0): send "disable voltage" (controlword 0x0000) to every node
        now, from the calling thread, and make it the commanded controlword of every
        later setpoint frame. Returns without waiting; idempotent; thread-safe.

        Raises DriveError if the bus is not open or a frame could not be sent (after
        trying every node).
        """
        failed: list[str] = []
        with self._tx_lock:
            self._require_started()
            self._power_epoch += 1
            controlwords = self._controlwords
            targets = self._targets
            ids = self._rpdo_ids
            bus = self._bus
            assert bus is not None
            frame = frames.message
            batch = []
            for i in range(len(ids)):
                controlwords[i] = CW_DISABLE_VOLTAGE
                batch.append(frame(ids[i], PDO1_STRUCT.pack(CW_DISABLE_VOLTAGE, targets[i])))
                self._last_rpdo[i] = (CW_DISABLE_VOLTAGE, targets[i])
                self._rpdo_age[i] = 0
            try:  # one write where the transport can (gblink): every drive at once
                send_frames(bus, batch)
            except _SEND_ERRORS:  # then each node on its own, to name the ones that fail
                for i, msg in enumerate(batch):
                    try:
                        bus.send(msg)
                    except _SEND_ERRORS as exc:
                        failed.append(f"node {self.node_ids[i]}: {exc}")
        with self._rx:
            self._rx.notify_all()  # wake a waiting enable() so it sees the new epoch
        if failed:
            raise DriveError("disable voltage not sent to " + "; ".join(failed))

    def wait_all_disabled(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until every node reports a disabled state."""
        with self._rx:
            return self._rx.wait_for(self._all_disabled_locked, timeout)

    # servo tick ------------------------------------------------------------------------

    def write_setpoints(self, positions: np.ndarray | Sequence[float]) -> None:
        """Send each node the RPDO1 with its commanded controlword and target position, when
        either changed or ``rpdo_refresh`` ticks passed without one.

        ``positions``: rad or m, one per node in ``node_ids`` order. The drives latch the
        targets and take them at the next :meth:`sync`. Raises ValueError for a wrong
        shape or a value that is not finite or beyond +-2147 rad (naming the node), and
        DriveError if the bus is not open or refuses a frame.
        """
        p = np.asarray(positions, dtype=np.float64)
        n = len(self.node_ids)
        if p.shape != (n,):
            raise ValueError(
                f"write_setpoints: expected {n} positions for nodes {list(self.node_ids)}, "
                f"got shape {p.shape}"
            )
        bad = ~np.isfinite(p) | (p > _I32_MAX_SI) | (p < _I32_MIN_SI)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"write_setpoints: position for node {self.node_ids[i]} (index {i}) is "
                f"{float(p[i])!r}; it must be finite and within +-2147.48 rad or m"
            )
        counts = np.rint(p * frames.COUNTS_PER_UNIT).astype(np.int64).tolist()
        pack = PDO1_STRUCT.pack
        frame = frames.message
        with self._tx_lock:
            bus = self._require_started()
            self._targets = counts
            controlwords = self._controlwords
            ids = self._rpdo_ids
            last, age, refresh = self._last_rpdo, self._rpdo_age, self._rpdo_refresh
            batch = []
            for i in range(n):
                word = (controlwords[i], counts[i])
                if word == last[i] and age[i] < refresh:
                    age[i] += 1
                    continue
                batch.append(frame(ids[i], pack(*word)))
                last[i] = word
                age[i] = 0
            if not batch:
                return
            try:  # one write where the transport can (gblink)
                send_frames(bus, batch)
            except _SEND_ERRORS as exc:
                for i in range(n):  # unknown which went out: every node gets one next tick
                    last[i] = None
                nodes = [m.arbitration_id - frames.COB_RPDO1 for m in batch]
                raise DriveError(f"RPDO1 to nodes {nodes} not sent: {exc}") from exc

    def sync(self) -> None:
        """Send SYNC: the drives take their latched targets, step, and answer with TPDO1."""
        with self._tx_lock:
            bus = self._require_started()
            self._sync_seq += 1
            try:
                bus.send(self._sync_message)
            except _SEND_ERRORS as exc:
                raise DriveError(f"SYNC not sent on {self._where()}: {exc}") from exc

    def count_answers_from_now(self) -> None:
        """Start :meth:`unanswered_syncs` from zero (done by every successful enable)."""
        with self._rx:
            self._answer_base = (self._sync_seq, list(self._tpdo_count))

    def unanswered_syncs(self) -> int:
        """SYNCs sent (since :meth:`count_answers_from_now`) that the most behind node has
        not answered with a TPDO1 yet: 0-1 on a bus that keeps up; a growing number when
        the drives (or the link to them) fall behind, so that setpoints reach them late.

        Counts answers, not arrival times: a TPDO1 late by 50 ticks arrives as steadily as
        one on time. A drive's extra TPDO1s (sent on a statusword change) count as
        answers, so the figure can only err low by those few. Any thread; no waiting.
        """
        with self._rx:
            base_sync, base_counts = self._answer_base
            syncs = self._sync_seq - base_sync
            return max(0, max(syncs - (c - b) for c, b in
                              zip(self._tpdo_count, base_counts, strict=True)))

    def sync_backlog(self) -> int:
        """SYNCs sent (since :meth:`count_answers_from_now`) that even the most advanced
        node has not answered yet: 0-1 while the bus and the drives keep up. Unlike
        :meth:`unanswered_syncs` (the most behind node), one dead node does not raise it;
        it grows when the link or the drives as a whole fall behind, i.e. when frames
        queue between the master and the drives. Any thread; no waiting."""
        with self._rx:
            base_sync, base_counts = self._answer_base
            syncs = self._sync_seq - base_sync
            return max(0, syncs - max(c - b for c, b in
                                      zip(self._tpdo_count, base_counts, strict=True)))

    def wait_feedback(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until every node has sent a TPDO1 since the last SYNC."""
        with self._rx:
            return self._rx.wait_for(lambda: min(self._tpdo_seq) >= self._sync_seq, timeout)

    # what the drives report ------------------------------------------------------------

    def actual_positions(self) -> np.ndarray:
        """Last reported position per node, rad or m (NaN before the first TPDO1)."""
        with self._rx:
            return np.array(self._positions, dtype=np.float64)

    def report(self) -> tuple[np.ndarray, list[Cia402State | None], dict[int, int]]:
        """What the drives last reported, read at once (one lock, for STATE): positions
        (rad or m, NaN before a TPDO1), power states (None before a TPDO1) and active EMCY
        codes by node."""
        with self._rx:
            return (np.array(self._positions, dtype=np.float64), list(self._states),
                    dict(self._faults))

    def states(self) -> list[Cia402State]:
        """Last reported power state per node (NOT_READY_TO_SWITCH_ON before any)."""
        return [
            Cia402State.NOT_READY_TO_SWITCH_ON if s is None else s for s in self._known_states()
        ]

    def statuswords(self) -> list[int | None]:
        """Last reported raw statusword per node (None before the first TPDO1)."""
        with self._rx:
            return list(self._statuswords)

    def all_enabled(self) -> bool:
        """Every node reports OPERATION_ENABLED."""
        return all(s is Cia402State.OPERATION_ENABLED for s in self._known_states())

    def all_disabled(self) -> bool:
        """Every node reports a disabled state (voltage off, brake holding)."""
        with self._rx:
            return self._all_disabled_locked()

    def faults(self) -> dict[int, int]:
        """Active EMCY error code per node (cleared by an EMCY 0x0000 "error reset")."""
        with self._rx:
            return dict(self._faults)

    def nmt_states(self) -> dict[int, NmtState | None]:
        """NMT state per node from its last heartbeat (None if none heard)."""
        with self._rx:
            return dict(zip(self.node_ids, self._nmt, strict=True))

    def heartbeat_ages(self) -> dict[int, float]:
        """Seconds since each node's last heartbeat (since start() if none yet)."""
        now = self._clock()
        with self._rx:
            return {
                node: now - (self._started_at if at is None else at)
                for node, at in zip(self.node_ids, self._heartbeat_at, strict=True)
            }

    def lost_nodes(self) -> list[int]:
        """Nodes silent for more than ``heartbeat_timeout`` (heartbeat consumer)."""
        limit = self.heartbeat_timeout
        return [node for node, age in self.heartbeat_ages().items() if age > limit]

    @property
    def bad_frames(self) -> int:
        """Frames from our nodes that could not be decoded (logged, then ignored)."""
        return self._bad_frames

    # internals -------------------------------------------------------------------------

    def _where(self) -> str:
        return f"{self.interface}:{self.channel}"

    def _require_started(self) -> can.BusABC:
        if self._bus is None:
            raise DriveError(f"DriveBus on {self._where()} is not started")
        return self._bus

    def _send(self, message: can.Message) -> None:
        """Send under the caller's _tx_lock."""
        bus = self._require_started()
        try:
            bus.send(message)
        except _SEND_ERRORS as exc:
            raise DriveError(f"frame 0x{message.arbitration_id:03X} not sent: {exc}") from exc

    def _command(self, indices: list[int], controlword: int, epoch: int) -> None:
        """Make ``controlword`` the commanded word of these nodes and send it now."""
        with self._tx_lock:
            if epoch != self._power_epoch:
                raise DriveError("enable aborted: disable_all() was called")
            for i in indices:
                self._controlwords[i] = controlword
                self._send(
                    frames.message(
                        self._rpdo_ids[i], PDO1_STRUCT.pack(controlword, self._targets[i])
                    )
                )
                self._last_rpdo[i] = (controlword, self._targets[i])
                self._rpdo_age[i] = 0

    def _await(
        self, indices: list[int], goal: Cia402State, step: str, epoch: int, deadline: float
    ) -> None:
        # A drive that faults on a power step ends the wait early; but while a fault is
        # being reset, FAULT is the state it starts from (the cache may not have heard
        # the reset yet), so only the goal ends that wait.
        stops_on_fault = goal is not Cia402State.SWITCH_ON_DISABLED

        def settled() -> bool:
            if epoch != self._power_epoch:
                return True
            return all(
                self._states[i] is goal
                or (stops_on_fault and self._states[i] is Cia402State.FAULT)
                for i in indices
            )

        with self._rx:
            self._rx.wait_for(settled, max(0.0, deadline - time.monotonic()))
            states = [self._states[i] for i in indices]
            faults = dict(self._faults)
        if epoch != self._power_epoch:
            raise DriveError("enable aborted: disable_all() was called")
        wrong = [
            (self.node_ids[i], s) for i, s in zip(indices, states, strict=True) if s is not goal
        ]
        if wrong:
            details = ", ".join(
                f"node {node} reports {s.name if s else 'nothing'}"
                + (f" (EMCY 0x{faults[node]:04X})" if node in faults else "")
                for node, s in wrong
            )
            raise DriveError(f"enable: {step} did not reach {goal.name}: {details}")

    def _known_states(self) -> list[Cia402State | None]:
        with self._rx:
            return list(self._states)

    def _all_disabled_locked(self) -> bool:
        return all(s in DISABLED_STATES for s in self._states)

    def _await_first_tpdos(self, timeout: float) -> None:
        """NMT start every node (repeated with a SYNC every 0.1 s) until each answers."""
        deadline = time.monotonic() + timeout
        while True:
            with self._tx_lock:
                for node in self.node_ids:
                    self._send(frames.encode_nmt(NmtCommand.START, node))
                self._send(self._sync_message)
            with self._rx:
                done = self._rx.wait_for(
                    lambda: all(s is not None for s in self._statuswords),
                    min(0.1, max(0.0, deadline - time.monotonic())),
                )
                if done:
                    self._rejoin_pending.clear()  # all just started: nothing to bring back
                    return
                silent = [
                    n for n, s in zip(self.node_ids, self._statuswords, strict=True) if s is None
                ]
                heard = [n for n in silent if self._nmt[self._index[n]] is not None]
            if time.monotonic() >= deadline:
                hint = f" (heartbeats heard from {heard}: not operational?)" if heard else ""
                raise DriveError(
                    f"no TPDO1 from nodes {silent} on {self._where()} within {timeout} s{hint}"
                )

    def _shutdown(self) -> None:
        self._monitor_stop.set()
        if self._monitor is not None and self._monitor is not threading.current_thread():
            self._monitor.join(timeout=2.0)
        self._monitor = None
        if self._notifier is not None:
            self._notifier.stop(timeout=2.0)
            self._notifier = None
        if self._writer is not None:
            self._writer.stop()
            self._writer = None
        with self._tx_lock:
            bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # a dead link (python-can-remote) cannot close cleanly
                log.warning("CAN bus %s closed with an error: %s", self._where(), exc)

    def _monitor_heartbeats(self) -> None:
        """Heartbeat consumer: report each node once when it falls silent (a node heard
        again leaves the lost set; :meth:`enable` restarts it). Also the link watch: if the
        bus's receive thread failed, reopen the bus (every half heartbeat period)."""
        self._watch_link()
        while not self._monitor_stop.wait(self.heartbeat_period / 2):
            notifier = self._notifier
            if notifier is not None and self._link_error() is not None:
                self._reopen_bus(notifier)
            lost = set(self.lost_nodes())
            with self._rx:
                newly = sorted(lost - self._lost)
                back = sorted(self._lost - lost)
                self._lost = lost
                self._rejoin_pending.update(newly)
            for node in back:
                log.info("drive node %d: heartbeat back on %s", node, self._where())
            for node in newly:
                log.warning("drive node %d: heartbeat lost on %s", node, self._where())
                callback = self.on_node_lost
                if callback is not None:
                    self._call(callback, node)

    @staticmethod
    def _call(callback: Callable[..., None], *args: object) -> None:
        try:
            callback(*args)
        except Exception:
            log.exception("drive bus callback %r failed", callback)

    def _on_message(self, message: can.Message) -> None:
        """Notifier listener: decode our nodes' TPDO1, heartbeat and EMCY frames."""
        if message.is_extended_id or message.is_error_frame or message.is_remote_frame:
            return
        cob = message.arbitration_id
        i = self._index.get(cob & frames.NODE_MASK)
        if i is None:
            return
        function = cob & frames.FUNCTION_MASK
        if function == frames.COB_TPDO1:
            self._on_tpdo(i, message.data)
        elif function == frames.COB_HEARTBEAT:
            self._on_heartbeat(i, message.data)
        elif function == frames.COB_EMCY:
            self._on_emcy(i, message.data)
        elif function == frames.COB_SDO_TX:
            bringup = self._bringup
            if bringup is not None:  # an SDO response to the bring-up's client
                bringup.on_response(cob, message.data, message.timestamp)

    def _bad(self, i: int, what: str) -> None:
        self._bad_frames += 1
        if self._bad_frames <= 10:
            log.warning("drive node %d: %s (ignored)", self.node_ids[i], what)

    def _on_tpdo(self, i: int, data: bytearray) -> None:
        if len(data) != frames.PDO1_DLC:
            self._bad(i, f"TPDO1 with {len(data)} bytes, expected 6")
            return
        statusword, counts = PDO1_STRUCT.unpack(data)
        state = state_from_statusword(statusword)
        if state is None:
            self._bad(i, f"statusword 0x{statusword:04X} encodes no CiA 402 state")
            return
        with self._rx:
            old = self._states[i]
            self._statuswords[i] = statusword
            self._states[i] = state
            self._positions[i] = counts * frames.POSITION_UNIT
            self._tpdo_seq[i] = self._sync_seq
            self._tpdo_count[i] += 1
            self.feedback_seq += 1
            self._rx.notify_all()
        callback = self.on_state_change
        if old is not None and state is not old and callback is not None:
            self._call(callback, self.node_ids[i], old, state)

    def _on_heartbeat(self, i: int, data: bytearray) -> None:
        if len(data) != 1:
            self._bad(i, f"heartbeat with {len(data)} bytes, expected 1")
            return
        try:
            state = NmtState(data[0] & 0x7F)
        except ValueError:
            self._bad(i, f"heartbeat with unknown NMT state 0x{data[0]:02X}")
            return
        with self._rx:
            self._heartbeat_at[i] = self._clock()
            previous, self._nmt[i] = self._nmt[i], state
            # Booted, or twice in a row not OPERATIONAL (one stale heartbeat may still be
            # in flight after an NMT start): enable() must start it again.
            if state is NmtState.BOOT_UP or (
                state is previous and state is not NmtState.OPERATIONAL
            ):
                self._rejoin_pending.add(self.node_ids[i])
        if state is NmtState.BOOT_UP:
            if previous is not None:
                log.warning("drive node %d booted (reset) on %s", self.node_ids[i],
                            self._where())

    # recovery (monitor thread / enable) --------------------------------------------------

    def _watch_link(self) -> None:
        notifier = self._notifier
        if notifier is not None:
            notifier.add_listener(_LinkWatch(notifier))

    def _reopen_bus(self, failed: can.Notifier) -> None:
        """The receive thread of ``failed`` ended on a bus error: open the bus again as
        :meth:`start` did and swap it in; the old one is closed. Until it succeeds, sends
        raise DriveError and the heartbeat consumer reports the silent nodes. Every node
        is marked for :meth:`enable` to restart (what happened meanwhile is unknown).
        Monitor thread; a failed attempt is retried on the next round."""
        if not getattr(failed, "_gb_reported", False):
            failed._gb_reported = True  # type: ignore[attr-defined]
            log.warning("CAN bus %s failed (%s: %s); reopening it", self._where(),
                        type(failed.exception).__name__, failed.exception)
            with contextlib.suppress(Exception):
                with self._tx_lock:
                    bus = self._bus
                if bus is not None:
                    bus.shutdown()
        kwargs = dict(self._bus_kwargs)
        if self.log_path is not None:
            kwargs.setdefault("receive_own_messages", True)
        try:
            bus = open_bus(self.interface, self.channel, **kwargs)
        except Exception as exc:  # any failure to connect: retry on the next round
            log.debug("CAN bus %s not reopened yet: %s", self._where(), exc)
            return
        if self._monitor_stop.is_set() or self._notifier is not failed:
            bus.shutdown()  # closing meanwhile
            return
        listeners = [x for x in failed.listeners if not isinstance(x, _LinkWatch)]
        with self._tx_lock:
            self._bus = bus
            self._last_rpdo = [None] * len(self.node_ids)  # the drives may have rebooted
        notifier = can.Notifier(bus, listeners, timeout=0.1)
        notifier.add_listener(_LinkWatch(notifier))
        self._notifier = notifier
        with self._rx:
            self._rejoin_pending.update(self.node_ids)
        log.warning("CAN bus %s reopened", self._where())

    def _link_error(self) -> BaseException | None:
        """Why the bus's receive thread ended, while it is not reopened (else None)."""
        notifier = self._notifier
        return notifier.exception if notifier is not None else None

    def _rejoin(self, epoch: int, deadline: float) -> float:
        """Part of :meth:`enable`: bring back the nodes that need it (see there). Returns
        the deadline for the rest of enable: moved by the time the SDO bring-up took (it
        has its own timeout per transfer), so ``timeout`` bounds the NMT and power steps."""
        down = self._link_error()
        if down is not None:
            raise DriveError(f"enable: the CAN bus {self._where()} is down "
                             f"({type(down).__name__}: {down}); reconnecting")
        lost = self.lost_nodes()
        if lost:
            raise DriveError(
                f"enable: nodes {lost} lost: no heartbeat for more than "
                f"{self.heartbeat_timeout:g} s on {self._where()} (drive gone or bus down)"
            )
        with self._rx:
            indices = [i for i, node in enumerate(self.node_ids) if node in self._rejoin_pending]
        if not indices:
            return deadline
        nodes = [self.node_ids[i] for i in indices]
        log.info("drive nodes %s on %s came back: bring-up, NMT start", nodes, self._where())
        began = time.monotonic()
        self.configure_nodes(nodes)  # a rebooted drive lost its SDO configuration
        deadline += time.monotonic() - began
        with self._rx:  # what they reported before they left is stale
            for i in indices:
                self._statuswords[i] = None
                self._states[i] = None
        while True:
            with self._tx_lock:
                if epoch != self._power_epoch:
                    raise DriveError("enable aborted: disable_all() was called")
                for node in nodes:
                    self._send(frames.encode_nmt(NmtCommand.START, node))
                self._send(self._sync_message)
            with self._rx:
                done = self._rx.wait_for(
                    lambda: epoch != self._power_epoch
                    or all(self._statuswords[i] is not None for i in indices),
                    min(0.1, max(0.0, deadline - time.monotonic())),
                )
                silent = [self.node_ids[i] for i in indices if self._statuswords[i] is None]
            if epoch != self._power_epoch:
                raise DriveError("enable aborted: disable_all() was called")
            if done:
                break
            if time.monotonic() >= deadline:
                raise DriveError(f"enable: nodes {silent} sent no TPDO1 after NMT start on "
                                 f"{self._where()}")
        with self._rx:
            self._rejoin_pending.difference_update(nodes)
        return deadline

    def _on_emcy(self, i: int, data: bytearray) -> None:
        if len(data) != frames.EMCY_DLC:
            self._bad(i, f"EMCY with {len(data)} bytes, expected 8")
            return
        code = data[0] | data[1] << 8
        register = data[2]
        extra = bytes(data[3:8])
        node = self.node_ids[i]
        with self._rx:
            if code == frames.EMCY_NO_ERROR:
                self._faults.pop(node, None)
            else:
                self._faults[node] = code
            self._rx.notify_all()
        callback = self.on_emcy
        if callback is not None:
            self._call(callback, node, code, register, extra)
