"""A randomized, discrete-event simulation of the cell's election (pure: no sockets, no threads).

:func:`simulate` runs ``n`` elections among ``agents`` real :class:`~.election.CellAgent`
state machines over a simulated broadcast network that loses, delays and duplicates
every message independently per receiver, with clocks that run at different rates,
and with agents that crash mid-election (crash-stop: their in-flight messages still
arrive) and restart later as new incarnations. It checks the safety claim exactly:
whenever an agent becomes selected, no other agent may be selected at that instant
(selection only starts at an event, and every agent's :meth:`~.election.CellAgent.selected`
is evaluated there on its own clock). It also counts how often the robot the person
reached for ended up selected.

Each election: the person reaches towards one robot (the *target*, drawn at random).
Each robot sees the skeleton with probability ``1 − no_skeleton`` (the paper's ~10 %
acquisition failures); the target's reach score is 2-40 cm, every other robot's sphere
is also met with probability ``overlap`` (the paper's close geometry), with a larger
score, else the half-line misses it. A robot whose sphere is met recognizes the reach
after a random 0-150 ms (recognizer hold and sensor timing); every robot that sees the
person reports a frame every 100 ms for 0.6 s.
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
from dataclasses import dataclass, field

from .election import CellAgent, ElectionConfig, Message

__all__ = ["SimulationResult", "simulate"]


@dataclass
class SimulationResult:
    """What :func:`simulate` counted."""

    elections: int
    intended: int = 0
    """Elections after which the robot the person reached for was selected."""
    wrong: int = 0
    """Elections after which another robot was selected."""
    nothing: int = 0
    """Elections after which no robot was selected."""
    decidable: int = 0
    """Elections whose target was up and saw the skeleton (the others cannot select it)."""
    intended_decidable: int = 0
    double_selections: int = 0
    """Instants at which a robot became selected while another one was: must be 0."""
    crashes: int = 0
    deliveries: int = 0
    lost: int = 0
    duplicated: int = 0
    latencies: list[float] = field(default_factory=list)
    """First reach recognized → the target selected, simulated seconds."""
    cues: dict[str, int] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return self.intended / self.elections if self.elections else 0.0

    @property
    def decidable_success_rate(self) -> float:
        return self.intended_decidable / self.decidable if self.decidable else 0.0

    def latency_percentile(self, q: float) -> float:
        if not self.latencies:
            return math.nan
        xs = sorted(self.latencies)
        return xs[min(len(xs) - 1, int(q / 100.0 * len(xs)))]

    def summary(self) -> str:
        p = self.params
        lines = [
            f"{self.elections} simulated elections, {int(p.get('agents', 0))} agents, "
            f"loss {p.get('loss', 0):.0%}, delay mean {p.get('delay', 0) * 1e3:.0f} ms, "
            f"duplication {p.get('dup', 0):.0%}, crash {p.get('crash', 0):.0%} per election "
            f"(seed {int(p.get('seed', 0))})",
            f"  double selections: {self.double_selections} (must be 0)",
            f"  intended robot selected: {self.intended}/{self.elections} "
            f"({self.success_rate:.1%}); of the {self.decidable} whose target was up and saw "
            f"the person: {self.decidable_success_rate:.1%}",
            f"  another robot selected: {self.wrong}; none: {self.nothing}; crashes: "
            f"{self.crashes}",
            f"  reach → selected p50 {self.latency_percentile(50) * 1e3:.1f} ms, "
            f"p99 {self.latency_percentile(99) * 1e3:.1f} ms (simulated network)",
            f"  messages delivered {self.deliveries}, lost {self.lost}, duplicated "
            f"{self.duplicated}; cues " + ", ".join(f"{k} {v}" for k, v in
                                                  sorted(self.cues.items())),
        ]
        return "\n".join(lines)


class _Slot:
    """One robot: its agent (None while crashed) and its clock."""

    def __init__(self, name: str, rate: float, offset: float) -> None:
        self.name, self.rate, self.offset = name, rate, offset
        self.agent: CellAgent | None = None
        self.next_tick = math.inf
        self.was_selected = False

    def local(self, t: float) -> float:
        return self.offset + self.rate * t

    def global_(self, local: float) -> float:
        return (local - self.offset) / self.rate


def simulate(n: int = 10_000, seed: int = 0, loss: float = 0.05, delay: float = 0.005,
             dup: float = 0.05, crash: float = 0.02, *, agents: int = 3,
             no_skeleton: float = 0.1, overlap: float = 0.5,
             config: ElectionConfig | None = None) -> SimulationResult:
    """Run ``n`` elections; see the module docstring.

    ``loss`` and ``dup`` are per message and receiver; ``delay`` is the mean of an
    exponential delay (s) added to 0.2 ms; ``crash`` the probability that one robot
    crashes during an election (it restarts 0.5-3 s later). The clocks run at rates
    within ``config.clock_drift`` of each other and start at random offsets.
    """
    for name, v in (("loss", loss), ("dup", dup), ("crash", crash),
                    ("no_skeleton", no_skeleton), ("overlap", overlap)):
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"simulate: {name} must be in [0, 1], got {v}")
    if delay < 0 or agents < 1 or n < 0:
        raise ValueError("simulate: need delay >= 0, agents >= 1, n >= 0")
    cfg = config or ElectionConfig()
    rng = random.Random(seed)
    names = [f"r{i + 1}" for i in range(agents)]
    drift = cfg.clock_drift * 0.9
    slots = {m: _Slot(m, 1.0 + rng.uniform(-drift, drift), rng.uniform(0, 1e4)) for m in names}
    res = SimulationResult(elections=n, params={
        "agents": agents, "loss": loss, "delay": delay, "dup": dup, "crash": crash,
        "seed": seed})
    heap: list[tuple[float, int, str, object]] = []
    seq = itertools.count()

    def push(t: float, kind: str, payload: object) -> None:
        heapq.heappush(heap, (t, next(seq), kind, payload))

    def start(slot: _Slot, t: float) -> None:
        slot.agent = CellAgent(slot.name, names, rng.getrandbits(62), slot.local(t), cfg)
        slot.was_selected = False
        settle(slot, t)

    def settle(slot: _Slot, t: float) -> None:
        """After an agent ran: send its messages, count its cues, check, schedule it."""
        agent = slot.agent
        if agent is None:
            return
        out, agent.outbox = agent.outbox, []
        for msg in out:
            broadcast(slot.name, msg, t)
        cues, agent.cues = agent.cues, []
        for c in cues:
            res.cues[c.cue] = res.cues.get(c.cue, 0) + 1
        now_sel = agent.selected(slot.local(t))
        if now_sel and not slot.was_selected:
            for other in slots.values():
                if other is not slot and other.agent is not None \
                        and other.agent.selected(other.local(t)):
                    res.double_selections += 1
            on_selected(slot.name, t)
        slot.was_selected = now_sel
        due = slot.global_(agent.next_deadline())
        if due <= t:  # due now (or a rounding of the clock conversion): after this instant
            due = t + 1e-6
        if due < slot.next_tick:
            slot.next_tick = due
            push(due, "tick", slot.name)

    def broadcast(sender: str, msg: Message, t: float) -> None:
        for m in names:
            if m == sender:
                continue
            if rng.random() < loss:
                res.lost += 1
                continue
            push(t + 2e-4 + rng.expovariate(1.0 / delay) if delay else t + 2e-4,
                 "deliver", (m, msg))
            if rng.random() < dup:
                res.duplicated += 1
                push(t + 2e-4 + (rng.expovariate(1.0 / delay) if delay else 0.0),
                     "deliver", (m, msg))

    current: dict[str, object] = {"target": None, "t0": math.inf, "latency_done": True}

    def on_selected(name: str, t: float) -> None:
        if name == current["target"] and not current["latency_done"]:
            res.latencies.append(t - float(current["t0"]))
            current["latency_done"] = True

    for slot in slots.values():
        start(slot, 0.0)
    t = 3.0 * cfg.exclude_after  # let the beats settle first
    schedule: list[float] = []
    for _ in range(n):
        schedule.append(t)
        t += rng.uniform(cfg.join_within + 0.2, cfg.join_within + 0.6)
    for k, t0 in enumerate(schedule):
        push(t0, "reach", k)
        push(t0 + cfg.join_within + 0.15, "check", k)

    while heap:
        t, _, kind, payload = heapq.heappop(heap)
        if kind == "deliver":
            to, msg = payload  # type: ignore[misc]
            slot = slots[to]
            if slot.agent is None:
                continue
            res.deliveries += 1
            slot.agent.on_message(msg, slot.local(t))
            settle(slot, t)
        elif kind == "tick":
            slot = slots[payload]  # type: ignore[index]
            if t != slot.next_tick:
                continue  # superseded
            slot.next_tick = math.inf
            if slot.agent is not None:
                slot.agent.tick(slot.local(t))
                settle(slot, t)
        elif kind == "frame":
            name, score = payload  # type: ignore[misc]
            slot = slots[name]
            if slot.agent is not None:
                slot.agent.on_skeleton(slot.local(t), score)
                settle(slot, t)
        elif kind == "recognized":
            name, score = payload  # type: ignore[misc]
            slot = slots[name]
            if slot.agent is not None:
                slot.agent.on_reach(slot.local(t), score)
                settle(slot, t)
                if current["t0"] == math.inf or t < float(current["t0"]):
                    current["t0"] = t
        elif kind == "reach":
            _reach(rng, names, slots, push, t, res, current, no_skeleton, overlap, crash)
        elif kind == "crash":
            slot = slots[payload]  # type: ignore[index]
            if slot.agent is not None:
                slot.agent = None
                slot.was_selected = False
                res.crashes += 1
                push(t + rng.uniform(0.5, 3.0), "restart", slot.name)
        elif kind == "restart":
            start(slots[payload], t)  # type: ignore[index]
        elif kind == "check":
            held = [s.name for s in slots.values()
                    if s.agent is not None and s.agent.selected(s.local(t))]
            if current["target"] in held:
                res.intended += 1
                if current["decidable"]:
                    res.intended_decidable += 1
            elif held:
                res.wrong += 1
            else:
                res.nothing += 1
            if len(held) > 1:
                res.double_selections += 1
            if payload == n - 1:
                break
    return res


def _reach(rng: random.Random, names: list[str], slots: dict[str, _Slot], push, t: float,
           res: SimulationResult, current: dict, no_skeleton: float, overlap: float,
           crash: float) -> None:
    target = rng.choice(names)
    best = rng.uniform(0.02, 0.4)
    current.update(target=target, t0=math.inf, latency_done=False)
    sees = {m: rng.random() >= no_skeleton for m in names}
    current["decidable"] = sees[target] and slots[target].agent is not None
    if current["decidable"]:
        res.decidable += 1
    for m in names:
        if not sees[m]:
            continue
        if m == target:
            score: float | None = best
        elif rng.random() < overlap:
            score = rng.uniform(best + 0.05, 1.0)
        else:
            score = None
        lag = rng.uniform(0.0, 0.15)
        for k in range(7):
            push(t + lag * 0.5 + 0.1 * k, "frame", (m, score))
        if score is not None:
            push(t + lag, "recognized", (m, score))
    if rng.random() < crash:
        push(t + rng.uniform(0.0, 0.3), "crash", rng.choice(names))

