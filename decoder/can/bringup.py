"""Drive bring-up over SDO with the canopen library: identity, mode 8, PDO mappings, heartbeat.

Before the master NMT-starts its drives (and whenever a node has rebooted), it configures
every node from the EDS it expects, so a real CiA 402 drive fresh out of its box runs the
hand-written hot path of :mod:`decoder.can.master` (SYNC, RPDO1, TPDO1). Per node, in
this order:

1. read the device type 0x1000 and the identity 0x1018 sub 1..4 (vendor id, product
   code, revision, serial); device type, vendor id and product code must be the EDS's
   (its 0x1000 / 0x1018 defaults, else its ``[DeviceInfo]``), else DriveError naming the
   node and both values; another revision is only logged. A node that does not answer
   this first read within the SDO timeout is reported missing.
2. write modes of operation 0x6060 = 8 (cyclic synchronous position) and read back the
   display 0x6061, which must be 8.
3. RPDO1 and TPDO1 per the CiA 301 procedure: invalidate the PDO (COB-ID bit 31), write
   the transmission type, set the mapping count (sub 0) to 0, write the entries, set the
   count, validate the PDO. The layout is :data:`decoder.can.frames.RPDO1_LAYOUT` /
   :data:`~decoder.can.frames.TPDO1_LAYOUT`, the COB-IDs those of the predefined
   connection set (0x200 + n, 0x180 + n).
4. with a ``following_error_window`` setting, write it to 0x6065 (counts of 1e-6 rad or
   m): the drive faults beyond it (EMCY 0x8611), the robot config's
   ``drives.following_error_window``.
5. write the producer heartbeat time 0x1017, ms (the master's heartbeat consumer period).

The nodes are configured in parallel, one thread each (an SDO channel serves one
transfer at a time, so a node's steps stay in order), with canopen's ``SdoClient`` of a
``RemoteNode`` per node on a send-only canopen network: requests go out through the
caller's ``send`` (DriveBus's transmit lock, the bus it already opened), and the caller's
one bus receiver hands the responses (0x580 + n) to :meth:`BringUp.on_response`. Every
failure of every node is collected, and one DriveError names them all. Expedited
transfers only (every object is 4 bytes or less): about 22 round trips per node.

Call it with the nodes in PRE-OPERATIONAL (the master sends them there first: a powered
drive disables on leaving OPERATIONAL, so configuring never races a moving joint).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import can
import canopen
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from decoder.can import frames
from decoder.can.cia402 import MODE_CSP
from decoder.can.drive_od import DEFAULT_EDS, PDO_INVALID, SendOnlyNetwork, load_eds
from decoder.errors import DecoderError

if TYPE_CHECKING:  # master imports this module
    from decoder.can.master import DriveBus
    from decoder.robot_config import DrivesConfig

log = logging.getLogger(__name__)

DEFAULT_SDO_TIMEOUT = 0.3
"""Seconds to wait for each SDO response (canopen's default)."""


class BringUpError(DecoderError, RuntimeError):
    """A node could not be brought up; the message names it. (DriveBus re-raises the
    collected messages as one DriveError.)"""


@dataclass(frozen=True)
class BringUpSettings:
    """How the master brings its drives up.

    - ``eds``: the EDS the drives must match (default the shipped simulated drive's).
    - ``sdo_timeout``: s to wait for each SDO response (> 0).
    - ``following_error_window``: rad or m written to every drive's 0x6065 (> 0, at least
      one count); None: leave the drive's own.
    """

    eds: Path = DEFAULT_EDS
    sdo_timeout: float = DEFAULT_SDO_TIMEOUT
    following_error_window: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "eds", Path(self.eds))
        if not self.sdo_timeout > 0:
            raise ValueError(f"sdo_timeout must be > 0 s, got {self.sdo_timeout!r}")
        window = self.following_error_window
        if window is not None and not 1 <= round(window * frames.COUNTS_PER_UNIT) < 2**32:
            raise ValueError(f"following_error_window must be 1e-6..4294 rad or m, got {window!r}")


