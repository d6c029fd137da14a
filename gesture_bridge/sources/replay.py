"""Recordings: ``record`` any source to a file, replay it exactly with ``replay:FILE``.

``FILE.mcap`` is an MCAP recording (:mod:`gesture_bridge.recording`: Foxglove-compatible
channels beside the raw frames); any other file is JSON Lines, laid out as follows.

JSON Lines layout, one JSON object a line, UTF-8:

1. a header: ``{"kind": "header", "format": "gesture-bridge/frames", "version": 1,
   "source": SPEC, "frame": "G"|"sensor", "metadata": {...}}``;
2. frames, in sensor-time order, as :func:`gesture_bridge.frames.frame_to_dict`
   writes them (``"kind": "body"`` or ``"hand"``; floats written with ``repr`` so
   they read back bit for bit; NaN where a joint is missing);
3. ground-truth labels anywhere after the header (``record`` writes them last):
   ``{"kind": "label", "gesture": "UP", "start": 1.0, "end": 2.5,
   "modality": "body", "extra": {}}``, times in sensor seconds.

A malformed line is a :class:`SourceFormatError` that names ``file:line``.
Replaying does not reorder or drop anything: a frame that is out of order in
the file is yielded where it is, and the frame filter drops and counts it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

import numpy as np

from gesture_bridge.frames import (
    FINGER_NAMES,
    LAYOUTS,
    BodyFrame,
    GroundTruth,
    TrackingFrame,
    frame_from_dict,
    frame_to_dict,
)
from gesture_bridge.sources.base import FrameSpace, Source, SourceFormatError, SourceSpecError
from gesture_bridge.tracking.calibration import SensorCalibration

FORMAT = "gesture-bridge/frames"
VERSION = 1

_HEADER_KEYS = {"kind", "format", "version", "source", "frame", "metadata"}
_LABEL_KEYS = {"kind", "gesture", "start", "end", "modality", "extra"}


def _dumps(obj: object) -> str:
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False)


def header_dict(source: Source, metadata: Mapping | None = None) -> dict:
    """The header line ``record`` writes for ``source``."""
    return {"kind": "header", "format": FORMAT, "version": VERSION, "source": source.spec,
            "frame": source.frame, "metadata": dict(metadata or {})}


def label_to_dict(label: GroundTruth) -> dict:
    return {"kind": "label", "gesture": label.gesture, "start": label.start, "end": label.end,
            "modality": label.modality, "extra": dict(label.extra)}


def label_from_dict(d: Mapping) -> GroundTruth:
    """Inverse of :func:`label_to_dict`; ValueError says what is wrong."""
    unknown = set(d) - _LABEL_KEYS
    if unknown:
        raise ValueError(f"unknown label key {sorted(unknown)[0]!r}")
    for key in ("gesture", "start", "end"):
        if key not in d:
            raise ValueError(f"label has no {key!r}")
    gesture = d["gesture"]
    if not isinstance(gesture, str) or not gesture:
        raise ValueError(f"label gesture must be a non-empty string, got {gesture!r}")
    start, end = d["start"], d["end"]
    for key, v in (("start", start), ("end", end)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"label {key} must be a finite number of seconds, got {v!r}")
    if end < start:
        raise ValueError(f"label ends ({end}) before it starts ({start})")
    modality = d.get("modality", "body")
    if modality not in ("body", "hand"):
        raise ValueError(f"label modality must be 'body' or 'hand', got {modality!r}")
    extra = d.get("extra", {})
    if not isinstance(extra, dict):
        raise ValueError(f"label extra must be a mapping, got {extra!r}")
    return GroundTruth(gesture=gesture, start=float(start), end=float(end), modality=modality,
                       extra=extra)


def check_frame(frame: TrackingFrame) -> TrackingFrame:
    """``frame`` if its arrays have the shapes its type promises, else ValueError."""
    if not math.isfinite(frame.timestamp):
        raise ValueError(f"timestamp must be finite, got {frame.timestamp!r}")
    if isinstance(frame, BodyFrame):
        n = len(LAYOUTS[frame.layout])
        if frame.confidence.shape != (n,):
            raise ValueError(f"layout {frame.layout} needs {n} confidences, "
                             f"got shape {frame.confidence.shape}")
        return frame
    if len(frame.hands) > 2:
        raise ValueError(f"a hand frame holds at most 2 hands, got {len(frame.hands)}")
    for h in frame.hands:
        if h.side not in ("left", "right"):
            raise ValueError(f"hand side must be 'left' or 'right', got {h.side!r}")
        for name in ("palm_position", "palm_normal", "direction", "palm_velocity"):
            if getattr(h, name).shape != (3,):
                raise ValueError(f"{h.side} hand {name} must be 3 numbers")
        if tuple(f.name for f in h.fingers) != FINGER_NAMES:
            raise ValueError(f"{h.side} hand fingers must be {list(FINGER_NAMES)} in that order")
        for f in h.fingers:
            if f.joints.shape != (4, 3) or f.direction.shape != (3,):
                raise ValueError(f"{h.side} {f.name} finger needs 4x3 joints and a 3-vector "
                                 "direction")
    return frame


def _kept_labels(labels: list[GroundTruth], truncated: bool, last_t: float | None
                 ) -> list[GroundTruth]:
    """The labels a recording keeps: all, or when ``limit`` cut the source short, those
    that start by the last written frame."""
    return [label for label in labels
            if not truncated or (last_t is not None and label.start <= last_t)]


class _Writer:
    """Writes header, frames and labels; flushes every line so a killed recording is readable."""

    def __init__(self, path: str | Path, source: Source, metadata: Mapping | None) -> None:
        self.fh: IO[str] = open(path, "w", encoding="utf-8")  # noqa: SIM115 - close()
        self.count = 0
        self.last_t: float | None = None
        self._line(header_dict(source, metadata))

    def _line(self, obj: object) -> None:
        self.fh.write(_dumps(obj))
        self.fh.write("\n")
        self.fh.flush()

    def frame(self, frame: TrackingFrame) -> None:
        self._line(frame_to_dict(frame))
        self.count += 1
        self.last_t = frame.timestamp

    def labels(self, labels: list[GroundTruth], truncated: bool) -> None:
        for label in _kept_labels(labels, truncated, self.last_t):
            self._line(label_to_dict(label))

    def close(self) -> None:
        self.fh.close()


class _McapWriter:
    """The same for ``FILE.mcap`` (:class:`gesture_bridge.recording.McapRecorder`, blocking:
    nothing dropped); ``recorder`` also takes the decoder monitor's state."""

    def __init__(self, path: str | Path, source: Source, metadata: Mapping | None,
                 robot_base: object = None) -> None:
        from gesture_bridge.recording import McapRecorder, sensor_transforms

        self.recorder = McapRecorder(path, source=source.spec, frame=source.frame,
                                     metadata=metadata, block=True,
                                     sensor_transforms=sensor_transforms(source),
                                     robot_base=robot_base)  # type: ignore[arg-type]
        self.count = 0
        self.last_t: float | None = None

    def frame(self, frame: TrackingFrame) -> None:
        self.recorder.frame(frame)
        self.count += 1
        self.last_t = frame.timestamp

    def labels(self, labels: list[GroundTruth], truncated: bool) -> None:
        self.recorder.labels(_kept_labels(labels, truncated, self.last_t))

    def close(self) -> None:
        self.recorder.close()


