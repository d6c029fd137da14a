"""The synthetic performer: scripts, determinism, kinematics, noise, dropouts, ground truth."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.frames import (
    CANONICAL_JOINTS,
    LAYOUTS,
    BodyFrame,
    HandFrame,
    frame_to_dict,
)
from gesture_bridge.sources.performer import (
    BODY_GESTURES,
    HAND_GESTURES,
    POINTING_GESTURES,
    Performer,
    ScriptError,
    load_script,
    make_script,
    parse_duration,
    random_performer_params,
)
from gesture_bridge.sources.performer.hand import aim_orientation, hand_geometry

SCRIPTS = Path(__file__).resolve().parents[1] / "vocabularies" / "scripts"
SWIPES = [g for g, s in HAND_GESTURES.items() if s.direction is not None]

# The shared gesture definitions (the paper's §2, person's own sides), written out here
# independently of the performer's tables: (right arm, left arm).
EXPECTED_POSTURES = {
    "UP": ("up", "down"), "DOWN": ("down", "up"), "LEFT": ("down", "side"),
    "RIGHT": ("side", "down"), "FORWARD": ("up", "side"), "BACKWARD": ("side", "up"),
    "STOP": ("up", "up"),
}
EXPECTED_HAND = {  # extended fingers, direction in G (+x user's right, +z up)
    "SWIPE_UP": ({"index"}, (0, 0, 1)), "SWIPE_DOWN": ({"index"}, (0, 0, -1)),
    "SWIPE_LEFT": ({"index", "middle"}, (-1, 0, 0)),
    "SWIPE_RIGHT": ({"index", "middle"}, (1, 0, 0)),
    "SWIPE3_RIGHT": ({"index", "middle", "ring"}, (1, 0, 0)),
    "SWIPE3_LEFT": ({"index", "middle", "ring"}, (-1, 0, 0)),
    "FIST": (set(), None), "OPEN_PALM": ({"thumb", "index", "middle", "ring", "pinky"}, None),
}


def test_gesture_tables_match_the_shared_definitions():
    assert BODY_GESTURES == EXPECTED_POSTURES
    assert {g: (set(s.extended), s.direction) for g, s in HAND_GESTURES.items()} == {
        g: (ext, None if d is None else tuple(float(x) for x in d))
        for g, (ext, d) in EXPECTED_HAND.items()}


def split(frames):
    frames = list(frames)
    bodies = [f for f in frames if isinstance(f, BodyFrame)]
    hands = [f for f in frames if isinstance(f, HandFrame)]
    return bodies, hands


def idx(layout: str, name: str) -> int:
    return LAYOUTS[layout].index(CANONICAL_JOINTS[layout][name])


def in_span(times: np.ndarray, label) -> np.ndarray:
    return (times >= label.start) & (times < label.end)


# --- scripts ----------------------------------------------------------------

def test_parse_duration_accepts_seconds_milliseconds_and_numbers():
    assert parse_duration("1.0s") == 1.0
    assert parse_duration("500ms") == pytest.approx(0.5)
    assert parse_duration(2) == 2.0
    assert parse_duration("0.25") == 0.25
    for bad in ("0s", "-1s", "1.0 sec", "fast", True, None, "4000s"):
        with pytest.raises((TypeError, ValueError)):
            parse_duration(bad)


def test_shorthand_flow_and_block_steps_mean_the_same():
    text = (
        "performer: {height: 1.6, seed: 4}\n"
        "steps:\n"
        "  - gesture: UP, for: 1.5s   # shorthand of DESIGN.md\n"
        "  - {gesture: idle, for: 500ms}\n"
        "  - gesture: SWIPE_LEFT\n"
        "  - gesture: idle\n"
        "    for: 2\n"
        "    modality: hand\n"
    )
    s = load_script(text)
    assert [(st.gesture, st.duration, st.modality, st.line) for st in s.steps] == [
        ("UP", 1.5, None, 3), ("idle", 0.5, None, 4), ("SWIPE_LEFT", None, None, 5),
        ("idle", 2.0, "hand", 6),
    ]
    assert s.performer.height == 1.6 and s.performer.seed == 4


@pytest.mark.parametrize("text, line, words", [
    ("steps:\n  - gesture: UP, for: 1s\n  - gesture: UP, fro: 1s\n", 3, "fro"),
    ("steps:\n  - gesture: UP\n  - gesture: UPP\n", 3, "did you mean 'UP'"),
    ("steps:\n  - gesture: idle\n  - gesture: UP, for: 1.0 sec\n", 3, "bad duration"),
    ("performer:\n  height: 1.7\n  heigth: 1.8\nsteps:\n  - gesture: UP\n", 3, "'height'"),
    ("performer:\n  seed: 1\n  height: 3.0\nsteps:\n  - gesture: UP\n", 3, "height"),
    ("performer: {layout: openpose}\nsteps:\n  - gesture: UP\n", 1, "layout"),
    ("steps:\n  - gesture: UP\n    gesture: DOWN\n", 3, "duplicate key"),
    ("steps:\n  - gesture: UP\n  - for: 1s\n", 3, "no gesture"),
    ("stepz:\n  - gesture: UP\n", 1, "stepz"),
    ("steps: []\n", 1, "non-empty"),
    ("steps:\n  - gesture: UP\n  - [UP, 1]\n", 3, "mapping"),
    ("steps:\n  - gesture: UP, modality: hand\n", 2, "only for idle"),
    ("steps:\n  - gesture: UP\n   - gesture: DOWN\n", 3, "YAML error"),
    ("steps:\n  - gesture: UP, for: !!float x\n", 2, "step 1 for: bad !!float value 'x'"),
    ("performer: {seed: !!int abc}\nsteps:\n  - gesture: UP\n", 1,
     "performer.seed: bad !!int value 'abc'"),
    ("steps:\n  - gesture: UP\n  - {gesture: !move UP}\n", 3, "bad !move value 'UP'"),
    ("steps:\n  - gesture: POINT, at: [0.6, !!int y, 0], for: 1s\n", 2, "bad !!int value 'y'"),
    ("performer: {sensors: [[body]]}\nsteps:\n  - gesture: UP\n", 1, "sensors must be"),
])
def test_script_errors_say_line_and_what(text, line, words):
    with pytest.raises(ScriptError) as e:
        load_script(text)
    msg = str(e.value)
    assert msg.startswith(f"<script>:{line}:"), msg
    assert words in msg


def test_script_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("steps:\n  - gesture: idle\n  - gesture: JUMP\n")
    with pytest.raises(ScriptError, match=rf"^{re.escape(str(path))}:3: unknown gesture 'JUMP'"):
        load_script(path)
    with pytest.raises(ScriptError, match="cannot read"):
        load_script(str(tmp_path / "missing.yaml"))


def test_make_script_validates_like_the_loader():
    s = make_script([("UP", 1.0), ("idle", None), ("idle", 1.0, "hand")], seed=5, height=1.6)
    assert [st.gesture for st in s.steps] == ["UP", "idle", "idle"]
    assert s.steps[2].modality == "hand" and s.performer.seed == 5
    with pytest.raises(ScriptError, match="^step 2: unknown gesture"):
        make_script([("UP", 1.0), ("WAVE", 1.0)])
    with pytest.raises(ScriptError, match="height"):
        make_script([("UP", 1.0)], height=0.5)
    with pytest.raises(ScriptError, match="performer key"):
        make_script([("UP", 1.0)], colour="red")


def test_shipped_scripts_do_every_gesture_within_a_minute():
    body = load_script(SCRIPTS / "demo_body.yaml")
    hand = load_script(SCRIPTS / "demo_hand.yaml")
    both = load_script(SCRIPTS / "demo_all.yaml")
    assert {s.gesture for s in body.steps} >= set(BODY_GESTURES)
    assert {s.gesture for s in hand.steps} >= set(HAND_GESTURES)
    assert {s.gesture for s in both.steps} >= set(BODY_GESTURES) | set(HAND_GESTURES)
    p = Performer(both)
    assert p.duration < 60.0
    assert {lab.gesture for lab in p.labels} >= set(BODY_GESTURES) | set(HAND_GESTURES)


# --- determinism, timeline, rates ------------------------------------------

def _dicts(performer: Performer, **kw):
    return [frame_to_dict(f) for f in performer.iter_frames(**kw)]


def test_same_seed_same_frames_other_seed_other_frames():
    script = make_script([("idle", 0.5), ("UP", 0.6), ("SWIPE_RIGHT", None), ("FIST", 0.3)],
                         dropout=0.05, frame_drop=0.02)
    a, b = Performer(script, seed=11), Performer(script, seed=11)
    fa = _dicts(a)
    assert fa == _dicts(b)
    assert fa == _dicts(a), "iterating again starts over"
    assert a.labels == b.labels
    assert _dicts(Performer(script, seed=12)) != fa


def test_labels_cover_the_script_in_order_excluding_transitions():
    script = load_script(SCRIPTS / "demo_all.yaml")
    p = Performer(script)
    labels = p.labels
    assert [lab.gesture for lab in labels] == [s.gesture for s in script.steps]
    assert [lab.extra["step"] for lab in labels] == list(range(len(script.steps)))
    prev_end = p.start
    for step, lab in zip(script.steps, labels, strict=True):
        expected_mod = ("hand" if step.gesture in HAND_GESTURES or step.modality == "hand"
                        else "body" if step.gesture in BODY_GESTURES else lab.modality)
        assert lab.modality == expected_mod
        assert lab.extra["transition_start"] == pytest.approx(prev_end)
        assert lab.start >= prev_end + 0.9 * p.spec.transition - 1e-9, "a transition precedes"
        assert lab.start - prev_end < 3.0
        if step.duration is not None:
            assert lab.end - lab.start == pytest.approx(step.duration)
        else:
            assert 0.2 <= lab.end - lab.start <= 0.5
        prev_end = lab.end
    assert prev_end == pytest.approx(p.end)
    # idle/random inherit the modality of the gesture before them
    hand_idles = [lab for lab in labels if lab.gesture == "idle" and lab.modality == "hand"]
    assert len(hand_idles) == 9


def test_frames_come_at_the_sensor_rates_in_timestamp_order():
    p = Performer(load_script(SCRIPTS / "demo_all.yaml"), t0=100.0)
    frames = list(p.iter_frames(clean=True))
    ts = np.array([f.timestamp for f in frames])
    assert np.all(np.diff(ts) >= 0.0)
    bodies, hands = split(frames)
    tb = np.array([f.timestamp for f in bodies])
    th = np.array([f.timestamp for f in hands])
    assert tb[0] == 100.0 and tb[-1] < p.end and th[-1] < p.end
    assert np.allclose(np.diff(tb), 1.0 / 30.0)
    dh = np.diff(th)
    assert np.all(dh > 0.0)
    assert np.median(dh) == pytest.approx(1.0 / 110.0, rel=0.02)
    assert len(hands) / p.duration == pytest.approx(110.0, rel=0.01)
    assert len(bodies) == math.ceil(p.duration * 30.0 - 1e-9)


def test_body_only_script_gives_empty_hand_frames_or_none():
    script = make_script([("idle", 1.0), ("UP", 1.0)])
    _, hands = split(Performer(script).iter_frames())
    assert len(hands) > 200 and all(h.hands == () for h in hands)
    assert split(Performer(script, sensors=["body"]).iter_frames())[1] == []
    bodies, hands = split(Performer(script, sensors=["hand"]).iter_frames())
    assert bodies == [] and hands


# --- body kinematics ---------------------------------------------------------

def _body(script, **kw):
    p = Performer(script, **kw)
    bodies, _ = split(p.iter_frames(clean=True))
    t = np.array([f.timestamp for f in bodies])
    joints = np.stack([f.joints for f in bodies])
    return p, t, joints


def test_no_teleporting_joints_between_consecutive_clean_frames():
    steps = [("idle", 1.0)] + [(g, 0.8) for g in BODY_GESTURES] + [("random", 6.0)]
    for layout in ("coco18", "kinect_v2"):
        for seed in (0, 1):
            _, t, j = _body(make_script(steps, transition=0.3), seed=seed, layout=layout)
            speed = np.linalg.norm(np.diff(j, axis=0), axis=2) / np.diff(t)[:, None]
            assert speed.max() < 5.0, (layout, seed, speed.max())
            assert speed.max() > 1.0, "postures are reached by real motion"


def _arm_checks(layout, j, side, kind, arm_len):
    sh, wr, el = (j[:, idx(layout, f"{side}_{n}")] for n in ("shoulder", "wrist", "elbow"))
    other = "right" if side == "left" else "left"
    head = j[:, idx(layout, "head")]
    hip = j[:, idx(layout, f"{side}_hip")]
    upper = el - sh
    elevation = np.degrees(np.arccos(-upper[:, 2] / np.linalg.norm(upper, axis=1)))
    if kind == "up":
        assert np.all(wr[:, 2] > head[:, 2] + 0.1), f"{side} wrist above the head"
        assert np.all(elevation > 148.0), f"{side} arm extended upwards (150-180 deg)"
    elif kind == "down":
        assert np.all(wr[:, 2] < hip[:, 2]), f"{side} wrist below the hip"
        assert np.all(elevation < 25.0), f"{side} arm held down (0-25 deg)"
    else:  # sideways at shoulder height, pointing outwards along the shoulder line
        out = sh - j[:, idx(layout, f"{other}_shoulder")]
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        arm = wr - sh
        cos = np.sum(arm * out, axis=1) / np.linalg.norm(arm, axis=1)
        assert np.all(cos > math.cos(math.radians(30.0))), f"{side} arm sideways"
        assert np.all(np.abs(wr[:, 2] - sh[:, 2]) < 0.15), f"{side} wrist at shoulder height"
        assert np.all(np.abs(elevation - 90.0) < 15.0), f"{side} arm horizontal (+-15 deg)"
        assert np.all(np.linalg.norm(arm, axis=1) > 0.8 * arm_len), f"{side} arm extended"


@pytest.mark.parametrize("gesture", list(BODY_GESTURES))
@pytest.mark.parametrize("layout", ["coco18", "kinect_v2"])
def test_posture_geometry_in_the_persons_own_frame(gesture, layout):
    right, left = EXPECTED_POSTURES[gesture]
    for seed in range(4):
        script = make_script([("idle", 0.5), (gesture, 1.0), ("idle", 0.5)], seed=seed,
                             height=1.5 + 0.15 * seed)
        p, t, j = _body(script, layout=layout)
        lab = p.labels[1]
        m = in_span(t, lab)
        assert m.sum() == 30
        arm_len = p.model.upper_arm + p.model.forearm
        _arm_checks(layout, j[m], "right", right, arm_len)
        _arm_checks(layout, j[m], "left", left, arm_len)
        for idle in (p.labels[0], p.labels[2]):
            mi = in_span(t, idle)
            for side in ("left", "right"):
                wr = j[mi, idx(layout, f"{side}_wrist")]
                assert np.all(wr[:, 2] < j[mi, idx(layout, f"{side}_hip"), 2] + 0.05)


def test_layouts_share_one_skeleton():
    script = make_script([("FORWARD", 0.5), ("random", 1.0)], seed=3)
    _, _, jc = _body(script, layout="coco18")
    _, _, jk = _body(script, layout="kinect_v2")
    assert jc.shape[1:] == (18, 3) and jk.shape[1:] == (25, 3)
    for name in ("left_wrist", "right_elbow", "right_shoulder", "left_hip", "right_ankle"):
        np.testing.assert_allclose(jc[:, idx("coco18", name)], jk[:, idx("kinect_v2", name)])


def test_person_stands_on_the_floor_facing_the_origin_with_varied_yaw():
    facing_offsets = []
    for seed in range(12):
        height = 1.5 + 0.04 * seed
        _, _, j = _body(make_script([("idle", 0.5)], seed=seed, height=height))
        ankle = j[:, idx("coco18", "left_ankle")]
        nose = j[:, idx("coco18", "head")]
        assert np.all(np.abs(ankle[:, 2] - 0.039 * height) < 0.02)
        assert np.all(np.abs(nose[:, 2] - 0.915 * height) < 0.03)
        mid = 0.5 * (j[:, idx("coco18", "left_hip")] + j[:, idx("coco18", "right_hip")])
        assert np.linalg.norm(mid[0, :2]) == pytest.approx(2.0, abs=0.1)
        right = j[0, idx("coco18", "right_shoulder")] - j[0, idx("coco18", "left_shoulder")]
        forward = np.array([-right[1], right[0]])  # +90° about z from the person's right
        to_origin = -mid[0, :2]
        cross = to_origin[0] * forward[1] - to_origin[1] * forward[0]
        ang = math.degrees(math.atan2(cross, np.dot(to_origin, forward)))
        assert abs(ang) < 25.0
        facing_offsets.append(ang)
    assert np.ptp(facing_offsets) > 10.0


def test_random_body_motion_is_none_of_the_postures():
    for seed in range(3):
        p, t, j = _body(make_script([("random", 20.0)], seed=seed))
        m = in_span(t, p.labels[0])
        jm = j[m]
        head = jm[:, idx("coco18", "head")]
        moved = 0.0
        for side, other in (("left", "right"), ("right", "left")):
            sh = jm[:, idx("coco18", f"{side}_shoulder")]
            wr = jm[:, idx("coco18", f"{side}_wrist")]
            assert np.all(wr[:, 2] < head[:, 2]), "no arm raised above the head"
            out = sh - jm[:, idx("coco18", f"{other}_shoulder")]
            out /= np.linalg.norm(out, axis=1, keepdims=True)
            arm = wr - sh
            cos = np.sum(arm * out, axis=1) / np.linalg.norm(arm, axis=1)
            sideways = (cos > math.cos(math.radians(20.0))) & (np.abs(arm[:, 2]) < 0.10)
            assert not sideways.any(), "no arm sideways at shoulder height"
            moved += float(np.ptp(wr, axis=0).max())
        assert moved > 0.5, "random motion moves the arms"


# --- noise and dropouts ------------------------------------------------------

def test_measured_noise_matches_the_configured_sigma():
    script = make_script([("idle", 1.0), ("UP", 2.0), ("SWIPE_UP", None), ("FIST", 3.0)],
                         noise_body=0.012, noise_hand=0.003, dropout=0.0, frame_drop=0.0)
    p = Performer(script, seed=2)
    nb, nh = split(p.iter_frames())
    cb, ch = split(p.iter_frames(clean=True))
    db = np.stack([a.joints - b.joints for a, b in zip(nb, cb, strict=True)])
    assert np.std(db) == pytest.approx(0.012, rel=0.05)
    assert abs(np.mean(db)) < 0.001
    pairs = [(a.hands[0], b.hands[0]) for a, b in zip(nh, ch, strict=True) if a.hands]
    assert len(pairs) > 400
    dp = np.stack([a.palm_position - b.palm_position for a, b in pairs])
    assert np.std(dp) == pytest.approx(0.003, rel=0.1)
    dj = np.stack([a.fingers[1].joints - b.fingers[1].joints for a, b in pairs])
    assert np.std(dj) == pytest.approx(0.003, rel=0.1)


def test_dropouts_are_nan_with_zero_confidence_never_zero_positions():
    script = make_script([("idle", 4.0), ("LEFT", 4.0)], dropout=0.1, frame_drop=0.05)
    p = Performer(script, seed=4, layout="kinect_v2")
    bodies, _ = split(p.iter_frames())
    expected = math.ceil(p.duration * 30.0 - 1e-9)
    assert 0.88 * expected < len(bodies) < 0.99 * expected, "some whole frames are missing"
    j = np.stack([f.joints for f in bodies])
    c = np.stack([f.confidence for f in bodies])
    lost = np.isnan(j).any(axis=2)
    assert np.array_equal(lost, np.isnan(j).all(axis=2))
    assert np.array_equal(lost, c == 0.0)
    assert lost.mean() == pytest.approx(0.1, abs=0.04)
    assert not np.any(np.all(j == 0.0, axis=2)), "never a zero position"
    assert np.all(c[~lost] > 0.5)
    runs = np.diff(np.concatenate([np.zeros((1, j.shape[1])), lost, np.zeros((1, j.shape[1]))]
                                  , axis=0).astype(int), axis=0)
    run_lengths = np.flatnonzero(runs.T.ravel() == -1) - np.flatnonzero(runs.T.ravel() == 1)
    assert run_lengths.mean() > 1.5, "dropouts last a few frames"
    assert bodies[0].joint("left_wrist") is None or bodies[0].confidence[
        idx("kinect_v2", "left_wrist")] > 0


def test_hand_dropouts_lose_the_whole_hand_for_a_few_frames():
    script = make_script([("idle", 6.0, "hand")], dropout=0.2, frame_drop=0.0)
    _, hands = split(Performer(script, seed=1).iter_frames())
    present = np.array([bool(h.hands) for h in hands])
    assert 0.85 < present.mean() < 0.97
    ids = {h.hands[0].hand_id for h in hands if h.hands}
    assert len(ids) == 1, "a short loss keeps the hand id"


# --- hands --------------------------------------------------------------------

def _hands(script, **kw):
    p = Performer(script, **kw)
    _, hands = split(p.iter_frames(clean=True))
    return p, hands


@pytest.mark.parametrize("gesture", SWIPES)
def test_swipe_is_a_fast_stroke_with_the_named_fingers(gesture):
    extended, direction = EXPECTED_HAND[gesture]
    axis = np.array(direction, dtype=float)
    for seed in range(5):
        script = make_script([("idle", 0.5), (gesture, None), ("idle", 0.5)], seed=seed,
                             hand="left" if seed == 4 else "right")
        p, hands = _hands(script)
        lab = p.labels[1]
        fr = [f.hands[0] for f in hands if lab.start <= f.timestamp < lab.end]
        assert len(fr) >= 0.28 * 110 * 0.95
        pos = np.stack([h.palm_position for h in fr])
        vel = np.stack([h.palm_velocity for h in fr])
        disp = pos[-1] - pos[0]
        length = np.linalg.norm(disp)
        assert 0.15 <= length <= 0.35
        assert np.dot(disp, axis) / length > math.cos(math.radians(15.0))
        speed = np.linalg.norm(vel, axis=1)
        assert speed.max() >= 1.0
        assert np.argmax(speed) not in (0, len(fr) - 1), "bell-shaped speed"
        ts = np.array([f.timestamp for f in hands if lab.start <= f.timestamp < lab.end])
        fd = np.gradient(pos, ts, axis=0)
        assert np.median(np.linalg.norm(fd - vel, axis=1)) < 0.05, "velocity is d(palm)/dt"
        names = {f.name for f in fr[0].fingers if f.extended}
        for h in fr:
            assert {f.name for f in h.fingers if f.extended} == extended == names
            for f in h.fingers:
                if f.name == "thumb":
                    continue
                tip = np.linalg.norm(f.tip - h.palm_position)
                assert (tip > 0.095 * p.spec.hand_size) if f.extended else (tip < 0.065)
        # outside the stroke the hand moves slowly: only the scripted stroke is fast
        rest = [f.hands[0] for f in hands if f.hands and not lab.start <= f.timestamp < lab.end]
        assert max(np.linalg.norm(h.palm_velocity) for h in rest) < 0.6


def test_slow_swipe_when_for_is_long():
    p, hands = _hands(make_script([("SWIPE_RIGHT", 1.5)], seed=0, tremor=0.0))
    lab = p.labels[0]
    assert lab.end - lab.start == 1.5
    assert lab.extra["peak_speed"] < 0.5
    v = max(np.linalg.norm(f.hands[0].palm_velocity) for f in hands if f.hands)
    assert v < 0.55


def test_fist_and_open_palm_poses():
    for seed in range(3):
        p, hands = _hands(make_script([("idle", 0.5, "hand"), ("FIST", 0.6), ("OPEN_PALM", 0.6)],
                                      seed=seed))
        fist, palm = p.labels[1], p.labels[2]
        for f in hands:
            if not f.hands:
                continue
            h = f.hands[0]
            if fist.start <= f.timestamp < fist.end:
                assert h.grab_strength >= 0.95 and h.extended_count == 0
            if palm.start <= f.timestamp < palm.end:
                assert h.grab_strength <= 0.1 and h.extended_count == 5


def test_hand_geometry_is_consistent():
    script = load_script(SCRIPTS / "demo_hand.yaml")
    _, hands = _hands(script)
    prev, prev_t = None, 0.0
    for f in hands:
        assert len(f.hands) == 1, "the hand is in view for a hand-only script"
        h = f.hands[0]
        assert h.side == "right" and h.hand_id == 1
        assert np.linalg.norm(h.palm_normal) == pytest.approx(1.0)
        assert np.linalg.norm(h.direction) == pytest.approx(1.0)
        assert abs(np.dot(h.palm_normal, h.direction)) < 1e-9
        assert 0.0 <= h.grab_strength <= 1.0 and 0.0 <= h.pinch_strength <= 1.0
        assert 0.05 < h.palm_position[2] < 0.5
        tips = np.stack([fg.tip for fg in h.fingers])
        assert np.all(np.linalg.norm(tips - h.palm_position, axis=1) < 0.13)
        for fg in h.fingers:
            assert fg.joints.shape == (4, 3)
            assert np.linalg.norm(fg.direction) == pytest.approx(1.0)
            seg = np.linalg.norm(np.diff(fg.joints, axis=0), axis=1)
            assert np.all((seg > 0.01) & (seg < 0.05))
        if prev is not None:
            step = np.linalg.norm(tips - np.stack([fg.tip for fg in prev.fingers]), axis=1)
            assert step.max() / (f.timestamp - prev_t) < 5.0, "no teleporting finger tips"
        prev, prev_t = h, f.timestamp


def test_hand_enters_with_a_new_id_after_body_gestures():
    script = make_script([("SWIPE_UP", None), ("UP", 1.0), ("FIST", 0.5)], seed=1)
    p, hands = _hands(script)
    up = p.labels[1]
    during = [f for f in hands if up.start - 0.1 <= f.timestamp < up.end]
    assert during and all(f.hands == () for f in during)
    ids = sorted({f.hands[0].hand_id for f in hands if f.hands})
    assert ids == [1, 2]


def test_random_hand_motion_is_none_of_the_hand_gestures():
    for seed in range(3):
        p, hands = _hands(make_script([("random", 15.0, "hand")], seed=seed))
        lab = p.labels[0]
        fr = [f.hands[0] for f in hands if f.hands and lab.start <= f.timestamp < lab.end]
        speed = np.array([np.linalg.norm(h.palm_velocity) for h in fr])
        assert speed.max() < 0.9
        pos = np.stack([h.palm_position for h in fr])
        assert np.ptp(pos, axis=0).max() > 0.1, "the hand does move"
        counts = {h.extended_count for h in fr}
        assert len(counts) >= 3 and 5 not in counts
        assert max(h.grab_strength for h in fr) < 0.8


# --- evaluation helpers ---------------------------------------------------------

def test_random_performer_params_make_valid_varied_performers():
    rng = np.random.default_rng(0)
    params = [random_performer_params(rng) for _ in range(20)]
    heights = [pp["height"] for pp in params]
    assert min(heights) >= 1.5 and max(heights) <= 1.95 and np.ptp(heights) > 0.2
    assert len({pp["seed"] for pp in params}) == 20
    for pp in params[:4]:
        p = Performer(make_script([("STOP", 0.5), ("SWIPE_LEFT", None)], **pp))
        arm = p.model.upper_arm + p.model.forearm
        assert arm / pp["height"] == pytest.approx(0.332, rel=0.05)
        bodies, hands = split(p.iter_frames())
        assert bodies and any(f.hands for f in hands)
    assert random_performer_params(np.random.default_rng(7)) == \
        random_performer_params(np.random.default_rng(7))


def test_frames_round_trip_through_json_lines():
    from gesture_bridge.frames import frame_from_dict

    p = Performer(make_script([("UP", 0.3), ("SWIPE_DOWN", None)], dropout=0.2), seed=6)
    for f in p:
        g = frame_from_dict(frame_to_dict(f))
        assert frame_to_dict(g) == frame_to_dict(f)


def test_performer_arguments_are_checked():
    script = make_script([("UP", 0.5)])
    with pytest.raises(ScriptError, match="hand_rate"):
        Performer(script, hand_rate=0.0)
    with pytest.raises(ScriptError, match="layout"):
        Performer(script, layout="mediapipe")
    with pytest.raises(ScriptError, match="sensors"):
        Performer(script, sensors=["camera"])


# --- pointing: POINT and PISTOL ------------------------------------------------------------

ORIGIN = (0.67, 0.015, 0.011)
SPOT = [0.6, 0.45, 0.0]
WALL_SPOT = [0.8, 0.9, 0.25]


def _ray_miss(h, at) -> float:
    """Distance (m) of ``at`` from the line through the index MCP and tip of hand ``h``."""
    a, b = h.finger("index").joints[0], h.finger("index").joints[3]
    u = (b - a) / np.linalg.norm(b - a)
    w = np.asarray(at) - a
    return float(np.linalg.norm(w - (w @ u) * u))


def _pointing_performer(**kw) -> Performer:
    steps = [("idle", 0.5), ("POINT", 1.0, SPOT), ("PISTOL", 0.5), ("POINT", 1.0, WALL_SPOT),
             ("idle", 0.5)]
    return Performer(make_script(steps, seed=4, sensors=["hand"], hand_origin=ORIGIN, **kw))


def test_pointing_gestures_are_index_pointing_with_the_thumb_in_or_out():
    assert {g: set(s.extended) for g, s in POINTING_GESTURES.items()} == {
        "POINT": {"index"}, "PISTOL": {"index", "thumb"}}
    assert not set(POINTING_GESTURES) & set(HAND_GESTURES)


def test_a_pointing_index_line_passes_through_its_target_on_noise_free_frames():
    p = _pointing_performer()
    labels = [lab for lab in p.labels if lab.gesture in POINTING_GESTURES]
    assert [(lab.gesture, lab.extra["at"]) for lab in labels] == [
        ("POINT", tuple(SPOT)), ("PISTOL", tuple(SPOT)), ("POINT", tuple(WALL_SPOT))]
    for f in p.iter_frames(clean=True):
        lab = next((lab for lab in labels if lab.start <= f.timestamp < lab.end), None)
        if lab is None:
            continue
        (h,) = f.hands
        assert _ray_miss(h, lab.extra["at"]) < 1e-6
        ext = {fi.name for fi in h.fingers if fi.extended}
        assert ext == set(POINTING_GESTURES[lab.gesture].extended)
        # the hand works above the sensor it was placed over
        assert np.linalg.norm(h.palm_position[:2] - np.array(ORIGIN[:2])) < 0.15
        assert 0.15 < h.palm_position[2] - ORIGIN[2] < 0.35


def test_noise_and_aim_error_move_the_ray_off_the_target():
    def mean_miss(p: Performer, clean: bool) -> float:
        lab = next(lab for lab in p.labels if lab.gesture == "POINT")
        misses = [_ray_miss(f.hands[0], SPOT) for f in p.iter_frames(clean=clean)
                  if f.hands and lab.start <= f.timestamp < lab.end]
        return float(np.mean(misses))

    noisy = _pointing_performer(noise_hand=0.002)
    assert 0.001 < mean_miss(noisy, False) < 0.05 and mean_miss(noisy, True) < 1e-6
    biased = _pointing_performer(aim_bias=3.0, noise_hand=0.0)
    assert mean_miss(biased, True) > 0.003       # the aim error is motion: clean frames too


def test_older_scripts_are_unchanged_by_the_pointing_stream():
    script = make_script([("idle", 0.5), ("SWIPE_UP", None), ("FIST", 0.5)], seed=9,
                         sensors=["hand"])
    a = [frame_to_dict(f) for f in Performer(script).iter_frames()]
    b = [frame_to_dict(f) for f in Performer(script.with_performer(aim_bias=5.0,
                                                                    aim_wander=2.0))
         .iter_frames()]
    assert a == b                                  # aim settings touch pointing steps only


def test_aim_orientation_solves_to_machine_precision():
    rng = np.random.default_rng(2)
    state = np.zeros((20, 11))
    state[:, 0:3] = rng.uniform(-0.05, 0.05, (20, 3)) + [0, 0, 0.25]
    state[:, 5] = rng.uniform(0.0, 0.6, 20)
    state[:, 6:] = [0.8, 0.02, 0.9, 0.9, 0.9]
    aims = rng.uniform([-0.4, 0.2, -0.1], [0.4, 0.9, 0.3], (20, 3))
    state[:, 3:5] = aim_orientation(state, aims, "right")
    g = hand_geometry(state, "right")
    for k in range(20):
        a, b = g.joints[k, 1, 0], g.joints[k, 1, 3]
        u = (b - a) / np.linalg.norm(b - a)
        w = aims[k] - a
        assert np.linalg.norm(w - (w @ u) * u) < 1e-8 and w @ u > 0


def test_pointing_script_errors_carry_lines():
    with pytest.raises(ScriptError, match=r"<script>:3: PISTOL needs at"):
        load_script("steps:\n  - gesture: idle, for: 1s\n  - gesture: PISTOL, for: 0.5s\n")
    with pytest.raises(ScriptError, match=r"<script>:2: at is only for POINT, PISTOL, not UP"):
        load_script("steps:\n  - gesture: UP, at: [1, 2, 3]\n")
    with pytest.raises(ScriptError, match=r"<script>:2: at must be \[x, y, z\]"):
        load_script("steps:\n  - gesture: POINT, at: [1, 2], for: 1s\n")
    with pytest.raises(ScriptError, match=r"hand_origin must be"):
        load_script("performer: {hand_origin: [0, 0]}\nsteps:\n  - gesture: idle\n")
    s = load_script("steps:\n  - gesture: POINT, at: [0.6, -0.1, 0.0], for: 1.5s  # note\n"
                    "  - {gesture: PISTOL, for: 0.5s}\n")
    assert s.steps[0].at == (0.6, -0.1, 0.0) and s.steps[1].at is None


def test_a_script_file_that_is_not_utf8_names_the_file_and_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(b"steps:\n  - gesture: idle\n  - gesture: UP\xfe\n")
    with pytest.raises(ScriptError, match=rf"^{re.escape(str(path))}:3: not UTF-8 text"):
        load_script(path)
