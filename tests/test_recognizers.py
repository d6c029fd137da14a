"""Recognizers on hand-built frames: postures, hold/release timing, dropouts, swipes, hand poses."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA

from gesture_bridge.frames import (
    CANONICAL_JOINTS,
    FINGER_NAMES,
    LAYOUTS,
    BodyFrame,
    Finger,
    Hand,
    HandFrame,
)
from gesture_bridge.recognizers import (
    GestureEvent,
    GestureRecognizer,
    PostureRecognizer,
    PostureSpec,
    Relation,
    SwipeRecognizer,
    SwipeSpec,
    stop_first,
)
from gesture_bridge.recognizers.posture import JOINT_MEMORY
from gesture_bridge.vocabulary import Vocabulary, load_vocabulary, parse_vocabulary

VOCABS = Path(__file__).resolve().parents[1] / "vocabularies"
BODY_GESTURES = ("UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD", "STOP")
#: (left arm, right arm) of each body posture, the person's own sides.
POSES = {
    "UP": ("down", "up"), "DOWN": ("up", "down"), "LEFT": ("side", "down"),
    "RIGHT": ("down", "side"), "FORWARD": ("side", "up"), "BACKWARD": ("up", "side"),
    "STOP": ("up", "up"), None: ("down", "down"),
}


# --- hand-built skeletons ---------------------------------------------------------

# standing person facing +y, own right = +x, 1.75 m, metres
_STAND = {
    "head": (0.0, 0.05, 1.63), "neck": (0.0, 0.0, 1.49), "spine_shoulder": (0.0, 0.0, 1.44),
    "spine_mid": (0.0, 0.0, 1.2), "spine_base": (0.0, 0.0, 0.95),
    "left_shoulder": (-0.2, 0.0, 1.43), "right_shoulder": (0.2, 0.0, 1.43),
    "left_hip": (-0.1, 0.0, 0.93), "right_hip": (0.1, 0.0, 0.93),
    "left_knee": (-0.1, 0.02, 0.5), "right_knee": (0.1, 0.02, 0.5),
    "left_ankle": (-0.1, 0.0, 0.08), "right_ankle": (0.1, 0.0, 0.08),
    "left_foot": (-0.1, 0.1, 0.02), "right_foot": (0.1, 0.1, 0.02),
}
# arm directions for the right arm in (outward, forward, up); the left arm is mirrored
_ARM = {
    "up": (0.05, 0.05, 1.0), "down": (0.12, 0.08, -1.0), "side": (1.0, 0.05, 0.03),
    "forward": (0.0, 1.0, 0.0), "half_up": (0.7, 0.0, 0.7), "wide_up": (0.77, 0.0, 0.64),
}


def body(left: str = "down", right: str = "down", *, t: float = 0.0, layout: str = "coco18",
         yaw_deg: float = 0.0, height: float = 1.75, missing: tuple[str, ...] = (),
         origin: tuple[float, float] = (0.3, 2.0)) -> BodyFrame:
    """A skeleton in G: ``left``/``right`` arm poses, turned ``yaw_deg`` about +z."""
    s = height / 1.75
    pts = {k: np.array(v) * s for k, v in _STAND.items()}
    for side, pose in (("left", left), ("right", right)):
        d = np.array(_ARM[pose], dtype=float)
        if side == "left":
            d[0] = -d[0]
        d /= np.linalg.norm(d)
        sh = pts[f"{side}_shoulder"]
        pts[f"{side}_elbow"] = sh + 0.30 * s * d
        pts[f"{side}_wrist"] = sh + 0.56 * s * d
        pts[f"{side}_hand"] = sh + 0.64 * s * d
        pts[f"{side}_hand_tip"] = sh + 0.73 * s * d
        pts[f"{side}_thumb"] = sh + 0.62 * s * d
    a = math.radians(yaw_deg)
    rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                    [0.0, 0.0, 1.0]])
    off = np.array([origin[0], origin[1], 0.0])
    names = LAYOUTS[layout]
    inverse = {v: k for k, v in CANONICAL_JOINTS[layout].items()}
    joints = np.empty((len(names), 3))
    conf = np.ones(len(names))
    for i, n in enumerate(names):
        canon = inverse.get(n, "head")
        joints[i] = rot @ pts[canon] + off
        if canon in missing:
            joints[i] = np.nan
            conf[i] = 0.0
    return BodyFrame(timestamp=t, layout=layout, joints=joints, confidence=conf)


def posture_of(gesture: str | None, **kw) -> BodyFrame:
    left, right = POSES[gesture]
    return body(left, right, **kw)


def run(rec, frames) -> list[GestureEvent]:
    out: list[GestureEvent] = []
    for f in frames:
        out.extend(rec.feed(f))
    return out


def starts(events: list[GestureEvent]) -> list[str]:
    return [e.gesture for e in events if e.phase == "start"]


@pytest.fixture(scope="module")
def body_vocab() -> Vocabulary:
    return load_vocabulary(VOCABS / "body_jog.yaml")


@pytest.fixture(scope="module")
def hand_vocab() -> Vocabulary:
    return load_vocabulary(VOCABS / "hand_jog.yaml")


def hold_pose(rec, gesture: str | None, t0: float = 0.0, seconds: float = 1.0, rate: float = 30.0,
              **kw) -> list[GestureEvent]:
    n = round(seconds * rate)
    return run(rec, (posture_of(gesture, t=t0 + k / rate, **kw) for k in range(n)))


# --- the paper's body postures -------------------------------------------------------

@pytest.mark.parametrize("layout", ["coco18", "kinect_v2"])
@pytest.mark.parametrize("gesture", BODY_GESTURES)
def test_each_body_posture_of_the_paper_is_recognized(body_vocab, gesture, layout):
    rec = body_vocab.recognizer()
    events = hold_pose(rec, gesture, layout=layout)
    assert starts(events) == [gesture]
    first = next(e for e in events if e.phase == "start")
    assert first.modality == "body" and first.side is None
    assert first.is_stop == (gesture == "STOP")
    assert 0.0 < first.confidence <= 1.0


@pytest.mark.parametrize("yaw", [-90.0, 0.0, 35.0, 180.0])
@pytest.mark.parametrize("height", [1.5, 1.95])
def test_postures_use_the_persons_own_sides_whatever_way_they_face(body_vocab, yaw, height):
    for gesture in ("LEFT", "RIGHT", "FORWARD", "BACKWARD"):
        rec = body_vocab.recognizer()
        assert starts(hold_pose(rec, gesture, yaw_deg=yaw, height=height)) == [gesture]


@pytest.mark.parametrize("layout", ["coco18", "kinect_v2"])
def test_neutral_and_other_arm_poses_are_no_gesture(body_vocab, layout):
    for left, right in [("down", "down"), ("forward", "down"), ("down", "forward"),
                        ("forward", "forward"), ("half_up", "down"), ("side", "side")]:
        rec = body_vocab.recognizer()
        events = run(rec, (body(left, right, t=k / 30, layout=layout) for k in range(60)))
        assert events == [], (left, right)


def test_evaluate_gives_the_raw_match_of_every_posture(body_vocab):
    rec = body_vocab.recognizers()[0]
    assert isinstance(rec, PostureRecognizer)
    raw = rec.evaluate(posture_of("FORWARD"))
    assert raw == [g == "FORWARD" for g in rec.gestures]
    raw = rec.evaluate(posture_of("UP", missing=("left_wrist",)))
    assert raw[rec.gestures.index("UP")] is None            # unknown, not False
    assert raw[rec.gestures.index("DOWN")] is False         # false whatever the left wrist does


def test_an_arm_sweeping_through_a_posture_does_not_count(body_vocab):
    """Raising the left arm sideways to DOWN passes LEFT at speed: the stillness gate."""
    rec = body_vocab.recognizer()
    frames = [body("down", "down", t=k / 30) for k in range(30)]
    t0 = 1.0
    # left arm from down through sideways to up in 1.5 s: the wrist moves at 1.2 m/s and
    # spends 0.3 s at shoulder height, longer than LEFT's hold time
    for k in range(46):
        a = math.radians(180.0 * k / 45)           # 0 = down, 90 = sideways, 180 = up
        d = (-math.sin(a), 0.0, -math.cos(a))
        f = body("down", "down", t=t0 + k / 30)
        i_sh, i_wr = f.index("left_shoulder"), f.index("left_wrist")
        f.joints[i_wr] = f.joints[i_sh] + 0.56 * np.array(d)
        f.joints[f.index("left_elbow")] = f.joints[i_sh] + 0.30 * np.array(d)
        frames.append(f)
    frames += [body("up", "down", t=t0 + 46 / 30 + k / 30) for k in range(30)]
    assert starts(run(rec, frames)) == ["DOWN"]


# --- timing: hold, release, hold period, hysteresis, grace -------------------------------

TIMING_VOCAB = """\
vocabulary: timing
modality: body
defaults: {hold: 200ms, release: 150ms, grace: 250ms, hold_period: 100ms}
gestures:
  RAISED:
    kind: posture
    all:
      - direction: {segment: [right_shoulder, right_wrist], axis: up, within: 30deg}
  HIGH:
    kind: posture
    all:
      - above: [right_wrist, head]
  BOTH:
    kind: posture
    stop: true
    hold: 100ms
    all:
      - above: [right_wrist, head]
      - above: [left_wrist, head]
