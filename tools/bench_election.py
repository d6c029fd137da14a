"""Election latency across hosts: reach → the robot reached for is selected, p50/p99.

``python tools/bench_election.py [--agents 3] [--elections 100] [--hosts auto|netns|loopback]``

Starts one member process per robot, each on its own host (a network namespace of
:class:`gesture_bridge_cli.cell_testbed.NetnsCell` where root allows, else loopback),
each a real :class:`~gesture_bridge.cell.election.CellAgent` on a real
:class:`~gesture_bridge.cell.fabric.CellFabric` (Zenoh, TCP across the bed's switch).
Every member reads the same schedule: at monotonic instant ``T_k`` (one clock for every
namespace of the machine) the person reaches towards robot ``k mod n``: that member
recognizes the reach (score 0.1 m) and every member sees the skeleton (the others score
0.5 m). Each member prints when it decided; the figure is the winner's
``selected`` instant minus ``T_k`` (the election's whole life: the opener's ballot out,
every ballot back, the decision), and when the last member decided. No sensors, no
recognizers, no decoders: the fabric and the election alone (goal: p99 ≤ 50 ms).

The machine this runs on is shared and loaded: wall-clock figures include the
scheduler's delays; the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

from gesture_bridge.cell.election import CellAgent, ElectionConfig
from gesture_bridge.cell.fabric import CellFabric, FabricConfig
from gesture_bridge_cli.cell_testbed import NetnsCell, namespaces_unavailable

GOAL_P99 = 0.050
PERIOD = 0.4
"""Seconds between reaches (the members join an own reach within 0.2 s to a running one)."""


def _config() -> ElectionConfig:
    return ElectionConfig(join_within=0.2)


async def _member(args: argparse.Namespace) -> None:
    schedule = json.loads(Path(args.schedule).read_text())
    roster = schedule["roster"]
    loop = asyncio.get_running_loop()
    agent = CellAgent(args.name, roster, random.getrandbits(62), time.monotonic(), _config())
    decided_keys: set = set()

    def pump() -> None:
        now = time.monotonic()
        for msg in agent.outbox:
            fabric.publish(msg)
        agent.outbox.clear()
        for cue in agent.cues:
            if cue.cue in ("selected", "not me", "unsure") and cue.key not in decided_keys:
                decided_keys.add(cue.key)
                print(json.dumps({"robot": args.name, "cue": cue.cue, "t": now,
                                  "key": list(cue.key) if cue.key else None}), flush=True)
        agent.cues.clear()

    def on_message(msg) -> None:
        agent.on_message(msg, time.monotonic())
        pump()

    fabric = CellFabric(FabricConfig(schedule["cell"], args.name, connect=tuple(args.connect),
                                     listen=(args.listen,)), on_message=on_message)
    fabric.open(loop)

    async def ticker() -> None:
        while True:
            agent.tick(time.monotonic())
            pump()
            await asyncio.sleep(min(max(agent.next_deadline() - time.monotonic(), 0.001),
                                    0.02))

    tick = asyncio.create_task(ticker())
    print(json.dumps({"robot": args.name, "ready": time.monotonic()}), flush=True)
    for k, t in enumerate(schedule["times"]):
        target = roster[k % len(roster)]
        while (delay := t - time.monotonic()) > 0:
            await asyncio.sleep(min(delay, 0.05) if delay > 0.002 else 0)
        if args.name == target:
            agent.on_skeleton(time.monotonic(), 0.1)
            agent.on_reach(time.monotonic(), 0.1)
        else:
            agent.on_skeleton(time.monotonic(), 0.5)
        pump()
    await asyncio.sleep(1.0)
    tick.cancel()
    fabric.close()


def measure(agents: int = 3, elections: int = 100, hosts: str = "auto",
            lead: float | None = None) -> dict:
    """Run the bench; return its figures (and print nothing)."""
    why = namespaces_unavailable()
    use_ns = hosts == "netns" or (hosts == "auto" and why is None)
    if use_ns and why is not None:
        raise SystemExit(f"--hosts netns: {why}")
    roster = [f"r{i + 1}" for i in range(agents)]
    cell = NetnsCell(agents).open() if use_ns else None
    procs: list[subprocess.Popen] = []
    work = Path(os.environ.get("TMPDIR", "/tmp")) / f"gb-bench-election-{os.getpid()}"
    work.mkdir(parents=True, exist_ok=True)
    try:
        if cell is not None:
            eps = [f"tcp/{cell.ip(k)}:7447" for k in range(1, agents + 1)]
        else:
            eps = []
            for _ in roster:
                with socket.socket() as s:
                    s.bind(("127.0.0.1", 0))
                    eps.append(f"tcp/127.0.0.1:{s.getsockname()[1]}")
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
        start = time.monotonic() + (lead if lead is not None else min(40.0, max(5.0,
                                                                              3.0 * load)))
        times = [start + k * PERIOD for k in range(elections)]
        sched = work / "schedule.json"
        sched.write_text(json.dumps({"cell": f"bench{os.getpid()}", "roster": roster,
                                     "times": times}))
        for k, name in enumerate(roster, 1):
            argv = [sys.executable, __file__, "member", "--name", name, "--schedule",
                    str(sched), "--listen", eps[k - 1]]
            for j, ep in enumerate(eps, 1):
                if j != k:
                    argv += ["--connect", ep]
            if cell is not None:
                argv = cell.command(k, argv)
            procs.append(subprocess.Popen(argv, stdout=subprocess.PIPE, text=True,
                                          stderr=subprocess.DEVNULL))
        outputs = [p.communicate(timeout=times[-1] - time.monotonic() + 120)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        if cell is not None:
            cell.close()
    rows = [json.loads(line) for out in outputs for line in out.splitlines() if line.strip()]
    ready = max((r["ready"] for r in rows if "ready" in r), default=float("inf"))
    selected, last = [], []
    wrong = missing = late_start = 0
    by_key: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("key"):
            by_key.setdefault(tuple(r["key"]), []).append(r)
    for k, t in enumerate(times):
        if t < ready:
            late_start += 1
            continue
        target = roster[k % agents]
        group = next((g for g in by_key.values()
                      if g and g[0]["key"][1] == target and t - 0.01 <= g[0]["t"] <= t + 1.0),
                     None)
        sel = [r for r in (group or []) if r["cue"] == "selected"]
        if not sel:
            missing += 1
            continue
        if sel[0]["robot"] != target or len(sel) > 1:
            wrong += 1
        selected.append(sel[0]["t"] - t)
        last.append(max(r["t"] for r in group) - t)

    def pct(xs: list[float], q: float) -> float:
        xs = sorted(xs)
        return xs[min(len(xs) - 1, int(q / 100 * len(xs)))] if xs else float("nan")

    return {"hosts": "netns" if cell is not None else "loopback", "agents": agents,
            "elections": elections, "measured": len(selected), "missing": missing,
            "wrong": wrong, "not_ready": late_start,
            "selected_p50": pct(selected, 50), "selected_p99": pct(selected, 99),
            "selected_max": max(selected, default=float("nan")),
            "selected_p90": pct(selected, 90),
            "over_goal": sum(x > GOAL_P99 for x in selected),
            "all_decided_p50": pct(last, 50), "all_decided_p99": pct(last, 99),
            "load": os.getloadavg()[0], "cores": os.cpu_count()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd")
    m = sub.add_parser("member")
    m.add_argument("--name", required=True)
    m.add_argument("--schedule", required=True)
    m.add_argument("--listen", required=True)
    m.add_argument("--connect", action="append", default=[])
    ap.add_argument("--agents", type=int, default=3)
    ap.add_argument("--elections", type=int, default=100)
    ap.add_argument("--hosts", choices=["auto", "netns", "loopback"], default="auto")
    args = ap.parse_args()
    if args.cmd == "member":
        asyncio.run(_member(args))
        return 0
    r = measure(args.agents, args.elections, args.hosts)
    print(f"election latency, {r['agents']} agents on {r['hosts']} hosts, "
          f"{r['measured']} of {r['elections']} elections measured "
          f"({r['missing']} without a selection, {r['wrong']} selected another robot, "
          f"{r['not_ready']} before every member was up); load {r['load']:.1f} on "
          f"{r['cores']} cores")
    print(f"  reach → selected:    p50 {r['selected_p50'] * 1e3:6.1f} ms  p90 "
          f"{r['selected_p90'] * 1e3:6.1f} ms  p99 "
          f"{r['selected_p99'] * 1e3:6.1f} ms  max {r['selected_max'] * 1e3:6.1f} ms "
          f"(goal p99 ≤ {GOAL_P99 * 1e3:.0f} ms: "
          f"{'met' if r['selected_p99'] <= GOAL_P99 else 'NOT met'}; "
          f"{r['over_goal']} over {GOAL_P99 * 1e3:.0f} ms)")
    print(f"  reach → all decided: p50 {r['all_decided_p50'] * 1e3:6.1f} ms  p99 "
          f"{r['all_decided_p99'] * 1e3:6.1f} ms")
    return 0 if r["selected_p99"] <= GOAL_P99 and not r["wrong"] else 1


if __name__ == "__main__":
    sys.exit(main())
