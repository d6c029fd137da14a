"""Cross-process CAN transports for the simulated drives, measured at the real load.

The load is the decoder's servo tick for a robot (Baxter: 18 drives at 500 Hz): every
period the master (:class:`decoder.can.master.DriveBus`, in this process) sends one
RPDO1 per drive and a SYNC, and waits until every drive has answered with its TPDO1;
the drives are the real :class:`decoder.can.drive_sim.SimulatedDriveRack`, built as
``gesture-bridge drives`` builds it (:func:`decoder.drives.build_rack`), in another
process. 37 frames per tick, 18 500 frames/s on the wire for Baxter, plus heartbeats.

Transports (python-can interfaces only; traffic stays on loopback or in a private
network namespace this tool creates):

- ``virtual``: python-can's in-process bus, master and drives in ONE process (today's
  mode, the reference; it cannot cross processes).
- ``gblink``: :mod:`decoder.can.link`, hosted by the drive process on 127.0.0.1 (the
  rack's own bus, no server thread); the master connects as a client; a tick's RPDOs
  cross in one write, the drives' answers to a SYNC in one write back.
- ``udp_multicast``: the whole measurement re-runs itself inside ``unshare -n`` (lo up,
  multicast on, a route for 239.0.0.0/8 on lo). Every socket on the group, the
  sender's own included, receives every datagram: each process reads all 37 frames of
  a tick, not just the ones addressed to it.
- ``remote``: python-can-remote (``can_remote``). The drive process hosts the
  websocket server on 127.0.0.1 over a virtual bus shared with its rack; the master
  connects as a client (``ws://127.0.0.1:PORT/``).
- ``remote-hub``: python-can-remote with the server in a third process (a hub on a
  virtual bus): master and drives are both clients, so either can restart alone.

Figures, per transport:

- ``feedback``: SYNC written by the master → the last of the drives' TPDO1 answers
  decoded by the master (what the servo thread waits for), µs, p50/p99/max.
- ``one-way m→d`` / ``d→m`` and ``probe rtt``: a probe frame (an extended id, which no
  node reads) stamped with ``time.monotonic_ns`` (one clock for every process on this
  host), sent by the master every 10th tick, echoed by a listener in the drive
  process; µs, p50/p99.
- ``cpu``: CPU time (user + system, from ``/proc/PID/stat``) per tick and per frame on
  the wire, of the master's process, the drive process and, for the hub, the hub;
  ``% core`` is CPU time over wall time.
- ``late``: ticks whose feedback was not complete when the next tick was due. The loop
  runs open, at the servo's fixed rate, as the servo thread does: a transport or drive
  process that cannot keep up shows here (and in a growing latency), not in a lower rate.

- ``receiver``: frames per second each bus receiver handles (the master's; the rack's
  one receiver for all its drives).
- ``--deployed``: the real decoder, ``--drives inproc`` and ``--drives process``, enabled
  and holding: its servo rate, the CPU share of each process, how often the drives'
  feedback lags the last SYNC.

The choice (decoder/drives.py), measured on the 2-core development VM with other work
sharing the cores. Earlier (load average 1.5-7, Baxter, 10 s each): python-can-remote
served by the drive process cost the decoder's process 1.2-1.3 ms of CPU per tick (32-35
µs/frame), against 1.9-2.4 ms for udp_multicast, where every process also reads its own
datagrams back (29-33 frames received per tick instead of 16-19), and 1.6-1.8 ms for
master and drives together in one process (virtual); the hub layout costs a third process
2.3-2.7 ms per tick. python-can-remote's server is pure Python (~150 µs of the drive
process's CPU per forwarded frame), so for Baxter (~18 500 frames/s while jogging) the
drive process fell behind once the cores were shared: frames queued in its receive
socket (STOP's included), the servo withheld ticks (240-330 Hz) and heartbeats were lost.
Now (``--transport gblink --transport remote --seconds 5``, Baxter holding, load average
12, one run after the other): gblink costs the drive process 316 µs of CPU per tick
(remote: 908) and the master's process 524 µs (remote: 817): a tick's RPDO1s cross in one
write, the drives' answers to a SYNC in one write back, and the drive process has no
server thread. Both need neither root nor a namespace around the decoder and its TCP
clients (udp_multicast does), and a restarted drive process serves the same address.
Where the kernel has vcan, SocketCAN moves frames in the kernel and is the choice.

Usage::

    .venv/bin/python tools/bench_can_transport.py            # every transport, 10 s each
    .venv/bin/python tools/bench_can_transport.py --seconds 3 --transport remote
    .venv/bin/python tools/bench_can_transport.py --transport virtual --transport remote \
        --deployed

``udp_multicast`` is skipped (with the reason) where ``unshare -n`` is not permitted.
Exit status 0 when every chosen transport was measured, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np

from decoder.can.master import DriveBus
from gesture_bridge_cli.bench.rig import cpu_seconds

TRANSPORTS = ("virtual", "gblink", "udp_multicast", "remote", "remote-hub")
PROBE_ID = 0x1FFFF0A0
"""Extended id of the probe frames (CANopen nodes use 11-bit ids: nobody else reads it)."""
ECHO_ID = 0x1FFFF0A1
MCAST_GROUP = "239.74.163.2"
_PROBE = struct.Struct("<II")
_NETNS_ENV = "GB_BENCH_IN_NETNS"
STOP_SAMPLES = 30


def ns32() -> int:
    return time.monotonic_ns() & 0xFFFFFFFF


def delta_us(later: int, earlier: int) -> float:
    return ((later - earlier) & 0xFFFFFFFF) / 1000.0


class ProbeEcho(can.Listener):
    """Drive-process side: stamp the one-way time of each probe and echo it at once."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.one_way_us: list[float] = []
        self.frames = 0
        """Frames this receiver got (the rack's one bus receiver sees the same)."""

    def on_message_received(self, msg: can.Message) -> None:
        self.frames += 1
        if not msg.is_extended_id or msg.arbitration_id != PROBE_ID:
            return
        now = ns32()
        sent, _ = _PROBE.unpack(msg.data)
        self.one_way_us.append(delta_us(now, sent))
        self.bus.send(can.Message(arbitration_id=ECHO_ID, is_extended_id=True,
                                  data=_PROBE.pack(sent, ns32())))


