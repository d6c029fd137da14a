"""Several named sensors as one source (gesture_bridge.sources.multi, issue 12 item 1): each
named source gets its own transform from the cell, two hand sensors are fused into one hand
stream before recognition, a synthetic source honours frame="sensor", a failing sensor leaves
the other running, and each wrong set-up is refused naming what is wrong."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
import yaml

from gesture_bridge.controller import ControllerDaemon, ControllerOptions
from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.frames import BodyFrame, HandFrame
from gesture_bridge.sources import SourceSpecError, open_source, record
from gesture_bridge.sources.multi import MultiSource, open_sources, parse_named_source
from gesture_bridge.sources.synthetic import SyntheticSource
from gesture_bridge.tracking.calibration import LEAP_TO_G, SensorCalibration
from gesture_bridge.tracking.cell import Cell

REPO = Path(__file__).resolve().parents[1]
HAND_SCRIPT = REPO / "vocabularies" / "scripts" / "demo_hand.yaml"
BODY_SCRIPT = REPO / "vocabularies" / "scripts" / "demo_body.yaml"
GRAB = REPO / "tests" / "data" / "leap_v6" / "grab.json"
KINECT = REPO / "tests" / "data" / "kinect_v2" / "KinectReader_joints_sample.csv"
SENSORS = sim.paper_sensors()


def _cell(tmp_path: Path, sensors: dict[str, np.ndarray], name: str = "cell.yaml") -> Path:
    doc = {"cell": "two_leaps", "units": "m", "surfaces": {"table": {"horizontal": 0}},
           "sensors": {k: {"matrix": np.asarray(m).tolist()} for k, m in sensors.items()}}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def _sensor_recordings(tmp_path: Path, limit: int = 300) -> dict[str, Path]:
    """The performer's hand seen by the paper's two sensors, each recorded in its own
    coordinates (a synthetic source with frame="sensor" and the sensor's name)."""
    out = {}
    for name in SENSORS:
        src = SyntheticSource(HAND_SCRIPT, frame="sensor",
                              calibration=SensorCalibration(SENSORS))
        src.name = name
        out[name] = tmp_path / f"{name}.jsonl"
        record(src, out[name], limit=limit)
    return out


# --- names ---------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "expected"), [
    ("bottom=leap-ws://127.0.0.1:6437", ("bottom", "leap-ws://127.0.0.1:6437")),
    ("side=replay:a=b.jsonl", ("side", "replay:a=b.jsonl")),
    ("replay:a=b.jsonl", (None, "replay:a=b.jsonl")),       # '=' after the scheme: unnamed
    ("leap-ws://h:6437", (None, "leap-ws://h:6437")),
])
def test_a_source_is_named_by_name_equals_spec(text, expected):
    assert parse_named_source(text) == expected


@pytest.mark.parametrize(("text", "match"), [
    ("G=replay:a.jsonl", "cell frame itself"),
    ("left=", "no source after left="),
    ("1st=replay:a.jsonl", "a sensor name is"),
])
def test_bad_names_are_refused(text, match):
    with pytest.raises(ValueError, match=match):
        parse_named_source(text)


# --- set-up errors -----------------------------------------------------------------------------

def test_a_name_given_twice_is_refused_naming_it(tmp_path):
    cell = Cell.from_yaml(_cell(tmp_path, SENSORS))
    with pytest.raises(SourceSpecError, match=r"--source bottom given twice \(bottom=leap:"):
        open_sources([f"bottom=leap:{GRAB}", f"bottom=synthetic:{HAND_SCRIPT}"], cell=cell)


def test_a_name_the_cell_file_does_not_know_is_refused_naming_both(tmp_path):
    path = _cell(tmp_path, SENSORS)
    cell = Cell.from_yaml(path)
    with pytest.raises(SourceSpecError, match=(
            rf"--source top=leap:.*: the cell file {path} has no sensor 'top' "
            r"\(its sensors: bottom, side")):
        open_sources([f"bottom=leap:{GRAB}", f"top=leap:{GRAB}"], cell=cell)
    with pytest.raises(SourceSpecError, match="give --cell FILE"):
        open_sources([f"bottom=leap:{GRAB}", f"side=leap:{GRAB}"], cell=None)


def test_an_unnamed_source_among_several_is_refused(tmp_path):
    cell = Cell.from_yaml(_cell(tmp_path, SENSORS))
    with pytest.raises(SourceSpecError, match="need a name each"):
        open_sources([f"bottom=leap:{GRAB}", f"leap:{GRAB}"], cell=cell)


