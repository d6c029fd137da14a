"""The paper's Table 2 on the two-sensor simulation (issue 12): a few trials on a fixed seed,
enough to fail when the fusion stops helping or the printed rule stops being worse."""

from __future__ import annotations

import pytest

from gesture_bridge.evaluation import fusion_experiment as fe


@pytest.mark.slow
def test_fusion_is_at_least_each_sensor_and_beats_the_printed_rule_palm_up():
    trials = []
    rows = fe.table2(8, seed=0, on_trial=trials.append)
    assert [r.gesture for r in rows] == list(fe.GESTURES) and len(trials) == 24
    for r in rows:
        bottom, side, fused = r.correct
        assert fused >= bottom and fused >= side, r
    up = {r.gesture: r for r in rows if fe.POSES[r.gesture].palm == "up"}
    assert set(up) == {"PALM_UP_GRASP", "PINCH_THUMB_RING"}
    for r in up.values():
        assert r.correct[2] > r.paper, r
    # what the bottom sensor gets wrong palm up is what the palm hides from it: the curled
    # fingers (Fig. 8b, 8c), never only a straight finger it sees
    for t in trials:
        if t.gesture == "PINCH_THUMB_RING" and t.label["bottom"] != t.gesture:
            assert set(t.wrong("bottom", fe.FINGER_TOL_DEG)) & {"thumb", "ring"}
            assert not t.tracked["bottom"][3]
