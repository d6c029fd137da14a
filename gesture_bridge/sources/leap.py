"""Leap Motion hand frames: WebSocket protocol v6 JSON, from a recording or the live service.

- ``leap:FILE.json``: a leapjs-playback recording, ``{"metadata": {...,
  "protocolVersion": 6}, "frames": [frame, ...]}`` (decompressed JSON).
- ``leap-ws://HOST:PORT[/PATH]``: the Leap service's stream (default port 6437,
  path ``/v6.json``). The service first sends ``{"serviceVersion": ..., "version": 6}``,
  then one frame per message, and device events ``{"event": {...}}``. We send
  ``{"enableGestures": false}``, ``{"background": true}`` and ``{"focused": true}``.

Conversion at this boundary (the parsing core, :func:`parse_leap_frame`, is pure):

- ``timestamp`` µs → s; positions mm → m; ``palmVelocity`` mm/s → m/s;
  directions and normals are unit vectors and stay as they are;
- ``hands[].type`` ``"left"``/``"right"`` → ``Hand.side``; ``grabStrength``,
  ``pinchStrength``, ``confidence``, ``id`` → ``hand_id``;
- ``pointables`` with ``handId`` = the hand's ``id``, ``tool`` false and
  ``type`` 0..4 → thumb, index, middle, ring, pinky; joints are
  ``mcpPosition``, ``pipPosition``, ``dipPosition``, ``tipPosition``, plus
  ``extended`` and ``direction``. A finger the frame does not report has NaN
  joints and direction and ``extended = False``.
- If the service reports two hands of one side (a ghost), the more confident is kept.

Frames are parsed in the Leap frame (``frame_id = "leap"``: +x right, +y up,
+z toward the user) and handed out in G unless the source was opened with
``frame="sensor"``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from gesture_bridge.frames import FINGER_NAMES, Finger, Hand, HandFrame, TrackingFrame
from gesture_bridge.sources.base import (
    FrameSpace,
    Source,
    SourceConnectionError,
    SourceFormatError,
    SourceSpecError,
)
from gesture_bridge.tracking.calibration import SensorCalibration

#: The protocol version this client speaks (``/v6.json``).
LEAP_PROTOCOL_VERSION = 6
DEFAULT_PORT = 6437
DEFAULT_PATH = f"/v{LEAP_PROTOCOL_VERSION}.json"

_JOINT_KEYS = ("mcpPosition", "pipPosition", "dipPosition", "tipPosition")
_MM = 1000.0   # Leap millimetres per metre
_US = 1e6      # Leap microseconds per second


def _vec3(obj: Mapping, key: str, where: str, scale: float = 1.0) -> np.ndarray:
    """``obj[key]`` as a (3,) float array divided by ``scale``."""
    try:
        v = obj[key]
    except KeyError:
        raise SourceFormatError(where, f"missing {key!r}") from None
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
        raise SourceFormatError(where, f"{key!r} must be 3 numbers, got {v!r}")
    return np.array(v, dtype=float) / scale


def _number(obj: Mapping, key: str, where: str, default: float | None = None) -> float:
    v = obj.get(key, default)
    if v is None:
        raise SourceFormatError(where, f"missing {key!r}")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SourceFormatError(where, f"{key!r} must be a finite number, got {v!r}")
    return float(v)


def _missing_finger(name: str) -> Finger:
    return Finger(name=name, extended=False, joints=np.full((4, 3), math.nan),
                  direction=np.full(3, math.nan))


def _parse_finger(p: Mapping, where: str) -> Finger:
    joints = np.stack([_vec3(p, k, where, _MM) for k in _JOINT_KEYS])
    extended = p.get("extended")
    if not isinstance(extended, bool):
        raise SourceFormatError(where, f"'extended' must be true or false, got {extended!r}")
    return Finger(name=FINGER_NAMES[p["type"]], extended=extended, joints=joints,
                  direction=_vec3(p, "direction", where))


def parse_leap_frame(d: Mapping[str, Any], *, where: str = "leap frame") -> HandFrame:
    """One protocol-v6 frame → :class:`HandFrame` in the Leap frame, SI units (see module doc)."""
    if not isinstance(d, Mapping):
        raise SourceFormatError(where, f"a frame must be a JSON object, got {type(d).__name__}")
    if "id" in d:
        where = f"{where} (id {d['id']})"
    ts = d.get("timestamp")
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts):
        raise SourceFormatError(where, f"'timestamp' must be a number of µs, got {ts!r}")
    raw_hands = d.get("hands", [])
    raw_pointables = d.get("pointables", [])
    if not isinstance(raw_hands, list) or not isinstance(raw_pointables, list):
        raise SourceFormatError(where, "'hands' and 'pointables' must be lists")

    fingers_by_hand: dict[Any, dict[int, Mapping]] = {}
    for i, p in enumerate(raw_pointables):
        pw = f"{where}: pointables[{i}]"
        if not isinstance(p, Mapping):
            raise SourceFormatError(pw, "must be a JSON object")
        if p.get("tool", False):
            continue
        ftype = p.get("type")
        if isinstance(ftype, bool) or not isinstance(ftype, int) or not 0 <= ftype <= 4:
            raise SourceFormatError(pw, f"finger 'type' must be 0..4 (thumb..pinky), got {ftype!r}")
        if "handId" not in p:
            raise SourceFormatError(pw, "missing 'handId'")
        slots = fingers_by_hand.setdefault(p["handId"], {})
        if ftype in slots:
            raise SourceFormatError(
                pw, f"hand {p['handId']} has two {FINGER_NAMES[ftype]} fingers")
        slots[ftype] = p

    best: dict[str, Hand] = {}
    for i, h in enumerate(raw_hands):
        hw = f"{where}: hands[{i}]"
        if not isinstance(h, Mapping):
            raise SourceFormatError(hw, "must be a JSON object")
        side = h.get("type")
        if side not in ("left", "right"):
            raise SourceFormatError(hw, f"'type' must be 'left' or 'right', got {side!r}")
        hand_id = h.get("id")
        if isinstance(hand_id, bool) or not isinstance(hand_id, int):
            raise SourceFormatError(hw, f"'id' must be an integer, got {hand_id!r}")
        slots = fingers_by_hand.get(hand_id, {})
        fingers = tuple(
            _parse_finger(slots[k], f"{where}: {FINGER_NAMES[k]} of hand {hand_id}")
            if k in slots else _missing_finger(FINGER_NAMES[k])
            for k in range(5)
        )
        hand = Hand(
            side=side,
            palm_position=_vec3(h, "palmPosition", hw, _MM),
            palm_normal=_vec3(h, "palmNormal", hw),
            direction=_vec3(h, "direction", hw),
            palm_velocity=_vec3(h, "palmVelocity", hw, _MM),
            grab_strength=_number(h, "grabStrength", hw),
            fingers=fingers,
            pinch_strength=_number(h, "pinchStrength", hw, 0.0),
            confidence=_number(h, "confidence", hw, 1.0),
            hand_id=hand_id,
        )
        if side not in best or hand.confidence > best[side].confidence:
            best[side] = hand
    hands = tuple(best[s] for s in ("left", "right") if s in best)
    return HandFrame(timestamp=ts / _US, hands=hands, frame_id="leap")


def load_leap_recording(path: str | Path) -> tuple[dict, list[Mapping]]:
    """(metadata, raw frames) of a leapjs-playback JSON recording; checks the protocol version."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SourceSpecError(f"leap:{p}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SourceFormatError(
            str(p), f"not JSON ({exc}); a leapjs-playback .lz recording must be decompressed "
                    "(LZString) first") from None
    if isinstance(data, list):
        metadata, frames = {}, data
    elif isinstance(data, dict) and isinstance(data.get("frames"), list):
        metadata, frames = data.get("metadata", {}) or {}, data["frames"]
    else:
        raise SourceFormatError(str(p), "expected {\"metadata\": ..., \"frames\": [...]} "
                                        "or a list of frames")
    version = metadata.get("protocolVersion", LEAP_PROTOCOL_VERSION)
    if version != LEAP_PROTOCOL_VERSION:
        raise SourceFormatError(
            str(p), f"protocolVersion {version!r}; this reader understands version "
                    f"{LEAP_PROTOCOL_VERSION}")
    if frames and not isinstance(frames[0], dict):
        raise SourceFormatError(
            str(p), "frames are not JSON objects (a packed playback format?); re-record with "
                    "plain protocol-v6 frames")
    return metadata, frames


