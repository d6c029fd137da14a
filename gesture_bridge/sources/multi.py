"""Several named sensors as one source (issue 12, item 1; DESIGN.md §10).

``gesture-bridge controller --source bottom=leap-ws://127.0.0.1:6437 --source
side=replay:side.jsonl --cell cell.yaml``: each ``NAME=SPEC`` (:func:`parse_named_source`,
the syntax ``gesture-bridge calibrate`` takes) is opened with the cell's sensor transforms
and its ``name``, so its frames are labelled with that name and reach G through the cell's
``sensors: NAME:`` entry (two Leaps get two transforms, not both ``leap``'s). The sources
run on their own clocks, each paced by its own stream.

Two hand sources are fused (:class:`gesture_bridge.tracking.fusion.HandFusion`, the first
named being the paper's B) into one hand stream before recognition: every frame of either
updates the fusion, and a fused frame comes out on each frame of B (on the other's while B
is stale), one fused hand per B frame as on the reading notes' tick, at half the cost of
one per sensor frame; ``fuse`` names them
when there are more, or ``none`` for no fusion. Body frames pass through, a fused source's
too (the performer, and recordings of it, give both).
A sensor that stalls is dropped by the fusion and taken back when it returns; one whose
stream fails or ends leaves the others running. Each of these is a feedback line (``out``),
never a crash.

Refused, each with a message naming what: an unnamed source among several, a name given
twice, a name the cell file has no sensor for (or no cell at all), a fusion of a body
source (known from its kind when opened, e.g. ``kinect-csv:``, or from its frames:
:data:`BODY_ONLY_LIMIT` body frames and not one hand frame), a fusion of other than two
sources.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import re
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator, Sequence

from gesture_bridge.frames import BodyFrame, GroundTruth, TrackingFrame
from gesture_bridge.sources.base import Source, SourceError, SourceSpecError, open_source
from gesture_bridge.tracking.cell import Cell
from gesture_bridge.tracking.fusion import FusionConfig, HandFusion

__all__ = ["MultiSource", "open_sources", "parse_named_source"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*\Z")

BODY_ONLY_LIMIT = 30
"""A fused source that gives this many body frames before its first hand frame is a body
source (one second of a 30 Hz body tracker)."""


def parse_named_source(text: str, *, require_name: bool = False) -> tuple[str | None, str]:
    """``"bottom=replay:b.jsonl"`` → ``("bottom", "replay:b.jsonl")``; a spec without a
    ``NAME=`` before its scheme → ``(None, spec)``, or ValueError with ``require_name``."""
    name, sep, spec = text.partition("=")
    named = bool(sep) and ":" not in name and "/" not in name
    if not named:
        if require_name:
            raise ValueError(f"--source {text!r}: expected NAME=SPEC, e.g. "
                             "bottom=replay:b.jsonl")
        return None, text
    if not spec:
        raise ValueError(f"--source {text!r}: no source after {name}=")
    if name == "G":
        raise ValueError(f"--source {text!r}: 'G' is the cell frame itself, not a sensor")
    if not _NAME.match(name):
        raise ValueError(f"--source {text!r}: a sensor name is letters, digits, _ and -, "
                         f"starting with a letter, got {name!r}")
    return name, spec


def open_sources(texts: Sequence[str], *, cell: Cell | None = None,
                 fuse: Sequence[str] | str | None = None, config: FusionConfig | None = None,
                 out: Callable[[str], None] | None = None) -> Source:
    """One source for the ``--source`` texts (module docstring). A single unnamed spec is
    opened as :func:`open_source` does (default calibration); anything else is a
    :class:`MultiSource`. ``fuse``: the two sources to fuse (names, or ``"A,B"``), ``"none"``,
    or None: the two that may give hands (all but known body sources), if exactly two."""
    if not texts:
        raise SourceSpecError("no --source given")
    named = [parse_named_source(t) for t in texts]
    if len(named) == 1 and named[0][0] is None:
        return open_source(named[0][1])
    unnamed = [spec for name, spec in named if name is None]
    if unnamed:
        raise SourceSpecError(f"several --source need a name each (NAME=SPEC): "
                              f"{', '.join(unnamed)} has none")
    specs: dict[str, str] = {}
    for name, spec in named:
        assert name is not None
        if name in specs:
            raise SourceSpecError(f"--source {name} given twice ({name}={specs[name]} and "
                                  f"{name}={spec}): each sensor needs its own name")
        specs[name] = spec
    if cell is None:
        raise SourceSpecError(f"named sources ({', '.join(specs)}) take their transforms "
                              "into G from a cell: give --cell FILE with a sensors: entry "
                              "for each")
    for name, spec in specs.items():
        if name not in cell.sensors:
            raise SourceSpecError(
                f"--source {name}={spec}: the cell file {cell.source} has no sensor {name!r} "
                f"(its sensors: {', '.join(cell.sensors) or 'none'}; "
                "gesture-bridge calibrate writes them)")
    sources: dict[str, Source] = {}
    try:
        for name, spec in specs.items():
            src = open_source(spec, calibration=cell.calibration())
            src.name = name
            sources[name] = src
        fused = _fusion_names(sources, fuse)
    except BaseException:
        for src in sources.values():
            src.close()
        raise
    return MultiSource(sources, fused, cell, config=config, out=out)


def _fusion_names(sources: dict[str, Source],
                  fuse: Sequence[str] | str | None) -> tuple[str, str] | None:
    if isinstance(fuse, str):
        fuse = None if fuse.strip() == "" else [f.strip() for f in fuse.split(",")]
    if fuse is not None and [f.lower() for f in fuse] == ["none"]:
        return None
    if fuse is None:
        hands = [n for n, s in sources.items() if s.kind != "body"]
        if len(hands) > 2:
            raise SourceSpecError(f"{len(hands)} hand sources ({', '.join(hands)}): a fusion "
                                  "takes two, name them with --fuse A,B (or --fuse none)")
        return (hands[0], hands[1]) if len(hands) == 2 else None
    for n in fuse:
        if n not in sources:
            raise SourceSpecError(f"--fuse {','.join(fuse)}: no --source is named {n!r} "
                                  f"(sources: {', '.join(sources)})")
        if sources[n].kind == "body":
            raise SourceSpecError(f"--fuse {','.join(fuse)}: {n} ({sources[n].spec}) is a body "
                                  "source; a hand fusion takes two hand sources")
    if len(fuse) != 2 or fuse[0] == fuse[1]:
        raise SourceSpecError(f"--fuse {','.join(fuse)}: a fusion takes exactly two "
                              "different sources")
    return fuse[0], fuse[1]


class MultiSource(Source):
    """Named sources read together, two hand sources fused (module docstring).

    ``fused``: the names of the two sources whose hand frames go through one
    :class:`HandFusion` (their cell transforms; the first is the paper's B), or None.
    ``fusion`` is that fusion (its ``events`` and ``actions`` are drained into ``out``).
    """

    def __init__(self, sources: dict[str, Source], fused: tuple[str, str] | None, cell: Cell,
                 *, config: FusionConfig | None = None,
                 out: Callable[[str], None] | None = None) -> None:
        super().__init__(" ".join(f"{n}={s.spec}" for n, s in sources.items()),
                         calibration=cell.calibration())
        self.sources = dict(sources)
        self.fused = fused
        self.fusion = None if fused is None else HandFusion(
            {n: cell.sensors[n] for n in fused}, config)
        self.out = out or (lambda line: None)
        self._bodies: dict[str, int] = dict.fromkeys(sources, 0)
        """Body frames of each fused source so far, until its first hand frame (-1)."""
        self.ended: dict[str, str] = {}
        """Sources whose stream has ended, with how (``end`` or the error)."""

    @property  # type: ignore[override]
    def labels(self) -> list[GroundTruth]:
        return [lab for s in self.sources.values() for lab in s.labels]

    @labels.setter
    def labels(self, value: list[GroundTruth]) -> None:
        pass  # Source.__init__ assigns []; the sources hold the labels

    def _through(self, name: str, frame: TrackingFrame, now: float) -> TrackingFrame | None:
        """``frame`` of source ``name`` as this source yields it: fused, as it is, or None
        (taken into the fusion, the fused frame comes with B's)."""
        if self.fusion is None or name not in self.fusion.names:
            return frame
        if isinstance(frame, BodyFrame):
            if self._bodies[name] >= 0:
                self._bodies[name] += 1
                if self._bodies[name] >= BODY_ONLY_LIMIT:
                    other = next(n for n in self.fusion.names if n != name)
                    raise SourceSpecError(
                        f"--source {name}={self.sources[name].spec} gave {self._bodies[name]} "
                        f"body frames and no hand frame, but it is fused with {other} as a "
                        "hand sensor: a hand fusion takes two hand sources (name them with "
                        "--fuse A,B, or --fuse none)")
            return frame
        self._bodies[name] = -1
        fusion = self.fusion
        t = fusion.update(name, frame, now)
        b = fusion.names[0]
        out = (fusion.fused(t, arrival_ns=frame.arrival_ns)
               if name == b or b not in fusion.live(t) else None)
        for ev in fusion.events:
            what = ("stalled: fused hands come from the other sensor alone"
                    if ev.kind == "stale" else "is back in the fusion")
            self.out(f"[{ev.t:9.3f}] sensor {ev.sensor} {what}")
        fusion.events.clear()
        return out

    def iter_frames(self) -> Iterator[TrackingFrame]:
        """Every source's frames merged by timestamp (the sensors' clocks taken as one, as
        for recordings made together), fused on those timestamps."""
        def tagged(k: int, name: str, src: Source) -> Iterator[tuple]:
            for f in src.iter_frames():
                yield f.timestamp, k, name, f

        iters = [tagged(k, name, src) for k, (name, src) in enumerate(self.sources.items())]
        for t, _, name, frame in heapq.merge(*iters, key=lambda x: (x[0], x[1])):
            out = self._through(name, frame, t)
            if out is not None:
                yield out

    async def stream(
        self,
        *,
        fast: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[object]] = asyncio.sleep,
    ) -> AsyncIterator[TrackingFrame]:
        """Each source's own stream (its own pace and clock) in a task; frames handed out as
        they come, the loop given a turn after each (so the recognizer and the link keep up
        with two sensors' frames). Fused on their arrival times, read as seconds after the
        first frame's timestamp, so that fused hands and passing bodies share one time
        scale (on their own timestamps when ``fast``: arrival times then say nothing). A
        source that ends or fails is a feedback line; the stream ends when all have."""
        queue: asyncio.Queue[tuple[str, TrackingFrame | None, str]] = asyncio.Queue(256)

        async def pump(name: str, src: Source) -> None:
            how = "ended"
            try:
                async for frame in src.stream(fast=fast, clock=clock, sleep=sleep):
                    await queue.put((name, frame, ""))
            except (SourceError, OSError) as e:
                how = f"failed: {e}"
            await queue.put((name, None, how))

        tasks = [asyncio.create_task(pump(n, s), name=f"source {n}")
                 for n, s in self.sources.items()]
        live = len(tasks)
        t0: tuple[float, int] | None = None
        try:
            while live:
                name, frame, how = await queue.get()
                if frame is None:
                    live -= 1
                    self.ended[name] = how
                    if live:
                        self.out(f"source {name} {how}; going on with "
                                 f"{', '.join(n for n in self.sources if n not in self.ended)}")
                    continue
                if t0 is None:
                    t0 = (frame.timestamp, frame.arrival_ns)
                now = frame.timestamp if fast else t0[0] + (frame.arrival_ns - t0[1]) * 1e-9
                out = self._through(name, frame, now)
                if out is not None:
                    yield out
                await asyncio.sleep(0)
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(asyncio.CancelledError):
                    await t

    def close(self) -> None:
        for s in self.sources.values():
            s.close()

    async def aclose(self) -> None:
        for s in self.sources.values():
            await s.aclose()
