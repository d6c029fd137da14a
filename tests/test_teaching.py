"""Directives and teaching, pure: GestureControl's @mode and @arm, Teaching's @task, @save and
program recording, without sockets, asyncio or clocks."""

from decoder import protocol as p
from gesture_bridge.control.gesture import Command, GestureControl
from gesture_bridge.control.program import DASHBOARD_TASKS
from gesture_bridge.control.teaching import SaveProgram, Teaching
from gesture_bridge.recognizers.events import GestureEvent


def ev(gesture, phase, t, modality="hand", progress=None):
    return GestureEvent(gesture, phase, t, int(t * 1e9), modality, progress=progress)


def control(bindings, **kw):
    def bind(gesture, mode):
        line = bindings.get(gesture)
        return line.format(arm=c.arm) if line is not None else None

    c = GestureControl(bind, frozenset({"SWIPE_UP", "SWIPE_DOWN"}), **kw)
    return c


def lines(cmds):
    return [c.line for c in cmds]


def directive(line, gesture="SWIPE_DOWN", t=1.0):
    return Command(line, "directive", gesture, t, 0)


# --- @arm, @mode: GestureControl --------------------------------------------------------


def test_arm_next_steps_through_the_robots_arms_then_both_and_the_binder_follows():
    c = control({"OPEN_PALM": "@arm next", "SWIPE_UP": "JOG arm={arm} axis=+x ttl=1"})
    seen = []
    for i in range(4):
        assert c.on_event(ev("OPEN_PALM", "start", 1.0 + i)) == []
        seen.append(c.arm)
    assert seen == ["right", "both", "left", "right"]
    assert "OPEN_PALM: arm left → right" in c.feedback[0]
    assert lines(c.on_event(ev("SWIPE_UP", "start", 9.0))) == ["JOG arm=right axis=+x ttl=1"]


def test_arm_on_a_one_armed_robot_has_no_both_and_progress_names_the_arm_it_selects():
    c = control({"OPEN_PALM": "@arm next"}, arms=("left",))
    assert c.arm_choices == ("left",)
    c.on_event(ev("OPEN_PALM", "progress", 0.5, progress=0.4))
    assert c.feedback[-1].endswith("OPEN_PALM: arming arm=left 40%")
    c.on_event(ev("OPEN_PALM", "start", 1.0))
    assert c.arm == "left"


def test_arm_switch_halts_the_other_modalitys_jog():
    c = control({"UP": "JOG arm={arm} axis=+x", "OPEN_PALM": "@arm right"})
    c.on_event(ev("UP", "start", 1.0, modality="body"))
    assert lines(c.on_event(ev("OPEN_PALM", "start", 1.5))) == ["HALT"]
    assert c.active == {} and c.arm == "right"
    assert c.feedback[-1].endswith("OPEN_PALM: arm left → right: HALT")


def test_an_arm_the_robot_lacks_is_feedback_naming_gesture_and_directive():
    c = control({"OPEN_PALM": "@arm both"}, arms=("left",))
    assert c.on_event(ev("OPEN_PALM", "start", 1.0)) == []
    assert c.arm == "left"
    assert "OPEN_PALM: @arm both: this robot has no arm 'both' (left)" in c.feedback[-1]


def test_mode_next_cycles_and_an_unknown_mode_names_gesture_and_directive():
    c = control({"SWIPE3_LEFT": "@mode next", "SWIPE3_RIGHT": "@mode teach"},
                modes=("program", "jog"), mode="program")
    c.on_event(ev("SWIPE3_LEFT", "start", 1.0))
    assert c.mode == "jog"
    assert c.on_event(ev("SWIPE3_RIGHT", "start", 2.0)) == []
    assert c.mode == "jog"
    assert "SWIPE3_RIGHT: @mode teach: no mode 'teach' (modes: program, jog)" in c.feedback[-1]


def test_malformed_directives_are_feedback_never_an_exception():
    c = control({"A": "@task", "B": "@arm sideways", "C": "@fly away", "D": "@save now"})
    for i, g in enumerate("ABCD"):
        assert c.on_event(ev(g, "start", float(i))) == []
    a, b, cc, d = c.feedback
    assert "A: '@task' ignored: @task next | @task NAME" in a and "exactly one argument" in a
    assert "B: '@arm sideways' ignored: @arm 'sideways': use left, right, both or next" in b
    assert "C: '@fly away' ignored: unknown controller directive '@fly'" in cc
    assert "D: '@save now' ignored: @save takes no argument" in d


def test_task_and_save_leave_gesture_control_as_directive_commands():
    c = control({"SWIPE_DOWN": "@task next", "SWIPE_UP": "@save"})
    out = c.on_event(ev("SWIPE_DOWN", "start", 1.0)) + c.on_event(ev("SWIPE_UP", "start", 2.0))
    assert [(x.line, x.kind, x.gesture) for x in out] == [
        ("@task next", "directive", "SWIPE_DOWN"), ("@save", "directive", "SWIPE_UP")]


# --- @task, @save: Teaching -------------------------------------------------------------


def test_task_next_and_task_name_switch_the_task_being_taught():
    t = Teaching("out/prog.yaml")
    assert t.current_task == DASHBOARD_TASKS[0]
    assert t.on_directive(directive("@task next")) is None
    assert t.current_task == DASHBOARD_TASKS[1]
    assert t.feedback[-1].endswith(f"SWIPE_DOWN: now teaching task {DASHBOARD_TASKS[1]!r}")
    t.on_directive(directive(f"@task {DASHBOARD_TASKS[3].replace(' ', '_')}"))  # no such
    assert t.current_task == DASHBOARD_TASKS[1]
    t.select_task(DASHBOARD_TASKS[3], 2.0)
    assert t.current_task == DASHBOARD_TASKS[3]
    for _ in range(2):
        t.on_directive(directive("@task next"))
    assert t.current_task == "Task 6"                      # past the list: numbered


