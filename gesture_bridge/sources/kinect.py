"""Kinect for Windows v2 body frames from CSV (``kinect-csv:FILE``).

One line a frame, no header: the timestamp in 100 ns ticks, then 25 × (X, Y,
Z, TrackingState) in Kinect v2 ``JointType`` order (``frames.KINECT_V2_25``),
camera space in metres (+Y up, +Z away from the sensor). A trailing comma is
allowed; blank lines are skipped.

Tracking states (``TrackingState``): 2 tracked → confidence 1; 1 inferred → a
lower confidence (``inferred_confidence``, default 0.5) and its position; 0 not
tracked → confidence 0 and NaN, never the (usually zero) position the file holds.

Frames are parsed in the camera frame (``frame_id = "kinect"``) and handed
out in G unless the source was opened with ``frame="sensor"``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gesture_bridge.frames import KINECT_V2_25, BodyFrame, TrackingFrame
from gesture_bridge.sources.base import FrameSpace, Source, SourceFormatError, SourceSpecError
from gesture_bridge.tracking.calibration import SensorCalibration

N_JOINTS = len(KINECT_V2_25)
#: Kinect timestamps are in 100 ns ticks.
TICKS_PER_SECOND = 10_000_000
NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2


def parse_kinect_line(line: str, *, where: str = "kinect csv",
                      inferred_confidence: float = 0.5) -> BodyFrame:
    """One CSV line → :class:`BodyFrame` (layout ``kinect_v2``, camera frame, metres)."""
    fields = [f.strip() for f in line.strip().split(",")]
    if fields and fields[-1] == "":
        fields.pop()  # trailing comma
    expected = 1 + 4 * N_JOINTS
    if len(fields) != expected:
        raise SourceFormatError(
            where, f"expected {expected} fields (timestamp + 25 joints × X,Y,Z,state), "
                   f"got {len(fields)}")
    try:
        ticks = int(fields[0])
    except ValueError:
        raise SourceFormatError(where, f"timestamp {fields[0]!r} is not an integer "
                                       "(100 ns ticks)") from None
    joints = np.empty((N_JOINTS, 3))
    confidence = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        base = 1 + 4 * j
        state_text = fields[base + 3]
        if state_text not in ("0", "1", "2"):
            raise SourceFormatError(
                where, f"{KINECT_V2_25[j]} (field {base + 4}): tracking state must be 0, 1 or 2, "
                       f"got {state_text!r}")
        state = int(state_text)
        if state == NOT_TRACKED:
            joints[j] = math.nan
            confidence[j] = 0.0
            continue
        try:
            xyz = [float(fields[base + k]) for k in range(3)]
        except ValueError:
            raise SourceFormatError(
                where, f"{KINECT_V2_25[j]} (field {base + 1}): position "
                       f"{fields[base:base + 3]} is not 3 numbers") from None
        if not all(math.isfinite(c) for c in xyz):
            raise SourceFormatError(where, f"{KINECT_V2_25[j]}: non-finite position {xyz}")
        joints[j] = xyz
        confidence[j] = 1.0 if state == TRACKED else inferred_confidence
    return BodyFrame(timestamp=ticks / TICKS_PER_SECOND, layout="kinect_v2", joints=joints,
                     confidence=confidence, frame_id="kinect")


class KinectCsvSource(Source):
    """Body frames from a Kinect v2 CSV recording; the whole file is checked when opened."""

    kind = "body"

    def __init__(self, path: str | Path, *, spec: str | None = None, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None,
                 inferred_confidence: float = 0.5) -> None:
        self.path = Path(path)
        super().__init__(spec or f"kinect-csv:{self.path}", frame=frame, calibration=calibration)
        if not (0.0 < inferred_confidence <= 1.0):
            raise SourceSpecError(
                f"{self.spec}: inferred_confidence must be in (0, 1], got {inferred_confidence}")
        self.inferred_confidence = float(inferred_confidence)
        if not self.path.is_file():
            raise SourceSpecError(f"{self.spec}: no such file {str(self.path)!r}")
        self.frame_count = sum(1 for _ in self._parse())

    def _parse(self) -> Iterator[BodyFrame]:
        with open(self.path, encoding="utf-8") as fh:
            for lineno, line in enumerate(fh, 1):
                if line.strip():
                    yield parse_kinect_line(line, where=f"{self.path}:{lineno}",
                                            inferred_confidence=self.inferred_confidence)

    def iter_frames(self) -> Iterator[TrackingFrame]:
        for frame in self._parse():
            yield self.to_output(frame)


def open_kinect_csv(spec: str, **options: Any) -> KinectCsvSource:
    """Factory for ``kinect-csv:FILE``."""
    return KinectCsvSource(spec.partition(":")[2], spec=spec, **options)
