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
import contextlib
import itertools
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from decoder import protocol as p
from decoder.motion import gripper_open_width
from decoder.robot import Robot, RobotError
from decoder.session import Ownership, RateLimiter, Session, SessionState

log = logging.getLogger("gesture_bridge.decoder")


SLOW_REQUEST_S = 1.0
"""A request that takes longer than this (s) to execute is logged with the queue behind it."""

_CANCELLED_BY_HALT = (p.Jog, p.Servo, p.Move, p.Grip, p.Primitive)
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
    plan_s: float = 10.0
    """Seconds a MOVE, GRIP or primitive may take to plan before its reply: past it the
    reply is ``ERR BUSY`` (the decoder too loaded to plan it in time; nothing moves, and the
    plan is dropped when it ends). Planning takes 1–130 ms on an idle 2-core VM (Baxter's
    pour MOVE the longest) and seconds on a loaded one; HELLO's ``plan_s`` tells a client's
    reply timeout to allow it, as ``enable_s`` and ``stop_s`` do."""
    stop_inline_s: float = 0.003
    """How long the reader that framed a STOP waits, blocking the event loop, for the drives'
    confirmation before it hands the wait to a thread: a CiA 402 drive answers within a
    cycle (2 ms), so STOP's reply usually leaves without another turn of the loop, which
    under a flood of other connections is several milliseconds."""
    max_queue: int = 256
    """Requests (and replies to send in their place) that may wait on one connection
    behind the one being executed: beyond, ``ERR BUSY``. Above ``burst``, so a burst is
    answered by the rate limiter; a 4 KiB read holds up to ~800 short lines."""
    abuse_lines: int = 1000
    """Lines dropped over the rate in one burst before the connection is closed: two
    seconds of a client at twice the rate, or 30 ms of a flood at 38 000 lines/s."""
    lines_per_turn: int = 64
    """Lines one connection's reader frames before it lets the other connections run."""
    hello_timeout_s: float = 5.0
    """A connection that has not completed HELLO by then is closed: slots cannot be
    squatted by sockets that never speak."""
    max_auth_failures: int = 3
    """Wrong tokens on one connection before it is closed."""
    auth_delay_s: float = 0.5
    """Each wrong token's reply waits this long: with the close, about 6 guesses per
    second per connection (a 16-character token has ~10^31 values)."""
    max_overflow: int = 4
    """Connections past ``max_connections`` that are still read, for one line each: a
    STOP or HALT there is honoured and answered; anything else gets ``ERR BUSY``."""
    overflow_read_s: float = 1.0
    """How long an overflow connection has to send its line."""


MIN_TOKEN = 16
"""Shortest token the server accepts (characters): a short one is guessed, an empty one is
no token at all."""


