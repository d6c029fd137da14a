"""The one scorer: recognition events of a stream against its ground-truth labels.

Per stream and modality (events and labels of the other modality are apart), with the
windows of :mod:`gesture_bridge.evaluation.windows`:

- a performed gesture label ``L`` is *recognized as* G' by the first ``start`` event in
  its window (any gesture of its modality); correct if G' = G, *missed* (``none``) if no
  start falls in it. Later starts in the window are *repeats* (counted, not scored). The
  first start decides, so a confusion is not hidden by a later correct start;
- a stop gesture is *missed* when no ``start`` of it falls in its window, whatever came
  first;
- *decision latency* of a correct recognition: ``event.t - L.start`` (s; the label starts
  when the posture is reached, the hand pose formed, the swipe's stroke begun). It may be
  negative: a posture often matches during the transition into it;
- *background time*: the modality's span outside every gesture window. A start there of a
  gesture that moves the robot (:func:`moving_gestures`) is a *false trigger*, of another
  gesture *spurious*; of a state-changing one (:func:`state_changing_gestures`) also an
  *unintended state change*.

A label whose gesture the vocabulary does not define (idle, random motion, the
performer's hand acts) is background, never a performance.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

from decoder.protocol import ProtocolError, parse_request
from gesture_bridge.frames import GroundTruth
from gesture_bridge.recognizers import GestureEvent
from gesture_bridge.sources.performer import HAND_ACTS
from gesture_bridge.vocabulary import Gesture, Vocabulary

from .windows import LEAD_S, SLACK_S, gesture_windows, inside, outside_length, window_start

__all__ = ["NONE", "PLACEHOLDER_SAMPLES", "STATE_KINDS", "UNLABELLED", "Outcome", "RunScore",
           "Tally", "latency_bound", "moving_gestures", "own_modality", "score_run",
           "score_stream", "state_changing_gestures"]

NONE = "none"
"""Confusion column of a performed gesture no start fell on."""
UNLABELLED = "unlabelled"
"""Background row of time that no label covers."""
PLACEHOLDER_SAMPLES = {"arm": "left", "speed": "0.5", "target": "0.5 0 -0.1", "approach": "0.1"}
"""Values for a binding's placeholders, to parse the command it would send."""
STATE_KINDS = ("arm switch", "mode change", "program change", "pointing confirm")
"""Kinds of unintended state change, in report order."""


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
        within = [e for e in starts if w.start <= e.t <= w.end]
        first = within[0] if within else None
        g = w.label.gesture
        score.outcomes.append(Outcome(
            gesture=g, modality=modality, recognized=first.gesture if first else None,
            latency=first.t - w.label.start if first is not None and first.gesture == g
            else None,
            stroke=w.label.end - w.label.start,
            stop_seen=any(e.gesture == g for e in within),
            repeats=max(0, len(within) - 1)))
    background = sorted((lab for lab in mine if lab.gesture not in gestures),
                        key=lambda g: g.start)
    regions = [(lab.gesture, window_start(lab, 0.0), lab.end) for lab in background]
    if span is None:
        ends = [lab.end for lab in mine] + [e.t for e in starts]
        begins = [window_start(lab, 0.0) for lab in mine] + [e.t for e in starts]
        span = (min(begins), max(ends)) if ends else (0.0, 0.0)
    total = outside_length(span[0], span[1], windows)
    labelled = 0.0
    for row, a, b in regions:
        length = outside_length(max(a, span[0]), min(b, span[1]), windows)
        score.exposure_s[row] = score.exposure_s.get(row, 0.0) + length
        score.background_spans[row] += 1
        labelled += length
    if total - labelled > 1e-6:
        score.exposure_s[UNLABELLED] = total - labelled
    quiet = [True] * len(regions)
    for e in starts:
        if inside(e.t, windows):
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
    """Gestures bound, in at least one mode, to a request that moves the robot
    (:attr:`decoder.protocol.Request.moves_robot`): a JOG, a primitive; not a null binding
    like OPEN_PALM, not STOP/HALT, not a controller directive (``@arm``, ``@mode``...)."""
    out = set()
    for name in vocab.gestures:
        for mode in vocab.modes or (None,):
            cmd = vocab.command_for(name, mode, **PLACEHOLDER_SAMPLES)
            if cmd is None or cmd.lstrip().startswith("@"):
                continue
            try:
                moves = parse_request(cmd).moves_robot
            except ProtocolError:  # loading checked the bindings; a placeholder sample may not fit
                moves = True
            if moves:
                out.add(name)
    return frozenset(out)


def state_changing_gestures(vocab: Vocabulary) -> dict[str, str]:
    """Gesture → kind of state change its start makes in some mode: a binding to ``@arm``
    (an arm switch), ``@mode`` (a mode change), ``@task``/``@save`` (a program change) or a
    ``{target}`` binding (a pointing confirm); gestures that change nothing are left out."""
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


def own_modality(labels: Sequence[GroundTruth], vocab: Vocabulary, where: str,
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


@dataclass(slots=True)
class Tally:
    """Everything scored, summed over streams."""

    confusion: dict[str, Counter] = field(default_factory=dict)
    """Modality → Counter of (row, column)."""
    performed: Counter = field(default_factory=Counter)
    correct: Counter = field(default_factory=Counter)
    latency: dict[str, list[float]] = field(default_factory=dict)
    """Gesture → decision latency (s) of each correct recognition."""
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


def score_stream(tally: Tally, vocab: Vocabulary, labels: Sequence[GroundTruth],
                 events: Sequence[GestureEvent], *, where: str,
                 spans: Mapping[str, tuple[float, float]] | None = None,
                 frame_periods: Mapping[str, float] | None = None,
                 lead: float = LEAD_S, slack: float = SLACK_S,
                 notes: list[str] | None = None) -> list[RunScore]:
    """Score one stream's events against its labels, every modality it has, into ``tally``.

    ``spans``: modality → (first, last) frame time (s; a modality without one spans its
    labels and events); ``frame_periods``: modality → median frame period (s; for the
    latency bound, NaN where unknown); ``where`` names the stream in the tally's lists;
    remarks about the labels (:func:`own_modality`) are appended to ``notes``. Returns the
    score of each modality, in name order.
    """
    labels = own_modality(labels, vocab, where, notes if notes is not None else [])
    spans = spans or {}
    periods = frame_periods or {}
    moving = moving_gestures(vocab)
    changes = state_changing_gestures(vocab)
    stops = frozenset(vocab.stop_gestures)
    out = []
    for m in sorted(set(spans) | {lab.modality for lab in labels}):
        score = score_run(labels, events, modality=m, gestures=vocab.gestures, moving=moving,
                          stops=stops, span=spans.get(m), lead=lead, slack=slack,
                          changes=changes)
        tally.add(score, vocab, stops=stops, frame_period=periods.get(m, math.nan),
                  where=where)
        out.append(score)
    return out
