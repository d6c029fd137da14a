"""The pieces the benchmark and campaign tools (``tools/bench_*.py``, ``tools/soak.py``,
``tools/faults.py``, ``tools/fuzz_decoder.py``, ``tools/eval_teleop.py``) share: they start
decoders, watch their bus and speak raw protocol lines, so they belong to the application
layer and may import both sides. The statistics they report are pure and live in
:mod:`gesture_bridge.evaluation.stats`.

Modules:

- :mod:`.rig`: the decoder a benchmark measures (:class:`~.rig.DecoderRig`: in its own
  process with its drives in theirs, or in this one), its servo ticks, a raw line client
  (:class:`~.rig.LineClient`), the SYNC recorder;
- :mod:`.bus`: the bus observer (:class:`~.bus.SetpointProbe`) and the clock map of bus
  stamps onto ``time.monotonic_ns`` (:class:`~.bus.ClockMap`);
- :mod:`.gesture_motion`: gesture→motion analysis of commands against bus transitions,
  and the benchmark's performers;
- :mod:`.primitives`: relative-pose geometry and the analysis of one primitive's capture;
- :mod:`.report`: the tables;
- :mod:`.campaign`: the decoder under test as a user starts it, a line client of replies
  and events, reply parsing, and the helper programs (flood, jogger) of the fault scripts;
- :mod:`.rack_frames`: the simulated drive rack's hot path, frames per second.
"""

from __future__ import annotations

__all__ = ["MeasurementError"]


class MeasurementError(RuntimeError):
    """A measurement could not be taken (no reply, refused, wrong reply, nothing moved),
    and says why."""
