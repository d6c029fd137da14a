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
  that moves the robot (bound in some mode to a command whose verb is not one of
  :data:`NON_MOVING_VERBS`: a JOG, a primitive; not a null binding like OPEN_PALM, not
  STOP/HALT) is a *false trigger*; the rate is false triggers per background minute.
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

Exit status: 0 when it measured (goals not met are reported, not errors), 1 when it
could not (unreadable vocabulary or recording, no frames), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from array import array
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gesture_bridge.frames import BodyFrame, Frame, GroundTruth, Hand, HandFrame
from gesture_bridge.frames import mirrored_hand as reflect_hand
from gesture_bridge.recognizers import GestureEvent, GestureRecognizer
from gesture_bridge.sources import SourceError, open_source
from gesture_bridge.sources.performer import (
    BODY_GESTURES,
    HAND_ACTS,
    HAND_GESTURES,
    Performer,
    make_script,
    random_performer_params,
)
from gesture_bridge.tracking.filters import PRESETS, FrameFilter
from gesture_bridge.vocabulary import Gesture, Vocabulary, VocabularyError, load_vocabulary, merge

__all__ = [
    "NON_MOVING_VERBS", "CostMeter", "Outcome", "Report", "RunScore", "StreamResult",
    "SyntheticRun", "Tally", "Window", "build_report", "confusion_text", "evaluate",
    "frame_key", "gesture_windows", "latency_bound", "main", "mirrored_hand",
    "moving_gestures", "run_stream", "score_run", "state_changing_gestures", "synthetic_runs",
]

REPO = Path(__file__).resolve().parents[1]
DEFAULT_VOCABULARIES = (REPO / "vocabularies" / "body_jog.yaml",
                        REPO / "vocabularies" / "hand_jog.yaml")

SLACK_S = 0.3
"""Default slack after a gesture label's end within which its start still counts (s)."""
LEAD_S = 0.5
"""Default lead before a label's start when it carries no transition start (s)."""
GAP_IDLE_S = 1.0
"""Idle after every synthetic gesture (s)."""
MAX_BLOCK_S = 600.0
"""Longest single idle/random step of a synthetic script (s); longer blocks are split."""
LAYOUTS = ("coco18", "kinect_v2")
FLICKER = (0.02, 0.15)
"""Range of the performers' extended-flag flicker (``PerformerSpec.flicker``)."""
NONE = "none"
UNLABELLED = "unlabelled"
NON_MOVING_VERBS: frozenset[str] = frozenset(
    {"STOP", "HALT", "ENABLE", "SPEED", "FRAME", "PING", "STATE", "HELLO", "QUIT", "SUBSCRIBE"})
"""Verbs that do not move the robot; a gesture bound to any other verb can trigger motion."""
PLACEHOLDER_SAMPLES = {"arm": "left", "speed": "0.5", "target": "0.5 0 -0.1", "approach": "0.1"}

GOAL_RATE = 0.99
GOAL_FALSE_PER_MIN = 0.1
GOAL_COST_US = 50.0
LATENCY_PERCENTILE = 99.0

QUICK = {"performers": 6, "repetitions": 3, "idle_minutes": 6.0}
FULL = {"performers": 20, "repetitions": 5, "idle_minutes": 30.0}


# --- scoring (pure) ----------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Window:
    """Where the start event of one performed gesture label is looked for (sensor s)."""

    label: GroundTruth
    start: float
    end: float


@dataclass(frozen=True, slots=True)
class Outcome:
    """How one performed gesture was recognized."""

    gesture: str
    modality: str
    recognized: str | None
    """Gesture of the first start in the window, None if there was none."""
    latency: float | None
    """``event.t - label.start`` (s) of that first start when it is correct, else None."""
    stroke: float
    """``label.end - label.start`` (s): the hold or stroke time the performer gave it."""
    stop_seen: bool
    """A start of the performed gesture itself fell in the window (anywhere)."""
    repeats: int
    """Starts in the window after the first."""


