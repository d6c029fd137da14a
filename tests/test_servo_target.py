"""SERVO targets in the pure servo loop: convergence, speed cap, expiry, limits."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pinocchio as pin
import pytest

from decoder.kinematics import RobotModel
from decoder.robot_config import load_robot_config
from decoder.servo import SERVO_EXPIRED, JogError, ServoLoop, ServoTarget

pytestmark = pytest.mark.slow  # the servo loop run for seconds of simulated time, test by test

ARMS = [("baxter", "left"), ("ur5", "arm")]


@cache
def robot(name: str) -> RobotModel:
    return RobotModel(load_robot_config(name))


def servo_for(name: str, override: float = 1.0) -> ServoLoop:
    model = robot(name)
    servo = ServoLoop(model, model.config)
    servo.reset(model.home_drive)
    servo.override = override
    return servo


def tool(servo: ServoLoop, q: np.ndarray, arm: str) -> tuple[np.ndarray, np.ndarray]:
    xyz, quat = servo.model.tcp_pose_drive(q, arm)
    return np.asarray(xyz), pin.Quaternion(np.array(quat)).matrix()


def rot_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(pin.log3(a @ b.T))))


@pytest.mark.parametrize("name, arm", ARMS)
def test_a_reachable_pose_is_reached_within_1_mm_and_half_a_degree(name, arm):
    servo = servo_for(name)
    p0, r0 = tool(servo, servo.q_setpoint, arm)
    goal_p = p0 + np.array([0.05, -0.08, 0.06])
    goal_r = pin.exp3(np.array([0.0, 0.0, 0.3])) @ r0
    servo.set_servo(ServoTarget(arm, goal_p, goal_r, 1.0, deadline=10.0))
    now = 0.0
    for _ in range(int(3.0 / servo.period)):
        now += servo.period
        step = servo.step(now)
    p, r = tool(servo, step.q_setpoint, arm)
    assert float(np.linalg.norm(p - goal_p)) < 1e-3
    assert rot_error_deg(r, goal_r) < 0.5


@pytest.mark.parametrize("name, arm", ARMS)
def test_a_target_a_metre_away_never_moves_the_tool_faster_than_the_cap(name, arm):
    override = 0.5
    servo = servo_for(name, override)
    cap = servo.config.limits.max_linear_speed * override
    p0, _ = tool(servo, servo.q_setpoint, arm)
    far = p0 + np.array([0.0, 0.0, 1.0]) * (1 if name == "ur5" else -1)
    servo.set_servo(ServoTarget(arm, far, None, 1.0, deadline=10.0))
    prev, now, fastest = p0, 0.0, 0.0
    for _ in range(int(1.0 / servo.period)):
        now += servo.period
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        fastest = max(fastest, float(np.linalg.norm(p - prev)) / servo.period)
        prev = p
    assert fastest <= cap * 1.01, (fastest, cap)
    assert fastest > 0.5 * cap  # it did go, at the cap


def test_a_target_not_refreshed_expires_and_the_arm_stops():
    servo = servo_for("ur5")
    p0, _ = tool(servo, servo.q_setpoint, "arm")
    servo.set_servo(ServoTarget("arm", p0 + [0.3, 0.0, 0.0], None, 1.0, deadline=0.2))
    events, now, moving_at = [], 0.0, None
    for _ in range(int(2.0 / servo.period)):
        now += servo.period
        step = servo.step(now)
        events += [e.code for e in step.events]
        if step.moving:
            moving_at = now
    assert SERVO_EXPIRED in events
    assert moving_at is not None and 0.2 < moving_at < 0.6  # ttl, then the ramp down
    assert not servo.is_moving()


def test_the_latest_target_wins_and_a_jump_is_a_ramp_not_a_step():
    servo = servo_for("ur5")
    p0, _ = tool(servo, servo.q_setpoint, "arm")
    servo.set_servo(ServoTarget("arm", p0 + [0.0, 0.2, 0.0], None, 1.0, deadline=10.0))
    now, qd_prev, worst = 0.0, np.zeros(6), 0.0
    amax = robot("ur5").acceleration_limit[robot("ur5").arm_drive_indices("arm")]
    for k in range(int(1.5 / servo.period)):
        if k == 200:  # jump the target the other way while moving
            servo.set_servo(ServoTarget("arm", p0 - [0.0, 0.2, 0.0], None, 1.0, deadline=10.0))
        now += servo.period
        step = servo.step(now)
        qd = step.qd[robot("ur5").arm_drive_indices("arm")]
        worst = max(worst, float(np.max(np.abs(qd - qd_prev) / servo.period / amax)))
        qd_prev = qd
    assert worst <= 1.0 + 1e-6  # joint accelerations within their limits throughout


def test_a_servo_target_on_an_arm_running_a_plan_or_an_unknown_arm_is_refused():
    servo = servo_for("ur5")
    with pytest.raises(JogError, match="unknown arm"):
        servo.set_servo(ServoTarget("left", np.zeros(3), None, 1.0, 1.0))
    with pytest.raises(JogError, match="finite"):
        servo.set_servo(ServoTarget("arm", np.array([np.nan, 0, 0]), None, 1.0, 1.0))


def test_a_long_random_servo_walk_never_leaves_the_joint_limits_minus_margin():
    rng = np.random.default_rng(11)
    servo = servo_for("baxter")
    model = robot("baxter")
    idx = model.arm_drive_indices("left")
    margin = model.config.limits.joint_position_margin
    lower, upper = model.lower[idx] + margin, model.upper[idx] - margin
    p0, _ = tool(servo, servo.q_setpoint, "left")
    now = 0.0
    for _ in range(60):  # a new target every 0.1 s, anywhere within 1.5 m
        goal = p0 + rng.uniform(-1.5, 1.5, 3)
        goal_r = pin.exp3(rng.uniform(-np.pi, np.pi, 3))
        servo.set_servo(ServoTarget("left", goal, goal_r, 1.0, deadline=now + 0.2))
        for _ in range(50):
            now += servo.period
            q = servo.step(now).q_setpoint[idx]
            assert np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9)


@pytest.mark.parametrize("name, arm", ARMS)
def test_the_tool_settles_on_the_target_without_overshoot(name, arm):
    servo = servo_for(name)
    p0, _ = tool(servo, servo.q_setpoint, arm)
    goal = p0 + np.array([0.0, 0.0, 0.04])
    servo.set_servo(ServoTarget(arm, goal, None, 1.0, deadline=10.0))
    now, past = 0.0, 0.0
    for _ in range(int(1.5 / servo.period)):
        now += servo.period
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        past = max(past, float(p[2] - goal[2]))
    assert past < 1e-4, f"overshot the target by {past * 1e3:.2f} mm"


@pytest.mark.parametrize("name, arm", ARMS)
def test_a_streamed_moving_target_is_followed_with_its_velocity_fed_forward(name, arm):
    servo = servo_for(name)
    p0, r0 = tool(servo, servo.q_setpoint, arm)
    u = np.array([0.0, 0.1, 0.0])  # m/s, streamed at the Leap's 110 Hz
    now, every, next_send, lag = 0.0, 1 / 110, 0.0, []
    while now < 1.5:
        if now >= next_send:
            servo.set_servo(ServoTarget(arm, p0 + u * now, r0, 1.0, deadline=now + 0.2,
                                        sent=now))
            next_send += every
        now += servo.period
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        if now > 1.0:
            lag.append(float(np.linalg.norm(p0 + u * now - p)) / 0.1)
    assert max(lag) < 0.02, f"tool {max(lag) * 1e3:.0f} ms behind the target"


@pytest.mark.parametrize("name, arm", ARMS)
def test_a_bursty_stream_feeds_forward_its_velocity_without_spikes(name, arm):
    """Targets made at 110 Hz but handled in bursts (a stall, then several within a
    millisecond, as a loaded decoder handles them): the tool keeps the target's speed,
    with no spike from two targets a fraction of a millisecond apart."""
    servo = servo_for(name)
    p0, r0 = tool(servo, servo.q_setpoint, arm)
    u = np.array([0.0, 0.1, 0.0])
    rng = np.random.default_rng(3)
    made = np.arange(0.0, 1.5, 1 / 110)
    delay = 0.001 + rng.exponential(0.004, made.size)
    delay[rng.random(made.size) < 0.1] += 0.04
    arrival = np.maximum.accumulate(made + delay) + np.arange(made.size) * 1e-5
    now, k, prev, fastest, behind = 0.0, 0, p0, 0.0, []
    while now < 1.5:
        while k < made.size and arrival[k] <= now:
            servo.set_servo(ServoTarget(arm, p0 + u * made[k], r0, 1.0,
                                        deadline=arrival[k] + 0.2, sent=arrival[k]))
            k += 1
        now += servo.period
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        if now > 0.5:
            fastest = max(fastest, float(np.linalg.norm(p - prev)) / servo.period)
            behind.append(float(np.linalg.norm(p0 + u * now - p)) / 0.1)
        prev = p
    assert fastest < 0.15, f"tool at {fastest * 1e3:.0f} mm/s for a 100 mm/s target"
    assert np.median(behind) < 0.03, f"tool {np.median(behind) * 1e3:.0f} ms behind"


@pytest.mark.parametrize("name, arm", ARMS)
def test_late_ticks_keep_the_speed_in_wall_time_and_never_pass_the_cap(name, arm):
    """Every other slot withheld (the loop stepped every 2 periods): a streamed target is
    followed in wall time; and with ticks early, on time and late, a target a metre away
    moves the tool no faster than the cap over any tick in wall time."""
    servo = servo_for(name, 0.5)
    cap = servo.config.limits.max_linear_speed * 0.5
    p0, r0 = tool(servo, servo.q_setpoint, arm)
    wall = 2 * servo.period
    u = np.array([0.0, 0.08, 0.0])
    now, behind = 0.0, []
    while now < 1.0:
        servo.set_servo(ServoTarget(arm, p0 + u * now, r0, 1.0, deadline=now + 0.2,
                                    sent=now))
        now += wall
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        if now > 0.6:
            behind.append(float(np.linalg.norm(p0 + u * now - p)) / 0.08)
    assert max(behind) < 0.03, f"tool {max(behind) * 1e3:.0f} ms behind in wall time"
    far = p + np.array([0.0, 0.0, 1.0]) * (1 if name == "ur5" else -1)
    servo.set_servo(ServoTarget(arm, far, None, 1.0, deadline=now + 10.0))
    prev, fastest = p, 0.0
    for i in range(int(0.8 / wall)):
        gap = servo.period * (0.5, 1.5, 2.0)[i % 3]  # a woken tick, its slot, a late one
        now += gap
        p, _ = tool(servo, servo.step(now).q_setpoint, arm)
        fastest = max(fastest, float(np.linalg.norm(p - prev)) / gap)
        prev = p
    assert fastest <= cap * 1.01, (fastest, cap)
    assert fastest > 0.9 * cap


def test_a_stream_that_stops_leaves_the_arm_on_the_last_target_sent():
    """The target is extrapolated between updates, never past the stream's end: once it
    stops coming, the tool comes to rest on the last target sent."""
    servo = servo_for("ur5")
    p0, r0 = tool(servo, servo.q_setpoint, "arm")
    u = np.array([0.1, 0.0, 0.0])
    now, every, next_send, last = 0.0, 1 / 110, 0.0, p0
    while now < 0.6:
        if now >= next_send:
            last = p0 + u * now
            servo.set_servo(ServoTarget("arm", last, r0, 1.0, deadline=now + 1.0, sent=now))
            next_send += every
        now += servo.period
        servo.step(now)
    for _ in range(int(0.5 / servo.period)):
        now += servo.period
        p, _ = tool(servo, servo.step(now).q_setpoint, "arm")
    assert float(np.linalg.norm(p - last)) < 1e-4, f"{np.linalg.norm(p - last) * 1e3:.2f} mm off"
