"""Gesture vocabularies: the strict YAML loader, units, bindings, merging and the linter.

A vocabulary file declares gestures (built from the kinds the recognizers
implement: ``posture``, ``swipe``, ``hand_pose``, ``pointing``) and binds each to a command
template of the decoder's wire protocol, optionally per mode::

    vocabulary: body_jog
    modality: body                   # body | hand
    layout: kinect_v2                # optional: allows joints not in every layout
    modes: [jog, program]            # optional; the controller starts in the first
    defaults: {hold: 200ms, release: 150ms}
    gestures:
      UP:
        kind: posture
        all:
          - direction: {segment: [right_shoulder, right_wrist], axis: up, within: 35deg}
          - above: [right_wrist, head]
            margin: 0.1 torso
      STOP: {kind: posture, stop: true, hold: 100ms, all: [...]}
    bindings:
      UP: "JOG arm={arm} axis=+x"    # every mode
      STOP: "STOP"
      # per mode:   UP: {jog: "JOG arm={arm} axis=+x", program: "HALT"}
      # no command: OPEN_PALM: null

Loading is strict and all-or-nothing: :func:`load_vocabulary` returns a complete
:class:`Vocabulary` or raises :class:`VocabularyError` listing every problem as
``file:line: message`` (an unknown key, joint, finger, kind, mode or verb, a
bad unit or out-of-range value, a gesture defined twice or never bound, a
binding that the protocol parser rejects). Nothing is half-loaded, so a
controller can reload on edit and keep the running vocabulary when the edit is
broken.

Units: ``150mm``, ``0.15m``, ``15cm``; ``1000mm/s``, ``1m/s``; ``30deg``,
``0.5rad``; ``200ms``, ``0.2s``; bare numbers are SI (m, m/s, rad, s). Lengths
in posture conditions may also be body-relative: ``0.15 torso`` (neck to mid-hip)
or ``0.5 shoulder`` (shoulder width).

Gesture keys (all kinds): ``kind``, ``description``, ``stop`` (bool). Postures
and hand poses: ``hold``, ``release``, ``grace`` (dropout ride-out),
``hold_period`` (spacing of ``hold`` events, 0 = every frame; default 100 ms).
Postures: ``max_speed`` (stillness gate), ``all`` (list of conditions:
``above``/``below``/``left_of``/``right_of`` with ``margin``, ``at_height`` with
``within``, ``direction``, ``any``; see :mod:`gesture_bridge.recognizers.posture`).
Swipes: ``fingers``, ``extended``, ``hand``, ``direction`` (up/down/left/right/forward/backward or
``[x, y, z]`` in G), ``within``, ``min_length``, ``min_speed``, ``max_duration``,
``refractory``, ``return_window`` (see :mod:`gesture_bridge.recognizers.swipe`).
Timed gestures also take ``flicker`` (false spells this short neither restart nor count
towards the hold) and ``progress`` (bool: ``progress`` events while building up; see
:mod:`gesture_bridge.recognizers.debounce`).
Hand poses: ``hand``, ``extended``, ``curled``, ``count``, ``grab``, ``pinch``,
``max_speed``, ``still`` (the palm's drift over 0.2 s, a speed), and ``after`` (only right
after that gesture of the same hand) with ``within`` (a duration) and ``travel`` (a length:
the fingers that differ between the two must move; see
:mod:`gesture_bridge.recognizers.sequence`).
Pointing (see :mod:`gesture_bridge.recognizers.pointing`): ``hand``, ``finger``
(index, middle, ring or pinky; default index), ``joints`` (the two joints of that
finger the ray goes through, ``[mcp, tip]`` by default; any two of mcp, pip, dip,
tip), ``thumb`` (curled — the default, so the pistol is not pointing —, extended
or any), ``max_speed``, ``steadiness`` (an angle: the largest RMS wobble of the ray
over ``window``, default 300 ms), and the hold/release timing.

Placeholders of command templates: ``{arm}``, ``{speed}`` (the controller's
settings) and, for the pointing confirm, ``{target}`` and ``{approach}``, filled by
:class:`gesture_bridge.control.point_and_go.PointAndGo`: ``{target}`` becomes ``X Y Z`` (m, in
the robot's base frame, or ``X Y Z frame=NAME``) and ``{approach}`` the approach
distance (m) for the pointed surface. ``{target}`` is allowed only in a ``MOVE``
template, e.g. ``PISTOL: "MOVE arm={arm} {target} approach={approach}"``; it is
validated with the sample target of :data:`PLACEHOLDERS`.
"""

from __future__ import annotations

import difflib
import math
import re
import string
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, TextIO

import numpy as np
import yaml

from decoder.protocol import VERBS, ErrorCode, ProtocolError, parse_request

from .frames import CANONICAL_JOINTS, FINGER_NAMES, LAYOUTS, PORTABLE_JOINTS, BodyFrame
from .recognizers import (
    DIRECTIONS,
    AnyOf,
    Direction,
    GestureRecognizer,
    HandPoseRecognizer,
    HandPoseSpec,
    Length,
    PointingRecognizer,
    PointingSpec,
    PostureRecognizer,
    PostureSpec,
    Recognizer,
    Relation,
    SequenceRule,
    SwipeRecognizer,
    SwipeSpec,
    Timing,
)
from .recognizers.pointing import FINGER_JOINTS
from .recognizers.posture import AXES as BODY_AXES
from .recognizers.posture import RELATIONS, Condition

__all__ = [
    "KINDS", "PLACEHOLDERS", "Binding", "Gesture", "Vocabulary", "VocabularyError",
    "check_vocabularies", "load_vocabulary", "merge", "parse_quantity", "parse_vocabulary",
    "run_check",
]

GestureKind = Literal["posture", "swipe", "hand_pose", "pointing"]
GestureSpec = PostureSpec | SwipeSpec | HandPoseSpec | PointingSpec
KINDS: dict[str, str] = {"posture": "body", "swipe": "hand", "hand_pose": "hand",
                         "pointing": "hand"}
"""Gesture kinds and the modality each belongs to."""
PLACEHOLDERS: dict[str, str] = {"arm": "left", "speed": "0.5", "target": "0.5 0.0 -0.1",
                                "approach": "0.1"}
"""Placeholders a command template may use, with the sample values used to validate it."""
TARGET_VERBS: frozenset[str] = frozenset({"MOVE"})
"""Verbs whose templates may use ``{target}`` (a pointed spot: ``X Y Z [frame=NAME]``)."""

DEFAULT_TIMING = Timing(hold=0.2, release=0.15, grace=0.25, hold_period=0.1)
DEFAULT_SWIPE = SwipeSpec(name="", direction=(1.0, 0.0, 0.0))
"""Swipe parameter defaults: the Leap SDK's 150 mm and 1000 mm/s, 35° cone, 0.8 s."""
STOP_HOLD_WARNING = 0.5
"""Stop gestures held longer than this (s) get a lint warning."""


class VocabularyError(Exception):
    """A vocabulary that cannot be loaded; ``errors`` holds one ``file:line: message`` each."""

    def __init__(self, errors: Sequence[str]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


# --- units ------------------------------------------------------------------

_UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "body length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "torso": 1.0, "shoulder": 1.0},
    "speed": {"m/s": 1.0, "mm/s": 1e-3},
    "angle": {"deg": math.pi / 180.0, "rad": 1.0},
    "duration": {"s": 1.0, "ms": 1e-3},
}
_SI = {"length": "m", "body length": "m", "speed": "m/s", "angle": "rad", "duration": "s"}
_EXAMPLE = {"length": "150mm", "body length": "0.15 torso", "speed": "1000mm/s",
            "angle": "30deg", "duration": "200ms"}
_NUMBER_RE = re.compile(
    r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\s\d.+-][^\s]*)?\s*$")


class _QuantityError(ValueError):
    pass