class LeapFileSource(Source):
    """Frames from a leapjs-playback recording (``leap:FILE.json``); checked when opened."""

    kind = "hand"

    def __init__(self, path: str | Path, *, spec: str | None = None, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None) -> None:
        self.path = Path(path)
        super().__init__(spec or f"leap:{self.path}", frame=frame, calibration=calibration)
        self.metadata, self._raw = load_leap_recording(self.path)
        for i, d in enumerate(self._raw):
            parse_leap_frame(d, where=f"{self.path}: frames[{i}]")

    @property
    def frame_count(self) -> int:
        return len(self._raw)

    def iter_frames(self) -> Iterator[TrackingFrame]:
        for i, d in enumerate(self._raw):
            yield self.to_output(parse_leap_frame(d, where=f"{self.path}: frames[{i}]"))


# --- live stream ------------------------------------------------------------------

class LeapStreamDecoder:
    """Sans-I/O core of the live client: text messages in, :class:`HandFrame` (Leap frame) out.

    Tracks the handshake (``service_version``, ``protocol_version``) and counts
    ``frames``, device ``events`` and ``ignored`` messages. A handshake with a
    protocol version other than 6, a message that is not JSON, or a malformed frame
    raises :class:`SourceFormatError`.
    """

    def __init__(self, where: str = "leap-ws") -> None:
        self.where = where
        self.service_version: str | None = None
        self.protocol_version: int | None = None
        self.frames = 0
        self.events = 0
        self.ignored = 0
        self.messages = 0

    @staticmethod
    def client_messages(*, enable_gestures: bool = False, background: bool = True,
                        focused: bool = True) -> list[str]:
        """The configuration messages a client sends right after connecting."""
        return [json.dumps({"enableGestures": enable_gestures}),
                json.dumps({"background": background}),
                json.dumps({"focused": focused})]

    def feed(self, message: str | bytes) -> HandFrame | None:
        """Decode one message; a frame comes back, anything else gives None."""
        self.messages += 1
        where = f"{self.where}: message {self.messages}"
        try:
            d = json.loads(message)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SourceFormatError(where, f"not JSON: {exc}") from None
        if not isinstance(d, dict):
            raise SourceFormatError(where, "expected a JSON object")
        if "serviceVersion" in d or ("version" in d and "timestamp" not in d):
            version = d.get("version")
            if version != LEAP_PROTOCOL_VERSION:
                raise SourceFormatError(
                    where, f"the service speaks protocol version {version!r}; this client needs "
                           f"{LEAP_PROTOCOL_VERSION} (connect to {DEFAULT_PATH})")
            self.service_version = str(d.get("serviceVersion"))
            self.protocol_version = version
            return None
        if "event" in d:
            self.events += 1
            return None
        if "timestamp" in d and "id" in d:
            frame = parse_leap_frame(d, where=where)
            self.frames += 1
            return frame
        self.ignored += 1
        return None


