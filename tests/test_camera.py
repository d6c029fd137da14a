"""The webcam/video source (MediaPipe): the pure mapping here, MediaPipe in its own venv.

Pure tests (any venv): the translation that places MediaPipe's centred world landmarks in
the camera, the 33 → coco18 body mapping, and the 21-landmark → Leap-style hand mapping,
checked against the synthetic performer's hands (landmarks made from its exact geometry:
the flags, grab and pinch must come back). MediaPipe itself runs in ``.venv-camera``
(``make camera-venv``; numpy < 2, so not beside Pinocchio) on a video made from
scikit-image's astronaut photo; without that venv those tests skip and say so. What could
not be tested here: a real hand (no image a package ships has a hand MediaPipe finds) and
a real webcam (none on this machine).
"""

from __future__ import annotations

import asyncio
import importlib.util
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import decoder_process

from gesture_bridge.frames import COCO18
from gesture_bridge.sources import open_source
from gesture_bridge.sources.base import SourceSpecError
from gesture_bridge.sources.camera import (
    FINGER_LANDMARKS,
    POSE_TO_COCO18,
    HandLandmarks,
    LandmarkMapper,
    Pinhole,
    place_in_camera,
    pose_to_body,
)
from gesture_bridge.sources.performer.hand import hand_geometry
from gesture_bridge.tracking.calibration import CAMERA_TO_G, SensorCalibration, validate_rigid

ROOT = Path(__file__).resolve().parents[1]
CAMERA_VENV = ROOT / ".venv-camera"
CAM = Pinhole(640, 480, 60.0)
G_FROM_CAM = CAMERA_TO_G[:3, :3]


def test_the_camera_transform_is_the_users_frame():
    validate_rigid(CAMERA_TO_G)
    # image left (−x_cam) is the user's right, out of the lens (+z_cam) is toward the
    # user (−y), image down (+y_cam) is down (−z)
    assert G_FROM_CAM @ [-1, 0, 0] == pytest.approx([1, 0, 0])
    assert G_FROM_CAM @ [0, 0, 1] == pytest.approx([0, -1, 0])
    assert G_FROM_CAM @ [0, 1, 0] == pytest.approx([0, 0, -1])
    assert "camera" in SensorCalibration.default().transforms


def test_place_in_camera_recovers_the_translation():
    rng = np.random.default_rng(3)
    world = rng.normal(0.0, 0.1, (21, 3))
    world -= world.mean(axis=0)
    t = np.array([0.12, -0.05, 0.7])
    pixels = CAM.project(world + t)
    assert place_in_camera(world, pixels, CAM) == pytest.approx(t, abs=1e-9)
    weights = np.ones(21)
    weights[:5] = 0.0
    pixels[:5] += 200.0  # outliers that weigh nothing
    assert place_in_camera(world, pixels, CAM, weights) == pytest.approx(t, abs=1e-9)
    assert place_in_camera(world[:2], pixels[:2], CAM) is None
    behind = CAM.project(world - t)  # the same picture, from points behind the lens
    assert place_in_camera(world, behind, CAM) is None


def test_pose_landmarks_become_coco18_with_the_persons_own_sides():
    rng = np.random.default_rng(1)
    world = np.zeros((33, 4))
    world[:, :3] = rng.normal(0.0, 0.3, (33, 3))
    world[:, 3] = 0.9
    world[15, 3] = 0.2  # the left wrist barely visible: untracked
    t = np.array([0.0, 0.1, 2.0])
    image = CAM.project(world[:, :3] + t) / (CAM.width, CAM.height)
    body = pose_to_body(world, image, CAM, 1.5)
    assert body.layout == "coco18" and body.frame_id == "camera" and body.timestamp == 1.5
    for name, k in POSE_TO_COCO18.items():
        i = COCO18.index(name)
        if k == 15:
            assert body.confidence[i] == 0.0 and np.all(np.isnan(body.joints[i]))
        elif k is not None:
            assert body.joints[i] == pytest.approx(world[k, :3] + t, abs=1e-9), name
            assert body.confidence[i] == pytest.approx(0.9)
    assert body.joint("neck") == pytest.approx((world[11, :3] + world[12, :3]) / 2 + t)
    assert POSE_TO_COCO18["LShoulder"] == 11 and POSE_TO_COCO18["RWrist"] == 16
    with pytest.raises(ValueError, match="33, 4"):
        pose_to_body(world[:20], image, CAM, 0.0)


# --- hands: MediaPipe-style landmarks made from the performer's exact hand ---------------

