"""The multi-robot paper's experiments in simulation: Table I (gestures), Table II (selection).

The paper (../shared/papers/multi-robot-selection-reaching.md, §IV) ran ten trials of a
five-step script with one robot (Table I: point right, reach, none, point left, reach;
reaching 18/20, pointing and none 10/10, the two failures skeletons not acquired within
15 s) and twenty selections with two robots (Table II: 9/10 with the robots 2 m apart at
the user, spheres barely overlapping, and 9/10 with the spheres overlapping ~50 %; the
failures again skeletons not acquired).

Here the cell performer (:mod:`gesture_bridge.sources.performer.selection`) performs
them in front of simulated Kinects, each robot runs ``vocabularies/select_robot.yaml``'s
recognizers on its own Kinect's frames in its own camera space, and for Table II every
robot runs the cell's real election state machine
(:class:`gesture_bridge.cell.election.CellAgent`) over a lossless in-memory broadcast
(0.5-3 ms per message): each body frame reports the reach recognizer's current score
(:meth:`~gesture_bridge.recognizers.reach.ReachRecognizer.current_score`, None when that
frame does not reach), a recognized reach opens or joins an election with the gesture's
score. The winner rule is the election's; :func:`run_cell` is the one place that drives it.

Trials (drawn from the seed):

- the person: 1.5-1.95 m tall, aiming from between the dominant eye (right 7 in 10) and
  the shoulder (0-50 %), aim error σ 2°, arm drift 2-4°, tremor 1-5 mm;
- each Kinect: σ 8-20 mm joint noise (hands 1.5×), 0-4 % dropped and 0-2 % inferred
  joints, 0-2 % lost frames, 0.5-0.9 m high, turned towards the person within ±8°, and
  skeleton acquisition failing in ``acquisition_failure`` (0.10) of the performances;
- Table I: one robot 1.5-2.8 m in front of the person, who faces it within ±15°; each
  step of the script is its own performance (so each may lose its skeleton);
- Table II: two robots side by side, ``spacing`` apart (far: 2 m; overlap: the distance
  at which two 1 m spheres share half their volume, 0.69 m), 1.5-2.5 m from the person,
  who faces between them within ±15° and turns 0-70 % of the way to the one reached for;
  one reach in five wavers (first held 0.2-0.45 s towards the other robot).

Attempts. When the robot reached for does not end up selected (or a gesture's skeleton
was not acquired) the person hears it (the ``no skeleton`` / ``not me`` cues, the paper's
sad sound) and tries again, up to ``attempts`` times (3). Reported: the first attempt
(the paper's measure) and after the retries (the figure that counts against the goals),
with Wilson 95 % intervals; for Table I also the recognizer alone (attempts whose
skeleton was acquired). A gesture is recognized when its ``start`` event comes between
the act's beginning and 0.6 s after its end and no other gesture starts then; ``none``
when nothing starts.
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesture_bridge.cell.geometry import DEFAULT_REACH_RADIUS, centre_distance_for_overlap
from gesture_bridge.frames import BodyFrame
from gesture_bridge.recognizers import GestureRecognizer
from gesture_bridge.recognizers.reach import ReachRecognizer
from gesture_bridge.sources.performer.selection import Act, CellPerformer, Kinect, Person
from gesture_bridge.vocabulary import load_vocabulary
from gesture_bridge.vocabulary.model import Vocabulary

__all__ = [
    "GEOMETRIES", "GOALS", "PAPER_TABLE_I", "PAPER_TABLE_II", "SCRIPT", "VOCABULARY", "Geometry",
    "GestureTally", "SelectionTally", "gesture_trial", "none_trial", "run_cell",
    "selection_trial", "table_i", "table_ii",
]

VOCABULARY = Path(__file__).resolve().parents[2] / "vocabularies" / "select_robot.yaml"
SCRIPT: tuple[str, ...] = ("point_right", "reach", "none", "point_left", "reach")
"""The paper's scenario-1 script as one robot sees it (Table I's columns)."""
PAPER_TABLE_I: dict[str, tuple[int, int]] = {
    "point_right": (10, 10), "point_left": (10, 10), "reach": (18, 20), "none": (10, 10)}
PAPER_TABLE_II: dict[str, tuple[int, int]] = {"far": (9, 10), "overlap": (9, 10)}
GOALS: dict[str, float] = {"selection": 0.99, "reach": 0.99, "pointing": 0.99}
"""Issue 13's goals: selection at both geometries, reach and pointing recognition."""
LATE = 0.6
"""A gesture's start may come this long (s) after its act's end (the release of a hold)."""


