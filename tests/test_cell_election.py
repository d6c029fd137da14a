"""The cell's election state machine (gesture_bridge.cell.election) and its simulation."""

from __future__ import annotations

import pytest

from gesture_bridge.cell.election import (
    Ballot,
    Beat,
    CellAgent,
    CellMessageError,
    Decision,
    ElectionConfig,
    decode,
    encode,
    winner_of,
)
from gesture_bridge.cell.simulation import simulate


class Net:
    """Agents on one clock; messages delivered at once unless a link is cut."""

    def __init__(self, names, t: float = 0.0, config: ElectionConfig | None = None) -> None:
        self.t = t
        self.config = config or ElectionConfig()
        self.agents = {n: CellAgent(n, names, i + 1, t, self.config) for i, n in enumerate(names)}
        self.cut: set[tuple[str, str]] = set()
        self.dead: set[str] = set()
        self.cues: list[tuple[str, str]] = []

    def flush(self) -> None:
        for _ in range(50):
            moved = False
            for name, a in self.agents.items():
                out, a.outbox = a.outbox, []
                for c in a.cues:
                    self.cues.append((name, c.cue))
                a.cues.clear()
                if name in self.dead:
                    continue
                for msg in out:
                    for other, b in self.agents.items():
                        if other != name and other not in self.dead \
                                and (name, other) not in self.cut:
                            b.on_message(msg, self.t)
                            moved = True
            if not moved:
                return

    def run(self, seconds: float, step: float = 0.01) -> None:
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t += step
            for name, a in self.agents.items():
                if name not in self.dead:
                    a.tick(self.t)
            self.flush()

    def selected(self) -> list[str]:
        return [n for n, a in self.agents.items() if n not in self.dead and a.selected(self.t)]

    def see(self, scores: dict[str, float | None]) -> None:
        for name, s in scores.items():
            self.agents[name].on_skeleton(self.t, s)
        self.flush()

    def reach(self, name: str, score: float) -> None:
        self.agents[name].on_reach(self.t, score)
        self.flush()


def cell(names=("r1", "r2", "r3")) -> Net:
    net = Net(list(names))
    net.run(0.3)  # beats: everyone heard
    return net


def test_the_robot_with_the_smallest_score_is_selected_and_the_others_are_told_not_me():
    net = cell()
    net.see({"r1": 0.4, "r2": 0.1, "r3": None})
    net.reach("r1", 0.4)
    net.reach("r2", 0.1)  # the same reach, seen by r2 a little later: joins
    net.run(0.05)
    assert net.selected() == ["r2"]
    assert ("r2", "selected") in net.cues
    assert ("r1", "not me") in net.cues and ("r3", "not me") in net.cues
    assert len({d.key for a in net.agents.values() for d in a.decisions}) == 1


def test_ties_go_to_the_lowest_id():
    ballots = [Ballot((1, "r2"), (), v, 1, "score", 0.2) for v in ("r3", "r2")]
    assert winner_of(ballots) == "r2"
    assert winner_of([Ballot((1, "r2"), (), "r1", 1, "miss")]) is None


def test_a_robot_without_a_skeleton_abstains_and_says_so():
    net = cell()
    net.see({"r1": 0.3, "r2": 0.2})  # r3 sees nobody
    net.reach("r2", 0.2)
    net.run(0.2)  # r3 waits its window for a skeleton, then abstains
    assert ("r3", "no skeleton") in net.cues
    assert net.selected() == ["r2"]


def test_a_member_that_dies_mid_election_leaves_nobody_selected_and_the_winner_unsure():
    net = cell()
    net.see({"r1": 0.1, "r2": 0.3})
    net.dead.add("r3")  # r3's ballot never comes
    net.reach("r1", 0.1)
    net.run(0.6)
    assert net.selected() == []
    assert ("r1", "unsure") in net.cues
    # past exclude_after the dead member is left out and the two remaining (a majority) elect
    net.run(net.config.exclude_after)
    net.see({"r1": 0.1, "r2": 0.3})
    net.reach("r1", 0.1)
    net.run(0.05)
    assert net.selected() == ["r1"]


def test_two_robot_cell_with_one_gone_selects_nobody():
    net = cell(("r1", "r2"))
    net.dead.add("r2")
    net.run(net.config.exclude_after + 0.2)
    net.see({"r1": 0.1})
    net.reach("r1", 0.1)
    net.run(0.6)
    assert net.selected() == []
    assert ("r1", "unsure") in net.cues


