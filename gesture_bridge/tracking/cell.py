"""The work cell: sensor → G and robot base → G transforms, named work surfaces, ray hits.

The pointing paper (../shared/papers/pointing-gestures-linear-hri.md, §5–6) does all of
its geometry in one global frame G (right-handed, metres here, +z up, the table is
the plane z = 0). A :class:`Cell` holds

- ``sensors``: ``T_G_sensor`` per sensor frame id (the paper's eq. 1, ``T_LG`` for
  the Leap): ``p_G = R · p_sensor + t``;
- ``robots``: ``T_G_base`` per robot (eq. 9, ``T_RG``): ``p_G = R · p_base + t``, so
  ``p_base = Rᵀ · (p_G − t)``;
- ``surfaces``: named planes a person may point at, each with bounds
  (:class:`Surface`); ``markers``: named points (the paper's targets).

Ray–plane intersection (eq. 4–8, generalized to any plane). The half-line
``p(s) = o + s·v̂``, ``s ≥ 0`` (eq. 4; ``o`` the ray origin, ``v̂`` unit) meets the
plane ``n · (p − p₀) = 0`` at

    s* = n · (p₀ − o) / (n · v̂)

For the table ``z = h`` (n = e_z) this is the paper's eq. 6, ``s* = (h − z₀)/v̂₃``
(h = 0 in the paper), and eq. 7 gives ``I = o + s*·v̂``; for the wall ``y = d``
(eq. 8, n = e_y) ``s* = (d − y₀)/v̂₂``. There is no hit when the ray is parallel to
the plane (``|n · v̂| < PARALLEL_COS``), when ``s* ≤ 0`` (the plane is behind the
hand), or when ``I`` is outside the surface's bounds. :func:`nearest_hit` takes the
valid hit with the smallest ``s*``: the first surface the finger's line reaches.

Cell YAML (strict; every error is ``file:line: what``, all of them at once)::

    cell: cocohrip
    description: ...
    units: mm                      # lengths in the file: m (default) or mm
    sensors:                       # T_G_sensor; unlisted sensors keep their default
      leap:
        rotation: {axis: x, angle: 0.707}     # rad; or degrees: 40.5; or a 3x3 list;
        translation: [670, 15, 11]            # or a list of {axis, angle} composed in order
      # kinect: {matrix: [[...], [...], [...], [0, 0, 0, 1]]}   # a 4x4, translation in units
    robots:                        # T_G_base
      baxter: {rotation: {axis: z, degrees: 180}, translation: [1300, 850, 250]}
    default_robot: baxter          # optional when there is one robot
    surfaces:
      table: {horizontal: 0, bounds: {x: [200, 1100], y: [100, 850]}}
      wall: {vertical: 900, bounds: {x: [200, 1100], z: [0, 600]}, standoff: 100,
             approach: 0}
      ramp: {point: [0, 0, 0], normal: [0, -1, 1], bounds: {u: [-200, 200], v: [0, 300]}}
    markers:
      H1: {at: [470, 300, 0], surface: table}

``horizontal: h`` is the plane z = h (bounds over x, y), ``vertical: d`` the plane
y = d (bounds over x, z); any other plane is ``point`` + ``normal`` with bounds
either over G axes (``x``/``y``/``z``, a box) or in-plane (``u``/``v``: ``u`` is the
horizontal in-plane axis ``e_z × n`` normalized, or ``e_x`` projected when the
plane is horizontal; ``v = n × u``, both through ``point``). ``standoff`` (length):
how far in front of the surface, along its normal toward the person, the robot
target is put (a wall is touched, not entered); ``approach`` (length, optional):
the approach distance the MOVE uses on this surface (None: the caller's default).
Rotations must be proper (orthonormal, det +1): the paper's eq. 9 as printed has a
zero first column and is refused; see ``vocabularies/cells/cocohrip.yaml``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

import located_yaml
from gesture_bridge.errors import GestureBridgeError
from located_yaml import Node

from .calibration import DEFAULT_TRANSFORMS, CalibrationError, SensorCalibration, validate_rigid

__all__ = [
    "PARALLEL_COS", "Cell", "CellError", "Hit", "Marker", "Surface",
    "axis_rotation", "intersect", "nearest_hit",
]

PARALLEL_COS = 1e-6
"""A ray with |n · v̂| below this (within ~0.00006° of the plane) is parallel to it."""

SurfaceKind = Literal["horizontal", "vertical", "plane"]


class CellError(GestureBridgeError, ValueError):
    """A malformed cell file or an impossible cell; ``errors`` holds ``file:line: message``."""

    def __init__(self, errors: Iterable[str] | str) -> None:
        self.errors = [errors] if isinstance(errors, str) else list(errors)
        super().__init__("\n".join(self.errors))


# --- geometry ------------------------------------------------------------------------

def _vec3(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be 3 finite numbers, got {v!r}")
    return a


def _unit3(v: Any, what: str) -> np.ndarray:
    a = _vec3(v, what)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise ValueError(f"{what} is a zero vector")
    return a / n


def axis_rotation(axis: str | Iterable[float], angle: float) -> np.ndarray:
    """3×3 rotation by ``angle`` (rad, right-hand rule) about ``axis`` (``x``/``y``/``z`` or a
    vector): Rodrigues' formula R = I + sin θ K + (1 − cos θ) K², K the cross-product matrix
    of the unit axis. ``axis="x"`` gives the paper's eq. 1 rotation block."""
    if isinstance(axis, str):
        if axis not in ("x", "y", "z"):
            raise ValueError(f"axis must be x, y, z or a vector, got {axis!r}")
        k = np.eye(3)["xyz".index(axis)]
    else:
        k = _unit3(list(axis), "axis")
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def _in_plane_axes(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) orthonormal in-plane axes: u = unit(e_z × n) (horizontal), or e_x projected for
    a horizontal plane; v = n × u."""
    u = np.cross([0.0, 0.0, 1.0], normal)
    if np.linalg.norm(u) < 1e-9:
        u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    u = u / np.linalg.norm(u)
    return u, np.cross(normal, u)


Range = tuple[float, float]
_FREE: Range = (-math.inf, math.inf)


@dataclass(frozen=True, eq=False)
class Surface:
    """A bounded plane in G: ``n · (p − point) = 0``, metres.

    Bounds: a box in G (``box_lo`` ≤ p ≤ ``box_hi`` per axis, ±inf for free axes)
    and/or an in-plane rectangle (``u_range`` × ``v_range`` of the coordinates
    ``u · (p − point)`` and ``v · (p − point)``). A point on the plane is inside when
    it is inside both (bounds are closed; a 1e-9 m tolerance absorbs rounding).
    """

    name: str
    kind: SurfaceKind
    point: np.ndarray
    """A point of the plane, G, m."""
    normal: np.ndarray
    """Unit normal, G (the sign does not matter for hits)."""
    box_lo: np.ndarray = field(default_factory=lambda: np.full(3, -math.inf))
    box_hi: np.ndarray = field(default_factory=lambda: np.full(3, math.inf))
    u_range: Range = _FREE
    v_range: Range = _FREE
    standoff: float = 0.0
    """Robot targets are put this far (m) in front of the surface, toward the person."""
    approach: float | None = None
    """Approach distance (m) for MOVEs onto this surface; None: the caller's default."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vec3(self.point, f"surface {self.name}: point"))
        object.__setattr__(self, "normal", _unit3(self.normal, f"surface {self.name}: normal"))
        object.__setattr__(self, "box_lo", np.asarray(self.box_lo, dtype=float).copy())
        object.__setattr__(self, "box_hi", np.asarray(self.box_hi, dtype=float).copy())
        if np.any(self.box_lo > self.box_hi):
            raise ValueError(f"surface {self.name}: empty bounds (low > high)")
        for what, (lo, hi) in (("u", self.u_range), ("v", self.v_range)):
            if lo > hi:
                raise ValueError(f"surface {self.name}: empty {what} bounds [{lo}, {hi}]")
        if not (math.isfinite(self.standoff) and self.standoff >= 0.0):
            raise ValueError(f"surface {self.name}: standoff must be >= 0 m")
        if self.approach is not None and not (math.isfinite(self.approach)
                                              and self.approach >= 0.0):
            raise ValueError(f"surface {self.name}: approach must be >= 0 m")
        u, v = _in_plane_axes(self.normal)
        object.__setattr__(self, "_u", u)
        object.__setattr__(self, "_v", v)

    # -- constructors

    @classmethod
    def horizontal(cls, name: str, h: float, *, x: Range = _FREE, y: Range = _FREE,
                   standoff: float = 0.0, approach: float | None = None) -> Surface:
        """The plane z = ``h`` (m; the paper's π, eq. 5, with h = 0), bounded over x and y."""
        return cls(name, "horizontal", np.array([0.0, 0.0, h]), np.array([0.0, 0.0, 1.0]),
                   box_lo=np.array([x[0], y[0], -math.inf]),
                   box_hi=np.array([x[1], y[1], math.inf]), standoff=standoff,
                   approach=approach)

    @classmethod
    def vertical(cls, name: str, d: float, *, x: Range = _FREE, z: Range = _FREE,
                 standoff: float = 0.0, approach: float | None = None) -> Surface:
        """The plane y = ``d`` (m; the paper's ω, eq. 8), bounded over x and z."""
        return cls(name, "vertical", np.array([0.0, d, 0.0]), np.array([0.0, 1.0, 0.0]),
                   box_lo=np.array([x[0], -math.inf, z[0]]),
                   box_hi=np.array([x[1], math.inf, z[1]]), standoff=standoff,
                   approach=approach)

    @classmethod
    def plane(cls, name: str, point: Iterable[float], normal: Iterable[float], *,
              u: Range = _FREE, v: Range = _FREE, x: Range = _FREE, y: Range = _FREE,
              z: Range = _FREE, standoff: float = 0.0,
              approach: float | None = None) -> Surface:
        """Any plane through ``point`` with ``normal``, bounded in-plane (u, v) and/or by a box."""
        return cls(name, "plane", np.asarray(list(point), dtype=float),
                   np.asarray(list(normal), dtype=float),
                   box_lo=np.array([x[0], y[0], z[0]]), box_hi=np.array([x[1], y[1], z[1]]),
                   u_range=u, v_range=v, standoff=standoff, approach=approach)

    # -- queries

    @property
    def u_axis(self) -> np.ndarray:
        """In-plane unit axis u (see the module docstring)."""
        return self._u  # type: ignore[attr-defined]

    @property
    def v_axis(self) -> np.ndarray:
        """In-plane unit axis v = n × u."""
        return self._v  # type: ignore[attr-defined]

    @property
    def is_horizontal(self) -> bool:
        """The normal is vertical (within 1e-9): an approach from above is along the normal."""
        return abs(abs(float(self.normal[2])) - 1.0) < 1e-9

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether point ``p`` (G, m, assumed on the plane) is within the bounds."""
        if np.any(p < self.box_lo - tol) or np.any(p > self.box_hi + tol):
            return False
        if self.u_range != _FREE or self.v_range != _FREE:
            d = p - self.point
            cu, cv = float(d @ self.u_axis), float(d @ self.v_axis)
            if not (self.u_range[0] - tol <= cu <= self.u_range[1] + tol):
                return False
            if not (self.v_range[0] - tol <= cv <= self.v_range[1] + tol):
                return False
        return True

    def distance_to(self, p: np.ndarray) -> float:
        """Signed distance of ``p`` from the plane along the normal, m."""
        return float(self.normal @ (np.asarray(p, dtype=float) - self.point))


@dataclass(frozen=True, eq=False)
class Hit:
    """Where a pointing ray meets a surface."""

    surface: str
    point_G: np.ndarray
    """Intersection, G, m."""
    distance: float
    """Along the ray from its origin, m (the ray parameter s* for a unit direction)."""
    normal_G: np.ndarray
    """Unit surface normal at the hit, oriented toward the ray origin (toward the person)."""
    point_base: np.ndarray | None = None
    """The intersection in the robot's base frame, m (filled by :class:`Cell`)."""
    robot: str | None = None


