"""The two-sensor experiments of issue 12 (``tools/eval_fusion.py`` is the command line):
self-calibration error against the simulated truth, the fusion cost, and the paper's
Table 2 (:func:`table2`).

Calibration and cost run on :mod:`.two_sensors` (the paper's 120° set-up, Gaussian joint
noise); Table 2 on :mod:`gesture_bridge.sources.performer.occlusion` (what each sensor sees
of the hand as it turns, joint by joint), with the paper's poses (:data:`POSES`, given by
their joint angles) classified by :func:`classify` with the vocabulary's own hand poses
(vocabularies/paper_grasps.yaml: a pose is recognized when every finger's θ_s is within its
range, the pose's ± :data:`FINGER_TOL_DEG`, and the palm faces its way), as a controller
with that vocabulary recognizes them.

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
from pathlib import Path

import numpy as np

from gesture_bridge.frames import FINGER_NAMES, HandFrame
from gesture_bridge.recognizers.hand_pose import palm_class
from gesture_bridge.sources.performer.hand import FingerAngles
from gesture_bridge.sources.performer.paper_poses import PAPER_POSES, PaperPose, pose_state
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


# --- Table 2: recognition by one sensor and by the fusion ------------------------------------

PAPER_TABLE_2: dict[str, tuple[float, float, float]] = {
    "SIDE_GRASP": (0.633, 0.867, 0.90),
    "PALM_UP_GRASP": (0.20, 0.733, 0.833),
    "PINCH_THUMB_RING": (0.067, 0.633, 0.733),
}
"""The paper's Table 2 (30 trials each): bottom alone, side alone, fused."""
TABLE_2_GOAL = 0.95
"""Issue 12: fused recognition >= 95 % for each of the three gestures."""


Pose = PaperPose
POSES: dict[str, PaperPose] = PAPER_POSES
"""The poses a key point is classified among: the paper's Table 2 gestures, its Table 1
locating and grasping gestures and near misses, each given joint by joint
(:mod:`gesture_bridge.sources.performer.paper_poses`)."""
GESTURES = tuple(PAPER_TABLE_2)
FINGER_TOL_DEG = 30.0
"""The half width of each finger's range in vocabularies/paper_grasps.yaml (degrees): a
pose is recognized only when every finger's θ_s is within this of the pose's. The paper
counts a gesture with one finger misread as misrecognized (Fig. 8a: the side grasp seen with
its thumb extended); 30° is half the smallest difference between two poses' fingers that
tells them apart (the side and half grasps' ring fingers, 63°)."""

GRASPS_VOCABULARY = Path(__file__).resolve().parents[2] / "vocabularies" / "paper_grasps.yaml"
"""The vocabulary of the paper's poses (a file of the repository, as every vocabulary)."""


def pose_templates() -> dict[str, np.ndarray]:
    """(5,) θ_s (rad) of each pose of :data:`POSES` as the performer forms it: the middles
    of :data:`GRASPS_VOCABULARY`'s ranges."""
    from gesture_bridge.tracking.fusion import finger_features

    out = {}
    for name, pose in POSES.items():
        out[name] = finger_features(sim.hand_frames(pose_state(pose), np.zeros(1),
                                                    angles=pose.angles())[0].hands[0])[0]
    return out


_SPECS: list = []


def grasp_poses() -> list:
    """The hand poses of :data:`GRASPS_VOCABULARY` that constrain flexion
    (:class:`gesture_bridge.recognizers.HandPoseSpec`), read once."""
    if not _SPECS:
        from gesture_bridge.vocabulary import load_vocabulary

        vocab = load_vocabulary(GRASPS_VOCABULARY)
        _SPECS.extend(g.spec for g in vocab.gestures.values()
                      if g.kind == "hand_pose" and g.spec.flexion)
    return _SPECS


def classify(theta_s: np.ndarray, palm: str) -> str | None:
    """The pose of :data:`GRASPS_VOCABULARY` for a palm facing ``palm`` whose every finger's
    range holds ``theta_s`` (rad; the nearest to its ranges' middles if several do), or None
    (a reject: a finger no pose explains, or one not tracked)."""
    x = np.asarray(theta_s, dtype=float).tolist()
    best, dist = None, math.inf
    for spec in grasp_poses():
        if spec.palm not in (None, palm) or not spec.flexion_fits(x):
            continue
        d = spec.flexion_distance(x)
        if d < dist:
            best, dist = spec.name, d
    return best


