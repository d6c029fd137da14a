"""The simulated robot controller: a servo thread between the dispatcher and the drive bus.

Every servo tick (``1 / servo_rate_hz``, 2 ms at 500 Hz) the thread

1. asks the :class:`~decoder.servo.ServoLoop` for the next joint setpoint
   (pure maths: jogs, ramps, limits, singularity handling),
2. writes it to every drive (one RPDO each) and sends SYNC, on which the
   drives move and answer with their actual positions (TPDO); while every drive has
   left the SYNC before last unanswered, the tick is withheld instead (:meth:`Robot._withhold`),
3. records the tick's start time, so the benchmark can report period jitter.

The controller learns positions only from the drives' TPDOs: :meth:`Robot.snapshot`
(and so ``STATE``) shows what the drives report, never the setpoint.

Commands arrive from the asyncio thread (the dispatcher). They only swap small
immutable values under a lock, so nothing a client does can stall the servo
loop; :meth:`Robot.stop` does not even wait for the lock: it tells the bus to
send "disable voltage" to every drive from the caller's thread at once
(category 0 stop), and the next tick sees that the drives are off.

A command that sets an arm moving from rest (a JOG, a started plan) wakes the servo
thread, which then runs the next tick at once instead of at its slot: the first
moving setpoint leaves within the command's own handling, not up to a period later.
The grid keeps its phase: the tick after a woken one is at its usual slot, so the
number of setpoints per second (and the motion's timing) is unchanged.

Threads, and what each may touch. ``_lock`` (one lock) owns the servo state
(:class:`~decoder.servo.ServoLoop`), the flags ``_enabled``, ``_fault``, ``_halting``
and the stop epochs; every write to them holds it.

=================  =====================================  =================================
thread             calls                                  under ``_lock``
=================  =====================================  =================================
asyncio (server)   jog, halt, stop, set_speed,            jog/halt/set_speed/run_plan:
                   define_frame, run_plan, snapshot,      yes; stop: bus first, then yes;
                   wait_disabled                          snapshot, wait_disabled: no
                                                          (reads the bus' own caches)
worker (to_thread) plan, enable                           plan: to copy q and override;
                                                          enable: after the bus is up
servo              _run → _tick                           the whole tick, then SYNC
                                                          outside it
bus rx / monitor   _on_emcy, _on_node_lost                bus disable first, then yes
=================  =====================================  =================================

Observers (:class:`TickObserver`) see every tick from the servo thread; a benchmark
attaches one (:class:`TickRecorder`) instead of reading private state.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from decoder import motion
from decoder import protocol as p
from decoder.can.cia402 import DISABLED_STATES, Cia402State
from decoder.can.master import DriveBus, DriveError
from decoder.errors import DecoderError
from decoder.kinematics import RobotModel
from decoder.motion import MotionPlan
from decoder.protocol import ErrorCode
from decoder.robot_config import RobotConfig, quat_xyzw_to_matrix
from decoder.servo import JogCommand, JogError, ServoLoop, ServoTarget

log = logging.getLogger("gesture_bridge.decoder")

EventSink = Callable[[str, dict[str, str]], None]
"""Receives ``(event name, fields)`` from the servo or bus threads; must not block."""

MAX_MOTION_S = 120.0
"""Longest planned motion (MOVE, GRIP, primitive) accepted, seconds: a slower one is
``ERR LIMIT`` rather than an OK for something that will not happen (the slowest speed and
override, 0.01 x 0.01, would make a 1 m MOVE take hours)."""

SYNC_BACKLOG = 2
"""A servo tick is withheld while this many SYNCs are unanswered by every drive: frames
are queueing between master and drives (a simulation or link short of CPU, a saturated
bus), and more setpoints would only reach them later and later."""

FEEDBACK_LATE_S = 0.3
"""Drives whose answers to SYNC are this far behind (in servo periods: 150 at 500 Hz) fault
the robot: the setpoints reach them that late, so they would move on stale commands. A
bus that keeps up answers every SYNC within the period. The bound is the heartbeat
consumer's (3 heartbeat periods): a node must be heard and answer SYNC alike. It catches
what the heartbeat cannot: a node that heartbeats but sends no PDO (NMT stopped), and a
link that queues the master's frames while the drives' own still flow (a drive process
that cannot keep up). On a host so loaded that an in-process rack falls 0.1 s behind
(seen on this project's 2-core VM with four other jobs), it still holds."""

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5}
_MOTION_EVENTS = frozenset({"DONE", "ABORTED", "PROGRESS"})