def intersect(origin: np.ndarray, direction: np.ndarray, surface: Surface) -> Hit | None:
    """Hit of the half-line ``origin + s·v̂`` (s > 0) on ``surface``, or None (eq. 5–8).

    ``origin`` in G (m), ``direction`` any non-zero vector in G (normalized here).
    None when the ray is parallel to the plane, the plane is behind the origin, or
    the intersection is outside the surface's bounds. Raises ValueError for a zero
    or non-finite direction.
    """
    o = np.asarray(origin, dtype=float)
    v = _unit3(direction, "direction")
    n = surface.normal
    denom = float(n @ v)
    if abs(denom) < PARALLEL_COS:
        return None
    s = float(n @ (surface.point - o)) / denom
    if not s > 0.0:
        return None
    p = o + s * v
    if not surface.contains(p):
        return None
    toward = -n if denom > 0.0 else n
    return Hit(surface=surface.name, point_G=p, distance=s, normal_G=toward)


def nearest_hit(origin: np.ndarray, direction: np.ndarray,
                surfaces: Iterable[Surface] | Mapping[str, Surface]) -> Hit | None:
    """The valid hit nearest the origin along the ray among ``surfaces``, or None."""
    items = surfaces.values() if isinstance(surfaces, Mapping) else surfaces
    best: Hit | None = None
    for surf in items:
        h = intersect(origin, direction, surf)
        if h is not None and (best is None or h.distance < best.distance):
            best = h
    return best


