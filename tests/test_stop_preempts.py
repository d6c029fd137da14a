"""STOP and HALT never wait: not behind a plan, not behind queued requests, on any
connection; STOP answers once every drive reports disabled; a plan begun before a STOP or
HALT is discarded; lost drives fault the robot. Over real sockets, real simulated drives."""

from __future__ import annotations

import asyncio

import can
import pytest
from conftest import LineClient, tcp

from decoder import protocol as p
from decoder.can import frames

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes


async def owner(decoder) -> LineClient:
    c = await LineClient.connect(decoder.port)
    await c.ok("HELLO role=control")
    return c


async def replies(c: LineClient, n: int, timeout: float = 10.0) -> list[str]:
    return [await c.reply(timeout) for _ in range(n)]


def seq_of(reply: str) -> str:
    return reply.split()[0]


async def still(c: LineClient, seconds: float = 0.3) -> None:
    """Nothing moves: the drives report the same positions ``seconds`` apart."""
    a = await c.ok("STATE")
    await asyncio.sleep(seconds)
    b = await c.ok("STATE")
    for arm in ("left", "right"):
        assert a[f"{arm}.q"] == b[f"{arm}.q"], (arm, a[f"{arm}.q"], b[f"{arm}.q"])


async def test_stop_pipelined_behind_a_primitive_is_answered_first_and_nothing_moves(decoder):
    c = await owner(decoder)
    before = await c.ok("STATE")
    c.write("1 BI_APPROACH\n2 STOP\n")
    first, second = await replies(c, 2)
    assert seq_of(first) == "2" and first.split()[1:] == ["OK", "drives=disabled"], first
    # cancelled while it waited, or discarded when its plan came back: never run
    assert second.startswith("1 ERR STATE BI_APPROACH: "), second
    assert "cancelled by STOP" in second or "discarded" in second, second
    after = await c.ok("STATE")
    assert after["drives"] == "disabled" and after["mode"] == "stopped"
    assert tcp(after)[:3] == pytest.approx(tcp(before)[:3], abs=1e-4)
    await still(c)
    assert not [e for e in c.events if e.startswith("* DONE")]
    await c.close()


async def test_stop_from_another_connection_discards_the_plan_being_computed(decoder):
    c = await owner(decoder)
    other = await LineClient.connect(decoder.port)   # not even greeted: STOP is anyone's
    c.write("5 BI_APPROACH\n")
    await asyncio.sleep(0.002)                       # planning has begun (10-60 ms)
    assert (await other.request("STOP")) == "- OK drives=disabled"
    reply = await c.reply()
    assert reply.startswith("5 ERR STATE"), reply
    await still(c)
    await other.close()
    await c.close()


async def test_halt_cancels_what_was_queued_before_it_and_the_robot_holds(decoder):
    c = await owner(decoder)
    # a MOVE being planned, then two JOGs waiting behind it, then HALT
    st = await c.ok("STATE")
    x, y, z = tcp(st)[:3]
    c.write(f"1 MOVE arm=left {x + 0.05:.4f} {y:.4f} {z:.4f}\n"
            "2 JOG arm=right axis=+z ttl=2\n3 JOG arm=right axis=+z ttl=2\n4 HALT\n")
    got = {seq_of(r): r for r in await replies(c, 4)}
    assert got["4"] == "4 OK"
    assert got["2"].startswith("2 ERR STATE JOG: cancelled by HALT"), got["2"]
    assert got["3"].startswith("3 ERR STATE JOG: cancelled by HALT"), got["3"]
    assert got["1"].startswith("1 ERR STATE MOVE: "), got["1"]
    assert "cancelled by HALT" in got["1"] or "discarded" in got["1"], got["1"]
    assert list(got)[0] == "4", got  # the HALT's reply first
    assert (await c.ok("STATE"))["drives"] == "enabled"     # HALT keeps the drives on
    await still(c)
    await c.close()