@dataclass(frozen=True, slots=True)
class Tick:
    """What one servo tick did, as observers see it (times: ``clock`` seconds)."""

    index: int
    start: float
    cost: float
    """Seconds from the tick's start to its SYNC sent."""
    woken: bool
    """Pulled forward by a command that set an arm moving, instead of at its slot."""
    started_moving: bool
    """This tick's setpoint is the first to leave rest (since the last one at rest)."""
    start_ns: int
    """``time.monotonic_ns()`` at the start, for latencies measured against other stamps."""


class TickObserver(Protocol):
    """Sees every servo tick, from the servo thread: must be quick and never block."""

    def on_tick(self, tick: Tick) -> None: ...


class TickRecorder:
    """A ring of the last ``capacity`` ticks, for benchmarks: attach with
    :meth:`Robot.add_observer`; read after (or, approximately, during) a run.
    """

    def __init__(self, capacity: int = 1 << 16) -> None:
        # np.full, not np.zeros: written now, so the ring's pages are resident from the start
        # and a soak measuring the decoder's memory does not see them filled in as growth
        # (65 536 ticks take 2 min at 500 Hz)
        self.starts = np.full(capacity, 0.0)
        """Tick start times, ``clock`` seconds, ring-indexed by tick count."""
        self.costs = np.full(capacity, 0.0)
        self.woken = np.full(capacity, False)
        self.started_moving = np.full(capacity, False)
        self.count = 0
        self.first_move_ns: int | None = None
        """monotonic_ns of the last tick whose setpoint left rest."""

    def on_tick(self, tick: Tick) -> None:
        k = self.count % len(self.starts)
        self.starts[k] = tick.start
        self.costs[k] = tick.cost
        self.woken[k] = tick.woken
        self.started_moving[k] = tick.started_moving
        if tick.started_moving:
            self.first_move_ns = tick.start_ns
        self.count += 1


class RobotError(DecoderError):
    """A request the robot refuses; ``code`` is the protocol error code to reply with."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def axis_vector(axis: str) -> np.ndarray:
    """``'+x'`` … ``'-rz'`` as a (6,) unit twist direction (linear xyz, angular xyz)."""
    v = np.zeros(6)
    v[_AXIS_INDEX[axis[1:]]] = 1.0 if axis[0] == "+" else -1.0
    return v


@dataclass(frozen=True)
class ArmState:
    tcp: tuple[float, ...]
    """Tool pose in the base frame: x, y, z (m), qx, qy, qz, qw."""
    q: tuple[float, ...]
    """Joint positions of the arm, radians, as the drives report them."""


@dataclass(frozen=True)
class RobotSnapshot:
    mode: str
    """``idle``, ``jog``, ``halting``, ``stopped`` (drives off) or ``fault``."""
    drives: str
    """``enabled``, ``disabled`` or ``fault``, from the drives' statuswords."""
    speed: float
    arms: dict[str, ArmState]
    grippers: dict[str, tuple[float, ...]]


