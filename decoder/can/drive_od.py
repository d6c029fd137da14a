"""The simulated drives' object dictionaries: one canopen ``LocalNode`` (SDO server) per drive.

:class:`DriveNode` gives one :class:`~decoder.can.drive_sim.SimulatedDrive` the object
dictionary of the shipped EDS (:data:`DEFAULT_EDS`, ``gesture_bridge_drive.eds``) and
answers SDO requests from it with canopen's SDO server, so any CANopen tool (or the
master's bring-up, :mod:`decoder.can.bringup`) can read and configure the drive. The CiA
402 state machine stays the drive's own: the objects are linked to the live model rather
than stored:

===============  ==============================================================
object           linked to
===============  ==============================================================
0x1001           error register: 0x21 (generic + device profile) in FAULT, else 0
0x1014           COB-ID EMCY, 0x80 + n
0x1017           producer heartbeat time, ms: the rack's heartbeat period of the node
0x1018 sub 4     serial number: the node id (a simulated unit has no other)
0x1400, 0x1600   RPDO1 communication (COB-ID, valid bit, transmission type) and
0x1800, 0x1A00   TPDO1 ditto; an invalid PDO is ignored / not sent by the rack
0x603F           error code of the drive (0x8611 following error, 0x6320 parameter)
0x6040           controlword: read the last applied; a write acts as an RPDO1's would
0x6041           statusword of the drive now
0x6060, 0x6061   mode of operation / display: 8 or 0 (no mode); see SimulatedDrive
0x6064           position actual value, counts of 1e-6 rad or m
0x6065, 0x6067   following error window / position window, counts: change DriveParams
0x607A           target position, counts (write: latched as an RPDO1 target would be)
===============  ==============================================================

Every other object (device type 0x1000, identity 0x1018 sub 1..3, 0x6007, 0x6502) is
served from the EDS default. PDO configuration follows CiA 301: the mapping (sub 0 and the
entries) may be written only while the PDO is invalid (COB-ID bit 31 set), entries only
while sub 0 is 0, and this drive supports exactly the mapping of :mod:`decoder.can.frames`
(anything else is refused with SDO abort 0x06040043, so a wrong layout can never go
live). A refused write sends an SDO abort naming why in its code; nothing changes.

NMT and the heartbeat stay the rack's (they are tied to the drive: leaving OPERATIONAL
disables it); canopen's heartbeat producer hook on 0x1017 is replaced by the rack's.

Threads: SDO requests are handled in the rack's Notifier thread (the one that handles
SYNC and RPDO1, so an SDO write never races a servo frame); :meth:`DriveNode.reset` is
called there too, on NMT reset. The rack's heartbeat thread only reads
:attr:`DriveNode.heartbeat_ms`.
"""

from __future__ import annotations

import configparser
import dataclasses
import functools
import logging
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import can
import canopen
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo import SdoAbortedError

from decoder.can import frames
from decoder.can.cia402 import MODE_NONE, Cia402State
from decoder.can.frames import Emcy

if TYPE_CHECKING:  # drive_sim imports this module
    from decoder.can.drive_sim import SimulatedDrive

log = logging.getLogger(__name__)

DEFAULT_EDS = Path(__file__).with_name("gesture_bridge_drive.eds")
"""The shipped EDS of the simulated drive (package data)."""

PDO_INVALID = 0x8000_0000
"""COB-ID bit 31 of a PDO communication parameter: the PDO does not exist (is off)."""

# SDO abort codes (CiA 301, 7.2.4.3.17).
ABORT_UNSUPPORTED_ACCESS = 0x0601_0000
ABORT_CANNOT_MAP = 0x0604_0041
ABORT_PDO_LENGTH = 0x0604_0042
ABORT_INCOMPATIBLE = 0x0604_0043
ABORT_VALUE_RANGE = 0x0609_0030
ABORT_VALUE_TOO_LOW = 0x0609_0032
ABORT_DEVICE_STATE = 0x0800_0022

