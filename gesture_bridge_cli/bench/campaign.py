"""Shared pieces of the standing campaign (``tools/fuzz_decoder.py``, ``tools/soak.py``,
``tools/faults.py``, and ``tools/eval_teleop.py``): the decoder under test in a process of
its own, a line client, reply parsing, and two small helper programs the fault scripts run
as separate processes.

Nothing here patches the decoder; everything goes over its TCP port, its ``--can-log`` bus
log and ``/proc/PID/status``, as a user's own scripts would.

Helper programs (``python -m gesture_bridge_cli.bench.campaign flood|jogger ...``, started
by :func:`helper`), so a flood or a client to SIGKILL runs in another process (and on
another core) than the one measuring:

- ``flood HOST PORT N hello|nohello [LINE]``: N connections, each writing ``LINE`` (default
  ``STATE``) 50 times per write as fast as the socket takes it, and reading (discarding)
  every reply so that the decoder never drops it as a slow reader. Prints ``flooding N``
  once connected, and the lines written per connection when stdin closes or on SIGTERM.
- ``jogger HOST PORT ARM AXIS TTL``: ``HELLO role=control`` then ``JOG arm=ARM axis=AXIS ttl=TTL``
  every 50 ms until killed; prints ``jogging`` after the first OK.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from decoder import protocol as p

BANNER_RE = re.compile(rb"\((\d+) drives .*listening on (\S+):(\d+)")
REST_MODES = ("idle", "stopped", "fault")
"""STATE ``mode=`` values of a robot that is not commanded to move."""
REST_EPS = 2e-6
"""Joint positions (rad, m) closer than this are the same: STATE prints 6 decimals."""


# --- the decoder under test ------------------------------------------------------------


class DecoderProcess:
    """``gesture-bridge decoder`` as a user starts it (``python -m gesture_bridge_cli
    decoder``), its output in ``log_path``; ``port`` 0 takes a free one (read from the
    banner, which :attr:`banner` keeps). The demo and the campaign tools start their
    decoders with it."""

    def __init__(self, robot: str = "baxter", extra: list[str] | None = None, port: int = 0,
                 workdir: str | None = None, source: str | None = None) -> None:
        self.robot = robot
        self.source = source
        """A directory holding other ``decoder/`` and ``gesture_bridge/`` packages to run
        (say an older commit's, from ``git archive``); None: the installed ones."""
        self.extra = list(extra or [])
        self.requested_port = port
        self.workdir = Path(workdir or tempfile.mkdtemp(prefix="gb-campaign-"))
        self.log_path = self.workdir / "decoder.out"
        self.proc: subprocess.Popen | None = None
        self.port = 0
        self.drives = 0
        self.starts = 0
        self.banner = ""
        """The decoder's ``... listening on HOST:PORT`` line of its last start."""

    def start(self, timeout: float = 60.0) -> DecoderProcess:
        self.starts += 1
        log_path = self.workdir / f"decoder-{self.starts}.out"
        self.log_path = log_path
        out = open(log_path, "wb")  # noqa: SIM115 - the child writes it until it ends
        cmd = [sys.executable, "-m", "gesture_bridge_cli", "decoder", "--port",
               str(self.port or self.requested_port), "--robot", self.robot, *self.extra]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        if self.source:
            env["PYTHONPATH"] = os.pathsep.join(
                [self.source, *filter(None, [os.environ.get("PYTHONPATH")])])
        self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=env,
                                     cwd=self.source or None)
        out.close()
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            text = log_path.read_bytes()
            m = BANNER_RE.search(text)
            if m and text.find(b"\n", m.end()) >= 0:  # the whole line: the whole port
                self.drives, self.port = int(m.group(1)), int(m.group(3))
                line = text[text.rfind(b"\n", 0, m.start()) + 1:text.find(b"\n", m.end())]
                self.banner = line.decode(errors="replace").rstrip("\r")
                return self
            if self.proc.poll() is not None:
                raise RuntimeError(f"decoder exited {self.proc.returncode} before serving: "
                                   f"{text.decode(errors='replace')[-2000:]}")
            time.sleep(0.05)
        self.kill()
        raise RuntimeError(f"decoder did not print its banner within {timeout:g} s")

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait(10)

    def close(self) -> int | None:
        """SIGTERM, then SIGKILL after 20 s; the exit status."""
        if self.proc is None:
            return None
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
            if self.wait(20) is None:
                self.kill()
        return self.proc.returncode

    def output(self) -> str:
        return "".join(self.workdir.joinpath(f"decoder-{k}.out").read_text(errors="replace")
                       for k in range(1, self.starts + 1))

    def tracebacks(self) -> int:
        return self.output().count("Traceback (most recent call last)")


