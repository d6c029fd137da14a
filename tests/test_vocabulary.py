"""Vocabulary YAML: the shipped files, strict file:line errors, bindings, merge and lint."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.recognizers import HandPoseSpec, PostureSpec, SwipeSpec
from gesture_bridge.vocabulary import (
    Vocabulary,
    VocabularyError,
    check_vocabularies,
    load_vocabulary,
    merge,
    overlaps,
    parse_quantity,
    parse_vocabulary,
    run_check,
)

VOCABS = Path(__file__).resolve().parents[1] / "vocabularies"
BODY = VOCABS / "body_jog.yaml"
HAND = VOCABS / "hand_jog.yaml"


def line_of(text: str, needle: str, nth: int = 1) -> int:
    """1-based line of the ``nth`` line containing ``needle``."""
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if needle in line]
    return hits[nth - 1]


def errors_of(text: str, name: str = "v.yaml") -> list[str]:
    with pytest.raises(VocabularyError) as info:
        parse_vocabulary(text, name)
    assert str(info.value) == "\n".join(info.value.errors)
    return info.value.errors


def assert_error(text: str, needle: str, message: str, nth: int = 1) -> None:
    expected = f"v.yaml:{line_of(text, needle, nth)}: {message}"
    errors = errors_of(text)
    assert any(e.startswith(expected) for e in errors), f"{expected!r} not in {errors}"


BODY_OK = """\
vocabulary: test
modality: body
modes: [jog, program]
defaults: {hold: 200ms, release: 0.15s}
gestures:
  UP:
    kind: posture
    all:
      - above: [right_wrist, head]
        margin: 0.1 torso
      - direction: {segment: [left_shoulder, left_wrist], axis: down, within: 35deg}
  STOP:
    kind: posture
    stop: true
    hold: 100ms
    all:
      - above: [left_wrist, head]
      - above: [right_wrist, head]
bindings:
  UP: {jog: "JOG arm={arm} axis=+x", program: "HALT"}
  STOP: "STOP"
"""

HAND_OK = """\
vocabulary: hands
modality: hand
gestures:
  FLICK:
    kind: swipe
    fingers: 1
    extended: [index]
    direction: up
    min_speed: 800mm/s
  GRIP:
    kind: hand_pose
    stop: true
    grab: [0.8, 1]
bindings:
  FLICK: "JOG arm={arm} axis=+z speed={speed}"
  GRIP: STOP
