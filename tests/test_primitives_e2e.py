"""Task primitives and programs end to end: real decoder, real sockets, real drives on the bus."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
from conftest import LineClient, tcp

from gesture_bridge.control.program import Program, run_program
from gesture_bridge.link import DecoderLink

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes


async def owner(decoder) -> LineClient:
    c = await LineClient.connect(decoder.port)
    await c.ok("HELLO role=control")
    return c


async def settle(c: LineClient) -> dict[str, str]:
    prev = None
    for _ in range(200):
        st = await c.ok("STATE")
        if st["mode"] in ("idle", "stopped") and prev is not None and st == prev:
            return st
        prev = st
        await asyncio.sleep(0.03)
    raise AssertionError(f"robot did not settle: {prev}")


def pos(st: dict[str, str], arm: str) -> np.ndarray:
    return np.array(tcp(st, arm)[:3])


async def test_bi_approach_moves_both_tools_together_and_reports_done(decoder):
    c = await owner(decoder)
    await c.ok("SUBSCRIBE state rate=50")
    start = await settle(c)
    f = await c.ok("7 BI_APPROACH")
    assert f["motion"] and float(f["duration"]) > 0
    await c.wait_event("* PROGRESS seq=7", timeout=10)
    await c.wait_event("* DONE seq=7", timeout=20)
    end = await settle(c)
    cfg = decoder.config.primitives
    d_left, d_right = pos(end, "left") - pos(start, "left"), pos(end, "right") - pos(start, "right")
    assert np.allclose(d_left, d_right, atol=1e-3)               # kept their relative pose
    assert abs(np.linalg.norm(d_left) - cfg.approach.distance) < 1e-3   # travel ±1 mm
    await c.close()


async def test_unreachable_move_is_refused_with_the_reason_and_nothing_moves(decoder):
    c = await owner(decoder)
    start = await settle(c)
    reply = await c.request("3 MOVE arm=left 2.5 0.3 0.0")
    assert reply.startswith("3 ERR LIMIT MOVE: left:"), reply
    assert "reach" in reply
    await asyncio.sleep(0.2)
    assert (await c.ok("STATE"))["left.q"] == start["left.q"]
    await c.close()


async def test_move_reaches_the_target_above_it_with_the_tool_down(decoder):
    c = await owner(decoder)
    await c.ok("5 MOVE arm=right 0.65 -0.25 -0.25 approach=0.05")
    await c.wait_event("* DONE seq=5", timeout=20)
    st = await settle(c)
    assert np.allclose(pos(st, "right"), [0.65, -0.25, -0.20], atol=1e-3)
    x, y, z, w = tcp(st, "right")[3:]
    tool_z = np.array([2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)])
    assert tool_z[2] < -0.999          # pointing down
    await c.close()


async def test_halt_mid_primitive_holds_and_the_next_starts_from_there(decoder):
    c = await owner(decoder)
    start = await settle(c)
    await c.ok("1 BI_MOVE_AWAY")
    await asyncio.sleep(0.5)
    await c.ok("HALT")
    await c.wait_event("* ABORTED seq=1", timeout=10)
    assert "reason=halt" in next(e for e in c.events if e.startswith("* ABORTED seq=1"))
    held = await settle(c)
    moved = np.linalg.norm(pos(held, "left") - pos(start, "left"))
    assert 0.005 < moved < decoder.config.primitives.approach.distance - 0.005
    assert held["drives"] == "enabled"
    await asyncio.sleep(0.3)
    assert (await c.ok("STATE"))["left.tcp"] == held["left.tcp"]       # holding
    await c.ok("2 BI_APPROACH")
    await c.wait_event("* DONE seq=2", timeout=20)
    end = await settle(c)
    assert np.allclose(pos(end, "left") - pos(held, "left"),
                       pos(end, "right") - pos(held, "right"), atol=1e-3)
    await c.close()


async def test_stop_during_bi_insert_disables_the_drives_and_program_run_says_where(decoder):
    prog = Program(name="t")
    prog.add("Pick up traverse", "BI_APPROACH", "DOWN")
    prog.add("Pick up traverse", "BI_INSERT", "BACKWARD")
    prog.add("Pick up traverse", "BI_MOVE_AWAY", "UP")
    link = DecoderLink("127.0.0.1", decoder.port)
    await link.start()
    mon = await LineClient.connect(decoder.port)
    await mon.ok("HELLO role=monitor")
    out: list[str] = []

    async def stop_during_insert():
        # the approach is DONE and the next motion (the insert) runs: STOP from the monitor
        while not (any(e.startswith("* DONE") for e in mon.events)
                   and decoder.robot.servo.busy_arms()):
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.2)
        await mon.ok("STOP")

    stopper = asyncio.create_task(stop_during_insert())
    report = await run_program(prog, link, out=out.append)
    await stopper
    assert not report.completed
    assert report.stopped_at.op == "BI_INSERT"
    assert report.stopped_at.outcome == "aborted reason=stop"
    assert any("stopped at task 'Pick up traverse', operation 2 (BI_INSERT)" in line
               for line in out)
    await mon.wait_event("* DRIVES state=disabled")
    assert decoder.bus.all_disabled()
    await link.close()
    await mon.close()


async def test_a_program_run_twice_from_the_same_start_ends_at_the_same_pose(tmp_path):
    from conftest import unique_channel

    from decoder.daemon import DecoderDaemon, DecoderOptions
    from gesture_bridge.control.program import load_program

    prog = Program(name="dash", robot="baxter")
    for task, op, g in [("Pick up fuse box", "ROTATE dir=right", "RIGHT"),
                        ("Pick up fuse box", "BI_APPROACH", "DOWN"),
                        ("Pick up fuse box", "CLOSE_GRIPPERS", "SWIPE_RIGHT"),
                        ("Pick up fuse box", "BI_MOVE_AWAY", "UP")]:
        prog.add(task, op, g)
    path = tmp_path / "p.yaml"
    prog.save(path)
    finals = []
    for _ in range(2):
        d = DecoderDaemon(DecoderOptions(port=0, can_channel=unique_channel()))
        await d.start()
        link = DecoderLink("127.0.0.1", d.port)
        await link.start()
        report = await run_program(load_program(path), link, out=lambda line: None)
        assert report.completed, report.steps
        c = await LineClient.connect(d.port)
        await c.ok("HELLO role=monitor")
        finals.append(await settle(c))
        await c.close()
        await link.close()
        await d.close()
    for arm in ("left", "right"):
        assert np.linalg.norm(pos(finals[0], arm) - pos(finals[1], arm)) < 1e-3
    assert finals[0]["left.grip"] == finals[1]["left.grip"]


async def test_teach_by_gesture_save_and_run_again_reaches_the_same_state(tmp_path):
    from conftest import unique_channel

    from decoder.daemon import DecoderDaemon, DecoderOptions
    from gesture_bridge.control.program import load_program
    from gesture_bridge.controller import ControllerDaemon, ControllerOptions

    root = Path(__file__).resolve().parents[1] / "vocabularies"
    script = tmp_path / "teach.yaml"
    script.write_text("performer: {seed: 2}\nsteps:\n  - gesture: idle, for: 0.5s\n"
                      "  - gesture: DOWN, for: 0.8s\n  - gesture: idle, for: 2.0s\n"
                      "  - gesture: LEFT, for: 0.8s\n  - gesture: idle, for: 6.0s\n")
    # the last idle outlasts the ROTATE (about 2 s at 20 %, planned after LEFT) with room
    # for a loaded host: a run that ends first halts it, and a halted operation is not taught
    program_path = tmp_path / "taught.yaml"
    states = []
    d = DecoderDaemon(DecoderOptions(port=0, can_channel=unique_channel()))
    await d.start()
    try:
        ctl = ControllerDaemon(ControllerOptions(
            vocabularies=[str(root / "dashboard_assembly.yaml")], source=f"synthetic:{script}",
            decoder=f"127.0.0.1:{d.port}", mode="program", program=str(program_path)),
            out=lambda line: None)
        await ctl.run()
        c = await LineClient.connect(d.port)
        await c.ok("HELLO role=monitor")
        states.append(await settle(c))
        await c.close()
    finally:
        await d.close()
    program = load_program(program_path)
    assert [(o.op, o.gesture) for _, o in program.operations] == [
        ("BI_APPROACH", "DOWN"), ("ROTATE dir=left", "LEFT")]
    d = DecoderDaemon(DecoderOptions(port=0, can_channel=unique_channel()))
    await d.start()
    try:
        link = DecoderLink("127.0.0.1", d.port)
        await link.start()
        assert (await run_program(program, link, out=lambda line: None)).completed
        await link.close()
        c = await LineClient.connect(d.port)
        await c.ok("HELLO role=monitor")
        states.append(await settle(c))
        await c.close()
    finally:
        await d.close()
    for arm in ("left", "right"):
        assert np.linalg.norm(pos(states[0], arm) - pos(states[1], arm)) < 1e-3
