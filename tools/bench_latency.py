"""Decoder latency benchmark: rtt, stop and servo jitter beside an asyncio echo floor.

Measures, in one process and one run (DESIGN.md §7; goals from issue 2):

- ``rtt`` (command written by the client → its OK read by the client) for ``PING``
  and ``JOG``, over raw asyncio streams (identical code against a plain asyncio echo
  server: the floor), and for ``PING`` through :class:`gesture_bridge.link.DecoderLink`,
  the controller's own client (its ``rtts``: written by the link → OK read by the link).
  The four series run interleaved in blocks, so a drift in machine load hits all alike.
- ``stop``: ``STOP`` written → every drive reports a disabled CiA 402 state on the bus,
  read by a python-can listener on the decoder's (in-process, virtual) channel.
- under load (8 client processes, 200 commands/s each): the servo loop's period and
  its jitter, and the CPU share of this process (the decoder with its simulated drives).

Layout: the decoder runs on its own thread with its own asyncio loop (so the bus
listener can be in-process: python-can's ``virtual`` bus is in-process only), the echo
server likewise; the measuring clients run in the main thread's loop.

Statistics: for samples x (ms), p50/p99/p99.9 are ``numpy.percentile`` (linear
interpolation), max is ``max(x)``. Period jitter of tick k is
``j_k = (t_{k+1} - t_k) - T`` with ``t`` the servo tick start times (``time.monotonic``)
and ``T`` the configured period; the table shows percentiles of ``|j_k|``.

Exit status: 0 when every measurement was taken (a missed goal is a "no" in the table),
1 when one could not be (too few samples, timeouts, a client that never ran), 2 on bad
arguments. ``--quick`` is a ~20 s smoke run: fewer samples, and it fails only when a
measurement could not be taken at all.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import multiprocessing as mp
import os
import queue
import socket
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Awaitable, Callable, Coroutine, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

REQUIRED_SAMPLES = 10_000
"""DESIGN.md §7: report percentiles over at least this many samples."""
RTT_P50_OVER_ECHO = 1.5
"""Goal: rtt p50 ≤ this × the echo floor's p50 of the same run."""
RTT_P99_MS = 0.5
STOP_P99_MS = 1.0
JITTER_P99_MS = 0.5
SERVO_RATE_TOLERANCE = 0.01
"""The measured servo rate must be within 1 % of the configured one."""
LOAD_CLIENTS = 8
LOAD_RATE_HZ = 200.0
JOG_LINE = "JOG arm={arm} axis={sign}x speed=0.05 ttl=0.05"
"""Low speed (5 % of the override's Cartesian limit), short ttl, sign alternating each
command: the arm stays within a fraction of a millimetre of where it started."""


class MeasurementError(RuntimeError):
    """A measurement could not be taken (no reply, refused, wrong reply)."""


# --- statistics and reporting (pure) ------------------------------------------------


@dataclass(frozen=True)
class Summary:
    """Percentiles of a sample, milliseconds."""

    n: int
    p50: float
    p99: float
    p999: float
    max: float

    @classmethod
    def of(cls, values_ms: Sequence[float] | np.ndarray) -> Summary:
        """Summary of ``values_ms``; all NaN when empty."""
        x = np.asarray(values_ms, dtype=np.float64)
        if x.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan)
        p50, p99, p999 = np.percentile(x, [50.0, 99.0, 99.9])
        return cls(int(x.size), float(p50), float(p99), float(p999), float(x.max()))


@dataclass(frozen=True)
class Row:
    """One line of the table: a metric, its summary, its goal and whether it is met."""

    metric: str
    summary: Summary
    goal: str = "-"
    met: bool | None = None
    """None: no goal for this row."""
    wanted: int = 0
    """Samples requested; fewer taken means the measurement failed."""
    error: str | None = None


def rtt_row(metric: str, s: Summary, echo: Summary, wanted: int,
            error: str | None = None) -> Row:
    """An rtt row judged by the goal p50 ≤ 1.5 × echo p50 and p99 ≤ 0.5 ms."""
    ratio = s.p50 / echo.p50 if echo.p50 > 0 else float("nan")
    met = bool(ratio <= RTT_P50_OVER_ECHO and s.p99 <= RTT_P99_MS) if s.n else None
    goal = f"p50<={RTT_P50_OVER_ECHO:g}xecho ({ratio:.2f}x), p99<={RTT_P99_MS:g}"
    return Row(metric, s, goal, met, wanted, error)


def jitter(tick_starts: np.ndarray, period: float) -> np.ndarray:
    """Period jitter ``(t[k+1] - t[k]) - period`` of consecutive tick starts, seconds."""
    return np.diff(np.asarray(tick_starts, dtype=np.float64)) - period


