"""Merging vocabularies loaded together (e.g. body + hand) into one.

A base given beside a vocabulary that extends it is taken once (through the
extension, whose bindings replace the base's), and so is a file given twice; two
different definitions of one gesture name are an error naming both files and lines.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import MappingProxyType

from .model import Binding, Gesture, Vocabulary, VocabularyError

__all__ = ["distinct", "merge"]


def _file(path: str) -> str:
    return os.path.normcase(os.path.abspath(path))


def _same(a: Vocabulary, b: Vocabulary) -> bool:
    """One file loaded twice: same sources, same gestures and bindings."""
    return ([_file(s) for s in a.sources] == [_file(s) for s in b.sources]
            and a.modes == b.modes and a.layout == b.layout
            and list(a.gestures.items()) == list(b.gestures.items())
            and list(a.bindings.items()) == list(b.bindings.items()))


def distinct(vocabularies: Sequence[Vocabulary]) -> list[Vocabulary]:
    """``vocabularies`` without the ones another of them already holds, in order.

    Dropped: a one-file vocabulary that another one extends (directly or through its
    base: its gestures came in through ``extends:``, re-bound by the extension), and a
    repeat of an earlier one (the same file given twice).
    """
    extended = {_file(p) for v in vocabularies for p in v.extends}
    out: list[Vocabulary] = []
    for v in vocabularies:
        if len(v.sources) == 1 and _file(v.sources[0]) in extended:
            continue
        if any(_same(v, kept) for kept in out):
            continue
        out.append(v)
    return out


def merge(vocabularies: Sequence[Vocabulary]) -> Vocabulary:
    """One vocabulary holding all of ``vocabularies`` (e.g. body + hand).

    Each is taken once (see :func:`distinct`). Gesture names must be unique across
    them (VocabularyError naming both definitions); modes are the union in order of
    first appearance; a stop gesture must still send a command in every mode of the
    merged vocabulary. Two body vocabularies declaring different skeleton layouts
    cannot merge.
    """
    if not vocabularies:
        raise ValueError("nothing to merge")
    vocabularies = distinct(vocabularies)
    if len(vocabularies) == 1:
        return vocabularies[0]
    errors: list[str] = []
    gestures: dict[str, Gesture] = {}
    bindings: dict[str, Binding] = {}
    came_from: dict[str, Vocabulary] = {}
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
                errors.append(_twice(name, g, v, gestures[name], came_from[name]))
                continue
            gestures[name] = g
            bindings[name] = v.bindings[name]
            came_from[name] = v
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
        sources=tuple(s for v in vocabularies for s in v.sources),
        extends=tuple(dict.fromkeys(p for v in vocabularies for p in v.extends)))


def _twice(name: str, g: Gesture, v: Vocabulary, first: Gesture, first_v: Vocabulary) -> str:
    """The error for gesture ``name`` of ``v`` already taken from ``first_v``."""
    if g.where == first.where:  # one definition reached twice: two files extend its file
        return (f"{g.where}: gesture {name!r} comes twice, through {', '.join(v.sources)} "
                f"and through {', '.join(first_v.sources)} (both extend its file; load one)")
    return f"{g.where}: gesture {name!r} is defined twice: here and at {first.where}"
