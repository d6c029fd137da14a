"""gesture→motion latency benchmark: frame that completed a gesture → first moving setpoint.

Measures DESIGN.md §7 ``gesture→motion`` on loopback (goal from issue 3: p99 ≤ 5 ms,
beyond the hold time), in one process:

- a decoder (:class:`decoder.daemon.Decoder`, simulated drives on a fresh python-can
  ``virtual`` channel) runs on its own thread with its own event loop
  (:class:`bench_latency.LoopThread`);
- the real controller (:class:`gesture_bridge.controller.Controller`) runs in the main
  thread's loop with ``vocabularies/body_jog.yaml`` and a ``synthetic:`` source: K
  performers (random bodies, noise, tremor, dropouts: ``random_performer_params``), each
  doing UP, DOWN, LEFT, RIGHT, FORWARD, BACKWARD in turn (opposite pairs, so the tool
  comes back), held ``--hold`` s with ``--idle`` s of neutral standing between, paced at
  the sensor's 30 Hz;
- a python-can listener (:class:`SetpointProbe`, on a ``can.Notifier`` thread) on the
  decoder's channel sees every RPDO1 (target position) the decoder sends.

For each command of kind ``motion`` (the JOG that a gesture's start sends; refreshes
and HALTs are not samples) with an OK reply::

    origin  = command.origin_ns         arrival of the frame that completed the gesture
    written = link send stamp           DecoderLink's monotonic_ns just before the write
    moved   = bus stamp of the first RPDO1 after ``written`` whose target differs from
              the previous target of the same node, for a drive of the commanded arm
    gesture→motion = moved − origin = (written − origin) + (moved − written)

The hold time is excluded by construction: the origin is the frame that *completed*
the gesture (the one after which the posture had been held ``hold`` s), not the one
that began it. A sample counts only when every drive of the arm was at rest at
``written`` (its last RPDO1 repeated the target before), so the motion found is the
one this command started; others are counted, not used.

Clocks: everything is ``time.monotonic_ns``. python-can's virtual bus stamps a frame
with ``time.time()`` in the sender's thread at send; :class:`ClockMap` maps it to
monotonic with an offset measured at start and checked at the end (the drift is
printed). The listener's own ``monotonic_ns`` at its callback is kept as well: the
difference (the listener delay) is printed and is not part of the latency.

Diagnostic split of the decoder side (in-process taps, no decoder code changed):
``accepted`` is ``monotonic_ns`` just after ``Robot.jog`` returned for that arm (the
request parsed, admitted and handed to the servo), so moved − written =
(accepted − written) + (moved − accepted), the second part being the wait for the next
servo tick plus that tick's computation and RPDO writes; it is split again at ``due``,
when that tick was due (the servo's last tick start + period, read from its ring at
``accepted``): (due − accepted) is the wait for the period, (moved − due) how late the
tick's moving RPDO1 came (the tick's own work, a late tick, or a first step that rounds
to the same count). ``--controller-process`` runs the controller in a process of its own
(the deployed layout: two daemons), so the decoder's interpreter is not shared with
the controller and the performer; the default keeps it in this process.

Statistics: ``numpy.percentile`` (linear interpolation) via :class:`bench_latency.Summary`.
Exit status: 0 when measured (a missed goal is a "no"), 1 when it could not be
measured (nothing recognized, no motion seen, decoder did not start), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import bisect
import contextlib
import math
import os
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_latency import LoopThread, Row, Summary, format_table

GOAL_P99_MS = 5.0
"""Issue 3: gesture→motion p99 ≤ 5 ms on loopback, beyond the hold time."""
GESTURES = ("UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD")
"""Body-jog postures in opposite pairs (+x −x +y −y +z −z): the tool returns each cycle."""
VOCABULARY = Path(__file__).resolve().parents[1] / "vocabularies" / "body_jog.yaml"
MOTION_TIMEOUT_NS = 200_000_000
"""A motion command whose first moving setpoint is not seen within 200 ms is 'no motion'."""


class MeasurementError(RuntimeError):
    """The benchmark could not take a measurement (and says why)."""


# --- clocks -------------------------------------------------------------------------


@dataclass(frozen=True)
class ClockMap:
    """Maps ``time.time()`` seconds (python-can bus stamps) to ``time.monotonic_ns``.

    ``offset_ns = wall_ns − monotonic_ns`` measured as the tightest of several bracketed
    readings; ``uncertainty_ns`` is half that bracket. ``monotonic = wall·1e9 − offset``.
    """

    offset_ns: int
    uncertainty_ns: int

    @classmethod
    def measure(cls, samples: int = 200, *, wall: Callable[[], int] = time.time_ns,
                mono: Callable[[], int] = time.monotonic_ns) -> ClockMap:
        """The offset from the tightest of ``samples`` readings mono, wall, mono."""
        if samples < 1:
            raise ValueError(f"ClockMap.measure: samples must be ≥ 1, got {samples}")
        best: tuple[int, int] | None = None
        for _ in range(samples):
            m0 = mono()
            w = wall()
            m1 = mono()
            span = m1 - m0
            if best is None or span < best[0]:
                best = (span, w - (m0 + m1) // 2)
        assert best is not None
        return cls(offset_ns=best[1], uncertainty_ns=best[0] // 2 + 1)

    def to_monotonic_ns(self, wall_s: float) -> int:
        """A ``time.time()`` stamp (s) on the monotonic clock (ns)."""
        return round(wall_s * 1e9) - self.offset_ns


# --- the bus listener ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Transition:
    """A drive's setpoint started (``moving``) or stopped changing, seen on the bus."""

    bus_ns: int
    """Bus stamp of the RPDO1 (monotonic ns, via :class:`ClockMap`)."""
    seen_ns: int
    """monotonic_ns when the listener callback saw it."""
    node_index: int
    """Index into the decoder's ``node_ids`` (= drive-vector index)."""
    moving: bool
    """True: this RPDO1's target differs from the previous one of the node (it left rest)."""
    tick: int
    """Number of SYNC frames seen before it: the servo tick it belongs to."""


