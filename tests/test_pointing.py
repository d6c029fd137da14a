"""Point and go: the pointing ray (eq. 2–4) and the Figure 8 state machine, on hand-built frames
and end to end on the synthetic performer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from decoder.protocol import Move, parse_request
from gesture_bridge.control.point_and_go import PointAndGo, hit_drift, hit_spread, pointing_ray
from gesture_bridge.frames import FINGER_NAMES, Finger, Hand, HandFrame
from gesture_bridge.recognizers import GestureEvent
from gesture_bridge.sources.performer import Performer, load_script, make_script
from gesture_bridge.tracking.cell import Cell, Surface
from gesture_bridge.vocabulary import load_vocabulary, merge

REPO = Path(__file__).resolve().parents[1]
VOCABS = REPO / "vocabularies"
COCOHRIP = VOCABS / "cells" / "cocohrip.yaml"
RATE = 110.0

# a small cell: a table z = 0 and a board y = 1, the robot base at (1, 0.5, 0.2) in G,
# turned 180 deg about z (its x toward G -x)
ROBOT = np.eye(4)
ROBOT[:3, :3] = np.diag([-1.0, -1.0, 1.0])
ROBOT[:3, 3] = [1.0, 0.5, 0.2]


def small_cell() -> Cell:
    return Cell(
        name="test", sensors={}, robots={"bot": ROBOT},
        surfaces={"table": Surface.horizontal("table", 0.0, x=(0.0, 1.0), y=(0.0, 0.9)),
                  "board": Surface.vertical("board", 1.0, x=(0.0, 1.0), z=(0.0, 0.6),
                                            standoff=0.1, approach=0.0)})


HAND_AT = np.array([0.5, 0.0, 0.25])


def hand(aim: np.ndarray | None = None, *, thumb: bool = False, direction: np.ndarray | None = None,
         index: bool = True, side: str = "right", palm: np.ndarray = HAND_AT) -> Hand:
    """A hand whose index MCP sits at ``palm`` and whose index points at ``aim`` (or along
    ``direction``); middle, ring, pinky curled; the thumb out if ``thumb``."""
    d = direction if direction is not None else aim - palm
    d = d / np.linalg.norm(d)
    fingers = []
    for name in FINGER_NAMES:
        ext = (name == "index" and index) or (name == "thumb" and thumb)
        base = palm + {"thumb": -0.03, "index": 0.0, "middle": 0.02, "ring": 0.04,
                       "pinky": 0.06}[name] * np.array([1.0, 0.0, 0.0])
        if ext and name == "index":
            joints = np.array([base + k * d for k in (0.0, 0.04, 0.065, 0.085)])
        else:
            joints = np.array([base, base + [0, 0.02, -0.01], base + [0, 0.01, -0.03],
                               base + [0, -0.005, -0.03]])
        fingers.append(Finger(name=name, extended=ext, joints=joints, direction=d))
    return Hand(side=side, palm_position=palm - 0.05 * d, palm_normal=np.array([0, 0, -1.0]),
                direction=d, palm_velocity=np.zeros(3), grab_strength=0.3,
                fingers=tuple(fingers))


def frames(t0: float, t1: float, make) -> list[HandFrame]:
    """Hand frames at 110 Hz over [t0, t1); ``make(t)`` gives the hand (or None)."""
    out = []
    for k in range(round((t1 - t0) * RATE)):
        t = t0 + k / RATE
        h = make(t)
        out.append(HandFrame(timestamp=t, hands=(h,) if h is not None else ()))
    return out


def pistol(t: float, phase: str = "start") -> GestureEvent:
    return GestureEvent("PISTOL", phase, t, 123, "hand", side="right")


def feed(machine: PointAndGo, fs: list[HandFrame]) -> list:
    out = []
    for f in fs:
        out.extend(machine.on_frame(f))
    return out


TARGET = np.array([0.6, 0.5, 0.0])


def pointed(machine: PointAndGo, target: np.ndarray = TARGET, t1: float = 1.0) -> list:
    """Point at ``target`` from t = 0 to ``t1`` with the thumb curled."""
    return feed(machine, frames(0.0, t1, lambda t: hand(target)))


# --- the ray ----------------------------------------------------------------------

def test_the_ray_goes_from_a_through_b_and_starts_at_b():
    h = hand(direction=np.array([0.0, 1.0, -1.0]))
    origin, v = pointing_ray(h)
    assert np.allclose(v, np.array([0.0, 1.0, -1.0]) / math.sqrt(2.0))
    assert np.allclose(origin, h.finger("index").joints[3])      # B = the tip
    o2, v2 = pointing_ray(h, ("index", "pip", "dip"))             # joints are configurable
    assert np.allclose(v2, v) and np.allclose(o2, h.finger("index").joints[2])


def test_a_degenerate_or_missing_ray_is_none_and_bad_joints_are_an_error():
    h = hand(TARGET)
    h.finger("index").joints[3] = h.finger("index").joints[0] + 0.001
    assert pointing_ray(h) is None
    h.finger("index").joints[3] = np.nan
    assert pointing_ray(h) is None
    with pytest.raises(ValueError, match="joints"):
        pointing_ray(h, ("index", "knuckle", "tip"))


def test_spread_and_drift():
    t = np.linspace(0.0, 0.3, 31)
    still = np.tile([0.5, 0.5, 0.0], (31, 1))
    assert hit_spread(still) == 0.0 and hit_drift(t, still) == 0.0
    sweep = still + np.outer(t / 0.3 * 0.08, [1.0, 0.0, 0.0])    # 80 mm in the window
    assert hit_drift(t, sweep) == pytest.approx(0.02, rel=0.05)   # half of the halves' gap
    noise = still + np.random.default_rng(1).normal(0.0, 0.02, (31, 3)) * [1, 1, 0]
    assert hit_spread(noise) > 0.02 and hit_drift(t, noise) < 0.012


# --- the state machine --------------------------------------------------------------

def test_pointing_gives_live_feedback_on_every_frame():
    m = PointAndGo(small_cell())
    fb = pointed(m)
    assert m.state == "pointing" and len(fb) == int(RATE)          # one per frame
    assert all(f.surface == "table" and np.allclose(f.point_G, TARGET) for f in fb)
    assert np.allclose(fb[-1].point_base, [0.4, 0.0, -0.2])        # Rᵀ (p − t)
    assert not fb[0].steady and fb[-1].steady and fb[-1].steadiness == pytest.approx(0.0)
    assert any("steady on table" in line for line in m.feedback)


def test_a_pistol_confirm_sends_exactly_one_move_to_the_pointed_spot():
    m = PointAndGo(small_cell(), arm="left", approach=0.1)
    pointed(m)
    # the thumb comes out: the finger wobbles a little while it does (ignored: the target
    # is the window before the thumb came out)
    feed(m, frames(1.0, 1.1, lambda t: hand(TARGET + [0.03, 0, 0], thumb=True)))
    cmds = m.on_event(pistol(1.1))
    assert len(cmds) == 1 and m.state == "confirmed"
    cmd = cmds[0]
    assert cmd.line == "MOVE arm=left 0.40000 0.00000 -0.20000 approach=0.1"
    assert cmd.kind == "motion" and cmd.gesture == "PISTOL" and cmd.origin_ns == 123
    req = parse_request(cmd.line)
    assert isinstance(req, Move) and (req.x, req.y, req.z, req.approach) == (0.4, 0.0, -0.2, 0.1)
    assert np.allclose(m.last_confirmation.spot_G, TARGET)
    assert m.last_confirmation.window[1] < 1.0                     # before the thumb


def test_no_second_move_while_moving_even_if_the_hand_moves():
    m = PointAndGo(small_cell())
    pointed(m)
    assert len(m.on_event(pistol(1.0))) == 1
    m.on_decoder_reply("7 OK")
    assert m.state == "moving" and m.move_seq == 7
    elsewhere = np.array([0.2, 0.8, 0.0])
    assert feed(m, frames(1.0, 2.0, lambda t: hand(elsewhere))) == []   # no retargeting
    assert m.on_event(pistol(2.0)) == [] and m.state == "moving"
    assert "already moving" in m.feedback[-1]
    assert np.allclose(m.target.point_G, TARGET)


def test_done_and_aborted_of_our_move_end_it_and_others_do_not():
    m = PointAndGo(small_cell())
    pointed(m)
    m.on_event(pistol(1.0))
    m.on_decoder_reply("7 OK")
    m.on_decoder_event("* DONE seq=6")                    # someone else's
    m.on_decoder_event("* STATE mode=jog")
    assert m.state == "moving"
    m.on_decoder_event("* DONE seq=7")
    assert m.state == "idle" and "reached the pointed spot" in m.feedback[-1]
    feed(m, frames(3.0, 4.0, lambda t: hand(TARGET)))
    assert m.state == "pointing"
    m.on_event(pistol(4.0))
    m.on_decoder_reply("8 OK")
    m.on_decoder_event("* ABORTED seq=8 reason=halt")
    assert m.state == "idle" and "aborted (halt)" in m.feedback[-1]


def test_an_unreachable_target_is_refused_and_told_to_the_person():
    m = PointAndGo(small_cell())
    pointed(m)
    assert len(m.on_event(pistol(1.0))) == 1
    m.on_decoder_reply("5 ERR LIMIT target out of reach of arm left")
    assert m.state == "idle" and m.target is None
    assert "cannot reach that spot (target out of reach of arm left)" in m.feedback[-1]
    assert "point somewhere else" in m.feedback[-1]
    # a DONE after a refusal changes nothing
    m.on_decoder_event("* DONE seq=5")
    assert m.state == "idle"


def test_a_pistol_without_a_steady_target_sends_nothing_and_says_why():
    m = PointAndGo(small_cell())
    assert m.on_event(pistol(0.0)) == [] and "point at a spot first" in m.feedback[-1]
    # sweeping across the table at 0.5 m/s
    feed(m, frames(0.0, 1.0, lambda t: hand(np.array([0.2 + 0.5 * t, 0.5, 0.0]))))
    assert m.on_event(pistol(1.0)) == [] and m.state == "pointing"
    assert "nothing moves: not steady" in m.feedback[-1]
    # pointed only briefly
    m2 = PointAndGo(small_cell())
    feed(m2, frames(0.0, 0.15, lambda t: hand(TARGET)))
    assert m2.on_event(pistol(0.15)) == [] and "not held long enough" in m2.feedback[-1]
    # pointing up, at no surface
    m3 = PointAndGo(small_cell())
    feed(m3, frames(0.0, 1.0, lambda t: hand(direction=np.array([0.0, 0.2, 1.0]))))
    fb = m3.on_frame(HandFrame(1.0, (hand(direction=np.array([0.0, 0.2, 1.0])),)))
    assert fb[0].surface is None and fb[0].reason == "the finger points at no surface"
    assert m3.on_event(pistol(1.0)) == [] and "points at no surface" in m3.feedback[-1]


def test_a_short_tracking_dropout_does_not_spoil_the_window():
    m = PointAndGo(small_cell())
    feed(m, frames(0.0, 1.0, lambda t: None if 0.75 < t < 0.85 else hand(TARGET)))
    assert len(m.on_event(pistol(1.0))) == 1


def test_pointing_ends_when_the_hand_goes_and_a_new_pointing_starts_afresh():
    m = PointAndGo(small_cell(), lost_after=0.3)
    pointed(m)
    feed(m, frames(1.0, 1.5, lambda t: None))
    assert m.state == "idle" and "pointing ended" in m.feedback[-1]
    # a hand with no index extended is not pointing
    feed(m, frames(1.5, 2.0, lambda t: hand(TARGET, index=False)))
    assert m.state == "idle"


def test_the_board_target_is_put_its_standoff_in_front_with_its_own_approach():
    m = PointAndGo(small_cell(), approach=0.1)
    spot = np.array([0.7, 1.0, 0.3])
    pointed(m, spot)
    (cmd,) = m.on_event(pistol(1.0))
    goal = spot + [0.0, -0.1, 0.0]                                # toward the person
    base = ROBOT[:3, :3].T @ (goal - ROBOT[:3, 3])
    assert cmd.line == f"MOVE arm=left {base[0]:.5f} {base[1]:.5f} {base[2]:.5f} approach=0"


def test_targets_in_g_for_a_user_frame():
    m = PointAndGo(small_cell(), frame="cell")
    pointed(m)
    (cmd,) = m.on_event(pistol(1.0))
    assert cmd.line == "MOVE arm=left 0.60000 0.50000 0.00000 frame=cell approach=0.1"


def test_a_stop_gesture_cancels_the_running_move():
    m = PointAndGo(small_cell())
    pointed(m)
    m.on_event(pistol(1.0))
    m.on_decoder_reply("1 OK")
    m.on_event(GestureEvent("FIST", "start", 1.5, 0, "hand", side="right", is_stop=True))
    assert m.state == "idle" and "cancelled" in m.feedback[-1]


def test_bad_settings_are_errors():
    with pytest.raises(ValueError, match="not a MOVE|invalid"):
        PointAndGo(small_cell(), template="JOG arm={arm} axis=+x")
    with pytest.raises(ValueError, match="joints"):
        PointAndGo(small_cell(), joints=("thumb", "mcp", "tip"))
    with pytest.raises(ValueError, match="approach"):
        PointAndGo(small_cell(), approach=-1.0)


def test_from_vocabulary_takes_the_pistol_binding_and_the_pointing_joints():
    vocab = load_vocabulary(VOCABS / "pointing.yaml")
    m = PointAndGo.from_vocabulary(small_cell(), vocab, arm="right")
    assert m.confirm == "PISTOL" and m.joints == ("index", "mcp", "tip")
    assert m.template == "MOVE arm={arm} {target} approach={approach}"
    pointed(m)
    (cmd,) = m.on_event(pistol(1.0))
    assert cmd.line.startswith("MOVE arm=right 0.40000 0.00000 -0.20000")


# --- end to end: performer → recognizers → PointAndGo -------------------------------------

def test_the_performer_pointing_at_markers_gets_one_move_each_near_the_marker():
    cell = Cell.from_yaml(COCOHRIP)
    vocab = merge([load_vocabulary(VOCABS / "pointing.yaml"),
                   load_vocabulary(VOCABS / "hand_jog.yaml")])
    markers = ["H1", "H5", "V2"]
    steps: list[tuple] = [("idle", 0.8)]
    for name in markers:
        steps += [("POINT", 1.2, list(cell.markers[name].point_G)), ("PISTOL", 0.5),
                  ("idle", 0.8)]
    perf = Performer(make_script(steps, seed=3, sensors=["hand"],
                                 hand_origin=(0.67, 0.015, 0.011)))
    rec = vocab.recognizer()
    m = PointAndGo.from_vocabulary(cell, vocab)
    moves, spots, seq = [], [], 0
    for f in perf.iter_frames():
        m.on_frame(f)
        for ev in rec.feed(f):
            for cmd in m.on_event(ev):
                seq += 1
                moves.append(cmd.line)
                spots.append(m.last_confirmation.spot_G)
                m.on_decoder_reply(f"{seq} OK")
                m.on_decoder_event(f"* DONE seq={seq}")
    assert len(moves) == len(markers), m.feedback
    for name, spot in zip(markers, spots, strict=True):
        assert np.linalg.norm(spot - cell.markers[name].point_G) < 0.02
    assert all(parse_request(line).VERB == "MOVE" for line in moves)


def test_the_demo_script_points_at_every_cocohrip_marker_and_confirms_each():
    cell = Cell.from_yaml(COCOHRIP)
    script = load_script(VOCABS / "scripts" / "demo_pointing.yaml")
    points = [s for s in script.steps if s.gesture == "POINT"]
    assert np.allclose([s.at for s in points], [m.point_G for m in cell.markers.values()])
    for k, s in enumerate(script.steps):
        if s.gesture == "POINT":
            assert script.steps[k + 1].gesture == "PISTOL" and script.steps[k + 1].at is None
    assert np.allclose(script.performer.hand_origin, cell.sensors["leap"][:3, 3])
