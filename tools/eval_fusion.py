"""Two hand sensors (issue 12): self-calibration error against the simulated truth, the
fusion cost per pair of frames, and the paper's Table 2 (recognition by the bottom sensor
alone, the side alone, and fused) on the occlusion model.

    python tools/eval_fusion.py                # 20 calibrations, 2000 pairs, 300 trials each
    python tools/eval_fusion.py --quick        # 3 calibrations, 300 pairs, 30 trials each
    python tools/eval_fusion.py --json
    python tools/eval_fusion.py --bench        # the fusion cost alone, µs of CPU per pair

Calibration (:func:`gesture_bridge.evaluation.fusion_experiment.calibration_trial`): the
paper's 120° set-up, a flat hand moved and turned slowly for ``--seconds``, σ ``--noise-mm``
on every joint coordinate of both sensors, ``--outliers`` of the side sensor's frames
grossly wrong; error of ᴮT_S against the truth (goal: ≤ 5 mm and ≤ 1° from ≤ 10 s).
Fusion cost (:func:`gesture_bridge.evaluation.fusion_experiment.fusion_cost`): per pair of
frames as the controller fuses them (``HandFusion.update`` of each sensor's frame, one
``fused`` frame: gesture_bridge/sources/multi.py), CPU µs of the thread (goal ≤ 50 µs, on the
p50), beside both pushed (``push``: a fused frame per sensor frame), and
the same in units of one small numpy reduction on this machine, which compares across
machines. Table 2 (:func:`gesture_bridge.evaluation.fusion_experiment.table2`): each of the
three gestures ``--table-trials`` times before the paper's two sensors through
:mod:`gesture_bridge.sources.performer.occlusion`, the key point classified from each
sensor and from the fusion, with 95 % Wilson intervals, beside the paper's figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict

import numpy as np

from gesture_bridge.evaluation.fusion_experiment import (
    CALIBRATION_GOAL,
    FINGER_TOL_DEG,
    FUSION_COST_GOAL_US,
    PAPER_TABLE_2,
    TABLE_2_GOAL,
    TRUST_PALM_DEG,
    Table2Row,
    Table2Trial,
    calibration_trial,
    fusion_cost,
    numpy_floor_us,
    table2,
)
from gesture_bridge.evaluation.stats import json_plain


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 calibrations, 300 fused pairs")
    ap.add_argument("--trials", type=int, help="calibrations (default 20)")
    ap.add_argument("--seconds", type=float, default=5.0,
                    help="hand motion per calibration, s (default 5)")
    ap.add_argument("--noise-mm", type=float, default=2.0,
                    help="joint noise per coordinate, mm (default 2)")
    ap.add_argument("--outliers", type=float, default=0.1,
                    help="fraction of grossly wrong side frames (default 0.1)")
    ap.add_argument("--pairs", type=int, help="fused pairs of frames timed (default 2000)")
    ap.add_argument("--table-trials", type=int,
                    help="Table 2 trials per gesture (default 300, --quick 30; 0: skip)")
    ap.add_argument("--seed", type=int, default=0,
                    help="Table 2's random seed (default 0; others are held-out draws)")
    ap.add_argument("--why", action="store_true",
                    help="print every Table 2 trial that a sensor or the fusion got wrong: "
                         "which fingers, each sensor's palm angle and line of sight")
    ap.add_argument("--json", action="store_true", help="one JSON document")
    ap.add_argument("--bench", action="store_true",
                    help="the fusion cost alone (default 5000 pairs), CPU us per pair")
    args = ap.parse_args(argv)
    if args.bench:
        return _bench(args.pairs or 5000, args.json, argv)
    trials = args.trials or (3 if args.quick else 20)
    pairs = args.pairs or (300 if args.quick else 2000)

    cal = [calibration_trial(seed, seconds=args.seconds, noise=args.noise_mm / 1000.0,
                             outliers=args.outliers) for seed in range(trials)]
    dt = np.array([c.translation_mm for c in cal])
    dr = np.array([c.rotation_deg for c in cal])
    push = fusion_cost(pairs)[min(20, pairs // 10):]
    # the goal's figure: one fused frame per pair, as the controller fuses
    warm = fusion_cost(pairs, tick=True)[min(20, pairs // 10):]
    floor = numpy_floor_us(2000 if args.quick else 20000)
    n_table = args.table_trials if args.table_trials is not None else (30 if args.quick else 300)
    table = table2(n_table, seed=args.seed, on_trial=_why if args.why else None) \
        if n_table > 0 else []
    goal_mm, goal_deg = CALIBRATION_GOAL
    report = {
        "calibration": {
            "trials": trials, "seconds": args.seconds, "noise_mm": args.noise_mm,
            "outliers": args.outliers,
            "translation_mm": {"mean": float(dt.mean()), "max": float(dt.max())},
            "rotation_deg": {"mean": float(dr.mean()), "max": float(dr.max())},
            "residual_mm_mean": float(np.mean([c.residual_mm for c in cal])),
            "pairs_used_mean": float(np.mean([c.pairs_used for c in cal])),
            "pairs_total_mean": float(np.mean([c.pairs_total for c in cal])),
            "solve_ms_mean": float(np.mean([c.seconds_cpu for c in cal])) * 1000.0,
            "goal": {"mm": goal_mm, "deg": goal_deg},
            "met": bool(dt.max() <= goal_mm and dr.max() <= goal_deg),
            "runs": [asdict(c) for c in cal],
        },
        "fusion_cost_us": {
            "pairs": int(warm.size), "p50": float(np.percentile(warm, 50)),
            "p99": float(np.percentile(warm, 99)), "mean": float(warm.mean()),
            "numpy_floor_us": floor, "in_numpy_floors": float(np.percentile(warm, 50)) / floor,
            "goal": FUSION_COST_GOAL_US,
            "met": bool(np.percentile(warm, 50) <= FUSION_COST_GOAL_US),
            "push_p50": float(np.percentile(push, 50)),
        },
        "table2_seed": args.seed,
        "table2": [_table_row(r) for r in table],
    }
    if args.json:
        json.dump(json_plain(report), sys.stdout, indent=2)
        print()
        return 0
    c, f = report["calibration"], report["fusion_cost_us"]
    print(f"self-calibration, {trials} runs of {args.seconds:g} s, noise {args.noise_mm:g} mm, "
          f"{args.outliers:.0%} outliers (paper's 120 deg set-up, no occlusion model)")
    print(f"  error     translation mean {c['translation_mm']['mean']:.2f} max "
          f"{c['translation_mm']['max']:.2f} mm   rotation mean {c['rotation_deg']['mean']:.3f}"
          f" max {c['rotation_deg']['max']:.3f} deg   goal <= {goal_mm:g} mm, {goal_deg:g} deg:"
          f" {'met' if c['met'] else 'NOT met'}")
    print(f"  residual  {c['residual_mm_mean']:.2f} mm; pairs used {c['pairs_used_mean']:.0f} "
          f"of {c['pairs_total_mean']:.0f}; solve {c['solve_ms_mean']:.0f} ms")
    print(f"fusion cost per pair of frames (update, update, one fused frame, as the controller "
          f"fuses), CPU ({f['pairs']} pairs): p50 {f['p50']:.0f} us, p99 {f['p99']:.0f} us, "
          f"mean {f['mean']:.0f} us   goal <= {FUSION_COST_GOAL_US:g} us (p50): "
          f"{'met' if f['met'] else 'NOT met'}")
    print(f"  = {f['in_numpy_floors']:.0f} x this machine's small-numpy floor "
          f"({floor:.1f} us for np.sum(a * a) on 5x3); both pushed (a fused frame per sensor "
          f"frame): p50 {f['push_p50']:.0f} us")
    if table:
        print(f"Table 2, recognition rate, {n_table} trials per gesture, seed {args.seed} "
              f"(95 % Wilson interval; paper: 30 trials), goal fused >= {TABLE_2_GOAL:.0%}")
        print(f"  {'gesture':18s} {'bottom':>22s} {'side':>22s} {'fused':>22s} "
              f"{'as printed':>16s} {'printed+gate':>16s}")
        for row in report["table2"]:
            cells = [f"{c['rate']:4.0%} [{c['low']:3.0%}-{c['high']:3.0%}] ({c['paper']:4.0%})"
                     for c in (row["bottom"], row["side"], row["fused"])]
            for g in (row["as_printed"], row["gated"]):
                cells.append(f"{g['rate']:4.0%} [{g['low']:3.0%}-{g['high']:3.0%}]")
            ok = row["fused"]["rate"] >= TABLE_2_GOAL
            print(f"  {row['gesture']:18s} " + " ".join(f"{c:>22s}" for c in cells[:3])
                  + "".join(f" {c:>16s}" for c in cells[3:]) + ("   met" if ok else "   NOT met"))
        print("  (paper's figure in parentheses; single-sensor goal: within 10 points of it."
              " fused: Algorithm 1 consulting each sensor's line of sight, FusionConfig();"
              " as printed: FusionConfig(occlusion=False); printed+gate: with trust_palm_deg="
              f"{TRUST_PALM_DEG:g})")
    return 0


def _why(trial: Table2Trial) -> None:
    """One Table 2 trial that someone got wrong, on stderr (--why)."""
    wrong = [w for w in ("bottom", "side", "fused", "printed") if trial.label[w] != trial.gesture]
    if not wrong:
        return
    print(f"{trial.gesture} roll {trial.roll_deg:.0f} deg, palm angle bottom "
          f"{trial.theta_p['bottom']:.0f} side {trial.theta_p['side']:.0f} deg, fused palm from "
          f"{trial.palm_sensor}; wrong: {', '.join(wrong)}", file=sys.stderr)
    print(f"  {'truth':8s} theta_s " + " ".join(f"{v:5.0f}" for v in np.degrees(trial.truth)),
          file=sys.stderr)
    for who in ("bottom", "side", "fused", "printed"):
        sight = ("  tracks " + "".join("1" if x else "0" for x in trial.tracked[who])
                 if who in trial.tracked else "")
        print(f"  {who:8s} theta_s " + " ".join(f"{v:5.0f}" for v in np.degrees(
            trial.theta_s[who])) + f"  -> {trial.label[who]}{sight}; fingers off by more "
            f"than {FINGER_TOL_DEG:g} deg: {', '.join(trial.wrong(who, FINGER_TOL_DEG)) or '-'}",
            file=sys.stderr)


def _table_row(row: Table2Row) -> dict:
    from gesture_bridge.evaluation.stats import wilson

    out: dict = {"gesture": row.gesture, "trials": row.trials}
    for k, name in enumerate(("bottom", "side", "fused")):
        low, high = wilson(row.correct[k], row.trials)
        out[name] = {"correct": row.correct[k], "rate": row.correct[k] / row.trials,
                     "low": low, "high": high, "paper": PAPER_TABLE_2[row.gesture][k]}
    low, high = wilson(row.gated, row.trials)
    out["gated"] = {"correct": row.gated, "rate": row.gated / row.trials, "low": low,
                    "high": high, "trust_palm_deg": TRUST_PALM_DEG}
    low, high = wilson(row.paper, row.trials)
    out["as_printed"] = {"correct": row.paper, "rate": row.paper / row.trials, "low": low,
                         "high": high}
    return out


def _bench(pairs: int, as_json: bool, argv: Sequence[str] | None) -> int:
    """The fusion cost per pair of frames: tick (one fused frame, as the controller fuses:
    the goal's figure) and push (two)."""
    import gesture_bridge.tracking.fusion as fusion_module

    t0 = time.perf_counter()
    fusion_module._kernels()   # numba: compiled once a machine, then loaded from its cache
    ready_s = time.perf_counter() - t0
    skip = min(50, pairs // 10)
    push = fusion_cost(pairs)[skip:]
    tick = fusion_cost(pairs, tick=True)[skip:]
    floor = numpy_floor_us(20000)
    rows = {name: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
                   "mean": float(v.mean())} for name, v in (("push", push), ("tick", tick))}
    report = {"command": " ".join(["python tools/eval_fusion.py",
                                   *(sys.argv[1:] if argv is None else argv)]),
              "pairs": int(push.size), "cpu_us_per_pair": rows, "numpy_floor_us": floor,
              "goal_us": FUSION_COST_GOAL_US, "kernels_ready_s": ready_s,
              "met": bool(rows["tick"]["p50"] <= FUSION_COST_GOAL_US)}
    if as_json:
        json.dump(json_plain(report), sys.stdout, indent=2)
        print()
        return 0
    print(f"$ {report['command']}")
    print(f"fusion cost, CPU us per pair of frames (thread time, {push.size} pairs, the paper's "
          f"two sensors, a hand closing and rolling 0 -> 120 -> 0 deg)")
    for name, what in (("push", "push both (two fused frames)"),
                       ("tick", "update both, one fused frame")):
        r = rows[name]
        print(f"  {what:32s} p50 {r['p50']:7.0f}  p99 {r['p99']:7.0f}  mean {r['mean']:7.0f}"
              f"   = {r['p50'] / floor:5.0f} numpy floors")
    print(f"  numpy floor (np.sum(a * a, axis=-1) on 5x3) {floor:.1f} us; goal <= "
          f"{FUSION_COST_GOAL_US:g} us (tick p50, one fused frame per pair as the controller "
          f"fuses): {'met' if report['met'] else 'NOT met'}")
    print(f"  kernels ready in {ready_s:.2f} s (compiled on a machine's first fusion, ~12 s of "
          f"CPU here, then loaded from numba's cache)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