TRIAL_JOINT_SD_DEG = 4.0
"""σ (deg) of each joint angle of a trial's pose about the gesture's (person to person, trial
to trial: a hand never makes the same grasp twice)."""


def trial_states(gesture: str, rng: np.random.Generator, rate: float = 110.0
                 ) -> tuple[np.ndarray, np.ndarray, FingerAngles]:
    """(times, states (F, 11), joint angles (F instants)) of one trial: the hand open and
    turned 30° short, then turning into the pose while it closes (0.45 s), held (0.35 s);
    roll ±10°, each joint angle ±:data:`TRIAL_JOINT_SD_DEG` and the palm ±2 cm drawn per
    trial."""
    pose = POSES[gesture]
    roll = math.radians(pose.roll_deg + rng.normal(0.0, 10.0))
    target = pose.angles()
    sd = math.radians(TRIAL_JOINT_SD_DEG)
    target = FingerAngles(np.clip(target.flexion + rng.normal(0.0, sd, (1, 5, 3)), 0.0, None),
                          target.abduction + rng.normal(0.0, sd, (1, 5)))
    start = POSES["OPEN_TOP"].angles()
    n0, n1, n2 = int(0.2 * rate), int(0.45 * rate), int(0.35 * rate)
    ramp = np.concatenate([np.zeros(n0), 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, n1)),
                           np.ones(n2)])
    angles = start.repeat(ramp.size).blend(target.repeat(ramp.size), ramp)
    states = np.zeros((ramp.size, 11))
    states[:, 0:3] = np.array([0.0, 0.0, 0.2]) + rng.uniform(-0.02, 0.02, 3)
    states[:, 5] = roll - math.radians(30.0) * (1.0 - ramp)
    states[:, 6:11] = np.clip(angles.curls(), 0.0, 1.0)
    return np.arange(ramp.size) / rate, states, angles


@dataclass(frozen=True, slots=True)
class Table2Row:
    gesture: str
    trials: int
    correct: tuple[int, int, int]
    """Recognized correctly by the bottom sensor alone, the side alone, the fusion
    (``FusionConfig()``: Algorithm 1 consulting each sensor's line of sight)."""
    gated: int = 0
    """By the fusion with Algorithm 1 as printed plus the palm gate
    (``FusionConfig(occlusion=False, trust_palm_deg=TRUST_PALM_DEG)``)."""
    paper: int = 0
    """By the fusion with Algorithm 1 as printed (``FusionConfig(occlusion=False)``)."""


TRUST_PALM_DEG = 120.0
"""The palm angle above which the gated fusion of :func:`table2` stops trusting a sensor."""


@dataclass(frozen=True)
class Table2Trial:
    """One trial of :func:`table2`, as each sensor and each fusion saw its key point (for
    finding out why a trial fails: ``tools/eval_fusion.py --why``)."""

    gesture: str
    roll_deg: float
    """The trial's palm roll at the key point, degrees."""
    truth: np.ndarray
    """(5,) θ_s of the true hand, rad."""
    theta_s: dict[str, np.ndarray]
    """(5,) θ_s per sensor (5-frame average) and per fusion (``fused``, ``gated``,
    ``printed``), rad."""
    label: dict[str, str | None]
    """The class each of them gave."""
    theta_p: dict[str, float]
    """Each sensor's palm angle at the key point, degrees."""
    tracked: dict[str, np.ndarray]
    """(5,) bool: each sensor tracked each finger at the key point (the occlusion model's
    ray casting, the truth the fusion does not know)."""
    palm_sensor: str | None
    """The sensor the fused palm came from (default fusion)."""

    def wrong(self, who: str, tol_deg: float = 20.0) -> list[str]:
        """Fingers whose θ_s from ``who`` is more than ``tol_deg`` off the truth."""
        err = np.degrees(np.abs(self.theta_s[who] - self.truth))
        return [FINGER_NAMES[i] for i in np.flatnonzero(~(err <= tol_deg))]


