"""The loaded vocabulary: :class:`Vocabulary`, its :class:`Gesture` and :class:`Binding` values.

Immutable values the loader returns and the controller reads; recognizers are
built from them through the kind registry (:data:`.kinds.KINDS`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from gesture_bridge.errors import GestureBridgeError

from ..recognizers import GestureRecognizer, HandPoseSpec, Recognizer, SequenceRule
from .kinds import KINDS, GestureSpec
from .kinds.hand_pose import changed_fingers

__all__ = ["Binding", "Gesture", "Vocabulary", "VocabularyError", "changed_fingers"]


class VocabularyError(GestureBridgeError):
    """A vocabulary that cannot be loaded; ``errors`` holds one ``file:line: message`` each."""

    def __init__(self, errors: Sequence[str]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


@dataclass(frozen=True, slots=True)
class Gesture:
    """One gesture of a vocabulary: its recognizer spec and where it was defined."""

    name: str
    kind: str
    """A name of :data:`~gesture_bridge.vocabulary.kinds.KINDS`."""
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
    extends: tuple[str, ...] = ()
    """The files whose gestures this one took through ``extends:`` (its base, the base's
    base ...), as the loader opened them: :func:`~.merge.merge` loads such a base given
    beside it only once."""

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
        """Fresh recognizer instances: one per gesture kind present, in registry order."""
        by_kind: dict[str, list[Any]] = {}
        for g in self.gestures.values():
            by_kind.setdefault(g.kind, []).append(g.spec)
        return [kind.recognizer(by_kind[name]) for name, kind in KINDS.items()
                if name in by_kind]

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
