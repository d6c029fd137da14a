"""The controller's TCP link to the decoder: seq numbers, pipelining, timeouts, heartbeat,
reconnect.

A thin asyncio layer over :mod:`decoder.protocol` (the one module of the decoder
the controller may import): requests are validated and formatted with the same
code the server parses them with, and replies parsed with the same code it
formats them with.

- Every request gets a sequence number; any number may be in flight
  (pipelining); the reply with the same number completes it; past
  ``timeout`` it fails with :class:`LinkTimeout` (and the link is assumed dead
  and re-established, since the decoder answers every line). The replies the
  decoder may hold by design get their bound on top, as its HELLO states them
  (``enable_s``: ENABLE waits for the drives; ``stop_s``: STOP for their
  confirmation; ``plan_s``: MOVE, GRIP and the primitives for their plan); a request
  is never given up on before one pipelined ahead of it (the replies come in order)
  nor before a STOP sent meanwhile (it answers what it cancels after it). A busy host
  that answers late is then not taken for a dead decoder.
- A ``PING`` goes out when nothing else was sent for ``heartbeat`` seconds, so
  the decoder's watchdog halts the robot only when this process is gone or stuck.
- When the connection drops, the link reconnects with exponential backoff and
  bumps :attr:`DecoderLink.generation`. The controller uses that to allow no
  motion after a reconnect until a fresh gesture begins.
- STOP and HALT are never queued behind anything this link holds: a request is
  written at once while the socket takes it; once it does not (the decoder reads
  slower than we write), later requests wait in the link's own outbox, and a STOP
  or HALT is written ahead of all of them (DESIGN.md §5).
- Every round trip is measured (``rtt``: written → OK read, DESIGN.md §7) into
  :attr:`DecoderLink.rtts`.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import itertools
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from decoder import protocol as p
from gesture_bridge.errors import GestureBridgeError

log = logging.getLogger("gesture_bridge.link")


class LinkError(GestureBridgeError):
    """The decoder could not be reached or answered nonsense."""


class LinkTimeout(LinkError):
    """No reply within the per-request timeout."""


@dataclass(frozen=True)
class RoundTrip:
    verb: str
    seq: int
    sent_ns: int
    rtt_ns: int
    ok: bool


class DecoderLink:
    """Client side of protocol v1.

    Args:
        host, port: where the decoder listens.
        role: ``control`` (motion owner) or ``monitor``.
        token: shared secret, when the decoder requires one.
        timeout: seconds a request may wait for its reply (0.5 s: 1000× the
            loopback rtt, yet well inside a person's reaction time).
        heartbeat: idle seconds before a PING (0.2 s: well inside the decoder's
            0.5 s watchdog).
        backoff: first and longest reconnect delay, seconds, doubling between.
        on_event: called with every ``* EVENT`` line from the decoder.
        on_status: called with a one-line human-readable status on every
            connection change (the controller prints it as feedback).
        on_connect: called with :attr:`generation` after every successful HELLO.
        on_disconnect: called when an established session is lost.
    """

    def __init__(self, host: str, port: int, *, role: str = "control",
                 token: str | None = None, timeout: float = 0.5, heartbeat: float = 0.2,
                 backoff: tuple[float, float] = (0.05, 2.0),
                 on_event: Callable[[p.Event], None] | None = None,
                 on_status: Callable[[str], None] | None = None,
                 on_connect: Callable[[int], None] | None = None,
                 on_disconnect: Callable[[], None] | None = None,
                 keep_rtts: int = 100_000) -> None:
        self.host, self.port = host, port
        self.role, self.token = role, token
        self.timeout, self.heartbeat, self.backoff = timeout, heartbeat, backoff
        self.on_event = on_event or (lambda e: None)
        self.on_status = on_status or (lambda s: None)
        self.on_connect = on_connect or (lambda g: None)
        self.on_disconnect = on_disconnect or (lambda: None)
        self.rtts: deque[RoundTrip] = deque(maxlen=keep_rtts)
        self.generation = 0
        """Incremented on every (re)connection; 1 after the first."""
        self.connected = asyncio.Event()
        self._seq = itertools.count(1)
        self._pending: dict[int, tuple[asyncio.Future, str, int, float]] = {}
        """seq → (future, verb, sent (monotonic ns), due (loop time))."""
        self._last: tuple[int, float] = (0, 0.0)
        """(seq, due) of the last request sent that is answered in order: a later one is not
        given up on before it while it is pending (its due is the latest of those pending,
        since each is at least its predecessor's)."""
        self._stop_due = 0.0
        """The due time of the last STOP sent: nothing pending is given up on before it."""
        self._writer: asyncio.StreamWriter | None = None
        self._tasks: list[asyncio.Task] = []
        self._closing = False
        self._last_send = 0.0
        self._outbox: deque[bytes] = deque()
        """Lines waiting for the socket to take them (never a STOP or HALT)."""
        self._flusher: asyncio.Task | None = None
        self.session_info: dict[str, str] = {}

    # --- life cycle -----------------------------------------------------------------

    async def start(self, *, wait: float | None = 5.0) -> None:
        """Start connecting (and reconnecting); wait up to ``wait`` s for the first session."""
        self._tasks.append(asyncio.create_task(self._run(), name="link"))
        if wait is not None:
            try:
                await asyncio.wait_for(self.connected.wait(), wait)
            except TimeoutError:
                raise LinkError(f"decoder at {self.host}:{self.port} not reachable "
                                f"within {wait:g} s") from None

    async def close(self) -> None:
        self._closing = True
        if self._writer is not None and self.connected.is_set():
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.request("QUIT"), 0.5)
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        self._drop_connection("closed")

    # --- requests -------------------------------------------------------------------

    def send(self, request: p.Request | str) -> asyncio.Future:
        """Write one request now and return the future of its reply (pipelined).

        ``request`` may be a line as a vocabulary binds it (``"JOG arm=left axis=+x"``):
        it is parsed first, so a bad command fails here with ProtocolError and never
        reaches the decoder. The future resolves to :class:`~decoder.protocol.Ok` or
        :class:`~decoder.protocol.Err`, or fails with :class:`LinkError`.
        """
        req = p.parse_request(request) if isinstance(request, str) else request
        loop = asyncio.get_running_loop()
        fut: asyncio.Future = loop.create_future()
        if self._writer is None or not (self.connected.is_set() or isinstance(req, p.Hello)):
            fut.set_exception(LinkError("not connected to the decoder"))
            return fut
        seq = next(self._seq)
        line = p.format_request(_with_seq(req, seq)) + "\n"
        sent = time.monotonic_ns()
        urgent = isinstance(req, (p.Stop, p.Halt))
        due = loop.time() + self.timeout + self._held_by_design(req)
        if not urgent:  # its reply comes after those of the requests still ahead of it
            last_seq, last_due = self._last
            if last_seq in self._pending:
                due = max(due, last_due)
            self._last = (seq, due)
        if isinstance(req, p.Stop):
            self._stop_due = max(self._stop_due, due)
        self._pending[seq] = (fut, req.VERB, sent, due)
        self._write(line.encode(), urgent=urgent)
        self._last_send = time.monotonic()
        loop.call_at(due, self._expire, seq)
        return fut

    def _held_by_design(self, req: p.Request) -> float:
        """Seconds the decoder may hold this request's reply by design, as its HELLO said."""
        key = ("enable_s" if isinstance(req, p.Enable) else "stop_s" if isinstance(req, p.Stop)
               else "plan_s" if isinstance(req, (p.Move, p.Grip, p.Primitive)) else None)
        try:
            return max(0.0, float(self.session_info.get(key, 0.0))) if key else 0.0
        except ValueError:
            return 0.0

    def _write(self, data: bytes, *, urgent: bool) -> None:
        """Write now if the socket takes it (or if urgent), else queue behind the outbox."""
        writer = self._writer
        assert writer is not None
        if urgent or not (self._outbox or writer.transport.get_write_buffer_size()):
            writer.write(data)
            return
        self._outbox.append(data)
        if self._flusher is None or self._flusher.done():
            self._flusher = asyncio.create_task(self._flush(writer), name="link-flush")

    async def _flush(self, writer: asyncio.StreamWriter) -> None:
        """Hand the outbox to the socket one line at a time, as it drains."""
        try:
            while self._outbox and writer is self._writer:
                await writer.drain()  # with a high-water mark of 0: until the buffer is empty
                if writer is self._writer and self._outbox:
                    writer.write(self._outbox.popleft())
        except (ConnectionError, RuntimeError):
            pass

    async def request(self, request: p.Request | str) -> p.Ok | p.Err:
        """Send and await the reply."""
        return await self.send(request)

    def _expire(self, seq: int) -> None:
        entry = self._pending.get(seq)
        if entry is None:
            return
        fut, verb, sent, due = entry
        loop = asyncio.get_running_loop()
        if loop.time() < self._stop_due:  # a STOP sent since answers this after itself
            loop.call_at(self._stop_due, self._expire, seq)
            return
        del self._pending[seq]
        if not fut.done():
            allowed = due - sent / 1e9  # loop time is time.monotonic()
            fut.set_exception(LinkTimeout(f"{verb} seq={seq}: no reply within {allowed:.3g} s"))
        # A decoder that does not answer is as good as gone: reconnect.
        if self._writer is not None:
            self._writer.transport.abort()

    # --- connection -----------------------------------------------------------------

    async def _run(self) -> None:
        delay = self.backoff[0]
        while not self._closing:
            try:
                reader, writer = await asyncio.open_connection(self.host, self.port)
            except OSError as e:
                self.on_status(f"link: decoder {self.host}:{self.port} unreachable ({e.strerror}); "
                               f"retry in {delay:.2f} s")
                await asyncio.sleep(delay)
                delay = min(delay * 2, self.backoff[1])
                continue
            # Pause at any unsent byte: the outbox, not the transport, then holds the
            # backlog, and a STOP can be written ahead of it.
            writer.transport.set_write_buffer_limits(high=0)
            self._writer = writer
            reader_task = asyncio.create_task(self._read(reader))
            try:
                hello = p.Hello(role=self.role, token=self.token)
                reply = await asyncio.wait_for(self.send(hello), self.timeout * 4)
                if isinstance(reply, p.Err):
                    self.on_status(f"link: HELLO refused: {reply.code.value} {reply.message}")
                    writer.close()
                    await asyncio.sleep(delay)
                    delay = min(delay * 2, self.backoff[1])
                    continue
                self.session_info = dict(reply.fields)
                self.generation += 1
                self.connected.set()
                delay = self.backoff[0]
                self.on_status(f"link: connected to {self.session_info.get('robot', '?')} at "
                               f"{self.host}:{self.port} as {self.role} "
                               f"(session {self.session_info.get('session', '?')})")
                self.on_connect(self.generation)
                beat = asyncio.create_task(self._heartbeat())
                try:
                    await reader_task
                finally:
                    beat.cancel()
            except (LinkError, OSError, TimeoutError):
                pass
            finally:
                reader_task.cancel()
                self._drop_connection("connection lost")
            if not self._closing:
                self.on_status("link: connection to the decoder lost; "
                               f"reconnecting in {delay:.2f} s")
                await asyncio.sleep(delay)
                delay = min(delay * 2, self.backoff[1])

    def _drop_connection(self, why: str) -> None:
        was_connected = self.connected.is_set()
        self.connected.clear()
        self._last, self._stop_due = (0, 0.0), 0.0  # nothing of the old connection is awaited
        self._outbox.clear()  # stale: nothing is sent on a new connection unasked
        if self._writer is not None:
            self._writer.transport.abort()
            self._writer = None
        pending, self._pending = self._pending, {}
        for fut, verb, _, _ in pending.values():
            if not fut.done():
                fut.set_exception(LinkError(f"{verb}: {why}"))
        if was_connected and not self._closing:
            self.on_disconnect()

    async def _read(self, reader: asyncio.StreamReader) -> None:
        while True:
            line = await reader.readline()
            if not line:
                return
            now = time.monotonic_ns()
            try:
                reply = p.parse_reply(line)
            except p.ProtocolError as e:
                log.warning("unparsable line from decoder: %s", e)
                continue
            if isinstance(reply, p.Event):
                self.on_event(reply)
                continue
            entry = self._pending.pop(reply.seq, None) if reply.seq is not None else None
            if entry is None:
                log.warning("reply for unknown seq %s: %s", reply.seq, p.format_reply(reply))
                continue
            fut, verb, sent, _ = entry
            self.rtts.append(RoundTrip(verb, reply.seq, sent, now - sent, isinstance(reply, p.Ok)))
            if not fut.done():
                fut.set_result(reply)

    async def _heartbeat(self) -> None:
        while True:
            await asyncio.sleep(self.heartbeat / 2)
            if time.monotonic() - self._last_send >= self.heartbeat:
                fut = self.send(p.Ping())
                fut.add_done_callback(_swallow)


def _swallow(fut: asyncio.Future) -> None:
    if not fut.cancelled():
        fut.exception()


def _with_seq(req: p.Request, seq: int) -> p.Request:
    return dataclasses.replace(req, seq=seq)