@dataclass
class Capture:
    """What the bus showed between :meth:`SetpointProbe.begin` and :meth:`~SetpointProbe.end`.

    ``changes``: (tick, node index, bus ns) of every RPDO1 whose target changed;
    ``actuals``: (tick, positions in counts per node) of every complete TPDO1 set, taken
    at each SYNC (the drives' answers to the previous SYNC); ``incomplete_sets``: SYNCs
    at which not every drive had reported since the last set.
    """

    changes: list[tuple[int, int, int]] = field(default_factory=list)
    actuals: list[tuple[int, tuple[int, ...]]] = field(default_factory=list)
    incomplete_sets: int = 0


class SetpointProbe:
    """python-can listener on the decoder's channel: setpoint transitions and tick counts.

    Always records :class:`Transition` values (rest → moving and moving → rest of each
    node's RPDO1 target); between :meth:`begin` and :meth:`end` also a :class:`Capture`.
    Called on the notifier thread; the main thread reads the lists (append-only) and
    swaps captures under a lock. Kept lean: every frame of the bus passes through it.
    """

    def __init__(self, node_ids: Sequence[int], clock_map: ClockMap, *,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        from decoder.can import frames

        n = len(node_ids)
        self._rpdo = {frames.COB_RPDO1 + node: i for i, node in enumerate(node_ids)}
        self._tpdo = {frames.COB_TPDO1 + node: i for i, node in enumerate(node_ids)}
        self._sync_id = frames.COB_SYNC
        self._decode = frames.decode_pdo1
        self._map = clock_map
        self._clock = clock
        self.n = n
        self.targets: list[int | None] = [None] * n
        self.moving = [False] * n
        self.actual: list[int] = [0] * n
        self._fresh = [False] * n
        self._fresh_count = 0
        self.ticks = 0
        """SYNC frames seen."""
        self.rpdos = 0
        self.transitions: list[Transition] = []
        self.bad_frames = 0
        self._capture: Capture | None = None
        self._lock = threading.Lock()

    # main thread -------------------------------------------------------------------

    def begin(self) -> None:
        """Start a capture (the current one, if any, is dropped)."""
        with self._lock:
            self._capture = Capture()

    def end(self) -> Capture:
        """End the capture and return it; MeasurementError if none was begun."""
        with self._lock:
            cap, self._capture = self._capture, None
        if cap is None:
            raise MeasurementError("SetpointProbe.end without begin")
        return cap

    # notifier thread ---------------------------------------------------------------

    def __call__(self, msg: Any) -> None:
        aid = msg.arbitration_id
        i = self._rpdo.get(aid)
        if i is not None:
            try:
                _, target = self._decode(msg.data)
            except ValueError:
                self.bad_frames += 1
                return
            self.rpdos += 1
            last = self.targets[i]
            self.targets[i] = target
            changed = last is not None and target != last
            cap = self._capture
            if changed and cap is not None:
                cap.changes.append((self.ticks, i, self._map.to_monotonic_ns(msg.timestamp)))
            if changed != self.moving[i]:
                self.moving[i] = changed
                self.transitions.append(Transition(self._map.to_monotonic_ns(msg.timestamp),
                                                   self._clock(), i, changed, self.ticks))
            return
        i = self._tpdo.get(aid)
        if i is not None:
            try:
                _, position = self._decode(msg.data)
            except ValueError:
                self.bad_frames += 1
                return
            self.actual[i] = position
            if not self._fresh[i]:
                self._fresh[i] = True
                self._fresh_count += 1
            return
        if aid == self._sync_id:
            cap = self._capture
            if cap is not None:
                if self._fresh_count == self.n:
                    cap.actuals.append((self.ticks, tuple(self.actual)))
                else:
                    cap.incomplete_sets += 1
            self._fresh = [False] * self.n
            self._fresh_count = 0
            self.ticks += 1


class TimedTap:
    """Wraps a bound method of a live object and records ``clock()`` after each return.

    ``records`` holds ``(monotonic ns after return, key(args, kwargs, result))``;
    :meth:`remove` restores the original method. Instrumentation only: it changes no
    behaviour of the wrapped call.
    """

    def __init__(self, obj: object, name: str,
                 key: Callable[[tuple, dict, Any], Any] = lambda a, k, r: None, *,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        self._obj, self._name = obj, name
        original = getattr(obj, name)
        self.records: list[tuple[int, Any]] = []

        def tapped(*args: Any, **kwargs: Any) -> Any:
            result = original(*args, **kwargs)
            self.records.append((clock(), key(args, kwargs, result)))
            return result

        setattr(obj, name, tapped)

    def remove(self) -> None:
        with contextlib.suppress(AttributeError):
            delattr(self._obj, self._name)


# --- pure analysis ------------------------------------------------------------------


@dataclass(frozen=True)
class MotionCommand:
    """A motion command as the controller sent it, with its timestamps (monotonic ns)."""

    gesture: str
    arm: str
    origin_ns: int
    written_ns: int
    ok: bool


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
    accepted_ns: int | None
    """Robot.jog returned for the arm (the decoder handed the jog to the servo)."""
    tick_due_ns: int | None = None
    """When the servo tick after ``accepted_ns`` was due: last tick start + period."""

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
    """The ``arm=`` of a JOG line; ValueError naming the line when there is none."""
    for word in line.split()[1:]:
        key, sep, value = word.partition("=")
        if sep and key.lower() == "arm" and value:
            return value
    raise ValueError(f"motion command {line!r} has no arm=NAME")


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
            accepted: Sequence[tuple[int, tuple[str, int | None]]] = (),
            limit_ns: int = MOTION_TIMEOUT_NS) -> Analysis:
    """Pair each motion command with the first moving setpoint of its arm after it.

    ``accepted``: (monotonic ns, (arm, next servo tick due ns)) of each ``Robot.jog``
    return, in time order; a sample's ``accepted_ns`` is the first for its arm at or
    after ``written_ns`` (and not after the motion).
    """
    out = Analysis()
    ordered = sorted(transitions, key=lambda tr: tr.bus_ns)
    acc_t = [t for t, _ in accepted]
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
        acc = due = None
        for t, (arm, tick_due) in accepted[bisect.bisect_left(acc_t, cmd.written_ns):]:
            if t > onset.bus_ns:
                break
            if arm == cmd.arm:
                acc, due = t, tick_due
                break
        out.samples.append(Sample(cmd.gesture, cmd.arm, cmd.origin_ns, cmd.written_ns,
                                  onset.bus_ns, onset.seen_ns, acc, due))
    return out


def written_stamps(records: Sequence[Any], round_trips: Sequence[Any]) -> list[int]:
    """For each CommandRecord, the DecoderLink's own send stamp of its request.

    The controller stamps ``record.sent_ns`` just before ``link.send``, which stamps
    again just before the write; the link's stamp of a command is the first unused
    round trip of the same verb at or after the record's. A command whose reply never
    came (no round trip) keeps the controller's stamp.
    """
    by_verb: dict[str, list[int]] = {}
    for rt in round_trips:
        by_verb.setdefault(rt.verb, []).append(rt.sent_ns)
    for stamps in by_verb.values():
        stamps.sort()
    used: dict[str, int] = {}
    out = []
    for rec in records:
        verb = rec.command.line.split(" ", 1)[0].upper()
        stamps = by_verb.get(verb, [])
        j = max(bisect.bisect_left(stamps, rec.sent_ns), used.get(verb, 0))
        if j < len(stamps):
            out.append(stamps[j])
            used[verb] = j + 1
        else:
            out.append(rec.sent_ns)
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
    from gesture_bridge.performer import random_performer_params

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


def next_tick_due_ns(ticks: Any, period: float) -> int | None:
    """When the servo tick after now is due: the last tick's start + period (monotonic ns).

    Read without a lock from a :class:`decoder.robot.TickRecorder` (``starts``,
    time.monotonic seconds); None before the first tick.
    """
    k = ticks.count
    if k == 0:
        return None
    return round((ticks.starts[(k - 1) % len(ticks.starts)] + period) * 1e9)


def servo_window(ticks: Any, period: float) -> str:
    """One line: the servo's period jitter and tick cost over the ticks its ring still holds."""
    from bench_latency import jitter, ring_window

    count = ticks.count
    n = min(count, len(ticks.starts)) - 1
    if n < 2:
        return "servo: too few ticks recorded"
    starts = ring_window(ticks.starts, count - n, count)
    cost = Summary.of(ring_window(ticks.costs, count - n, count) * 1e3)
    j = jitter(starts, period)
    js = Summary.of(np.abs(j) * 1e3)
    return (f"servo over its last {n} ticks ({n * period:.0f} s): |period jitter| p50 "
            f"{js.p50:.3f}  p99 {js.p99:.3f}  max {js.max:.3f} ms; tick cost p50 {cost.p50:.3f}  "
            f"p99 {cost.p99:.3f}  max {cost.max:.3f} ms; periods > 2T: "
            f"{int(np.count_nonzero(j > period))}")


# --- the run ------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    performers: int
    starts: int
    hold: float
    idle: float
    seed: int
    robot: str
    arm: str
    quick: bool
    controller_process: bool = False


def parse_args(argv: Sequence[str] | None) -> Plan:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--performers", type=int, default=None,
                    help="K random performers, one after the other (default 4; 1 with --quick)")
    ap.add_argument("--starts", type=int, default=None,
                    help="gesture starts in all, rounded up to whole opposite pairs per "
                         "performer (default 216; 4 with --quick)")
    ap.add_argument("--hold", type=float, default=0.6, help="seconds each posture is held")
    ap.add_argument("--idle", type=float, default=0.4, help="seconds of neutral between")
    ap.add_argument("--seed", type=int, default=7, help="seed of the random performers")
    ap.add_argument("--robot", default="baxter", help="robot config: baxter, ur5 or a YAML path")
    ap.add_argument("--arm", default="left", help="the arm the bindings jog (left|right|both)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: one performer, UP DOWN LEFT RIGHT once (~15 s)")
    ap.add_argument("--controller-process", action="store_true",
                    help="experiment: run the controller in a process of its own (as deployed: "
                         "two daemons), not on the decoder's interpreter")
    a = ap.parse_args(argv)
    performers = a.performers if a.performers is not None else (1 if a.quick else 4)
    starts = a.starts if a.starts is not None else (4 if a.quick else 216)
    if performers < 1:
        ap.error(f"--performers must be ≥ 1, got {performers}")
    if starts < 1:
        ap.error(f"--starts must be ≥ 1, got {starts}")
    for name, v in (("--hold", a.hold), ("--idle", a.idle)):
        if not 0.05 <= v <= 10:
            ap.error(f"{name} must be within 0.05..10 s, got {v}")
    return Plan(performers, starts, a.hold, a.idle, a.seed, a.robot, a.arm, a.quick,
                a.controller_process)


