"""Every YAML loader, fed mutated versions of every shipped YAML file, either loads or fails
with its own error type located at ``file:line``: never a bare exception.

The seeds are the files ``git ls-files '*.yaml'`` finds (robot configs, vocabularies, the
cell, the performer scripts), plus a program and a calibration written here, since none
is shipped. Each is mutated :data:`PER_SEED` times (seeded random, so a failure reproduces):
a scalar turned into ``!!int abc``, ``!!float x``, an unknown tag, a list, a mapping,
nothing, a wrong type; a key renamed, duplicated or removed; a line deleted, duplicated
or swapped; indentation shifted or turned into a tab; an unterminated quote or bracket;
garbage bytes (not UTF-8, control characters); the file cut short. The mutated file is
written next to pristine copies of its siblings, so a vocabulary's ``extends:`` still
finds its base.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from gesture_bridge.sources.performer.script import _rewrite_shorthand

pytestmark = pytest.mark.slow  # 10 000 mutated YAML files through every loader

REPO = Path(__file__).resolve().parents[1]
PER_SEED = 600
"""Mutations per seed file: 17 seeds (3 robots, 5 vocabularies, a cell, 5 scripts, a program,
a calibration) give 10 200 mutated files."""

PROGRAM = """\
# A task program taught by gesture (gesture-bridge).
program: dashboard_assembly
robot: baxter
saved: '2026-01-01T12:00:00'
description: the dashboard case, two tasks
tasks:
  - task: Pick up traverse
    operations:
      - {op: ROTATE dir=left, gesture: LEFT}
      - {op: BI_APPROACH, gesture: DOWN}
      - op: BI_INSERT
        gesture: BACKWARD
  - task: Place fuse box
    operations:
      - OPEN_GRIPPERS
      - {op: "MOVE arm=left 0.6 0.2 0.0 approach=0.1"}
      - {op: SPEED 0.5}
"""

CALIBRATION = """\
calibration:
  kinect:
    - [1, 0, 0, 0.5]
    - [0, 1, 0, 0]
    - [0, 0, 1, 2.0]
    - [0, 0, 0, 1]
  leap: [[1, 0, 0, 0.1], [0, 0, -1, 0], [0, 1, 0, 0.25], [0, 0, 0, 1]]
