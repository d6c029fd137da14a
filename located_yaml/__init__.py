"""YAML read once, every node with its file and line; typed accessors; every error located.

The one reader of the project's YAML files (robot configs, vocabularies, cells, programs,
performer scripts, calibrations). Both sides of the wire may import it: it needs only the
standard library and PyYAML and imports nothing of the project.

A loader parses the text once, walks the nodes with typed accessors, and turns the
:class:`LocatedError` it ends with into its own exception type::

    import located_yaml as ly

    def load_thing(path):
        try:
            doc = ly.parse(ly.read_text(path), str(path))   # syntax errors: LocatedError
            if doc.root is None:
                raise ThingError(f"{path}:1: empty file")
            return doc.run(_build, doc.root)                 # every problem, in line order
        except ly.LocatedError as e:
            raise ThingError([str(p) for p in e.problems]) from None

    def _build(top: ly.Node) -> Thing:
        f = top.fields("the thing", required=("name",), optional=("size", "parts"))
        name = f["name"].string()                             # raises LocatedError
        size = f["size"].number(low=0.0, unit="m") if "size" in f else 1.0
        parts = [top.doc.attempt(_part, n) for n in f["parts"].sequence()]  # collects
        ...

API (stable):

- :func:`read_text` (path) → str: the file as UTF-8; a byte that is not UTF-8 is a
  :class:`LocatedError` at its line; :class:`OSError` passes through (loaders word it).
- :func:`parse` (text, file, syntax=...) → :class:`Document`: composes the text once
  (libyaml when available). A syntax or reader error raises :class:`LocatedError`
  ``file:line: <syntax>: <problem>``; ``syntax`` is the loader's wording (default
  ``"YAML syntax error"``).
- :class:`Document`: ``file``; ``root`` (a :class:`Node`, None for an empty document);
  ``problems`` (recorded so far); ``lines`` (the line of every node visited, by key path:
  ``("arms", "left", "joints", 0)``); ``report(line, message)`` records a problem;
  ``attempt(fn, *args, **kw)`` calls ``fn`` and returns its result, or records the
  :class:`LocatedError` it raised and returns None (collect every error: one attempt per
  independent item); ``run(fn, *args, **kw)`` calls ``fn`` and then raises one
  :class:`LocatedError` with every problem recorded or raised, in line order, or returns
  ``fn``'s result.
- :class:`Node`: a composed YAML node. ``doc``, ``node`` (the :class:`yaml.Node`), ``path``,
  ``file``, ``line`` (1-based), ``where`` (``"file:line"``), ``dotted`` (``arms.left.
  joints[2]``, the default ``what`` of every message), ``kind`` (``"a mapping"``, ``"a
  list"`` or the scalar as written, for messages), ``is_mapping`` / ``is_sequence`` /
  ``is_scalar`` / ``is_null``. ``error(message, key=None)`` → a :class:`LocatedError` at
  the node (or at the line of its key ``key``) to raise; ``report(message, key=None)``
  records it instead.

  Accessors raise :class:`LocatedError` ``file:line: <what>: <what is wrong>`` (``what``
  defaults to ``dotted``):

  - ``value(what)``: the node as plain Python data (safe YAML types only). Constructor
    errors (``!!int abc``, ``!!float x``, ``!!bool maybe``, an unknown tag ``!foo``,
    ``!!python/...``) are located errors, never a bare ValueError.
  - ``mapping(what, duplicate=...)`` → ``dict[str, Node]``: keys must be strings; a
    non-string or duplicate key is *recorded* (``duplicate`` is the message template, with
    ``{key}`` and ``{what}``; `` (first on line N)`` is appended) and skipped, the rest of
    the mapping is returned. A tag other than the plain mapping's is an error.
  - ``fields(what, required=(), optional=())`` → ``dict[str, Node]``: the mapping, where an
    unknown key is recorded (with a did-you-mean and the allowed keys) and skipped, and
    missing required keys raise (all of them at once); when keys are both missing and
    unknown, the unknown ones (most likely the missing ones misspelt) raise instead.
  - ``key_line(key)``, ``key_error(key, message)``: locate a message at a key.
  - ``sequence(what)`` → ``list[Node]``.
  - ``string(what)`` (a non-empty str), ``text(what)`` (any scalar as written, non-empty,
    its tag checked), ``boolean(what)``, ``integer(what, low=, high=)``,
    ``number(what, low=, high=, low_open=, unit=)`` (finite, int or float, as float),
    ``numbers(n, what)`` (a list of ``n`` numbers, as a tuple of floats).
- :class:`Problem` (``file``, ``line``, ``message``; ``str()`` is ``file:line: message``)
  and :class:`LocatedError` (``problems``, in line order; ``str()`` one per line).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

__all__ = ["Document", "LocatedError", "Node", "Problem", "parse", "read_text"]

T = TypeVar("T")

_BASE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_BASE_LOADER):  # type: ignore[misc,valid-type]
    """The safe loader, remembering the tag of each plain scalar it resolved (the implicit
    resolvers' regular expressions are most of composing; the safe loader has no path
    resolvers, so the tag depends on the text alone)."""

    _tags: dict[tuple[str, tuple[bool, bool]], str] = {}

    def resolve(self, kind: type, value: Any, implicit: Any) -> str:
        if kind is not yaml.ScalarNode:
            return super().resolve(kind, value, implicit)
        key = (value, implicit)
        tag = self._tags.get(key)
        if tag is None:
            if len(self._tags) > 50_000:
                self._tags.clear()
            tag = self._tags[key] = super().resolve(kind, value, implicit)
        return tag


_LOADER = _Loader
_TAG = "tag:yaml.org,2002:"
_MAP_TAG = _TAG + "map"
_SEQ_TAG = _TAG + "seq"
_NULL_TAG = _TAG + "null"
_STR_TAG = _TAG + "str"
_CONSTRUCT_ERRORS = (yaml.YAMLError, ValueError, TypeError, KeyError, AttributeError,
                     IndexError, OverflowError, RecursionError)
"""What PyYAML's safe constructors raise on a bad value: ``int('abc')`` is a ValueError,
``!!bool maybe`` a KeyError, ``!!timestamp x`` an AttributeError."""
_SCALAR_CONSTRUCTORS = {
    _TAG + name: yaml.constructor.SafeConstructor.yaml_constructors[_TAG + name]
    for name in ("null", "bool", "int", "float", "binary", "timestamp", "str")}
"""The safe constructors of scalar tags, which return their value (no generator)."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a file, at a line (1-based; None when no line applies)."""

    file: str
    line: int | None
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: {self.message}"


