"""The cell's election: which robot the person reached for, at most one selected (sans-I/O).

The multi-robot paper (§III.E, Fig. 5) lets each robot score a reach by the distance
from its own sensor to the reach line, broadcast the score, and take the robot with
the smallest. This module is that election as a pure state machine: messages in
(:meth:`CellAgent.on_message`), time in (every method takes ``now``, the agent's own
monotonic clock, seconds), messages out (:attr:`CellAgent.outbox`) and cues out
(:attr:`CellAgent.cues`). No sockets, no asyncio, no zenoh: :mod:`.fabric` carries the
messages between hosts, :mod:`gesture_bridge_cli.agent` drives an agent from a sensor,
and :func:`gesture_bridge.cell.simulation.simulate` runs thousands of elections through
lossy, late, duplicating links with crashing agents.

The cell
    A *roster* ``M`` of robot names (every agent is configured with the same one) of
    which each runs one agent. An agent process has an *incarnation*, a random number
    drawn at start: a restarted agent is a new incarnation and remembers nothing.

Messages (all idempotent: a duplicate changes nothing)
    - :class:`Beat`, every ``beat_period``: sender, incarnation, a counter ``n``, the
      highest election key it has voted in, and for every member it hears the last
      ``n`` it received from it (the *echo*). A member is *live* to an agent while the
      agent has received anything from it within ``exclude_after``; at start every
      roster member counts as heard at the start time.
    - :class:`Ballot` for an election ``E``: the election key ``(counter, opener)``,
      its roster ``R_E`` (``(name, incarnation)`` pairs, fixed by the opener and copied
      by every voter), the voter, its outcome (``score`` with the distance in metres,
      ``miss``: the skeleton is seen but the half-line misses this robot's sphere, or
      ``no_skeleton``: it abstains), and ``objects``: live members the roster left
      out. The opener's own ballot opens the election; every ballot is re-sent every
      ``resend`` seconds until ``decide_within`` has passed or every other voter has
      published its decision, so a lost one is not fatal.
    - :class:`Decision`: what an agent decided. Informational (the demo and observers
      print it; it stops re-sends); no agent acts on another's decision.

Election keys are Lamport-ordered: an opener takes ``1 +`` the largest counter it has
seen in any message, ties broken by name; no wall clock is shared.

The rules
    V (vote). An agent votes in ``E`` at most once, only when ``E`` is larger than every
    key it has voted in (votes are monotone), only when ``R_E`` lists its own name and
    incarnation, and only with a fresh skeleton score (seen within
    ``skeleton_max_age``; it waits up to ``window`` for one, else abstains
    ``no_skeleton``). Casting a vote first **releases** any selection it holds.
    D (decide). An agent decides ``E`` only if ``E`` is still the last election it voted
    in, it holds a ballot of every ``(name, incarnation)`` of ``R_E``, ``R_E`` is a
    majority of ``M``, and no ballot objects. Then every such agent holds the same
    ballots and computes the same winner: the smallest score, ties to the lowest
    name; ``miss`` and ``no_skeleton`` never win. Past ``decide_within`` after its
    vote an agent gives the election up (cue ``unsure``).
    T (take). Only the winner takes the selection, and only if its *lease* holds.
    L (lease). An agent is selected at time ``t`` only while a majority of ``M``
    (itself included) has echoed one of its beats sent at or after ``t − hold_lease``,
    each echo sent by a member whose voted key was then no larger than the held
    election; it releases at once on any message carrying a larger key, on
    ``idle_timeout`` without a command, and on :meth:`CellAgent.deselect`.
    ``exclude_after`` must exceed ``hold_lease`` with margin for the clocks' rate error
    (:attr:`ElectionConfig.clock_drift`).

Why at most one robot is selected at any instant (under loss, delay, duplication,
crash-stop and restart, and partition; assuming only that local clocks run within
``clock_drift`` of true rate and that no two live agents share a name)
    Same election: two agents that decide ``E`` hold the same set of ballots (one per
    ``(name, incarnation)`` of ``R_E``; an incarnation votes in ``E`` at most once, and a
    duplicate is the same ballot), so they compute the same winner and only it takes.
    Two elections ``E_lo < E_hi`` with holders ``X`` (of ``E_lo``) and ``Y`` (of ``E_hi``)
    both selected at ``t``. ``Y`` decided before ``t``, so every voter of ``R_hi`` cast
    its ballot before ``t``.
    (1) ``X ∈ R_hi``: ``X`` voted in ``E_hi`` before ``t``; that vote released ``E_lo``,
    and by V and D it can never take ``E_lo`` afterwards (it decides only its last
    vote). So ``X`` is not selected at ``t``.
    (2) ``X ∉ R_hi``: no voter of ``R_hi`` counted ``X`` live when it voted (it would have
    objected). ``R_hi`` and ``X``'s lease set are both majorities of ``M``, so they share
    a member ``v ≠ X``. ``v`` echoed a beat ``X`` sent at ``s ≥ t − hold_lease``, from a
    beat sent while ``v`` had not yet voted in ``E_hi`` (its voted key was ``≤ E_lo``),
    so ``v`` received from ``X`` at some ``r ≥ s`` before its vote at ``u``. Not counting
    ``X`` live at ``u`` means nothing from ``X`` arrived in ``(u − exclude_after, u]``:
    ``r ≤ u − exclude_after``. Hence ``t ≤ s + hold_lease ≤ u − exclude_after + hold_lease
    < u < t``: a contradiction. (A restarted ``v`` counts every member heard at its start,
    so the same holds across its restart.)
    A crashed agent holds nothing (its process, and its link to its decoder, are gone).
    The majority in D and L is what makes a partition safe: of two sides at most one can
    select, and a two-robot cell with one robot gone selects nobody (and says so) rather
    than risk two.

What it costs: nothing is selected while a majority of the roster is out of reach, an
election with a lost vote is retried by re-sends until ``decide_within``, and one that
still lacks a ballot (a member died mid-election) is given up with ``unsure``; the next
reach, after ``exclude_after``, leaves the dead member out.

Cues (:class:`Cue`): ``selected`` (this robot took the selection), ``not me`` (another
won, or nobody reached this far), ``no skeleton`` (this robot abstained), ``timeout``
(the selection idled out), ``unsure`` (an election could not be decided, or a held
selection lost its lease: the robot does not take it and says why), ``deselected``
(released because a newer election began elsewhere, or by :meth:`CellAgent.deselect`).

Threads: none. The owner calls every method from one thread (the agent's event loop).
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

from gesture_bridge.errors import GestureBridgeError

__all__ = [
    "CUES",
    "NO_KEY",
    "Ballot",
    "Beat",
    "CellAgent",
    "CellMessageError",
    "Cue",
    "Decision",
    "ElectionConfig",
    "Key",
    "Message",
    "decode",
    "encode",
    "winner_of",
]

Key = tuple[int, str]
"""An election key: (Lamport counter, opener's name); ordered as tuples."""
NO_KEY: Key = (0, "")
"""Smaller than every election key: nothing voted yet."""

Outcome = Literal["score", "miss", "no_skeleton"]
OUTCOMES: tuple[str, ...] = ("score", "miss", "no_skeleton")
CUES = ("selected", "not me", "no skeleton", "timeout", "unsure", "deselected")


class CellMessageError(GestureBridgeError, ValueError):
    """A cell message that cannot be decoded (names the field and what is wrong)."""


@dataclass(frozen=True, slots=True)
class ElectionConfig:
    """Timing of the election, seconds on each agent's own monotonic clock.

    Defaults: ``window`` 0.1 s (issue 13: every agent that sees the person scores and
    publishes within it); ``decide_within`` 0.5 s (a person perceives a longer wait; loss
    is retried inside it); ``beat_period`` 0.1 s; ``hold_lease`` 2 s and ``exclude_after``
    5 s (a partitioned holder lets go within 2 s, and a host stalled that long by load
    lets go too rather than guess; a silent member is left out of elections 5 s after
    its last word); ``clock_drift`` 0.05 (a generous bound on how
    far any two local clocks' rates differ from true); ``skeleton_max_age`` 0.3 s (a
    Kinect frame is 33 ms); ``idle_timeout`` 30 s without a command; ``resend`` 0.03 s;
    ``join_within`` 1 s: a reach this robot recognizes within a second of hearing of an
    election is the same reach, seen a little later by this sensor (the recognizers hold
    0.5 s, and sensors differ by a few frames), and joins it instead of opening another.
    """

    window: float = 0.1
    decide_within: float = 0.5
    beat_period: float = 0.1
    hold_lease: float = 2.0
    exclude_after: float = 5.0
    clock_drift: float = 0.05
    skeleton_max_age: float = 0.3
    idle_timeout: float = 30.0
    resend: float = 0.03
    join_within: float = 1.0

    def __post_init__(self) -> None:
        for name in ("window", "decide_within", "beat_period", "hold_lease", "exclude_after",
                     "skeleton_max_age", "idle_timeout", "resend", "join_within"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"election {name} must be a positive number of seconds, "
                                 f"got {value!r}")
        if not 0 <= self.clock_drift < 0.5:
            raise ValueError(f"election clock_drift must be in [0, 0.5), got {self.clock_drift}")
        slow, fast = 1.0 - self.clock_drift, 1.0 + self.clock_drift
        if self.exclude_after * slow <= self.hold_lease * fast + self.beat_period:
            raise ValueError(
                f"election exclude_after ({self.exclude_after:g} s) must exceed hold_lease "
                f"({self.hold_lease:g} s) plus a beat, with {self.clock_drift:.0%} clock drift "
                "either way: otherwise a cut-off holder may still hold when the others "
                "leave it out")
        if self.window >= self.decide_within:
            raise ValueError(f"election window ({self.window:g} s) must be shorter than "
                             f"decide_within ({self.decide_within:g} s)")
        if self.beat_period * 3 > self.hold_lease:
            raise ValueError(f"election beat_period ({self.beat_period:g} s) must be at most "
                             f"a third of hold_lease ({self.hold_lease:g} s)")


# --- messages ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Beat:
    """Presence with lease echoes (see the module docstring)."""

    sender: str
    inc: int
    n: int
    voted: Key
    echo: tuple[tuple[str, int, int], ...] = ()
    """(member, its incarnation, the last ``n`` received from it) for each member heard."""


@dataclass(frozen=True, slots=True)
class Ballot:
    """One member's vote in one election (the opener's opens it)."""

    key: Key
    roster: tuple[tuple[str, int], ...]
    voter: str
    inc: int
    outcome: Outcome
    score: float | None = None
    """Distance (m) from the voter's sensor to the reach half-line; only with ``score``."""
    objects: tuple[str, ...] = ()
    """Live members (to the voter) that the roster leaves out: the election cannot decide."""

    @property
    def sender(self) -> str:
        return self.voter


@dataclass(frozen=True, slots=True)
class Decision:
    """What one agent decided (informational: no agent acts on another's decision)."""

    key: Key
    sender: str
    winner: str | None
    reason: str
    scores: tuple[tuple[str, str, float | None], ...] = ()
    """(voter, outcome, score) of every ballot the decision used."""


Message = Beat | Ballot | Decision


@dataclass(frozen=True, slots=True)
class Cue:
    """Something the robot tells the person (a feedback line, a fabric event, a sound)."""

    t: float
    robot: str
    cue: str
    key: Key | None = None
    detail: str = ""


# --- the codec (JSON, one message per payload) -----------------------------------------------

def encode(msg: Message) -> bytes:
    """A message as compact UTF-8 JSON with its type under ``"type"``."""
    if isinstance(msg, Beat):
        body = {"type": "beat", "sender": msg.sender, "inc": msg.inc, "n": msg.n,
                "voted": list(msg.voted), "echo": [list(e) for e in msg.echo]}
    elif isinstance(msg, Ballot):
        body = {"type": "ballot", "key": list(msg.key), "roster": [list(r) for r in msg.roster],
                "voter": msg.voter, "inc": msg.inc, "outcome": msg.outcome, "score": msg.score,
                "objects": list(msg.objects)}
    elif isinstance(msg, Decision):
        body = {"type": "decision", "key": list(msg.key), "sender": msg.sender,
                "winner": msg.winner, "reason": msg.reason,
                "scores": [list(s) for s in msg.scores]}
    else:
        raise TypeError(f"not a cell message: {msg!r}")
    return json.dumps(body, separators=(",", ":")).encode()


def _field(body: dict, name: str, kind, what: str):
    if name not in body:
        raise CellMessageError(f"{what}: missing field {name!r}")
    value = body[name]
    if kind is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
            and math.isfinite(value)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise CellMessageError(f"{what}: field {name!r} must be {kind.__name__}, "
                               f"got {value!r}")
    return value


def _key(value, what: str) -> Key:
    if (not isinstance(value, list) or len(value) != 2 or not isinstance(value[0], int)
            or isinstance(value[0], bool) or value[0] < 0 or not isinstance(value[1], str)):
        raise CellMessageError(f"{what}: an election key is [counter >= 0, name], got {value!r}")
    return int(value[0]), value[1]


def _pairs(value, what: str, name: str, width: int) -> tuple:
    if not isinstance(value, list):
        raise CellMessageError(f"{what}: field {name!r} must be a list, got {value!r}")
    out = []
    for item in value:
        if (not isinstance(item, list) or len(item) != width or not isinstance(item[0], str)
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in item[1:])):
            raise CellMessageError(f"{what}: bad {name} entry {item!r}")
        out.append(tuple(item))
    return tuple(out)


