"""The cell fabric on Zenoh: who is there, the election's messages, cues and gesture events.

The one module of the project that imports :mod:`zenoh` (eclipse-zenoh, the engine
behind ROS 2's rmw_zenoh). Commands to a robot still go over protocol v1 to its
decoder (:mod:`gesture_bridge.link`); the fabric carries only who is in the cell, who
is selected, and the events. Every key expression lives here:

=================================  ==========  ==============================================
key expression                     kind        payload
=================================  ==========  ==============================================
``gb/<cell>/robot/<id>/presence``  liveliness  (none): the agent of robot ``<id>`` is up
``gb/<cell>/robot/<id>/beat``      put         :class:`~.election.Beat` (JSON): lease echoes
``gb/<cell>/robot/<id>/score``     put         :class:`~.election.Ballot` (JSON): its vote
``gb/<cell>/robot/<id>/decision``  put         :class:`~.election.Decision` (JSON)
``gb/<cell>/robot/<id>/event``     put         a cue: ``{"robot", "cue", "key", "detail",
                                               "t"}`` (``selected``, ``not me``, ...)
``gb/<cell>/robot/<id>/gesture``   put         a gesture event: ``{"robot", "gesture",
                                               "phase", "t", "side", "score"}``
=================================  ==========  ==============================================

``<cell>`` and ``<id>`` are plain names (letters, digits, ``-``, ``_``, ``.``). An agent
subscribes to ``gb/<cell>/robot/*/beat``, ``…/score`` and ``…/decision`` and to the
liveliness of ``gb/<cell>/robot/*/presence`` (with history: the members already up);
an observer (the demo, a view) subscribes to ``gb/<cell>/**``.

Configuration (:class:`FabricConfig`): Zenoh *peer* mode; multicast scouting **off**
by default (a cell is configured, not discovered: give ``connect`` endpoints such as
``tcp/10.0.0.1:7447`` and/or ``listen`` endpoints); ``scouting=True`` opts in to
multicast discovery on the LAN. Gossip among connected peers stays on, so a peer that
connects to one member learns the others. The transport lease is 1 s (Zenoh's default
is 10 s) so a vanished host's presence goes within about a second. The election does
not depend on it for safety (its own beats carry the leases, :mod:`.election`).

Fault injection (:class:`FaultHook`, for tests and ``--fabric-fault``): election
messages this process publishes may be dropped, delayed or duplicated, each
independently, from a seeded generator.

Threads: Zenoh calls the subscriber callbacks on its own threads; they only decode and
hand the message to the asyncio loop given at :meth:`CellFabric.open` with
``call_soon_threadsafe``. Every user callback (``on_message``, ``on_presence``,
``on_event``) runs on that loop's thread; publishing is called from it too (Zenoh's put
is thread-safe and does not block on the network: congestion control DROP).
"""

from __future__ import annotations

import asyncio
import json
import logging
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import zenoh

from gesture_bridge.errors import GestureBridgeError

from .election import Ballot, Beat, CellMessageError, Cue, Decision, Message, decode, encode

log = logging.getLogger("gesture_bridge.cell.fabric")

__all__ = ["KEY_ROOT", "CellFabric", "FabricConfig", "FabricError", "FaultHook", "endpoints",
           "key_for", "parse_faults"]

KEY_ROOT = "gb"
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
_KIND_OF = {Beat: "beat", Ballot: "score", Decision: "decision"}
ELECTION_KINDS = ("beat", "score", "decision")
EVENT_KINDS = ("event", "gesture")


class FabricError(GestureBridgeError, ValueError):
    """A fabric that cannot be configured or opened (names what and why)."""


