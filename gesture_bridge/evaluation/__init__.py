"""Evaluation of the controller's pipeline against ground truth, and the statistics of
measurements (pure; numpy, and nothing of ``decoder`` but ``decoder.protocol``).

Modules:

- :mod:`.windows`: where a performed gesture's start is looked for;
- :mod:`.scoring`: the one scorer (recognized, confused, missed, decision latency, false
  triggers, unintended state changes) and its :class:`~.scoring.Tally`; the demo, the
  evaluation tools and their tests all score with it;
- :mod:`.stats`: percentiles, latency summaries, period jitter, strict-JSON figures;
- :mod:`.recognition`: recognition runs over recordings or seeded synthetic performers,
  with the cost of every ``feed`` (``tools/eval_recognition.py`` is its command line);
- :mod:`.pointing_experiment`: the pointing paper's experiment through the pipeline
  (``tools/eval_pointing.py``);
- :mod:`.two_sensors`: two simulated hand sensors watching the performer's hand (the
  multi-Leap paper's set-up, no occlusion model yet), and :mod:`.fusion_experiment`: the
  self-calibration error and the fusion cost over it (``tools/eval_fusion.py``).
"""

from .scoring import Outcome, RunScore, Tally, moving_gestures, score_run, score_stream
from .stats import Summary, percentile, percentiles_text
from .windows import Window, gesture_windows

__all__ = ["Outcome", "RunScore", "Summary", "Tally", "Window", "gesture_windows",
           "moving_gestures", "percentile", "percentiles_text", "score_run", "score_stream"]
