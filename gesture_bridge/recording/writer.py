"""The MCAP recorder: an observer that never slows what it records.

:class:`McapRecorder`'s methods (:meth:`~McapRecorder.frame`, :meth:`~McapRecorder.event`,
:meth:`~McapRecorder.command`, :meth:`~McapRecorder.reply`, :meth:`~McapRecorder.state`, ...)
only stamp what they are given and put it on a bounded queue; one writer thread encodes it
(JSON), turns frames into scene entities too, and writes the ``mcap`` library's chunked,
zstd-compressed, indexed file. With ``block=False`` (the controller) a full queue drops the
item and counts it; with ``block=True`` (``gesture-bridge record``, where the recorder is the
source's only reader) it waits, so nothing is ever dropped.

Every item of a kind gets the next sequence number of that kind when it is handed in, and its
messages carry it: a dropped item is a gap in the sequence numbers of its channels, which
:func:`gesture_bridge.recording.reader.check_recording` finds. The last record written is
the ``gesture-bridge/recorder`` metadata: items and drops per kind.

Times: a message's log time is the local clock when the thing happened (a frame's arrival,
a command's send, a reply's read), as wall-clock nanoseconds (``time.monotonic_ns()`` plus
the offset to ``time.time_ns()`` taken once at open); frames read without pacing have no
arrival and are logged at their sensor time. A frame's publish time is its sensor time.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import msgspec
import numpy as np
from mcap.writer import CompressionType, Writer

from gesture_bridge import __version__
from gesture_bridge.errors import GestureBridgeError
from gesture_bridge.frames import BodyFrame, GroundTruth, TrackingFrame, frame_to_dict
from gesture_bridge.recognizers.events import GestureEvent
from gesture_bridge.recording import scene
from gesture_bridge.recording import schemas as s

QUEUE_SIZE = 8192
"""Items the recorder holds before it drops (``block=False``): over a minute of Leap frames."""


class RecordingError(GestureBridgeError):
    """A recording that cannot be written, or read back: the message names the file."""


_dumps = msgspec.json.Encoder().encode
"""JSON, five times faster than the standard library's, floats in their shortest form that
reads back bit for bit (as ``repr``); NaN is written ``null``."""


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


_STOP = object()


class McapRecorder:
    """Record frames, gesture events, commands, replies and decoder state to ``path``.

    ``source`` and ``frame`` go into the header metadata as the JSON Lines header carries
    them (``replay:FILE.mcap`` exposes it as ``header``); ``metadata`` is any mapping of
    JSON values. ``sensor_transforms`` (``frame_id`` → 4×4 ``T_G_sensor``) and
    ``robot_base`` (4×4 ``T_G_base``) are written once on ``/tf`` so that the 3D panel
    puts a sensor-frame recording, the hands and the robot in one picture.
    """

    def __init__(self, path: str | Path, *, source: str = "", frame: str = "G",
                 metadata: Mapping[str, Any] | None = None, block: bool = False,
                 queue_size: int = QUEUE_SIZE,
                 sensor_transforms: Mapping[str, np.ndarray] | None = None,
                 robot_base: np.ndarray | None = None, base_frame: str = "base") -> None:
        self.path = Path(path)
        self.block = block
        self.base_frame = base_frame
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._seq: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        """Items dropped per kind (the queue was full)."""
        self.written: Counter[str] = Counter()
        """Messages written per topic."""
        self._offset_ns = time.time_ns() - time.monotonic_ns()
        self._error: BaseException | None = None
        self._closed = False
        try:
            self._fh: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - the thread owns it
        except OSError as e:
            raise RecordingError(f"{self.path}: cannot write ({e.strerror or e})") from None
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"gesture-bridge {__version__}")
        self._writer.add_metadata(s.FORMAT, {
            "format": s.FORMAT, "version": str(s.VERSION), "source": source, "frame": frame,
            "metadata": json.dumps(dict(metadata or {}), separators=(",", ":"))})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._thread_seq: Counter[str] = Counter()
        static = [scene.transform(0, "G", fid, m) for fid, m in (sensor_transforms or {}).items()
                  if fid != "G"]
        if robot_base is not None:
            static.append(scene.transform(0, "G", base_frame, robot_base))
        if static:
            self._write(s.TF, scene.transforms(static), 0, 0, self._next_thread_seq(s.TF))
        self._thread = threading.Thread(target=self._run, name=f"mcap:{self.path.name}",
                                        daemon=True)
        self._thread.start()

    # --- the hooks (any thread; they never raise, never block unless block=True) -----

    def now_ns(self) -> int:
        """The local clock as this recorder's log times count it."""
        return time.monotonic_ns() + self._offset_ns

    def _log_ns(self, monotonic_ns: int) -> int:
        return monotonic_ns + self._offset_ns

    def _put(self, kind: str, *item: object) -> None:
        seq = self._seq[kind]
        self._seq[kind] = seq + 1
        if self._closed:
            self.dropped[kind] += 1
            return
        try:
            if self.block:
                self._queue.put((kind, seq, *item))
            else:
                self._queue.put_nowait((kind, seq, *item))
        except queue.Full:
            self.dropped[kind] += 1

    def frame(self, frame: TrackingFrame) -> None:
        """A frame as the source gave it (its raw channel and its scene)."""
        log_ns = (self._log_ns(frame.arrival_ns) if frame.arrival_ns
                  else _ns(frame.timestamp))
        self._put("body" if isinstance(frame, BodyFrame) else "hand", frame, log_ns)

    def event(self, event: GestureEvent) -> None:
        self._put(f"event.{event.modality}", event, self.now_ns())

    def command(self, record: Any) -> int:
        """A :class:`~gesture_bridge.controller.CommandRecord` as given to the link; returns
        its id (the ``command`` its reply names)."""
        c = record.command
        cid = self._seq["command"]
        self._put("command", {"id": cid, "line": c.line, "kind": c.kind, "gesture": c.gesture,
                              "t": c.t, "origin_ns": c.origin_ns, "sent_ns": record.sent_ns,
                              "pointing": bool(record.pointing), "teleop": bool(record.teleop)},
                  self._log_ns(record.sent_ns))
        return cid

    def reply(self, command_id: int, record: Any) -> None:
        """The fate of command ``command_id``: reply line (or why none), ok, rtt."""
        rtt = record.rtt_ns
        self._put("reply", {"command": command_id, "line": record.command.line,
                            "reply": record.reply, "ok": record.ok, "rtt_ns": rtt,
                            "rtt_ms": None if rtt is None else rtt / 1e6}, self.now_ns())

    def state(self, fields: Sequence[tuple[str, str]], monotonic_ns: int | None = None) -> None:
        """One STATE of the decoder (its key=value fields)."""
        ns = self.now_ns() if monotonic_ns is None else self._log_ns(monotonic_ns)
        self._put("state", tuple(fields), ns)

    def decoder_event(self, name: str, fields: Sequence[tuple[str, str]], line: str,
                      monotonic_ns: int | None = None) -> None:
        ns = self.now_ns() if monotonic_ns is None else self._log_ns(monotonic_ns)
        self._put("decoder_event", {"name": name, "fields": dict(fields), "line": line}, ns)

    def log(self, text: str, name: str = "controller", level: str = "info") -> None:
        """A feedback line (``/log``)."""
        self._put("log", (text, name, level), self.now_ns())

    def labels(self, labels: Iterable[GroundTruth]) -> None:
        from gesture_bridge.sources.replay import label_to_dict

        for label in labels:
            self._put("label", label_to_dict(label), _ns(label.start))

    # --- the writer thread ------------------------------------------------------------

    def _next_thread_seq(self, topic: s.Topic) -> int:
        seq = self._thread_seq[topic.name]
        self._thread_seq[topic.name] = seq + 1
        return seq

    def _channel(self, topic: s.Topic) -> int:
        cid = self._channels.get(topic.name)
        if cid is None:
            sid = self._schemas.get(topic.schema)
            if sid is None:
                sid = self._writer.register_schema(topic.schema, "jsonschema",
                                                   s.schema_bytes(topic.schema))
                self._schemas[topic.schema] = sid
            cid = self._writer.register_channel(topic.name, "json", sid,
                                                {"description": topic.description})
            self._channels[topic.name] = cid
        return cid

    def _write(self, topic: s.Topic, message: object, log_ns: int, publish_ns: int,
               seq: int) -> None:
        self._writer.add_message(self._channel(topic), log_time=log_ns, data=_dumps(message),
                                 publish_time=publish_ns, sequence=seq)
        self.written[topic.name] += 1

    def _handle(self, kind: str, seq: int, obj: Any, log_ns: int) -> None:
        if kind in ("body", "hand"):
            pub = _ns(obj.timestamp)
            raw, sc = ((s.BODY_FRAMES, s.SKELETON_SCENE) if kind == "body"
                       else (s.HAND_FRAMES, s.HANDS_SCENE))
            self._write(raw, frame_to_dict(obj), log_ns, pub, seq)
            build: Callable = scene.body_scene if kind == "body" else scene.hand_scene
            self._write(sc, build(obj, log_ns), log_ns, pub, seq)
        elif kind.startswith("event."):
            ev: GestureEvent = obj
            topic = s.BODY_EVENTS if ev.modality == "body" else s.HAND_EVENTS
            self._write(topic, {"gesture": ev.gesture, "phase": ev.phase, "t": ev.t,
                                "arrival_ns": ev.arrival_ns, "modality": ev.modality,
                                "side": ev.side, "confidence": ev.confidence,
                                "is_stop": ev.is_stop, "progress": ev.progress},
                        log_ns, _ns(ev.t), seq)
        elif kind == "command":
            self._write(s.COMMANDS, obj, log_ns, log_ns, seq)
        elif kind == "reply":
            self._write(s.REPLIES, obj, log_ns, log_ns, seq)
        elif kind == "state":
            st = scene.parse_state(obj)
            self._write(s.DECODER_STATE, st, log_ns, log_ns, seq)
            self._write(s.JOINT_STATES, scene.joint_states(st, log_ns), log_ns, log_ns, seq)
            self._write(s.ROBOT_SCENE, scene.robot_scene(st, log_ns, self.base_frame), log_ns,
                        log_ns, seq)
            tools = scene.tool_frames(st, log_ns, self.base_frame)
            if tools:
                self._write(s.TF, scene.transforms(tools), log_ns, log_ns,
                            self._next_thread_seq(s.TF))
        elif kind == "decoder_event":
            self._write(s.DECODER_EVENTS, obj, log_ns, log_ns, seq)
            self._write(s.LOG, scene.log(log_ns, obj["line"], "decoder"), log_ns, log_ns,
                        self._next_thread_seq(s.LOG))
        elif kind == "log":
            text, name, level = obj
            self._write(s.LOG, scene.log(log_ns, text, name, level), log_ns, log_ns,
                        self._next_thread_seq(s.LOG))
        elif kind == "label":
            self._write(s.LABELS, obj, log_ns, log_ns, seq)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            if self._error is not None:
                self.dropped[item[0]] += 1  # keep draining: a blocked caller must not hang
                continue
            try:
                self._handle(*item)
            except Exception as e:  # noqa: BLE001 - reported by close(), naming the file
                self._error = e
                self.dropped[item[0]] += 1
        if self._error is None:
            try:
                self._writer.add_metadata(s.RECORDER_METADATA, {
                    "items": json.dumps(dict(self._seq)),
                    "dropped": json.dumps(dict(self.dropped)),
                    "written": json.dumps(dict(self.written))})
                self._writer.finish()
            except Exception as e:  # noqa: BLE001
                self._error = e
        self._fh.close()

    @property
    def items(self) -> dict[str, int]:
        """Items handed in per kind (written or dropped)."""
        return dict(self._seq)

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def close(self) -> None:
        """Write everything queued, the summary and the index; RecordingError if writing
        failed. Idempotent."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join()
        if self._error is not None:
            err, self._error = self._error, None
            raise RecordingError(f"{self.path}: writing the recording failed: {err}") from err

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["QUEUE_SIZE", "McapRecorder", "RecordingError"]
