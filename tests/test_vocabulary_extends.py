"""Vocabularies that extend another one (the dashboard case re-binds body_jog's postures)."""

from pathlib import Path

import pytest

from gesture_bridge.vocabulary import VocabularyError, check_vocabularies, load_vocabulary

VOCAB = Path(__file__).resolve().parents[1] / "vocabularies"


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "base.yaml").write_text((VOCAB / "body_jog.yaml").read_text())
    path = tmp_path / "ext.yaml"
    path.write_text(text)
    return path


def test_dashboard_vocabularies_bind_table_1():
    body = load_vocabulary(VOCAB / "dashboard_assembly.yaml")
    assert body.modes == ("program", "jog") and body.modality == "body"
    program = {g: body.command_for(g, "program", arm="left") for g in body.gestures}
    assert program == {"UP": "BI_MOVE_AWAY", "DOWN": "BI_APPROACH", "LEFT": "ROTATE dir=left",
                       "RIGHT": "ROTATE dir=right", "FORWARD": "BI_EXTRACT",
                       "BACKWARD": "BI_INSERT", "STOP": "STOP"}
    assert body.command_for("UP", "jog", arm="left") == "JOG arm=left axis=+x"
    hand = load_vocabulary(VOCAB / "dashboard_assembly_hand.yaml")
    assert hand.command_for("SWIPE_RIGHT", "program", arm="left") == "CLOSE_GRIPPERS"
    assert hand.command_for("SWIPE_DOWN", "program", arm="left") == "@task next"
    errors, _ = check_vocabularies([VOCAB / "dashboard_assembly.yaml",
                                    VOCAB / "dashboard_assembly_hand.yaml"])
    assert errors == []


def test_extended_gestures_must_all_be_bound_at_the_extends_line(tmp_path):
    path = write(tmp_path, "vocabulary: x\nextends: base.yaml\nbindings:\n  UP: BI_APPROACH\n")
    with pytest.raises(VocabularyError) as e:
        load_vocabulary(path)
    assert f"{path}:2: gesture 'DOWN' is not bound" in e.value.errors[0]


def test_extends_a_missing_or_broken_file_says_which(tmp_path):
    path = write(tmp_path, "vocabulary: x\n\nextends: nope.yaml\nbindings: {}\n")
    with pytest.raises(VocabularyError) as e:
        load_vocabulary(path)
    assert e.value.errors[0].startswith(f"{path}:3: extends nope.yaml: cannot read")
    (tmp_path / "broken.yaml").write_text("vocabulary: b\nmodality: body\ngestures: {}\n")
    path.write_text("vocabulary: x\nextends: broken.yaml\nbindings: {}\n")
    with pytest.raises(VocabularyError) as e:
        load_vocabulary(path)
    assert ("extends broken.yaml: it has" in e.value.errors[0]
            and "broken.yaml:1" in e.value.errors[0])


def test_redefining_an_extended_gesture_is_an_error(tmp_path):
    path = write(tmp_path, "vocabulary: x\nextends: base.yaml\ngestures:\n  UP:\n"
                           "    kind: posture\n    all:\n      - above: [right_wrist, head]\n"
                           "bindings: {}\n")
    with pytest.raises(VocabularyError) as e:
        load_vocabulary(path)
    assert any(f"{path}:4: gesture 'UP' is already defined" in err for err in e.value.errors)


def test_modality_must_match_the_base(tmp_path):
    path = write(tmp_path, "vocabulary: x\nextends: base.yaml\nmodality: hand\nbindings: {}\n")
    with pytest.raises(VocabularyError) as e:
        load_vocabulary(path)
    assert any(f"{path}:3: modality hand differs" in err for err in e.value.errors)


# --- a base given beside its extension, and true duplicates -------------------------------

HAND_A = """\
vocabulary: a
modality: hand
gestures:
  FIST:
    kind: hand_pose
    stop: true
    grab: [0.8, 1]
bindings:
  FIST: STOP
"""
HAND_B = """\
vocabulary: b
modality: hand

gestures:
  PALM:
    kind: hand_pose
    count: 5
  FIST:
    kind: hand_pose
    curled: [thumb, index, middle, ring, pinky]
bindings:
  PALM: null
  FIST: HALT
"""


def test_every_shipped_vocabulary_checks_together_with_its_bases(capsys):
    from gesture_bridge.vocabulary import run_check

    # teleop.yaml is used alone (its L clutch is a shape hand_jog's OPEN_PALM and pointing's
    # PISTOL also make), and so is teleop_recording.yaml (its clutch is any hand in view);
    # test_teleop_kind.py checks them on their own; so is paper_grasps.yaml (its open hands
    # and fists are hand_jog's OPEN_PALM and FIST), checked alone in test_vocabulary.py
    alone = ("teleop.yaml", "teleop_recording.yaml", "paper_grasps.yaml")
    paths = sorted(p for p in VOCAB.glob("*.yaml") if p.name not in alone)
    assert VOCAB / "body_jog.yaml" in paths and VOCAB / "dashboard_assembly.yaml" in paths
    errors, warnings = check_vocabularies(paths)
    assert errors == [] and warnings == []
    assert run_check(paths, __import__("io").StringIO()) == 0


def test_a_base_given_beside_its_extension_is_loaded_once():
    from gesture_bridge.vocabulary import merge

    base = load_vocabulary(VOCAB / "body_jog.yaml")
    ext = load_vocabulary(VOCAB / "dashboard_assembly.yaml")
    assert ext.extends == (str(VOCAB / "body_jog.yaml"),)
    for order in ([base, ext], [ext, base]):
        v = merge(order)
        assert list(v.gestures) == list(ext.gestures) and v.sources == ext.sources
        # the extension's bindings replace the base's, as when it is loaded alone
        assert v.command_for("UP", "program", arm="left") == "BI_MOVE_AWAY"
    errors, warnings = check_vocabularies([VOCAB / "body_jog.yaml",
                                           VOCAB / "dashboard_assembly.yaml"])
    assert errors == [] and warnings == []


def test_a_file_given_twice_is_loaded_once(tmp_path):
    a = tmp_path / "a.yaml"
    a.write_text(HAND_A)
    errors, warnings = check_vocabularies([a, a])
    assert errors == [] and warnings == []


def test_a_true_duplicate_names_both_files_and_lines(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(HAND_A)
    b.write_text(HAND_B)
    errors, _ = check_vocabularies([a, b])
    assert errors == [f"{b}:8: gesture 'FIST' is defined twice: here and at {a}:4"]


def test_a_gesture_reached_through_two_extensions_names_both(tmp_path):
    (tmp_path / "base.yaml").write_text(HAND_A)
    one, two = tmp_path / "one.yaml", tmp_path / "two.yaml"
    one.write_text("vocabulary: one\nextends: base.yaml\nbindings:\n  FIST: STOP\n")
    two.write_text("vocabulary: two\nextends: base.yaml\nbindings:\n  FIST: STOP\n")
    errors, _ = check_vocabularies([one, two])
    assert len(errors) == 1
    assert errors[0].startswith(f"{tmp_path / 'base.yaml'}:4: gesture 'FIST' comes twice")
    assert str(one) in errors[0] and str(two) in errors[0]
    # with the base given too, it is still the two extensions that clash, once
    errors, _ = check_vocabularies([tmp_path / "base.yaml", one, two])
    assert len(errors) == 1 and str(one) in errors[0] and str(two) in errors[0]