def parse_ws_spec(spec: str) -> str:
    """``leap-ws://HOST[:PORT][/PATH]`` → ``ws://HOST:PORT/PATH`` (6437 and /v6.json by default)."""
    scheme, _, rest = spec.partition(":")
    if scheme != "leap-ws" or not rest.startswith("//"):
        raise SourceSpecError(f"{spec!r}: expected leap-ws://HOST:PORT, e.g. "
                              f"leap-ws://127.0.0.1:{DEFAULT_PORT}")
    parts = urlsplit("ws:" + rest)
    try:
        port = parts.port or DEFAULT_PORT
    except ValueError:
        raise SourceSpecError(f"{spec!r}: bad port") from None
    if not parts.hostname:
        raise SourceSpecError(f"{spec!r}: no host")
    if parts.query or parts.fragment:
        raise SourceSpecError(f"{spec!r}: unexpected query or fragment")
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    return f"ws://{host}:{port}{parts.path or DEFAULT_PATH}"


class LeapWebSocketSource(Source):
    """The Leap service's live frames (``leap-ws://HOST:PORT``).

    Options: ``open_timeout`` (s, default 5: how long to wait for the
    connection), ``background`` / ``focused`` / ``enable_gestures`` (sent to the
    service on connect; background True so a daemon without a window gets frames).
    ``stream()`` is paced by the network (``fast`` has no effect) and stamps
    ``arrival_ns`` when a message is decoded; ``iter_frames()`` reads with a
    blocking client. Both end when the service closes the connection normally;
    a refused or broken connection raises :class:`SourceConnectionError`.
    ``decoder`` holds the handshake and message counters of the last connection.
    """

    kind = "hand"

    def __init__(self, spec: str = f"leap-ws://127.0.0.1:{DEFAULT_PORT}", *,
                 frame: FrameSpace = "G", calibration: SensorCalibration | None = None,
                 open_timeout: float = 5.0, background: bool = True, focused: bool = True,
                 enable_gestures: bool = False, max_size: int = 1 << 20) -> None:
        super().__init__(spec, frame=frame, calibration=calibration)
        self.uri = parse_ws_spec(spec)
        self.open_timeout = float(open_timeout)
        self.max_size = int(max_size)
        self._hello = LeapStreamDecoder.client_messages(
            enable_gestures=enable_gestures, background=background, focused=focused)
        self.decoder = LeapStreamDecoder(self.uri)
        self._connection: Any = None
        self._closed = False

    def _connect_error(self, exc: BaseException) -> SourceConnectionError:
        return SourceConnectionError(
            f"{self.uri}: cannot connect ({exc}); is the Leap service running?")

    def iter_frames(self) -> Iterator[TrackingFrame]:
        from websockets.exceptions import ConnectionClosedError, WebSocketException
        from websockets.sync.client import connect

        if self._closed:
            return
        self.decoder = LeapStreamDecoder(self.uri)
        try:
            ws = connect(self.uri, open_timeout=self.open_timeout, max_size=self.max_size,
                         proxy=None, compression=None)
        except (OSError, TimeoutError, WebSocketException) as exc:
            raise self._connect_error(exc) from None
        with ws:
            for msg in self._hello:
                ws.send(msg)
            try:
                for message in ws:
                    if self._closed:
                        break
                    frame = self.decoder.feed(message)
                    if frame is not None:
                        yield self.to_output(frame)
            except ConnectionClosedError as exc:
                raise SourceConnectionError(f"{self.uri}: connection lost ({exc})") from None

    async def stream(
        self,
        *,
        fast: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[object]] | None = None,
    ) -> AsyncIterator[TrackingFrame]:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosedError, WebSocketException

        if self._closed:
            return
        self.decoder = LeapStreamDecoder(self.uri)
        try:
            ws = await connect(self.uri, open_timeout=self.open_timeout,
                               max_size=self.max_size, proxy=None, compression=None)
        except (OSError, TimeoutError, WebSocketException) as exc:
            raise self._connect_error(exc) from None
        if self._closed:
            await ws.close()
            return
        self._connection = ws
        try:
            for msg in self._hello:
                await ws.send(msg)
            async for message in ws:
                if self._closed:
                    break
                frame = self.decoder.feed(message)
                if frame is not None:
                    out = self.to_output(frame)
                    out.arrival_ns = time.monotonic_ns()
                    yield out
        except ConnectionClosedError as exc:
            raise SourceConnectionError(f"{self.uri}: connection lost ({exc})") from None
        finally:
            self._connection = None
            await ws.close()

    def close(self) -> None:
        """Make running and future ``stream()``/``iter_frames()`` passes end."""
        self._closed = True

    async def aclose(self) -> None:
        """Close: ends a running ``stream()`` (closing its connection) and any later one."""
        self._closed = True
        ws, self._connection = self._connection, None
        if ws is not None:
            await ws.close()


def open_leap_file(spec: str, **options: Any) -> LeapFileSource:
    """Factory for ``leap:FILE.json``."""
    return LeapFileSource(spec.partition(":")[2], spec=spec, **options)


def open_leap_ws(spec: str, **options: Any) -> LeapWebSocketSource:
    """Factory for ``leap-ws://HOST:PORT``."""
    return LeapWebSocketSource(spec, **options)
