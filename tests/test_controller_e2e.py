"""The controller end to end: synthetic performer → recognizers → link → real decoder,
real sockets."""

from __future__ import annotations

import asyncio
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import LineClient, tcp, unique_channel

from gesture_bridge.controller import ControllerDaemon, ControllerOptions
from gesture_bridge.sources import open_source
from gesture_bridge.sources.replay import record

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes

ROOT = Path(__file__).resolve().parents[1]
BODY = ROOT / "vocabularies" / "body_jog.yaml"
HAND = ROOT / "vocabularies" / "hand_jog.yaml"


def script(tmp_path: Path, body: str, name: str = "script.yaml") -> Path:
    path = tmp_path / name
    path.write_text("performer: {seed: 5, height: 1.75}\nsteps:\n" + body)
    return path


def controller(port: int, source: str, *vocab: Path, out=None, **kw) -> ControllerDaemon:
    lines = out if out is not None else []
    return ControllerDaemon(ControllerOptions(vocabularies=[str(v) for v in (vocab or (BODY,))],
                                        source=source, decoder=f"127.0.0.1:{port}", **kw),
                      out=lines.append)


async def monitor(port: int) -> LineClient:
    m = await LineClient.connect(port)
    await m.ok("HELLO role=monitor")
    return m


def sent(report, kinds=("motion", "halt", "stop", "other")) -> list[str]:
    return [r.command.line for r in report.commands if r.command.kind in kinds]


async def test_up_held_moves_the_tool_plus_x_and_it_stops_after_release(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: UP, for: 1.0s\n"
                            "  - gesture: idle, for: 1.5s\n")
    mon = await monitor(decoder.port)
    p0 = np.array(tcp(await mon.ok("STATE"))[:3])
    report = await controller(decoder.port, f"synthetic:{path}").run()
    assert sent(report)[:2] == ["JOG arm=left axis=+x", "HALT"]
    assert all(r.ok for r in report.commands if r.command.kind in ("motion", "refresh"))
    st = await mon.ok("STATE")
    assert st["mode"] == "idle"
    d = np.array(tcp(st)[:3]) - p0
    # held about 1 s at 20 % of 250 mm/s, plus the release time: tens of mm along +x only
    assert 0.03 < d[0] < 0.12, d
    assert abs(d[1]) < 1e-3 and abs(d[2]) < 1e-3, d
    await asyncio.sleep(0.3)
    assert tcp(await mon.ok("STATE")) == tcp(st)        # it stays stopped
    await mon.close()


async def test_stop_posture_mid_jog_disables_the_drives(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: UP, for: 1.0s\n"
                            "  - gesture: STOP, for: 1.0s\n  - gesture: idle, for: 0.5s\n")
    mon = await monitor(decoder.port)
    report = await controller(decoder.port, f"synthetic:{path}").run()
    lines = sent(report)
    assert "STOP" in lines and lines.index("STOP") > lines.index("JOG arm=left axis=+x")
    stop = next(r for r in report.commands if r.command.line == "STOP")
    assert stop.ok
    await mon.wait_event("* DRIVES state=disabled")
    assert decoder.bus.all_disabled()
    assert (await mon.ok("STATE"))["drives"] == "disabled"
    await mon.close()


async def test_hand_swipe_and_fist(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s, modality: hand\n"
                            "  - gesture: SWIPE_RIGHT\n"
                            "  - gesture: idle, for: 1.2s, modality: hand\n"
                            "  - gesture: FIST, for: 0.8s\n  - gesture: idle, for: 0.3s, "
                            "modality: hand\n")
    report = await controller(decoder.port, f"synthetic:{path}", HAND).run()
    assert sent(report)[:2] == ["JOG arm=left axis=-y ttl=1", "STOP"]


async def test_hot_reload_swaps_bindings_without_reconnecting(decoder, tmp_path):
    vocab = tmp_path / "body.yaml"
    shutil.copy(BODY, vocab)
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: UP, for: 0.8s\n"
                            "  - gesture: idle, for: 2.5s\n  - gesture: UP, for: 0.8s\n"
                            "  - gesture: idle, for: 1.0s\n")
    out: list[str] = []
    ctl = controller(decoder.port, f"synthetic:{path}", vocab, out=out, reload_interval=0.05)
    task = asyncio.create_task(ctl.run())
    while not any("UP released" in line for line in out):
        await asyncio.sleep(0.05)
    text = vocab.read_text()
    vocab.write_text(text.replace("UP: \"JOG arm={arm} axis=+x\"", "UP: \"JOG arm={arm} axis=-z\"")
                     .replace("UP: JOG arm={arm} axis=+x", "UP: JOG arm={arm} axis=-z"))
    assert vocab.read_text() != text, "the test's edit did not apply"
    report = await task
    motions = [r.command.line for r in report.commands if r.command.kind == "motion"]
    assert motions == ["JOG arm=left axis=+x", "JOG arm=left axis=-z"]
    assert report.reloads == 1 and ctl.link.generation == 1
    assert any("vocabulary reloaded" in line for line in out)