@dataclass(frozen=True, slots=True)
class Geometry:
    """Two robots side by side, ``spacing`` (m) apart where they wait for the person."""

    name: str
    spacing: float
    description: str


GEOMETRIES: dict[str, Geometry] = {
    "far": Geometry("far", 2.0, "robots 3 m apart at the start, 2 m at the user: the "
                                "spheres barely overlap"),
    "overlap": Geometry("overlap", centre_distance_for_overlap(DEFAULT_REACH_RADIUS, 0.5),
                        "as close as possible: the spheres share ~50 % of their volume"),
}


# --- people and sensors ----------------------------------------------------------------

def random_person(rng: np.random.Generator, position: tuple[float, float] = (0.0, 0.0),
                  facing: float = 0.0) -> Person:
    return Person(height=float(rng.uniform(1.5, 1.95)), position=position, facing=facing,
                  aim_from_shoulder=float(rng.uniform(0.0, 0.5)),
                  aim_error=math.radians(2.0),
                  dominant_eye="right" if rng.random() < 0.7 else "left",
                  tremor=float(rng.uniform(0.001, 0.005)),
                  drift=math.radians(float(rng.uniform(2.0, 4.0))))


def random_kinect(rng: np.random.Generator, name: str, xy: tuple[float, float],
                  look_at: tuple[float, float, float], acquisition_failure: float) -> Kinect:
    k = Kinect(name, (xy[0], xy[1], float(rng.uniform(0.5, 0.9))), 0.0,
               noise=float(rng.uniform(0.008, 0.02)), dropout=float(rng.uniform(0.0, 0.04)),
               inferred=float(rng.uniform(0.0, 0.02)), frame_drop=float(rng.uniform(0.0, 0.02)),
               acquisition_failure=acquisition_failure).facing(look_at)
    err = math.radians(8.0)
    return Kinect(k.name, k.position, k.heading + float(rng.uniform(-err, err)),
                  k.pitch + float(rng.uniform(-err / 2, err / 2)), k.noise, k.dropout,
                  k.inferred, k.frame_drop, k.acquisition_failure, k.rate)


class RobotPipeline:
    """One robot's recognizers (the vocabulary's) over its own Kinect's frames."""

    def __init__(self, vocab: Vocabulary) -> None:
        recognizers = vocab.recognizers()
        self.recognizer = GestureRecognizer(recognizers)
        self.reach = next((r for r in recognizers if isinstance(r, ReachRecognizer)), None)
        if self.reach is None:
            raise ValueError(f"vocabulary {vocab.name!r} has no reach gesture")
        self.reach_name = self.reach.gestures[0]

    def feed(self, frame: BodyFrame) -> list[str]:
        """The gestures that start on this frame."""
        return [e.gesture for e in self.recognizer.feed(frame) if e.phase == "start"]


# --- Table I ---------------------------------------------------------------------------

@dataclass
class GestureTally:
    """Per gesture of the script: attempts, acquisitions and outcomes."""

    trials: int = 0
    first: int = 0
    """Recognized at the first attempt."""
    retried: int = 0
    """Recognized within the attempts."""
    with_skeleton: int = 0
    """Attempts whose skeleton was acquired."""
    recognized: int = 0
    """Of those, recognized (the recognizer alone)."""
    confusions: dict[str, int] = field(default_factory=dict)