def parse_quantity(value: Any, quantity: str) -> tuple[float, str]:
    """``(SI value, unit)`` of a YAML value: a bare number (SI) or ``"<number><unit>"``.

    ``quantity`` is one of ``length``, ``body length`` (also ``torso``/``shoulder``
    units, value returned in those units), ``speed``, ``angle``, ``duration``.
    Raises ValueError with the message the loader reports.
    """
    units = _UNITS[quantity]
    name = "length" if quantity == "body length" else quantity
    if isinstance(value, bool) or value is None:
        raise _QuantityError(f"bad value {value!r} for {name} (a number with a unit, "
                             f"e.g. {_EXAMPLE[quantity]})")
    if isinstance(value, (int, float)):
        v, unit = float(value), _SI[quantity]
    else:
        m = _NUMBER_RE.match(str(value))
        if m is None:
            raise _QuantityError(f"bad value {str(value)!r} for {name} (a number with a unit, "
                                 f"e.g. {_EXAMPLE[quantity]})")
        v = float(m.group(1))
        unit = m.group(2) or _SI[quantity]
        if unit not in units:
            raise _QuantityError(f"bad unit {unit!r} for {name} (use {', '.join(units)})")
    if not math.isfinite(v):
        raise _QuantityError(f"bad value {value!r} for {name} (not finite)")
    return v * units[unit], unit


def _fmt(v: float, quantity: str) -> str:
    if quantity == "angle":
        return f"{math.degrees(v):g}deg"
    if quantity == "duration":
        return f"{v * 1000:g}ms"
    if quantity == "speed":
        return f"{v:g}m/s"
    return f"{v * 1000:g}mm"


