"""The servo loop, driven tick by tick with a simulated clock: jog distances and directions,
hold-to-run expiry, HALT, limits, singularities and the events they emit."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pinocchio as pin
import pytest

from decoder.kinematics import RobotModel
from decoder.motion import MotionPlan, plan_primitive
from decoder.robot_config import load_robot_config
from decoder.servo import (
    ABORTED,
    DECELERATE_FOR_SINGULARITY,
    DONE,
    HALT_COMPLETE,
    HALT_FOR_SINGULARITY,
    JOG_EXPIRED,
    JOINT_BOUND,
    NO_WARNING,
    PROGRESS,
    JogCommand,
    JogError,
    ServoEvent,
    ServoLoop,
    ServoStep,
)

pytestmark = pytest.mark.slow  # the servo loop run for seconds of simulated time, test by test

AXES = {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5}
USER_FRAME = {"baxter": "table", "ur5": "fixture"}
ARMS = [("baxter", "left"), ("baxter", "right"), ("ur5", "arm")]


@cache
def robot(name: str) -> RobotModel:
    return RobotModel(load_robot_config(name))


def servo_for(name: str, override: float | None = None) -> ServoLoop:
    model = robot(name)
    servo = ServoLoop(model, model.config)
    servo.reset(model.home_drive)
    if override is not None:
        servo.override = override
    return servo


def axis(spec: str) -> np.ndarray:
    """'+x', '-rz', ... as the 6-vector of a JogCommand."""
    out = np.zeros(6)
    out[AXES[spec[1:]]] = 1.0 if spec[0] == "+" else -1.0
    return out


def pose(model: RobotModel, q_drive: np.ndarray, arm: str) -> tuple[np.ndarray, np.ndarray]:
    xyz, quat = model.tcp_pose_drive(q_drive, arm)
    return xyz, pin.Quaternion(np.array(quat)).matrix()


def run(servo: ServoLoop, t0: float, until: float, max_ticks: int = 20_000) -> list[ServoStep]:
    """Step from t0 until ``until`` has passed and the robot is at rest."""
    steps = []
    for k in range(1, max_ticks + 1):
        now = t0 + k * servo.period
        step = servo.step(now)
        steps.append(step)
        if now > until and not step.moving:
            return steps
    raise AssertionError("the robot did not come to rest")


def ramp_distance(speed: float, accel: float, dt: float, hold: float) -> float:
    """Distance of the ramp profile the servo loop should follow: the speed moves toward its
    target (``speed`` while ``now <= hold``, then 0) by ``accel * dt`` per tick."""
    v = dist = 0.0
    k = 0
    while True:
        k += 1
        target = speed if k * dt <= hold else 0.0
        v = min(target, v + accel * dt) if target >= v else max(target, v - accel * dt)
        dist += v * dt
        if k * dt > hold and v == 0.0:
            return dist


def codes(steps: list[ServoStep]) -> list[str]:
    return [e.code for s in steps for e in s.events]


def events(steps: list[ServoStep], code: str) -> list[ServoEvent]:
    return [e for s in steps for e in s.events if e.code == code]


def frame_rotation(model: RobotModel, name: str, arm: str, frame: str) -> np.ndarray:
    if frame == "base":
        return np.eye(3)
    if frame == "tool":
        return pose(model, model.home_drive, arm)[1]
    return model.config.user_frames[USER_FRAME[name]].rotation


TILTED = pin.utils.rotate("x", math.radians(25)) @ pin.utils.rotate("z", math.radians(40))


# --------------------------------------------------------------------------- jog distances


@pytest.mark.parametrize(("name", "arm"), ARMS)
@pytest.mark.parametrize("frame", ["base", "tool", "user"])
@pytest.mark.parametrize("spec", ["+x", "-x", "+y", "-y", "+z", "-z"])
def test_jog_at_20_percent_for_1s_moves_the_expected_distance_along_the_axis_only(
    name: str, arm: str, frame: str, spec: str
) -> None:
    model = robot(name)
    servo = servo_for(name)
    assert servo.override == pytest.approx(0.20)
    rot = frame_rotation(model, name, arm, frame)
    jog_frame: str | np.ndarray = frame if frame != "user" else rot
    p0, r0 = pose(model, servo.q_setpoint, arm)

    servo.set_jog(JogCommand(arm, axis(spec), jog_frame, 1.0, 1.0))
    steps = run(servo, 0.0, 1.0)
    p1, r1 = pose(model, steps[-1].q_setpoint, arm)

    lim = model.config.limits
    expected = ramp_distance(
        0.20 * lim.max_linear_speed, lim.linear_acceleration, servo.period, 1.0
    )
    local = rot.T @ (p1 - p0)
    i = AXES[spec[1:]]
    along = local[i] * (1.0 if spec[0] == "+" else -1.0)
    assert along == pytest.approx(expected, rel=0.05)
    assert np.all(np.abs(np.delete(local, i)) <= 1e-3), local
    assert np.linalg.norm(pin.log3(r1 @ r0.T)) < 1e-3  # orientation held
    assert not any(c in codes(steps) for c in (JOINT_BOUND, DECELERATE_FOR_SINGULARITY))


@pytest.mark.parametrize(("name", "arm"), [("baxter", "left"), ("ur5", "arm")])
@pytest.mark.parametrize("spec", ["+x", "-z"])
def test_jog_in_a_tilted_user_frame(name: str, arm: str, spec: str) -> None:
    model = robot(name)
    servo = servo_for(name)
    p0, _ = pose(model, servo.q_setpoint, arm)
    servo.set_jog(JogCommand(arm, axis(spec), TILTED, 1.0, 1.0))
    p1, _ = pose(model, run(servo, 0.0, 1.0)[-1].q_setpoint, arm)
    lim = model.config.limits
    expected = ramp_distance(0.05, lim.linear_acceleration, servo.period, 1.0)
    local = TILTED.T @ (p1 - p0)
    i = AXES[spec[1:]]
    assert local[i] * (1.0 if spec[0] == "+" else -1.0) == pytest.approx(expected, rel=0.05)
    assert np.all(np.abs(np.delete(local, i)) <= 1e-3)


@pytest.mark.parametrize(
    ("name", "arm", "frame", "spec"),
    [
        ("baxter", "left", "tool", "+rz"),
        ("baxter", "right", "base", "-rx"),
        ("ur5", "arm", "base", "+rx"),
        ("ur5", "arm", "tool", "-ry"),
    ],
)
def test_rotation_jog_turns_about_the_tcp(name: str, arm: str, frame: str, spec: str) -> None:
    model = robot(name)
    servo = servo_for(name)
    p0, r0 = pose(model, servo.q_setpoint, arm)
    rot = r0 if frame == "tool" else np.eye(3)
    servo.set_jog(JogCommand(arm, axis(spec), frame, 1.0, 1.0))
    p1, r1 = pose(model, run(servo, 0.0, 1.0)[-1].q_setpoint, arm)
    lim = model.config.limits
    expected = ramp_distance(
        0.20 * lim.max_angular_speed, lim.angular_acceleration, servo.period, 1.0
    )
    turn = pin.log3(r1 @ r0.T)  # rotation vector in base
    local = rot.T @ turn
    i = AXES[spec[1:]] - 3
    assert local[i] * (1.0 if spec[0] == "+" else -1.0) == pytest.approx(expected, rel=0.05)
    assert np.all(np.abs(np.delete(local, i)) <= 1e-3)
    assert np.linalg.norm(p1 - p0) <= 1e-3  # about the TCP


def test_both_arms_jog_independently() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    left0, _ = pose(model, servo.q_setpoint, "left")
    right0, _ = pose(model, servo.q_setpoint, "right")
    servo.set_jog(JogCommand("left", axis("+z"), "base", 1.0, 0.5))
    servo.set_jog(JogCommand("right", axis("-y"), "base", 0.5, 0.5))
    q = run(servo, 0.0, 0.5)[-1].q_setpoint
    d_left = pose(model, q, "left")[0] - left0
    d_right = pose(model, q, "right")[0] - right0
    assert d_left[2] == pytest.approx(ramp_distance(0.05, 1.0, servo.period, 0.5), rel=0.05)
    assert d_right[1] == pytest.approx(-ramp_distance(0.025, 1.0, servo.period, 0.5), rel=0.05)
    assert abs(d_left[0]) < 1e-3 and abs(d_right[2]) < 1e-3


def test_setpoint_integrates_from_the_reset_point_and_grippers_hold() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    start = model.home_drive.copy()
    start[model.arm_drive_indices("left")[0]] += 0.1
    start[model.gripper_drive_indices("left")] = 0.0
    servo.reset(start)
    for k in range(1, 50):
        step = servo.step(k * servo.period)
        np.testing.assert_array_equal(step.q_setpoint, start)
        assert not step.moving and not step.events
    servo.set_jog(JogCommand("left", axis("+x"), "base", 1.0, 0.2))
    steps = run(servo, 0.1, 0.2)
    q = steps[-1].q_setpoint
    grippers = np.r_[model.gripper_drive_indices("left"), model.gripper_drive_indices("right")]
    np.testing.assert_array_equal(q[grippers], start[grippers])
    np.testing.assert_array_equal(
        q[model.arm_drive_indices("right")], start[model.arm_drive_indices("right")]
    )
    assert np.all(np.concatenate([s.qd[grippers] for s in steps]) == 0.0)


# --------------------------------------------------------------------------- hold-to-run


def max_accel(steps: list[ServoStep], dt: float) -> np.ndarray:
    """Largest |Δq̇|/dt per drive over ``steps`` (starting from rest)."""
    qd = np.array([np.zeros_like(steps[0].qd)] + [s.qd for s in steps])
    return np.abs(np.diff(qd, axis=0)).max(axis=0) / dt


def assert_accel_within(steps: list[ServoStep], model: RobotModel, dt: float) -> None:
    """No velocity step: every |Δq̇| per tick is within the joint acceleration × dt."""
    excess = max_accel(steps, dt) - model.acceleration_limit * (1 + 1e-9)
    assert np.all(excess <= 0.0), excess


@pytest.mark.parametrize(("name", "arm"), ARMS)
def test_unrefreshed_jog_stops_within_ttl_plus_decel_without_a_velocity_step(
    name: str, arm: str
) -> None:
    model = robot(name)
    servo = servo_for(name, override=1.0)
    ttl = 0.1
    servo.set_jog(JogCommand(arm, axis("-z"), "base", 1.0, ttl))
    steps = run(servo, 0.0, ttl)
    dt = servo.period
    assert_accel_within(steps, model, dt)
    expired = [k for k, s in enumerate(steps, 1) if JOG_EXPIRED in [e.code for e in s.events]]
    assert len(expired) == 1 and expired[0] * dt == pytest.approx(ttl + dt)
    v_reached = min(ttl * model.config.limits.linear_acceleration, 0.25)
    decel = v_reached / model.config.limits.linear_acceleration
    stop_time = len(steps) * dt
    assert stop_time <= ttl + decel + 3 * dt
    assert steps[-1].qd.any() == np.False_ and not servo.is_moving()


def test_a_refreshed_jog_keeps_moving_and_stops_after_the_last_refresh() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    ttl, dt = 0.1, servo.period
    steps: list[ServoStep] = []
    for k in range(1, 301):
        now = k * dt
        if k % 25 == 1:  # refresh every 50 ms
            servo.set_jog(JogCommand("left", axis("+y"), "tool", 1.0, now + ttl))
        steps.append(servo.step(now))
    assert all(s.moving for s in steps[30:])
    assert JOG_EXPIRED not in codes(steps)
    last_refresh = 276 * dt
    tail = run(servo, 300 * dt, last_refresh + ttl)
    assert codes(tail).count(JOG_EXPIRED) == 1
    assert 300 * dt + len(tail) * dt <= last_refresh + ttl + 0.05 + 3 * dt
    assert_accel_within(steps + tail, model, dt)


def test_a_new_jog_replaces_the_last_smoothly() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    p0, _ = pose(model, servo.q_setpoint, "left")
    servo.set_jog(JogCommand("left", axis("+x"), "base", 1.0, 10.0))
    first = [servo.step(k * servo.period) for k in range(1, 201)]
    servo.set_jog(JogCommand("left", axis("+z"), "base", 1.0, 0.8))
    second = run(servo, 200 * servo.period, 0.8)
    assert_accel_within(first + second, model, servo.period)
    d = pose(model, second[-1].q_setpoint, "left")[0] - p0
    assert 0.015 < d[2] < 0.025 and 0.015 < d[0] < 0.025  # x stopped after ~0.4 s at 50 mm/s


# --------------------------------------------------------------------------- HALT and speed


@pytest.mark.parametrize("halt_distance", [0.05, 0.035])
def test_halt_stops_within_the_halt_distance_and_holds(halt_distance: float) -> None:
    model = robot("baxter")
    cfg = model.config
    cfg = dataclasses.replace(
        cfg, limits=dataclasses.replace(cfg.limits, halt_distance=halt_distance)
    )
    servo = ServoLoop(model, cfg)
    servo.reset(model.home_drive)
    servo.override = 1.0
    servo.set_jog(JogCommand("left", axis("+x"), "base", 1.0, 10.0))
    servo.set_jog(JogCommand("right", axis("-x"), "base", 1.0, 10.0))
    steps = [servo.step(k * servo.period) for k in range(1, 181)]  # 0.36 s: full speed
    q_halt = steps[-1].q_setpoint
    speed = (
        np.linalg.norm(
            pose(model, q_halt, "left")[0] - pose(model, steps[-2].q_setpoint, "left")[0]
        )
        / servo.period
    )
    assert speed == pytest.approx(0.25, rel=1e-3)

    servo.halt()
    tail = run(servo, 180 * servo.period, 0.0)
    for arm in ("left", "right"):
        travel = np.linalg.norm(
            pose(model, tail[-1].q_setpoint, arm)[0] - pose(model, q_halt, arm)[0]
        )
        assert travel <= halt_distance
    assert sorted(e.arm for e in events(tail, HALT_COMPLETE)) == ["left", "right"]
    assert not servo.is_moving()
    held = tail[-1].q_setpoint
    for k in range(1, 100):
        step = servo.step(10.0 + k * servo.period)
        np.testing.assert_array_equal(step.q_setpoint, held)
        assert not step.events

    servo.set_jog(JogCommand("left", axis("-x"), "base", 1.0, 11.0))
    assert servo.step(10.5).moving  # a jog resumes motion after a halt


def test_halt_of_one_arm_stops_it_within_the_halt_distance_and_leaves_the_other_going(
) -> None:
    model = robot("baxter")
    servo = servo_for("baxter", 1.0)
    servo.set_jog(JogCommand("left", axis("+x"), "base", 1.0, 10.0))
    servo.set_jog(JogCommand("right", axis("-x"), "base", 1.0, 10.0))
    steps = [servo.step(k * servo.period) for k in range(1, 181)]
    q_halt = steps[-1].q_setpoint
    servo.halt("left")
    tail = [servo.step((180 + k) * servo.period) for k in range(1, 251)]
    left = np.linalg.norm(pose(model, tail[-1].q_setpoint, "left")[0]
                          - pose(model, q_halt, "left")[0])
    assert left <= model.config.limits.halt_distance
    assert [e.arm for e in events(tail, HALT_COMPLETE)] == ["left"]
    right = np.linalg.norm(pose(model, tail[-1].q_setpoint, "right")[0]
                           - pose(model, tail[-2].q_setpoint, "right")[0]) / servo.period
    assert right == pytest.approx(0.25, rel=1e-3)  # still jogging at full speed
    with pytest.raises(JogError, match="unknown arm 'middle'"):
        servo.halt("middle")


def test_halt_at_rest_emits_nothing() -> None:
    servo = servo_for("ur5")
    servo.halt()
    assert not servo.step(0.002).events


def test_tcp_speed_never_exceeds_250_mm_s_times_the_override() -> None:
    model = robot("ur5")
    for override in (1.0, 0.5):
        servo = servo_for("ur5", override=override)
        servo.set_jog(JogCommand("arm", axis("-x"), "tool", 1.0, 0.6))
        steps = run(servo, 0.0, 0.6)
        xyz = np.array([pose(model, s.q_setpoint, "arm")[0] for s in steps])
        speed = np.linalg.norm(np.diff(xyz, axis=0), axis=1) / servo.period
        assert speed.max() <= 0.25 * override * (1 + 1e-6)
        assert speed.max() >= 0.25 * override * 0.99


def test_the_override_scales_the_jog_distance() -> None:
    model = robot("ur5")
    servo = servo_for("ur5", override=0.5)
    p0, _ = pose(model, servo.q_setpoint, "arm")
    servo.set_jog(JogCommand("arm", axis("+y"), "base", 0.4, 0.5))
    p1, _ = pose(model, run(servo, 0.0, 0.5)[-1].q_setpoint, "arm")
    assert p1[1] - p0[1] == pytest.approx(ramp_distance(0.05, 1.0, servo.period, 0.5), rel=0.05)


# --------------------------------------------------------------------------- joint limits


def test_jogging_into_a_joint_bound_stops_there_emits_once_and_jogs_back_out() -> None:
    model = robot("baxter")
    servo = servo_for("baxter", override=1.0)
    idx = model.arm_drive_indices("left")
    w2 = idx[6]
    margin = model.config.limits.joint_position_margin
    steps: list[ServoStep] = []
    for k in range(1, 2001):  # 4 s at 1 rad/s: far more than the room left to the bound
        now = k * servo.period
        servo.set_jog(JogCommand("left", axis("+rz"), "tool", 1.0, now + 0.1))
        steps.append(servo.step(now))
        assert model.lower[w2] + margin - 1e-9 <= steps[-1].q_setpoint[w2]
        assert steps[-1].q_setpoint[w2] <= model.upper[w2] - margin + 1e-9
    bound = events(steps, JOINT_BOUND)
    assert len(bound) == 1
    assert bound[0].arm == "left" and bound[0].detail["joint"] == "left_w2"
    q_w2 = steps[-1].q_setpoint[w2]
    side = bound[0].detail["bound"]
    limit = model.upper[w2] - margin if side == "upper" else model.lower[w2] + margin
    assert q_w2 == pytest.approx(limit, abs=1e-6)
    assert not steps[-1].moving  # stopped by the bound while the jog is still held
    # braking into the bound follows the acceleration limit, up to the last tick's rounding
    assert np.all(max_accel(steps, servo.period)[idx] <= model.acceleration_limit[idx] * 1.15)

    back = []
    for k in range(2001, 2201):
        now = k * servo.period
        servo.set_jog(JogCommand("left", axis("-rz"), "tool", 1.0, now + 0.1))
        back.append(servo.step(now))
    assert codes(back) == [NO_WARNING]
    assert abs(back[-1].q_setpoint[w2] - limit) > 0.05


@pytest.mark.parametrize(("name", "seed"), [("baxter", 3), ("ur5", 4)])
def test_random_jog_walk_never_crosses_limit_minus_margin(name: str, seed: int) -> None:
    model = robot(name)
    servo = servo_for(name, override=1.0)
    rng = np.random.default_rng(seed)
    margin = model.config.limits.joint_position_margin
    if name == "ur5":  # ±2π joints: start the pan and the last wrist joint near a bound
        start = model.home_drive.copy()
        start[[0, 5]] = model.upper[[0, 5]] - margin - 0.2
        servo.reset(start)
    arm_idx = np.concatenate([model.arm_drive_indices(a) for a in model.arms])
    lo = model.lower[arm_idx] + margin - 1e-9
    hi = model.upper[arm_idx] - margin + 1e-9
    specs = [s + a for s in "+-" for a in AXES]
    frames: list[str | np.ndarray] = ["base", "tool", TILTED]
    next_change = dict.fromkeys(model.arms, 0)
    current: dict[str, JogCommand] = {}
    seen: list[str] = []
    ticks = 6000
    for k in range(1, ticks + 1):
        now = k * servo.period
        for arm in model.arms:
            if k >= next_change[arm]:
                spec = specs[rng.integers(len(specs))]
                frame = frames[rng.integers(len(frames))]
                current[arm] = JogCommand(arm, axis(spec), frame, rng.uniform(0.3, 1.0), 0.0)
                next_change[arm] = k + int(rng.integers(50, 600))
            if rng.random() < 0.9:  # mostly held, sometimes let go for a tick or a few
                servo.set_jog(dataclasses.replace(current[arm], deadline=now + 0.02))
        if k % 1500 == 0:
            servo.override = float(rng.uniform(0.2, 1.0))
        step = servo.step(now)
        seen += [e.code for e in step.events]
        q = step.q_setpoint[arm_idx]
        assert np.all(np.isfinite(q))
        assert np.all(q >= lo) and np.all(q <= hi), (k, q - lo, hi - q)
        assert np.all(q >= model.lower[arm_idx]) and np.all(q <= model.upper[arm_idx])
    assert JOINT_BOUND in seen  # the walk did reach bounds


# --------------------------------------------------------------------------- singularities


def test_jogging_into_a_singularity_decelerates_then_halts_and_jogging_out_works() -> None:
    model = robot("ur5")
    servo = servo_for("ur5", override=1.0)
    steps: list[ServoStep] = []
    for k in range(1, 2001):  # up: the arm stretches out toward the elbow singularity
        now = k * servo.period
        servo.set_jog(JogCommand("arm", axis("+z"), "base", 1.0, now + 0.1))
        steps.append(servo.step(now))
    assert codes(steps) == [DECELERATE_FOR_SINGULARITY, HALT_FOR_SINGULARITY]
    first, halt = (
        events(steps, DECELERATE_FOR_SINGULARITY)[0],
        events(steps, HALT_FOR_SINGULARITY)[0],
    )
    assert first.arm == halt.arm == "arm"
    assert float(first.detail["kappa"]) >= 15.0
    assert float(halt.detail["kappa"]) >= 25.0
    q_end = model.drive_to_q(steps[-1].q_setpoint)
    kappa_end = model.condition(q_end, "arm")
    assert 25.0 < kappa_end < 33.0
    assert not steps[-1].moving  # halted while the jog is still held
    assert_accel_within(steps, model, servo.period)

    out = []
    for k in range(2001, 2751):
        now = k * servo.period
        servo.set_jog(JogCommand("arm", axis("-z"), "base", 1.0, now + 0.1))
        out.append(servo.step(now))
    assert codes(out) == [NO_WARNING]
    assert out[10].moving
    assert model.condition(model.drive_to_q(out[-1].q_setpoint), "arm") < 17.0


def test_jogging_out_of_the_singular_band_is_not_slowed_by_it() -> None:
    model = robot("ur5")
    servo = servo_for("ur5", override=1.0)
    for k in range(1, 901):  # into the band, then let go there
        now = k * servo.period
        servo.set_jog(JogCommand("arm", axis("+z"), "base", 1.0, now + 0.1 if k < 700 else 0.0))
        servo.step(now)
    run(servo, 900 * servo.period, 0.0)
    q0 = model.drive_to_q(servo.q_setpoint)
    kappa0 = model.condition(q0, "arm")
    assert kappa0 > 17.0
    p0, _ = pose(model, servo.q_setpoint, "arm")
    servo.set_jog(JogCommand("arm", axis("-z"), "base", 1.0, 3.0 + 0.3))
    steps = run(servo, 3.0, 3.3)
    assert codes(steps) == [JOG_EXPIRED]  # no DECELERATE/HALT_FOR_SINGULARITY on the way out
    p1, _ = pose(model, steps[-1].q_setpoint, "arm")
    assert p0[2] - p1[2] > 0.02
    assert model.condition(model.drive_to_q(steps[-1].q_setpoint), "arm") < kappa0 - 5.0


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("cmd", "message"),
    [
        (JogCommand("middle", axis("+x"), "base", 0.5, 1.0), "unknown arm 'middle'"),
        (JogCommand("left", np.array([1.0, 1.0, 0, 0, 0, 0]), "base", 0.5, 1.0), "exactly one"),
        (JogCommand("left", np.array([0.5, 0, 0, 0, 0, 0]), "base", 0.5, 1.0), "exactly one"),
        (JogCommand("left", np.zeros(5), "base", 0.5, 1.0), "exactly one"),
        (JogCommand("left", axis("+x"), "table", 0.5, 1.0), "unknown jog frame 'table'"),
        (JogCommand("left", axis("+x"), np.diag([1.0, 1.0, -1.0]), 0.5, 1.0), "rotation"),
        (JogCommand("left", axis("+x"), np.eye(4), 0.5, 1.0), "rotation"),
        (JogCommand("left", axis("+x"), "base", 1.5, 1.0), "speed"),
        (JogCommand("left", axis("+x"), "base", math.nan, 1.0), "speed"),
        (JogCommand("left", axis("+x"), "base", 0.5, math.inf), "deadline"),
    ],
)
def test_invalid_jogs_are_refused_with_the_reason(cmd: JogCommand, message: str) -> None:
    servo = servo_for("baxter")
    with pytest.raises(JogError, match=message):
        servo.validate_jog(cmd)
    with pytest.raises(JogError, match=message):
        servo.set_jog(cmd)
    assert not servo.is_moving()


def test_override_and_reset_validate_their_input() -> None:
    servo = servo_for("baxter")
    for bad in (0.0, 1.01, -0.5):
        with pytest.raises(ValueError, match="override"):
            servo.override = bad
    servo.override = 0.01
    assert servo.override == 0.01
    with pytest.raises(ValueError, match="18 finite drive positions"):
        servo.reset(np.zeros(7))
    with pytest.raises(ValueError):
        servo.reset(np.full(18, np.nan))


def test_reset_zeroes_velocities_and_ends_jogs() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    servo.set_jog(JogCommand("left", axis("+x"), "base", 1.0, 10.0))
    for k in range(1, 50):
        servo.step(k * servo.period)
    assert servo.is_moving()
    measured = servo.q_setpoint - 0.001
    servo.reset(measured)
    assert not servo.is_moving()
    step = servo.step(1.0)
    np.testing.assert_array_equal(step.q_setpoint, measured)
    assert not step.qd.any()
    assert servo.period == pytest.approx(1 / model.config.servo_rate_hz)


# --------------------------------------------------------------------------- planned motions


def plan_for(name: str, servo: ServoLoop, verb: str, **kwargs: object) -> MotionPlan:
    return plan_primitive(robot(name), servo.q_setpoint, verb, override=servo.override,
                          **kwargs)


def run_plan(servo: ServoLoop, t0: float, max_ticks: int = 20_000) -> list[ServoStep]:
    """Step until no plan runs and the robot is at rest."""
    steps = []
    for k in range(1, max_ticks + 1):
        steps.append(servo.step(t0 + k * servo.period))
        if not servo.busy_arms() and not servo.is_moving():
            return steps
    raise AssertionError("the plan did not end")


def test_the_first_step_after_start_plan_moves_the_plan_arms() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    plan = plan_for("baxter", servo, "BI_APPROACH")
    start = servo.q_setpoint
    servo.start_plan(plan, "seq 1", 0.0)
    assert servo.busy_arms() == {"left", "right"} and servo.is_moving()
    step = servo.step(servo.period)
    assert step.moving
    for arm in ("left", "right"):
        idx = model.arm_drive_indices(arm)
        assert np.abs(step.q_setpoint[idx] - start[idx]).max() > 0.0
        assert np.abs(step.qd[idx]).max() > 0.0


def test_plan_events_progress_at_every_quarter_then_done_once_each() -> None:
    servo = servo_for("baxter")
    servo.start_plan(plan_for("baxter", servo, "BI_INSERT"), "seq 7", 0.0)
    steps = run_plan(servo, 0.0)
    evs = [e for s in steps for e in s.events]
    assert [(e.code, e.detail.get("fraction")) for e in evs] == [
        (PROGRESS, "0.25"), (PROGRESS, "0.50"), (PROGRESS, "0.75"), (DONE, None)
    ]
    assert all(e.arm == "left" and e.detail["tag"] == "seq 7" for e in evs)
    assert any(DONE in [e.code for e in s.events] for s in steps[-1:])
    assert not servo.busy_arms()
    assert not any(run_plan(servo, 10.0)[0].events)  # nothing more afterwards


def test_a_jog_on_a_busy_arm_is_refused_and_the_other_arm_jogs() -> None:
    servo = servo_for("baxter")
    servo.start_plan(plan_for("baxter", servo, "BI_INSERT", arm="left"), "seq 7", 0.0)
    assert servo.busy_arms() == {"left"}
    jog = JogCommand("left", axis("+x"), "base", 1.0, 5.0)
    with pytest.raises(JogError, match=r"arm left is running BI_INSERT \(seq 7\)"):
        servo.validate_jog(jog)
    with pytest.raises(JogError, match="arm left is running BI_INSERT"):
        servo.set_jog(jog)
    servo.set_jog(JogCommand("right", axis("+z"), "base", 1.0, 0.2))
    steps = run_plan(servo, 0.0)
    assert codes(steps).count(DONE) == 1 and JOG_EXPIRED in codes(steps)
    servo.set_jog(jog)  # free again once the plan is done


def test_start_plan_refuses_moving_arms_and_a_plan_from_elsewhere_without_side_effects() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    plan = plan_for("baxter", servo, "BI_APPROACH")
    servo.set_jog(JogCommand("right", axis("+x"), "base", 1.0, 5.0))
    with pytest.raises(JogError, match="arm right is moving"):
        servo.start_plan(plan, "seq 1", 0.0)
    assert not servo.busy_arms()
    for k in range(1, 21):
        servo.step(k * servo.period)
    servo.halt()
    run(servo, 20 * servo.period, 0.0)
    with pytest.raises(JogError, match="starts .* away from the setpoint of right_"):
        servo.start_plan(plan, "seq 1", 1.0)  # the right arm moved since the plan was made
    left = plan_for("baxter", servo, "BI_APPROACH", arm="left")
    servo.start_plan(left, "seq 2", 1.0)
    with pytest.raises(JogError, match=r"arm left is running BI_APPROACH \(seq 2\)"):
        servo.start_plan(left, "seq 3", 1.0)
    other = plan_primitive(robot("ur5"), robot("ur5").home_drive, "BI_APPROACH", override=0.2)
    with pytest.raises(JogError, match="this robot has 18 drives"):
        servo.start_plan(other, "seq 4", 1.0)
    assert servo.busy_arms() == {"left"}
    assert model.n_drive == 18


def test_halt_mid_plan_brakes_along_the_path_holds_and_the_next_plan_starts_there() -> None:
    model = robot("baxter")
    servo = servo_for("baxter", override=1.0)
    start = servo.q_setpoint
    plan = plan_for("baxter", servo, "BI_MOVE_AWAY")
    servo.start_plan(plan, "seq 3", 0.0)
    n = int(0.4 * plan.duration / servo.period)
    steps = [servo.step(k * servo.period) for k in range(1, n + 1)]
    q_halt = steps[-1].q_setpoint
    assert np.abs(steps[-1].qd).max() > 0.05  # at speed
    servo.halt()
    tail = run_plan(servo, n * servo.period)
    assert_accel_within(steps + tail, model, servo.period)  # no velocity step
    assert [c for c in codes(tail) if c != PROGRESS] == [HALT_COMPLETE, HALT_COMPLETE, ABORTED]
    aborted = events(tail, ABORTED)[0]
    assert aborted.detail == {"tag": "seq 3", "reason": "halt"} and aborted.arm == "left"
    held = tail[-1].q_setpoint
    assert not tail[-1].moving and not servo.busy_arms()
    for arm in ("left", "right"):
        travel = pose(model, held, arm)[0] - pose(model, q_halt, arm)[0]
        assert np.linalg.norm(travel) <= model.config.limits.halt_distance
        along = pose(model, held, arm)[0] - pose(model, start, arm)[0]  # still on the line
        assert np.linalg.norm(along[:2]) <= 1e-3 and 0.0 < along[2] < 0.06
    for k in range(1, 50):  # holds
        step = servo.step(100.0 + k * servo.period)
        np.testing.assert_array_equal(step.q_setpoint, held)
        assert not step.events

    nxt = plan_for("baxter", servo, "BI_APPROACH")
    np.testing.assert_array_equal(nxt.q[0], held)
    servo.start_plan(nxt, "seq 4", 200.0)
    done = run_plan(servo, 200.0)
    assert codes(done)[-1] == DONE
    for arm in ("left", "right"):
        dz = pose(model, done[-1].q_setpoint, arm)[0][2] - pose(model, held, arm)[0][2]
        assert dz == pytest.approx(-model.config.primitives.approach.distance, abs=1e-3)


def test_halt_right_after_start_plan_aborts_without_motion() -> None:
    servo = servo_for("ur5")
    start = servo.q_setpoint
    servo.start_plan(plan_for("ur5", servo, "ROTATE", direction="left"), "seq 1", 0.0)
    servo.halt()
    steps = run_plan(servo, 0.0)
    assert codes(steps) == [HALT_COMPLETE, ABORTED]
    np.testing.assert_array_equal(steps[-1].q_setpoint, start)


def test_reset_mid_plan_aborts_it_with_reason_stop() -> None:
    servo = servo_for("baxter")
    servo.start_plan(plan_for("baxter", servo, "ROTATE", direction="right"), "seq 5", 0.0)
    for k in range(1, 100):
        servo.step(k * servo.period)
    measured = servo.q_setpoint
    servo.reset(measured)
    assert not servo.busy_arms() and not servo.is_moving()
    step = servo.step(1.0)
    assert [(e.code, dict(e.detail)) for e in step.events] == [
        (ABORTED, {"tag": "seq 5", "reason": "stop"})
    ]
    np.testing.assert_array_equal(step.q_setpoint, measured)
    assert not servo.step(1.002).events

    servo.start_plan(plan_for("baxter", servo, "CLOSE_GRIPPERS"), "seq 6", 2.0)
    servo.step(2.002)
    servo.reset(servo.q_setpoint)
    assert [e.code for e in servo.drain_events()] == [ABORTED]
    assert not servo.step(2.004).events  # drained: not reported twice


def test_gripper_plan_drives_the_finger_joints_and_reports_their_velocity() -> None:
    model = robot("baxter")
    servo = servo_for("baxter")
    servo.start_plan(plan_for("baxter", servo, "CLOSE_GRIPPERS"), "seq 8", 0.0)
    steps = run_plan(servo, 0.0)
    fingers = np.r_[model.gripper_drive_indices("left"), model.gripper_drive_indices("right")]
    assert max(np.abs(s.qd[fingers]).max() for s in steps) > 0.0
    np.testing.assert_allclose(steps[-1].q_setpoint[fingers], 0.0, atol=1e-12)
    assert_accel_within(steps, model, servo.period)
    assert not servo.step(10.0).qd.any()
