"""gesture_bridge.evaluation's scoring rules on hand-built labels and events, and
tools/eval_recognition.py end to end (a subprocess) in a tiny --quick run and on a labelled
JSONL recording."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.evaluation import recognition, scoring, stats
from gesture_bridge.evaluation.scoring import UNLABELLED, Tally, latency_bound
from gesture_bridge.evaluation.windows import gesture_windows
from gesture_bridge.frames import GroundTruth
from gesture_bridge.recognizers import GestureEvent
from gesture_bridge.sources import open_source, record
from gesture_bridge.vocabulary import load_vocabulary, merge, parse_vocabulary

REPO = Path(__file__).resolve().parents[1]
TOOL = REPO / "tools" / "eval_recognition.py"

GESTURES = ("UP", "LEFT", "STOP", "OPEN_PALM")
MOVING = ("UP", "LEFT")
STOPS = ("STOP",)


def label(g: str, start: float, end: float, *, transition: float | None = None,
          modality: str = "body") -> GroundTruth:
    extra = {} if transition is None else {"transition_start": transition}
    return GroundTruth(gesture=g, start=start, end=end, modality=modality, extra=extra)  # type: ignore[arg-type]


def start(g: str, t: float, modality: str = "body", phase: str = "start") -> GestureEvent:
    return GestureEvent(gesture=g, phase=phase, t=t, arrival_ns=0, modality=modality,  # type: ignore[arg-type]
                        is_stop=g in STOPS)


def score(labels, events, span=None, **kw):
    return scoring.score_run(labels, events, modality="body", gestures=GESTURES, moving=MOVING,
                        stops=STOPS, span=span, **kw)


@pytest.fixture(scope="module")
def shipped():
    return merge([load_vocabulary(REPO / "vocabularies" / "body_jog.yaml"),
                  load_vocabulary(REPO / "vocabularies" / "hand_jog.yaml")])


# --- scoring ---------------------------------------------------------------------

def test_a_start_inside_the_window_recognizes_the_gesture_with_its_latency():
    s = score([label("idle", 0.0, 2.0), label("UP", 2.5, 3.5, transition=2.0),
               label("idle", 3.5, 5.0, transition=3.5)],
              [start("UP", 2.7), start("UP", 2.8, phase="hold"), start("UP", 3.6, phase="end")])
    (o,) = s.outcomes
    assert (o.gesture, o.recognized, o.repeats) == ("UP", "UP", 0)
    assert o.latency == pytest.approx(0.2)
    assert o.stroke == pytest.approx(1.0)
    assert s.false_triggers == [] and s.spurious == []


def test_a_start_during_the_transition_counts_and_gives_a_negative_latency():
    s = score([label("UP", 2.5, 3.5, transition=2.0)], [start("UP", 2.1)])
    assert s.outcomes[0].recognized == "UP"
    assert s.outcomes[0].latency == pytest.approx(-0.4)


def test_without_a_transition_start_the_window_opens_lead_seconds_early():
    labels = [label("UP", 2.5, 3.5)]
    assert score(labels, [start("UP", 2.1)]).outcomes[0].recognized == "UP"
    assert score(labels, [start("UP", 1.9)]).outcomes[0].recognized is None
    assert score(labels, [start("UP", 1.9)], lead=0.7).outcomes[0].recognized == "UP"


def test_a_gesture_with_no_start_in_its_window_is_missed():
    s = score([label("UP", 2.5, 3.5, transition=2.0)], [start("UP", 3.81)])
    assert s.outcomes[0].recognized is None
    assert s.outcomes[0].latency is None
    # the late start is outside every window: a false trigger
    assert [e.gesture for _, e in s.false_triggers] == ["UP"]


def test_the_first_start_decides_a_confusion_and_later_ones_are_repeats():
    s = score([label("UP", 2.5, 3.5, transition=2.0)],
              [start("LEFT", 2.3), start("UP", 2.6), start("UP", 3.0)])
    o = s.outcomes[0]
    assert (o.recognized, o.latency, o.repeats) == ("LEFT", None, 2)


def test_a_stop_is_missed_only_when_it_never_starts_in_its_window():
    labels = [label("STOP", 1.0, 2.0, transition=0.5), label("idle", 2.0, 4.0, transition=2.0),
              label("STOP", 4.5, 5.5, transition=4.0)]
    s = score(labels, [start("UP", 0.8), start("STOP", 1.1)])
    first, second = s.outcomes
    assert first.recognized == "UP" and first.stop_seen
    assert second.recognized is None and not second.stop_seen
    vocab = parse_vocabulary(_TINY_VOCAB)
    tally = Tally()
    tally.add(s, vocab, stops=STOPS, frame_period=1 / 30, where="run 0")
    assert tally.stop_misses == ["STOP (run 0)"]
    assert tally.performed["STOP"] == 2 and tally.correct["STOP"] == 0
    assert tally.confusion["body"][("STOP", "UP")] == 1
    assert tally.confusion["body"][("STOP", "none")] == 1
    assert tally.rate("STOP") == 0.0


def test_a_moving_start_in_idle_is_a_false_trigger_and_a_null_bound_one_is_not():
    labels = [label("idle", 0.0, 10.0), label("random", 10.0, 20.0, transition=10.0)]
    s = score(labels, [start("UP", 3.0), start("OPEN_PALM", 4.0), start("STOP", 12.0),
                       start("LEFT", 15.0)], span=(0.0, 20.0))
    assert [(row, e.gesture) for row, e in s.false_triggers] == [("idle", "UP"),
                                                                  ("random", "LEFT")]
    assert [(row, e.gesture) for row, e in s.spurious] == [("idle", "OPEN_PALM"),
                                                            ("random", "STOP")]
    assert s.background[("idle", "UP")] == 1 and s.background[("random", "STOP")] == 1
    assert s.background[("idle", "none")] == 0
    assert s.exposure_s == pytest.approx({"idle": 10.0, "random": 10.0})


def test_background_time_leaves_out_gesture_windows_and_reports_unlabelled_time():
    labels = [label("idle", 0.0, 4.0), label("UP", 4.5, 5.5, transition=4.0),
              label("idle", 5.5, 8.0, transition=5.5)]
    s = score(labels, [start("UP", 4.7)], span=(0.0, 10.0))
    # UP's window is [4.0, 5.8]; idle 0-4 and 5.8-8; 8-10 has no label
    assert s.exposure_s["idle"] == pytest.approx(4.0 + 2.2)
    assert s.exposure_s[UNLABELLED] == pytest.approx(2.0)
    assert s.background_s == pytest.approx(10.0 - 1.8)
    assert s.background[("idle", "none")] == 2


def test_windows_do_not_overlap_when_gestures_follow_each_other_closely():
    labels = [label("UP", 1.0, 2.0, transition=0.5), label("LEFT", 2.1, 3.0, transition=2.0)]
    w1, w2 = gesture_windows(labels, GESTURES, slack=0.3)
    assert (w1.start, w1.end) == pytest.approx((0.5, 2.0))
    assert (w2.start, w2.end) == pytest.approx((2.0, 3.3))
    s = score(labels, [start("UP", 1.1), start("LEFT", 2.05)])
    assert [o.recognized for o in s.outcomes] == ["UP", "LEFT"]


def test_events_of_the_other_modality_are_not_scored():
    s = score([label("UP", 2.5, 3.5, transition=2.0)], [start("UP", 2.6, modality="hand")])
    assert s.outcomes[0].recognized is None


def test_shipped_bindings_that_move_the_robot(shipped):
    moving = scoring.moving_gestures(shipped)
    assert {"UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD", "SWIPE_UP",
            "SWIPE3_LEFT"} <= moving
    assert not {"STOP", "FIST", "OPEN_PALM"} & moving


def test_latency_bound_is_hold_plus_a_frame_and_a_swipe_s_stroke_plus_a_frame(shipped):
    assert latency_bound(shipped.gestures["UP"], 1 / 30, 1.0) == pytest.approx(0.2 + 1 / 30)
    assert latency_bound(shipped.gestures["STOP"], 1 / 30, 1.0) == pytest.approx(0.1 + 1 / 30)
    assert latency_bound(shipped.gestures["SWIPE_UP"], 0.01, 0.35) == pytest.approx(0.36)


def test_tally_checks_latency_against_the_bound():
    vocab = parse_vocabulary(_TINY_VOCAB)
    s = score([label("UP", 1.0, 2.0, transition=0.5), label("UP", 3.0, 4.0, transition=2.5)],
              [start("UP", 1.2), start("UP", 3.3)])
    tally = Tally()
    tally.add(s, vocab, stops=STOPS, frame_period=1 / 30, where="x")
    assert tally.latency["UP"] == pytest.approx([0.2, 0.3])
    assert tally.within_bound["UP"] == 1  # 0.3 s > hold 0.2 s + 1/30 s


def test_mirrored_hand_is_the_other_side_reflected_in_x(shipped):
    frames = _synthetic_hand_frames()
    hand = next(f.hands[0] for f in frames if f.hands)
    m = recognition.mirrored_hand(hand)
    assert m.side != hand.side and m.hand_id == hand.hand_id + recognition.MIRROR_ID_OFFSET
    np.testing.assert_allclose(m.palm_position, hand.palm_position * [-1, 1, 1])
    np.testing.assert_allclose(m.fingers[1].joints, hand.fingers[1].joints * [-1, 1, 1])
    assert [f.extended for f in m.fingers] == [f.extended for f in hand.fingers]


# --- the tool end to end -------------------------------------------------------

def test_quick_run_prints_every_section_and_writes_the_figures(tmp_path):
    path = tmp_path / "figures.json"
    plots = importlib.util.find_spec("matplotlib") is not None  # the plots extra
    code, text, _ = run_tool("--quick", "-k", "1", "-n", "1", "--idle-minutes", "0.2",
                             "--seed", "3", "--json", str(path),
                             *(("--plot", str(tmp_path)) if plots else ()))
    assert code == 0, text
    if plots:
        for name in ("rate", "confusion_body", "confusion_hand", "latency_body"):
            assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG", name
    for heading in ("body confusion", "hand confusion", "per gesture", "false motion triggers",
                    "STOP misses", "recognition cost", "goals"):
        assert heading in text
    data = json.loads(path.read_text())
    assert set(data["gestures"]) == {"UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD",
                                     "STOP", "SWIPE_UP", "SWIPE_DOWN", "SWIPE_LEFT",
                                     "SWIPE_RIGHT", "SWIPE3_RIGHT", "SWIPE3_LEFT", "FIST",
                                     "OPEN_PALM"}
    assert all(g["performed"] == 1 for g in data["gestures"].values())
    assert data["config"]["performers"] == 1 and data["config"]["repetitions"] == 1
    assert data["background_minutes"] > 0.2
    assert {"body:coco18", "hand:1", "hand:2 (mirrored)"} <= set(data["cost"])
    assert set(data["verdicts"]) == {
        "recognition >= 99% for every gesture", "false motion triggers <= 0.1 per idle minute",
        "no STOP missed", "decision latency <= hold + one frame (p99)",
        "cost <= 50 us per 25-joint body frame (mean)", "cost <= 50 us per two-hand frame (mean)"}
    # performer 0 is coco18 only: the 25-joint cost was not measured
    assert data["verdicts"]["cost <= 50 us per 25-joint body frame (mean)"] is None
    assert data["stop_misses"]["performed"] == 2


def test_the_same_seed_gives_the_same_figures(tmp_path):
    figures = []
    for i in range(2):
        path = tmp_path / f"f{i}.json"
        assert run_tool("-k", "1", "-n", "1", "--idle-minutes", "0", "--layout", "kinect_v2",
                        "--vocabulary", str(REPO / "vocabularies" / "body_jog.yaml"),
                        "--json", str(path))[0] == 0
        d = json.loads(path.read_text())
        figures.append((d["gestures"], d["confusion"], d["false_triggers"]))
    assert figures[0] == figures[1]
    assert "hand" not in json.loads(path.read_text())["confusion"]


def test_a_labelled_recording_is_scored_like_the_synthetic_run(tmp_path):
    script = tmp_path / "s.yaml"
    script.write_text("performer: {seed: 4, sensors: [hand]}\nsteps:\n"
                      "  - gesture: idle, for: 1.0s\n  - gesture: SWIPE_UP\n"
                      "  - gesture: idle, for: 1.0s\n  - gesture: FIST, for: 0.8s\n"
                      "  - gesture: idle, for: 1.0s\n")
    rec = tmp_path / "r.jsonl"
    record(open_source(f"synthetic:{script}"), rec)
    path = tmp_path / "figures.json"
    code, text, _ = run_tool("--jsonl", str(rec), "--json", str(path))
    assert code == 0, text
    data = json.loads(path.read_text())
    assert set(data["gestures"]) == {"SWIPE_UP", "FIST"}
    assert data["gestures"]["SWIPE_UP"]["correct"] == 1
    assert data["stop_misses"]["count"] == 0
    assert data["background_s"]["hand"]["idle"] > 2.0


def test_an_unreadable_recording_or_vocabulary_cannot_be_measured(tmp_path):
    code, _, err = run_tool("--jsonl", str(tmp_path / "missing.jsonl"))
    assert code == 1
    assert "missing.jsonl" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("vocabulary: x\nmodality: body\ngestures:\n  UP: {kind: postur}\n")
    code, _, err = run_tool("--quick", "--vocabulary", str(bad))
    assert code == 1
    assert "bad.yaml:4" in err


def test_bad_arguments_are_usage_errors():
    assert run_tool("-k", "0")[0] == 2


# --- helpers ----------------------------------------------------------------------

def run_tool(*args: str) -> tuple[int, str, str]:
    """``python tools/eval_recognition.py ARGS``: (exit status, stdout, stderr)."""
    proc = subprocess.run([sys.executable, str(TOOL), *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


_TINY_VOCAB = """
vocabulary: tiny
modality: body
gestures:
  UP:
    kind: posture
    all:
      - above: [right_wrist, head]
  LEFT:
    kind: posture
    all:
      - above: [left_wrist, head]
  STOP:
    kind: posture
    stop: true
    hold: 100ms
    all:
      - above: [left_wrist, head]
      - above: [right_wrist, head]