def _did_you_mean(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# --- the loaded model -----------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Gesture:
    """One gesture of a vocabulary: its recognizer spec and where it was defined."""

    name: str
    kind: GestureKind
    modality: Literal["body", "hand"]
    spec: GestureSpec
    where: str
    """``file:line`` of its definition."""
    description: str = ""

    @property
    def stop(self) -> bool:
        return self.spec.stop


@dataclass(frozen=True, slots=True)
class Binding:
    """The command templates of one gesture: one for every mode, or one per mode.

    A template of None means the gesture sends nothing (it is still recognized
    and published).
    """

    gesture: str
    template: str | None
    """The template for every mode (when ``per_mode`` is None)."""
    per_mode: Mapping[str, str | None] | None
    where: str

    def template_for(self, mode: str | None) -> str | None:
        if self.per_mode is None:
            return self.template
        return self.per_mode.get(mode) if mode is not None else None


@dataclass(frozen=True, eq=False)
class Vocabulary:
    """A complete, validated vocabulary (or several merged). Immutable."""

    name: str
    modalities: tuple[str, ...]
    gestures: Mapping[str, Gesture]
    """In definition order (the exclusivity tie-break order)."""
    bindings: Mapping[str, Binding]
    modes: tuple[str, ...] = ()
    """Declared modes; the controller starts in the first. Empty: mode-less."""
    layout: str | None = None
    sources: tuple[str, ...] = ()
    description: str = ""

    @property
    def modality(self) -> str:
        """The single modality of a one-file vocabulary (``body+hand`` when merged)."""
        return "+".join(self.modalities)

    @property
    def default_mode(self) -> str | None:
        return self.modes[0] if self.modes else None

    @property
    def stop_gestures(self) -> tuple[str, ...]:
        return tuple(n for n, g in self.gestures.items() if g.stop)

    def recognizers(self) -> list[Recognizer]:
        """Fresh recognizer instances: one per gesture kind present, in vocabulary order."""
        by_kind: dict[str, list[GestureSpec]] = {}
        for g in self.gestures.values():
            by_kind.setdefault(g.kind, []).append(g.spec)
        out: list[Recognizer] = []
        if "posture" in by_kind:
            out.append(PostureRecognizer(by_kind["posture"]))  # type: ignore[arg-type]
        if "hand_pose" in by_kind:
            out.append(HandPoseRecognizer(by_kind["hand_pose"]))  # type: ignore[arg-type]
        if "pointing" in by_kind:
            out.append(PointingRecognizer(by_kind["pointing"]))  # type: ignore[arg-type]
        if "swipe" in by_kind:
            out.append(SwipeRecognizer(by_kind["swipe"]))  # type: ignore[arg-type]
        return out

    def sequence_rules(self) -> list[SequenceRule]:
        """The ``after`` rules of this vocabulary's hand poses (see
        :mod:`gesture_bridge.recognizers.sequence`)."""
        out = []
        for g in self.gestures.values():
            spec = g.spec
            if isinstance(spec, HandPoseSpec) and spec.after is not None:
                a = self.gestures[spec.after].spec
                out.append(SequenceRule(
                    gesture=g.name, after=spec.after, hold=spec.timing.hold,
                    within=spec.within, travel=spec.travel,
                    fingers=changed_fingers(a, spec) if spec.travel is not None else ()))
        return out

    def recognizer(self) -> GestureRecognizer:
        """A fresh :class:`GestureRecognizer` over all of this vocabulary's recognizers."""
        return GestureRecognizer(self.recognizers(), self.sequence_rules())

    def command_for(self, gesture: str, mode: str | None = None, **placeholders: Any) -> str | None:
        """The command line a gesture sends in ``mode`` (None: the default mode).

        Placeholders (``arm``, ``speed``) are substituted with ``str.format``
        semantics. Returns None when the gesture sends nothing in that mode.
        Raises KeyError for an unknown gesture, ValueError for an unknown mode
        or a placeholder the template needs but was not given.
        """
        binding = self.bindings.get(gesture)
        if binding is None:
            if gesture in self.gestures:
                return None
            raise KeyError(f"unknown gesture {gesture!r}")
        if mode is None:
            mode = self.default_mode
        elif mode not in self.modes:
            raise ValueError(f"unknown mode {mode!r} (modes: {', '.join(self.modes) or 'none'})")
        template = binding.template_for(mode)
        if template is None:
            return None
        try:
            return template.format_map(placeholders)
        except KeyError as e:
            raise ValueError(
                f"the binding of {gesture} needs placeholder {{{e.args[0]}}}") from None


def changed_fingers(a: GestureSpec, b: GestureSpec) -> tuple[str, ...]:
    """Fingers one of two hand gestures requires extended and the other curled."""
    ea, ca = getattr(a, "extended", frozenset()), getattr(a, "curled", frozenset())
    eb, cb = getattr(b, "extended", frozenset()), getattr(b, "curled", frozenset())
    diff = (ea & cb) | (ca & eb)
    return tuple(f for f in FINGER_NAMES if f in diff)


# --- YAML with line numbers ------------------------------------------------------

_MISSING = object()
Node = yaml.Node


class _Reader:
    """Walks a composed YAML node tree, collecting ``file:line: message`` errors."""

    def __init__(self, filename: str) -> None:
        self.filename = filename
        self.errors: list[str] = []
        self._ctor = yaml.constructor.SafeConstructor()

    def where(self, node: Node) -> str:
        return f"{self.filename}:{node.start_mark.line + 1}"

    def error(self, node: Node, msg: str) -> None:
        self.errors.append(f"{self.where(node)}: {msg}")

    def scalar(self, node: Node) -> Any:
        if not isinstance(node, yaml.ScalarNode):
            return _MISSING
        try:
            return self._ctor.construct_object(node, deep=True)
        except yaml.YAMLError as e:
            self.error(node, f"bad value: {getattr(e, 'problem', e)}")
            return _MISSING

    def mapping(self, node: Node, what: str, dup: str = "key {key!r} given twice in {what}"
                ) -> dict[str, tuple[Node, Node]] | None:
        """Key → (key node, value node); None (and an error) if not a mapping."""
        if not isinstance(node, yaml.MappingNode):
            self.error(node, f"{what} must be a mapping")
            return None
        out: dict[str, tuple[Node, Node]] = {}
        for knode, vnode in node.value:
            key = self.scalar(knode)
            if not isinstance(key, str):
                self.error(knode, f"keys of {what} must be names, got {key!r}"
                           if key is not _MISSING else f"keys of {what} must be names")
                continue
            if key in out:
                self.error(knode, dup.format(key=key, what=what)
                           + f" (first at {self.where(out[key][0])})")
                continue
            out[key] = (knode, vnode)
        return out

    def keys(self, m: dict[str, tuple[Node, Node]], allowed: Iterable[str], what: str,
             hint: str = "") -> None:
        allowed = list(allowed)
        for key, (knode, _) in m.items():
            if key not in allowed:
                self.error(knode, f"unknown key {key!r} in {what}{_did_you_mean(key, allowed)}"
                           + hint)

    def string(self, node: Node, what: str) -> str | None:
        v = self.scalar(node)
        if not isinstance(v, str) or not v:
            self.error(node, f"{what} must be a non-empty string")
            return None
        return v

    def boolean(self, node: Node, what: str) -> bool | None:
        v = self.scalar(node)
        if not isinstance(v, bool):
            self.error(node, f"{what} must be true or false")
            return None
        return v

    def sequence(self, node: Node, what: str) -> list[Node] | None:
        if not isinstance(node, yaml.SequenceNode):
            self.error(node, f"{what} must be a list")
            return None
        return list(node.value)

    def quantity(self, node: Node, quantity: str, what: str, lo: float, hi: float, *,
                 lo_open: bool = False) -> float | None:
        try:
            v, _ = parse_quantity(self.scalar(node) if isinstance(node, yaml.ScalarNode)
                                  else None, quantity)
        except _QuantityError as e:
            self.error(node, f"{e}, in {what}")
            return None
        if v < lo or v > hi or (lo_open and v == lo):
            b = "(" if lo_open else "["
            self.error(node, f"{what} {self.scalar(node)} is out of range "
                             f"{b}{_fmt(lo, quantity)}, {_fmt(hi, quantity)}]")
            return None
        return v

    def number(self, node: Node, what: str, lo: float, hi: float) -> float | None:
        v = self.scalar(node)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.error(node, f"{what} must be a number in [{lo:g}, {hi:g}]")
            return None
        if not lo <= v <= hi:
            self.error(node, f"{what} {v:g} is out of range [{lo:g}, {hi:g}]")
            return None
        return float(v)


def _body_length(r: _Reader, node: Node, what: str, lo_m: float, hi_m: float) -> Length | None:
    try:
        v, unit = parse_quantity(r.scalar(node) if isinstance(node, yaml.ScalarNode) else None,
                                 "body length")
    except _QuantityError as e:
        r.error(node, f"{e}, in {what}")
        return None
    basis = unit if unit in ("torso", "shoulder") else "m"
    # body units: a torso is ~0.5 m and a shoulder width ~0.4 m; allow generous ranges
    lo, hi = (lo_m, hi_m) if basis == "m" else (lo_m * 4.0, hi_m * 4.0)
    if not lo <= v <= hi:
        shown = f"{lo:g} {basis}, {hi:g} {basis}" if basis != "m" else \
            f"{_fmt(lo, 'length')}, {_fmt(hi, 'length')}"
        r.error(node, f"{what} {r.scalar(node)} is out of range [{shown}]")
        return None
    return Length(v, basis)  # type: ignore[arg-type]


# --- the loader -----------------------------------------------------------------

_TOP_KEYS = ("vocabulary", "modality", "layout", "description", "modes", "defaults", "gestures",
             "bindings", "extends")
_TIMING_KEYS = ("hold", "release", "grace", "hold_period", "flicker", "progress")
_SWIPE_KEYS = ("within", "min_length", "min_speed", "max_duration", "refractory", "return_window")
_COMMON_KEYS = ("kind", "description", "stop")
_KIND_KEYS = {
    "posture": _TIMING_KEYS + ("all", "max_speed"),
    "hand_pose": _TIMING_KEYS + ("hand", "extended", "curled", "count", "grab", "pinch",
                                 "max_speed", "still", "after", "within", "travel"),
    "swipe": ("hand", "fingers", "extended", "direction") + _SWIPE_KEYS,
    "pointing": _TIMING_KEYS + ("hand", "finger", "joints", "thumb", "max_speed", "steadiness",
                                "window"),
}
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_TIMING_RANGE = {"hold": (0.0, 10.0), "release": (0.0, 10.0), "grace": (0.0, 5.0),
                 "hold_period": (0.0, 10.0), "flicker": (0.0, 1.0)}
_SWIPE_RANGE: dict[str, tuple[str, float, float, bool]] = {
    "within": ("angle", 0.0, math.pi / 2, True),
    "min_length": ("length", 0.0, 2.0, True),
    "min_speed": ("speed", 0.0, 20.0, True),
    "max_duration": ("duration", 0.0, 5.0, True),
    "refractory": ("duration", 0.0, 10.0, False),
    "return_window": ("duration", 0.0, 10.0, False),
}


def load_vocabulary(path: str | Path) -> Vocabulary:
    """Load and validate one vocabulary file. Raises VocabularyError (or OSError), never half."""
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    return parse_vocabulary(text, str(path))


def parse_vocabulary(text: str, filename: str = "<string>") -> Vocabulary:
    """Parse and validate vocabulary YAML ``text``; ``filename`` names it in messages."""
    r = _Reader(filename)
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise VocabularyError([f"{filename}:{line}: YAML syntax error: {e.problem}"]) from None
    except yaml.YAMLError as e:
        raise VocabularyError([f"{filename}:1: YAML error: {e}"]) from None
    if root is None:
        raise VocabularyError([f"{filename}:1: empty vocabulary"])
    vocab = _Loader(r).load(root)
    if r.errors or vocab is None:
        raise VocabularyError(_by_line(r.errors) or [f"{filename}:1: invalid vocabulary"])
    return vocab


def _by_line(errors: list[str]) -> list[str]:
    """Errors of one file in line order (stable for errors on the same line)."""
    def line(e: str) -> int:
        m = re.match(r"^.*?:(\d+): ", e)
        return int(m.group(1)) if m else 0
    return sorted(errors, key=line)


class _Loader:
    def __init__(self, r: _Reader) -> None:
        self.r = r
        self.modality: str | None = None
        self.layout: str | None = None
        self.joints: frozenset[str] = PORTABLE_JOINTS
        self.after_nodes: dict[str, Node] = {}
        """Hand poses with ``after``: the node of that key, checked once all are loaded."""

    def load(self, root: Node) -> Vocabulary | None:
        r = self.r
        top = r.mapping(root, "the vocabulary")
        if top is None:
            return None
        r.keys(top, _TOP_KEYS, "the vocabulary")
        base = self._extends(top["extends"][1]) if "extends" in top else None
        required = ("vocabulary", "bindings") if "extends" in top else (
            "vocabulary", "modality", "gestures", "bindings")
        for req in required:
            if req not in top:
                r.error(root, f"missing key {req!r}")
        if base is not None:
            self.modality, self.layout = base.modality, base.layout
            if base.layout is not None:
                self.joints = frozenset(CANONICAL_JOINTS[base.layout])
        name = r.string(top["vocabulary"][1], "vocabulary") if "vocabulary" in top else None
        description = ""
        if "description" in top:
            description = r.string(top["description"][1], "description") or ""
        if "modality" in top:
            node = top["modality"][1]
            m = r.scalar(node)
            if m not in ("body", "hand"):
                r.error(node, f"modality must be body or hand, got {m!r}")
            elif base is not None and m != base.modality:
                r.error(node, f"modality {m} differs from the {base.modality} vocabulary it "
                              f"extends ({base.sources[0]})")
            else:
                self.modality = m
        if "layout" in top:
            node = top["layout"][1]
            lay = r.scalar(node)
            if lay not in LAYOUTS:
                r.error(node, f"unknown layout {lay!r} (use {', '.join(LAYOUTS)})"
                        + _did_you_mean(str(lay), LAYOUTS))
            else:
                self.layout = lay
                self.joints = frozenset(CANONICAL_JOINTS[lay])
        modes = self._modes(top["modes"][1]) if "modes" in top else ()
        timing, swipe_defaults = self._defaults(top["defaults"][1]) if "defaults" in top else (
            DEFAULT_TIMING, DEFAULT_SWIPE)
        gestures: dict[str, Gesture] = {}
        defined: dict[str, Node] = {}
        if base is not None:  # inherited gestures; this file's bindings replace the base's
            gestures = dict(base.gestures)
            defined = {name: top["extends"][1] for name in base.gestures}
        if "gestures" in top:
            own, own_defined = self._gestures(top["gestures"][1], timing, swipe_defaults)
            for name, knode in own_defined.items():
                if name in defined:
                    r.error(knode, f"gesture {name!r} is already defined in "
                                   f"{gestures[name].where} (extended); rename it")
            gestures.update(own)
            defined.update(own_defined)
        self._check_after(gestures)
        bindings: dict[str, Binding] = {}
        if "bindings" in top:
            bindings = self._bindings(top["bindings"][1], gestures, defined, modes)
        if r.errors or name is None or self.modality is None:
            return None
        return Vocabulary(
            name=name, modalities=(self.modality,), gestures=MappingProxyType(gestures),
            bindings=MappingProxyType(bindings), modes=modes, layout=self.layout,
            sources=(r.filename,), description=description)

    # -- sections

    def _check_after(self, gestures: dict[str, Gesture]) -> None:
        """``after: A`` names another, non-stop hand pose or pointing gesture of this file;
        with ``travel`` the two differ in at least one finger."""
        for name, node in self.after_nodes.items():
            g = gestures.get(name)
            if g is None or not isinstance(g.spec, HandPoseSpec):
                continue
            a = gestures.get(g.spec.after or "")
            if a is None:
                self.r.error(node, f"after {g.spec.after!r}: no such gesture"
                             + _did_you_mean(str(g.spec.after), gestures))
            elif a.name == name:
                self.r.error(node, f"gesture {name!r} cannot follow itself")
            elif a.kind not in ("hand_pose", "pointing") or a.stop or g.stop:
                self.r.error(node, f"after {a.name!r}: a pose can only follow a non-stop hand "
                                   "pose or pointing gesture, and not be a stop itself")
            elif g.spec.travel is not None and not changed_fingers(a.spec, g.spec):
                self.r.error(node, f"travel: {a.name!r} and {name!r} differ in no finger "
                                   "(travel measures the fingers one extends and the other "
                                   "curls)")

    def _extends(self, node: Node) -> Vocabulary | None:
        """The vocabulary named by ``extends:`` (a path relative to this file)."""
        r = self.r
        name = r.string(node, "extends")
        if name is None:
            return None
        path = Path(r.filename).parent / name
        try:
            return load_vocabulary(path)
        except VocabularyError as e:
            r.error(node, f"extends {name}: it has {len(e.errors)} error(s), first: {e.errors[0]}")
        except OSError as e:
            r.error(node, f"extends {name}: cannot read {path} ({e.strerror or e})")
        return None

    def _modes(self, node: Node) -> tuple[str, ...]:
        r = self.r
        items = r.sequence(node, "modes")
        out: list[str] = []
        for it in items or ():
            m = r.scalar(it)
            if not isinstance(m, str) or not _NAME_RE.match(m):
                r.error(it, f"mode {m!r} is not a name (letters, digits, _)")
            elif m in out:
                r.error(it, f"mode {m!r} listed twice")
            else:
                out.append(m)
        if items is not None and not items:
            r.error(node, "modes is empty (leave it out for a mode-less vocabulary)")
        return tuple(out)

    def _defaults(self, node: Node) -> tuple[Timing, SwipeSpec]:
        r = self.r
        m = r.mapping(node, "defaults")
        timing, swipe = DEFAULT_TIMING, DEFAULT_SWIPE
        if m is None:
            return timing, swipe
        r.keys(m, _TIMING_KEYS + _SWIPE_KEYS, "defaults")
        timing = self._timing(m, timing)
        swipe = self._swipe_params(m, swipe)
        return timing, swipe

    def _timing(self, m: dict[str, tuple[Node, Node]], base: Timing) -> Timing:
        values = {}
        for key in _TIMING_KEYS:
            if key not in m:
                continue
            if key == "progress":
                b = self.r.boolean(m[key][1], key)
                if b is not None:
                    values[key] = b
                continue
            lo, hi = _TIMING_RANGE[key]
            v = self.r.quantity(m[key][1], "duration", key, lo, hi)
            if v is not None:
                values[key] = v
        out = replace(base, **values)
        if "flicker" in m and out.flicker >= out.hold > 0.0:
            self.r.error(m["flicker"][1], f"flicker {_fmt(out.flicker, 'duration')} must be "
                                          f"shorter than hold {_fmt(out.hold, 'duration')}")
        return out

    def _swipe_params(self, m: dict[str, tuple[Node, Node]], base: SwipeSpec) -> SwipeSpec:
        values = {}
        for key in _SWIPE_KEYS:
            if key in m:
                q, lo, hi, lo_open = _SWIPE_RANGE[key]
                v = self.r.quantity(m[key][1], q, key, lo, hi, lo_open=lo_open)
                if v is not None:
                    values[key] = v
        return replace(base, **values)

    def _gestures(self, node: Node, timing: Timing, swipe: SwipeSpec
                  ) -> tuple[dict[str, Gesture], dict[str, Node]]:
        """The gestures that loaded, and the key node of every gesture named (loaded or not)."""
        r = self.r
        m = r.mapping(node, "gestures", dup="gesture {key!r} defined twice")
        out: dict[str, Gesture] = {}
        if m is None:
            return out, {}
        if not m:
            r.error(node, "no gestures defined")
        for name, (knode, vnode) in m.items():
            if not _NAME_RE.match(name):
                r.error(knode, f"gesture name {name!r} is not a name (letters, digits, _)")
                continue
            g = self._gesture(name, knode, vnode, timing, swipe)
            if g is not None:
                out[name] = g
        return out, {name: knode for name, (knode, _) in m.items()}

    def _gesture(self, name: str, knode: Node, vnode: Node, timing: Timing,
                 swipe: SwipeSpec) -> Gesture | None:
        r = self.r
        what = f"gesture {name!r}"
        m = r.mapping(vnode, what)
        if m is None:
            return None
        if "kind" not in m:
            r.error(knode, f"{what} has no kind (one of {', '.join(KINDS)})")
            return None
        kind_node = m["kind"][1]
        kind = r.scalar(kind_node)
        if kind not in KINDS:
            r.error(kind_node, f"unknown gesture kind {kind!r}" + _did_you_mean(str(kind), KINDS)
                    + f" (kinds: {', '.join(KINDS)})")
            return None
        hint = ""
        if kind == "swipe":
            hint = " (a swipe is discrete: it has no hold/release timing)" if any(
                k in m for k in _TIMING_KEYS) else ""
        r.keys(m, _COMMON_KEYS + _KIND_KEYS[kind], what, hint)
        if self.modality is not None and KINDS[kind] != self.modality:
            r.error(kind_node, f"kind {kind!r} is a {KINDS[kind]} gesture, but this vocabulary's "
                               f"modality is {self.modality}")
        stop = False
        if "stop" in m:
            stop = bool(r.boolean(m["stop"][1], "stop"))
        description = ""
        if "description" in m:
            description = r.string(m["description"][1], "description") or ""
        spec: GestureSpec | None
        if kind == "posture":
            spec = self._posture(name, knode, m, self._timing(m, timing), stop)
        elif kind == "hand_pose":
            spec = self._hand_pose(name, knode, m, self._timing(m, timing), stop)
        elif kind == "pointing":
            spec = self._pointing(name, knode, m, self._timing(m, timing), stop)
        else:
            spec = self._swipe(name, knode, m, swipe, stop)
        if spec is None:
            return None
        return Gesture(name=name, kind=kind, modality=KINDS[kind], spec=spec,
                       where=r.where(knode), description=description)

    # -- postures

    def _posture(self, name: str, knode: Node, m: dict, timing: Timing,
                 stop: bool) -> PostureSpec | None:
        r = self.r
        if "all" not in m:
            r.error(knode, f"posture {name!r} needs 'all:' (a list of conditions)")
            return None
        node = m["all"][1]
        items = r.sequence(node, "all")
        if items is None:
            return None
        if not items:
            r.error(node, f"posture {name!r} has no conditions")
            return None
        conds = [self._condition(it) for it in items]
        vmax = None
        if "max_speed" in m:
            vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
            if vmax is None:
                return None
        if any(c is None for c in conds):
            return None
        return PostureSpec(name=name, conditions=tuple(conds), timing=timing,  # type: ignore
                           stop=stop, max_speed=vmax)

    def _joint(self, node: Node) -> str | None:
        r = self.r
        j = r.scalar(node)
        if not isinstance(j, str):
            r.error(node, f"a joint must be a name, got {j!r}")
            return None
        if j in self.joints:
            return j
        every = set().union(*(set(v) for v in CANONICAL_JOINTS.values()))
        if j in every:
            where = [lay for lay, v in CANONICAL_JOINTS.items() if j in v]
            if self.layout is None:
                r.error(node, f"joint {j!r} is not in every layout (declare layout: "
                              f"{' or '.join(where)})")
            else:
                r.error(node, f"joint {j!r} is not in layout {self.layout}")
            return None
        r.error(node, f"unknown joint {j!r}" + _did_you_mean(j, sorted(self.joints)))
        return None

    def _joint_pair(self, node: Node, what: str) -> tuple[str, str] | None:
        r = self.r
        items = r.sequence(node, what)
        if items is None:
            return None
        if len(items) != 2:
            r.error(node, f"{what} needs two joints [a, b], got {len(items)}")
            return None
        a, b = self._joint(items[0]), self._joint(items[1])
        if a is None or b is None:
            return None
        if a == b:
            r.error(node, f"{what} compares {a!r} with itself")
            return None
        return a, b

    def _condition(self, node: Node) -> Condition | None:
        r = self.r
        m = r.mapping(node, "a condition")
        if m is None:
            return None
        kinds = [k for k in m if k in RELATIONS or k in ("direction", "any")]
        if not kinds:
            r.error(node, "a condition needs one of " + ", ".join(RELATIONS + ("direction", "any"))
                    + (_did_you_mean(next(iter(m)), RELATIONS + ("direction", "any")) if m else ""))
            return None
        if len(kinds) > 1:
            r.error(m[kinds[1]][0], f"a condition has both {kinds[0]!r} and {kinds[1]!r} "
                                    f"(write them as two conditions)")
            return None
        rel = kinds[0]
        vnode = m[rel][1]
        if rel == "any":
            r.keys(m, ("any",), "an 'any' condition")
            items = r.sequence(vnode, "any")
            if items is None:
                return None
            if len(items) < 2:
                r.error(vnode, "'any' needs at least two conditions")
                return None
            subs = [self._condition(it) for it in items]
            if any(s is None for s in subs):
                return None
            return AnyOf(tuple(subs))  # type: ignore[arg-type]
        if rel == "direction":
            r.keys(m, ("direction",), "a direction condition",
                   " (within/min_length go inside direction: {...})")
            return self._direction(vnode)
        if rel == "at_height":
            r.keys(m, ("at_height", "within"), f"an {rel!r} condition")
            tol: Length | None = Length(0.25, "torso")
            if "within" in m:
                tol = _body_length(r, m["within"][1], "within", 0.0, 1.0)
                if tol is not None and tol.value <= 0.0:
                    r.error(m["within"][1], "within must be positive")
                    tol = None
            pair = self._joint_pair(vnode, rel)
            if pair is None or tol is None:
                return None
            return Relation("at_height", pair[0], pair[1], tol)
        r.keys(m, (rel, "margin"), f"a {rel!r} condition")
        margin: Length | None = Length(0.0)
        if "margin" in m:
            margin = _body_length(r, m["margin"][1], "margin", -1.0, 1.0)
        pair = self._joint_pair(vnode, rel)
        if pair is None or margin is None:
            return None
        return Relation(rel, pair[0], pair[1], margin)

    def _direction(self, node: Node) -> Direction | None:
        r = self.r
        m = r.mapping(node, "direction")
        if m is None:
            return None
        r.keys(m, ("segment", "axis", "within", "min_length"), "direction")
        ok = True
        for req in ("segment", "axis", "within"):
            if req not in m:
                r.error(node, f"direction needs {req!r}")
                ok = False
        if not ok:
            return None
        pair = self._joint_pair(m["segment"][1], "segment")
        axis_node = m["axis"][1]
        axis = r.scalar(axis_node)
        if axis not in BODY_AXES:
            r.error(axis_node, f"unknown axis {axis!r} (use {', '.join(BODY_AXES)})"
                    + _did_you_mean(str(axis), BODY_AXES))
            axis = None
        within = r.quantity(m["within"][1], "angle", "within", 0.0, math.pi, lo_open=True)
        min_length = None
        if "min_length" in m:
            min_length = _body_length(r, m["min_length"][1], "min_length", 0.0, 2.0)
            if min_length is None:
                return None
        if pair is None or axis is None or within is None:
            return None
        return Direction(pair[0], pair[1], axis, within, min_length)

    # -- hands

    def _hand(self, m: dict) -> str:
        if "hand" not in m:
            return "any"
        node = m["hand"][1]
        h = self.r.scalar(node)
        if h not in ("any", "left", "right"):
            self.r.error(node, f"hand must be any, left or right, got {h!r}")
            return "any"
        return h

    def _fingers(self, node: Node, what: str) -> frozenset[str] | None:
        r = self.r
        items = r.sequence(node, what)
        if items is None:
            return None
        out: set[str] = set()
        for it in items:
            f = r.scalar(it)
            if f not in FINGER_NAMES:
                r.error(it, f"unknown finger {f!r}" + _did_you_mean(str(f), FINGER_NAMES)
                        + f" (fingers: {', '.join(FINGER_NAMES)})")
                return None
            if f in out:
                r.error(it, f"finger {f!r} listed twice")
                return None
            out.add(f)
        return frozenset(out)

    def _range01(self, node: Node, what: str) -> tuple[float, float] | None:
        r = self.r
        items = r.sequence(node, what)
        if items is None:
            return None
        if len(items) != 2:
            r.error(node, f"{what} needs a range [low, high], got {len(items)} values")
            return None
        lo, hi = r.number(items[0], what, 0.0, 1.0), r.number(items[1], what, 0.0, 1.0)
        if lo is None or hi is None:
            return None
        if lo > hi:
            r.error(node, f"{what} range [{lo:g}, {hi:g}] is empty (low > high)")
            return None
        return lo, hi

    def _count(self, node: Node, what: str) -> tuple[int, int] | None:
        r = self.r
        v = r.scalar(node)
        if isinstance(v, int) and not isinstance(v, bool):
            lo = hi = v
        elif isinstance(node, yaml.SequenceNode) and len(node.value) == 2:
            a, b = (r.scalar(n) for n in node.value)
            if not all(isinstance(x, int) and not isinstance(x, bool) for x in (a, b)):
                r.error(node, f"{what} must be whole numbers of fingers")
                return None
            lo, hi = a, b
        else:
            r.error(node, f"{what} must be a number of fingers (0..5) or a range [low, high]")
            return None
        if not (0 <= lo <= hi <= 5):
            r.error(node, f"{what} [{lo}, {hi}] is out of range 0..5 (or low > high)")
            return None
        return lo, hi

    def _hand_pose(self, name: str, knode: Node, m: dict, timing: Timing,
                   stop: bool) -> HandPoseSpec | None:
        r = self.r
        n_err = len(r.errors)
        hand = self._hand(m)
        ext = self._fingers(m["extended"][1], "extended") if "extended" in m else frozenset()
        curl = self._fingers(m["curled"][1], "curled") if "curled" in m else frozenset()
        count = self._count(m["count"][1], "count") if "count" in m else None
        grab = self._range01(m["grab"][1], "grab") if "grab" in m else None
        pinch = self._range01(m["pinch"][1], "pinch") if "pinch" in m else None
        vmax = None
        if "max_speed" in m:
            vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
        still = None
        if "still" in m:
            still = r.quantity(m["still"][1], "speed", "still", 0.0, 5.0, lo_open=True)
        after = None
        if "after" in m:
            after = r.string(m["after"][1], "after")
            if after is not None:
                self.after_nodes[name] = m["after"][1]
        within, travel = 0.2, None
        for key in ("within", "travel"):
            if key in m and "after" not in m:
                r.error(m[key][0], f"{key} is for a pose that follows another (give after: "
                                   "GESTURE)")
        if "within" in m:
            w = r.quantity(m["within"][1], "duration", "within", 0.0, 5.0)
            within = w if w is not None else within
        if "travel" in m:
            travel = r.quantity(m["travel"][1], "length", "travel", 0.0, 0.3, lo_open=True)
        if len(r.errors) > n_err or ext is None or curl is None:
            return None
        if not (ext or curl or count or grab or pinch):
            r.error(knode, f"hand pose {name!r} constrains nothing (give extended, curled, count, "
                           "grab or pinch)")
            return None
        both = ext & curl
        if both:
            r.error(knode, f"hand pose {name!r}: {', '.join(sorted(both))} both extended and "
                           "curled")
            return None
        if count is not None and (len(ext) > count[1] or 5 - len(curl) < count[0]):
            r.error(m["count"][1], f"hand pose {name!r}: count {list(count)} contradicts "
                                   f"extended/curled")
            return None
        return HandPoseSpec(name=name, hand=hand, extended=ext, curled=curl,  # type: ignore
                            count=count, grab=grab, pinch=pinch, max_speed=vmax, timing=timing,
                            stop=stop, still=still, after=after, within=within, travel=travel)

    def _pointing(self, name: str, knode: Node, m: dict, timing: Timing,
                  stop: bool) -> PointingSpec | None:
        r = self.r
        n_err = len(r.errors)
        hand = self._hand(m)
        finger = "index"
        if "finger" in m:
            fnode = m["finger"][1]
            f = r.scalar(fnode)
            if f not in FINGER_NAMES or f == "thumb":
                r.error(fnode, f"pointing finger must be index, middle, ring or pinky, got {f!r}"
                        + _did_you_mean(str(f), FINGER_NAMES[1:]))
            else:
                finger = f
        joints = ("mcp", "tip")
        if "joints" in m:
            jnode = m["joints"][1]
            items = r.sequence(jnode, "joints")
            if items is not None:
                names = [r.scalar(it) for it in items]
                bad = [(it, j) for it, j in zip(items, names, strict=True)
                       if j not in FINGER_JOINTS]
                if len(items) != 2:
                    r.error(jnode, f"joints needs two joints [a, b] of the finger, got "
                                   f"{len(items)}")
                elif bad:
                    it, j = bad[0]
                    r.error(it, f"unknown finger joint {j!r}"
                            + _did_you_mean(str(j), FINGER_JOINTS)
                            + f" (joints: {', '.join(FINGER_JOINTS)})")
                elif names[0] == names[1]:
                    r.error(jnode, f"joints [{names[0]}, {names[1]}] is one joint twice: a ray "
                                   "needs two")
                else:
                    joints = (names[0], names[1])
        thumb = "curled"
        if "thumb" in m:
            tnode = m["thumb"][1]
            tv = r.scalar(tnode)
            if tv not in ("curled", "extended", "any"):
                r.error(tnode, f"thumb must be curled, extended or any, got {tv!r}")
            else:
                thumb = tv
        vmax = None
        if "max_speed" in m:
            vmax = r.quantity(m["max_speed"][1], "speed", "max_speed", 0.0, 20.0, lo_open=True)
        steadiness = None
        if "steadiness" in m:
            steadiness = r.quantity(m["steadiness"][1], "angle", "steadiness", 0.0, math.pi / 2,
                                    lo_open=True)
        window = 0.3
        if "window" in m:
            w = r.quantity(m["window"][1], "duration", "window", 0.0, 5.0, lo_open=True)
            window = w if w is not None else window
        if len(r.errors) > n_err:
            return None
        return PointingSpec(name=name, hand=hand, finger=finger, joints=joints,  # type: ignore
                            thumb=thumb, max_speed=vmax, steadiness=steadiness, window=window,
                            timing=timing, stop=stop)

    def _swipe(self, name: str, knode: Node, m: dict, base: SwipeSpec,
               stop: bool) -> SwipeSpec | None:
        r = self.r
        n_err = len(r.errors)
        hand = self._hand(m)
        params = self._swipe_params(m, base)
        if "direction" not in m:
            r.error(knode, f"swipe {name!r} needs a direction "
                           f"({', '.join(DIRECTIONS)} or [x, y, z])")
            return None
        dnode = m["direction"][1]
        direction: tuple[float, float, float] | None = None
        if isinstance(dnode, yaml.SequenceNode):
            vals = [r.scalar(n) for n in dnode.value]
            if len(vals) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                         for v in vals):
                r.error(dnode, "direction vector must be [x, y, z] numbers")
            elif math.sqrt(sum(float(v) ** 2 for v in vals)) < 1e-9:
                r.error(dnode, "direction vector is zero")
            else:
                n = math.sqrt(sum(float(v) ** 2 for v in vals))
                direction = tuple(float(v) / n for v in vals)  # type: ignore[assignment]
        else:
            d = r.scalar(dnode)
            if d not in DIRECTIONS:
                r.error(dnode, f"unknown direction {d!r} (use {', '.join(DIRECTIONS)} or [x, y, z])"
                        + _did_you_mean(str(d), DIRECTIONS))
            else:
                direction = DIRECTIONS[d]
        fingers = None
        if "fingers" in m:
            fnode = m["fingers"][1]
            f = r.scalar(fnode)
            if isinstance(f, bool) or not isinstance(f, int) or not 0 <= f <= 5:
                r.error(fnode, f"fingers must be a number of extended fingers 0..5, got {f!r}")
            else:
                fingers = f
        ext = self._fingers(m["extended"][1], "extended") if "extended" in m else frozenset()
        if len(r.errors) > n_err or direction is None or ext is None:
            return None
        if fingers is not None and len(ext) > fingers:
            r.error(m["extended"][1], f"swipe {name!r}: {len(ext)} fingers listed as extended "
                                      f"but fingers is {fingers}")
            return None
        return replace(params, name=name, direction=direction, fingers=fingers, extended=ext,
                       hand=hand, stop=stop)

    # -- bindings

    def _bindings(self, node: Node, gestures: dict[str, Gesture], defined: dict[str, Node],
                  modes: tuple[str, ...]) -> dict[str, Binding]:
        r = self.r
        m = r.mapping(node, "bindings", dup="gesture {key!r} bound twice")
        out: dict[str, Binding] = {}
        if m is None:
            return out
        for name, (knode, vnode) in m.items():
            if name not in defined:
                r.error(knode, f"binding for unknown gesture {name!r}"
                        + _did_you_mean(name, defined))
                continue
            g = gestures.get(name)
            if g is None:  # the gesture itself is in error (reported); still check the template
                if isinstance(vnode, yaml.MappingNode):
                    for _, mv in (r.mapping(vnode, f"the binding of {name!r}") or {}).values():
                        self._template(name, mv)
                else:
                    self._template(name, vnode)
                continue
            where = r.where(knode)
            if isinstance(vnode, yaml.MappingNode):
                if not modes:
                    r.error(vnode, f"per-mode binding of {name!r} but the vocabulary declares no "
                                   "modes (add modes: [...])")
                    continue
                mm = r.mapping(vnode, f"the binding of {name!r}")
                if mm is None:
                    continue
                per: dict[str, str | None] = {}
                for mode, (mk, mv) in mm.items():
                    if mode not in modes:
                        r.error(mk, f"unknown mode {mode!r} in the binding of {name!r}"
                                + _did_you_mean(mode, modes) + f" (modes: {', '.join(modes)})")
                        continue
                    per[mode] = self._template(name, mv)
                if g.stop:
                    missing = [md for md in modes if per.get(md) is None]
                    if missing:
                        r.error(vnode, f"stop gesture {name!r} must send a command in every mode "
                                       f"(none in: {', '.join(missing)})")
                out[name] = Binding(name, None, MappingProxyType(per), where)
            else:
                tpl = self._template(name, vnode)
                if tpl is None and g.stop and r.scalar(vnode) is None:
                    r.error(vnode, f"stop gesture {name!r} must send a command")
                out[name] = Binding(name, tpl, None, where)
        for name, gnode in defined.items():
            if name not in m:
                r.error(gnode, f"gesture {name!r} is not bound (add it under bindings:, or bind "
                               f"it to null for no command)")
        return out

    def _template(self, gesture: str, node: Node) -> str | None:
        r = self.r
        v = r.scalar(node)
        if v is None:
            return None
        if not isinstance(v, str) or not v.strip():
            r.error(node, f"the binding of {gesture!r} must be a command string or null")
            return None
        err = validate_template(v)
        if err is not None:
            r.error(node, f"the binding of {gesture!r}: {err}")
            return None
        return v