async def test_broken_edit_keeps_the_running_vocabulary_and_says_why(decoder, tmp_path):
    vocab = tmp_path / "body.yaml"
    shutil.copy(BODY, vocab)
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: UP, for: 0.8s\n"
                            "  - gesture: idle, for: 1.0s\n")
    out: list[str] = []
    ctl = controller(decoder.port, f"synthetic:{path}", vocab, out=out)
    vocab.write_text(vocab.read_text().replace("kind: posture", "kind: postur", 1))
    assert ctl.reload() is False
    assert any("keeping the running one" in line for line in out)
    assert any(f"{vocab}:" in line and "postur" in line for line in out)
    report = await ctl.run()
    assert sent(report)[:1] == ["JOG arm=left axis=+x"]


async def test_decoder_restart_reconnects_and_nothing_moves_until_a_fresh_gesture(tmp_path):
    from decoder.daemon import DecoderDaemon, DecoderOptions

    first = DecoderDaemon(DecoderOptions(port=0, can_channel=unique_channel()))
    await first.start()
    port = first.port
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: UP, for: 4.0s\n"
                            "  - gesture: idle, for: 1.5s\n  - gesture: UP, for: 1.0s\n"
                            "  - gesture: idle, for: 1.0s\n")
    out: list[str] = []
    ctl = controller(port, f"synthetic:{path}", out=out)
    task = asyncio.create_task(ctl.run())
    while not any("UP → JOG" in line for line in out):
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.3)
    await first.close()                       # the decoder goes away mid-jog ...
    second = DecoderDaemon(DecoderOptions(port=port, can_channel=unique_channel()))
    await second.start()                      # ... and comes back on the same port
    try:
        mon = await monitor(port)
        p0 = tcp(await mon.ok("STATE"))
        while ctl.link.generation < 2:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.8)              # UP is still held: no motion
        assert tcp(await mon.ok("STATE")) == p0
        report = await task
        assert any("no motion until a fresh gesture" in line for line in out)
        motions = [r for r in report.commands if r.command.kind == "motion"]
        assert len(motions) == 2 and motions[1].ok   # the fresh UP after the reconnect
        d = np.array(tcp(await mon.ok("STATE"))[:3]) - np.array(p0[:3])
        assert d[0] > 0.02, d
        await mon.close()
    finally:
        await second.close()


async def test_replayed_recording_gives_the_same_commands_as_the_live_run(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: LEFT, for: 0.8s\n"
                            "  - gesture: idle, for: 0.8s\n  - gesture: DOWN, for: 0.6s\n"
                            "  - gesture: idle, for: 0.5s\n")
    live = await controller(decoder.port, f"synthetic:{path}", fast=True).run()
    jsonl = tmp_path / "run.jsonl"
    record(open_source(f"synthetic:{path}"), jsonl)
    replay = await controller(decoder.port, f"replay:{jsonl}", fast=True).run()

    def commands(report):
        return [(round(r.command.t, 6), r.command.line, r.command.kind) for r in report.commands]

    assert commands(live) == commands(replay)
    assert [c[1] for c in commands(live) if c[2] == "motion"] == ["JOG arm=left axis=+y",
                                                                  "JOG arm=left axis=-x"]


async def test_bad_decoder_address_is_a_clear_error():
    with pytest.raises(ValueError, match="HOST:PORT"):
        ControllerDaemon(ControllerOptions(vocabularies=[str(BODY)], source="synthetic:x.yaml",
                                     decoder="localhost"))


async def test_open_palm_switches_the_jogged_arm(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s, modality: hand\n"
                            "  - gesture: OPEN_PALM, for: 1.5s\n"
                            "  - gesture: idle, for: 0.8s, modality: hand\n"
                            "  - gesture: SWIPE_UP\n  - gesture: idle, for: 0.5s, modality: hand\n")
    out: list[str] = []
    ctl = controller(decoder.port, f"synthetic:{path}", HAND, out=out)
    report = await ctl.run()
    assert [r.command.line for r in report.commands if r.command.kind == "motion"] == [
        "JOG arm=right axis=+x ttl=1"]
    assert ctl.arm == "right" and any("arm left → right" in line for line in out)
    # the deliberate hold showed its build-up, naming the arm it will select
    assert any("OPEN_PALM: arming arm=right 40%" in line for line in out)
