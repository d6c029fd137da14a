"""Recognition evaluation of the external controller: rate, confusions, false triggers, latency.

Runs the vocabularies' recognizers (``Vocabulary.recognizer()``, one fresh instance per
stream) over labelled frame streams and scores every ``start`` event against the labels.

Streams (synthetic, the default): K seeded random performers
(:func:`gesture_bridge.sources.performer.random_performer_params`: body size, noise, tremor,
dropouts, facing, handedness), each performing every gesture of the vocabularies that the
performer knows, N times (a seeded order per round, one idle second after each), and
after each round a block of ``random`` motion and a block of ``idle`` so that each
modality gets ``--idle-minutes`` of idle and as many of random motion in all; the hand also
gets as long a ``rest`` (a relaxed hand whose extended flags sit on their edge) and a third
as long each of ``wave``, ``flap`` (two hands) and ``away`` (the hand leaves the field and
comes back); every performer's hand sensor flickers its extended flags (``flicker`` drawn
in :data:`FLICKER`). Body and
hand are separate streams (``sensors=[modality]``); body performers alternate between
the COCO-18 and Kinect v2-25 layouts (``--layout``). With ``--jsonl`` the streams are
labelled recordings instead (``gesture-bridge record`` writes them), one per file; a
label whose gesture the vocabularies do not define is scored as background, like idle.

Scoring (per stream and modality; events and labels of the other modality are apart):

- *Window* of a performed gesture label ``L``: ``[w0, w1]`` with ``w0`` the start of the
  transition into it (``L.extra["transition_start"]``, which the performer writes) or else
  ``L.start - lead`` (``--lead``, 0.5 s), but not before the previous gesture label ends;
  and ``w1 = L.end + slack`` (``--slack``, 0.3 s: a posture's release, a swipe decided at
  the end of its stroke), but not past the next gesture's ``w0``. The pose often matches a
  little before the arm has quite stopped, hence the transition.
- ``L`` is *recognized as* G' by the first ``start`` event in its window (any gesture of
  its modality); correct if G' = G, *missed* (column ``none``) if no start falls in it.
  Later starts in the window are *repeats* (counted, not scored).
- A stop gesture (``stop: true``) is *missed* when no ``start`` of it falls in its window,
  whatever came first; STOP misses must be 0.
- *Decision latency* of a correct recognition: ``event.t - L.start`` (s; the label starts
  when the posture is reached, the hand pose formed, the swipe's stroke begun; it may be
  negative). Bound per sample: ``hold + T`` for postures and hand poses, ``(L.end -
  L.start) + T`` for swipes (decided within their stroke), ``T`` the median frame period
  of that modality's stream (1/30 s body, ~1/110 s hand). A gesture meets the goal when
  its p99 latency is within the bound, i.e. ≥ 99 % of its samples are.
- *Background time*: the stream's time (first to last frame of the modality) outside every
  gesture window: idle, random motion, moves between them. A ``start`` there of a gesture
  that moves the robot (bound in some mode to a request that moves it,
  ``decoder.protocol.Request.moves_robot``: a JOG, a primitive; not a null binding like
  OPEN_PALM, not STOP/HALT) is a *false trigger*; the rate is false triggers per background minute.
  Starts there of the other gestures are *spurious* (listed; a spurious STOP stops the
  robot needlessly, which costs time, not safety).
- *Unintended state changes*: starts in background time of the gestures that change what
  the controller will do next (:func:`state_changing_gestures`: a binding to ``@arm``, an
  arm switch; to ``@mode``, a mode change; to ``@task``/``@save``, a program change; a
  ``{target}`` binding, a pointing confirm: the pistol, when ``--vocabulary`` includes
  ``vocabularies/pointing.yaml``), per background minute, by kind and by background row.
  The next swipe after an arm nobody chose moves the wrong arm.
- Confusion matrix rows are the performed gestures and the background labels (``idle``,
  ``random``, ...; ``unlabelled`` for background time no label covers), columns the
  recognized gestures and ``none``. A gesture row counts each performance once. A
  background row counts each start in that label's region (from its own transition
  start to its end, outside gesture windows) in the column of its gesture, and each
  background label with no start at all in ``none``.

Recognition cost: ``time.perf_counter_ns()`` around every ``recognizer.feed(frame)``;
mean and p99 µs per body frame per layout, and per hand frame by number of hands. The
performer shows one hand; so that the two-hand cost is measured, every one-hand frame is
also fed, mirrored (x → -x in G, the other side, another hand id) as the second hand
of a two-hand frame, to a second recognizer whose events are not scored
(``hand:2 (mirrored)``). Two-hand frames in recordings are timed as they are.

The windows, the scoring and the runs are :mod:`gesture_bridge.evaluation` (the demo
scores with the same code); this file is the command line and the report.

Exit status: 0 when it measured (goals not met are reported, not errors), 1 when it
could not (unreadable vocabulary or recording, no frames), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from gesture_bridge.evaluation.recognition import LAYOUTS, CostMeter, evaluate, synthetic_runs
from gesture_bridge.evaluation.scoring import NONE, STATE_KINDS, UNLABELLED, Tally
from gesture_bridge.evaluation.stats import json_plain, percentile
from gesture_bridge.evaluation.windows import LEAD_S, SLACK_S
from gesture_bridge.frames import GroundTruth, TrackingFrame
from gesture_bridge.sources import SourceError, open_source
from gesture_bridge.sources.performer import BODY_GESTURES, HAND_GESTURES
from gesture_bridge.tracking.filters import PRESETS
from gesture_bridge.vocabulary import Vocabulary, VocabularyError, load_vocabulary, merge
from gesture_bridge_cli import present

REPO = Path(__file__).resolve().parents[1]
DEFAULT_VOCABULARIES = (REPO / "vocabularies" / "body_jog.yaml",
                        REPO / "vocabularies" / "hand_jog.yaml")

GOAL_RATE = 0.99
GOAL_FALSE_PER_MIN = 0.1
GOAL_COST_US = 50.0
LATENCY_PERCENTILE = 99.0

QUICK = {"performers": 6, "repetitions": 3, "idle_minutes": 6.0}
FULL = {"performers": 20, "repetitions": 5, "idle_minutes": 30.0}


# --- report ------------------------------------------------------------------------

def _fmt_ms(x: float) -> str:
    return "-" if math.isnan(x) else f"{1e3 * x:.0f}"


def confusion_text(modality: str, rows: Sequence[str], columns: Sequence[str],
                   counts: Mapping[tuple[str, str], int]) -> list[str]:
    """An aligned confusion matrix: gesture columns headed by their row number, ``.`` = 0."""
    number = {g: str(i + 1) for i, g in enumerate(columns)}
    cols = [*columns, NONE]
    body = [[f"{number[r]:>2} {r}" if r in number else f"   {r}",
             *((counts.get((r, c), 0) or ".") for c in cols)] for r in rows]
    return [f"{modality} confusion (rows performed, columns recognized; '.' = 0)",
            *present.table(["", *(number.get(c, c) for c in cols)], body)]


@dataclass(slots=True)
class Report:
    """The figures of a run, ready to print and to dump as JSON."""

    data: dict[str, Any]
    lines: list[str]
    verdicts: dict[str, bool | None]


def build_report(tally: Tally, cost: CostMeter, vocab: Vocabulary, *,
                 periods: Mapping[str, float], config: Mapping[str, Any],
                 notes: Sequence[str]) -> Report:
    """Tables, verdicts and the JSON figures from a finished tally."""
    lines: list[str] = []
    gestures = list(vocab.gestures)
    stops = set(vocab.stop_gestures)
    lines.append(f"eval_recognition: {config['mode']}; vocabulary {vocab.name}; "
                 f"slack {config['slack']:g} s, lead {config['lead']:g} s")
    lines.extend(f"note: {n}" for n in notes)
    for m in ("body", "hand"):
        if m not in tally.confusion:
            continue
        cols = [g for g in gestures if vocab.gestures[g].modality == m]
        perf = [g for g in cols if tally.performed[g]]
        bg = sorted({r for (r, _c) in tally.confusion[m] if r not in vocab.gestures}
                    | set(tally.exposure_s.get(m, {})),
                    key=lambda r: (r == UNLABELLED, r))
        lines.append("")
        lines += confusion_text(m, [*perf, *bg], cols, tally.confusion[m])

    lines.append("")
    lines.append("frame period T (median): " + ", ".join(
        f"{m} {1e3 * v:.1f} ms" for m, v in sorted(periods.items())))
    rows: list[list[object]] = []
    per_gesture: dict[str, dict[str, Any]] = {}
    for g in gestures:
        n = tally.performed[g]
        if not n:
            continue
        gest = vocab.gestures[g]
        lat = tally.latency.get(g, [])
        p = {q: percentile(lat, q) for q in (50, 95, LATENCY_PERCENTILE)}
        mx = max(lat) if lat else math.nan
        period = periods.get(gest.modality, math.nan)
        if gest.kind == "swipe" or getattr(gest.spec, "timing", None) is None:
            bound_txt = f"stroke+{1e3 * period:.0f}"
            bound = None
        else:
            bound = float(gest.spec.timing.hold) + period  # type: ignore[union-attr]
            bound_txt = f"{1e3 * bound:.0f}"
        frac = tally.within_bound[g] / len(lat) if lat else math.nan
        rate = tally.rate(g)
        rate_ok = rate >= GOAL_RATE
        lat_ok = bool(lat) and frac >= LATENCY_PERCENTILE / 100.0 - 1e-12
        goal = ("rate " + ("ok" if rate_ok else "LOW") + ", latency "
                + ("ok" if lat_ok else "SLOW"))
        rows.append([g, gest.modality, n, tally.correct[g], f"{100 * rate:.1f}%",
                     _fmt_ms(p[50]), _fmt_ms(p[95]), _fmt_ms(p[LATENCY_PERCENTILE]),
                     _fmt_ms(mx), bound_txt, f"{100 * frac:.1f}%", goal])
        per_gesture[g] = {
            "modality": gest.modality, "kind": gest.kind, "stop": g in stops,
            "performed": n, "correct": tally.correct[g], "rate": rate,
            "latency_s": {"p50": p[50], "p95": p[95], "p99": p[LATENCY_PERCENTILE], "max": mx,
                          "samples": len(lat)},
            "latency_bound_s": bound,
            "latency_bound": "hold + frame" if bound is not None else "stroke + frame",
            "within_bound": frac, "rate_goal_met": rate_ok, "latency_goal_met": lat_ok}
    lines += present.table(
        ["gesture", "mod", "performed", "correct", "rate", "p50", "p95", "p99", "max",
         "bound ms", "in bound", "goal"], rows, right=(2, 3, 4, 5, 6, 7, 8, 10),
        title="per gesture (latency = start event - label start, ms)")

    lines.append("")
    minutes = tally.background_minutes
    n_false = len(tally.false_triggers)
    fpm = n_false / minutes if minutes > 0 else math.nan
    for m, rows in tally.exposure_s.items():
        parts = ", ".join(f"{r} {s / 60:.1f} min ({tally.false_by_row.get(m, {}).get(r, 0)})"
                          for r, s in sorted(rows.items()))
        lines.append(f"background {m}: {parts}  (false triggers in brackets)")
    lines.append(f"false motion triggers: {n_false} in {minutes:.1f} background min = "
                 f"{fpm:.3f} per min")
    lines += [f"  {s}" for s in tally.false_triggers[:20]]
    if n_false > 20:
        lines.append(f"  ... and {n_false - 20} more")
    n_chg = len(tally.state_changes)
    cpm = n_chg / minutes if minutes > 0 else math.nan
    kinds = ", ".join(f"{k} {tally.changes_by_kind.get(k, 0)}" for k in STATE_KINDS)
    lines.append(f"unintended state changes: {n_chg} in {minutes:.1f} background min = "
                 f"{cpm:.3f} per min ({kinds})")
    if tally.changes_by_row:
        lines.append("  by background: " + ", ".join(
            f"{r} {c}" for r, c in sorted(tally.changes_by_row.items())))
    lines += [f"  {s}" for s in tally.state_changes[:20]]
    if n_chg > 20:
        lines.append(f"  ... and {n_chg - 20} more")
    lines.append(f"spurious non-moving starts (null-bound, STOP/HALT): {len(tally.spurious)}")
    lines += [f"  {s}" for s in tally.spurious[:10]]
    n_stop = sum(tally.performed[g] for g in stops)
    lines.append(f"STOP misses: {len(tally.stop_misses)} of {n_stop} stop gestures performed")
    lines += [f"  {s}" for s in tally.stop_misses[:20]]
    lines.append(f"repeated starts within a gesture window: {tally.repeats}")

    lines.append("")
    lines.append("recognition cost per recognizer.feed (µs; perf_counter_ns)")
    costs = cost.summary()
    lines += present.table(
        ["stream", "frames", "mean", "p50", "p99"],
        [[key, c["frames"], f"{c['mean_us']:.1f}", f"{c['p50_us']:.1f}", f"{c['p99_us']:.1f}"]
         for key, c in costs.items()])
    if "hand:2 (mirrored)" in costs:
        lines.append("  (two-hand frames: every one-hand frame plus its mirror image, fed to a "
                     "second recognizer)")

    verdicts: dict[str, bool | None] = {}
    performed = [g for g in gestures if tally.performed[g]]
    verdicts["recognition >= 99% for every gesture"] = (
        all(tally.rate(g) >= GOAL_RATE for g in performed) if performed else None)
    verdicts["false motion triggers <= 0.1 per idle minute"] = (
        fpm <= GOAL_FALSE_PER_MIN if minutes > 0 else None)
    verdicts["no STOP missed"] = (not tally.stop_misses) if n_stop else None
    verdicts["decision latency <= hold + one frame (p99)"] = (
        all(per_gesture[g]["latency_goal_met"] for g in performed) if performed else None)
    body25 = costs.get("body:kinect_v2")
    pairs = [costs[k] for k in ("hand:2", "hand:2 (mirrored)") if k in costs]
    two = max(pairs, key=lambda c: c["mean_us"]) if pairs else None
    verdicts["cost <= 50 us per 25-joint body frame (mean)"] = (
        body25["mean_us"] <= GOAL_COST_US if body25 else None)
    verdicts["cost <= 50 us per two-hand frame (mean)"] = (
        two["mean_us"] <= GOAL_COST_US if two else None)
    lines.append("")
    lines.append("goals")
    for name, ok in verdicts.items():
        word = "not measured" if ok is None else ("met" if ok else "NOT MET")
        lines.append(f"  {name}: {word}")

    data = {
        "config": dict(config), "notes": list(notes), "vocabulary": vocab.name,
        "gestures": per_gesture,
        "confusion": {m: [{"performed": r, "recognized": c, "count": v}
                          for (r, c), v in sorted(cnt.items())]
                      for m, cnt in tally.confusion.items()},
        "background_minutes": minutes,
        "background_s": {m: dict(rows) for m, rows in tally.exposure_s.items()},
        "false_triggers": {"count": n_false, "per_minute": fpm, "list": tally.false_triggers},
        "spurious": tally.spurious,
        "state_changes": {"count": n_chg, "per_minute": cpm,
                          "by_kind": {k: tally.changes_by_kind.get(k, 0) for k in STATE_KINDS},
                          "by_background": dict(tally.changes_by_row),
                          "list": tally.state_changes},
        "stop_misses": {"count": len(tally.stop_misses), "performed": n_stop,
                        "list": tally.stop_misses},
        "repeats": tally.repeats, "frame_period_s": dict(periods), "cost": costs,
        "verdicts": verdicts,
    }
    return Report(data, lines, verdicts)


def write_plots(folder: Path, tally: Tally, vocab: Vocabulary,
                periods: Mapping[str, float]) -> list[Path]:
    """The run's PNG plots in ``folder`` (see ``--plot``); their paths."""
    performed = [g for g in vocab.gestures if tally.performed[g]]
    written = [present.bars(folder / "rate.png", performed,
                            [100 * tally.rate(g) for g in performed],
                            title="recognition rate per gesture", ylabel="%",
                            goal=100 * GOAL_RATE)]
    for m, counts in tally.confusion.items():
        cols = [g for g in vocab.gestures if vocab.gestures[g].modality == m]
        rows = [r for r in dict.fromkeys(r for r, _c in sorted(counts))]
        rows = [g for g in cols if g in rows] + [r for r in rows if r not in cols]
        written.append(present.confusion(folder / f"confusion_{m}.png", rows, [*cols, NONE],
                                         counts, title=f"{m} confusion"))
        over = []  # latency minus its bound, for the gestures with a fixed bound
        for g in cols:
            spec = vocab.gestures[g]
            timing = getattr(spec.spec, "timing", None)
            if spec.kind == "swipe" or timing is None:
                continue
            bound = float(timing.hold) + periods.get(m, math.nan)
            over += [1e3 * (v - bound) for v in tally.latency.get(g, [])]
        if over:
            written.append(present.histogram(
                folder / f"latency_{m}.png", over, title=f"{m} decision latency - bound "
                "(postures, hand poses)", xlabel="ms", goal=0.0, goal_label="bound"))
    return written