class LocatedError(ValueError):
    """One or more :class:`Problem` s, in line order; ``str()`` gives one per line."""

    def __init__(self, problems: Iterable[Problem]) -> None:
        self.problems: tuple[Problem, ...] = _by_line(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


def _by_line(problems: Iterable[Problem]) -> tuple[Problem, ...]:
    """Problems without repeats, in line order (stable for one line)."""
    unique = list(dict.fromkeys(problems))
    return tuple(sorted(unique, key=lambda p: p.line if p.line is not None else 0))


def _short_tag(tag: str) -> str:
    return "!!" + tag[len(_TAG):] if tag.startswith(_TAG) else tag


# --- reading and parsing -------------------------------------------------------------------

def read_text(path: str | Path) -> str:
    """The file at ``path`` as UTF-8 text. A byte sequence that is not UTF-8 raises
    :class:`LocatedError` at its line; :class:`OSError` (missing, unreadable) passes through."""
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise LocatedError([Problem(str(path), line, f"not UTF-8 text: {e.reason} "
                                                     f"(byte {data[e.start]:#04x})")]) from None


def parse(text: str, file: str, *, syntax: str = "YAML syntax error") -> Document:
    """Compose ``text`` (one YAML document) read from ``file``; see the module docstring."""
    try:
        root = yaml.compose(text, Loader=_LOADER)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else 1
        detail = e.problem or e.context or str(e)
        raise LocatedError([Problem(file, line, f"{syntax}: {detail}")]) from None
    except yaml.reader.ReaderError as e:
        line = text.count("\n", 0, max(0, e.position)) + 1
        raise LocatedError([Problem(file, line, f"{syntax}: {e.reason} "
                                                f"(character {e.character!r})")]) from None
    except yaml.YAMLError as e:
        raise LocatedError([Problem(file, 1, f"{syntax}: {e}")]) from None
    return Document(file, root)


class Document:
    """One parsed file: its root node and the problems found while reading it."""

    def __init__(self, file: str, root: yaml.Node | None) -> None:
        self.file = file
        self.problems: list[Problem] = []
        self.lines: dict[tuple[str | int, ...], int] = {}
        self._ctor = yaml.constructor.SafeConstructor()
        self.root: Node | None = Node(self, root, ()) if root is not None else None

    def report(self, line: int | None, message: str) -> None:
        """Record a problem at ``line`` and go on."""
        self.problems.append(Problem(self.file, line, message))

    def attempt(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T | None:
        """``fn(*args, **kwargs)``, or None after recording the LocatedError it raised."""
        try:
            return fn(*args, **kwargs)
        except LocatedError as e:
            self.problems.extend(e.problems)
            return None

    def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``fn(*args, **kwargs)``; then one LocatedError with every problem recorded or
        raised, in line order, if there is any."""
        try:
            result = fn(*args, **kwargs)
        except LocatedError as e:
            raise LocatedError([*self.problems, *e.problems]) from None
        if self.problems:
            raise LocatedError(self.problems)
        return result


# --- nodes -----------------------------------------------------------------------------------

class Node:
    """A composed YAML node with its document, key path and typed accessors."""

    __slots__ = ("doc", "node", "path")

    def __init__(self, doc: Document, node: yaml.Node, path: tuple[str | int, ...]) -> None:
        self.doc = doc
        self.node = node
        self.path = path
        doc.lines.setdefault(path, node.start_mark.line + 1)

    def __repr__(self) -> str:
        return f"<Node {self.dotted} at {self.where}>"

    # -- where
    @property
    def file(self) -> str:
        return self.doc.file

    @property
    def line(self) -> int:
        return self.node.start_mark.line + 1

    @property
    def where(self) -> str:
        return f"{self.doc.file}:{self.line}"

    @property
    def dotted(self) -> str:
        out = ""
        for p in self.path:
            out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
        return out or "<top level>"

    @property
    def kind(self) -> str:
        if isinstance(self.node, yaml.MappingNode):
            return "a mapping"
        if isinstance(self.node, yaml.SequenceNode):
            return "a list"
        return repr(self.node.value)

    @property
    def is_mapping(self) -> bool:
        return isinstance(self.node, yaml.MappingNode)

    @property
    def is_sequence(self) -> bool:
        return isinstance(self.node, yaml.SequenceNode)

    @property
    def is_scalar(self) -> bool:
        return isinstance(self.node, yaml.ScalarNode)

    @property
    def is_null(self) -> bool:
        return isinstance(self.node, yaml.ScalarNode) and self.node.tag == _NULL_TAG

    def key_line(self, key: str) -> int | None:
        """Line of ``key`` in this mapping (None if it is not there)."""
        if isinstance(self.node, yaml.MappingNode):
            for key_node, _ in self.node.value:
                if isinstance(key_node, yaml.ScalarNode) and key_node.value == key:
                    return key_node.start_mark.line + 1
        return None

    def error(self, message: str, *, key: str | None = None) -> LocatedError:
        """A LocatedError at this node, or at the line of its key ``key``, to raise."""
        line = (self.key_line(key) if key is not None else None) or self.line
        return LocatedError([Problem(self.doc.file, line, message)])

    def key_error(self, key: str, message: str) -> LocatedError:
        """A LocatedError at the line of ``key`` in this mapping."""
        return self.error(message, key=key)

    def report(self, message: str, *, key: str | None = None) -> None:
        """Record ``error(message, key=key)`` in the document and go on."""
        self.doc.problems.extend(self.error(message, key=key).problems)

    def _child(self, node: yaml.Node, key: str | int) -> Node:
        return Node(self.doc, node, (*self.path, key))

    # -- values
    def value(self, what: str | None = None) -> Any:
        """The node as plain Python data (safe YAML types); a bad value is a LocatedError."""
        try:
            node = self.node
            if isinstance(node, yaml.ScalarNode):  # the common case, without the bookkeeping
                construct = _SCALAR_CONSTRUCTORS.get(node.tag)
                if construct is not None:
                    return construct(self.doc._ctor, node)
            try:
                return self.doc._ctor.construct_object(node, deep=True)
            finally:
                self._reset()
        except _CONSTRUCT_ERRORS as e:
            bad, err = self._culprit(self.node, e)
            mark = getattr(err, "problem_mark", None)
            line = mark.line + 1 if mark is not None else bad.start_mark.line + 1
            tag = _short_tag(bad.tag)
            detail = getattr(err, "problem", None) or (
                str(err) if isinstance(err, ValueError) else f"not a valid {tag}")
            raw = f"{bad.value!r} " if isinstance(bad, yaml.ScalarNode) else ""
            raise LocatedError([Problem(
                self.doc.file, line, f"{what or self.dotted}: bad {tag} value {raw}({detail})"
            )]) from None

    def _reset(self) -> None:
        self.doc._ctor.constructed_objects.clear()
        self.doc._ctor.recursive_objects.clear()

    def _culprit(self, node: yaml.Node, err: Exception) -> tuple[yaml.Node, Exception]:
        """The first scalar under ``node`` that does not construct (and its error), so that
        a bad value deep in a list is reported at its own line; else ``node`` itself."""
        stack, seen = [node], set()
        while stack:
            n = stack.pop()
            if id(n) in seen:
                continue
            seen.add(id(n))
            if isinstance(n, yaml.ScalarNode):
                self._reset()
                try:
                    self.doc._ctor.construct_object(n, deep=True)
                except _CONSTRUCT_ERRORS as e:
                    return n, e
            elif isinstance(n, yaml.SequenceNode):
                stack.extend(reversed(n.value))
            elif isinstance(n, yaml.MappingNode):
                stack.extend(x for pair in reversed(n.value) for x in reversed(pair))
        return node, err

    def _scalar(self, what: str | None) -> Any:
        """The value of a scalar node; None (no error) for a mapping or a list."""
        return self.value(what) if isinstance(self.node, yaml.ScalarNode) else None

    def _tagged(self, tag: str, what: str | None) -> None:
        if self.node.tag != tag:
            raise self.error(f"{what or self.dotted}: unsupported YAML tag "
                             f"{_short_tag(self.node.tag)}")

    # -- containers
    def mapping(self, what: str | None = None, *,
                duplicate: str = "{what}: duplicate key {key!r}") -> dict[str, Node]:
        """Key → value node. A non-string or repeated key is recorded and skipped."""
        if not isinstance(self.node, yaml.MappingNode):
            raise self.error(f"{what or self.dotted}: expected a mapping, got {self.kind}")
        self._tagged(_MAP_TAG, what)
        out: dict[str, Node] = {}
        key_lines: dict[str, int] = {}
        for key_node, value_node in self.node.value:
            line = key_node.start_mark.line + 1
            if not isinstance(key_node, yaml.ScalarNode):
                self.doc.report(line, f"{what or self.dotted}: keys must be strings, got a "
                                      f"{'mapping' if key_node.id == 'mapping' else 'list'}")
                continue
            if key_node.tag == _STR_TAG:
                key = key_node.value
            else:
                try:
                    key = Node(self.doc, key_node, self.path).value(what)
                except LocatedError as e:
                    self.doc.problems.extend(e.problems)
                    continue
            if not isinstance(key, str):
                self.doc.report(line, f"{what or self.dotted}: keys must be strings, "
                                      f"got {key_node.value!r}")
                continue
            if key in out:
                self.doc.report(line, duplicate.format(key=key, what=what or self.dotted)
                                + f" (first on line {key_lines[key]})")
                continue
            key_lines[key] = line
            out[key] = self._child(value_node, key)
        return out

    def fields(self, what: str | None = None, *, required: Iterable[str] = (),
               optional: Iterable[str] = ()) -> dict[str, Node]:
        """The mapping holding every ``required`` key. An unknown key is recorded and
        skipped; missing keys raise, or, if there are unknown keys too (most likely the
        missing ones misspelt), the unknown keys raise in their place."""
        items = self.mapping(what)
        required = list(required)
        allowed = {*required, *optional}
        unknown: list[Problem] = []
        for key in list(items):
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                unknown += self.error(f"{what or self.dotted}: unknown key {key!r}{hint} "
                                      f"(allowed: {', '.join(sorted(allowed))})",
                                      key=key).problems
                del items[key]
        missing = [k for k in required if k not in items]
        if missing:
            raise LocatedError(unknown or [
                Problem(self.doc.file, self.line, f"{what or self.dotted}: missing key {k!r}")
                for k in missing])
        self.doc.problems.extend(unknown)
        return items

    def sequence(self, what: str | None = None) -> list[Node]:
        if not isinstance(self.node, yaml.SequenceNode):
            raise self.error(f"{what or self.dotted}: expected a list, got {self.kind}")
        self._tagged(_SEQ_TAG, what)
        return [self._child(n, i) for i, n in enumerate(self.node.value)]

    # -- scalars
    def string(self, what: str | None = None) -> str:
        """A non-empty string."""
        value = self._scalar(what)
        if not isinstance(value, str) or not value:
            raise self.error(f"{what or self.dotted}: expected a non-empty string, "
                             f"got {self.kind}")
        return value

    def text(self, what: str | None = None) -> str:
        """Any scalar as written (``2024`` is ``"2024"``), non-empty; its tag is checked."""
        if isinstance(self.node, yaml.ScalarNode):
            self.value(what)
        if not isinstance(self.node, yaml.ScalarNode) or self.node.value == "":
            raise self.error(f"{what or self.dotted}: expected a non-empty string, "
                             f"got {self.kind}")
        return str(self.node.value)

    def boolean(self, what: str | None = None) -> bool:
        value = self._scalar(what)
        if not isinstance(value, bool):
            raise self.error(f"{what or self.dotted}: expected true or false, got {self.kind}")
        return value

    def integer(self, what: str | None = None, *, low: int | None = None,
                high: int | None = None) -> int:
        value = self._scalar(what)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{what or self.dotted}: expected an integer, got {self.kind}")
        if low is not None and high is not None and not low <= value <= high:
            raise self.error(f"{what or self.dotted}: must be in {low}..{high}, got {value}")
        if low is not None and value < low:
            raise self.error(f"{what or self.dotted}: must be >= {low}, got {value}")
        if high is not None and value > high:
            raise self.error(f"{what or self.dotted}: must be <= {high}, got {value}")
        return value

    def number(self, what: str | None = None, *, low: float | None = None,
               high: float | None = None, low_open: bool = False, unit: str = "") -> float:
        """A finite int or float, as float, in [low, high] (or (low, high] if ``low_open``)."""
        value = self._scalar(what)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(f"{what or self.dotted}: expected a number, got {self.kind}")
        try:
            value = float(value)
        except OverflowError:
            raise self.error(f"{what or self.dotted}: expected a finite number, "
                             f"got {self.kind}") from None
        if not math.isfinite(value):
            raise self.error(f"{what or self.dotted}: expected a finite number, got {value}")
        unit_s = f" {unit}" if unit else ""
        if low is not None and (value <= low if low_open else value < low):
            op = ">" if low_open else ">="
            raise self.error(f"{what or self.dotted}: must be {op} {low:g}{unit_s}, "
                             f"got {value:g}")
        if high is not None and value > high:
            raise self.error(f"{what or self.dotted}: must be <= {high:g}{unit_s}, "
                             f"got {value:g}")
        return value

    def numbers(self, n: int, what: str | None = None) -> tuple[float, ...]:
        """A list of exactly ``n`` numbers."""
        items = self.sequence(what)
        if len(items) != n:
            raise self.error(f"{what or self.dotted}: expected {n} numbers, "
                             f"got {len(items)}")
        return tuple(item.number(what and f"{what}[{i}]") for i, item in enumerate(items))
