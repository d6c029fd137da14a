"""The work cell: ray–plane intersection maths (eq. 5–8) and the strict cell YAML."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.tracking.cell import (
    Cell,
    CellError,
    Surface,
    axis_rotation,
    intersect,
    nearest_hit,
)
from gesture_bridge.tracking.cell import parse_cell as parse

REPO = Path(__file__).resolve().parents[1]
COCOHRIP = REPO / "vocabularies" / "cells" / "cocohrip.yaml"

TABLE = Surface.horizontal("table", 0.0, x=(0.0, 1.0), y=(0.0, 1.0))
WALL = Surface.vertical("wall", 1.0, x=(-1.0, 2.0), z=(0.0, 1.0))


# --- intersections, hand-computed ---------------------------------------------------

def test_a_ray_down_onto_the_table_hits_where_eq_7_says():
    # o = (0.1, 0.2, 0.3), v = (0.2, 0.4, -0.6): s* = 0.3 / 0.6 = 0.5 in units of v
    hit = intersect(np.array([0.1, 0.2, 0.3]), np.array([0.2, 0.4, -0.6]), TABLE)
    assert hit is not None and hit.surface == "table"
    assert np.allclose(hit.point_G, [0.2, 0.4, 0.0], atol=1e-12)
    assert hit.distance == pytest.approx(0.5 * math.sqrt(0.04 + 0.16 + 0.36))
    assert np.allclose(hit.normal_G, [0.0, 0.0, 1.0])  # toward the hand, above the table


def test_a_ray_at_the_wall_hits_where_eq_8_says():
    # y = d = 1 from o = (0, 0, 0.2) along (0.5, 1, 0.1): s* = 1
    hit = intersect(np.array([0.0, 0.0, 0.2]), np.array([0.5, 1.0, 0.1]), WALL)
    assert hit is not None
    assert np.allclose(hit.point_G, [0.5, 1.0, 0.3], atol=1e-12)
    assert np.allclose(hit.normal_G, [0.0, -1.0, 0.0])  # the wall's face toward the person


def test_an_oblique_plane_is_hit_and_bounded_in_plane():
    # plane y + z = 1 through (0, 1, 0); u = -x, v = (0, -1, 1)/sqrt 2
    ramp = Surface.plane("ramp", [0.0, 1.0, 0.0], [0.0, 1.0, 1.0], u=(-1.0, 1.0), v=(0.0, 2.0))
    assert np.allclose(ramp.u_axis, [-1.0, 0.0, 0.0])
    assert np.allclose(ramp.v_axis, np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0))
    hit = intersect(np.zeros(3), np.array([0.0, 0.0, 1.0]), ramp)
    assert hit is not None and np.allclose(hit.point_G, [0.0, 0.0, 1.0])
    assert hit.distance == pytest.approx(1.0)
    # (0, 0, 1) is at v = sqrt 2 in the plane: outside v in [0, 1]
    narrow = Surface.plane("ramp", [0.0, 1.0, 0.0], [0.0, 1.0, 1.0], v=(0.0, 1.0))
    assert intersect(np.zeros(3), np.array([0.0, 0.0, 1.0]), narrow) is None


def test_a_ray_parallel_to_the_plane_has_no_hit():
    assert intersect(np.array([0.5, 0.5, 0.3]), np.array([1.0, 0.0, 0.0]), TABLE) is None
    assert intersect(np.array([0.0, 0.0, 0.3]), np.array([1.0, 0.0, 1e-8]), TABLE) is None


def test_a_plane_behind_the_hand_has_no_hit():
    assert intersect(np.array([0.5, 0.5, 0.3]), np.array([0.0, 0.0, 1.0]), TABLE) is None
    assert intersect(np.array([0.0, 0.5, 0.3]), np.array([0.0, -1.0, 0.0]), WALL) is None
    # a ray starting on the plane does not hit it (s* = 0 is not in front)
    assert intersect(np.array([0.5, 0.5, 0.0]), np.array([0.0, 0.0, -1.0]), TABLE) is None


def test_a_hit_outside_the_bounds_is_no_hit_and_the_bounds_are_closed():
    assert intersect(np.array([1.5, 0.5, 0.3]), np.array([0.0, 0.0, -1.0]), TABLE) is None
    edge = intersect(np.array([1.0, 1.0, 0.3]), np.array([0.0, 0.0, -1.0]), TABLE)
    assert edge is not None and np.allclose(edge.point_G, [1.0, 1.0, 0.0])


def test_nearest_hit_takes_the_first_surface_along_the_ray():
    # aimed down and forward: the table at s = 0.6 (y = 0.6), the wall further
    o, v = np.array([0.5, 0.0, 0.3]), np.array([0.0, 1.0, -0.5])
    assert nearest_hit(o, v, [WALL, TABLE]).surface == "table"
    # aimed up a little: only the wall
    up = nearest_hit(o, np.array([0.0, 1.0, 0.1]), {"table": TABLE, "wall": WALL})
    assert up.surface == "wall" and np.allclose(up.point_G, [0.5, 1.0, 0.4])
    # a table that ends before y = 0.6 lets the ray go on to the wall
    short = Surface.horizontal("short", 0.0, x=(0.0, 1.0), y=(0.0, 0.5))
    assert nearest_hit(o, v, [short, WALL]) is None  # the wall is hit below z = 0
    assert nearest_hit(o, np.array([0.0, 1.0, -0.2]), [short, WALL]).surface == "wall"


def test_intersect_matches_eq_6_and_7_on_random_rays():
    rng = np.random.default_rng(4)
    free = Surface.horizontal("pi", 0.0)
    for _ in range(200):
        o = rng.uniform([-1, -1, 0.05], [1, 1, 1])
        v = rng.normal(size=3)
        v[2] = -abs(v[2]) - 0.05
        v /= np.linalg.norm(v)
        t = -o[2] / v[2]                                # eq. 6
        expected = [o[0] + v[0] * t, o[1] + v[1] * t]   # eq. 7
        hit = intersect(o, v, free)
        assert np.allclose(hit.point_G[:2], expected, atol=1e-12) and abs(hit.point_G[2]) < 1e-12


def test_a_zero_direction_is_an_error():
    with pytest.raises(ValueError, match="zero"):
        intersect(np.zeros(3), np.zeros(3), TABLE)


def test_axis_rotation_is_the_right_hand_rule():
    assert np.allclose(axis_rotation("z", math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(axis_rotation("x", math.pi / 2) @ [0, 1, 0], [0, 0, 1])
    assert np.allclose(axis_rotation([0, 0, 2], math.pi / 2), axis_rotation("z", math.pi / 2))


# --- the shipped COCOHRIP cell ----------------------------------------------------------

def test_the_cocohrip_cell_has_the_papers_transforms_in_metres():
    cell = Cell.from_yaml(COCOHRIP)
    leap = cell.sensors["leap"]
    a = 0.707
    assert np.allclose(leap[:3, :3], [[1, 0, 0], [0, math.cos(a), -math.sin(a)],
                                      [0, math.sin(a), math.cos(a)]])      # eq. 1
    assert np.allclose(leap[:3, 3], [0.670, 0.015, 0.011])
    ur5e = cell.robots["ur5e"]
    assert np.allclose(ur5e[:3, 3], [1.050, 0.6933, 0.103])                # eq. 9
    assert np.allclose(ur5e[:3, :3], axis_rotation("z", 3.14))
    assert cell.default_robot == "baxter"
    assert np.allclose(cell.calibration().transform("leap"), leap)


def test_the_cocohrip_markers_sit_on_their_surfaces_within_baxters_reach():
    cell = Cell.from_yaml(COCOHRIP)
    assert [m for m in cell.markers] == ["H1", "H2", "H3", "H4", "H5", "H6", "V1", "V2", "V3"]
    for m in cell.markers.values():
        surf = cell.surfaces[m.surface]
        assert abs(surf.distance_to(m.point_G)) < 1e-12 and surf.contains(m.point_G)
        assert (m.surface == "table") == m.name.startswith("H")
        # the robot's target: on the table, or the board's standoff in front of it (toward
        # the person, -y)
        goal = m.point_G + np.array([0.0, -surf.standoff, 0.0])
        base = cell.to_base(goal)
        # in front of Baxter, on its left arm's side, below its shoulders (see the file)
        assert 0.30 <= base[0] <= 0.80 and -0.20 <= base[1] <= 0.50 and base[2] <= 0.0
        assert np.allclose(cell.from_base(base), goal)


def test_baxters_left_arm_moves_through_every_marker_in_the_demo_order():
    # what demo pointing does: MOVE from home to each marker in turn, tool down
    from decoder import motion
    from decoder.kinematics import RobotModel
    from decoder.robot_config import load_robot_config

    cell = Cell.from_yaml(COCOHRIP)
    model = RobotModel(load_robot_config("baxter"))
    q = model.home_drive.copy()
    for m in cell.markers.values():
        surf = cell.surfaces[m.surface]
        goal = cell.to_base(m.point_G + surf.standoff * np.array([0.0, -1.0, 0.0]))
        approach = surf.approach if surf.approach is not None else 0.1
        plan = motion.plan_move(model, q, "left", goal, approach=approach, override=0.2)
        q = plan.q[-1]


def test_to_base_inverts_eq_9():
    cell = Cell.from_yaml(COCOHRIP)
    m = cell.robot_transform("baxter")
    p_base = np.array([0.6, 0.3, -0.15])
    p_g = m[:3, :3] @ p_base + m[:3, 3]
    assert np.allclose(cell.to_base(p_g, "baxter"), p_base)
    with pytest.raises(CellError, match="unknown robot 'kuka'"):
        cell.to_base(p_g, "kuka")


def test_a_cell_hit_is_given_in_g_and_in_the_robots_base():
    cell = Cell.from_yaml(COCOHRIP)
    hand = np.array([0.67, 0.015, 0.24])
    h2 = cell.markers["H2"].point_G
    hit = cell.hit(hand, h2 - hand)
    assert hit.surface == "table" and np.allclose(hit.point_G, h2)
    assert hit.robot == "baxter" and np.allclose(hit.point_base, cell.to_base(h2))
    v2 = cell.markers["V2"].point_G
    assert cell.hit(hand, v2 - hand).surface == "board"


# --- the YAML: strict, file:line ----------------------------------------------------------

GOOD = """\
cell: t
units: mm
robots:
  r: {rotation: {axis: z, degrees: 90}, translation: [1000, 0, 0]}
