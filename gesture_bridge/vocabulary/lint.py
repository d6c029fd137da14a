"""The vocabulary linter: ``gesture-bridge vocab check FILE...``.

Loads the files as the controller would load them together and reports load and
merge errors, then warnings: gestures that can match the same frames (each kind's
overlap rule, see :func:`overlaps`), a modality without a stop gesture, a stop
gesture held long.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from .kinds import KINDS, GroupOverlap, HandOverlap, HandProfile
from .loader import load_vocabulary
from .merge import distinct, merge
from .model import Gesture, Vocabulary, VocabularyError

__all__ = ["STOP_HOLD_WARNING", "check_vocabularies", "overlaps", "run_check"]

STOP_HOLD_WARNING = 0.5
"""Stop gestures held longer than this (s) get a lint warning."""


def check_vocabularies(paths: Sequence[str | Path]) -> tuple[list[str], list[str]]:
    """Lint vocabulary files as the controller would load them together.

    Returns ``(errors, warnings)``, each ``file:line: message``. Errors: every
    load error of every file, then merge errors. Warnings: gestures that can
    match the same frames (see :func:`overlaps`), a modality without a stop
    gesture in any of the files, a stop gesture held longer than :data:`STOP_HOLD_WARNING`.
    A file given both directly and through another's ``extends:`` is linted once.
    """
    errors: list[str] = []
    loaded: list[Vocabulary] = []
    for p in paths:
        try:
            loaded.append(load_vocabulary(p))
        except VocabularyError as e:
            errors.extend(e.errors)
        except OSError as e:
            errors.append(f"{p}:1: cannot read: {e.strerror or e}")
        except UnicodeDecodeError as e:
            errors.append(f"{p}:1: not UTF-8 text ({e.reason})")
    warnings: list[str] = []
    if not loaded:
        return errors, warnings
    loaded = distinct(loaded)
    try:
        merged: Vocabulary | None = merge(loaded)
    except VocabularyError as e:
        errors.extend(e.errors)
        merged = None
    # a modality is covered when any file loaded with it has a stop gesture for it (a file
    # of pointing gestures relies on the FIST of the hand jog vocabulary loaded beside it)
    covered = {g.modality for v in loaded for g in v.gestures.values() if g.stop}
    for v in loaded:
        for mo in v.modalities:
            if mo not in covered:
                warnings.append(f"{v.sources[0]}:1: no stop gesture for the {mo} modality "
                                f"(mark one 'stop: true')")
        for g in v.gestures.values():
            tm = getattr(g.spec, "timing", None)
            if g.stop and tm is not None and tm.hold > STOP_HOLD_WARNING:
                warnings.append(f"{g.where}: stop gesture {g.name!r} must be held "
                                f"{tm.hold * 1000:g} ms before it stops the robot")
    if merged is None:
        for v in loaded:
            warnings.extend(overlaps(v))
    else:
        warnings.extend(overlaps(merged))
    return errors, warnings


def run_check(paths: Sequence[str | Path], out: TextIO, err: TextIO | None = None) -> int:
    """``gesture-bridge vocab check FILE...``: print errors and warnings; 1 on errors, else 0."""
    err = err if err is not None else out
    errors, warnings = check_vocabularies(paths)
    for e in errors:
        print(f"{e}", file=err)
    for w in warnings:
        print(f"{w} [warning]", file=err)
    if not errors:
        n = len(paths)
        print(f"{n} vocabular{'y' if n == 1 else 'ies'} OK"
              + (f", {len(warnings)} warning(s)" if warnings else ""), file=out)
    return 1 if errors else 0


def overlaps(vocab: Vocabulary) -> list[str]:
    """Warnings for pairs of gestures that can match the same frames.

    Each kind brings its rule (:attr:`GestureKind.overlap`):

    - a :class:`GroupOverlap` checks all gestures of its kind together; postures are
      evaluated on the linter's grid of skeletons
      (:func:`gesture_bridge.vocabulary.kinds.posture.overlapping_pairs`);
    - a :class:`HandOverlap` reduces each gesture to a :class:`HandProfile`; every two
      profiles, whatever their kinds, are compared by interval reasoning (see
      :func:`hands_meet`): poses held with poses, strokes with strokes, then poses
      with strokes.
    """
    out: list[str] = []
    items = list(vocab.gestures.values())
    held: list[tuple[Gesture, HandProfile]] = []
    strokes: list[tuple[Gesture, HandProfile]] = []
    for name, kind in KINDS.items():
        mine = [g for g in items if g.kind == name]
        if isinstance(kind.overlap, GroupOverlap):
            for i, j, why in kind.overlap.pairs([g.spec for g in mine], vocab.layout):
                out.append(_overlap_msg(mine[i], mine[j], why))
    for g in items:
        rule = KINDS[g.kind].overlap if g.kind in KINDS else None
        if isinstance(rule, HandOverlap):
            p = rule.profile(g.spec)
            (strokes if p.stroke else held).append((g, p))
    for group, why in ((held, "a hand can hold both poses at once"),
                       (strokes, "one stroke can satisfy both swipes")):
        for i, (a, pa) in enumerate(group):
            for b, pb in group[i + 1:]:
                if hands_meet(pa, pb):
                    out.append(_overlap_msg(a, b, why))
    for a, pa in held:
        for b, pb in strokes:
            if hands_meet(pa, pb):
                out.append(_overlap_msg(a, b, "the pose can be held through the swipe"))
    return out


def _overlap_msg(a: Gesture, b: Gesture, why: str) -> str:
    return f"{a.where}: gestures {a.name!r} and {b.name!r} ({b.where}) can match the same " \
           f"frames: {why}"


def hands_meet(a: HandProfile, b: HandProfile) -> bool:
    """Can one hand satisfy both profiles at once?

    The same hand is possible; the extended/curled sets are compatible and the
    extended-finger counts intersect; grab, pinch and speed ranges intersect; two
    direction cones intersect (angle between the directions < sum of half-angles); the
    palm faces one way for both; every finger both constrain has flexion ranges that
    intersect.
    """
    return (_sides_meet(a.hand, b.hand)
            and (a.palm is None or b.palm is None or a.palm == b.palm)
            and _flexions_meet(a, b)
            and _fingers_compatible(a, b)
            and _ranges_meet(a.grab, b.grab)
            and _ranges_meet(a.pinch, b.pinch)
            and _speeds_meet(a, b)
            and _cones_meet(a, b))


def _flexions_meet(a: HandProfile, b: HandProfile) -> bool:
    ranges = {i: (lo, hi) for i, lo, hi in a.flexion}
    return all(_ranges_meet(ranges.get(i), (lo, hi)) for i, lo, hi in b.flexion)


def _sides_meet(a: str, b: str) -> bool:
    return a == "any" or b == "any" or a == b


def _fingers_compatible(a: HandProfile, b: HandProfile) -> bool:
    ext, curl = a.extended | b.extended, a.curled | b.curled
    if ext & curl:
        return False
    lo = max(a.count[0], b.count[0], len(ext))
    hi = min(a.count[1], b.count[1], 5 - len(curl))
    return lo <= hi


def _ranges_meet(a: tuple[float, float] | None, b: tuple[float, float] | None) -> bool:
    if a is None or b is None:
        return True
    return max(a[0], b[0]) <= min(a[1], b[1])


def _speeds_meet(a: HandProfile, b: HandProfile) -> bool:
    for p, q in ((a, b), (b, a)):
        if p.max_speed is not None and p.max_speed < q.min_speed:
            return False
    return True


def _cones_meet(a: HandProfile, b: HandProfile) -> bool:
    if a.direction is None or b.direction is None:
        return True
    cos = sum(x * y for x, y in zip(a.direction, b.direction, strict=True))
    return math.acos(max(-1.0, min(1.0, cos))) < a.within + b.within
