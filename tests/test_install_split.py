"""The install split, for real: a controller-only venv (``pip install gesture-bridge``, no
extras: no Pinocchio, no CAN stack) drives a decoder that runs in the full venv.

The controller-only venv is ``.venv-controller`` (``make controller-venv``; ``make test``
builds it: a fresh venv, not ``--system-site-packages``, so it cannot see Pinocchio; the
install takes minutes, so it is built once, not per run). Without it the tests skip and
say how to build it.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
from conftest import decoder_process

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER_VENV = ROOT / ".venv-controller"
CTL_PY = CONTROLLER_VENV / "bin" / "python"
CTL_CLI = CONTROLLER_VENV / "bin" / "gesture-bridge"
DECODER_ONLY = ("pinocchio", "can", "can_remote", "canopen", "uvloop")

pytestmark = [
    pytest.mark.e2e,  # every test runs the other venv's interpreter or CLI
    pytest.mark.skipif(
        not (CONTROLLER_VENV / ".installed").is_file(),
        reason=f"no controller-only venv at {CONTROLLER_VENV} (build it with "
               "`make controller-venv`)"),
]


def run(*argv: str | Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in argv], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def test_the_controller_venv_is_isolated_and_has_no_decoder_packages():
    cfg = (CONTROLLER_VENV / "pyvenv.cfg").read_text()
    assert re.search(r"include-system-site-packages\s*=\s*false", cfg), cfg
    r = run(CTL_PY, "-c", "import importlib.util as u; print([m for m in "
                          f"{DECODER_ONLY!r} if u.find_spec(m)])")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout


def test_the_controller_imports_no_pinocchio_and_no_can_stack():
    code = ("import sys, gesture_bridge.controller, gesture_bridge.sources.leap, "
            "gesture_bridge.sources.camera, gesture_bridge_cli.cli; "
            f"print(sorted(m for m in {DECODER_ONLY!r} if m in sys.modules)); "
            "import numpy; print(numpy.__version__)")
    r = run(CTL_PY, "-c", code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "[]", r.stdout


@pytest.mark.parametrize("argv", [["decoder"], ["drives", "--can-interface", "remote",
                                                "--can-channel", "ws://127.0.0.1:1/"],
                                  ["demo"], ["can", "scan", "--can-interface", "virtual",
                                             "--can-channel", "x"]])
def test_decoder_side_commands_say_which_extra_to_install(argv):
    r = run(CTL_CLI, *argv)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"gesture-bridge {argv[0]} needs the 'decoder' extra" in lines[0]
    assert "pip install 'gesture-bridge[decoder]'" in lines[0]
    assert "pin" in lines[0] and "python-can" in lines[0]


def test_the_version_and_help_work_without_extras():
    r = run(CTL_CLI, "--version")
    assert r.returncode == 0 and re.fullmatch(r"gesture-bridge \S+\n", r.stdout), r
    r = run(CTL_CLI, "decoder", "--help")
    assert r.returncode == 0 and "example:" in r.stdout.lower(), r


def test_a_controller_only_venv_drives_a_decoder_in_the_full_venv(tmp_path):
    """The README's two-venv path: the decoder from this (full) venv, the controller from
    the controller-only one, over loopback TCP; the controller's jogs are acknowledged."""
    with decoder_process() as endpoint:
        script = tmp_path / "up.yaml"
        script.write_text("performer: {height: 1.75, seed: 1, layout: coco18}\nsteps:\n"
                          "  - gesture: idle, for: 1.0s\n  - gesture: UP, for: 1.2s\n"
                          "  - gesture: idle, for: 0.5s\n")
        r = run(CTL_CLI, "controller", "--decoder", endpoint,
                "--vocabulary", ROOT / "vocabularies" / "body_jog.yaml",
                "--source", f"synthetic:{script}", "--fast", timeout=180)
        assert r.returncode == 0, (r.stdout, r.stderr)
        acked = [ln for ln in r.stdout.splitlines() if "JOG" in ln and "OK" in ln]
        assert acked, r.stdout
        assert re.search(r"controller: \d+ frames, [1-9]\d* gesture events", r.stdout), r.stdout
