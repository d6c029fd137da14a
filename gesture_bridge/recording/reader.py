"""Reading recordings back: ``replay:FILE.mcap`` and the checks of a recording.

:class:`McapRecording` opens a file with the ``mcap`` library's seeking reader (chunk CRCs
checked), finds the frame channels by their schemas and decodes every frame once up front,
as the JSON Lines replay does, so a bad file is reported when it is opened: a
:class:`~gesture_bridge.sources.base.SourceFormatError` naming the file and what is wrong
(not an MCAP file, cut off before its summary, a corrupt chunk, no frame channel, a frame that
does not parse: ``FILE: /frames/hand message 12: ...``).

:class:`McapReplaySource` yields the frames in file order (the order they were recorded in),
exactly the :class:`~gesture_bridge.frames.TrackingFrame` objects that ``replay:FILE.jsonl``
yields for the same frames; pacing is the same (:meth:`Source.stream` at the sensor
timestamps).
"""

from __future__ import annotations

import json
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from gesture_bridge.frames import GroundTruth, TrackingFrame
from gesture_bridge.recording import schemas as s
from gesture_bridge.sources.base import FrameSpace, Source, SourceFormatError, SourceSpecError
from gesture_bridge.tracking.calibration import SensorCalibration

MAGIC = b"\x89MCAP0\r\n"
_loads = msgspec.json.Decoder().decode

_READ_ERRORS = (McapError, struct.error, zlib.error, EOFError, ValueError, KeyError,
                IndexError, OSError, RuntimeError)
"""What the mcap library raises on a damaged file (zstd and lz4 errors are RuntimeError or
ValueError subclasses; a cut-off record is a struct.error or an EndOfFile)."""


def is_mcap(path: str | Path) -> bool:
    """True if ``path`` ends in ``.mcap`` or starts with the MCAP magic."""
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        return True
    try:
        with open(p, "rb") as fh:
            return fh.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


@dataclass
class ChannelCheck:
    topic: str
    schema: str
    schema_encoding: str
    message_encoding: str
    messages: int = 0
    gaps: int = 0
    """Sequence numbers missing between the first and last message (dropped items)."""
    first_seq: int | None = None
    last_seq: int | None = None
    out_of_order: int = 0


@dataclass
class RecordingCheck:
    """What :func:`check_recording` found in a file."""

    path: Path
    channels: dict[str, ChannelCheck] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics_messages: int = 0

    @property
    def gaps(self) -> int:
        return sum(c.gaps for c in self.channels.values())

    @property
    def dropped(self) -> dict[str, int]:
        """The recorder's own count of dropped items per kind (its last metadata record)."""
        rec = self.metadata.get(s.RECORDER_METADATA)
        return json.loads(rec["dropped"]) if rec else {}

    def counts(self) -> dict[str, int]:
        return {t: c.messages for t, c in self.channels.items()}


