"""Static hand poses: a finger-extension pattern and grab/pinch ranges, held.

A pose matches one tracked hand when all of its constraints hold:

- every finger in ``extended`` is extended, every finger in ``curled`` is not;
- the number of extended fingers is within ``count`` (inclusive);
- ``grab_strength`` (0 open .. 1 fist) within ``grab``, ``pinch_strength``
  within ``pinch`` (inclusive ranges);
- ``|palm_velocity| <= max_speed`` (m/s) when given, so a moving hand does not
  hold a pose;
- each finger of ``flexion`` has its flexion θ_s (MCP + PIP + DIP, from the joint
  positions as the fusion computes it: :func:`gesture_bridge.tracking.fusion.finger_features`,
  never the SDK's flags) within its range, and the palm faces the ``palm`` class: ``top``
  (the palm normal within 45° of down), ``side`` (45–135°) or ``up`` (beyond 135°); the
  multi-Leap paper's grasps are told apart this way (vocabularies/paper_grasps.yaml);
- held *still* (``still``, m/s, when given): the palm's drift over the last
  :data:`STILL_WINDOW` s, ``‖p̄₂ − p̄₁‖ / (W/2)`` with p̄₁, p̄₂ the mean palm positions of
  the window's first and second halves, is at most ``still``. Unlike the sensor's
  instantaneous ``palm_velocity`` it averages out tremor (8–12 Hz) and single-frame
  spikes, so it tells a hand held still from a waving one; it is unknown (no match) until
  the hand has been tracked for most of a window.

A pose may also have to *follow* another gesture of the same hand (``after``, e.g. the
pistol after a steady point); :mod:`.sequence` enforces that on the events.

Each hand side (``left``, ``right``) has its own exclusive group (see
:mod:`.debounce`): the two hands may hold different poses, one pose per hand. A
hand that is not in the frame makes its poses unknown, ridden out for the
grace time. Event confidence is the tracker's hand confidence.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from ..frames import FINGER_NAMES, Hand, HandFrame
from .debounce import ExclusiveGroup, Timing, hand_events
from .events import GestureEvent, stop_first

HandSide = Literal["any", "left", "right"]
SIDES: tuple[str, str] = ("left", "right")
STILL_WINDOW = 0.2
"""Span (s) over which ``still`` measures the palm's drift: two tremor periods and more."""
STILL_GAP = 0.15
"""A hand missing for longer than this (s), or with another id, starts its drift window over."""


def palm_drift(samples: Sequence[tuple[float, float, float, float]]) -> float | None:
    """Drift speed (m/s) of ``(t, x, y, z)`` palm samples spanning about one window:
    ``‖p̄₂ − p̄₁‖ / (t̄₂ − t̄₁)`` between the means of the first and second halves (by time);
    None when they span less than 0.8 :data:`STILL_WINDOW` or a half is empty."""
    if len(samples) < 4 or samples[-1][0] - samples[0][0] < 0.8 * STILL_WINDOW - 1e-9:
        return None
    mid = 0.5 * (samples[0][0] + samples[-1][0])
    na = nb = 0
    ta = xa = ya = za = tb = xb = yb = zb = 0.0
    for t, x, y, z in samples:
        if t < mid:
            na += 1
            ta += t
            xa += x
            ya += y
            za += z
        else:
            nb += 1
            tb += t
            xb += x
            yb += y
            zb += z
    if not na or not nb:
        return None
    dt = tb / nb - ta / na
    if dt <= 0.0:
        return None
    return math.sqrt((xb / nb - xa / na) ** 2 + (yb / nb - ya / na) ** 2
                     + (zb / nb - za / na) ** 2) / dt


def finger_mask(names: Sequence[str]) -> int:
    """Bit mask of finger names (bit i = FINGER_NAMES[i])."""
    m = 0
    for n in names:
        m |= 1 << FINGER_NAMES.index(n)
    return m


def hand_mask(hand: Hand) -> int:
    """Bit mask of the hand's extended fingers."""
    m = 0
    for i, f in enumerate(hand.fingers):
        if f.extended:
            m |= 1 << i
    return m


@dataclass(frozen=True, slots=True)
class HandPoseSpec:
    """One hand-pose gesture of a vocabulary."""

    name: str
    hand: HandSide = "any"
    extended: frozenset[str] = frozenset()
    curled: frozenset[str] = frozenset()
    count: tuple[int, int] | None = None
    """Inclusive range of the number of extended fingers."""
    grab: tuple[float, float] | None = None
    pinch: tuple[float, float] | None = None
    max_speed: float | None = None
    """Palm speed limit, m/s."""
    timing: Timing = field(default_factory=Timing)
    stop: bool = False
    still: float | None = None
    """Largest palm drift over :data:`STILL_WINDOW`, m/s (see the module docstring)."""
    after: str | None = None
    """Only right after this gesture of the same hand (see :mod:`.sequence`)."""
    within: float = 0.2
    """With ``after``: the pose must begin at most this long (s) after ``after`` was active."""
    travel: float | None = None
    """With ``after``: the fingers that differ between the two gestures must move their tips
    at least this far (m, relative to the palm) as the pose forms."""
    flexion: tuple[tuple[int, float, float], ...] = ()
    """(finger index, low, high): that finger's θ_s within [low, high], rad."""
    palm: str | None = None
    """``top``, ``side`` or ``up`` (:func:`palm_class`), or any."""

    def matches(self, hand: Hand) -> bool:
        """Raw match of this pose on one hand (no debouncing, no stillness window)."""
        return _matcher(self)(hand, hand_mask(hand),
                              flexion(hand) if self.flexion else None)

    def flexion_fits(self, theta_s: Sequence[float]) -> bool:
        """Every finger of :attr:`flexion` within its range (a NaN finger is not)."""
        return all(lo <= theta_s[i] <= hi for i, lo, hi in self.flexion)

    def flexion_distance(self, theta_s: Sequence[float]) -> float:
        """RMS distance (rad) of ``theta_s`` from the middle of each :attr:`flexion` range,
        over the fingers it constrains: how well this pose explains a hand among several
        that fit."""
        if not self.flexion:
            return 0.0
        return math.sqrt(sum((theta_s[i] - 0.5 * (lo + hi)) ** 2 for i, lo, hi in self.flexion)
                         / len(self.flexion))


