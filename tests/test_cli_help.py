"""The command line as people expect it: ``--version`` from the package metadata, and every
subcommand's ``--help`` ends with examples that are themselves valid command lines."""

from __future__ import annotations

import shlex
from importlib.metadata import version

import pytest

from gesture_bridge_cli import __version__, build_parser, main
from gesture_bridge_cli.cli import subcommand_parsers
from gesture_bridge_cli.extras import EXTRAS, missing_message

PARSERS = subcommand_parsers(build_parser())


def test_version_comes_from_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out == f"gesture-bridge {version('gesture-bridge')}\n"
    assert __version__ == version("gesture-bridge")


def test_every_subcommand_is_walked():
    names = {name for name, _ in PARSERS}
    assert {"decoder", "controller", "demo", "vocab check", "program run", "can scan"} <= names


@pytest.mark.parametrize("name,parser", PARSERS, ids=[n for n, _ in PARSERS])
def test_every_subcommand_help_shows_examples_that_parse(name, parser):
    assert parser.epilog and parser.epilog in parser.format_help(), \
        f"gesture-bridge {name} --help has no example"
    examples = [ln.strip().removeprefix("examples:").removeprefix("example:").strip()
                for ln in parser.epilog.splitlines()]
    examples = [ln for ln in examples if ln.startswith("gesture-bridge ")]
    assert examples, f"gesture-bridge {name} --help: no example line in {parser.epilog!r}"
    for line in examples:
        argv = shlex.split(line)
        assert argv[0] == "gesture-bridge"
        assert " ".join(argv[1:1 + len(name.split())]) == name, line
        args = build_parser().parse_args(argv[1:])  # exits (SystemExit) if it does not parse
        assert callable(args.func)


def test_a_missing_extra_is_one_line_naming_it_and_the_pip_command(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pinocchio" else real(name, *a))
    message = missing_message("decoder", "gesture-bridge decoder")
    assert message == ("gesture-bridge decoder needs the 'decoder' extra, the robot side "
                       "(Pinocchio kinematics, the CAN drive bus): pip install "
                       "'gesture-bridge[decoder]' (missing: pin)")
    assert "\n" not in message
    monkeypatch.setattr(importlib.util, "find_spec", real)
    assert missing_message("decoder", "x") is None  # this venv has the decoder extra
    assert set(EXTRAS) == {"decoder", "camera", "view", "plots"}


def test_main_refuses_a_decoder_command_without_its_extra(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "canopen" else real(name, *a))
    assert main(["decoder", "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'gesture-bridge[decoder]'" in err


def test_the_extras_checked_are_the_extras_pyproject_installs():
    import re
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    extras = pyproject["project"]["optional-dependencies"]
    core = {re.split(r"[<>=;! \[]", d)[0] for d in pyproject["project"]["dependencies"]}
    for extra, pairs in EXTRAS.items():
        names = {re.split(r"[<>=;! \[]", d)[0] for d in extras[extra]}
        assert {dist for _, dist in pairs} <= names, extra
        assert names & core <= {"numpy"}, extra  # the camera extra caps numpy below 2
    assert not {"pin", "python-can", "canopen", "example-robot-data", "uvloop"} & core


def test_shell_completion_through_argcomplete_costs_nothing_otherwise():
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    env = {**os.environ, "_ARGCOMPLETE": "1", "COMP_LINE": "gesture-bridge demo te",
           "COMP_POINT": "22"}
    r = subprocess.run(["bash", "-c", f"{sys.executable} -m gesture_bridge_cli 8>&1 9>/dev/null"],
                       env=env, cwd=root, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["teleop"]
    build_parser().parse_args(["vocab", "check", "x.yaml"])
    assert "argcomplete" not in sys.modules