def ring_window(ring: np.ndarray, count0: int, count1: int) -> np.ndarray:
    """Entries ``count0 .. count1-1`` of a ring buffer written at ``ring[count % len]``.

    Raises ValueError when the window is longer than the ring (older entries overwritten).
    """
    n = len(ring)
    if count1 - count0 > n:
        raise ValueError(f"window of {count1 - count0} ticks exceeds the ring of {n}; "
                         "shorten --load-seconds")
    return ring[np.arange(count0, count1) % n].copy()


def _ms(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.3f}"


def format_table(rows: Sequence[Row]) -> str:
    """The table: metric, samples, p50, p99, p99.9, max (ms), goal, met?"""
    head = ("metric", "samples", "p50 ms", "p99 ms", "p99.9 ms", "max ms", "goal", "met?")
    lines = [head]
    for r in rows:
        met = "-" if r.met is None else ("yes" if r.met else "no")
        if r.error:
            met += " (failed)"
        s = r.summary
        lines.append((r.metric, str(s.n), _ms(s.p50), _ms(s.p99), _ms(s.p999), _ms(s.max),
                      r.goal, met))
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    right = {1, 2, 3, 4, 5}
    out = []
    for line in lines:
        cells = [c.rjust(w) if i in right else c.ljust(w)
                 for i, (c, w) in enumerate(zip(line, widths, strict=True))]
        out.append("  ".join(cells).rstrip())
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)


# --- threads with their own event loops ---------------------------------------------


class LoopThread:
    """An asyncio event loop running forever on its own (daemon) thread."""

    def __init__(self, name: str) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def start(self) -> LoopThread:
        self.thread.start()
        return self

    def call(self, coro: Coroutine[Any, Any, Any], timeout: float = 30.0) -> Any:
        """Run ``coro`` on this thread's loop and wait for its result (from another thread)."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def stop(self) -> None:
        if self.loop.is_closed():
            return
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=5.0)
        if not self.thread.is_alive():
            self.loop.close()


async def _echo(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    """Plain asyncio echo, with the same stream calls the decoder's server makes."""
    try:
        while data := await reader.read(4096):
            writer.write(data)
            await writer.drain()
    except ConnectionError:
        pass
    finally:
        writer.close()


async def start_echo_server() -> asyncio.Server:
    return await asyncio.start_server(_echo, "127.0.0.1", 0)


async def start_decoder(robot: str) -> Any:
    """Build and start a decoder on this loop: ephemeral port, a fresh virtual channel."""
    from decoder.daemon import Decoder, DecoderOptions
    from decoder.robot import TickRecorder

    d = Decoder(DecoderOptions(robot=robot, port=0, can_channel=f"bench-{uuid.uuid4().hex[:8]}"))
    await d.start()
    d.ticks = TickRecorder()  # the servo's ticks, seen through its observer hook
    d.robot.add_observer(d.ticks)
    return d


# --- the measuring client (main thread) ---------------------------------------------


class LineClient:
    """Line in, line out over raw asyncio streams; the same code for echo and decoder.

    :meth:`exchange` writes one line and reads lines up to the first that is not an
    ``* EVENT`` (the echo never sends one), timing write → read with
    ``time.perf_counter_ns``. No reply within ``timeout`` s aborts the connection and
    raises MeasurementError.
    """

    def __init__(self, name: str, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 timeout: float) -> None:
        self.name = name
        self.reader, self.writer, self.timeout = reader, writer, timeout
        self.seq = 0
        self.events: deque[bytes] = deque(maxlen=20)
        """The last events read (skipped while waiting for replies), for diagnostics."""

    @classmethod
    async def connect(cls, name: str, port: int, timeout: float = 1.0) -> LineClient:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        return cls(name, reader, writer, timeout)

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    async def exchange(self, line: bytes) -> tuple[int, bytes]:
        """Write ``line``; return (ns from write to reply read, the reply line)."""
        guard = asyncio.get_running_loop().call_later(self.timeout, self.writer.transport.abort)
        t0 = time.perf_counter_ns()
        self.writer.write(line)
        reply = await self.reader.readline()
        while reply.startswith(b"* "):
            self.events.append(reply)
            reply = await self.reader.readline()
        t1 = time.perf_counter_ns()
        guard.cancel()
        if not reply.endswith(b"\n"):
            raise MeasurementError(f"{self.name}: no reply within {self.timeout:g} s to "
                                   f"{line.decode().strip()!r}")
        return t1 - t0, reply

    async def request_ok(self, text: str) -> dict[str, str]:
        """Send ``seq text`` and require ``seq OK ...``; returns the reply's fields."""
        seq = self.next_seq()
        _, reply = await self.exchange(f"{seq} {text}\n".encode())
        words = reply.decode(errors="replace").split()
        if words[:2] != [str(seq), "OK"]:
            raise MeasurementError(f"{self.name}: {text!r} -> {reply.decode().strip()!r}")
        return dict(w.split("=", 1) for w in words[2:] if "=" in w)

    async def close(self) -> None:
        self.writer.close()
        with contextlib.suppress(ConnectionError, OSError):
            await self.writer.wait_closed()