@dataclass(slots=True)
class RunScore:
    """The score of one stream and modality."""

    modality: str
    outcomes: list[Outcome] = field(default_factory=list)
    background: Counter = field(default_factory=Counter)
    """(background row, recognized gesture or ``none``) → count."""
    background_spans: Counter = field(default_factory=Counter)
    """Background row → number of labels (``unlabelled`` not counted)."""
    exposure_s: dict[str, float] = field(default_factory=dict)
    """Background row → seconds outside every gesture window."""
    false_triggers: list[tuple[str, GestureEvent]] = field(default_factory=list)
    """(background row, event) of every moving gesture's start outside the windows."""
    spurious: list[tuple[str, GestureEvent]] = field(default_factory=list)
    """Likewise for gestures that do not move the robot."""
    state_changes: list[tuple[str, str, GestureEvent]] = field(default_factory=list)
    """(background row, kind, event) of every state-changing gesture's start there."""

    @property
    def background_s(self) -> float:
        return sum(self.exposure_s.values())


def _window_start(label: GroundTruth, lead: float) -> float:
    ts = label.extra.get("transition_start") if label.extra else None
    if isinstance(ts, (int, float)) and not isinstance(ts, bool) and math.isfinite(ts) \
            and ts <= label.start:
        return float(ts)
    return label.start - lead


def gesture_windows(labels: Iterable[GroundTruth], gestures: Collection[str], *,
                    lead: float = LEAD_S, slack: float = SLACK_S) -> list[Window]:
    """Windows of the labels whose gesture is in ``gestures``, in time order, disjoint.

    ``w0 = max(transition start or start - lead, end of the previous gesture label)``,
    ``w1 = min(end + slack, w0 of the next)`` (see the module docstring).
    """
    perf = sorted((lab for lab in labels if lab.gesture in gestures), key=lambda g: g.start)
    starts: list[float] = []
    prev_end = -math.inf
    for lab in perf:
        starts.append(max(_window_start(lab, lead), prev_end))
        prev_end = max(prev_end, lab.end)
    out = []
    for i, lab in enumerate(perf):
        end = lab.end + slack
        if i + 1 < len(perf):
            end = min(end, max(starts[i + 1], lab.end))
        out.append(Window(lab, starts[i], end))
    return out


def _inside(t: float, windows: Sequence[Window]) -> bool:
    return any(w.start <= t <= w.end for w in windows)


def _outside_length(a: float, b: float, windows: Sequence[Window]) -> float:
    """Length of [a, b] not covered by the (disjoint) windows."""
    if b <= a:
        return 0.0
    covered = sum(max(0.0, min(b, w.end) - max(a, w.start)) for w in windows)
    return max(0.0, (b - a) - covered)