@dataclass(frozen=True, eq=False)
class Marker:
    """A named target point (the paper's markers), G, m."""

    name: str
    point_G: np.ndarray
    surface: str | None = None


# --- the calibration -------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Cell:
    """Sensor and robot placements in G, the work surfaces and the markers of one cell."""

    name: str
    sensors: Mapping[str, np.ndarray]
    """``T_G_sensor`` (4×4) per sensor frame id, as given in the file (no defaults)."""
    robots: Mapping[str, np.ndarray]
    """``T_G_base`` (4×4) per robot name."""
    surfaces: Mapping[str, Surface]
    markers: Mapping[str, Marker] = field(default_factory=dict)
    default_robot: str | None = None
    source: str = "<cell>"
    description: str = ""

    def __post_init__(self) -> None:
        sensors = {k: validate_rigid(m, where=f"{self.source}: sensor {k}")
                   for k, m in self.sensors.items()}
        robots = {k: validate_rigid(m, where=f"{self.source}: robot {k}")
                  for k, m in self.robots.items()}
        object.__setattr__(self, "sensors", MappingProxyType(sensors))
        object.__setattr__(self, "robots", MappingProxyType(robots))
        object.__setattr__(self, "surfaces", MappingProxyType(dict(self.surfaces)))
        object.__setattr__(self, "markers", MappingProxyType(dict(self.markers)))
        if self.default_robot is None and len(robots) == 1:
            object.__setattr__(self, "default_robot", next(iter(robots)))
        if self.default_robot is not None and self.default_robot not in robots:
            raise CellError(f"{self.source}: default_robot {self.default_robot!r} is not "
                            f"among the robots ({', '.join(robots) or 'none'})")

    @classmethod
    def from_yaml(cls, path: str | Path) -> Cell:
        """Load a cell file (see the module docstring). Raises CellError (or OSError)."""
        p = Path(path)
        try:
            text = located_yaml.read_text(p)
        except located_yaml.LocatedError as e:
            raise CellError([str(q) for q in e.problems]) from None
        return parse_cell(text, str(p))

    # -- transforms

    def robot_transform(self, robot: str | None = None) -> np.ndarray:
        """``T_G_base`` of ``robot`` (None: the default robot). Raises CellError if unknown."""
        name = robot if robot is not None else self.default_robot
        if name is None:
            raise CellError(f"{self.source}: no robot given and no default_robot "
                            f"(robots: {', '.join(self.robots) or 'none'})")
        try:
            return self.robots[name]
        except KeyError:
            raise CellError(f"{self.source}: unknown robot {name!r} "
                            f"(robots: {', '.join(self.robots) or 'none'})") from None

    def to_base(self, p_G: np.ndarray, robot: str | None = None) -> np.ndarray:
        """A point from G to ``robot``'s base frame: p_base = Rᵀ (p_G − t) (inverse of eq. 9)."""
        m = self.robot_transform(robot)
        return m[:3, :3].T @ (np.asarray(p_G, dtype=float) - m[:3, 3])

    def from_base(self, p_base: np.ndarray, robot: str | None = None) -> np.ndarray:
        """A point from ``robot``'s base frame to G: p_G = R p_base + t (eq. 9)."""
        m = self.robot_transform(robot)
        return m[:3, :3] @ np.asarray(p_base, dtype=float) + m[:3, 3]

    def vector_to_base(self, v_G: np.ndarray, robot: str | None = None) -> np.ndarray:
        """A direction from G to the base frame: Rᵀ v."""
        return self.robot_transform(robot)[:3, :3].T @ np.asarray(v_G, dtype=float)

    def calibration(self) -> SensorCalibration:
        """The sensor transforms as a
        :class:`~gesture_bridge.tracking.calibration.SensorCalibration` (the defaults of
        sensors this cell does not list kept), for sources and the filter."""
        merged = {k: v.copy() for k, v in DEFAULT_TRANSFORMS.items()}
        merged.update({k: np.array(v) for k, v in self.sensors.items()})
        return SensorCalibration(merged)

    # -- hits

    def hit(self, origin: np.ndarray, direction: np.ndarray, robot: str | None = None,
            surfaces: Iterable[str] | None = None) -> Hit | None:
        """:func:`nearest_hit` over this cell's surfaces (or the named ones), with
        ``point_base`` filled in for ``robot`` (None: the default robot, if any)."""
        pool = self.surfaces.values() if surfaces is None else [self.surfaces[s] for s in surfaces]
        h = nearest_hit(origin, direction, pool)
        if h is None:
            return None
        name = robot if robot is not None else self.default_robot
        if name is None:
            return h
        return Hit(h.surface, h.point_G, h.distance, h.normal_G,
                   point_base=self.to_base(h.point_G, name), robot=name)


