"""The Leap/UR10 paper's §4 experiment in simulation, over SERVO, with the figures it should
have reported.

A decoder (``--robot ur10``, the paper's robot, by default) runs in its own process; this
client maps palm positions with :mod:`gesture_bridge.control.teleop` and streams ``SERVO`` at the
Leap's ~110 Hz, pull-style (at most one request outstanding), as the teleop mode will:

1. **Static error on the paper's worked example**: palm (29.7574, 175.155, 40.302) mm →
   eq. 16-18 → target; stream it until the tool settles; the Euclidean error between mapped
   target and the tool the drives report (mm, and % of the reach), beside the paper's own
   "open-loop error" metric ``(|real| − |theory|)/|theory|`` (its 4.65 %, whose Euclidean
   error is 166 mm).
2. **Static error on K random reachable targets** (a box in front of the robot): p50, max.
3. **Tracking**: a figure-eight (0.12 × 0.08 m, 4 s period) streamed for 2 periods; the
   tool path from the drives' TPDO1s, timed on their bus where they answer
   (:class:`gesture_bridge_cli.bench.tool_path.TpdoPath`; a decoder started here runs its
   drives in a process of their own, over gblink); the lag that best aligns it with the
   target path (cross-correlation), the RMS error after removing it, and the highest tool
   speed against the cap (250 mm/s × override). Beside it, the lag against the tool path
   of ``SUBSCRIBE state`` timed as this client reads it: on a loaded host that one also
   holds the client's own delays (and bunched events make speeds above the cap appear).

4. **Frame -> first moving setpoint** (``--engagements N``): the real controller
   (``vocabularies/teleop.yaml``, the paper's filter) on a scripted hand that clutches,
   moves and lets go N times; each engagement's first SERVO (kind ``motion``) starts the arm
   from rest. Measured as ``tools/bench_gesture_motion.py`` measures a JOG, with the same
   parts (:class:`gesture_bridge_cli.bench.rig.DecoderRig`: the decoder in its process,
   the drives in theirs; :class:`~gesture_bridge_cli.bench.bus.SetpointProbe` on the bus;
   :func:`~gesture_bridge_cli.bench.gesture_motion.analyse`): from the arrival of the hand
   frame that made the SERVO to the bus stamp of the arm's first moving RPDO1, split at
   the link's write and its read of the OK. Goal p99 <= 5 ms (paper: response <= 100 ms).

Goals (issue 11): static error <= 1 mm, tracking lag <= 50 ms, the cap never exceeded,
frame -> first moving setpoint p99 <= 5 ms.

    python tools/eval_teleop.py              # UR10, K=10
    python tools/eval_teleop.py --quick      # K=3, one period: a smoke run
    python tools/eval_teleop.py --plot out/  # also out/teleop_paths.png
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gesture_bridge.control.teleop import paper_map
from gesture_bridge_cli.bench.campaign import (
    Conn,
    add_target_arguments,
    decoder_target,
    fields,
    reply_code,
)

ROOT = Path(__file__).resolve().parents[1]
TELEOP_VOCABULARY = ROOT / "vocabularies" / "teleop.yaml"
GOAL_FIRST_SETPOINT_MS = 5.0
PAPER_PALM_MM = (29.7574, 175.155, 40.302)
PAPER_REAL_M = (0.2498, 0.3629, 0.7573)
"""The paper's reached position for its worked example (§4)."""
RATE_HZ = 110.0


def tool(state: dict[str, str], arm: str) -> np.ndarray:
    return np.array([float(v) for v in state[f"{arm}.tcp"].split(",")])


def servo_line(arm: str, p: np.ndarray, quat: np.ndarray | None, ttl: float = 0.2) -> str:
    q = "" if quat is None else " " + " ".join(f"{v:.7f}" for v in quat)
    return f"SERVO arm={arm} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}{q} ttl={ttl:g}"


MAX_FAULTS = 3
FAULTS = [0]
"""Drive faults met (and enabled again) so far, at most MAX_FAULTS."""
SETTLE_S = 0.3
"""The tool has settled when it moved less than 2 µm over this long (a loaded decoder may
take a while to start moving: one still reading is not settled)."""