_FAULT_REGISTER = frames.ERROR_REGISTER_GENERIC | frames.ERROR_REGISTER_DEVICE_PROFILE


def load_eds(path: str | Path = DEFAULT_EDS) -> ObjectDictionary:
    """The object dictionary of an EDS, parsed by canopen (node id not substituted: the
    node-relative objects are served live). Cached per file, modification time and size (a
    parse takes ~8 ms): treat it as read-only, as LocalNode and RemoteNode do. Raises
    ValueError naming the file."""
    p = Path(path)
    try:
        st = p.stat()
        return _load_eds(str(p), st.st_mtime_ns, st.st_size)
    except (OSError, ValueError, KeyError, configparser.Error) as exc:
        raise ValueError(f"cannot load EDS {path}: {exc}") from exc


@functools.lru_cache(maxsize=8)
def _load_eds(path: str, mtime_ns: int, size: int) -> ObjectDictionary:
    return canopen.objectdictionary.import_od(path)


class _Pdo:
    """One PDO's communication and mapping parameters as the drive holds them."""

    __slots__ = ("base", "count", "entries", "layout", "supported", "transmission",
                 "transmissions", "valid")

    def __init__(self, layout: frames.PdoLayout, node_id: int, transmission: int,
                 transmissions: frozenset[int]) -> None:
        self.layout = layout
        self.base = layout.cob_base + node_id  # predefined connection set: the only COB-ID
        self.supported = layout.entries
        self.transmissions = transmissions
        self.valid = True
        self.transmission = transmission
        self.count = len(self.supported)
        self.entries = list(self.supported)

    def reset(self, transmission: int) -> None:
        self.valid = True
        self.transmission = transmission
        self.count = len(self.supported)
        self.entries = list(self.supported)

    def cob_id(self) -> int:
        return self.base | (0 if self.valid else PDO_INVALID)

    def write_cob_id(self, value: int) -> None:
        if value & 0x7FF != self.base or value & 0x3FFF_F800:
            raise SdoAbortedError(ABORT_VALUE_RANGE)  # only the predefined COB-ID
        valid = not value & PDO_INVALID
        if valid and not self.valid and (
            self.count != len(self.supported) or tuple(self.entries) != self.supported
        ):
            raise SdoAbortedError(ABORT_INCOMPATIBLE)  # no live PDO with a wrong layout
        self.valid = valid

    def write_transmission(self, value: int) -> None:
        if value not in self.transmissions:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        self.transmission = value

    def write_mapping(self, subindex: int, value: int, od: ObjectDictionary) -> None:
        if self.valid:
            raise SdoAbortedError(ABORT_DEVICE_STATE)  # CiA 301: invalidate the PDO first
        if subindex == 0:
            if value > len(self.supported):
                raise SdoAbortedError(ABORT_PDO_LENGTH)
            if value and tuple(self.entries[:value]) != self.supported[:value]:
                raise SdoAbortedError(ABORT_INCOMPATIBLE)
            if value not in (0, len(self.supported)):
                raise SdoAbortedError(ABORT_INCOMPATIBLE)
            self.count = value
            return
        if self.count != 0:
            raise SdoAbortedError(ABORT_DEVICE_STATE)  # CiA 301: sub 0 = 0 first
        if subindex > len(self.supported):
            raise SdoAbortedError(ABORT_PDO_LENGTH)
        index, sub = value >> 16, (value >> 8) & 0xFF
        try:
            entry = od.get_variable(index, sub)
        except KeyError:
            entry = None
        if entry is None or not entry.pdo_mappable or len(entry) != value & 0xFF:
            raise SdoAbortedError(ABORT_CANNOT_MAP)
        self.entries[subindex - 1] = value