def gesture_trial(seed: int, vocab: Vocabulary, *, acquisition_failure: float = 0.10,
                  attempts: int = 3) -> list[tuple[str, int | None, list[tuple[bool, set[str]]]]]:
    """One Table I trial: for each step of :data:`SCRIPT`, (gesture, the attempt (1-based)
    that recognized it or None, per attempt (skeleton acquired, gestures started))."""
    rng = np.random.default_rng([seed, 1])
    d = float(rng.uniform(1.5, 2.8))
    person = random_person(rng)
    person = person.facing_point((0.0, d))
    person = Person(person.height, person.position,
                    person.facing + math.radians(float(rng.uniform(-15, 15))),
                    person.aim_from_shoulder, person.aim_error, person.dominant_eye,
                    person.tremor, person.drift)
    kinect = random_kinect(rng, "r1", (0.0, d), (0.0, 0.0, 1.1), acquisition_failure)
    out = []
    t0 = 0.0
    for step, gesture in enumerate(SCRIPT):
        hold = float(rng.uniform(1.0, 1.6)) if gesture != "none" else 4.0
        act = Act(gesture, hold, target="r1") if gesture == "reach" else Act(gesture, hold)
        tries: list[tuple[bool, set[str]]] = []
        ok_at: int | None = None
        for attempt in range(attempts):
            perf = CellPerformer([kinect], [act], person=person, t0=t0,
                                 seed=int(rng.integers(2**31)) + step * 7 + attempt)
            t0 = perf.end
            if not perf.acquired["r1"]:
                tries.append((False, set()))
                continue
            label = perf.labels[0]
            pipe = RobotPipeline(vocab)
            began = label.start - 1.5 if gesture != "none" else label.start
            seen: set[str] = set()
            for frame in perf.frames("r1"):
                for g in pipe.feed(frame):
                    if began <= frame.timestamp <= label.end + LATE:
                        seen.add(g)
            tries.append((True, seen))
            want = set() if gesture == "none" else {gesture}
            if seen == want:
                ok_at = attempt + 1
            break  # only a lost skeleton (the sad sound) makes the person try again
        out.append((gesture, ok_at, tries))
    return out


def table_i(trials: int, seed: int = 0, *, acquisition_failure: float = 0.10,
            attempts: int = 3, vocab: Vocabulary | None = None) -> dict[str, GestureTally]:
    """Table I over ``trials`` trials of the script."""
    vocab = vocab or load_vocabulary(VOCABULARY)
    tally = {g: GestureTally() for g in ("point_right", "point_left", "reach", "none")}
    for k in range(trials):
        for gesture, ok_at, tries in gesture_trial(seed * 1_000_003 + k, vocab,
                                                   acquisition_failure=acquisition_failure,
                                                   attempts=attempts):
            t = tally[gesture]
            t.trials += 1
            t.first += ok_at == 1
            t.retried += ok_at is not None
            want = set() if gesture == "none" else {gesture}
            for acquired, seen in tries:
                if acquired:
                    t.with_skeleton += 1
                    t.recognized += seen == want
                    if seen != want:
                        key = "+".join(sorted(seen)) or "nothing"
                        t.confusions[key] = t.confusions.get(key, 0) + 1
    return tally


# --- Table II: the cell ---------------------------------------------------------------

@dataclass
class CellRun:
    """What one performance did in the cell."""

    selected_end: list[str]
    """Robots selected when the performance ended."""
    ever_selected: set[str]
    double_selections: int
    reached: set[str]
    """Robots whose reach recognizer fired."""
    latencies: list[float]
    """A robot's own reach recognized → that robot selected within 1 s (simulated seconds)."""
    cues: list[tuple[float, str, str]]
    acquired: dict[str, bool] = field(default_factory=dict)
    """Which robots' Kinects acquired the skeleton in this performance."""