Sampler = Callable[[int], Awaitable[int]]
"""``sample(k)`` takes the k-th sample of a series and returns its rtt in ns."""


def raw_sampler(client: LineClient, make: Callable[[int, int], bytes], *, echo: bool) -> Sampler:
    """A sampler sending ``make(seq, k)`` and checking the reply (echo: the same line)."""

    async def sample(k: int) -> int:
        seq = client.next_seq()
        line = make(seq, k)
        ns, reply = await client.exchange(line)
        if echo:
            if reply != line:
                raise MeasurementError(f"{client.name}: echo returned {reply!r} for {line!r}")
        elif not reply.startswith(b"%d OK" % seq):
            raise MeasurementError(f"{client.name}: {line.decode().strip()!r} -> "
                                   f"{reply.decode(errors='replace').strip()!r}")
        return ns

    return sample


def link_sampler(link: Any) -> Sampler:
    """PING through DecoderLink; the rtt is the link's own record (monotonic_ns)."""
    from decoder import protocol as p

    async def sample(k: int) -> int:
        from gesture_bridge.link import LinkError

        try:
            reply = await link.request(p.Ping())
        except LinkError as e:
            raise MeasurementError(f"link PING: {e}") from None
        if not isinstance(reply, p.Ok):
            raise MeasurementError(f"link PING -> {reply}")
        return link.rtts[-1].rtt_ns

    return sample


@dataclass
class Series:
    name: str
    sample: Sampler
    values_ns: list[int] = field(default_factory=list)
    taken: int = 0
    error: str | None = None


