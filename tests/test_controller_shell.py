"""The controller as a shell, without a decoder (the link never connects): its report is
bounded (a long run keeps the last ``report_keep`` events and commands and counts them all;
counts, not timings), and it carries out the teaching machine's save requests."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from gesture_bridge.control.gesture import Command
from gesture_bridge.control.program import load_program
from gesture_bridge.controller import (
    REPORT_KEEP,
    CommandRecord,
    ControllerDaemon,
    ControllerOptions,
    ControllerReport,
)

ROOT = Path(__file__).resolve().parents[1]
BODY = ROOT / "vocabularies" / "body_jog.yaml"
DASHBOARD = [str(ROOT / "vocabularies" / v)
             for v in ("dashboard_assembly.yaml", "dashboard_assembly_hand.yaml")]
SCRIPT = f"synthetic:{ROOT / 'vocabularies' / 'scripts' / 'teach_dashboard.yaml'}"


def test_the_report_keeps_the_last_entries_and_counts_all():
    r = ControllerReport(keep=3)
    for i in range(10):
        r.add_command(CommandRecord(Command(f"SPEED 0.{i}", "other", "G", float(i), 0), i))
    assert [c.command.t for c in r.commands] == [7.0, 8.0, 9.0]
    assert (r.commands_seen, r.commands_dropped) == (10, 7)
    assert (r.events_seen, r.events_dropped, len(r.events)) == (0, 0, 0)
    assert ControllerReport().keep == REPORT_KEEP == ControllerOptions([], "x").report_keep
    with pytest.raises(ValueError, match="report_keep must be >= 1"):
        ControllerReport(keep=0)


async def run(script: Path, keep: int) -> ControllerDaemon:
    """Every frame of ``script`` through the controller (recognizers, control, link)."""
    ctl = ControllerDaemon(ControllerOptions(vocabularies=[str(BODY)], source=f"synthetic:{script}",
                                       report_keep=keep), out=lambda line: None)
    async for frame in ctl.source.stream(fast=True):
        ctl.process(frame)
    await asyncio.sleep(0)  # the lost replies' callbacks
    await ctl.source.aclose()
    return ctl


async def test_a_long_run_stays_bounded_and_counts_everything(tmp_path):
    steps = "".join("  - gesture: UP, for: 4.0s\n  - gesture: idle, for: 1.0s\n"
                    "  - gesture: LEFT, for: 4.0s\n  - gesture: idle, for: 1.0s\n"
                    for _ in range(3))
    script = tmp_path / "long.yaml"
    script.write_text("performer: {seed: 5, height: 1.75}\nsteps:\n"
                      "  - gesture: idle, for: 0.5s\n" + steps)
    full = (await run(script, REPORT_KEEP)).report
    small = (await run(script, 50)).report
    # the unbounded view: every event and command of the 30 s run is held
    assert full.events_dropped == 0 and full.commands_dropped == 0
    assert full.commands_seen == len(full.commands) > 600     # 24 s of jogs refreshed at 30 Hz
    starts = [e.gesture for e in full.events if e.phase == "start"]
    assert starts == ["UP", "LEFT"] * 3
    # the bounded one saw the same, holds only the last 50 of each, and says so
    assert (small.events_seen, small.commands_seen) == (full.events_seen, full.commands_seen)
    assert len(small.events) == len(small.commands) == 50
    assert small.commands_dropped == full.commands_seen - 50
    assert small.events_dropped == full.events_seen - 50

    def ev(events):
        return [(e.gesture, e.phase, e.t) for e in events]

    def cmd(records):
        return [(r.command.line, r.command.kind, r.command.t) for r in records]

    assert ev(small.events) == ev(list(full.events)[-50:])
    assert cmd(small.commands) == cmd(list(full.commands)[-50:])


async def test_the_shell_writes_what_teaching_asks_and_reports_a_failed_write(tmp_path):
    out: list[str] = []
    path = tmp_path / "taught.yaml"
    ctl = ControllerDaemon(ControllerOptions(vocabularies=DASHBOARD, source=SCRIPT,
                                       mode="program", program=str(path)), out=out.append)
    ctl.teaching.program.add("Pick up traverse", "BI_APPROACH", "DOWN")
    ctl.save_program(2.0)
    assert out[-1] == f"[    2.000] program saved to {path} (1 operations)"
    assert [(o.op, o.gesture) for _, o in load_program(path).operations] == [
        ("BI_APPROACH", "DOWN")]
    bad = tmp_path / "no" / "such" / "dir" / "p.yaml"
    ctl = ControllerDaemon(ControllerOptions(vocabularies=DASHBOARD, source=SCRIPT,
                                       mode="program", program=str(bad)), out=out.append)
    ctl.save_program(3.0)                                  # no exception: a feedback line
    assert out[-1].startswith(f"[    3.000] program NOT saved to {bad}: ")
    assert not bad.exists()


async def test_save_without_a_program_file_writes_nothing(tmp_path):
    out: list[str] = []
    ctl = ControllerDaemon(ControllerOptions(vocabularies=DASHBOARD, source=SCRIPT),
                     out=out.append)
    ctl.save_program(1.0)
    assert out == ["[    1.000] @save: not teaching (start with --program FILE)"]
