"""The benchmarks (tools/bench_latency.py, bench_gesture_motion.py, bench_primitives.py and
bench_scale.py): their analysis (gesture_bridge_cli.bench, gesture_bridge.evaluation.stats)
on hand-built bus traces, poses and tick windows, and each tool end to end (a subprocess)
in its smallest --quick run (no timing goals asserted: the machine may be loaded)."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import pytest

from decoder.robot_config import quat_xyzw_to_matrix
from gesture_bridge.evaluation.stats import period_stats
from gesture_bridge_cli.bench import MeasurementError, rig
from gesture_bridge_cli.bench import gesture_motion as gm
from gesture_bridge_cli.bench import primitives as bp
from gesture_bridge_cli.bench.bus import Capture, ClockMap, SetpointProbe, Transition

pytestmark = pytest.mark.e2e  # the benchmarks in --quick mode, decoders and processes

REPO = Path(__file__).resolve().parents[1]

NODES = (11, 12, 21, 22)
"""Two drives per arm: left = indices 0, 1; right = indices 2, 3."""
LEFT, RIGHT = frozenset({0, 1}), frozenset({2, 3})
NO_OFFSET = ClockMap(offset_ns=0, uncertainty_ns=0)


def rpdo(node: int, target: int, t: float) -> can.Message:
    from decoder.can import frames

    return can.Message(arbitration_id=frames.COB_RPDO1 + node, is_extended_id=False,
                       data=frames.pack_pdo1(0x0F, target), timestamp=t)


def tpdo(node: int, actual: int, t: float) -> can.Message:
    from decoder.can import frames

    return can.Message(arbitration_id=frames.COB_TPDO1 + node, is_extended_id=False,
                       data=frames.pack_pdo1(0x27, actual), timestamp=t)


def sync(t: float) -> can.Message:
    return can.Message(arbitration_id=0x080, is_extended_id=False, data=b"", timestamp=t)


def tick(probe, t: float, targets: dict[int, int], actual: int = 0) -> None:
    """One servo tick on the bus: RPDO1 to every node, SYNC, TPDO1 from every node."""
    for k, node in enumerate(NODES):
        probe(rpdo(node, targets.get(k, 0), t + k * 1e-6))
    probe(sync(t + 1e-5))
    for node in NODES:
        probe(tpdo(node, actual, t + 2e-5))


# --- gesture→motion analysis ------------------------------------------------------


def test_clock_map_takes_the_tightest_bracket_and_maps_wall_seconds_to_monotonic_ns():
    mono = iter([100, 190, 1000, 1010]).__next__   # spans 90 ns, then 10 ns
    wall = iter([5_000_000_150, 6_000_001_005]).__next__
    cm = ClockMap.measure(2, wall=wall, mono=mono)
    assert cm.offset_ns == 6_000_001_005 - 1005 and cm.uncertainty_ns == 6
    assert cm.to_monotonic_ns(7.0) == 7_000_000_000 - cm.offset_ns


def test_probe_records_when_a_drive_leaves_rest_and_when_it_stops_with_its_tick():
    probe = SetpointProbe(NODES, NO_OFFSET, clock=lambda: 0)
    tick(probe, 1.000, {})
    tick(probe, 1.002, {})
    tick(probe, 1.004, {1: 5})          # left drive 1 moves in tick 2
    tick(probe, 1.006, {1: 9})
    tick(probe, 1.008, {1: 9})          # and stops
    moves = [(tr.node_index, tr.moving, tr.tick) for tr in probe.transitions]
    assert moves == [(1, True, 2), (1, False, 4)]
    assert probe.transitions[0].bus_ns == round((1.004 + 1e-6) * 1e9)
    assert probe.ticks == 5 and probe.rpdos == 20 and probe.bad_frames == 0


def test_probe_capture_holds_changes_and_only_complete_actual_sets():
    probe = SetpointProbe(NODES, NO_OFFSET)
    tick(probe, 1.0, {})
    probe.begin()
    tick(probe, 1.002, {0: 3, 2: 3}, actual=1)
    probe(sync(1.004))                  # the answers to tick 1: a complete set
    probe(sync(1.006))                  # nobody answered the last SYNC: incomplete
    cap = probe.end()
    assert [(t, i) for t, i, _ in cap.changes] == [(1, 0), (1, 2)]
    assert cap.actuals == [(1, (0, 0, 0, 0)), (2, (1, 1, 1, 1))]
    assert cap.incomplete_sets == 1
    with pytest.raises(MeasurementError, match="without begin"):
        probe.end()


def tr(t: int, node: int, moving: bool) -> Transition:
    return Transition(bus_ns=t, seen_ns=t + 7, node_index=node, moving=moving, tick=0)


def test_analyse_pairs_a_command_with_its_arms_first_onset_and_skips_the_rest():
    nodes = {"left": LEFT, "right": RIGHT}.__getitem__
    trace = [tr(500, 2, True), tr(900, 2, False),      # right arm moved and stopped
             tr(1_500, 0, True), tr(3_000, 0, False),
             tr(4_000, 1, True)]                        # left still moving after 4000
    cmds = [gm.MotionCommand("UP", "left", 100, 1_000, True, 1_600),  # OK read after motion
            gm.MotionCommand("DOWN", "left", 4_100, 4_200, True),   # arm not at rest
            gm.MotionCommand("LEFT", "right", 5_000, 5_100, True),  # nothing follows
            gm.MotionCommand("UP", "left", 6_000, 6_100, False)]    # refused
    a = gm.analyse(cmds, trace, nodes, moving_ticks=[(400, False), (1_400, True)],
                   limit_ns=10_000)
    assert (a.not_at_rest, a.no_motion, a.refused) == (1, 1, 1)
    (s,) = a.samples
    assert (s.moved_ns, s.moved_seen_ns, s.ok_read_ns, s.tick_ns, s.woken) == (
        1_500, 1_507, 1_600, 1_400, True)
    assert s.total_ms == pytest.approx(1_400 / 1e6)
    late = gm.analyse(cmds[:1], trace, nodes, moving_ticks=[(1_501, False)], limit_ns=10_000)
    assert late.samples[0].tick_ns is None      # a tick after the motion is not its tick


def test_written_stamps_are_the_links_own_send_stamps_of_the_same_verb():
    @dataclass
    class Cmd:
        line: str

    @dataclass
    class Rec:
        command: Cmd
        sent_ns: int

    @dataclass
    class Rt:
        verb: str
        sent_ns: int
        rtt_ns: int = 10

    recs = [Rec(Cmd("JOG arm=left axis=+x"), 100), Rec(Cmd("HALT"), 200),
            Rec(Cmd("JOG arm=left axis=-x"), 300), Rec(Cmd("JOG arm=left axis=+y"), 400)]
    rts = [Rt("HELLO", 1), Rt("JOG", 104), Rt("PING", 150), Rt("HALT", 203), Rt("JOG", 302)]
    assert gm.written_stamps(recs, rts) == [104, 203, 302, 400]   # last: no reply, own stamp
    assert gm.ok_read_stamps(recs, rts) == [114, 213, 312, None]


def test_performers_do_whole_opposite_pairs_and_the_script_loads():
    from gesture_bridge.sources.performer import load_script

    plans = gm.plan_performers(2, 7, seed=1)
    assert [g for _, g in plans] == [["UP", "DOWN", "LEFT", "RIGHT"]] * 2
    script = load_script(gm.performer_script(plans[0][0], plans[0][1], 0.6, 0.4))
    assert [s.gesture for s in script.steps] == ["idle", "UP", "idle", "DOWN", "idle", "LEFT",
                                                 "idle", "RIGHT", "idle"]
    assert script.performer.height == pytest.approx(plans[0][0]["height"])
    assert gm.command_arm("JOG arm=right axis=+x") == "right"
    with pytest.raises(ValueError, match="has no arm"):
        gm.command_arm("JOG axis=+x")


# --- latency: statistics, tick windows, the config copy ----------------------------


def test_period_stats_give_rate_jitter_and_overruns_of_stamps():
    stamps = np.array([0.0, 0.002, 0.0041, 0.006, 0.0105])   # one period of 4.5 ms
    rate, j, over = period_stats(stamps, 0.002)
    assert rate == pytest.approx(4 / 0.0105)
    assert j.n == 4 and j.max == pytest.approx(2.5) and over == 1
    assert period_stats(np.array([1.0]), 0.002)[1].n == 0


def test_tick_slice_reads_a_window_of_the_recorders_ring_clamped_to_what_it_holds():
    from decoder.robot import Tick, TickRecorder

    rec = TickRecorder(capacity=4)
    for k in range(6):
        rec.on_tick(Tick(k, k * 0.002, 1e-4, k == 3, k == 3, int(k * 2e6)))
    w = rig.tick_slice(rec, 0)
    assert (w["count0"], w["count1"]) == (3, 6)          # ticks 0..2 overwritten
    np.testing.assert_allclose(w["starts"], [0.006, 0.008, 0.010])
    assert w["woken"].tolist() == [True, False, False]
    assert gm.moving_ticks_of(w) == [(6_000_000, True)]
    assert rig.tick_slice(rec, 4, 5)["starts"].tolist() == [0.008]


def test_servo_rate_copy_changes_only_the_rate(tmp_path):
    from decoder.robot_config import load_robot_config

    path = rig.servo_rate_copy("baxter", 1000.0, str(tmp_path))
    fast, base = load_robot_config(path), load_robot_config("baxter")
    assert fast.servo_rate_hz == 1000.0 and base.servo_rate_hz == 500.0
    assert fast.arms.keys() == base.arms.keys()
    assert rig.drives_modes("both") == ("process", "inproc")
    assert rig.drives_modes("inproc") == ("inproc",)


# --- primitive analysis -----------------------------------------------------------


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_pose_error_is_zero_for_a_common_rigid_motion_and_exact_for_a_squeeze():
    p_l, p_r, r = np.array([0.6, 0.3, 0.0]), np.array([0.6, -0.3, 0.0]), rot_z(0.2)
    rel0 = bp.relative_pose(p_l, r, p_r, r)
    g = rot_z(0.35)                         # both tools turned about the z axis together
    moved = bp.relative_pose(g @ p_l + 0.1, g @ r, g @ p_r + 0.1, g @ r)
    assert bp.pose_error(rel0, moved) == pytest.approx((0.0, 0.0), abs=1e-12)
    squeezed = bp.relative_pose(p_l, r, p_r + [0.0, 0.001, 0.0], r @ rot_z(0.01))
    e_p, e_a = bp.pose_error(rel0, squeezed)
    assert e_p == pytest.approx(0.001) and e_a == pytest.approx(0.01)
    q = (math.sin(0.1), 0.0, 0.0, math.cos(0.1))            # 0.2 rad about x
    np.testing.assert_allclose(quat_xyzw_to_matrix(q)[1:, 1:],
                               [[math.cos(0.2), -math.sin(0.2)], [math.sin(0.2), math.cos(0.2)]])


def test_relative_pose_errors_take_the_max_over_the_sets_against_the_first():
    def fk(q, arm):                          # each arm's tool at its "counts" along x
        return np.array([q[0 if arm == "left" else 2], 0.0, 0.0]), (0.0, 0.0, 0.0, 1.0)

    sets = [(0, (0, 0, 1000, 0)), (1, (10, 0, 1010, 0)), (2, (10, 0, 1013, 0))]
    e_p, e_a, n = bp.relative_pose_errors(sets, fk, ("left", "right"), 1e-3)
    assert (e_p, e_a, n) == (pytest.approx(0.003), 0.0, 3)
    with pytest.raises(MeasurementError, match="no complete TPDO1 set"):
        bp.relative_pose_errors([], fk, ("left", "right"), 1e-3)


def test_analyse_capture_finds_each_arms_first_and_last_moving_tick():
    cap = Capture(changes=[(5, 0, 50), (5, 2, 52), (6, 1, 61), (9, 2, 90), (10, 0, 100)])
    nodes = {"left": LEFT, "right": RIGHT}.__getitem__
    m = bp.analyse_capture("BI_APPROACH", "BI_APPROACH", 1.0, 40, 30, 45, cap,
                           ("left", "right"), nodes, None, 1e-6)
    assert m.ticks == {"left": (5, 10), "right": (5, 9)} and m.first_move_ns == 50
    assert (m.start_sync, m.finish_sync) == (0, 1)
    with pytest.raises(MeasurementError, match="no moving setpoint of arm right"):
        bp.analyse_capture("X", "X", 1.0, 0, None, None, Capture(changes=[(1, 0, 1)]),
                           ("left", "right"), nodes, None, 1e-6)


def test_move_lines_go_there_and_back():
    there, back = bp.move_lines([0.6, 0.3, -0.15], "left", (0.05, -0.05, 0.05))
    assert there == "MOVE arm=left 0.650000 0.250000 -0.100000"
    assert back == "MOVE arm=left 0.600000 0.300000 -0.150000"


# --- the tools end to end ---------------------------------------------------------


def test_bench_latency_quick_prints_the_table_and_the_goals_and_exits_0():
    rc, out = run_tool("bench_latency.py", "--quick", "--drives", "process", "--samples", "100",
                       "--other-samples", "30", "--stop-samples", "20", "--behind-samples", "3",
                       "--load-seconds", "1", "--stop-seconds", "5")
    assert rc == 0 or "FAILED" in out, out   # a loaded host may time out: it must say so
    assert "--- drives process: drives in their own process" in out
    assert "echo floor (asyncio streams, own process)" in out
    assert "stop: STOP written -> all drives disabled (bus stamp)" in out
    assert "STOP behind BI_APPROACH (one write) -> STOP's OK" in out
    assert "servo loop at 1000 Hz under load" in out
    assert "goals (drives process):" in out


def test_bench_gesture_motion_quick_prints_the_table_and_exits_0():
    rc, out = run_tool("bench_gesture_motion.py", "--quick", "--starts", "2", "--drives",
                       "process")
    assert rc == 0 or "FAILED" in out, out   # a loaded host may time out: it must say so
    assert "--- drives process: drives in their own process" in out
    assert "gesture->motion: frame arrival -> first moving RPDO1" in out
    assert "controller: frame arrival -> command written" in out
    assert "goal gesture->motion p99 <= 5 ms (drives process):" in out


def test_bench_primitives_quick_prints_the_tables_and_exits_0():
    rc, out = run_tool("bench_primitives.py", "--quick", "--repeats", "1", "--speed", "1",
                       "--drives", "inproc")
    assert rc == 0 or "FAILED" in out, out   # a loaded host may time out: it must say so
    assert "--- drives inproc: decoder and drives in this process" in out
    assert "start: OK read by the client -> first moving RPDO1" in out
    for verb in ("BI_APPROACH", "BI_EXTRACT", "ROTATE", "MOVE"):
        assert f"\n{verb} " in out
    assert "goal relative pose error <= 1 mm / 0.5 deg" in out


def test_bench_scale_quick_prints_the_tables_and_exits_0():
    rc, out = run_tool("bench_scale.py", "--quick", "--robots", "ur5", "--side-by-side", "1",
                       "--seconds", "1")
    assert rc in (0, 1), out
    assert "(a) one decoder: servo tick and simulated drives, per joint" in out
    assert re.search(r"^ur5\s+6\s+idle\s", out, re.M) and re.search(r"^ur5\s+6\s+jog\s", out, re.M)
    assert "goal 1 Baxter decoders hold 500 Hz side by side:" in out
    assert "ServoLoop.step" in out


def test_bad_arguments_exit_2():
    assert run_tool("bench_gesture_motion.py", "--hold", "0")[0] == 2
    assert run_tool("bench_primitives.py", "--speed", "3")[0] == 2
    assert run_tool("bench_latency.py", "--drives", "elsewhere")[0] == 2
    assert run_tool("bench_scale.py", "--side-by-side", "9")[0] == 2


def run_tool(script: str, *args: str, timeout: float = 600) -> tuple[int, str]:
    """``python tools/SCRIPT ARGS``: (exit status, stdout)."""
    proc = subprocess.run([sys.executable, str(REPO / "tools" / script), *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return proc.returncode, proc.stdout