async def test_a_halt_while_a_move_is_planned_discards_the_plan_and_nothing_moves(decoder):
    c = await LineClient.connect(decoder.port)
    session = int((await c.ok("HELLO role=control"))["session"])
    monitor = await LineClient.connect(decoder.port)
    await monitor.ok("HELLO role=monitor")
    x, y, z = tcp(await c.ok("STATE"))[:3]
    c.write(f"1 MOVE arm=left {x + 0.05:.4f} {y:.4f} {z:.4f}\n")
    conn = decoder.server.connections[session]
    while not isinstance(conn.current, p.Move):
        await asyncio.sleep(0.0002)                  # the worker took it: it is planning
    assert (await monitor.request("HALT")) == "- OK"
    reply = await c.reply()
    assert reply.startswith("1 ERR STATE MOVE: discarded"), reply
    assert (await c.ok("STATE"))["drives"] == "enabled"
    await still(c)
    await monitor.close()
    await c.close()


async def test_stop_reply_order_keeps_the_other_replies_in_their_order(decoder):
    c = await owner(decoder)
    c.write("1 PING\n2 STATE\n3 SPEED 0.3\n4 STOP\n5 STATE\n")
    got = await replies(c, 5)
    others = [seq_of(r) for r in got if seq_of(r) != "4"]
    assert others == ["1", "2", "3", "5"], got
    state = next(r for r in got if seq_of(r) == "5")
    assert "mode=stopped" in state and "drives=enabled" not in state, state
    await c.close()


async def test_stop_during_enable_wins_and_the_drives_stay_off(decoder):
    c = await owner(decoder)
    await c.ok("STOP")
    c.write("1 ENABLE\n2 STOP\n")
    got = {seq_of(r): r for r in await replies(c, 2)}
    assert got["2"] == "2 OK drives=disabled"
    # the ENABLE was either cancelled while queued or aborted while running
    assert got["1"].startswith("1 ERR STATE"), got["1"]
    await asyncio.sleep(0.2)
    st = await c.ok("STATE")
    assert st["drives"] == "disabled" and st["mode"] == "stopped"
    assert (await c.request("JOG arm=left axis=+x")).startswith("- ERR STATE")
    await c.close()


async def test_state_right_after_stop_never_reads_enabled(decoder):
    c = await owner(decoder)
    watcher = await LineClient.connect(decoder.port)
    await watcher.ok("HELLO role=monitor")
    for _ in range(3):
        await c.ok("ENABLE")
        await c.ok("JOG arm=left axis=+z ttl=0.5")
        assert await c.ok("STOP") == {"drives": "disabled"}
        assert (await c.ok("STATE"))["drives"] == "disabled"
        assert (await watcher.ok("STATE"))["drives"] == "disabled"
    await watcher.close()
    await c.close()


async def test_stop_that_a_drive_does_not_confirm_is_an_internal_error_naming_it(decoder):
    c = await owner(decoder)
    node = decoder.robot.model.node_ids[3]
    # NMT stop: the drive switches its power off but falls silent (no PDOs), so the
    # master never hears it confirm "disabled".
    side = can.Bus(interface="virtual", channel=decoder.channel)
    try:
        side.send(frames.encode_nmt(frames.NmtCommand.STOP, int(node)))
        await asyncio.sleep(0.1)
        reply = await c.request("STOP", timeout=30.0)  # the confirmation bound: 10 s here
    finally:
        side.shutdown()
    assert reply.startswith("- ERR INTERNAL STOP sent, but"), reply
    assert f"node {node} (" in reply and "OPERATION_ENABLED" in reply, reply
    event = await c.wait_event("* FAULT reason=stop_unconfirmed")
    assert f"nodes={node}" in event
    await c.close()


async def test_a_drive_that_stops_answering_sync_faults_the_robot_within_the_bound(decoder):
    """NMT stop: the node keeps its heartbeat but sends no PDO, so its position and
    state are no longer known; the robot must not go on commanding it."""
    c = await owner(decoder)
    await c.ok("JOG arm=left axis=+x ttl=2")
    node = decoder.robot.model.node_ids[0]
    side = can.Bus(interface="virtual", channel=decoder.channel)
    try:
        side.send(frames.encode_nmt(frames.NmtCommand.STOP, int(node)))
        event = await c.wait_event("* FAULT reason=feedback_late", timeout=30.0)
    finally:
        side.shutdown()
    assert int(event.split("periods=")[1]) > 0
    st = await c.ok("STATE")
    assert st["mode"] == "fault"
    reply = await c.request("JOG arm=left axis=+x")
    assert reply.startswith("- ERR STATE JOG: drive fault (drive feedback "), reply
    await c.close()