def test_a_hand_fusion_of_a_body_source_is_refused_naming_it(tmp_path):
    sensors = dict(SENSORS, body=np.eye(4))
    cell = Cell.from_yaml(_cell(tmp_path, sensors))
    # known when opened: a Kinect CSV is a body source
    with pytest.raises(SourceSpecError, match=r"--fuse bottom,body: body \(kinect-csv:.*\) is "
                                              "a body source"):
        open_sources([f"bottom=leap:{GRAB}", f"body=kinect-csv:{KINECT}"], cell=cell,
                     fuse="bottom,body")
    # without --fuse the body source is left out of the fusion and passes through
    src = open_sources([f"bottom=leap:{GRAB}", f"body=kinect-csv:{KINECT}"], cell=cell)
    assert isinstance(src, MultiSource) and src.fused is None
    # known from its frames: a recording of a body sensor, fused as a hand sensor
    body = tmp_path / "body.jsonl"
    record(open_source(f"kinect-csv:{KINECT}", frame="sensor"), body)
    src = open_sources([f"bottom=leap:{GRAB}", f"body=replay:{body}"], cell=cell)
    assert src.fused == ("bottom", "body")
    with pytest.raises(SourceSpecError, match=r"--source body=replay:.* gave 30 body frames "
                                              "and no hand frame, but it is fused with bottom"):
        list(src.iter_frames())


def test_a_fusion_takes_exactly_two_named_sources(tmp_path):
    cell = Cell.from_yaml(_cell(tmp_path, dict(SENSORS, third=np.eye(4))))
    three = [f"bottom=leap:{GRAB}", f"side=leap:{GRAB}", f"third=leap:{GRAB}"]
    with pytest.raises(SourceSpecError, match="3 hand sources .*name them with --fuse"):
        open_sources(three, cell=cell)
    with pytest.raises(SourceSpecError, match="no --source is named 'top'"):
        open_sources(three, cell=cell, fuse="bottom,top")
    with pytest.raises(SourceSpecError, match="exactly two different"):
        open_sources(three, cell=cell, fuse="bottom,bottom")
    assert open_sources(three, cell=cell, fuse="side,third").fused == ("side", "third")
    assert open_sources(three, cell=cell, fuse="none").fused is None


# --- frames -----------------------------------------------------------------------------------

def test_a_synthetic_source_honours_frame_sensor():
    cal = SensorCalibration(SENSORS)
    truth = [f for f in SyntheticSource(HAND_SCRIPT).iter_frames()
             if isinstance(f, HandFrame)][:50]
    side = SyntheticSource(HAND_SCRIPT, frame="sensor", calibration=cal)
    side.name = "side"
    seen = [f for f in side.iter_frames() if isinstance(f, HandFrame)][:50]
    assert {f.frame_id for f in seen} == {"side"}
    for t, s in zip(truth, seen, strict=True):
        back = cal.to_g(s)
        assert np.allclose(back.hands[0].palm_position, t.hands[0].palm_position, atol=1e-12)
        assert not np.allclose(s.hands[0].palm_position, t.hands[0].palm_position)
    # unnamed, a hand frame is seen from the default hand sensor, the Leap
    unnamed = list(SyntheticSource(HAND_SCRIPT, frame="sensor").iter_frames())[:10]
    assert {f.frame_id for f in unnamed if isinstance(f, BodyFrame)} == {"kinect"}
    leap = next(f for f in unnamed if isinstance(f, HandFrame))
    assert leap.frame_id == "leap"
    assert np.allclose(LEAP_TO_G[:3, :3] @ leap.hands[0].palm_position + LEAP_TO_G[:3, 3],
                       truth[0].hands[0].palm_position)


def test_each_named_source_gets_its_own_transform_and_two_hands_are_fused_into_one(tmp_path):
    rec = _sensor_recordings(tmp_path)
    cell = Cell.from_yaml(_cell(tmp_path, SENSORS))
    src = open_sources([f"bottom=replay:{rec['bottom']}", f"side=replay:{rec['side']}"],
                       cell=cell)
    assert src.fused == ("bottom", "side")
    # each source's frames are labelled with its name and reach G by its own transform
    for name in SENSORS:
        frames = list(open_source(f"replay:{rec[name]}", frame="sensor").iter_frames())
        assert {f.frame_id for f in frames} == {name}
    truth = [f for f in list(SyntheticSource(HAND_SCRIPT).iter_frames())[:300]
             if isinstance(f, HandFrame)]
    out = list(src.iter_frames())
    fused = [f for f in out if isinstance(f, HandFrame)]
    # one fused hand per frame of the bottom sensor (the paper's B)
    assert len(fused) == len(truth) and {f.frame_id for f in out} == {"G"}
    assert len(out) - len(fused) == 2 * (300 - len(truth))   # the bodies pass through
    assert all(len(f.hands) <= 1 for f in fused)
    # one hand stream: the fused palm is the truth's, within the performer's noise
    err = [np.linalg.norm(f.hands[0].palm_position - truth[k].hands[0].palm_position)
           for k, f in enumerate(fused) if f.hands and truth[k].hands]
    assert len(err) > 200 and max(err) < 0.01
    assert {h.hand_id for f in fused for h in f.hands} == {1}


