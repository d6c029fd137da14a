"""The simulated drives in their own process (``gesture-bridge drives``, ``--drives process``).

Over gblink on 127.0.0.1 (decoder.can.link, the transport chosen by
tools/bench_can_transport.py where there is no vcan) and python-can-remote: no root, no
network namespace, so these run everywhere. UR5
(6 drives) keeps the load of a 2-core CI machine low; timeouts are generous and nothing
is timed.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import sys
import time

import pytest
from conftest import LineClient, tcp, unique_channel

from decoder.can.drive_sim import SimulatedDriveRack
from decoder.can.master import DriveBus, DriveError
from decoder.daemon import DecoderDaemon, DecoderOptions
from decoder.drives import DrivesError

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes

ROBOT = "ur5"
WAIT = 30.0
"""Seconds any one condition may take on a loaded machine (none takes that long)."""


async def until(condition, what: str, timeout: float = WAIT) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"not within {timeout} s: {what}")
        await asyncio.sleep(0.02)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead: its parent just has not reaped it yet
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture
async def process_decoder():
    d = DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="process"))
    await d.start()
    yield d
    await d.close()


async def enable(c: LineClient) -> str:
    """ENABLE; repeated (at most 3 times) only if the power sequence ran out of its 1 s
    on a loaded machine ("did not reach"), never for any other refusal."""
    for _ in range(3):
        reply = await c.request("ENABLE", timeout=WAIT)
        if " OK" in reply or "did not reach" not in reply:
            return reply
    return reply


async def jog_moves(c: LineClient, arm: str) -> float:
    """Jog +z for a while; the tool's height gain (m) as the drives report it."""
    z0 = tcp(await c.ok("STATE"), arm)[2]
    for _ in range(6):
        await c.ok(f"JOG arm={arm} axis=+z ttl=0.3")
        await asyncio.sleep(0.1)
    await asyncio.sleep(0.4)  # the jog expires, the arm comes to rest
    return tcp(await c.ok("STATE"), arm)[2] - z0


async def test_decoder_with_drives_in_their_own_process_jogs_stops_survives_a_kill_and_a_restart(
    process_decoder: DecoderDaemon,
):
    d = process_decoder
    assert d.drive_process is not None and d.drive_process.alive()
    assert d.drive_process.pid != os.getpid() and d.interface == "gblink"
    c = await LineClient.connect(d.port)
    try:
        hello = await c.ok("HELLO role=control")
        arm = hello["arms"].split(",")[0]
        assert await jog_moves(c, arm) > 0.002

        reply = await c.request("STOP")
        assert " OK " in f"{reply} ", reply
        await until(lambda: d.bus.all_disabled(), "every drive reports disabled after STOP")

        reply = await enable(c)
        assert " OK" in reply, reply
        pid = d.drive_process.pid
        d.drive_process.kill(signal.SIGKILL)
        lost = await c.wait_event("* FAULT node=", WAIT)
        assert "reason=heartbeat_lost" in lost, lost
        await until(lambda: len(d.bus.lost_nodes()) == len(d.bus.node_ids),
                    "the master reports every node lost")
        await until(lambda: d.drive_process_exit is not None, "the decoder notices the exit")
        assert f"drive process {pid} was killed by SIGKILL" in d.drive_process_exit
        assert "restart with: gesture-bridge drives" in d.drive_process_exit

        state = await c.ok("STATE")
        assert state["mode"] == "fault" and state["drives"] == "fault", state
        q_dead = d.bus.actual_positions()
        reply = await c.request(f"JOG arm={arm} axis=+z ttl=0.3")
        assert " ERR STATE " in reply and "node" in reply, reply
        reply = await c.request("ENABLE")
        assert " ERR STATE " in reply and ("down" in reply or "lost" in reply), reply
        await asyncio.sleep(0.3)
        assert (d.bus.actual_positions() == q_dead).all()  # nothing moved, nothing reported

        await d.restart_drives()
        await until(lambda: not d.bus.lost_nodes(), "heartbeats back after the restart")
        reply = await enable(c)
        assert " OK" in reply, reply
        assert d.bus.all_enabled()
        await until(lambda: all(s is not None and s.name == "OPERATIONAL"
                                for s in d.bus.nmt_states().values()),
                    "every heartbeat reports OPERATIONAL again")
        assert await jog_moves(c, arm) > 0.002
    finally:
        await c.close()


async def test_the_drive_process_dies_with_its_decoder_even_on_sigkill():
    port = free_port()
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "gesture_bridge_cli", "decoder", "--robot", ROBOT, "--port",
        str(port), "--drives", "process", stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    drives_pid = None
    try:
        while True:
            line = (await asyncio.wait_for(proc.stdout.readline(), 120)).decode()
            assert line, "the decoder exited before its banner"
            if line.startswith("decoder:") and "listening on" in line:
                break
        assert " in process " in line, line
        drives_pid = int(line.split(" in process ")[1].split()[0])
        assert pid_alive(drives_pid)
        c = await LineClient.connect(port)
        await c.ok("HELLO role=control")
        await c.close()
        proc.kill()  # SIGKILL: the decoder cannot clean anything up
        await proc.wait()
        await until(lambda: not pid_alive(drives_pid), "the drive process ends with the decoder")
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        if drives_pid is not None and pid_alive(drives_pid):
            os.kill(drives_pid, signal.SIGKILL)


