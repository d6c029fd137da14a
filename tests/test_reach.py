"""Reach and point left/right (the multi-robot paper, issue 13): the sensor-frame geometry
(a sensor behind the person is never reached for), the two gesture kinds and their YAML
errors at file:line, their recognizers on exact skeletons, the cell performer, and the
real Kinect v2 recordings, in which nobody reaches or points."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.cell.geometry import (
    DEFAULT_REACH_RADIUS,
    axis_angles,
    centre_distance_for_overlap,
    closest_approach,
    point_side,
    reach_score,
    sphere_overlap_fraction,
)
from gesture_bridge.frames import BodyFrame
from gesture_bridge.recognizers import GestureRecognizer
from gesture_bridge.recognizers.point_side import PointSideRecognizer, PointSideSpec
from gesture_bridge.recognizers.reach import ReachRecognizer, ReachSpec
from gesture_bridge.sources.kinect import KinectCsvSource
from gesture_bridge.sources.performer.body import LAYOUT_INDEX, BodyModel
from gesture_bridge.sources.performer.selection import (
    Act,
    CellPerformer,
    Kinect,
    Person,
    _skeleton,
    aim_arm,
)
from gesture_bridge.vocabulary import VocabularyError, load_vocabulary
from gesture_bridge.vocabulary import parse_vocabulary as parse
from gesture_bridge.vocabulary.kinds import KINDS

ROOT = Path(__file__).resolve().parents[1]
SELECT = ROOT / "vocabularies" / "select_robot.yaml"
RECORDINGS = sorted((ROOT / "tests" / "data" / "kinect_v2").glob("*.csv"))


# --- geometry ------------------------------------------------------------------------

def test_reach_score_is_the_distance_from_the_sensor_to_the_head_hand_half_line():
    # head 2.5 m in front of the sensor, hand 0.5 m closer and 0.2 m lower: the line
    # passes below the sensor
    head, hand = np.array([0.0, 0.5, 2.5]), np.array([0.0, 0.3, 2.0])
    d = reach_score(head, hand)
    u = (hand - head) / np.linalg.norm(hand - head)
    t = -head @ u
    assert d == pytest.approx(float(np.linalg.norm(head + t * u)))
    assert 0.0 < d < DEFAULT_REACH_RADIUS
    assert reach_score(head, hand, radius=d * 0.99) is None      # outside a smaller sphere
    assert reach_score(head, head + [0.0, 0.0, 0.01]) is None     # no line (1 cm)
    assert reach_score([0.0, math.nan, 2.0], hand) is None
    with pytest.raises(ValueError, match="radius"):
        reach_score(head, hand, radius=0.0)


def test_a_sensor_behind_the_person_is_never_reached_for():
    # the person reaches away from the sensor: the full line through head and hand
    # passes 0.1 m from it, the half-line from the head through the hand never comes back
    head, hand = np.array([0.0, 0.5, 2.5]), np.array([0.0, 0.58, 3.0])
    t, d = closest_approach(head, hand)
    assert t < 0.0 and d < 0.15
    assert reach_score(head, hand) is None
    assert reach_score(head, hand, radius=5.0) is None
    # and the same reach seen by a sensor in front of the person does count
    assert reach_score(head - [0.0, 0.0, 5.0], hand - [0.0, 0.0, 5.0], radius=2.0) is not None


def test_the_default_radius_and_the_overlap_geometry_follow_from_the_paper():
    r = DEFAULT_REACH_RADIUS
    # 2 m apart at the user, the spheres barely overlap
    assert r == 1.0 and sphere_overlap_fraction(r, 2.0) == 0.0
    assert sphere_overlap_fraction(r, 0.0) == 1.0
    d = centre_distance_for_overlap(r, 0.5)
    assert sphere_overlap_fraction(r, d) == pytest.approx(0.5, abs=1e-9)
    assert d == pytest.approx(0.694, abs=1e-3)


def test_point_side_is_the_papers_alpha_beta_gamma_rule():
    rng = np.random.default_rng(4)
    left = np.array([-1.0, 0.0, 0.0])  # Kinect v2: a person facing it has their left on -X
    agree = 0
    for v in rng.normal(size=(4000, 3)):
        v = v / np.linalg.norm(v) * 0.3
        a, b, g = (math.degrees(x) for x in axis_angles(v * [-1.0, 1.0, 1.0]))
        beta_gamma = 50.0 < b < 130.0 and 50.0 < g < 130.0
        paper = ("left" if a < 40.0 and beta_gamma else
                 "right" if abs(a - 180.0) < 40.0 and beta_gamma else None)
        assert point_side(np.zeros(3), v, left=left) == paper
        agree += paper is not None
    assert agree > 500  # both sides were exercised
    assert point_side([0, 0, 2], [-0.3, 0.0, 2.0]) == "left"
    assert point_side([0, 0, 2], [0.3, 0.05, 2.0]) == "right"
    assert point_side([0, 0, 2], [0.0, 0.3, 2.0]) is None
    assert point_side([0, 0, 2], [0.005, 0, 2]) is None


# --- exact skeletons -----------------------------------------------------------------

def _frames(q: np.ndarray, person: Person, kinect: Kinect, times) -> list[BodyFrame]:
    model = BodyModel.of_height(person.height)
    pts = _skeleton(model, q, person)[LAYOUT_INDEX["kinect_v2"]]
    cam = kinect.to_camera(pts)
    return [BodyFrame(float(t), "kinect_v2", cam.copy(), np.ones(len(cam)), frame_id="kinect")
            for t in times]


def _reaching(target: Kinect, person: Person, side: str = "r") -> np.ndarray:
    model = BodyModel.of_height(person.height)
    q = np.radians([8.0, 10.0, 8.0, 8.0, 10.0, 8.0])
    return aim_arm(model, person, q, side, np.asarray(target.position), math.radians(10))


PERSON = Person(height=1.75, position=(0.0, 0.0), facing=0.0)   # facing +y
FRONT = Kinect("front", (0.3, 2.0, 0.7), 0.0).facing((0.0, 0.0, 1.2))


def _starts(rec, frames) -> list[tuple[str, float, str | None]]:
    return [(e.gesture, e.t, e.side) for f in frames for e in rec.feed(f) if e.phase == "start"]


def test_a_reach_held_half_a_second_starts_with_its_arm_and_score():
    q = _reaching(FRONT, PERSON, "r")
    times = np.arange(0, 1.0, 1 / 30)
    rec = ReachRecognizer([ReachSpec("reach")])
    starts = _starts(rec, _frames(q, PERSON, FRONT, times))
    assert len(starts) == 1
    name, t, side = starts[0]
    # the speed needs 0.15 s of samples, then 0.5 s held
    assert name == "reach" and side == "right" and 0.5 <= t <= 0.75
    assert 0.0 <= rec.score("reach") < 0.3
    assert rec.current_score("reach") == pytest.approx(rec.score("reach"), abs=0.05)


def test_a_reach_held_less_than_half_a_second_does_not_start():
    q = _reaching(FRONT, PERSON, "l")
    rest = np.radians([8.0, 10.0, 8.0, 8.0, 10.0, 8.0])
    rec = ReachRecognizer([ReachSpec("reach")])
    frames = _frames(q, PERSON, FRONT, np.arange(0, 0.6, 1 / 30))  # 0.3 s to be still, 0.3 held
    frames += _frames(rest, PERSON, FRONT, np.arange(0.6, 1.5, 1 / 30))
    assert _starts(rec, frames) == []
    # the same arm held longer does start, and with the left arm
    rec.reset()
    assert [s[2] for s in _starts(rec, _frames(q, PERSON, FRONT, np.arange(0, 1.2, 1 / 30)))] \
        == ["left"]


def test_a_reach_towards_one_sensor_is_no_reach_for_a_sensor_behind_the_person():
    q = _reaching(FRONT, PERSON, "r")
    # a sensor 2 m behind the person on the line from the hand through the head
    w = _frames(q, PERSON, Kinect("w", (0.0, 0.0, 0.0), 0.0), [0.0])[0]   # W itself
    head_w = np.array([w.joint("head")[2], w.joint("head")[0], w.joint("head")[1]])
    hand_w = np.array([w.joint("right_hand")[2], w.joint("right_hand")[0],
                       w.joint("right_hand")[1]])
    back = head_w - 2.0 * (hand_w - head_w) / np.linalg.norm(hand_w - head_w)
    behind = Kinect("behind", tuple(back), 0.0).facing(head_w)
    times = np.arange(0, 1.5, 1 / 30)
    rec = ReachRecognizer([ReachSpec("reach", radius=3.0)])
    assert _starts(rec, _frames(q, PERSON, behind, times)) == []
    f = _frames(q, PERSON, behind, [0.0])[0]
    head, hand = f.joint("head"), f.joint("right_hand")
    # the full line passes through the sensor behind; only the half-line rules it out
    assert closest_approach(head, hand)[1] < 0.01 and reach_score(head, hand, 3.0) is None
    # the sensor in front does see the reach
    rec.reset()
    assert [g for g, _, _ in _starts(rec, _frames(q, PERSON, FRONT, times))] == ["reach"]


def test_an_arm_hanging_or_bent_is_no_reach_and_a_moving_hand_is_not_still():
    rest = np.radians([8.0, 10.0, 8.0, 8.0, 10.0, 8.0])
    rec = ReachRecognizer([ReachSpec("reach", radius=5.0)])   # every line meets this sphere
    assert _starts(rec, _frames(rest, PERSON, FRONT, np.arange(0, 2, 1 / 30))) == []
    bent = _reaching(FRONT, PERSON, "r")
    bent[2] = math.radians(100)   # the elbow bent: the hand at the chest
    rec.reset()
    assert _starts(rec, _frames(bent, PERSON, FRONT, np.arange(0, 2, 1 / 30))) == []
    # the aimed arm sweeping sideways at ~0.5 m/s never counts as held
    q = _reaching(FRONT, PERSON, "r")
    frames = []
    for k, t in enumerate(np.arange(0, 2, 1 / 30)):
        qk = q.copy()
        qk[1] += math.radians(40) * math.sin(2 * math.pi * 0.5 * t)
        frames += _frames(qk, PERSON, FRONT, [t])
    rec.reset()
    assert _starts(rec, frames) == []


def test_point_left_and_right_use_the_arm_on_that_side():
    rec = PointSideRecognizer([PointSideSpec("point_left", "left"),
                               PointSideSpec("point_right", "right")])
    facing = Kinect("k", (0.0, 2.0, 1.0), 0.0).facing((0.0, 0.0, 1.0))
    out = np.radians([90.0, 5.0, 5.0])
    hang = np.radians([8.0, 10.0, 8.0])
    times = np.arange(0, 1.0, 1 / 30)
    assert _starts(rec, _frames(np.r_[hang, out], PERSON, facing, times))[0][:1] == (
        "point_left",)
    rec.reset()
    got = _starts(rec, _frames(np.r_[out, hang], PERSON, facing, times))
    assert [(g, s) for g, _, s in got] == [("point_right", "right")]
    # the right arm across the body towards the left (Ges03_drawlines' turn): not with
    # arm: same (the paper's per-arm rule), a point left with arm: any
    across = np.r_[np.radians([90.0, 160.0, 5.0]), hang]
    rec.reset()
    assert _starts(rec, _frames(across, PERSON, facing, times)) == []
    anyarm = PointSideRecognizer([PointSideSpec("point_left", "left", arm="any")])
    assert [g for g, _, _ in _starts(anyarm, _frames(across, PERSON, facing, times))] == [
        "point_left"]


def test_point_side_body_reference_follows_a_turned_person():
    turned = Person(height=1.75, facing=math.radians(60))
    facing = Kinect("k", (0.0, 2.0, 1.0), 0.0).facing((0.0, 0.0, 1.0))
    q = np.r_[np.radians([8.0, 10.0, 8.0]), np.radians([90.0, 5.0, 5.0])]
    times = np.arange(0, 1.0, 1 / 30)
    sensor = PointSideRecognizer([PointSideSpec("point_left", "left")])
    body = PointSideRecognizer([PointSideSpec("point_left", "left", reference="body")])
    assert _starts(sensor, _frames(q, turned, facing, times)) == []
    assert [g for g, _, _ in _starts(body, _frames(q, turned, facing, times))] == ["point_left"]


# --- the kinds and their YAML ----------------------------------------------------------

BASE = """\
vocabulary: s
modality: body
layout: kinect_v2
gestures:
  reach:
    kind: reach