#: (yaw, pitch, roll, curls thumb..pinky): open, fist, pointing, pinch-ish, a tilted L
STATES = [
    (0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0)),
    (0.3, 0.2, 0.4, (0.9, 0.95, 0.95, 0.95, 0.95)),
    (-0.2, 0.1, 0.0, (0.85, 0.0, 0.9, 0.9, 0.9)),
    (0.1, -0.3, 0.6, (0.5, 0.45, 0.1, 0.05, 0.0)),
    (0.5, 0.0, 1.0, (0.0, 0.0, 0.9, 0.9, 0.0)),
]


def performer_landmarks(state, side: str, palm_g):
    """The performer's hand as MediaPipe would report it: its joints in camera axes, a
    wrist behind the palm, world landmarks centred, image landmarks normalized; the
    handedness label as MediaPipe gives it for an unmirrored image (swapped)."""
    yaw, pitch, roll, curls = state
    g = hand_geometry(np.array([[*palm_g, yaw, pitch, roll, *curls]]), side)
    joints_g = g.joints[0]
    wrist_g = g.palm[0] - 0.07 * g.direction[0]
    pts_g = np.empty((21, 3))
    pts_g[0] = wrist_g
    for f, idx in enumerate(FINGER_LANDMARKS):
        pts_g[list(idx)] = joints_g[f]
    pts_cam = pts_g @ G_FROM_CAM  # G → camera (R orthonormal: Rᵀ)
    world = pts_cam - pts_cam.mean(axis=0)
    image = CAM.project(pts_cam) / (CAM.width, CAM.height)
    label = "Left" if side == "right" else "Right"
    return HandLandmarks(world=world, image=image, label=label, score=0.97), g


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("state", STATES, ids=["open", "fist", "point", "pinch", "l"])
def test_hand_landmarks_give_the_performers_flags_grab_and_pinch(state, side):
    palm_g = np.array([0.1 if side == "right" else -0.1, -0.55, 0.05])
    lm, g = performer_landmarks(state, side, palm_g)
    frame = SensorCalibration.default().to_g(LandmarkMapper(CAM).hands([lm], 2.0))
    assert frame.frame_id == "G" and len(frame.hands) == 1
    hand = frame.hands[0]
    assert hand.side == side and hand.confidence == pytest.approx(0.97)
    assert [f.extended for f in hand.fingers] == g.extended[0].tolist()
    assert hand.grab_strength == pytest.approx(g.grab[0], abs=0.06)
    assert hand.pinch_strength == pytest.approx(g.pinch[0], abs=0.06)
    assert np.linalg.norm(hand.palm_position - g.palm[0]) < 0.012
    for ours, theirs in ((hand.direction, g.direction[0]), (hand.palm_normal, g.normal[0])):
        assert np.degrees(np.arccos(np.clip(ours @ theirs, -1, 1))) < 12.0
    for f, joints in zip(hand.fingers, g.joints[0], strict=True):
        assert f.joints == pytest.approx(joints, abs=1e-6)


def test_palm_velocity_ids_and_a_lost_hand():
    mapper = LandmarkMapper(CAM)
    open_hand = STATES[0]
    a, _ = performer_landmarks(open_hand, "right", np.array([0.0, -0.5, 0.0]))
    b, _ = performer_landmarks(open_hand, "right", np.array([0.05, -0.5, 0.0]))
    cal = SensorCalibration.default()
    first = cal.to_g(mapper.hands([a], 1.0)).hands[0]
    second = cal.to_g(mapper.hands([b], 1.1)).hands[0]
    assert first.palm_velocity == pytest.approx([0, 0, 0])
    assert second.palm_velocity == pytest.approx([0.5, 0.0, 0.0], abs=1e-6)
    assert second.hand_id == first.hand_id
    assert mapper.hands([], 1.2).hands == ()
    again = cal.to_g(mapper.hands([a], 1.3)).hands[0]
    assert again.palm_velocity == pytest.approx([0, 0, 0])  # no velocity across a loss


def test_mirrored_video_and_two_hands_of_one_side():
    lm, _ = performer_landmarks(STATES[0], "right", np.array([0.0, -0.5, 0.0]))
    assert LandmarkMapper(CAM).side(lm.label) == "right"
    assert LandmarkMapper(CAM, mirrored=True).side(lm.label) == "left"
    ghost = HandLandmarks(world=lm.world, image=lm.image, label=lm.label, score=0.4)
    hands = LandmarkMapper(CAM).hands([ghost, lm], 0.0).hands
    assert len(hands) == 1 and hands[0].confidence == pytest.approx(0.97)
    with pytest.raises(ValueError, match="handedness"):
        LandmarkMapper(CAM).side("left")


