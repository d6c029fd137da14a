"""Each request class of the protocol says whether it moves the robot, whether it needs the
control role and whether a taught program may hold it; everyone asks the class."""

from __future__ import annotations

from decoder import protocol as p
from gesture_bridge.control.program import PROGRAM_VERBS


def roles(flag: str) -> set[str]:
    return {verb for verb, t in p.REQUEST_TYPES.items() if getattr(t, flag)}


def test_jogs_servo_targets_and_planned_motions_move_the_robot_and_nothing_else_does():
    assert roles("moves_robot") == {"JOG", "SERVO", "MOVE", "GRIP", *p.PRIMITIVES}
    for line in ("STOP", "HALT", "ENABLE", "SPEED 0.5", "FRAME base", "PING", "STATE",
                 "HELLO role=control", "QUIT", "SUBSCRIBE state"):
        assert not p.parse_request(line).moves_robot, line


def test_the_control_role_is_needed_to_move_the_robot_or_change_how_it_will_move():
    needs = {verb for verb, t in p.REQUEST_TYPES.items() if t().needs_control}
    assert needs == roles("moves_robot") | {"ENABLE", "FRAME"}
    assert p.parse_request("SPEED 0.5").needs_control
    assert not p.parse_request("SPEED").needs_control   # reading the override: anyone greeted
    assert not p.parse_request("STOP").needs_control    # anyone may stop the robot


def test_a_program_holds_planned_motions_and_the_speed_override_but_no_streamed_motion():
    assert roles("programmable") == {"MOVE", "GRIP", "SPEED", *p.PRIMITIVES}
    assert PROGRAM_VERBS == roles("programmable")
    assert not {"JOG", "SERVO"} & roles("programmable")
