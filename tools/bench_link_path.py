"""CPU time of one servo tick's bus traffic, per side, without the scheduler in the figure.

The master (:class:`decoder.can.master.DriveBus`) and the simulated drives
(:class:`decoder.can.drive_sim.SimulatedDriveRack`, as ``gesture-bridge drives`` builds them)
are started as usual, then their receive threads are stopped and this one thread pumps
every frame by hand, tick after tick: the master writes the tick's RPDO1s and SYNC, the
drives read them, step and answer, the master reads the answers. Each part is timed with
``time.thread_time`` (CPU of this thread only), so a machine shared with other work
changes the figures little, unlike wall-clock latencies. What it leaves out: thread
hand-overs, wake-ups and the GIL (the processes' own CPU, in
``tools/bench_can_transport.py``, has them).

Transports: ``gblink`` (:mod:`decoder.can.link`, over real loopback sockets) and
``virtual`` (python-can's in-process bus: the ``--drives inproc`` path). Two windows:
``hold`` (nothing moves: only SYNC and the answers, plus an RPDO1 refresh every 50 ticks)
and ``jog`` (every setpoint changes: an RPDO1 per drive per tick).

Usage::

    .venv/bin/python tools/bench_link_path.py [--robot baxter] [--ticks 2000] [--profile]

``--profile`` prints the top functions (cProfile, cumulative) of the gblink jog window.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
import uuid

from decoder.can import link
from decoder.can.master import DriveBus
from decoder.drives import build_rack, free_loopback_port


def pump(bus, handler, first_timeout: float) -> int:
    """Hand every frame waiting on ``bus`` to ``handler``; the number handed."""
    n = 0
    msg = bus.recv(first_timeout)
    while msg is not None:
        handler(msg)
        n += 1
        msg = bus.recv(0.0)
    return n


def measure(transport: str, robot: str, ticks: int, profile: bool = False) -> dict:
    if transport == "gblink":
        channel = link.channel_for(free_loopback_port())
        rack = build_rack(robot, "gblink", channel, serve=True)
    else:
        channel = f"path-{uuid.uuid4().hex[:8]}"
        rack = build_rack(robot, "virtual", channel)
    rack.start()
    nodes = sorted(rack.drives)
    bus = DriveBus(nodes, interface=transport, channel=channel)
    try:
        bus.start(timeout=30.0)
        bus.enable(timeout=30.0)
        # From here on this thread moves every frame: no receive threads, no heartbeats.
        for notifier in (bus._notifier, rack._notifier):
            notifier.stop(timeout=2.0)
        bus._monitor_stop.set()
        rack._stop.set()
        time.sleep(0.3)
        mbus, dbus = bus._bus, rack._bus
        pump(dbus, rack._on_message, 0.05)  # what was in flight
        pump(mbus, bus._on_message, 0.05)
        q0 = bus.actual_positions()
        out = {}
        for window in ("hold", "jog"):
            tx = rx_drives = rx_master = 0.0
            frames_out = frames_back = 0
            prof = cProfile.Profile() if profile and window == "jog" else None
            if prof is not None:
                prof.enable()
            for k in range(ticks):
                q = q0 if window == "hold" else q0 + (1e-5 if k % 2 else -1e-5)
                t0 = time.thread_time()
                bus.write_setpoints(q)
                bus.sync()
                t1 = time.thread_time()
                frames_out += pump(dbus, rack._on_message, 0.5)
                t2 = time.thread_time()
                frames_back += pump(mbus, bus._on_message, 0.5)
                t3 = time.thread_time()
                tx += t1 - t0
                rx_drives += t2 - t1
                rx_master += t3 - t2
            if prof is not None:
                prof.disable()
                out["profile"] = prof
            out[window] = {"master tx": tx / ticks, "drives": rx_drives / ticks,
                           "master rx": rx_master / ticks, "out": frames_out / ticks,
                           "back": frames_back / ticks}
        return out
    finally:
        bus._notifier = None  # stopped above
        bus._monitor = None
        try:
            bus.close()
        finally:
            rack._notifier = None
            rack.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="baxter")
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--transport", action="append", choices=("gblink", "virtual"))
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    print(f"robot {args.robot}, {args.ticks} ticks per window, CPU of one thread "
          f"(time.thread_time), µs per tick")
    print(f"{'transport':10s} {'window':6s} {'frames out/back':>16s} {'master tx':>10s} "
          f"{'drives':>10s} {'master rx':>10s} {'total':>10s} {'µs/frame':>9s}")
    for transport in args.transport or ("gblink", "virtual"):
        r = measure(transport, args.robot, args.ticks, args.profile)
        for window in ("hold", "jog"):
            w = r[window]
            total = w["master tx"] + w["drives"] + w["master rx"]
            frames = w["out"] + w["back"]
            print(f"{transport:10s} {window:6s} {w['out']:7.1f} / {w['back']:6.1f} "
                  f"{1e6 * w['master tx']:10.1f} {1e6 * w['drives']:10.1f} "
                  f"{1e6 * w['master rx']:10.1f} {1e6 * total:10.1f} "
                  f"{1e6 * total / max(frames, 1):9.2f}")
        if "profile" in r:
            print(f"\n{transport} jog window, top functions by cumulative time:")
            pstats.Stats(r["profile"], stream=sys.stdout).sort_stats("tottime").print_stats(18)
    return 0


if __name__ == "__main__":
    sys.exit(main())
