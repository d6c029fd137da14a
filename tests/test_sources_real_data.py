"""Real Leap v6 and Kinect v2 recordings (tests/data) parse exactly, in SI units and in G."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SHARED_DATA

from gesture_bridge.frames import FINGER_NAMES, KINECT_V2_25, BodyFrame, HandFrame
from gesture_bridge.sources import SourceFormatError, SourceSpecError, open_source
from gesture_bridge.sources.kinect import KinectCsvSource, parse_kinect_line
from gesture_bridge.sources.leap import LeapFileSource, parse_leap_frame
from gesture_bridge.tracking.calibration import (
    KINECT_TO_G,
    LEAP_TO_G,
    CalibrationError,
    SensorCalibration,
    validate_rigid,
)

DATA = SHARED_DATA
LEAP = DATA / "leap_v6"
KINECT = DATA / "kinect_v2"

LEAP_FILES = {"grab.json": 374, "pinch.json": 307, "HandSplay-110fps.json": 288,
              "test-paddle-rightwards.json": 367}
KINECT_FILES = {"Ges02_balancinghands.csv": 161, "Ges03_drawlines.csv": 213,
                "KinectReader_joints_sample.csv": 371}


@pytest.mark.slow
@pytest.mark.parametrize("name,count", sorted(LEAP_FILES.items()))
def test_every_leap_recording_parses_one_right_hand_with_five_fingers(name, count):
    src = open_source(f"leap:{LEAP / name}", frame="sensor")
    assert isinstance(src, LeapFileSource) and src.frame_count == count
    frames = list(src.iter_frames())
    assert len(frames) == count
    ts = np.array([f.timestamp for f in frames])
    assert np.all(np.diff(ts) > 0)
    rate = (count - 1) / (ts[-1] - ts[0])
    assert 95.0 < rate < 120.0           # README: about 100-115 frames/s, so µs -> s is right
    for f in frames:
        assert isinstance(f, HandFrame) and f.frame_id == "leap"
        assert [h.side for h in f.hands] == ["right"]
        h = f.hands[0]
        assert tuple(fi.name for fi in h.fingers) == FINGER_NAMES
        for fi in h.fingers:
            assert fi.joints.shape == (4, 3) and np.all(np.isfinite(fi.joints))
            assert np.linalg.norm(fi.direction) == pytest.approx(1.0, abs=1e-3)
        # metres: the hand is 0.1-0.25 m above the device, never 100+ "metres"
        assert 0.1 < h.palm_position[1] < 0.25
        assert np.linalg.norm(h.palm_normal) == pytest.approx(1.0, abs=1e-3)
        assert 0.0 <= h.grab_strength <= 1.0 and 0.0 <= h.pinch_strength <= 1.0


def test_leap_known_values_exactly():
    raw = json.loads((LEAP / "grab.json").read_text())["frames"]
    f0 = next(open_source(f"leap:{LEAP / 'grab.json'}", frame="sensor").iter_frames())
    assert f0.timestamp == 12439534551 / 1e6
    h = f0.hands[0]
    assert h.hand_id == 12 and h.confidence == 0.988509
    np.testing.assert_array_equal(h.palm_position, np.array([70.998, 185.083, 12.2664]) / 1000)
    np.testing.assert_array_equal(h.palm_velocity,
                                  np.array([34.1876, 30.4741, -5.80419]) / 1000)  # m/s
    np.testing.assert_array_equal(h.palm_normal, [-0.131365, -0.683878, -0.717673])
    np.testing.assert_array_equal(h.direction, [-0.147258, 0.729377, -0.668075])
    thumb = h.finger("thumb")
    assert thumb.extended is True
    np.testing.assert_array_equal(thumb.tip, np.array([-31.1417, 164.36, 12.3743]) / 1000)
    np.testing.assert_array_equal(thumb.joints[0], np.array([53.3249, 144.191, 53.2631]) / 1000)
    # every pointable lands on the finger its type names, joints in mcp, pip, dip, tip order
    for p in raw[100]["pointables"]:
        frame = parse_leap_frame(raw[100])
        fi = frame.hands[0].fingers[p["type"]]
        want = np.array([p["mcpPosition"], p["pipPosition"], p["dipPosition"],
                         p["tipPosition"]]) / 1000
        np.testing.assert_array_equal(fi.joints, want)
        assert fi.extended == p["extended"]


def test_leap_grab_and_pinch_recordings_show_what_the_readme_says():
    grab = [f.hands[0].grab_strength for f in open_source(f"leap:{LEAP / 'grab.json'}")
            .iter_frames()]
    assert grab[0] == 0 and max(grab) == 1.0
    assert grab.index(1.0) < len(grab) - 1 and min(grab[grab.index(1.0):]) == 0.0
    pinch = [f.hands[0].pinch_strength for f in open_source(f"leap:{LEAP / 'pinch.json'}")
             .iter_frames()]
    assert min(pinch) == 0.0 and max(pinch) == 1.0
    splay = list(open_source(f"leap:{LEAP / 'HandSplay-110fps.json'}").iter_frames())
    assert sum(f.hands[0].extended_count == 5 for f in splay) == 173


def test_leap_in_g_is_x_right_y_away_z_up():
    sensor = list(open_source(f"leap:{LEAP / 'test-paddle-rightwards.json'}",
                              frame="sensor").iter_frames())
    g = list(open_source(f"leap:{LEAP / 'test-paddle-rightwards.json'}").iter_frames())
    for s, f in zip(sensor, g):
        assert f.frame_id == "G"
        (hs,), (hg,) = s.hands, f.hands
        x, y, z = hs.palm_position
        np.testing.assert_array_equal(hg.palm_position, [x, -z, y])
        vx, vy, vz = hs.palm_velocity
        np.testing.assert_array_equal(hg.palm_velocity, [vx, -vz, vy])
        np.testing.assert_array_equal(hg.finger("index").tip,
                                      LEAP_TO_G[:3, :3] @ hs.finger("index").tip)
        assert hg.palm_position[2] > 0.1          # above the device: +z up
    # the paddle sweeps along +x in G, and the reported velocity (m/s) is the rate of the
    # position (m): mm and mm/s were converted alike
    t = np.array([f.timestamp for f in g])
    x_g = np.array([f.hands[0].palm_position[0] for f in g])
    vx_g = np.array([f.hands[0].palm_velocity[0] for f in g])
    assert x_g.max() - x_g.min() > 0.15
    rate = np.gradient(x_g, t)
    assert np.corrcoef(rate, vx_g)[0, 1] > 0.9
    assert np.dot(rate, vx_g) / np.dot(vx_g, vx_g) == pytest.approx(1.0, abs=0.3)


def test_leap_frame_errors_say_where():
    d = json.loads((LEAP / "grab.json").read_text())["frames"][3]
    bad = json.loads(json.dumps(d))
    del bad["hands"][0]["palmPosition"]
    with pytest.raises(SourceFormatError,
                       match=r"rec \(id 139228\): hands\[0\]: missing 'palmPosition'"):
        parse_leap_frame(bad, where="rec")
    bad = json.loads(json.dumps(d))
    bad["pointables"][2]["type"] = 7
    with pytest.raises(SourceFormatError, match=r"pointables\[2\].*0..4"):
        parse_leap_frame(bad)
    # a finger the service does not report is missing (NaN), not at the origin
    part = json.loads(json.dumps(d))
    del part["pointables"][4]
    pinky = parse_leap_frame(part).hands[0].finger("pinky")
    assert np.all(np.isnan(pinky.joints)) and not pinky.extended


def test_leap_file_errors(tmp_path):
    lz = tmp_path / "rec.json.lz"
    lz.write_text("N4IgLgngDgpiBcIBMBmAjA")
    with pytest.raises(SourceFormatError, match="decompressed"):
        open_source(f"leap:{lz}")
    old = tmp_path / "v5.json"
    old.write_text(json.dumps({"metadata": {"protocolVersion": 5}, "frames": []}))
    with pytest.raises(SourceFormatError, match="protocolVersion 5"):
        open_source(f"leap:{old}")
    with pytest.raises(SourceSpecError, match="no such file"):
        open_source(f"leap:{tmp_path / 'missing.json'}")


@pytest.mark.parametrize("name,count", sorted(KINECT_FILES.items()))
def test_every_kinect_recording_parses(name, count):
    src = open_source(f"kinect-csv:{KINECT / name}", frame="sensor")
    assert isinstance(src, KinectCsvSource) and src.frame_count == count
    frames = list(src.iter_frames())
    assert len(frames) == count
    ts = np.array([f.timestamp for f in frames])
    dt = np.diff(ts)
    assert np.all(dt > 0)
    assert np.median(dt) == pytest.approx(1 / 30, rel=0.02)     # 100 ns ticks -> s, 30 Hz
    for f in frames:
        assert isinstance(f, BodyFrame) and f.layout == "kinect_v2" and f.frame_id == "kinect"
        assert f.joints.shape == (25, 3)
        assert set(np.unique(f.confidence)) <= {0.5, 1.0}
        head, base = f.joint("head"), f.joint("spine_base")
        assert head[1] - base[1] > 0.4                          # metres, +Y up in camera


def test_kinect_known_values_and_tracking_states_exactly():
    src = open_source(f"kinect-csv:{KINECT / 'KinectReader_joints_sample.csv'}", frame="sensor")
    frames = list(src.iter_frames())
    f0 = frames[0]
    assert f0.timestamp == 31867373716 / 1e7
    i = KINECT_V2_25.index("SpineBase")
    np.testing.assert_array_equal(f0.joints[i], [0.0710328, -0.600598, 0.978207])
    assert f0.confidence[i] == 0.5                     # state 1, inferred
    assert f0.confidence[KINECT_V2_25.index("SpineMid")] == 1.0
    conf = np.concatenate([f.confidence for f in frames])
    # README: only 68 % of joints tracked; the rest are inferred (none untracked in this file)
    assert np.count_nonzero(conf == 1.0) == 6324 and np.count_nonzero(conf == 0.5) == 2951
    assert np.count_nonzero(conf == 1.0) / conf.size == pytest.approx(0.68, abs=0.01)


def test_kinect_untracked_joint_is_nan_never_a_zero_position():
    line = (KINECT / "Ges02_balancinghands.csv").read_text().splitlines()[0]
    fields = line.split(",")
    j = KINECT_V2_25.index("WristRight")
    fields[1 + 4 * j: 1 + 4 * j + 4] = ["0", "0", "0", "0"]   # what the SDK writes
    f = parse_kinect_line(",".join(fields))
    assert f.confidence[j] == 0.0 and np.all(np.isnan(f.joints[j]))
    assert f.joint("right_wrist") is None
    assert np.count_nonzero(f.confidence == 1.0) == 24
    src = KinectCsvSource(KINECT / "Ges02_balancinghands.csv", inferred_confidence=0.3)
    inferred = [c for fr in src.iter_frames() for c in fr.confidence if c < 1.0]
    assert inferred == [0.3] * 5


def test_kinect_in_g_is_z_up_and_keeps_the_persons_sides():
    sensor = next(open_source(f"kinect-csv:{KINECT / 'Ges03_drawlines.csv'}",
                              frame="sensor").iter_frames())
    g = next(open_source(f"kinect-csv:{KINECT / 'Ges03_drawlines.csv'}").iter_frames())
    x, y, z = sensor.joints.T
    np.testing.assert_array_equal(g.joints, np.stack([-x, z, y], axis=1))
    assert g.joint("head")[2] > g.joint("spine_base")[2] + 0.4
    # the person faces the sensor (-y in G): their left shoulder is at +x
    assert g.joint("left_shoulder")[0] > g.joint("right_shoulder")[0]


def test_kinect_csv_errors_name_file_and_line(tmp_path):
    lines = (KINECT / "Ges02_balancinghands.csv").read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], lines[1].rsplit(",", 5)[0], lines[2]]) + "\n")
    with pytest.raises(SourceFormatError, match=r"bad.csv:2: expected 101 fields"):
        open_source(f"kinect-csv:{bad}")
    fields = lines[0].split(",")
    fields[4] = "3"
    bad.write_text(",".join(fields))
    with pytest.raises(SourceFormatError, match=r"bad.csv:1: SpineBase .*state must be 0, 1 or 2"):
        open_source(f"kinect-csv:{bad}")
    fields = lines[0].split(",")
    fields[5] = "abc"
    bad.write_text(",".join(fields))
    with pytest.raises(SourceFormatError, match=r"bad.csv:1: SpineMid .*not 3 numbers"):
        open_source(f"kinect-csv:{bad}")


def test_default_transforms_are_proper_rotations_and_bad_ones_are_refused(tmp_path):
    for m in (LEAP_TO_G, KINECT_TO_G):
        validate_rigid(m)
        assert np.linalg.det(m[:3, :3]) == pytest.approx(1.0)
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    with pytest.raises(CalibrationError, match="det -1"):
        validate_rigid(mirror)
    with pytest.raises(CalibrationError, match="not orthonormal"):
        validate_rigid(np.diag([1.0, 2.0, 1.0, 1.0]))
    with pytest.raises(CalibrationError, match="last row"):
        validate_rigid(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]))
    with pytest.raises(CalibrationError, match="4x4"):
        validate_rigid(np.eye(3))
    yml = tmp_path / "cal.yaml"
    yml.write_text("calibration:\n  kinect:\n    - [1, 0, 0, 0.5]\n    - [0, 1, 0, 0]\n"
                   "    - [0, 0, 1, 2.0]\n    - [0, 0, 0, 1]\n  leap: [[1, 0, 0, 0], [0, 1, 0, 0],"
                   " [0, 0, -1, 0], [0, 0, 0, 1]]\n")
    with pytest.raises(CalibrationError, match=r"cal.yaml:7: leap: .*det -1"):
        SensorCalibration.from_yaml(yml)
    yml.write_text("kinect:\n  - [1, 0, 0, 0.5]\n  - [0, 1, 0, 0]\n  - [0, 0, 1, 2.0]\n"
                   "  - [0, 0, 0, 1]\n")
    cal = SensorCalibration.from_yaml(yml)
    np.testing.assert_array_equal(cal.transform("leap"), LEAP_TO_G)   # default kept
    src = open_source(f"kinect-csv:{KINECT / 'Ges02_balancinghands.csv'}", calibration=cal)
    raw = next(open_source(f"kinect-csv:{KINECT / 'Ges02_balancinghands.csv'}",
                           frame="sensor").iter_frames())
    f = next(src.iter_frames())
    np.testing.assert_allclose(f.joints, raw.joints + [0.5, 0.0, 2.0], rtol=0, atol=1e-15)
    assert f.frame_id == "G"
