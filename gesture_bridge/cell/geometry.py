"""Reach and point geometry in one sensor's own frame (pure numpy, no I/O).

The multi-robot paper (../shared/papers/multi-robot-selection-reaching.md,
§III.C and §III.E, Fig. 3-5) selects a robot by reaching towards it: the line
from the person's head through their hand meets a sphere centred on that
robot's Kinect. When several spheres are met, each robot scores the length of
the normal from its sensor's origin to the reach line and the smallest wins.
Every robot does this in its own sensor frame, with the sensor at the origin:
no shared frame, no localisation.

Reach line. We take the *half*-line from the head through the hand,
``p(t) = head + t·û``, ``û = (hand − head)/‖hand − head‖``, ``t ≥ 0``
(reading-notes §3.3): a robot behind the person is never chosen. The point of
it closest to the sensor origin ``o = 0`` is at ``t* = −head·û``; its distance
is ``d = ‖head + t*·û‖``. :func:`reach_score` is ``d`` when ``t* ≥ 0`` and
``d ≤ radius``, otherwise None.

Default radius. The paper does not give it, but its two geometries pin it:
robots ~2 m apart at the user have spheres that "barely overlap" (trials 1-10),
so ``2r ≈ 2 m``, ``r ≈ 1.0 m`` (:data:`DEFAULT_REACH_RADIUS`). The close
geometry (trials 11*-20*) has the spheres "overlapping by around 50 %"; we read
that as half of one sphere's volume shared, which for two spheres of radius
``r`` whose centres are ``d`` apart is
``V∩/V = (4r + d)(2r − d)² / (16 r³)`` (:func:`sphere_overlap_fraction`),
0.5 at ``d ≈ 0.69 r`` (:func:`centre_distance_for_overlap`): 0.69 m with the
default radius, about as close as two Pioneers can stand. (Half the diameter
shared along the line of centres would put them 1.0 m apart, an easier case.)

Pointing. The paper classifies the elbow → hand line by its angle α to the
sensor's x axis (|α| < 40°, towards one side or the other) with the angles β,
γ to the y and z axes both in 50°-130°. In Kinect v2 camera space (+Y up, +Z
away from the sensor, +X to the sensor's left) a person facing the sensor has
their left on −X (tests/data/kinect_v2: ShoulderLeft.x < ShoulderRight.x), so
"pointing left" is the elbow → hand direction within ``max_angle`` of
:data:`USER_LEFT` = (−1, 0, 0). The β and γ conditions follow from |α| < 40°
(``cos²β + cos²γ = sin²α``), but :func:`point_side` checks them anyway so the
rule reads as the paper's.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DEFAULT_POINT_ANGLE",
    "DEFAULT_REACH_RADIUS",
    "MIN_SEGMENT",
    "USER_LEFT",
    "Side",
    "axis_angles",
    "centre_distance_for_overlap",
    "closest_approach",
    "point_side",
    "reach_score",
    "sphere_overlap_fraction",
]

DEFAULT_REACH_RADIUS = 1.0
"""Reach sphere radius (m): robots 2 m apart whose spheres barely overlap (module docstring)."""
DEFAULT_POINT_ANGLE = math.radians(40.0)
"""Pointing cone half-angle (rad) about the side axis: the paper's −40° < α < 40°."""
MIN_SEGMENT = 0.02
"""Two joints closer than this (m) define no direction (a Kinect's joint noise is ~1 cm)."""
USER_LEFT = np.array([-1.0, 0.0, 0.0])
"""The left of a person facing a Kinect v2, in its camera space (unit vector)."""

Side = Literal["left", "right"]