async def run_interleaved(series: Sequence[Series], samples: int, warmup: int, block: int,
                          interval: float) -> None:
    """Take ``warmup + samples`` of each series, round-robin in blocks of ``block``.

    Sequential: one request in flight; ``interval`` s of sleep between requests keeps
    every connection under the decoder's per-connection rate limit. A series that fails
    stops there (its error kept); the others go on.
    """
    total = warmup + samples
    step = max(1, total // 10)
    while any(s.taken < total and s.error is None for s in series):
        if series[0].taken % step < block:
            print("  rtt: " + ", ".join(f"{s.name.split(' (')[0]} {s.taken}/{total}"
                                        for s in series), file=sys.stderr, flush=True)
        for s in series:
            for _ in range(block):
                if s.taken >= total or s.error is not None:
                    break
                try:
                    ns = await s.sample(s.taken)
                except MeasurementError as e:
                    s.error = str(e)
                    break
                if s.taken >= warmup:
                    s.values_ns.append(ns)
                s.taken += 1
                await asyncio.sleep(interval)


# --- stop: STOP written → every drive disabled on the bus ---------------------------


class DisableProbe:
    """python-can listener: per node, the first TPDO1 reporting a disabled state after arming.

    Records for each node the bus timestamp of that TPDO1 (``msg.timestamp``: python-can's
    virtual bus stamps a frame with ``time.time()`` when the sender sends it, unless
    ``preserve_timestamps``) and ``time.perf_counter()`` when this callback saw it. When
    every node has been recorded it calls the ``done`` callback once (listener thread).
    """

    def __init__(self, node_ids: Sequence[int]) -> None:
        from decoder.can import frames
        from decoder.can.cia402 import DISABLED_STATES, state_from_statusword

        self._node_of = {frames.COB_TPDO1 + n: n for n in node_ids}
        self._decode = frames.decode_tpdo1
        self._state = state_from_statusword
        self._disabled = DISABLED_STATES
        self.states: dict[int, Any] = {}
        """Last reported CiA 402 state per node."""
        self.first: dict[int, tuple[float, float]] = {}
        self._armed_at: float | None = None
        self._done: Callable[[], None] | None = None

    def arm(self, wall_time: float, done: Callable[[], None]) -> None:
        """Start recording disabled reports stamped at or after ``wall_time`` (time.time)."""
        self.first = {}
        self._done = done
        self._armed_at = wall_time

    def disarm(self) -> None:
        self._armed_at = None
        self._done = None

    def all_enabled(self) -> bool:
        return len(self.states) == len(self._node_of) and all(
            s is not None and s.name == "OPERATION_ENABLED" for s in self.states.values())

    def __call__(self, msg: Any) -> None:
        node = self._node_of.get(msg.arbitration_id)
        if node is None:
            return
        seen = time.perf_counter()
        state = self._state(self._decode(msg.data)[0])
        self.states[node] = state
        armed = self._armed_at
        if armed is None or state not in self._disabled or node in self.first:
            return
        if msg.timestamp < armed:
            return
        self.first[node] = (msg.timestamp, seen)
        if len(self.first) == len(self._node_of) and self._done is not None:
            done, self._done = self._done, None
            done()


@dataclass
class StopResult:
    bus_ms: list[float] = field(default_factory=list)
    """max over nodes of (TPDO bus timestamp) − time.time() at the STOP write."""
    seen_ms: list[float] = field(default_factory=list)
    """max over nodes of (perf_counter in the listener) − perf_counter at the STOP write."""
    ok_ms: list[float] = field(default_factory=list)
    """rtt of the STOP request itself."""
    stuck_enables: int = 0
    """ENABLEs answered OK after which the drives stayed disabled (each retried)."""
    error: str | None = None


async def measure_stop(client: LineClient, decoder: Any, samples: int, warmup: int,
                       settle: float, timeout: float) -> StopResult:
    """STOP, wait until every drive is disabled on the bus, ENABLE, settle; repeat."""
    import can

    probe = DisableProbe(decoder.bus.node_ids)
    bus = can.Bus(interface=decoder.options.can_interface, channel=decoder.channel)
    notifier = can.Notifier(bus, [probe], timeout=0.1)
    loop = asyncio.get_running_loop()
    result = StopResult()
    total = warmup + samples
    step = max(1, total // 20)
    try:
        await _await_enabled(probe, timeout, client)
        for k in range(total):
            fut: asyncio.Future[None] = loop.create_future()

            def done(fut: asyncio.Future[None] = fut) -> None:
                loop.call_soon_threadsafe(lambda: fut.done() or fut.set_result(None))

            seq = client.next_seq()
            wall = time.time()
            perf = time.perf_counter()
            probe.arm(wall, done)
            ok_ns, reply = await client.exchange(b"%d STOP\n" % seq)
            if not reply.startswith(b"%d OK" % seq):
                raise MeasurementError(f"STOP -> {reply.decode(errors='replace').strip()!r}")
            try:
                await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                missing = sorted(set(decoder.bus.node_ids) - set(probe.first))
                raise MeasurementError(f"stop sample {k}: nodes {missing} not reported "
                                       f"disabled within {timeout:g} s") from None
            probe.disarm()
            if k >= warmup:
                result.bus_ms.append((max(t for t, _ in probe.first.values()) - wall) * 1e3)
                result.seen_ms.append((max(s for _, s in probe.first.values()) - perf) * 1e3)
                result.ok_ms.append(ok_ns / 1e6)
            await _await_true(decoder.bus.all_disabled, timeout,
                              "the decoder's DriveBus did not see every drive disabled")
            await _enable(client, probe, settle, timeout, result)
            if (k + 1) % step == 0:
                print(f"  stop: {k + 1}/{total}", file=sys.stderr, flush=True)
    except MeasurementError as e:
        result.error = str(e)
        if notifier.exception is not None:
            result.error += f" (bus listener died: {notifier.exception!r})"
    finally:
        probe.disarm()
        notifier.stop(timeout=2.0)
        bus.shutdown()
        with contextlib.suppress(MeasurementError):
            await client.request_ok("ENABLE")
    return result


async def _enable(client: LineClient, probe: DisableProbe, settle: float, timeout: float,
                  result: StopResult, attempts: int = 3) -> None:
    """ENABLE until the bus shows every drive enabled; counts OKs that did not enable."""
    for attempt in range(attempts):
        await client.request_ok("ENABLE")
        await asyncio.sleep(settle)
        try:
            await _await_enabled(probe, 0.2 if attempt < attempts - 1 else timeout, client)
            return
        except MeasurementError:
            result.stuck_enables += 1
            if attempt == attempts - 1:
                raise


async def _await_true(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise MeasurementError(f"{what} within {timeout:g} s")
        await asyncio.sleep(0.0005)


async def _await_enabled(probe: DisableProbe, timeout: float, client: LineClient) -> None:
    deadline = time.monotonic() + timeout
    while not probe.all_enabled():
        if time.monotonic() > deadline:
            states = sorted({s.name if s else "nothing" for s in probe.states.values()})
            events = b" | ".join(e.strip() for e in client.events).decode(errors="replace")
            raise MeasurementError(f"drives not all enabled on the bus within {timeout:g} s "
                                   f"after ENABLE OK (they report {', '.join(states)}); last "
                                   f"events: {events or 'none'}")
        await asyncio.sleep(0.001)


# --- load: 8 client processes -------------------------------------------------------


def load_client(index: int, port: int, role: str, rate_hz: float, seconds: float,
                go: Any, results: Any) -> None:
    """One load client (own process, blocking socket): HELLO, then ``rate_hz`` commands/s.

    The control owner sends JOGs alternating ±x; monitors alternate PING and STATE. Each
    request waits for its reply (1 s timeout) before the next; a client late by up to ten
    periods catches up on its schedule, later than that it resynchronises (no burst). Puts a
    dict of counts and rtts (ms) on ``results``.
    """
    out: dict[str, Any] = {"index": index, "role": role, "sent": 0, "ok": 0, "errors": {},
                           "timeouts": 0, "rtt_ms": [], "error": None}
    try:
        sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(1.0)
        f = sock.makefile("rb")
        seq = 0

        def request(text: str) -> tuple[bytes | None, float]:
            nonlocal seq
            seq += 1
            head = b"%d " % seq
            t0 = time.perf_counter()
            sock.sendall(head + text.encode() + b"\n")
            try:
                while True:
                    line = f.readline()
                    if not line:
                        raise ConnectionError("decoder closed the connection")
                    if line.startswith(head):
                        return line, (time.perf_counter() - t0) * 1e3
            except TimeoutError:
                return None, float("nan")

        reply, _ = request(f"HELLO role={role}")
        if reply is None or b" OK " not in reply:
            raise ConnectionError(f"HELLO role={role} -> {reply!r}")
        fields = dict(w.split(b"=", 1) for w in reply.split()[2:] if b"=" in w)
        arm = fields.get(b"arms", b"left").split(b",")[0].decode()
        results.put(("ready", index))
        go.wait()
        period = 1.0 / rate_hz
        start = time.perf_counter()
        next_t = start
        k = 0
        while next_t < start + seconds:
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            if role == "control":
                text = JOG_LINE.format(arm=arm, sign="+" if k % 2 == 0 else "-")
            else:
                text = "PING" if k % 2 == 0 else "STATE"
            reply, rtt = request(text)
            out["sent"] += 1
            if reply is None:
                out["timeouts"] += 1
            else:
                words = reply.split(maxsplit=3)
                if words[1] == b"OK":
                    out["ok"] += 1
                    out["rtt_ms"].append(rtt)
                else:
                    code = words[2].decode() if len(words) > 2 else "?"
                    out["errors"][code] = out["errors"].get(code, 0) + 1
            k += 1
            next_t += period
            if time.perf_counter() - next_t > 10 * period:  # far behind: resync, no burst
                next_t = time.perf_counter()
        sock.close()
    except (OSError, ConnectionError, ValueError, IndexError) as e:
        out["error"] = f"{type(e).__name__}: {e}"
        results.put(("ready", index))
    results.put(("done", out))


@dataclass
class LoadResult:
    seconds: float = 0.0
    ticks: int = 0
    rate_hz: float = float("nan")
    jitter: Summary = field(default_factory=lambda: Summary.of([]))
    tick_cost: Summary = field(default_factory=lambda: Summary.of([]))
    overruns: int = 0
    """Periods longer than 2 × the configured period."""
    cpu_share: float = float("nan")
    """(user + sys CPU seconds of this process) / wall seconds, over the load window."""
    client_cpu_s: float = float("nan")
    clients: list[dict[str, Any]] = field(default_factory=list)
    rtt_ms: list[float] = field(default_factory=list)
    error: str | None = None


def measure_load(decoder: Any, clients: int, rate_hz: float, seconds: float) -> LoadResult:
    """Run ``clients`` processes (1 control owner, the rest monitors) for ``seconds``.

    The main thread only sleeps in the window, so this process's CPU is the decoder's
    (server loop, servo thread, bus threads and the simulated drives) plus the idle
    echo thread.
    """
    robot = decoder.robot
    ctx = mp.get_context("spawn")  # no fork of a process running threads
    go = ctx.Event()
    results = ctx.Queue()
    procs = [ctx.Process(target=load_client, name=f"load-{i}", daemon=True,
                         args=(i, decoder.port, "control" if i == 0 else "monitor", rate_hz,
                               seconds, go, results)) for i in range(clients)]
    res = LoadResult()
    for p in procs:
        p.start()
    outs: list[dict[str, Any]] = []
    try:
        ready = 0
        while ready < clients:
            kind, payload = results.get(timeout=60.0)
            if kind == "ready":
                ready += 1
            else:
                outs.append(payload)
        ticks = decoder.ticks
        c0 = ticks.count
        t0, w0 = os.times(), time.monotonic()
        go.set()
        time.sleep(seconds)
        c1 = ticks.count
        t1, w1 = os.times(), time.monotonic()
        while len(outs) < clients:
            kind, payload = results.get(timeout=seconds + 30.0)
            if kind == "done":
                outs.append(payload)
    except queue.Empty:
        res.error = f"only {len(outs)} of {clients} load clients reported"
        return res
    finally:
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
    res.clients = sorted(outs, key=lambda o: o["index"])
    res.seconds = w1 - w0
    res.cpu_share = ((t1.user - t0.user) + (t1.system - t0.system)) / (w1 - w0)
    done = os.times()
    res.client_cpu_s = done.children_user + done.children_system
    starts = ring_window(ticks.starts, c0, c1)
    res.ticks = len(starts)
    if len(starts) >= 2:
        j = jitter(starts, robot.period)
        res.jitter = Summary.of(np.abs(j) * 1e3)
        res.rate_hz = (len(starts) - 1) / (starts[-1] - starts[0])
        res.overruns = int(np.count_nonzero(j > robot.period))
    res.tick_cost = Summary.of(ring_window(ticks.costs, c0, c1) * 1e3)
    res.rtt_ms = [r for o in res.clients for r in o["rtt_ms"]]
    broken = [f"client {o['index']}: {o['error']}" for o in res.clients if o["error"]]
    silent = [f"client {o['index']}: no OK reply" for o in res.clients if not o["ok"]]
    if broken or silent or len(res.clients) < clients:
        res.error = "; ".join(broken + silent) or "a load client did not report"
    return res


# --- the run ------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    samples: int
    stop_samples: int
    warmup: int
    load_seconds: float
    interval: float
    block: int
    quick: bool
    robot: str
    json: str | None = None
    switch_interval: float | None = None
    """Experiment only: sys.setswitchinterval for this process, decoder included."""


def parse_args(argv: Sequence[str] | None) -> Plan:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=None,
                    help=f"rtt samples per series (default {REQUIRED_SAMPLES}; 1000 with --quick)")
    ap.add_argument("--stop-samples", type=int, default=None,
                    help="stop samples (default: --samples; 300 with --quick)")
    ap.add_argument("--load-seconds", type=float, default=None,
                    help="length of the load window, s (default 10; 3 with --quick)")
    ap.add_argument("--robot", default="baxter", help="robot config: baxter, ur5 or a YAML path")
    ap.add_argument("--interval", type=float, default=0.0025,
                    help="sleep between sequential requests, s (default 0.0025: 400/s, under "
                         "the decoder's 500/s per-connection rate limit)")
    ap.add_argument("--quick", action="store_true",
                    help="~20 s smoke run with fewer samples (fails only if nothing measured)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE as JSON")
    ap.add_argument("--switch-interval", type=float, default=None, metavar="S",
                    help="experiment: set the interpreter's GIL switch interval (s) for this "
                         "process, decoder included (the daemon keeps Python's default)")
    a = ap.parse_args(argv)
    samples = a.samples if a.samples is not None else (1000 if a.quick else REQUIRED_SAMPLES)
    stop = a.stop_samples if a.stop_samples is not None else (300 if a.quick else samples)
    load = a.load_seconds if a.load_seconds is not None else (3.0 if a.quick else 10.0)
    for name, v in (("--samples", samples), ("--stop-samples", stop)):
        if v < 1:
            ap.error(f"{name} must be ≥ 1, got {v}")
    if not load > 0:
        ap.error(f"--load-seconds must be > 0, got {load}")
    if not 0 <= a.interval <= 1:
        ap.error(f"--interval must be within 0..1 s, got {a.interval}")
    if a.switch_interval is not None and not 0 < a.switch_interval <= 0.1:
        ap.error(f"--switch-interval must be within (0, 0.1] s, got {a.switch_interval}")
    warmup = min(1000, max(20, samples // 10))
    return Plan(samples, stop, warmup, load, a.interval, 100, a.quick, a.robot, a.json,
                a.switch_interval)


async def measure_rtt_and_stop(plan: Plan, echo_port: int, decoder: Any) -> dict[str, Any]:
    """The main-thread client phases: interleaved rtt series, then the stop series."""
    from gesture_bridge.link import DecoderLink

    echo = await LineClient.connect("echo", echo_port)
    ping = await LineClient.connect("decoder PING", decoder.port)
    ctl = await LineClient.connect("decoder JOG", decoder.port)
    link = DecoderLink("127.0.0.1", decoder.port, role="monitor", heartbeat=3600.0)
    await link.start()
    try:
        await ping.request_ok("HELLO role=monitor")
        hello = await ctl.request_ok("HELLO role=control")
        arm = hello.get("arms", "left").split(",")[0]
        jog = [JOG_LINE.format(arm=arm, sign=s).encode() for s in "+-"]

        def ping_line(seq: int, k: int) -> bytes:
            return b"%d PING\n" % seq

        def jog_line(seq: int, k: int) -> bytes:
            return b"%d %s\n" % (seq, jog[k % 2])

        series = [
            Series("echo floor (asyncio streams)", raw_sampler(echo, ping_line, echo=True)),
            Series("rtt PING (raw streams)", raw_sampler(ping, ping_line, echo=False)),
            Series("rtt JOG (raw streams)", raw_sampler(ctl, jog_line, echo=False)),
            Series("rtt PING (DecoderLink)", link_sampler(link)),
        ]
        print(f"rtt: {len(series)} series x {plan.warmup}+{plan.samples} samples, interleaved "
              f"in blocks of {plan.block}", file=sys.stderr, flush=True)
        await run_interleaved(series, plan.samples, plan.warmup, plan.block, plan.interval)
        print(f"stop: {plan.stop_samples} samples (+{min(plan.warmup, 100)} warm-up)",
              file=sys.stderr, flush=True)
        stop = await measure_stop(ctl, decoder, plan.stop_samples, min(plan.warmup, 100),
                                  settle=0.005, timeout=1.0)
    finally:
        await link.close()
        for c in (echo, ping, ctl):
            await c.close()
    return {"series": series, "stop": stop}


def build_rows(plan: Plan, series: Sequence[Series], stop: StopResult,
               load: LoadResult) -> list[Row]:
    echo_s = series[0]
    echo = Summary.of(np.asarray(echo_s.values_ns) / 1e6)
    rows = [Row(echo_s.name, echo, "floor", None, plan.samples, echo_s.error)]
    for s in series[1:]:
        rows.append(rtt_row(s.name, Summary.of(np.asarray(s.values_ns) / 1e6), echo,
                            plan.samples, s.error))
    st = Summary.of(stop.bus_ms)
    rows.append(Row("stop: STOP written -> all drives disabled (bus stamp)", st,
                    f"p99<={STOP_P99_MS:g}", bool(st.p99 <= STOP_P99_MS) if st.n else None,
                    plan.stop_samples, stop.error))
    rows.append(Row("stop, as seen by the bus listener", Summary.of(stop.seen_ms), "-", None,
                    plan.stop_samples, stop.error))
    rows.append(Row("rtt STOP (raw streams)", Summary.of(stop.ok_ms), "-", None,
                    plan.stop_samples, stop.error))
    rows.append(Row(f"rtt under load ({LOAD_CLIENTS} clients, all verbs)",
                    Summary.of(load.rtt_ms), "-", None, 0, load.error))
    return rows


def failures(plan: Plan, rows: Sequence[Row], load: LoadResult) -> list[str]:
    """What could not be measured; in --quick mode only what was not measured at all."""
    out = []
    for r in rows:
        if r.summary.n == 0:
            out.append(f"{r.metric}: no samples" + (f" ({r.error})" if r.error else ""))
        elif not plan.quick and (r.error or r.summary.n < r.wanted):
            out.append(f"{r.metric}: {r.summary.n} of {r.wanted} samples"
                       + (f" ({r.error})" if r.error else ""))
    if load.ticks < 2:
        out.append("servo jitter: no ticks recorded under load")
    elif load.error and not plan.quick:
        out.append(f"load: {load.error}")
    return out


def report(plan: Plan, rows: Sequence[Row], stop: StopResult, load: LoadResult,
           period: float) -> str:
    lines = [format_table(rows), ""]
    for r in rows:
        if r.error and r.error != load.error:
            lines.append(f"FAILED {r.metric}: {r.error}")
    if stop.stuck_enables:
        lines.append(f"stop: {stop.stuck_enables} ENABLE replies were OK but the drives stayed "
                     "disabled (retried); see DriveBus.enable right after disable_all")
    rate = 1.0 / period
    j = load.jitter
    rate_ok = abs(load.rate_hz - rate) <= SERVO_RATE_TOLERANCE * rate
    jit_ok = j.p99 <= JITTER_P99_MS
    lines.append(
        f"servo loop under load: {load.rate_hz:.1f} Hz over {load.ticks} ticks (configured "
        f"{rate:g} Hz): {'yes' if rate_ok else 'no'}; |period jitter| p50 {_ms(j.p50)}  "
        f"p99 {_ms(j.p99)}  p99.9 {_ms(j.p999)}  max {_ms(j.max)} ms; goal p99<="
        f"{JITTER_P99_MS:g} ms: {'yes' if jit_ok else 'no'}; periods > 2xT: {load.overruns}")
    c = load.tick_cost
    lines.append(f"servo tick cost under load: p50 {_ms(c.p50)}  p99 {_ms(c.p99)}  "
                 f"max {_ms(c.max)} ms (of a {period * 1e3:g} ms period)")
    lines.append(f"decoder process CPU under load: {load.cpu_share * 100:.1f} % of one core "
                 f"(user+sys / wall over {load.seconds:.1f} s, {os.cpu_count()} cores; includes "
                 f"the simulated drives); the {LOAD_CLIENTS} client processes used "
                 f"{load.client_cpu_s:.1f} s CPU")
    for o in load.clients:
        what = "JOG ±x" if o["role"] == "control" else "PING/STATE"
        lines.append(f"  load client {o['index']} ({o['role']}, {what}, {LOAD_RATE_HZ:g}/s): "
                     f"sent {o['sent']} ({o['sent'] / max(load.seconds, 1e-9):.0f}/s), "
                     f"OK {o['ok']}, ERR {o['errors'] or 'none'}, "
                     f"timeouts {o['timeouts']}" + (f", error: {o['error']}" if o["error"]
                                                    else ""))
    if load.error:
        lines.append(f"  load: {load.error}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    plan = parse_args(argv)
    if plan.switch_interval is not None:
        sys.setswitchinterval(plan.switch_interval)
    t_start = time.monotonic()
    echo_thread = LoopThread("echo").start()
    dec_thread = LoopThread("decoder").start()
    decoder = None
    try:
        try:
            echo_server = echo_thread.call(start_echo_server())
            decoder = dec_thread.call(start_decoder(plan.robot), timeout=120.0)
        except Exception as e:  # noqa: BLE001 - any start-up failure: nothing measured
            print(f"bench_latency: cannot start: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        echo_port = echo_server.sockets[0].getsockname()[1]
        n_drives = len(decoder.bus.node_ids)
        phases = asyncio.run(measure_rtt_and_stop(plan, echo_port, decoder))
        time.sleep(0.2)  # let the server drop the bench sessions (control role released)
        print(f"load: {LOAD_CLIENTS} clients x {LOAD_RATE_HZ:g}/s for {plan.load_seconds:g} s",
              file=sys.stderr, flush=True)
        load = measure_load(decoder, LOAD_CLIENTS, LOAD_RATE_HZ, plan.load_seconds)
        period = decoder.robot.period
    finally:
        if decoder is not None:
            with contextlib.suppress(Exception):
                dec_thread.call(decoder.close(), timeout=10.0)
        dec_thread.stop()
        echo_thread.stop()

    rows = build_rows(plan, phases["series"], phases["stop"], load)
    head = [
        f"decoder latency benchmark: robot {plan.robot} ({n_drives} drives, virtual CAN), "
        f"python {sys.version.split()[0]}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f}, {time.monotonic() - t_start:.0f} s, GIL switch interval "
        f"{sys.getswitchinterval() * 1e3:g} ms"
        + (" (EXPERIMENT: set by --switch-interval)" if plan.switch_interval else ""),
        ("rtt clients: raw asyncio streams (one line in, one line out, sequential, "
         "time.perf_counter_ns; identical code for the echo floor) and gesture_bridge.link."
         "DecoderLink (its own rtts, time.monotonic_ns); series interleaved in blocks of "
         f"{plan.block}, {plan.interval * 1e3:g} ms between requests, {plan.warmup} warm-up "
         "samples dropped"),
        ("stop clock: msg.timestamp of each drive's TPDO1 (python-can virtual bus: time.time() "
         "at the drive's send) - time.time() just before the STOP write; the listener row uses "
         "time.perf_counter() on both sides"),
    ]
    if plan.samples < REQUIRED_SAMPLES or plan.stop_samples < REQUIRED_SAMPLES:
        head.append(f"NOTE: below the {REQUIRED_SAMPLES} samples DESIGN.md §7 asks for "
                    f"(rtt {plan.samples}, stop {plan.stop_samples})"
                    + (" (--quick smoke run)" if plan.quick else ""))
    text = "\n".join(head) + "\n\n" + report(plan, rows, phases["stop"], load, period)
    print(text, flush=True)
    failed = failures(plan, rows, load)
    for f in failed:
        print(f"bench_latency: measurement failed: {f}", file=sys.stderr)
    if plan.json is not None:
        write_json(plan.json, plan, rows, load, phases["stop"].stuck_enables, failed)
    return 1 if failed else 0


def write_json(path: str, plan: Plan, rows: Sequence[Row], load: LoadResult,
               stuck_enables: int, failed: Sequence[str]) -> None:
    """The figures as JSON (milliseconds; NaN where nothing was measured)."""
    doc = {
        "plan": asdict(plan),
        "rows": [{**asdict(r), "summary": asdict(r.summary)} for r in rows],
        "servo": {"rate_hz": load.rate_hz, "ticks": load.ticks, "jitter_ms": asdict(load.jitter),
                  "tick_cost_ms": asdict(load.tick_cost), "overruns": load.overruns},
        "cpu_share": load.cpu_share,
        "clients": [{k: v for k, v in o.items() if k != "rtt_ms"} for o in load.clients],
        "stuck_enables": stuck_enables,
        "failed": list(failed),
    }
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=2, allow_nan=True)
        fh.write("\n")


if __name__ == "__main__":
    sys.exit(main())