async def start_decoder(robot: str) -> Any:
    """A decoder on this loop: ephemeral port, a fresh virtual channel, drives enabled."""
    from decoder.daemon import Decoder, DecoderOptions
    from decoder.robot import TickRecorder

    d = Decoder(DecoderOptions(robot=robot, port=0, can_channel=f"bgm-{uuid.uuid4().hex[:8]}"))
    await d.start()
    d.ticks = TickRecorder()  # the servo's ticks, seen through its observer hook
    d.robot.add_observer(d.ticks)
    return d


@dataclass
class RunResult:
    commands: list[MotionCommand] = field(default_factory=list)
    labels: int = 0
    """Gesture starts the performers made (ground truth)."""
    frames: int = 0
    dropped_frames: int = 0
    other_commands: dict[str, int] = field(default_factory=dict)

    def merge(self, other: RunResult) -> None:
        """Add another run's commands and counts to this one."""
        self.commands += other.commands
        self.labels += other.labels
        self.frames += other.frames
        self.dropped_frames += other.dropped_frames
        for k, v in other.other_commands.items():
            self.other_commands[k] = self.other_commands.get(k, 0) + v


async def run_performer(script: Path, port: int, arm: str, result: RunResult,
                        feedback: list[str]) -> None:
    """One controller run over one performer script; appends its motion commands."""
    from gesture_bridge.controller import Controller, ControllerOptions

    ctl = Controller(ControllerOptions(vocabularies=[str(VOCABULARY)],
                                       source=f"synthetic:{script}",
                                       decoder=f"127.0.0.1:{port}", arm=arm),
                     out=feedback.append)
    report = await ctl.run()
    written = written_stamps(report.commands, list(ctl.link.rtts))
    for rec, w in zip(report.commands, written, strict=True):
        cmd = rec.command
        if cmd.kind != "motion":
            result.other_commands[cmd.kind] = result.other_commands.get(cmd.kind, 0) + 1
            continue
        result.commands.append(MotionCommand(cmd.gesture, command_arm(cmd.line), cmd.origin_ns,
                                             w, bool(rec.ok)))
    result.labels += sum(1 for lab in ctl.source.labels if lab.gesture in GESTURES)
    result.frames += report.frames
    result.dropped_frames += report.dropped_frames