def _open_writer(path: str | Path, source: Source, metadata: Mapping | None,
                 robot_base: object = None) -> _Writer | _McapWriter:
    """MCAP for ``*.mcap`` (``robot_base``: T_G_base for its /tf), JSON Lines otherwise."""
    if Path(path).suffix.lower() == ".mcap":
        return _McapWriter(path, source, metadata, robot_base)
    return _Writer(path, source, metadata)


def record(source: Source, path: str | Path, *, limit: int | None = None,
           metadata: Mapping | None = None) -> int:
    """Write ``source`` (all of it, or its first ``limit`` frames) to ``path``: MCAP when it
    ends in ``.mcap`` (:mod:`gesture_bridge.recording`), JSON Lines otherwise.

    Frames come from ``source.iter_frames()`` (no pacing). The source's labels
    follow the frames; when ``limit`` cut the source short, labels that start
    after the last written frame are left out. Returns the number of frames.
    """
    if limit is not None and limit < 0:
        raise ValueError(f"limit must be >= 0, got {limit}")
    w = _open_writer(path, source, metadata)
    try:
        truncated = False
        if limit != 0:
            for frame in source.iter_frames():
                w.frame(frame)
                if limit is not None and w.count >= limit:
                    truncated = True
                    break
        else:
            truncated = True
        w.labels(list(source.labels), truncated)
    finally:
        w.close()
    return w.count


async def record_stream(source: Source, path: str | Path, *, limit: int | None = None,
                        fast: bool = False, metadata: Mapping | None = None,
                        decoder: tuple[str, int] | None = None, token: str | None = None,
                        state_rate: float | None = None) -> int:
    """As :func:`record`, reading ``source.stream(fast=fast)``: for live sources.

    With ``decoder`` (HOST, PORT; MCAP only) a monitor session records the decoder's
    state and events for as long as the source runs (``token`` if it needs one).
    """
    if limit is not None and limit < 0:
        raise ValueError(f"limit must be >= 0, got {limit}")
    if decoder is not None and Path(path).suffix.lower() != ".mcap":
        raise ValueError(f"{path}: the decoder's state is recorded to MCAP only "
                         "(give an output FILE.mcap)")
    w = _open_writer(path, source, metadata, None if decoder is None else np.eye(4))
    monitor = None
    try:
        if decoder is not None:
            from gesture_bridge.recording import STATE_RATE, DecoderMonitor

            assert isinstance(w, _McapWriter)
            w.recorder.log("the robot base is drawn at G's origin (record knows no cell "
                           "placement)", "record")
            monitor = DecoderMonitor(w.recorder, *decoder, token=token,
                                     rate=state_rate or STATE_RATE)
            await monitor.start()
        truncated = limit == 0
        if not truncated:
            frames = source.stream(fast=fast)
            try:
                async for frame in frames:
                    w.frame(frame)
                    if limit is not None and w.count >= limit:
                        truncated = True
                        break
            finally:
                await frames.aclose()
        w.labels(list(source.labels), truncated)
    finally:
        if monitor is not None:
            await monitor.close()
        w.close()
    return w.count


