"""Sensor → cell frame G: one rigid 4×4 transform per sensor, and frames re-expressed in G.

G is right-handed, metres, +z up (DESIGN.md §2). For hands +x is the user's
right and +y points away from the user, toward the robot. A transform
``T_G_sensor`` maps a point from sensor coordinates to G::

    p_G = R · p_sensor + t          (positions: joints, palm, finger joints)
    v_G = R · v_sensor              (directions, normals, velocities)

Defaults (overridable per sensor by a 4×4 in YAML):

- Leap Motion (+x right, +y up, +z toward the user): G = (x, −z, y).
- Kinect v2 camera space (+y up, +z away from the sensor): G = (−x, z, y).
- A webcam (OpenCV/MediaPipe camera axes: +x image right, +y image down, +z out of the
  lens) facing the user: G = (−x, −z, −y), the user's frame as for the Leap (+x their
  right, +y from them toward the camera, +z up), so hand vocabularies' directions hold.

Both are proper rotations (det +1) with zero translation: G's origin sits at
the sensor until a measured calibration says otherwise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import located_yaml
from gesture_bridge.errors import GestureBridgeError
from gesture_bridge.frames import BodyFrame, Finger, Hand, TrackingFrame

#: Leap Motion frame → G: (x, y, z)_leap ↦ (x, −z, y).
LEAP_TO_G: np.ndarray = np.array(
    [[1.0, 0.0, 0.0, 0.0],
     [0.0, 0.0, -1.0, 0.0],
     [0.0, 1.0, 0.0, 0.0],
     [0.0, 0.0, 0.0, 1.0]]
)

#: Kinect v2 camera space → G: (x, y, z)_cam ↦ (−x, z, y).
KINECT_TO_G: np.ndarray = np.array(
    [[-1.0, 0.0, 0.0, 0.0],
     [0.0, 0.0, 1.0, 0.0],
     [0.0, 1.0, 0.0, 0.0],
     [0.0, 0.0, 0.0, 1.0]]
)

#: Webcam camera axes → G, the camera facing the user: (x, y, z)_cam ↦ (−x, −z, −y).
CAMERA_TO_G: np.ndarray = np.array(
    [[-1.0, 0.0, 0.0, 0.0],
     [0.0, 0.0, -1.0, 0.0],
     [0.0, -1.0, 0.0, 0.0],
     [0.0, 0.0, 0.0, 1.0]]
)

#: The sensor frame ids sources put in ``frame_id``, and their default transforms.
DEFAULT_TRANSFORMS: dict[str, np.ndarray] = {"leap": LEAP_TO_G, "kinect": KINECT_TO_G,
                                             "camera": CAMERA_TO_G}

#: Largest accepted deviation of RᵀR from I and of det R from 1 (about 7 significant digits).
RIGID_TOLERANCE = 1e-5


class CalibrationError(GestureBridgeError, ValueError):
    """A transform that is not a proper rigid transform, or a malformed calibration file."""


def validate_rigid(matrix: object, *, where: str = "transform") -> np.ndarray:
    """``matrix`` as a (4, 4) float array if it is a proper rigid transform, else CalibrationError.

    Proper rigid: finite, last row (0, 0, 0, 1), rotation block orthonormal
    (‖RᵀR − I‖_max ≤ :data:`RIGID_TOLERANCE`) with det R = +1 (no mirroring).
    """
    try:
        m = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: expected a 4x4 matrix of numbers") from None
    if m.shape != (4, 4):
        raise CalibrationError(f"{where}: expected a 4x4 matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise CalibrationError(f"{where}: matrix has non-finite entries")
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise CalibrationError(f"{where}: last row must be [0, 0, 0, 1], got {m[3].tolist()}")
    r = m[:3, :3]
    dev = float(np.max(np.abs(r.T @ r - np.eye(3))))
    if dev > RIGID_TOLERANCE:
        raise CalibrationError(
            f"{where}: rotation block is not orthonormal (max |RᵀR − I| = {dev:.2e}); "
            "give it with at least 7 significant digits"
        )
    det = float(np.linalg.det(r))
    if abs(det - 1.0) > RIGID_TOLERANCE:
        raise CalibrationError(
            f"{where}: rotation block has det {det:+.6f}; a proper rotation has det +1 "
            "(this one mirrors, i.e. swaps handedness)"
        )
    return m


@dataclass(frozen=True)
class SensorCalibration:
    """Transforms ``T_G_sensor`` by sensor frame id (``"leap"``, ``"kinect"``, ...)."""

    transforms: Mapping[str, np.ndarray] = field(
        default_factory=lambda: {k: v.copy() for k, v in DEFAULT_TRANSFORMS.items()}
    )

    def __post_init__(self) -> None:
        checked = {}
        for name, m in self.transforms.items():
            if name == "G":
                raise CalibrationError("'G' is the cell frame itself, not a sensor")
            checked[name] = validate_rigid(m, where=f"calibration.{name}")
        object.__setattr__(self, "transforms", checked)

    @classmethod
    def default(cls) -> SensorCalibration:
        return cls()

    @classmethod
    def from_mapping(cls, data: Mapping, *, where: str = "calibration",
                     lines: Mapping[str, int] | None = None) -> SensorCalibration:
        """The defaults overridden by ``{sensor: 4x4 nested list}``.

        ``lines`` maps sensor names to their line in the file, for error messages.
        """
        if not isinstance(data, Mapping):
            raise CalibrationError(f"{where}: expected a mapping sensor -> 4x4 matrix")
        transforms = {k: v.copy() for k, v in DEFAULT_TRANSFORMS.items()}
        for name, m in data.items():
            loc = f"{where}:{lines[name]}" if lines and name in lines else where
            if not isinstance(name, str) or not name or name == "G":
                raise CalibrationError(f"{loc}: bad sensor name {name!r}")
            transforms[name] = validate_rigid(m, where=f"{loc}: {name}")
        return cls(transforms)

    @classmethod
    def from_yaml(cls, path: str | Path) -> SensorCalibration:
        """Read ``{sensor: 4x4}`` (optionally under a top-level ``calibration:`` key) from YAML.

        Errors say ``file:line: what is wrong``.
        """
        p = Path(path)
        try:
            doc = located_yaml.parse(located_yaml.read_text(p), str(p), syntax="not valid YAML")
            if doc.root is None:
                return cls()
            return doc.run(cls._from_node, doc.root)
        except located_yaml.LocatedError as exc:
            raise CalibrationError(str(exc)) from None

    @classmethod
    def _from_node(cls, node: located_yaml.Node) -> SensorCalibration:
        if node.is_mapping:
            top = node.mapping("calibration")
            if set(top) == {"calibration"}:
                node = top["calibration"]
        if not node.is_mapping:
            raise node.error("expected a mapping sensor -> 4x4 matrix")
        sensors = node.mapping("calibration")
        data = {name: value.value(name) for name, value in sensors.items()}
        lines = {name: node.key_line(name) or value.line for name, value in sensors.items()}
        return cls.from_mapping(data, where=node.file, lines=lines)

    def transform(self, sensor: str) -> np.ndarray:
        """``T_G_sensor`` (4×4), identity for ``"G"``."""
        if sensor == "G":
            return np.eye(4)
        try:
            return self.transforms[sensor]
        except KeyError:
            raise CalibrationError(
                f"no transform for sensor frame {sensor!r} (known: {sorted(self.transforms)})"
            ) from None

    def to_g(self, frame: TrackingFrame) -> TrackingFrame:
        """``frame`` re-expressed in G (a new frame); a frame already in G is returned as is."""
        if frame.frame_id == "G":
            return frame
        return transform_frame(frame, self.transform(frame.frame_id), "G")


def transform_frame(frame: TrackingFrame, matrix: np.ndarray, frame_id: str) -> TrackingFrame:
    """A copy of ``frame`` with positions mapped by ``matrix`` and vectors by its rotation.

    NaN joints (not tracked) stay NaN.
    """
    r = matrix[:3, :3]
    t = matrix[:3, 3]
    if isinstance(frame, BodyFrame):
        return dataclasses.replace(frame, joints=frame.joints @ r.T + t,
                                   confidence=frame.confidence.copy(), frame_id=frame_id)
    hands = tuple(_transform_hand(h, r, t) for h in frame.hands)
    return dataclasses.replace(frame, hands=hands, frame_id=frame_id)


def _transform_hand(hand: Hand, r: np.ndarray, t: np.ndarray) -> Hand:
    fingers = tuple(
        Finger(name=f.name, extended=f.extended, joints=f.joints @ r.T + t,
               direction=r @ f.direction)
        for f in hand.fingers
    )
    return dataclasses.replace(
        hand, palm_position=r @ hand.palm_position + t, palm_normal=r @ hand.palm_normal,
        direction=r @ hand.direction, palm_velocity=r @ hand.palm_velocity, fingers=fingers,
    )

