"""The gesture-kind registry: :data:`KINDS`, one line per kind.

Each kind is one module of this package exposing a module-level
:class:`~.base.GestureKind` ``KIND`` (name, modality, YAML keys, parser, recognizer
class, overlap rule; see :mod:`.base`), and one line in :data:`KINDS` below, as
python-can lists its interfaces in ``can.interfaces.BACKENDS``. The loader, the
linter and :meth:`Vocabulary.recognizers <gesture_bridge.vocabulary.Vocabulary.recognizers>`
look kinds up here and nowhere else, at call time, so adding a kind (reach, fusion,
teleop ...) is a new module plus its line here; a test may add a throw-away kind with
``monkeypatch.setitem(KINDS, kind.name, kind)``.

The order of :data:`KINDS` is the order the recognizers of a vocabulary are built in
(and so the order their events of one frame come in, stop events first).
"""

from __future__ import annotations

from typing import Any

from . import hand_pose, point_side, pointing, posture, reach, swipe, teleop
from .base import (
    COMMON_KEYS,
    DEFAULT_TIMING,
    TIMING_KEYS,
    Definition,
    GestureKind,
    GestureSpec,
    GroupOverlap,
    HandOverlap,
    HandProfile,
    KindDefaults,
    ParseContext,
)

__all__ = [
    "COMMON_KEYS", "DEFAULT_TIMING", "KINDS", "TIMING_KEYS", "Definition", "GestureKind",
    "GestureSpec", "GroupOverlap", "HandOverlap", "HandProfile", "KindDefaults", "ParseContext",
]

KINDS: dict[str, GestureKind[Any]] = {
    "posture": posture.KIND,
    "hand_pose": hand_pose.KIND,
    "pointing": pointing.KIND,
    "swipe": swipe.KIND,
    "teleop": teleop.KIND,
    "reach": reach.KIND,
    "point_side": point_side.KIND,
}
"""Gesture kinds by name, in recognizer order."""
