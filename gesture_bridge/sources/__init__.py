"""Frame sources behind one interface, opened by spec: ``open_source("replay:run.jsonl")``.

Built-in schemes (their modules are imported when first used):

- ``synthetic:SCRIPT.yaml``: the scripted performer (:mod:`.synthetic`);
- ``replay:FILE.jsonl``: a JSON Lines recording (:mod:`.replay`; :func:`record` writes one);
- ``leap:FILE.json``: a Leap Motion protocol-v6 recording (:mod:`.leap`);
- ``leap-ws://HOST:PORT``: the live Leap service (:mod:`.leap`);
- ``kinect-csv:FILE``: a Kinect v2 body CSV (:mod:`.kinect`);
- ``camera:N`` / ``video:FILE``: a webcam or a video, MediaPipe-tracked (:mod:`.camera`;
  the ``camera`` extra).
"""

from __future__ import annotations

from typing import Any

from gesture_bridge.sources.base import (
    FrameSpace,
    Source,
    SourceConnectionError,
    SourceError,
    SourceFactory,
    SourceFormatError,
    SourceSpecError,
    open_source,
    register_source,
    source_schemes,
    split_spec,
)
from gesture_bridge.sources.replay import ReplaySource, record, record_stream

__all__ = [
    "FrameSpace",
    "ReplaySource",
    "Source",
    "SourceConnectionError",
    "SourceError",
    "SourceFactory",
    "SourceFormatError",
    "SourceSpecError",
    "open_source",
    "record",
    "record_stream",
    "register_source",
    "source_schemes",
    "split_spec",
]


def _synthetic(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.synthetic import SyntheticSource

    return SyntheticSource(spec.partition(":")[2], spec=spec, **options)


def _replay(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.replay import open_replay

    return open_replay(spec, **options)


def _leap(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.leap import open_leap_file

    return open_leap_file(spec, **options)


def _leap_ws(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.leap import open_leap_ws

    return open_leap_ws(spec, **options)


def _kinect_csv(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.kinect import open_kinect_csv

    return open_kinect_csv(spec, **options)


register_source("synthetic", _synthetic)
register_source("replay", _replay)
register_source("leap", _leap)
register_source("leap-ws", _leap_ws)
register_source("kinect-csv", _kinect_csv)


def _camera(spec: str, **options: Any) -> Source:
    from gesture_bridge.sources.camera import open_camera

    return open_camera(spec, **options)


register_source("camera", _camera)
register_source("video", _camera)