class McapRecording:
    """An MCAP recording opened for reading; every error names the file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise SourceSpecError(f"no such file {str(self.path)!r}")
        self._fh = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        try:
            head = self._fh.read(len(MAGIC))
            if head != MAGIC:
                raise self._error("not an MCAP file (it does not start with the MCAP magic)"
                                  if head else "empty file")
            self._fh.seek(0)
            self.reader = SeekingReader(self._fh, validate_crcs=True)
            try:
                self.summary = self.reader.get_summary()
            except _READ_ERRORS as e:
                raise self._error(f"truncated or damaged: no readable footer and summary "
                                  f"({e or type(e).__name__}); the recording did not finish "
                                  "(`mcap recover` may save what was written)") from None
            if self.summary is None:
                raise self._error("no summary section (the recording did not finish)")
            self.topics = {ch.topic: ch for ch in self.summary.channels.values()}
            self.metadata = self._metadata()
        except BaseException:
            self._fh.close()
            raise

    def _error(self, message: str, where: str = "") -> SourceFormatError:
        return SourceFormatError(f"{self.path}{': ' + where if where else ''}", message)

    def _metadata(self) -> dict[str, dict[str, str]]:
        try:
            return {m.name: dict(m.metadata) for m in self.reader.iter_metadata()}
        except _READ_ERRORS as e:
            raise self._error(f"damaged metadata record ({e})") from None

    def schema_of(self, topic: str) -> str:
        ch = self.topics[topic]
        sc = self.summary.schemas.get(ch.schema_id)
        return sc.name if sc is not None else ""

    def messages(self, topics: list[str] | str) -> Iterator[tuple[str, int, int, dict]]:
        """(topic, sequence, log_time, decoded JSON) in file order; errors name the message."""
        names = [topics] if isinstance(topics, str) else list(topics)
        it = self.reader.iter_messages(topics=names, log_time_order=False)
        counts: Counter[str] = Counter()
        while True:
            try:
                item = next(it, None)
            except _READ_ERRORS as e:
                after = ", ".join(f"{n} {t}" for t, n in counts.items()) or "nothing"
                raise self._error(f"damaged chunk after {after} ({e or type(e).__name__})"
                                  ) from None
            if item is None:
                return
            _, channel, message = item
            counts[channel.topic] += 1
            try:
                obj = _loads(message.data)
            except msgspec.DecodeError as e:
                raise self._error(f"not JSON: {e}",
                                  f"{channel.topic} message {message.sequence}") from None
            yield channel.topic, message.sequence, message.log_time, obj

    def close(self) -> None:
        self._fh.close()


def check_recording(path: str | Path) -> RecordingCheck:
    """Every channel of a recording: schema, encodings, message count, sequence gaps (a gap
    is an item the recorder dropped), order; and its metadata records. Reads every message
    (chunk CRCs checked); SourceFormatError naming the file if it cannot."""
    rec = McapRecording(path)
    try:
        out = RecordingCheck(rec.path, metadata=rec.metadata)
        if rec.summary.statistics is not None:
            out.statistics_messages = rec.summary.statistics.message_count
        for topic, ch in rec.topics.items():
            sc = rec.summary.schemas.get(ch.schema_id)
            out.channels[topic] = ChannelCheck(topic, sc.name if sc else "",
                                               sc.encoding if sc else "", ch.message_encoding)
        for topic, seq, _, _ in rec.messages(list(rec.topics)):
            c = out.channels[topic]
            c.messages += 1
            if c.last_seq is None:
                c.first_seq = seq
            elif seq > c.last_seq:
                c.gaps += seq - c.last_seq - 1
            else:
                c.out_of_order += 1
            c.last_seq = seq if c.last_seq is None else max(seq, c.last_seq)
        return out
    finally:
        rec.close()


class McapReplaySource(Source):
    """Frames and labels from an MCAP recording (``replay:FILE.mcap``).

    As :class:`~gesture_bridge.sources.replay.ReplaySource`: the whole file is checked when
    the source is opened, frames are then read lazily on each pass in recorded order;
    ``header`` is the header metadata as the JSON Lines header reads (``kind``, ``format``,
    ``version``, ``source``, ``frame``, ``metadata``), ``frame_count`` the number of frames,
    ``gaps`` the frames the recorder dropped (0 for ``gesture-bridge record``).
    """

    def __init__(self, path: str | Path, *, spec: str | None = None, frame: FrameSpace = "G",
                 calibration: SensorCalibration | None = None) -> None:
        from gesture_bridge.sources.replay import check_frame, label_from_dict

        self.path = Path(path)
        super().__init__(spec or f"replay:{self.path}", frame=frame, calibration=calibration)
        self._check_frame = check_frame
        try:
            rec = McapRecording(self.path)
        except SourceSpecError as e:
            raise SourceSpecError(f"{self.spec}: {e}") from None
        try:
            self.header = self._header(rec)
            self._frame_topics = [t.name for t in s.FRAME_TOPICS if t.name in rec.topics]
            if not self._frame_topics:
                have = ", ".join(sorted(rec.topics)) or "no channels at all"
                raise rec._error(f"no frame channel ({' or '.join(t.name for t in s.FRAME_TOPICS)}"
                                 f"): this file has {have}")
            for t in s.FRAME_TOPICS:
                if t.name in rec.topics and rec.schema_of(t.name) != t.schema:
                    raise rec._error(f"channel {t.name} has schema "
                                     f"{rec.schema_of(t.name)!r}, expected {t.schema!r}")
            self.frame_count = 0
            self.gaps = 0
            last: dict[str, int] = {}
            for topic, seq, _, obj in rec.messages(self._frame_topics):
                self._frame(rec, topic, seq, obj)
                self.frame_count += 1
                if topic in last and seq > last[topic] + 1:
                    self.gaps += seq - last[topic] - 1
                last[topic] = seq
            labels: list[GroundTruth] = []
            if s.LABELS.name in rec.topics:
                for _, seq, _, obj in rec.messages(s.LABELS.name):
                    try:
                        labels.append(label_from_dict(obj))
                    except ValueError as e:
                        raise rec._error(str(e), f"{s.LABELS.name} message {seq}") from None
            self.labels = labels
        finally:
            rec.close()

    @staticmethod
    def _header(rec: McapRecording) -> dict:
        meta = rec.metadata.get(s.FORMAT)
        if meta is None:
            return {"kind": "header", "format": s.FORMAT, "version": s.VERSION, "source": "",
                    "frame": "G", "metadata": {}}
        if meta.get("format") != s.FORMAT:
            raise rec._error(f"header format is {meta.get('format')!r}, expected {s.FORMAT!r}")
        if meta.get("version") != str(s.VERSION):
            raise rec._error(f"format version {meta.get('version')!r}; this gesture-bridge "
                             f"reads version {s.VERSION}")
        try:
            extra = json.loads(meta.get("metadata", "{}"))
        except json.JSONDecodeError as e:
            raise rec._error(f"header metadata is not JSON ({e})") from None
        return {"kind": "header", "format": s.FORMAT, "version": s.VERSION,
                "source": meta.get("source", ""), "frame": meta.get("frame", "G"),
                "metadata": extra}

    def _frame(self, rec: McapRecording, topic: str, seq: int, d: dict) -> TrackingFrame:
        from gesture_bridge.frames import frame_from_dict

        where = f"{topic} message {seq}"
        kind = "body" if topic == s.BODY_FRAMES.name else "hand"
        if not isinstance(d, dict) or d.get("kind") != kind:
            raise rec._error(f"expected a {kind} frame object", where)
        try:
            return self._check_frame(frame_from_dict(d))
        except KeyError as e:
            raise rec._error(f"{kind} frame has no {e.args[0]!r}", where) from None
        except (ValueError, TypeError, IndexError) as e:
            raise rec._error(f"bad {kind} frame: {e}", where) from None

    def iter_frames(self) -> Iterator[TrackingFrame]:
        rec = McapRecording(self.path)
        try:
            for topic, seq, _, obj in rec.messages(self._frame_topics):
                yield self.to_output(self._frame(rec, topic, seq, obj))
        finally:
            rec.close()


__all__ = ["MAGIC", "ChannelCheck", "McapRecording", "McapReplaySource", "RecordingCheck",
           "check_recording", "is_mcap"]
