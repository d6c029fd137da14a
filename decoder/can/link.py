"""``gblink``: a python-can bus between the processes of one host, one write per tick.

Why a transport of our own. The simulated drives run in their own process (issue 8) and
this host has no vcan (``ip link add … type vcan``: "Unknown device type"), so frames
must cross processes in user space. python-can's own choices cost too much per frame for
the 18 500 frames/s of Baxter at 500 Hz: python-can-remote (websocket, pure Python on
both ends, behind a ``virtual`` bus and two more threads in the drive process) spends
~150 µs of the drive process's CPU per forwarded frame, so the drives could not answer
500 SYNCs/s and the servo withheld ticks (240-330 Hz); ``udp_multicast`` makes every
process read its own datagrams back, packs each frame as a msgpack dict, and leaves the
host unless the decoder and all its TCP clients live in a private network namespace.
Neither can send several frames in one write. A CiA 402 master does exactly that every
tick (a drive's RPDOs, then SYNC; the drives answer a SYNC with one TPDO each), so this
bus adds :meth:`LinkBus.send_many` (one ``sendall`` for a batch) and reads whatever has
arrived in one ``recv``; everything else is plain python-can ``BusABC``, used through
:func:`open_bus` by the master, the rack and the benchmarks alike.

Layout (like python-can-remote's, which it replaces as the default): the drive process
*hosts* the bus on a loopback TCP port (:class:`LinkHostBus`, the rack's own bus, no
thread of its own: its receive runs in the rack's Notifier thread); the master and any
observer connect as clients (:class:`LinkBus`). A frame from a client reaches the host's
rack and every other client (never its sender); a frame the host sends reaches every
client. Each client may give filters (python-can's ``can_filters``), applied by the host
before a frame crosses to it. Frames are stamped (``Message.timestamp``, ``time.time()``)
where they reach the host, so an observer sees the bus time as the drives saw it.

Wire: after a one-line hello (``GBLINK1 <json filters>`` → ``GBLINK1 OK``), a TCP stream
of records: header ``<dIBB`` (timestamp, arbitration id, data length, flags) then the
data bytes. Only 127.0.0.1 is ever bound or dialled: the bus carries STOP.
"""

from __future__ import annotations

import contextlib
import json
import logging
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Iterable, Sequence
from typing import Any

import can

log = logging.getLogger(__name__)

INTERFACE = "gblink"
"""The interface name :func:`open_bus` understands (beside every python-can one)."""

LOOPBACK = "127.0.0.1"
HELLO = b"GBLINK1"
_RECORD = struct.Struct("<dIBB")
_HEAD = _RECORD.size
_EXTENDED, _REMOTE, _ERROR, _FD, _BRS, _ESI = 1, 2, 4, 8, 16, 32
_READ = 1 << 16
_CLIENT_SEND_TIMEOUT = 0.5
"""s a host waits on a client that reads no more before dropping it (never the drives)."""


def parse_channel(channel: str) -> tuple[str, int]:
    """``127.0.0.1:PORT`` → (host, port); ValueError for any other address."""
    host, sep, port = str(channel).rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"gblink channel {channel!r}: expected 127.0.0.1:PORT")
    if host != LOOPBACK:
        raise ValueError(f"gblink channel {channel!r}: the drive bus is on loopback only "
                         f"({LOOPBACK}), not {host or 'any address'}")
    return host, int(port)


def channel_for(port: int) -> str:
    return f"{LOOPBACK}:{port}"


def pack(msg: can.Message, timestamp: float | None = None) -> bytes:
    """One record: header and data."""
    flags = 0
    if msg.is_extended_id:
        flags |= _EXTENDED
    if msg.is_remote_frame:
        flags |= _REMOTE
    if msg.is_error_frame:
        flags |= _ERROR
    if msg.is_fd:
        flags |= _FD | (_BRS if msg.bitrate_switch else 0) | (
            _ESI if msg.error_state_indicator else 0)
    data = bytes(msg.data)
    length = msg.dlc if msg.is_remote_frame else len(data)
    return _RECORD.pack(msg.timestamp if timestamp is None else timestamp,
                        msg.arbitration_id, length, flags) + data