def decode(data: bytes | str) -> Message:
    """The message in ``data``; :class:`CellMessageError` naming what is wrong."""
    try:
        body = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CellMessageError(f"cell message is not JSON: {e}") from None
    if not isinstance(body, dict):
        raise CellMessageError(f"cell message must be a JSON object, got {type(body).__name__}")
    kind = body.get("type")
    what = f"cell message {kind!r}"
    if kind == "beat":
        return Beat(_field(body, "sender", str, what), _field(body, "inc", int, what),
                    _field(body, "n", int, what), _key(body.get("voted"), what),
                    _pairs(body.get("echo", []), what, "echo", 3))
    if kind == "ballot":
        outcome = _field(body, "outcome", str, what)
        if outcome not in OUTCOMES:
            raise CellMessageError(f"{what}: outcome {outcome!r} is not one of "
                                   f"{', '.join(OUTCOMES)}")
        score = body.get("score")
        if outcome == "score":
            score = float(_field(body, "score", float, what))
        elif score is not None:
            raise CellMessageError(f"{what}: outcome {outcome} carries no score, got {score!r}")
        objects = body.get("objects", [])
        if not (isinstance(objects, list) and all(isinstance(o, str) for o in objects)):
            raise CellMessageError(f"{what}: objects must be a list of names, got {objects!r}")
        return Ballot(_key(body.get("key"), what), _pairs(body.get("roster"), what, "roster", 2),
                      _field(body, "voter", str, what), _field(body, "inc", int, what),
                      outcome, score, tuple(objects))
    if kind == "decision":
        winner = body.get("winner")
        if winner is not None and not isinstance(winner, str):
            raise CellMessageError(f"{what}: winner must be a name or null, got {winner!r}")
        scores = body.get("scores", [])
        if not isinstance(scores, list) or not all(
                isinstance(s, list) and len(s) == 3 and isinstance(s[0], str)
                and isinstance(s[1], str) for s in scores):
            raise CellMessageError(f"{what}: bad scores {scores!r}")
        return Decision(_key(body.get("key"), what), _field(body, "sender", str, what), winner,
                        _field(body, "reason", str, what),
                        tuple((s[0], s[1], s[2]) for s in scores))
    raise CellMessageError(f"cell message type {kind!r} is not beat, ballot or decision")