def test_options_in_the_spec():
    from gesture_bridge.sources.camera import spec_options

    assert spec_options("camera:0") == {}
    assert spec_options("camera:0?track=hands&fov=70&mirrored=yes") == {
        "track": "hands", "fov": 70.0, "mirrored": True}
    with pytest.raises(SourceSpecError, match="unknown option 'zoom'"):
        open_source("camera:0?zoom=2")
    with pytest.raises(SourceSpecError, match="fov='wide'"):
        open_source("camera:0?fov=wide")
    with pytest.raises(SourceSpecError, match="'fov' given twice"):
        open_source("camera:0?fov=60&fov=70")
    with pytest.raises(SourceSpecError, match="fov given in the spec and as options"):
        open_source("camera:0?fov=60", fov=70)
    with pytest.raises(SourceSpecError, match="track must be both, hands or body"):
        open_source("camera:0?track=feet")


def test_bad_specs_and_options_are_named():
    with pytest.raises(SourceSpecError, match="expected camera:N"):
        open_source("camera:front")
    with pytest.raises(SourceSpecError, match="no such file"):
        open_source("video:/nonexistent/clip.mp4")
    with pytest.raises(SourceSpecError, match="fov"):
        Pinhole(640, 480, 200.0)


@pytest.mark.skipif(importlib.util.find_spec("mediapipe") is not None,
                    reason="this venv has MediaPipe")
def test_without_mediapipe_the_source_says_which_extra_to_install():
    with pytest.raises(SourceSpecError, match=re.escape("pip install 'gesture-bridge[camera]'")):
        open_source("camera:0")


# --- MediaPipe for real, in the camera venv -------------------------------------------------

needs_camera_venv = pytest.mark.skipif(
    not (CAMERA_VENV / ".installed").is_file(),
    reason=f"no MediaPipe venv at {CAMERA_VENV} (build it with `make camera-venv`)")

MAKE_VIDEO = """
import sys, numpy as np, cv2
from skimage import data
img = data.astronaut()[:, :, ::-1]
h, w = img.shape[:2]
out = cv2.VideoWriter(sys.argv[1], cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (w + 80, h))
for k in range(10):
    frame = np.zeros((h, w + 80, 3), np.uint8)
    frame[:, 8 * k: 8 * k + w] = img  # the astronaut moves 8 px right a frame
    out.write(frame)
out.release()
"""

CHECK_VENV = """
import importlib.metadata as md, pathlib, numpy, mediapipe
root = pathlib.Path(mediapipe.__file__).parent
print(md.version("mediapipe"), numpy.__version__,
      (root / "modules/pose_landmark/pose_landmark_full.tflite").is_file(),
      (root / "modules/hand_landmark/hand_landmark_full.tflite").is_file())
"""


def cam(*argv, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in argv], capture_output=True, text=True, cwd=ROOT,
                          timeout=timeout, env={**os.environ, "PYTHONUNBUFFERED": "1"})


@needs_camera_venv
@pytest.mark.e2e
def test_the_camera_venv_has_mediapipe_with_its_models_inside_and_numpy_1():
    r = cam(CAMERA_VENV / "bin" / "python", "-c", CHECK_VENV)
    assert r.returncode == 0, r.stderr
    mp_version, np_version, pose_model, hand_model = r.stdout.split()
    assert tuple(int(x) for x in mp_version.split(".")[:3]) < (0, 10, 30), mp_version
    assert np_version.startswith("1."), np_version
    assert pose_model == hand_model == "True"