def run_cell(perf: CellPerformer, vocab: Vocabulary, agents: dict, *,
             rng: random.Random, network: tuple[float, float] = (0.0005, 0.003)) -> CellRun:
    """Drive every robot's recognizer and election agent (``agents``: name →
    :class:`~gesture_bridge.cell.election.CellAgent`, kept across performances) through
    ``perf``'s frames, the agents' messages over a lossless broadcast delayed uniformly in
    ``network`` (s). Time is the performance's; all agents share it."""
    heap: list[tuple[float, int, str, object]] = []
    seq = itertools.count()
    names = list(agents)
    pipes = {m: RobotPipeline(vocab) for m in names}
    for m in names:
        for f in perf.frames(m):
            heapq.heappush(heap, (f.timestamp, next(seq), "frame", (m, f)))
    next_tick = dict.fromkeys(names, math.inf)
    run = CellRun([], set(), 0, set(), [], [], dict(perf.acquired))
    recognized_at = dict.fromkeys(names, math.inf)
    was = dict.fromkeys(names, False)

    def settle(m: str, t: float) -> None:
        a = agents[m]
        out, a.outbox = a.outbox, []
        for msg in out:
            for other in names:
                if other != m:
                    heapq.heappush(heap, (t + rng.uniform(*network), next(seq), "deliver",
                                          (other, msg)))
        cues, a.cues = a.cues, []
        run.cues.extend((c.t, c.robot, c.cue) for c in cues)
        now_sel = a.selected(t)
        if now_sel and not was[m]:
            run.ever_selected.add(m)
            if any(agents[o].selected(t) for o in names if o != m):
                run.double_selections += 1
            if 0.0 <= t - recognized_at[m] <= 1.0:  # its own reach's election, not a later one
                run.latencies.append(t - recognized_at[m])
            recognized_at[m] = math.inf
        was[m] = now_sel
        due = max(a.next_deadline(), t)
        if due < next_tick[m]:
            next_tick[m] = due
            heapq.heappush(heap, (due, next(seq), "tick", m))

    t = perf.start
    for m in names:
        was[m] = agents[m].selected(t)
        settle(m, t)
    while heap:
        t, _, kind, payload = heapq.heappop(heap)
        if t > perf.end:
            break
        if kind == "frame":
            m, frame = payload  # type: ignore[misc]
            started = pipes[m].feed(frame)
            p = pipes[m]
            agents[m].on_skeleton(t, p.reach.current_score(p.reach_name))
            if p.reach_name in started:
                run.reached.add(m)
                recognized_at[m] = min(recognized_at[m], t)
                score = p.reach.score(p.reach_name)
                if score is not None:  # a start always has one (its frame reached)
                    agents[m].on_reach(t, score)
            settle(m, t)
        elif kind == "deliver":
            m, msg = payload  # type: ignore[misc]
            agents[m].on_message(msg, t)
            settle(m, t)
        else:
            m = payload  # type: ignore[assignment]
            if t != next_tick[m]:
                continue
            next_tick[m] = math.inf
            agents[m].tick(t)
            settle(m, t)
    t = perf.end
    for m in names:
        agents[m].tick(t)
        settle(m, t)
    run.selected_end = [m for m in names if agents[m].selected(t)]
    return run


def new_agents(names: Sequence[str], now: float, rng: random.Random) -> dict:
    """One election agent per robot, as each robot's process starts it."""
    from gesture_bridge.cell.election import CellAgent

    return {m: CellAgent(m, names, rng.getrandbits(62), now) for m in names}


@dataclass
class SelectionTally:
    """Table II counts of one geometry."""

    trials: int = 0
    first: int = 0
    retried: int = 0
    wrong_final: int = 0
    """Trials that ended with another robot selected."""
    transient_wrong: int = 0
    """Trials in which the other robot was selected at some moment (e.g. a waver)."""
    both_reached: int = 0
    """First attempts where both robots recognized the reach (the election was needed)."""
    no_skeleton_first: int = 0
    """First attempts where the robot reached for had no skeleton."""
    double_selections: int = 0
    latencies: list[float] = field(default_factory=list)
    none_trials: int = 0
    false_selections: int = 0
    """``none`` trials (fidgeting, no reach) that selected a robot."""


def _cell_layout(rng: np.random.Generator, geometry: Geometry, acquisition_failure: float
                 ) -> tuple[list[Kinect], float]:
    d = float(rng.uniform(1.5, 2.5))
    half = geometry.spacing / 2.0
    kinects = [random_kinect(rng, m, (x, d), (0.0, 0.0, 1.1), acquisition_failure)
               for m, x in (("r1", -half), ("r2", half))]
    return kinects, d


