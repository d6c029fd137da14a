"""Simulated CiA 402 servo drives: a pure drive model and a rack that puts drives on a bus.

:class:`SimulatedDrive` is one joint's drive, pure (time enters only as ``dt``): the CiA
402 power state machine, cyclic synchronous position (mode 8) with a first-order lag and
a velocity limit, a following-error monitor and a holding brake.
:class:`SimulatedDriveRack` gives a set of drives their CANopen life on a python-can bus:
NMT, SYNC, RPDO1/TPDO1, heartbeat and EMCY, framed as in :mod:`decoder.can.frames`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import can

from decoder.can import frames
from decoder.can.cia402 import (
    CW_DISABLE_VOLTAGE,
    MODE_CSP,
    MODE_NONE,
    POWERED_STATES,
    STATE_BITS,
    SW_FOLLOWING_ERROR,
    SW_FOLLOWS_COMMAND,
    SW_REMOTE,
    SW_TARGET_REACHED,
    SW_VOLTAGE_ENABLED,
    Cia402State,
    PowerStateMachine,
)
from decoder.can.drive_od import DEFAULT_EDS, DriveNode, SendOnlyNetwork, load_eds
from decoder.can.frames import PDO1_STRUCT, Emcy, NmtCommand, NmtState
from decoder.can.link import open_bus, send_frames

log = logging.getLogger(__name__)

_VOLTAGE_OFF = frozenset(
    {Cia402State.NOT_READY_TO_SWITCH_ON, Cia402State.SWITCH_ON_DISABLED, Cia402State.FAULT}
)


@dataclass(frozen=True, slots=True)
class DriveParams:
    """Parameters of one simulated drive. Positions in rad (revolute) or m (prismatic).

    - ``node_id``: CANopen node id, 1..127.
    - ``name``: the joint it drives (for messages only).
    - ``initial_position``: where the joint is at power-on.
    - ``velocity_limit``: |dx/dt| bound, rad/s or m/s (> 0).
    - ``tau``: time constant of the first-order lag, s (>= 0; 0 = no lag).
    - ``following_error_window``: |target - actual| above this faults the drive
      (CiA 402 object 0x6065), rad or m (> 0).
    - ``position_window``: |target - actual| at or below this sets "target reached"
      (object 0x6067), rad or m (> 0).
    """

    node_id: int
    name: str = ""
    initial_position: float = 0.0
    velocity_limit: float = 2.0
    tau: float = 0.01
    following_error_window: float = 0.1
    position_window: float = 1e-3

    def __post_init__(self) -> None:
        where = f"drive {self.name or self.node_id!r}"
        frames.check_node_id(self.node_id, f"{where}: node_id")
        for field, value, lower, strict in (
            ("velocity_limit", self.velocity_limit, 0.0, True),
            ("tau", self.tau, 0.0, False),
            ("following_error_window", self.following_error_window, 0.0, True),
            ("position_window", self.position_window, 0.0, True),
        ):
            ok = math.isfinite(value) and (value > lower if strict else value >= lower)
            if not ok:
                bound = "> 0" if strict else ">= 0"
                raise ValueError(f"{where}: {field} must be finite and {bound}, got {value!r}")
        if not math.isfinite(self.initial_position):
            raise ValueError(f"{where}: initial_position must be finite")
        frames.to_counts(self.initial_position)  # must be representable on the bus


class SimulatedDrive:
    """One drive in cyclic synchronous position mode. Pure: no bus, no clock.

    Motion over a step of ``dt`` seconds toward the demand ``r`` in effect (the exact
    discretisation of the first-order lag ``tau * dx/dt = r - x``, then the velocity
    limit ``|dx/dt| <= v_max``)::

        x_lag  = r + (x - r) * exp(-dt / tau)          (x_lag = r when tau = 0)
        x     += clamp(x_lag - x, -v_max * dt, +v_max * dt)

    Only in OPERATION_ENABLED does the drive move; in every other state the brake holds
    the position and the demand is set to it. After the step, ``|r - x|`` above the
    following-error window faults the drive (transitions 13, 14: the fault reaction is
    an immediate brake) and :meth:`step` returns the EMCY 0x8611 to send.

    Targets from RPDOs are latched (:meth:`receive_target`) and taken as the demand at
    the end of the next :meth:`step`, i.e. at SYNC, so the demand received before SYNC n
    acts over the interval that SYNC n opens. Entering OPERATION_ENABLED makes the
    current position the demand and discards any latched target, including the one in
    the enabling RPDO itself, so enabling never moves the joint.

    Mode of operation (object 0x6060, :attr:`mode`): the pure model starts in mode 8; the
    rack sets the EDS power-on value (0, no mode) until the master writes 8 over SDO. A
    command that would reach OPERATION_ENABLED in any other mode faults the drive instead
    (EMCY 0x6320 parameter error), as does leaving mode 8 while powered
    (:meth:`set_mode`): it never runs a mode it was not told to.
    """

    def __init__(self, params: DriveParams) -> None:
        self.params = params
        self.machine = PowerStateMachine()
        self.machine.init_complete()
        self.position = float(params.initial_position)
        """Actual position, rad or m."""
        self.demand = self.position
        """Position demand in effect, rad or m."""
        self.latched_target: float | None = None
        """Last RPDO target not yet taken at a SYNC, rad or m."""
        self.following_error = False
        self.error_code = frames.EMCY_NO_ERROR
        self.mode = MODE_CSP
        """Modes of operation (0x6060 = display 0x6061): MODE_CSP or MODE_NONE."""

    @property
    def node_id(self) -> int:
        return self.params.node_id

    @property
    def state(self) -> Cia402State:
        return self.machine.state

    def statusword(self) -> int:
        """The statusword (object 0x6041) for the current state and position.

        Bits 0..6 per the state, 4 voltage enabled (READY_TO_SWITCH_ON to
        FAULT_REACTION_ACTIVE), 9 remote (always), 10 target reached
        (``|demand - position| <= position_window``), 12 drive follows the command value
        (OPERATION_ENABLED), 13 following error (until the fault is reset).
        Equal to :func:`decoder.can.cia402.encode_statusword` of those flags, computed
        without building a dataclass because the rack calls it for every frame.
        """
        state = self.machine.state
        word = STATE_BITS[state] | SW_REMOTE
        if state not in _VOLTAGE_OFF:
            word |= SW_VOLTAGE_ENABLED
        if abs(self.demand - self.position) <= self.params.position_window:
            word |= SW_TARGET_REACHED
        if state is Cia402State.OPERATION_ENABLED:
            word |= SW_FOLLOWS_COMMAND
        if self.following_error:
            word |= SW_FOLLOWING_ERROR
        return word

    def apply_controlword(self, controlword: int) -> Emcy | None:
        """Apply a controlword at once; returns the EMCY "error reset" if a fault cleared."""
        before = self.machine.state
        after = self.machine.apply_controlword(controlword)
        if after is before:
            return None
        if after is Cia402State.OPERATION_ENABLED and self.mode != MODE_CSP:
            return self._fault(frames.EMCY_PARAMETER_ERROR)  # refuse to run without mode 8
        if after is not Cia402State.QUICK_STOP_ACTIVE:
            # Enabled: hold where the joint is; anything else: the brake holds it.
            self.demand = self.position
            self.latched_target = None
        if before is Cia402State.FAULT:
            self.following_error = False
            self.error_code = frames.EMCY_NO_ERROR
            return Emcy(self.node_id, frames.EMCY_NO_ERROR, 0)
        return None

    def receive_rpdo(self, controlword: int, target: float) -> Emcy | None:
        """RPDO1: apply the controlword, then latch the target (if operation is enabled
        and was enabled before this word)."""
        was_enabled = self.machine.state is Cia402State.OPERATION_ENABLED
        emcy = self.apply_controlword(controlword)
        if was_enabled and self.machine.state is Cia402State.OPERATION_ENABLED:
            self.latched_target = target
        return emcy

    def step(self, dt: float) -> Emcy | None:
        """Advance the drive by ``dt`` seconds (>= 0), then take the latched target.

        Returns the EMCY to send if a following error faulted the drive in this step.
        """
        if not dt >= 0.0:
            raise ValueError(f"drive {self.node_id}: step dt must be >= 0, got {dt!r}")
        state = self.machine.state
        if state is Cia402State.QUICK_STOP_ACTIVE:
            # Quick-stop ramp: the lag model has no inertia, so the joint stops at once.
            self.demand = self.position
            self.machine.quick_stop_complete()
            return None
        if state is not Cia402State.OPERATION_ENABLED:
            self.demand = self.position
            self.latched_target = None
            return None
        p = self.params
        x, r = self.position, self.demand
        x_lag = r + (x - r) * math.exp(-dt / p.tau) if p.tau > 0.0 else r
        reach = p.velocity_limit * dt
        self.position = x + min(max(x_lag - x, -reach), reach)
        if abs(r - self.position) > p.following_error_window:
            return self._fault(frames.EMCY_FOLLOWING_ERROR)
        if self.latched_target is not None:
            self.demand = self.latched_target
            self.latched_target = None
        return None

    def set_mode(self, mode: int) -> Emcy | None:
        """Object 0x6060 written: MODE_CSP or MODE_NONE, else ValueError (nothing changes).

        Leaving mode 8 while the drive is powered faults it (returns the EMCY 0x6320 to send).
        """
        if mode not in (MODE_CSP, MODE_NONE):
            raise ValueError(f"drive {self.node_id}: mode of operation {mode} not supported "
                             f"(only {MODE_CSP}, cyclic synchronous position)")
        self.mode = mode
        if mode != MODE_CSP and self.machine.state in POWERED_STATES:
            return self._fault(frames.EMCY_PARAMETER_ERROR)
        return None

    def communication_lost(self) -> None:
        """NMT left OPERATIONAL: the drive disables its voltage (abort option "disable
        voltage", object 0x6007 = 2); the brake holds."""
        self.apply_controlword(CW_DISABLE_VOLTAGE)

    def reset(self) -> None:
        """Application reset (NMT reset node): power state machine restarts, fault
        cleared, position kept (the joint does not move)."""
        self.machine.reset()
        self.machine.init_complete()
        self.demand = self.position
        self.latched_target = None
        self.following_error = False
        self.error_code = frames.EMCY_NO_ERROR

    def _fault(self, code: int) -> Emcy:
        self.machine.fault()  # 13
        self.following_error = code == frames.EMCY_FOLLOWING_ERROR
        self.error_code = code
        self.demand = self.position  # fault reaction: brake
        self.latched_target = None
        self.machine.fault_reaction_complete()  # 14
        return Emcy(
            self.node_id,
            code,
            frames.ERROR_REGISTER_GENERIC | frames.ERROR_REGISTER_DEVICE_PROFILE,
        )


class SimulatedDriveRack:
    """Simulated drives on their own python-can bus, each a CANopen CiA 402 slave.

    Per drive (node id n):

    - boot-up (0x700+n, 0x00) when the rack starts or the node is reset, then
      PRE-OPERATIONAL; a heartbeat every ``heartbeat_period`` s in every NMT state.
    - NMT (0x000): start, stop, enter pre-operational, reset node, reset communication,
      addressed to n or to all (0). Leaving OPERATIONAL disables a powered drive.
    - In OPERATIONAL only: RPDO1 (0x200+n) applies its controlword on receipt and
      latches its target; on SYNC (0x080) every drive is stepped by the time since the
      previous SYNC, ``clamp(now - previous, 0, max_sync_step)`` (0 for the first), and
      sends its TPDO1 (0x180+n). A TPDO1 is also sent at once whenever a controlword
      changes the statusword, and on entering OPERATIONAL.
    - EMCY (0x080+n) on a fault and on its reset (PRE-OPERATIONAL or OPERATIONAL).
    - SDO (0x600+n requests, 0x580+n responses) in every NMT state but STOPPED, from the
      object dictionary of ``eds`` (default the shipped one): a canopen LocalNode per drive
      linked to the model (:mod:`decoder.can.drive_od`). The power-on mode of operation is
      the EDS's (0: the master must write 8 before the drive enables); a PDO made invalid
      over SDO is ignored (RPDO1) or not sent (TPDO1); 0x1017 sets the node's heartbeat
      period (``heartbeat_period`` is the power-on value; 0 = silent). NMT reset node
      restores every object, reset communication the 0x1000..0x1FFF ones.

    The bus callbacks run in one python-can Notifier thread; heartbeats come from one
    more thread. Usable as a context manager (``start`` / ``close``).
    """

    def __init__(
        self,
        drives: Sequence[DriveParams],
        interface: str = "virtual",
        channel: str = "gb0",
        *,
        heartbeat_period: float = 0.1,
        max_sync_step: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
        eds: str | Path | None = None,
        **bus_kwargs: object,
    ) -> None:
        if not drives:
            raise ValueError("SimulatedDriveRack needs at least one drive")
        ids = [d.node_id for d in drives]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"SimulatedDriveRack: duplicate node ids {duplicates}")
        if not heartbeat_period > 0:
            raise ValueError(f"heartbeat_period must be > 0 s, got {heartbeat_period!r}")
        if not max_sync_step > 0:
            raise ValueError(f"max_sync_step must be > 0 s, got {max_sync_step!r}")
        self.drives: dict[int, SimulatedDrive] = {d.node_id: SimulatedDrive(d) for d in drives}
        self.interface = interface
        self.channel = channel
        self.heartbeat_period = heartbeat_period
        self.max_sync_step = max_sync_step
        self._clock = clock
        self._bus_kwargs = bus_kwargs
        self._nmt: dict[int, NmtState] = {n: NmtState.PRE_OPERATIONAL for n in self.drives}
        self._last_sync: float | None = None
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._heartbeat_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self._rpdo_off: set[int] = set()  # nodes whose RPDO1 / TPDO1 was made invalid (SDO)
        self._tpdo_off: set[int] = set()
        self._sdo = self._make_sdo_nodes(eds)

    # lifecycle -------------------------------------------------------------------------

    def start(self) -> Self:
        """Open the bus, send every boot-up, start serving frames and heartbeats."""
        if self._bus is not None:
            raise RuntimeError("SimulatedDriveRack already started")
        self._bus = open_bus(self.interface, self.channel, **self._bus_kwargs)
        self._stop.clear()
        for node in self.drives:
            self._boot(node)
        self._notifier = can.Notifier(self._bus, [self._on_message], timeout=0.1)
        self._heartbeat_thread = threading.Thread(
            target=self._heartbeat_loop, name=f"drive-rack-heartbeat-{self.channel}", daemon=True
        )
        self._heartbeat_thread.start()
        return self

    def close(self) -> None:
        """Stop serving and close the bus; the drives fall silent. Idempotent."""
        self._stop.set()
        if self._heartbeat_thread is not None:
            self._heartbeat_thread.join(timeout=2.0)
            self._heartbeat_thread = None
        if self._notifier is not None:
            self._notifier.stop(timeout=2.0)
            self._notifier = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def nmt_state(self, node_id: int) -> NmtState:
        """NMT state of a drive of this rack."""
        return self._nmt[node_id]

    # bus side --------------------------------------------------------------------------

    def _send(self, message: can.Message) -> None:
        bus = self._bus
        if bus is None:
            return
        with self._send_lock:
            try:
                bus.send(message)
            except can.CanError as exc:
                log.warning("drive rack on %s: send failed: %s", self.channel, exc)

    def _send_many(self, messages: list[can.Message]) -> None:
        """Send in one write where the transport can (gblink: a SYNC's answers at once)."""
        bus = self._bus
        if bus is None or not messages:
            return
        with self._send_lock:
            try:
                send_frames(bus, messages)
            except (can.CanError, OSError) as exc:
                log.warning("drive rack on %s: send failed: %s", self.channel, exc)

    def _tpdo(self, drive: SimulatedDrive) -> can.Message | None:
        # Hot path (every SYNC and every state change): no range checks needed, the
        # position stays between the initial position and i32-range targets.
        if drive.node_id in self._tpdo_off:
            return None
        statusword = drive.statusword()
        counts = round(drive.position * frames.COUNTS_PER_UNIT)
        return frames.message(frames.COB_TPDO1 + drive.node_id,
                              PDO1_STRUCT.pack(statusword, counts))

    def _send_tpdo(self, drive: SimulatedDrive) -> None:
        msg = self._tpdo(drive)
        if msg is not None:
            self._send(msg)

    def _send_emcy(self, emcy: Emcy) -> None:
        if self._nmt[emcy.node_id] in (NmtState.OPERATIONAL, NmtState.PRE_OPERATIONAL):
            self._send(frames.encode_emcy(emcy.node_id, emcy.code, emcy.register, emcy.data))

    def _boot(self, node: int) -> None:
        self._send(frames.encode_heartbeat(node, NmtState.BOOT_UP))
        self._nmt[node] = NmtState.PRE_OPERATIONAL

    def _heartbeat_loop(self) -> None:
        """Each node's heartbeat every 0x1017 ms (its own period, 0 = none), in real time."""
        start = time.monotonic()
        due = {node: start + sdo.heartbeat_ms / 1000.0 for node, sdo in self._sdo.items()}
        while True:
            soonest = min(due.values())
            if self._stop.wait(min(max(soonest - time.monotonic(), 0.0), 0.05)):
                return
            now = time.monotonic()
            beats = []
            for node, sdo in self._sdo.items():
                period = sdo.heartbeat_ms / 1000.0
                if period <= 0.0:
                    due[node] = now + 0.05  # silent; look again soon
                elif now >= due[node]:
                    beats.append(frames.encode_heartbeat(node, self._nmt[node]))
                    due[node] = max(due[node] + period, now)
                else:
                    due[node] = min(due[node], now + period)  # a shorter period acts now
            self._send_many(beats)

    def _on_message(self, message: can.Message) -> None:
        if message.is_extended_id or message.is_error_frame or message.is_remote_frame:
            return
        cob = message.arbitration_id
        function, node = cob & frames.FUNCTION_MASK, cob & frames.NODE_MASK
        if cob == frames.COB_SYNC:
            self._on_sync()
        elif function == frames.COB_RPDO1 and node in self.drives:
            self._on_rpdo(node, message.data)
        elif cob == frames.COB_NMT:
            self._on_nmt(message)
        elif function == frames.COB_SDO_RX and node in self._sdo:
            self._on_sdo(node, message)

    def _on_rpdo(self, node: int, data: bytearray) -> None:
        if self._nmt[node] is not NmtState.OPERATIONAL or node in self._rpdo_off:
            return
        if len(data) != frames.PDO1_DLC:
            log.warning("drive %d: RPDO1 with %d bytes ignored (expected 6)", node, len(data))
            return
        controlword, counts = PDO1_STRUCT.unpack(data)
        target = counts * frames.POSITION_UNIT
        drive = self.drives[node]
        # An RPDO1 changes the statusword only through the power state (a state change
        # also resets the demand; a latched target acts at SYNC), so the state tells,
        # without two statuswords per frame (19 RPDO1s a tick while jogging).
        before = drive.machine.state
        emcy = drive.receive_rpdo(controlword, target)
        if emcy is not None:
            self._send_emcy(emcy)
        if drive.machine.state is not before:
            self._send_tpdo(drive)

    def _on_sync(self) -> None:
        now = self._clock()
        previous, self._last_sync = self._last_sync, now
        dt = 0.0 if previous is None else min(max(now - previous, 0.0), self.max_sync_step)
        answers = []
        for node, drive in self.drives.items():
            if self._nmt[node] is not NmtState.OPERATIONAL:
                continue
            emcy = drive.step(dt)
            if emcy is not None:
                self._send_many(answers)  # in bus order: the TPDOs before, then the EMCY
                answers = []
                self._send_emcy(emcy)
            msg = self._tpdo(drive)
            if msg is not None:
                answers.append(msg)
        self._send_many(answers)

    def _on_nmt(self, message: can.Message) -> None:
        try:
            nmt = frames.decode(message)
        except frames.CanFrameError as exc:
            log.warning("drive rack on %s: %s", self.channel, exc)
            return
        assert isinstance(nmt, frames.Nmt)
        targets = list(self.drives) if nmt.node_id == 0 else [nmt.node_id]
        for node in targets:
            if node not in self.drives:
                continue
            drive, state = self.drives[node], self._nmt[node]
            command = nmt.command
            if command is NmtCommand.START:
                if state is not NmtState.OPERATIONAL:
                    self._nmt[node] = NmtState.OPERATIONAL
                    self._send_tpdo(drive)
                continue
            if state is NmtState.OPERATIONAL:
                drive.communication_lost()
            if command is NmtCommand.STOP:
                self._nmt[node] = NmtState.STOPPED
            elif command is NmtCommand.ENTER_PRE_OPERATIONAL:
                self._nmt[node] = NmtState.PRE_OPERATIONAL
            elif command is NmtCommand.RESET_NODE:
                drive.reset()
                self._sdo[node].reset(application=True)
                self._boot(node)
            else:  # RESET_COMMUNICATION
                self._sdo[node].reset(application=False)
                self._boot(node)

    # SDO (Notifier thread) ----------------------------------------------------------------

    def _make_sdo_nodes(self, eds: str | Path | None) -> dict[int, DriveNode]:
        """One canopen LocalNode per drive on one send-only canopen network."""
        od = load_eds(DEFAULT_EDS if eds is None else eds)
        network = SendOnlyNetwork(self._send)
        heartbeat_ms = round(self.heartbeat_period * 1000)
        return {
            node: DriveNode(drive, od, network, heartbeat_ms=heartbeat_ms,
                            controlword=self._sdo_controlword, emcy=self._sdo_fault,
                            pdo_changed=self._pdo_changed)
            for node, drive in self.drives.items()
        }

    def _on_sdo(self, node: int, message: can.Message) -> None:
        if self._nmt[node] is not NmtState.STOPPED:  # CiA 301: no SDO in STOPPED
            self._sdo[node].on_request(message.arbitration_id, message.data, message.timestamp)

    def _sdo_controlword(self, node: int, controlword: int) -> None:
        """A controlword written over SDO (0x6040): acts as the RPDO1's would."""
        drive = self.drives[node]
        before = drive.statusword()
        emcy = drive.apply_controlword(controlword)
        if emcy is not None:
            self._send_emcy(emcy)
        if drive.statusword() != before and self._nmt[node] is NmtState.OPERATIONAL:
            self._send_tpdo(drive)

    def _sdo_fault(self, emcy: Emcy) -> None:
        """An SDO write faulted the drive (0x6060 left mode 8): its EMCY, then its TPDO1."""
        self._send_emcy(emcy)
        if self._nmt[emcy.node_id] is NmtState.OPERATIONAL:
            self._send_tpdo(self.drives[emcy.node_id])

    def _pdo_changed(self, node: int, rpdo_valid: bool, tpdo_valid: bool) -> None:
        for off, valid in ((self._rpdo_off, rpdo_valid), (self._tpdo_off, tpdo_valid)):
            if valid:
                off.discard(node)
            else:
                off.add(node)