"""


# --- the shipped vocabularies ----------------------------------------------------------

def test_the_shipped_vocabularies_lint_clean():
    errors, warnings = check_vocabularies([BODY, HAND])
    assert errors == [] and warnings == []


def test_the_body_vocabulary_reproduces_the_papers_postures_and_mapping():
    v = load_vocabulary(BODY)
    assert list(v.gestures) == ["UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD", "STOP"]
    assert all(g.kind == "posture" and g.modality == "body" for g in v.gestures.values())
    axes = {"UP": "+x", "DOWN": "-x", "LEFT": "+y", "RIGHT": "-y", "FORWARD": "+z",
            "BACKWARD": "-z"}
    for g, axis in axes.items():
        assert v.command_for(g, arm="right") == f"JOG arm=right axis={axis}"
    assert v.command_for("STOP") == "STOP"
    assert v.stop_gestures == ("STOP",)
    assert v.modes == ("jog",) and v.default_mode == "jog"
    text = BODY.read_text()
    assert "we name" in text and "RIGHT" in text      # the documented ambiguity choice


def test_the_hand_vocabulary_reproduces_the_papers_swipes_and_mapping():
    v = load_vocabulary(HAND)
    assert list(v.gestures) == ["SWIPE_UP", "SWIPE_DOWN", "SWIPE_LEFT", "SWIPE_RIGHT",
                                "SWIPE3_RIGHT", "SWIPE3_LEFT", "FIST", "OPEN_PALM"]
    axes = {"SWIPE_UP": "+x", "SWIPE_DOWN": "-x", "SWIPE_LEFT": "+y", "SWIPE_RIGHT": "-y",
            "SWIPE3_RIGHT": "+z", "SWIPE3_LEFT": "-z"}
    for g, axis in axes.items():
        assert v.command_for(g, arm="left") == f"JOG arm=left axis={axis} ttl=1"
        spec = v.gestures[g].spec
        assert isinstance(spec, SwipeSpec)
        assert spec.min_length == pytest.approx(0.15) and spec.min_speed == pytest.approx(1.0)
    fingers = {g: v.gestures[g].spec.fingers for g in axes}
    assert fingers == {"SWIPE_UP": 1, "SWIPE_DOWN": 1, "SWIPE_LEFT": 2, "SWIPE_RIGHT": 2,
                       "SWIPE3_RIGHT": 3, "SWIPE3_LEFT": 3}
    assert v.gestures["SWIPE_LEFT"].spec.direction == (-1.0, 0.0, 0.0)
    assert v.stop_gestures == ("FIST",) and v.command_for("FIST") == "STOP"
    assert v.command_for("OPEN_PALM", arm="left") == "@arm next"


def test_load_gives_specs_in_si_units():
    v = parse_vocabulary(BODY_OK)
    up = v.gestures["UP"].spec
    assert isinstance(up, PostureSpec)
    assert up.timing.hold == pytest.approx(0.2) and up.timing.release == pytest.approx(0.15)
    assert up.conditions[0].margin.value == pytest.approx(0.1)
    assert up.conditions[0].margin.basis == "torso"
    assert up.conditions[1].within == pytest.approx(math.radians(35))
    stop = v.gestures["STOP"].spec
    assert stop.stop and stop.timing.hold == pytest.approx(0.1)
    assert v.gestures["UP"].where == f"<string>:{line_of(BODY_OK, '  UP:')}"
    h = parse_vocabulary(HAND_OK)
    assert h.gestures["FLICK"].spec.min_speed == pytest.approx(0.8)
    grip = h.gestures["GRIP"].spec
    assert isinstance(grip, HandPoseSpec) and grip.grab == (0.8, 1.0)


# --- bindings ----------------------------------------------------------------------------

def test_command_for_substitutes_placeholders_per_mode():
    v = parse_vocabulary(BODY_OK)
    assert v.command_for("UP", arm="left") == "JOG arm=left axis=+x"      # default mode: jog
    assert v.command_for("UP", "program") == "HALT"
    assert v.command_for("STOP", "program") == "STOP"
    with pytest.raises(ValueError, match="unknown mode"):
        v.command_for("UP", "teach")
    with pytest.raises(ValueError, match=r"\{arm\}"):
        v.command_for("UP", "jog")
    with pytest.raises(KeyError):
        v.command_for("NOPE")
    h = parse_vocabulary(HAND_OK)
    assert h.command_for("FLICK", arm="both", speed=0.3) == "JOG arm=both axis=+z speed=0.3"


def test_a_mode_missing_from_a_per_mode_binding_sends_nothing_there():
    text = BODY_OK.replace('program: "HALT"}', 'program: null}')
    v = parse_vocabulary(text)
    assert v.command_for("UP", "program") is None


# --- every error, with its line ---------------------------------------------------------

def test_an_unknown_key_is_an_error_with_a_suggestion():
    text = BODY_OK.replace("    hold: 100ms", "    hlod: 100ms")
    assert_error(text, "hlod", "unknown key 'hlod' in gesture 'STOP' (did you mean 'hold'?)")
    text = BODY_OK.replace("modes:", "mdoes:")
    assert_error(text, "mdoes", "unknown key 'mdoes' in the vocabulary (did you mean 'modes'?)")
    text = BODY_OK.replace("        margin: 0.1 torso", "        margn: 0.1 torso")
    assert_error(text, "margn", "unknown key 'margn' in a 'above' condition "
                                "(did you mean 'margin'?)")


def test_an_unknown_joint_is_an_error_with_a_suggestion():
    text = BODY_OK.replace("[right_wrist, head]", "[right_wrsit, head]", 1)
    assert_error(text, "right_wrsit",
                 "unknown joint 'right_wrsit' (did you mean 'right_wrist'?)")


def test_a_joint_not_in_every_layout_needs_the_layout_declared():
    text = BODY_OK.replace("[right_wrist, head]", "[right_hand_tip, head]", 1)
    assert_error(text, "right_hand_tip",
                 "joint 'right_hand_tip' is not in every layout (declare layout: kinect_v2)")
    v = parse_vocabulary(text.replace("modality: body", "modality: body\nlayout: kinect_v2"))
    assert v.layout == "kinect_v2"


def test_an_unknown_gesture_kind_is_an_error():
    text = BODY_OK.replace("kind: posture", "kind: postur", 1)
    assert_error(text, "postur", "unknown gesture kind 'postur' (did you mean 'posture'?)")


def test_a_kind_of_the_other_modality_is_an_error():
    text = BODY_OK.replace("  STOP:\n    kind: posture", "  STOP:\n    kind: hand_pose")
    assert_error(text, "kind: hand_pose", "kind 'hand_pose' is a hand gesture, but this "
                                          "vocabulary's modality is body")


def test_a_bad_unit_is_an_error_naming_the_units():
    text = HAND_OK.replace("800mm/s", "800mps")
    assert_error(text, "800mps", "bad unit 'mps' for speed (use m/s, mm/s)")
    text = BODY_OK.replace("hold: 200ms", "hold: 200 sec")
    assert_error(text, "200 sec", "bad unit 'sec' for duration (use s, ms)")
    text = BODY_OK.replace("within: 35deg", "within: 35 degrees")
    assert_error(text, "35 degrees", "bad unit 'degrees' for angle (use deg, rad)")
    text = BODY_OK.replace("0.1 torso", "0.1 furlong")
    assert_error(text, "furlong", "bad unit 'furlong' for length (use m, mm, cm, torso, shoulder)")
    text = HAND_OK.replace("800mm/s", "fast")
    assert_error(text, "fast", "bad value 'fast' for speed")


def test_a_value_out_of_range_is_an_error():
    text = BODY_OK.replace("within: 35deg", "within: 200deg")
    assert_error(text, "200deg", "within 200deg is out of range (0deg, 180deg]")
    text = BODY_OK.replace("hold: 200ms", "hold: -1s")
    assert_error(text, "-1s", "hold -1s is out of range")
    text = HAND_OK.replace("grab: [0.8, 1]", "grab: [0.8, 1.5]")
    assert_error(text, "grab:", "grab 1.5 is out of range [0, 1]")
    text = HAND_OK.replace("grab: [0.8, 1]", "grab: [0.9, 0.2]")
    assert_error(text, "grab:", "grab range [0.9, 0.2] is empty")
    text = HAND_OK.replace("fingers: 1", "fingers: 7")
    assert_error(text, "fingers: 7", "fingers must be a number of extended fingers 0..5")


def test_a_gesture_defined_twice_is_an_error_naming_both_lines():
    text = BODY_OK.replace("  STOP:\n    kind: posture", "  UP:\n    kind: posture")
    first = line_of(text, "  UP:")
    assert_error(text, "  UP:", f"gesture 'UP' defined twice (first at v.yaml:{first})", nth=2)


def test_a_gesture_without_a_binding_is_an_error():
    text = BODY_OK.replace('  STOP: "STOP"\n', "")
    assert_error(text, "  STOP:", "gesture 'STOP' is not bound")


def test_a_binding_for_an_unknown_gesture_is_an_error():
    text = BODY_OK + '  UPP: "HALT"\n'
    assert_error(text, "UPP", "binding for unknown gesture 'UPP' (did you mean 'UP'?)")


def test_a_binding_to_an_unknown_verb_is_an_error():
    text = BODY_OK.replace('"JOG arm', '"JOGG arm')
    assert_error(text, "JOGG", "the binding of 'UP': unknown verb 'JOGG' (did you mean 'JOG'?)")


def test_a_binding_the_protocol_rejects_is_an_error():
    text = BODY_OK.replace("axis=+x", "axis=+w")
    assert_error(text, "axis=+w", "the binding of 'UP': BAD_ARG: JOG: axis='+w' is not one of")
    text = BODY_OK.replace('"STOP"', '"7 STOP"')
    assert_error(text, '"7 STOP"', "the binding of 'STOP': a binding must not start with a "
                                   "sequence number")
    text = BODY_OK.replace("{arm}", "{side}")
    assert_error(text, "{side}", "the binding of 'UP': unknown placeholder {side}")


def test_bindings_per_mode_need_declared_modes():
    text = BODY_OK.replace("program: \"HALT\"", "teach: \"HALT\"")
    assert_error(text, "teach:", "unknown mode 'teach' in the binding of 'UP'")
    text = BODY_OK.replace("modes: [jog, program]\n", "")
    assert_error(text, "  UP: {jog", "per-mode binding of 'UP' but the vocabulary declares "
                                     "no modes")


def test_a_stop_gesture_must_send_a_command_in_every_mode():
    text = BODY_OK.replace('  STOP: "STOP"', '  STOP: {jog: "STOP"}')
    assert_error(text, '  STOP: {jog', "stop gesture 'STOP' must send a command in every mode "
                                       "(none in: program)")
    text = BODY_OK.replace('  STOP: "STOP"', "  STOP: null")
    assert_error(text, "  STOP: null", "stop gesture 'STOP' must send a command")


def test_structural_errors_carry_lines():
    assert_error(BODY_OK.replace("vocabulary: test\n", ""), "modality", "missing key 'vocabulary'")
    text = BODY_OK.replace("        margin: 0.1 torso\n", "").replace(
        "      - above: [right_wrist, head]\n", "      - above: [right_wrist]\n", 1)
    assert_error(text, "[right_wrist]", "above needs two joints [a, b], got 1")
    text = BODY_OK.replace("- above: [left_wrist, head]", "- abov: [left_wrist, head]")
    assert_error(text, "abov:", "a condition needs one of above, below")
    text = BODY_OK.replace("axis: down", "axis: dwon")
    assert_error(text, "dwon", "unknown axis 'dwon'")
    text = HAND_OK.replace("direction: up", "direction: upward")
    assert_error(text, "upward", "unknown direction 'upward'")
    text = HAND_OK.replace("    grab: [0.8, 1]", "    hold: 1s\n    grab: [0.8, 1]").replace(
        "    min_speed: 800mm/s", "    min_speed: 800mm/s\n    release: 1s")
    assert_error(text, "release: 1s", "unknown key 'release' in gesture 'FLICK'")
    assert "(a swipe is discrete" in "\n".join(errors_of(text))
    text = HAND_OK.replace("extended: [index]", "extended: [indx]")
    assert_error(text, "indx", "unknown finger 'indx' (did you mean 'index'?)")


def test_yaml_syntax_errors_carry_the_line():
    text = BODY_OK.replace("  UP:\n", "  UP: [\n")
    errors = errors_of(text)
    assert len(errors) == 1 and errors[0].startswith("v.yaml:") and "YAML syntax error" in errors[0]
    assert errors_of("") == ["v.yaml:1: empty vocabulary"]
    assert errors_of("- a\n- b\n") == ["v.yaml:1: the vocabulary must be a mapping"]


def test_every_error_is_reported_at_once_in_line_order():
    text = BODY_OK.replace("hold: 200ms", "hold: 2mps").replace("right_wrist", "right_wrsit", 1)
    text = text.replace('"STOP"', '"STOPP"')
    errors = errors_of(text)
    assert len(errors) == 3
    lines = [int(e.split(":")[1]) for e in errors]
    assert lines == sorted(lines)


def test_loading_is_all_or_nothing(tmp_path):
    path = tmp_path / "v.yaml"
    path.write_text(BODY_OK)
    good = load_vocabulary(path)
    path.write_text(BODY_OK.replace("axis=+x", "axis=+q"))
    with pytest.raises(VocabularyError):
        load_vocabulary(path)
    # the vocabulary loaded before is untouched and still works
    assert good.command_for("UP", arm="left") == "JOG arm=left axis=+x"
    with pytest.raises(TypeError):
        good.gestures["X"] = None  # type: ignore[index]


def test_parse_quantity_units():
    assert parse_quantity("150mm", "length") == (pytest.approx(0.15), "mm")
    assert parse_quantity(0.15, "length") == (0.15, "m")
    assert parse_quantity("1000mm/s", "speed") == (pytest.approx(1.0), "mm/s")
    assert parse_quantity("30deg", "angle")[0] == pytest.approx(math.pi / 6)
    assert parse_quantity("0.5rad", "angle") == (0.5, "rad")
    assert parse_quantity("200ms", "duration")[0] == pytest.approx(0.2)
    assert parse_quantity("0.15 torso", "body length") == (0.15, "torso")
    assert parse_quantity("1e3", "duration") == (1000.0, "s")
    for bad in ("1 m/s", "fast", True, None, "nan"):
        with pytest.raises(ValueError):
            parse_quantity(bad, "length")


# --- merge -------------------------------------------------------------------------------

def test_merge_joins_body_and_hand_and_unions_modes():
    v = merge([parse_vocabulary(BODY_OK, "b.yaml"), parse_vocabulary(HAND_OK, "h.yaml")])
    assert isinstance(v, Vocabulary)
    assert v.modalities == ("body", "hand") and v.modes == ("jog", "program")
    assert v.stop_gestures == ("STOP", "GRIP")
    assert v.command_for("GRIP", "program") == "STOP"
    assert v.sources == ("b.yaml", "h.yaml")
    assert {type(r).__name__ for r in v.recognizers()} == {
        "PostureRecognizer", "SwipeRecognizer", "HandPoseRecognizer"}


def test_merge_rejects_a_gesture_name_defined_in_two_files():
    hand = HAND_OK.replace("GRIP", "STOP")
    with pytest.raises(VocabularyError) as info:
        merge([parse_vocabulary(BODY_OK, "b.yaml"), parse_vocabulary(hand, "h.yaml")])
    (msg,) = info.value.errors
    assert msg == (f"h.yaml:{line_of(hand, '  STOP:')}: gesture 'STOP' is defined twice: here "
                   f"and at b.yaml:{line_of(BODY_OK, '  STOP:')}")


def test_merge_checks_that_stops_still_cover_every_mode():
    body = BODY_OK.replace('  STOP: "STOP"', '  STOP: {jog: STOP, program: STOP}')
    hand = HAND_OK.replace("vocabulary: hands", "vocabulary: hands\nmodes: [teach]").replace(
        "  GRIP: STOP", "  GRIP: {teach: STOP}")
    with pytest.raises(VocabularyError, match="sends nothing in mode"):
        merge([parse_vocabulary(body, "b.yaml"), parse_vocabulary(hand, "h.yaml")])


# --- the linter ---------------------------------------------------------------------------

OVERLAP = """\
vocabulary: overlap
modality: body
gestures:
  RAISED:
    kind: posture
    all:
      - direction: {segment: [right_shoulder, right_wrist], axis: up, within: 35deg}
  HIGH:
    kind: posture
    all:
      - above: [right_wrist, head]
  LOW:
    kind: posture
    all:
      - below: [right_wrist, right_hip]