# --- driver --------------------------------------------------------------------------

class _CannotMeasure(Exception):
    pass


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eval_recognition.py",
        description="Recognition rate, confusions, false triggers, decision latency and "
                    "cost of the gesture vocabularies, on seeded synthetic performers or "
                    "labelled JSONL recordings.")
    p.add_argument("--seed", type=int, default=1, help="master seed (default 1)")
    p.add_argument("-k", "--performers", type=int, default=None,
                   help=f"random performers (default {FULL['performers']}, "
                        f"--quick {QUICK['performers']})")
    p.add_argument("-n", "--repetitions", type=int, default=None,
                   help=f"repetitions of every gesture per performer (default "
                        f"{FULL['repetitions']}, --quick {QUICK['repetitions']})")
    p.add_argument("--idle-minutes", type=float, default=None,
                   help=f"minutes of idle and as many of random motion per modality, over "
                        f"all performers (default {FULL['idle_minutes']:g}, "
                        f"--quick {QUICK['idle_minutes']:g})")
    p.add_argument("--vocabulary", nargs="+", metavar="FILE", default=None,
                   help="vocabulary files, merged (default: the shipped body_jog.yaml and "
                        "hand_jog.yaml)")
    p.add_argument("--layout", choices=("both", *LAYOUTS), default="both",
                   help="skeleton layout of the body performers (default both, alternating)")
    p.add_argument("--filter", metavar="PRESET", choices=sorted(PRESETS), default=None,
                   help=f"1€ frame filter preset before recognition ({', '.join(sorted(PRESETS))};"
                        " default: none)")
    p.add_argument("--jsonl", nargs="+", metavar="FILE", default=None,
                   help="score labelled JSON Lines recordings instead of synthetic performers")
    p.add_argument("--slack", type=float, default=SLACK_S,
                   help=f"seconds after a label's end a start still counts (default {SLACK_S})")
    p.add_argument("--lead", type=float, default=LEAD_S,
                   help=f"seconds before a label's start when it has no transition start "
                        f"(default {LEAD_S})")
    p.add_argument("--json", metavar="OUT", default=None, help="write all figures to OUT")
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write PNG plots to DIR: rate.png (per gesture, with the goal), "
                        "confusion_<modality>.png, latency_<modality>.png (latency minus "
                        "its bound; the goal is at 0). Needs the plots extra (matplotlib)")
    p.add_argument("--quick", action="store_true", help="a smoke run of ~15 s")
    return p


