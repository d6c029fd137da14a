"""Self-calibration of two hand sensors (gesture_bridge.tracking.selfcal): a known ᴬT_B is
recovered from noisy simulated pairs with outliers; data that cannot determine it is refused
with the reason."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.sources import Source, record
from gesture_bridge.tracking.calibration import LEAP_TO_G
from gesture_bridge.tracking.cell import Cell
from gesture_bridge.tracking.selfcal import (
    SelfCalConfig,
    SelfCalibrationError,
    calibrate_pair,
    estimate_clock_offset,
    kabsch,
    pair_frames,
    rotation_angle,
)
from gesture_bridge_cli import cli

COCOHRIP = Path(__file__).resolve().parents[1] / "vocabularies" / "cells" / "cocohrip.yaml"


def _errors(est: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(translation error mm, rotation error deg)."""
    dt = float(np.linalg.norm(est[:3, 3] - truth[:3, 3])) * 1000.0
    return dt, math.degrees(rotation_angle(est[:3, :3] @ truth[:3, :3].T))


def _views(seconds=3.0, noise=0.001, outliers=0.0, seed=1, motion=None, offset=0.0,
           shape=None):
    """Frames of the paper's bottom (A) and side (B) sensors of one moving hand, the true
    ᴬT_B, and how many of B's frames are gross outliers."""
    return sim.calibration_views(seconds, noise=noise, outliers=outliers, seed=seed,
                                 offset=offset, motion=motion, shape=shape)


def test_kabsch_recovers_an_exact_rigid_transform():
    rng = np.random.default_rng(0)
    truth = sim.rigid(sim.axis_rotation([1.0, 2.0, -0.5], 2.0), np.array([0.1, -0.3, 0.2]))
    b = rng.normal(size=(20, 3))
    a = b @ truth[:3, :3].T + truth[:3, 3]
    assert np.allclose(kabsch(b, a), truth, atol=1e-12)


def test_pairing_matches_nearest_timestamps_within_the_tolerance_once_each():
    a, b, _, _ = _views(seconds=0.2, noise=0.0)
    shifted = [sim.view(f, np.eye(4), frame_id="leap", clock_offset=0.002) for f in b]
    pairs = pair_frames(a, shifted, tolerance=0.003)
    assert len(pairs) == len(a)
    assert all(abs(fb.timestamp - fa.timestamp - 0.002) < 1e-9 for fa, fb in pairs)
    assert pair_frames(a, shifted, tolerance=0.001) == []
    assert len(pair_frames(a, shifted, tolerance=0.001, offset=0.002)) == len(a)
    # one B frame for two A frames: the nearer A wins it, the other stays unpaired
    one = pair_frames(a[:2], shifted[:1], tolerance=0.02)
    assert len(one) == 1 and one[0][0] is a[0]


def test_a_known_transform_is_recovered_within_5_mm_and_1_deg_despite_20_percent_outliers():
    a, b, truth, n_bad = _views(seconds=3.0, noise=0.002, outliers=0.2, seed=3)
    assert n_bad > 0.15 * len(b)
    cal = calibrate_pair(a, b)
    dt, dr = _errors(cal.transform, truth)
    assert dt <= 5.0 and dr <= 1.0, (dt, dr)
    assert cal.pairs_total == len(a)
    assert cal.pairs_used <= len(a) - 0.9 * n_bad  # the outliers were rejected
    assert cal.residual_mm < 5.0 and cal.residual_deg < 2.0


def test_without_outlier_rejection_the_outliers_would_spoil_the_estimate():
    # the claim above rests on the RANSAC + trimming: one plain Kabsch over every pair is off
    a, b, truth, _ = _views(seconds=3.0, noise=0.002, outliers=0.2, seed=3)
    cal = calibrate_pair(a, b, SelfCalConfig(inlier_mm=1e6, trim_factor=1e6))
    dt, dr = _errors(cal.transform, truth)
    assert dt > 5.0 or dr > 1.0


def test_pairs_a_little_off_within_the_ransac_bound_are_trimmed():
    # 30 % of B's frames 12 mm off (a lag, a mistracked palm): RANSAC (15 mm) keeps them,
    # the trimming drops them; kept, they would pull the translation ~3.6 mm
    a, b, truth, _ = _views(seconds=3.0, noise=0.001, seed=4)
    rng = np.random.default_rng(9)
    for k in np.flatnonzero(rng.random(len(b)) < 0.3):
        b[k] = sim.view(b[k], sim.rigid(np.eye(3), np.array([0.012, 0.0, 0.0])),
                        frame_id="leap")
    dt, dr = _errors(calibrate_pair(a, b).transform, truth)
    assert dt <= 1.0 and dr <= 0.3, (dt, dr)