bindings: {RAISED: HALT, HIGH: HALT, LOW: HALT}
"""


def test_the_linter_warns_about_postures_that_can_match_the_same_frames(tmp_path):
    path = tmp_path / "o.yaml"
    path.write_text(OVERLAP)
    errors, warnings = check_vocabularies([path])
    assert errors == []
    overlap = [w for w in warnings if "can match the same frames" in w]
    assert len(overlap) == 1
    assert overlap[0].startswith(f"{path}:4: gestures 'RAISED' and 'HIGH' ({path}:8)")
    assert any("no stop gesture" in w for w in warnings)


def test_the_linter_warns_about_overlapping_hand_gestures(tmp_path):
    text = HAND_OK.replace("  GRIP:\n", """\
  POINT:
    kind: hand_pose
    extended: [index]
  FLICK2:
    kind: swipe
    direction: [0.3, 0, 1]
    within: 40deg
  PALM:
    kind: hand_pose
    count: [4, 5]
    grab: [0, 0.3]
  OPEN:
    kind: hand_pose
    count: 5
  GRIP:
""").replace("  GRIP: STOP", "  GRIP: STOP\n  POINT: null\n  FLICK2: null\n  PALM: null\n"
                      "  OPEN: null")
    path = tmp_path / "h.yaml"
    path.write_text(text)
    errors, warnings = check_vocabularies([path])
    assert errors == []
    pairs = {tuple(w.split("gestures ")[1].split(" (")[0].split(" and ")) for w in warnings}
    assert ("'FLICK'", "'FLICK2'") in pairs            # direction cones meet
    assert ("'POINT'", "'FLICK'") in pairs             # the pose holds through the swipe
    assert ("'PALM'", "'OPEN'") in pairs               # 5 fingers with grab 0 is both
    assert ("'POINT'", "'GRIP'") in pairs              # nothing keeps a gripping hand's index in
    assert not any("'GRIP'" in p and "'PALM'" in p for p in pairs)   # grab ranges disjoint


def test_the_linter_reports_errors_of_every_file_and_exits_1(tmp_path):
    a = tmp_path / "a.yaml"
    a.write_text(BODY_OK.replace("right_wrist", "right_wrsit", 1))
    b = tmp_path / "b.yaml"
    b.write_text(HAND_OK.replace("800mm/s", "800mps"))
    errors, _ = check_vocabularies([a, b, tmp_path / "missing.yaml"])
    assert [e.split(":")[0] for e in errors] == [str(a), str(b), str(tmp_path / "missing.yaml")]
    assert "cannot read" in errors[2]
    out = io.StringIO()
    assert run_check([a], out) == 1
    assert "unknown joint 'right_wrsit'" in out.getvalue()
    out = io.StringIO()
    assert run_check([BODY, HAND], out) == 0
    assert out.getvalue().strip() == "2 vocabularies OK"


# --- pointing (vocabularies/pointing.yaml) ----------------------------------------------

POINTING = VOCABS / "pointing.yaml"

POINT_OK = """\
vocabulary: p
modality: hand
gestures:
  POINT:
    kind: pointing
    finger: index
    joints: [pip, tip]
    thumb: curled
    max_speed: 300mm/s
    steadiness: 3deg
    window: 250ms
    hold: 150ms
  PISTOL:
    kind: hand_pose
    extended: [index, thumb]
    curled: [middle, ring, pinky]