# --- the YAML loader -----------------------------------------------------------------------

_TOP = ("cell", "description", "units", "sensors", "robots", "default_robot", "surfaces",
        "markers")
_UNITS = {"m": 1.0, "mm": 1e-3}
_XFORM_KEYS = ("matrix", "rotation", "translation")
_SURF_KINDS = ("horizontal", "vertical", "point")
_SURF_KEYS = ("horizontal", "vertical", "point", "normal", "bounds", "standoff", "approach",
              "description")
_TWICE = "{key!r} given twice in {what}"


def parse_cell(text: str, filename: str = "<cell>") -> Cell:
    """Parse and validate a cell YAML text; ``filename`` names it in messages."""
    try:
        doc = located_yaml.parse(text, filename)
        if doc.root is None:
            raise CellError(f"{filename}:1: empty cell file")
        return doc.run(_cell, doc.root, filename)
    except located_yaml.LocatedError as e:
        raise CellError([str(p) for p in e.problems]) from None


def _cell(root: Node, filename: str) -> Cell:
    doc = root.doc
    top = root.fields("the cell file", optional=_TOP)
    scale = doc.attempt(_units, top["units"]) if "units" in top else None
    scale = scale if scale is not None else 1.0
    name = "cell"
    if "cell" in top:
        name = doc.attempt(_text, top["cell"], "cell must be a name", empty=False) or name
    description = ""
    if "description" in top:
        description = doc.attempt(_text, top["description"], "description must be text") or ""
    sensors: dict[str, np.ndarray] = {}
    if "sensors" in top:
        sensors = doc.attempt(_transforms, top["sensors"], "sensors", scale) or {}
        if "G" in sensors:
            top["sensors"].report("'G' is the cell frame itself, not a sensor", key="G")
    robots: dict[str, np.ndarray] = {}
    if "robots" in top:
        robots = doc.attempt(_transforms, top["robots"], "robots", scale) or {}
    default_robot = None
    if "default_robot" in top:
        default_robot = doc.attempt(_default_robot, top["default_robot"], robots)
    if "surfaces" not in top:
        root.report("missing key 'surfaces' (the planes a person may point at)")
        surfaces: dict[str, Surface] = {}
    else:
        surfaces = doc.attempt(_surfaces, top["surfaces"], scale) or {}
    markers: dict[str, Marker] = {}
    if "markers" in top:
        markers = doc.attempt(_markers, top["markers"], scale, surfaces) or {}
    if doc.problems:
        raise located_yaml.LocatedError(doc.problems)
    return Cell(
        name=name, sensors=sensors, robots=robots, surfaces=surfaces, markers=markers,
        default_robot=default_robot, source=filename, description=description)


