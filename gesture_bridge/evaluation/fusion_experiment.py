"""The two-sensor experiments of issue 12 that exist so far (``tools/eval_fusion.py`` is the
command line): self-calibration error against the simulated truth, and the fusion cost.

Both run on :mod:`.two_sensors` (the paper's 120° set-up, Gaussian joint noise, no
occlusion model yet), so neither says anything about recognition rates (Table 2): that
needs the occlusion model of issue 12, step 5.

- :func:`calibration_trial`: the paper's calibration motion (a flat hand moved and turned
  slowly for ``seconds``) seen by both sensors (:func:`.two_sensors.calibration_views`:
  noise, gross outliers in the side sensor's frames, a clock offset);
  :func:`gesture_bridge.tracking.selfcal.calibrate_pair` is timed and its ᴮT_S compared
  with :data:`.two_sensors.PAPER_B_T_S`.
- :func:`fusion_cost`: :meth:`HandFusion.push` of both sensors (or both ``update`` and one
  ``fused``: the tick mode), per pair of frames, over a
  hand that closes and opens while rolling 0 → 120° → 0 (so the palm sensor switches and
  every Algorithm 1 branch is visited), timed in CPU time of the calling thread
  (``time.thread_time_ns``: a loaded machine's preemptions are not the fusion's cost), beside
  :func:`numpy_floor_us`, the CPU time of one small numpy reduction on the same machine, so
  that runs on different machines compare (the fusion costs a few hundred of them).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from gesture_bridge.frames import HandFrame
from gesture_bridge.tracking.fusion import HandFusion
from gesture_bridge.tracking.selfcal import SelfCalConfig, calibrate_pair, rotation_angle

from . import two_sensors as sim

__all__ = ["CALIBRATION_GOAL", "FUSION_COST_GOAL_US", "CalibrationTrial", "calibration_trial",
           "fusion_cost", "numpy_floor_us"]

CALIBRATION_GOAL = (5.0, 1.0)
"""Issue 12: self-calibration within 5 mm and 1° of the truth from ≤ 10 s of motion."""
FUSION_COST_GOAL_US = 50.0
"""Issue 12: fusion cost per pair of frames, µs."""


@dataclass(frozen=True, slots=True)
class CalibrationTrial:
    seed: int
    translation_mm: float
    rotation_deg: float
    residual_mm: float
    residual_deg: float
    pairs_used: int
    pairs_total: int
    seconds_cpu: float
    """Wall time of ``calibrate_pair``, s."""


def calibration_trial(seed: int, *, seconds: float = 5.0, noise: float = 0.002,
                      outliers: float = 0.1, offset: float = 0.0) -> CalibrationTrial:
    """One simulated calibration (see the module docstring)."""
    a, b, ref, _ = sim.calibration_views(seconds, noise=noise, outliers=outliers, seed=seed,
                                         offset=offset)
    t0 = time.perf_counter()
    cal = calibrate_pair(a, b, SelfCalConfig(offset=offset, seed=seed))
    elapsed = time.perf_counter() - t0
    est = cal.transform
    return CalibrationTrial(
        seed=seed, translation_mm=float(np.linalg.norm(est[:3, 3] - ref[:3, 3])) * 1000.0,
        rotation_deg=math.degrees(rotation_angle(est[:3, :3] @ ref[:3, :3].T)),
        residual_mm=cal.residual_mm, residual_deg=cal.residual_deg, pairs_used=cal.pairs_used,
        pairs_total=cal.pairs_total, seconds_cpu=elapsed)


def fusion_cost(pairs: int = 2000, rate: float = 110.0, *, tick: bool = False) -> np.ndarray:
    """CPU µs per pair of frames for ``pairs`` pairs: bottom then side pushed (two fused
    frames), or with ``tick`` both updated and one fused frame made."""
    k = np.arange(pairs)
    phase = 2.0 * math.pi * k / max(pairs, 1)
    states = np.zeros((pairs, 11))
    states[:, 2] = 0.2
    states[:, 5] = np.radians(60.0) * (1.0 - np.cos(phase))
    states[:, 6:11] = (0.5 - 0.5 * np.cos(phase * 7.0))[:, None]
    frames = sim.hand_frames(states, k / rate)
    fusion = HandFusion(sim.paper_sensors())
    out = np.empty(pairs)
    for i, f in enumerate(frames):
        now = i / rate
        fb = HandFrame(timestamp=now, hands=f.hands)
        t0 = time.thread_time_ns()
        if tick:
            fusion.update("bottom", fb, now)
            fusion.update("side", fb, now)
            fusion.fused(now)
        else:
            fusion.push("bottom", fb, now)
            fusion.push("side", fb, now)
        out[i] = (time.thread_time_ns() - t0) / 1000.0
    return out


def numpy_floor_us(repeats: int = 20000) -> float:
    """CPU µs of ``np.sum(a * a, axis=-1)`` on a (5, 3) array: this machine's small-numpy unit."""
    a = np.random.default_rng(0).random((5, 3))
    t0 = time.thread_time_ns()
    for _ in range(repeats):
        np.sum(a * a, axis=-1)
    return (time.thread_time_ns() - t0) / repeats / 1000.0