"""


# --- the loaders ---------------------------------------------------------------------------

def _robot(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from decoder.robot_config import RobotConfigError, load_robot_config

    return (lambda p: load_robot_config(str(p))), RobotConfigError


def _vocabulary(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from gesture_bridge.vocabulary import VocabularyError, load_vocabulary

    return load_vocabulary, VocabularyError


def _cell(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from gesture_bridge.tracking.cell import Cell, CellError

    return Cell.from_yaml, CellError


def _script(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from gesture_bridge.sources.performer.script import ScriptError, load_script

    return load_script, ScriptError


def _program(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from gesture_bridge.control.program import ProgramError, load_program

    return load_program, ProgramError


def _calibration(path: Path) -> tuple[Callable[[Path], object], type[Exception]]:
    from gesture_bridge.tracking.calibration import CalibrationError, SensorCalibration

    return SensorCalibration.from_yaml, CalibrationError


def _owner(rel: str) -> Callable[[Path], tuple[Callable[[Path], object], type[Exception]]]:
    if rel.startswith("decoder/robots/"):
        return _robot
    if rel.startswith("vocabularies/cells/"):
        return _cell
    if rel.startswith("vocabularies/scripts/"):
        return _script
    if rel.startswith("vocabularies/"):
        return _vocabulary
    raise AssertionError(f"no loader is known for the shipped YAML file {rel}: add it here")


def _shipped() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "*.yaml", "*.yml"], cwd=REPO, check=True,
                             capture_output=True, text=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: the same globs
        out = [str(p.relative_to(REPO)) for pattern in ("decoder/robots/*.yaml",
                                                         "vocabularies/**/*.yaml")
               for p in REPO.glob(pattern)]
    return sorted(out)


SEEDS = [pytest.param(rel, id=rel) for rel in _shipped()]
SEEDS += [pytest.param("<program>", id="program"), pytest.param("<calibration>", id="calibration")]


# --- the mutations -----------------------------------------------------------------------------

_VALUES = ("!!int abc", "!!float x", "!!bool maybe", "!!timestamp x", "!!binary ~~~", "!foo bar",
           "!!python/name:os.system", "!!str", "!!map", "!!seq", "[1, 2]", "[]", "{a: 1}", "{}",
           "", "~", "null", "abc", "-1", "0", "1e400", ".nan", "-.inf", "yes", "0x1G", "12abc",
           "'unterminated", '"unterminated', "[1, 2", "{a: 1", "*nowhere", "&a", "- x", "a: b",
           "? x", "|", ">", "%", "@", "`", "\t", "2026-13-45", "0o9", "1_000", "true")
_GARBAGE = (b"\xff", b"\xfe\xfe", b"\xc3", b"\x00", b"\x07", b"\x1b[0m", b"\xed\xa0\x80",
            b"\xef\xbb\xbf", "\u2028".encode(), "\ufffe".encode(), b"\r", b"\x85")


def _scalars(text: str) -> tuple[list[tuple[int, int]], list[tuple[int, int, int]]]:
    """Spans (start, end) of the value scalars and (line, start, end) of the key scalars."""
    values: list[tuple[int, int]] = []
    keys: list[tuple[int, int, int]] = []
    stack = [yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))]
    while stack:
        node = stack.pop()
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.end_mark.index > k.start_mark.index:
                    keys.append((k.start_mark.line, k.start_mark.index, k.end_mark.index))
                stack.append(v)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
        elif isinstance(node, yaml.ScalarNode) and node.end_mark.index > node.start_mark.index:
            values.append((node.start_mark.index, node.end_mark.index))
    return values, keys


def _mutate(raw: str, text: str, rng: random.Random, values: list[tuple[int, int]],
            keys: list[tuple[int, int, int]]) -> bytes:
    """One mutation of ``raw``; the ones at scalars and keys are made on ``text``, the same
    file in plain YAML (a performer script's shorthand rewritten), where the spans are."""
    lines = raw.splitlines(keepends=True)
    op = rng.randrange(14)
    if op <= 3 and values:  # a scalar turned into something else
        start, end = rng.choice(values)
        return (text[:start] + rng.choice(_VALUES) + text[end:]).encode()
    if op == 4 and keys:  # a key renamed
        _, start, end = rng.choice(keys)
        new = rng.choice((text[start:end] + "x", text[start:end][:-1], "colour", "1", "~",
                          "[a]", "!!int k", "<<", "''", text[start:end].upper()))
        return (text[:start] + new + text[end:]).encode()
    if op == 5 and keys:  # a key duplicated (its line repeated) or removed (its line gone)
        lines = text.splitlines(keepends=True)
        line = min(rng.choice(keys)[0], len(lines) - 1)
        if rng.random() < 0.5:
            lines.insert(line, lines[line])
        else:
            del lines[line]
        return "".join(lines).encode()
    if op == 6:  # a line deleted, duplicated or swapped with the next
        i = rng.randrange(len(lines))
        kind = rng.randrange(3)
        if kind == 0:
            del lines[i]
        elif kind == 1:
            lines.insert(i, lines[i])
        elif i + 1 < len(lines):
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
        return "".join(lines).encode()
    if op == 7:  # indentation shifted, or a tab in it
        i = rng.randrange(len(lines))
        shift = rng.choice(("  ", " ", "\t", "-1", "-2"))
        if shift.startswith("-"):
            n = int(shift[1:])
            lines[i] = lines[i][n:] if lines[i][:n].isspace() else lines[i]
        else:
            lines[i] = shift + lines[i]
        return "".join(lines).encode()
    if op == 8:  # garbage bytes anywhere
        data = raw.encode()
        at = rng.randrange(len(data) + 1)
        return data[:at] + rng.choice(_GARBAGE) + data[at:]
    if op == 9:  # an unterminated quote or bracket, a stray indicator
        at = rng.randrange(len(raw) + 1)
        stray = rng.choice(("'", '"', "[", "{", "]", "}", ": ", "- ", "#", "&x ", "*x ", "!",
                            "? ", ",", "---\n", "...\n"))
        return (raw[:at] + stray + raw[at:]).encode()
    if op == 10:  # cut short
        return raw[:rng.randrange(len(raw) + 1)].encode()
    if op == 11:  # a whole document of another shape
        return rng.choice(("", "\n", "# only a comment\n", "[1, 2]\n", "just raw\n", "~\n",
                           "a: 1\n---\nb: 2\n", "!!int abc\n", "{a: [}\n", "- - -\n",
                           "&a [*a]\n", "a: &a\n  b: *a\n")).encode()
    if op == 12 and values:  # two scalars swapped (wrong types in the right places)
        (s1, e1), (s2, e2) = sorted(rng.sample(values, 2)) if len(values) > 1 else (values[0],) * 2
        if e1 <= s2:
            return (text[:s1] + text[s2:e2] + text[e1:s2] + text[s1:e1] + text[e2:]).encode()
    # a value scalar replaced by a copy of another key's text (a name where a number goes)
    if values and keys:
        start, end = rng.choice(values)
        _, ks, ke = rng.choice(keys)
        return (text[:start] + text[ks:ke] + text[end:]).encode()
    return text.encode()


# --- the property ------------------------------------------------------------------------------

_LOCATED = re.compile(r"^(?P<file>.*?):(?P<line>\d+): ")


def _seed(rel: str, tmp_path: Path) -> tuple[str, Path, Callable]:
    """(seed text, the path the mutations go to, owner) with the seed's siblings copied."""
    if rel == "<program>":
        return PROGRAM, tmp_path / "mutated_program.yaml", _program
    if rel == "<calibration>":
        return CALIBRATION, tmp_path / "mutated_calibration.yaml", _calibration
    src = REPO / rel
    for sibling in src.parent.glob("*.yaml"):
        shutil.copy(sibling, tmp_path / sibling.name)
    return src.read_text(encoding="utf-8"), tmp_path / f"mutated_{src.name}", _owner(rel)


@pytest.fixture
def scratch(tmp_path: Path) -> Iterator[Path]:
    """Where the mutated files go: memory (/dev/shm) when there is one, for a write and a
    read of a small file on a loaded disk cost milliseconds; else ``tmp_path``."""
    shm = Path("/dev/shm")
    if not (shm.is_dir() and os.access(shm, os.W_OK)):
        yield tmp_path
        return
    path = Path(tempfile.mkdtemp(prefix="yaml_mutations_", dir=shm))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


@pytest.mark.parametrize("rel", SEEDS)
def test_a_mutated_yaml_file_loads_or_fails_at_file_and_line(rel: str, scratch: Path) -> None:
    text, path, owner = _seed(rel, scratch)
    load, error_type = owner(path)
    path.write_text(text, encoding="utf-8")
    load(path)  # the seed itself loads
    plain = _rewrite_shorthand(text) if owner is _script else text
    values, keys = _scalars(plain)
    rng = random.Random(f"{rel}:{PER_SEED}")
    failures: list[str] = []
    for n in range(PER_SEED):
        data = _mutate(text, plain, rng, values, keys)
        path.write_bytes(data)
        try:
            load(path)
        except error_type as e:
            first = str(e).splitlines()[0] if str(e) else ""
            m = _LOCATED.match(first)
            n_lines = data.count(b"\n") + 1
            if m is None or m["file"] != str(path) or not 1 <= int(m["line"]) <= n_lines + 1:
                failures.append(f"mutation {n}: not located at {path}:LINE: {first!r}\n"
                                f"{data[:2000]!r}")
        except Exception as e:  # noqa: BLE001 - the property: nothing else escapes
            failures.append(f"mutation {n}: {type(e).__name__}: {e}\n{data[:2000]!r}")
        if len(failures) >= 5:
            break
    assert not failures, "\n\n".join(failures)