def validate_template(template: str) -> str | None:
    """Why a command template is invalid, or None if it is fine.

    Placeholders must be among :data:`PLACEHOLDERS`; the template, with sample
    values substituted, must parse with the decoder's protocol parser and must
    not carry a sequence number (the link adds one). A template starting with
    ``@`` is a controller directive (``@mode``, ``@task``, ``@save``), checked by
    :func:`gesture_bridge.control.gesture.check_directive`.
    """
    if template.lstrip().startswith("@"):
        from gesture_bridge.control.gesture import check_directive

        return check_directive(template.strip())
    try:
        for _, f, spec, conv in string.Formatter().parse(template):
            if f is None:
                continue
            if f not in PLACEHOLDERS:
                return (f"unknown placeholder {{{f}}}" + _did_you_mean(f, PLACEHOLDERS)
                        + f" (use {', '.join('{' + p + '}' for p in PLACEHOLDERS)})")
            if spec or conv:
                return f"placeholder {{{f}}} takes no format spec or conversion"
        line = template.format_map(PLACEHOLDERS)
    except ValueError as e:
        return f"bad template: {e}"
    uses_target = any(f == "target" for _, f, _, _ in string.Formatter().parse(template))
    verb = line.split()[0].upper() if line.split() else ""
    if uses_target and verb not in TARGET_VERBS:
        return (f"{{target}} (the pointed spot) is only for {', '.join(sorted(TARGET_VERBS))}, "
                f"not {verb or 'an empty command'}")
    try:
        req = parse_request(line)
    except ProtocolError as e:
        if e.code == ErrorCode.UNKNOWN_VERB:
            verb = line.split()[0] if line.split() else line
            return f"unknown verb {verb!r}" + _did_you_mean(verb.upper(), sorted(VERBS))
        return f"{e.code.value}: {e.message}"
    if req.seq is not None:
        return "a binding must not start with a sequence number (the link numbers requests)"
    return None