def _message(stamp: float, aid: int, length: int, flags: int, data: bytes) -> can.Message:
    if not flags:
        return can.Message(timestamp=stamp, arbitration_id=aid, is_extended_id=False,
                           data=data, check=False)
    remote = bool(flags & _REMOTE)
    return can.Message(timestamp=stamp, arbitration_id=aid,
                       is_extended_id=bool(flags & _EXTENDED), is_remote_frame=remote,
                       is_error_frame=bool(flags & _ERROR), is_fd=bool(flags & _FD),
                       bitrate_switch=bool(flags & _BRS),
                       error_state_indicator=bool(flags & _ESI),
                       dlc=length, data=b"" if remote else data, check=False)


class _Stream:
    """Records out of a byte stream: feed what ``recv`` returned, take whole records."""

    def __init__(self) -> None:
        self._buf = b""

    def records(self, chunk: bytes) -> list[tuple[float, int, int, int, bytes, bytes]]:
        """(stamp, id, length, flags, data, raw record) for each whole record so far."""
        buf = self._buf + chunk if self._buf else chunk
        out = []
        pos, end = 0, len(buf)
        unpack = _RECORD.unpack_from
        while end - pos >= _HEAD:
            stamp, aid, length, flags = unpack(buf, pos)
            size = _HEAD + (0 if flags & _REMOTE else length)
            if end - pos < size:
                break
            out.append((stamp, aid, length, flags, buf[pos + _HEAD:pos + size],
                        buf[pos:pos + size]))
            pos += size
        self._buf = buf[pos:]
        return out


def _hello_line(filters: can.typechecking.CanFilters | None) -> bytes:
    spec = [{"can_id": int(f["can_id"]), "can_mask": int(f["can_mask"]),
             "extended": f.get("extended")} for f in (filters or ())]
    return HELLO + b" " + json.dumps(spec).encode() + b"\n"


def _matches(filters: list[dict[str, Any]], aid: int, flags: int) -> bool:
    if not filters:
        return True
    extended = bool(flags & _EXTENDED)
    for f in filters:
        if f["extended"] is not None and f["extended"] != extended:
            continue
        if (aid ^ f["can_id"]) & f["can_mask"] == 0:
            return True
    return False


def send_frames(bus: can.BusABC, messages: Sequence[can.Message]) -> None:
    """Send ``messages`` in order: in one write where the bus can (:class:`LinkBus`,
    :class:`LinkHostBus`), else one ``send`` each."""
    many = getattr(bus, "send_many", None)
    if many is not None:
        many(messages)
        return
    for msg in messages:
        bus.send(msg)


class LinkBus(can.BusABC):
    """A client of a gblink bus hosted on ``127.0.0.1:PORT`` (the drive process).

    ``can_filters`` are applied by the host (frames left out never cross).
    ``receive_own_messages``: what this bus sends is also received by it (for a log).
    A closed connection makes :meth:`recv` raise ``can.CanOperationError`` and
    :meth:`send` raise ``OSError``; open a new bus to reconnect."""

    def __init__(self, channel: str, can_filters: can.typechecking.CanFilters | None = None,
                 *, receive_own_messages: bool = False, connect_timeout: float = 2.0,
                 **kwargs: object) -> None:
        address = parse_channel(channel)
        try:
            sock = socket.create_connection(address, timeout=connect_timeout)
        except OSError as exc:
            raise can.CanInitializationError(
                f"gblink: cannot connect to the drive bus on {channel}: {exc}") from exc
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.sendall(_hello_line(can_filters))
            reply = b""
            while b"\n" not in reply and len(reply) < 256:
                part = sock.recv(4096)
                if not part:
                    break
                reply += part
            line, _, rest = reply.partition(b"\n")  # records may follow in the same read
            if line.strip() != HELLO + b" OK":
                raise can.CanInitializationError(
                    f"gblink: {channel} is not a gblink drive bus (answered {line[:40]!r})")
            sock.settimeout(None)
        except (OSError, can.CanInitializationError) as exc:
            sock.close()
            if isinstance(exc, can.CanInitializationError):
                raise
            raise can.CanInitializationError(f"gblink: hello to {channel} failed: {exc}") \
                from exc
        self._sock = sock
        self._stream = _Stream()
        self._pending: deque[can.Message] = deque(
            _message(*r[:5]) for r in self._stream.records(rest))
        self._send_lock = threading.Lock()
        self._own = receive_own_messages
        self.channel = channel
        self.channel_info = f"gblink client of {channel}"
        super().__init__(channel, can_filters=can_filters, **kwargs)

    def fileno(self) -> int:
        return self._sock.fileno()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame: one already read is handed out at once (the host applied the
        filters), without ``BusABC.recv``'s per-frame clock reads and logging call (18
        frames a tick: a tenth of the master's receive cost)."""
        pending = self._pending
        if pending:
            return pending.popleft()
        return super().recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.send_many((msg,))

    def send_many(self, messages: Iterable[can.Message]) -> None:
        """Send every message in one write (a tick's RPDOs, STOP's disables)."""
        now = time.time()
        data = b"".join(pack(m, now) for m in messages)
        with self._send_lock:
            self._sock.sendall(data)
        if self._own:
            for stamp, aid, length, flags, payload, _ in _Stream().records(data):
                self._pending.append(_message(stamp, aid, length, flags, payload))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        pending = self._pending
        if pending:
            return pending.popleft(), False
        try:
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if not ready:
                return None, False
            chunk = self._sock.recv(_READ)
        except (OSError, ValueError) as exc:
            raise can.CanOperationError(f"gblink: drive bus {self.channel} lost: {exc}") \
                from exc
        if not chunk:
            raise can.CanOperationError(f"gblink: drive bus {self.channel} closed by its host")
        for stamp, aid, length, flags, data, _ in self._stream.records(chunk):
            pending.append(_message(stamp, aid, length, flags, data))
        if pending:
            return pending.popleft(), False
        return None, False

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        self._sock.close()