def _settings(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, Any]:
    base = QUICK if args.quick else FULL
    s = {key: getattr(args, key) if getattr(args, key) is not None else base[key]
         for key in base}
    if s["performers"] < 1:
        parser.error(f"-k/--performers must be >= 1, got {s['performers']}")
    if s["repetitions"] < 1:
        parser.error(f"-n/--repetitions must be >= 1, got {s['repetitions']}")
    if not (math.isfinite(s["idle_minutes"]) and s["idle_minutes"] >= 0.0):
        parser.error(f"--idle-minutes must be a number >= 0, got {s['idle_minutes']}")
    for name in ("slack", "lead"):
        v = getattr(args, name)
        if not (math.isfinite(v) and 0.0 <= v <= 10.0):
            parser.error(f"--{name} must be in [0, 10] s, got {v}")
    return s


def _load(paths: Sequence[str | Path]) -> Vocabulary:
    vocabs = []
    errors: list[str] = []
    for path in paths:
        try:
            vocabs.append(load_vocabulary(path))
        except VocabularyError as e:
            errors += list(e.errors)
        except OSError as e:
            errors.append(f"{path}: cannot read vocabulary: {e.strerror or e}")
    if errors:
        raise _CannotMeasure("\n".join(errors))
    try:
        return merge(vocabs)
    except VocabularyError as e:
        raise _CannotMeasure("\n".join(e.errors)) from None