class ProbeReturn(can.Listener):
    """Master side: one-way drives→master and the probe's round trip."""

    def __init__(self) -> None:
        self.back_us: list[float] = []
        self.rtt_us: list[float] = []
        self.frames = 0
        """Frames the master's receiver got."""

    def on_message_received(self, msg: can.Message) -> None:
        self.frames += 1
        if not msg.is_extended_id or msg.arbitration_id != ECHO_ID:
            return
        now = ns32()
        sent, echoed = _PROBE.unpack(msg.data)
        self.back_us.append(delta_us(now, echoed))
        self.rtt_us.append(delta_us(now, sent))


# --- child processes -------------------------------------------------------------------

def child_main(args: argparse.Namespace) -> int:
    """``--child rack|rack-serve|hub``: run until stdin closes, then print JSON stats."""
    from decoder.drives import build_rack, serve_remote

    # The switch interval stays Python's, as in `gesture-bridge drives` (decoder/drives.py).
    server = None
    if args.child == "hub":
        server = serve_remote(args.virtual_channel)
        print(f"ready {server.server_port}", flush=True)
        sys.stdin.read()
        server.shutdown()
        print(json.dumps({}), flush=True)
        return 0
    if args.child == "rack-serve":
        server = serve_remote(args.virtual_channel)
        rack = build_rack(args.robot, "virtual", args.virtual_channel)
    elif args.interface == "gblink":  # the rack's own bus hosts the link
        rack = build_rack(args.robot, args.interface, args.channel, serve=True)
    else:
        rack = build_rack(args.robot, args.interface, args.channel)
    rack.start()
    assert rack._bus is not None and rack._notifier is not None
    echo = ProbeEcho(rack._bus)
    rack._notifier.add_listener(echo)  # a tool's probe beside the rack's own receiver
    print(f"ready {server.server_port if server else 0}", flush=True)
    for line in sys.stdin:  # "mark": zero the receive count (start of the measurement)
        echo.frames = 0
    rack.close()
    if server is not None:
        server.shutdown()
    print(json.dumps({"one_way_us": echo.one_way_us, "frames": echo.frames}), flush=True)
    return 0