def controller_process(script: str, port: int, arm: str, results: Any) -> None:
    """``--controller-process``: one performer's controller run in a process of its own.

    Puts a :class:`RunResult` (or an error string) on ``results``; monotonic_ns is
    CLOCK_MONOTONIC, the same clock in every process of the machine.
    """
    result = RunResult()
    try:
        asyncio.run(run_performer(Path(script), port, arm, result, []))
    except Exception as e:  # noqa: BLE001 - reported by the parent
        results.put(f"{type(e).__name__}: {e}")
        return
    results.put(result)


def _run_in_process(script: Path, port: int, arm: str, timeout: float) -> RunResult:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # no fork of a process running threads
    results = ctx.Queue()
    proc = ctx.Process(target=controller_process, args=(str(script), port, arm, results),
                       name="controller", daemon=True)
    proc.start()
    try:
        out = results.get(timeout=timeout)
    finally:
        proc.join(timeout=10.0)
        if proc.is_alive():
            proc.terminate()
    if isinstance(out, str):
        raise MeasurementError(f"controller process: {out}")
    return out


def measure(plan: Plan, decoder: Any, probe: SetpointProbe, workdir: Path) -> RunResult:
    result = RunResult()
    feedback: list[str] = []
    for k, (params, gestures) in enumerate(plan_performers(plan.performers, plan.starts,
                                                           plan.seed)):
        script = workdir / f"performer{k}.yaml"
        script.write_text(performer_script(params, gestures, plan.hold, plan.idle))
        print(f"  performer {k + 1}/{plan.performers}: height {params['height']:.2f} m, "
              f"{len(gestures)} gestures", file=sys.stderr, flush=True)
        if plan.controller_process:
            seconds = 2.0 + len(gestures) * (plan.hold + plan.idle + 3.0)
            result.merge(_run_in_process(script, decoder.port, plan.arm, 60.0 + 2 * seconds))
        else:
            asyncio.run(run_performer(script, decoder.port, plan.arm, result, feedback))
        time.sleep(0.3)  # the arm halts and the session is released before the next
    return result