async def stream_until_settled(c: Conn, arm: str, target: np.ndarray, quat: np.ndarray,
                               timeout: float = 8.0) -> tuple[np.ndarray, str]:
    """Stream a fixed target at RATE_HZ until the reported tool has stayed still for
    :data:`SETTLE_S`; the tool and the first SERVO reply."""
    first = ""
    end = time.monotonic() + timeout
    line = servo_line(arm, target, quat)
    still_since, prev, now = None, None, None
    while time.monotonic() < end:
        reply = await c.request(line)
        first = first or reply
        if reply_code(reply) == "STATE" and "drive fault" in reply and FAULTS[0] < MAX_FAULTS:
            # a loaded host can starve the drive process past its heartbeat timeout: the
            # decoder faults and switches the drives off; enable again and start over
            FAULTS[0] += 1
            print(f"   ({reply.split(' ', 3)[-1]}: ENABLE and again)", flush=True)
            await c.ok("ENABLE", timeout=30.0)
            still_since, prev = None, None
            continue
        if reply_code(reply) != "OK":
            raise RuntimeError(f"{line!r} -> {reply!r}")
        await asyncio.sleep(1.0 / RATE_HZ)
        now = tool(fields(await c.request("STATE")), arm)
        t = time.monotonic()
        if prev is None or np.linalg.norm(now[:3] - prev[:3]) >= 2e-6:
            prev, still_since = now, t
        elif t - still_since >= SETTLE_S:
            return now, first
    return now, first


