"""A webcam or a video file, tracked by MediaPipe: ``camera:0`` and ``video:FILE``.

MediaPipe's pose and hand landmarkers (the legacy ``mediapipe.solutions`` API, whose
models ship inside the wheel: nothing is downloaded at run time) turn each image into a
body frame and a hand frame. It needs the ``camera`` extra (``pip install
'gesture-bridge[camera]'``), in a venv without the decoder extra: those MediaPipe wheels
need numpy < 2, Pinocchio numpy >= 2. The mapping core below is pure numpy and imports
neither MediaPipe nor OpenCV; only opening a source does.

**Where things are.** MediaPipe's *world* landmarks are metric (metres) but centred (pose:
between the hips; hand: the hand's middle), in camera axes (+x image right, +y image
down, +z out of the lens). Each set is placed in the camera by the translation that best
reprojects it onto its image landmarks through a pinhole of horizontal field of view
``fov`` (:func:`place_in_camera`, linear least squares; the rotation is already the
camera's). A wrong ``fov`` scales the distance to the camera, not lateral motion, so
swipes keep their speeds. Frames carry ``frame_id = "camera"``; the default transform into
G (:data:`~gesture_bridge.tracking.calibration.CAMERA_TO_G`) is the user's frame, the
camera facing them (+x their right, +y toward the camera, +z up), as for the Leap; a
calibration file may give ``camera:`` its measured 4×4.

**Body.** The 33 pose landmarks become our ``coco18`` layout (:data:`POSE_TO_COCO18`; Neck
is the shoulders' midpoint), confidence = MediaPipe's visibility, a joint below
``min_visibility`` untracked (confidence 0, NaN). Left and right are the person's own.

**Hands.** The 21 hand landmarks become a :class:`~gesture_bridge.frames.Hand` with the
Leap source's finger model: per finger MCP, PIP, DIP, tip (the thumb's CMC, MCP, IP, tip,
as the Leap's zero-length thumb metacarpal gives it); palm position the mean of the wrist
and the four finger MCPs; direction wrist → middle MCP; palm normal out of the palm, from
the index and pinky MCPs (by side); the extended flags, finger directions, grab and pinch
computed from that geometry exactly as the fusion stage does for the Leap's hands
(:func:`gesture_bridge.tracking.fusion.rebuild_fingers`: extended when the MCP → tip
chord is within 40° of the finger's base direction); palm velocity by finite difference
from the previous frame that had that side. MediaPipe labels handedness as if the image
were mirrored (a selfie view); the images here are not (``mirrored=True`` for a video
that was), so its label is swapped.

Options (``open_source("camera:0", fov=70, ...)``, or in the spec itself, as the command
line gives it: ``camera:0?track=hands&fov=70``): ``fov`` (deg, default 60),
``mirrored`` (False), ``track`` (``"both"``, ``"hands"`` or ``"body"``), ``max_hands`` (2),
``min_detection`` (0.5), ``min_tracking`` (0.5), ``min_visibility`` (0.5), ``hand_model``
(0 lite or 1 full, default 1; the pose model is the bundled full one), ``limit`` (frames),
``width``/``height`` (the camera's capture size). Each image gives one HandFrame (no hand
seen: an empty one, so a lost hand is seen) and, when a person is found, one BodyFrame.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gesture_bridge.frames import (
    COCO18,
    FINGER_NAMES,
    BodyFrame,
    Finger,
    Hand,
    HandFrame,
    TrackingFrame,
)
from gesture_bridge.sources.base import (
    FrameSpace,
    Source,
    SourceConnectionError,
    SourceSpecError,
)
from gesture_bridge.tracking.calibration import SensorCalibration
from gesture_bridge.tracking.fusion import _grab, _pinch, finger_features, rebuild_fingers

FRAME_ID = "camera"

#: MediaPipe Pose landmark index of each coco18 joint (Neck: None, the shoulders' middle).
POSE_TO_COCO18: dict[str, int | None] = {
    "Nose": 0, "Neck": None,
    "RShoulder": 12, "RElbow": 14, "RWrist": 16,
    "LShoulder": 11, "LElbow": 13, "LWrist": 15,
    "RHip": 24, "RKnee": 26, "RAnkle": 28,
    "LHip": 23, "LKnee": 25, "LAnkle": 27,
    "REye": 5, "LEye": 2, "REar": 8, "LEar": 7,
}
_POSE_INDEX = np.array([-1 if POSE_TO_COCO18[j] is None else POSE_TO_COCO18[j] for j in COCO18])
_NECK = COCO18.index("Neck")
_SHOULDERS = (11, 12)

#: MediaPipe Hands landmark indices: the wrist, then each finger's four joints in our
#: order (MCP, PIP, DIP, tip; the thumb's CMC, MCP, IP, tip), thumb to pinky.
WRIST = 0
FINGER_LANDMARKS: tuple[tuple[int, int, int, int], ...] = (
    (1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20))
_PALM = (0, 5, 9, 13, 17)
_INDEX_MCP, _MIDDLE_MCP, _PINKY_MCP = 5, 9, 17

#: A side not seen for longer than this starts again with zero palm velocity, s.
VELOCITY_GAP_S = 0.25


# --- the pure mapping core ------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Pinhole:
    """An image's pinhole camera: size in pixels and horizontal field of view."""

    width: int
    height: int
    fov_deg: float = 60.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise SourceSpecError(f"image size {self.width}x{self.height}: must be positive")
        if not 10.0 <= self.fov_deg <= 170.0:
            raise SourceSpecError(f"fov {self.fov_deg:g}: expected 10..170 degrees")

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2.0)

    def pixels(self, normalized: np.ndarray) -> np.ndarray:
        """MediaPipe's normalized image coordinates (N, 2) in [0, 1] → pixels."""
        return np.asarray(normalized, dtype=float)[:, :2] * (self.width, self.height)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) → pixels (N, 2)."""
        p = np.asarray(points, dtype=float)
        return self.focal * p[:, :2] / p[:, 2:3] + (self.width / 2.0, self.height / 2.0)


def place_in_camera(world: np.ndarray, pixels: np.ndarray, camera: Pinhole,
                    weights: np.ndarray | None = None) -> np.ndarray | None:
    """The translation t that puts centred metric points ``world`` (N, 3, camera axes) where
    they project onto ``pixels`` (N, 2): weighted least squares on
    f (X + tx) = u' (Z + tz), f (Y + ty) = v' (Z + tz), u' = u − cx, v' = v − cy.
    None when fewer than 3 points weigh in or the solution is not in front of the lens."""
    w = np.ones(len(world)) if weights is None else np.asarray(weights, dtype=float)
    ok = (w > 0) & np.all(np.isfinite(world), axis=1) & np.all(np.isfinite(pixels), axis=1)
    if np.count_nonzero(ok) < 3:
        return None
    x, y, z = world[ok].T
    u = pixels[ok, 0] - camera.width / 2.0
    v = pixels[ok, 1] - camera.height / 2.0
    f = camera.focal
    n = len(x)
    a = np.zeros((2 * n, 3))
    a[:n, 0], a[:n, 2] = f, -u
    a[n:, 1], a[n:, 2] = f, -v
    b = np.concatenate([u * z - f * x, v * z - f * y])
    sw = np.sqrt(np.concatenate([w[ok], w[ok]]))
    t, *_ = np.linalg.lstsq(a * sw[:, None], b * sw, rcond=None)
    if not np.all(np.isfinite(t)) or t[2] + float(np.min(z)) <= 0.0:
        return None
    return t


def pose_to_body(world: np.ndarray, image: np.ndarray, camera: Pinhole, timestamp: float,
                 *, min_visibility: float = 0.5) -> BodyFrame | None:
    """33 pose landmarks → a coco18 :class:`BodyFrame` in camera coordinates (metres).

    ``world``: (33, 4) world landmarks x, y, z, visibility; ``image``: (33, ≥2) normalized
    image landmarks. None when the body cannot be placed (too few visible landmarks)."""
    world = np.asarray(world, dtype=float)
    if world.shape != (33, 4):
        raise ValueError(f"pose world landmarks: expected (33, 4), got {world.shape}")
    vis = np.clip(world[:, 3], 0.0, 1.0)
    t = place_in_camera(world[:, :3], camera.pixels(image), camera,
                        np.where(vis >= min_visibility, vis, 0.0))
    if t is None:
        return None
    pts = world[:, :3] + t
    joints = np.where(_POSE_INDEX[:, None] >= 0, pts[np.maximum(_POSE_INDEX, 0)], np.nan)
    conf = np.where(_POSE_INDEX >= 0, vis[np.maximum(_POSE_INDEX, 0)], 0.0)
    joints[_NECK] = pts[list(_SHOULDERS)].mean(axis=0)
    conf[_NECK] = float(vis[list(_SHOULDERS)].min())
    untracked = conf < min_visibility
    joints[untracked] = np.nan
    conf[untracked] = 0.0
    return BodyFrame(timestamp=timestamp, layout="coco18", joints=joints, confidence=conf,
                     frame_id=FRAME_ID)


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0.0 else v


def landmarks_to_hand(points: np.ndarray, side: Literal["left", "right"], *,
                      confidence: float = 1.0, hand_id: int = 0,
                      palm_velocity: np.ndarray | None = None) -> Hand:
    """21 hand landmarks in camera coordinates (metres) → a Leap-style :class:`Hand`
    (module docstring: palm, direction, normal; flags, grab and pinch as the fusion
    stage computes them)."""
    pts = np.asarray(points, dtype=float)
    if pts.shape != (21, 3):
        raise ValueError(f"hand landmarks: expected (21, 3), got {pts.shape}")
    wrist = pts[WRIST]
    palm = pts[list(_PALM)].mean(axis=0)
    direction = _unit(pts[_MIDDLE_MCP] - wrist)
    normal = _unit(np.cross(pts[_INDEX_MCP] - wrist, pts[_PINKY_MCP] - wrist))
    if side == "left":
        normal = -normal
    normal = _unit(normal - float(normal @ direction) * direction)
    raw = tuple(Finger(name=name, extended=False, joints=pts[list(idx)].copy(),
                       direction=_unit(pts[idx[3]] - pts[idx[2]]))
                for name, idx in zip(FINGER_NAMES, FINGER_LANDMARKS, strict=True))
    hand = Hand(side=side, palm_position=palm, palm_normal=normal, direction=direction,
                palm_velocity=np.zeros(3) if palm_velocity is None else palm_velocity,
                grab_strength=0.0, fingers=raw, confidence=float(confidence), hand_id=hand_id)
    theta_s, theta_l = finger_features(hand)
    fingers = rebuild_fingers(hand, theta_s, theta_l)
    tips = np.stack([f.joints[3] for f in fingers])
    return Hand(side=side, palm_position=palm, palm_normal=normal, direction=direction,
                palm_velocity=hand.palm_velocity, grab_strength=_grab(theta_s),
                fingers=fingers, pinch_strength=_pinch(tips), confidence=float(confidence),
                hand_id=hand_id)


@dataclass(frozen=True, slots=True)
class HandLandmarks:
    """One hand as MediaPipe reports it: world (21, 3) m, image (21, ≥2) normalized, its
    handedness label ("Left"/"Right", as for a mirrored image) and score."""

    world: np.ndarray
    image: np.ndarray
    label: str
    score: float


class LandmarkMapper:
    """Sans-I/O: MediaPipe landmarks of successive images in, our frames (camera axes) out.

    Keeps what a frame needs from the one before: each side's palm position and time (for
    the palm velocity) and hand ids (a side keeps its id while it stays in view)."""

    def __init__(self, camera: Pinhole, *, mirrored: bool = False,
                 min_visibility: float = 0.5) -> None:
        self.camera = camera
        self.mirrored = mirrored
        self.min_visibility = float(min_visibility)
        self._last: dict[str, tuple[float, np.ndarray, int]] = {}
        self._next_id = 1

    def side(self, label: str) -> Literal["left", "right"]:
        """Our side for MediaPipe's label (which assumes a mirrored image)."""
        if label not in ("Left", "Right"):
            raise ValueError(f"handedness label {label!r}: expected 'Left' or 'Right'")
        own = label == "Left"  # an unmirrored image: MediaPipe's "Left" is the right hand
        if self.mirrored:
            own = not own
        return "right" if own else "left"

    def body(self, world: np.ndarray, image: np.ndarray, t: float) -> BodyFrame | None:
        return pose_to_body(world, image, self.camera, t, min_visibility=self.min_visibility)

    def hands(self, found: Sequence[HandLandmarks], t: float) -> HandFrame:
        best: dict[str, tuple[HandLandmarks, np.ndarray]] = {}
        for h in found:
            side = self.side(h.label)
            offset = place_in_camera(np.asarray(h.world, dtype=float),
                                     self.camera.pixels(h.image), self.camera)
            if offset is None or (side in best and best[side][0].score >= h.score):
                continue
            best[side] = (h, np.asarray(h.world, dtype=float) + offset)
        hands = []
        for side in ("left", "right"):
            if side not in best:
                self._last.pop(side, None)
                continue
            h, pts = best[side]
            palm = pts[list(_PALM)].mean(axis=0)
            last = self._last.get(side)
            if last is not None and 0.0 < t - last[0] <= VELOCITY_GAP_S:
                velocity, hand_id = (palm - last[1]) / (t - last[0]), last[2]
            else:
                velocity = np.zeros(3)
                hand_id = last[2] if last is not None else self._new_id()
            self._last[side] = (t, palm, hand_id)
            hands.append(landmarks_to_hand(pts, side, confidence=h.score, hand_id=hand_id,
                                           palm_velocity=velocity))
        return HandFrame(timestamp=t, hands=tuple(hands), frame_id=FRAME_ID)

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id - 1