def test_a_clock_offset_between_the_sensors_is_taken_into_account():
    a, b, truth, _ = _views(seconds=2.0, offset=0.25)
    with pytest.raises(SelfCalibrationError) as e:
        calibrate_pair(a, b)  # each A frame paired with B's of 0.25 s earlier: no fit
    assert e.value.reason == "no_consensus" and "--offset" in str(e.value)
    dt, dr = _errors(calibrate_pair(a, b, SelfCalConfig(offset=0.25)).transform, truth)
    assert dt <= 5.0 and dr <= 1.0


def test_too_few_pairs_are_refused_with_the_reason():
    a, b, _, _ = _views(seconds=0.5)
    with pytest.raises(SelfCalibrationError) as e:
        calibrate_pair(a, b, SelfCalConfig(min_pairs=100))
    assert e.value.reason == "too_few_pairs"
    assert "need 100" in str(e.value) and f"only {len(a)} usable" in str(e.value)


def test_a_hand_that_neither_moves_nor_rotates_is_refused():
    t = np.arange(0.0, 2.0, 1 / 110)
    states = np.tile(sim.calibration_motion(1.0)[1][0], (t.size, 1))
    a, b, _, _ = _views(motion=(t, states))
    with pytest.raises(SelfCalibrationError) as e:
        calibrate_pair(a, b)
    assert e.value.reason == "no_motion"
    assert "neither moved" in str(e.value)
    # the same stillness, but turning: accepted
    states[:, 5] += np.radians(25.0) * np.sin(np.linspace(0.0, 6.0, t.size))
    a, b, truth, _ = _views(motion=(t, states))
    dt, dr = _errors(calibrate_pair(a, b).transform, truth)
    assert dt <= 5.0 and dr <= 1.0


def test_sensors_that_see_different_hands_have_no_consensus():
    a, b, _, _ = _views(seconds=2.0, outliers=0.7, seed=5)
    with pytest.raises(SelfCalibrationError) as e:
        calibrate_pair(a, b)
    assert e.value.reason == "no_consensus"


def test_collinear_points_are_refused_as_degenerate():
    def on_a_line(frame):  # every tracked point of the hand on the x axis of G
        for h in frame.hands:
            x0 = float(h.palm_position[0])
            h.palm_position = np.array([x0, 0.0, 0.2])
            for i, finger in enumerate(h.fingers):
                xs = x0 + 0.01 * (1 + 4 * i + np.arange(4))
                finger.joints = np.stack([xs, np.zeros(4), np.full(4, 0.2)], axis=1)

    a, b, _, _ = _views(seconds=2.0, noise=0.0, shape=on_a_line)
    with pytest.raises(SelfCalibrationError) as e:
        calibrate_pair(a, b)
    assert e.value.reason == "degenerate"
    assert "undetermined" in str(e.value)


# --- gesture-bridge calibrate ----------------------------------------------------------

class _Frames(Source):
    def __init__(self, frames):
        super().__init__("list:frames", frame="sensor")
        self._frames = frames

    def iter_frames(self):
        return iter(self._frames)


def _recordings(tmp_path, **kw):
    a, b, truth, _ = _views(**kw)
    pa, pb = tmp_path / "bottom.jsonl", tmp_path / "side.jsonl"
    record(_Frames(a), pa)
    record(_Frames(b), pb)
    return pa, pb, truth


