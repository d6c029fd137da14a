"""Primitive analysis (pure): the relative pose of the two tools, its error over a
bimanual motion, and one motion's capture read as ticks and poses.

``tools/bench_primitives.py`` is the benchmark and describes its figures.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from decoder.robot_config import quat_xyzw_to_matrix

from . import MeasurementError
from .bus import Capture

__all__ = ["MOVE_ARM", "MOVE_OFFSET", "MotionResult", "analyse_capture", "move_lines",
           "moving_ticks", "pose_error", "relative_pose", "relative_pose_errors"]

MOVE_ARM = "left"
MOVE_OFFSET = (0.05, -0.05, 0.05)
"""MOVE target − home TCP position of :data:`MOVE_ARM`, base frame, m."""


# --- pure geometry and analysis -----------------------------------------------------


def relative_pose(p_l: np.ndarray, r_l: np.ndarray, p_r: np.ndarray,
                  r_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T_l⁻¹ T_r``: the right tool in the left tool's frame, (p (m), R)."""
    return r_l.T @ (p_r - p_l), r_l.T @ r_r


def pose_error(rel0: tuple[np.ndarray, np.ndarray],
               rel: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """(|p_E| in m, rotation angle of R_E in rad) of ``E = rel0⁻¹ rel``.

    The angle is ``arccos((tr R_E − 1) / 2)``, clipped to [−1, 1] against rounding.
    """
    p0, r0 = rel0
    p, r = rel
    p_e = r0.T @ (p - p0)
    r_e = r0.T @ r
    c = float(np.clip((np.trace(r_e) - 1.0) / 2.0, -1.0, 1.0))
    return float(np.linalg.norm(p_e)), math.acos(c)


def relative_pose_errors(actuals: Sequence[tuple[int, Sequence[int]]],
                         fk: Callable[[np.ndarray, str], tuple[np.ndarray, np.ndarray]],
                         arms: tuple[str, str], unit: float) -> tuple[float, float, int]:
    """Max (position error m, angle error rad) of the relative pose over ``actuals``.

    ``actuals``: (tick, drive counts) sets, the first one the reference; ``fk(q, arm)`` →
    (xyz (m), quaternion xyzw) of the arm's tool in the base frame; ``unit``: SI per
    count. Returns (max position error, max angle error, sets used).
    """
    if not actuals:
        raise MeasurementError("no complete TPDO1 set during the motion")

    def rel(counts: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(counts, dtype=np.float64) * unit
        (pl, ql), (pr, qr) = fk(q, arms[0]), fk(q, arms[1])
        return relative_pose(np.asarray(pl), quat_xyzw_to_matrix(ql), np.asarray(pr),
                             quat_xyzw_to_matrix(qr))

    rel0 = rel(actuals[0][1])
    worst_p = worst_a = 0.0
    for _, counts in actuals[1:]:
        e_p, e_a = pose_error(rel0, rel(counts))
        worst_p, worst_a = max(worst_p, e_p), max(worst_a, e_a)
    return worst_p, worst_a, len(actuals)


def moving_ticks(changes: Sequence[tuple[int, int, int]],
                 nodes: frozenset[int]) -> tuple[int, int, int] | None:
    """(first tick, last tick, bus ns of the first change) of ``nodes``'s changed targets."""
    first = last = first_ns = None
    for tick, node, bus_ns in changes:
        if node not in nodes:
            continue
        if first is None:
            first, first_ns = tick, bus_ns
        last = tick
    if first is None or last is None or first_ns is None:
        return None
    return first, last, first_ns


@dataclass(frozen=True)
class MotionResult:
    """One primitive, measured (ns monotonic; ticks are SYNC counts on the bus)."""

    verb: str
    line: str
    duration: float
    """Planned duration, s (from the OK)."""
    ok_read_ns: int
    sent_ns: int | None
    """The link wrote the request."""
    first_move_ns: int
    tick_ns: int | None
    """Start of the servo tick whose setpoint left rest for it (TickRecorder)."""
    ticks: dict[str, tuple[int, int]]
    """Per arm of the plan: (first, last) tick with a moving setpoint."""
    pose_error_m: float | None = None
    angle_error_rad: float | None = None
    sets: int = 0
    incomplete_sets: int = 0

    @property
    def start_sync(self) -> int | None:
        """|first_l − first_r| in ticks, None for a one-arm motion."""
        if len(self.ticks) < 2:
            return None
        firsts = [f for f, _ in self.ticks.values()]
        return max(firsts) - min(firsts)

    @property
    def finish_sync(self) -> int | None:
        if len(self.ticks) < 2:
            return None
        lasts = [last for _, last in self.ticks.values()]
        return max(lasts) - min(lasts)


def analyse_capture(verb: str, line: str, duration: float, ok_read_ns: int,
                    sent_ns: int | None, tick_ns: int | None, cap: Capture,
                    plan_arms: Sequence[str], nodes_of: Callable[[str], frozenset[int]],
                    fk: Callable[[np.ndarray, str], tuple[np.ndarray, np.ndarray]] | None,
                    unit: float) -> MotionResult:
    """A :class:`MotionResult` from one motion's capture; MeasurementError if it did not move.

    ``fk`` None: no relative pose (one-arm motions).
    """
    ticks: dict[str, tuple[int, int]] = {}
    first_ns: int | None = None
    for arm in plan_arms:
        mt = moving_ticks(cap.changes, nodes_of(arm))
        if mt is None:
            raise MeasurementError(f"{line}: no moving setpoint of arm {arm} on the bus")
        ticks[arm] = (mt[0], mt[1])
        first_ns = mt[2] if first_ns is None else min(first_ns, mt[2])
    assert first_ns is not None
    pose = angle = None
    sets = 0
    if fk is not None and len(plan_arms) == 2:
        pose, angle, sets = relative_pose_errors(cap.actuals, fk,
                                                 (plan_arms[0], plan_arms[1]), unit)
    return MotionResult(verb, line, duration, ok_read_ns, sent_ns, first_ns, tick_ns,
                        ticks, pose, angle, sets or len(cap.actuals), cap.incomplete_sets)


def move_lines(home_xyz: Sequence[float], arm: str = MOVE_ARM,
               offset: Sequence[float] = MOVE_OFFSET) -> tuple[str, str]:
    """``MOVE`` there (home + offset) and back (home) for ``arm``, positions in m."""
    there = [h + o for h, o in zip(home_xyz, offset, strict=True)]
    fmt = " ".join
    return (f"MOVE arm={arm} " + fmt(f"{v:.6f}" for v in there),
            f"MOVE arm={arm} " + fmt(f"{v:.6f}" for v in home_xyz))
