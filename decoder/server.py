"""The decoder's TCP server: a thin asyncio layer over the protocol, sessions and the robot.

Two tasks per connection. The *reader* reads bytes, frames them into lines
(:class:`~decoder.protocol.LineFramer`) and parses each at once; the *worker* takes
the parsed requests in order, lets the :class:`~decoder.session.Session` admit each
and the :class:`Dispatcher` execute it (a MOVE or primitive is planned off the loop,
10-60 ms), and writes the replies in that order.

STOP and HALT never wait in that queue (DESIGN.md §5). The reader acts on them the
moment their line is framed, on whatever connection, while the worker of that or any
other connection may be planning:

- the robot is stopped (drives off) or halted at once, from the reader;
- requests still waiting in any connection's queue that would move the robot (JOG,
  MOVE, GRIP, the primitives; for STOP also ENABLE) are answered ``ERR STATE``
  "cancelled by STOP" in their order: they were sent before it, and a HALT or STOP
  overrides what came before it;
- a plan being computed when the STOP or HALT came is discarded when it finishes
  (``ERR STATE``), never started (:attr:`Robot.epoch <decoder.robot.Robot.epoch>`);
- STOP is answered ``OK drives=disabled`` once every drive has reported a disabled
  state on the bus, or ``ERR INTERNAL`` naming each drive that did not within
  :attr:`ServerLimits.stop_confirm_s`, with a ``* FAULT reason=stop_unconfirmed`` event.

So replies to STOP, HALT and what they cancel may overtake the reply of the request
being executed; every reply carries its request's seq. Events from the servo and bus
threads come in through ``loop.call_soon_threadsafe`` and go out to every greeted
session.

Limits (DESIGN.md §8), all constructor arguments of :class:`ServerLimits`:
line length (512 B → ``ERR TOO_LONG`` and close), connections (16), a
per-connection rate (``ERR RATE``; STOP is never rate limited), a slow reader
whose unsent output passes ``max_write_buffer`` is dropped, and the control
owner's watchdog (silent beyond ``watchdog_s`` while an arm jogs (plans are bounded
and run to their end), or gone while anything moves → HALT and ``* WATCHDOG``).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from decoder import protocol as p
from decoder.robot import Robot, RobotError
from decoder.session import Ownership, RateLimiter, Session

log = logging.getLogger("gesture_bridge.decoder")

DEFAULT_PORT = 5005

_CANCELLED_BY_HALT = (p.Jog, p.Move, p.Grip, p.Primitive)
_CANCELLED_BY_STOP = (*_CANCELLED_BY_HALT, p.Enable)


@dataclass(frozen=True)
class ServerLimits:
    """Bounds on what clients may cost the decoder; defaults and why."""

    max_connections: int = 16
    """More would only be abuse: one owner, a few monitors, a benchmark's 8 clients."""
    rate: float = 500.0
    """Requests per second per connection, sustained (token bucket)."""
    burst: float = 200.0
    max_write_buffer: int = 256 * 1024
    """A reader this far behind (bytes not yet sent) is dropped, never waited for."""
    watchdog_s: float = 0.5
    """Control owner silence (any request, PING included) that halts a moving robot."""
    stop_confirm_s: float = 0.5
    """Seconds STOP's reply waits for every drive to report disabled before it answers
    ``ERR INTERNAL`` naming those that did not. A CiA 402 drive answers "disable voltage"
    within a cycle or two (a few ms); the bound is wide so that a loaded host's late
    frames are not reported as a faulty drive, and longer than the heartbeat consumer's
    0.3 s, so a drive that is gone is reported as lost too."""
    max_queue: int = 256
    """Requests (and replies to send in their place) that may wait on one connection
    behind the one being executed: beyond, ``ERR BUSY``. Above ``burst``, so a burst is
    answered by the rate limiter; a 4 KiB read holds up to ~800 short lines."""