async def test_no_sync_queues_towards_drives_that_do_not_answer_and_the_robot_faults(ur5):
    # Regression: an in-process Baxter whose simulation fell behind its servo kept being
    # sent a SYNC (and setpoints) every period; the backlog grew without bound (70 SYNCs/s
    # at idle on a 2-core host) until ENABLE timed out waiting behind it. The servo now
    # withholds its tick while the drives have not answered the SYNC before last.
    decoder = ur5
    c = await owner(decoder)
    await c.ok("JOG arm=arm axis=+y ttl=2")
    side = can.Bus(interface="virtual", channel=decoder.channel)
    try:
        side.send(frames.encode_nmt(frames.NmtCommand.STOP, 0))  # every node: no more PDOs
        await asyncio.sleep(0.1)
        while side.recv(timeout=0) is not None:  # what was in flight before they stopped
            pass
        withheld = decoder.robot.withheld_ticks
        await asyncio.sleep(0.5)
        syncs = 0
        while (m := side.recv(timeout=0)) is not None:
            syncs += m.arbitration_id == frames.COB_SYNC
        assert syncs <= 1, f"{syncs} SYNCs sent to drives that answered none"
        assert decoder.robot.withheld_ticks - withheld >= 100
        event = await c.wait_event("* FAULT reason=feedback_late", timeout=30.0)
    finally:
        side.shutdown()
    assert int(event.split("periods=")[1]) > decoder.robot._late_ticks
    await c.close()


async def test_a_drive_that_falls_silent_faults_the_robot_and_motion_is_refused(decoder):
    c = await owner(decoder)
    await c.ok("JOG arm=left axis=+x ttl=2")
    decoder.rack.close()  # every drive falls silent at once (as a killed drive process)
    event = await c.wait_event("* FAULT node=", timeout=30.0)
    assert "reason=heartbeat_lost" in event
    st = await c.ok("STATE")
    assert st["mode"] == "fault" and st["drives"] == "fault"
    reply = await c.request("JOG arm=left axis=+x")
    assert reply.startswith("- ERR STATE JOG: drive fault (node ") and "heartbeat lost" in reply
    await c.close()


class Starts:
    """Observer: every tick whose setpoint left rest, and whether it was woken."""

    def __init__(self) -> None:
        self.woken: list[bool] = []
        self.ticks = 0

    def on_tick(self, tick) -> None:
        self.ticks += 1
        if tick.started_moving:
            self.woken.append(tick.woken)


async def test_a_jog_from_rest_wakes_the_servo_instead_of_waiting_for_its_slot(ur5):
    decoder = ur5
    starts = Starts()
    decoder.robot.add_observer(starts)
    c = await owner(decoder)
    for n in range(1, 9):
        while (await c.ok("STATE"))["mode"] != "idle":  # at rest: the next JOG starts it
            await asyncio.sleep(0.02)
        await c.ok("JOG arm=arm axis=+y ttl=0.05")
        for _ in range(400):
            if len(starts.woken) >= n:
                break
            await asyncio.sleep(0.005)
        else:
            raise AssertionError("a JOG from rest never moved the arm")
    # On an idle machine every start is woken; a loaded one may overrun a slot now and then.
    assert any(starts.woken), starts.woken
    # and wakes never add ticks: the loop keeps its rate
    loop = asyncio.get_running_loop()
    n0, t0 = starts.ticks, loop.time()
    for _ in range(10):
        await c.ok("JOG arm=arm axis=-y ttl=0.02")
        await asyncio.sleep(0.05)
    rate = (starts.ticks - n0) / (loop.time() - t0)
    assert rate <= 1.02 / decoder.robot.period, rate
    await c.close()