FUSIONS = ("fused", "gated", "printed")
"""The fusions :func:`table2` runs: ``FusionConfig()`` (line of sight), Algorithm 1 as
printed with the palm gate, Algorithm 1 as printed."""


def table2_trials(gesture: str, trials: int, rng: np.random.Generator,
                  config: object | None = None):
    """Yield the :class:`Table2Trial` of ``trials`` trials of ``gesture`` (see :func:`table2`)."""
    from gesture_bridge.sources.performer.hand import hand_geometry
    from gesture_bridge.sources.performer.occlusion import (
        OcclusionConfig,
        SensorModel,
        visible_fraction,
    )
    from gesture_bridge.tracking.fusion import FusionConfig, finger_features, palm_angle

    cfg = config if config is not None else OcclusionConfig()
    sensors = sim.paper_sensors()
    configs = (FusionConfig(), FusionConfig(occlusion=False, trust_palm_deg=TRUST_PALM_DEG),
               FusionConfig(occlusion=False))
    for _ in range(trials):
        times, states, angles = trial_states(gesture, rng)
        end = hand_geometry(states[-1:], "right", angles=_last(angles))
        theta_s, label, theta_p, tracked = {}, {}, {}, {}
        views = {}
        for name, t in sensors.items():
            model = SensorModel(t, cfg, rng=rng)  # type: ignore[arg-type]
            views[name] = model.frames(states, times, angles)
            tracked[name] = visible_fraction(end, t, cfg)[0] >= cfg.seen_fraction
            theta_p[name] = math.degrees(palm_angle(end.normal[0], t))
            last = views[name][-5:]
            theta_s[name] = np.mean([finger_features(f.hands[0])[0] for f in last], axis=0)
            label[name] = classify(theta_s[name], palm_class(last[-1].hands[0].palm_normal))
        palm_sensor = None
        for who, fc in zip(FUSIONS, configs, strict=True):
            fusion = HandFusion(sensors, fc)
            for k, now in enumerate(times):
                for name in sensors:
                    fusion.update(name, views[name][k], float(now))
                fused = fusion.fused(float(now))
            h = fused.hands[0]
            theta_s[who] = finger_features(h)[0]
            label[who] = classify(theta_s[who], palm_class(h.palm_normal))
            if who == "fused":
                palm_sensor = fusion.palm_sensor("right")
        truth = finger_features(sim.hand_frames(states[-1:], np.zeros(1),
                                                angles=_last(angles))[0].hands[0])[0]
        yield Table2Trial(gesture, math.degrees(float(states[-1, 5])), truth, theta_s, label,
                          theta_p, tracked, palm_sensor)


def _last(angles: FingerAngles) -> FingerAngles:
    return FingerAngles(angles.flexion[-1:], angles.abduction[-1:])


def table2(trials: int = 300, *, seed: int = 0, config: object | None = None,
           on_trial=None) -> list[Table2Row]:
    """The paper's Table 2 on the simulation: each gesture ``trials`` times before the paper's
    two sensors (:class:`gesture_bridge.sources.performer.occlusion.SensorModel`, every joint
    angle of the hand corrupted as the SDK's), the key point (end of the hold) classified
    from each sensor's 5-frame average θ_s and from the fused hand (:class:`HandFusion` on a
    tick: both sensors updated, one fused frame): by the default fusion (Algorithm 1
    consulting each sensor's line of sight), by Algorithm 1 as printed, and by that gated
    (:data:`TRUST_PALM_DEG`). ``on_trial`` is called with each :class:`Table2Trial`."""
    rng = np.random.default_rng(seed)
    rows = []
    for gesture in GESTURES:
        correct = dict.fromkeys(("bottom", "side", *FUSIONS), 0)
        for trial in table2_trials(gesture, trials, rng, config):
            for who in correct:
                correct[who] += trial.label[who] == gesture
            if on_trial is not None:
                on_trial(trial)
        rows.append(Table2Row(gesture, trials, (correct["bottom"], correct["side"],
                                                correct["fused"]),
                              gated=correct["gated"], paper=correct["printed"]))
    return rows