def score_run(labels: Sequence[GroundTruth], events: Iterable[GestureEvent], *,
              modality: str, gestures: Collection[str], moving: Collection[str],
              stops: Collection[str], span: tuple[float, float] | None = None,
              lead: float = LEAD_S, slack: float = SLACK_S,
              changes: Mapping[str, str] | None = None) -> RunScore:
    """Score one stream's ``start`` events of ``modality`` against its labels.

    ``gestures``: the vocabulary's gesture names (labels of others are background);
    ``moving``: those whose start can move the robot; ``stops``: the stop gestures;
    ``span``: (first, last) frame time of the modality, seconds (None: the labels' extent);
    ``changes``: the state-changing gestures and their kind (:func:`state_changing_gestures`).
    Events of other phases or modalities are ignored. See the module docstring.
    """
    mine = [lab for lab in labels if lab.modality == modality]
    starts = sorted((e for e in events if e.phase == "start" and e.modality == modality),
                    key=lambda e: e.t)
    windows = gesture_windows(mine, gestures, lead=lead, slack=slack)
    score = RunScore(modality=modality)
    for w in windows:
        inside = [e for e in starts if w.start <= e.t <= w.end]
        first = inside[0] if inside else None
        g = w.label.gesture
        score.outcomes.append(Outcome(
            gesture=g, modality=modality, recognized=first.gesture if first else None,
            latency=first.t - w.label.start if first is not None and first.gesture == g
            else None,
            stroke=w.label.end - w.label.start,
            stop_seen=any(e.gesture == g for e in inside),
            repeats=max(0, len(inside) - 1)))
    background = sorted((lab for lab in mine if lab.gesture not in gestures),
                        key=lambda g: g.start)
    regions = [(lab.gesture, _window_start(lab, 0.0), lab.end) for lab in background]
    if span is None:
        ends = [lab.end for lab in mine] + [e.t for e in starts]
        begins = [_window_start(lab, 0.0) for lab in mine] + [e.t for e in starts]
        span = (min(begins), max(ends)) if ends else (0.0, 0.0)
    total = _outside_length(span[0], span[1], windows)
    labelled = 0.0
    for row, a, b in regions:
        length = _outside_length(max(a, span[0]), min(b, span[1]), windows)
        score.exposure_s[row] = score.exposure_s.get(row, 0.0) + length
        score.background_spans[row] += 1
        labelled += length
    if total - labelled > 1e-6:
        score.exposure_s[UNLABELLED] = total - labelled
    quiet = [True] * len(regions)
    for e in starts:
        if _inside(e.t, windows):
            continue
        k = next((i for i, (_, a, b) in enumerate(regions) if a <= e.t < b), None)
        row = regions[k][0] if k is not None else UNLABELLED
        if k is not None:
            quiet[k] = False
        score.background[(row, e.gesture)] += 1
        (score.false_triggers if e.gesture in moving else score.spurious).append((row, e))
        if changes and e.gesture in changes:
            score.state_changes.append((row, changes[e.gesture], e))
    for (row, _, _), q in zip(regions, quiet, strict=True):
        if q:
            score.background[(row, NONE)] += 1
    return score


def moving_gestures(vocab: Vocabulary) -> frozenset[str]:
    """Gestures bound, in at least one mode, to a command whose verb moves the robot."""
    out = set()
    for name in vocab.gestures:
        for mode in vocab.modes or (None,):
            cmd = vocab.command_for(name, mode, **PLACEHOLDER_SAMPLES)
            if cmd is None:
                continue
            words = cmd.split()
            verb = words[1] if words and words[0].isdigit() and len(words) > 1 else words[0]
            if verb.startswith("@"):  # a controller directive (@arm, @mode, ...): no motion
                continue
            if verb.upper() not in NON_MOVING_VERBS:
                out.add(name)
    return frozenset(out)


STATE_KINDS = ("arm switch", "mode change", "program change", "pointing confirm")
"""Kinds of unintended state change, in report order."""


def state_changing_gestures(vocab: Vocabulary) -> dict[str, str]:
    """Gesture → kind of state change its start makes in some mode (see the module
    docstring); gestures that change nothing are left out."""
    out: dict[str, str] = {}
    for name, b in vocab.bindings.items():
        templates = [b.template] if b.per_mode is None else list(b.per_mode.values())
        for tpl in (t for t in templates if t):
            word = tpl.split()[0] if tpl.split() else ""
            kind = {"@arm": "arm switch", "@mode": "mode change", "@task": "program change",
                    "@save": "program change"}.get(word)
            if kind is None and "{target}" in tpl:
                kind = "pointing confirm"
            if kind is not None:
                out.setdefault(name, kind)
    return out


def latency_bound(gesture: Gesture, frame_period: float, stroke: float) -> float:
    """Decision-latency bound (s): hold + one frame period; a swipe's stroke + one frame."""
    timing = getattr(gesture.spec, "timing", None)
    if gesture.kind == "swipe" or timing is None:
        return stroke + frame_period
    return float(timing.hold) + frame_period


def percentile(values: Sequence[float], q: float) -> float:
    """``numpy.percentile`` (linear interpolation); NaN for no values."""
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