def _text(node: Node, message: str, *, empty: bool = True) -> str:
    v = node.value() if node.is_scalar else None
    if not isinstance(v, str) or (not empty and not v):
        raise node.error(message)
    return v


def _units(node: Node) -> float:
    u = node.value("units") if node.is_scalar else None
    if u not in _UNITS:
        raise node.error(f"units must be m or mm, got {u!r}")
    return _UNITS[u]


def _default_robot(node: Node, robots: Mapping[str, np.ndarray]) -> str:
    v = node.value("default_robot") if node.is_scalar else None
    if v not in robots:
        raise node.error(f"default_robot {v!r} is not one of the robots "
                         f"({', '.join(robots) or 'none'})")
    return v


def _numbers(node: Node, what: str, n: int) -> list[float]:
    items = node.sequence(what) if node.is_sequence else []
    if len(items) != n:
        raise node.error(f"{what} must be a list of {n} numbers")
    return [item.number(what) for item in items]


def _matrix(node: Node, what: str, n: int) -> np.ndarray:
    rows = node.sequence(what) if node.is_sequence else []
    if len(rows) != n:
        raise node.error(f"{what} must be a {n}x{n} matrix (a list of {n} rows)")
    return np.array([_numbers(r, f"{what} row", n) for r in rows], dtype=float)


