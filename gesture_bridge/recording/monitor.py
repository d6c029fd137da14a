"""Recording sessions: the decoder's state as a monitor, a source, the controller's traffic.

- :class:`DecoderMonitor`: a ``HELLO role=monitor`` session (never a control owner) that
  subscribes to ``state`` at ``rate`` Hz and hands every STATE and every other event to a
  recorder; it re-subscribes after a reconnect (the link reconnects by itself).
- :class:`ControllerRecorder`: the controller's observer (``controller --record FILE.mcap``):
  frames as the source gave them, gesture events, commands and their replies, the
  feedback lines, and the decoder's state through its own monitor session.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from decoder import protocol as p
from gesture_bridge.frames import TrackingFrame
from gesture_bridge.link import DecoderLink
from gesture_bridge.recognizers.events import GestureEvent
from gesture_bridge.recording.writer import McapRecorder

STATE_RATE = 30.0
"""STATE events a second a monitor asks for: the view's rate, well under the servo's."""


def sensor_transforms(source: Any) -> dict[str, np.ndarray]:
    """``T_G_sensor`` for the sensor frames a source's calibration knows (leap, kinect)."""
    calibration = getattr(source, "calibration", None)
    out: dict[str, np.ndarray] = {}
    if calibration is None:
        return out
    for fid in ("leap", "kinect"):
        with contextlib.suppress(KeyError, ValueError, AttributeError):
            out[fid] = np.asarray(calibration.transform(fid), dtype=float)
    return out


class DecoderMonitor:
    """A monitor session on the decoder that records its STATE stream and events."""

    def __init__(self, recorder: McapRecorder, host: str, port: int, *,
                 token: str | None = None, rate: float = STATE_RATE) -> None:
        self.recorder = recorder
        self.rate = rate
        self.states = 0
        self.link = DecoderLink(host, port, role="monitor", token=token,
                                on_event=self._event, on_connect=self._connected,
                                on_status=lambda text: recorder.log(text, "monitor"))

    def _connected(self, generation: int) -> None:
        fut = self.link.send(p.Subscribe(topic="state", rate=self.rate))
        fut.add_done_callback(self._subscribed)

    def _subscribed(self, fut: asyncio.Future) -> None:
        if fut.cancelled():
            return
        exc = fut.exception()
        if exc is not None:
            self.recorder.log(f"SUBSCRIBE state: {exc}", "monitor", "warning")
        elif isinstance(fut.result(), p.Err):
            self.recorder.log(f"SUBSCRIBE state refused: {p.format_reply(fut.result())}",
                              "monitor", "error")

    def _event(self, event: p.Event) -> None:
        now = time.monotonic_ns()
        if event.name == "STATE":
            self.states += 1
            self.recorder.state(event.fields, now)
        else:
            self.recorder.decoder_event(event.name, event.fields, p.format_reply(event), now)

    async def start(self, wait: float | None = 5.0) -> None:
        await self.link.start(wait=wait)

    async def close(self) -> None:
        """End the subscription (so the decoder stops streaming first), then the session."""
        if self.link.connected.is_set():
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.link.request(p.Subscribe(topic="state", rate=0.0)),
                                       self.link.timeout)
        await self.link.close()


class ControllerRecorder:
    """Records what a :class:`~gesture_bridge.controller.ControllerDaemon` sees and does.

    The daemon calls :meth:`on_frame`, :meth:`on_event`, :meth:`on_command` and
    :meth:`on_reply` (and :meth:`on_feedback` for its output lines); :meth:`start` opens the
    monitor session on the same decoder, :meth:`close` ends it and finishes the file.
    Nothing here can block or fail the controller: a full queue drops and counts.
    """

    def __init__(self, path: str | Path, *, source: Any, decoder: tuple[str, int] | None,
                 token: str | None = None, robot_base: np.ndarray | None = None,
                 metadata: Mapping[str, Any] | None = None,
                 state_rate: float = STATE_RATE) -> None:
        self.recorder = McapRecorder(path, source=source.spec, frame=source.frame,
                                     metadata=metadata, block=False,
                                     sensor_transforms=sensor_transforms(source),
                                     robot_base=np.eye(4) if robot_base is None and
                                     decoder is not None else robot_base)
        self.monitor = (DecoderMonitor(self.recorder, *decoder, token=token, rate=state_rate)
                        if decoder is not None else None)
        self._ids: dict[int, int] = {}

    @classmethod
    def for_controller(cls, daemon: Any) -> ControllerRecorder:
        """The recorder of ``daemon.options.record``: its source, its decoder (a monitor
        session of its own), the robot's base in G from ``--cell`` when it has one; the
        daemon's feedback lines from now on go to ``/log`` too."""
        from gesture_bridge.controller import parse_endpoint
        from gesture_bridge.tracking.cell import Cell, CellError

        options = daemon.options
        base = None
        if options.cell:
            with contextlib.suppress(CellError, OSError):
                base = Cell.from_yaml(options.cell).robot_transform()
        rec = cls(options.record, source=daemon.source, decoder=parse_endpoint(options.decoder),
                  token=options.token, robot_base=base,
                  metadata={"vocabularies": list(options.vocabularies), "arm": options.arm,
                            "mode": daemon.mode, "filter": options.filter, "fast": options.fast})
        if base is None:
            rec.recorder.log("the robot base is drawn at G's origin (no --cell placement)",
                             "record")
        daemon.out = tee(daemon.out, rec.on_feedback)
        return rec

    async def start(self) -> None:
        if self.monitor is not None:
            await self.monitor.start(wait=None)

    def on_frame(self, frame: TrackingFrame) -> None:
        self.recorder.frame(frame)

    def on_event(self, event: GestureEvent) -> None:
        self.recorder.event(event)

    def on_command(self, record: Any) -> None:
        self._ids[id(record)] = self.recorder.command(record)

    def on_reply(self, record: Any) -> None:
        cid = self._ids.pop(id(record), None)
        if cid is not None:
            self.recorder.reply(cid, record)

    def on_feedback(self, line: str) -> None:
        self.recorder.log(line, "controller")

    async def close(self, commands: Any = ()) -> None:
        """Finish: the fate of commands that never had a reply callback (not sent) is
        taken from their records (``commands``: the report's), then the file is closed."""
        for record in commands:
            if id(record) in self._ids and record.ok is not None:
                self.on_reply(record)
        if self.monitor is not None:
            await self.monitor.close()
        self.recorder.close()


def tee(out: Callable[[str], None], also: Callable[[str], None]) -> Callable[[str], None]:
    def both(line: str) -> None:
        out(line)
        also(line)
    return both


__all__ = ["STATE_RATE", "ControllerRecorder", "DecoderMonitor", "sensor_transforms", "tee"]