# --- the decision rule ------------------------------------------------------------------------

def winner_of(ballots: Iterable[Ballot]) -> str | None:
    """The smallest score among ``score`` ballots, ties to the lowest name; None if none."""
    best: tuple[float, str] | None = None
    for b in ballots:
        if b.outcome == "score" and b.score is not None:
            cand = (b.score, b.voter)
            if best is None or cand < best:
                best = cand
    return None if best is None else best[1]


@dataclass
class _Election:
    key: Key
    roster: tuple[tuple[str, int], ...]
    heard_at: float
    """When this agent first heard of it (its window runs from here)."""
    mine: Ballot | None = None
    voted_at: float | None = None
    ballots: dict[str, Ballot] = field(default_factory=dict)
    decided: bool = False
    next_resend: float = 0.0
    was_holding: bool = False
    """This robot held the selection when the election began (its end says deselected)."""
    acked: set[str] = field(default_factory=set)
    """Voters whose decision of this election has come (they need no more re-sends)."""


class CellAgent:
    """One robot's side of the election (see the module docstring).

    Args:
        name: this robot's id (a member of ``roster``).
        roster: every robot of the cell, this one included.
        incarnation: a number drawn at process start (a restart draws a new one).
        now: the agent's clock at start.
        config: the timing (:class:`ElectionConfig`).
    """

    def __init__(self, name: str, roster: Sequence[str], incarnation: int, now: float,
                 config: ElectionConfig | None = None) -> None:
        members = tuple(sorted(set(roster)))
        if name not in members:
            raise ValueError(f"robot {name!r} is not in the cell's roster "
                             f"({', '.join(members) or 'empty'})")
        for m in members:
            if not m or any(c in m for c in "/*$#? "):
                raise ValueError(f"robot id {m!r}: use letters, digits, '-', '_' or '.'")
        self.name, self.roster, self.inc = name, members, int(incarnation)
        self.config = config or ElectionConfig()
        self.outbox: list[Message] = []
        """Messages to publish (the shell drains it)."""
        self.cues: list[Cue] = []
        """Cues to voice (the shell drains it)."""
        self.decisions: list[Decision] = []
        """Every decision this agent made (bounded: the last 1000)."""
        self._n = 0
        self._sent: deque[tuple[int, float]] = deque()
        self._sent_at: dict[int, float] = {}
        self._heard = dict.fromkeys(members, now)
        self._heard.pop(name)
        self._inc_of: dict[str, int] = {}
        self._last_n: dict[str, tuple[int, int]] = {}
        self._support: dict[str, tuple[float, Key]] = {}
        self._max_counter = 0
        self.voted: Key = NO_KEY
        self._current: _Election | None = None
        self.holding: Key | None = None
        self._last_activity = now
        self._skeleton: tuple[float, float | None] | None = None
        self._next_beat = now
        self._conflict = False

    # --- what the shell asks ---------------------------------------------------------

    def selected(self, now: float) -> bool:
        """True while this robot holds the selection with a valid lease (rule L)."""
        return (self.holding is not None and not self._conflict
                and self._lease_ok(now, self.holding)
                and now - self._last_activity < self.config.idle_timeout)

    def live(self, now: float) -> tuple[str, ...]:
        """Members this agent counts live now (itself included)."""
        limit = self.config.exclude_after
        return tuple(sorted([self.name] + [m for m, t in self._heard.items()
                                           if now - t <= limit]))

    def next_deadline(self) -> float:
        """The next time :meth:`tick` has something to do."""
        times = [self._next_beat]
        e = self._current
        if e is not None:
            if e.mine is None or e.voted_at is None:
                if not e.decided:
                    times.append(e.heard_at + self.config.window)
            else:
                end = e.voted_at + self.config.decide_within
                if e.next_resend < end:
                    times.append(e.next_resend)
                if not e.decided:
                    times.append(end)
        if self.holding is not None:
            times.append(self._last_activity + self.config.idle_timeout)
            times.append(self._lease_expiry())
        return min(times)

    # --- inputs ----------------------------------------------------------------------

    def on_skeleton(self, now: float, score: float | None) -> None:
        """A body frame of the person: its reach score (None: the half-line misses this
        sensor's sphere). No call for a while means no skeleton."""
        self._skeleton = (now, score)
        e = self._current
        if e is not None and e.mine is None and not e.decided:
            self._cast(now, e)

    def on_reach(self, now: float, score: float) -> None:
        """This robot's recognizer saw a reach towards it (score in m): open an election,
        unless one heard of within ``window`` is still running (then vote in that)."""
        self._skeleton = (now, score)
        e = self._current
        if e is not None and now - e.heard_at <= self.config.join_within:
            if e.mine is None and not e.decided:
                self._cast(now, e)
            return  # the same reach, seen by this sensor a little later
        live = set(self.live(now))
        roster = tuple(sorted([(self.name, self.inc)]
                              + [(m, self._inc_of[m]) for m in live
                                 if m != self.name and m in self._inc_of]))
        key = (self._max_counter + 1, self.name)
        self._max_counter = key[0]
        self._begin(now, key, roster)

    def on_activity(self, now: float) -> None:
        """A command was forwarded for the person: the selection is not idle."""
        self._last_activity = now

    def deselect(self, now: float, why: str = "deselected") -> None:
        if self.holding is not None:
            self._release(now, "deselected", why)

    def on_message(self, msg: Message, now: float) -> None:
        """A message from the fabric (own messages and strangers are ignored)."""
        sender = msg.sender
        if sender == self.name:
            inc = msg.inc if isinstance(msg, (Beat, Ballot)) else self.inc
            if inc != self.inc and not self._conflict:
                self._conflict = True
                self._release(now, "unsure", f"another agent (incarnation {inc}) uses robot "
                                             f"id {self.name}: never selected until restarted")
            return
        if sender not in self._heard:
            return
        self._heard[sender] = now
        if isinstance(msg, Beat):
            self._on_beat(msg, now)
        elif isinstance(msg, Ballot):
            self._on_ballot(msg, now)
        else:
            self._saw_key(msg.key, now, f"{sender} decided election {msg.key[0]}")
            e = self._current
            if e is not None and e.key == msg.key:
                e.acked.add(sender)

    def tick(self, now: float) -> None:
        """Timers: beats, the window, re-sends, the decision deadline, idle and lease."""
        cfg = self.config
        if now >= self._next_beat:
            self._beat(now)
            self._next_beat = max(self._next_beat + cfg.beat_period, now + cfg.beat_period / 2)
        e = self._current
        if e is not None:
            if not e.decided and e.mine is None and now >= e.heard_at + cfg.window:
                self._cast(now, e)
            if e.mine is not None and e.voted_at is not None:
                end = e.voted_at + cfg.decide_within
                if now < end and now >= e.next_resend:
                    if e.acked >= {n for n, _ in e.roster} - {self.name}:
                        e.next_resend = end  # every other voter has decided: none needs it
                    else:
                        self.outbox.append(e.mine)
                        e.next_resend = now + cfg.resend
                if not e.decided and now >= end:
                    e.decided = True
                    missing = [n for n, _ in e.roster if n not in e.ballots]
                    self._decided(now, e, None, "no ballot from " + ", ".join(missing))
                    self.cues.append(Cue(now, self.name, "unsure", e.key,
                                         "no ballot from " + ", ".join(missing)
                                         + f" within {cfg.decide_within:g} s"))
        if self.holding is not None:
            if now - self._last_activity >= cfg.idle_timeout:
                self._release(now, "timeout", f"no command for {cfg.idle_timeout:g} s")
            elif not self._lease_ok(now, self.holding):
                self._release(now, "unsure", "lost contact with a majority of "
                                             f"{', '.join(self.roster)}")

    # --- internals -------------------------------------------------------------------

    def _beat(self, now: float) -> None:
        self._n += 1
        self._sent.append((self._n, now))
        self._sent_at[self._n] = now
        horizon = now - self.config.hold_lease * 2
        while self._sent and self._sent[0][1] < horizon:
            del self._sent_at[self._sent.popleft()[0]]
        echo = tuple(sorted((m, inc, n) for m, (inc, n) in self._last_n.items()))
        self.outbox.append(Beat(self.name, self.inc, self._n, self.voted, echo))

    def _on_beat(self, beat: Beat, now: float) -> None:
        self._inc_of[beat.sender] = beat.inc
        self._last_n[beat.sender] = (beat.inc, beat.n)
        for member, inc, n in beat.echo:
            if member != self.name or inc != self.inc:
                continue
            sent = self._sent_at.get(n)
            if sent is None:
                continue
            old = self._support.get(beat.sender)
            if old is None or sent > old[0]:
                self._support[beat.sender] = (sent, beat.voted)
        self._saw_key(beat.voted, now, f"{beat.sender} voted in a newer election")

    def _saw_key(self, key: Key, now: float, why: str) -> None:
        self._max_counter = max(self._max_counter, key[0])
        if self.holding is not None and key > self.holding:
            self._release(now, "deselected", why)

    def _on_ballot(self, b: Ballot, now: float) -> None:
        was_holding = self.holding is not None and b.key > self.holding \
            and (self.name, self.inc) in b.roster
        if was_holding:  # a newer election this robot takes part in: it says so when decided
            self.holding = None
        self._saw_key(b.key, now, f"{b.voter} voted in a newer election")
        e = self._current
        if e is not None and b.key == e.key:
            self._take_ballot(e, b, now)
            return
        if b.key <= self.voted or (e is not None and b.key < e.key):
            return  # stale: this agent is past it (rule V)
        names = {n for n, _ in b.roster}
        if (self.name, self.inc) not in b.roster or not names <= set(self.roster):
            return  # not for this incarnation (left out, or restarted since), or another roster
        self._begin(now, b.key, b.roster, first=b, was_holding=was_holding)

    def _begin(self, now: float, key: Key, roster: tuple[tuple[str, int], ...],
               first: Ballot | None = None, was_holding: bool = False) -> None:
        was_holding = was_holding or self.holding is not None
        e = _Election(key, roster, now, was_holding=was_holding)
        self._current = e
        if first is not None:
            self._take_ballot(e, first, now, decide=False)
        sk = self._skeleton
        if sk is not None and now - sk[0] <= self.config.skeleton_max_age:
            self._cast(now, e)

    def _take_ballot(self, e: _Election, b: Ballot, now: float, *, decide: bool = True) -> None:
        if (b.voter, b.inc) not in e.roster or b.roster != e.roster:
            return
        e.ballots.setdefault(b.voter, b)
        if decide:
            self._try_decide(e, now)

    def _cast(self, now: float, e: _Election) -> None:
        if e.key <= self.voted:
            return
        sk = self._skeleton
        if sk is not None and now - sk[0] <= self.config.skeleton_max_age:
            outcome: Outcome = "score" if sk[1] is not None else "miss"
            score = sk[1]
        else:
            outcome, score = "no_skeleton", None
        live = set(self.live(now))
        objects = tuple(sorted(live - {n for n, _ in e.roster}))
        if self.holding is not None:  # rule V: a vote releases first
            self.holding = None
            e.was_holding = True
        self.voted = e.key
        ballot = Ballot(e.key, e.roster, self.name, self.inc, outcome, score, objects)
        e.mine, e.voted_at = ballot, now
        e.ballots[self.name] = ballot
        e.next_resend = now + self.config.resend
        self.outbox.append(ballot)
        if outcome == "no_skeleton":
            self.cues.append(Cue(now, self.name, "no skeleton", e.key,
                                 f"no skeleton within {self.config.window:g} s: abstaining"))
        self._try_decide(e, now)

    def _try_decide(self, e: _Election, now: float) -> None:
        if e.decided or e.mine is None or e.key != self.voted:
            return
        if any(n not in e.ballots for n, _ in e.roster):
            return
        e.decided = True
        ballots = [e.ballots[n] for n, _ in e.roster]
        objections = sorted({o for b in ballots for o in b.objects})
        if objections:
            why = f"the election left out live member(s) {', '.join(objections)}"
            self._decided(now, e, None, why)
            self.cues.append(Cue(now, self.name, "unsure", e.key, why))
            return
        if len(e.roster) * 2 <= len(self.roster):
            why = (f"only {len(e.roster)} of the {len(self.roster)} robots took part: "
                   "no majority")
            self._decided(now, e, None, why)
            self.cues.append(Cue(now, self.name, "unsure", e.key, why))
            return
        winner = winner_of(ballots)
        if winner != self.name:
            why = f"{winner} is closer" if winner else "no robot's sphere was reached"
            self._decided(now, e, winner, why)
            if e.was_holding:
                self.cues.append(Cue(now, self.name, "deselected", e.key,
                                     f"{winner} selected" if winner else why))
            elif e.mine.outcome != "no_skeleton":
                self.cues.append(Cue(now, self.name, "not me", e.key, why))
            return
        if self._conflict:
            self._decided(now, e, None, "robot id in use twice")
            self.cues.append(Cue(now, self.name, "unsure", e.key, "robot id in use twice"))
            return
        if not self._lease_ok(now, e.key):
            why = f"won, but not in contact with a majority of {', '.join(self.roster)}"
            self._decided(now, e, None, why)
            self.cues.append(Cue(now, self.name, "unsure", e.key, why))
            return
        self.holding = e.key
        self._last_activity = now
        self._decided(now, e, self.name, "closest")
        self.cues.append(Cue(now, self.name, "selected", e.key,
                             f"score {e.mine.score:.3f} m, the smallest of "
                             f"{sum(b.outcome == 'score' for b in ballots)}"))

    def _decided(self, now: float, e: _Election, winner: str | None, reason: str) -> None:
        d = Decision(e.key, self.name, winner, reason,
                     tuple((b.voter, b.outcome, b.score) for b in e.ballots.values()))
        self.decisions.append(d)
        del self.decisions[:-1000]
        self.outbox.append(d)

    def _lease_ok(self, now: float, key: Key) -> bool:
        horizon = now - self.config.hold_lease
        count = 1 + sum(1 for sent, voted in self._support.values()
                        if sent > horizon and voted <= key)
        return count * 2 > len(self.roster)

    def _lease_expiry(self) -> float:
        """When the lease of the held election lapses if no echo comes (a tick then)."""
        assert self.holding is not None
        times = sorted((sent for sent, voted in self._support.values()
                        if voted <= self.holding), reverse=True)
        need = len(self.roster) // 2  # others needed besides itself
        if need == 0:
            return math.inf
        if len(times) < need:
            return -math.inf
        return times[need - 1] + self.config.hold_lease

    def _release(self, now: float, cue: str, why: str) -> None:
        key, self.holding = self.holding, None
        if key is not None:
            self.cues.append(Cue(now, self.name, cue, key, why))
        elif cue == "unsure":
            self.cues.append(Cue(now, self.name, cue, None, why))


def __getattr__(name: str):
    """``simulate`` and ``SimulationResult`` live in :mod:`.simulation` (which imports this
    module); they are reachable from here too."""
    if name in ("simulate", "SimulationResult"):
        from . import simulation

        return getattr(simulation, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