class Dispatcher:
    """Executes admitted requests on the robot and builds their replies."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot

    async def execute(self, req: p.Request, session: Session) -> p.Ok | p.Err:
        try:
            return await self._execute(req, session)
        except RobotError as e:
            return p.Err(req.seq, e.code, e.message)

    async def _execute(self, req: p.Request, session: Session) -> p.Ok | p.Err:
        robot = self.robot
        ok = p.Ok
        match req:
            case p.Ping():
                return ok(req.seq, (("t", f"{time.monotonic():.6f}"),))
            case p.Jog():
                frame = req.frame if req.frame is not None else session.frame
                ttl = req.ttl if req.ttl is not None else robot.config.default_jog_ttl
                robot.jog(req.arm, req.axis, frame, req.speed, ttl)
                return ok(req.seq)
            # STOP and HALT are acted on by the server as they are framed (preempt()).
            case p.Enable():
                await asyncio.to_thread(robot.enable)
                return ok(req.seq, (("drives", "enabled"),))
            case p.Speed():
                if req.value is not None:
                    robot.set_speed(req.value)
                return ok(req.seq, (("speed", f"{robot.speed:g}"),))
            case p.Frame():
                if req.pose is not None:
                    robot.define_frame(req.name, req.pose)
                elif req.name not in ("base", "tool") and req.name not in robot.frames:
                    return p.Err(req.seq, p.ErrorCode.BAD_ARG,
                                 f"FRAME: unknown frame {req.name!r} (known: "
                                 f"{'|'.join(['base', 'tool', *robot.frames])}); define it "
                                 f"with FRAME {req.name} x y z [qx qy qz qw]")
                session.frame = req.name
                return ok(req.seq, (("frame", req.name),))
            case p.Subscribe():
                rate = min(req.rate, 1.0 / robot.period)
                session.state_rate = rate
                return ok(req.seq, (("topic", req.topic), ("rate", f"{rate:g}")))
            case p.State():
                return ok(req.seq, state_fields(robot))
            case p.Quit():
                return ok(req.seq, (("bye", "1"),))
            case p.Move() | p.Grip() | p.Primitive():
                epoch = robot.epoch  # a STOP or HALT during planning voids the plan
                plan = await asyncio.to_thread(robot.plan, req)
                motion_id = robot.run_plan(plan, req.seq, epoch=epoch)
                return ok(req.seq, (("motion", motion_id), ("duration", f"{plan.duration:.3f}")))
        return p.Err(req.seq, p.ErrorCode.INTERNAL, f"{req.VERB} is not implemented")


def _floats(values: tuple[float, ...], digits: int = 6) -> str:
    return ",".join(f"{v:.{digits}f}" for v in values)


def state_fields(robot: Robot) -> p.Fields:
    """``STATE`` reply fields: mode, drives, speed, and per arm tcp and q (from the drives)."""
    snap = robot.snapshot()
    fields: list[tuple[str, str]] = [("mode", snap.mode), ("drives", snap.drives),
                                     ("speed", f"{snap.speed:g}")]
    for name, arm in snap.arms.items():
        fields.append((f"{name}.tcp", _floats(arm.tcp)))
        fields.append((f"{name}.q", _floats(arm.q)))
    for name, q in snap.grippers.items():
        fields.append((f"{name}.grip", _floats(q)))
    return tuple(fields)


_END = p.Err(None, p.ErrorCode.INTERNAL, "end of stream")
"""Queued by the reader at end of stream: the worker stops after the lines before it."""


class Connection:
    """One client: its session, its stream writer, its queue of parsed requests (with
    replies to send in their place), and its worker and subscription tasks."""

    def __init__(self, server: DecoderServer, session: Session,
                 writer: asyncio.StreamWriter) -> None:
        self.server = server
        self.session = session
        self.writer = writer
        self.limiter = RateLimiter(server.limits.rate, server.limits.burst)
        self.queue: deque[p.Request | p.Err] = deque()
        self.queued = asyncio.Event()
        self.worker: asyncio.Task | None = None
        self.current: p.Request | None = None
        """The request the worker is executing (a plan being computed, say)."""
        self.state_task: asyncio.Task | None = None
        self.closed = False
        self.quitting = False
        """QUIT or a fatal line was framed: read no further lines."""

    def enqueue(self, item: p.Request | p.Err) -> None:
        if len(self.queue) >= self.server.limits.max_queue:
            seq = item.seq
            self.send(p.Err(seq, p.ErrorCode.BUSY, f"{len(self.queue)} requests are waiting "
                            "on this connection; wait for their replies"))
            return
        self.queue.append(item)
        self.queued.set()

    def cancel(self, kinds: tuple[type, ...], why: str) -> list[p.Err]:
        """Take every waiting request of these kinds out of the queue; their replies
        (``ERR STATE why``, in order) for the caller to send."""
        if not self.queue:
            return []
        keep: deque[p.Request | p.Err] = deque()
        cancelled = []
        for item in self.queue:
            if isinstance(item, kinds):
                cancelled.append(p.Err(item.seq, p.ErrorCode.STATE, f"{item.VERB}: {why}"))
            else:
                keep.append(item)
        self.queue = keep
        return cancelled

    def send(self, reply: p.Reply) -> None:
        if self.closed:
            return
        transport = self.writer.transport
        if transport.get_write_buffer_size() > self.server.limits.max_write_buffer:
            log.warning("session %d: slow reader, dropped", self.session.session_id)
            self.abort()
            return
        self.writer.write((p.format_reply(reply) + "\n").encode())

    def abort(self) -> None:
        self.closed = True
        self.writer.transport.abort()


def _send_all(cancelled: list[tuple[Connection, list[p.Err]]]) -> None:
    for conn, replies in cancelled:
        for reply in replies:
            conn.send(reply)


class DecoderServer:
    """The decoder daemon's network side; :meth:`start` binds, :meth:`close` shuts down."""

    def __init__(self, robot: Robot, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 token: str | None = None, limits: ServerLimits | None = None,
                 robot_name: str = "robot", clock: Callable[[], float] = time.monotonic) -> None:
        if token is None and host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(f"refusing to bind {host}: any bind other than loopback needs "
                             "--token (HELLO token=... is then required)")
        self.robot = robot
        self.host = host
        self.port = port
        self.token = token
        self.limits = limits or ServerLimits()
        self.clock = clock
        self.ownership = Ownership()
        self.dispatcher = Dispatcher(robot)
        self.robot_name = robot_name
        self.connections: dict[int, Connection] = {}
        self._ids = itertools.count(1)
        self._server: asyncio.base_events.Server | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._watchdog: asyncio.Task | None = None
        self._owner_seen = 0.0
        self._watchdog_fired = False
        self._last_drives = ""
        # STOP's wait for the drives' confirmation: its own thread, so planning (which
        # uses the loop's default executor) can never delay it.
        self._stop_waiter = ThreadPoolExecutor(max_workers=2, thread_name_prefix="stop-wait")
        self._stop_tasks: set[asyncio.Task] = set()

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.robot.on_event = self._event_from_thread
        self._server = await asyncio.start_server(self._serve, self.host, self.port,
                                                  limit=p.MAX_LINE * 4)
        sock = self._server.sockets[0]
        self.port = sock.getsockname()[1]
        self._last_drives = self._drives_state()
        self._watchdog = asyncio.create_task(self._watch())
        log.info("decoder listening on %s:%d", self.host, self.port)

    async def close(self) -> None:
        """Halt, switch the drives off, close every connection."""
        try:
            self.robot.stop()
        except RobotError as e:  # still close every connection
            log.warning("close: %s", e.message)
        if self._watchdog:
            self._watchdog.cancel()
        if self._server:
            self._server.close()
        for conn in list(self.connections.values()):
            conn.send(p.Event("SHUTDOWN"))
            conn.closed = True
            conn.writer.close()
        for task in list(self._stop_tasks):
            task.cancel()
        if self._server:
            await self._server.wait_closed()
        self._stop_waiter.shutdown(wait=False)

    # --- events --------------------------------------------------------------

    def _event_from_thread(self, name: str, fields: dict[str, str]) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(self.broadcast, p.Event(name, tuple(fields.items())))

    def broadcast(self, event: p.Event) -> None:
        """To every greeted session; motion PROGRESS only to those that SUBSCRIBE state."""
        progress = event.name == "PROGRESS"
        for conn in list(self.connections.values()):
            if conn.session.greeted and (not progress or conn.session.state_rate > 0):
                conn.send(event)

    async def _watch(self) -> None:
        """Watchdog of the control owner, and the aggregate drive state as events."""
        while True:
            await asyncio.sleep(0.02)
            owner = self.ownership.owner
            silent = self.clock() - self._owner_seen
            if owner is not None and silent > self.limits.watchdog_s and self.robot.is_jogging():
                if not self._watchdog_fired:
                    self._watchdog_fired = True
                    self.robot.halt()
                    self.broadcast(p.Event("WATCHDOG", (("session", str(owner)),
                                                        ("silent", f"{silent:.3f}"))))
            drives = self._drives_state()
            if drives != self._last_drives:
                self.broadcast(p.Event("DRIVES", (("state", drives),)))
                self._last_drives = drives

    def _drives_state(self) -> str:
        bus = self.robot.bus
        if bus.faults():
            return "fault"
        if bus.all_enabled():
            return "enabled"
        if bus.all_disabled():
            return "disabled"
        return "changing"

    # --- connections ---------------------------------------------------------

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """The reader of one connection: frame, parse, preempt or queue; never waits on
        the robot (only the worker does)."""
        peer = writer.get_extra_info("peername")
        peer_s = f"{peer[0]}:{peer[1]}" if peer else "?"
        if len(self.connections) >= self.limits.max_connections:
            writer.write((p.format_reply(p.Err(None, p.ErrorCode.BUSY,
                          f"too many connections (limit {self.limits.max_connections})"))
                          + "\n").encode())
            writer.close()
            return
        session = Session(next(self._ids), peer_s, token=self.token)
        conn = Connection(self, session, writer)
        self.connections[session.session_id] = conn
        conn.worker = asyncio.create_task(self._work(conn))
        framer = p.LineFramer()
        try:
            while not (conn.closed or conn.quitting):
                data = await reader.read(4096)
                if not data:
                    break
                for line in framer.feed(data):
                    if isinstance(line, p.TooLong):
                        conn.enqueue(p.Err(None, p.ErrorCode.TOO_LONG,
                                           f"line over {p.MAX_LINE} bytes; closing"))
                        conn.quitting = True
                    elif line.strip():
                        self._frame(conn, line)
                    if conn.quitting or conn.closed:
                        break
                # A full read buffer is many lines: let other connections' lines (a STOP)
                # in between chunks.
                await asyncio.sleep(0)
            if not conn.closed:  # answer what was sent before the end, in order
                conn.queue.append(_END)
                conn.queued.set()
                await conn.worker
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            self._drop(conn)
            try:
                await writer.drain()
            except (ConnectionError, RuntimeError):
                pass
            writer.close()

    def _frame(self, conn: Connection, line: bytes) -> None:
        """One framed line, in the reader: parse, rate-limit, then preempt or queue."""
        session = conn.session
        now = self.clock()
        try:
            req = p.parse_request(line)
        except p.ProtocolError as e:
            conn.enqueue(e.reply())
            if e.code is p.ErrorCode.TOO_LONG:
                conn.quitting = True
            return
        preempting = isinstance(req, (p.Stop, p.Halt))
        if not isinstance(req, p.Stop) and not conn.limiter.allow(now):
            conn.enqueue(p.Err(req.seq, p.ErrorCode.RATE,
                               f"over {self.limits.rate:g} requests/s; slow down"))
            return
        if session.is_owner:
            self._owner_seen = now
            self._watchdog_fired = False
        if preempting and session.admit(req) is None:
            self.preempt(conn, req)
            return
        conn.enqueue(req)
        if isinstance(req, p.Quit):
            conn.quitting = True

    def preempt(self, conn: Connection, req: p.Stop | p.Halt) -> None:
        """Act on a STOP or HALT now, ahead of everything queued or being planned."""
        stop = isinstance(req, p.Stop)
        why = f"cancelled by {req.VERB} from session {conn.session.session_id}"
        kinds = _CANCELLED_BY_STOP if stop else _CANCELLED_BY_HALT
        cancelled = [(other, other.cancel(kinds, why))
                     for other in list(self.connections.values())]
        if not stop:
            self.robot.halt()
            conn.send(p.Ok(req.seq))
            _send_all(cancelled)
            return
        try:
            self.robot.stop()
        except RobotError as e:
            conn.send(p.Err(req.seq, e.code, e.message))
            _send_all(cancelled)
            self.broadcast(p.Event("FAULT", (("reason", "stop_not_sent"),)))
            return
        task = asyncio.create_task(self._confirm_stop(conn, req, cancelled))
        self._stop_tasks.add(task)
        task.add_done_callback(self._stop_tasks.discard)

    async def _confirm_stop(self, conn: Connection, req: p.Stop,
                            cancelled: list[tuple[Connection, list[p.Err]]]) -> None:
        """STOP's reply once the drives confirm, then the replies of what it cancelled."""
        loop = asyncio.get_running_loop()
        on: list[str] | None = None
        try:
            on = await loop.run_in_executor(self._stop_waiter, self.robot.wait_disabled,
                                            self.limits.stop_confirm_s)
        finally:
            if on == []:
                conn.send(p.Ok(req.seq, (("drives", "disabled"),)))
            elif on:
                conn.send(p.Err(req.seq, p.ErrorCode.INTERNAL, f"STOP sent, but within "
                                f"{self.limits.stop_confirm_s:g} s not every drive reported "
                                "disabled: "
                                + "; ".join(on)))
            _send_all(cancelled)
        if not on:
            return
        nodes = ",".join(d.split()[1] for d in on)
        self.broadcast(p.Event("FAULT", (("reason", "stop_unconfirmed"), ("nodes", nodes))))

    async def _work(self, conn: Connection) -> None:
        """The worker of one connection: its requests in order, one at a time."""
        while not conn.closed:
            if not conn.queue:
                conn.queued.clear()
                await conn.queued.wait()
                continue
            item = conn.queue.popleft()
            if item is _END:
                return
            if isinstance(item, p.Err):
                conn.send(item)
                if item.code is p.ErrorCode.TOO_LONG:
                    return
                continue
            conn.current = item
            try:
                if await self._handle(conn, item):
                    return
            finally:
                conn.current = None

    async def _handle(self, conn: Connection, req: p.Request) -> bool:
        """Execute one admitted request in its turn; True when the connection must close."""
        session = conn.session
        refusal = session.admit(req)
        if refusal is not None:
            conn.send(refusal)
            return False
        if isinstance(req, (p.Stop, p.Halt)):  # queued only when it was not admitted then
            self.preempt(conn, req)
            return False
        if isinstance(req, p.Hello):
            err = session.hello(req, self.ownership)
            if err is not None:
                conn.send(err)
                return False
            if session.is_owner:
                self._owner_seen = self.clock()
                self._watchdog_fired = False
            conn.send(p.Ok(req.seq, (
                ("proto", str(p.PROTOCOL_VERSION)), ("session", str(session.session_id)),
                ("role", session.state.value), ("robot", self.robot_name),
                ("arms", ",".join(self.robot.arm_names)),
            )))
            return False
        reply = await self.dispatcher.execute(req, session)
        conn.send(reply)
        if isinstance(req, p.Subscribe):
            self._restart_state_stream(conn)
        return isinstance(req, p.Quit)

    def _restart_state_stream(self, conn: Connection) -> None:
        if conn.state_task is not None:
            conn.state_task.cancel()
            conn.state_task = None
        if conn.session.state_rate > 0:
            conn.state_task = asyncio.create_task(self._stream_state(conn))

    async def _stream_state(self, conn: Connection) -> None:
        period = 1.0 / conn.session.state_rate
        next_t = self.clock()
        while not conn.closed:
            conn.send(p.Event("STATE", state_fields(self.robot)))
            next_t += period
            await asyncio.sleep(max(0.0, next_t - self.clock()))

    def _drop(self, conn: Connection) -> None:
        conn.closed = True
        if conn.worker is not None and not conn.worker.done():
            conn.worker.cancel()  # a plan it awaits is discarded: run_plan is never called
        if conn.state_task is not None:
            conn.state_task.cancel()
        self.connections.pop(conn.session.session_id, None)
        if conn.session.close(self.ownership) and self.robot.is_moving():
            self.robot.halt()
            self.broadcast(p.Event("WATCHDOG", (("session", str(conn.session.session_id)),
                                                ("reason", "disconnected"))))
