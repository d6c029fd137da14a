"""Synthetic performer: scripted, kinematically plausible body and hand frames with ground truth.

The embedded default source for the demo and the yardstick for recognition accuracy
(DESIGN.md §3). It renders gestures from its own anatomical description (it does not
use the vocabularies or the recognizers), so recognizers are tested against
something they did not define.

    script = load_script("vocabularies/scripts/demo_all.yaml")
    performer = Performer(script, seed=3)
    for frame in performer.iter_frames():   # BodyFrame / HandFrame, timestamp order
        ...
    performer.labels                        # list[GroundTruth]

Modules: :mod:`.script` (YAML scripts and gesture names), :mod:`.motion` (minimum-jerk
moves, drift, tremor), :mod:`.body` (skeleton kinematics), :mod:`.hand` (hand model),
:mod:`.performer` (timeline, noise, frames).
"""

from .performer import Performer, random_performer_params
from .script import (
    ALL_GESTURES,
    BODY_GESTURES,
    HAND_ACTS,
    HAND_GESTURES,
    POINTING_GESTURES,
    SPECIAL_GESTURES,
    PerformerSpec,
    Script,
    ScriptError,
    Step,
    load_script,
    make_script,
    parse_duration,
)

__all__ = [
    "ALL_GESTURES", "BODY_GESTURES", "HAND_ACTS", "HAND_GESTURES", "POINTING_GESTURES",
    "SPECIAL_GESTURES",
    "Performer", "PerformerSpec", "Script", "ScriptError", "Step",
    "load_script", "make_script", "parse_duration", "random_performer_params",
]