class _Client:
    __slots__ = ("sock", "stream", "filters", "name", "hello")

    def __init__(self, sock: socket.socket, name: str) -> None:
        self.sock, self.name = sock, name
        self.stream = _Stream()
        self.filters: list[dict[str, Any]] = []
        self.hello = b""  # until the hello line is complete


class LinkHostBus(can.BusABC):
    """The host of a gblink bus (the drive process's rack): listens on ``127.0.0.1:PORT``.

    Its :meth:`recv` (called by one thread, the rack's Notifier) accepts clients, reads
    them, forwards each client's frames to the other clients and returns them here.
    :meth:`send` / :meth:`send_many` (any thread) write to every client. A client that
    stops reading for :data:`_CLIENT_SEND_TIMEOUT` s is dropped, never waited on."""

    def __init__(self, channel: str, can_filters: can.typechecking.CanFilters | None = None,
                 **kwargs: object) -> None:
        host, port = parse_channel(channel)
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((host, port))
            listener.listen(8)
        except OSError as exc:
            listener.close()
            raise can.CanInitializationError(
                f"gblink: cannot host the drive bus on {channel}: {exc}") from exc
        self._listener = listener
        self._clients: list[_Client] = []
        self._write_lock = threading.Lock()
        self._pending: deque[can.Message] = deque()
        self._receiver: int | None = None  # the thread that calls recv
        self._outbox: list[can.Message] = []  # its sends while it still holds frames
        self.channel = channel
        self.channel_info = f"gblink host on {channel}"
        super().__init__(channel, can_filters=can_filters, **kwargs)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """As :meth:`LinkBus.recv`: a frame already read is handed out at once (the
        host's own ``can_filters``, if any, still apply)."""
        pending = self._pending
        if pending and self._filters is None:
            self._receiver = threading.get_ident()
            return pending.popleft()
        return super().recv(timeout)

    @property
    def clients(self) -> int:
        """Clients connected (and greeted)."""
        return sum(1 for c in self._clients if c.hello is None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.send_many((msg,))

    def send_many(self, messages: Iterable[can.Message]) -> None:
        """Write to every client. Sent by the receiving thread while frames it has read are
        still to be handed out (STOP's 18 disables came in one write): kept, and written
        in one go when it asks for the next frame and none is left, so the answers to one
        write leave in one write too, in order."""
        if self._pending and threading.get_ident() == self._receiver:
            self._outbox.extend(messages)
            return
        with self._write_lock:
            if self._outbox:
                messages = [*self._outbox, *messages]
                self._outbox = []
            self._write_all(messages)

    def _flush(self) -> None:
        with self._write_lock:
            messages, self._outbox = self._outbox, []
            if messages:
                self._write_all(messages)

    def _write_all(self, messages: Iterable[can.Message]) -> None:
        """Under _write_lock."""
        now = time.time()
        records = [(m.arbitration_id, 1 if m.is_extended_id else 0, pack(m, now))
                   for m in messages]
        for client in list(self._clients):
            if client.hello is not None:
                continue
            data = b"".join(r for aid, flags, r in records
                            if _matches(client.filters, aid, flags))
            if data:
                self._write(client, data)

    def _write(self, client: _Client, data: bytes) -> None:
        """Under _write_lock."""
        try:
            client.sock.sendall(data)
        except OSError as exc:
            log.info("gblink host %s: client %s dropped: %s", self.channel, client.name, exc)
            self._drop(client)

    def _drop(self, client: _Client) -> None:
        with contextlib.suppress(ValueError):
            self._clients.remove(client)
        client.sock.close()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._receiver = threading.get_ident()
        pending = self._pending
        if pending:
            return pending.popleft(), False
        if self._outbox:
            self._flush()
        socks = [self._listener, *(c.sock for c in self._clients)]
        try:
            ready, _, _ = select.select(socks, [], [], timeout)
        except (OSError, ValueError):  # a client closed meanwhile: look again
            self._clients = [c for c in self._clients if c.sock.fileno() >= 0]
            return None, False
        for sock in ready:
            if sock is self._listener:
                self._accept()
                continue
            client = next((c for c in self._clients if c.sock is sock), None)
            if client is not None:
                self._read(client)
        if pending:
            return pending.popleft(), False
        return None, False

    def _accept(self) -> None:
        try:
            sock, peer = self._listener.accept()
        except OSError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(_CLIENT_SEND_TIMEOUT)
        with self._write_lock:
            self._clients.append(_Client(sock, f"{peer[0]}:{peer[1]}"))

    def _read(self, client: _Client) -> None:
        try:
            chunk = client.sock.recv(_READ)
        except OSError:
            chunk = b""
        if not chunk:
            log.info("gblink host %s: client %s gone", self.channel, client.name)
            with self._write_lock:
                self._drop(client)
            return
        if client.hello is not None:
            chunk = self._greet(client, chunk)
            if not chunk:
                return
        records = client.stream.records(chunk)
        if not records:
            return
        now = time.time()
        stamp_record = _RECORD.pack
        out: list[tuple[int, int, bytes]] = []
        for _, aid, length, flags, data, _raw in records:
            self._pending.append(_message(now, aid, length, flags, data))
            out.append((aid, flags, stamp_record(now, aid, length, flags) + data))
        with self._write_lock:
            for other in list(self._clients):
                if other is client or other.hello is not None:
                    continue
                data = b"".join(r for aid, flags, r in out
                                if _matches(other.filters, aid, flags))
                if data:
                    self._write(other, data)

    def _greet(self, client: _Client, chunk: bytes) -> bytes:
        """Take the hello line; returns what follows it (records), b"" until it is whole."""
        buf = (client.hello or b"") + chunk
        line, sep, rest = buf.partition(b"\n")
        if not sep:
            if len(buf) > 4096:
                self._refuse(client, "hello line too long")
            else:
                client.hello = buf
            return b""
        word, _, spec = line.partition(b" ")
        try:
            if word != HELLO:
                raise ValueError(f"not a gblink hello: {line[:40]!r}")
            filters = json.loads(spec or b"[]")
            client.filters = [{"can_id": int(f["can_id"]), "can_mask": int(f["can_mask"]),
                               "extended": f.get("extended")} for f in filters]
        except (ValueError, TypeError, KeyError) as exc:
            self._refuse(client, str(exc))
            return b""
        with self._write_lock:
            try:
                client.sock.sendall(HELLO + b" OK\n")
            except OSError:
                self._drop(client)
                return b""
            client.hello = None
        log.info("gblink host %s: client %s connected", self.channel, client.name)
        return rest

    def _refuse(self, client: _Client, why: str) -> None:
        log.warning("gblink host %s: client %s refused: %s", self.channel, client.name, why)
        with self._write_lock:
            self._drop(client)

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        with self._write_lock:
            for client in self._clients:
                with contextlib.suppress(OSError):
                    client.sock.shutdown(socket.SHUT_RDWR)
                client.sock.close()
            self._clients = []
        self._listener.close()


def open_bus(interface: str, channel: str, **kwargs: Any) -> can.BusABC:
    """``can.Bus(interface=…, channel=…)``, plus ``gblink``: a client
    (:class:`LinkBus`), or the host with ``serve=True`` (:class:`LinkHostBus`)."""
    if interface == INTERFACE:
        serve = bool(kwargs.pop("serve", False))
        return (LinkHostBus if serve else LinkBus)(channel, **kwargs)
    return can.Bus(interface=interface, channel=channel, **kwargs)
