"""The live Leap client against a local WebSocket server that plays a real recording."""

from __future__ import annotations

import asyncio
import json
import socket

import numpy as np
import pytest
from conftest import SHARED_DATA
from websockets.asyncio.server import serve

from gesture_bridge.frames import frame_to_dict
from gesture_bridge.sources import SourceConnectionError, SourceFormatError, open_source
from gesture_bridge.sources.leap import LeapStreamDecoder, LeapWebSocketSource, parse_ws_spec
from gesture_bridge.tracking.filters import FrameFilter

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes

GRAB = SHARED_DATA / "leap_v6" / "grab.json"
HANDSHAKE = {"serviceVersion": "2.3.1+33747", "version": 6}


class FakeLeapService:
    """Serves ``/v6.json`` like the Leap service: handshake, a device event, then the frames."""

    def __init__(self, frames: list[dict], handshake: dict = HANDSHAKE) -> None:
        self.frames = frames
        self.handshake = handshake
        self.received: list[dict] = []
        self.paths: list[str] = []

    async def handler(self, ws) -> None:
        self.paths.append(ws.request.path)
        await ws.send(json.dumps(self.handshake))
        for _ in range(3):   # the client configures the stream first
            self.received.append(json.loads(await ws.recv()))
        await ws.send(json.dumps({"event": {"type": "deviceEvent",
                                            "state": {"attached": True, "streaming": True}}}))
        for frame in self.frames:
            await ws.send(json.dumps(frame))
        await ws.close()

    async def __aenter__(self) -> int:
        self.server = await serve(self.handler, "127.0.0.1", 0, compression=None)
        return self.server.sockets[0].getsockname()[1]

    async def __aexit__(self, *exc) -> None:
        self.server.close()
        await self.server.wait_closed()


@pytest.fixture(scope="module")
def raw_frames() -> list[dict]:
    return json.loads(GRAB.read_text())["frames"]


def assert_same_frames(got, want) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert a.timestamp == b.timestamp and a.frame_id == b.frame_id
        assert frame_to_dict(a) == frame_to_dict(b)


async def test_stream_yields_the_same_frames_as_the_file_source(raw_frames):
    service = FakeLeapService(raw_frames)
    async with service as port:
        src = open_source(f"leap-ws://127.0.0.1:{port}")
        assert isinstance(src, LeapWebSocketSource)
        got = [f async for f in src.stream()]
    file_frames = list(open_source(f"leap:{GRAB}").iter_frames())
    assert_same_frames(got, file_frames)
    assert len(got) == 374
    assert service.paths == ["/v6.json"]
    assert service.received == [{"enableGestures": False}, {"background": True},
                                {"focused": True}]
    arrivals = [f.arrival_ns for f in got]
    assert all(a > 0 for a in arrivals) and arrivals == sorted(arrivals)
    assert src.decoder.service_version == "2.3.1+33747" and src.decoder.protocol_version == 6
    assert src.decoder.events == 1 and src.decoder.frames == 374


async def test_blocking_iter_frames_reads_the_same_stream_in_sensor_frame(raw_frames):
    async with FakeLeapService(raw_frames[:50]) as port:
        src = LeapWebSocketSource(f"leap-ws://127.0.0.1:{port}/v6.json", frame="sensor")
        got = await asyncio.to_thread(lambda: list(src.iter_frames()))
    want = list(open_source(f"leap:{GRAB}", frame="sensor").iter_frames())[:50]
    assert_same_frames(got, want)
    assert got[0].frame_id == "leap"


async def test_live_frames_go_through_the_filter_like_recorded_ones(raw_frames):
    shuffled = raw_frames[:20] + [raw_frames[5]] + raw_frames[20:40]   # a late duplicate
    async with FakeLeapService(shuffled) as port:
        ff = FrameFilter("paper_leap_ur10")
        out = [g async for f in open_source(f"leap-ws://127.0.0.1:{port}").stream()
               if (g := ff.process(f)) is not None]
    assert len(out) == 40 and ff.dropped_out_of_order == 1


async def test_wrong_protocol_version_is_a_clear_error(raw_frames):
    async with FakeLeapService(raw_frames[:3], handshake={"serviceVersion": "4.0", "version": 7}
                               ) as port:
        with pytest.raises(SourceFormatError, match="protocol version 7.*needs 6"):
            async for _ in open_source(f"leap-ws://127.0.0.1:{port}").stream():
                pass


async def test_no_service_is_a_connection_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    src = open_source(f"leap-ws://127.0.0.1:{port}", open_timeout=2.0)
    with pytest.raises(SourceConnectionError, match="cannot connect.*Leap service running"):
        async for _ in src.stream():
            pass
    with pytest.raises(SourceConnectionError, match="cannot connect"):
        next(iter(src.iter_frames()))


async def test_aclose_ends_a_running_stream(raw_frames):
    started = asyncio.Event()

    async def slow(ws):
        await ws.send(json.dumps(HANDSHAKE))
        for frame in raw_frames:
            await ws.send(json.dumps(frame))
            await asyncio.sleep(0.01)

    server = await serve(slow, "127.0.0.1", 0, compression=None)
    port = server.sockets[0].getsockname()[1]
    src = open_source(f"leap-ws://127.0.0.1:{port}")
    got = []

    async def consume():
        async for f in src.stream():
            got.append(f)
            started.set()

    task = asyncio.create_task(consume())
    await asyncio.wait_for(started.wait(), 5.0)
    await src.aclose()
    await asyncio.wait_for(task, 5.0)
    server.close()
    await server.wait_closed()
    assert 0 < len(got) < len(raw_frames)
    assert [f async for f in src.stream()] == []   # a closed source stays closed


def test_decoder_is_sans_io_and_spec_defaults():
    dec = LeapStreamDecoder()
    assert dec.feed(json.dumps(HANDSHAKE)) is None
    assert dec.feed('{"event": {"type": "deviceEvent"}}') is None
    frame = dec.feed(json.dumps(json.loads(GRAB.read_text())["frames"][0]))
    assert frame.frame_id == "leap"
    np.testing.assert_array_equal(frame.hands[0].palm_position,
                                  np.array([70.998, 185.083, 12.2664]) / 1000)
    assert dec.feed('{"unrelated": 1}') is None and dec.ignored == 1
    with pytest.raises(SourceFormatError, match="message 5: not JSON"):
        dec.feed("{oops")
    assert parse_ws_spec("leap-ws://localhost") == "ws://localhost:6437/v6.json"
    assert parse_ws_spec("leap-ws://10.0.0.2:7000") == "ws://10.0.0.2:7000/v6.json"
    assert parse_ws_spec("leap-ws://[::1]:6437/v6.json") == "ws://[::1]:6437/v6.json"
    with pytest.raises(ValueError, match="no host"):
        parse_ws_spec("leap-ws://:6437")