@dataclass(slots=True)
class Tally:
    """Everything scored, summed over streams."""

    confusion: dict[str, Counter] = field(default_factory=dict)
    """Modality → Counter of (row, column)."""
    performed: Counter = field(default_factory=Counter)
    correct: Counter = field(default_factory=Counter)
    latency: dict[str, list[float]] = field(default_factory=dict)
    within_bound: Counter = field(default_factory=Counter)
    stop_misses: list[str] = field(default_factory=list)
    repeats: int = 0
    exposure_s: dict[str, Counter] = field(default_factory=dict)
    """Modality → background row → seconds."""
    false_triggers: list[str] = field(default_factory=list)
    spurious: list[str] = field(default_factory=list)
    false_by_row: dict[str, Counter] = field(default_factory=dict)
    state_changes: list[str] = field(default_factory=list)
    changes_by_kind: Counter = field(default_factory=Counter)
    changes_by_row: Counter = field(default_factory=Counter)

    def add(self, score: RunScore, vocab: Vocabulary, *, stops: Collection[str],
            frame_period: float, where: str) -> None:
        """Add one stream's score; ``frame_period`` (s) of its modality, ``where`` names it."""
        m = score.modality
        conf = self.confusion.setdefault(m, Counter())
        for o in score.outcomes:
            conf[(o.gesture, o.recognized or NONE)] += 1
            self.performed[o.gesture] += 1
            self.repeats += o.repeats
            if o.recognized == o.gesture and o.latency is not None:
                self.correct[o.gesture] += 1
                self.latency.setdefault(o.gesture, []).append(o.latency)
                bound = latency_bound(vocab.gestures[o.gesture], frame_period, o.stroke)
                if o.latency <= bound + 1e-9:
                    self.within_bound[o.gesture] += 1
            if o.gesture in stops and not o.stop_seen:
                self.stop_misses.append(f"{o.gesture} ({where})")
        conf.update(score.background)
        exp = self.exposure_s.setdefault(m, Counter())
        for row, s in score.exposure_s.items():
            exp[row] += s
        rows = self.false_by_row.setdefault(m, Counter())
        for row, e in score.false_triggers:
            rows[row] += 1
            self.false_triggers.append(f"{e.gesture}@{e.t:.2f}s in {row} ({where})")
        for row, e in score.spurious:
            self.spurious.append(f"{e.gesture}@{e.t:.2f}s in {row} ({where})")
        for row, kind, e in score.state_changes:
            self.state_changes.append(f"{kind}: {e.gesture}@{e.t:.2f}s in {row} ({where})")
            self.changes_by_kind[kind] += 1
            self.changes_by_row[row] += 1

    def rate(self, gesture: str) -> float:
        n = self.performed[gesture]
        return self.correct[gesture] / n if n else math.nan

    @property
    def background_minutes(self) -> float:
        return sum(sum(c.values()) for c in self.exposure_s.values()) / 60.0


# --- recognition cost ----------------------------------------------------------

class CostMeter:
    """Nanoseconds per ``feed`` call, by frame category (``body:coco18``, ``hand:1``...)."""

    def __init__(self) -> None:
        self.samples: dict[str, array] = {}

    def add(self, key: str, ns: int) -> None:
        a = self.samples.get(key)
        if a is None:
            a = self.samples[key] = array("q")
        a.append(ns)

    def summary(self) -> dict[str, dict[str, float]]:
        """Key → {frames, mean_us, p50_us, p99_us}."""
        out = {}
        for key in sorted(self.samples):
            x = np.frombuffer(self.samples[key], dtype=np.int64) / 1e3
            out[key] = {"frames": int(x.size), "mean_us": float(x.mean()),
                        "p50_us": float(np.percentile(x, 50)),
                        "p99_us": float(np.percentile(x, 99))}
        return out