class DriveNode:
    """One drive's object dictionary and SDO server (a canopen ``LocalNode``), linked to
    the drive model. See the module docstring for the objects.

    - ``drive``: the model (its params may be replaced by 0x6065 / 0x6067 writes).
    - ``od``: the parsed EDS (shared by the drives of a rack; only read).
    - ``network``: the canopen network that sends this node's SDO responses.
    - ``heartbeat_ms``: the power-on producer heartbeat time, ms (0x1017).
    - ``controlword``: ``controlword(node, word)`` applies an SDO-written controlword the
      way the rack applies an RPDO1's (EMCY, TPDO on a change).
    - ``emcy``: ``emcy(frame)`` sends an EMCY and the new statusword (a mode change that
      faulted the drive).
    - ``pdo_changed``: ``pdo_changed(node, rpdo_valid, tpdo_valid)`` after a COB-ID write
      or a reset, so the rack's hot path knows which PDOs are live.
    """

    def __init__(
        self,
        drive: SimulatedDrive,
        od: ObjectDictionary,
        network: canopen.Network,
        *,
        heartbeat_ms: int,
        controlword: Callable[[int, int], None],
        emcy: Callable[[Emcy], None],
        pdo_changed: Callable[[int, bool, bool], None],
    ) -> None:
        self.drive = drive
        self.od = od
        n = drive.node_id
        self.node = canopen.LocalNode(n, od)
        # The heartbeat is the rack's (its thread, its NMT state): drop canopen's producer
        # hook on 0x1017, which would start a second, python-can periodic heartbeat.
        self.node._write_callbacks.remove(self.node.nmt.on_write)
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)
        network.add_node(self.node)
        self._power_on_heartbeat_ms = heartbeat_ms
        self.heartbeat_ms = heartbeat_ms
        """Producer heartbeat time, ms (0 = off); read by the rack's heartbeat thread."""
        self._power_on_params = drive.params
        self._controlword = controlword
        self._emcy = emcy
        self._pdo_changed = pdo_changed
        self._default_mode = int(od[0x6060].default or MODE_NONE)
        rpdo, tpdo = frames.RPDO1_LAYOUT, frames.TPDO1_LAYOUT
        self._rpdo_transmission = int(od[rpdo.communication][2].default)
        self._tpdo_transmission = int(od[tpdo.communication][2].default)
        self.rpdo = _Pdo(rpdo, n, self._rpdo_transmission, frozenset({0xFE, 0xFF}))
        self.tpdo = _Pdo(tpdo, n, self._tpdo_transmission, frozenset({tpdo.transmission_type}))
        self._pdo_communication = {p.layout.communication: p for p in (self.rpdo, self.tpdo)}
        self._pdo_mapping = {p.layout.mapping: p for p in (self.rpdo, self.tpdo)}
        drive.mode = self._default_mode

    @property
    def node_id(self) -> int:
        return self.drive.node_id

    def on_request(self, cob_id: int, data: bytes | bytearray, timestamp: float) -> None:
        """An SDO request (0x600 + n) from the bus: answer it (0x580 + n)."""
        self.node.sdo.on_request(cob_id, data, timestamp)

    def reset(self, application: bool) -> None:
        """NMT reset: the communication objects (0x1000..0x1FFF: PDOs, heartbeat) back to
        their power-on values, and with ``application`` (reset node) the drive's objects
        too (mode of operation 0, the windows of its DriveParams)."""
        self.rpdo.reset(self._rpdo_transmission)
        self.tpdo.reset(self._tpdo_transmission)
        self.heartbeat_ms = self._power_on_heartbeat_ms
        store = self.node.data_store
        for index in [i for i in store if i < 0x2000 or application]:
            del store[index]
        if application:
            self.drive.params = self._power_on_params
            self.drive.mode = self._default_mode
        self._pdo_changed(self.node_id, True, True)

    # canopen LocalNode callbacks (Notifier thread) -------------------------------------

    def _read(self, index: int, subindex: int, od: object) -> int | None:
        d = self.drive
        if index == 0x6041:
            return d.statusword()
        if index == 0x6064:
            return round(d.position * frames.COUNTS_PER_UNIT)
        if index in (0x6060, 0x6061):
            return d.mode
        if index in self._pdo_communication:
            return self._read_pdo(self._pdo_communication[index], subindex)
        if index in self._pdo_mapping:
            return self._read_mapping(self._pdo_mapping[index], subindex)
        if index == 0x6065:
            return round(d.params.following_error_window * frames.COUNTS_PER_UNIT)
        if index == 0x6067:
            return round(d.params.position_window * frames.COUNTS_PER_UNIT)
        if index == 0x607A:
            target = d.latched_target if d.latched_target is not None else d.demand
            return round(target * frames.COUNTS_PER_UNIT)
        if index == 0x6040:
            return d.machine.last_controlword
        if index == 0x603F:
            return d.error_code
        if index == 0x1001:
            return _FAULT_REGISTER if d.state is Cia402State.FAULT else 0
        if index == 0x1017:
            return self.heartbeat_ms
        if index == 0x1014:
            return frames.COB_EMCY + self.node_id
        if index == 0x1018 and subindex == 4:
            return self.node_id
        return None

    @staticmethod
    def _read_pdo(pdo: _Pdo, subindex: int) -> int | None:
        if subindex == 1:
            return pdo.cob_id()
        if subindex == 2:
            return pdo.transmission
        return None

    @staticmethod
    def _read_mapping(pdo: _Pdo, subindex: int) -> int:
        return pdo.count if subindex == 0 else pdo.entries[subindex - 1]

    def _write(self, index: int, subindex: int, od: object, data: bytes) -> None:
        value = int.from_bytes(data, "little", signed=index in (0x6060, 0x6007, 0x607A))
        d = self.drive
        n = self.node_id
        if index == 0x6060:
            try:
                emcy = d.set_mode(value)
            except ValueError:
                raise SdoAbortedError(ABORT_VALUE_RANGE) from None
            if emcy is not None:
                self._emcy(emcy)
        elif index in self._pdo_communication:
            pdo = self._pdo_communication[index]
            if subindex == 1:
                pdo.write_cob_id(value)
                self._pdo_changed(n, self.rpdo.valid, self.tpdo.valid)
            else:
                pdo.write_transmission(value)
        elif index in self._pdo_mapping:
            self._pdo_mapping[index].write_mapping(subindex, value, self.od)
        elif index == 0x1017:
            self.heartbeat_ms = value
        elif index in (0x6065, 0x6067):
            if value < 1:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
            field = "following_error_window" if index == 0x6065 else "position_window"
            d.params = dataclasses.replace(d.params, **{field: value * frames.POSITION_UNIT})
        elif index == 0x6007:
            if value != 2:  # only "disable voltage" on a lost connection is implemented
                raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == 0x6040:
            self._controlword(n, value)
        elif index == 0x607A and d.state is Cia402State.OPERATION_ENABLED:
            d.latched_target = value * frames.POSITION_UNIT  # else ignored, as an RPDO1's


class SendOnlyNetwork(canopen.Network):
    """A canopen network with no bus and no receiver of its own: its frames go out through
    the owner's (locked) ``send``, and the owner's Notifier feeds it the frames meant for
    it (:meth:`notify`), so there is never a second receiver on the bus. Used by the
    rack's SDO servers (the owner feeds them the requests) and by the master's bring-up
    client (:mod:`decoder.can.bringup`, fed the responses). Periodic frames are the
    owner's own (heartbeats, SYNC): :meth:`send_periodic` refuses."""

    def __init__(self, send: Callable[[can.Message], None]) -> None:
        super().__init__(None)
        self._send = send

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._send(frames.message(can_id, bytes(data)))

    def send_periodic(self, *args: object, **kwargs: object) -> canopen.network.PeriodicMessageTask:
        raise RuntimeError("a send-only network sends no periodic frames: its owner does")
