"""What a gesture kind is to the vocabulary: one :class:`GestureKind` registry entry.

An entry names the kind and its modality, lists the YAML keys a gesture of that
kind may use, and brings the three functions the rest of the package calls:

- ``parse(ctx, d)``: a :class:`Definition` (the gesture's YAML mapping) → the
  recognizer spec, or None after reporting every problem through ``ctx.reader``;
- ``recognizer(specs)``: the recognizer class (from :mod:`gesture_bridge.recognizers`)
  built over all specs of that kind of one vocabulary;
- ``overlap``: how the linter finds two gestures that can match the same frames, either
  a :class:`HandOverlap` (the spec reduced to a :class:`HandProfile`, compared pairwise
  with every other hand profile whatever its kind) or a :class:`GroupOverlap` (the kind
  checks all its gestures together, as postures do on a grid of skeletons); None: no check.

Optional hooks: ``defaults`` (keys of this kind allowed under the file's ``defaults:``
and their parser, called once per file) and ``check`` (run once all gestures of a file
are loaded, for references between gestures such as ``after:``).

The shared field parsers every kind may use live here too: timing
(:data:`TIMING_KEYS`, :func:`parse_timing`), ``hand`` and finger lists.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar, cast

from ...frames import FINGER_NAMES, PORTABLE_JOINTS
from ...recognizers import Recognizer, Timing
from ...recognizers.events import Modality
from ...recognizers.hand_pose import HandSide
from ..reader import Keys, Node, Reader
from ..units import did_you_mean, fmt

if TYPE_CHECKING:
    from ..model import Gesture

__all__ = [
    "COMMON_KEYS", "DEFAULT_TIMING", "TIMING_KEYS", "Definition", "GestureKind", "GestureSpec",
    "GroupOverlap", "HandOverlap", "HandProfile", "KindDefaults", "ParseContext", "parse_fingers",
    "parse_hand", "parse_timing",
]

COMMON_KEYS = ("kind", "description", "stop")
"""Keys every gesture may have, whatever its kind."""
TIMING_KEYS = ("hold", "release", "grace", "hold_period", "flicker", "progress")
"""Keys of timed kinds (``timed=True``), also allowed under ``defaults:``."""
DEFAULT_TIMING = Timing(hold=0.2, release=0.15, grace=0.25, hold_period=0.1)
_TIMING_RANGE = {"hold": (0.0, 10.0), "release": (0.0, 10.0), "grace": (0.0, 5.0),
                 "hold_period": (0.0, 10.0), "flicker": (0.0, 1.0)}


class GestureSpec(Protocol):
    """What every recognizer spec has (:class:`~gesture_bridge.recognizers.PostureSpec` ...)."""

    @property
    def name(self) -> str: ...

    @property
    def stop(self) -> bool: ...


S = TypeVar("S")
D = TypeVar("D")


@dataclass(slots=True)
class ParseContext:
    """The file-wide state a kind's parser may read, and the reader to report through."""

    reader: Reader
    modality: str | None = None
    layout: str | None = None
    """The body layout the file declares (or extends), None: portable joints only."""
    joints: frozenset[str] = PORTABLE_JOINTS
    """Joint names a posture of this file may use."""
    timing: Timing = DEFAULT_TIMING
    """The file's default timing (``defaults:``)."""
    defaults: dict[str, Any] = field(default_factory=dict)
    """Per kind name: what its :class:`KindDefaults` parsed from ``defaults:``."""


@dataclass(frozen=True, slots=True)
class Definition:
    """One gesture's YAML mapping, as a kind's parser receives it."""

    name: str
    node: Node
    """The gesture's key node: errors about the gesture as a whole go there."""
    keys: Keys
    """Its keys → (key node, value node); the loader has reported those the kind does not
    allow."""
    stop: bool
    timing: Timing | None
    """Timed kinds: the file's default timing with this gesture's own keys applied."""
    defaults: Any = None
    """What this kind's :class:`KindDefaults` parsed from the file's ``defaults:``."""


@dataclass(frozen=True, slots=True)
class HandProfile:
    """What a hand gesture asks of one hand, for the linter's pairwise overlap rule."""

    hand: str
    extended: frozenset[str]
    curled: frozenset[str]
    count: tuple[int, int] = (0, 5)
    """Extended-finger count range."""
    grab: tuple[float, float] | None = None
    pinch: tuple[float, float] | None = None
    min_speed: float = 0.0
    max_speed: float | None = None
    """Palm speed range (m/s) the gesture can be made at."""
    direction: tuple[float, float, float] | None = None
    within: float = 0.0
    """A stroke's direction cone (unit vector in G, half-angle rad); None: any direction."""
    stroke: bool = False
    """A discrete stroke (a swipe) rather than a pose held."""
    flexion: tuple[tuple[int, float, float], ...] = ()
    """(finger index, low, high) ranges of θ_s (rad) the gesture asks of those fingers."""
    palm: str | None = None
    """Where the palm faces (``top``, ``side``, ``up``), or anywhere."""


