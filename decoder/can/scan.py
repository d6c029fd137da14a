"""``gesture-bridge can scan``: which CANopen nodes are on a bus, what they are, their state.

:func:`scan` joins the bus as one more program on it would (its own python-can bus and a
canopen ``Network`` with canopen's Notifier, like candump next to the decoder), and only
listens and reads, never writes an object or commands NMT:

1. it listens ``listen`` s for heartbeats and boot-ups (the NMT state of each node),
2. sends one SDO upload of the device type 0x1000 to every node id of the range at once
   (what canopen's ``NodeScanner.search`` does) and waits ``sdo_timeout`` s for answers,
3. reads the identity 0x1018 sub 1..4 of every node that answered, and from a CiA 402
   device (device type profile 402) the statusword 0x6041 (its power state) and the
   modes of operation display 0x6061,
4. with ``eds``, says per node whether vendor id, product code and device type match it.

A node heard (heartbeat, PDO, EMCY) but silent on SDO is listed with its NMT state only.
Runs in the calling thread (SDO reads block; canopen's Notifier thread receives).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from decoder.can import frames
from decoder.can.bringup import Identity, eds_dictionary, expected_identity
from decoder.can.cia402 import state_from_statusword
from decoder.can.link import open_bus

_SDO_UPLOAD_DEVICE_TYPE = b"\x40\x00\x10\x00\x00\x00\x00\x00"
_NMT_NAMES = {s.value: s.name for s in frames.NmtState}


@dataclass
class ScannedNode:
    """One node found on the bus."""

    node_id: int
    nmt: str | None = None
    """NMT state from its last heartbeat (``BOOT_UP`` if only the boot-up was heard)."""
    identity: Identity | None = None
    cia402: str | None = None
    """CiA 402 power state from the statusword 0x6041 (CiA 402 devices only)."""
    mode: int | None = None
    """Modes of operation display 0x6061 (CiA 402 devices only)."""
    eds: str | None = None
    """``match`` or what differs from the EDS given (None without one)."""
    error: str | None = None
    """Why the SDO reads failed, if they did."""


class _Heartbeats(can.Listener):
    """NMT state per node from heartbeats (canopen's Notifier thread)."""

    def __init__(self) -> None:
        self.states: dict[int, int] = {}

    def on_message_received(self, msg: can.Message) -> None:
        cob = msg.arbitration_id
        if (not msg.is_extended_id and cob & frames.FUNCTION_MASK == frames.COB_HEARTBEAT
                and cob & frames.NODE_MASK and len(msg.data) == 1):
            self.states[cob & frames.NODE_MASK] = msg.data[0] & 0x7F


def parse_nodes(text: str) -> list[int]:
    """``5``, ``1-18`` or ``1-4,11,20-22`` to node ids in 1..127 (ValueError if not)."""
    ids: set[int] = set()
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"node range {part!r}: expected N or N-M") from None
        if not 1 <= a <= b <= 127:
            raise ValueError(f"node range {part!r}: ids must be 1..127, low to high")
        ids.update(range(a, b + 1))
    return sorted(ids)


def scan(
    interface: str,
    channel: str,
    nodes: Iterable[int] = range(1, 128),
    *,
    eds: str | Path | None = None,
    listen: float = 0.3,
    sdo_timeout: float = 0.1,
    **bus_kwargs: object,
) -> list[ScannedNode]:
    """Scan a bus (see the module docstring); the nodes found, by node id.

    Raises OSError / can.CanError if the bus cannot be opened, ValueError for a bad EDS.
    """
    wanted = sorted(set(nodes))
    expected = expected_identity(eds_dictionary(eds)) if eds is not None else None
    od = eds_dictionary(eds) if eds is not None else None
    heartbeats = _Heartbeats()
    network = canopen.Network(open_bus(interface, channel, **bus_kwargs))  # gblink too
    network.listeners.append(heartbeats)
    network.connect()
    try:
        for n in wanted:
            network.send_message(frames.COB_SDO_RX + n, _SDO_UPLOAD_DEVICE_TYPE)
        time.sleep(max(listen, sdo_timeout))
        answered = set(network.scanner.nodes)  # SDO responses, heartbeats, PDOs, EMCY
        heard = answered | set(heartbeats.states)
        found = []
        for n in sorted(heard & set(wanted)):
            node = ScannedNode(n)
            state = heartbeats.states.get(n)
            if state is not None:
                node.nmt = _NMT_NAMES.get(state, f"0x{state:02X}")
            _read(network, node, od, sdo_timeout)
            if expected is not None and node.identity is not None:
                node.eds = _compare(node.identity, expected)
            found.append(node)
        return found
    finally:
        network.disconnect()


def _read(network: canopen.Network, node: ScannedNode, od: object, sdo_timeout: float) -> None:
    remote = network.add_node(node.node_id, od)
    sdo = remote.sdo
    sdo.RESPONSE_TIMEOUT = sdo_timeout
    sdo.MAX_RETRIES = 1

    def u32(index: int, sub: int) -> int:
        return int.from_bytes(sdo.upload(index, sub)[:4], "little")

    try:
        device_type = u32(0x1000, 0)
        node.identity = Identity(device_type, *(u32(0x1018, sub) for sub in (1, 2, 3, 4)))
        if device_type & 0xFFFF == 402:
            statusword = u32(0x6041, 0) & 0xFFFF
            state = state_from_statusword(statusword)
            node.cia402 = state.name if state is not None else f"0x{statusword:04X}?"
            node.mode = int.from_bytes(sdo.upload(0x6061, 0)[:1], "little", signed=True)
    except SdoCommunicationError:
        node.error = "no SDO answer"
    except SdoAbortedError as exc:
        node.error = f"SDO abort {exc}"


def _compare(got: Identity, want: Identity) -> str:
    wrong = [what for what, _, _ in got.mismatches(want)]
    return "match" if not wrong else "differs: " + ", ".join(wrong)


def format_table(nodes: list[ScannedNode]) -> str:
    """The nodes as a fixed-width table, one line per node, with a header."""
    header = ("node", "nmt", "cia402", "mode", "vendor", "product", "revision", "serial",
              "device type", "eds")
    rows = [header]
    for n in nodes:
        i = n.identity

        def hx(v: int | None) -> str:
            return "-" if v is None else f"0x{v:08X}"

        rows.append((
            str(n.node_id), n.nmt or "-", n.cia402 or "-",
            "-" if n.mode is None else str(n.mode),
            hx(i.vendor_id if i else None), hx(i.product_code if i else None),
            hx(i.revision if i else None), hx(i.serial if i else None),
            hx(i.device_type if i else None),
            "; ".join(x for x in (n.eds, n.error) if x) or "-",
        ))
    widths = [max(len(r[k]) for r in rows) for k in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in rows)


def main(args: argparse.Namespace) -> int:
    """``gesture-bridge can scan``: print the table; exit 1 if no node was found, 2 on a
    bad argument or a bus that cannot be opened."""
    try:
        nodes = parse_nodes(args.nodes)
        found = scan(args.can_interface, args.can_channel, nodes, eds=args.eds,
                     listen=args.listen, sdo_timeout=args.sdo_timeout)
    except (ValueError, OSError, can.CanError) as exc:
        print(f"gesture-bridge can scan: {exc}", file=sys.stderr)
        return 2
    where = f"{args.can_interface}:{args.can_channel}"
    if not found:
        print(f"no CANopen node answered on {where} (nodes {args.nodes})")
        return 1
    print(f"{len(found)} node(s) on {where}:")
    print(format_table(found))
    return 0