def test_calibrate_writes_a_cell_that_loads_back_with_the_recovered_transform(tmp_path,
                                                                              capsys):
    pa, pb, truth = _recordings(tmp_path, seconds=2.0, noise=0.001, outliers=0.1)
    out = tmp_path / "cell.yaml"
    rc = cli.main(["calibrate", "--source", f"bottom=replay:{pa}", "--source",
                   f"side=replay:{pb}", "-o", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "residual" in printed and "mm" in printed and "pairs" in printed
    cell = Cell.from_yaml(out)
    assert np.allclose(cell.sensors["bottom"], LEAP_TO_G)
    dt, dr = _errors(np.linalg.inv(cell.sensors["bottom"]) @ cell.sensors["side"], truth)
    assert dt <= 5.0 and dr <= 1.0
    assert "table" in cell.surfaces


def test_calibrate_updates_an_existing_cell_in_its_units_and_keeps_the_rest(tmp_path,
                                                                           capsys):
    pa, pb, truth = _recordings(tmp_path, seconds=2.0)
    base = tmp_path / "cocohrip.yaml"
    base.write_text(COCOHRIP.read_text(encoding="utf-8").replace("  leap:", "  bottom:"),
                    encoding="utf-8")
    before = Cell.from_yaml(base)
    out = tmp_path / "out.yaml"
    rc = cli.main(["calibrate", "--source", f"bottom=replay:{pa}", "--source",
                   f"side=replay:{pb}", "-o", str(out), "--cell", str(base)])
    assert rc == 0, capsys.readouterr()
    cell = Cell.from_yaml(out)
    assert np.allclose(cell.sensors["bottom"], before.sensors["bottom"])
    assert set(cell.markers) == set(before.markers) and set(cell.robots) == set(before.robots)
    dt, dr = _errors(np.linalg.inv(cell.sensors["bottom"]) @ cell.sensors["side"], truth)
    assert dt <= 5.0 and dr <= 1.0


def test_calibrate_refuses_data_that_cannot_determine_the_transform_and_writes_nothing(
        tmp_path, capsys):
    pa, pb, _ = _recordings(tmp_path, seconds=0.3)
    out = tmp_path / "cell.yaml"
    rc = cli.main(["calibrate", "--source", f"bottom=replay:{pa}", "--source",
                   f"side=replay:{pb}", "-o", str(out)])
    assert rc == 1
    assert "too_few_pairs" in capsys.readouterr().err
    assert not out.exists()


def test_calibrate_needs_two_named_sources(tmp_path, capsys):
    pa, _, _ = _recordings(tmp_path, seconds=0.1)
    rc = cli.main(["calibrate", "--source", f"replay:{pa}", "--source", f"b=replay:{pa}",
                   "-o", str(tmp_path / "c.yaml")])
    assert rc == 2 and "NAME=SPEC" in capsys.readouterr().err


def test_the_clock_offset_is_found_from_the_palm_speed_and_then_calibrates():
    a, b, truth, _ = _views(seconds=3.0, noise=0.001, offset=0.2371, outliers=0.1)
    offset = estimate_clock_offset(a, b)
    # a slow hand's speed is smooth, so the peak is broad (seeds 1-3 at 0-20 % outliers:
    # within 18 ms); 25 ms at the hand's 60 mm/s is 1.5 mm, and the pairs still agree
    assert offset == pytest.approx(0.2371, abs=0.025)
    dt, dr = _errors(calibrate_pair(a, b, SelfCalConfig(offset=offset)).transform, truth)
    assert dt <= 5.0 and dr <= 1.0


def test_a_still_hand_gives_no_clock_match():
    t = np.arange(0.0, 2.0, 1 / 110)
    states = np.tile(sim.calibration_motion(1.0)[1][0], (t.size, 1))
    a, b, _, _ = _views(motion=(t, states), noise=0.001)
    with pytest.raises(SelfCalibrationError) as e:
        estimate_clock_offset(a, b)
    assert e.value.reason == "no_clock_match"


def test_calibrate_finds_the_clock_offset_when_asked(tmp_path, capsys):
    pa, pb, truth = _recordings(tmp_path, seconds=3.0, offset=0.3)
    out = tmp_path / "cell.yaml"
    rc = cli.main(["calibrate", "--source", f"bottom=replay:{pa}", "--source",
                   f"side=replay:{pb}", "-o", str(out), "--offset-ms", "auto"])
    printed = capsys.readouterr()
    assert rc == 0, printed.err
    assert "clock offset side - bottom" in printed.out
    cell = Cell.from_yaml(out)
    dt, dr = _errors(np.linalg.inv(cell.sensors["bottom"]) @ cell.sensors["side"], truth)
    assert dt <= 5.0 and dr <= 1.0
    assert cli.main(["calibrate", "--source", f"bottom=replay:{pa}", "--source",
                     f"side=replay:{pb}", "-o", str(out), "--offset-ms", "soon"]) == 2


def test_a_sensor_that_sees_the_hand_larger_shows_in_the_hand_scale():
    a, b, _, _ = _views(seconds=2.0, noise=0.0005)
    assert calibrate_pair(a, b).hand_scale == pytest.approx(1.0, abs=0.005)
    for f in b:  # B's tracker fits a hand 5 % larger, about its palm
        for h in f.hands:
            for finger in h.fingers:
                finger.joints = h.palm_position + 1.05 * (finger.joints - h.palm_position)
    assert calibrate_pair(a, b).hand_scale == pytest.approx(1 / 1.05, abs=0.005)