def test_the_controller_reads_named_sources_from_its_cell_and_recognizes_the_fused_hand(
        tmp_path):
    rec = _sensor_recordings(tmp_path, limit=900)
    lines: list[str] = []
    ctl = ControllerDaemon(ControllerOptions(
        vocabularies=[str(REPO / "vocabularies" / "hand_jog.yaml")],
        source=[f"bottom=replay:{rec['bottom']}", f"side=replay:{rec['side']}"],
        cell=str(_cell(tmp_path, SENSORS))), out=lines.append)
    assert isinstance(ctl.source, MultiSource)
    assert any("fusing the hands of bottom and side" in line for line in lines)
    events = [e for f in ctl.source.iter_frames() for e in ctl.recognizer.feed(f)]
    starts = [e.gesture for e in events if e.phase == "start"]
    # the first two swipes of demo_hand.yaml fall within the first 900 frames (8.2 s)
    assert starts[:2] == ["SWIPE_UP", "SWIPE_DOWN"]


def test_the_controller_refuses_a_bad_set_up_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="has no sensor 'top'"):
        ControllerDaemon(ControllerOptions(
            vocabularies=[str(REPO / "vocabularies" / "hand_jog.yaml")],
            source=[f"bottom=leap:{GRAB}", f"top=leap:{GRAB}"],
            cell=str(_cell(tmp_path, SENSORS))), out=lambda line: None)


@pytest.mark.e2e
async def test_a_sensor_that_cannot_be_reached_leaves_the_other_running(tmp_path):
    rec = _sensor_recordings(tmp_path, limit=120)
    with socket.socket() as s:     # a port nothing listens on: the side Leap's service is down
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cell = Cell.from_yaml(_cell(tmp_path, SENSORS))
    out: list[str] = []
    src = open_sources([f"bottom=replay:{rec['bottom']}",
                        f"side=leap-ws://127.0.0.1:{port}"], cell=cell, out=out.append)
    assert src.fused == ("bottom", "side")
    frames = [f async for f in src.stream(fast=True)]
    assert src.ended["side"].startswith("failed:") and src.ended["bottom"] == "ended"
    assert any(line.startswith("source side failed: ") and "going on with bottom" in line
               for line in out)
    hands = [f for f in frames if isinstance(f, HandFrame)]
    assert len(frames) == 120 and all(len(f.hands) == 1 for f in hands)  # the bottom's alone


def test_a_stalled_bottom_sensor_leaves_the_fused_hand_to_the_side_one(tmp_path):
    rec = _sensor_recordings(tmp_path, limit=300)
    short = tmp_path / "short.jsonl"
    record(open_source(f"replay:{rec['bottom']}", frame="sensor"), short, limit=100)
    cell = Cell.from_yaml(_cell(tmp_path, SENSORS))
    out: list[str] = []
    src = open_sources([f"bottom=replay:{short}", f"side=replay:{rec['side']}"], cell=cell,
                       out=out.append)
    frames = [f for f in src.iter_frames() if isinstance(f, HandFrame)]
    last_bottom = max(f.timestamp for f in open_source(f"replay:{short}", frame="sensor")
                      .iter_frames())
    after = [f for f in frames if f.timestamp > last_bottom + 0.1]
    assert len(after) > 100 and all(len(f.hands) == 1 for f in after)   # the side's alone
    assert any("sensor bottom stalled" in line for line in out)


def test_the_fused_grasp_and_pour_drives_the_paper_grasps_vocabulary_to_the_gripper():
    # the paper's scenario before both simulated sensors (through the occlusion model),
    # fused, recognized by vocabularies/paper_grasps.yaml's ordinary hand_pose recognizer
    # and bound to the gripper
    from gesture_bridge.evaluation.grasp_and_pour import demonstration
    from gesture_bridge.recognizers.hand_pose import HandPoseRecognizer
    from gesture_bridge.tracking.fusion import HandFusion
    from gesture_bridge.vocabulary import load_vocabulary

    vocab = load_vocabulary(REPO / "vocabularies" / "paper_grasps.yaml")
    times, views, _ = demonstration(seed=0)
    fusion = HandFusion(SENSORS)
    recognizer = HandPoseRecognizer([g.spec for g in vocab.gestures.values()])
    starts = []
    for k, now in enumerate(times):
        for name in SENSORS:
            fusion.update(name, views[name][k], float(now))
        for e in recognizer.feed(fusion.fused(float(now))):
            if e.phase == "start" and (not starts or starts[-1] != e.gesture):
                starts.append(e.gesture)
    # at rest palm down, locate (on its side), grasp, pour (rolled palm down, still
    # grasping), put down, release: the demonstration's six tasks
    assert starts == ["OPEN_TOP", "OPEN_SIDE", "SIDE_GRASP", "GRASP_TOP", "SIDE_GRASP",
                      "OPEN_SIDE"], starts
    assert [vocab.command_for(g, arm="right") for g in starts] == [
        "GRIP arm=right open", "GRIP arm=right open", "GRIP arm=right close",
        "GRIP arm=right close", "GRIP arm=right close", "GRIP arm=right open"]
