"""Shared fixtures: a real decoder in-process on a loopback port, and a line client for it."""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import inspect
import json
import math
import os
import pkgutil
import re
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from gesture_bridge.frames import COCO18, BodyFrame, GroundTruth, TrackingFrame, frame_to_dict
from gesture_bridge.sources import Source

SHARED_DATA = Path(__file__).resolve().parent / "data"
"""Real sensor recordings shipped with the tests (tests/data; provenance in its PROVENANCE.md)."""


def exceptions_of(package: ModuleType) -> dict[str, type[BaseException]]:
    """Every public exception class a package's modules define, by dotted name."""
    found: dict[str, type[BaseException]] = {}
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == info.name and not name.startswith("_")):
                found[f"{info.name}.{name}"] = obj
    return found


@contextlib.contextmanager
def decoder_process(*args: str, start_s: float = 90.0) -> Iterator[str]:
    """``gesture-bridge decoder --port 0 ARGS`` of this venv in a process of its own, as a
    user starts it; yields its ``HOST:PORT`` once it says it listens, and ends it after."""
    root = Path(__file__).resolve().parents[1]
    decoder = subprocess.Popen(
        [sys.executable, "-m", "gesture_bridge_cli", "decoder", "--port", "0", *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=root,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        deadline = time.monotonic() + start_s
        banner = ""
        while "listening on" not in banner and time.monotonic() < deadline:
            banner = decoder.stdout.readline()
            assert banner or decoder.poll() is None, "the decoder exited before listening"
        m = re.search(r"listening on ([\d.]+):(\d+)", banner)
        assert m, banner
        yield f"{m[1]}:{m[2]}"
    finally:
        decoder.terminate()
        try:
            decoder.wait(20)
        except subprocess.TimeoutExpired:
            decoder.kill()
            decoder.wait()


def unique_channel() -> str:
    return f"gbt-{uuid.uuid4().hex[:10]}"


class LineClient:
    """A protocol v1 client as a person with ``nc`` would be: write lines, read lines.

    Replies and events are split: :meth:`request` returns the next reply line and
    keeps every ``*`` event line in :attr:`events`.
    """

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer
        self.events: list[str] = []
        self.replies: asyncio.Queue[str] = asyncio.Queue()
        self._task = asyncio.create_task(self._pump())
        self.eof = asyncio.Event()

    @classmethod
    async def connect(cls, port: int, host: str = "127.0.0.1") -> LineClient:
        reader, writer = await asyncio.open_connection(host, port)
        return cls(reader, writer)

    async def _pump(self) -> None:
        while True:
            line = await self.reader.readline()
            if not line:
                self.eof.set()
                return
            text = line.decode().rstrip("\r\n")
            if text.startswith("* "):
                self.events.append(text)
            else:
                await self.replies.put(text)

    def write(self, data: str | bytes) -> None:
        self.writer.write(data.encode() if isinstance(data, str) else data)

    async def reply(self, timeout: float = 5.0) -> str:
        return await asyncio.wait_for(self.replies.get(), timeout)

    async def request(self, line: str | bytes, timeout: float = 5.0) -> str:
        if isinstance(line, str) and not line.endswith("\n"):
            line += "\n"
        self.write(line)
        return await self.reply(timeout)

    async def ok(self, line: str) -> dict[str, str]:
        """Send a request that must succeed; its reply's fields."""
        reply = await self.request(line)
        words = reply.split()
        assert len(words) >= 2 and words[1] == "OK", f"{line!r} -> {reply!r}"
        return dict(w.split("=", 1) for w in words[2:])

    async def wait_event(self, prefix: str, timeout: float = 5.0) -> str:
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while loop.time() < end:
            for e in self.events:
                if e.startswith(prefix):
                    return e
            await asyncio.sleep(0.01)
        raise AssertionError(f"no event {prefix!r} within {timeout} s; got {self.events}")

    async def close(self) -> None:
        self._task.cancel()
        self.writer.close()


def tcp(fields: dict[str, str], arm: str = "left") -> tuple[float, ...]:
    return tuple(float(v) for v in fields[f"{arm}.tcp"].split(","))


@pytest.fixture
async def decoder():
    """A real decoder (Baxter, simulated CiA 402 drives on a fresh virtual bus) on a free port."""
    from decoder.daemon import DecoderDaemon, DecoderOptions

    d = DecoderDaemon(DecoderOptions(robot="baxter", port=0, can_channel=unique_channel()))
    await d.start()
    yield d
    await d.close()


@pytest.fixture
async def ur5():
    """A real UR5 decoder: 6 drives, light enough that its servo keeps its slots on a slow
    host (a woken tick needs a slot to be pulled from; a servo that overruns has none)."""
    from decoder.daemon import DecoderDaemon, DecoderOptions

    d = DecoderDaemon(DecoderOptions(robot="ur5", port=0, can_channel=unique_channel()))
    await d.start()
    yield d
    await d.close()


@pytest.fixture
async def client(decoder):
    c = await LineClient.connect(decoder.port)
    yield c
    await c.close()


class ListSource(Source):
    """Frames and labels given up front."""

    def __init__(self, frames: list[TrackingFrame], labels: list[GroundTruth] = ()) -> None:
        super().__init__("list:test")
        self._frames = frames
        self.labels = list(labels)

    def iter_frames(self) -> Iterator[TrackingFrame]:
        yield from self._frames


def bodies(ts: list[float], seed: int = 0) -> list[BodyFrame]:
    """Random COCO-18 body frames at ``ts``, joint 3 lost in each."""
    rng = np.random.default_rng(seed)
    out = []
    for t in ts:
        joints = rng.normal(0.0, 0.5, (len(COCO18), 3))
        conf = rng.uniform(0.2, 1.0, len(COCO18))
        joints[3], conf[3] = math.nan, 0.0        # a lost joint
        out.append(BodyFrame(timestamp=t, layout="coco18", joints=joints, confidence=conf))
    return out


def assert_same_frames(got: list[TrackingFrame], want: list[TrackingFrame]) -> None:
    """The same frames, bit for bit (NaN where NaN)."""
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert type(a) is type(b) and a.timestamp == b.timestamp and a.frame_id == b.frame_id
        assert json.dumps(frame_to_dict(a)) == json.dumps(frame_to_dict(b))
        if isinstance(a, BodyFrame):
            np.testing.assert_array_equal(a.joints, b.joints)
            np.testing.assert_array_equal(a.confidence, b.confidence)
            assert a.layout == b.layout and a.body_id == b.body_id