bindings:
  POINT: null
  PISTOL: "MOVE arm={arm} {target} approach={approach}"
"""


def test_the_pointing_vocabulary_lints_clean_with_the_others():
    errors, warnings = check_vocabularies([POINTING, HAND, BODY])
    assert errors == [] and warnings == []
    v = load_vocabulary(POINTING)
    assert [(n, g.kind) for n, g in v.gestures.items()] == [("POINT", "pointing"),
                                                           ("PISTOL", "hand_pose")]
    assert v.command_for("PISTOL", arm="left", target="0.6 0.1 -0.2", approach="0.1") == \
        "MOVE arm=left 0.6 0.1 -0.2 approach=0.1"


def test_a_pointing_gesture_loads_in_si_units():
    from gesture_bridge.recognizers import PointingSpec

    spec = parse_vocabulary(POINT_OK, "v.yaml").gestures["POINT"].spec
    assert isinstance(spec, PointingSpec)
    assert (spec.finger, spec.joints, spec.thumb) == ("index", ("pip", "tip"), "curled")
    assert spec.max_speed == pytest.approx(0.3) and spec.window == pytest.approx(0.25)
    assert spec.steadiness == pytest.approx(math.radians(3.0))
    assert spec.timing.hold == pytest.approx(0.15)
    assert spec.curled == {"thumb", "middle", "ring", "pinky"} and spec.extended == {"index"}


def test_bad_pointing_parameters_are_errors_with_lines():
    assert_error(POINT_OK.replace("finger: index", "finger: thumb"), "finger: thumb",
                 "pointing finger must be index, middle, ring or pinky, got 'thumb'")
    assert_error(POINT_OK.replace("[pip, tip]", "[pip, nail]"), "[pip, nail]",
                 "unknown finger joint 'nail'")
    assert_error(POINT_OK.replace("[pip, tip]", "[tip, tip]"), "[tip, tip]",
                 "joints [tip, tip] is one joint twice")
    assert_error(POINT_OK.replace("[pip, tip]", "[tip]"), "[tip]", "joints needs two joints")
    assert_error(POINT_OK.replace("thumb: curled", "thumb: out"), "thumb: out",
                 "thumb must be curled, extended or any, got 'out'")
    assert_error(POINT_OK.replace("steadiness: 3deg", "steadiness: 3mm"), "steadiness: 3mm",
                 "bad unit 'mm' for angle")
    assert_error(POINT_OK.replace("window: 250ms", "windows: 250ms"), "windows: 250ms",
                 "unknown key 'windows'")


def test_the_target_placeholder_is_only_for_move():
    assert_error(POINT_OK.replace('"MOVE arm={arm} {target} approach={approach}"',
                                  '"JOG arm={arm} {target}"'), "JOG arm",
                 "the binding of 'PISTOL': {target} (the pointed spot) is only for MOVE, not JOG")
    # the template is parsed with a sample target: a MOVE without an arm is refused
    assert_error(POINT_OK.replace("MOVE arm={arm} {target}", "MOVE {target}"), "MOVE {target}",
                 "the binding of 'PISTOL': BAD_ARG")


def test_the_linter_sees_that_pointing_and_the_pistol_never_overlap_but_a_pose_may():
    a = parse_vocabulary(POINT_OK, "v.yaml")
    assert overlaps(a) == []
    loose = parse_vocabulary(POINT_OK.replace("thumb: curled", "thumb: any"), "v.yaml")
    (w,) = overlaps(loose)
    assert "gestures 'POINT' and 'PISTOL'" in w


def test_a_bad_yaml_value_is_one_located_error_not_a_value_error():
    text = HAND_OK.replace("fingers: 1", "fingers: !!int abc").replace(
        "min_speed: 800mm/s", "min_speed: !!float x")
    errors = errors_of(text)
    assert errors == [
        f"v.yaml:{line_of(text, 'fingers:')}: gestures.FLICK.fingers: bad !!int value 'abc' "
        "(invalid literal for int() with base 10: 'abc')",
        f"v.yaml:{line_of(text, 'min_speed:')}: gestures.FLICK.min_speed: bad !!float value "
        "'x' (could not convert string to float: 'x')",
    ]


# --- hand poses by flexion and palm (the multi-Leap paper's grasps) --------------------------

GRASPS_OK = """\
vocabulary: grasps
modality: hand
gestures:
  WRAP:
    kind: hand_pose
    palm: side
    flexion:
      index: [110deg, 170deg]
      ring: [115deg, 175deg]
  HALF:
    kind: hand_pose
    palm: side
    flexion:
      index: [52deg, 112deg]
      ring: [52deg, 112deg]
  FIST:
    kind: hand_pose
    stop: true
    palm: top
    flexion: {index: [200deg, 290deg]}
