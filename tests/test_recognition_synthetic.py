"""The shipped vocabularies on the synthetic performer: every gesture, several people, no
triggers while idle or moving at random.

Each seeded performer (random height 1.5–1.95 m, noise, tremor, dropouts, facing, handedness:
``random_performer_params``) does every gesture of a vocabulary once in a seeded order, each
followed by an idle second, then random motion and idle. A gesture counts as recognized when
its ``start`` event falls between the beginning of the transition into it and half a second
after its labelled span; any other gesture starting there is a confusion; any start during an
idle or random span (after 0.3 s to settle) is a false trigger.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

try:
    from gesture_bridge.sources.performer import Performer, make_script, random_performer_params
except ImportError:  # the performer package without re-exports
    from gesture_bridge.sources.performer.performer import Performer, random_performer_params
    from gesture_bridge.sources.performer.script import make_script

from gesture_bridge.vocabulary import Vocabulary, load_vocabulary

VOCABS = Path(__file__).resolve().parents[1] / "vocabularies"
PERFORMERS = 6
SETTLE = 0.3


@dataclass
class Tally:
    recognized: dict[str, int] = field(default_factory=dict)
    shown: dict[str, int] = field(default_factory=dict)
    confusions: list[str] = field(default_factory=list)
    false_triggers: list[str] = field(default_factory=list)
    latency: dict[str, list[float]] = field(default_factory=dict)
    idle_s: float = 0.0

    def rate(self, g: str) -> float:
        return self.recognized.get(g, 0) / self.shown[g]

    def summary(self) -> str:
        rates = ", ".join(f"{g} {self.recognized.get(g, 0)}/{n}" for g, n in self.shown.items())
        return (f"{rates}; confusions {self.confusions}; false triggers {self.false_triggers} "
                f"in {self.idle_s:.0f} s idle")


def perform(vocab: Vocabulary, modality: str, seed: int) -> Tally:
    tally = Tally()
    gestures = list(vocab.gestures)
    for k in range(PERFORMERS):
        rng = np.random.default_rng(seed + k)
        params = random_performer_params(rng)
        steps: list[tuple[str, float | None]] = []
        for g in rng.permutation(gestures):
            steps += [(str(g), None), ("idle", 1.0)]
        steps += [("random", 6.0), ("idle", 3.0)]
        performer = Performer(make_script(steps, **params), sensors=[modality],
                              layout=("coco18", "kinect_v2")[k % 2])
        rec = vocab.recognizer()
        starts = [e for f in performer.iter_frames() for e in rec.feed(f) if e.phase == "start"]
        for lab in performer.labels:
            if lab.gesture in ("idle", "random"):
                tally.idle_s += lab.end - lab.start - SETTLE
                tally.false_triggers += [f"{e.gesture}@{e.t:.2f}(performer {k}, {lab.gesture})"
                                         for e in starts if lab.start + SETTLE <= e.t < lab.end]
                continue
            window = [e for e in starts
                      if lab.extra["transition_start"] <= e.t <= lab.end + 0.5]
            hits = [e for e in window if e.gesture == lab.gesture]
            tally.shown[lab.gesture] = tally.shown.get(lab.gesture, 0) + 1
            if hits:
                tally.recognized[lab.gesture] = tally.recognized.get(lab.gesture, 0) + 1
                tally.latency.setdefault(lab.gesture, []).append(hits[0].t - lab.start)
            tally.confusions += [f"{lab.gesture}->{e.gesture}(performer {k})"
                                 for e in window if e.gesture != lab.gesture]
    return tally


@pytest.fixture(scope="module")
def body_tally() -> Tally:
    return perform(load_vocabulary(VOCABS / "body_jog.yaml"), "body", seed=101)


@pytest.fixture(scope="module")
def hand_tally() -> Tally:
    return perform(load_vocabulary(VOCABS / "hand_jog.yaml"), "hand", seed=202)


def test_every_body_posture_is_recognized_on_every_performer(body_tally):
    assert set(body_tally.shown) == {"UP", "DOWN", "LEFT", "RIGHT", "FORWARD", "BACKWARD", "STOP"}
    assert all(body_tally.rate(g) == 1.0 for g in body_tally.shown), body_tally.summary()
    assert body_tally.confusions == [], body_tally.summary()


@pytest.mark.slow
def test_every_hand_gesture_is_recognized_on_every_performer(hand_tally):
    assert set(hand_tally.shown) == {"SWIPE_UP", "SWIPE_DOWN", "SWIPE_LEFT", "SWIPE_RIGHT",
                                     "SWIPE3_RIGHT", "SWIPE3_LEFT", "FIST", "OPEN_PALM"}
    assert all(hand_tally.rate(g) == 1.0 for g in hand_tally.shown), hand_tally.summary()
    assert hand_tally.confusions == [], hand_tally.summary()


def test_nothing_triggers_while_idle_or_moving_at_random(body_tally, hand_tally):
    assert body_tally.idle_s > 60 and hand_tally.idle_s > 60
    assert body_tally.false_triggers == [], body_tally.summary()
    assert hand_tally.false_triggers == [], hand_tally.summary()


def test_decisions_come_within_the_hold_time_of_the_pose_being_reached(body_tally, hand_tally):
    """Postures and poses: start ≤ hold + a few frames after the performer arrives (it often
    comes earlier: the pose matches before the arm has quite stopped). Swipes: within the
    stroke (the label spans it) plus a frame."""
    for g, lat in body_tally.latency.items():
        hold = 0.1 if g == "STOP" else 0.2
        assert max(lat) <= hold + 0.15, (g, lat)
    for g, lat in hand_tally.latency.items():
        # OPEN_PALM is a deliberate 1 s hold, once the 0.2 s stillness window knows the palm
        bound = {"FIST": 0.1 + 0.15, "OPEN_PALM": 1.0 + 0.2 + 0.15}.get(g, 0.45 + 1 / 110)
        assert max(lat) <= bound, (g, lat)
