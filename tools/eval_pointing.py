"""The pointing paper's experiment in simulation: per-marker pointing error through our pipeline.

The paper (../shared/papers/pointing-gestures-linear-hri.md, §7–8) had operators point
ten times at each of 6 horizontal and 3 vertical markers and confirm with the pistol; it
reports the mean Euclidean error per marker (Tables 2–3) and the per-axis dispersion
(Tables 4–5), without (1st variant) and with (2nd variant) visual feedback.

Here the synthetic performer (:mod:`gesture_bridge.sources.performer`) does the same in the cell
of ``--cell`` (COCOHRIP by default): for every marker, ``--reps`` times: POINT at it
(``--hold`` s), PISTOL, rest. Its frames go through our pipeline exactly as in the
controller: optionally the 1€ frame filter (:class:`gesture_bridge.tracking.filters.FrameFilter`,
``--filter``), the vocabulary's recognizers (``vocabularies/pointing.yaml``: POINT and
PISTOL) and :class:`gesture_bridge.control.point_and_go.PointAndGo`, which intersects the index ray
with the cell's surfaces and, on the pistol, averages the window before the thumb came
out. The decoder is simulated by answering each MOVE ``OK`` then ``DONE``.

Noise models (:data:`NOISE_MODELS`, performer settings):

- ``none``: no sensor noise, no tremor, no dropouts, exact aim;
- ``leap``: Leap-like tracking: σ 2 mm Gaussian jitter on every joint and axis, 3 mm
  8–12 Hz tremor, 1 % hand dropouts, 0.2 % missing frames; exact aim;
- ``human``: ``leap`` plus a human aim-error model: a constant aim error of σ 1° in
  azimuth and elevation per pointing, a 0.5° slow aim drift, and a σ 1° aim jump as the
  thumb comes out (the paper's suspected pistol effect).

Reported per marker: the mean Euclidean error of the confirmed spot against the marker
(mm, beside Tables 2–3), the dispersion (sample standard deviation, ddof 1) of the spots
along the surface's two in-plane axes (x, y on the table; x, z on the board; beside
Tables 4–5), how many pointings sent no MOVE, and the *pipeline error*: the distance of
the confirmed spot from the true intersection, the mean hit of the noise-free rays (the
performer's clean geometry, aim error included) over the same window. It is what our
tracking-to-target code adds; on noise-free input it must be ≤ 1 mm.

Goals (issue 5): noise-free pipeline error ≤ 1 mm; with the ``leap`` model and our
filtering, a mean error below the paper's 14.74 mm with feedback.

    python tools/eval_pointing.py                 # the tables
    python tools/eval_pointing.py --json          # one JSON document
    python tools/eval_pointing.py --reps 2 --markers H1,V2 --models none,leap

The experiment and its statistics are :mod:`gesture_bridge.evaluation.pointing_experiment`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from gesture_bridge.evaluation.pointing_experiment import (
    NOISE_MODELS,
    PAPER_DISPERSION,
    PAPER_ERROR,
    PAPER_WITH_FEEDBACK_MM,
    PIPELINE_GOAL_MM,
    RunResult,
    evaluate,
)
from gesture_bridge.evaluation.stats import json_plain
from gesture_bridge.tracking.cell import Cell
from gesture_bridge.vocabulary import load_vocabulary
from gesture_bridge_cli import present

REPO = Path(__file__).resolve().parents[1]
CELL = REPO / "vocabularies" / "cells" / "cocohrip.yaml"
VOCABULARY = REPO / "vocabularies" / "pointing.yaml"


# --- output -------------------------------------------------------------------------------------

def _f(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"


def format_run(r: RunResult) -> str:
    o = r.overall
    lines = [(f"noise model {r.model!r}, filter {r.filter!r}: mean error "
              f"{_f(o['mean_error_mm'])} mm, pipeline error mean {_f(o['pipeline_mean_mm'])} / "
              f"max {_f(o['pipeline_max_mm'])} mm, {int(o['unconfirmed'])} of "
              f"{int(o['pointings'])} pointings sent no MOVE")]
    for surface in dict.fromkeys(m.surface for m in r.markers):
        ms = [m for m in r.markers if m.surface == surface]
        a, b = ms[0].axes
        tables = "2 and 4" if ms[0].marker.startswith("H") else "3 and 5"
        rows = []
        for m in ms:
            pe = m.paper_error_mm or (None, None)
            pd = m.paper_dispersion_mm or (None, None, None, None)
            rows.append([m.marker, _f(m.mean_error_mm), _f(pe[0]), _f(pe[1]),
                         _f(m.dispersion_mm[0]), _f(m.dispersion_mm[1]), _f(pd[2]), _f(pd[3]),
                         _f(pd[0]), _f(pd[1]), _f(m.pipeline_max_mm), f"{m.confirmed}/{m.n}"])
        key = "H" if ms[0].marker.startswith("H") else "V"
        pe, pd = PAPER_ERROR.get(key, (None, None)), PAPER_DISPERSION.get(key)
        pd = pd or (None, None, None, None)
        rows.append(["all", _f(r.overall[f"{surface}_mean_error_mm"]), _f(pe[0]), _f(pe[1]),
                     _f(r.overall[f"{surface}_dispersion_a_mm"]),
                     _f(r.overall[f"{surface}_dispersion_b_mm"]), _f(pd[2]), _f(pd[3]),
                     _f(pd[0]), _f(pd[1]), "", ""])
        lines += ["    " + line for line in present.table(
            ["marker", "ours", "paper1", "paper2", f"ours {a}", f"ours {b}", f"p2 {a}",
             f"p2 {b}", f"p1 {a}", f"p1 {b}", "pipe", "ok"], rows,
            title=f"{surface} (Tables {tables} of the paper; dispersion along {a}, {b}), mm")]
    return "\n".join(lines)


def write_plots(folder: Path, results: Sequence[RunResult]) -> list[Path]:
    """Mean pointing error per marker, one PNG per run, with the paper's mean with
    feedback as the line to beat; their paths."""
    written = []
    for r in results:
        written.append(present.bars(
            folder / f"error_{r.model}_{r.filter}.png", [m.marker for m in r.markers],
            [m.mean_error_mm if m.mean_error_mm is not None else math.nan for m in r.markers],
            title=f"pointing error per marker: noise {r.model}, filter {r.filter}",
            ylabel="mean error, mm", goal=PAPER_WITH_FEEDBACK_MM, goal_label="paper"))
    return written


def goals(results: Sequence[RunResult]) -> list[tuple[str, bool, str]]:
    """(goal, met, figure) for the issue's two goals, from whichever runs measure them."""
    out = []
    clean = [r for r in results if r.model == "none"]
    if clean:
        worst = max(r.overall["pipeline_max_mm"] for r in clean)
        out.append((f"noise-free pipeline error <= {PIPELINE_GOAL_MM:g} mm",
                    worst <= PIPELINE_GOAL_MM, f"max {worst:.4f} mm"))
    leap = [r for r in results if r.model == "leap" and r.filter != "none"]
    for r in leap:
        m = r.overall["mean_error_mm"]
        out.append((f"leap model + filter {r.filter}: mean error < {PAPER_WITH_FEEDBACK_MM} mm",
                    m < PAPER_WITH_FEEDBACK_MM and r.overall["unconfirmed"] == 0,
                    f"{m:.2f} mm, {int(r.overall['unconfirmed'])} unconfirmed"))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cell", default=str(CELL))
    ap.add_argument("--vocabulary", default=str(VOCABULARY))
    ap.add_argument("--markers", default=None, help="comma-separated (default: all of the cell)")
    ap.add_argument("--reps", type=int, default=10, help="pointings per marker (paper: 10)")
    ap.add_argument("--models", default="none,leap,human",
                    help=f"noise models: {', '.join(NOISE_MODELS)}")
    ap.add_argument("--filter", default="paper_leap_ur10",
                    help="1€ preset for the filtered runs "
                         "(gesture_bridge.tracking.filters.PRESETS)")
    ap.add_argument("--window", type=float, default=0.3, help="PointAndGo window, s")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--plot", metavar="DIR", default=None,
                    help="write error_<model>_<filter>.png (mean error per marker) to DIR; "
                         "needs the plots extra (matplotlib)")
    args = ap.parse_args(argv)

    cell = Cell.from_yaml(args.cell)
    vocab = load_vocabulary(args.vocabulary)
    markers = args.markers.split(",") if args.markers else list(cell.markers)
    unknown = [m for m in markers if m not in cell.markers]
    if unknown:
        ap.error(f"unknown markers {unknown} (cell markers: {', '.join(cell.markers)})")
    models = args.models.split(",")
    for m in models:
        if m not in NOISE_MODELS:
            ap.error(f"unknown noise model {m!r} (models: {', '.join(NOISE_MODELS)})")
    configs = []
    for m in models:
        if m in ("none", "leap"):
            configs.append((m, "none"))
        if args.filter != "none":
            configs.append((m, args.filter))
    results = evaluate(cell, vocab, configs, markers=markers, reps=args.reps, seed=args.seed,
                       window=args.window)
    checks = goals(results)
    if args.json:
        doc = {"cell": args.cell, "reps": args.reps, "window_s": args.window, "seed": args.seed,
               "noise_models": NOISE_MODELS,
               "runs": [{"model": r.model, "filter": r.filter, "overall": r.overall,
                         "markers": [asdict(m) for m in r.markers],
                         "pointings": [asdict(p) for p in r.pointings]} for r in results],
               "goals": [{"goal": g, "met": ok, "figure": fig} for g, ok, fig in checks]}
        print(json.dumps(json_plain(doc), indent=1, allow_nan=False))
    else:
        print(f"pointing evaluation: cell {cell.name}, {args.reps} pointings per marker, "
              f"window {args.window * 1000:.0f} ms, seed {args.seed}")
        for r in results:
            print()
            print(format_run(r))
        print()
        for g, ok, fig in checks:
            print(f"{'PASS' if ok else 'FAIL'}  {g}: {fig}")
    if args.plot:
        try:
            for path in write_plots(Path(args.plot), results):
                print(f"plot: {path}", file=sys.stderr if args.json else sys.stdout)
        except present.PlotError as e:
            print(f"eval_pointing: {e}", file=sys.stderr)
            return 1
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
