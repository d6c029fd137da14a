"""tools/eval_selection.py and gesture_bridge.evaluation.selection: Tables I-II beside the
paper and the goals, the cell's election deciding, double selections counted."""

from __future__ import annotations

import io
import json
import math
import random
import runpy
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from gesture_bridge.evaluation.selection import (
    GEOMETRIES,
    new_agents,
    run_cell,
    selection_trial,
    table_i,
    table_ii,
)
from gesture_bridge.evaluation.stats import wilson
from gesture_bridge.sources.performer.selection import Act, CellPerformer, Kinect, Person
from gesture_bridge.vocabulary import load_vocabulary

ROOT = Path(__file__).resolve().parents[1]
VOCAB = load_vocabulary(ROOT / "vocabularies" / "select_robot.yaml")


def _tool(*argv: str) -> str:
    mod = runpy.run_path(str(ROOT / "tools" / "eval_selection.py"), run_name="eval_selection")
    out = io.StringIO()
    with redirect_stdout(out):
        assert mod["main"](list(argv)) == 0
    return out.getvalue()


def test_runs_on_disjoint_seeds_merge_into_one_table(tmp_path):
    paths = []
    for seed in (7, 8):
        text = _tool("--trials", "1", "--tables", "2", "--paper-trials", "0", "--elections", "0",
                     "--seed", str(seed), "--json")
        paths.append(tmp_path / f"{seed}.json")
        paths[-1].write_text(text)
    merged = _tool("--merge", *map(str, paths))
    assert "merged from 2 runs (2 selections per geometry" in merged
    assert "far " in merged and "overlap " in merged
    with pytest.raises(SystemExit):
        _tool("--merge", str(tmp_path / "missing.json"))


def test_wilson_interval():
    lo, hi = wilson(9, 10)
    assert lo == pytest.approx(0.596, abs=1e-3) and hi == pytest.approx(0.982, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert all(math.isnan(x) for x in wilson(0, 0))


def test_quick_run_prints_both_tables_beside_the_paper_and_the_goals():
    text = _tool("--quick")
    for needle in ("Table I, one robot", "Table II, two robots", "18/20 90%", "9/10 90%",
                   ">= 99%", "far ", "overlap ", "0.69 m", "2.00 m",
                   "Randomized elections", "double selections: 0 (must be 0)"):
        assert needle in text, needle
    assert "double selections 1" not in text


def test_json_and_bad_arguments():
    doc = json.loads(_tool("--trials", "2", "--tables", "2", "--paper-trials", "0",
                           "--elections", "0", "--json"))
    t2 = doc["table_ii"]["the figures that count"]
    assert set(t2) == {"far", "overlap"} and t2["far"]["double_selections"] == 0
    with pytest.raises(SystemExit):
        _tool("--tables", "3")


def test_the_election_selects_the_robot_reached_for_when_both_spheres_are_met():
    won = 0
    both = 0
    for seed in range(4):
        ok_at, intended, runs = selection_trial(seed, GEOMETRIES["overlap"], VOCAB,
                                                acquisition_failure=0.0, waver=0.0,
                                                attempts=1)
        won += ok_at == 1
        both += runs[0].reached == {"r1", "r2"}
        assert all(r.double_selections == 0 for r in runs)
        assert all(0.0 <= x <= 1.0 for r in runs for x in r.latencies)
        assert runs[0].selected_end in ([intended], [])
    assert won >= 3 and both >= 1


def test_a_robot_without_a_skeleton_abstains_and_the_other_is_not_chosen_for_it():
    r1 = Kinect("r1", (-1.0, 2.0, 0.7), 0.0, acquisition_failure=0.0).facing((0, 0, 1.1))
    r2 = Kinect("r2", (1.0, 2.0, 0.7), 0.0, acquisition_failure=1.0).facing((0, 0, 1.1))
    person = Person().facing_point((0.0, 2.0))
    rng = random.Random(1)
    agents = new_agents(["r1", "r2"], 0.0, rng)
    perf = CellPerformer([r1, r2], [Act("reach", 1.3, target="r2", arm="left")],
                         person=person, seed=2, t0=3.0)
    run = run_cell(perf, VOCAB, agents, rng=rng)
    assert perf.frames("r2") == [] and run.selected_end != ["r1"]


def test_double_selections_are_counted():
    class Always:
        """An agent that claims the selection whatever happens."""

        def __init__(self) -> None:
            self.outbox, self.cues = [], []

        def selected(self, now):
            return True

        def next_deadline(self):
            return math.inf

        def on_skeleton(self, now, score):
            pass

        def on_reach(self, now, score):
            pass

        def tick(self, now):
            pass

    r1 = Kinect("r1", (-1.0, 2.0, 0.7), 0.0, acquisition_failure=0.0).facing((0, 0, 1.1))
    r2 = Kinect("r2", (1.0, 2.0, 0.7), 0.0, acquisition_failure=0.0).facing((0, 0, 1.1))
    agents = {"r1": Always(), "r2": Always()}
    perf = CellPerformer([r1, r2], [Act("rest", 0.3)], seed=0, t0=3.0)
    agents["r1"].selected = lambda now: now > 3.5   # becomes selected while r2 holds
    run = run_cell(perf, VOCAB, agents, rng=random.Random(0))
    assert run.double_selections >= 1 and sorted(run.selected_end) == ["r1", "r2"]


def test_tables_count_every_trial():
    t1 = table_i(2, seed=3, vocab=VOCAB)
    assert t1["reach"].trials == 4 and t1["point_left"].trials == 2
    assert all(t.first <= t.retried <= t.trials for t in t1.values())
    t2 = table_ii(2, seed=3, geometries=("far",), vocab=VOCAB, none_trials=1)
    far = t2["far"]
    assert far.trials == 2 and far.none_trials == 1 and far.double_selections == 0
    assert far.first <= far.retried <= far.trials