def _streams_jsonl(paths: Sequence[str]) -> Iterator[tuple[str, Iterable[TrackingFrame],
                                                             list[GroundTruth]]]:
    for path in paths:
        try:
            src = open_source(f"replay:{path}")
        except SourceError as e:
            raise _CannotMeasure(str(e)) from None
        yield path, src.iter_frames(), list(src.labels)


def main(argv: Sequence[str] | None = None, *, out: TextIO | None = None) -> int:
    """Command line entry point; prints the report to ``out`` (stdout). Returns the exit code."""
    out = out if out is not None else sys.stdout
    parser = _parser()
    args = parser.parse_args(argv)
    s = _settings(args, parser)
    t_wall = time.perf_counter()
    notes: list[str] = []
    try:
        vocab = _load(args.vocabulary or DEFAULT_VOCABULARIES)
        if args.jsonl:
            mode = f"{len(args.jsonl)} labelled recording(s)"
            streams: Iterable = present.progress(_streams_jsonl(args.jsonl),
                                                 total=len(args.jsonl), what="recordings")
            notes.append("two-hand cost: one-hand frames also fed mirrored to a second "
                         "recognizer (unscored)")
            config: dict[str, Any] = {"jsonl": list(args.jsonl)}
        else:
            known = [g for g in vocab.gestures if g in BODY_GESTURES or g in HAND_GESTURES]
            unknown = [g for g in vocab.gestures if g not in known]
            if unknown:
                notes.append(f"not performed (the synthetic performer does not know them): "
                             f"{', '.join(unknown)}")
            if not known:
                raise _CannotMeasure("the synthetic performer knows none of the vocabulary's "
                                     f"gestures ({', '.join(vocab.gestures)})")
            layouts = LAYOUTS if args.layout == "both" else (args.layout,)
            mode = (f"{s['performers']} synthetic performers x {s['repetitions']} repetitions, "
                    f"{s['idle_minutes']:g} min idle + {s['idle_minutes']:g} min random per "
                    f"modality, seed {args.seed}, layouts {'/'.join(layouts)}")
            runs = synthetic_runs(known, seed=args.seed, performers=s["performers"],
                                  repetitions=s["repetitions"], idle_minutes=s["idle_minutes"],
                                  layouts=layouts)
            streams = ((r.name, r.performer_obj.iter_frames(), r.performer_obj.labels)
                       for r in present.progress(runs, what="performers' streams"))
            notes.append("the performer shows one hand: two-hand cost is measured on every "
                         "hand frame plus its mirror image (x -> -x), fed to a second "
                         "recognizer")
            config = {"seed": args.seed, **s, "layouts": list(layouts)}
        if args.filter:
            notes.append(f"frames filtered with the 1€ preset {args.filter!r} before "
                         "recognition")
        config.update(mode=mode, slack=args.slack, lead=args.lead, filter=args.filter,
                      vocabularies=[str(p) for p in (args.vocabulary or DEFAULT_VOCABULARIES)])
        tally, cost, periods, frames = evaluate(vocab, streams, filter_preset=args.filter,
                                                slack=args.slack, lead=args.lead, notes=notes)
        if frames == 0:
            raise _CannotMeasure("no frames to score")
    except _CannotMeasure as e:
        print(f"eval_recognition: cannot measure: {e}", file=sys.stderr)
        return 1
    config["frames"] = frames
    report = build_report(tally, cost, vocab, periods=periods, config=config, notes=notes)
    elapsed = time.perf_counter() - t_wall
    report.data["wall_s"] = elapsed
    for line in report.lines:
        print(line, file=out)
    print(f"({frames} frames in {elapsed:.1f} s wall)", file=out)
    if args.plot:
        try:
            for path in write_plots(Path(args.plot), tally, vocab, periods):
                print(f"plot: {path}", file=out)
        except present.PlotError as e:
            print(f"eval_recognition: {e}", file=sys.stderr)
            return 1
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(json_plain(report.data), indent=1,
                                                  allow_nan=False) + "\n", encoding="utf-8")
        except OSError as e:
            print(f"eval_recognition: cannot write {args.json}: {e.strerror or e}",
                  file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
