"""The pointing experiment (gesture_bridge.evaluation.pointing_experiment) on a tiny
configuration: the pipeline error on noise-free input, the statistics in the paper's shape,
and tools/eval_pointing.py's command line (a subprocess)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from gesture_bridge.evaluation import pointing_experiment as ev
from gesture_bridge.tracking.cell import Cell
from gesture_bridge.vocabulary import load_vocabulary

REPO = Path(__file__).resolve().parents[1]
TOOL = REPO / "tools" / "eval_pointing.py"
CELL = REPO / "vocabularies" / "cells" / "cocohrip.yaml"
VOCABULARY = REPO / "vocabularies" / "pointing.yaml"


def test_noise_free_pointings_land_within_1_mm_and_every_one_moves():
    cell = Cell.from_yaml(CELL)
    vocab = load_vocabulary(VOCABULARY)
    ps = ev.run_pointings(cell, vocab, "none", markers=["H3", "V1"], reps=2, seed=2)
    assert [(p.marker, p.rep) for p in ps] == [("H3", 0), ("H3", 1), ("V1", 0), ("V1", 1)]
    assert all(p.confirmed for p in ps)
    assert max(p.pipeline_error_mm for p in ps) <= ev.PIPELINE_GOAL_MM
    assert max(p.error_mm for p in ps) <= ev.PIPELINE_GOAL_MM     # exact aim: on the marker
    sums = ev.summarize(cell, ps)
    assert [(s.marker, s.surface, s.axes, s.n, s.confirmed) for s in sums] == [
        ("H3", "table", ("x", "y"), 2, 2), ("V1", "board", ("x", "z"), 2, 2)]
    assert sums[0].paper_error_mm == (70.71, 18.68)
    assert sums[1].paper_dispersion_mm == (46.10, 37.44, 14.47, 20.79)
    tot = ev.overall(sums, ps)
    assert tot["unconfirmed"] == 0 and tot["pointings"] == 4


def test_leap_noise_gives_millimetre_errors_that_the_pipeline_reports():
    cell = Cell.from_yaml(CELL)
    vocab = load_vocabulary(VOCABULARY)
    ps = ev.run_pointings(cell, vocab, "leap", markers=["H2"], reps=3, seed=5,
                          filter_preset="paper_leap_ur10")
    errs = [p.error_mm for p in ps if p.confirmed]
    assert len(errs) == 3 and 0.0 < np.mean(errs) < ev.PAPER_WITH_FEEDBACK_MM
    # no aim error in this model: the truth is the marker itself
    assert all(np.linalg.norm(np.array(p.truth) - p.target) < 1e-3 for p in ps)


def test_the_command_line_prints_tables_and_json(tmp_path):
    plots = importlib.util.find_spec("matplotlib") is not None  # the plots extra
    rc, text = run_tool("--reps", "1", "--markers", "H1", "--models", "none", "--filter", "none",
                        *(("--plot", str(tmp_path)) if plots else ()))
    assert rc == 0 and "Tables 2 and 4" in text and "PASS  noise-free pipeline error" in text
    row = next(line.split() for line in text.splitlines() if line.split()[:1] == ["H1"])
    assert len(row) == 12 and row[-1] == "1/1", row  # a cell in every column, 1 of 1 sent
    if plots:
        assert (tmp_path / "error_none_none.png").read_bytes()[:4] == b"\x89PNG"
    rc, text = run_tool("--reps", "1", "--markers", "V2", "--models", "none", "--json")
    doc = json.loads(text)
    assert rc == 0 and [r["filter"] for r in doc["runs"]] == ["none", "paper_leap_ur10"]
    assert doc["runs"][0]["markers"][0]["marker"] == "V2"
    assert all(g["met"] for g in doc["goals"])


def run_tool(*args: str) -> tuple[int, str]:
    """``python tools/eval_pointing.py ARGS``: (exit status, stdout)."""
    proc = subprocess.run([sys.executable, str(TOOL), *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    return proc.returncode, proc.stdout
