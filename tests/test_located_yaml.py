"""located_yaml, the one YAML reader: every node with file and line, typed accessors, every
error as file:line: message (constructor errors included), collected in line order."""

from __future__ import annotations

from pathlib import Path

import pytest

import located_yaml as ly
from gesture_bridge.tracking.calibration import CalibrationError, SensorCalibration


def problems(text: str, build) -> list[str]:
    doc = ly.parse(text, "f.yaml")
    with pytest.raises(ly.LocatedError) as info:
        doc.run(build, doc.root)
    return [str(p) for p in info.value.problems]


def test_nodes_know_their_file_line_and_path():
    doc = ly.parse("a:\n  b: [1, 2.5]\n  c: text\n", "f.yaml")
    b = doc.root.mapping()["a"].mapping()["b"]
    assert (b.where, b.dotted, b.numbers(2)) == ("f.yaml:2", "a.b", (1.0, 2.5))
    assert b.sequence()[1].dotted == "a.b[1]"
    assert doc.lines[("a", "c")] == 3
    assert ly.parse("# nothing\n", "f.yaml").root is None


@pytest.mark.parametrize("value, message", [
    ("!!int abc", "f.yaml:2: x: bad !!int value 'abc' (invalid literal for int() with base "
                  "10: 'abc')"),
    ("!!float x", "f.yaml:2: x: bad !!float value 'x' (could not convert string to float: 'x')"),
    ("!!bool maybe", "f.yaml:2: x: bad !!bool value 'maybe' (not a valid !!bool)"),
    ("!!timestamp x", "f.yaml:2: x: bad !!timestamp value 'x' (not a valid !!timestamp)"),
    ("!nope 1", "f.yaml:2: x: bad !nope value '1' (could not determine a constructor for the "
                "tag '!nope')"),
])
def test_constructor_errors_are_located(value, message):
    assert problems(f"top: 1\nx: {value}\n", lambda r: r.mapping()["x"].value()) == [message]


def test_a_bad_value_deep_in_a_list_is_reported_at_its_own_line():
    text = "m:\n  - [1, 2]\n  - [3, !!float x]\n"
    assert problems(text, lambda r: r.mapping()["m"].value()) == [
        "f.yaml:3: m: bad !!float value 'x' (could not convert string to float: 'x')"]


def test_typed_accessors_say_what_was_expected():
    def build(root):
        f = root.fields("top", optional=("n", "i", "s", "b", "v"))
        for key, read in (("n", lambda n: n.number(low=0.0, low_open=True, unit="m")),
                          ("i", lambda n: n.integer(low=1, high=127)),
                          ("s", lambda n: n.string()), ("b", lambda n: n.boolean()),
                          ("v", lambda n: n.numbers(3))):
            root.doc.attempt(read, f[key])
    assert problems("n: 0\ni: 200\ns: [a]\nb: 1\nv: [1, 2]\n", build) == [
        "f.yaml:1: n: must be > 0 m, got 0",
        "f.yaml:2: i: must be in 1..127, got 200",
        "f.yaml:3: s: expected a non-empty string, got a list",
        "f.yaml:4: b: expected true or false, got '1'",
        "f.yaml:5: v: expected 3 numbers, got 2",
    ]


def test_keys_duplicate_unknown_missing():
    assert problems("a: 1\na: 2\n? [x]\n: 3\n", lambda r: r.mapping("top")) == [
        "f.yaml:2: top: duplicate key 'a' (first on line 1)",
        "f.yaml:3: top: keys must be strings, got a list"]
    assert problems("nme: x\nsize: 2\n", lambda r: r.fields(
        "top", required=("size",), optional=("name",))) == [
        "f.yaml:1: top: unknown key 'nme' (did you mean 'name'?) (allowed: name, size)"]
    assert problems("size: 2\n", lambda r: r.fields("top", required=("name", "size"))) == [
        "f.yaml:1: top: missing key 'name'"]
    # a misspelt required key: the unknown key is the error, not the missing one
    assert problems("nme: x\n", lambda r: r.fields("top", required=("name",))) == [
        "f.yaml:1: top: unknown key 'nme' (did you mean 'name'?) (allowed: name)"]


def test_run_collects_every_attempt_in_line_order():
    def build(root):
        for node in root.sequence():
            root.doc.attempt(node.integer)
        root.report("the list is odd")
    assert problems("- 1\n- x\n- !!int y\n", build) == [
        "f.yaml:1: the list is odd",
        "f.yaml:2: [1]: expected an integer, got 'x'",
        "f.yaml:3: [2]: bad !!int value 'y' (invalid literal for int() with base 10: 'y')"]


def test_syntax_and_encoding_errors_are_located(tmp_path: Path):
    with pytest.raises(ly.LocatedError, match=r"^f.yaml:3: invalid YAML: "):  # where seen
        ly.parse("a: 1\nb: [1\n", "f.yaml", syntax="invalid YAML")
    with pytest.raises(ly.LocatedError, match=r"^f.yaml:2: YAML syntax error: .*control"):
        ly.parse("a: 1\nb: \x07\n", "f.yaml")
    path = tmp_path / "f.yaml"
    path.write_bytes(b"a: 1\nb: \xff\n")
    with pytest.raises(ly.LocatedError, match=rf"^{path}:2: not UTF-8 text"):
        ly.read_text(path)


@pytest.mark.parametrize("text, line, needle", [
    ("kinect:\n  - [1, 0, 0, !!float x]\n  - [0, 1, 0, 0]\n", 2, "bad !!float value 'x'"),
    ("leap: !!int abc\n", 1, "bad !!int value 'abc'"),
    ("leap: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\nleap: 1\n", 2,
     "duplicate key 'leap'"),
    ("- [1, 0]\n", 1, "expected a mapping sensor -> 4x4 matrix"),
    ("leap: [1\n", 2, "not valid YAML"),
])
def test_calibration_errors_are_located(tmp_path: Path, text: str, line: int, needle: str):
    path = tmp_path / "cal.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CalibrationError) as info:
        SensorCalibration.from_yaml(path)
    assert str(info.value).startswith(f"{path}:{line}: "), str(info.value)
    assert needle in str(info.value)


def test_the_reader_imports_nothing_of_the_project_and_no_numpy():
    import subprocess
    import sys

    code = ("import sys, located_yaml; print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'numpy', 'decoder', 'gesture_bridge', 'gesture_bridge_cli'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