def _check_name(what: str, name: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise FabricError(f"{what} {name!r}: use letters, digits, '-', '_' or '.' "
                          "(it is part of a Zenoh key expression)")
    return name


def key_for(cell: str, robot: str, kind: str) -> str:
    """The key expression of ``kind`` (``presence``, ``beat``, ``score``, ``decision``,
    ``event``, ``gesture``) for ``robot`` (``*`` for every robot) in ``cell``."""
    if kind not in ("presence", *ELECTION_KINDS, *EVENT_KINDS):
        raise FabricError(f"no fabric key for {kind!r}")
    _check_name("cell", cell)
    if robot != "*":
        _check_name("robot id", robot)
    return f"{KEY_ROOT}/{cell}/robot/{robot}/{kind}"


def _robot_of(key: str) -> tuple[str, str] | None:
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != KEY_ROOT or parts[2] != "robot":
        return None
    return parts[3], parts[4]


_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|unixsock-stream|ws)/.+$")


@dataclass(frozen=True)
class FabricConfig:
    """Where and how this process joins the cell's fabric (see the module docstring)."""

    cell: str
    robot: str | None
    """This agent's robot id; None for an observer (no presence token, publishes nothing)."""
    connect: tuple[str, ...] = ()
    """Zenoh endpoints to connect to, e.g. ``tcp/10.0.0.1:7447``."""
    listen: tuple[str, ...] = ()
    """Zenoh endpoints to listen on, e.g. ``tcp/0.0.0.0:7447``; none given: Zenoh's default
    (a random TCP port), which gossip passes on so that peers which connected to one
    member connect to each other directly (peers do not relay for each other)."""
    scouting: bool = False
    """Multicast scouting (discovery on the LAN): off unless asked for."""
    lease: float = 1.0
    """Zenoh transport lease, s: a host that vanished is noticed within about this."""

    def __post_init__(self) -> None:
        _check_name("cell", self.cell)
        if self.robot is not None:
            _check_name("robot id", self.robot)
        for what, eps in (("--fabric-connect", self.connect), ("--fabric-listen", self.listen)):
            for ep in eps:
                if not _ENDPOINT.match(ep):
                    raise FabricError(f"{what} {ep!r}: a Zenoh endpoint is PROTO/ADDRESS, "
                                      "e.g. tcp/10.0.0.1:7447")
        if not 0.1 <= self.lease <= 60:
            raise FabricError(f"fabric lease must be 0.1-60 s, got {self.lease}")

    def zenoh_config(self) -> zenoh.Config:
        c = zenoh.Config()
        c.insert_json5("mode", '"peer"')
        c.insert_json5("scouting/multicast/enabled", json.dumps(self.scouting))
        c.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.listen:  # else Zenoh's own: a random port, so gossip can mesh the peers
            c.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        c.insert_json5("transport/link/tx/lease", str(int(self.lease * 1000)))
        return c