@pytest.mark.parametrize("interface", ["gblink", "remote"])
async def test_a_drive_process_that_cannot_start_is_a_clear_start_up_error(interface: str):
    with socket.socket() as taken:  # the port the drive process must serve on is in use
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        channel = f"ws://127.0.0.1:{port}/" if interface == "remote" else f"127.0.0.1:{port}"
        d = DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="process",
                                   can_interface=interface, can_channel=channel))
        with pytest.raises(DrivesError) as info:
            await d.start()
    message = str(info.value)
    assert "drive process" in message and "did not start" in message, message
    assert "exited with status 2" in message and "Address already in use" in message, message
    assert d.drive_process is not None and not d.drive_process.alive()


async def test_a_decoder_whose_drive_process_died_still_closes():
    d = DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="process"))
    await d.start()
    d.drive_process.kill(signal.SIGKILL)
    await until(lambda: d.drive_process_exit is not None, "the decoder notices the exit")
    await d.close()  # STOP cannot reach the drives: logged, and the rest still closes
    assert d.drive_process.proc is None


def test_drive_options_are_checked_with_the_reason():
    with pytest.raises(DrivesError, match="loopback only"):
        DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="process", can_interface="remote",
                               can_channel="ws://0.0.0.0:5600/"))
    with pytest.raises(ValueError, match="loopback only"):
        DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="process", can_interface="gblink",
                               can_channel="0.0.0.0:5600"))
    with pytest.raises(ValueError, match="expected one of process, inproc, none"):
        DecoderDaemon(DecoderOptions(robot=ROBOT, port=0, drives="elsewhere"))


@pytest.mark.parametrize("interface", ["gblink"])  # remote: the start-up error test
async def test_drives_subcommand_prints_one_ready_line_and_stops_on_sigterm(interface: str):
    port = free_port()
    url = f"ws://127.0.0.1:{port}/" if interface == "remote" else f"127.0.0.1:{port}"
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "gesture_bridge_cli", "drives", "--robot", ROBOT,
        "--can-interface", interface, "--can-channel", url, stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        line = (await asyncio.wait_for(proc.stdout.readline(), 120)).decode()
        assert line.startswith("drives: ready: ur5, 6 drives"), line
        assert f"on {interface}:{url} (pid {proc.pid})" in line, line
        bus = DriveBus(list(range(1, 7)), interface=interface, channel=url)
        # the master sees them: SDO bring-up, NMT start, a TPDO1 each
        await asyncio.to_thread(bus.start, 30.0)
        try:
            await asyncio.to_thread(bus.enable, 10.0)
            assert bus.all_enabled()
        finally:
            await asyncio.to_thread(bus.close)
        proc.send_signal(signal.SIGTERM)
        rest = (await asyncio.wait_for(proc.stdout.read(), 30)).decode()
        assert "drives: stopped" in rest
        assert await asyncio.wait_for(proc.wait(), 30) == 0
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def test_virtual_bus_is_refused_for_a_drive_process():
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "gesture_bridge_cli", "drives", "--robot", ROBOT,
        "--can-interface", "virtual", "--can-channel", "x", stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT,
    )
    out = (await asyncio.wait_for(proc.stdout.read(), 120)).decode()
    assert await proc.wait() == 2
    assert "in-process only" in out and "gblink" in out and "remote" in out, out


# The master's recovery path, in one process (virtual bus): a rack that goes away and
# comes back as a fresh one is what a restarted drive process looks like on the bus.


def small_rack(channel: str) -> SimulatedDriveRack:
    from decoder.can.drive_sim import DriveParams

    return SimulatedDriveRack([DriveParams(n, f"j{n}", 0.1 * n) for n in (1, 2, 3)],
                              channel=channel)


def test_master_reports_a_silent_rack_lost_and_brings_a_restarted_one_up_on_enable():
    channel = unique_channel()
    lost: list[int] = []
    rack = small_rack(channel).start()
    bus = DriveBus([1, 2, 3], channel=channel, on_node_lost=lost.append)
    try:
        bus.start(timeout=WAIT)
        bus.enable(timeout=WAIT)
        rack.close()  # the drives fall silent
        deadline = time.monotonic() + WAIT
        while sorted(lost) != [1, 2, 3] and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sorted(lost) == [1, 2, 3]
        with pytest.raises(DriveError, match=r"nodes \[1, 2, 3\] lost"):
            bus.enable(timeout=1.0)

        rack = small_rack(channel).start()  # booted again: PRE-OPERATIONAL, mode unset
        deadline = time.monotonic() + WAIT
        while bus.lost_nodes() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not bus.lost_nodes()
        bus.enable(timeout=WAIT)
        assert bus.all_enabled()
        assert all(rack.nmt_state(n).name == "OPERATIONAL" for n in (1, 2, 3))
    finally:
        bus.close()
        rack.close()