@needs_camera_venv
@pytest.mark.e2e
def test_the_video_source_tracks_the_astronaut_and_drives_a_decoder(tmp_path):
    """MediaPipe on a video of scikit-image's astronaut photo (10 frames, moving right):
    recorded by the camera venv's CLI, read back here; then the camera venv's controller
    runs the same video against a decoder in this venv."""
    video = tmp_path / "astronaut.avi"
    r = cam(CAMERA_VENV / "bin" / "python", "-c", MAKE_VIDEO, video)
    assert r.returncode == 0 and video.stat().st_size > 0, r.stderr
    out = tmp_path / "astronaut.jsonl"
    r = cam(CAMERA_VENV / "bin" / "gesture-bridge", "record", "--source", f"video:{video}",
            "-o", out)
    assert r.returncode == 0, (r.stdout, r.stderr)
    frames = list(open_source(f"replay:{out}").iter_frames())
    bodies = [f for f in frames if f.kind == "body"]
    hands = [f for f in frames if f.kind == "hand"]
    assert len(bodies) == 10 and len(hands) == 10  # a person in every image
    assert all(f.hands == () for f in hands)  # her hand, holding the helmet, is not found
    for b in bodies:
        assert b.layout == "coco18" and b.frame_id == "G"
        head, ls, rs = b.joint("head"), b.joint("left_shoulder"), b.joint("right_shoulder")
        lh, rh = b.joint("left_hip"), b.joint("right_hip")
        assert head[2] > ls[2] > lh[2] and head[2] > rs[2] > rh[2]  # up is +z
        assert rs[0] > ls[0]  # she faces the camera: her right is +x
        assert -3.0 < ls[1] < -0.3  # in front of the camera
        assert 0.25 < np.linalg.norm(ls - rs) < 0.5  # a shoulder width, metres
    dx = bodies[-1].joint("neck")[0] - bodies[0].joint("neck")[0]
    # 72 px to the image's right is to her left (−x): ~ 72 px × 0.9 m / 513 px ≈ 0.13 m
    assert -0.3 < dx < -0.04
    # read at the video's own pace on the source's worker thread (stream()): the same frames
    live = tmp_path / "live.jsonl"
    r = cam(CAMERA_VENV / "bin" / "gesture-bridge", "record", "--live", "--source",
            f"video:{video}?track=body", "-o", live)
    assert r.returncode == 0, (r.stdout, r.stderr)
    paced = list(open_source(f"replay:{live}").iter_frames())
    assert all(f.kind == "body" for f in paced)  # track=body: no hand model, no hand frames
    assert [f.timestamp for f in paced] == [f.timestamp for f in bodies]
    for a, b in zip(paced, bodies, strict=True):
        assert np.allclose(a.joints, b.joints, equal_nan=True)

    with decoder_process() as endpoint:
        r = cam(CAMERA_VENV / "bin" / "gesture-bridge", "controller",
                "--decoder", endpoint, "--vocabulary",
                ROOT / "vocabularies" / "body_jog.yaml", "--source", f"video:{video}",
                "--fast")
        assert r.returncode == 0, (r.stdout, r.stderr)
        assert "controller: 20 frames" in r.stdout, r.stdout


# --- the webcam path for swipes: the performer's hand through the camera mapping ----------

def hand_to_landmarks(hand, camera_at: np.ndarray) -> HandLandmarks:
    """A G-frame Hand (the performer's) as MediaPipe would report it from a camera at
    ``camera_at`` (G, facing the user, CAMERA_TO_G's rotation)."""
    pts_g = np.empty((21, 3))
    pts_g[0] = hand.palm_position - 0.07 * hand.direction
    for f, idx in zip(hand.fingers, FINGER_LANDMARKS, strict=True):
        pts_g[list(idx)] = f.joints
    pts_cam = (pts_g - camera_at) @ G_FROM_CAM
    world = pts_cam - pts_cam.mean(axis=0)
    image = CAM.project(pts_cam) / (CAM.width, CAM.height)
    return HandLandmarks(world=world, image=image,
                         label="Left" if hand.side == "right" else "Right", score=0.95)


@pytest.mark.slow
async def test_the_performers_swipes_seen_by_a_30_hz_camera_give_the_same_jogs():
    """Every hand gesture of demo_hand.yaml, re-seen as a webcam 0.5 m in front of the hand
    would see it: 30 Hz instead of the Leap's 110, through the landmark mapping (placement,
    flags, grab, palm velocity by finite difference). The controller's commands are those
    of the Leap-rate original."""
    from gesture_bridge.controller import ControllerDaemon, ControllerOptions

    script = f"synthetic:{ROOT / 'vocabularies' / 'scripts' / 'demo_hand.yaml'}"
    vocab = [str(ROOT / "vocabularies" / "hand_jog.yaml")]

    def commands(frames) -> list[str]:
        ctl = ControllerDaemon(ControllerOptions(vocabularies=vocab, source=script),
                               out=lambda line: None)
        return [c.line for f in frames for c in ctl.process(f) if c.kind != "refresh"]

    leap = [f for f in open_source(script).iter_frames() if f.kind == "hand"]
    camera_at = np.array([0.0, 0.5, 0.2])
    mapper, cal, seen, next_t = LandmarkMapper(CAM), SensorCalibration.default(), [], 0.0
    for f in leap:
        if f.timestamp + 1e-9 < next_t:
            continue
        next_t = f.timestamp + 1.0 / 30.0
        lms = [hand_to_landmarks(h, camera_at) for h in f.hands]
        seen.append(cal.to_g(mapper.hands(lms, f.timestamp)))
    rate = len(seen) / (leap[-1].timestamp - leap[0].timestamp)
    assert 25 < rate < 31, rate
    expected = commands(leap)
    assert len(expected) >= 7, expected  # six swipes and the fist's STOP at least
    assert commands(seen) == expected
    await asyncio.sleep(0)