bindings:
  UP: "JOG arm={arm} axis=+x"
  LEFT: "JOG arm={arm} axis=+y"
  STOP: "STOP"
"""


def _synthetic_hand_frames():
    from gesture_bridge.sources.performer import Performer, make_script

    p = Performer(make_script([("SWIPE_UP", None)], sensors=["hand"], seed=1))
    return list(p.iter_frames())


def test_nan_figures_are_written_as_null():
    assert stats.json_plain({"a": math.nan, "b": [np.float64(1.5), math.inf]}) == {
        "a": None, "b": [1.5, None]}


def test_a_gesture_label_is_scored_in_its_gesture_s_modality_and_the_change_noted(shipped):
    notes: list[str] = []
    labels = scoring.own_modality([label("SWIPE_UP", 1.0, 1.3), label("idle", 2.0, 3.0),
                               label("stretch", 3.0, 4.0), label("wave", 4.0, 5.0)],
                              shipped, "r.jsonl", notes)
    assert [lab.modality for lab in labels] == ["hand", "body", "body", "body"]
    assert len(notes) == 2   # the performer's hand acts (wave...) are known background
    assert "r.jsonl: labels stretch are no gestures" in notes[0]
    assert "r.jsonl: label SWIPE_UP" in notes[1]


def test_starts_that_change_the_controller_s_state_in_background_are_counted_by_kind():
    vocab = merge([load_vocabulary(REPO / "vocabularies" / "hand_jog.yaml"),
                   load_vocabulary(REPO / "vocabularies" / "pointing.yaml")])
    changes = scoring.state_changing_gestures(vocab)
    assert changes == {"OPEN_PALM": "arm switch", "PISTOL": "pointing confirm"}
    labels = [GroundTruth("rest", 0.0, 60.0, modality="hand")]
    events = [GestureEvent("OPEN_PALM", "start", 10.0, 0, "hand", side="right"),
              GestureEvent("PISTOL", "start", 20.0, 0, "hand", side="right"),
              GestureEvent("FIST", "start", 30.0, 0, "hand", side="right", is_stop=True)]
    s = scoring.score_run(labels, events, modality="hand", gestures=vocab.gestures,
                     moving=scoring.moving_gestures(vocab), stops={"FIST"}, span=(0.0, 60.0),
                     changes=changes)
    assert [(row, kind) for row, kind, _ in s.state_changes] == [
        ("rest", "arm switch"), ("rest", "pointing confirm")]
    tally = Tally()
    tally.add(s, vocab, stops={"FIST"}, frame_period=1 / 110, where="x")
    assert tally.changes_by_kind == {"arm switch": 1, "pointing confirm": 1}