async def run(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    # the drives in a process of their own (as deployed): in the decoder's, they share its
    # interpreter lock with the thread that answers SERVO, and pull-style streams slow down
    rt = ["--rt-priority", str(args.rt_priority)] if args.rt_priority else []
    with decoder_target(args, extra=["--drives", "process", *rt]) as target:
        c = await Conn.open(target.host, target.port)
        await c.ok(target.hello("control"))
        await c.ok(f"SPEED {args.override:g}")
        st = fields(await c.request("STATE"))
        arm = args.arm or next(k[:-4] for k in st if k.endswith(".tcp"))
        home = tool(st, arm)
        quat = home[3:]
        print(f"eval_teleop: {args.robot} arm {arm}, SERVO at {RATE_HZ:g} Hz, override "
              f"{args.override:g}")

        # 1. the paper's worked example
        goal = paper_map().position(np.array(PAPER_PALM_MM))
        reached, first = await stream_until_settled(c, arm, goal, quat)
        err = float(np.linalg.norm(reached[:3] - goal))
        reach = float(np.linalg.norm(goal))
        paper_real = np.array(PAPER_REAL_M)
        paper_metric = (np.linalg.norm(reached[:3]) - reach) / reach
        print("\n1. paper's worked example, palm (29.7574, 175.155, 40.302) mm")
        print(f"   mapped target        {np.round(goal, 4)} m   (SERVO reply: {first})")
        print(f"   reached (drives)     {np.round(reached[:3], 4)} m")
        print(f"   Euclidean error      {err * 1e3:8.3f} mm ({100 * err / reach:.3f} % of "
              f"|target|)   goal <= 1 mm   paper: "
              f"{np.linalg.norm(paper_real - goal) * 1e3:.1f} mm")
        print(f"   paper's metric       {100 * paper_metric:8.4f} %   paper: 4.65 % "
              "((|real| - |theory|) / |theory|, blind to direction)")

        # 2. random reachable targets around home
        errors = []
        for _ in range(args.targets):
            goal = home[:3] + rng.uniform(-1, 1, 3) * np.array([0.15, 0.2, 0.12])
            reached, _ = await stream_until_settled(c, arm, goal, quat)
            errors.append(float(np.linalg.norm(reached[:3] - goal)))
        print(f"\n2. {args.targets} random targets within 0.15 x 0.2 x 0.12 m of home")
        print(f"   Euclidean error      p50 {np.median(errors) * 1e3:.3f} mm, max "
              f"{max(errors) * 1e3:.3f} mm   goal <= 1 mm")

        # 3. a figure-eight, streamed
        await stream_until_settled(c, arm, home[:3], quat)
        probe = _BusPath(target, args.robot, arm)
        await c.ok(f"SUBSCRIBE state rate={args.state_rate:g}")
        c.events.clear()
        t0 = time.monotonic()
        sent: list[tuple[float, np.ndarray]] = []
        refused: list[str] = []
        period = 4.0
        tick = 1.0 / RATE_HZ
        while (now := time.monotonic() - t0) < period * args.periods:
            w = 2 * np.pi * now / period
            goal = home[:3] + np.array([0.0, 0.06 * np.sin(w), 0.04 * np.sin(2 * w)])
            sent.append((time.monotonic(), goal))
            reply = await c.request(servo_line(arm, goal, quat))  # pull: one outstanding
            if reply_code(reply) != "OK":
                refused.append(reply)
            # the next slot after the reply: slots that passed meanwhile are skipped, as a
            # sensor's frames are (pull-style sends the newest), never made up in a burst
            k = max(len(sent), int(np.ceil((time.monotonic() - t0) / tick)))
            await asyncio.sleep(max(0.0, t0 + k * tick - time.monotonic()))
        await c.ok("SUBSCRIBE state rate=0")
        path = [(ts, tool(fields(e), arm)[:3]) for ts, e in c.events if e.startswith("* STATE")]
        await c.ok("HALT")
        bus_t, bus_p = probe.close()
        tg = np.array([s for s, _ in sent])
        gp = np.array([g for _, g in sent])
        lags = np.arange(0, 0.3, 0.002)

        def best_lag(ts: np.ndarray, tp: np.ndarray) -> tuple[np.ndarray, list[float], int]:
            grid = np.arange(max(ts[0], tg[0]), min(ts[-1], tg[-1]), 0.002)
            tool_i = np.column_stack([np.interp(grid, ts, tp[:, k]) for k in range(3)])
            rms = []
            for lag in lags:
                goal_i = np.column_stack([np.interp(grid - lag, tg, gp[:, k]) for k in range(3)])
                rms.append(float(np.sqrt(np.mean(np.sum((tool_i - goal_i) ** 2, axis=1)))))
            return tool_i, rms, int(np.argmin(rms))

        state_t = np.array([s for s, _ in path])
        state_p = np.array([p for _, p in path])
        state_lag = lags[best_lag(state_t, state_p)[2]]
        bus_ok = len(bus_t) > 10
        ts, tp = (bus_t, bus_p) if bus_ok else (state_t, state_p)
        tool_i, rms, best = best_lag(ts, tp)
        # speed over 50 ms windows of the interpolated path (events arrive in bursts)
        k = 25
        speeds = np.linalg.norm(tool_i[k:] - tool_i[:-k], axis=1) / (k * 0.002)
        cap = 0.25 * args.override
        span = tg[-1] - tg[0]
        print(f"\n3. figure-eight 0.12 x 0.08 m, {period:g} s period, {len(sent)} SERVO "
              f"({(len(sent) - 1) / span:.0f} Hz of {RATE_HZ:g}), {len(bus_t)} tool samples "
              f"from the drives' TPDOs, {len(path)} STATE samples")
        print(f"   tracking lag         {lags[best] * 1e3:6.1f} ms   goal <= 50 ms "
              f"(paper: response <= 100 ms); the tool path "
              + ("timed on the drives' bus" if bus_ok else "from STATE as read (no bus)")
              + f"; from STATE as this client reads it: {state_lag * 1e3:.0f} ms")
        if refused:
            print(f"   NOTE: {len(refused)} SERVO refused, the first: {refused[0]} (the figures "
                  "below include the arm standing still since)")
        print(f"   RMS error at that lag {rms[best] * 1e3:6.2f} mm (at lag 0: "
              f"{rms[0] * 1e3:.2f} mm)")
        print(f"   tool speed           max {speeds.max() * 1e3:.0f} mm/s over 50 ms of the "
              f"reported path; cap {cap * 1e3:.0f} mm/s")
        if args.plot:
            from gesture_bridge_cli.present import PlotError, paths

            t_rel = (tg - tg[0], ts - tg[0])
            try:
                out = paths(Path(args.plot) / "teleop_paths.png", [
                    ("=the figure-eight, base y-z plane", "y (mm)", "z (mm)", {
                        "target (SERVO)": (gp[:, 1] * 1e3, gp[:, 2] * 1e3),
                        ("tool (drives' TPDOs)" if bus_ok else "tool (STATE)"):
                            (tp[:, 1] * 1e3, tp[:, 2] * 1e3)}),
                    ("y over time", "s", "y (mm)", {
                        "target": (t_rel[0], gp[:, 1] * 1e3),
                        "tool": (t_rel[1], tp[:, 1] * 1e3)}),
                    ("z over time", "s", "z (mm)", {
                        "target": (t_rel[0], gp[:, 2] * 1e3),
                        "tool": (t_rel[1], tp[:, 2] * 1e3)})],
                    title=f"{args.robot}: target vs tool, lag {lags[best] * 1e3:.0f} ms, RMS "
                          f"{rms[best] * 1e3:.1f} mm at it")
                print(f"   plot                 {out}")
            except PlotError as e:
                print(f"   plot                 not written: {e}")
        await c.close()
    return 0


class _BusPath:
    """The tool path from the drives' TPDO1s, timed on their bus
    (:class:`gesture_bridge_cli.bench.tool_path.TpdoPath`), when the decoder was started
    here with its drives on gblink; else :meth:`close` returns nothing."""

    def __init__(self, target, robot: str, arm: str) -> None:
        import can

        from decoder.can.link import open_bus
        from decoder.kinematics import RobotModel
        from decoder.robot_config import load_robot_config
        from gesture_bridge_cli.bench.bus import ClockMap
        from gesture_bridge_cli.bench.tool_path import TpdoPath, gblink_channel

        self.path = self.bus = self.notifier = None
        chan = gblink_channel(target.decoder.banner) if target.decoder is not None else None
        if chan is None:
            return
        self.model, self.arm = RobotModel(load_robot_config(robot)), arm
        nodes = [int(self.model.node_ids[i]) for i in self.model.arm_drive_indices(arm)]
        self.path = TpdoPath(nodes, ClockMap.measure())
        self.bus = open_bus(*chan, can_filters=[{"can_id": a, "can_mask": 0x7FF,
                                                 "extended": False}
                                                for a in self.path.arbitration_ids])
        self.notifier = can.Notifier(self.bus, [self.path], timeout=0.1)

    def close(self) -> tuple[np.ndarray, np.ndarray]:
        """(times s on the monotonic clock, tool positions (K, 3))."""
        if self.path is None:
            return np.zeros(0), np.zeros((0, 3))
        self.notifier.stop(timeout=2.0)
        self.bus.shutdown()
        t, xyz = self.path.tool_positions(self.model, self.arm)
        return t / 1e9, xyz


def engagements_script(n: int, seed: int) -> str:
    """A performer script: the hand clutches, moves and lets go ``n`` times."""
    steps = ["  - gesture: idle, for: 0.6s, modality: hand"]
    for _ in range(n):
        steps += ["  - gesture: clutch, for: 0.5s", "  - gesture: figure_eight, for: 0.6s",
                  "  - gesture: unclutch, for: 0.5s"]
    return (f"description: eval_teleop, {n} engagements\n"
            f"performer: {{seed: {seed}, hand: right, sensors: [hand]}}\nsteps:\n"
            + "\n".join(steps) + "\n")


def first_setpoint(robot: str, engagements: int, seed: int,
                   rt_priority: int = 0) -> tuple[list[str], bool | None]:
    """Section 4 (module docstring): the lines to print and whether the goal is met."""
    import can

    from decoder.can import frames
    from gesture_bridge.controller import ControllerDaemon, ControllerOptions
    from gesture_bridge.evaluation.stats import Summary
    from gesture_bridge_cli.bench.bus import ClockMap, SetpointProbe
    from gesture_bridge_cli.bench.gesture_motion import (
        MotionCommand,
        analyse,
        arm_nodes,
        command_arm,
        ok_read_stamps,
        written_stamps,
    )
    from gesture_bridge_cli.bench.rig import DecoderRig
    from gesture_bridge_cli.present import table

    rig = DecoderRig(robot, "process", rt_priority=rt_priority)
    bus = notifier = None
    try:
        arm = rig.arm_names[0]
        clock = ClockMap.measure()
        probe = SetpointProbe(rig.node_ids, clock)
        nodes = arm_nodes(arm, rig.model.arm_drive_indices, rig.arm_names)
        bus = rig.open_bus([frames.COB_RPDO1 + rig.node_ids[i] for i in sorted(nodes)]
                           + [frames.COB_SYNC])
        notifier = can.Notifier(bus, [probe], timeout=0.1)
        with tempfile.TemporaryDirectory(prefix="eval-teleop-") as tmp:
            script = Path(tmp) / "engagements.yaml"
            script.write_text(engagements_script(engagements, seed))
            ctl = ControllerDaemon(ControllerOptions(
                vocabularies=[str(TELEOP_VOCABULARY)], source=f"synthetic:{script}",
                decoder=f"127.0.0.1:{rig.port}", arm=arm, filter="paper_leap_ur10",
                enable=True, linger=0.5), out=lambda line: None)
            report = asyncio.run(ctl.run())
        rts = list(ctl.link.rtts)
        commands = [MotionCommand("TELEOP", command_arm(rec.command.line),
                                  rec.command.origin_ns, w, bool(rec.ok), r)
                    for rec, w, r in zip(report.commands, written_stamps(report.commands, rts),
                                         ok_read_stamps(report.commands, rts), strict=True)
                    if rec.teleop and rec.command.kind == "motion"]
        a = analyse(commands, list(probe.transitions), lambda _arm: nodes)
    finally:
        if notifier is not None:
            notifier.stop(timeout=2.0)
        if bus is not None:
            bus.shutdown()
        rig.close()
    s = a.samples

    def row(name: str, values_ms: list[float]) -> list[object]:
        m = Summary.of(values_ms)
        return [name, m.n, f"{m.p50:.3f}", f"{m.p99:.3f}", f"{m.max:.3f}"]

    total = Summary.of([x.total_ms for x in s])
    ok = [x for x in s if x.ok_read_ns is not None]
    rows = [row("frame arrival -> first moving RPDO1 (bus stamp)", [x.total_ms for x in s]),
            row("  controller: frame arrival -> SERVO written",
                [(x.written_ns - x.origin_ns) / 1e6 for x in s]),
            row("  decoder: SERVO written -> first moving RPDO1",
                [(x.moved_ns - x.written_ns) / 1e6 for x in s]),
            row("    SERVO written -> its OK read by the link",
                [(x.ok_read_ns - x.written_ns) / 1e6 for x in ok]),
            row("    OK read -> first moving RPDO1 (<0: moved first)",
                [(x.moved_ns - x.ok_read_ns) / 1e6 for x in ok])]
    met = bool(total.p99 <= GOAL_FIRST_SETPOINT_MS) if total.n else None
    lines = [f"\n4. frame -> first moving setpoint, {engagements} engagements of the scripted "
             f"hand ({robot}, decoder and drives in processes of their own; {len(commands)} "
             f"first SERVOs, {a.refused} refused, {a.not_at_rest} arm not at rest, "
             f"{a.no_motion} no motion seen)",
             *("   " + line for line in table(["ms", "n", "p50", "p99", "max"], rows)),
             f"   goal p99 <= {GOAL_FIRST_SETPOINT_MS:g} ms: "
             f"{'-' if met is None else 'yes' if met else 'no'} (paper: response <= 100 ms)"]
    return lines, met


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_target_arguments(ap, default_robot="ur10")
    ap.add_argument("--arm", help="the arm to teleoperate (default: the robot's first)")
    ap.add_argument("--targets", type=int, default=10, help="random targets (default 10)")
    ap.add_argument("--periods", type=float, default=2.0, help="figure-eight periods")
    ap.add_argument("--override", type=float, default=1.0, help="SPEED override (default 1)")
    ap.add_argument("--state-rate", type=float, default=25.0,
                    help="SUBSCRIBE state rate of the second tool path, timed as read "
                         "(Hz, default 25)")
    ap.add_argument("--engagements", type=int, default=40,
                    help="frame -> first moving setpoint: clutch engagements of the scripted "
                         "hand (default 40; 0: skip)")
    ap.add_argument("--plot", metavar="DIR",
                    help="write teleop_paths.png there: the figure-eight's target and tool "
                         "paths (needs the plots extra, matplotlib)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="the decoders started here and their drives under SCHED_FIFO at "
                         "priority N, as `gesture-bridge decoder --rt-priority N` (this "
                         "tool's controller and clients stay normal); default 0: off")
    ap.add_argument("--quick", action="store_true",
                    help="3 targets, one period, 4 engagements")
    args = ap.parse_args(argv)
    if args.quick:
        args.targets, args.periods = 3, 1.0
        args.engagements = min(args.engagements, 4)
    if args.engagements < 0:
        ap.error(f"--engagements must be >= 0, got {args.engagements}")
    rc = asyncio.run(run(args))
    if args.engagements and not args.connect:
        lines, _ = first_setpoint(args.robot, args.engagements, args.seed, args.rt_priority)
        print("\n".join(lines), flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
