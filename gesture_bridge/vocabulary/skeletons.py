"""The linter's grid of standing skeletons, made by the performer's body model.

Both arms straight along 96 directions each (elevation every 15°, azimuth every 45°
in the body frame, plus straight up and down) or in 3 bent-elbow poses, for two
people of 1.5 m and 1.95 m built by
:meth:`gesture_bridge.sources.performer.body.BodyModel.of_height` (Drillis–Contini
proportions: the same person the synthetic performer plays), standing at the origin
of G facing +y (their right is +x), legs and head still.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from ..frames import LAYOUTS, BodyFrame
from ..sources.performer.body import LAYOUT_INDEX, BodyModel, still_skeleton

__all__ = ["HEIGHTS", "arm_poses", "skeleton_frames"]

HEIGHTS = (1.5, 1.95)
"""Standing heights (m) of the grid's two people."""
_AZIMUTHS = ("forward", "forward-right", "right", "backward-right", "backward", "backward-left",
             "left", "forward-left")
Vec = tuple[float, float, float]


def arm_poses() -> list[tuple[str, Vec, Vec]]:
    """(description, upper-arm direction, forearm direction) of the right arm, in its
    (outward, forward, up) frame; the left arm mirrors it."""
    poses = [("up", (0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
             ("down", (0.0, 0.0, -1.0), (0.0, 0.0, -1.0))]
    for el in range(-75, 90, 15):
        for k, az_name in enumerate(_AZIMUTHS):
            az = math.radians(45.0 * k)
            ce = math.cos(math.radians(el))
            d = (ce * math.sin(az), ce * math.cos(az), math.sin(math.radians(el)))
            poses.append((f"straight {az_name} at {el:+d}° elevation", d, d))
    down, up, fwd = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    poses += [("elbow down, forearm forward", down, fwd), ("elbow down, forearm up", down, up),
              ("elbow forward, forearm up", fwd, up)]
    return poses


def _mirror_words(desc: str) -> str:
    """A right-arm pose description as it reads for the mirrored left arm."""
    return desc.replace("right", "\0").replace("left", "right").replace("\0", "left")


def _in_body(v: Vec, mirror: float) -> np.ndarray:
    """An (outward, forward, up) direction in the body frame B (+x the person's right)."""
    return np.array([mirror * v[0], v[1], v[2]])


def skeleton_frames(layout: str) -> Iterator[tuple[str, BodyFrame]]:
    """``(description, frame)`` for every skeleton of the grid, in ``layout``."""
    rows = LAYOUT_INDEX[layout]
    n = len(LAYOUTS[layout])
    arms = arm_poses()
    pairs = [(left, right) for left in arms for right in arms]
    upper = {"r": np.array([_in_body(r[1], 1.0) for _, r in pairs]),
             "l": np.array([_in_body(lf[1], -1.0) for lf, _ in pairs])}
    fore = {"r": np.array([_in_body(r[2], 1.0) for _, r in pairs]),
            "l": np.array([_in_body(lf[2], -1.0) for lf, _ in pairs])}
    confidence = np.ones(n)
    for height in HEIGHTS:
        pts = still_skeleton(BodyModel.of_height(height), upper, fore)[:, rows]
        for k, ((ldesc, _, _), (rdesc, _, _)) in enumerate(pairs):
            desc = f"{height:g} m person, left arm {_mirror_words(ldesc)}, right arm {rdesc}"
            yield desc, BodyFrame(timestamp=0.0, layout=layout, joints=pts[k],
                                  confidence=confidence)