# --- merging ---------------------------------------------------------------------

def merge(vocabularies: Sequence[Vocabulary]) -> Vocabulary:
    """One vocabulary holding all of ``vocabularies`` (e.g. body + hand).

    Gesture names must be unique across them (VocabularyError naming both
    definitions); modes are the union in order of first appearance; a stop
    gesture must still send a command in every mode of the merged vocabulary.
    Two body vocabularies declaring different skeleton layouts cannot merge.
    """
    if not vocabularies:
        raise ValueError("nothing to merge")
    if len(vocabularies) == 1:
        return vocabularies[0]
    errors: list[str] = []
    gestures: dict[str, Gesture] = {}
    bindings: dict[str, Binding] = {}
    modes: list[str] = []
    modalities: list[str] = []
    layout: str | None = None
    layout_src = ""
    for v in vocabularies:
        for md in v.modes:
            if md not in modes:
                modes.append(md)
        for mo in v.modalities:
            if mo not in modalities:
                modalities.append(mo)
        if v.layout is not None:
            if layout is not None and v.layout != layout:
                errors.append(f"{v.sources[0]}:1: layout {v.layout} conflicts with layout "
                              f"{layout} of {layout_src}")
            layout, layout_src = v.layout, v.sources[0]
        for name, g in v.gestures.items():
            if name in gestures:
                errors.append(f"{g.where}: gesture {name!r} is defined twice: here and at "
                              f"{gestures[name].where}")
                continue
            gestures[name] = g
            bindings[name] = v.bindings[name]
    for name, g in gestures.items():
        b = bindings[name]
        if g.stop and b.per_mode is not None:
            missing = [md for md in modes if b.per_mode.get(md) is None]
            if missing:
                errors.append(f"{b.where}: stop gesture {name!r} sends nothing in mode(s) "
                              f"{', '.join(missing)} of the merged vocabularies")
    if errors:
        raise VocabularyError(errors)
    return Vocabulary(
        name="+".join(v.name for v in vocabularies), modalities=tuple(modalities),
        gestures=MappingProxyType(gestures), bindings=MappingProxyType(bindings),
        modes=tuple(modes), layout=layout,
        sources=tuple(s for v in vocabularies for s in v.sources))


