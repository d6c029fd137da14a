"""The multi-Leap paper's hand poses, joint by joint (issue 12 item 5;
../shared/papers/multi-leapmotion-fusion.md, Table 1 and Fig. 8 / Table 2).

Each pose is the performer's hand (:mod:`.hand`) given by its joint angles
(:class:`.hand.FingerAngles`: flexion at MCP, PIP and DIP, abduction at the MCP, degrees) and a
palm roll; its palm class is the one the paper's gesture names (``top``: palm down, roll under
45°; ``side``: 45–135°, thumb up; ``up``: over 135°). The paper gives pictures, not angles; the
angles are those of the shapes in its figures, with the hand model's joints:

- **locating** (Table 1, top and side): the open hand, fingers straight, the thumb relaxed
  beside them;
- **grasping** (Table 1 from the top and from the side; Fig. 8a, the side grasp): a cylinder
  grasp of the paper's cup (≈ 7 cm): the fingers wrap it, MCP ≈ 45°, PIP ≈ 60°, DIP ≈ 35°
  (more toward the little finger, as a hand closes on a cylinder), and the thumb spread
  (abducted) to the cup's other side, slightly flexed: a wrap, not a fist;
- **palm-up grasp** (Fig. 8b): a full fist with the palm up, the thumb folded over the
  middle phalanges of the index and middle fingers (opposed, 15° toward the little finger);
- **thumb–ring pinch** (Fig. 8c): index, middle and little finger straight, the ring finger
  flexed to meet the thumb, which opposes across the palm (abducted 20° toward the little
  finger): the two tips touch (within 5 mm, :func:`tip_gap`);
- near misses the recognizer must tell apart: the half grasp (Fig. 8b's misreading), the
  thumb–index and thumb–middle pinches.

The Table 2 rolls are what the gestures' names say (90° for a hand on its side, 170° for palm
up: as far as a right forearm comfortably turns; the pinch is shown palm up beside 8b); the
paper gives no angles for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .hand import FingerAngles, hand_geometry

__all__ = ["PAPER_POSES", "TABLE_1", "TABLE_2", "PaperPose", "pose_state", "tip_gap"]

_STRAIGHT = (0.0, 0.0, 0.0)
_THUMB_OPEN = (3.0, 5.0, 5.0)
_WRAP = ((45.0, 60.0, 35.0), (45.0, 62.0, 35.0), (48.0, 62.0, 35.0), (50.0, 60.0, 32.0))
_FIST = ((78.0, 100.0, 62.0), (80.0, 100.0, 62.0), (80.0, 100.0, 62.0), (80.0, 98.0, 60.0))
_HALF = ((25.0, 35.0, 22.0),) * 4


@dataclass(frozen=True)
class PaperPose:
    """One hand pose of the paper (module docstring), degrees."""

    flexion: tuple[tuple[float, float, float], ...]
    """(5, 3): MCP, PIP, DIP flexion, thumb to little finger."""
    abduction: tuple[float, float, float, float, float]
    """(5,): MCP lateral angle added to the finger's splay, + toward the thumb side."""
    roll_deg: float
    palm: str
    """``top``, ``side`` or ``up``."""

    def angles(self) -> FingerAngles:
        return FingerAngles.from_degrees(self.flexion, self.abduction)


def pose_state(pose: PaperPose, palm: tuple[float, float, float] = (0.0, 0.0, 0.2)
               ) -> np.ndarray:
    """(1, 11) hand state of ``pose`` at ``palm`` (m, G), its roll; curls its equivalents."""
    st = np.zeros((1, 11))
    st[0, 0:3] = palm
    st[0, 5] = math.radians(pose.roll_deg)
    st[0, 6:11] = np.clip(pose.angles().curls()[0], 0.0, 1.0)
    return st


def tip_gap(pose: PaperPose, finger: int) -> float:
    """Distance (m) between the thumb tip and ``finger``'s tip (1 index .. 4 little)."""
    g = hand_geometry(pose_state(pose), "right", angles=pose.angles())
    return float(np.linalg.norm(g.joints[0, 0, 3] - g.joints[0, finger, 3]))


def _wrap(thumb: tuple[float, float, float], thumb_abd: float, fingers) -> tuple:
    return (thumb, *fingers), (thumb_abd, 0.0, 0.0, 0.0, 0.0)


_SIDE_FLEX, _SIDE_ABD = _wrap((25.0, 35.0, 30.0), 30.0, _WRAP)
_OPEN_FLEX, _OPEN_ABD = _wrap(_THUMB_OPEN, 0.0, (_STRAIGHT,) * 4)
_HALF_FLEX, _HALF_ABD = _wrap((10.0, 15.0, 18.0), 0.0, _HALF)

TABLE_2: dict[str, PaperPose] = {
    "SIDE_GRASP": PaperPose(_SIDE_FLEX, _SIDE_ABD, 90.0, "side"),
    "PALM_UP_GRASP": PaperPose(((20.0, 25.0, 20.0), *_FIST), (10.0, 0.0, 0.0, 0.0, 0.0),
                               170.0, "up"),
    "PINCH_THUMB_RING": PaperPose(((25.0, 40.0, 35.0), _STRAIGHT, _STRAIGHT,
                                   (55.0, 80.0, 45.0), _STRAIGHT),
                                  (-20.0, 0.0, 0.0, 0.0, 0.0), 170.0, "up"),
}
"""The three gestures of the paper's Table 2 (Fig. 8 a-c)."""

TABLE_1: dict[str, PaperPose] = {
    "OPEN_TOP": PaperPose(_OPEN_FLEX, _OPEN_ABD, 0.0, "top"),        # locating to the top
    "OPEN_SIDE": PaperPose(_OPEN_FLEX, _OPEN_ABD, 90.0, "side"),     # locating to the side
    "GRASP_TOP": PaperPose(_SIDE_FLEX, _SIDE_ABD, 0.0, "top"),       # grasping from the top
    # grasping from the side is Table 2's SIDE_GRASP
}
"""The locating and grasping gestures of the paper's Table 1 (the cup task)."""

PAPER_POSES: dict[str, PaperPose] = {
    **TABLE_2,
    **TABLE_1,
    "OPEN_UP": PaperPose(_OPEN_FLEX, _OPEN_ABD, 180.0, "up"),
    "HALF_GRASP_SIDE": PaperPose(_HALF_FLEX, _HALF_ABD, 90.0, "side"),
    "HALF_GRASP_UP": PaperPose(_HALF_FLEX, _HALF_ABD, 180.0, "up"),
    "PINCH_THUMB_INDEX": PaperPose(((40.0, 8.0, 6.0), (45.0, 60.0, 30.0), _STRAIGHT, _STRAIGHT,
                                    _STRAIGHT), (5.0, 0.0, 0.0, 0.0, 0.0), 150.0, "up"),
    "PINCH_THUMB_MIDDLE": PaperPose(((45.0, 10.0, 8.0), _STRAIGHT, (48.0, 68.0, 38.0),
                                     _STRAIGHT, _STRAIGHT), (-6.0, 0.0, 0.0, 0.0, 0.0),
                                    150.0, "up"),
}
"""Every pose a recognizer of the paper's gestures chooses among (Tables 1, 2, near misses)."""