def _point(p: ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {a.shape}")
    return a


def closest_approach(origin: ArrayLike, through: ArrayLike,
                     point: ArrayLike = (0.0, 0.0, 0.0)) -> tuple[float, float] | None:
    """``(t*, d)`` of the line ``origin + t·û`` (``û`` towards ``through``) nearest ``point``.

    ``t*`` is in metres along ``û`` from ``origin`` (negative: ``point`` is behind
    ``origin``); ``d`` is the perpendicular distance (m). None when a point is not
    finite or ``origin`` and ``through`` are closer than :data:`MIN_SEGMENT`.
    """
    ox, oy, oz = (float(c) for c in origin)
    hx, hy, hz = (float(c) for c in through)
    px, py, pz = (float(c) for c in point)
    vx, vy, vz = hx - ox, hy - oy, hz - oz
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not (math.isfinite(n) and math.isfinite(px + py + pz) and n >= MIN_SEGMENT):
        return None
    ux, uy, uz = vx / n, vy / n, vz / n
    wx, wy, wz = px - ox, py - oy, pz - oz
    t = wx * ux + wy * uy + wz * uz
    dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
    return t, math.sqrt(dx * dx + dy * dy + dz * dz)


def reach_score(head: ArrayLike, hand: ArrayLike,
                radius: float = DEFAULT_REACH_RADIUS) -> float | None:
    """The reach score of one sensor (m): distance from its origin to the head → hand half-line.

    ``head`` and ``hand`` are in the sensor's own frame (sensor at the origin),
    metres. None when the sensor is behind the person (the closest point of the
    line lies behind the head, ``t* < 0``), when the distance exceeds ``radius``
    (the half-line misses the sphere), or when the joints define no line. Smaller
    is better; the election takes the smallest.
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0 m, got {radius}")
    ca = closest_approach(head, hand)
    if ca is None:
        return None
    t, d = ca
    if t < 0.0 or d > radius:
        return None
    return d


def axis_angles(direction: ArrayLike) -> tuple[float, float, float] | None:
    """Angles (α, β, γ) in radians, 0..π, between ``direction`` and the x, y, z axes."""
    v = _point(direction, "direction")
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n == 0.0:
        return None
    c = np.clip(v / n, -1.0, 1.0)
    a, b, g = (math.acos(float(x)) for x in c)
    return a, b, g


def point_side(elbow: ArrayLike, hand: ArrayLike, max_angle: float = DEFAULT_POINT_ANGLE,
               left: ArrayLike = USER_LEFT) -> Side | None:
    """``"left"``/``"right"`` when elbow → hand lies within ``max_angle`` of that side, else None.

    ``left`` is the person's left in the sensor frame (a unit vector; the default is a
    Kinect v2 facing the person). The paper's rule with its x axis along ``left``:
    ``α < max_angle`` (left) or ``180° − α < max_angle`` (right), α the angle between
    elbow → hand and ``left``. Its second condition, the angles β, γ to the two other
    axes within ``90° ± max_angle`` (50°-130° for 40°), follows from the first
    (``cos²β + cos²γ = sin²α < sin² max_angle``), so it is not evaluated
    (tests/test_reach.py checks the two agree). None when a joint is not finite or the
    two are closer than :data:`MIN_SEGMENT`.
    """
    if not 0 < max_angle < math.pi / 2:
        raise ValueError(f"max_angle must be in (0, 90°), got {math.degrees(max_angle):.1f}°")
    ex, ey, ez = (float(c) for c in elbow)
    hx, hy, hz = (float(c) for c in hand)
    lx, ly, lz = (float(c) for c in left)
    vx, vy, vz = hx - ex, hy - ey, hz - ez
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    if not (math.isfinite(n) and n >= MIN_SEGMENT and ln > 0.0):
        return None
    c = (vx * lx + vy * ly + vz * lz) / (n * ln)
    edge = math.cos(max_angle)
    if c > edge:
        return "left"
    if c < -edge:
        return "right"
    return None


def sphere_overlap_fraction(radius: float, distance: float) -> float:
    """Fraction of one sphere's volume shared by two of ``radius`` (m) ``distance`` (m) apart.

    ``V∩/V = (4r + d)(2r − d)² / (16 r³)`` for ``0 ≤ d ≤ 2r``; 1 at ``d = 0``, 0 beyond ``2r``.
    """
    r, d = float(radius), float(distance)
    if r <= 0 or d < 0:
        raise ValueError(f"need radius > 0 and distance >= 0, got {r}, {d}")
    if d >= 2 * r:
        return 0.0
    return (4 * r + d) * (2 * r - d) ** 2 / (16 * r ** 3)


def centre_distance_for_overlap(radius: float, fraction: float) -> float:
    """Centre distance (m) at which two spheres of ``radius`` share ``fraction`` of their volume."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must be in [0, 1], got {fraction}")
    lo, hi = 0.0, 2.0 * radius
    for _ in range(60):  # bisection: the fraction falls monotonically with d
        mid = 0.5 * (lo + hi)
        if sphere_overlap_fraction(radius, mid) > fraction:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
