"""Recognition runs: feed labelled frame streams to a vocabulary's recognizers, time every
``feed``, and score the events (:mod:`gesture_bridge.evaluation.scoring`).

Streams: recordings, or K seeded random performers (:func:`synthetic_runs`:
:func:`gesture_bridge.sources.performer.random_performer_params` for body size, noise,
tremor, dropouts, facing, handedness, and a flicker of the hand's extended flags drawn in
:data:`FLICKER`), each performing every gesture it knows N times with idle, random motion
and, for the hand, rest, wave, flap and away as background.

Cost: ``time.perf_counter_ns()`` around every ``recognizer.feed(frame)``, by frame
category (:func:`frame_key`). With a mirror recognizer every one-hand frame is also fed,
mirrored (:func:`mirrored_hand`), as the second hand of a two-hand frame, so that the
two-hand cost is measured on a performer who shows one hand.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from gesture_bridge.frames import BodyFrame, GroundTruth, Hand, HandFrame, TrackingFrame
from gesture_bridge.frames import mirrored_hand as reflect_hand
from gesture_bridge.recognizers import GestureEvent, GestureRecognizer
from gesture_bridge.sources.performer import (
    BODY_GESTURES,
    HAND_ACTS,
    HAND_GESTURES,
    Performer,
    make_script,
    random_performer_params,
)
from gesture_bridge.tracking.filters import FrameFilter
from gesture_bridge.vocabulary import Vocabulary

from .scoring import Tally, score_stream
from .windows import LEAD_S, SLACK_S

__all__ = ["FLICKER", "GAP_IDLE_S", "LAYOUTS", "MAX_BLOCK_S", "MIRROR_ID_OFFSET", "CostMeter",
           "StreamResult", "SyntheticRun", "evaluate", "frame_key", "mirrored_hand",
           "run_stream", "synthetic_runs"]

GAP_IDLE_S = 1.0
"""Idle after every synthetic gesture (s)."""
MAX_BLOCK_S = 600.0
"""Longest single idle/random step of a synthetic script (s); longer blocks are split."""
LAYOUTS = ("coco18", "kinect_v2")
FLICKER = (0.02, 0.15)
"""Range of the performers' extended-flag flicker (``PerformerSpec.flicker``)."""
MIRROR_ID_OFFSET = 1_000_000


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


def frame_key(frame: TrackingFrame) -> str:
    """Cost category of a frame: ``body:LAYOUT`` or ``hand:N`` (N hands)."""
    if isinstance(frame, BodyFrame):
        return f"body:{frame.layout}"
    return f"hand:{len(frame.hands)}"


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


def run_stream(frames: Iterable[TrackingFrame], recognizer: GestureRecognizer, cost: CostMeter, *,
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


def evaluate(vocab: Vocabulary, streams: Iterable[tuple[str, Iterable[TrackingFrame],
                                                         list[GroundTruth]]], *,
             filter_preset: str | None, slack: float = SLACK_S, lead: float = LEAD_S,
             mirror_hands: bool = True, notes: list[str] | None = None
             ) -> tuple[Tally, CostMeter, dict[str, float], int]:
    """Run and score every stream ``(name, frames, labels)``; returns the tally, the cost
    meter, the median frame period per modality over all streams (s) and the number of
    frames fed. Remarks about the input are appended to ``notes``."""
    notes = notes if notes is not None else []
    tally, cost = Tally(), CostMeter()
    periods: dict[str, list[float]] = {}
    frames = 0
    has_hand = any(g.modality == "hand" for g in vocab.gestures.values())
    for name, stream, given in streams:
        flt = FrameFilter(filter_preset) if filter_preset is not None else None
        mirror = vocab.recognizer() if mirror_hands and has_hand else None
        res = run_stream(stream, vocab.recognizer(), cost, frame_filter=flt, mirror=mirror)
        frames += res.frames
        scores = score_stream(tally, vocab, given, res.events, where=name, spans=res.span,
                              frame_periods=res.frame_period, lead=lead, slack=slack,
                              notes=notes)
        for s in scores:
            periods.setdefault(s.modality, []).append(res.frame_period.get(s.modality,
                                                                           math.nan))
    med = {m: float(np.nanmedian(v)) for m, v in periods.items() if not all(map(math.isnan, v))}
    return tally, cost, med, frames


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
                   idle_minutes: float, layouts: Sequence[str] = LAYOUTS
                   ) -> Iterator[SyntheticRun]:
    """The performers' streams, lazily: for performer k, one body and one hand stream
    (each only if the vocabularies have gestures of that modality the performer knows).

    Each stream: ``repetitions`` rounds of the modality's gestures in a seeded order, each
    followed by :data:`GAP_IDLE_S` of idle; after each round random motion then idle,
    ``idle_minutes * 60 / (performers * repetitions)`` seconds each (the hand also as long
    a rest and a third as long each of its other acts). Body performer k uses
    ``layouts[k % len(layouts)]``.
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
