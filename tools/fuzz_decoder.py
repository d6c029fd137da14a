"""Mutational fuzzing of the decoder over real sockets, several connections at once.

Seeds: valid lines of every verb, built with ``decoder.protocol``'s request classes and
formatted by :func:`decoder.protocol.format_request` (with and without a seq). Each line
sent is one of them, unmutated or with 1 to 3 mutations: tokens swapped, dropped or
duplicated; numbers replaced by extremes (nan, inf, 1e308, 1e309, 5e-324, 1e-310, -0, huge
ints, unicode digits); keys, verbs and case changed; unicode, control bytes (never
``\\n``), invalid UTF-8; seq extremes; legal 512-byte lines and over-long ones; blank and
whitespace-only lines. Writes are split at random byte positions (sometimes inside a UTF-8
character) or coalesced.

Connections: ``--connections`` of them run sessions one after another, each session of
one kind: ``anon`` (never sends HELLO; short, so the server's HELLO deadline does not end
it), ``monitor`` (HELLO role=monitor first), ``contender`` (HELLO role=control, monitor when
control is held). They keep under the decoder's rate limit (``--rate`` lines/s each) so
that every reply is owed, and end with a half-close (or a QUIT / over-long line the
generator made), waiting for the server's EOF. One more connection, the *owner probe*,
holds control and sends its lines in lockstep with the robot at rest: after a line that
got ``ERR`` it reads STATE again and compares every joint and gripper position
(``motion from rejected lines``); after an OK'd motion it sends HALT and waits for rest.
No other connection can move the robot while the probe holds control.

Counted, and printed at the end (with a JSON ``campaign-result`` line):

- lines sent, replies by code; ``missing replies``: per session, lines owed a reply (every
  line except blank ones, ``\\r``? ``\\n`` with only spaces, which the README documents as
  ignored) minus replies received, once the server closed (nothing is owed after QUIT's
  OK or TOO_LONG: the generator sends nothing after them); ``unexpected replies`` the
  other way;
- ``crashes``: the decoder process died, or a greeted connection (or a young un-greeted
  one) was closed or reset by the server without QUIT or TOO_LONG;
- ``ERR INTERNAL`` replies; ``motion from rejected lines``; tracebacks in the decoder's
  output (own decoder only).

Exit status 0 when crashes, missing and unexpected replies, INTERNAL and motion from
rejected lines are all zero; 1 otherwise; 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import random
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

from decoder import protocol as p
from gesture_bridge_cli.bench import campaign as cg

EXTREMES = ("nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e309", "5e-324",
            "-5e-324", "1e-310", "1e-7", "-0", "-0.0", "0", "+0", "1e-400",
            str(2**63 - 1), str(2**63), str(2**64), str(10**30), "9" * 40, "-" + "9" * 25,
            "0x10", "1_0", ".5", "5.", "1e", "--1", "1..2", "\uff11", "\u0661\u0662",
            "\u00bd", "1\u2003", "")
UNICODE = ("é", "ß", "∞", "\u00a0", "\u2028", "\u2029", "\ufeff", "\u200b", "\u202e",
           "\U0001f916", "\uff21", "ı", "İ", "K", "\u0301", "\ufffd")
CONTROL = tuple(bytes([b]) for b in (*range(0x00, 0x0A), *range(0x0B, 0x20), 0x7F))
BAD_UTF8 = (b"\xff", b"\xfe", b"\xc0\xaf", b"\xed\xa0\x80", b"\xe2\x82", b"\xf4\x90\x80\x80",
            b"\x80", b"\xc3")
KEYS = ("arm", "axis", "frame", "speed", "ttl", "role", "token", "proto", "rate", "topic",
        "approach", "width", "dir", "value", "x", "ARM", "Speed", "", "a" * 40, "k.v")
OWED_NOTHING = frozenset({b"", b"\r"})
UNGREETED_GRACE_S = 1.5
"""An un-greeted connection closed by the server after this age is its HELLO deadline
(issue 10: a few seconds), not a crash; ``anon`` sessions end before it."""


def is_blank(line: bytes) -> bool:
    """A line the README documents as ignored (no reply): only spaces before ``\\n``."""
    body = line[:-1] if line.endswith(b"\n") else line
    body = body[:-1] if body.endswith(b"\r") else body
    return body.strip(b" ") == b""


def short(lines: list[bytes], n: int = 4) -> str:
    """The last ``n`` lines, each cut to 60 bytes, for an example."""
    return " | ".join(repr(x[:60]) + (f"...({len(x)} B)" if len(x) > 60 else "")
                      for x in lines[-n:])


def local_parse(line: bytes) -> p.Request | None:
    try:
        return p.parse_request(line)
    except p.ProtocolError:
        return None


def is_terminal(line: bytes) -> bool:
    """After this line the server closes (QUIT, or TOO_LONG): nothing more is sent."""
    return len(line) > p.MAX_LINE or isinstance(local_parse(line), p.Quit)


# --- the dictionary -----------------------------------------------------------------------


class Generator:
    """Valid seed lines of every verb, and their mutations."""

    def __init__(self, rng: random.Random, arms: list[str], token: str | None) -> None:
        self.rng = rng
        self.arms = arms
        self.arm_choices = arms + (["both"] if len(arms) > 1 else [])
        self.token = token
        self.seq = 0

    def _r(self, lo: float, hi: float) -> float:
        return round(self.rng.uniform(lo, hi), 4)

    def request(self, weights: dict[str, float] | None = None) -> p.Request:
        r, a = self.rng, self.rng.choice
        seq = None if r.random() < 0.25 else self._next_seq()
        verbs = list(p.REQUEST_TYPES)
        w = [(weights or {}).get(v, 1.0) for v in verbs]
        verb = r.choices(verbs, w)[0]
        arm = a(self.arm_choices)
        match verb:
            case "HELLO":
                return p.Hello(seq=seq, role=a(p.ROLES), token=self.token)
            case "JOG":
                return p.Jog(seq=seq, arm=arm, axis=a(p.AXES),
                             frame=a([None, "base", "tool", "fz"]),
                             speed=a([1.0, 0.5, 0.05, self._r(0.01, 1)]),
                             ttl=a([None, 0.05, 0.2, self._r(0.01, 0.3)]))
            case "SPEED":
                return p.Speed(seq=seq, value=a([None, 0.01, 0.2, 1.0, self._r(0.01, 1)]))
            case "FRAME":
                if r.random() < 0.5:
                    return p.FrameRequest(seq=seq, name=a(["base", "tool", "fz", "table"]))
                ang = r.uniform(-math.pi, math.pi)
                return p.FrameRequest(seq=seq, name=a(["fz", "g1"]),
                               pose=(self._r(-1, 1), self._r(-1, 1), self._r(-1, 1),
                                     0.0, 0.0, math.sin(ang / 2), math.cos(ang / 2)))
            case "SUBSCRIBE":
                return p.Subscribe(seq=seq, rate=a([0.0, 0.0, 1.0, 10.0]))
            case "MOVE":
                return p.Move(seq=seq, arm=a(self.arms), x=self._r(0.3, 0.8),
                              y=self._r(-0.5, 0.5), z=self._r(-0.3, 0.4),
                              frame=a(["base", "fz"]), approach=a([0.0, 0.05]),
                              speed=a([1.0, 0.5, self._r(0.05, 1)]))
            case "SERVO":
                ang = r.uniform(-math.pi, math.pi)
                return p.Servo(seq=seq, arm=a(self.arms),
                               xyz=(self._r(0.3, 0.8), self._r(-0.5, 0.5), self._r(-0.3, 0.4)),
                               quat=a([None, (0.0, 0.0, math.sin(ang / 2), math.cos(ang / 2))]),
                               grip=a([None, None, self._r(0, 0.08)]),
                               frame=a(["base", "fz"]), ttl=a([None, 0.05, 0.2]),
                               speed=a([1.0, 0.5, self._r(0.05, 1)]))
            case "GRIP":
                if r.random() < 0.3:
                    return p.Grip(seq=seq, arm=a(self.arms), width=self._r(0, 0.08))
                return p.Grip(seq=seq, arm=a(self.arms), action=a(["open", "close"]))
            case "ROTATE":
                return p.Rotate(seq=seq, arm=a([None, *self.arms]), direction=a(["left",
                                                                                 "right"]))
        kind = p.REQUEST_TYPES[verb]
        if issubclass(kind, p.Primitive):
            return kind(seq=seq, arm=a([None, *self.arms]))
        return kind(seq=seq)

    def _next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def line(self, weights: dict[str, float] | None = None, mutate: float = 0.8) -> bytes:
        """One line with its terminator: a valid one, or a mutated one."""
        text = p.format_request(self.request(weights))
        r = self.rng
        if r.random() >= mutate:
            return (text + ("\r\n" if r.random() < 0.1 else "\n")).encode()
        special = r.random()
        if special < 0.03:
            return r.choice([b"\n", b"   \n", b"\r\n", b" \r\n", b"\x0b\n", b"\x0c\n",
                             b"\t\n", b"\x0b \x0c\n", b"\x00\n", b"\r\r\n"])
        if special < 0.06:  # the longest legal line, and one byte over it
            n = p.MAX_LINE - 1 - len(text) + (1 if r.random() < 0.4 else 0)
            return (text + " " * max(n, 1) + "\n").encode()
        if special < 0.08:
            return (text + " x" * r.randint(256, 2000) + "\n").encode()
        toks = text.split(" ")
        for _ in range(r.choice((1, 1, 2, 3))):
            toks = self._mutate_tokens(toks)
        data = " ".join(toks).encode("utf-8", "surrogatepass")
        if r.random() < 0.15:
            data = self._mutate_bytes(data)
        data = data.replace(b"\n", b"")
        return data + (b"\r\n" if r.random() < 0.1 else b"\n")

    def _mutate_tokens(self, toks: list[str]) -> list[str]:
        r = self.rng
        toks = list(toks) or [""]
        i = r.randrange(len(toks))
        op = r.randrange(13)
        if op == 0 and len(toks) > 1:
            j = r.randrange(len(toks))
            toks[i], toks[j] = toks[j], toks[i]
        elif op == 1:
            del toks[i]
        elif op == 2:
            toks.insert(i, toks[i])
        elif op in (3, 4, 5):  # a number (a value, or a positional) becomes an extreme
            nums = [k for k, t in enumerate(toks) if _numeric(t.partition("=")[2] or t)]
            k = r.choice(nums) if nums else i
            key, eq, _ = toks[k].partition("=")
            toks[k] = (key + eq if eq else "") + r.choice(EXTREMES)
        elif op == 6:
            key = r.choice(KEYS)
            toks.insert(i, f"{key}={r.choice(EXTREMES + ('left', 'x', '+z', 'control'))}")
        elif op == 7:
            t = toks[i]
            pos = r.randrange(len(t) + 1)
            toks[i] = t[:pos] + r.choice(UNICODE) + t[pos:]
        elif op == 8:
            toks[i] = r.choice([toks[i].lower(), toks[i].upper(), toks[i].swapcase(),
                                toks[i] + "=", "=" + toks[i], toks[i].replace("=", "==")])
        elif op == 9:  # another verb in front of these arguments
            k = 1 if toks and toks[0].isdigit() and len(toks) > 1 else 0
            toks[k] = r.choice(sorted(p.VERBS) + ["HELO", "STOPP", "", "_", "X" * 33])
        elif op == 10:  # seq extremes
            seq = r.choice([str(p.MAX_SEQ), str(p.MAX_SEQ + 1), "9" * 20, "9" * 21, "0",
                            "00", "-1", "+1", "1.0", "\uff11"])
            if toks and toks[0].isdigit():
                toks[0] = seq
            else:
                toks.insert(0, seq)
        elif op == 11:
            toks.insert(i, "")  # a run of spaces
            toks.insert(i, "")
        else:
            toks.append(r.choice(toks))
        return toks

    def _mutate_bytes(self, data: bytes) -> bytes:
        r = self.rng
        pos = r.randrange(len(data) + 1)
        ins = r.choice(CONTROL) if r.random() < 0.6 else r.choice(BAD_UTF8)
        return data[:pos] + ins + data[pos:]


def _numeric(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def regression_sessions(arm: str, tcp: tuple[float, float, float]
                        ) -> list[tuple[str, list[tuple[bytes, str | None]]]]:
    """Fixed sessions sent before the random ones: (greeting, [(line, expected)]) with
    expected ``OK``, ``ERR`` (any code) or None (no reply: a blank line). Issue 10's
    findings and what the README promises about them; the MOVEs go 5 cm below the tool
    (``tcp``, where it was at the start), a target within reach."""
    x, y, z = tcp
    move = f"MOVE arm={arm} {x:.4f} {y:.4f} {z - 0.05:.4f} speed="
    return [
        ("control", [((f"901 {move}5e-324\n").encode(), "ERR"), (b"902 STATE\n", "OK")]),
        ("control", [((f"903 {move}1e-310\n").encode(), "ERR")]),  # (a HALT behind it
        ("control", [((f"905 {move}1e-7\n").encode(), "ERR")]),    # would void the plan)
        ("monitor", [(b"\x0b\n", "ERR"), (b"\x0c\n", "ERR"), (b"\n", None),
                     (b"   \n", None), (b"\r\n", None), (b"907 PING\n", "OK")]),
        ("monitor", [(b"908 SPEED\n", "OK")]),
        ("anon", [(b"909 HALT\n", "OK")]),
        ("monitor", [(b"910 STOP\n", "OK"), (b"911 QUIT\n", "OK")]),
        ("control", [(b"912 ENABLE\n", "OK")]),
    ]


OWNER_WEIGHTS = {"JOG": 6, "SERVO": 3, "MOVE": 3, "GRIP": 2, "SPEED": 2, "FRAME": 2, "ROTATE": 1,
                 "HELLO": 0.5, "STOP": 0.2, "ENABLE": 0.5, "QUIT": 0.2, "SUBSCRIBE": 0.3}
OTHER_WEIGHTS = {"STOP": 0.05, "QUIT": 0.3, "SUBSCRIBE": 0.3}


# --- the run ------------------------------------------------------------------------------


@dataclass
class Tally:
    lines: int = 0
    blank: int = 0
    terminal: int = 0
    split_writes: int = 0
    sessions: Counter = field(default_factory=Counter)
    codes: Counter = field(default_factory=Counter)
    missing: int = 0
    unexpected: int = 0
    crashes: int = 0
    decoder_died: bool = False
    closed_ungreeted: int = 0
    refused_at_connect: int = 0
    motion_checked: int = 0
    motion_rejected: int = 0
    no_rest: int = 0
    probe_desync: int = 0
    regression: int = 0
    regression_failed: int = 0
    examples: dict[str, list[str]] = field(default_factory=dict)

    def example(self, kind: str, text: str, keep: int = 5) -> None:
        self.examples.setdefault(kind, [])
        if len(self.examples[kind]) < keep:
            self.examples[kind].append(text)


class MissingReply(Exception):
    def __init__(self, line: bytes, timeout: float) -> None:
        super().__init__(f"no reply within {timeout:g} s to {line!r}")
        self.line, self.timeout = line, timeout


class Fuzz:
    def __init__(self, args: argparse.Namespace, target: cg.Target, arms: list[str]) -> None:
        self.args = args
        self.target = target
        self.rng = random.Random(args.seed)
        self.arms = arms
        self.t = Tally()
        self.budget = args.lines
        self.deadline = time.monotonic() + args.seconds if args.seconds else math.inf
        self.stopping = False

    def take(self) -> bool:
        if self.budget <= 0 or time.monotonic() > self.deadline or self.stopping:
            return False
        self.budget -= 1
        return True

    async def write(self, conn: cg.Conn, data: bytes, rng: random.Random) -> None:
        if len(data) > 3 and rng.random() < 0.15:
            self.t.split_writes += 1
            cuts = sorted(rng.sample(range(1, len(data)), min(len(data) - 1,
                                                              rng.randint(1, 3))))
            last = 0
            for c in [*cuts, len(data)]:
                conn.write(data[last:c])
                last = c
                await conn.writer.drain()
                await asyncio.sleep(rng.choice((0, 0, 0.001, 0.005)))
        else:
            conn.write(data)

    def account(self, line: bytes) -> bool:
        """Count a line about to be sent; True if it is owed a reply."""
        self.t.lines += 1
        if is_blank(line):
            self.t.blank += 1
            return False
        return True

    def session_end(self, kind: str, conn: cg.Conn, owed: int, sent: list[bytes],
                    terminal: bool, greeted: bool) -> None:
        self.t.sessions[kind] += 1
        got = conn.received
        if any("no HELLO within" in text for text in conn.texts):
            # A session whose HELLO was mutated (or never sent) is un-greeted: the decoder
            # closes it at its HELLO deadline, saying so; what came after is not owed.
            self.t.closed_ungreeted += 1
            return
        if got < owed:
            self.t.missing += owed - got
            self.t.example("missing", f"{kind} session: {owed - got} of {owed} replies "
                                      f"missing; last lines sent: {short(sent)}")
        elif got > owed:
            self.t.unexpected += got - owed
            self.t.example("unexpected", f"{kind} session: {got} replies to {owed} lines")

    async def drain(self, conn: cg.Conn, owed: int, timeout: float) -> None:
        end = time.monotonic() + timeout
        while conn.received < owed and time.monotonic() < end and not conn.eof.is_set():
            await asyncio.sleep(0.005)

    def dropped(self, kind: str, conn: cg.Conn, greeted: bool, sent: list[bytes]) -> None:
        age = (conn.eof_at or time.monotonic()) - conn.opened
        if not greeted and age > UNGREETED_GRACE_S:
            self.t.closed_ungreeted += 1
            return
        self.t.crashes += 1
        self.t.example("crash", f"{kind} session closed by the server after {age:.2f} s "
                                f"({'reset' if conn.reset else 'EOF'}); last lines sent: "
                                f"{short(sent)}")

    async def open(self) -> cg.Conn | None:
        for _ in range(100):
            conn = await cg.Conn.open(self.target.host, self.target.port)
            try:
                _, text = await asyncio.wait_for(conn.replies.get(), 0.05)
            except asyncio.TimeoutError:
                return conn
            if "too many connections" in text:
                self.t.refused_at_connect += 1
                await conn.close()
                await asyncio.sleep(0.05)
                continue
            conn.replies.put_nowait((time.monotonic(), text))  # not ours: keep it
            return conn
        return None

    # --- other connections ----------------------------------------------------------------

    async def other(self, index: int) -> None:
        rng = random.Random(self.args.seed * 1000 + index)
        gen = Generator(rng, self.arms, self.target.token)
        kinds = ("anon", "monitor", "contender")
        n = index
        while not self.stopping and self.budget > 0 and time.monotonic() < self.deadline:
            kind = kinds[n % len(kinds)]
            n += 1
            await self.session(kind, rng, gen)

    async def regression(self) -> None:
        """The fixed sessions of :func:`regression_sessions`, one after another."""
        rng = random.Random(self.args.seed)
        for greeting, lines in regression_sessions(self.arms[0], self.tcp):
            kind = {"control": "contender"}.get(greeting, greeting)
            await self.session(kind, rng, None, fixed=lines)

    async def session(self, kind: str, rng: random.Random, gen: Generator | None,
                      fixed: list[tuple[bytes, str | None]] | None = None) -> None:
        conn = await self.open()
        if conn is None:
            return
        owed, sent, greeted, terminal, first_reply = 0, [], False, False, 0
        start = time.monotonic()
        limit = rng.randint(20, 800) if fixed is None else len(fixed)
        period = 1.0 / self.args.rate
        try:
            if kind != "anon":
                for role in (("control", "monitor") if kind == "contender" else ("monitor",)):
                    line = (self.target.hello(role) + "\n").encode()
                    self.account(line)
                    owed += 1
                    sent.append(line)
                    conn.write(line)
                    await self.drain(conn, owed, 10.0)
                    if not conn.replies.empty():
                        _, text = conn.replies.get_nowait()
                        self.t.codes[cg.reply_code(text)] += 1
                        if cg.reply_code(text) == "OK":
                            greeted = True
                            break
            next_t = time.monotonic()
            first_reply = conn.received
            for k in range(limit):
                if kind == "anon" and time.monotonic() - start > UNGREETED_GRACE_S * 0.6:
                    break
                if conn.eof.is_set() or (fixed is None and not self.take()):
                    break
                line = gen.line(OTHER_WEIGHTS) if fixed is None else fixed[k][0]
                if self.account(line):
                    owed += 1
                sent.append(line)
                if fixed is not None:  # a fixed session goes out in one write
                    if k == limit - 1:
                        conn.write(b"".join(sent[-limit:]))
                    continue
                await self.write(conn, line, rng)
                self.count_replies(conn)
                if is_terminal(line):
                    terminal = True
                    self.t.terminal += 1
                    break
                next_t += period
                while owed - conn.received > self.args.window and not conn.eof.is_set():
                    await asyncio.sleep(0.002)
                await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            await conn.writer.drain()
            if terminal:
                await self.drain(conn, owed, 15.0)
                if not await conn.half_close(5.0):
                    pass  # QUIT refused (ERR RATE, BUSY): closed by us below
            else:
                closed_early = conn.eof.is_set()  # by the server, before our EOF
                if not await conn.half_close(15.0):
                    self.t.example("no close", f"{kind}: no EOF 15 s after our EOF")
                if closed_early:
                    self.dropped(kind, conn, greeted, sent)
        except (ConnectionError, OSError):
            if not terminal:
                self.dropped(kind, conn, greeted, sent)
        finally:
            if fixed is not None:
                self.check_fixed(conn, fixed, first_reply)
            self.count_replies(conn)
            self.session_end(kind, conn, owed, sent, terminal, greeted)
            await conn.close()

    def check_fixed(self, conn: cg.Conn, fixed: list[tuple[bytes, str | None]],
                    skip: int) -> None:
        """Each fixed line got the reply it should (in order; blank lines none)."""
        got = conn.texts[skip:]
        by_seq = {cg.reply_seq(t): t for t in got if cg.reply_seq(t) is not None}
        unnumbered = iter([t for t in got if cg.reply_seq(t) is None])
        want = [(line, exp) for line, exp in fixed if exp is not None]
        self.t.regression += len(want)
        for line, exp in want:
            seq = cg.reply_seq(line.decode(errors="replace"))
            text = (by_seq.get(seq) if seq is not None else next(unnumbered, None)) \
                or "(no reply)"
            code = cg.reply_code(text)
            if (exp == "OK") != (code == "OK") or code in ("MALFORMED", "EVENT"):
                self.t.regression_failed += 1
                self.t.example("regression", f"{line!r} -> {text[:120]!r}, expected {exp}",
                               keep=10)

    def count_replies(self, conn: cg.Conn) -> None:
        while not conn.replies.empty():
            _, text = conn.replies.get_nowait()
            code = cg.reply_code(text)
            self.t.codes[code] += 1
            if code == "INTERNAL":
                self.t.example("INTERNAL", text)

    # --- the owner probe ------------------------------------------------------------------

    async def probe(self) -> None:
        rng = random.Random(self.args.seed * 7919)
        gen = Generator(rng, self.arms, self.target.token)
        while not self.stopping and self.budget > 0 and time.monotonic() < self.deadline:
            conn = await self.open()
            if conn is None:
                return
            sent: list[bytes] = []
            owed = [0]
            self.t.sessions["owner"] += 1
            try:
                await self.probe_session(conn, gen, rng, sent, owed)
            except MissingReply as e:  # counted as missing below; a new session
                self.t.example("probe", f"no reply within {e.timeout:g} s to {e.line!r}; last "
                                        f"replies: {conn.texts[-3:]}")
            except (ConnectionError, OSError, asyncio.TimeoutError) as e:
                if not conn.eof.is_set() or not sent or not is_terminal(sent[-1]):
                    self.t.crashes += 1
                    self.t.example("crash", f"owner probe: {type(e).__name__} {e}; last "
                                            f"lines sent: {short(sent)}; last replies: "
                                            f"{conn.texts[-3:]}")
            finally:
                if not conn.eof.is_set():
                    await conn.half_close(10.0)
                if conn.received < owed[0]:
                    self.t.missing += owed[0] - conn.received
                    self.t.example("missing", f"owner probe: {owed[0] - conn.received} of "
                                              f"{owed[0]} missing; last: {short(sent)}")
                await conn.close()

    async def probe_session(self, conn: cg.Conn, gen: Generator, rng: random.Random,
                            sent: list[bytes], owed: list[int]) -> None:
        """Lockstep lines until the budget is spent or a QUIT / TOO_LONG ends the session;
        ``sent`` and ``owed[0]`` are kept up to date for the caller."""

        async def send(line: bytes, timeout: float = 20.0) -> str | None:
            sent.append(line)
            is_owed = self.account(line)
            await self.write(conn, line, rng)
            if not is_owed:
                return None
            owed[0] += 1
            try:
                _, text = await conn.reply(timeout)
            except asyncio.TimeoutError:
                raise MissingReply(line, timeout) from None
            code = cg.reply_code(text)
            self.t.codes[code] += 1
            if code == "INTERNAL":
                self.t.example("INTERNAL", f"{line!r} -> {text}")
            return text

        async def rest() -> list[float] | None:
            end = time.monotonic() + 15.0
            last = None
            while time.monotonic() < end:
                text = await send(b"STATE\n")
                st = cg.fields(text) if cg.reply_code(text) == "OK" else {}
                pos = cg.positions(st)
                if last is not None and st.get("mode") in cg.REST_MODES \
                        and cg.moved(pos, last) <= cg.REST_EPS:
                    self.drives = st.get("drives", "")
                    return pos
                last = pos
                await asyncio.sleep(0.03)
            self.t.no_rest += 1
            return None

        control = False
        before: list[float] | None = None
        self.drives = "enabled"
        while self.take():
            if not control:
                text = await send((self.target.hello("control") + "\n").encode())
                control = cg.reply_code(text) == "OK"
                if control:
                    await send(b"HALT\n")
                    before = await rest()
            if control and before is not None and self.drives not in ("enabled", "disabling"):
                await send(b"ENABLE\n", timeout=30.0)
                before = await rest()
            line = gen.line(OWNER_WEIGHTS)
            req = local_parse(line)
            check = control and before is not None
            text = await send(line)
            if is_terminal(line):
                self.t.terminal += 1
                await asyncio.wait_for(conn.eof.wait(), 10.0)
                return
            if text is None:
                continue
            seq = cg.reply_seq(text)
            if req is not None and req.seq is not None and seq != req.seq:
                self.t.probe_desync += 1
                self.t.example("probe desync", f"{line!r} -> {text}")
                continue
            code = cg.reply_code(text)
            if isinstance(req, p.Hello) or (req is None and b"hello" in line.lower()):
                control = False  # a HELLO may have given control away
                continue
            if code != "OK" and check:
                after = await send(b"STATE\n")
                pos = cg.positions(cg.fields(after)) if cg.reply_code(after) == "OK" else []
                self.t.motion_checked += 1
                d = cg.moved(pos, before)
                if d > cg.REST_EPS:
                    self.t.motion_rejected += 1
                    self.t.example("motion", f"{line!r} -> {text}: moved {d:.6f}")
                    await send(b"HALT\n")
                    before = await rest()
            elif control and code == "OK" and req is not None and (
                    req.moves_robot or isinstance(req, (p.Enable, p.Stop))):
                # (only as the owner: a STOP or HALT OK'd before any HELLO moves nothing, and
                # the STATEs of a wait for rest would be refused until the HELLO deadline)
                # it may be moving, or will again: halt and wait for rest before the next check
                await send(b"HALT\n")
                before = await rest()
            if "needs the control role" in text:
                control = False

    async def watch_decoder(self) -> None:
        dec = self.target.decoder
        while not self.stopping:
            await asyncio.sleep(0.2)
            if dec is not None and not dec.alive():
                self.t.decoder_died = True
                self.t.crashes += 1
                self.stopping = True

    async def run(self) -> None:
        watcher = asyncio.create_task(self.watch_decoder())
        if self.args.regression:
            await self.regression()
        tasks = [asyncio.create_task(self.probe())]
        tasks += [asyncio.create_task(self.other(k)) for k in range(self.args.connections)]
        await asyncio.gather(*tasks, return_exceptions=False)
        self.stopping = True
        await watcher


async def arms_of(target: cg.Target) -> tuple[list[str], tuple[float, float, float]]:
    """The robot's arms, and the first one's tool position."""
    conn = await cg.Conn.open(target.host, target.port)
    try:
        f = await conn.ok(target.hello("monitor"))
        arms = f["arms"].split(",")
        return arms, tuple(cg.tcp(await cg.state(conn), arms[0]))
    finally:
        await conn.half_close(5)
        await conn.close()


def report(f: Fuzz, target: cg.Target, elapsed: float) -> dict:
    t = f.t
    dec = target.decoder
    tracebacks = dec.tracebacks() if dec is not None else None
    replies = sum(t.codes.values())
    where = (f"own decoder pid {dec.pid}, {dec.robot}" if dec is not None
             else f"{target.host}:{target.port}")
    print(f"\nfuzz_decoder: {t.lines} lines in {elapsed:.1f} s ({t.lines / elapsed:.0f}/s) "
          f"over {sum(t.sessions.values())} sessions ({dict(t.sessions)}) against {where}")
    print(f"  lines sent            {t.lines}  (blank {t.blank}, ending in QUIT/TOO_LONG "
          f"{t.terminal}, split writes {t.split_writes})")
    print(f"  replies               {replies}: "
          + ", ".join(f"{k} {v}" for k, v in t.codes.most_common()))
    print(f"  missing replies       {t.missing}")
    print(f"  unexpected replies    {t.unexpected}")
    print(f"  crashes               {t.crashes}  (decoder died: "
          f"{'yes' if t.decoder_died else 'no'}; connections dropped without QUIT/TOO_LONG: "
          f"{t.crashes - int(t.decoder_died)})")
    print(f"  ERR INTERNAL          {t.codes.get('INTERNAL', 0)}")
    print(f"  motion from rejected lines  {t.motion_rejected}  (of {t.motion_checked} "
          f"rejected owner lines checked against STATE)")
    print(f"  closed un-greeted after {UNGREETED_GRACE_S:g} s (HELLO deadline) "
          f"{t.closed_ungreeted}; refused at connect (limit) {t.refused_at_connect}; "
          f"owner probe: no rest {t.no_rest}, desync {t.probe_desync}")
    print(f"  fixed regression lines  {t.regression_failed} of {t.regression} without the "
          "reply they should get")
    if tracebacks is not None:
        print(f"  decoder output        {tracebacks} tracebacks ({dec.workdir})")
    for kind, texts in t.examples.items():
        for text in texts:
            print(f"  e.g. {kind}: {text[:300]}")
    result = {"tool": "fuzz_decoder", "lines": t.lines, "replies": replies,
              "codes": dict(t.codes), "missing": t.missing, "unexpected": t.unexpected,
              "crashes": t.crashes, "decoder_died": t.decoder_died,
              "internal": t.codes.get("INTERNAL", 0), "motion_rejected": t.motion_rejected,
              "motion_checked": t.motion_checked, "closed_ungreeted": t.closed_ungreeted,
              "tracebacks": tracebacks, "regression": t.regression,
              "regression_failed": t.regression_failed, "seconds": round(elapsed, 2)}
    print("campaign-result " + json.dumps(result))
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See the module docstring for what is counted.")
    ap.add_argument("--lines", type=int, default=1_000_000, help="lines to send (default 1e6)")
    ap.add_argument("--seconds", type=float, help="stop after this long (default: no bound)")
    ap.add_argument("--connections", type=int, default=8,
                    help="fuzzing connections besides the owner probe (default 8, at most 14)")
    ap.add_argument("--rate", type=float, default=300.0,
                    help="lines/s per connection, under the 500/s limit (default 300)")
    ap.add_argument("--window", type=int, default=32,
                    help="lines a connection may have unanswered (default 32)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-regression", dest="regression", action="store_false",
                    help="skip the fixed sessions of issue 10's findings sent first")
    ap.add_argument("--quick", action="store_true",
                    help="a bounded run: 3000 lines, 4 connections, at most 60 s")
    cg.add_target_arguments(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.lines = min(a.lines, 3000)
        a.connections = min(a.connections, 4)
        a.seconds = min(a.seconds or 60.0, 60.0)
    if not 0 <= a.connections <= 14:
        ap.error("--connections must be 0..14 (16 connections at most, one kept free)")
    if not 0 < a.rate <= 450:
        ap.error("--rate must be in (0, 450]: over the rate limit replies are not owed")
    if a.lines < 1 or a.window < 1:
        ap.error("--lines and --window must be >= 1")
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with cg.decoder_target(args) as target:
        arms, tcp = asyncio.run(arms_of(target))
        fuzz = Fuzz(args, target, arms)
        fuzz.tcp = tcp
        start = time.monotonic()
        asyncio.run(fuzz.run())
        elapsed = time.monotonic() - start
        if target.decoder is not None and not target.decoder.alive() \
                and not fuzz.t.decoder_died:
            fuzz.t.decoder_died = True
            fuzz.t.crashes += 1
    r = report(fuzz, target, elapsed)
    bad = r["crashes"] or r["missing"] or r["unexpected"] or r["internal"] \
        or r["motion_rejected"] or r["regression_failed"] or r["tracebacks"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
