"""The scripted performer as a source (``synthetic:SCRIPT.yaml``).

A thin wrapper: :mod:`gesture_bridge.sources.performer` makes the frames (in G, with
noise, tremor, dropouts and ground-truth labels); this module only puts them
behind the :class:`Source` interface. The performer is imported when a
synthetic source is opened, not before.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gesture_bridge.frames import GroundTruth, HandFrame, TrackingFrame
from gesture_bridge.sources.base import FrameSpace, Source
from gesture_bridge.tracking.calibration import SensorCalibration, transform_frame


class SyntheticSource(Source):
    """Frames and labels of a performer script.

    ``seed`` and ``layout`` (``"coco18"`` or ``"kinect_v2"``) go to the
    performer when given; otherwise the script's or the performer's defaults
    apply. Every :meth:`iter_frames` pass runs a fresh, identically seeded
    performer, so passes are identical. ``labels`` are the ground truth of the
    most recent pass (or of the performer built at open).

    The performer emits frames in G; with ``frame="sensor"`` they are seen from the sensor
    (the inverse of its ``calibration`` transform), the source's ``name`` or else the
    frame type's default sensor (``leap`` for hands, ``kinect`` for bodies).
    """

    def __init__(self, script: str | Path, *, spec: str | None = None, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None, seed: int | None = None,
                 layout: str | None = None) -> None:
        from gesture_bridge.sources.performer import Performer, load_script

        super().__init__(spec or f"synthetic:{script}", frame=frame, calibration=calibration)
        self.script_path = script
        self._script = load_script(Path(script))
        self._options: dict[str, Any] = {}
        if seed is not None:
            self._options["seed"] = seed
        if layout is not None:
            self._options["layout"] = layout
        self._make = Performer
        self._performer = Performer(self._script, **self._options)
        self._fresh = True

    @property  # type: ignore[override]
    def labels(self) -> list[GroundTruth]:
        return list(self._performer.labels)

    @labels.setter
    def labels(self, value: list[GroundTruth]) -> None:
        # Source.__init__ assigns []; the performer is the only truth here.
        pass

    def iter_frames(self) -> Iterator[TrackingFrame]:
        if not self._fresh:
            self._performer = self._make(self._script, **self._options)
        self._fresh = False
        sensor = {}
        for frame in self._performer.iter_frames():
            if self.frame == "G":
                yield frame
                continue
            sid = self.name or ("leap" if isinstance(frame, HandFrame) else "kinect")
            if sid not in sensor:
                sensor[sid] = np.linalg.inv(self.calibration.transform(sid))
            yield transform_frame(frame, sensor[sid], sid)