class Robot:
    """Owns the servo thread, the drive bus and the commanded state of the robot."""

    def __init__(
        self,
        config: RobotConfig,
        bus: DriveBus,
        *,
        model: RobotModel | None = None,
        on_event: EventSink | None = None,
        clock: Callable[[], float] = time.monotonic,
        feedback_late_s: float = FEEDBACK_LATE_S,
        enable_timeout: float = 1.0,
    ) -> None:
        self.config = config
        self.bus = bus
        self.clock = clock
        self.on_event: EventSink = on_event or (lambda name, fields: None)
        # RobotModel keeps one pinocchio.Data per thread: the servo's and the readers'.
        self.model = model if model is not None else RobotModel(config)
        self.servo = ServoLoop(self.model, config)
        self.period = self.servo.period
        self.enable_timeout = enable_timeout
        """Seconds ENABLE waits for every drive to step through the CiA 402 power sequence."""
        self._late_ticks = math.ceil(feedback_late_s / self.period)
        """SYNCs the drives may leave unanswered before the robot faults (feedback_late)."""
        self.frames: dict[str, tuple[np.ndarray, np.ndarray]] = {
            name: (f.rotation, np.asarray(f.xyz, dtype=float))
            for name, f in config.user_frames.items()
        }
        """User frames: name → (base_R_frame, base_p_frame (m))."""
        self._motion_ids = itertools.count(1)
        self._motion_seq: dict[str, str] = {}
        self._motion_target: dict[str, str] = {}
        """Motion id → ``X,Y,Z``: where its first arm's tool ends (base, m; its events'
        ``target=``); none for a GRIP."""
        self._joint_of_node = dict(zip(self.model.node_ids, self.model.drive_joints))
        data = self.model.new_data()
        q_home = self.model.drive_to_q(self.model.home_drive)
        self._reach = {arm: motion.reach_bound(self.model, data, arm, q_home)
                       for arm in self.config.arms}
        """Per arm: (origin of its first joint in the base frame, reach bound (m))."""
        self._lock = threading.Lock()
        # Owned by _lock (see the module docstring's thread table):
        self._enabled = False          # commanded power state (what we asked the drives for)
        self._fault: str | None = None
        self._halting = False
        self._epoch = 0                # bumped by every STOP and HALT: a plan begun before is void
        self._stops = 0                # bumped by every STOP: an ENABLE begun before fails
        self._was_moving = False
        self._thread: threading.Thread | None = None
        self._running = False
        self._wake = threading.Event()
        self._observers: tuple[TickObserver, ...] = ()
        self.tick_count = 0
        self._snapshot: tuple[tuple, RobotSnapshot] | None = None
        self.withheld_ticks = 0
        """Slots withheld because the drives were behind (see :meth:`_withhold`)."""
        self._withheld_run = 0  # withheld slots in a row (servo thread only)
        bus.on_emcy = self._on_emcy
        bus.on_node_lost = self._on_node_lost

    # --- life cycle -------------------------------------------------------------

    def start(self, *, enable: bool = True) -> None:
        """Start the bus (NMT start, wait for every drive), the servo thread, and enable."""
        self.bus.start()
        self.servo.reset(self.bus.actual_positions())
        self._running = True
        self._thread = threading.Thread(target=self._run, name="servo", daemon=True)
        self._thread.start()
        if enable:
            self.enable()

    def close(self) -> None:
        """Halt, switch every drive off, stop the servo thread and close the bus."""
        if self._thread is None:
            return
        try:
            self.stop()
        except RobotError as e:  # the bus is gone: the drives' comm-loss reaction stops them
            log.warning("close: %s", e.message)
        finally:
            self._running = False
            self._wake.set()
            self._thread.join(timeout=2.0)
            self._thread = None
            self.bus.close()

    # --- commands (any thread) ----------------------------------------------------

    def jog(self, arm: str, axis: str, frame: str, speed: float, ttl: float) -> None:
        """Start or refresh a hold-to-run jog. Raises RobotError before anything moves."""
        arms = self.arm_names if arm == "both" else (arm,)
        for a in arms:
            if a not in self.config.arms:
                both = "|both" if len(self.arm_names) > 1 else ""
                raise RobotError(ErrorCode.BAD_ARG, f"JOG: unknown arm {arm!r} (this robot has "
                                 f"{'|'.join(self.arm_names)}{both})")
        if frame in ("base", "tool"):
            frame_value: str | np.ndarray = frame
        elif frame in self.frames:
            frame_value = self.frames[frame][0]
        else:
            raise RobotError(ErrorCode.BAD_ARG, f"JOG: unknown frame {frame!r} (known: "
                             f"{'|'.join(['base', 'tool', *self.frames])})")
        self._require_enabled("JOG")
        deadline = self.clock() + ttl
        direction = axis_vector(axis)
        cmds = [JogCommand(arm=a, axis=direction, frame=frame_value, speed=speed,
                           deadline=deadline) for a in arms]
        busy = self.servo.busy_arms().intersection(arms)
        if busy:
            raise RobotError(ErrorCode.STATE, f"JOG: arm {sorted(busy)[0]} is running a motion; "
                             "HALT it or wait for its DONE")
        try:
            for cmd in cmds:
                self.servo.validate_jog(cmd)
        except JogError as e:
            raise RobotError(ErrorCode.LIMIT, f"JOG: {e}") from None
        def apply() -> None:
            for cmd in cmds:
                self.servo.set_jog(cmd)

        self._start_streamed("JOG", apply)

    def _start_streamed(self, verb: str, apply: Callable[[], None]) -> None:
        """Hand a hold-to-run command (JOG, SERVO) to the servo under the lock, the drives
        checked again (a STOP may have come in meanwhile), and wake the servo if the robot
        was at rest. ``apply`` may raise JogError: RobotError STATE, nothing applied."""
        with self._lock:
            self._require_enabled(verb)
            from_rest = not self.servo.is_moving()
            self._halting = False
            try:
                apply()
            except JogError as e:
                raise RobotError(ErrorCode.STATE, f"{verb}: {e}") from None
        if from_rest:
            self._wake.set()

    def servo_to(self, arm: str, position: tuple[float, float, float] | None,
                 quat: tuple[float, float, float, float] | None, frame: str, speed: float,
                 ttl: float, grip: float | None = None,
                 wrist: tuple[float, float, float] | None = None) -> tuple[float, float]:
        """Start or refresh a hold-to-run pose target and/or gripper opening (SERVO); the
        latest wins.

        ``position`` m and ``quat`` (x, y, z, w; None: keep the orientation) in ``frame``
        (``base`` or a user frame); ``grip`` m (the gripper's opening). A position beyond
        the arm's reach (the bound of its chain, :func:`decoder.motion.reach_bound`) is
        pulled onto it; ``wrist`` (the joint-space form: the last three joints' angles,
        rad) is pulled inside their bounds less the margin. Returns how far each was moved
        (m, rad; 0 when within reach). RobotError before anything moves otherwise.
        """
        if arm not in self.config.arms:
            raise RobotError(ErrorCode.BAD_ARG, f"SERVO: unknown arm {arm!r} (this robot has "
                             f"{'|'.join(self.arm_names)})")
        fingers = None
        if grip is not None:
            if arm not in self.config.grippers:
                raise RobotError(ErrorCode.BAD_ARG, f"SERVO: arm {arm} has no gripper")
            try:
                fingers = motion.gripper_positions(self.model, arm, grip)
            except motion.MotionError as e:
                raise RobotError(ErrorCode.LIMIT, f"SERVO: {e.reason}") from None
        target = None
        clamped = 0.0
        cmd = None
        if position is not None:
            target = np.asarray(position, dtype=float)
            rotation = None
            if quat is not None:
                qn = math.sqrt(sum(c * c for c in quat))
                rotation = quat_xyzw_to_matrix(tuple(c / qn for c in quat))
            if frame != "base":
                if frame not in self.frames:
                    raise RobotError(ErrorCode.BAD_ARG, f"SERVO: unknown frame {frame!r} "
                                     f"(known: {'|'.join(['base', *self.frames])})")
                rot, origin = self.frames[frame]
                target = rot @ target + origin
                rotation = None if rotation is None else rot @ rotation
            origin, reach = self._reach[arm]
            off = target - origin
            distance = float(np.linalg.norm(off))
            clamped = max(0.0, distance - reach)
            if clamped > 0.0:
                target = origin + off * (reach / distance)
        wrist_q, wrist_err = None, 0.0
        if wrist is not None:
            try:
                wrist_q, wrist_err = self.servo.clamp_wrist(arm, np.asarray(wrist, float))
            except JogError as e:
                raise RobotError(ErrorCode.BAD_ARG, f"SERVO: {e}") from None
        self._require_enabled("SERVO")
        sent = self.clock()
        deadline = sent + ttl
        if target is not None:
            cmd = ServoTarget(arm, target, rotation, speed, deadline, sent, wrist=wrist_q)
        if arm in self.servo.busy_arms():
            raise RobotError(ErrorCode.STATE, f"SERVO: arm {arm} is running a motion; HALT it "
                             "or wait for its DONE")
        try:
            if cmd is not None:
                self.servo.validate_servo(cmd)
        except JogError as e:
            raise RobotError(ErrorCode.LIMIT, f"SERVO: {e}") from None
        def apply() -> None:
            if cmd is not None:  # first: it checks all that set_grip would
                self.servo.set_servo(cmd)
            if fingers is not None:
                self.servo.set_grip(arm, fingers, deadline)

        self._start_streamed("SERVO", apply)
        return clamped, wrist_err

    def halt(self, arm: str | None = None) -> None:
        """Category 2 stop: decelerate within the configured distance and hold, drives on
        (``arm``: that arm only). A plan being planned when HALT comes is void
        (:meth:`run_plan` refuses it). An unknown ``arm`` halts every arm, then raises
        RobotError(BAD_ARG)."""
        known = arm is None or arm in self.config.arms
        with self._lock:
            self._epoch += 1
            self.servo.halt(arm if known else None)
            self._halting = self.servo.is_moving()
        if not known:
            raise RobotError(ErrorCode.BAD_ARG, f"HALT: unknown arm {arm!r} (this robot has "
                             f"{'|'.join(self.arm_names)}); every arm halted")

    def stop(self) -> None:
        """Category 0 stop: "disable voltage" to every drive, sent from this thread, now.

        Returns once the frames are sent, without waiting for the drives
        (:meth:`wait_disabled` does). A plan being planned is void, an ENABLE in progress
        fails. Raises RobotError(INTERNAL) if the bus could not send to every drive.
        """
        error: DriveError | None = None
        try:
            self.bus.disable_all()
        except DriveError as e:
            error = e
        with self._lock:
            self._epoch += 1
            self._stops += 1
            self._enabled = False
            self.servo.halt()
            self._halting = False
        if error is not None:
            raise RobotError(ErrorCode.INTERNAL, f"STOP: {error}")

    def wait_disabled(self, timeout: float) -> list[str]:
        """Block up to ``timeout`` s until every drive reports a disabled state.

        Returns the drives that did not, as ``"node N (joint) reports STATE"`` (empty:
        all off). Any thread; call it off the event loop.
        """
        if self.bus.wait_all_disabled(timeout):
            return []
        return [f"node {node} ({self._joint_of_node.get(node, '?')}) reports {state.name}"
                for node, state in zip(self.bus.node_ids, self.bus.states(), strict=True)
                if state not in DISABLED_STATES]

    def enable(self) -> None:
        """Switch the drives on (fault reset first); blocking, call it off the event loop.

        A STOP that arrives meanwhile wins: the drives stay off and this raises.
        """
        with self._lock:
            stops = self._stops
        try:
            self.bus.enable(timeout=self.enable_timeout)
        except DriveError as e:
            raise RobotError(ErrorCode.STATE, f"ENABLE failed: {e}") from None
        with self._lock:
            if stops != self._stops:  # a STOP between the bus' enable and here
                raise RobotError(ErrorCode.STATE, "ENABLE aborted: a STOP came in meanwhile")
            self.servo.reset(self.bus.actual_positions())
            self._fault = None
            self._halting = False
            self._enabled = True

    def set_speed(self, value: float) -> None:
        with self._lock:
            self.servo.override = value

    def define_frame(self, name: str, pose: tuple[float, ...]) -> None:
        """Define (or redefine) a user frame: origin (m) and orientation in the base frame."""
        self.frames[name] = (quat_xyzw_to_matrix(pose[3:7]), np.asarray(pose[:3], dtype=float))

    # --- coordinated motions (MOVE, GRIP, task primitives) -------------------------

    def plan(self, req: p.Request) -> MotionPlan:
        """Plan a MOVE, GRIP or primitive from where the robot holds; RobotError if it cannot.

        Blocking (IK along the whole path): call it off the event loop. Nothing moves.
        A plan longer than :data:`MAX_MOTION_S` is refused (LIMIT): it would not happen.
        """
        plan = self._plan(req)
        if not plan.duration <= MAX_MOTION_S:
            raise RobotError(ErrorCode.LIMIT, f"{req.VERB}: would take {plan.duration:.4g} s at "
                             f"speed override {self.servo.override:g}; the limit is "
                             f"{MAX_MOTION_S:g} s (raise speed= or SPEED)")
        return plan

    def _plan(self, req: p.Request) -> MotionPlan:
        verb = req.VERB
        self._require_enabled(verb)
        if isinstance(req, (p.Move, p.Grip)) or (isinstance(req, p.Primitive) and req.arm):
            arm = req.arm
            if arm not in self.config.arms:
                raise RobotError(ErrorCode.BAD_ARG, f"{verb}: unknown arm {arm!r} (this robot "
                                 f"has {'|'.join(self.arm_names)})")
        with self._lock:
            if self.servo.is_moving():
                raise RobotError(ErrorCode.STATE, f"{verb}: the robot is moving; HALT or wait "
                                 "until it holds")
            q0 = self.servo.q_setpoint.copy()
            override = self.servo.override
        try:
            return motion.plan_request(self.model, q0, req, frames=self.frames,
                                       override=override)
        except motion.MotionError as e:
            raise RobotError(ErrorCode(e.code), f"{verb}: {e.reason}") from None

    @property
    def epoch(self) -> int:
        """Bumped by every STOP and HALT. Read it before :meth:`plan`, pass it to
        :meth:`run_plan`: a plan begun before a STOP or HALT is then refused."""
        return self._epoch

    def run_plan(self, plan: MotionPlan, seq: int | None, *, epoch: int | None = None) -> str:
        """Hand a plan to the servo loop; returns its motion id (events carry it).

        ``epoch``: :attr:`epoch` as read before planning; if a STOP or HALT came since,
        the plan is discarded (RobotError STATE) and nothing moves.
        """
        motion_id = str(next(self._motion_ids))
        with self._lock:
            if epoch is not None and epoch != self._epoch:
                raise RobotError(ErrorCode.STATE, f"{plan.name}: discarded: a STOP or HALT "
                                 "came while it was being planned; nothing moved")
            self._require_enabled(plan.name)
            if not np.array_equal(self.servo.q_setpoint, plan.q[0]):
                raise RobotError(ErrorCode.STATE, f"{plan.name}: the robot moved while it was "
                                 "being planned; send it again")
            try:
                self.servo.start_plan(plan, motion_id, self.clock())
            except JogError as e:
                raise RobotError(ErrorCode.STATE, f"{plan.name}: {e}") from None
            self._halting = False
            self._motion_seq[motion_id] = "-" if seq is None else str(seq)
            if plan.tcp.ndim == 3 and plan.tcp.shape[1]:
                self._motion_target[motion_id] = ",".join(f"{v:.4f}" for v in plan.tcp[-1, 0])
        self._wake.set()
        return motion_id

    def _require_enabled(self, verb: str) -> None:
        if self._fault is not None:
            raise RobotError(ErrorCode.STATE, f"{verb}: drive fault ({self._fault}); send ENABLE")
        if not self._enabled or not self.bus.all_enabled():
            raise RobotError(ErrorCode.STATE, f"{verb}: drives are disabled (STOP); send ENABLE")

    # --- reading ------------------------------------------------------------------

    @property
    def arm_names(self) -> tuple[str, ...]:
        return tuple(self.config.arms)

    @property
    def speed(self) -> float:
        return self.servo.override

    def is_moving(self) -> bool:
        return self.servo.is_moving()

    def is_jogging(self) -> bool:
        """An arm moves under a (hold-to-run) jog, as opposed to a bounded plan."""
        return self.servo.is_jogging()

    def snapshot(self) -> RobotSnapshot:
        """What STATE reports. Reused while nothing it depends on changed (no drive report,
        no servo tick, no command since): a flood of STATE costs a tuple compare each."""
        key = (self.bus.feedback_seq, self.servo.version, self._epoch, self._stops,
               self._enabled, self._fault, self._halting)
        cached = self._snapshot
        if cached is not None and cached[0] == key:
            return cached[1]
        snap = self._take_snapshot()
        self._snapshot = (key, snap)
        return snap

    def _take_snapshot(self) -> RobotSnapshot:
        q, states, faults = self.bus.report()  # one lock: STATE competes with the bus threads
        if self._fault is not None or faults:
            drives = "fault"
        elif all(s in DISABLED_STATES for s in states):
            drives = "disabled"
        elif not self._enabled:
            drives = "disabling"  # commanded off (STOP), not yet confirmed by every drive
        elif all(s is Cia402State.OPERATION_ENABLED for s in states):
            drives = "enabled"
        else:
            drives = "enabling"
        if self._fault is not None:
            mode = "fault"
        elif not self._enabled:
            mode = "stopped"
        elif self._halting and self.servo.is_moving():
            mode = "halting"
        elif self.servo.busy_arms():
            mode = "motion"
        elif self.servo.is_moving():
            mode = "jog"
        else:
            mode = "idle"
        arms = {}
        for name in self.arm_names:
            xyz, quat = self.model.tcp_pose_drive(q, name)
            arms[name] = ArmState(tcp=tuple(float(v) for v in (*xyz, *quat)),
                                  q=tuple(float(v) for v in q[self.model.arm_drive_indices(name)]))
        grippers = {name: tuple(float(v) for v in q[self.model.gripper_drive_indices(name)])
                    for name in self.config.grippers}
        return RobotSnapshot(mode=mode, drives=drives, speed=self.speed, arms=arms,
                             grippers=grippers)

    # --- servo thread -------------------------------------------------------------

    def add_observer(self, observer: TickObserver) -> None:
        """Let ``observer`` see every tick from now on (from the servo thread)."""
        self._observers = (*self._observers, observer)

    def remove_observer(self, observer: TickObserver) -> None:
        self._observers = tuple(o for o in self._observers if o is not observer)

    def _run(self) -> None:
        """The fixed-rate loop: one tick per slot ``t_k = t_0 + k T``; a wake pulls the
        next slot's tick forward (at most one slot ahead), the grid keeps its phase."""
        period = self.period
        clock = self.clock
        wake = self._wake
        next_slot = clock()
        woken = False
        while self._running:
            wake.clear()
            start = clock()
            start_ns = time.monotonic_ns()
            try:
                if self._withhold():
                    next_slot = self._next_slot(next_slot, period)
                    woken = False
                    continue
                started_moving = self._tick(start)
            except DriveError as e:  # the bus refuses frames: link to the drives down
                started_moving = False
                if self._fault is None:
                    log.warning("servo tick: %s; drives off", e)
                    self._fail(f"drive bus down: {e}", {"reason": "bus_down"})
            except Exception as e:  # never leave the robot moving on a bug
                started_moving = False
                if self._fault is None:
                    log.exception("servo tick failed; drives off")
                    self._fail(f"servo error: {type(e).__name__}: {e}",
                               {"reason": "servo_error"})
            cost = clock() - start
            if self._observers:
                tick = Tick(self.tick_count, start, cost, woken, started_moving, start_ns)
                for observer in self._observers:
                    observer.on_tick(tick)
            self.tick_count += 1
            next_slot += period  # the slot this tick took (its own, or the next one pulled in)
            delay = next_slot - clock()
            if delay < -period:  # overran by more than a tick: skip, do not burst
                next_slot = clock()
                woken = False
            elif delay <= 0:
                woken = False
            elif woken:
                # A woken tick took the next slot's place: wait out its slot undisturbed,
                # so wakes never run more than one slot ahead of the grid.
                time.sleep(delay)
                woken = False
            else:
                woken = wake.wait(delay)

    def _next_slot(self, next_slot: float, period: float) -> float:
        """After a withheld slot: wait for the next one (wakes do not pull it in: the
        drives are behind, a setpoint sooner would only queue)."""
        next_slot += period
        delay = next_slot - self.clock()
        if delay < -period:
            return self.clock()
        if delay > 0:
            time.sleep(delay)
        return next_slot

    def _withhold(self) -> bool:
        """True if this slot's tick is withheld: the drives have not answered the SYNC
        before last (:data:`SYNC_BACKLOG`). The servo does not step (motion stretches in
        time, as on an overrun) and no setpoint or SYNC is sent, so frames never queue
        towards drives that cannot keep up and the ones that reach them are current.
        Counted in :attr:`withheld_ticks`; withheld slots in a row add to the feedback
        lag that faults the robot (see :data:`FEEDBACK_LATE_S`)."""
        if self.bus.sync_backlog() < SYNC_BACKLOG:
            self._withheld_run = 0
            return False
        self._withheld_run += 1
        self.withheld_ticks += 1
        self._check_feedback()
        return True

    def _check_feedback(self) -> None:
        if self._enabled and self._fault is None:  # plain reads: stale by a tick at most
            late = self.bus.unanswered_syncs() + self._withheld_run
            if late > self._late_ticks:
                self._fail(f"drive feedback {late} servo periods late: the drives, or the link "
                           "to them, do not keep up", {"reason": "feedback_late",
                                                        "periods": str(late)})

    def _tick(self, now: float) -> bool:
        """One servo tick; True if its setpoint is the first to leave rest."""
        started_moving = False
        self._check_feedback()
        with self._lock:
            if self._enabled and self.bus.all_enabled():
                step = self.servo.step(now)
                self.bus.write_setpoints(step.q_setpoint)
                moving = step.moving
                events = step.events
                started_moving = moving and not self._was_moving
                self._was_moving = moving
                if self._halting and not moving:
                    self._halting = False  # the servo reports HALT_COMPLETE itself
            else:
                # Drives off (or coming up): hold the setpoint at what they report,
                # so enabling never makes a step. A plan that was running ends here.
                actual = self.bus.actual_positions()
                self.servo.reset(actual)
                self.bus.write_setpoints(actual)
                self._was_moving = False
                events = self.servo.drain_events()
        self.bus.sync()
        for ev in events:
            if ev.code in _MOTION_EVENTS:
                detail = dict(ev.detail)
                motion_id = detail.pop("tag", "?")
                seq = (self._motion_seq.pop(motion_id, "-") if ev.code != "PROGRESS"
                       else self._motion_seq.get(motion_id, "-"))
                target = (self._motion_target.pop(motion_id, None) if ev.code != "PROGRESS"
                          else self._motion_target.get(motion_id))
                if target is not None:
                    detail["target"] = target
                self.on_event(ev.code, {"seq": seq, "motion": motion_id, **detail})
            else:
                self.on_event("STATUS", {"code": ev.code, "arm": ev.arm, **ev.detail})
        return started_moving

    def _fail(self, fault: str, fields: dict[str, str]) -> None:
        """A fault: every drive off (bus first, no lock wait), the fault kept until ENABLE
        succeeds, and a FAULT event. Any thread."""
        try:
            self.bus.disable_all()
        except DriveError:
            pass  # the bus itself is gone: the drives' own comm-loss reaction stops them
        with self._lock:
            self._fault = fault
            self._enabled = False
            self._stops += 1
            self._epoch += 1
            self.servo.halt()
            self._halting = False
        self.on_event("FAULT", fields)

    def _on_node_lost(self, node: int) -> None:
        """Heartbeat consumer (bus monitor thread): a drive fell silent."""
        joint = self._joint_of_node.get(node, "?")
        self._fail(f"node {node} ({joint}) heartbeat lost: drive gone or bus down",
                   {"node": str(node), "joint": joint, "reason": "heartbeat_lost"})

    def _on_emcy(self, node: int, code: int, register: int, data: bytes) -> None:
        if code == 0:  # "error reset / no error"
            return
        self._fail(f"node {node} EMCY 0x{code:04X}",
                   {"node": str(node), "joint": self._joint_of_node.get(node, "?"),
                    "code": f"0x{code:04X}"})
