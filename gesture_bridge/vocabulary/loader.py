"""Loading one vocabulary file: top-level keys, ``extends:``, defaults, gestures, bindings.

Strict and all-or-nothing: :func:`load_vocabulary` returns a complete
:class:`~.model.Vocabulary` or raises :class:`~.model.VocabularyError` listing every
problem as ``file:line: message``. Each gesture is handed to its kind's parser, found
in the registry :data:`.kinds.KINDS` by its ``kind:``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..frames import CANONICAL_JOINTS, LAYOUTS
from .kinds import KINDS, TIMING_KEYS, Definition, GestureKind, ParseContext
from .kinds.base import hint_for, parse_timing
from .model import Binding, Gesture, Vocabulary, VocabularyError
from .reader import Keys, LocatedError, Node, Reader, parse, read_text
from .templates import validate_template
from .units import did_you_mean

__all__ = ["load_vocabulary", "parse_vocabulary"]

_TOP_KEYS = ("vocabulary", "modality", "layout", "description", "modes", "defaults", "gestures",
             "bindings", "extends")
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def load_vocabulary(path: str | Path) -> Vocabulary:
    """Load and validate one vocabulary file. Raises VocabularyError (or OSError), never half."""
    return _load(path, ())


def parse_vocabulary(text: str, filename: str = "<string>") -> Vocabulary:
    """Parse and validate vocabulary YAML ``text``; ``filename`` names it in messages."""
    return _parse(text, filename, ())


def _load(path: str | Path, chain: tuple[str, ...]) -> Vocabulary:
    try:
        text = read_text(path)
    except LocatedError as e:
        raise VocabularyError([str(p) for p in e.problems]) from None
    return _parse(text, str(path), chain)


def _parse(text: str, filename: str, chain: tuple[str, ...]) -> Vocabulary:
    """``chain``: the files that extend this one, outermost first (``extends:`` cycles)."""
    try:
        doc = parse(text, filename)
    except LocatedError as e:
        raise VocabularyError([str(p) for p in e.problems]) from None
    if doc.root is None:
        raise VocabularyError([f"{filename}:1: empty vocabulary"])
    r = Reader(doc)
    vocab = _Loader(r, chain).load(doc.root)
    if doc.problems or vocab is None:
        raise VocabularyError(r.sorted_errors() or [f"{filename}:1: invalid vocabulary"])
    return vocab


class _Loader:
    def __init__(self, r: Reader, chain: tuple[str, ...] = ()) -> None:
        self.r = r
        self.chain = (*chain, os.path.abspath(r.filename))
        self.ctx = ParseContext(reader=r)
        self.definitions: dict[str, Definition] = {}
        """This file's gestures as their kinds' parsers received them."""

    def load(self, root: Node) -> Vocabulary | None:
        r, ctx = self.r, self.ctx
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
            ctx.modality, ctx.layout = base.modality, base.layout
            if base.layout is not None:
                ctx.joints = frozenset(CANONICAL_JOINTS[base.layout])
        name = r.string(top["vocabulary"][1], "vocabulary") if "vocabulary" in top else None
        description = ""
        if "description" in top:
            description = r.string(top["description"][1], "description") or ""
        if "modality" in top:
            self._modality(top["modality"][1], base)
        if "layout" in top:
            node = top["layout"][1]
            lay = r.scalar(node)
            if lay not in LAYOUTS:
                r.error(node, f"unknown layout {lay!r} (use {', '.join(LAYOUTS)})"
                        + did_you_mean(str(lay), LAYOUTS))
            else:
                ctx.layout = lay
                ctx.joints = frozenset(CANONICAL_JOINTS[lay])
        modes = self._modes(top["modes"][1]) if "modes" in top else ()
        self._defaults(top["defaults"][1] if "defaults" in top else None)
        gestures: dict[str, Gesture] = {}
        defined: dict[str, Node] = {}
        if base is not None:  # inherited gestures; this file's bindings replace the base's
            gestures = dict(base.gestures)
            defined = {name: top["extends"][1] for name in base.gestures}
        if "gestures" in top:
            own, own_defined = self._gestures(top["gestures"][1])
            for gname, knode in own_defined.items():
                if gname in defined:
                    r.error(knode, f"gesture {gname!r} is already defined in "
                                   f"{gestures[gname].where} (extended); rename it")
            gestures.update(own)
            defined.update(own_defined)
        for kind in KINDS.values():
            if kind.check is not None:
                kind.check(r, gestures, self.definitions)
        bindings: dict[str, Binding] = {}
        if "bindings" in top:
            bindings = self._bindings(top["bindings"][1], gestures, defined, modes)
        if r.errors or name is None or ctx.modality is None:
            return None
        extends = (base.sources[0], *base.extends) if base is not None else ()
        return Vocabulary(
            name=name, modalities=(ctx.modality,), gestures=MappingProxyType(gestures),
            bindings=MappingProxyType(bindings), modes=modes, layout=ctx.layout,
            sources=(r.filename,), description=description, extends=extends)

    # -- sections

    def _modality(self, node: Node, base: Vocabulary | None) -> None:
        m = self.r.scalar(node)
        if m not in ("body", "hand"):
            self.r.error(node, f"modality must be body or hand, got {m!r}")
        elif base is not None and m != base.modality:
            self.r.error(node, f"modality {m} differs from the {base.modality} vocabulary it "
                               f"extends ({base.sources[0]})")
        else:
            self.ctx.modality = m

    def _extends(self, node: Node) -> Vocabulary | None:
        """The vocabulary named by ``extends:`` (a path relative to this file)."""
        r = self.r
        name = r.string(node, "extends")
        if name is None:
            return None
        path = Path(r.filename).parent / name
        try:
            if os.path.abspath(path) in self.chain:
                r.error(node, f"extends {name}: {path} extends this file (a cycle)")
                return None
            return _load(path, self.chain)
        except VocabularyError as e:
            r.error(node, f"extends {name}: it has {len(e.errors)} error(s), first: {e.errors[0]}")
        except (OSError, ValueError) as e:  # ValueError: a NUL byte in the name
            why = getattr(e, "strerror", None) or e
            r.error(node, f"extends {name}: cannot read {path} ({why})")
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

    def _defaults(self, node: Node | None) -> None:
        """The file's default timing and each kind's defaults (from ``defaults:``, if given)."""
        r, ctx = self.r, self.ctx
        m: Keys | None = {}
        if node is not None:
            m = r.mapping(node, "defaults")
            if m is not None:
                r.keys(m, TIMING_KEYS + tuple(k for kind in KINDS.values() if kind.defaults
                                              for k in kind.defaults.keys), "defaults")
                ctx.timing = parse_timing(r, m, ctx.timing)
        for kind in KINDS.values():
            if kind.defaults is not None:
                ctx.defaults[kind.name] = kind.defaults.parse(r, m or {})

    def _gestures(self, node: Node) -> tuple[dict[str, Gesture], dict[str, Node]]:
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
            g = self._gesture(name, knode, vnode)
            if g is not None:
                out[name] = g
        return out, {name: knode for name, (knode, _) in m.items()}

    def _gesture(self, name: str, knode: Node, vnode: Node) -> Gesture | None:
        r, ctx = self.r, self.ctx
        what = f"gesture {name!r}"
        m = r.mapping(vnode, what)
        if m is None:
            return None
        if "kind" not in m:
            r.error(knode, f"{what} has no kind (one of {', '.join(KINDS)})")
            return None
        kind_node = m["kind"][1]
        kind_name = r.scalar(kind_node)
        kind: GestureKind[Any] | None = KINDS.get(kind_name) if isinstance(kind_name, str) \
            else None
        if kind is None:
            r.error(kind_node, f"unknown gesture kind {kind_name!r}"
                    + did_you_mean(str(kind_name), KINDS) + f" (kinds: {', '.join(KINDS)})")
            return None
        r.keys(m, kind.allowed_keys(), what, hint_for(kind, m))
        if ctx.modality is not None and kind.modality != ctx.modality:
            r.error(kind_node, f"kind {kind.name!r} is a {kind.modality} gesture, but this "
                               f"vocabulary's modality is {ctx.modality}")
        stop = False
        if "stop" in m:
            stop = bool(r.boolean(m["stop"][1], "stop"))
        description = ""
        if "description" in m:
            description = r.string(m["description"][1], "description") or ""
        d = Definition(name=name, node=knode, keys=m, stop=stop,
                       timing=parse_timing(r, m, ctx.timing) if kind.timed else None,
                       defaults=ctx.defaults.get(kind.name))
        self.definitions[name] = d
        try:
            spec = kind.parse(ctx, d)
        except ValueError as e:  # a spec's own check the parser did not anticipate
            r.error(knode, f"{what}: {e}")
            return None
        if spec is None:
            return None
        return Gesture(name=name, kind=kind.name, modality=kind.modality, spec=spec,
                       where=r.where(knode), description=description)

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
                        + did_you_mean(name, defined))
                continue
            g = gestures.get(name)
            if g is None:  # the gesture itself is in error (reported); still check the template
                if r.is_mapping(vnode):
                    for _, mv in (r.mapping(vnode, f"the binding of {name!r}") or {}).values():
                        self._template(name, mv)
                else:
                    self._template(name, vnode)
                continue
            where = r.where(knode)
            if r.is_mapping(vnode):
                b = self._per_mode(name, g, vnode, modes, where)
                if b is not None:
                    out[name] = b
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

    def _per_mode(self, name: str, g: Gesture, vnode: Node, modes: tuple[str, ...],
                  where: str) -> Binding | None:
        r = self.r
        if not modes:
            r.error(vnode, f"per-mode binding of {name!r} but the vocabulary declares no "
                           "modes (add modes: [...])")
            return None
        mm = r.mapping(vnode, f"the binding of {name!r}")
        if mm is None:
            return None
        per: dict[str, str | None] = {}
        for mode, (mk, mv) in mm.items():
            if mode not in modes:
                r.error(mk, f"unknown mode {mode!r} in the binding of {name!r}"
                        + did_you_mean(mode, modes) + f" (modes: {', '.join(modes)})")
                continue
            per[mode] = self._template(name, mv)
        if g.stop:
            missing = [md for md in modes if per.get(md) is None]
            if missing:
                r.error(vnode, f"stop gesture {name!r} must send a command in every mode "
                               f"(none in: {', '.join(missing)})")
        return Binding(name, None, MappingProxyType(per), where)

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
