"""Frames/s the simulated drive rack handles on its hot path (SYNC, RPDO1 -> TPDO1).

Usage: ``python tools/bench_rack_frames.py [--drives 18] [--ticks 3000] [--repeat 5]``.

Builds a :class:`~decoder.can.drive_sim.SimulatedDriveRack` of enabled drives on a fresh
``virtual`` channel with one listener (as the master is), then feeds its bus callback
``ticks`` servo ticks (one RPDO1 per drive, then a SYNC) from this thread and prints the
received frames handled per second (best of ``repeat``) and the µs per tick, both per
second of this thread's CPU time (steady on a loaded machine) and of wall time. The
callback is called directly, so the figure is the rack's own cost per frame, without the
Notifier thread hop; the TPDO1 answers are really sent on the bus.
"""

from __future__ import annotations

import argparse

from gesture_bridge_cli.bench.rack_frames import run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=18)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    runs = [run(args.drives, args.ticks) for _ in range(args.repeat)]
    cpu, wall = max(r[0] for r in runs), max(r[1] for r in runs)
    print(f"rack hot path, {args.drives} drives: {cpu:,.0f} frames per CPU s "
          f"({1e6 * (args.drives + 1) / cpu:.1f} us CPU per tick of {args.drives} RPDO1 + "
          f"SYNC); {wall:,.0f} frames per wall s")


if __name__ == "__main__":
    main()