class Child:
    def __init__(self, argv: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, __file__, *argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith("ready"):
            self.proc.kill()
            raise RuntimeError(f"child {argv} did not start: {line!r}")
        self.port = int(line.split()[1])

    @property
    def pid(self) -> int:
        return self.proc.pid

    def mark(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write("mark\n")
        self.proc.stdin.flush()

    def finish(self) -> dict:
        out, _ = self.proc.communicate("", timeout=30)
        return json.loads(out.strip().splitlines()[-1])


# --- the master side -------------------------------------------------------------------

def measure(transport: str, robot: str, seconds: float) -> dict:
    from decoder.drives import build_rack

    node_ids = [d.node_id for d in build_rack(robot, "virtual", "unused").drives.values()]
    rack = None
    children: list[tuple[str, Child]] = []
    if transport == "virtual":
        channel = f"bench-{uuid.uuid4().hex[:8]}"
        rack = build_rack(robot, "virtual", channel).start()
        bus = DriveBus(node_ids, "virtual", channel)
    elif transport == "gblink":
        from decoder.can.link import channel_for
        from decoder.drives import free_loopback_port

        channel = channel_for(free_loopback_port())
        drives = Child(["--child", "rack", "--robot", robot, "--interface", "gblink",
                        "--channel", channel])
        children.append(("drives", drives))
        bus = DriveBus(node_ids, "gblink", channel)
    elif transport == "udp_multicast":
        drives = Child(["--child", "rack", "--robot", robot, "--interface", "udp_multicast",
                        "--channel", MCAST_GROUP])
        children.append(("drives", drives))
        bus = DriveBus(node_ids, "udp_multicast", MCAST_GROUP)
    elif transport == "remote":
        drives = Child(["--child", "rack-serve", "--robot", robot,
                        "--virtual-channel", f"bench-{uuid.uuid4().hex[:8]}"])
        children.append(("drives", drives))
        bus = DriveBus(node_ids, "remote", f"ws://127.0.0.1:{drives.port}/")
    elif transport == "remote-hub":
        hub = Child(["--child", "hub", "--virtual-channel", f"bench-{uuid.uuid4().hex[:8]}"])
        children.append(("hub", hub))
        url = f"ws://127.0.0.1:{hub.port}/"
        drives = Child(["--child", "rack", "--robot", robot, "--interface", "remote",
                        "--channel", url])
        children.append(("drives", drives))
        bus = DriveBus(node_ids, "remote", url)
    else:
        raise ValueError(transport)
    back = ProbeReturn()
    echo = None
    try:
        bus.start(timeout=10.0)
        assert bus._notifier is not None and bus._bus is not None
        bus._notifier.add_listener(back)  # the tool's probe listener beside the master's
        if rack is not None:
            assert rack._bus is not None and rack._notifier is not None
            echo = ProbeEcho(rack._bus)
            rack._notifier.add_listener(echo)
        positions = bus.actual_positions()
        period = 0.002
        feedback_us: list[float] = []
        missed = 0
        ticks = 0
        # warm up 1 s, then measure
        for phase, duration in (("warm", 1.0), ("measure", seconds)):
            if phase == "measure":
                feedback_us.clear()
                missed = 0
                ticks = 0
                back.back_us.clear()
                back.rtt_us.clear()
                if echo is not None:
                    echo.one_way_us.clear()
                back.frames = 0
                if echo is not None:
                    echo.frames = 0
                for _, c in children:
                    c.mark()
                cpu0 = {name: cpu_seconds(c.pid) for name, c in children}
                cpu0["master"] = cpu_seconds(os.getpid())
                wall0 = time.monotonic()
            end = time.monotonic() + duration
            next_tick = time.monotonic()
            while time.monotonic() < end:
                bus.write_setpoints(positions)
                t0 = time.monotonic_ns()
                bus.sync()
                # Open loop, as the servo thread: the feedback must be in before the next
                # tick is due, else the tick counts as late (the drives fell behind).
                wait = max(0.0, next_tick + period - time.monotonic())
                if bus.wait_feedback(wait):
                    feedback_us.append((time.monotonic_ns() - t0) / 1000.0)
                else:
                    missed += 1
                ticks += 1
                if ticks % 10 == 0:
                    bus._bus.send(can.Message(arbitration_id=PROBE_ID, is_extended_id=True,
                                              data=_PROBE.pack(ns32(), 0)))
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -period:
                    next_tick = time.monotonic()
        wall = time.monotonic() - wall0
        cpu = {name: cpu_seconds(c.pid) - cpu0[name] for name, c in children}
        cpu["master"] = cpu_seconds(os.getpid()) - cpu0["master"]
        time.sleep(0.05)
    finally:
        bus.close()
        if rack is not None:
            rack.close()
    one_way: list[float] = list(echo.one_way_us) if echo is not None else []
    received = {"master": back.frames}
    if echo is not None:
        received["drives"] = echo.frames
    for name, c in reversed(children):  # the drives before the hub they are connected to
        stats = c.finish()
        if name == "drives":
            one_way = stats["one_way_us"]
            received["drives"] = stats["frames"]
    if rack is not None:  # one process: master and drives share the CPU figure
        cpu = {"master+drives": cpu.pop("master")}
    return {"transport": transport, "ticks": ticks, "wall": wall, "missed": missed,
            "frames_per_tick": 2 * len(node_ids) + 1, "feedback_us": feedback_us,
            "out_us": one_way, "back_us": back.back_us, "rtt_us": back.rtt_us, "cpu": cpu,
            "received": received}


def measure_deployed(mode: str, robot: str, seconds: float) -> dict:
    """The real decoder (``--drives inproc`` or ``process``), enabled and holding: its
    servo rate and the CPU share of each process, and how late the drives' feedback is
    (the drives' answers to the last SYNC, sampled every 50 ms)."""
    import asyncio

    from decoder.daemon import DecoderDaemon, DecoderOptions
    from decoder.robot import RobotError

    async def run() -> dict:
        d = DecoderDaemon(DecoderOptions(robot=robot, port=0, drives=mode))
        await d.start()
        try:
            pids = {"decoder": os.getpid()}
            if d.drive_process is not None and d.drive_process.pid is not None:
                pids["drives"] = d.drive_process.pid
            await asyncio.sleep(1.0)
            cpu0 = {k: cpu_seconds(p) for k, p in pids.items()}
            ticks0, t0 = d.robot.tick_count, time.monotonic()
            stale = 0
            samples = 0
            while time.monotonic() - t0 < seconds:
                await asyncio.sleep(0.05)
                samples += 1
                if not d.bus.wait_feedback(0.0):
                    stale += 1
            wall = time.monotonic() - t0
            result = {"mode": mode, "rate": (d.robot.tick_count - ticks0) / wall,
                      "cpu": {k: (cpu_seconds(p) - cpu0[k]) / wall for k, p in pids.items()},
                      "stale": stale / max(samples, 1), "lost": d.bus.lost_nodes(),
                      "transport": f"{d.interface}:{d.channel}"}
            stops: list[float] = []
            refused: list[str] = []
            for _ in range(STOP_SAMPLES):  # STOP sent -> every drive reports disabled
                try:
                    await asyncio.to_thread(d.robot.enable)
                except RobotError as exc:  # e.g. the power sequence ran out of its 1 s
                    refused.append(exc.message)
                    continue
                await asyncio.sleep(0.05)
                began = time.monotonic()
                d.robot.stop()
                if await asyncio.to_thread(d.bus.wait_all_disabled, 5.0):
                    stops.append((time.monotonic() - began) * 1e6)
            result["stop_us"] = stops
            result["enable_refused"] = refused
            return result
        finally:
            await d.close()

    return asyncio.run(run())


def report_deployed(r: dict) -> None:
    cpu = ", ".join(f"{name} {100 * share:.0f} % core" for name, share in r["cpu"].items())
    stops = r["stop_us"]
    print(f"  decoder --drives {r['mode']} ({r['transport']}): servo {r['rate']:.0f} ticks/s, "
          f"{cpu}, feedback behind the last SYNC in {100 * r['stale']:.0f} % of samples, "
          f"lost nodes {r['lost'] or 'none'}\n"
          f"    STOP -> all disabled p50 {pct(stops, 50):.0f} µs  p99 {pct(stops, 99):.0f} µs"
          f"  max {max(stops, default=float('nan')):.0f} µs  (n={len(stops)} of "
          f"{STOP_SAMPLES})")
    if r["enable_refused"]:
        print(f"    ENABLE refused {len(r['enable_refused'])} times, e.g. "
              f"{r['enable_refused'][0][:160]}")


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) if xs else float("nan")


def report(r: dict) -> None:
    ticks, wall = r["ticks"], r["wall"]
    frames = ticks * r["frames_per_tick"]
    print(f"\n== {r['transport']}: {ticks} ticks in {wall:.1f} s "
          f"({frames / wall:.0f} frames/s on the wire), late {r['missed']} "
          f"({100 * r['missed'] / max(ticks, 1):.1f} %)")
    for label, key in (("feedback SYNC→all TPDO1", "feedback_us"),
                       ("one-way master→drives", "out_us"),
                       ("one-way drives→master", "back_us"), ("probe rtt", "rtt_us")):
        xs = r[key]
        if xs:
            print(f"  {label:26s} p50 {pct(xs, 50):7.0f} µs   p99 {pct(xs, 99):7.0f} µs   "
                  f"max {max(xs):7.0f} µs   (n={len(xs)})")
    for name, count in r["received"].items():
        print(f"  receiver {name:9s} {count / wall:7.0f} frames/s "
              f"({count / max(ticks, 1):.1f} per tick)")
    for name, seconds in r["cpu"].items():
        print(f"  cpu {name:14s} {100 * seconds / wall:5.1f} % core   "
              f"{1e6 * seconds / max(ticks, 1):7.1f} µs/tick   "
              f"{1e6 * seconds / max(frames, 1):6.2f} µs/frame")


def netns_available() -> str | None:
    """None if ``unshare -n`` works here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip not installed"
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"unshare -n not permitted: {probe.stderr.strip()}"
    return None


def run_in_netns(argv: list[str]) -> int:
    script = ("ip link set lo up && ip link set lo multicast on && "
              "ip route add 239.0.0.0/8 dev lo && exec \"$@\"")
    cmd = ["unshare", "-n", "sh", "-c", script, "sh", sys.executable, __file__, *argv]
    return subprocess.run(cmd, env={**os.environ, _NETNS_ENV: "1"}).returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--transport", action="append", choices=TRANSPORTS,
                    help="measure this one (repeatable; default: all)")
    ap.add_argument("--robot", default="baxter", help="robot config (default baxter)")
    ap.add_argument("--seconds", type=float, default=10.0, help="per transport (default 10)")
    ap.add_argument("--json", action="store_true", help="print the raw results as JSON")
    ap.add_argument("--deployed", action="store_true",
                    help="also run the real decoder with --drives inproc and process")
    ap.add_argument("--child", choices=["rack", "rack-serve", "hub"], help=argparse.SUPPRESS)
    ap.add_argument("--interface", help=argparse.SUPPRESS)
    ap.add_argument("--channel", help=argparse.SUPPRESS)
    ap.add_argument("--virtual-channel", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child_main(args)
    transports = args.transport or list(TRANSPORTS)
    print(f"host: {socket.gethostname()}, {os.cpu_count()} cores, python "
          f"{sys.version.split()[0]}, python-can {can.__version__}; robot {args.robot}, "
          f"{args.seconds:g} s per transport at 500 Hz; load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (other work shares the cores)")
    status = 0
    for transport in transports:
        if transport == "udp_multicast" and not os.environ.get(_NETNS_ENV):
            why = netns_available()
            if why:
                print(f"\n== udp_multicast: skipped ({why})")
                status = 1
                continue
            extra = ["--json"] if args.json else []
            rc = run_in_netns(["--transport", "udp_multicast", "--robot", args.robot,
                               "--seconds", str(args.seconds), *extra])
            status = status or rc
            continue
        try:
            r = measure(transport, args.robot, args.seconds)
        except Exception as exc:  # report and go on with the next transport
            print(f"\n== {transport}: not measured: {type(exc).__name__}: {exc}")
            status = 1
            continue
        if args.json:
            print(json.dumps(r))
        else:
            report(r)
    if args.deployed and not os.environ.get(_NETNS_ENV):
        print(f"\n== the deployed decoder ({args.robot}, {args.seconds:g} s each, holding)")
        for mode in ("inproc", "process"):
            try:
                report_deployed(measure_deployed(mode, args.robot, args.seconds))
            except Exception as exc:
                print(f"  decoder --drives {mode}: not measured: {type(exc).__name__}: {exc}")
                status = 1
    return status


if __name__ == "__main__":
    threading.current_thread().name = "bench"
    sys.exit(main())