def frame_key(frame: Frame) -> str:
    """Cost category of a frame: ``body:LAYOUT`` or ``hand:N`` (N hands)."""
    if isinstance(frame, BodyFrame):
        return f"body:{frame.layout}"
    return f"hand:{len(frame.hands)}"


MIRROR_ID_OFFSET = 1_000_000


def mirrored_hand(hand: Hand) -> Hand:
    """``hand`` reflected in the plane x = 0 of G: the other side, ``hand_id`` + 10⁶."""
    return reflect_hand(hand, 0.0, MIRROR_ID_OFFSET)


@dataclass(slots=True)
class StreamResult:
    """What one pass over a stream produced."""

    events: list[GestureEvent]
    span: dict[str, tuple[float, float]]
    """Modality → (first, last) frame time, s."""
    frame_period: dict[str, float]
    """Modality → median frame interval, s."""
    frames: int


def run_stream(frames: Iterable[Frame], recognizer: GestureRecognizer, cost: CostMeter, *,
               frame_filter: FrameFilter | None = None,
               mirror: GestureRecognizer | None = None,
               clock: Callable[[], int] = time.perf_counter_ns) -> StreamResult:
    """Feed every frame (through ``frame_filter`` if given) to ``recognizer``, timing each call.

    With ``mirror``, every one-hand frame is also fed to ``mirror`` as a two-hand frame
    (the hand and :func:`mirrored_hand` of it), timed as ``hand:2 (mirrored)``.
    """
    events: list[GestureEvent] = []
    first: dict[str, float] = {}
    last: dict[str, float] = {}
    gaps: dict[str, array] = {"body": array("d"), "hand": array("d")}
    n = 0
    for raw in frames:
        frame = frame_filter.process(raw) if frame_filter is not None else raw
        if frame is None:
            continue
        n += 1
        m = "body" if isinstance(frame, BodyFrame) else "hand"
        t = frame.timestamp
        if m in last:
            gaps[m].append(t - last[m])
        else:
            first[m] = t
        last[m] = t
        t0 = clock()
        out = recognizer.feed(frame)
        cost.add(frame_key(frame), clock() - t0)
        events.extend(out)
        if mirror is not None and isinstance(frame, HandFrame) and len(frame.hands) == 1:
            two = HandFrame(timestamp=t, hands=(frame.hands[0], mirrored_hand(frame.hands[0])))
            t0 = clock()
            mirror.feed(two)
            cost.add("hand:2 (mirrored)", clock() - t0)
    periods = {m: float(np.median(np.frombuffer(g, dtype=np.float64)))
               for m, g in gaps.items() if len(g)}
    return StreamResult(events, {m: (first[m], last[m]) for m in first}, periods, n)


# --- the synthetic plan ----------------------------------------------------------

@dataclass(frozen=True, slots=True)
class SyntheticRun:
    """One performer's stream of one modality."""

    performer: int
    modality: str
    layout: str | None
    performer_obj: Performer

    @property
    def name(self) -> str:
        lay = f", {self.layout}" if self.layout else ""
        return f"performer {self.performer} {self.modality}{lay}"


def _blocks(gesture: str, seconds: float, modality: str) -> list[tuple[str, float, str]]:
    if seconds <= 0.0:
        return []
    n = math.ceil(seconds / MAX_BLOCK_S - 1e-9)
    return [(gesture, seconds / n, modality)] * n


