"""The paper's teleop filter (eq. 1-5 exactly): one cut-off for the whole hand vector from the
palm's speed, no derivative low-pass; its printed lag is the lag it has."""

from __future__ import annotations

import numpy as np
import pytest

from gesture_bridge.tracking.filters import (
    PAPER_LEAP_UR10_TELEOP,
    FrameFilterConfig,
    OneEuroFilter,
    smoothing_factor,
)


def test_one_cut_off_from_the_palm_speed_for_every_row():
    f = OneEuroFilter(100.0, 1.0, 500.0, None, speed="palm")
    norm = OneEuroFilter(100.0, 1.0, 500.0, None, speed="norm")
    x = np.zeros((2, 3))
    f.filter(x, 0.0)
    norm.filter(x, 0.0)
    x2 = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])  # the palm still, a finger moves 1 m/s
    a_rest = smoothing_factor(1.0, 100.0)
    assert f.filter(x2, 0.01)[1, 0] == pytest.approx(a_rest * 0.01)      # the palm's cut-off
    assert norm.filter(x2, 0.01)[1, 0] == pytest.approx(smoothing_factor(501.0, 100.0) * 0.01)
    # the palm moves at 0.2 m/s: every row takes fc = 1 + 500 * 0.2 Hz (no dcutoff: raw speed)
    g = OneEuroFilter(100.0, 1.0, 500.0, None, speed="palm")
    g.filter(np.zeros((2, 3)), 0.0)
    out = g.filter(np.array([[0.002, 0.0, 0.0], [0.0, 0.01, 0.0]]), 0.01)
    a = smoothing_factor(101.0, 100.0)
    assert out[0, 0] == pytest.approx(a * 0.002) and out[1, 1] == pytest.approx(a * 0.01)


def test_the_preset_by_name_filters_the_directions_too():
    c = FrameFilterConfig.from_config("paper_leap_ur10_teleop")
    assert c.hand is PAPER_LEAP_UR10_TELEOP and c.directions
    assert c.hand.dcutoff is None and c.hand.speed == "palm"


@pytest.mark.parametrize("v", [0.01, 0.05, 0.2])
def test_the_printed_lag_is_the_lag_behind_a_ramp(v):
    freq = 110.0
    f = PAPER_LEAP_UR10_TELEOP.make(freq)
    t = np.arange(400) / freq
    out = np.array([f.filter(np.array([[v * ti, 0.0, 0.0]]), ti)[0, 0] for ti in t])
    lag = (v * t[-1] - out[-1]) / v
    assert lag == pytest.approx(PAPER_LEAP_UR10_TELEOP.lag(v, freq), rel=1e-3)
    assert f"{PAPER_LEAP_UR10_TELEOP.lag(v, freq) * 1000:.1f} ms" in \
        PAPER_LEAP_UR10_TELEOP.describe(freq)
