"""``gesture-bridge program run``: check a task program against the decoder's robot, then run it.

A program is refused *before anything moves* when one of its operations cannot be done
from where the previous one leaves the robot (an orientation the arm cannot reach, a joint
limit, a singularity on the path, a motion over the decoder's time limit): every operation
is planned in order by the decoder's own planner (:func:`decoder.motion.plan_request`, what
the decoder runs on each request) on the decoder's robot model (HELLO's ``robot=``, a
shipped config), from the joints its drives report (``STATE``), with the speed override
it reports and the program's own ``SPEED`` operations. The planner needs the decoder's
install (Pinocchio); without it, or for a robot that is not a shipped config, the check is
skipped with a line saying so, and the decoder still refuses each bad operation as it comes.
"""

from __future__ import annotations

import asyncio
import importlib.util
from collections.abc import Callable

import numpy as np

from decoder import protocol as p
from gesture_bridge.control.program import Program, RunReport, run_program

__all__ = ["CheckSkipped", "ProgramRefused", "check_program", "replay", "run_checked",
           "summary"]

REPLY_TIMEOUT_S = 10.0
"""The link's reply timeout for a program run: a tool that waits for each step, not a live
controller, so a loaded host's slow replies are waited for (the planning of a MOVE, GRIP or
primitive the link allows on top, as HELLO's ``plan_s``)."""


class ProgramRefused(Exception):
    """A program one of whose operations the decoder's planner refuses; ``str()`` names the
    task, the operation's number, its line and the reason."""


class CheckSkipped(Exception):
    """The check cannot run here; ``str()`` says why."""


async def check_program(program: Program, link) -> str | None:
    """Plan every operation of ``program`` without moving (module docstring).

    Returns a line naming the robot and the motions checked. Raises :class:`ProgramRefused`
    at the first operation the planner refuses, :class:`CheckSkipped` when it cannot check.
    """
    robot = link.session_info.get("robot", "")
    if importlib.util.find_spec("pinocchio") is None:
        raise CheckSkipped("the decoder's planner is not installed here (pip install "
                    "'gesture-bridge[decoder]')")
    from decoder.robot_config import shipped_robots

    if robot not in shipped_robots():
        raise CheckSkipped(f"the decoder's robot {robot!r} is not a shipped config")
    state = await link.request("STATE")
    if isinstance(state, p.Err):
        raise CheckSkipped(f"STATE refused: {state.code.value} {state.message}")
    # planning takes seconds on a loaded host: off the event loop, so the link's heartbeat
    # goes on (the decoder's watchdog would take a silent owner for a lost one)
    checked = await asyncio.to_thread(_plan_all, program, robot, state)
    return f"checked on {robot}: {checked} motions planned from where the drives are, all feasible"


def _plan_all(program: Program, robot: str, state: p.Ok) -> int:
    """Plan every operation in order from the joints of ``state``; the motions planned."""
    from decoder import motion
    from decoder.kinematics import RobotModel
    from decoder.robot import MAX_MOTION_S as max_motion_s
    from decoder.robot_config import load_robot_config

    config = load_robot_config(robot)
    model = RobotModel(config)
    q = model.home_drive.copy()
    for arm in config.arms:
        q[model.arm_drive_indices(arm)] = [float(v) for v in state.get(f"{arm}.q").split(",")]
    for arm in config.grippers:
        q[model.gripper_drive_indices(arm)] = [float(v)
                                               for v in state.get(f"{arm}.grip").split(",")]
    override = float(state.get("speed", "1"))
    frames = {name: (f.rotation, np.asarray(f.xyz, dtype=float))
              for name, f in config.user_frames.items()}
    checked = 0
    for n, (task, op) in enumerate(program.operations, 1):
        req = p.parse_request(op.op)
        if isinstance(req, p.Speed):
            override = req.value if req.value is not None else override
            continue
        where = f"task {task.name!r}, operation {n}" + (f" (line {op.line})" if op.line else "")
        try:
            plan = motion.plan_request(model, q, req, frames=frames, override=override)
        except motion.MotionError as e:
            raise ProgramRefused(f"{where}: {op.op}: {e.code} {req.VERB}: {e.reason}") from None
        if not plan.duration <= max_motion_s:
            raise ProgramRefused(f"{where}: {op.op}: LIMIT would take {plan.duration:.4g} s at "
                                 f"speed override {override:g} (limit {max_motion_s:g} s)")
        q = plan.q[-1].copy()
        checked += 1
    return checked


async def run_checked(program: Program, link, *, out: Callable[[str], None] = print,
                      check: bool = True) -> RunReport:
    """:func:`check_program` (unless ``check`` is False), then
    :func:`~gesture_bridge.control.program.run_program`. :class:`ProgramRefused` when the
    check refuses it: nothing was sent that moves the robot."""
    if check:
        try:
            out(await check_program(program, link))
        except CheckSkipped as e:
            out(f"not checked ahead: {e}; the decoder refuses a bad operation as it comes")
    return await run_program(program, link, out=out)


async def replay(program: Program, port: int, *, host: str = "127.0.0.1",
                 out: Callable[[str], None] = print) -> RunReport:
    """Drives on, ``SPEED 1``, then :func:`run_checked`, on the decoder at ``host:port``:
    how a taught program is replayed by the demo and by ``tools/eval_teaching.py``."""
    from gesture_bridge.link import DecoderLink

    link = DecoderLink(host, port, timeout=REPLY_TIMEOUT_S)
    await link.start(wait=30.0)
    try:
        await link.request("ENABLE")
        await link.request("SPEED 1.0")
        return await run_checked(program, link, out=out)
    finally:
        await link.close()


def summary(report: RunReport) -> list[str]:
    """The lines ``program run`` ends with: how near its MOVEs' goals the drives put the tool."""
    reached = [s.error for s in report.steps if s.error is not None]
    if not reached:
        return []
    return [f"{len(reached)} MOVE(s) measured on the drives' tool pose (STATE): at most "
            f"{max(e[0] for e in reached):.3f} mm and {max(e[1] for e in reached):.3f} deg "
            "from their goals"]
