"""The cell fabric on Zenoh (gesture_bridge.cell.fabric): keys, config, presence, messages."""

from __future__ import annotations

import asyncio
import socket

import pytest

from gesture_bridge.cell.election import Beat, Cue
from gesture_bridge.cell.fabric import (
    CellFabric,
    FabricConfig,
    FabricError,
    FaultHook,
    key_for,
    parse_faults,
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_keys_and_config_refuse_what_zenoh_would_misread():
    assert key_for("lab", "r1", "score") == "gb/lab/robot/r1/score"
    assert key_for("lab", "*", "presence") == "gb/lab/robot/*/presence"
    with pytest.raises(FabricError, match="robot id 'r/1'"):
        key_for("lab", "r/1", "beat")
    with pytest.raises(FabricError, match="tcp/10.0.0.1:7447"):
        FabricConfig("lab", "r1", connect=("10.0.0.1:7447",))
    cfg = FabricConfig("lab", "r1", listen=("tcp/127.0.0.1:7447",))
    z = cfg.zenoh_config()
    assert z.get_json("scouting/multicast/enabled") == "false"
    assert "peer" in z.get_json("mode")


def test_fault_specs_parse_and_name_the_bad_part():
    f = parse_faults("drop=0.5,delay=0.02,dup=0.1,seed=3,kinds=score")
    assert (f.drop, f.delay, f.dup, f.seed, f.kinds) == (0.5, 0.02, 0.1, 3, ("score",))
    assert f.plan("beat") == [0.0]  # not a kind it touches
    with pytest.raises(FabricError, match="unknown fault 'lose'"):
        parse_faults("lose=0.1")
    with pytest.raises(FabricError, match="probability"):
        parse_faults("drop=2")
    assert FaultHook(drop=1.0).plan("score") == []
    assert len(FaultHook(dup=1.0).plan("score")) == 2


async def _wait(cond, timeout: float = 10.0) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.02)


@pytest.mark.e2e
async def test_two_agents_see_each_other_exchange_messages_and_observers_see_cues():
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    got: list = []
    presence: list = []
    events: list = []
    a = CellFabric(FabricConfig("t1", "r1", listen=(ep,)), on_message=got.append)
    b = CellFabric(FabricConfig("t1", "r2", connect=(ep,)),
                   on_presence=lambda r, up: presence.append((r, up)))
    obs = CellFabric(FabricConfig("t1", None, connect=(ep,)), on_event=events.append)
    a.open()
    b.open()
    obs.open()
    try:
        await _wait(lambda: ("r1", True) in presence)
        msg = Beat("r2", 5, 1, (0, ""), ())

        async def keep_sending():
            while not got:
                b.publish(msg)
                await asyncio.sleep(0.05)
        await asyncio.wait_for(keep_sending(), 10)
        assert got[0] == msg
        b.publish_cue(Cue(1.0, "r2", "selected", (3, "r1"), "closest"))
        await _wait(lambda: any(e.get("cue") == "selected" for e in events))
        ev = next(e for e in events if e.get("cue") == "selected")
        assert ev["robot"] == "r2" and ev["kind"] == "event" and ev["key"] == [3, "r1"]
        a.close()
        await _wait(lambda: ("r1", False) in presence)
    finally:
        for f in (a, b, obs):
            f.close()


@pytest.mark.e2e
async def test_a_fault_hook_that_drops_everything_delivers_nothing():
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    got: list = []
    presence: list = []
    a = CellFabric(FabricConfig("t2", "r1", listen=(ep,)), on_message=got.append,
                   on_presence=lambda r, up: presence.append(r))
    hook = FaultHook(drop=1.0)
    b = CellFabric(FabricConfig("t2", "r2", connect=(ep,)), faults=hook)
    a.open()
    b.open()
    try:
        await _wait(lambda: "r2" in presence)
        for i in range(20):
            b.publish(Beat("r2", 5, i, (0, ""), ()))
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.3)
        assert got == [] and hook.dropped == 20
    finally:
        a.close()
        b.close()