# --- the linter ------------------------------------------------------------------

def check_vocabularies(paths: Sequence[str | Path]) -> tuple[list[str], list[str]]:
    """Lint vocabulary files as the controller would load them together.

    Returns ``(errors, warnings)``, each ``file:line: message``. Errors: every
    load error of every file, then merge errors. Warnings: gestures that can
    match the same frames (see :func:`overlaps`), a modality without a stop
    gesture in any of the files, a stop gesture held longer than :data:`STOP_HOLD_WARNING`.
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
    try:
        merged = merge(loaded)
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
    target = merged if merged is not None else None
    if target is None:
        for v in loaded:
            warnings.extend(overlaps(v))
    else:
        warnings.extend(overlaps(target))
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

    Method, per kind:

    - postures: evaluate every posture on a grid of synthetic skeletons (both
      arms straight along 96 directions each: elevation every 15°, azimuth every
      45° in the body frame, plus 6 bent-elbow poses; two body heights, 1.5 m and
      1.95 m, in the vocabulary's layout) with the same compiled conditions the
      recognizer uses; two postures that both hold on one skeleton overlap. The
      grid may miss an overlap narrower than its spacing or one that depends on
      the legs or head, which stand still.
    - hand poses: by interval reasoning on the constraints (same hand possible,
      extended/curled sets compatible, count/grab/pinch ranges intersect).
    - swipes: same hand possible, finger constraints compatible, and direction
      cones intersecting (angle between directions < sum of ``within``).
    - a hand pose and a swipe: finger constraints compatible and the pose does
      not exclude the swipe's speed (no ``max_speed`` below ``min_speed``).
    """
    out: list[str] = []
    items = list(vocab.gestures.values())
    postures = [g for g in items if g.kind == "posture"]
    if len(postures) >= 2:
        out.extend(_posture_overlaps(postures, vocab.layout))
    poses = [g for g in items if g.kind in ("hand_pose", "pointing")]
    swipes = [g for g in items if g.kind == "swipe"]
    for i, a in enumerate(poses):
        for b in poses[i + 1:]:
            if _poses_overlap(a.spec, b.spec):  # type: ignore[arg-type]
                out.append(_overlap_msg(a, b, "a hand can hold both poses at once"))
    for i, a in enumerate(swipes):
        for b in swipes[i + 1:]:
            if _swipes_overlap(a.spec, b.spec):  # type: ignore[arg-type]
                out.append(_overlap_msg(a, b, "one stroke can satisfy both swipes"))
    for p in poses:
        for s in swipes:
            if _pose_swipe_overlap(p.spec, s.spec):  # type: ignore[arg-type]
                out.append(_overlap_msg(p, s, "the pose can be held through the swipe"))
    return out