def test_an_unknown_task_names_gesture_directive_and_the_tasks():
    t = Teaching(None, tasks=("wire", "screw"))
    t.on_directive(directive("@task glue", gesture="SWIPE_LEFT"))
    assert t.current_task == "wire"
    assert "SWIPE_LEFT: @task glue: no task 'glue' (tasks: wire, screw, or next)" in t.feedback[-1]


def test_bad_teaching_directives_name_gesture_and_directive():
    t = Teaching("p.yaml")
    for line in ("@task", "@save please", "@mode jog", "@arm left", "@frobnicate"):
        assert t.on_directive(directive(line, gesture="G")) is None
    assert t.current_task == DASHBOARD_TASKS[0]
    assert len(t.feedback) == 5
    assert all(f"G: {line!r} ignored: " in fb for line, fb in zip(
        ("@task", "@save please", "@mode jog", "@arm left", "@frobnicate"), t.feedback))
    assert "@mode is not a teaching directive (@task, @save)" in t.feedback[2]


def test_save_asks_the_shell_to_write_this_program_and_hears_how_it_went():
    t = Teaching("out/dash.yaml")
    req = t.on_directive(directive("@save", gesture="SWIPE_UP", t=3.5))
    assert isinstance(req, SaveProgram)
    assert req.path == "out/dash.yaml" and req.program is t.program and req.t == 3.5
    assert t.program.name == "dash" and t.feedback == []   # nothing said until it is written
    t.saved(req)
    assert t.feedback[-1] == "[    3.500] program saved to out/dash.yaml (0 operations)"
    t.saved(req, error="Permission denied")
    assert "program NOT saved to out/dash.yaml: Permission denied" in t.feedback[-1]


def test_save_with_no_program_file_says_so_and_asks_nothing():
    t = Teaching(None)
    assert not t.teaching and t.program is None
    assert t.on_directive(directive("@save", gesture="SWIPE_UP")) is None
    assert "SWIPE_UP: @save: not teaching (start with --program FILE)" in t.feedback[-1]
    assert t.save(4.0) is None
    assert t.feedback[-1] == "[    4.000] @save: not teaching (start with --program FILE)"


def ok(motion):
    return p.Ok(1, (("motion", motion),))


def done(motion, name="DONE", **extra):
    return p.Event(name, (("motion", motion), *extra.items()))


def cmd(line, gesture, t=1.0):
    return Command(line, "other", gesture, t, 0)


def test_an_operation_confirmed_in_program_mode_is_taught_when_done_under_its_task():
    t = Teaching("p.yaml")
    t.on_reply(cmd("ROTATE dir=left", "LEFT"), ok("7"), "program")
    t.on_directive(directive("@task next"))                # switching before DONE
    assert t.pending == 1 and t.program.operations == []
    t.on_decoder_event(done("7"), 5.0)
    assert [(task.name, o.op, o.gesture) for task, o in t.program.operations] == [
        (DASHBOARD_TASKS[0], "ROTATE dir=left", "LEFT")]
    assert t.feedback[-1] == (f"[    5.000] taught: {DASHBOARD_TASKS[0]} / ROTATE dir=left "
                              "(LEFT), 1 operation(s) so far")
    t.on_decoder_event(done("7"), 5.1)                     # a second end teaches nothing
    assert len(t.program.operations) == 1 and t.pending == 0


def test_aborted_jog_mode_refused_and_non_program_verbs_are_not_taught():
    t = Teaching("p.yaml")
    t.on_reply(cmd("BI_APPROACH", "DOWN"), ok("1"), "program")
    t.on_decoder_event(done("1", "ABORTED", reason="stop"), 2.0)
    assert "not taught: BI_APPROACH was aborted (stop)" in t.feedback[-1]
    t.on_reply(cmd("BI_APPROACH", "DOWN"), ok("2"), "jog")                  # not program mode
    t.on_reply(cmd("JOG arm=left axis=+x", "UP"), ok("3"), "program")       # not an operation
    t.on_reply(cmd("BI_APPROACH", "DOWN"), p.Err(4, p.ErrorCode.STATE, "drives"), "program")
    for m in "234":
        t.on_decoder_event(done(m), 3.0)
    assert t.program.operations == [] and t.pending == 0


def test_without_a_program_file_nothing_is_recorded():
    t = Teaching(None)
    t.on_reply(cmd("BI_APPROACH", "DOWN"), ok("1"), "program")
    t.on_decoder_event(done("1"), 2.0)
    assert t.pending == 0 and t.feedback == []


def test_a_lost_link_drops_the_operations_still_waiting():
    t = Teaching("p.yaml")
    t.on_reply(cmd("BI_INSERT", "BACKWARD"), ok("5"), "program")
    t.on_link_down(6.0)
    assert t.pending == 0
    assert "link lost: not taught (their end was not seen): BI_INSERT" in t.feedback[-1]
    t.on_decoder_event(done("5"), 7.0)                     # a new decoder's motion 5
    assert t.program.operations == []
    t.on_link_down(8.0)                                    # nothing waiting: nothing said
    assert len(t.feedback) == 1