class Dispatcher:
    """Executes admitted requests on the robot and builds their replies."""

    def __init__(self, robot: Robot, *, watchdog_s: float | None = None,
                 plan_s: float = ServerLimits.plan_s) -> None:
        self.robot = robot
        self.watchdog_s = watchdog_s
        """The owner's silence watchdog: a JOG whose ttl exceeds it is told so."""
        self.plan_s = plan_s
        """:attr:`ServerLimits.plan_s`."""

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
                if self.watchdog_s is not None and ttl > self.watchdog_s:
                    # The jog lives its ttl only while its owner keeps talking (PING).
                    return ok(req.seq, (("watchdog", f"{self.watchdog_s:g}"),))
                return ok(req.seq)
            case p.Servo():
                ttl = req.ttl if req.ttl is not None else robot.config.default_jog_ttl
                clamped, wrist_err = robot.servo_to(req.arm, req.xyz, req.quat, req.frame,
                                                    req.speed, ttl, grip=req.grip,
                                                    wrist=req.wrist)
                out: p.Fields = ()
                if clamped > 0.0:
                    out = (("clamped", "1"), ("err", f"{clamped:.4f}"))
                if wrist_err > 0.0:
                    out += (("wrist_clamped", "1"), ("wrist_err", f"{wrist_err:.4f}"))
                return ok(req.seq, out)
            # STOP and HALT are acted on by the server as they are framed (preempt()).
            case p.Enable():
                await asyncio.to_thread(robot.enable)
                return ok(req.seq, (("drives", "enabled"),))
            case p.Speed():
                if req.value is not None:
                    robot.set_speed(req.value)
                return ok(req.seq, (("speed", f"{robot.speed:g}"),))
            case p.FrameRequest():
                extra: p.Fields = ()
                if req.pose is not None:
                    qn = math.sqrt(sum(v * v for v in req.pose[3:]))
                    robot.define_frame(req.name, (*req.pose[:3], *(v / qn for v in req.pose[3:])))
                    if abs(qn - 1.0) > 1e-9:  # within the parser's 1e-3: normalized, said so
                        extra = (("qnorm", f"{qn:.6f}"), ("normalized", "1"))
                elif req.name not in ("base", "tool") and req.name not in robot.frames:
                    return p.Err(req.seq, p.ErrorCode.BAD_ARG,
                                 f"FRAME: unknown frame {req.name!r} (known: "
                                 f"{'|'.join(['base', 'tool', *robot.frames])}); define it "
                                 f"with FRAME {req.name} x y z [qx qy qz qw]")
                session.frame = req.name
                return ok(req.seq, (("frame", req.name), *extra))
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
                try:
                    plan = await asyncio.wait_for(asyncio.to_thread(robot.plan, req),
                                                  self.plan_s)
                except TimeoutError:   # the thread ends on its own; its plan is never run
                    return p.Err(req.seq, p.ErrorCode.BUSY,
                                 f"{req.VERB}: not planned within {self.plan_s:g} s (the "
                                 "decoder is loaded); nothing moved, send it again")
                motion_id = robot.run_plan(plan, req.seq, epoch=epoch)
                return ok(req.seq, (("motion", motion_id), ("duration", f"{plan.duration:.3f}")))
        return p.Err(req.seq, p.ErrorCode.INTERNAL, f"{req.VERB} is not implemented")


def _floats(values: tuple[float, ...], digits: int = 6) -> str:
    return ",".join(f"{v:.{digits}f}" for v in values)


_FIELDS_CACHE: list = [None, ()]
"""The last snapshot formatted, and its fields (a flood of STATE formats it once)."""


def state_fields(robot: Robot) -> p.Fields:
    """``STATE`` reply fields: mode, drives, speed, and per arm tcp and q (from the drives)."""
    snap = robot.snapshot()
    if _FIELDS_CACHE[0] is snap:
        return _FIELDS_CACHE[1]
    fields = _format_state(snap)
    _FIELDS_CACHE[0], _FIELDS_CACHE[1] = snap, fields
    return fields


def _grip_max(config) -> p.Fields:
    """HELLO's ``grip_max=ARM:M,...``: each gripper's full opening (m); none without one."""
    if not config.grippers:
        return ()
    return (("grip_max", ",".join(f"{a}:{gripper_open_width(config, a):.6g}"
                                  for a in config.grippers)),)


def _format_state(snap) -> p.Fields:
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
        self.dropped = 0
        """Lines dropped unanswered in the current over-rate burst (0: under the rate)."""
        self.hello_timer: asyncio.TimerHandle | None = None
        self.stops: set[asyncio.Task] = set()
        """STOP replies of this connection still waiting for the drives' confirmation."""

    async def settle_stops(self) -> None:
        """Wait for this connection's STOP replies (each bounded by ``stop_confirm_s``):
        a connection that closes right after a STOP (STOP then QUIT in one write) still
        gets its reply first."""
        if self.stops:
            await asyncio.gather(*self.stops, return_exceptions=True)

    def enqueue(self, item: p.Request | p.Err) -> None:
        """Queue a request (or the reply that takes its place). Past ``max_queue`` waiting,
        it is refused ``ERR BUSY`` in its turn (the replies keep their order); past four
        times that the client does not read its replies at all: closed."""
        limit = self.server.limits.max_queue
        if len(self.queue) >= limit:
            if len(self.queue) >= 4 * limit:
                log.warning("session %d: %d requests waiting; closed",
                            self.session.session_id, len(self.queue))
                self.abort()
                return
            item = p.Err(item.seq, p.ErrorCode.BUSY, f"{limit} requests are waiting on this "
                         "connection; wait for their replies")
        self.queue.append(item)
        self.queued.set()

    def cancel(self, kinds: tuple[type, ...], why: str, *, in_place: bool,
               arm: str | None = None) -> list[p.Err]:
        """Cancel every waiting request of these kinds (``ERR STATE why``; ``arm``: only
        those that concern it, :func:`decoder.protocol.touches_arm`). ``in_place``
        (another connection's STOP or HALT): each reply takes its request's place in the
        queue, so this connection's replies keep their order and none is lost when it
        closes before that STOP is confirmed; returns nothing. Otherwise (the preempting
        connection's own, answered right after its STOP's reply) they are taken out and
        returned, in order, for the caller to send."""
        if not self.queue:
            return []
        keep: deque[p.Request | p.Err] = deque()
        cancelled = []
        for item in self.queue:
            if isinstance(item, kinds) and p.touches_arm(item, arm):
                err = p.Err(item.seq, p.ErrorCode.STATE, f"{item.VERB}: {why}")
                if in_place:
                    keep.append(err)
                else:
                    cancelled.append(err)
            else:
                keep.append(item)
        self.queue = keep
        return cancelled

    def send(self, reply: p.Reply) -> None:
        if self.closed:
            return
        transport = self.writer.transport
        if transport.is_closing():  # the peer went (uvloop raises on a write then)
            return
        if transport.get_write_buffer_size() > self.server.limits.max_write_buffer:
            log.warning("session %d: slow reader, dropped", self.session.session_id)
            self.abort()
            return
        self.writer.write((p.format_reply(reply) + "\n").encode())

    def abort(self) -> None:
        self.closed = True
        self.writer.transport.abort()


