"""Point and go end to end: performer points and confirms, controller sends MOVE, real decoder."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import LineClient

from gesture_bridge.controller import ControllerDaemon, ControllerOptions

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes

ROOT = Path(__file__).resolve().parents[1]
V = ROOT / "vocabularies"


def controller(port: int, script: Path, *vocab: str, out: list[str]) -> ControllerDaemon:
    return ControllerDaemon(ControllerOptions(
        vocabularies=[str(V / v) for v in vocab], source=f"synthetic:{script}",
        decoder=f"127.0.0.1:{port}", cell=str(V / "cells" / "cocohrip.yaml")), out=out.append)


async def test_pistol_sends_exactly_one_move_and_the_tool_gets_there(decoder, tmp_path):
    script = tmp_path / "s.yaml"
    script.write_text("performer: {seed: 5, hand: right, hand_origin: [0.67, 0.015, 0.011], "
                      "sensors: [hand]}\nsteps:\n  - gesture: idle, for: 0.5s\n"
                      "  - gesture: POINT, at: [0.67, 0.30, 0.0], for: 1.5s\n"
                      "  - gesture: PISTOL, for: 0.6s\n  - gesture: PISTOL, for: 0.6s\n"
                      "  - gesture: idle, for: 5.5s\n")
    out: list[str] = []
    report = await controller(decoder.port, script, "hand_jog.yaml", "pointing.yaml",
                              out=out).run()
    moves = [r for r in report.commands if r.command.line.startswith("MOVE")]
    assert len(moves) == 1 and moves[0].ok, [r.command.line for r in report.commands]
    assert any("reached the pointed spot" in line for line in out), out


async def test_stop_posture_during_a_move_disables_the_drives(decoder, tmp_path):
    script = tmp_path / "s.yaml"
    script.write_text("performer: {seed: 5, hand: right, hand_origin: [0.67, 0.015, 0.011]}\n"
                      "steps:\n  - gesture: idle, for: 0.5s, modality: hand\n"
                      "  - gesture: POINT, at: [0.47, 0.50, 0.0], for: 1.5s\n"
                      "  - gesture: PISTOL, for: 0.6s\n"
                      "  - gesture: STOP, for: 1.0s\n  - gesture: idle, for: 1.0s\n")
    mon = await LineClient.connect(decoder.port)
    await mon.ok("HELLO role=monitor")
    out: list[str] = []
    report = await controller(decoder.port, script, "body_jog.yaml", "hand_jog.yaml",
                              "pointing.yaml", out=out).run()
    lines = [r.command.line for r in report.commands]
    assert any(line.startswith("MOVE") for line in lines) and "STOP" in lines
    await mon.wait_event("* ABORTED", timeout=5)
    assert "reason=stop" in next(e for e in mon.events if e.startswith("* ABORTED"))
    assert decoder.bus.all_disabled()
    assert any("move to the pointed spot is cancelled" in line or "aborted" in line
               for line in out), out
    await mon.close()