def apply_robot_config(bus: DriveBus, drives: DrivesConfig) -> None:
    """Take a robot config's ``drives:`` bring-up keys into a DriveBus, before its start:
    ``eds`` (None: the shipped one), ``sdo_timeout`` and ``following_error_window`` into
    ``bus.bringup``, ``heartbeat_ms`` into ``bus.heartbeat_period`` (what the bring-up
    writes to 0x1017 and the heartbeat consumer checks, s)."""
    bus.bringup = BringUpSettings(eds=drives.eds or DEFAULT_EDS, sdo_timeout=drives.sdo_timeout,
                                  following_error_window=drives.following_error_window)
    bus.heartbeat_period = drives.heartbeat_ms / 1000.0


@dataclass(frozen=True)
class Identity:
    """What a node says it is: device type 0x1000 and identity 0x1018 sub 1..4."""

    device_type: int
    vendor_id: int
    product_code: int
    revision: int
    serial: int

    def mismatches(self, expected: Identity) -> list[tuple[str, int, int]]:
        """(what, this value, the expected one) of each of vendor id, product code and
        device type that differs from ``expected``: what makes a node another drive (the
        revision and serial may differ)."""
        return [
            (what, got, want)
            for what, got, want in (
                ("vendor id", self.vendor_id, expected.vendor_id),
                ("product code", self.product_code, expected.product_code),
                ("device type", self.device_type, expected.device_type),
            )
            if got != want
        ]


def eds_dictionary(path: str | Path) -> ObjectDictionary:
    """The parsed EDS (cached per file and modification time; treat as read-only)."""
    return load_eds(path)


def expected_identity(od: ObjectDictionary) -> Identity:
    """The identity an EDS describes (0x1000 and 0x1018 defaults, else [DeviceInfo];
    serial 0: every unit has its own)."""
    info = od.device_information

    def default(index: int, sub: int, fallback: int | None) -> int:
        var = od.get_variable(index, sub)
        value = var.default if var is not None else None
        return int(value if value is not None else (fallback or 0))

    return Identity(
        device_type=default(0x1000, 0, None),
        vendor_id=default(0x1018, 1, info.vendor_number),
        product_code=default(0x1018, 2, info.product_number),
        revision=default(0x1018, 3, info.revision_number),
        serial=0,
    )


