"""The multi-robot paper's Tables I and II in simulation, beside the paper's figures and the goals.

Table I: one robot, the paper's five-step script (point right, reach, none, point left,
reach) per trial; Table II: selecting one of two robots by reaching, at the far geometry
(2 m apart at the user) and the overlapping one (spheres sharing ~50 %), each robot
scoring in its own Kinect's frame and the cell's election (gesture_bridge.cell.election)
deciding. Ten trials like the paper (seed 0), then ``--trials`` (1000) for the figures
that count, with Wilson 95 % intervals; then the election's randomized safety run
(gesture_bridge.cell.simulation: ``--elections`` elections with message loss, delay,
duplication and agent crashes; double selections must be 0) and its decision latency
on that simulated network. The experiment is gesture_bridge.evaluation.selection.

Goals (issue 13): selection ≥ 99 % at both geometries, reach ≥ 99 %, pointing ≥ 99 %,
0 double selections in ≥ 10 000 randomized elections.

    python tools/eval_selection.py                # 10 + 1000 trials, 10 000 elections
    python tools/eval_selection.py --quick        # a smoke run (2 + 4 trials, 200 elections)
    python tools/eval_selection.py --trials 200 --json
    python tools/eval_selection.py --tables fabric  # + H1's latency over real Zenoh fabrics
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from gesture_bridge.evaluation.selection import (
    GEOMETRIES,
    GOALS,
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    VOCABULARY,
    GestureTally,
    SelectionTally,
    table_i,
    table_ii,
)
from gesture_bridge.evaluation.stats import Summary, json_plain, wilson
from gesture_bridge.vocabulary import VocabularyError, load_vocabulary


def _rate(k: int, n: int) -> str:
    if n == 0:
        return "n/a"
    lo, hi = wilson(k, n)
    return f"{k}/{n} {k / n:6.1%} [{lo:.1%}, {hi:.1%}]"


def _paper(k: int, n: int) -> str:
    return f"{k}/{n} {k / n:.0%}"


def _goal_mark(k: int, n: int, goal: float) -> str:
    if n == 0:
        return ""
    return "meets" if k / n >= goal else ("below (interval reaches it)"
                                          if wilson(k, n)[1] >= goal else "BELOW")


_T1_ROWS = (("point_right", "point right", "pointing"), ("point_left", "point left", "pointing"),
            ("reach", "reach", "reach"), ("none", "none", None))


def table_i_text(tab: dict[str, GestureTally], title: str) -> list[str]:
    out = [title, f"  {'gesture':<12} {'paper':<10} {'recognizer (skeleton found)':<32} "
                  f"{'first attempt':<30} {'after the no-skeleton cue':<30} goal"]
    for key, label, goal in _T1_ROWS:
        t = tab[key]
        g = GOALS.get(goal or "", None)
        mark = f">= {g:.0%} {_goal_mark(t.recognized, t.with_skeleton, g)}" if g else ""
        out.append(f"  {label:<12} {_paper(*PAPER_TABLE_I[key]):<10} "
                   f"{_rate(t.recognized, t.with_skeleton):<32} {_rate(t.first, t.trials):<30} "
                   f"{_rate(t.retried, t.trials):<30} {mark}")
        if t.confusions:
            out.append("  " + " " * 12 + " misrecognized as: " + ", ".join(
                f"{k} {v}" for k, v in sorted(t.confusions.items())))
    return out


def table_ii_text(tab: dict[str, SelectionTally], title: str) -> list[str]:
    g = GOALS["selection"]
    out = [title, f"  {'geometry':<9} {'spacing':<8} {'paper':<8} {'first attempt':<30} "
                  f"{'after the cues (<= 3)':<30} {'both met':<9} {'wrong end':<10} "
                  f"{'wrong ever':<11} goal"]
    for name, t in tab.items():
        geo = GEOMETRIES[name]
        out.append(f"  {name:<9} {geo.spacing:.2f} m   {_paper(*PAPER_TABLE_II[name]):<8} "
                   f"{_rate(t.first, t.trials):<30} {_rate(t.retried, t.trials):<30} "
                   f"{t.both_reached:<9} {t.wrong_final:<10} {t.transient_wrong:<11} "
                   f">= {g:.0%} {_goal_mark(t.retried, t.trials, g)}")
    for name, t in tab.items():
        lat = Summary.of([x * 1e3 for x in t.latencies])
        latency = (f"; a robot's reach recognized -> it is selected p50 {lat.p50:.1f} ms p99 "
                   f"{lat.p99:.1f} ms (in-memory broadcast, 0.5-3 ms a message)"
                   if t.latencies else "")
        out.append(f"  {name}: first attempts without the robot reached for's skeleton "
                   f"{t.no_skeleton_first}/{t.trials}; fidgeting (no reach) trials that selected "
                   f"a robot {t.false_selections}/{t.none_trials}; double selections "
                   f"{t.double_selections}{latency}")
    return out


def elections_text(n: int, seed: int) -> tuple[list[str], dict]:
    from gesture_bridge.cell.simulation import simulate

    t0 = time.process_time()
    res = simulate(n=n, seed=seed)
    cpu = time.process_time() - t0
    lines = ["Randomized elections (gesture_bridge.cell.simulation.simulate, its defaults):"]
    lines += ["  " + line for line in res.summary().splitlines()]
    lines.append(f"  double selections {res.double_selections} (goal: 0 in >= 10 000): "
                 + ("meets" if res.double_selections == 0 and n >= 10_000 else
                    "BELOW" if res.double_selections else f"0, but only {n} elections")
                 + f"  [{cpu:.1f} s CPU]")
    return lines, {"elections": n, "double_selections": res.double_selections,
                   "intended": res.intended, "wrong": res.wrong, "nothing": res.nothing,
                   "latency_ms_p50": res.latency_percentile(50) * 1e3,
                   "latency_ms_p99": res.latency_percentile(99) * 1e3}


def merge(paths: Sequence[str]) -> tuple[dict[str, GestureTally], dict[str, SelectionTally]]:
    """The sums of the figures-that-count tables of several ``--json`` runs (disjoint seeds):
    one large run split over processes or machines. Latencies are not merged."""
    t1: dict[str, GestureTally] = {}
    t2: dict[str, SelectionTally] = {}
    for path in paths:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        for part, out, cls in (("table_i", t1, GestureTally), ("table_ii", t2, SelectionTally)):
            for rows in doc.get(part, {}).values():
                for key, row in rows.items():
                    acc = out.setdefault(key, cls())
                    for name, value in row.items():
                        if name == "confusions":
                            for c, n in value.items():
                                acc.confusions[c] = acc.confusions.get(c, 0) + n
                        elif isinstance(value, int) and hasattr(acc, name):
                            setattr(acc, name, getattr(acc, name) + value)
    return t1, t2


def fabric_text(agents: int, elections: int) -> tuple[list[str], dict]:
    """H1's election latency over the real fabric (tools/bench_election.py's measure)."""
    import runpy
    from pathlib import Path

    bench = runpy.run_path(str(Path(__file__).with_name("bench_election.py")),
                           run_name="bench_election")
    r = bench["measure"](agents=agents, elections=elections, hosts="auto")
    goal = bench["GOAL_P99"]
    lines = [f"Election latency over the Zenoh fabric (tools/bench_election.py: {r['agents']} "
             f"agents on {r['hosts']} hosts, {r['measured']}/{r['elections']} elections "
             f"measured, load {r['load']:.1f} on {r['cores']} cores):",
             f"  reach -> selected p50 {r['selected_p50'] * 1e3:.1f} ms  p99 "
             f"{r['selected_p99'] * 1e3:.1f} ms (goal p99 <= {goal * 1e3:.0f} ms: "
             f"{'meets' if r['selected_p99'] <= goal else 'BELOW'}); wrong {r['wrong']}"]
    return lines, r


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000,
                    help="trials per table for the figures that count (default 1000)")
    ap.add_argument("--paper-trials", type=int, default=10,
                    help="trials of the paper-sized run (default 10)")
    ap.add_argument("--elections", type=int, default=10_000,
                    help="randomized elections of the safety run (default 10000)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the large run (default 1; "
                    "the paper-sized run uses 0)")
    ap.add_argument("--acquisition-failure", type=float, default=0.10,
                    help="chance a Kinect finds no skeleton in a performance (default 0.10)")
    ap.add_argument("--attempts", type=int, default=3,
                    help="tries the person makes after the cues (default 3)")
    ap.add_argument("--tables", default="1,2,elections",
                    help="which parts: any of 1, 2, elections, fabric (the election latency "
                         "over real Zenoh fabrics, tools/bench_election.py; processes, and "
                         "network namespaces where root allows) (default 1,2,elections)")
    ap.add_argument("--fabric-elections", type=int, default=100,
                    help="elections of the fabric latency part (default 100)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 2 + 4 trials, 200 elections")
    ap.add_argument("--vocabulary", default=None,
                    help="the vocabulary each robot runs (default vocabularies/select_robot.yaml)")
    ap.add_argument("--json", action="store_true", help="one JSON document instead of text")
    ap.add_argument("--merge", nargs="+", metavar="JSON",
                    help="print the summed tables of these --json runs (disjoint --seed) "
                         "and run nothing")
    args = ap.parse_args(argv)
    if args.merge:
        try:
            m1, m2 = merge(args.merge)
        except (OSError, ValueError) as e:
            ap.error(f"--merge: {e}")
        lines = []
        if m1:
            lines += table_i_text(m1, f"Table I, merged from {len(args.merge)} runs "
                                      f"({m1['point_left'].trials} trials)")
        if m2:
            n = next(iter(m2.values())).trials
            lines += table_ii_text(m2, f"Table II, merged from {len(args.merge)} runs "
                                       f"({n} selections per geometry; latencies not merged)")
        print("\n".join(lines))
        return 0
    if args.quick:
        args.paper_trials, args.trials, args.elections = min(args.paper_trials, 2), 4, 200
    if args.trials < 1 or args.paper_trials < 0 or args.elections < 0 or args.attempts < 1:
        ap.error("--trials and --attempts must be >= 1, --paper-trials and --elections >= 0")
    if not 0.0 <= args.acquisition_failure <= 1.0:
        ap.error("--acquisition-failure must be in [0, 1]")
    parts = {p.strip() for p in args.tables.split(",") if p.strip()}
    bad = parts - {"1", "2", "elections", "fabric"}
    if bad:
        ap.error(f"--tables: unknown part(s) {', '.join(sorted(bad))} "
                 "(use 1, 2, elections, fabric)")
    try:
        vocab = load_vocabulary(args.vocabulary or VOCABULARY)
    except (OSError, VocabularyError) as e:
        ap.error(f"--vocabulary: {e}")
    opts = {"acquisition_failure": args.acquisition_failure, "attempts": args.attempts,
            "vocab": vocab}
    lines: list[str] = []
    doc: dict = {"settings": {k: v for k, v in vars(args).items()}}
    t_start = time.process_time()
    runs = [(args.paper_trials, 0, "paper-sized")] if args.paper_trials else []
    runs.append((args.trials, args.seed, "the figures that count"))
    for n, seed, what in runs:
        if "1" in parts:
            t1 = table_i(n, seed, **opts)
            lines += table_i_text(t1, f"Table I, one robot ({what}: {n} trials of the 5-step "
                                      f"script, seed {seed})")
            doc.setdefault("table_i", {})[what] = {k: vars(v) for k, v in t1.items()}
        if "2" in parts:
            t2 = table_ii(n, seed, **opts)
            lines += table_ii_text(t2, f"Table II, two robots ({what}: {n} selections per "
                                       f"geometry, seed {seed})")
            doc.setdefault("table_ii", {})[what] = {
                k: {**vars(v), "latencies": None,
                    "latency_ms": vars(Summary.of([x * 1e3 for x in v.latencies]))}
                for k, v in t2.items()}
        lines.append("")
    if "elections" in parts and args.elections:
        el_lines, el_doc = elections_text(args.elections, args.seed)
        lines += el_lines
        doc["elections"] = el_doc
    if "fabric" in parts:
        fab_lines, fab_doc = fabric_text(2, args.fabric_elections)
        lines += fab_lines
        doc["fabric"] = fab_doc
    elif "elections" in parts:
        lines.append("  (election latency over real fabrics: --tables fabric, or "
                     "python tools/bench_election.py)")
    lines.append(f"[{time.process_time() - t_start:.0f} s CPU; a loaded machine: CPU time, "
                 "not wall time]")
    if args.json:
        json.dump(json_plain(doc), sys.stdout, indent=1)
        print()
    else:
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
