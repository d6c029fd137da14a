"""The source interface: a stream of frames in sensor-time order, chosen by a spec string.

A source is opened from a spec such as ``replay:run.jsonl`` or
``leap-ws://127.0.0.1:6437``; the scheme before the first ``:`` picks a factory
from a registry (as python-can picks a bus interface by name), so new sources
plug in with :func:`register_source`.

Every source can be read two ways:

- :meth:`Source.iter_frames`: as fast as possible, no sleeping (offline
  evaluation, tests, recording);
- :meth:`Source.stream`: asynchronously, paced at the sensor timestamps (unless
  ``fast``), with ``arrival_ns = time.monotonic_ns()`` set on each frame as it is
  handed out.

Frames come out in the cell frame G (the source's :class:`SensorCalibration` applied)
unless the source was opened with ``frame="sensor"``. A source given a sensor ``name``
(``--source bottom=leap-ws://…``) labels its sensor-coordinate frames with that name
(``frame_id``), so that each of two alike sensors gets its own transform into G.
Sources do not filter: put a :class:`gesture_bridge.tracking.filters.FrameFilter` behind them.

All source exceptions are defined here.
"""

from __future__ import annotations

import abc
import asyncio
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from typing import Literal

from gesture_bridge.errors import GestureBridgeError
from gesture_bridge.frames import GroundTruth, TrackingFrame
from gesture_bridge.tracking.calibration import SensorCalibration

FrameSpace = Literal["G", "sensor"]

#: In ``fast`` mode, give the event loop a turn after this many frames.
FAST_YIELD_EVERY = 16


class SourceError(GestureBridgeError):
    """Base class of everything a source raises on purpose."""


class SourceSpecError(SourceError, ValueError):
    """A source spec or option that cannot be used (unknown scheme, missing target, ...)."""


class SourceFormatError(SourceError, ValueError):
    """Input that does not parse: ``where`` says the file and line (or message), then what."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")
        self.where = where
        self.message = message


class SourceConnectionError(SourceError, ConnectionError):
    """A live source could not connect, or lost its connection abnormally."""


class Source(abc.ABC):
    """A stream of frames (BodyFrame | HandFrame) in sensor-time order.

    Attributes: ``spec`` (the string it was opened from), ``labels`` (ground
    truth spans if the source has them, else empty), ``frame`` (``"G"`` or
    ``"sensor"``: the coordinates its frames are in), ``calibration``, ``name`` (the
    sensor's name, None: its frames keep their sensor type's frame id, ``leap``,
    ``kinect``) and ``kind`` (``"hand"``, ``"body"``, or None when only its frames tell).
    """

    spec: str
    labels: list[GroundTruth]
    kind: Literal["hand", "body"] | None = None
    name: str | None = None

    def __init__(self, spec: str, *, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None) -> None:
        if frame not in ("G", "sensor"):
            raise SourceSpecError(f"{spec}: frame must be 'G' or 'sensor', got {frame!r}")
        self.spec = spec
        self.labels = []
        self.frame: FrameSpace = frame
        self.calibration = calibration if calibration is not None else SensorCalibration.default()

    @abc.abstractmethod
    def iter_frames(self) -> Iterator[TrackingFrame]:
        """All frames, as fast as possible, without sleeping; a new pass on every call."""

    def to_output(self, frame: TrackingFrame) -> TrackingFrame:
        """``frame`` (in its sensor's coordinates) in the coordinates this source yields,
        labelled with the source's ``name`` first when it has one."""
        if self.name is not None and frame.frame_id != "G":
            frame.frame_id = self.name
        return self.calibration.to_g(frame) if self.frame == "G" else frame

    async def stream(
        self,
        *,
        fast: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[object]] = asyncio.sleep,
    ) -> AsyncIterator[TrackingFrame]:
        """Frames paced so that frame k is handed out at ``clock()₀ + (t_k − t_0)``.

        ``clock`` (seconds) and ``sleep`` are injectable so tests can drive time.
        A frame whose time has passed (slow consumer, timestamps going backwards)
        is handed out at once; pacing never skips frames. With ``fast`` there is no
        pacing, but the loop gets a turn every :data:`FAST_YIELD_EVERY` frames.
        """
        t0_sensor: float | None = None
        t0_wall = 0.0
        n = 0
        for frame in self.iter_frames():
            n += 1
            if fast:
                if n % FAST_YIELD_EVERY == 0:
                    await sleep(0)
            elif t0_sensor is None:
                t0_sensor, t0_wall = frame.timestamp, clock()
            else:
                delay = t0_wall + (frame.timestamp - t0_sensor) - clock()
                if delay > 0.0:
                    await sleep(delay)
            frame.arrival_ns = time.monotonic_ns()
            yield frame

    def close(self) -> None:
        """Release what the source holds (files, connections). Idempotent."""

    async def aclose(self) -> None:
        """Asynchronous :meth:`close`. Idempotent."""
        self.close()

    def __enter__(self) -> Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    async def __aenter__(self) -> Source:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.spec!r}, frame={self.frame!r})"


SourceFactory = Callable[..., Source]
"""``factory(spec, **options) -> Source``; ``spec`` is the whole spec string."""

_REGISTRY: dict[str, SourceFactory] = {}


def register_source(scheme: str, factory: SourceFactory, *, replace: bool = False) -> None:
    """Make ``open_source("SCHEME:...")`` call ``factory(spec, **options)``.

    Registering a scheme twice is an error unless ``replace``.
    """
    if not scheme or ":" in scheme or "/" in scheme:
        raise ValueError(f"bad source scheme {scheme!r}")
    if scheme in _REGISTRY and not replace:
        raise ValueError(f"source scheme {scheme!r} is already registered")
    _REGISTRY[scheme] = factory


def source_schemes() -> list[str]:
    """The registered schemes, sorted."""
    return sorted(_REGISTRY)


def split_spec(spec: str) -> tuple[str, str]:
    """Scheme and target: ``"replay:a.jsonl"`` → ``("replay", "a.jsonl")``,
    ``"leap-ws://h:1"`` → ``("leap-ws", "//h:1")``."""
    scheme, sep, target = spec.partition(":")
    if not sep or not scheme:
        raise SourceSpecError(
            f"source spec {spec!r} has no scheme: expected SCHEME:TARGET, e.g. replay:run.jsonl "
            f"(schemes: {', '.join(source_schemes())})"
        )
    if not target:
        raise SourceSpecError(f"source spec {spec!r} names no file or address after {scheme}:")
    return scheme, target


def open_source(spec: str, **options: object) -> Source:
    """Open the source a spec names: ``synthetic:S.yaml``, ``replay:F.jsonl``, ``leap:F.json``,
    ``leap-ws://HOST:PORT``, ``kinect-csv:F.csv``, or any registered scheme.

    ``options`` go to the source's constructor (e.g. ``frame="sensor"``,
    ``calibration=...``, ``seed=1``).
    """
    scheme, _ = split_spec(spec)
    factory = _REGISTRY.get(scheme)
    if factory is None:
        raise SourceSpecError(
            f"unknown source scheme {scheme!r} in {spec!r} (known: {', '.join(source_schemes())})"
        )
    return factory(spec, **options)