@dataclass
class Target:
    host: str
    port: int
    decoder: DecoderProcess | None
    """None when the tool connects to a decoder it did not start (``--connect``)."""
    pid: int | None
    token: str | None = None

    def hello(self, role: str = "monitor", seq: int | None = None) -> str:
        return p.format_request(p.Hello(seq=seq, role=role, token=self.token))


def add_target_arguments(ap: argparse.ArgumentParser, default_robot: str = "baxter") -> None:
    g = ap.add_argument_group("decoder under test")
    g.add_argument("--connect", metavar="HOST:PORT",
                   help="target a running decoder instead of starting one")
    g.add_argument("--pid", type=int, help="with --connect: the decoder's pid (for RSS)")
    g.add_argument("--token", help="the decoder's token, carried by every HELLO")
    g.add_argument("--robot", default=default_robot,
                   help=f"robot of the decoder started here (default {default_robot})")
    g.add_argument("--decoder-source", metavar="DIR",
                   help="run the decoder from the packages in DIR (e.g. an older commit: "
                        "git archive COMMIT decoder gesture_bridge | tar -x -C DIR)")
    g.add_argument("--decoder-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the decoder started here (repeatable, e.g. "
                        "--decoder-arg=--drives --decoder-arg=process)")


def parse_endpoint(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT")
    return host or "127.0.0.1", int(port)


@contextlib.contextmanager
def decoder_target(args: argparse.Namespace, extra: list[str] | None = None):
    """The :class:`Target` the arguments name: a decoder started here (closed at the end)
    or the running one of ``--connect``."""
    if args.connect:
        host, port = parse_endpoint(args.connect)
        yield Target(host, port, None, args.pid, args.token)
        return
    dec = DecoderProcess(args.robot, [*args.decoder_arg, *(extra or [])],
                         source=args.decoder_source)
    if args.token:
        dec.extra += ["--token", args.token]
    dec.start()
    try:
        yield Target("127.0.0.1", dec.port, dec, dec.pid, args.token)
    finally:
        dec.close()


def rss_kib(pid: int | None) -> int | None:
    """Resident set size of a process (``VmRSS``, KiB), None if unknown."""
    if pid is None:
        return None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


# --- replies ----------------------------------------------------------------------------


def reply_code(text: str) -> str:
    """``OK``, the ERR code, or ``MALFORMED`` for a line that is not a reply."""
    try:
        r = p.parse_reply(text)
    except p.ProtocolError:
        return "MALFORMED"
    if isinstance(r, p.Ok):
        return "OK"
    if isinstance(r, p.Err):
        return r.code.value
    return "EVENT"


def reply_seq(text: str) -> int | None:
    head = text.split(" ", 1)[0]
    return int(head) if head.isdigit() else None


def fields(text: str) -> dict[str, str]:
    """The ``key=value`` fields of an OK reply or an event."""
    return dict(w.split("=", 1) for w in text.split()[2:] if "=" in w)


def positions(state: dict[str, str]) -> list[float]:
    """Every joint and gripper position of a STATE reply, in a fixed order."""
    out: list[float] = []
    for k in sorted(state):
        if k.endswith(".q") or k.endswith(".grip"):
            out += [float(v) for v in state[k].split(",")]
    return out


def tcp(state: dict[str, str], arm: str) -> np.ndarray:
    return np.array([float(v) for v in state[f"{arm}.tcp"].split(",")[:3]])


def moved(a: list[float], b: list[float]) -> float:
    """Largest joint displacement between two STATE snapshots."""
    if len(a) != len(b) or not a:
        return float("inf") if len(a) != len(b) else 0.0
    return float(max(abs(x - y) for x, y in zip(a, b)))


def ms(seconds: float) -> str:
    return "-" if seconds != seconds else f"{seconds * 1e3:.1f} ms"


# --- a line client ----------------------------------------------------------------------


class Conn:
    """One connection as ``nc`` would make it: write bytes, read lines. Replies go to
    :attr:`replies` with their arrival time, ``*`` events to :attr:`events`."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer
        self.replies: asyncio.Queue[tuple[float, str]] = asyncio.Queue()
        self.events: list[tuple[float, str]] = []
        self.received = 0
        self.texts: list[str] = []
        """Every reply, in arrival order."""
        self.eof = asyncio.Event()
        self.eof_at: float | None = None
        self.reset = False
        self.opened = time.monotonic()
        self._task = asyncio.create_task(self._pump())

    @classmethod
    async def open(cls, host: str, port: int, timeout: float = 10.0) -> Conn:
        reader, writer = await asyncio.wait_for(
            asyncio.open_connection(host, port, limit=1 << 20), timeout)
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return cls(reader, writer)

    async def _pump(self) -> None:
        try:
            while True:
                line = await self.reader.readline()
                if not line:
                    break
                now = time.monotonic()
                text = line.decode("utf-8", "replace").rstrip("\r\n")
                if text.startswith("* "):
                    self.events.append((now, text))
                else:
                    self.received += 1
                    self.texts.append(text)
                    self.replies.put_nowait((now, text))
        except (ConnectionError, OSError):
            self.reset = True
        except ValueError:  # a line over the reader's limit: not a reply
            self.reset = True
        self.eof_at = time.monotonic()
        self.eof.set()

    def write(self, data: str | bytes) -> None:
        if isinstance(data, str):
            data = (data if data.endswith("\n") else data + "\n").encode()
        if not self.writer.is_closing():
            self.writer.write(data)

    async def reply(self, timeout: float = 10.0) -> tuple[float, str]:
        return await asyncio.wait_for(self.replies.get(), timeout)

    async def request(self, line: str, timeout: float = 10.0) -> str:
        self.write(line)
        return (await self.reply(timeout))[1]

    async def ok(self, line: str, timeout: float = 10.0) -> dict[str, str]:
        text = await self.request(line, timeout)
        if reply_code(text) != "OK":
            raise RuntimeError(f"{line!r} -> {text!r}")
        return fields(text)

    def event(self, prefix: str) -> tuple[float, str] | None:
        for t, e in self.events:
            if e.startswith(prefix):
                return t, e
        return None

    async def wait_event(self, prefix: str, timeout: float) -> tuple[float, str] | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = self.event(prefix)
            if found:
                return found
            await asyncio.sleep(0.005)
        return None

    async def half_close(self, timeout: float = 10.0) -> bool:
        """Send EOF and wait for the server's (it answers what it has first); True if it
        closed within ``timeout``."""
        with contextlib.suppress(OSError, RuntimeError):
            if self.writer.can_write_eof() and not self.writer.is_closing():
                self.writer.write_eof()
        try:
            await asyncio.wait_for(self.eof.wait(), timeout)
            return True
        except asyncio.TimeoutError:
            return False

    async def close(self) -> None:
        self._task.cancel()
        with contextlib.suppress(Exception):
            self.writer.close()


async def state(conn: Conn, timeout: float = 10.0) -> dict[str, str]:
    return await conn.ok("STATE", timeout)


async def wait_rest(conn: Conn, timeout: float = 15.0, poll: float = 0.03
                    ) -> tuple[dict[str, str] | None, float]:
    """Poll STATE until the robot holds still (a rest mode, and the same positions twice);
    the last STATE (None on timeout) and when the positions last changed."""
    end = time.monotonic() + timeout
    last = await state(conn)
    changed = time.monotonic()
    while time.monotonic() < end:
        await asyncio.sleep(poll)
        now = await state(conn)
        if moved(positions(now), positions(last)) > REST_EPS:
            changed = time.monotonic()
        elif now.get("mode") in REST_MODES:
            return now, changed
        last = now
    return None, changed


# --- helper programs ------------------------------------------------------------------


def helper(name: str, *args: object) -> subprocess.Popen:
    """Start one of this module's helper programs; its stdout is a pipe."""
    return subprocess.Popen([sys.executable, "-m", "gesture_bridge_cli.bench.campaign", name,
                             *(str(a) for a in args)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_line(proc: subprocess.Popen, word: str, timeout: float = 20.0) -> str:
    """Read the helper's output until a line containing ``word``; raise if it ends first."""
    result: list[str] = []

    def read() -> None:
        for raw in proc.stdout:
            line = raw.decode(errors="replace")
            result.append(line)
            if word in line:
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout)
    if not result or word not in result[-1]:
        raise RuntimeError(f"helper did not say {word!r} within {timeout:g} s: "
                           f"{''.join(result)[-500:]}")
    return result[-1]


def end_helper(proc: subprocess.Popen) -> str:
    """Close the helper's stdin (its signal to stop), then kill it if it lingers."""
    with contextlib.suppress(OSError):
        proc.stdin.close()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    with contextlib.suppress(OSError, ValueError):
        return proc.stdout.read().decode(errors="replace")
    return ""


@dataclass
class _FloodConn:
    sock: socket.socket
    written: int = 0
    errors: list[str] = field(default_factory=list)


def _flood(host: str, port: int, n: int, hello: bool, line: str) -> int:
    stop = threading.Event()
    conns = []
    for _ in range(n):
        s = socket.create_connection((host, port))
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conns.append(_FloodConn(s))
    chunk = (line + "\n").encode() * 50

    def drain(c: _FloodConn) -> None:
        while not stop.is_set():
            try:
                if not c.sock.recv(1 << 16):
                    return
            except OSError:
                return

    def pump(c: _FloodConn) -> None:
        try:
            if hello:
                c.sock.sendall(b"HELLO role=monitor\n")
            while not stop.is_set():
                c.sock.sendall(chunk)
                c.written += 50
        except OSError as e:
            c.errors.append(type(e).__name__)

    threads = [threading.Thread(target=f, args=(c,), daemon=True)
               for c in conns for f in (drain, pump)]
    for t in threads:
        t.start()
    print(f"flooding {n}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with contextlib.suppress(Exception):
        sys.stdin.read()
    stop.set()
    print("written " + " ".join(str(c.written) for c in conns)
          + (" errors " + ",".join(e for c in conns for e in c.errors)
             if any(c.errors for c in conns) else ""), flush=True)
    for c in conns:
        with contextlib.suppress(OSError):
            c.sock.close()
    return 0


def _jogger(host: str, port: int, arm: str, axis: str, ttl: str) -> int:
    s = socket.create_connection((host, port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    f = s.makefile("rb")
    s.sendall(b"HELLO role=control\n")
    if b" OK " not in f.readline():
        print("no control", flush=True)
        return 1
    jog = f"JOG arm={arm} axis={axis} ttl={ttl}\n".encode()
    s.sendall(jog)
    while True:
        reply = f.readline()
        if not reply.startswith(b"*"):
            break
    if b" OK" not in reply:
        print(f"jog refused: {reply!r}", flush=True)
        return 1
    print("jogging", flush=True)
    threading.Thread(target=lambda: [None for _ in f], daemon=True).start()
    while True:
        time.sleep(0.05)
        s.sendall(jog)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Helper programs of the campaign tools.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("flood", help="N connections writing LINE x 50 as fast as possible")
    f.add_argument("host")
    f.add_argument("port", type=int)
    f.add_argument("n", type=int)
    f.add_argument("hello", choices=["hello", "nohello"])
    f.add_argument("line", nargs="?", default="STATE")
    j = sub.add_parser("jogger", help="an owner refreshing a jog every 50 ms until killed")
    j.add_argument("host")
    j.add_argument("port", type=int)
    j.add_argument("arm")
    j.add_argument("axis")
    j.add_argument("ttl")
    a = ap.parse_args(argv)
    if a.cmd == "flood":
        return _flood(a.host, a.port, a.n, a.hello == "hello", a.line)
    return _jogger(a.host, a.port, a.arm, a.axis, a.ttl)


if __name__ == "__main__":
    sys.exit(main())
