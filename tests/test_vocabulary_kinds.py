"""The gesture-kind registry: every kind is one GestureKind entry, and a new kind plugs in
with one module-level entry and one registry line (here a throw-away ``wave``)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from gesture_bridge.recognizers import (
    HandPoseRecognizer,
    PointingRecognizer,
    PostureRecognizer,
    SwipeRecognizer,
    Timing,
)
from gesture_bridge.recognizers.point_side import PointSideRecognizer
from gesture_bridge.recognizers.reach import ReachRecognizer
from gesture_bridge.vocabulary import (
    KINDS,
    VocabularyError,
    check_vocabularies,
    parse_vocabulary,
)
from gesture_bridge.vocabulary.kinds import GestureKind, HandOverlap, HandProfile
from gesture_bridge.vocabulary.kinds.base import parse_hand
from gesture_bridge.vocabulary.kinds.teleop import TeleopRecognizer


def test_the_kinds_are_registered_by_name_in_recognizer_order():
    assert list(KINDS) == ["posture", "hand_pose", "pointing", "swipe", "teleop", "reach",
                           "point_side"]
    assert all(kind.name == name for name, kind in KINDS.items())
    assert [k.recognizer for k in KINDS.values()] == [
        PostureRecognizer, HandPoseRecognizer, PointingRecognizer, SwipeRecognizer,
        TeleopRecognizer, ReachRecognizer, PointSideRecognizer]
    assert {k.name: k.modality for k in KINDS.values()} == {
        "posture": "body", "hand_pose": "hand", "pointing": "hand", "swipe": "hand",
        "teleop": "hand", "reach": "body", "point_side": "body"}


# --- a throw-away kind: what a reach, fusion or teleop kind would bring ----------------

@dataclass(frozen=True)
class WaveSpec:
    name: str
    hand: str = "any"
    cycles: int = 2
    timing: Timing = Timing()
    stop: bool = False


class WaveRecognizer:
    modality = "hand"

    def __init__(self, specs: list[WaveSpec]) -> None:
        self.specs = list(specs)
        self.gestures = tuple(s.name for s in specs)

    def feed(self, frame):
        return []

    def reset(self) -> None:
        pass


def parse_wave(ctx, d) -> WaveSpec | None:
    cycles = 2
    if "cycles" in d.keys:
        v = ctx.reader.number(d.keys["cycles"][1], "cycles", 1, 10)
        if v is None:
            return None
        cycles = int(v)
    return WaveSpec(d.name, parse_hand(ctx.reader, d.keys), cycles, d.timing, d.stop)


WAVE: GestureKind[WaveSpec] = GestureKind(
    name="wave", modality="hand", keys=("hand", "cycles"), parse=parse_wave,
    recognizer=WaveRecognizer,
    overlap=HandOverlap(lambda s: HandProfile(hand=s.hand, extended=frozenset(),
                                              curled=frozenset())))

WAVING = """\
vocabulary: waving
modality: hand
defaults: {hold: 300ms}
gestures:
  WAVE:
    kind: wave
    hand: right
    cycles: 3
  FIST:
    kind: hand_pose
    stop: true
    grab: [0.8, 1]
bindings:
  WAVE: HALT
  FIST: STOP
"""


@pytest.fixture
def wave_kind(monkeypatch):
    monkeypatch.setitem(KINDS, WAVE.name, WAVE)   # the one registry line
    return WAVE


def test_a_vocabulary_cannot_use_a_kind_nobody_registered():
    with pytest.raises(VocabularyError) as e:
        parse_vocabulary(WAVING, "w.yaml")
    assert e.value.errors[0].startswith("w.yaml:6: unknown gesture kind 'wave'")


def test_a_registered_kind_loads_builds_its_recognizer_and_is_linted(wave_kind, tmp_path):
    v = parse_vocabulary(WAVING, "w.yaml")
    g = v.gestures["WAVE"]
    assert (g.kind, g.modality, g.where) == ("wave", "hand", "w.yaml:5")
    assert g.spec == WaveSpec("WAVE", "right", 3, Timing(hold=0.3, release=0.15, grace=0.25,
                                                         hold_period=0.1))
    assert v.command_for("WAVE") == "HALT"
    recs = v.recognizers()
    assert [type(r) for r in recs] == [HandPoseRecognizer, WaveRecognizer]
    assert v.recognizer().gestures == ("FIST", "WAVE")
    path = tmp_path / "w.yaml"
    path.write_text(WAVING)
    errors, warnings = check_vocabularies([path])
    assert errors == []
    assert warnings == [f"{path}:5: gestures 'WAVE' and 'FIST' ({path}:9) can match the same "
                        "frames: a hand can hold both poses at once"]


def test_a_registered_kind_gets_the_loaders_checks(wave_kind):
    bad = (WAVING.replace("cycles: 3", "cycles: 30\n    speed: 1")
           .replace("modality: hand", "modality: hand\nlayout: coco18"))
    with pytest.raises(VocabularyError) as e:
        parse_vocabulary(bad, "w.yaml")
    assert e.value.errors == [
        "w.yaml:9: cycles 30 is out of range [1, 10]",
        "w.yaml:10: unknown key 'speed' in gesture 'WAVE'",
    ]
    body = WAVING.replace("modality: hand", "modality: body").replace(
        "  FIST:\n    kind: hand_pose\n    stop: true\n    grab: [0.8, 1]\n", "").replace(
        "  FIST: STOP\n", "")
    with pytest.raises(VocabularyError) as e:
        parse_vocabulary(body, "w.yaml")
    assert e.value.errors == ["w.yaml:6: kind 'wave' is a hand gesture, but this vocabulary's "
                              "modality is body"]