def _ms(ns: Sequence[int] | np.ndarray) -> np.ndarray:
    return np.asarray(ns, dtype=np.float64) / 1e6


def build_rows(a: Analysis) -> list[Row]:
    s = a.samples
    total = Summary.of([x.total_ms for x in s])
    met = bool(total.p99 <= GOAL_P99_MS) if total.n else None
    rows = [Row("gesture->motion: frame arrival -> first moving RPDO1 (bus stamp)", total,
                f"p99<={GOAL_P99_MS:g}", met)]
    rows.append(Row("  controller: frame arrival -> command written",
                    Summary.of(_ms([x.written_ns - x.origin_ns for x in s]))))
    rows.append(Row("  decoder: command written -> first moving RPDO1",
                    Summary.of(_ms([x.moved_ns - x.written_ns for x in s]))))
    acc = [x for x in s if x.accepted_ns is not None]
    rows.append(Row("    written -> Robot.jog returned (net, parse, admit)",
                    Summary.of(_ms([x.accepted_ns - x.written_ns for x in acc]))))
    rows.append(Row("    Robot.jog returned -> first moving RPDO1 (servo tick)",
                    Summary.of(_ms([x.moved_ns - x.accepted_ns for x in acc]))))
    due = [x for x in acc if x.tick_due_ns is not None]
    rows.append(Row("      of which: the next tick was due (wait for the period)",
                    Summary.of(_ms([max(0, x.tick_due_ns - x.accepted_ns) for x in due]))))
    rows.append(Row("      of which: first moving RPDO1 after that tick was due",
                    Summary.of(_ms([x.moved_ns - max(x.tick_due_ns, x.accepted_ns)
                                    for x in due]))))
    rows.append(Row("listener delay: RPDO1 bus stamp -> seen by the listener",
                    Summary.of(_ms([x.moved_seen_ns - x.moved_ns for x in s]))))
    return rows