def selection_trial(seed: int, geometry: Geometry, vocab: Vocabulary, *,
                    acquisition_failure: float = 0.10, attempts: int = 3,
                    waver: float = 0.2) -> tuple[int | None, str, list[CellRun]]:
    """One Table II trial: (the attempt that selected the robot reached for or None, that
    robot, each attempt's :class:`CellRun`)."""
    rng = np.random.default_rng([seed, 2])
    prng = random.Random(seed)
    kinects, d = _cell_layout(rng, geometry, acquisition_failure)
    intended = "r1" if rng.random() < 0.5 else "r2"
    other = "r2" if intended == "r1" else "r1"
    person = random_person(rng).facing_point((0.0, d))
    tx = -geometry.spacing / 2 if intended == "r1" else geometry.spacing / 2
    turn = math.atan2(-tx, d) - person.facing
    person = Person(person.height, person.position,
                    person.facing + math.radians(float(rng.uniform(-15, 15)))
                    + float(rng.uniform(0.0, 0.7)) * turn,
                    person.aim_from_shoulder, person.aim_error, person.dominant_eye,
                    person.tremor, person.drift)
    agents = new_agents([k.name for k in kinects], 0.0, prng)
    runs: list[CellRun] = []
    t0 = 3.0  # the agents have heard each other's beats
    for attempt in range(attempts):
        hold = float(rng.uniform(1.0, 1.6))
        act = Act("waver", hold, target=intended, decoy=other) if rng.random() < waver \
            else Act("reach", hold, target=intended)
        perf = CellPerformer(kinects, [act], person=person, t0=t0,
                             seed=int(rng.integers(2**31)) + attempt)
        run = run_cell(perf, vocab, agents, rng=prng)
        runs.append(run)
        t0 = perf.end
        if run.selected_end == [intended]:
            return attempt + 1, intended, runs
    return None, intended, runs


def none_trial(seed: int, geometry: Geometry, vocab: Vocabulary, *,
               acquisition_failure: float = 0.10) -> CellRun:
    """A person fidgeting in front of the two robots for 6 s, reaching for neither."""
    rng = np.random.default_rng([seed, 3])
    kinects, d = _cell_layout(rng, geometry, acquisition_failure)
    person = random_person(rng).facing_point((0.0, d))
    agents = new_agents([k.name for k in kinects], 0.0, random.Random(seed))
    perf = CellPerformer(kinects, [Act("none", 6.0)], person=person, t0=3.0,
                         seed=int(rng.integers(2**31)))
    return run_cell(perf, vocab, agents, rng=random.Random(seed + 1))


def table_ii(trials: int, seed: int = 0, *, geometries: Sequence[str] = ("far", "overlap"),
             acquisition_failure: float = 0.10, attempts: int = 3, waver: float = 0.2,
             none_trials: int | None = None, vocab: Vocabulary | None = None,
             progress: Callable[[str], None] | None = None) -> dict[str, SelectionTally]:
    """Table II over ``trials`` selections per geometry (and ``none_trials`` fidgeting
    trials, default a tenth of ``trials``)."""
    vocab = vocab or load_vocabulary(VOCABULARY)
    out: dict[str, SelectionTally] = {}
    n_none = max(1, trials // 10) if none_trials is None else none_trials
    for g in geometries:
        geometry = GEOMETRIES[g]
        tally = SelectionTally()
        for k in range(trials):
            ok_at, intended, runs = selection_trial(
                seed * 1_000_003 + k, geometry, vocab, acquisition_failure=acquisition_failure,
                attempts=attempts, waver=waver)
            tally.trials += 1
            tally.first += ok_at == 1
            tally.retried += ok_at is not None
            final = runs[-1].selected_end
            tally.wrong_final += bool(final) and final != [intended]
            tally.transient_wrong += any(set(r.ever_selected) - {intended} for r in runs)
            tally.both_reached += runs[0].reached == {"r1", "r2"}
            tally.no_skeleton_first += not runs[0].acquired[intended]
            tally.double_selections += sum(r.double_selections for r in runs)
            tally.latencies.extend(x for r in runs for x in r.latencies)
            if progress is not None and (k + 1) % 100 == 0:
                progress(f"{g}: {k + 1}/{trials}")
        for k in range(n_none):
            run = none_trial(seed * 1_000_003 + 500_000 + k, geometry, vocab,
                             acquisition_failure=acquisition_failure)
            tally.none_trials += 1
            tally.false_selections += bool(run.ever_selected)
            tally.double_selections += run.double_selections
        out[g] = tally
    return out