def synthetic_runs(gestures: Sequence[str], *, seed: int, performers: int, repetitions: int,
                   idle_minutes: float, layouts: Sequence[str]) -> Iterator[SyntheticRun]:
    """The performers' streams, lazily: for performer k, one body and one hand stream
    (each only if the vocabularies have gestures of that modality the performer knows).

    Each stream: ``repetitions`` rounds of the modality's gestures in a seeded order, each
    followed by :data:`GAP_IDLE_S` of idle; after each round random motion then idle,
    ``idle_minutes * 60 / (performers * repetitions)`` seconds each. Body performer k
    uses ``layouts[k % len(layouts)]``.
    """
    by_mod = {"body": [g for g in gestures if g in BODY_GESTURES],
              "hand": [g for g in gestures if g in HAND_GESTURES]}
    block = idle_minutes * 60.0 / (performers * repetitions)
    for k, ss in enumerate(np.random.SeedSequence(seed).spawn(performers)):
        rng = np.random.default_rng(ss)
        params = random_performer_params(rng)
        params["flicker"] = float(rng.uniform(*FLICKER))
        for modality in ("body", "hand"):
            names = by_mod[modality]
            if not names:
                continue
            steps: list[tuple[str, float | None, str] | tuple[str, float | None]] = []
            for _ in range(repetitions):
                for g in rng.permutation(names):
                    steps += [(str(g), None), ("idle", GAP_IDLE_S, modality)]
                steps += _blocks("random", block, modality) + _blocks("idle", block, modality)
                if modality == "hand":
                    steps += (_blocks("rest", block, modality)
                              + [s for act in HAND_ACTS if act != "rest"
                                 for s in _blocks(act, block / 3.0, modality)])
            layout = layouts[k % len(layouts)] if modality == "body" else None
            performer = Performer(make_script(steps, **params), sensors=[modality],  # type: ignore[arg-type]
                                  layout=layout)
            yield SyntheticRun(k, modality, layout, performer)


# --- report ------------------------------------------------------------------------

def _fmt_ms(x: float) -> str:
    return "-" if math.isnan(x) else f"{1e3 * x:.0f}"


def confusion_text(modality: str, rows: Sequence[str], columns: Sequence[str],
                   counts: Mapping[tuple[str, str], int]) -> list[str]:
    """An aligned confusion matrix: gesture columns headed by their row number, ``.`` = 0."""
    number = {g: str(i + 1) for i, g in enumerate(columns)}
    cols = [*columns, NONE]
    width = max(4, *(len(str(v)) for v in counts.values())) if counts else 4
    label_w = max(len(r) for r in rows) + 4
    head = " " * label_w + "".join(f"{number.get(c, c):>{width + 1}}" for c in cols)
    lines = [f"{modality} confusion (rows performed, columns recognized; '.' = 0)", head]
    for r in rows:
        tag = f"{number[r]:>2} {r}" if r in number else f"   {r}"
        cells = "".join(f"{(counts.get((r, c), 0) or '.')!s:>{width + 1}}" for c in cols)
        lines.append(f"{tag:<{label_w}}{cells}")
    return lines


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
    hdr = (f"{'gesture':<13}{'mod':<5}{'performed':>9}{'correct':>8}{'rate':>9}"
           f"{'p50':>6}{'p95':>6}{'p99':>6}{'max':>6}  {'bound ms':<12}{'in bound':>9}  goal")
    lines.append("per gesture (latency = start event - label start, ms)")
    lines.append(hdr)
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
        lines.append(f"{g:<13}{gest.modality:<5}{n:>9}{tally.correct[g]:>8}{100 * rate:>8.1f}%"
                     f"{_fmt_ms(p[50]):>6}{_fmt_ms(p[95]):>6}{_fmt_ms(p[LATENCY_PERCENTILE]):>6}"
                     f"{_fmt_ms(mx):>6}  {bound_txt:<12}{100 * frac:>8.1f}%  {goal}")
        per_gesture[g] = {
            "modality": gest.modality, "kind": gest.kind, "stop": g in stops,
            "performed": n, "correct": tally.correct[g], "rate": rate,
            "latency_s": {"p50": p[50], "p95": p[95], "p99": p[LATENCY_PERCENTILE], "max": mx,
                          "samples": len(lat)},
            "latency_bound_s": bound,
            "latency_bound": "hold + frame" if bound is not None else "stroke + frame",
            "within_bound": frac, "rate_goal_met": rate_ok, "latency_goal_met": lat_ok}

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
    for key, c in costs.items():
        lines.append(f"  {key:<20}{c['frames']:>9} frames  mean {c['mean_us']:6.1f}  "
                     f"p50 {c['p50_us']:6.1f}  p99 {c['p99_us']:6.1f}")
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