def report(plan: Plan, rows: Sequence[Row], a: Analysis, run: RunResult, clock: ClockMap,
           drift_ns: int, period: float, elapsed: float, probe: SetpointProbe) -> str:
    head = [
        (f"gesture->motion benchmark: robot {plan.robot}, arm {plan.arm}, {plan.performers} "
        f"performer(s), postures held {plan.hold:g} s with {plan.idle:g} s idle, python "
        f"{sys.version.split()[0]}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f}, {elapsed:.0f} s, controller "
        f"{'in a process of its own' if plan.controller_process else 'in this process'}"),
        f"gesture starts performed {run.labels}; motion commands {len(run.commands)} "
        f"(refused {a.refused}, arm not at rest {a.not_at_rest}, no motion seen {a.no_motion}); "
        f"samples {len(a.samples)}; other commands "
        + (", ".join(f"{k} {v}" for k, v in sorted(run.other_commands.items())) or "none"),
        (f"origin = arrival (monotonic_ns) of the frame that completed the gesture, i.e. after "
        f"its hold time (excluded by construction); bus stamps time.time() mapped to "
        f"monotonic (offset +-{clock.uncertainty_ns / 1e3:.2f} us, drift over the run "
        f"{drift_ns / 1e3:+.1f} us); servo period {period * 1e3:g} ms; {probe.ticks} ticks, "
        f"{probe.rpdos} RPDO1 seen; frames {run.frames}, dropped by the controller "
        f"{run.dropped_frames}"),
    ]
    if len(a.samples) < 200 and not plan.quick:
        head.append(f"NOTE: {len(a.samples)} samples, fewer than 200: p99 is close to the max")
    if plan.quick:
        head.append("NOTE: --quick smoke run: too few samples for p99")
    total = rows[0].summary
    verdict = ("-" if total.n == 0 else "yes" if total.p99 <= GOAL_P99_MS else "no")
    return ("\n".join(head) + "\n\n" + format_table(rows)
            + f"\n\ngoal gesture->motion p99 <= {GOAL_P99_MS:g} ms: {verdict}")