def _transforms(node: Node, what: str, scale: float) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, vnode in node.mapping(what, duplicate=_TWICE).items():
        m = node.doc.attempt(_transform, vnode, f"{what}.{name}", scale)
        if m is not None:
            out[name] = m
    return out


def _transform(node: Node, what: str, scale: float) -> np.ndarray | None:
    doc = node.doc
    m = node.fields(what, optional=_XFORM_KEYS)
    if not m:
        raise node.error(f"{what} needs 'matrix' or 'rotation'/'translation'")
    if "matrix" in m:
        if "rotation" in m or "translation" in m:
            raise node.error(f"{what}: give either 'matrix' or 'rotation'/'translation'",
                             key="matrix")
        mat = _matrix(m["matrix"], f"{what}.matrix", 4)
        mat[:3, 3] *= scale
        where_node = m["matrix"]
    else:
        n_err = len(doc.problems)
        rot = doc.attempt(_rotation, m["rotation"], f"{what}.rotation") if "rotation" in m \
            else np.eye(3)
        t = np.zeros(3)
        if "translation" in m:
            tv = doc.attempt(_numbers, m["translation"], f"{what}.translation", 3)
            t = np.array(tv) * scale if tv is not None else t
        if rot is None or len(doc.problems) > n_err:
            return None
        mat = np.eye(4)
        mat[:3, :3], mat[:3, 3] = rot, t
        where_node = m["rotation"] if "rotation" in m else node
    try:
        return validate_rigid(mat, where=what)
    except CalibrationError as e:
        raise where_node.error(str(e)) from None


def _rotation(node: Node, what: str) -> np.ndarray:
    if node.is_sequence:
        items = node.sequence(what)
        if items and items[0].is_sequence:
            return _matrix(node, what, 3)
        out = np.eye(3)
        for item in items:
            out = out @ _rotation(item, what)
        return out
    m = node.fields(what, optional=("axis", "angle", "degrees"))
    if "axis" not in m or ("angle" in m) == ("degrees" in m):
        raise node.error(f"{what} needs 'axis' and one of 'angle' (rad) or 'degrees'")
    anode = m["axis"]
    axis: Any
    if anode.is_sequence:
        axis = _numbers(anode, f"{what}.axis", 3)
        if math.sqrt(sum(a * a for a in axis)) < 1e-12:
            raise anode.error(f"{what}.axis is a zero vector")
    else:
        axis = anode.value(f"{what}.axis") if anode.is_scalar else None
        if axis not in ("x", "y", "z"):
            raise anode.error(f"{what}.axis must be x, y, z or [ax, ay, az], got {axis!r}")
    key = "angle" if "angle" in m else "degrees"
    a = m[key].number(f"{what}.{key}")
    return axis_rotation(axis, a if key == "angle" else math.radians(a))


def _range(node: Node, what: str, scale: float) -> Range:
    vals = _numbers(node, what, 2)
    lo, hi = vals[0] * scale, vals[1] * scale
    if lo > hi:
        raise node.error(f"{what} [{vals[0]:g}, {vals[1]:g}] is empty (low > high)")
    return lo, hi


def _length(node: Node, what: str, scale: float) -> float:
    v = node.number(what)
    if v < 0.0:
        raise node.error(f"{what} must be >= 0, got {v:g}")
    return v * scale


def _surfaces(node: Node, scale: float) -> dict[str, Surface]:
    out: dict[str, Surface] = {}
    items = node.mapping("surfaces", duplicate=_TWICE)
    if not items:
        node.report("no surfaces defined")
    for name, vnode in items.items():
        s = node.doc.attempt(_surface, node, name, vnode, scale)
        if s is not None:
            out[name] = s
    return out


