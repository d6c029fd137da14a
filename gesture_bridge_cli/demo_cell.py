"""``gesture-bridge demo cell``: two robots, two Kinects, one person, an election over Zenoh.

A UR5 (r1) and a Baxter (r2) stand 2 m apart, 2 m in front of the person, each with its
own decoder (a process of its own, as a user starts it) and its own simulated Kinect
(:class:`gesture_bridge.sources.performer.selection.Kinect`: its own noise, dropouts and
the paper's 10 % skeleton-acquisition failure per interaction). Each robot's agent
(:class:`gesture_bridge_cli.agent.RobotAgent`) reads only its own Kinect, in that sensor's
own camera space, and the two meet on a Zenoh fabric on loopback (no root needed).

The person (:class:`~gesture_bridge.sources.performer.selection.CellPerformer`) reaches
towards r1, then towards r2, then points left. Printed: each election (who opened it,
every robot's ballot, the winner, and how long the decision took as an observer on the
fabric saw it), every cue, and what each robot did (its commands and the decoder's
replies, and the commands it withheld while not selected).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from gesture_bridge.cell.election import Ballot, Decision
from gesture_bridge.cell.fabric import CellFabric, FabricConfig
from gesture_bridge.frames import BodyFrame, GroundTruth
from gesture_bridge.sources.base import Source
from gesture_bridge.sources.performer.selection import Act, CellPerformer, Kinect, Person
from gesture_bridge_cli.agent import AgentOptions, MonotonicPaced, RobotAgent
from gesture_bridge_cli.bench.campaign import DecoderProcess

__all__ = ["KinectSource", "cell_performance", "main", "run_cell_demo"]

ROBOTS = (("r1", "ur5", -1.0), ("r2", "baxter", 1.0))
"""(id, decoder robot, x of its Kinect in the room, m): 2 m apart, 2 m from the person."""
DISTANCE = 2.0


class KinectSource(Source):
    """One Kinect's frames of a performance, in its own camera space (``frame="sensor"``)."""

    kind = "body"

    def __init__(self, name: str, frames: list[BodyFrame], labels: list[GroundTruth]) -> None:
        super().__init__(f"performer:{name}", frame="sensor")
        self._frames = frames
        self.labels = list(labels)

    def iter_frames(self) -> Iterator[BodyFrame]:
        for f in self._frames:
            yield BodyFrame(f.timestamp, f.layout, f.joints.copy(), f.confidence.copy(),
                            frame_id=f.frame_id)


def cell_performance(interactions: list[list[Act]], t0: float, seed: int, *,
                     kinects: list[Kinect] | None = None
                     ) -> tuple[dict[str, list[BodyFrame]], list[GroundTruth],
                                list[dict[str, bool]]]:
    """Each interaction (a list of acts) its own performance (a fresh chance of skeleton
    acquisition, as the paper saw per interaction), back to back from ``t0`` (this host's
    monotonic clock, so agents in separate processes replay it in step): the frames of each
    Kinect, the labels, and which Kinects acquired the skeleton in each interaction."""
    kinects = kinects or [Kinect(name, (x, DISTANCE, 0.7), 0.0,
                                 noise=0.010 + 0.004 * i).facing((0.0, 0.0, 1.1))
                          for i, (name, _, x) in enumerate(ROBOTS)]
    person = Person(height=1.75).facing_point((0.0, DISTANCE))
    frames: dict[str, list[BodyFrame]] = {k.name: [] for k in kinects}
    labels: list[GroundTruth] = []
    acquired: list[dict[str, bool]] = []
    t = t0
    for i, acts in enumerate(interactions):
        perf = CellPerformer(kinects, acts, person=person, seed=seed * 100 + i, t0=t,
                             lead_in=0.6)
        for k in kinects:
            frames[k.name] += perf.frames(k.name)
        labels += perf.labels
        acquired.append(dict(perf.acquired))
        t = perf.end
    return frames, labels, acquired


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Observer:
    """The fabric as an onlooker sees it: ballots, decisions and cues with arrival times."""

    def __init__(self) -> None:
        self.first_ballot: dict[tuple, float] = {}
        self.ballots: dict[tuple, dict[str, Ballot]] = {}
        self.decisions: dict[tuple, dict[str, tuple[Decision, float]]] = {}
        self.cues: list[dict] = []

    def on_message(self, msg) -> None:
        now = time.monotonic()
        if isinstance(msg, Ballot):
            self.first_ballot.setdefault(msg.key, now)
            self.ballots.setdefault(msg.key, {})[msg.voter] = msg
        elif isinstance(msg, Decision):
            self.decisions.setdefault(msg.key, {}).setdefault(msg.sender, (msg, now))

    def on_event(self, body: dict) -> None:
        if body.get("kind") == "event":
            self.cues.append(body)


async def run_cell_demo(seed: int = 4) -> int:
    started = time.monotonic()
    print("== A cell of two robots: reach to select, point to send "
          "(the multi-robot paper, §III.E) ==")
    with tempfile.TemporaryDirectory(prefix="gb-cell-") as work:
        decoders = []
        for name, robot, _ in ROBOTS:
            Path(work, name).mkdir()
            decoders.append(DecoderProcess(robot=robot, workdir=str(Path(work, name))))
        await asyncio.gather(*(asyncio.to_thread(d.start) for d in decoders))
        for (name, robot, x), d in zip(ROBOTS, decoders, strict=True):
            print(f"{name}: {robot} decoder on 127.0.0.1:{d.port}; its Kinect at x={x:+.1f} m, "
                  f"{DISTANCE:.0f} m from the person, facing them")
        try:
            return await _run(decoders, seed, started)
        finally:
            await asyncio.gather(*(asyncio.to_thread(d.close) for d in decoders))