def test_a_partitioned_holder_lets_go_before_the_others_select_another():
    net = cell()
    net.see({"r1": 0.1, "r2": 0.3, "r3": 0.5})
    net.reach("r1", 0.1)
    net.run(0.05)
    assert net.selected() == ["r1"]
    for other in ("r2", "r3"):  # r1 alone on its side
        net.cut |= {("r1", other), (other, "r1")}
    seen_two = False
    for _ in range(int((net.config.exclude_after + 0.5) / 0.05)):
        net.run(0.05)
        seen_two |= len(net.selected()) > 1
    assert "r1" not in net.selected() and ("r1", "unsure") in net.cues
    net.see({"r2": 0.1, "r3": 0.4})
    net.reach("r2", 0.1)
    net.run(0.05)
    assert net.selected() == ["r2"] and not seen_two


def test_a_newer_election_deselects_the_holder():
    net = cell()
    net.see({"r1": 0.1, "r2": 0.3, "r3": None})
    net.reach("r1", 0.1)
    net.run(1.2)
    net.see({"r1": None, "r2": 0.1, "r3": None})
    net.reach("r2", 0.1)
    net.run(0.05)
    assert net.selected() == ["r2"]
    assert ("r1", "deselected") in net.cues


def test_an_idle_selection_times_out():
    net = Net(["r1", "r2", "r3"], config=ElectionConfig(idle_timeout=0.5))
    net.run(0.3)
    net.see({"r1": 0.1, "r2": 0.3, "r3": 0.3})
    net.reach("r1", 0.1)
    net.run(0.2)
    net.agents["r1"].on_activity(net.t)
    net.run(0.4)
    assert net.selected() == ["r1"]
    net.run(0.2)
    assert net.selected() == [] and ("r1", "timeout") in net.cues


def test_a_second_agent_with_the_same_id_is_never_selected():
    net = cell(("r1", "r2"))
    impostor = CellAgent("r1", ["r1", "r2"], 99, net.t)
    impostor.tick(net.t)
    for msg in impostor.outbox:
        net.agents["r1"].on_message(msg, net.t)
    net.see({"r1": 0.1, "r2": 0.3})
    net.reach("r1", 0.1)
    net.run(0.1)
    assert net.selected() == []


def test_messages_round_trip_and_bad_ones_name_the_field():
    msgs = [Beat("r1", 7, 3, (2, "r2"), (("r2", 9, 4),)),
            Ballot((2, "r2"), (("r1", 7), ("r2", 9)), "r1", 7, "score", 0.25, ("r3",)),
            Ballot((2, "r2"), (("r1", 7),), "r1", 7, "no_skeleton"),
            Decision((2, "r2"), "r1", "r2", "closest", (("r1", "score", 0.25),))]
    for m in msgs:
        assert decode(encode(m)) == m
    with pytest.raises(CellMessageError, match="score"):
        decode(b'{"type":"ballot","key":[1,"r1"],"roster":[],"voter":"r1","inc":1,'
               b'"outcome":"score"}')
    with pytest.raises(CellMessageError, match="outcome 'maybe'"):
        decode(b'{"type":"ballot","key":[1,"r1"],"roster":[],"voter":"r1","inc":1,'
               b'"outcome":"maybe"}')
    with pytest.raises(CellMessageError, match="not JSON"):
        decode(b"\xff")
    with pytest.raises(CellMessageError, match="type 'vote'"):
        decode(b'{"type":"vote"}')


def test_config_refuses_a_lease_longer_than_the_exclusion():
    with pytest.raises(ValueError, match="exclude_after"):
        ElectionConfig(hold_lease=2.0, exclude_after=2.0)
    with pytest.raises(ValueError, match="window"):
        ElectionConfig(window=-1)
    with pytest.raises(ValueError, match="roster"):
        CellAgent("r9", ["r1", "r2"], 1, 0.0)


def test_simulated_elections_with_faults_never_select_two_robots():
    res = simulate(200, seed=7, loss=0.1, delay=0.01, dup=0.1, crash=0.05)
    assert res.double_selections == 0, res.summary()
    assert res.decidable_success_rate > 0.8, res.summary()
    clean = simulate(100, seed=8, loss=0.0, delay=0.001, dup=0.0, crash=0.0)
    assert clean.double_selections == 0
    assert clean.decidable_success_rate == 1.0, clean.summary()


@pytest.mark.slow
def test_ten_thousand_simulated_elections_never_select_two_robots():
    res = simulate(10_000, seed=13, loss=0.05, delay=0.005, dup=0.05, crash=0.02)
    assert res.double_selections == 0, res.summary()
    assert res.decidable_success_rate > 0.95, res.summary()
