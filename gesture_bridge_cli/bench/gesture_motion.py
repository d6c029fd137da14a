"""gesture→motion analysis (pure): each motion command against the bus transitions of its
arm's drives, the link's own stamps of the commands, and the benchmark's performers.

A command's sample counts only when every drive of its arm was at rest when it was
written (its last RPDO1 repeated the target before), so the motion found is the one this
command started; the others are counted, not used. ``tools/bench_gesture_motion.py`` is
the benchmark and describes its figures.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from decoder import protocol as p
from gesture_bridge.evaluation.stats import Summary, period_stats

from .bus import Transition

__all__ = ["GESTURES", "MOTION_TIMEOUT_NS", "Analysis", "MotionCommand", "Sample", "analyse",
           "arm_nodes", "at_rest", "command_arm", "first_onset", "moving_ticks_of",
           "ok_read_stamps", "performer_script", "plan_performers", "servo_lines",
           "written_stamps"]

GESTURES = ("UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD")
"""Body-jog postures in opposite pairs (+x −x +y −y +z −z): the tool returns each cycle."""
MOTION_TIMEOUT_NS = 200_000_000
"""A motion command whose first moving setpoint is not seen within 200 ms is 'no motion'."""


# --- pure analysis ------------------------------------------------------------------


@dataclass(frozen=True)
class MotionCommand:
    """A motion command as the controller sent it, with its timestamps (monotonic ns)."""

    gesture: str
    arm: str
    origin_ns: int
    written_ns: int
    ok: bool
    ok_read_ns: int | None = None
    """DecoderLink read the OK (its send stamp + rtt); None when no reply came."""


@dataclass(frozen=True)
class Sample:
    """One gesture→motion measurement, monotonic ns."""

    gesture: str
    arm: str
    origin_ns: int
    written_ns: int
    moved_ns: int
    """Bus stamp of the first moving RPDO1 of the arm."""
    moved_seen_ns: int
    """When the listener saw that RPDO1."""
    ok_read_ns: int | None = None
    """The link read the JOG's OK."""
    tick_ns: int | None = None
    """Start of the servo tick whose setpoint left rest for it (the decoder's
    TickRecorder: the first such tick in [written, moved])."""
    woken: bool | None = None
    """That tick was pulled forward by the command (a wake), not run at its slot."""

    @property
    def total_ms(self) -> float:
        return (self.moved_ns - self.origin_ns) / 1e6


@dataclass
class Analysis:
    samples: list[Sample] = field(default_factory=list)
    refused: int = 0
    """Motion commands answered with an error (or lost): no motion expected."""
    not_at_rest: int = 0
    """The arm was still moving when the command was written: not a motion start."""
    no_motion: int = 0
    """OK, arm at rest, yet no moving setpoint within MOTION_TIMEOUT_NS."""


def command_arm(line: str) -> str:
    """The ``arm=`` of a motion line, as the decoder parses it; ValueError naming the line
    when it has none (or does not parse)."""
    try:
        arm = getattr(p.parse_request(line), "arm", None)
    except p.ProtocolError:
        arm = None
    if not arm:
        raise ValueError(f"motion command {line!r} has no arm=NAME")
    return arm


def arm_nodes(arm: str, arm_indices: Callable[[str], Sequence[int]],
              arms: Sequence[str]) -> frozenset[int]:
    """Drive-vector indices that move for ``arm`` (``both``: every arm's)."""
    names = arms if arm == "both" else (arm,)
    return frozenset(int(i) for a in names for i in arm_indices(a))


def at_rest(transitions: Sequence[Transition], nodes: frozenset[int], t_ns: int) -> bool:
    """Whether every node in ``nodes`` had a still setpoint at ``t_ns``: its last
    transition stamped before ``t_ns`` (if any) is a stop (``moving`` False)."""
    last: dict[int, bool] = {}
    for tr in transitions:
        if tr.bus_ns >= t_ns:
            break
        if tr.node_index in nodes:
            last[tr.node_index] = tr.moving
    return not any(last.values())


def first_onset(transitions: Sequence[Transition], nodes: frozenset[int], t_ns: int,
                limit_ns: int) -> Transition | None:
    """The first rest → moving transition of ``nodes`` stamped in ``[t_ns, t_ns + limit_ns)``.

    ``transitions`` must be in bus-stamp order (the listener's order is).
    """
    keys = [tr.bus_ns for tr in transitions]
    for tr in transitions[bisect.bisect_left(keys, t_ns):]:
        if tr.bus_ns >= t_ns + limit_ns:
            return None
        if tr.moving and tr.node_index in nodes:
            return tr
    return None


def analyse(commands: Sequence[MotionCommand], transitions: Sequence[Transition],
            nodes_of: Callable[[str], frozenset[int]],
            moving_ticks: Sequence[tuple[int, bool]] = (),
            limit_ns: int = MOTION_TIMEOUT_NS) -> Analysis:
    """Pair each motion command with the first moving setpoint of its arm after it.

    ``moving_ticks``: (start monotonic ns, woken) of every servo tick whose setpoint left
    rest, in time order (the decoder's TickRecorder); a sample's ``tick_ns`` is the first
    in ``[written_ns, moved_ns]``.
    """
    out = Analysis()
    ordered = sorted(transitions, key=lambda tr: tr.bus_ns)
    tick_t = [t for t, _ in moving_ticks]
    for cmd in commands:
        if not cmd.ok:
            out.refused += 1
            continue
        nodes = nodes_of(cmd.arm)
        if not at_rest(ordered, nodes, cmd.written_ns):
            out.not_at_rest += 1
            continue
        onset = first_onset(ordered, nodes, cmd.written_ns, limit_ns)
        if onset is None:
            out.no_motion += 1
            continue
        tick = woken = None
        j = bisect.bisect_left(tick_t, cmd.written_ns)
        if j < len(moving_ticks) and moving_ticks[j][0] <= onset.bus_ns:
            tick, woken = moving_ticks[j]
        out.samples.append(Sample(cmd.gesture, cmd.arm, cmd.origin_ns, cmd.written_ns,
                                  onset.bus_ns, onset.seen_ns, cmd.ok_read_ns, tick, woken))
    return out