def _overlap_msg(a: Gesture, b: Gesture, why: str) -> str:
    return f"{a.where}: gestures {a.name!r} and {b.name!r} ({b.where}) can match the same " \
           f"frames: {why}"


def _sides_meet(a: str, b: str) -> bool:
    return a == "any" or b == "any" or a == b


def _fingers_compatible(ext_a: frozenset[str], curl_a: frozenset[str], cnt_a: tuple[int, int],
                        ext_b: frozenset[str], curl_b: frozenset[str],
                        cnt_b: tuple[int, int]) -> bool:
    ext, curl = ext_a | ext_b, curl_a | curl_b
    if ext & curl:
        return False
    lo, hi = max(cnt_a[0], cnt_b[0], len(ext)), min(cnt_a[1], cnt_b[1], 5 - len(curl))
    return lo <= hi


def _ranges_meet(a: tuple[float, float] | None, b: tuple[float, float] | None) -> bool:
    if a is None or b is None:
        return True
    return max(a[0], b[0]) <= min(a[1], b[1])


def _poses_overlap(a: HandPoseSpec | PointingSpec, b: HandPoseSpec | PointingSpec) -> bool:
    """Hand poses and pointing gestures (a finger pattern without count/grab/pinch)."""
    return (_sides_meet(a.hand, b.hand)
            and _fingers_compatible(a.extended, a.curled, getattr(a, "count", None) or (0, 5),
                                    b.extended, b.curled, getattr(b, "count", None) or (0, 5))
            and _ranges_meet(getattr(a, "grab", None), getattr(b, "grab", None))
            and _ranges_meet(getattr(a, "pinch", None), getattr(b, "pinch", None)))