@dataclass
class FaultHook:
    """Drop, delay and duplicate this process's election messages (tests, ``--fabric-fault``).

    ``drop`` and ``dup`` are probabilities per message; ``delay`` a delay in seconds
    given to each message with probability ``delay_p`` (uniform in 0..``delay``);
    ``kinds`` which messages it touches (default: beats, ballots, decisions).
    """

    drop: float = 0.0
    delay: float = 0.0
    delay_p: float = 1.0
    dup: float = 0.0
    seed: int = 0
    kinds: tuple[str, ...] = ELECTION_KINDS
    dropped: int = 0
    delayed: int = 0
    duplicated: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("drop", "dup", "delay_p"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise FabricError(f"fault {name} must be a probability 0-1, got {v}")
        if not 0.0 <= self.delay <= 10.0:
            raise FabricError(f"fault delay must be 0-10 s, got {self.delay}")
        for k in self.kinds:
            if k not in ELECTION_KINDS:
                raise FabricError(f"fault kinds: {k!r} is not one of {', '.join(ELECTION_KINDS)}")
        self._rng = random.Random(self.seed)

    def plan(self, kind: str) -> list[float]:
        """Delays (s) at which to publish one message of ``kind``: [] drops it."""
        if kind not in self.kinds:
            return [0.0]
        if self._rng.random() < self.drop:
            self.dropped += 1
            return []
        out = [self._one_delay()]
        if self._rng.random() < self.dup:
            self.duplicated += 1
            out.append(self._one_delay())
        return out

    def _one_delay(self) -> float:
        if self.delay and self._rng.random() < self.delay_p:
            self.delayed += 1
            return self._rng.uniform(0.0, self.delay)
        return 0.0


def parse_faults(text: str) -> FaultHook:
    """``drop=0.2,delay=0.05,dup=0.1,seed=3[,kinds=score+beat]`` → a :class:`FaultHook`."""
    kw: dict = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        if not sep:
            raise FabricError(f"--fabric-fault {text!r}: {part!r} is not NAME=VALUE")
        try:
            if name in ("drop", "delay", "dup", "delay_p"):
                kw[name] = float(value)
            elif name == "seed":
                kw[name] = int(value)
            elif name == "kinds":
                kw[name] = tuple(value.split("+"))
            else:
                raise FabricError(f"--fabric-fault {text!r}: unknown fault {name!r} (drop, "
                                  "delay, delay_p, dup, seed, kinds)")
        except ValueError as e:
            if isinstance(e, FabricError):
                raise
            raise FabricError(f"--fabric-fault {text!r}: {name}={value!r} is not a number") \
                from None
    return FaultHook(**kw)


class CellFabric:
    """One process's membership of the cell's fabric (see the module docstring).

    Args:
        config: cell, robot id (None: observer), endpoints, scouting.
        on_message: every election message from another robot (decoded).
        on_presence: ``(robot, up)`` as presence tokens appear and vanish.
        on_event: every cue or gesture event (dict with ``"kind"``: ``event`` or
            ``gesture``, and ``"robot"``), this process's own included (observers).
        faults: a :class:`FaultHook` for this process's election messages.
    """

    def __init__(self, config: FabricConfig, *,
                 on_message: Callable[[Message], None] | None = None,
                 on_presence: Callable[[str, bool], None] | None = None,
                 on_event: Callable[[dict], None] | None = None,
                 faults: FaultHook | None = None) -> None:
        self.config = config
        self.on_message = on_message or (lambda m: None)
        self.on_presence = on_presence or (lambda r, up: None)
        self.on_event = on_event
        self.faults = faults
        self.present: set[str] = set()
        """Robots whose presence token is up (this one included once open)."""
        self.bad_messages = 0
        self._session: zenoh.Session | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._entities: list = []
        self._publishers: dict[str, zenoh.Publisher] = {}

    # --- life cycle --------------------------------------------------------------------

    def open(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        """Open the Zenoh session, declare presence and subscribe (call on the loop)."""
        self._loop = loop or asyncio.get_running_loop()
        try:
            session = zenoh.open(self.config.zenoh_config())
        except zenoh.ZError as e:
            raise FabricError(f"cannot open the Zenoh session ({e}): check --fabric-listen "
                              "endpoints (a port in use?)") from None
        self._session = session
        cell = self.config.cell
        for kind in ELECTION_KINDS:
            self._entities.append(session.declare_subscriber(
                key_for(cell, "*", kind), self._on_sample))
        if self.on_event is not None:
            for kind in EVENT_KINDS:
                self._entities.append(session.declare_subscriber(
                    key_for(cell, "*", kind), self._on_event_sample))
        self._entities.append(session.liveliness().declare_subscriber(
            key_for(cell, "*", "presence"), self._on_presence_sample, history=True))
        robot = self.config.robot
        if robot is not None:
            for kind in (*ELECTION_KINDS, *EVENT_KINDS):
                self._publishers[kind] = session.declare_publisher(
                    key_for(cell, robot, kind), congestion_control=zenoh.CongestionControl.DROP,
                    express=True)
            self._entities.append(session.liveliness().declare_token(
                key_for(cell, robot, "presence")))

    def close(self) -> None:
        """Undeclare everything and close the session (presence goes at once)."""
        session, self._session = self._session, None
        if session is None:
            return
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except zenoh.ZError:
                pass
        self._entities.clear()
        for pub in self._publishers.values():
            try:
                pub.undeclare()
            except zenoh.ZError:
                pass
        self._publishers.clear()
        session.close()

    @property
    def zid(self) -> str:
        return str(self._session.zid()) if self._session is not None else ""

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session is connected to now."""
        if self._session is None:
            return []
        return [str(z) for z in self._session.info.peers_zid()]

    # --- publishing --------------------------------------------------------------------

    def publish(self, msg: Message) -> None:
        """Publish an election message of this robot (through the fault hook, if any)."""
        kind = _KIND_OF[type(msg)]
        payload = encode(msg)
        delays = self.faults.plan(kind) if self.faults is not None else [0.0]
        for d in delays:
            if d <= 0.0:
                self._put(kind, payload)
            else:
                assert self._loop is not None
                self._loop.call_later(d, self._put, kind, payload)

    def publish_cue(self, cue: Cue) -> None:
        self._put("event", json.dumps({
            "robot": cue.robot, "cue": cue.cue, "key": list(cue.key) if cue.key else None,
            "detail": cue.detail, "t": cue.t}).encode())

    def publish_gesture(self, gesture: str, phase: str, t: float, *, side: str | None = None,
                        score: float | None = None) -> None:
        self._put("gesture", json.dumps({
            "robot": self.config.robot, "gesture": gesture, "phase": phase, "t": t,
            "side": side, "score": score}).encode())

    def _put(self, kind: str, payload: bytes) -> None:
        pub = self._publishers.get(kind)
        if pub is None or self._session is None:
            return
        try:
            pub.put(payload)
        except zenoh.ZError as e:  # closed underneath us: nothing to send to
            log.debug("fabric put %s failed: %s", kind, e)

    # --- receiving (Zenoh threads → the loop) -------------------------------------------

    def _call(self, fn, *args) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:  # the loop closed meanwhile
                pass

    def _on_sample(self, sample: zenoh.Sample) -> None:
        where = _robot_of(str(sample.key_expr))
        if where is None or where[0] == self.config.robot:
            return
        try:
            msg = decode(sample.payload.to_bytes())
        except CellMessageError as e:
            self.bad_messages += 1
            log.warning("fabric: bad message on %s: %s", sample.key_expr, e)
            return
        if msg.sender != where[0] or _KIND_OF[type(msg)] != where[1]:
            self.bad_messages += 1
            log.warning("fabric: %s message from %s on %s: ignored", _KIND_OF[type(msg)],
                        msg.sender, sample.key_expr)
            return
        self._call(self.on_message, msg)

    def _on_event_sample(self, sample: zenoh.Sample) -> None:
        where = _robot_of(str(sample.key_expr))
        if where is None:
            return
        try:
            body = json.loads(sample.payload.to_bytes())
        except (UnicodeDecodeError, json.JSONDecodeError):
            self.bad_messages += 1
            return
        if not isinstance(body, dict):
            self.bad_messages += 1
            return
        body["kind"], body["robot"] = where[1], where[0]
        assert self.on_event is not None
        self._call(self.on_event, body)

    def _on_presence_sample(self, sample: zenoh.Sample) -> None:
        where = _robot_of(str(sample.key_expr))
        if where is None:
            return
        self._call(self._presence, where[0], sample.kind == zenoh.SampleKind.PUT)

    def _presence(self, robot: str, up: bool) -> None:
        if up == (robot in self.present):
            return
        (self.present.add if up else self.present.discard)(robot)
        self.on_presence(robot, up)


def endpoints(values: Sequence[str] | None) -> tuple[str, ...]:
    """Repeated or comma-separated endpoint options, flattened."""
    out: list[str] = []
    for v in values or ():
        out += [p.strip() for p in v.split(",") if p.strip()]
    return tuple(out)
