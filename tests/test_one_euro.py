"""The 1€ filter against a plain transcription of the CHI'12 pseudo-code, and the frame filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesture_bridge import OneEuroFilter
from gesture_bridge.frames import COCO18, FINGER_NAMES, BodyFrame, Finger, Hand, HandFrame
from gesture_bridge.tracking.calibration import LEAP_TO_G, transform_frame
from gesture_bridge.tracking.filters import (
    PAPER_LEAP_UR10,
    PAPER_LEAP_UR10_MM,
    FilterPreset,
    FrameFilter,
    FrameFilterConfig,
    smoothing_factor,
)

# --- reference: Casiez, Roussel, Vogel, CHI 2012, Algorithm 1, transcribed literally ---


class RefLowPass:
    def __init__(self) -> None:
        self.first_time = True
        self.hatxprev = 0.0

    def filter(self, x: float, alpha: float) -> float:
        if self.first_time:
            self.first_time = False
            hatx = x
        else:
            hatx = alpha * x + (1 - alpha) * self.hatxprev
        self.hatxprev = hatx
        return hatx


class RefOneEuro:
    def __init__(self, rate: float, mincutoff: float, beta: float, dcutoff: float) -> None:
        self.first_time = True
        self.rate = rate
        self.mincutoff, self.beta, self.dcutoff = mincutoff, beta, dcutoff
        self.xfilt, self.dxfilt = RefLowPass(), RefLowPass()
        self.tprev: float | None = None

    @staticmethod
    def alpha(rate: float, cutoff: float) -> float:
        tau = 1.0 / (2 * math.pi * cutoff)
        te = 1.0 / rate
        return 1.0 / (1.0 + tau / te)

    def filter(self, x: float, t: float | None = None) -> float:
        if t is not None:
            if self.tprev is not None:
                self.rate = 1.0 / (t - self.tprev)
            self.tprev = t
        if self.first_time:
            self.first_time = False
            dx = 0.0
        else:
            dx = (x - self.xfilt.hatxprev) * self.rate
        edx = self.dxfilt.filter(dx, self.alpha(self.rate, self.dcutoff))
        cutoff = self.mincutoff + self.beta * abs(edx)
        return self.xfilt.filter(x, self.alpha(self.rate, cutoff))


class RefOneEuroNorm:
    """The same for a 3-vector, cut-off from the speed ‖d̂x‖ (the Leap/UR10 paper's eq. 4)."""

    def __init__(self, rate: float, mincutoff: float, beta: float, dcutoff: float) -> None:
        self.rate, self.mincutoff, self.beta, self.dcutoff = rate, mincutoff, beta, dcutoff
        self.hatx: list[float] | None = None
        self.hatdx = [0.0, 0.0, 0.0]
        self.tprev: float | None = None

    def filter(self, x: list[float], t: float) -> list[float]:
        if self.tprev is not None:
            self.rate = 1.0 / (t - self.tprev)
        self.tprev = t
        if self.hatx is None:
            self.hatx = list(x)
            return list(x)
        a_d = RefOneEuro.alpha(self.rate, self.dcutoff)
        self.hatdx = [a_d * (xi - hi) * self.rate + (1 - a_d) * di
                      for xi, hi, di in zip(x, self.hatx, self.hatdx)]
        speed = math.sqrt(sum(d * d for d in self.hatdx))
        a = RefOneEuro.alpha(self.rate, self.mincutoff + self.beta * speed)
        self.hatx = [a * xi + (1 - a) * hi for xi, hi in zip(x, self.hatx)]
        return list(self.hatx)


def noisy_walk(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Irregular timestamps (about 110 Hz) and a wandering signal with jumps."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.004, 0.016, n)) + 100.0
    x = np.cumsum(rng.normal(0.0, 0.01, n)) + np.where(rng.random(n) < 0.02, 0.2, 0.0)
    return t, x


@pytest.mark.parametrize("params", [(1.0, 0.0, 1.0), (1.0, 0.5, 1.0), (0.3, 20.0, 2.5)])
def test_scalar_filter_matches_chi12_pseudo_code(params):
    t, x = noisy_walk(500, seed=1)
    ours, ref = OneEuroFilter(110.0, *params), RefOneEuro(110.0, *params)
    for ti, xi in zip(t, x):
        got, want = ours.filter(float(xi), float(ti)), ref.filter(float(xi), float(ti))
        assert isinstance(got, float)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_without_timestamps_the_constructor_rate_is_used():
    _, x = noisy_walk(200, seed=2)
    ours, ref = OneEuroFilter(60.0, 1.0, 2.0, 1.0), RefOneEuro(60.0, 1.0, 2.0, 1.0)
    for xi in x:
        assert ours.filter(float(xi)) == pytest.approx(ref.filter(float(xi)), rel=1e-12)


def test_first_sample_passes_unchanged_and_alpha_is_eq_2_3():
    f = OneEuroFilter(100.0, mincutoff=1.0)
    assert f.filter(3.25, 0.0) == 3.25
    te, tau = 1 / 100.0, 1 / (2 * math.pi * 1.0)
    assert smoothing_factor(1.0, 100.0) == pytest.approx(1 / (1 + tau / te), rel=1e-15)
    # beta = 0: a fixed first-order low-pass with that alpha
    a = smoothing_factor(1.0, 100.0)
    assert f.filter(4.25, 0.01) == pytest.approx(a * 4.25 + (1 - a) * 3.25, rel=1e-15)


def test_array_component_mode_is_independent_scalar_filters():
    rng = np.random.default_rng(3)
    t, _ = noisy_walk(300, seed=3)
    xs = np.cumsum(rng.normal(0, 0.02, (300, 4, 3)), axis=0)
    ours = OneEuroFilter(110.0, 1.0, 5.0, 1.0, speed="component")
    refs = [[RefOneEuro(110.0, 1.0, 5.0, 1.0) for _ in range(3)] for _ in range(4)]
    for ti, xi in zip(t, xs):
        got = ours.filter(xi, ti)
        assert got.shape == (4, 3)
        want = [[refs[i][k].filter(float(xi[i, k]), float(ti)) for k in range(3)] for i in range(4)]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_norm_mode_uses_the_speed_of_each_point():
    rng = np.random.default_rng(4)
    t, _ = noisy_walk(300, seed=4)
    xs = np.cumsum(rng.normal(0, 0.02, (300, 5, 3)), axis=0)
    ours = OneEuroFilter(110.0, 1.0, 5.0, 1.0, speed="norm")
    refs = [RefOneEuroNorm(110.0, 1.0, 5.0, 1.0) for _ in range(5)]
    for ti, xi in zip(t, xs):
        got = ours.filter(xi, ti)
        want = [refs[i].filter(list(xi[i]), float(ti)) for i in range(5)]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_norm_and_component_differ_for_oblique_motion():
    t = np.arange(100) / 100.0
    path = np.stack([t, t, t], axis=1) * 0.5
    comp = OneEuroFilter(100.0, 1.0, 2.0, speed="component")
    norm = OneEuroFilter(100.0, 1.0, 2.0, speed="norm")
    out_c = [comp.filter(p, ti) for p, ti in zip(path, t)][-1]
    out_n = [norm.filter(p, ti) for p, ti in zip(path, t)][-1]
    # the speed is sqrt(3) times a component's rate: the norm filter lags less
    assert np.all(path[-1] - out_n < path[-1] - out_c)


def test_jitter_on_a_constant_is_reduced():
    rng = np.random.default_rng(5)
    n, sigma = 2000, 0.002
    t = np.arange(n) / 110.0
    x = 0.25 + rng.normal(0.0, sigma, n)
    f = PAPER_LEAP_UR10.make(110.0, speed="component")
    y = np.array([f.filter(float(xi), float(ti)) for xi, ti in zip(x, t)])
    settled = y[220:]
    assert np.std(settled) < 0.25 * sigma
    assert abs(np.mean(settled) - 0.25) < sigma / 4


def test_lag_on_a_ramp_is_smaller_with_higher_beta():
    v = 0.5  # m/s
    t = np.arange(330) / 110.0
    lags = []
    for beta in (0.0, 0.5, 5.0, 50.0):
        f = OneEuroFilter(110.0, mincutoff=1.0, beta=beta, dcutoff=1.0)
        y = [f.filter(v * ti, ti) for ti in t]
        lags.append(v * t[-1] - y[-1])
    assert lags[0] > lags[1] > lags[2] > lags[3] > 0.0
    # beta = 0 is a first-order low-pass: steady lag on a ramp = v * tau = v / (2 pi fc)
    assert lags[0] == pytest.approx(v / (2 * math.pi * 1.0), rel=1e-3)


def test_nan_clears_an_element_and_it_restarts_fresh():
    f = OneEuroFilter(100.0, 1.0, 0.0, speed="norm")
    f.filter(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), 0.00)
    out = f.filter(np.array([[0.1, 0.0, 0.0], [np.nan, 1.0, 1.0]]), 0.01)
    assert np.all(np.isnan(out[1])) and np.all(np.isfinite(out[0]))
    back = f.filter(np.array([[0.2, 0.0, 0.0], [5.0, 5.0, 5.0]]), 0.02)
    np.testing.assert_array_equal(back[1], [5.0, 5.0, 5.0])  # a fresh first sample
    assert 0.0 < back[0, 0] < 0.2


def test_non_increasing_timestamp_is_refused_and_bad_parameters_too():
    f = OneEuroFilter(100.0)
    f.filter(1.0, 1.0)
    with pytest.raises(ValueError, match="increase"):
        f.filter(1.0, 1.0)
    with pytest.raises(ValueError, match="shape"):
        f.filter(np.zeros(3), 2.0)
    for kwargs in ({"freq": 0.0}, {"freq": 100.0, "mincutoff": -1.0},
                   {"freq": 100.0, "beta": -0.1}, {"freq": 100.0, "dcutoff": math.inf}):
        with pytest.raises(ValueError):
            OneEuroFilter(**kwargs)
    with pytest.raises(ValueError, match="speed"):
        OneEuroFilter(100.0, speed="max")  # type: ignore[arg-type]


def test_paper_preset_is_eq_5_in_si_units():
    assert (PAPER_LEAP_UR10.mincutoff, PAPER_LEAP_UR10.beta, PAPER_LEAP_UR10.dcutoff) == (
        1.0, 0.5, 1.0)
    assert PAPER_LEAP_UR10_MM.beta == 500.0
    assert FrameFilterConfig.from_config("paper_leap_ur10").hand == PAPER_LEAP_UR10


# --- the frame filter ---------------------------------------------------------------


def body(t: float, joints: np.ndarray, confidence: np.ndarray | None = None) -> BodyFrame:
    conf = np.ones(len(COCO18)) if confidence is None else confidence
    return BodyFrame(timestamp=t, layout="coco18", joints=joints, confidence=conf)


def hand(pos: np.ndarray, side: str = "right", hand_id: int = 1) -> Hand:
    fingers = tuple(
        Finger(name=n, extended=True,
               joints=pos + np.array([[0.01 * i, 0.02 * k, 0.0] for k in range(4)]),
               direction=np.array([0.0, 1.0, 0.0]))
        for i, n in enumerate(FINGER_NAMES)
    )
    return Hand(side=side, palm_position=pos.copy(), palm_normal=np.array([0.0, 0.0, -1.0]),
                direction=np.array([0.0, 1.0, 0.0]), palm_velocity=pos * 2.0, grab_strength=0.3,
                fingers=fingers, hand_id=hand_id)


def test_body_joints_are_filtered_per_joint_and_untracked_joints_restart():
    rng = np.random.default_rng(6)
    preset = FilterPreset(mincutoff=1.0, beta=0.5, dcutoff=1.0)
    ff = FrameFilter({"preset": "paper_leap_ur10"})
    refs = [RefOneEuroNorm(30.0, 1.0, 0.5, 1.0) for _ in COCO18]
    assert ff.config.body == preset
    n = len(COCO18)
    for k in range(60):
        t = 10.0 + k / 30.0
        joints = rng.normal(0.0, 0.3, (n, 3))
        conf = np.ones(n)
        if 20 <= k < 25:
            conf[4] = 0.0          # right wrist lost for five frames
            joints[4] = 0.0        # whatever a tracker leaves there is not used
        frame = body(t, joints.copy(), conf)
        out = ff.process(frame)
        np.testing.assert_array_equal(frame.joints, joints)  # input untouched
        for i in range(n):
            if conf[i] == 0.0:
                assert np.all(np.isnan(out.joints[i]))
                refs[i] = RefOneEuroNorm(30.0, 1.0, 0.5, 1.0)
            else:
                np.testing.assert_allclose(out.joints[i], refs[i].filter(list(joints[i]), t),
                                           rtol=1e-12, atol=1e-15)
        if k == 25:
            np.testing.assert_array_equal(out.joints[4], joints[4])  # fresh state on return


def test_hand_palm_velocity_and_finger_joints_are_filtered_and_reset_when_hand_leaves():
    ff = FrameFilter(FilterPreset(mincutoff=1.0, beta=0.0))
    a = smoothing_factor(1.0, 100.0)
    p0, p1 = np.array([0.0, 0.1, 0.2]), np.array([0.01, 0.1, 0.2])
    ff.process(HandFrame(0.00, (hand(p0),)))
    out = ff.process(HandFrame(0.01, (hand(p1),)))
    h = out.hands[0]
    np.testing.assert_allclose(h.palm_position, a * p1 + (1 - a) * p0, rtol=1e-12)
    np.testing.assert_allclose(h.palm_velocity, 2 * (a * p1 + (1 - a) * p0), rtol=1e-12)
    np.testing.assert_allclose(h.finger("ring").joints, hand(a * p1 + (1 - a) * p0)
                               .finger("ring").joints, rtol=1e-12, atol=1e-15)
    assert h.grab_strength == 0.3 and h.finger("index").extended
    np.testing.assert_array_equal(h.palm_normal, [0.0, 0.0, -1.0])
    ff.process(HandFrame(0.02, ()))                                   # hand lost
    back = ff.process(HandFrame(0.03, (hand(p0),))).hands[0]
    np.testing.assert_array_equal(back.palm_position, p0)            # fresh state


def test_out_of_order_frames_are_dropped_and_counted():
    ff = FrameFilter("none")
    z = np.zeros((len(COCO18), 3))
    ts = [1.0, 1.1, 1.05, 1.1, math.nan, 1.2]
    kept = [f.timestamp for f in ff.apply(body(t, z) for t in ts)]
    assert kept == [1.0, 1.1, 1.2]
    assert ff.dropped_out_of_order == 3
    # hand and body frames are separate streams
    assert ff.process(HandFrame(0.5, ())) is not None


def test_filter_commutes_with_the_leap_to_g_rotation():
    rng = np.random.default_rng(7)
    in_g, in_sensor = FrameFilter(PAPER_LEAP_UR10), FrameFilter(PAPER_LEAP_UR10)
    for k in range(40):
        frame = HandFrame(k / 110.0, (hand(rng.normal(0, 0.1, 3)),), frame_id="leap")
        a = in_g.process(transform_frame(frame, LEAP_TO_G, "G"))
        b = transform_frame(in_sensor.process(frame), LEAP_TO_G, "G")
        np.testing.assert_allclose(a.hands[0].palm_position, b.hands[0].palm_position,
                                   rtol=1e-12, atol=1e-15)


def test_config_forms_and_errors():
    c = FrameFilterConfig.from_config({"beta": 2.0, "hand": {"mincutoff": 3.0},
                                       "body": "none", "directions": True})
    assert c.body is None
    assert c.hand == FilterPreset(mincutoff=3.0, beta=2.0, dcutoff=1.0)
    assert c.directions and c.speed == "norm"
    assert FrameFilterConfig.from_config(None) == FrameFilterConfig()
    with pytest.raises(ValueError, match="sources.leap.filter: unknown key 'betta'"):
        FrameFilterConfig.from_config({"betta": 1.0}, where="sources.leap.filter")
    with pytest.raises(ValueError, match="unknown filter preset 'paper'"):
        FrameFilterConfig.from_config("paper")
    with pytest.raises(ValueError, match="filter.hand.beta: expected a number"):
        FrameFilterConfig.from_config({"hand": {"beta": "fast"}})
    with pytest.raises(ValueError, match="mincutoff must be"):
        FrameFilterConfig.from_config({"mincutoff": 0})


def test_directions_are_filtered_and_stay_unit_when_asked():
    ff = FrameFilter({"directions": True, "mincutoff": 1.0, "beta": 0.0})
    h0 = hand(np.zeros(3))
    h1 = hand(np.zeros(3))
    h1.palm_normal = np.array([0.0, 1.0, 0.0])
    ff.process(HandFrame(0.0, (h0,)))
    n = ff.process(HandFrame(0.01, (h1,))).hands[0].palm_normal
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert -1.0 < n[2] < 0.0 and 0.0 < n[1] < 1.0
