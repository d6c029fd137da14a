"""MCAP recordings that Foxglove and Lichtblick open, and that replay exactly.

- :class:`McapRecorder` (:mod:`.writer`): the recorder, an observer on its own thread;
  ``gesture-bridge record -o FILE.mcap`` and ``gesture-bridge controller --record FILE.mcap``
  use it.
- :class:`McapReplaySource` (:mod:`.reader`): ``replay:FILE.mcap``, the same frames as
  ``replay:FILE.jsonl``; :func:`check_recording` reads every channel back (schemas, counts,
  sequence gaps).
- :class:`DecoderMonitor`, :class:`ControllerRecorder` (:mod:`.monitor`): the decoder's
  state through a monitor session; the controller's frames, events, commands and replies.
- :mod:`.schemas`: the topics and their schemas (Foxglove's well-known ones and ours);
  :mod:`.scene`: frames and state as Foxglove scene entities and transforms.

No Pinocchio here: the controller side imports this package.
"""

from gesture_bridge.recording.monitor import (
    STATE_RATE,
    ControllerRecorder,
    DecoderMonitor,
    sensor_transforms,
)
from gesture_bridge.recording.reader import (
    McapRecording,
    McapReplaySource,
    RecordingCheck,
    check_recording,
    is_mcap,
)
from gesture_bridge.recording.writer import McapRecorder, RecordingError

__all__ = ["STATE_RATE", "ControllerRecorder", "DecoderMonitor", "McapRecorder",
           "McapRecording", "McapReplaySource", "RecordingCheck", "RecordingError",
           "check_recording", "is_mcap", "sensor_transforms"]