def _surface(parent: Node, name: str, vnode: Node, scale: float) -> Surface | None:
    doc = parent.doc
    what = f"surface {name!r}"
    m = vnode.fields(what, optional=_SURF_KEYS)
    kinds = [k for k in _SURF_KINDS if k in m]
    if len(kinds) != 1:
        raise parent.error(f"{what} needs exactly one of horizontal: h, vertical: d, or "
                           f"point + normal (got {', '.join(kinds) or 'none'})", key=name)
    kind = kinds[0]
    n_err = len(doc.problems)
    allowed_bounds = {"horizontal": ("x", "y"), "vertical": ("x", "z"),
                      "point": ("x", "y", "z", "u", "v")}[kind]
    bounds: dict[str, Range] = {}
    if "bounds" in m:
        bm = doc.attempt(m["bounds"].fields, f"{what} bounds", optional=allowed_bounds) or {}
        for axis, bnode in bm.items():
            rng = doc.attempt(_range, bnode, f"{what} bounds.{axis}", scale)
            if rng is not None:
                bounds[axis] = rng
    standoff = 0.0
    if "standoff" in m:
        standoff = doc.attempt(_length, m["standoff"], f"{what} standoff", scale) or 0.0
    approach = None
    if "approach" in m:
        approach = doc.attempt(_length, m["approach"], f"{what} approach", scale)
    if kind == "point" and "normal" not in m:
        raise parent.error(f"{what}: a plane by point needs a normal", key=name)
    if kind != "point" and "normal" in m:
        raise vnode.error(f"{what}: normal is only for a plane given by point", key="normal")
    try:
        if kind == "horizontal":
            h = m["horizontal"].number(f"{what} horizontal (the height h of z = h)")
            if len(doc.problems) > n_err:
                return None
            return Surface.horizontal(name, h * scale, standoff=standoff, approach=approach,
                                      **bounds)  # type: ignore[arg-type]
        if kind == "vertical":
            d = m["vertical"].number(f"{what} vertical (the distance d of y = d)")
            if len(doc.problems) > n_err:
                return None
            return Surface.vertical(name, d * scale, standoff=standoff, approach=approach,
                                    **bounds)  # type: ignore[arg-type]
        p = doc.attempt(_numbers, m["point"], f"{what} point", 3)
        nrm = doc.attempt(_numbers, m["normal"], f"{what} normal", 3)
        if p is None or nrm is None or len(doc.problems) > n_err:
            return None
        if math.sqrt(sum(c * c for c in nrm)) < 1e-12:
            raise m["normal"].error(f"{what}: normal is a zero vector")
        return Surface.plane(name, [c * scale for c in p], nrm, standoff=standoff,
                             approach=approach, **bounds)  # type: ignore[arg-type]
    except ValueError as e:
        if isinstance(e, located_yaml.LocatedError):
            raise
        raise parent.error(str(e), key=name) from None


def _markers(node: Node, scale: float, surfaces: Mapping[str, Surface]) -> dict[str, Marker]:
    out: dict[str, Marker] = {}
    for name, vnode in node.mapping("markers", duplicate=_TWICE).items():
        marker = node.doc.attempt(_marker, node, name, vnode, scale, surfaces)
        if marker is not None:
            out[name] = marker
    return out


def _marker(parent: Node, name: str, vnode: Node, scale: float,
            surfaces: Mapping[str, Surface]) -> Marker:
    m = vnode.fields(f"marker {name!r}", optional=("at", "surface", "description"))
    if "at" not in m:
        raise parent.error(f"marker {name!r} needs at: [x, y, z]", key=name)
    point = np.array(_numbers(m["at"], f"marker {name!r} at", 3)) * scale
    surf = None
    if "surface" in m:
        snode = m["surface"]
        surf = snode.value(f"marker {name!r} surface") if snode.is_scalar else None
        if surf not in surfaces:
            raise snode.error(f"marker {name!r}: unknown surface {surf!r} "
                              f"(surfaces: {', '.join(surfaces) or 'none'})")
        s = surfaces[surf]
        off = abs(s.distance_to(point))
        if off > 1e-6:
            raise m["at"].error(f"marker {name!r} is {off * 1000:.1f} mm off surface {surf!r}")
        if not s.contains(point):
            raise m["at"].error(f"marker {name!r} is outside the bounds of surface {surf!r}")
    return Marker(name, point, surf)
