"""The vocabulary's YAML reader: a composed node tree walked with ``file:line`` errors.

:class:`Reader` turns nodes into values and collects every problem as
``file:line: message`` instead of stopping at the first; the loader raises them
together as one :class:`~gesture_bridge.vocabulary.model.VocabularyError`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from typing import Any

import yaml

from .units import QuantityError, did_you_mean, fmt, parse_quantity

__all__ = ["MISSING", "Node", "Reader", "by_line", "compose"]

MISSING: Any = object()
"""What :meth:`Reader.scalar` returns for a node that is no scalar or does not construct."""
Node = yaml.Node
Keys = dict[str, tuple[Node, Node]]
"""A mapping's entries: key → (key node, value node)."""


def compose(text: str, filename: str) -> tuple[Node | None, list[str]]:
    """The node tree of ``text`` (None when empty), or the syntax error as ``file:line``."""
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader), []
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else 1
        return None, [f"{filename}:{line}: YAML syntax error: {e.problem}"]
    except yaml.YAMLError as e:
        return None, [f"{filename}:1: YAML error: {e}"]


def by_line(errors: list[str]) -> list[str]:
    """Errors of one file in line order (stable for errors on the same line)."""
    def line(e: str) -> int:
        m = re.match(r"^.*?:(\d+): ", e)
        return int(m.group(1)) if m else 0
    return sorted(errors, key=line)


class Reader:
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
            return MISSING
        try:
            return self._ctor.construct_object(node, deep=True)
        except yaml.YAMLError as e:
            self.error(node, f"bad value: {getattr(e, 'problem', e)}")
            return MISSING

    def mapping(self, node: Node, what: str, dup: str = "key {key!r} given twice in {what}"
                ) -> Keys | None:
        """Key → (key node, value node); None (and an error) if not a mapping."""
        if not isinstance(node, yaml.MappingNode):
            self.error(node, f"{what} must be a mapping")
            return None
        out: Keys = {}
        for knode, vnode in node.value:
            key = self.scalar(knode)
            if not isinstance(key, str):
                self.error(knode, f"keys of {what} must be names, got {key!r}"
                           if key is not MISSING else f"keys of {what} must be names")
                continue
            if key in out:
                self.error(knode, dup.format(key=key, what=what)
                           + f" (first at {self.where(out[key][0])})")
                continue
            out[key] = (knode, vnode)
        return out

    def keys(self, m: Keys, allowed: Iterable[str], what: str, hint: str = "") -> None:
        allowed = list(allowed)
        for key, (knode, _) in m.items():
            if key not in allowed:
                self.error(knode, f"unknown key {key!r} in {what}{did_you_mean(key, allowed)}"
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

    def is_sequence(self, node: Node) -> bool:
        return isinstance(node, yaml.SequenceNode)

    def is_mapping(self, node: Node) -> bool:
        return isinstance(node, yaml.MappingNode)

    def quantity_value(self, node: Node, quantity: str) -> tuple[float, str]:
        """:func:`parse_quantity` of a node (a non-scalar reads as None: a QuantityError)."""
        return parse_quantity(self.scalar(node) if isinstance(node, yaml.ScalarNode) else None,
                              quantity)

    def quantity(self, node: Node, quantity: str, what: str, lo: float, hi: float, *,
                 lo_open: bool = False) -> float | None:
        try:
            v, _ = self.quantity_value(node, quantity)
        except QuantityError as e:
            self.error(node, f"{e}, in {what}")
            return None
        if v < lo or v > hi or (lo_open and v == lo):
            b = "(" if lo_open else "["
            self.error(node, f"{what} {self.scalar(node)} is out of range "
                             f"{b}{fmt(lo, quantity)}, {fmt(hi, quantity)}]")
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