bindings: {RAISED: "JOG arm={arm} axis=+x", HIGH: "HALT", BOTH: "STOP"}
"""
RATE = 20.0  # frames at exact multiples of 50 ms


def timing_recognizer() -> GestureRecognizer:
    return parse_vocabulary(TIMING_VOCAB, "timing.yaml").recognizer()


def frames_from(poses: list[tuple[str, str]], **kw) -> list[BodyFrame]:
    return [body(left, right, t=k / RATE, **kw) for k, (left, right) in enumerate(poses)]


def phases(events: list[GestureEvent]) -> list[tuple[str, str, float]]:
    return [(e.gesture, e.phase, round(e.t, 6)) for e in events]


def test_start_comes_exactly_at_the_hold_time_and_end_at_the_release_time():
    rec = timing_recognizer()
    poses = [("down", "down")] * 4 + [("down", "up")] * 16 + [("down", "down")] * 6
    ev = run(rec, frames_from(poses))
    # raised from t = 0.20: start at 0.20 + 0.20; hold every 100 ms; false from t = 1.00,
    # end at 1.00 + 0.15
    assert phases(ev) == (
        [("RAISED", "start", 0.4)]
        + [("RAISED", "hold", round(0.5 + 0.1 * i, 6)) for i in range(5)]
        + [("RAISED", "end", 1.15)])
    assert all(e.arrival_ns == 0 for e in ev)


def test_hold_period_zero_gives_a_hold_event_on_every_frame():
    text = TIMING_VOCAB.replace("hold_period: 100ms", "hold_period: 0")
    rec = parse_vocabulary(text).recognizer()
    ev = run(rec, frames_from([("down", "up")] * 10))
    assert [e.phase for e in ev] == ["start"] + ["hold"] * 5


def test_a_false_spell_shorter_than_the_release_time_keeps_the_gesture():
    rec = timing_recognizer()
    poses = [("down", "up")] * 10 + [("down", "down")] * 2 + [("down", "up")] * 6
    ev = run(rec, frames_from(poses))
    assert [p for p in phases(ev) if p[1] != "hold"] == [("RAISED", "start", 0.2)]
    holds = [p[2] for p in phases(ev) if p[1] == "hold"]
    assert 0.5 not in holds and 0.55 not in holds       # no hold while false
    assert holds[-1] == 0.8                             # and they resume


def test_a_false_frame_before_the_hold_time_restarts_the_hold():
    rec = timing_recognizer()
    poses = [("down", "up")] * 3 + [("down", "down")] + [("down", "up")] * 6
    ev = run(rec, frames_from(poses))
    assert phases(ev)[0] == ("RAISED", "start", 0.4)   # true again from 0.20


def test_a_dropout_shorter_than_the_grace_time_changes_nothing():
    rec = timing_recognizer()
    frames = frames_from([("down", "up")] * 30)
    for k in (2, 3, 12, 13, 14, 15, 16):     # right wrist lost before and during the hold
        frames[k] = body("down", "up", t=k / RATE, missing=("right_wrist",))
    ev = run(rec, frames)
    assert [p for p in phases(ev) if p[1] != "hold"] == [("RAISED", "start", 0.2)]


def test_a_long_dropout_ends_the_gesture_after_grace_plus_release():
    rec = timing_recognizer()
    frames = frames_from([("down", "up")] * 40)
    for k in range(20, 40):
        frames[k] = body("down", "up", t=k / RATE, missing=("right_wrist", "right_shoulder"))
    ev = run(rec, frames)
    # last seen at 0.95; the joints keep their positions for JOINT_MEMORY (0.2 s, to 1.15),
    # then the posture is unknown and keeps its decision for the grace time (0.25 s, to
    # 1.40); false from the next frame, 1.45, and it ends after the release time, at 1.60
    assert JOINT_MEMORY == 0.2
    assert [p for p in phases(ev) if p[1] != "hold"] == [
        ("RAISED", "start", 0.2), ("RAISED", "end", 1.6)]
    assert max(p[2] for p in phases(ev) if p[1] == "hold") <= 1.4


def test_unknown_from_the_start_is_no_gesture():
    rec = timing_recognizer()
    ev = run(rec, [body("down", "up", t=k / RATE, missing=("right_wrist",)) for k in range(20)])
    assert ev == []


def test_frames_older_than_the_last_are_ignored():
    rec = timing_recognizer()
    run(rec, frames_from([("down", "up")] * 6))
    assert rec.feed(body("down", "down", t=0.01)) == []
    rec.reset()
    assert starts(run(rec, frames_from([("down", "up")] * 6))) == ["RAISED"]


def test_only_one_posture_is_active_and_the_first_defined_wins_a_tie():
    rec = timing_recognizer()
    # right arm straight up: RAISED and HIGH both qualify in the same frame
    ev = run(rec, frames_from([("down", "up")] * 8))
    assert starts(ev) == ["RAISED"]


def test_the_active_posture_hands_over_at_once_when_it_is_false_and_another_qualifies():
    rec = timing_recognizer()
    # RAISED+HIGH, then wide_up: wrist still above the head but 40° off vertical: HIGH only
    poses = [("down", "up")] * 8 + [("down", "wide_up")] * 4
    ev = run(rec, frames_from(poses))
    handover = [p for p in phases(ev) if p[1] != "hold"]
    assert handover == [("RAISED", "start", 0.2), ("RAISED", "end", 0.4), ("HIGH", "start", 0.4)]


def test_stop_preempts_the_active_posture_and_goes_out_first():
    rec = timing_recognizer()
    poses = [("down", "up")] * 8 + [("up", "up")] * 6 + [("down", "up")] * 8
    ev = run(rec, frames_from(poses))
    main = [p for p in phases(ev) if p[1] != "hold"]
    assert main == [
        ("RAISED", "start", 0.2),
        ("BOTH", "start", 0.5), ("RAISED", "end", 0.5),    # same frame, stop first
        ("BOTH", "end", 0.85), ("RAISED", "start", 0.85),  # RAISED held all along
    ]
    stop_frame = [e for e in ev if e.t == pytest.approx(0.5)]
    assert stop_frame[0].is_stop and stop_frame[0].gesture == "BOTH"
    # no other posture starts while a stop gesture is active
    assert not [e for e in ev if 0.5 < e.t < 0.85 and e.phase == "start"]


def test_stop_is_not_delayed_by_dropouts(body_vocab):
    rec = body_vocab.recognizer()
    frames = [posture_of(None, t=k / 30) for k in range(15)]
    for k in range(15, 30):
        miss = ("left_wrist",) if k % 2 else ("right_shoulder",)
        frames.append(posture_of("STOP", t=k / 30, missing=miss if k > 15 else ()))
    ev = run(rec, frames)
    stop = next(e for e in ev if e.gesture == "STOP")
    # first STOP frame at 15/30 s; hold 100 ms: decided within hold + one frame
    assert stop.phase == "start" and stop.t <= 15 / 30 + 0.1 + 1 / 30 + 1e-9


def test_the_shipped_stop_posture_preempts_a_jog(body_vocab):
    rec = body_vocab.recognizer()
    ev = hold_pose(rec, "UP", seconds=1.0) + hold_pose(rec, "STOP", t0=1.0, seconds=0.5)
    key = [(e.gesture, e.phase) for e in ev if e.phase != "hold"]
    assert key[:2] == [("UP", "start"), ("STOP", "start")]
    assert ("UP", "end") in key
    i_stop = next(i for i, e in enumerate(ev) if e.gesture == "STOP")
    assert ev[i_stop].is_stop and all(e.gesture != "UP" or e.phase != "start"
                                      for e in ev[i_stop:])


def test_a_layout_specific_joint_needs_frames_of_that_layout():
    rec = PostureRecognizer([PostureSpec("TIP", (Relation("above", "right_hand_tip", "head"),))])
    assert rec.feed(body("down", "up", layout="kinect_v2")) == []
    with pytest.raises(ValueError, match="right_hand_tip"):
        rec.feed(body("down", "up", layout="coco18", t=1.0))


def test_stop_first_orders_stop_events_ahead_and_keeps_the_rest():
    a = GestureEvent("A", "end", 1.0, 0, "body")
    s = GestureEvent("S", "start", 1.0, 0, "hand", "left", 1.0, True)
    b = GestureEvent("B", "start", 1.0, 0, "body")
    assert stop_first([a, b, s]) == [s, a, b]
    assert stop_first([a, b]) == [a, b]


# --- hands ---------------------------------------------------------------------------

HAND_RATE = 110.0


def hand(side: str = "right", palm=(0.0, 0.0, 0.25), extended: tuple[str, ...] = ("index",),
         grab: float = 0.0, velocity=(0.0, 0.0, 0.0), hand_id: int = 1,
         confidence: float = 1.0) -> Hand:
    fingers = tuple(Finger(name=n, extended=n in extended, joints=np.zeros((4, 3)),
                           direction=np.array([0.0, 1.0, 0.0])) for n in FINGER_NAMES)
    return Hand(side=side, palm_position=np.array(palm, dtype=float),  # type: ignore[arg-type]
                palm_normal=np.array([0.0, 0.0, -1.0]), direction=np.array([0.0, 1.0, 0.0]),
                palm_velocity=np.array(velocity, dtype=float), grab_strength=grab,
                fingers=fingers, confidence=confidence, hand_id=hand_id)


def minjerk(s: float) -> float:
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def stroke(t0: float, p0, direction, length: float, duration: float, *, side: str = "right",
           extended=("index",), flicker: dict[int, tuple[str, ...]] | None = None,
           drop: set[int] | None = None) -> tuple[list[HandFrame], tuple, float]:
    """Minimum-jerk palm stroke (peak speed 1.875 length/duration); returns frames, end, end t."""
    u = np.array(direction, dtype=float)
    u /= np.linalg.norm(u)
    n = round(duration * HAND_RATE)
    out = []
    for k in range(n + 1):
        t = t0 + k / HAND_RATE
        p = np.array(p0) + length * minjerk(k / n) * u
        ext = (flicker or {}).get(k, extended)
        hands = () if drop and k in drop else (hand(side, tuple(p), ext),)
        out.append(HandFrame(timestamp=t, hands=hands))
    end = tuple(np.array(p0) + length * u)
    return out, end, t0 + n / HAND_RATE


def still(t0: float, p, seconds: float, **kw) -> tuple[list[HandFrame], float]:
    n = round(seconds * HAND_RATE)
    frames = [HandFrame(timestamp=t0 + (k + 1) / HAND_RATE, hands=(hand(palm=p, **kw),))
              for k in range(n)]
    return frames, t0 + n / HAND_RATE


SWIPES = {
    "SWIPE_UP": ((0, 0, 1), ("index",)), "SWIPE_DOWN": ((0, 0, -1), ("index",)),
    "SWIPE_LEFT": ((-1, 0, 0), ("index", "middle")),
    "SWIPE_RIGHT": ((1, 0, 0), ("index", "middle")),
    "SWIPE3_RIGHT": ((1, 0, 0), ("index", "middle", "ring")),
    "SWIPE3_LEFT": ((-1, 0, 0), ("index", "middle", "ring")),
}


def swipe_run(rec, direction, extended, *, length=0.22, duration=0.3, side="right", **kw):
    p0 = (0.0, 0.0, 0.3) if direction[2] >= 0 else (0.0, 0.0, 0.45)
    pre, t = still(0.0, p0, 0.3, extended=extended, side=side)
    mid, end, t = stroke(t + 1 / HAND_RATE, p0, direction, length, duration, side=side,
                         extended=extended, **kw)
    post, _ = still(t, end, 0.4, extended=extended, side=side)
    return run(rec, pre + mid + post)


@pytest.mark.parametrize("name", list(SWIPES))
def test_each_swipe_is_recognized_once(hand_vocab, name):
    direction, extended = SWIPES[name]
    ev = swipe_run(hand_vocab.recognizer(), direction, extended)
    assert [(e.gesture, e.phase, e.side) for e in ev] == [(name, "start", "right")]
    assert ev[0].modality == "hand" and not ev[0].is_stop and ev[0].confidence == 1.0


def test_a_swipe_is_decided_before_the_stroke_ends(hand_vocab):
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index", "middle"), duration=0.3)
    # the stroke runs from 0.3 s to 0.6 s; 150 mm of its 220 mm are done at about 0.49 s
    assert 0.3 < ev[0].t < 0.55


def test_the_finger_count_picks_the_swipe(hand_vocab):
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index",))
    assert ev == []                       # one finger to the right is no gesture
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index", "middle", "ring", "pinky"))
    assert ev == []


def test_a_finger_flag_flickering_on_a_few_frames_does_not_matter(hand_vocab):
    flicker = {k: ("index", "middle", "ring") for k in (3, 9, 15)}
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index", "middle"), flicker=flicker)
    assert starts(ev) == ["SWIPE_RIGHT"]


def test_a_hand_lost_for_a_few_frames_mid_stroke_still_swipes(hand_vocab):
    ev = swipe_run(hand_vocab.recognizer(), (0, 0, -1), ("index",), drop={10, 11, 12, 13, 14})
    assert starts(ev) == ["SWIPE_DOWN"]


def test_slow_motion_does_not_swipe(hand_vocab):
    # 300 mm in 1.2 s: peak 0.47 m/s, long enough but far below 1000 mm/s
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index", "middle"), length=0.3,
                   duration=1.2)
    assert ev == []
    # 60 mm flick at 1.1 m/s peak: fast but short
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 0), ("index", "middle"), length=0.06,
                   duration=0.1)
    assert ev == []


def test_an_off_axis_stroke_is_no_swipe(hand_vocab):
    ev = swipe_run(hand_vocab.recognizer(), (1, 0, 1), ("index", "middle"))   # 45° diagonal
    assert ev == []


def _there_and_back(rec, back_duration: float, pause: float, extended=("index", "middle")):
    p0 = (-0.11, 0.0, 0.3)
    pre, t = still(0.0, p0, 0.3, extended=extended)
    out, end, t = stroke(t + 1 / HAND_RATE, p0, (1, 0, 0), 0.22, 0.3, extended=extended)
    rest, t = still(t, end, pause, extended=extended)
    back, home, t = stroke(t + 1 / HAND_RATE, end, (-1, 0, 0), 0.22, back_duration,
                           extended=extended)
    post, _ = still(t, home, 0.5, extended=extended)
    return run(rec, pre + out + rest + back + post)


def test_the_slow_return_stroke_does_not_fire_the_opposite_swipe(hand_vocab):
    ev = _there_and_back(hand_vocab.recognizer(), back_duration=0.8, pause=0.15)
    assert starts(ev) == ["SWIPE_RIGHT"]


def test_a_brisk_return_within_the_return_window_does_not_fire(hand_vocab):
    ev = _there_and_back(hand_vocab.recognizer(), back_duration=0.3, pause=0.1)
    assert starts(ev) == ["SWIPE_RIGHT"]


def test_a_deliberate_opposite_swipe_after_the_return_window_fires(hand_vocab):
    ev = _there_and_back(hand_vocab.recognizer(), back_duration=0.3, pause=1.0)
    assert starts(ev) == ["SWIPE_RIGHT", "SWIPE_LEFT"]


def test_the_same_swipe_twice_fires_twice(hand_vocab):
    rec = hand_vocab.recognizer()
    ev = swipe_run(rec, (0, 0, 1), ("index",))
    frames, _, t = stroke(2.0, (0.0, 0.0, 0.2), (0, 0, 1), 0.22, 0.3)
    ev += run(rec, frames + still(t, (0.0, 0.0, 0.42), 0.3)[0])
    assert starts(ev) == ["SWIPE_UP", "SWIPE_UP"]


def test_each_hand_swipes_on_its_own():
    rec = SwipeRecognizer([SwipeSpec("R", (1.0, 0.0, 0.0), fingers=1)])
    left, _, _ = stroke(0.0, (0.0, 0.0, 0.3), (1, 0, 0), 0.22, 0.3, side="left")
    right, _, _ = stroke(0.0, (0.0, 0.0, 0.3), (0, 0, 1), 0.22, 0.3, side="right")
    frames = [HandFrame(timestamp=a.timestamp, hands=a.hands + b.hands)
              for a, b in zip(left, right, strict=True)]
    ev = run(rec, frames)
    assert [(e.gesture, e.side) for e in ev] == [("R", "left")]


def _pose_frames(t0: float, seconds: float, **kw) -> list[HandFrame]:
    n = round(seconds * HAND_RATE)
    return [HandFrame(timestamp=t0 + k / HAND_RATE, hands=(hand(**kw),)) for k in range(n)]


def test_a_held_fist_is_the_hand_stop(hand_vocab):
    rec = hand_vocab.recognizer()
    ev = run(rec, _pose_frames(0.0, 0.3, extended=("index",))
             + _pose_frames(0.3, 0.5, extended=(), grab=0.97)
             + _pose_frames(0.8, 0.4, extended=("index",), grab=0.1))
    main = [(e.gesture, e.phase) for e in ev if e.phase != "hold"]
    assert main == [("FIST", "start"), ("FIST", "end")]
    first = ev[0]
    assert first.is_stop and first.side == "right"
    assert 0.4 - 1e-9 <= first.t <= 0.4 + 1 / HAND_RATE + 1e-9       # hold 100 ms
    end = next(e for e in ev if e.phase == "end")
    assert 0.95 - 1e-9 <= end.t <= 0.95 + 1 / HAND_RATE + 1e-9       # release 150 ms


def test_an_open_palm_held_still_for_its_hold_switches_the_arm(hand_vocab):
    rec = hand_vocab.recognizer()
    ev = run(rec, _pose_frames(0.0, 1.5, extended=FINGER_NAMES, grab=0.0))
    assert starts(ev) == ["OPEN_PALM"]
    # held 1 s once the stillness window (0.8 x 0.2 s) knows the palm is still
    assert 1.16 - 1e-9 <= ev[[e.phase for e in ev].index("start")].t <= 1.16 + 2 / HAND_RATE
    assert [round(e.progress, 1) for e in ev if e.phase == "progress"] == [0.2, 0.4, 0.6, 0.8]
    # shorter is nothing
    assert starts(run(hand_vocab.recognizer(),
                      _pose_frames(0.0, 1.1, extended=FINGER_NAMES, grab=0.0))) == []
    assert hand_vocab.command_for("OPEN_PALM", arm="left") == "@arm next"
    # a half-closed hand is neither
    ev = run(hand_vocab.recognizer(), _pose_frames(0.0, 0.5, extended=("thumb",), grab=0.5))
    assert ev == []


def test_a_hand_leaving_the_view_ends_its_pose_after_grace_and_release(hand_vocab):
    rec = hand_vocab.recognizer()
    ev = run(rec, _pose_frames(0.0, 0.5, extended=(), grab=1.0))
    gone = [HandFrame(timestamp=0.5 + k / HAND_RATE, hands=()) for k in range(60)]
    ev += run(rec, gone)
    end = next(e for e in ev if e.phase == "end")
    last_seen = (0.5 * HAND_RATE - 1) / HAND_RATE
    assert end.t >= last_seen + 0.2 + 0.15 - 1e-9                 # grace 200 ms + release
    assert end.t <= last_seen + 0.2 + 0.15 + 2 / HAND_RATE + 1e-9


def test_each_hand_holds_its_own_pose(hand_vocab):
    rec = hand_vocab.recognizer()
    frames = [HandFrame(timestamp=k / HAND_RATE,
                        hands=(hand("left", extended=(), grab=1.0),
                               hand("right", extended=FINGER_NAMES)))
              for k in range(140)]
    ev = run(rec, frames)
    assert sorted((e.gesture, e.side) for e in ev if e.phase == "start") == [
        ("FIST", "left"), ("OPEN_PALM", "right")]
    assert ev[0].is_stop                                     # stop events first


def test_the_combined_recognizer_routes_frames_by_modality(body_vocab, hand_vocab):
    from gesture_bridge.vocabulary import merge

    rec = merge([body_vocab, hand_vocab]).recognizer()
    ev = hold_pose(rec, "UP", seconds=0.6)
    ev += run(rec, _pose_frames(0.6, 0.4, extended=(), grab=1.0))
    assert starts(ev) == ["UP", "FIST"]
    with pytest.raises(TypeError):
        rec.feed("not a frame")  # type: ignore[arg-type]


def test_recognition_cost_is_modest(body_vocab, hand_vocab):
    """A loose guard against pathological slowdowns (the goal is 50 µs; see the report)."""
    rec = body_vocab.recognizer()
    frames = [posture_of(g, t=k / 30, layout="kinect_v2")
              for k, g in enumerate([None, "UP", "STOP", "LEFT"] * 50)]
    t0 = time.perf_counter()
    run(rec, frames)
    per_body = (time.perf_counter() - t0) / len(frames)
    rec = hand_vocab.recognizer()
    hf = [HandFrame(timestamp=k / HAND_RATE,
                    hands=(hand("left", (0.001 * k, 0, 0.25)), hand("right", extended=())))
          for k in range(300)]
    t0 = time.perf_counter()
    run(rec, hf)
    per_hand = (time.perf_counter() - t0) / len(hf)
    assert per_body < 1e-3 and per_hand < 1e-3


LEAP_DATA = SHARED_DATA / "leap_v6"


def test_a_real_leap_recording_of_two_grabs_gives_two_fists_and_no_swipe(hand_vocab):
    """grab.json: grab strength 0 -> 1 -> 0 -> 0.95 (the hand poses need no calibration)."""
    from gesture_bridge.sources.leap import load_leap_recording, parse_leap_frame

    _, frames = load_leap_recording(LEAP_DATA / "grab.json")
    ev = run(hand_vocab.recognizer(), (parse_leap_frame(d) for d in frames))
    assert starts(ev) == ["FIST", "FIST"]  # and no open palm: it opens, but not for 1 s


# --- pointing (vocabularies/pointing.yaml) ----------------------------------------------

def pointing_hand(t: float, *, thumb: bool = False, sweep: float = 0.0, side: str = "right",
                  speed: float = 0.0) -> Hand:
    """A hand whose index MCP→tip ray points forward and down, turning ``sweep`` rad/s
    about +z; middle, ring, pinky curled; the thumb out if ``thumb``."""
    a = sweep * t
    d = np.array([math.sin(a), math.cos(a), -0.6])
    d /= np.linalg.norm(d)
    mcp = np.array([0.0, 0.0, 0.25])
    extended = ("index", "thumb") if thumb else ("index",)
    h = hand(side=side, extended=extended, velocity=(speed, 0.0, 0.0))
    h.finger("index").joints[:] = [mcp + k * d for k in (0.0, 0.04, 0.065, 0.085)]
    # the thumb tip tucked under the index, or out to the side: 51 mm apart
    h.finger("thumb").joints[3] = (-0.05, 0.01, 0.25) if thumb else (0.0, 0.02, 0.235)
    return h


def pointing_frames(t0: float, seconds: float, **kw) -> list[HandFrame]:
    return [HandFrame(timestamp=t0 + k / HAND_RATE, hands=(pointing_hand(t0 + k / HAND_RATE,
                                                                         **kw),))
            for k in range(round(seconds * HAND_RATE))]


@pytest.fixture(scope="module")
def pointing_vocab() -> Vocabulary:
    return load_vocabulary(VOCABS / "pointing.yaml")


def test_a_steady_index_ray_is_pointing_after_its_hold(pointing_vocab):
    ev = run(pointing_vocab.recognizer(), pointing_frames(0.0, 1.0))
    assert starts(ev) == ["POINT"]
    first = ev[0]
    # steadiness needs half a window of rays (0.15 s), then the 200 ms hold
    assert 0.35 - 1e-9 <= first.t <= 0.35 + 2 / HAND_RATE and first.side == "right"
    assert pointing_vocab.command_for("POINT") is None


def test_a_sweeping_ray_or_a_moving_hand_is_not_pointing(pointing_vocab):
    assert run(pointing_vocab.recognizer(), pointing_frames(0.0, 1.0, sweep=1.5)) == []
    assert run(pointing_vocab.recognizer(), pointing_frames(0.0, 1.0, speed=0.5)) == []


def test_the_thumb_out_ends_pointing_and_is_the_pistol(pointing_vocab):
    rec = pointing_vocab.recognizer()
    ev = run(rec, pointing_frames(0.0, 1.0) + pointing_frames(1.0, 0.5, thumb=True))
    main = [(e.gesture, e.phase) for e in ev if e.phase not in ("hold", "progress")]
    assert main == [("POINT", "start"), ("PISTOL", "start"), ("POINT", "end")] or \
        main == [("POINT", "start"), ("POINT", "end"), ("PISTOL", "start")]
    pistol = next(e for e in ev if e.gesture == "PISTOL" and e.phase == "start")
    assert 1.3 - 1e-9 <= pistol.t <= 1.3 + 2 / HAND_RATE          # hold 300 ms
    # a pistol from the start follows no point: it is nothing
    assert starts(run(pointing_vocab.recognizer(),
                      pointing_frames(0.0, 1.0, thumb=True))) == []


def test_the_ray_joints_and_finger_are_configurable():
    vocab = parse_vocabulary("""\
vocabulary: p
modality: hand
gestures:
  AIM: {kind: pointing, finger: index, joints: [pip, tip], thumb: any, hold: 100ms}
bindings:
  AIM: null
""")
    rec = vocab.recognizer()
    frames = pointing_frames(0.0, 0.5, thumb=True)
    assert starts(run(rec, frames)) == ["AIM"]        # thumb: any, no steadiness gate
    broken = pointing_frames(0.0, 0.5)
    for f in broken:                                   # pip == tip: no ray, no pointing
        f.hands[0].finger("index").joints[3] = f.hands[0].finger("index").joints[1]
    assert run(vocab.recognizer(), broken) == []


def test_finger_ray_origin_and_direction():
    from gesture_bridge.recognizers import finger_ray

    h = pointing_hand(0.0)
    o, v = finger_ray(h)
    assert np.allclose(o, h.finger("index").joints[3])
    assert np.allclose(v, np.array([0.0, 1.0, -0.6]) / math.sqrt(1.36))