bindings:
  WRAP: "GRIP arm={arm} close"
  HALF: null
  FIST: STOP
"""


def test_flexion_and_palm_load_in_radians_by_finger():
    v = parse_vocabulary(GRASPS_OK, "v.yaml")
    wrap = v.gestures["WRAP"].spec
    assert wrap.palm == "side"
    assert wrap.flexion == ((1, pytest.approx(math.radians(110)), pytest.approx(math.radians(170))),
                            (3, pytest.approx(math.radians(115)), pytest.approx(math.radians(175))))


@pytest.mark.parametrize("bad, needle, message", [
    ("      index: [110deg, 170deg]", "      indx: [110deg, 170deg]",
     "flexion: unknown finger 'indx' (one of thumb, index, middle, ring, pinky) (did you mean"),
    ("      index: [110deg, 170deg]", "      index: [170deg, 110deg]",
     "flexion of the index range [170deg, 110deg] is empty (low > high)"),
    ("      index: [110deg, 170deg]", "      index: [110deg]",
     "flexion of the index needs a range [low, high], got 1 values"),
    ("      index: [110deg, 170deg]", "      index: [110mm, 170deg]",
     "bad unit 'mm' for angle (use deg, rad), in flexion of the index"),
    ("    palm: side\n    flexion:\n      index: [110",
     "    palm: sideways\n    flexion:\n      index: [110",
     "palm must be one of top, side, up, got 'sideways' (did you mean 'side'?)"),
])
def test_a_bad_flexion_or_palm_is_an_error_at_its_line(bad, needle, message):
    text = GRASPS_OK.replace(bad, needle, 1)
    assert text != GRASPS_OK
    assert_error(text, needle.splitlines()[0], message)


def test_the_linter_sees_flexion_ranges_and_palms_apart_and_overlapping(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text(GRASPS_OK)
    errors, warnings = check_vocabularies([path])
    assert errors == [] and not any("can match the same frames" in w for w in warnings)
    # the ring ranges meet as well as the index ones: one hand can be both
    path.write_text(GRASPS_OK.replace("      ring: [52deg, 112deg]", "      ring: [52deg, 120deg]"))
    _, warnings = check_vocabularies([path])
    assert any("gestures 'WRAP' and 'HALF'" in w for w in warnings), warnings
    # the same ranges, one palm down: never both
    path.write_text(GRASPS_OK.replace("      ring: [52deg, 112deg]", "      ring: [52deg, 120deg]")
                    .replace("    palm: side\n    flexion:\n      index: [52", "    palm: top\n"
                             "    flexion:\n      index: [52"))
    _, warnings = check_vocabularies([path])
    assert not any("can match the same frames" in w for w in warnings), warnings


def test_the_paper_grasps_vocabulary_lints_clean_alone():
    errors, warnings = check_vocabularies([VOCABS / "paper_grasps.yaml"])
    assert errors == [] and warnings == []


def test_the_paper_grasps_vocabulary_recognizes_each_pose_the_performer_forms():
    # the paper's poses joint by joint, held before one sensor without noise: each is its
    # own vocabulary entry and no other, through the ordinary recognizer
    from gesture_bridge.evaluation import fusion_experiment as fe
    from gesture_bridge.evaluation import two_sensors as sim
    from gesture_bridge.recognizers.hand_pose import HandPoseRecognizer
    from gesture_bridge.sources.performer.paper_poses import pose_state

    v = load_vocabulary(VOCABS / "paper_grasps.yaml")
    poses = [g.spec for g in v.gestures.values() if g.kind == "hand_pose"]
    for name, pose in fe.POSES.items():
        n = 60
        frames = sim.hand_frames(np.repeat(pose_state(pose), n, axis=0), np.arange(n) / 110.0,
                                 angles=pose.angles())
        rec = HandPoseRecognizer(poses)
        events = [e for f in frames for e in rec.feed(f)]
        assert {e.gesture for e in events if e.phase == "start"} == {name}, name
        assert fe.classify(fe.pose_templates()[name], pose.palm) == name
        command = v.command_for(name, arm="right")
        assert command is None or command.startswith("GRIP arm=right ")
    assert v.command_for("STOP_FIST") == "STOP"


def test_the_paper_grasps_ranges_are_the_performers_poses_plus_minus_the_tolerance():
    # the vocabulary and the performer's poses (paper_poses.py) say the same thing
    from gesture_bridge.evaluation import fusion_experiment as fe

    specs = {s.name: s for s in fe.grasp_poses()}
    for name, theta in fe.pose_templates().items():
        for i, lo, hi in specs[name].flexion:
            assert math.degrees(hi - lo) == pytest.approx(2 * fe.FINGER_TOL_DEG)
            assert math.degrees(0.5 * (lo + hi)) == pytest.approx(math.degrees(theta[i]), abs=0.5)
