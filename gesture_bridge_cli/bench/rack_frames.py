"""Frames/s the simulated drive rack handles on its hot path (SYNC, RPDO1 -> TPDO1).

:func:`run` builds a :class:`~decoder.can.drive_sim.SimulatedDriveRack` of enabled drives
on a fresh ``virtual`` channel with one listener (as the master is), then feeds its bus
callback ``ticks`` servo ticks (one RPDO1 per drive, then a SYNC) from this thread. The
callback is called directly, so the figure is the rack's own cost per frame, without the
Notifier thread hop; the TPDO1 answers are really sent on the bus.
``tools/bench_rack_frames.py`` is its command line.
"""

from __future__ import annotations

import time
import uuid

import can

from decoder.can import frames
from decoder.can.cia402 import CW_ENABLE_OPERATION, CW_SHUTDOWN, CW_SWITCH_ON
from decoder.can.drive_sim import DriveParams, SimulatedDriveRack

__all__ = ["run"]


def run(drives: int, ticks: int) -> tuple[float, float]:
    """(frames per CPU second, frames per wall second) of one run."""
    channel = f"bench-rack-{uuid.uuid4().hex[:8]}"
    params = [DriveParams(n, following_error_window=10.0) for n in range(1, drives + 1)]
    with SimulatedDriveRack(params, channel=channel, heartbeat_period=1.0) as rack, \
            can.Bus(interface="virtual", channel=channel) as listener:
        handle = rack._on_message
        handle(frames.encode_nmt(frames.NmtCommand.START))
        for drive in rack.drives.values():
            if hasattr(drive, "mode"):  # mode 8, as the master's bring-up writes over SDO
                drive.mode = 8
        for word in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
            for n in rack.drives:
                handle(frames.encode_rpdo1(n, word, 0))
        rpdos = [[frames.encode_rpdo1(n, CW_ENABLE_OPERATION, k) for n in rack.drives]
                 for k in range(100)]
        sync = frames.encode_sync()
        t0, c0 = time.perf_counter(), time.thread_time()
        for k in range(ticks):
            for m in rpdos[k % 100]:
                handle(m)
            handle(sync)
        cpu, elapsed = time.thread_time() - c0, time.perf_counter() - t0
        while listener.recv(0) is not None:
            pass
    frames_ = ticks * (drives + 1)
    return frames_ / cpu, frames_ / elapsed