@dataclass(frozen=True, slots=True)
class HandOverlap(Generic[S]):
    """Overlap rule of a hand kind: its spec as a :class:`HandProfile`."""

    profile: Callable[[S], HandProfile]


@dataclass(frozen=True, slots=True)
class GroupOverlap(Generic[S]):
    """Overlap rule of a kind whose gestures are checked together.

    ``pairs(specs, layout)`` → ``(i, j, example)`` for each pair ``i < j`` of ``specs``
    that can match the same frame, ``example`` saying which (e.g. a skeleton).
    """

    pairs: Callable[[Sequence[S], str | None], list[tuple[int, int, str]]]


@dataclass(frozen=True, slots=True)
class KindDefaults(Generic[D]):
    """Keys of a kind allowed under ``defaults:`` and their parser (``parse(reader, keys)``,
    given an empty mapping when the file has no ``defaults:``)."""

    keys: tuple[str, ...]
    parse: Callable[[Reader, Keys], D]


@dataclass(frozen=True, slots=True)
class GestureKind(Generic[S]):
    """One gesture kind: a registry entry of :data:`gesture_bridge.vocabulary.kinds.KINDS`."""

    name: str
    modality: Modality
    keys: tuple[str, ...]
    """Keys of its gestures besides :data:`COMMON_KEYS` (and :data:`TIMING_KEYS` if timed)."""
    parse: Callable[[ParseContext, Definition], S | None]
    recognizer: Callable[[list[S]], Recognizer]
    """Builds the kind's recognizer over all its specs of a vocabulary, in vocabulary order."""
    overlap: HandOverlap[S] | GroupOverlap[S] | None = None
    timed: bool = True
    """Has hold/release timing (posture, hand pose); False for a discrete event (swipe)."""
    defaults: KindDefaults[Any] | None = None
    check: Callable[[Reader, Mapping[str, Gesture], Mapping[str, Definition]], None] | None = None
    """Run once all gestures of a file are loaded (cross-references such as ``after:``)."""

    def allowed_keys(self) -> tuple[str, ...]:
        return COMMON_KEYS + (TIMING_KEYS if self.timed else ()) + self.keys


# --- field parsers shared by the kinds ----------------------------------------------

def parse_timing(r: Reader, m: Keys, base: Timing) -> Timing:
    """``base`` with the timing keys of ``m`` applied (errors reported, bad keys skipped)."""
    values: dict[str, Any] = {}
    for key in TIMING_KEYS:
        if key not in m:
            continue
        if key == "progress":
            b = r.boolean(m[key][1], key)
            if b is not None:
                values[key] = b
            continue
        lo, hi = _TIMING_RANGE[key]
        v = r.quantity(m[key][1], "duration", key, lo, hi)
        if v is not None:
            values[key] = v
    out = replace(base, **values)
    if "flicker" in m and out.flicker >= out.hold > 0.0:
        r.error(m["flicker"][1], f"flicker {fmt(out.flicker, 'duration')} must be "
                                 f"shorter than hold {fmt(out.hold, 'duration')}")
    return out


def parse_hand(r: Reader, m: Keys) -> HandSide:
    """The ``hand`` key: any (the default), left or right."""
    if "hand" not in m:
        return "any"
    node = m["hand"][1]
    h = r.scalar(node)
    if h not in ("any", "left", "right"):
        r.error(node, f"hand must be any, left or right, got {h!r}")
        return "any"
    return cast(HandSide, h)


def parse_fingers(r: Reader, node: Node, what: str) -> frozenset[str] | None:
    """A list of distinct finger names."""
    items = r.sequence(node, what)
    if items is None:
        return None
    out: set[str] = set()
    for it in items:
        f = r.scalar(it)
        if f not in FINGER_NAMES:
            r.error(it, f"unknown finger {f!r}" + did_you_mean(str(f), FINGER_NAMES)
                    + f" (fingers: {', '.join(FINGER_NAMES)})")
            return None
        if f in out:
            r.error(it, f"finger {f!r} listed twice")
            return None
        out.add(f)
    return frozenset(out)


def hint_for(kind: GestureKind[Any], m: Keys) -> str:
    """The unknown-key hint for a gesture of ``kind`` (a discrete kind given timing keys)."""
    if not kind.timed and any(k in m for k in TIMING_KEYS):
        return f" (a {kind.name} is discrete: it has no hold/release timing)"
    return ""