def _swipe_count(s: SwipeSpec) -> tuple[int, int]:
    return (s.fingers, s.fingers) if s.fingers is not None else (0, 5)


def _swipes_overlap(a: SwipeSpec, b: SwipeSpec) -> bool:
    if not _sides_meet(a.hand, b.hand):
        return False
    if not _fingers_compatible(a.extended, frozenset(), _swipe_count(a), b.extended, frozenset(),
                               _swipe_count(b)):
        return False
    cos = sum(x * y for x, y in zip(a.direction, b.direction, strict=True))
    angle = math.acos(max(-1.0, min(1.0, cos)))
    return angle < a.within + b.within


def _pose_swipe_overlap(p: HandPoseSpec | PointingSpec, s: SwipeSpec) -> bool:
    if not _sides_meet(p.hand, s.hand):
        return False
    if p.max_speed is not None and p.max_speed < s.min_speed:
        return False
    return _fingers_compatible(p.extended, p.curled, getattr(p, "count", None) or (0, 5),
                               s.extended, frozenset(), _swipe_count(s))


# canonical standing skeleton facing G +y (person's right = +x, left = -x), 1.75 m, metres
_STANDING: dict[str, tuple[float, float, float]] = {
    "head": (0.0, 0.06, 1.63), "neck": (0.0, 0.0, 1.50), "spine_shoulder": (0.0, 0.0, 1.45),
    "spine_mid": (0.0, 0.0, 1.20), "spine_base": (0.0, 0.0, 0.97),
    "left_shoulder": (-0.19, 0.0, 1.45), "right_shoulder": (0.19, 0.0, 1.45),
    "left_hip": (-0.10, 0.0, 0.95), "right_hip": (0.10, 0.0, 0.95),
    "left_knee": (-0.10, 0.02, 0.52), "right_knee": (0.10, 0.02, 0.52),
    "left_ankle": (-0.10, 0.0, 0.09), "right_ankle": (0.10, 0.0, 0.09),
    "left_foot": (-0.10, 0.12, 0.03), "right_foot": (0.10, 0.12, 0.03),
}
_UPPER_ARM, _FOREARM = 0.29, 0.26
_AZIMUTHS = ("forward", "forward-right", "right", "backward-right", "backward", "backward-left",
             "left", "forward-left")


def _arm_poses() -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
    """(description, upper-arm direction, forearm direction), body frame (right, forward, up)."""
    poses = [("up", (0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
             ("down", (0.0, 0.0, -1.0), (0.0, 0.0, -1.0))]
    for el in range(-75, 90, 15):
        for k, az_name in enumerate(_AZIMUTHS):
            az = math.radians(45.0 * k)
            ce = math.cos(math.radians(el))
            d = (ce * math.sin(az), ce * math.cos(az), math.sin(math.radians(el)))
            poses.append((f"straight {az_name} at {el:+d}° elevation", d, d))
    down, up, fwd = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    poses += [("elbow down, forearm forward", down, fwd), ("elbow down, forearm up", down, up),
              ("elbow forward, forearm up", fwd, up)]
    return poses


def _mirror_words(desc: str) -> str:
    """A right-arm pose description as it reads for the mirrored left arm."""
    return desc.replace("right", "\0").replace("left", "right").replace("\0", "left")


def _place_arm(j: np.ndarray, rows: dict[str, int], mirror: float, upper: tuple, fore: tuple,
               scale: float) -> None:
    """Set one arm's joints in ``j`` from (outward, forward, up) directions, person facing +y."""
    u = np.array([mirror * upper[0], upper[1], upper[2]])
    f = np.array([mirror * fore[0], fore[1], fore[2]])
    el = j[rows["shoulder"]] + _UPPER_ARM * scale * u
    wr = el + _FOREARM * scale * f
    j[rows["elbow"]], j[rows["wrist"]] = el, wr
    for part, extra in (("hand", 0.08), ("hand_tip", 0.17), ("thumb", 0.06)):
        if part in rows:
            j[rows[part]] = wr + extra * scale * f


def _skeleton_frames(layout: str) -> Iterator[tuple[str, BodyFrame]]:
    names = LAYOUTS[layout]
    mapping = CANONICAL_JOINTS[layout]
    inverse = {v: k for k, v in mapping.items()}
    arms = _arm_poses()
    for height in (1.5, 1.95):
        s = height / 1.75
        base = np.empty((len(names), 3))
        for i, n in enumerate(names):
            canon = inverse.get(n)
            pos = _STANDING.get(canon, _STANDING["head"]) if canon else _STANDING["head"]
            base[i] = np.array(pos) * s
        rows = {side: {part: names.index(mapping[f"{side}_{part}"])
                       for part in ("shoulder", "elbow", "wrist", "hand", "hand_tip", "thumb")
                       if f"{side}_{part}" in mapping}
                for side in ("left", "right")}

        for ldesc, lu, lf in arms:
            for rdesc, ru, rf in arms:
                j = base.copy()
                # the pose table is written for the right arm; the left arm is mirrored
                _place_arm(j, rows["left"], -1.0, lu, lf, s)
                _place_arm(j, rows["right"], 1.0, ru, rf, s)
                desc = (f"{height:g} m person, left arm {_mirror_words(ldesc)}, "
                        f"right arm {rdesc}")
                yield desc, BodyFrame(timestamp=0.0, layout=layout, joints=j,
                                      confidence=np.ones(len(names)))


def _posture_overlaps(postures: list[Gesture], layout: str | None) -> list[str]:
    rec = PostureRecognizer([g.spec for g in postures])  # type: ignore[misc]
    n = len(postures)
    found: dict[tuple[int, int], str] = {}
    pairs = n * (n - 1) // 2
    for desc, frame in _skeleton_frames(layout or "coco18"):
        raws = rec.evaluate(frame)
        hits = [i for i, v in enumerate(raws) if v is True]
        if len(hits) < 2:
            continue
        for a in range(len(hits)):
            for b in range(a + 1, len(hits)):
                found.setdefault((hits[a], hits[b]), desc)
        if len(found) == pairs:
            break
    return [_overlap_msg(postures[i], postures[j], f"e.g. {desc}")
            for (i, j), desc in sorted(found.items())]

