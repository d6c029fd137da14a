"""Deliberate hand commands (issue 10, item 7): switching the arm and confirming a pistol
need an act a person does on purpose, on real recordings and on a performer that waves,
flaps, rests a relaxed hand and flickers its flags as the Leap SDK does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA

from gesture_bridge.control.gesture import GestureControl
from gesture_bridge.frames import FINGER_NAMES, Finger, Hand, HandFrame
from gesture_bridge.recognizers import ExclusiveGroup, GestureEvent, Timing
from gesture_bridge.sources import open_source
from gesture_bridge.sources.performer import Performer, make_script, random_performer_params
from gesture_bridge.vocabulary import VocabularyError, load_vocabulary, merge, parse_vocabulary

REPO = Path(__file__).resolve().parents[1]
VOCABS = REPO / "vocabularies"
DECISIONS = ("OPEN_PALM", "PISTOL")
"""The hand gestures that change what the controller does next: the arm, a MOVE."""
SPOT = [0.6, -0.1, 0.0]


@pytest.fixture(scope="module")
def vocab():
    return merge([load_vocabulary(VOCABS / "hand_jog.yaml"),
                  load_vocabulary(VOCABS / "pointing.yaml")])


def decisions(vocab, frames) -> list[tuple[str, float]]:
    rec = vocab.recognizer()
    return [(e.gesture, e.t) for f in frames for e in rec.feed(f)
            if e.phase == "start" and e.gesture in DECISIONS]


def people(n: int, seed: int, **fixed) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        params = random_performer_params(rng)
        params.update(fixed)
        out.append(params)
    return out


# --- real recordings ------------------------------------------------------------------

@pytest.mark.parametrize("name", ["HandSplay-110fps.json", "grab.json", "pinch.json",
                                  "test-paddle-rightwards.json"])
@pytest.mark.slow
def test_real_leap_recordings_switch_no_arm_and_confirm_no_pistol(vocab, name):
    """Hands splaying, grabbing, pinching and paddling over a real Leap: nobody meant an arm
    switch or a confirm (HandSplay holds a spread hand still for 0.84 s)."""
    src = open_source(f"leap:{SHARED_DATA / 'leap_v6' / name}")
    assert decisions(vocab, src.iter_frames()) == []


# --- the performer's natural hands ----------------------------------------------------

@pytest.mark.slow
def test_waving_flapping_resting_and_leaving_hands_with_flicker_decide_nothing(vocab):
    steps = [("idle", 1.0, "hand"), ("wave", 6.0), ("rest", 12.0), ("flap", 6.0),
             ("away", 1.5), ("rest", 12.0), ("wave", 4.0), ("idle", 2.0)]
    seen = {"two hands": 0, "no hand": 0}
    for params in people(8, seed=3, flicker=0.15):
        p = Performer(make_script(steps, **params), sensors=["hand"])
        frames = list(p.iter_frames())
        seen["two hands"] += sum(len(f.hands) == 2 for f in frames)
        seen["no hand"] += sum(not f.hands for f in frames)
        assert decisions(vocab, frames) == [], params["seed"]
    assert seen["two hands"] > 8 * 500 and seen["no hand"] > 8 * 100   # flap, away happened


def test_the_flicker_flips_flags_and_leaves_the_joints_where_they_are():
    script = make_script([("rest", 5.0, "hand")], seed=4, flicker=0.2, dropout=0.0,
                         frame_drop=0.0, noise_hand=0.0)
    p = Performer(script, sensors=["hand"])
    noisy = [f for f in p.iter_frames() if f.hands]
    clean = [f for f in p.iter_frames(clean=True) if f.hands]
    assert [f.timestamp for f in noisy] == [f.timestamp for f in clean]
    flips = np.array([[a.extended != b.extended for a, b in zip(n.hands[0].fingers,
                                                                   c.hands[0].fingers)]
                      for n, c in zip(noisy, clean, strict=True)])
    assert 0.01 < flips.mean() < 0.3                    # some, in short runs, not noise
    for n, c in zip(noisy, clean, strict=True):
        np.testing.assert_allclose(n.hands[0].fingers[0].tip, c.hands[0].fingers[0].tip)


def test_a_flap_shows_a_second_hand_mirrored_with_its_own_id():
    p = Performer(make_script([("flap", 2.0, "hand")], seed=2), sensors=["hand"])
    two = [f for f in p.iter_frames(clean=True) if len(f.hands) == 2]
    assert two
    a, b = two[len(two) // 2].hands
    assert {a.side, b.side} == {"left", "right"} and a.hand_id != b.hand_id
    assert a.palm_position[0] == pytest.approx(-b.palm_position[0])     # hand_origin x = 0


# --- deliberate acts still work -------------------------------------------------------

def test_a_deliberate_open_palm_held_still_switches_the_arm_once(vocab):
    for params in people(8, seed=11, flicker=0.15):
        p = Performer(make_script([("idle", 1.0, "hand"), ("OPEN_PALM", 1.6), ("idle", 1.0)],
                                  **params), sensors=["hand"])
        got = decisions(vocab, p.iter_frames())
        assert [g for g, _ in got] == ["OPEN_PALM"], params["seed"]
        palm = next(lab for lab in p.labels if lab.gesture == "OPEN_PALM")
        assert got[0][1] <= palm.end


def test_a_deliberate_pistol_out_of_a_steady_point_confirms_once(vocab):
    """Leap-like noise (as tools/eval_pointing.py's 'leap' model) and flag flicker on."""
    for params in people(8, seed=5, noise_hand=0.002, tremor=0.003, hand_size=1.0,
                         flicker=0.1):
        p = Performer(make_script([("idle", 1.0, "hand"), ("POINT", 1.2, SPOT), ("PISTOL", 0.6),
                                   ("idle", 1.0)], **params), sensors=["hand"])
        assert [g for g, _ in decisions(vocab, p.iter_frames())] == ["PISTOL"], params["seed"]


# --- the pistol's sequence rule, frame by frame ----------------------------------------

def _pointing_hand(t: float, thumb_flag: bool, thumb_out: bool) -> Hand:
    fingers = []
    for name in FINGER_NAMES:
        joints = np.zeros((4, 3))
        if name == "index":
            d = np.array([0.0, 0.8, -0.6])
            joints[:] = [np.array([0.0, 0.0, 0.25]) + k * d for k in (0.0, 0.04, 0.065, 0.085)]
        if name == "thumb":
            joints[3] = (-0.05, 0.01, 0.25) if thumb_out else (0.0, 0.02, 0.235)
        fingers.append(Finger(name=name, extended=name == "index" or (name == "thumb"
                                                                      and thumb_flag),
                              joints=joints, direction=np.array([0.0, 1.0, 0.0])))
    return Hand(side="right", palm_position=np.array([0.0, 0.0, 0.25]),
                palm_normal=np.array([0.0, 0.0, -1.0]), direction=np.array([0.0, 1.0, 0.0]),
                palm_velocity=np.zeros(3), grab_strength=0.0, fingers=tuple(fingers),
                hand_id=1)


def _frames(t0: float, seconds: float, flag: bool, out: bool) -> list[HandFrame]:
    return [HandFrame(timestamp=t0 + k / 110, hands=(_pointing_hand(t0 + k / 110, flag, out),))
            for k in range(round(seconds * 110))]


def test_a_thumb_flag_that_flips_without_the_thumb_moving_confirms_nothing(vocab):
    steady = _frames(0.0, 1.0, False, False)
    assert decisions(vocab, steady + _frames(1.0, 0.6, True, False)) == []     # flag only
    got = decisions(vocab, steady + _frames(1.0, 0.6, True, True))             # it moved
    assert [g for g, _ in got] == ["PISTOL"] and 1.3 - 1e-9 <= got[0][1] <= 1.3 + 2 / 110


def test_one_point_licenses_one_pistol_and_a_short_thumb_out_is_none(vocab):
    steady = _frames(0.0, 1.0, False, False)
    # out for 0.25 s (< hold 0.3 s), then back in: nothing
    frames = steady + _frames(1.0, 0.25, True, True) + _frames(1.25, 1.0, False, False)
    assert decisions(vocab, frames) == []
    # a full pistol, then the thumb in for less than POINT needs, then out again: one only
    frames = steady + _frames(1.0, 0.5, True, True) + _frames(1.5, 0.1, False, False) \
        + _frames(1.6, 0.5, True, True)
    assert [g for g, _ in decisions(vocab, frames)] == ["PISTOL"]


# --- the debouncer's flicker and progress -----------------------------------------------

def test_flicker_rides_out_short_false_spells_without_counting_them():
    g = ExclusiveGroup([Timing(hold=1.0, release=0.1, grace=0.0, flicker=0.08)], [False])
    out = []
    t = 0.0
    for k in range(200):                       # 10 ms frames; 50 ms off every 250 ms
        t = k * 0.01
        out += [(t, ph) for _, ph in g.step([not (20 <= k % 25 < 25)], t)]
    starts = [t for t, ph in out if ph == "start"]
    # 200 ms matched per 250 ms: 1 s of matched time after 5 cycles, not after 4 s... or 1 s
    assert len(starts) == 1 and 1.2 <= starts[0] <= 1.3
    g = ExclusiveGroup([Timing(hold=1.0, release=0.1, grace=0.0, flicker=0.08)], [False])
    out = []
    for k in range(200):                       # 100 ms off every 500 ms: starts over
        t = k * 0.01
        out += [ph for _, ph in g.step([k % 50 < 40], t)]
    assert "start" not in out


def test_progress_events_show_the_build_up_and_control_says_what_it_will_do():
    g = ExclusiveGroup([Timing(hold=1.0, progress=True)], [False])
    seen = []
    for k in range(101):
        for i, ph in g.step([True], k * 0.01):
            seen.append((ph, round(g.fraction(i), 1)))
    assert seen == [("progress", 0.2), ("progress", 0.4), ("progress", 0.6),
                    ("progress", 0.8), ("start", 0.0)]
    ctl = GestureControl(lambda g, m: "@arm next")  # left arm now: next is right
    ctl.on_event(GestureEvent("OPEN_PALM", "progress", 1.4, 0, "hand", side="right",
                              progress=0.4))
    assert ctl.feedback == ["[    1.400] OPEN_PALM: arming arm=right 40%"]


# --- the vocabulary knobs --------------------------------------------------------------

_BASE = """\
vocabulary: v
modality: hand
gestures:
  POINT: {kind: pointing}
  PISTOL:
    kind: hand_pose
    extended: [index, thumb]
    curled: [middle, ring, pinky]
%s
bindings:
  POINT: null
  PISTOL: null
"""


@pytest.mark.parametrize("keys,message", [
    ("    within: 200ms", "v.yaml:9: within is for a pose that follows another"),
    ("    after: PIONT", "v.yaml:9: after 'PIONT': no such gesture (did you mean 'POINT'?)"),
    ("    after: PISTOL", "v.yaml:9: gesture 'PISTOL' cannot follow itself"),
    ("    hold: 100ms\n    flicker: 100ms", "v.yaml:10: flicker 100ms must be shorter than hold"),
    ("    after: POINT\n    travel: 0mm", "v.yaml:10: travel 0mm is out of range"),
    ("    still: fast", "v.yaml:9: bad value 'fast' for speed"),
    ("    progress: 3", "v.yaml:9: progress"),
])
def test_bad_deliberate_knobs_are_file_line_errors(keys, message):
    with pytest.raises(VocabularyError) as e:
        parse_vocabulary(_BASE % keys, "v.yaml")
    assert any(err.startswith(message) for err in e.value.errors), e.value.errors


def test_travel_needs_a_finger_that_changes():
    text = _BASE.replace("extended: [index, thumb]", "extended: [index]") % (
        "    after: POINT\n    travel: 20mm")
    with pytest.raises(VocabularyError, match="differ in no finger"):
        parse_vocabulary(text, "v.yaml")


def test_the_shipped_knobs_load_as_the_readme_says(vocab):
    palm, pistol = vocab.gestures["OPEN_PALM"].spec, vocab.gestures["PISTOL"].spec
    assert (palm.timing.hold, palm.still, palm.timing.flicker, palm.timing.progress) == \
        (1.0, pytest.approx(0.15), pytest.approx(0.08), True)
    assert (pistol.after, pistol.within, pistol.travel, pistol.timing.hold) == \
        ("POINT", pytest.approx(0.2), pytest.approx(0.02), pytest.approx(0.3))
    [rule] = vocab.sequence_rules()
    assert rule.gesture == "PISTOL" and rule.fingers == ("thumb",)
