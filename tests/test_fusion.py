"""Two hand sensors as one (gesture_bridge.tracking.fusion): the features from joint
positions, Algorithm 1 rule by rule, element actions, the palm sensor's hysteresis, a stalled
sensor degrading to the other, and two identical sensors giving back their input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.frames import HandFrame
from gesture_bridge.sources.replay import check_frame
from gesture_bridge.tracking.fusion import (
    FEATURES,
    FusionConfig,
    FusionError,
    HandFusion,
    Status,
    algorithm1,
    finger_features,
    palm_angle,
    rebuild_fingers,
)

R, D, S = Status.RISING, Status.DECLINE, Status.STABLE
RATE = 110.0
SENSORS = sim.paper_sensors()  # bottom (the paper's B) first, then side


def _states(curl: np.ndarray, roll_deg: float | np.ndarray = 0.0) -> np.ndarray:
    """States (F, 11) of a right hand at (0, 0, 0.2) m with all five fingers at ``curl``."""
    st = np.zeros((len(curl), 11))
    st[:, 2] = 0.2
    st[:, 5] = np.radians(roll_deg)
    st[:, 6:11] = np.asarray(curl)[:, None]
    return st


def _close_and_open() -> tuple[np.ndarray, np.ndarray]:
    """0.3 s open, 0.4 s closing to a fist, 0.3 s fist, 0.4 s opening, 0.3 s open."""
    seg = [np.zeros(33), np.linspace(0.0, 1.0, 44), np.ones(33), np.linspace(1.0, 0.0, 44),
           np.zeros(33)]
    curl = np.concatenate(seg)
    return np.arange(curl.size) / RATE, curl


# --- features -------------------------------------------------------------------------

def test_features_are_the_performers_flexion_sum_and_splay():
    t = np.arange(3) / RATE
    frames = sim.hand_frames(_states(np.array([0.0, 0.5, 1.0])), t)
    flex = [finger_features(f.hands[0])[0] for f in frames]
    lat = finger_features(frames[0].hands[0])[1]
    # fingers 2-5: the sum of the three joint flexions, 245 deg per unit curl
    for curl, th in zip((0.0, 0.5, 1.0), flex, strict=True):
        assert np.allclose(np.degrees(th[1:]), 245.0 * curl, atol=1e-6)
    # the lateral angle is the splay (+ toward the thumb): 6, 0, -6, -13 deg
    assert np.allclose(np.degrees(lat[1:]), [6.0, 0.0, -6.0, -13.0], atol=1e-6)


def test_features_do_not_depend_on_the_extended_flags():
    frame = sim.hand_frames(_states(np.array([0.5])), np.zeros(1))[0]
    before = np.concatenate(finger_features(frame.hands[0]))
    for f in frame.hands[0].fingers:
        f.extended = not f.extended
    assert np.array_equal(np.concatenate(finger_features(frame.hands[0])), before)


def test_rebuilt_fingers_have_the_asked_angles_and_keep_mcp_and_bone_lengths():
    hand = sim.hand_frames(_states(np.array([0.3])), np.zeros(1))[0].hands[0]
    ts, tl = finger_features(hand)
    fingers = rebuild_fingers(hand, ts + 0.4, tl - 0.1)
    moved = sim.hand_frames(_states(np.array([0.3])), np.zeros(1))[0].hands[0]
    moved.fingers = fingers
    ts2, tl2 = finger_features(moved)
    assert np.allclose(ts2[1:], ts[1:] + 0.4, atol=1e-9)
    assert np.allclose(tl2[1:], tl[1:] - 0.1, atol=1e-9)
    for a, b in zip(hand.fingers, fingers, strict=True):
        assert np.allclose(a.joints[0], b.joints[0])
        assert np.allclose(np.linalg.norm(np.diff(a.joints, axis=0), axis=1),
                           np.linalg.norm(np.diff(b.joints, axis=0), axis=1))


def test_palm_angle_is_zero_facing_the_sensor_and_the_side_sensor_sees_a_rolled_palm():
    frames = sim.hand_frames(_states(np.zeros(3), np.array([0.0, 120.0, 180.0])), np.zeros(3))
    normals = [f.hands[0].palm_normal for f in frames]
    bottom = [math.degrees(palm_angle(n, SENSORS["bottom"])) for n in normals]
    side = [math.degrees(palm_angle(n, SENSORS["side"])) for n in normals]
    assert bottom == pytest.approx([0.0, 120.0, 180.0], abs=1e-6)
    assert side == pytest.approx([120.0, 0.0, 60.0], abs=1e-6)


# --- Algorithm 1 ------------------------------------------------------------------------

@pytest.mark.parametrize(("b", "s", "palm_b", "palm_s", "expected"), [
    (S, S, 0.1, 0.2, "held"),       # both stable: the last fused value is kept
    (R, R, 0.1, 0.2, "larger"),     # line 15-16
    (D, D, 0.1, 0.2, "smaller"),    # line 17-18
    (R, S, 0.9, 0.2, "B"),          # line 19-20: B moving, S stable (whatever the palm)
    (D, S, 0.9, 0.2, "B"),
    (S, R, 0.1, 0.9, "S"),          # line 21-22
    (S, D, 0.1, 0.9, "S"),
    (R, D, 0.1, 0.2, "B"),          # line 27-28: B's palm angle is the smaller
    (D, R, 0.1, 0.2, "B"),
    (R, D, 0.2, 0.2, "B"),          # a tie goes to B (^Bθp <= ^Sθp)
    (R, D, 0.3, 0.2, "S"),          # the missing else branch: S's is the smaller
    (D, R, 0.3, 0.2, "S"),
])
def test_algorithm_1_rule_by_rule(b, s, palm_b, palm_s, expected):
    values = {"held": 5.0, "B": 1.0, "S": 2.0, "larger": 2.0, "smaller": 1.0}
    out = algorithm1(b, s, 1.0, 2.0, palm_b, palm_s, 5.0)
    assert float(out) == values[expected]
    # the larger and smaller rules look at the values, not at which sensor
    if expected in ("larger", "smaller"):
        assert float(algorithm1(b, s, 2.0, 1.0, palm_b, palm_s, 5.0)) == values[expected]


def test_algorithm_1_works_element_wise():
    out = algorithm1(np.array([S, R, D]), np.array([S, R, D]), np.array([1.0, 1.0, 1.0]),
                     np.array([2.0, 2.0, 2.0]), 0.0, 1.0, np.array([7.0, 7.0, 7.0]))
    assert out.tolist() == [7.0, 2.0, 1.0]


# --- status and element actions ------------------------------------------------------------

def _feed(fusion, frames_by_sensor, delay_frames=None):
    """Push frame k of every sensor at time k / RATE (``delay_frames``: a sensor's frames
    shifted later by that many); return the fused frames and per-sensor index statuses."""
    delay_frames = delay_frames or {}
    n = max(len(v) for v in frames_by_sensor.values())
    out, stat = [], {s: [] for s in frames_by_sensor}
    for k in range(n):
        now = k / RATE
        for sensor, frames in frames_by_sensor.items():
            j = k - delay_frames.get(sensor, 0)
            if 0 <= j < len(frames) and frames[j] is not None:
                f = frames[j]
                f = HandFrame(timestamp=now, hands=f.hands, frame_id="G")
                out.append(fusion.push(sensor, f, now))
                st = fusion.statuses(sensor, "right")
                stat[sensor].append(None if st is None else int(st[FEATURES.index(
                    "theta_s_index")]))
    return out, stat


def test_a_closing_hand_is_stable_rising_stable_declining_stable():
    t, curl = _close_and_open()
    frames = sim.hand_frames(_states(curl), t)
    fusion = HandFusion(SENSORS)
    _, stat = _feed(fusion, {"bottom": frames})
    seq = [s for k, s in enumerate(stat["bottom"]) if k == 0 or s != stat["bottom"][k - 1]]
    assert seq == [S, R, S, D, S]


@pytest.mark.parametrize("start, path, kept", [
    (0.5, [0.4, 0.3, 0.2, 0.3, 0.4 + 0.001], D),   # back up by 0.25 deg < 0.5 deg: still D
    (0.2, [0.3, 0.4, 0.5, 0.4, 0.3 - 0.001], R),   # back down by 0.25 deg: still R
])
def test_a_moving_status_keeps_its_direction_through_a_reversal_smaller_than_hysteresis(
        start, path, kept):
    # curl units: 0.001 is 0.245 deg of the index's flexion sum, under direction_hysteresis
    curl = np.array([start] * 8 + path)
    frames = sim.hand_frames(_states(curl), np.arange(curl.size) / RATE)
    _, stat = _feed(HandFusion(SENSORS), {"bottom": frames})
    assert stat["bottom"][8] == kept                 # the motion's first window
    assert stat["bottom"][-1] == kept                # newest - oldest is back within 0.25 deg
    _, flat = _feed(HandFusion(SENSORS, FusionConfig(direction_hysteresis=0.0)),
                    {"bottom": frames})
    assert flat["bottom"][-1] == (R if kept == D else D)


def test_an_element_action_starts_with_the_first_sensor_and_ends_with_the_last():
    t, curl = _close_and_open()
    frames = sim.hand_frames(_states(curl), t)
    fusion = HandFusion(SENSORS)
    _feed(fusion, {"bottom": frames, "side": frames}, delay_frames={"side": 6})
    index = [a for a in fusion.actions if a.feature == "theta_s_index"]
    assert len(index) == 2  # the closing and the opening
    close = index[0]
    # the bottom sensor leaves STABLE within its window of the start of the closing ...
    assert 33 / RATE <= close.start <= (33 + 5) / RATE
    # ... and the delayed side sensor returns last: 6 frames after the bottom one would
    assert (77 + 6) / RATE <= close.end <= (77 + 6 + 5) / RATE
    assert close.start_value == pytest.approx(0.0, abs=1e-9)
    # recorded as the last sensor becomes stable: the fist
    assert math.degrees(close.end_value) == pytest.approx(245.0, abs=1e-6)


def test_one_rising_one_declining_takes_the_sensor_facing_the_palm():
    # the bottom sensor sees the hand close while the side sensor (facing the palm) sees it
    # open: the mixed rule takes the side sensor's value
    t, curl = _close_and_open()
    n = 70
    closing = sim.hand_frames(_states(curl[:n], 120.0), t[:n])
    opening = sim.hand_frames(_states(1.0 - curl[:n], 120.0), t[:n])
    fusion = HandFusion(SENSORS)
    out, stat = _feed(fusion, {"bottom": closing, "side": opening})
    k = next(i for i in range(n) if stat["bottom"][i] == R and stat["side"][i] == D)
    fused = finger_features(out[2 * k + 1].hands[0])[0][1]
    side_avg = np.mean([finger_features(f.hands[0])[0][1] for f in opening[k - 4:k + 1]])
    assert fused == pytest.approx(side_avg, abs=1e-9)


# --- the fused hand -------------------------------------------------------------------------

def test_two_identical_sensors_give_back_their_input():
    t, curl = _close_and_open()
    frames = sim.hand_frames(_states(curl, 20.0), t)
    fusion = HandFusion(SENSORS)
    out, stat = _feed(fusion, {"bottom": frames, "side": frames})
    for k, frame in enumerate(frames):
        fused = out[2 * k + 1]
        check_frame(fused)
        (h,) = fused.hands
        src = frame.hands[0]
        assert np.allclose(h.palm_position, src.palm_position)
        assert np.allclose(h.palm_normal, src.palm_normal)
        th = finger_features(h)[0]
        if stat["bottom"][k] == S and k > 10:
            # stable: the fingers are the input's, flags included for fingers 2-5 (the
            # thumb's is the fused rule's: its chord from w, not the performer's tilted base)
            for a, b in zip(h.fingers, src.fingers, strict=True):
                assert np.allclose(a.joints, b.joints, atol=1e-9)
            assert [f.extended for f in h.fingers][1:] == [f.extended for f in src.fingers][1:]
        else:
            # moving: the 5-frame average of the input (both rising or both declining)
            window = frames[max(0, k - 4):k + 1]
            avg = np.mean([finger_features(f.hands[0])[0] for f in window], axis=0)
            assert np.allclose(th[1:], avg[1:], atol=1e-9)
    assert {h.hand_id for f in out for h in f.hands} == {1}


def test_palm_pose_comes_from_the_sensor_with_the_smaller_palm_angle_with_hysteresis():
    # roll 0 -> 120 deg: the bottom sensor's angle grows 0 -> 120, the side's falls 120 -> 0;
    # equal at 60 deg, the switch comes 10 deg later, at 65 deg roll
    roll = np.linspace(0.0, 120.0, 121)
    frames = sim.hand_frames(_states(np.zeros(roll.size), roll), np.arange(roll.size) / RATE)
    fusion = HandFusion(SENSORS)
    chosen = []
    for k, f in enumerate(frames):
        for sensor in SENSORS:
            fusion.push(sensor, HandFrame(timestamp=k / RATE, hands=f.hands), k / RATE)
        chosen.append(fusion.palm_sensor("right"))
    switch = chosen.index("side")
    assert roll[switch] == pytest.approx(65.0, abs=1.0)
    assert set(chosen[switch:]) == {"side"}
    # back again: it stays on the side sensor until the bottom one is 10 deg better
    for k, f in enumerate(frames[::-1]):
        now = (roll.size + k) / RATE
        for sensor in SENSORS:
            fusion.push(sensor, HandFrame(timestamp=now, hands=f.hands), now)
        chosen.append(fusion.palm_sensor("right"))
    back = chosen.index("bottom", switch)
    assert roll[::-1][back - roll.size] == pytest.approx(55.0, abs=1.0)


def test_a_stalled_sensor_degrades_to_the_other_and_comes_back():
    n = 110
    t = np.arange(n) / RATE
    bottom = sim.hand_frames(_states(np.full(n, 0.2), 120.0), t)
    side = sim.hand_frames(_states(np.full(n, 0.2), 120.0), t)
    for f in side:  # the side sensor (facing the palm: the palm sensor) sees it 2 cm off
        f.hands[0].palm_position = f.hands[0].palm_position + np.array([0.02, 0.0, 0.0])
    stall = 40
    feeds = {"bottom": bottom, "side": side[:stall] + [None] * 40 + side[stall + 40:]}
    fusion = HandFusion(SENSORS, FusionConfig(stale_after=0.1))
    out, _ = _feed(fusion, feeds)
    times = np.array([f.timestamp for f in out])
    palm_x = np.array([f.hands[0].palm_position[0] for f in out])
    stalled = (times > (stall - 1) / RATE + 0.1 + 1e-9) & (times < (stall + 40) / RATE)
    assert stalled.sum() > 20
    assert np.allclose(palm_x[stalled], bottom[0].hands[0].palm_position[0])  # the bottom one
    before = (times > 0.0) & (times < (stall - 1) / RATE)  # at 0 only bottom has spoken
    assert np.allclose(palm_x[before], side[0].hands[0].palm_position[0])     # the side one
    assert np.allclose(palm_x[-5:], side[0].hands[0].palm_position[0])        # back
    kinds = [(e.sensor, e.kind) for e in fusion.events]
    assert kinds == [("side", "stale"), ("side", "live")]
    assert {h.hand_id for f in out for h in f.hands} == {1}


def test_frames_not_in_G_and_unknown_sensors_are_refused():
    fusion = HandFusion(SENSORS)
    frame = sim.hand_frames(_states(np.zeros(1)), np.zeros(1))[0]
    with pytest.raises(FusionError, match="frames in G"):
        fusion.push("bottom", sim.view(frame, SENSORS["bottom"]))
    with pytest.raises(FusionError, match="unknown sensor"):
        fusion.push("top", frame)
    with pytest.raises(FusionError, match="exactly two"):
        HandFusion({"bottom": SENSORS["bottom"]})


def test_as_printed_the_correction_an_action_made_is_kept_while_both_are_stable():
    # Algorithm 1 as printed (no line of sight): the bottom sensor (palm flat to it: the
    # palm sensor) under-reports a closing fist, as an occluded view does; both rise, the
    # larger (the side's) wins, and stays after the action although the palm sensor still
    # says less
    t, curl = _close_and_open()
    n = 105  # up to the end of the fist's pause
    side = sim.hand_frames(_states(curl[:n], 20.0), t[:n])
    bottom = sim.hand_frames(_states(0.6 * curl[:n], 20.0), t[:n])
    fusion = HandFusion(SENSORS, FusionConfig(occlusion=False))
    out, stat = _feed(fusion, {"bottom": bottom, "side": side})
    assert fusion.palm_sensor("right") == "bottom"
    k = n - 1
    assert stat["bottom"][k] == S and stat["side"][k] == S
    fused = math.degrees(finger_features(out[2 * k + 1].hands[0])[0][1])
    assert fused == pytest.approx(245.0, abs=1e-6)
    assert math.degrees(finger_features(bottom[k].hands[0])[0][1]) == pytest.approx(147.0)


@pytest.mark.slow
def test_eval_fusion_prints_calibration_error_and_fusion_cost_as_json(capsys):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "eval_fusion.py"
    spec = importlib.util.spec_from_file_location("eval_fusion", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.main(["--trials", "1", "--seconds", "3", "--pairs", "40", "--table-trials", "2",
                      "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["calibration"]["met"] is True
    assert [r["gesture"] for r in report["table2"]] == ["SIDE_GRASP", "PALM_UP_GRASP",
                                                        "PINCH_THUMB_RING"]
    for row in report["table2"]:
        assert row["trials"] == 2
        for k, name in enumerate(("bottom", "side", "fused")):
            cell = row[name]
            assert cell["low"] <= cell["rate"] <= cell["high"] and 0 <= cell["correct"] <= 2
            assert cell["paper"] == {"SIDE_GRASP": (0.633, 0.867, 0.90),
                                     "PALM_UP_GRASP": (0.20, 0.733, 0.833),
                                     "PINCH_THUMB_RING": (0.067, 0.633, 0.733)}[
                                         row["gesture"]][k]
    assert report["fusion_cost_us"]["pairs"] > 0 and report["fusion_cost_us"]["p50"] > 0.0


def test_a_finger_one_sensor_lost_and_a_hand_only_one_sees_come_from_the_other():
    t, curl = _close_and_open()
    n = 60
    frames = sim.hand_frames(_states(curl[:n], 20.0), t[:n])
    lost = sim.hand_frames(_states(curl[:n], 20.0), t[:n])
    for f in lost:  # the bottom sensor has no ring finger (NaN, as the Leap source gives)
        f.hands[0].fingers[3].joints = np.full((4, 3), np.nan)
    fusion = HandFusion(SENSORS)
    out, _ = _feed(fusion, {"bottom": lost, "side": frames})
    for k in range(10, n):
        fused = out[2 * k + 1]
        check_frame(fused)
        ring = fused.hands[0].fingers[3]
        assert np.all(np.isfinite(ring.joints))  # the side sensor's ring finger
        assert finger_features(fused.hands[0])[0][3] == pytest.approx(
            finger_features(frames[k].hands[0])[0][3], abs=math.radians(15.0))
    assert fusion.palm_sensor("right") == "bottom"
    # a left hand seen by the side sensor only: fused from it alone, with a fused id
    left = sim.hand_frames(_states(np.zeros(1)), np.zeros(1), side="left")[0].hands[0]
    both = HandFrame(timestamp=1.0, hands=(left, frames[0].hands[0]))
    fused = fusion.push("side", both, 1.0)
    assert [h.side for h in fused.hands] == ["left", "right"]
    assert np.allclose(fused.hand("left").palm_position, left.palm_position)
    assert fused.hand("left").hand_id != fused.hand("right").hand_id


@pytest.mark.slow
def test_fused_frames_drive_the_hand_jog_vocabulary_as_one_sensor_does():
    from pathlib import Path

    from gesture_bridge.sources.synthetic import SyntheticSource
    from gesture_bridge.vocabulary import load_vocabulary

    repo = Path(__file__).resolve().parents[1]
    source = SyntheticSource(repo / "vocabularies" / "scripts" / "demo_hand.yaml")
    frames = [f for f in source.iter_frames() if isinstance(f, HandFrame)]
    rng = np.random.default_rng(3)
    side = [sim.view(f, np.eye(4), noise=0.0015, rng=rng, frame_id="G") for f in frames]

    def starts(stream):
        rec = load_vocabulary(repo / "vocabularies" / "hand_jog.yaml").recognizer()
        return [(e.gesture, e.t) for f in stream for e in rec.feed(f) if e.phase == "start"]

    fusion = HandFusion(SENSORS)
    fused = []
    for fb, fs in zip(frames, side, strict=True):
        fusion.push("bottom", fb, fb.timestamp)
        fused.append(fusion.push("side", fs, fs.timestamp))
    alone, together = starts(frames), starts(fused)
    shown = [g.gesture for g in source.labels if g.gesture != "idle"]
    assert [g for g, _ in alone] == shown
    assert [g for g, _ in together] == shown
    assert max(abs(a - b) for (_, a), (_, b) in zip(alone, together, strict=True)) < 0.1


def test_with_both_sensors_silent_the_fused_frame_has_no_hand():
    fusion = HandFusion(SENSORS)
    frame = sim.hand_frames(_states(np.zeros(1)), np.zeros(1))[0]
    assert len(fusion.push("bottom", frame, 0.0).hands) == 1
    fusion.update("side", frame, 0.05)
    assert len(fusion.fused(0.12).hands) == 1   # side still live
    assert fusion.fused(0.2).hands == ()        # both stale: no hand, nothing to recognize
    assert [(e.sensor, e.kind) for e in fusion.events] == [("bottom", "stale"),
                                                           ("side", "stale")]


def test_a_hand_that_leaves_and_comes_back_is_not_given_its_old_correction():
    # first the correction of the test above (the bottom sensor under-reports a fist by
    # 98 deg, the side's larger value is held), then the hand leaves both sensors and comes
    # back open to both, on a tick (both updated, then one fused frame): it comes back in
    # both at once, and nothing of the old hand may be held or added to it
    t, curl = _close_and_open()
    n = 105
    side = sim.hand_frames(_states(curl[:n], 20.0), t[:n])
    bottom = sim.hand_frames(_states(0.6 * curl[:n], 20.0), t[:n])
    gone = sim.hand_frames(_states(np.zeros(3)), np.zeros(3))
    for f in gone:
        f.hands = ()
    back = sim.hand_frames(_states(np.zeros(20), 20.0), np.zeros(20))
    fusion = HandFusion(SENSORS, FusionConfig(occlusion=False))
    out = []
    for k, (fb, fs) in enumerate(zip(bottom + gone + back, side + gone + back, strict=True)):
        now = k / RATE
        fusion.update("bottom", HandFrame(timestamp=now, hands=fb.hands), now)
        fusion.update("side", HandFrame(timestamp=now, hands=fs.hands), now)
        out.append(fusion.fused(now))
    index = FEATURES.index("theta_s_index")
    assert math.degrees(finger_features(out[n - 1].hands[0])[0][index]) == pytest.approx(245.0)
    assert out[n].hands == ()
    for frame in out[n + 3:]:
        assert math.degrees(finger_features(frame.hands[0])[0][index]) == pytest.approx(
            0.0, abs=1e-6)
    ids = {h.hand_id for f in out[n + 3:] for h in f.hands}
    assert len(ids) == 1 and ids != {out[0].hands[0].hand_id}  # a new hand


def test_without_a_time_given_the_arrival_clock_is_used_not_the_sensors_own():
    # the two sensors' clocks are 100 s apart; their frames arrive 5 ms apart locally
    frame = sim.hand_frames(_states(np.zeros(1)), np.zeros(1))[0]
    fusion = HandFusion(SENSORS)
    a = fusion.push("bottom", HandFrame(timestamp=3.0, hands=frame.hands,
                                        arrival_ns=1_000_000_000))
    b = fusion.push("side", HandFrame(timestamp=103.0, hands=frame.hands,
                                      arrival_ns=1_005_000_000))
    assert (a.timestamp, b.timestamp) == pytest.approx((1.0, 1.005))
    assert fusion.live(1.005) == ["bottom", "side"]


def test_eval_fusion_bench_prints_the_cost_per_pair_with_its_command(capsys):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "eval_fusion.py"
    spec = importlib.util.spec_from_file_location("eval_fusion", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.main(["--bench", "--pairs", "40", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["command"] == "python tools/eval_fusion.py --bench --pairs 40 --json"
    assert report["cpu_us_per_pair"]["push"]["p50"] > 0.0
    assert report["cpu_us_per_pair"]["tick"]["p50"] > 0.0


def test_the_palm_gate_keeps_a_sensor_facing_away_from_taking_the_fused_value():
    # the bottom sensor (palm turned 150 deg away) sees the index "close" while the side
    # sensor (facing the palm) sees it still: Algorithm 1 takes the moving one, the gate not
    t, curl = _close_and_open()
    n = 90
    moving = sim.hand_frames(_states(curl[:n], 150.0), t[:n])
    still = sim.hand_frames(_states(np.zeros(n), 150.0), t[:n])
    index = FEATURES.index("theta_s_index")
    out = {}
    for gate in (None, 120.0):
        fusion = HandFusion(SENSORS, FusionConfig(occlusion=False, trust_palm_deg=gate))
        fused, _ = _feed(fusion, {"bottom": moving, "side": still})
        out[gate] = math.degrees(finger_features(fused[-1].hands[0])[0][index])
    assert out[None] > 100.0                       # the paper's rule: B moving, S stable -> B
    assert out[120.0] == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(FusionError, match="trust_palm_deg"):
        FusionConfig(trust_palm_deg=0.0)


# --- occlusion-aware: each sensor's line of sight -----------------------------------------

def test_line_of_sight_sees_a_flat_hand_whole_and_not_a_fist_from_behind():
    from gesture_bridge.tracking.fusion import _Geometry, line_of_sight

    def sight(curl: float, roll: float, sensor: str) -> list[float]:
        h = sim.hand_frames(_states(np.array([curl]), roll), np.zeros(1))[0].hands[0]
        g = _Geometry(h)
        return line_of_sight(g.joints, h.palm_position, g.d, g.n, g.t,
                             SENSORS[sensor][:3, 3]).tolist()

    assert sight(0.0, 0.0, "bottom") == [1.0] * 5
    assert sight(0.95, 180.0, "bottom") == [0.0] * 5      # palm occlusion
    assert sum(sight(0.95, 180.0, "side")[2:]) >= 2.0     # the side sees into the fist
    side_on = sight(0.6, 90.0, "bottom")                  # finger occlusion, hand on its side
    assert side_on[1] < 0.5 and side_on[4] == 1.0


def test_a_sensor_that_cannot_see_a_finger_neither_moves_nor_holds_the_fused_value():
    # palm up (170 deg): the bottom sensor sees the back of a fist; what it reports of the
    # fingers (here: opening, as a drifting guess does) is ignored, by Algorithm 1 as printed
    # it would be taken (B moving, S stable -> B)
    t, curl = _close_and_open()
    n = 90
    fist = sim.hand_frames(_states(np.ones(n), 170.0), t[:n])
    guess = sim.hand_frames(_states(1.0 - 0.6 * curl[:n], 170.0), t[:n])
    index = FEATURES.index("theta_s_index")
    out = {}
    for occlusion in (False, True):
        fusion = HandFusion(SENSORS, FusionConfig(occlusion=occlusion))
        fused, stat = _feed(fusion, {"bottom": guess, "side": fist})
        out[occlusion] = math.degrees(finger_features(fused[-1].hands[0])[0][index])
    assert out[False] < 200.0
    assert out[True] == pytest.approx(245.0, abs=1e-6)
    assert fusion.palm_sensor("right") == "side"
    assert not [a for a in fusion.actions if a.feature == "theta_s_index"]


def test_at_rest_each_finger_comes_from_the_best_view_that_sees_it():
    # both sensors stable after the same closing, the bottom (the better palm angle, 20 deg)
    # reporting the fist 0.1 short: the fused fist is the bottom's, not the larger one
    t, curl = _close_and_open()
    n = 105
    side = sim.hand_frames(_states(curl[:n], 20.0), t[:n])
    bottom = sim.hand_frames(_states(0.9 * curl[:n], 20.0), t[:n])
    fusion = HandFusion(SENSORS)
    out, stat = _feed(fusion, {"bottom": bottom, "side": side})
    k = n - 1
    assert stat["bottom"][k] == S and stat["side"][k] == S
    assert fusion.palm_sensor("right") == "bottom"
    fused = math.degrees(finger_features(out[2 * k + 1].hands[0])[0][1])
    assert fused == pytest.approx(0.9 * 245.0, abs=1e-6)


# --- what real sensors send -----------------------------------------------------------------

def test_whatever_two_messy_sensors_send_the_fusion_takes_without_an_error():
    # hands come and go on either sensor and side, fingers and whole hands lose joints
    # (NaN), a palm normal is NaN, a direction zero, a sensor stalls past stale_after and
    # returns: every fused frame has at most one hand a side, grab and pinch in [0, 1], no
    # infinite joint, and a hand keeps its hand_id while both sensors are live and see it
    import dataclasses

    rng = np.random.default_rng(5)
    t, curl = _close_and_open()
    views = [[sim.view(f, np.eye(4), noise=0.002, rng=rng, frame_id="G").hands[0]
              for f in sim.hand_frames(_states(c, roll), t, side=side)]
             for c, roll, side in ((curl, 60.0, "right"), (curl[::-1], 120.0, "left"))]
    fusion = HandFusion(SENSORS)
    last: dict[str, int] = {}
    now = 0.0
    for k in range(2 * len(t)):
        stall = rng.random() < 0.02
        now += (5.0 if stall else 1.0) / RATE
        if stall:
            last.clear()
        for sensor in SENSORS:
            hands = []
            for side_views in views:
                if rng.random() < 0.1:
                    continue
                h = side_views[k % len(t)]
                fingers = [dataclasses.replace(f, joints=f.joints.copy()) for f in h.fingers]
                h = dataclasses.replace(h, fingers=tuple(fingers))
                r = rng.random()
                if r < 0.1:
                    fingers[rng.integers(5)].joints[rng.integers(1, 4)] = np.nan
                elif r < 0.13:
                    h.palm_normal = np.full(3, np.nan)
                elif r < 0.16:
                    h.direction = np.zeros(3)
                elif r < 0.18:
                    for f in fingers:
                        f.joints[:] = np.nan
                hands.append(h)
            fused = fusion.push(sensor, HandFrame(timestamp=now, hands=tuple(hands)), now)
            sides = [h.side for h in fused.hands]
            assert len(sides) == len(set(sides))
            for side in ("left", "right"):
                if side not in sides:
                    last.pop(side, None)
            for h in fused.hands:
                assert 0.0 <= h.grab_strength <= 1.0 and 0.0 <= h.pinch_strength <= 1.0
                assert not any(np.isinf(f.joints).any() for f in h.fingers)
                assert last.setdefault(h.side, h.hand_id) == h.hand_id
