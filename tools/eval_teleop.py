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
   tool path from ``SUBSCRIBE state``; the lag that best aligns it with the target path
   (cross-correlation), the RMS error after removing it, and the highest tool speed
   against the cap (250 mm/s × override).

Goals (issue 11): static error <= 1 mm, tracking lag <= 50 ms, the cap never exceeded.
Frame -> first moving setpoint for streamed commands is what ``tools/bench_gesture_motion.py``
measures for JOG (the same wake-up path).

    python tools/eval_teleop.py              # UR10, K=10
    python tools/eval_teleop.py --quick      # K=3, one period: a smoke run
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time

import numpy as np

from gesture_bridge.control.teleop import paper_map
from gesture_bridge_cli.bench.campaign import (
    Conn,
    add_target_arguments,
    decoder_target,
    fields,
    reply_code,
)

PAPER_PALM_MM = (29.7574, 175.155, 40.302)
PAPER_REAL_M = (0.2498, 0.3629, 0.7573)
"""The paper's reached position for its worked example (§4)."""
RATE_HZ = 110.0


def tool(state: dict[str, str], arm: str) -> np.ndarray:
    return np.array([float(v) for v in state[f"{arm}.tcp"].split(",")])


def servo_line(arm: str, p: np.ndarray, quat: np.ndarray | None, ttl: float = 0.2) -> str:
    q = "" if quat is None else " " + " ".join(f"{v:.7f}" for v in quat)
    return f"SERVO arm={arm} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}{q} ttl={ttl:g}"


async def stream_until_settled(c: Conn, arm: str, target: np.ndarray, quat: np.ndarray,
                               timeout: float = 8.0) -> tuple[np.ndarray, str]:
    """Stream a fixed target at RATE_HZ until the reported tool stops moving; the tool and
    the first SERVO reply."""
    first = ""
    prev = None
    end = time.monotonic() + timeout
    line = servo_line(arm, target, quat)
    while time.monotonic() < end:
        reply = await c.request(line)
        first = first or reply
        if reply_code(reply) != "OK":
            raise RuntimeError(f"{line!r} -> {reply!r}")
        await asyncio.sleep(1.0 / RATE_HZ)
        now = tool(fields(await c.request("STATE")), arm)
        if prev is not None and np.linalg.norm(now[:3] - prev[:3]) < 2e-6:
            return now, first
        prev = now
    return prev, first


async def run(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    with decoder_target(args) as target:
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
        await c.ok(f"SUBSCRIBE state rate={args.state_rate:g}")
        c.events.clear()
        t0 = time.monotonic()
        sent: list[tuple[float, np.ndarray]] = []
        period = 4.0
        tick = 1.0 / RATE_HZ
        while (now := time.monotonic() - t0) < period * args.periods:
            w = 2 * np.pi * now / period
            goal = home[:3] + np.array([0.0, 0.06 * np.sin(w), 0.04 * np.sin(2 * w)])
            sent.append((time.monotonic(), goal))
            await c.request(servo_line(arm, goal, quat))  # pull: one outstanding at most
            await asyncio.sleep(max(0.0, t0 + (len(sent)) * tick - time.monotonic()))
        await c.ok("SUBSCRIBE state rate=0")
        path = [(ts, tool(fields(e), arm)[:3]) for ts, e in c.events if e.startswith("* STATE")]
        await c.ok("HALT")
        ts = np.array([s for s, _ in path])
        tp = np.array([p for _, p in path])
        tg = np.array([s for s, _ in sent])
        gp = np.array([g for _, g in sent])
        grid = np.arange(max(ts[0], tg[0]), min(ts[-1], tg[-1]), 0.002)
        tool_i = np.column_stack([np.interp(grid, ts, tp[:, k]) for k in range(3)])
        lags = np.arange(0, 0.3, 0.002)
        rms = []
        for lag in lags:
            goal_i = np.column_stack([np.interp(grid - lag, tg, gp[:, k]) for k in range(3)])
            rms.append(float(np.sqrt(np.mean(np.sum((tool_i - goal_i) ** 2, axis=1)))))
        best = int(np.argmin(rms))
        # speed over 50 ms windows of the interpolated path (events arrive in bursts)
        k = 25
        speeds = np.linalg.norm(tool_i[k:] - tool_i[:-k], axis=1) / (k * 0.002)
        cap = 0.25 * args.override
        print(f"\n3. figure-eight 0.12 x 0.08 m, {period:g} s period, {len(sent)} SERVO, "
              f"{len(path)} STATE samples")
        print(f"   tracking lag         {lags[best] * 1e3:6.1f} ms   goal <= 50 ms "
              "(paper: response <= 100 ms)")
        print(f"   RMS error at that lag {rms[best] * 1e3:6.2f} mm (at lag 0: "
              f"{rms[0] * 1e3:.2f} mm)")
        print(f"   tool speed           max {speeds.max() * 1e3:.0f} mm/s over 50 ms of the "
              f"reported path; cap {cap * 1e3:.0f} mm/s")
        await c.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_target_arguments(ap, default_robot="ur10")
    ap.add_argument("--arm", help="the arm to teleoperate (default: the robot's first)")
    ap.add_argument("--targets", type=int, default=10, help="random targets (default 10)")
    ap.add_argument("--periods", type=float, default=2.0, help="figure-eight periods")
    ap.add_argument("--override", type=float, default=1.0, help="SPEED override (default 1)")
    ap.add_argument("--state-rate", type=float, default=25.0,
                    help="SUBSCRIBE state rate for the tool path (Hz, default 25: at 50-100 "
                         "Hz the measured lag on this VM varies from 30 to 180 ms, while "
                         "the servo itself tracks within 24 ms; not understood yet)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="3 targets, one period")
    args = ap.parse_args(argv)
    if args.quick:
        args.targets, args.periods = 3, 1.0
    return asyncio.run(run(args))


if __name__ == "__main__":
    sys.exit(main())