LINGER_S = 1.0
"""After its last reply, how long a closing connection is read (and discarded) so that
the reply arrives: closing a socket with unread input resets it, and the peer may lose
what was sent last (ERR TOO_LONG, ERR RATE "closing", QUIT's reply)."""


async def _linger(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    """Flush, half-close, and discard input until the peer closes or :data:`LINGER_S`."""
    loop = asyncio.get_running_loop()
    end = loop.time() + LINGER_S
    try:
        await writer.drain()
        if writer.can_write_eof():
            writer.write_eof()
        while (left := end - loop.time()) > 0:
            if not await asyncio.wait_for(reader.read(65536), left):
                break
    except (ConnectionError, RuntimeError, TimeoutError, OSError):
        pass
    finally:
        writer.close()


def _send_all(cancelled: list[tuple[Connection, list[p.Err]]]) -> None:
    for conn, replies in cancelled:
        for reply in replies:
            conn.send(reply)


class DecoderServer:
    """The decoder daemon's network side; :meth:`start` binds, :meth:`close` shuts down."""

    def __init__(self, robot: Robot, *, host: str = "127.0.0.1", port: int = p.DEFAULT_PORT,
                 token: str | None = None, limits: ServerLimits | None = None,
                 robot_name: str = "robot", clock: Callable[[], float] = time.monotonic) -> None:
        if token is not None and len(token) < MIN_TOKEN:
            raise ValueError(f"the token is {len(token)} characters; at least {MIN_TOKEN} are "
                             "needed (an empty or short one is no protection)")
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
        self.dispatcher = Dispatcher(robot, watchdog_s=self.limits.watchdog_s,
                                     plan_s=self.limits.plan_s)
        self.robot_name = robot_name
        self.connections: dict[int, Connection] = {}
        self._ids = itertools.count(1)
        self._server: asyncio.base_events.Server | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._watchdog: asyncio.Task | None = None
        self._owner_seen = 0.0
        self._watchdog_fired = False
        # The silence watchdog runs in a thread of its own: a busy event loop (a flood,
        # a bug) cannot starve it, and it only reads what the loop writes.
        self._watchdog_thread: threading.Thread | None = None
        self._watchdog_stop = threading.Event()
        self._overflow = 0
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
        self._watchdog_thread = threading.Thread(target=self._watch_owner, name="watchdog",
                                                 daemon=True)
        self._watchdog_thread.start()
        log.info("decoder listening on %s:%d", self.host, self.port)

    async def close(self) -> None:
        """Halt, switch the drives off, close every connection."""
        try:
            self.robot.stop()
        except RobotError as e:  # still close every connection
            log.warning("close: %s", e.message)
        if self._watchdog:
            self._watchdog.cancel()
        self._watchdog_stop.set()
        if self._watchdog_thread is not None:
            self._watchdog_thread.join(timeout=1.0)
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

    def _watch_owner(self) -> None:
        """The control owner's silence watchdog (its own thread, every 10 ms): silent
        beyond ``watchdog_s`` while an arm jogs → HALT and ``* WATCHDOG``."""
        while not self._watchdog_stop.wait(0.01):
            owner = self.ownership.owner
            if owner is None or self._watchdog_fired:
                continue
            silent = self.clock() - self._owner_seen
            if silent > self.limits.watchdog_s and self.robot.is_jogging():
                self._watchdog_fired = True
                self.robot.halt()
                self._event_from_thread("WATCHDOG", {"session": str(owner),
                                                     "silent": f"{silent:.3f}"})

    def _owner_left(self, session: Session, reason: str) -> None:
        """The control owner stepped down, re-HELLOed, failed AUTH or disconnected: what
        it set moving halts (jogs at once, plans abort), with ``* WATCHDOG``."""
        if not self.robot.is_moving():
            return
        self.robot.halt()
        self.broadcast(p.Event("WATCHDOG", (("session", str(session.session_id)),
                                            ("reason", reason))))

    async def _watch(self) -> None:
        """The aggregate drive state as events."""
        while True:
            await asyncio.sleep(0.02)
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
            await self._serve_overflow(reader, writer, peer_s)
            return
        session = Session(next(self._ids), peer_s, token=self.token)
        conn = Connection(self, session, writer)
        self.connections[session.session_id] = conn
        conn.worker = asyncio.create_task(self._work(conn))
        self._arm_hello_deadline(conn)
        framer = p.LineFramer()
        per_turn = self.limits.lines_per_turn
        try:
            while not (conn.closed or conn.quitting):
                data = await reader.read(4096)
                if not data:
                    break
                arrived = self.clock()  # the rate is measured at arrival, not when framed
                for n, line in enumerate(framer.feed(data), 1):
                    if isinstance(line, p.TooLong):
                        conn.enqueue(p.Err(None, p.ErrorCode.TOO_LONG,
                                           f"line over {p.MAX_LINE} bytes; closing"))
                        conn.quitting = True
                    elif not p.is_blank(line):  # blank lines are ignored (README)
                        self._frame(conn, line, arrived)
                    if conn.quitting or conn.closed:
                        break
                    if n % per_turn == 0:  # a full read is ~800 lines: let the others in
                        await asyncio.sleep(0)
                        if conn.quitting or conn.closed:
                            break
                await asyncio.sleep(0)
            if not conn.closed:  # answer what was sent before the end, in order
                conn.queue.append(_END)
                conn.queued.set()
                await conn.worker
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            await conn.settle_stops()  # TOO_LONG or EOF right after a STOP: its reply first
            self._drop(conn)
            await _linger(reader, writer)

    def _frame(self, conn: Connection, line: bytes, now: float) -> None:
        """One framed line, in the reader: rate-limit (at ``now``, when its bytes arrived;
        before parsing), parse, then preempt or queue."""
        session = conn.session
        seq, verb = p.peek_verb(line)
        # In an over-rate burst, lines stay dropped until the bucket is half full again:
        # the client slowed down, not merely let one token trickle back.
        need = 1.0 + self.limits.burst / 2 if conn.dropped else 1.0
        if verb != "STOP" and not conn.limiter.allow(now, need):
            self._over_rate(conn, seq)
            return
        if conn.dropped:
            log.info("session %d: %d lines dropped over the rate", session.session_id,
                     conn.dropped)
            conn.dropped = 0
        try:
            req = p.parse_request(line)
        except p.ProtocolError as e:
            conn.enqueue(e.reply())
            if e.code is p.ErrorCode.TOO_LONG:
                conn.quitting = True
            return
        preempting = isinstance(req, (p.Stop, p.Halt))
        if session.is_owner:
            self._owner_seen = now
            self._watchdog_fired = False
        if preempting and session.admit(req) is None:
            self.preempt(conn, req)
            return
        conn.enqueue(req)
        if isinstance(req, p.Quit):
            conn.quitting = True

    def _over_rate(self, conn: Connection, seq: int | None) -> None:
        """A line over the rate: dropped unparsed. The first of a burst is answered
        ``ERR RATE``, the rest not; a burst past ``abuse_lines`` closes the connection."""
        conn.dropped += 1
        rate = self.limits.rate
        if conn.dropped == 1:
            conn.enqueue(p.Err(seq, p.ErrorCode.RATE, f"over {rate:g} requests/s: this and "
                               "further lines are dropped unanswered until the rate falls"))
        elif conn.dropped > self.limits.abuse_lines:
            log.warning("session %d: %d lines over the rate; closed",
                        conn.session.session_id, conn.dropped)
            conn.enqueue(p.Err(None, p.ErrorCode.RATE, f"{conn.dropped} lines over {rate:g} "
                               "requests/s; closing"))
            conn.quitting = True

    def _arm_hello_deadline(self, conn: Connection) -> None:
        """(Re)start the HELLO deadline: at connect, and after each HELLO refused with BUSY
        (a client asking for control while another holds it is waiting, not squatting; one
        that stops asking is closed ``hello_timeout_s`` after its last try)."""
        if conn.hello_timer is not None:
            conn.hello_timer.cancel()
        conn.hello_timer = asyncio.get_running_loop().call_later(
            self.limits.hello_timeout_s, self._hello_expired, conn)

    def _hello_expired(self, conn: Connection) -> None:
        if conn.closed or conn.session.greeted or conn.session.state is SessionState.CLOSED:
            return
        conn.send(p.Err(None, p.ErrorCode.STATE, f"no HELLO within "
                        f"{self.limits.hello_timeout_s:g} s; closing"))
        conn.closed = True
        conn.writer.close()

    async def _serve_overflow(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                              peer: str) -> None:
        """A connection past the limit: one line is read; a STOP or HALT is honoured and
        answered; anything else (or nothing within ``overflow_read_s``) gets ERR BUSY."""
        limits = self.limits
        busy = p.Err(None, p.ErrorCode.BUSY, f"too many connections (limit "
                     f"{limits.max_connections}); only STOP and HALT are taken now")
        if self._overflow >= limits.max_overflow:
            writer.write((p.format_reply(busy) + "\n").encode())
            writer.close()
            return
        self._overflow += 1
        try:
            try:
                line = await asyncio.wait_for(reader.readline(), limits.overflow_read_s)
                req = p.parse_request(line) if p.peek_verb(line)[1] in ("STOP", "HALT") else None
            except (TimeoutError, ValueError, ConnectionError, p.ProtocolError):
                req = None
            if isinstance(req, (p.Stop, p.Halt)):
                session = Session(next(self._ids), peer, token=self.token)
                conn = Connection(self, session, writer)
                task = self.preempt(conn, req)
                if task is not None:
                    await task
            else:
                writer.write((p.format_reply(busy) + "\n").encode())
            with contextlib.suppress(ConnectionError, RuntimeError):
                await writer.drain()
        finally:
            self._overflow -= 1
            writer.close()

    def preempt(self, conn: Connection, req: p.Stop | p.Halt) -> asyncio.Task | None:
        """Act on a STOP or HALT now, ahead of everything queued or being planned; for a
        STOP, the task that sends its reply once the drives confirm."""
        stop = isinstance(req, p.Stop)
        why = f"cancelled by {req.VERB} from session {conn.session.session_id}"
        kinds = _CANCELLED_BY_STOP if stop else _CANCELLED_BY_HALT
        arm = None if stop else req.arm
        cancelled = [(other, other.cancel(kinds, why, in_place=other is not conn, arm=arm))
                     for other in list(self.connections.values())]
        if not stop:
            try:
                self.robot.halt(arm)
                conn.send(p.Ok(req.seq))
            except RobotError as e:  # an unknown arm: every arm halted
                conn.send(p.Err(req.seq, e.code, e.message))
            _send_all(cancelled)
            return None
        try:
            self.robot.stop()
        except RobotError as e:
            conn.send(p.Err(req.seq, e.code, e.message))
            _send_all(cancelled)
            self.broadcast(p.Event("FAULT", (("reason", "stop_not_sent"),)))
            return None
        if self.robot.bus.wait_all_disabled(self.limits.stop_inline_s):
            # Confirmed at once (the usual case: a drive answers within a cycle): the
            # reply leaves now, without waiting for another turn of a busy event loop.
            conn.send(p.Ok(req.seq, (("drives", "disabled"),)))
            _send_all(cancelled)
            return None
        task = asyncio.create_task(self._confirm_stop(conn, req, cancelled))
        self._stop_tasks.add(task)
        task.add_done_callback(self._stop_tasks.discard)
        conn.stops.add(task)
        task.add_done_callback(conn.stops.discard)
        return task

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
                    # QUIT, or closed by the server (wrong tokens): no further lines, and
                    # the peer sees the end now even if the reader waits for input.
                    conn.quitting = True
                    await conn.settle_stops()
                    with contextlib.suppress(ConnectionError, RuntimeError, OSError):
                        await conn.writer.drain()
                        if conn.writer.can_write_eof():
                            conn.writer.write_eof()
                    conn.closed = True  # nothing more is sent (events included)
                    return
            finally:
                conn.current = None
            # One request per turn (before the next is taken: a STOP or HALT that comes
            # in meanwhile still cancels it): other connections' lines get in.
            await asyncio.sleep(0)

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
            return await self._hello(conn, req)
        if isinstance(req, p.Quit):
            await conn.settle_stops()  # a STOP before QUIT is answered before it
        began = time.monotonic()
        try:
            reply = await self.dispatcher.execute(req, session)
        except Exception as e:  # last resort: a bug must not drop the connection or move on
            log.exception("session %d: %s failed", session.session_id, req.VERB)
            with contextlib.suppress(Exception):
                self.robot.halt()
            reply = p.Err(req.seq, p.ErrorCode.INTERNAL, f"{req.VERB} failed in the decoder "
                          f"({type(e).__name__}: {e}); the robot is halted")
        took = time.monotonic() - began
        if took > SLOW_REQUEST_S:  # everything behind it on this connection waited as long
            log.warning("session %d: %s took %.2f s (%d requests waiting behind it)",
                        session.session_id, req.VERB, took, len(conn.queue))
        conn.send(reply)
        if isinstance(req, p.Subscribe):
            self._restart_state_stream(conn)
        return isinstance(req, p.Quit)

    async def _hello(self, conn: Connection, req: p.Hello) -> bool:
        """HELLO: the owner's motion halts on any re-HELLO (step-down, wrong token, or
        again as control); a wrong token is answered late, and closes after a few."""
        session = conn.session
        was_owner = session.is_owner
        monitors = sum(1 for c in self.connections.values()
                       if c is not conn and c.session.state is SessionState.MONITOR)
        if (req.role == "monitor" and not was_owner
                and monitors >= self.limits.max_connections - 1):
            conn.send(p.Err(req.seq, p.ErrorCode.BUSY, f"{monitors} monitors connected; the "
                            "last connection slot is kept for control"))
            return False
        err = session.hello(req, self.ownership)
        if was_owner:
            self._owner_left(session, "stepped_down" if not session.is_owner else "rehello")
        if err is not None:
            if err.code is p.ErrorCode.AUTH:
                await asyncio.sleep(self.limits.auth_delay_s)
                if session.auth_failures >= self.limits.max_auth_failures:
                    conn.send(p.Err(err.seq, err.code, f"{err.message}; "
                                    f"{session.auth_failures} wrong tokens, closing"))
                    return True
            elif err.code is p.ErrorCode.BUSY and not session.greeted:
                self._arm_hello_deadline(conn)
            conn.send(err)
            return False
        if conn.hello_timer is not None:
            conn.hello_timer.cancel()
            conn.hello_timer = None
        if session.is_owner:
            self._owner_seen = self.clock()
            self._watchdog_fired = False
        conn.send(p.Ok(req.seq, (
            ("proto", str(p.PROTOCOL_VERSION)), ("session", str(session.session_id)),
            ("role", session.state.value), ("robot", self.robot_name),
            ("arms", ",".join(self.robot.arm_names)), *_grip_max(self.robot.config),
            # the waits a reply may legitimately take, so a client's timeout can allow them
            ("enable_s", f"{self.robot.enable_timeout:g}"),
            ("stop_s", f"{self.limits.stop_confirm_s:g}"),
            ("plan_s", f"{self.limits.plan_s:g}"),
        )))
        return False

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
        if conn.hello_timer is not None:
            conn.hello_timer.cancel()
        self.connections.pop(conn.session.session_id, None)
        if conn.session.close(self.ownership):
            self._owner_left(conn.session, "disconnected")