class BringUp:
    """SDO bring-up of a set of nodes against one EDS (see the module docstring).

    - ``send``: sends one frame on the bus (thread-safe); called from the bring-up
      threads.
    - ``settings``: EDS and SDO timeout.
    - ``heartbeat_ms``: producer heartbeat time written to 0x1017.
    - ``where``: the bus, for messages (``virtual:gb0``).

    :meth:`on_response` is called by the bus receiver thread; :meth:`configure` by any
    one thread at a time (it blocks until every node is done or failed).
    """

    def __init__(
        self,
        send: Callable[[can.Message], None],
        settings: BringUpSettings,
        *,
        heartbeat_ms: int,
        where: str = "",
    ) -> None:
        if not 0 <= heartbeat_ms <= 0xFFFF:
            raise ValueError(f"heartbeat time must be 0..65535 ms, got {heartbeat_ms}")
        self.settings = settings
        self.heartbeat_ms = heartbeat_ms
        self.where = where
        self.od = eds_dictionary(settings.eds)
        self.expected = expected_identity(self.od)
        self._network = SendOnlyNetwork(send)
        self._lock = threading.Lock()
        self.last_seconds = 0.0
        """Wall time of the last :meth:`configure`, s."""

    def on_response(self, cob_id: int, data: bytes | bytearray, timestamp: float) -> None:
        """An SDO response (0x580 + n) from the bus (receiver thread)."""
        self._network.notify(cob_id, data, timestamp)

    def node(self, node_id: int) -> canopen.RemoteNode:
        """The canopen RemoteNode of a node id (created on first use)."""
        with self._lock:
            node = self._network.nodes.get(node_id)
            if node is None:
                node = canopen.RemoteNode(node_id, self.od)
                node.sdo.RESPONSE_TIMEOUT = self.settings.sdo_timeout
                node.sdo.MAX_RETRIES = 1
                self._network.add_node(node)
            return node

    def configure(self, node_ids: Iterable[int]) -> dict[int, Identity]:
        """Bring every node up, in parallel; their identities. Raises BringUpError naming
        every node that failed and why (the others are configured all the same)."""
        ids = list(node_ids)
        t0 = time.perf_counter()
        identities: dict[int, Identity] = {}
        errors: dict[int, str] = {}

        def run(node_id: int) -> None:
            try:
                identities[node_id] = self.configure_node(node_id)
            except BringUpError as exc:
                errors[node_id] = str(exc)
            except Exception as exc:  # a bug or a bus error: still name the node
                log.exception("bring-up of node %d", node_id)
                errors[node_id] = f"node {node_id}: {type(exc).__name__}: {exc}"

        threads = [threading.Thread(target=run, args=(n,), name=f"sdo-bringup-{n}", daemon=True)
                   for n in ids]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.last_seconds = time.perf_counter() - t0
        log.info("SDO bring-up of %d nodes on %s: %.1f ms", len(ids), self.where,
                 1e3 * self.last_seconds)
        if errors:
            missing = sorted(n for n, e in errors.items() if "no SDO answer" in e)
            head = f"drive bring-up on {self.where} failed"
            if missing:
                head += f" (no SDO answer from nodes {missing})"
            raise BringUpError(head + ": " + "; ".join(errors[n] for n in sorted(errors)))
        return identities

    def configure_node(self, node_id: int) -> Identity:
        """Bring one node up (steps 1..4 of the module docstring); BringUpError if not."""
        sdo = self.node(node_id).sdo
        step = "read device type 0x1000"
        try:
            try:
                device_type = sdo.upload(0x1000, 0)
            except SdoCommunicationError:
                raise BringUpError(
                    f"node {node_id}: no SDO answer ({step}, {self.settings.sdo_timeout:g} s): "
                    "missing, unpowered, or at another node id?"
                ) from None
            identity = Identity(
                int.from_bytes(device_type, "little"),
                *(int.from_bytes(sdo.upload(0x1018, sub), "little") for sub in (1, 2, 3, 4)),
            )
            self._check_identity(node_id, identity)
            step = "set mode of operation 0x6060 = 8"
            sdo[0x6060].raw = MODE_CSP
            display = sdo[0x6061].raw
            if display != MODE_CSP:
                raise BringUpError(
                    f"node {node_id}: modes of operation display 0x6061 reads {display} after "
                    f"writing {MODE_CSP} (cyclic synchronous position) to 0x6060"
                )
            for pdo in frames.PDO_LAYOUTS:
                name, comm, mapping = pdo.name, pdo.communication, pdo.mapping
                entries, transmission = pdo.entries, pdo.transmission_type
                cob = pdo.cob_base + node_id
                step = f"{name}: invalidate 0x{comm:04X}:1"
                sdo[comm][1].raw = cob | PDO_INVALID
                step = f"{name}: transmission type 0x{comm:04X}:2 = {transmission}"
                sdo[comm][2].raw = transmission
                step = f"{name}: clear mapping 0x{mapping:04X}:0"
                sdo[mapping][0].raw = 0
                for sub, entry in enumerate(entries, start=1):
                    step = f"{name}: map 0x{mapping:04X}:{sub} = 0x{entry:08X}"
                    sdo[mapping][sub].raw = entry
                step = f"{name}: mapping count 0x{mapping:04X}:0 = {len(entries)}"
                sdo[mapping][0].raw = len(entries)
                step = f"{name}: validate 0x{comm:04X}:1 = 0x{cob:03X}"
                sdo[comm][1].raw = cob
            window = self.settings.following_error_window
            if window is not None:
                counts = round(window * frames.COUNTS_PER_UNIT)
                step = f"following error window 0x6065 = {counts} counts"
                sdo[0x6065].raw = counts
            step = f"producer heartbeat time 0x1017 = {self.heartbeat_ms} ms"
            sdo[0x1017].raw = self.heartbeat_ms
        except SdoAbortedError as exc:
            raise BringUpError(f"node {node_id}: {step}: SDO abort {exc}") from exc
        except SdoCommunicationError as exc:
            raise BringUpError(f"node {node_id}: {step}: {exc}") from exc
        return identity

    def _check_identity(self, node_id: int, got: Identity) -> None:
        want = self.expected
        wrong = [f"{what} 0x{g:08X}, expected 0x{w:08X}" for what, g, w in got.mismatches(want)]
        if wrong:
            raise BringUpError(
                f"node {node_id} is not the drive of {self.settings.eds.name}: "
                + ", ".join(wrong)
            )
        if got.revision != want.revision:
            log.warning("node %d: revision 0x%08X, the EDS describes 0x%08X", node_id,
                        got.revision, want.revision)
