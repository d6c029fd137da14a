"""The standing campaign (tools/fuzz_decoder.py, tools/soak.py, tools/faults.py) in its
--quick form, each against a decoder process of its own (UR5: the cheapest robot), and
the invariants that must hold whatever the load: no crash, a reply for every line, no
INTERNAL, no motion from a rejected line, no reply lost, duplicated or reordered, and the
faults' behaviour (a killed, silent or stepping-down owner halts the robot; a STOP is
honoured through squatted slots and floods). Timing figures are printed by the tools,
never asserted here: the machine may be loaded.

``GB_DECODER_SOURCE=DIR`` runs the decoders from the packages in DIR instead (an older
commit's: ``git archive COMMIT decoder gesture_bridge | tar -x -C DIR``), to see these
regression tests fail on the code before a fix."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e  # the campaign tools against real decoder processes

REPO = Path(__file__).resolve().parents[1]
SOURCE = os.environ.get("GB_DECODER_SOURCE")


def run_tool(script: str, *args: str, timeout: float = 240) -> tuple[dict, str]:
    source = ["--decoder-source", SOURCE] if SOURCE else []
    proc = subprocess.run([sys.executable, str(REPO / "tools" / script), *args, *source],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    out = proc.stdout + proc.stderr
    m = re.search(r"^campaign-result (.*)$", proc.stdout, re.M)
    assert m, f"{script} printed no result (exit {proc.returncode}):\n{out[-4000:]}"
    return json.loads(m.group(1)), out


def test_fuzz_quick_no_crash_every_reply_no_internal_no_motion_from_rejected_lines():
    r, out = run_tool("fuzz_decoder.py", "--quick", "--robot", "ur5", "--lines", "2000")
    assert r["lines"] >= 2000 and r["motion_checked"] > 0, out
    assert r["regression_failed"] == 0, out
    assert r["crashes"] == 0, out
    assert r["missing"] == 0 and r["unexpected"] == 0, out
    assert r["internal"] == 0 and r["tracebacks"] == 0, out
    assert r["motion_rejected"] == 0, out


def test_soak_quick_loses_duplicates_and_reorders_no_reply():
    r, out = run_tool("soak.py", "--quick", "--robot", "ur5", "--requests", "150")
    assert r["clients"] == 16 and r["requests"] == 16 * 150, out
    assert (r["lost"], r["duplicated"], r["reordered"], r["unexpected"]) == (0, 0, 0, 0), out
    assert r["rate_errors"] == 0 and r["errors"] == {}, out


@pytest.fixture(scope="module")
def faults():
    r, out = run_tool("faults.py", "all", "--quick", "--robot", "ur5")
    return r["faults"], out


def test_fault_client_sigkill_mid_jog_halts(faults):
    f, out = faults
    assert f["sigkill"]["ok"], out


def test_fault_silent_owner_watchdog_fires(faults):
    f, out = faults
    assert f["silent-owner"]["ok"], out


def test_fault_step_down_halts_the_motion(faults):
    f, out = faults
    assert f["step-down"]["ok"], out


def test_fault_decoder_restart_serves_again_and_nothing_moves(faults):
    f, out = faults
    assert f["restart"]["ok"], out


def test_fault_sigterm_leaves_every_drive_disabled_on_the_bus(faults):
    f, out = faults
    assert f["sigterm"]["ok"], out


def test_fault_stop_from_a_17th_connection_is_honoured_and_answered(faults):
    f, out = faults
    assert f["idle-squat"]["ok"], out


def test_fault_squatting_connections_are_closed_by_the_server(faults):
    f, out = faults
    assert f["idle-squat"]["squatters_closed"] == 16, out


def test_fault_stop_under_flood_is_answered(faults):
    f, out = faults
    assert f["stop-flood"]["ok"], out


@pytest.mark.parametrize("argv", [["--token", "short"], ["--host", "0.0.0.0", "--token", ""]])
def test_decoder_refuses_a_short_or_empty_token(argv):
    proc = subprocess.Popen([sys.executable, "-m", "gesture_bridge_cli", "decoder", "--port",
                             "0", "--robot", "ur5", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                            cwd=SOURCE, env={**os.environ, "PYTHONUNBUFFERED": "1",
                                             **({"PYTHONPATH": SOURCE} if SOURCE else {})})
    try:
        first = proc.stdout.readline()  # the error, or the banner of a decoder that serves
        assert "listening" not in first, f"{argv}: the decoder serves: {first!r}"
        rest = proc.communicate(timeout=30)[0]
        assert proc.returncode == 2 and "token" in first + rest, first + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