class ReplaySource(Source):
    """Frames and labels from a JSON Lines recording (``replay:FILE.jsonl``).

    The whole file is checked when the source is opened, so a malformed line is
    reported up front with ``file:line``; frames are then read lazily on each
    pass. ``header`` is the file's header line, ``frame_count`` its number of
    frames. With ``frame="G"`` (default) frames recorded in a sensor frame are
    re-expressed in G with ``calibration``; frames recorded in G stay as they are.
    """

    def __init__(self, path: str | Path, *, spec: str | None = None, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None) -> None:
        self.path = Path(path)
        super().__init__(spec or f"replay:{self.path}", frame=frame, calibration=calibration)
        if not self.path.is_file():
            raise SourceSpecError(f"{self.spec}: no such file {str(self.path)!r}")
        self.header: dict = {}
        self.frame_count = 0
        labels: list[GroundTruth] = []
        for lineno, d in self._lines():
            if d["kind"] == "label":
                try:
                    labels.append(label_from_dict(d))
                except ValueError as exc:
                    raise SourceFormatError(f"{self.path}:{lineno}", str(exc)) from None
            else:
                self._frame(lineno, d)
                self.frame_count += 1
        self.labels = labels

    def _lines(self) -> Iterator[tuple[int, dict]]:
        """(line number, object) for every non-blank line after the header, header checked."""
        with open(self.path, encoding="utf-8") as fh:
            seen_header = False
            for lineno, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                where = f"{self.path}:{lineno}"
                try:
                    d = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise SourceFormatError(where, f"not JSON: {exc.msg} (column {exc.colno})"
                                            ) from None
                if not isinstance(d, dict) or "kind" not in d:
                    raise SourceFormatError(where, "expected a JSON object with a 'kind'")
                if not seen_header:
                    self.header = self._check_header(where, d)
                    seen_header = True
                    continue
                if d["kind"] == "header":
                    raise SourceFormatError(where, "a second header line")
                yield lineno, d
            if not seen_header:
                raise SourceFormatError(f"{self.path}:1", "empty recording (no header line)")

    @staticmethod
    def _check_header(where: str, d: dict) -> dict:
        if d.get("kind") != "header":
            raise SourceFormatError(
                where, f"first line must be the header {{\"kind\": \"header\", \"format\": "
                       f"\"{FORMAT}\", ...}}, got kind {d.get('kind')!r}")
        unknown = set(d) - _HEADER_KEYS
        if unknown:
            raise SourceFormatError(where, f"unknown header key {sorted(unknown)[0]!r}")
        if d.get("format") != FORMAT:
            raise SourceFormatError(where, f"format is {d.get('format')!r}, expected {FORMAT!r}")
        version = d.get("version")
        if version != VERSION:
            raise SourceFormatError(
                where, f"format version {version!r}; this gesture-bridge reads version {VERSION}")
        if not isinstance(d.get("metadata", {}), dict):
            raise SourceFormatError(where, "header metadata must be a mapping")
        return d

    def _frame(self, lineno: int, d: dict) -> TrackingFrame:
        try:
            return check_frame(frame_from_dict(d))
        except KeyError as exc:
            raise SourceFormatError(f"{self.path}:{lineno}",
                                    f"{d.get('kind')} frame has no {exc.args[0]!r}") from None
        except (ValueError, TypeError, IndexError) as exc:
            raise SourceFormatError(f"{self.path}:{lineno}", f"bad {d.get('kind')} frame: {exc}"
                                    ) from None

    def iter_frames(self) -> Iterator[TrackingFrame]:
        for lineno, d in self._lines():
            if d["kind"] != "label":
                yield self.to_output(self._frame(lineno, d))


def open_replay(spec: str, **options: object) -> Source:
    """Factory for ``replay:FILE.jsonl`` and ``replay:FILE.mcap`` (by suffix or MCAP magic:
    :class:`gesture_bridge.recording.McapReplaySource`, the same frames)."""
    target = spec.partition(":")[2]
    from gesture_bridge.recording.reader import is_mcap

    if is_mcap(target):
        from gesture_bridge.recording.reader import McapReplaySource

        return McapReplaySource(target, spec=spec, **options)  # type: ignore[arg-type]
    return ReplaySource(target, spec=spec, **options)  # type: ignore[arg-type]