# --- MediaPipe and OpenCV (imported only here) ---------------------------------------

CAMERA_EXTRA_HINT = ("needs the 'camera' extra (MediaPipe): pip install "
                     "'gesture-bridge[camera]', in a venv without the decoder extra "
                     "(MediaPipe's bundled-model wheels need numpy < 2, Pinocchio numpy >= 2)")


def _import_mediapipe(spec: str) -> tuple[Any, Any]:
    try:
        import cv2
        import mediapipe as mp
    except ImportError as exc:
        raise SourceSpecError(f"{spec}: {CAMERA_EXTRA_HINT} ({exc})") from None
    if not hasattr(mp, "solutions"):
        raise SourceSpecError(
            f"{spec}: mediapipe {getattr(mp, '__version__', '?')} has no bundled models "
            "(mediapipe.solutions is gone from 0.10.30 on); "
            f"{CAMERA_EXTRA_HINT}")
    return mp, cv2


def _landmarks(lst: Any, with_visibility: bool) -> np.ndarray:
    if with_visibility:
        return np.array([(p.x, p.y, p.z, p.visibility) for p in lst.landmark], dtype=float)
    return np.array([(p.x, p.y, p.z) for p in lst.landmark], dtype=float)


class CameraSource(Source):
    """Frames from a webcam (``camera:N``) or a video file (``video:FILE``), MediaPipe-tracked.

    ``iter_frames()`` reads and tracks as fast as it can (a video: every frame; a webcam:
    until closed or ``limit``); ``stream()`` does the same on a worker thread, so the event
    loop never waits on the camera or the models, and paces a video at its timestamps
    unless ``fast`` (a webcam is paced by itself). See the module docstring for options.
    """

    def __init__(self, spec: str, *, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None, fov: float = 60.0,
                 mirrored: bool = False, track: str = "both", max_hands: int = 2,
                 min_detection: float = 0.5, min_tracking: float = 0.5,
                 min_visibility: float = 0.5, hand_model: int = 1, limit: int | None = None,
                 width: int | None = None, height: int | None = None) -> None:
        super().__init__(spec, frame=frame, calibration=calibration)
        scheme, _, target = spec.partition(":")
        target = target.partition("?")[0]
        if scheme == "camera":
            if not target.isdigit():
                raise SourceSpecError(f"{spec!r}: expected camera:N, N the camera's index "
                                      "(0 for the first, /dev/video0)")
            self.device: int | str = int(target)
        elif scheme == "video":
            if not Path(target).is_file():
                raise SourceSpecError(f"{spec}: no such file {target!r}")
            self.device = target
        else:
            raise SourceSpecError(f"{spec!r}: expected camera:N or video:FILE")
        if track not in ("both", "hands", "body"):
            raise SourceSpecError(f"{spec}: track must be both, hands or body, got {track!r}")
        if hand_model not in (0, 1):
            raise SourceSpecError(f"{spec}: hand_model must be 0 (lite) or 1 (full)")
        if not 1 <= max_hands <= 2:
            raise SourceSpecError(f"{spec}: max_hands must be 1 or 2")
        for name, v in (("min_detection", min_detection), ("min_tracking", min_tracking),
                        ("min_visibility", min_visibility)):
            if not 0.0 <= v <= 1.0:
                raise SourceSpecError(f"{spec}: {name} must be in [0, 1], got {v}")
        if limit is not None and limit < 1:
            raise SourceSpecError(f"{spec}: limit must be >= 1")
        Pinhole(1, 1, fov)  # checks the range
        self.fov = float(fov)
        self.mirrored = bool(mirrored)
        self.track = track
        self.max_hands = int(max_hands)
        self.min_detection = float(min_detection)
        self.min_tracking = float(min_tracking)
        self.min_visibility = float(min_visibility)
        self.hand_model = int(hand_model)
        self.limit = limit
        self.size = (width, height)
        self.live = scheme == "camera"
        self._mp, self._cv2 = _import_mediapipe(spec)
        self._closed = threading.Event()

    def _open_capture(self) -> Any:
        cv2 = self._cv2
        cap = cv2.VideoCapture(self.device)
        if not cap.isOpened():
            cap.release()
            what = (f"camera {self.device} (is there a /dev/video{self.device}, and may this "
                    "user read it?)" if self.live else f"video {self.device} (not a format "
                    "OpenCV's FFmpeg reads?)")
            raise SourceConnectionError(f"{self.spec}: cannot open {what}")
        w, h = self.size
        if self.live and w:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, w)
        if self.live and h:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, h)
        return cap

    def iter_frames(self) -> Iterator[TrackingFrame]:
        mp, cv2 = self._mp, self._cv2
        cap = self._open_capture()
        pose = hands = None
        try:
            if self.track in ("both", "body"):
                pose = mp.solutions.pose.Pose(
                    static_image_mode=False, model_complexity=1, smooth_landmarks=True,
                    min_detection_confidence=self.min_detection,
                    min_tracking_confidence=self.min_tracking)
            if self.track in ("both", "hands"):
                hands = mp.solutions.hands.Hands(
                    static_image_mode=False, max_num_hands=self.max_hands,
                    model_complexity=self.hand_model,
                    min_detection_confidence=self.min_detection,
                    min_tracking_confidence=self.min_tracking)
            mapper: LandmarkMapper | None = None
            n = 0
            while not self._closed.is_set() and (self.limit is None or n < self.limit):
                ok, bgr = cap.read()
                if not ok:
                    if self.live:
                        raise SourceConnectionError(f"{self.spec}: the camera stopped "
                                                    "delivering images")
                    return
                t = (time.monotonic() if self.live
                     else cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)
                if self.mirrored:
                    bgr = cv2.flip(bgr, 1)
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                rgb.flags.writeable = False
                if mapper is None:
                    mapper = LandmarkMapper(Pinhole(rgb.shape[1], rgb.shape[0], self.fov),
                                            mirrored=self.mirrored,
                                            min_visibility=self.min_visibility)
                n += 1
                yield from self._track(mapper, pose, hands, rgb, t)
        finally:
            for model in (pose, hands):
                if model is not None:
                    model.close()
            cap.release()

    def _track(self, mapper: LandmarkMapper, pose: Any, hands: Any, rgb: np.ndarray,
               t: float) -> Iterator[TrackingFrame]:
        if pose is not None:
            r = pose.process(rgb)
            if r.pose_world_landmarks is not None and r.pose_landmarks is not None:
                body = mapper.body(_landmarks(r.pose_world_landmarks, True),
                                   _landmarks(r.pose_landmarks, False), t)
                if body is not None:
                    yield self.to_output(body)
        if hands is not None:
            r = hands.process(rgb)
            found = [HandLandmarks(world=_landmarks(w, False), image=_landmarks(i, False),
                                   label=c.classification[0].label,
                                   score=float(c.classification[0].score))
                     for w, i, c in zip(r.multi_hand_world_landmarks or (),
                                        r.multi_hand_landmarks or (),
                                        r.multi_handedness or (), strict=False)]
            yield self.to_output(mapper.hands(found, t))

    async def stream(
        self,
        *,
        fast: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[object]] = asyncio.sleep,
    ) -> AsyncIterator[TrackingFrame]:
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue = asyncio.Queue(maxsize=8)
        done = object()

        def put(item: object) -> None:
            asyncio.run_coroutine_threadsafe(queue.put(item), loop).result()

        def work() -> None:
            try:
                for f in self.iter_frames():
                    put(f)
            except BaseException as exc:  # handed to the reader, raised there
                put(exc)
            put(done)

        worker = threading.Thread(target=work, name=f"source {self.spec}", daemon=True)
        worker.start()
        t0: tuple[float, float] | None = None
        try:
            while (item := await queue.get()) is not done:
                if isinstance(item, BaseException):
                    raise item
                if not (fast or self.live):
                    if t0 is None:
                        t0 = (item.timestamp, clock())
                    delay = t0[1] + (item.timestamp - t0[0]) - clock()
                    if delay > 0.0:
                        await sleep(delay)
                item.arrival_ns = time.monotonic_ns()
                yield item
        finally:
            self._closed.set()
            while worker.is_alive():  # let a put() in flight finish, so the thread ends
                while not queue.empty():
                    queue.get_nowait()
                await asyncio.sleep(0.01)

    def close(self) -> None:
        self._closed.set()