PALM_CLASSES = ("top", "side", "up")


def palm_class(normal: Sequence[float]) -> str:
    """``top``, ``side`` or ``up`` from a palm normal in G: its angle from straight down
    (−z) below 45°, up to 135°, beyond."""
    angle = math.degrees(math.acos(max(-1.0, min(1.0, -float(normal[2])))))
    return "top" if angle < 45.0 else ("side" if angle <= 135.0 else "up")


def flexion(hand: Hand) -> list[float]:
    """θ_s of the hand's five fingers (rad, thumb to pinky; NaN: not tracked)."""
    from gesture_bridge.tracking.fusion import finger_features  # numba: only when asked

    return finger_features(hand)[0].tolist()


def _matcher(spec: HandPoseSpec):
    ext, curl = finger_mask(sorted(spec.extended)), finger_mask(sorted(spec.curled))
    clo, chi = spec.count if spec.count is not None else (0, 5)
    glo, ghi = spec.grab if spec.grab is not None else (-math.inf, math.inf)
    plo, phi = spec.pinch if spec.pinch is not None else (-math.inf, math.inf)
    vmax2 = spec.max_speed ** 2 if spec.max_speed is not None else None
    palm = spec.palm
    fits = spec.flexion_fits if spec.flexion else None

    def match(hand: Hand, mask: int, theta_s: list[float] | None) -> bool:
        if (mask & ext) != ext or (mask & curl):
            return False
        if not clo <= mask.bit_count() <= chi:
            return False
        if not glo <= hand.grab_strength <= ghi or not plo <= hand.pinch_strength <= phi:
            return False
        if vmax2 is not None:
            vx, vy, vz = hand.palm_velocity.tolist()
            if vx * vx + vy * vy + vz * vz > vmax2:
                return False
        if palm is not None and palm_class(hand.palm_normal) != palm:
            return False
        return fits is None or (theta_s is not None and fits(theta_s))
    return match


class HandPoseRecognizer:
    """Recognizes a vocabulary's hand poses on HandFrames (G), per hand side."""

    modality = "hand"

    def __init__(self, specs: Sequence[HandPoseSpec]) -> None:
        self.specs = tuple(specs)
        self.gestures = tuple(s.name for s in self.specs)
        self._side: dict[str, tuple[list[int], list, ExclusiveGroup]] = {}
        for side in SIDES:
            ids = [i for i, s in enumerate(self.specs) if s.hand in ("any", side)]
            group = ExclusiveGroup([self.specs[i].timing for i in ids],
                                   [self.specs[i].stop for i in ids])
            self._side[side] = (ids, [_matcher(self.specs[i]) for i in ids], group)
        self._last_t = -math.inf
        self._still = [i for i, s in enumerate(self.specs) if s.still is not None]
        self._palms: dict[str, deque[tuple[float, float, float, float]]] = {
            side: deque() for side in SIDES}
        self._palm_id: dict[str, tuple[int, float]] = {}
        self._flexion = any(s.flexion for s in self.specs)

    def reset(self) -> None:
        for _, _, group in self._side.values():
            group.reset()
        self._last_t = -math.inf
        for d in self._palms.values():
            d.clear()
        self._palm_id.clear()

    def _drift(self, side: str, hand: Hand, t: float) -> float | None:
        """The hand's palm drift (m/s) over the last :data:`STILL_WINDOW`, None if unknown."""
        buf = self._palms[side]
        last = self._palm_id.get(side)
        if last is None or last[0] != hand.hand_id or t - last[1] > STILL_GAP:
            buf.clear()
        self._palm_id[side] = (hand.hand_id, t)
        x, y, z = hand.palm_position.tolist()
        if not math.isfinite(x + y + z):
            return None
        buf.append((t, x, y, z))
        while buf and buf[0][0] < t - STILL_WINDOW - 1e-9:
            buf.popleft()
        return palm_drift(buf)

    def feed(self, frame: HandFrame) -> list[GestureEvent]:
        """Consume one hand frame; return its events, stop events first."""
        t = frame.timestamp
        if t < self._last_t:
            return []
        self._last_t = t
        events: list[GestureEvent] = []
        for side in SIDES:
            ids, matchers, group = self._side[side]
            if not ids:
                continue
            hand = frame.hand(side)
            if hand is None or hand.confidence <= 0.0:
                raws: list[bool | None] = [None] * len(ids)
                conf = 0.0
            else:
                mask = hand_mask(hand)
                theta = flexion(hand) if self._flexion else None
                raws = [m(hand, mask, theta) for m in matchers]
                if self._still:
                    drift = self._drift(side, hand, t)
                    for k, i in enumerate(ids):
                        still = self.specs[i].still
                        if still is not None and raws[k]:
                            raws[k] = drift is not None and drift <= still
                conf = hand.confidence
            events += hand_events(group, raws, self.specs, ids, frame, side, conf)
        return stop_first(events)