surfaces:
  table: {horizontal: 0, bounds: {x: [0, 1000], y: [0, 1000]}}
markers:
  A: {at: [500, 500, 0], surface: table}
"""


def errors(text: str) -> list[str]:
    with pytest.raises(CellError) as info:
        parse(text, "c.yaml")
    return info.value.errors


def test_a_good_cell_loads_in_si_units():
    cell = parse(GOOD, "c.yaml")
    assert cell.default_robot == "r"  # the only robot
    assert np.allclose(cell.markers["A"].point_G, [0.5, 0.5, 0.0])
    assert np.allclose(cell.to_base([1.0, 0.5, 0.0]), [0.5, 0.0, 0.0])
    assert cell.surfaces["table"].box_hi[0] == pytest.approx(1.0)


def test_an_improper_rotation_is_refused_with_its_line():
    mirror = GOOD.replace("r: {rotation: {axis: z, degrees: 90}, translation: [1000, 0, 0]}",
                          "r:\n    matrix: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], "
                          "[0, 0, 0, 1]]")
    errs = errors(mirror)
    assert len(errs) == 1 and errs[0].startswith("c.yaml:5: robots.r: rotation block has det "
                                                 "-1.000000")


def test_the_papers_printed_eq_9_is_refused_as_not_a_rotation():
    c, s = math.cos(3.14), math.sin(3.14)
    printed = GOOD.replace(
        "r: {rotation: {axis: z, degrees: 90}, translation: [1000, 0, 0]}",
        f"r:\n    matrix: [[0, {c}, {-s}, 1050], [0, {s}, {c}, 693.3], [0, 0, 1, 103], "
        "[0, 0, 0, 1]]")
    errs = errors(printed)
    assert len(errs) == 1 and errs[0].startswith("c.yaml:5: robots.r: rotation block is not "
                                                 "orthonormal")


def test_every_error_is_reported_with_its_line_in_line_order():
    bad = """\