def close_rig(dec_thread, decoder, bus, notifier, tap) -> None:
    """Tear down what a benchmark set up, whichever parts exist (None: never started)."""
    if tap is not None:
        tap.remove()
    if notifier is not None:
        notifier.stop(timeout=2.0)
    if bus is not None:
        bus.shutdown()
    if decoder is not None:
        with contextlib.suppress(Exception):
            dec_thread.call(decoder.close(), timeout=10.0)
    dec_thread.stop()

def main(argv: Sequence[str] | None = None) -> int:
    plan = parse_args(argv)
    import can

    t0 = time.monotonic()
    dec_thread = LoopThread("decoder").start()
    decoder = None
    notifier = bus = None
    jog_tap = None
    try:
        try:
            decoder = dec_thread.call(start_decoder(plan.robot), timeout=120.0)
        except Exception as e:  # noqa: BLE001 - any start-up failure: nothing measured
            print(f"bench_gesture_motion: cannot start the decoder: {type(e).__name__}: {e}",
                  file=sys.stderr)
            return 1
        robot = decoder.robot
        arms = robot.arm_names
        if plan.arm != "both" and plan.arm not in arms:
            print(f"bench_gesture_motion: --arm {plan.arm}: robot {plan.robot} has arms "
                  f"{'|'.join(arms)}", file=sys.stderr)
            return 2
        clock = ClockMap.measure()
        probe = SetpointProbe(decoder.bus.node_ids, clock)
        bus = can.Bus(interface=decoder.options.can_interface, channel=decoder.channel)
        notifier = can.Notifier(bus, [probe], timeout=0.1)
        jog_tap = TimedTap(robot, "jog", key=lambda args, kw, r: (kw.get("arm", args[0]),
                                                                   next_tick_due_ns(
                                                                       decoder.ticks,
                                                                       robot.period)))
        with tempfile.TemporaryDirectory(prefix="bench-gm-") as tmp:
            try:
                run = measure(plan, decoder, probe, Path(tmp))
            except Exception as e:  # noqa: BLE001 - a controller that could not run
                print(f"bench_gesture_motion: the controller failed: {type(e).__name__}: {e}",
                      file=sys.stderr)
                return 1
        drift = ClockMap.measure().offset_ns - clock.offset_ns
        period = robot.period
        servo = servo_window(decoder.ticks, period)
        accepted = list(jog_tap.records)
        nodes = {a: arm_nodes(a, robot.model.arm_drive_indices, arms)
                 for a in (*arms, "both")}
        analysis = analyse(run.commands, list(probe.transitions), nodes.__getitem__, accepted)
        if notifier.exception is not None:
            print(f"bench_gesture_motion: the bus listener died: {notifier.exception!r}",
                  file=sys.stderr)
            return 1
    finally:
        close_rig(dec_thread, decoder, bus, notifier, jog_tap)
    rows = build_rows(analysis)
    print(report(plan, rows, analysis, run, clock, drift, period, time.monotonic() - t0, probe)
          + "\n" + servo, flush=True)
    if not analysis.samples:
        print(f"bench_gesture_motion: no sample: {len(run.commands)} motion commands, "
              f"{analysis.refused} refused, {analysis.not_at_rest} not at rest, "
              f"{analysis.no_motion} without motion", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