REACH
  point_left:
    kind: point_side
    direction: left
POINT
bindings:
  reach: null
  point_left: null
"""


def _vocab(reach: str = "", point: str = ""):
    return parse(BASE.replace("REACH\n", reach).replace("POINT\n", point), "s.yaml")


def _errors(reach: str = "", point: str = "") -> list[str]:
    with pytest.raises(VocabularyError) as e:
        _vocab(reach, point)
    return e.value.errors


def test_the_kinds_are_registered_and_select_robot_yaml_loads():
    assert "reach" in KINDS and "point_side" in KINDS
    v = load_vocabulary(SELECT)
    assert list(v.gestures) == ["reach", "point_left", "point_right"]
    kinds = [type(r) for r in v.recognizers()]
    assert ReachRecognizer in kinds and PointSideRecognizer in kinds
    reach = v.gestures["reach"].spec
    assert reach.timing.hold == 0.5 and reach.radius == 1.0 and reach.arm == "any"


def test_defaults_and_every_key():
    v = _vocab()
    assert v.gestures["reach"].spec.timing.hold == 0.5   # held still >= 0.5 s by default
    assert v.gestures["point_left"].spec.timing.hold == 0.3
    v = _vocab("    arm: left\n    radius: 60cm\n    sensor: [0.1m, 0, 200mm]\n"
               "    extension: 0.9\n    min_raise: 30deg\n    max_speed: null\n    hold: 1s\n",
               "    arm: any\n    within: 30deg\n    reference: body\n    min_length: 10cm\n"
               "    extension: 0.7\n    max_speed: 200mm/s\n")
    r, p = v.gestures["reach"].spec, v.gestures["point_left"].spec
    assert (r.arm, r.radius, r.sensor, r.extension, r.max_speed, r.timing.hold) == (
        "left", 0.6, (0.1, 0.0, 0.2), 0.9, None, 1.0)
    assert r.min_raise == pytest.approx(math.radians(30))
    assert (p.arm, p.reference, p.min_length, p.extension, p.max_speed) == (
        "any", "body", pytest.approx(0.1), 0.7, pytest.approx(0.2))
    assert p.within == pytest.approx(math.radians(30))


@pytest.mark.parametrize(("reach", "point", "line", "needle"), [
    ("    arm: both\n", "", 7, "arm must be any, left or right, got 'both'"),
    ("    radius: 10m\n", "", 7, "radius 10m is out of range"),
    ("    radius: 1deg\n", "", 7, "radius"),
    ("    sensor: [0, 1]\n", "", 7, "sensor needs three coordinates"),
    ("    extension: 2\n", "", 7, "extension 2 is out of range"),
    ("    wobble: 3\n", "", 7, "wobble"),
    ("", "    reference: world\n", 10, "reference must be sensor or body"),
    ("", "    within: 90deg\n", 10, "within 90deg is out of range"),
    ("", "    arm: leftt\n", 10, "did you mean"),
])
def test_bad_keys_are_reported_at_their_line(reach, point, line, needle):
    errs = _errors(reach, point)
    hit = [e for e in errs if needle in e]
    assert hit, errs
    assert hit[0].startswith(f"s.yaml:{line}:"), hit


def test_a_bad_direction_is_reported_at_its_line():
    text = BASE.replace("REACH\n", "").replace("POINT\n", "").replace(
        "direction: left", "direction: up")
    with pytest.raises(VocabularyError) as e:
        parse(text, "s.yaml")
    assert e.value.errors == ["s.yaml:9: direction must be left or right, got 'up'"]


def test_a_point_side_needs_a_direction_and_two_of_one_side_and_arm_are_an_error():
    text = BASE.replace("REACH\n", "").replace("    direction: left\nPOINT\n", "")
    with pytest.raises(VocabularyError) as e:
        parse(text, "s.yaml")
    assert any(x.startswith("s.yaml:7:") and "needs a direction" in x for x in e.value.errors)
    twice = BASE.replace("REACH\n", "").replace("POINT\n", "  again:\n    kind: point_side\n"
                                                "    direction: left\n    arm: left\n")
    twice = twice.replace("  point_left: null\n", "  point_left: null\n  again: null\n")
    with pytest.raises(VocabularyError) as e:
        parse(twice, "s.yaml")
    assert any(x.startswith("s.yaml:10:") and "same arm as 'point_left'" in x
               for x in e.value.errors), e.value.errors


# --- the cell performer --------------------------------------------------------------

def test_the_performer_reaches_at_a_sensor_seen_in_each_sensors_own_frame():
    r1 = Kinect("r1", (-1.0, 2.0, 0.7), 0.0, acquisition_failure=0.0).facing((0, 0, 1.1))
    r2 = Kinect("r2", (1.0, 2.0, 0.7), 0.0, acquisition_failure=0.0).facing((0, 0, 1.1))
    person = Person().facing_point((0.0, 2.0))
    perf = CellPerformer([r1, r2], [Act("reach", 1.2, target="r1", arm="right"),
                                    Act("point_left")], person=person, seed=3)
    assert [g.gesture for g in perf.labels] == ["reach", "point_left"]
    reach = perf.labels[0]
    mid = (reach.start + reach.end) / 2
    d = {}
    for name in ("r1", "r2"):
        f = min(perf.frames(name, clean=True), key=lambda f: abs(f.timestamp - mid))
        assert f.frame_id == "kinect"
        d[name] = reach_score(f.joint("head"), f.joint("right_hand"), radius=5.0)
    assert d["r1"] < 0.5 < d["r2"]   # each sensor scores in its own frame
    v = load_vocabulary(SELECT)
    rec = GestureRecognizer(v.recognizers())
    got = [e.gesture for f in perf.frames("r1") for e in rec.feed(f) if e.phase == "start"]
    assert got == ["reach", "point_left"]


def test_one_performance_in_ten_finds_no_skeleton():
    k = Kinect("r1", (0.0, 2.0, 0.7), -math.pi / 2)
    lost = sum(not CellPerformer([k], [Act("rest", 0.2)], seed=s).acquired["r1"]
               for s in range(400))
    assert 20 <= lost <= 65
    perf = next(CellPerformer([k], [Act("rest", 0.2)], seed=s) for s in range(100)
                if not CellPerformer([k], [Act("rest", 0.2)], seed=s).acquired["r1"])
    assert perf.frames("r1") == [] and perf.frames("r1", clean=True)


def test_bad_acts_are_refused_naming_what():
    with pytest.raises(ValueError, match="unknown act 'wave'"):
        Act("wave")
    with pytest.raises(ValueError, match="needs a target"):
        Act("reach")
    with pytest.raises(ValueError, match="no Kinect named 'r9'"):
        CellPerformer([FRONT], [Act("reach", target="r9")])


# --- real recordings -----------------------------------------------------------------

@pytest.mark.parametrize("path", RECORDINGS, ids=[p.name for p in RECORDINGS])
@pytest.mark.parametrize("frame", ["sensor", "G"])
def test_no_reach_or_point_fires_on_the_real_kinect_recordings(path, frame):
    # balancing hands at head height, drawing lines with the right hand up to above the
    # head (its turn points the right arm across the body, straight and slowing, to the
    # left), a poorly tracked person at 1.2 m: nobody reaches for the sensor or points
    v = load_vocabulary(SELECT)
    rec = GestureRecognizer(v.recognizers())
    src = KinectCsvSource(path, frame=frame)
    started = [e for f in src.iter_frames() for e in rec.feed(f) if e.phase == "start"]
    assert started == [], [(e.gesture, e.t, e.side) for e in started]