cell: t
units: inches
sensors:
  leap: {rotation: {axis: w, angle: 1}}
robots:
  r: {translation: [1, 2]}
default_robot: s
surfaces:
  table: {horizontal: 0, bounds: {x: [1, 0]}}
  wall: {vertical: 1, horizontal: 0}
  ramp: {point: [0, 0, 0]}
  tilt: {point: [0, 0, 0], normal: [0, 0, 1], colour: red}
markers:
  A: {at: [5, 5, 1], surface: table}
  B: {at: [0, 0, 0], surface: floor}
"""
    errs = errors(bad)
    lines = [int(e.split(":")[1]) for e in errs]
    assert lines == sorted(lines)
    text = "\n".join(errs)
    for line, fragment in [(2, "units must be m or mm"), (4, "axis must be x, y, z"),
                           (6, "translation must be a list of 3 numbers"),
                           (7, "default_robot 's' is not one of the robots"),
                           (9, "bounds.x [1, 0] is empty"),
                           (10, "needs exactly one of horizontal"),
                           (11, "a plane by point needs a normal"),
                           (12, "unknown key 'colour'"),
                           (15, "unknown surface 'floor'")]:
        assert f"c.yaml:{line}: " in text and fragment in text, (line, fragment, errs)


def test_a_marker_off_its_surface_or_outside_it_is_an_error():
    off = GOOD.replace("A: {at: [500, 500, 0]", "A: {at: [500, 500, 20]")
    assert errors(off) == ["c.yaml:8: marker 'A' is 20.0 mm off surface 'table'"]
    out = GOOD.replace("A: {at: [500, 500, 0]", "A: {at: [1500, 500, 0]")
    assert errors(out) == ["c.yaml:8: marker 'A' is outside the bounds of surface 'table'"]


def test_structural_errors():
    assert errors("") == ["c.yaml:1: empty cell file"]
    assert errors("cell: t\n")[0] == "c.yaml:1: missing key 'surfaces' (the planes a person " \
                                     "may point at)"
    assert errors("cell: t\nsurfaces: {}\n") == ["c.yaml:2: no surfaces defined"]
    assert errors("a: [\n")[0].startswith("c.yaml:")
    dup = GOOD + "  A: {at: [0, 0, 0]}\n"
    assert any("'A' given twice" in e and e.startswith("c.yaml:9:") for e in errors(dup))


def test_values_yaml_cannot_construct_are_errors_at_their_lines():
    bad = GOOD.replace("units: mm", "units: !!int abc").replace("horizontal: 0",
                                                                "horizontal: !!float x")
    errs = errors(bad)
    assert errs[0].startswith("c.yaml:2: units: bad !!int value 'abc'"), errs
    assert any(e.startswith("c.yaml:6: ") and "bad !!float value 'x'" in e for e in errs), errs
    tagged = GOOD.replace("surface: table}", "surface: !where table}")
    assert errors(tagged) == ["c.yaml:8: marker 'A' surface: bad !where value 'table' (could "
                              "not determine a constructor for the tag '!where')"]


def test_a_cell_file_that_is_not_utf8_is_an_error_at_its_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_bytes(GOOD.encode().replace(b"cell: t", b"cell: t\xe9", 1))
    with pytest.raises(CellError) as info:
        Cell.from_yaml(path)
    assert info.value.errors[0].startswith(f"{path}:1: not UTF-8 text")
