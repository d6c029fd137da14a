"""Task program files: strict loading with file:line, save/load round trip, the table."""

import pytest

from gesture_bridge.control.program import Program, ProgramError, load_program, parse_program

GOOD = """\
program: dash
robot: baxter
tasks:
  - task: Pick up traverse
    operations:
      - {op: ROTATE dir=left, gesture: LEFT}
      - {op: BI_APPROACH, gesture: DOWN}
  - task: Place fuse box
    operations:
      - OPEN_GRIPPERS
      - {op: "MOVE arm=left 0.6 0.2 0.0 approach=0.1"}
"""


def test_a_program_loads_with_tasks_operations_gestures_and_lines():
    prog = parse_program(GOOD, "p.yaml")
    assert [t.name for t in prog.tasks] == ["Pick up traverse", "Place fuse box"]
    ops = [(o.op, o.gesture, o.line) for _, o in prog.operations]
    assert ops[:2] == [("ROTATE dir=left", "LEFT", 6), ("BI_APPROACH", "DOWN", 7)]
    assert ops[2] == ("OPEN_GRIPPERS", "", 10)


@pytest.mark.parametrize("bad, where, needle", [
    (GOOD.replace("BI_APPROACH", "BI_FLY"), 7, "unknown operation 'BI_FLY'"),
    (GOOD.replace("ROTATE dir=left", "ROTATE dir=up"), 6, "dir='up'"),
    (GOOD.replace("ROTATE dir=left", "JOG arm=left axis=+x"), 6, "JOG is not a program operation"),
    (GOOD.replace("ROTATE dir=left", "3 BI_APPROACH"), 6, "no sequence number"),
    (GOOD.replace("gesture: LEFT", "gestur: LEFT"), 6, "unknown key 'gestur'"),
    (GOOD.replace("robot: baxter", "robot: baxter\nrobots: 2"), 3, "unknown key 'robots'"),
    (GOOD.replace("    operations:\n      - {op: ROTATE", "    ops:\n      - {op: ROTATE", 1), 5,
     "unknown key 'ops'"),
    ("tasks: [\n", 2, "not valid YAML"),
    ("", 1, "empty program"),
])
def test_bad_programs_are_refused_with_file_and_line(bad, where, needle):
    with pytest.raises(ProgramError) as e:
        parse_program(bad, "p.yaml")
    assert str(e.value).startswith(f"p.yaml:{where}: "), str(e.value)
    assert needle in str(e.value)


def test_save_and_load_round_trip(tmp_path):
    prog = Program(name="dash", robot="baxter")
    prog.add("Pick up traverse", "ROTATE dir=left", "LEFT")
    prog.add("Pick up traverse", "BI_APPROACH", "DOWN")
    prog.add("Place traverse", "BI_EXTRACT", "FORWARD")
    path = tmp_path / "p.yaml"
    prog.save(path)
    again = load_program(path)
    assert [(t.name, [(o.op, o.gesture) for o in t.operations]) for t in again.tasks] == [
        ("Pick up traverse", [("ROTATE dir=left", "LEFT"), ("BI_APPROACH", "DOWN")]),
        ("Place traverse", [("BI_EXTRACT", "FORWARD")])]
    assert "ROTATE dir=left" in again.table() and "Place traverse" in again.table()


def test_adding_a_bad_operation_is_refused():
    with pytest.raises(ProgramError, match="unknown operation"):
        Program().add("t", "FLY", "UP")


@pytest.mark.parametrize("old, new, where, needle", [
    ("program: dash", "program: !!int abc", 1, "program: bad !!int value 'abc'"),
    ("gesture: LEFT", "gesture: !!float x", 6, "gesture: bad !!float value 'x'"),
    ("- OPEN_GRIPPERS", "- !fly OPEN_GRIPPERS", 10, "bad !fly value 'OPEN_GRIPPERS'"),
])
def test_values_yaml_cannot_construct_are_refused_with_file_and_line(old, new, where, needle):
    with pytest.raises(ProgramError) as e:
        parse_program(GOOD.replace(old, new), "p.yaml")
    assert str(e.value).startswith(f"p.yaml:{where}: "), str(e.value)
    assert needle in str(e.value)


def test_every_bad_operation_is_reported_at_once():
    bad = GOOD.replace("BI_APPROACH", "BI_FLY").replace("OPEN_GRIPPERS", "JOG arm=left axis=+x")
    with pytest.raises(ProgramError) as e:
        parse_program(bad, "p.yaml")
    lines = str(e.value).splitlines()
    assert [line.split(": ", 1)[0] for line in lines] == ["p.yaml:7", "p.yaml:10"], lines


def test_a_program_file_that_is_not_utf8_is_refused_with_its_line(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_bytes(GOOD.encode().replace(b"robot: baxter", b"robot: bax\xc3", 1))
    with pytest.raises(ProgramError, match=rf"^{path}:2: not UTF-8 text"):
        load_program(path)
