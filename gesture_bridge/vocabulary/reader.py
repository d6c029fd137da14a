"""The vocabulary's wording over :mod:`located_yaml`: accessors that collect, not raise.

:mod:`located_yaml` parses the text once and gives every node its file and line;
:class:`Reader` walks those nodes for the loader and the kinds' parsers, turning each
problem into a ``file:line: message`` recorded in the document (a bad YAML value such
as ``!!int abc`` too) and going on, so that one load reports every problem; the loader
raises them together, in line order, as one
:class:`~gesture_bridge.vocabulary.model.VocabularyError`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import located_yaml
from located_yaml import Document, LocatedError, Node

from .units import QuantityError, did_you_mean, fmt, parse_quantity

__all__ = ["MISSING", "Keys", "LocatedError", "Node", "Reader", "parse", "read_text"]

read_text = located_yaml.read_text
"""The file as UTF-8 text (a byte that is not UTF-8: LocatedError at its line)."""
parse = located_yaml.parse
"""The :class:`located_yaml.Document` of a text (a syntax error: LocatedError)."""


class _Missing:
    def __repr__(self) -> str:
        return "<no value>"


MISSING: Any = _Missing()
"""What :meth:`Reader.scalar` returns for a node that is no scalar or does not construct."""
Keys = dict[str, tuple[Node, Node]]
"""A mapping's entries: key → (key node, value node)."""


def _finite(v: float) -> bool:
    try:
        return math.isfinite(v)
    except OverflowError:  # an int too large for a float
        return False


class Reader:
    """Walks the nodes of one :class:`located_yaml.Document`, recording every problem."""

    def __init__(self, doc: Document) -> None:
        self.doc = doc
        self.filename = doc.file
        self._bad: set[int] = set()
        """The YAML nodes whose value did not construct (reported once, by :meth:`scalar`)."""

    @property
    def errors(self) -> list[str]:
        """Every problem recorded so far, ``file:line: message``, in the order found."""
        return [str(p) for p in self.doc.problems]

    def sorted_errors(self) -> list[str]:
        """Every problem, in line order, without repeats."""
        return [str(p) for p in LocatedError(self.doc.problems).problems]

    def where(self, node: Node) -> str:
        return node.where

    def error(self, node: Node, msg: str) -> None:
        """Record ``file:line: msg`` at ``node``; nothing more about a node whose bad YAML
        value :meth:`scalar` already reported."""
        if id(node.node) not in self._bad:
            self.doc.report(node.line, msg)

    def scalar(self, node: Node) -> Any:
        """The value of a scalar node; MISSING for a list or mapping, or (recorded) for a
        value that does not construct (``!!int abc``)."""
        if not node.is_scalar:
            return MISSING
        try:
            return node.value()
        except LocatedError as e:
            if id(node.node) not in self._bad:
                self._bad.add(id(node.node))
                self.doc.problems.extend(e.problems)
            return MISSING

    def failed(self, node: Node, v: Any) -> bool:
        """``v`` (from :meth:`scalar`) is the bad value of a scalar, already reported."""
        return v is MISSING and id(node.node) in self._bad

    def mapping(self, node: Node, what: str, dup: str = "key {key!r} given twice in {what}"
                ) -> Keys | None:
        """Key → (key node, value node); None (and an error) if not a mapping."""
        if not node.is_mapping:
            self.error(node, f"{what} must be a mapping")
            return None
        out: Keys = {}
        for k, v in node.node.value:
            knode = Node(self.doc, k, node.path)
            key = self.scalar(knode)
            if not isinstance(key, str):
                if not self.failed(knode, key):
                    self.error(knode, f"keys of {what} must be names, got {key!r}"
                               if key is not MISSING else f"keys of {what} must be names")
                continue
            if key in out:
                self.error(knode, dup.format(key=key, what=what)
                           + f" (first at {self.where(out[key][0])})")
                continue
            out[key] = (knode, Node(self.doc, v, (*node.path, key)))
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
            if not self.failed(node, v):
                self.error(node, f"{what} must be a non-empty string")
            return None
        return v

    def boolean(self, node: Node, what: str) -> bool | None:
        v = self.scalar(node)
        if not isinstance(v, bool):
            if not self.failed(node, v):
                self.error(node, f"{what} must be true or false")
            return None
        return v

    def items(self, node: Node) -> list[Node]:
        """The items of a list node ([] for anything else), without an error."""
        if not node.is_sequence:
            return []
        return [Node(self.doc, n, (*node.path, i)) for i, n in enumerate(node.node.value)]

    def sequence(self, node: Node, what: str) -> list[Node] | None:
        if not node.is_sequence:
            self.error(node, f"{what} must be a list")
            return None
        return self.items(node)

    def is_sequence(self, node: Node) -> bool:
        return node.is_sequence

    def is_mapping(self, node: Node) -> bool:
        return node.is_mapping

    def quantity_value(self, node: Node, quantity: str) -> tuple[float, str] | None:
        """:func:`parse_quantity` of a node (a list or mapping reads as None: a
        QuantityError); None when its bad YAML value was already reported."""
        v = self.scalar(node) if node.is_scalar else None
        if self.failed(node, v):
            return None
        return parse_quantity(v, quantity)

    def quantity(self, node: Node, quantity: str, what: str, lo: float, hi: float, *,
                 lo_open: bool = False) -> float | None:
        try:
            q = self.quantity_value(node, quantity)
        except QuantityError as e:
            self.error(node, f"{e}, in {what}")
            return None
        if q is None:
            return None
        v = q[0]
        if v < lo or v > hi or (lo_open and v == lo):
            b = "(" if lo_open else "["
            self.error(node, f"{what} {self.scalar(node)} is out of range "
                             f"{b}{fmt(lo, quantity)}, {fmt(hi, quantity)}]")
            return None
        return v

    def number(self, node: Node, what: str, lo: float, hi: float) -> float | None:
        v = self.scalar(node)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
            if not self.failed(node, v):
                self.error(node, f"{what} must be a number in [{lo:g}, {hi:g}]")
            return None
        if not lo <= v <= hi:
            self.error(node, f"{what} {v:g} is out of range [{lo:g}, {hi:g}]")
            return None
        return float(v)