def _matched_round_trips(records: Sequence[Any], round_trips: Sequence[Any]) -> list[Any]:
    """For each CommandRecord, the DecoderLink round trip of its request (None: none).

    The controller stamps ``record.sent_ns`` just before ``link.send``, which stamps
    again just before the write; the link's round trip of a command is the first unused
    one of the same verb at or after the record's stamp."""
    by_verb: dict[str, list[Any]] = {}
    for rt in round_trips:
        by_verb.setdefault(rt.verb, []).append(rt)
    for rts in by_verb.values():
        rts.sort(key=lambda rt: rt.sent_ns)
    used: dict[str, int] = {}
    out = []
    for rec in records:
        verb = p.parse_request(rec.command.line).VERB
        rts = by_verb.get(verb, [])
        j = max(bisect.bisect_left([rt.sent_ns for rt in rts], rec.sent_ns), used.get(verb, 0))
        if j < len(rts):
            out.append(rts[j])
            used[verb] = j + 1
        else:
            out.append(None)
    return out


def written_stamps(records: Sequence[Any], round_trips: Sequence[Any]) -> list[int]:
    """For each CommandRecord, the DecoderLink's own send stamp of its request; a command
    whose reply never came (no round trip) keeps the controller's stamp."""
    return [rec.sent_ns if rt is None else rt.sent_ns
            for rec, rt in zip(records, _matched_round_trips(records, round_trips),
                               strict=True)]


def ok_read_stamps(records: Sequence[Any], round_trips: Sequence[Any]) -> list[int | None]:
    """For each CommandRecord, when the DecoderLink read its reply (None: no reply)."""
    out: list[int | None] = []
    for rt in _matched_round_trips(records, round_trips):
        rtt = getattr(rt, "rtt_ns", None)
        out.append(None if rt is None or rtt is None else rt.sent_ns + rtt)
    return out


# --- performers ---------------------------------------------------------------------


def performer_script(params: dict[str, Any], gestures: Sequence[str], hold: float,
                     idle: float) -> str:
    """A performer script (YAML text) doing ``gestures`` in turn, each held ``hold`` s."""
    import yaml

    if not hold > 0 or not idle > 0:
        raise ValueError(f"hold and idle must be > 0 s, got {hold}, {idle}")
    performer = yaml.safe_dump(params, default_flow_style=True, width=10_000).strip()
    lines = [f"description: gesture-motion benchmark, {len(gestures)} gesture starts",
             f"performer: {performer}", "steps:", "  - {gesture: idle, for: 1.0s}"]
    for g in gestures:
        lines.append(f"  - {{gesture: {g}, for: {hold:g}s}}")
        lines.append(f"  - {{gesture: idle, for: {idle:g}s}}")
    return "\n".join(lines) + "\n"


def plan_performers(performers: int, starts: int, seed: int) -> list[tuple[dict, list[str]]]:
    """K random performers and their gesture lists, ``starts`` in all (rounded up).

    Each performer does ``ceil(starts / K)`` gestures rounded up to an even number, taken
    in turn from :data:`GESTURES`: whole opposite pairs, so the tool ends where it began.
    """
    from gesture_bridge.sources.performer import random_performer_params

    if performers < 1 or starts < 1:
        raise ValueError(f"need ≥ 1 performer and ≥ 1 start, got {performers}, {starts}")
    per = math.ceil(starts / performers)
    per += per % 2
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(performers):
        params = random_performer_params(rng)
        params["layout"] = "coco18"
        out.append((params, [GESTURES[i % len(GESTURES)] for i in range(per)]))
    return out


def moving_ticks_of(ticks: dict[str, Any]) -> list[tuple[int, bool]]:
    """(start monotonic ns, woken) of the ticks whose setpoint left rest, from a
    :meth:`.rig.DecoderRig.ticks` window."""
    sel = np.flatnonzero(ticks["started_moving"])
    return [(round(float(ticks["starts"][i]) * 1e9), bool(ticks["woken"][i])) for i in sel]


def servo_lines(ticks: dict[str, Any], sync_stamps: Sequence[float], period: float) -> str:
    """The servo's period jitter (its tick starts, and the SYNC stamps on the bus) and
    tick cost over a :meth:`.rig.DecoderRig.ticks` window."""
    starts = ticks["starts"]
    if len(starts) < 3:
        return "servo: too few ticks recorded"
    cost = Summary.of(ticks["costs"] * 1e3)
    rate, js, over = period_stats(starts, period)
    srate, ss, sover = period_stats(np.asarray(sync_stamps, dtype=np.float64), period)
    return (f"servo over {len(starts)} ticks ({len(starts) * period:.0f} s): tick starts "
            f"(TickRecorder) {rate:.1f} Hz, |period jitter| p50 {js.p50:.3f}  p99 "
            f"{js.p99:.3f}  max {js.max:.3f} ms, periods > 2T: {over}, woken ticks "
            f"{int(np.count_nonzero(ticks['woken']))}; SYNC on the bus {srate:.1f} Hz, "
            f"|period jitter| p50 {ss.p50:.3f}  p99 {ss.p99:.3f}  max {ss.max:.3f} ms, "
            f"periods > 2T: {sover}; tick cost p50 {cost.p50:.3f}  p99 {cost.p99:.3f}  max "
            f"{cost.max:.3f} ms")