async def _run(decoders: list[DecoderProcess], seed: int, started: float) -> int:
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    story = [[Act("reach", 1.4, target="r1", arm="right")],
             [Act("reach", 1.4, target="r2", arm="left")],
             [Act("point_left", 1.2)]]
    t0 = time.monotonic() + 3.0  # the agents connect and hear each other's beats first
    frames, labels, acquired = cell_performance(story, t0, seed)
    print(f"\nthe person: {', then '.join(_act_text(a[0]) for a in story)} "
          f"({max(f[-1].timestamp for f in frames.values() if f) - t0:.1f} s)")
    for i, acq in enumerate(acquired):
        lost = [k for k, ok in acq.items() if not ok]
        if lost:
            print(f"  {_act_text(story[i][0])}: the Kinect of {', '.join(lost)} never "
                  "acquires the skeleton (the paper's ~10 % of interactions)")
    observer = _Observer()
    obs = CellFabric(FabricConfig("demo", None, connect=(endpoint,)),
                     on_message=observer.on_message, on_event=observer.on_event)
    lines: dict[str, list[str]] = {name: [] for name, _, _ in ROBOTS}
    agents: list[RobotAgent] = []
    for i, ((name, _robot, _x), dec) in enumerate(zip(ROBOTS, decoders, strict=True)):
        opts = AgentOptions(robot_id=name, cell="demo", roster=[n for n, _, _ in ROBOTS],
                            source=f"performer:{name}", decoder=f"127.0.0.1:{dec.port}",
                            fabric_listen=(endpoint,) if i == 0 else (),
                            fabric_connect=(endpoint,) if i else (), enable=True, linger=1.0)
        src = MonotonicPaced(KinectSource(name, frames[name], labels))
        agents.append(RobotAgent(opts, out=lines[name].append, source=src))
    obs.open()
    try:
        await asyncio.gather(*(a.run() for a in agents))
        await asyncio.sleep(0.2)
    finally:
        obs.close()
    _print_elections(observer)
    print("\n== Cues (each robot's own clock: monotonic seconds from the performance's start) ==")
    for cue in sorted(observer.cues, key=lambda c: c.get("t", 0.0)):
        print(f"  {cue['t'] - t0:7.2f}  {cue['robot']}: {cue['cue']:11} {cue.get('detail', '')}")
    print("\n== What each robot did ==")
    ok = True
    for agent in agents:
        name = agent.cell.name
        cmds = [r for r in agent.report.commands
                if r.command.kind != "refresh" and r.command.gesture != "-"]
        print(f"{name}: selected {agent.selections}×, {agent.forwarded} commands forwarded "
              f"while selected, {agent.withheld} withheld while not")
        for rec in cmds:
            print(f"    {rec.command.t - t0:7.2f}  {rec.command.gesture:12} "
                  f"{rec.command.line:32} → {rec.reply}")
    sel = {a.cell.name: [c for c in observer.cues if c["robot"] == a.cell.name
                         and c["cue"] == "selected"] for a in agents}
    # the story: r1 selected on the first reach, r2 on the second, r2 sent left
    first, second = _reach_windows(labels, t0)
    ok &= _selected_within(sel["r1"], first, t0) or not acquired[0]["r1"]
    ok &= _selected_within(sel["r2"], second, t0) or not acquired[1]["r2"]
    jogs = [r for r in agents[1].report.commands if r.command.gesture == "point_left"]
    r1_jogs = [r for r in agents[0].report.commands if r.command.gesture == "point_left"]
    ok &= (bool(jogs) or not acquired[2]["r2"] or not acquired[1]["r2"]) and not r1_jogs
    print(f"\ndemo took {time.monotonic() - started:.0f} s: "
          + ("every step as intended" if ok else "NOT as intended (see above)"))
    if not ok:
        for name, ls in lines.items():
            print(f"--- {name} feedback ---")
            for line in ls[-40:]:
                print("   ", line)
    return 0 if ok else 1


def _act_text(act: Act) -> str:
    return f"{act.kind} {act.target}" if act.target else act.kind


def _reach_windows(labels: list[GroundTruth], t0: float) -> list[tuple[float, float]]:
    return [(lab.start - t0, lab.end - t0 + 1.0) for lab in labels if lab.gesture == "reach"]


def _selected_within(cues: list[dict], window: tuple[float, float], t0: float) -> bool:
    return any(window[0] <= c["t"] - t0 <= window[1] for c in cues)


def _print_elections(obs: _Observer) -> None:
    print("\n== Elections (as an observer on the fabric saw them) ==")
    if not obs.first_ballot:
        print("  none: no robot recognized a reach")
    for key in sorted(obs.first_ballot):
        ballots = obs.ballots.get(key, {})
        decs = obs.decisions.get(key, {})
        parts = []
        for voter in sorted(ballots):
            b = ballots[voter]
            parts.append(f"{voter} {b.score:.3f} m" if b.outcome == "score"
                         else f"{voter} {b.outcome.replace('_', ' ')}")
        winners = {d.winner for d, _ in decs.values()}
        took = max((t for _, t in decs.values()), default=math.nan) - obs.first_ballot[key]
        winner = ", ".join(sorted(w or "nobody" for w in winners)) or "undecided"
        reasons = "; ".join(sorted({d.reason for d, _ in decs.values()}))
        print(f"  election {key[0]} opened by {key[1]}: {'; '.join(parts)} → {winner} "
              f"({reasons}; all {len(decs)} decided {took * 1e3:.1f} ms after the first ballot)")


def main(args=None) -> int:
    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(run_cell_demo(getattr(args, "seed", None) or 4))
    return 130