def _streams_jsonl(paths: Sequence[str]) -> Iterator[tuple[str, Iterable[Frame],
                                                             list[GroundTruth]]]:
    for path in paths:
        try:
            src = open_source(f"replay:{path}")
        except SourceError as e:
            raise _CannotMeasure(str(e)) from None
        yield path, src.iter_frames(), list(src.labels)


def _own_modality(labels: Sequence[GroundTruth], vocab: Vocabulary, where: str,
                  notes: list[str]) -> list[GroundTruth]:
    """Labels with each vocabulary gesture's label in that gesture's modality (a label
    written without ``modality`` reads as body); every change is noted, and so are label
    names other than idle/random and the performer's hand acts that the vocabulary does not
    define (scored as background)."""
    out = []
    foreign = sorted({lab.gesture for lab in labels if lab.gesture not in vocab.gestures}
                     - {"idle", "random", *HAND_ACTS})
    if foreign:
        notes.append(f"{where}: labels {', '.join(foreign)} are no gestures of the vocabulary; "
                     "scored as background")
    for lab in labels:
        g = vocab.gestures.get(lab.gesture)
        if g is not None and g.modality != lab.modality:
            notes.append(f"{where}: label {lab.gesture} at {lab.start:.2f} s says modality "
                         f"{lab.modality}; scored as {g.modality}, the gesture's modality")
            lab = replace(lab, modality=g.modality)
        out.append(lab)
    return out


def evaluate(vocab: Vocabulary, streams: Iterable[tuple[str, Iterable[Frame],
                                                         list[GroundTruth]]], *,
             filter_preset: str | None, slack: float, lead: float, mirror_hands: bool = True,
             notes: list[str] | None = None) -> tuple[Tally, CostMeter, dict[str, float], int]:
    """Run and score every stream ``(name, frames, labels)``; returns the tally, the cost
    meter, the median frame period per modality over all streams (s) and the number of
    frames fed. Remarks about the input are appended to ``notes``."""
    notes = notes if notes is not None else []
    tally, cost = Tally(), CostMeter()
    moving = moving_gestures(vocab)
    changes = state_changing_gestures(vocab)
    stops = frozenset(vocab.stop_gestures)
    periods: dict[str, list[float]] = {}
    frames = 0
    has_hand = any(g.modality == "hand" for g in vocab.gestures.values())
    for name, stream, given in streams:
        labels = _own_modality(given, vocab, name, notes)
        flt = FrameFilter(filter_preset) if filter_preset is not None else None
        mirror = vocab.recognizer() if mirror_hands and has_hand else None
        res = run_stream(stream, vocab.recognizer(), cost, frame_filter=flt, mirror=mirror)
        frames += res.frames
        for m in sorted(set(res.span) | {lab.modality for lab in labels}):
            period = res.frame_period.get(m, math.nan)
            periods.setdefault(m, []).append(period)
            score = score_run(labels, res.events, modality=m, gestures=vocab.gestures,
                              moving=moving, stops=stops, span=res.span.get(m), lead=lead,
                              slack=slack, changes=changes)
            tally.add(score, vocab, stops=stops, frame_period=period, where=name)
    med = {m: float(np.nanmedian(v)) for m, v in periods.items() if not all(map(math.isnan, v))}
    return tally, cost, med, frames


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
            streams: Iterable = _streams_jsonl(args.jsonl)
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
                       for r in runs)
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
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(_plain(report.data), indent=1,
                                                  allow_nan=False) + "\n", encoding="utf-8")
        except OSError as e:
            print(f"eval_recognition: cannot write {args.json}: {e.strerror or e}",
                  file=sys.stderr)
            return 1
    return 0


def _plain(obj: Any) -> Any:
    """``obj`` as strict JSON values: NaN and infinities become null, numpy scalars Python."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


if __name__ == "__main__":
    sys.exit(main())