def _flag(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"{text!r} is not true or false")


#: Options a spec may carry after ``?`` (``camera:0?track=hands&fov=70``), and their types.
SPEC_OPTIONS: dict[str, Callable[[str], Any]] = {
    "fov": float, "mirrored": _flag, "track": str, "max_hands": int,
    "min_detection": float, "min_tracking": float, "min_visibility": float,
    "hand_model": int, "limit": int, "width": int, "height": int,
}


def spec_options(spec: str) -> dict[str, Any]:
    """The options in a spec's ``?key=value&...`` part (:data:`SPEC_OPTIONS`); a
    SourceSpecError names an unknown key or a bad value."""
    from urllib.parse import parse_qsl

    _, _, query = spec.partition("?")
    out: dict[str, Any] = {}
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise SourceSpecError(f"{spec!r}: options after '?' must be key=value&...") from None
    for key, value in pairs:
        if key not in SPEC_OPTIONS:
            raise SourceSpecError(f"{spec!r}: unknown option {key!r} (known: "
                                  f"{', '.join(SPEC_OPTIONS)})")
        if key in out:
            raise SourceSpecError(f"{spec!r}: option {key!r} given twice")
        try:
            out[key] = SPEC_OPTIONS[key](value)
        except ValueError as exc:
            raise SourceSpecError(f"{spec!r}: option {key}={value!r}: {exc}") from None
    return out


def open_camera(spec: str, **options: Any) -> CameraSource:
    """Factory for ``camera:N[?options]`` and ``video:FILE[?options]``; an option both in
    the spec and in ``options`` is refused."""
    from_spec = spec_options(spec)
    both = sorted(set(from_spec) & set(options))
    if both:
        raise SourceSpecError(f"{spec!r}: {', '.join(both)} given in the spec and as options")
    return CameraSource(spec, **from_spec, **options)
