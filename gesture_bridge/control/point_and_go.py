"""Point and go: the pointing paper's Figure 8 as a pure state machine.

The person points at a spot with the index finger; the spot is shown live (the
paper's visual feedback, §7 variant 2); a *pistol* (thumb out) confirms it and the
robot's tool is sent there with one ``MOVE`` (../shared/papers/pointing-gestures-linear-hri.md,
§5, Figures 5, 6, 8). :class:`PointAndGo` is that machine, clock-free and I/O-free:
frames, gesture events and decoder replies in; :class:`PointingFeedback`,
:class:`~gesture_bridge.control.gesture.Command` values and feedback lines out.

States::

    idle ──pointing hand──▶ pointing ──PISTOL, steady target──▶ confirmed ──OK──▶ moving
      ▲                        │  ▲                                 │ ERR             │ DONE/ABORTED
      └──hand gone (lost_after)┘  └─────── PISTOL, no steady target: feedback only    │
      └────────────────────────────────────────────────────────────┴─────────────────┘

- **pointing**: on every hand frame whose hand has the pointing shape (the pointing
  finger extended, the other long fingers curled; the thumb either way, since the
  finger still points while the thumb comes out), the ray (:func:`pointing_ray`,
  eq. 2–4) is intersected with the cell's surfaces (:meth:`Cell.hit`,
  eq. 5–8) and a :class:`PointingFeedback` goes out: the spot in G and in the
  robot's base frame, its *spread*, the RMS distance of the hits of the last
  ``window`` seconds from their mean p̄, ``sqrt(mean ‖p_i − p̄‖²)`` (m: the jitter
  the person sees, sensor noise included), and its *steadiness*, the drift
  ``‖p̄₂ − p̄₁‖ / 2`` between the mean hits of the window's first and second halves
  (m). Drift tells a finger that moves from a noisy but still one: white noise of
  σ per axis over N hits adds only about ``σ·sqrt(2/N)`` to it (≈ 0.25 σ for the
  33 hits of 0.3 s at 110 Hz), a sweep of length L adds L/2.
- **confirm**: the confirm gesture's ``start`` (``PISTOL``) takes the hits of the
  ``window`` before the thumb came out (the paper notes that extending the thumb
  may move the finger; the last frames with the thumb curled are what the person
  aimed), and sends one MOVE if they are *steady*: all on one surface, tracked for
  at least :data:`MIN_COVERAGE` of the window (the window reaches back over tracking
  gaps, so a short dropout does not spoil it), drift ≤ ``steadiness``. The
  target is their mean p̄ (a mean of points of a plane lies on it), moved
  ``surface.standoff`` along the surface normal toward the person, in the robot's
  base frame (``frame="base"``) or in G with ``frame=NAME`` (a decoder user frame
  that must equal G). Otherwise nothing moves and a feedback line says why.
- **confirmed → moving → idle**: the MOVE's ``OK`` reply starts the move; ``ERR``
  (``LIMIT``: unreachable) is told to the person and ends it; ``* DONE`` /
  ``* ABORTED`` with the MOVE's ``seq`` end it. While confirmed or moving, frames
  are ignored and another confirm is refused: moving the hand does not retarget a
  running move. A stop gesture or a lost link also ends it (the decoder stops the
  robot itself).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from decoder.protocol import Err, Event, Ok, ProtocolError, Reply, parse_reply, parse_request
from gesture_bridge.control.gesture import Command
from gesture_bridge.frames import FINGER_NAMES, Hand, HandFrame
from gesture_bridge.recognizers.events import GestureEvent
from gesture_bridge.recognizers.pointing import FINGER_JOINTS, finger_ray
from gesture_bridge.tracking.cell import Cell, Hit

__all__ = [
    "DEFAULT_TEMPLATE", "MIN_COVERAGE", "Confirmation", "PointAndGo", "PointingFeedback",
    "PointingState",
    "format_target", "hit_drift", "hit_spread", "pointing_ray",
]

PointingState = Literal["idle", "pointing", "confirmed", "moving"]
DEFAULT_TEMPLATE = "MOVE arm={arm} {target} approach={approach}"
"""The MOVE a confirm sends when no vocabulary binding is given (see vocabularies/pointing.yaml)."""
MIN_COVERAGE = 0.8
"""A steady target needs hits over at least this fraction of the window (tracked time)."""
GAP = 0.05
"""A frame interval longer than this (s) is a tracking gap: the window reaches back over it."""
MAX_LOOKBACK = 3.0
"""The window reaches back over gaps at most this many window lengths."""


def pointing_ray(hand: Hand, joints: tuple[str, str, str] = ("index", "mcp", "tip")
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """The pointing half-line of ``hand``: (origin, unit direction), G, m (eq. 2–4).

    ``joints`` = (finger, A, B): the ray goes from joint A through joint B of that
    finger (``v̂ = (B − A)/‖B − A‖``) and starts at B, so a surface between A and B
    is "behind the hand". None when a joint is missing or A and B (nearly) coincide.
    """
    finger, a, b = joints
    if finger not in FINGER_NAMES or a not in FINGER_JOINTS or b not in FINGER_JOINTS:
        raise ValueError(f"joints must be (finger, joint, joint) of {FINGER_NAMES} and "
                         f"{FINGER_JOINTS}, got {joints!r}")
    return finger_ray(hand, finger, (a, b))


def hit_spread(points: np.ndarray) -> float:
    """RMS distance (m) of points (K, 3) from their mean: sqrt(mean ‖p_i − p̄‖²)."""
    if len(points) == 0:
        return math.inf
    d = points - points.mean(axis=0)
    return float(math.sqrt(float(np.mean(np.sum(d * d, axis=1)))))


def hit_drift(times: np.ndarray, points: np.ndarray) -> float:
    """Half the distance (m) between the mean points of the first and second halves of the
    time span (``t < t_mid`` and ``t >= t_mid``, t_mid the span's midpoint); inf if a half
    is empty."""
    if len(points) < 2:
        return math.inf
    mid = 0.5 * (float(times[0]) + float(times[-1]))
    early, late = points[times < mid], points[times >= mid]
    if len(early) == 0 or len(late) == 0:
        return math.inf
    return 0.5 * float(np.linalg.norm(late.mean(axis=0) - early.mean(axis=0)))


def format_target(p: np.ndarray, frame: str = "base") -> str:
    """``X Y Z`` (m, 5 decimals: 10 µm) and ``frame=NAME`` unless the frame is ``base``."""
    xyz = " ".join(f"{round(float(c), 5) + 0.0:.5f}" for c in p)  # + 0.0: no "-0.00000"
    return xyz if frame == "base" else f"{xyz} frame={frame}"


@dataclass(frozen=True, slots=True)
class PointingFeedback:
    """The live pointed spot of one hand frame (the paper's visual feedback)."""

    t: float
    """Sensor time of the frame, s."""
    state: PointingState
    side: str | None
    surface: str | None
    """Surface hit, None when the finger points at none (see ``reason``)."""
    point_G: np.ndarray | None
    """The hit in G, m."""
    point_base: np.ndarray | None
    """The hit in the robot's base frame, m."""
    steadiness: float | None
    """Drift of the spot over the last window, m (see the module docstring; None: no hits)."""
    steady: bool
    """A confirm now would send a MOVE."""
    spread: float | None = None
    """RMS distance of the last window's hits from their mean, m (None: no hits)."""
    reason: str = ""
    """Why there is no (steady) target, in words."""


@dataclass(frozen=True, slots=True)
class Confirmation:
    """What one confirm decided (kept as :attr:`PointAndGo.last_confirmation`)."""

    t: float
    """Sensor time of the confirm gesture's start, s."""
    surface: str
    spot_G: np.ndarray
    """The pointed spot: the mean hit of the window, on the surface, G, m."""
    goal_G: np.ndarray
    """The robot target: ``spot_G`` moved the surface's standoff toward the person, G, m."""
    goal_base: np.ndarray | None
    """``goal_G`` in the robot's base frame, m."""
    window: tuple[float, float]
    """Sensor-time span of the hits averaged, s (it ends before the thumb came out)."""
    drift: float
    spread: float
    line: str
    """The MOVE sent."""


@dataclass(slots=True)
class _Sample:
    t: float
    hit: Hit | None
    thumb_out: bool


class PointAndGo:
    """The point-and-go state machine (see the module docstring).

    Args:
        cell: surfaces and the robot's placement.
        arm: the arm the MOVE names (``{arm}``).
        robot: the robot of ``cell`` whose base frame targets are in (None: its default).
        approach: approach distance (m, ``{approach}``) on surfaces that give none.
        frame: ``base`` (targets in the robot's base frame) or the name of a decoder
            user frame equal to G (targets in G, ``frame=NAME``).
        speed: fills ``{speed}`` if the template uses it.
        joints: (finger, A, B) of the ray, as :func:`pointing_ray`.
        hand: ``any``, ``left`` or ``right``: which hand may point.
        window: steadiness window, s (0.3 s: about 33 Leap frames); the target is the
            mean hit over it.
        steadiness: largest drift (m) of a window's hits for a steady target.
        lost_after: a pointing hand missing for longer than this (s) ends pointing.
        confirm: name of the confirm gesture (``PISTOL``).
        template: the MOVE template (placeholders ``{arm}``, ``{target}``,
            ``{approach}``, ``{speed}``), e.g. the vocabulary's binding.
    """

    def __init__(self, cell: Cell, *, arm: str = "left", robot: str | None = None,
                 approach: float = 0.10, frame: str = "base", speed: float | None = None,
                 joints: tuple[str, str, str] = ("index", "mcp", "tip"),
                 hand: Literal["any", "left", "right"] = "any", window: float = 0.3,
                 steadiness: float = 0.02, lost_after: float = 0.3, confirm: str = "PISTOL",
                 template: str = DEFAULT_TEMPLATE) -> None:
        if not (math.isfinite(approach) and 0.0 <= approach <= 1.0):
            raise ValueError(f"approach must be in [0, 1] m, got {approach!r}")
        if not window > 0.0 or not steadiness > 0.0 or not lost_after > 0.0:
            raise ValueError("window, steadiness and lost_after must be positive")
        if hand not in ("any", "left", "right"):
            raise ValueError(f"hand must be any, left or right, got {hand!r}")
        if len(joints) != 3 or joints[0] not in FINGER_NAMES[1:] or any(
                j not in FINGER_JOINTS for j in joints[1:]) or joints[1] == joints[2]:
            raise ValueError(f"joints must be (finger, A, B) with two different joints of "
                             f"{FINGER_JOINTS}, got {joints!r}")
        self.cell = cell
        self.robot = robot if robot is not None else cell.default_robot
        if self.robot is None and frame == "base":
            raise ValueError("frame=base needs a robot: the cell has no default_robot")
        if self.robot is not None:
            cell.robot_transform(self.robot)  # raises for an unknown robot
        self.arm, self.approach, self.frame, self.speed = arm, float(approach), frame, speed
        self.joints, self.hand = joints, hand
        self.window, self.steadiness, self.lost_after = window, steadiness, lost_after
        self.confirm, self.template = confirm, template
        self._check_template()
        self.state: PointingState = "idle"
        self.feedback: list[str] = []
        self.target: Hit | None = None
        """The confirmed target (G and base) while confirmed or moving."""
        self.move_seq: int | None = None
        self.move_line: str | None = None
        self.last_confirmation: Confirmation | None = None
        self._samples: deque[_Sample] = deque()
        self._side: str | None = None
        self._last_seen = -math.inf
        self._last_t = 0.0
        self._last_surface: str | None = None
        self._was_steady = False

    @classmethod
    def from_vocabulary(cls, cell: Cell, vocabulary: object, **kw: object
                        ) -> PointAndGo:
        """A machine using a vocabulary's pointing gesture (finger, joints, hand) and the
        gesture whose binding has ``{target}`` as the confirm, with that template."""
        # imported here: the vocabulary imports the recognizers, not us
        from gesture_bridge.vocabulary import Vocabulary

        if not isinstance(vocabulary, Vocabulary):
            raise TypeError("vocabulary must be a gesture_bridge.vocabulary.Vocabulary")
        pointing = [g for g in vocabulary.gestures.values() if g.kind == "pointing"]
        confirms = [(name, b) for name, b in vocabulary.bindings.items()
                    if b.template is not None and "{target}" in b.template]
        if not confirms:
            raise ValueError(f"vocabulary {vocabulary.name}: no binding uses {{target}} "
                             "(the confirm gesture, e.g. PISTOL: \"MOVE arm={arm} {target}\")")
        args: dict = {}
        if pointing:
            spec = pointing[0].spec
            args.update(joints=(spec.finger, *spec.joints), hand=spec.hand,  # type: ignore
                        window=spec.window)  # type: ignore[union-attr]
        args.update(confirm=confirms[0][0], template=confirms[0][1].template)
        args.update(kw)
        return cls(cell, **args)

    # --- helpers -------------------------------------------------------------------

    def say(self, t: float, text: str) -> None:
        self.feedback.append(f"[{t:9.3f}] {text}")

    def _check_template(self) -> None:
        line = self._fill(np.array([0.5, 0.0, -0.1]), self.approach)
        try:
            req = parse_request(line)
        except (ProtocolError, KeyError, ValueError, IndexError) as e:
            raise ValueError(f"MOVE template {self.template!r} gives an invalid line "
                             f"{line!r}: {e}") from None
        if req.VERB != "MOVE":
            raise ValueError(f"template {self.template!r} is not a MOVE")

    def _fill(self, p: np.ndarray, approach: float) -> str:
        return self.template.format_map({
            "arm": self.arm, "target": format_target(p, self.frame),
            "approach": f"{approach:g}", "speed": f"{self.speed:g}" if self.speed else "1"})

    def _pointing_hand(self, frame: HandFrame) -> Hand | None:
        finger = self.joints[0]
        candidates = [h for h in frame.hands if h.confidence > 0.0
                      and (self.hand == "any" or h.side == self.hand)]
        if self._side is not None:  # keep the hand that was pointing
            candidates.sort(key=lambda h: h.side != self._side)
        for h in candidates:
            if not h.finger(finger).extended:
                continue
            if any(f.extended for f in h.fingers[1:] if f.name != finger):
                continue
            return h
        return None

    def _window(self, end: float) -> list[_Sample]:
        """The samples of the last ``window`` seconds *seen* up to ``end``: reaching back
        over tracking gaps (a frame interval over :data:`GAP` is not counted), at most
        :data:`MAX_LOOKBACK` windows back."""
        picked: list[_Sample] = []
        seen = 0.0
        for smp in reversed(self._samples):
            if smp.t > end + 1e-9:
                continue
            if smp.t < end - MAX_LOOKBACK * self.window - 1e-9:
                break
            if picked:
                dt = picked[-1].t - smp.t
                if dt <= GAP:
                    if seen + dt > self.window + 1e-9:
                        break
                    seen += dt
            picked.append(smp)
        picked.reverse()
        return picked

    def _seen(self, samples: list[_Sample]) -> float:
        """Sensor time (s) the hand was tracked over ``samples`` (intervals ≤ GAP)."""
        return sum(b.t - a.t for a, b in itertools.pairwise(samples) if b.t - a.t <= GAP)

    def _judge(self, samples: list[_Sample]
               ) -> tuple[list[Hit] | None, float | None, float | None, str]:
        """(hits if steady else None, drift, spread, reason) of a window's samples."""
        hits = [s.hit for s in samples if s.hit is not None]
        if not hits:
            return None, None, None, "the finger points at no surface"
        pts = np.array([h.point_G for h in hits])
        times = np.array([s.t for s in samples if s.hit is not None])
        spread, drift = hit_spread(pts), hit_drift(times, pts)
        if len(hits) < len(samples) or len({h.surface for h in hits}) > 1:
            return None, drift, spread, ("the pointed spot left the surface in the last "
                                         f"{self.window * 1000:.0f} ms")
        if self._seen(samples) < MIN_COVERAGE * self.window - 1e-9:
            return None, drift, spread, (f"not held long enough (hold for "
                                         f"{self.window * 1000:.0f} ms)")
        if drift > self.steadiness:
            return None, drift, spread, (
                f"not steady: the spot moved {drift * 2000:.0f} mm in "
                f"{self.window * 1000:.0f} ms (steady is <= {self.steadiness * 2000:.0f} mm); "
                "hold the finger still")
        return hits, drift, spread, ""

    def _to_idle(self, t: float, why: str | None = None) -> None:
        self.state = "idle"
        self.target = None
        self.move_seq = None
        self.move_line = None
        self._samples.clear()
        self._side = None
        self._last_surface = None
        self._was_steady = False
        if why:
            self.say(t, why)

    # --- inputs ----------------------------------------------------------------------

    def on_frame(self, frame: HandFrame) -> list[PointingFeedback]:
        """One hand frame (G). While pointing: one feedback with the live spot; else []."""
        t = frame.timestamp
        self._last_t = t
        if self.state in ("confirmed", "moving"):
            return []
        hand = self._pointing_hand(frame)
        if hand is None:
            if self.state == "pointing" and t - self._last_seen > self.lost_after:
                self._to_idle(t, "pointing ended")
            return []
        ray = pointing_ray(hand, self.joints)
        if ray is None:
            return []
        self._last_seen = t
        if self.state == "idle" or hand.side != self._side:
            self._samples.clear()
            self.state = "pointing"
            self._side = hand.side
            self.say(t, f"pointing with the {hand.side} hand")
        hit = self.cell.hit(ray[0], ray[1], robot=self.robot)
        self._samples.append(_Sample(t, hit, hand.finger("thumb").extended))
        horizon = t - max(4.0 * self.window, 1.0)
        while self._samples and self._samples[0].t < horizon:
            self._samples.popleft()
        hits, drift, spread, reason = self._judge(self._window(t))
        steady = hits is not None
        surface = hit.surface if hit is not None else None
        if surface != self._last_surface:
            self.say(t, f"pointing at {surface}" if surface else f"pointing at nothing: {reason}")
            self._last_surface = surface
        if steady and not self._was_steady and hit is not None:
            self.say(t, f"steady on {surface} at G ({_mm(hit.point_G)}) mm: make the pistol "
                        "to go there")
        self._was_steady = steady
        return [PointingFeedback(
            t=t, state=self.state, side=hand.side, surface=surface,
            point_G=hit.point_G if hit is not None else None,
            point_base=hit.point_base if hit is not None else None,
            steadiness=drift, spread=spread, steady=steady, reason=reason)]

    def on_event(self, ev: GestureEvent) -> list[Command]:
        """A gesture event: the confirm's ``start`` may send exactly one MOVE; a stop ends all."""
        self._last_t = max(self._last_t, ev.t)
        if ev.is_stop:
            if ev.phase == "start" and self.state in ("confirmed", "moving"):
                self._to_idle(ev.t, f"{ev.gesture}: the move to the pointed spot is cancelled")
            elif ev.phase == "start":
                self._to_idle(ev.t)
            return []
        if ev.gesture == self.confirm and ev.phase == "progress" and self.state == "pointing":
            self.say(ev.t, f"{ev.gesture}: confirming {100 * (ev.progress or 0.0):.0f}%, keep "
                           "the thumb out")
            return []
        if ev.gesture != self.confirm or ev.phase != "start":
            return []
        if self.state in ("confirmed", "moving"):
            where = _mm(self.target.point_G) if self.target is not None else "?"
            self.say(ev.t, f"{ev.gesture} ignored: already moving to G ({where}) mm; wait for "
                           "it to finish")
            return []
        if self.state == "idle" or not self._samples:
            self.say(ev.t, f"{ev.gesture} ignored: point at a spot first, then make the pistol")
            return []
        curled = [s.t for s in self._samples if not s.thumb_out]
        end = curled[-1] if curled else self._samples[-1].t
        picked = self._window(end)
        hits, drift, spread, reason = self._judge(picked)
        if hits is None:
            self.say(ev.t, f"{ev.gesture}: nothing moves: {reason}")
            return []
        surf = self.cell.surfaces[hits[0].surface]
        mean_g = np.mean([h.point_G for h in hits], axis=0)
        goal_g = mean_g + surf.standoff * hits[-1].normal_G
        approach = surf.approach if surf.approach is not None else self.approach
        p_out = self.cell.to_base(goal_g, self.robot) if self.frame == "base" else goal_g
        line = self._fill(p_out, approach)
        try:
            parse_request(line)
        except ProtocolError as e:
            self.say(ev.t, f"{ev.gesture}: nothing moves: the target gives a bad MOVE "
                           f"({e.code.value}: {e.message})")
            return []
        self.target = Hit(surf.name, goal_g, hits[-1].distance, hits[-1].normal_G,
                          point_base=self.cell.to_base(goal_g, self.robot)
                          if self.robot is not None else None, robot=self.robot)
        self.last_confirmation = Confirmation(
            t=ev.t, surface=surf.name, spot_G=mean_g, goal_G=goal_g,
            goal_base=self.target.point_base, window=(picked[0].t, picked[-1].t), drift=drift,
            spread=spread, line=line)
        self.state = "confirmed"
        self.move_line = line
        self.move_seq = None
        self.say(ev.t, f"{ev.gesture}: go to {surf.name} at G ({_mm(mean_g)}) mm "
                       f"(drift {drift * 1000:.1f} mm, spread {spread * 1000:.1f} mm) → {line}")
        return [Command(line, "motion", ev.gesture, ev.t, ev.arrival_ns)]

    def on_decoder_reply(self, reply: str | Ok | Err) -> None:
        """The decoder's reply to the MOVE this machine sent (a line or a parsed reply)."""
        r = parse_reply(reply) if isinstance(reply, str) else reply
        if self.state != "confirmed":
            return
        t = self._last_t
        if isinstance(r, Ok):
            self.state = "moving"
            self.move_seq = r.seq
            self.say(t, "moving to the pointed spot")
        elif isinstance(r, Err):
            if r.code.value == "LIMIT":
                self._to_idle(t, f"the robot cannot reach that spot ({r.message}): point "
                                 "somewhere else")
            else:
                self._to_idle(t, f"the MOVE was refused: {r.code.value} {r.message}")

    def on_decoder_event(self, ev: Event | str) -> None:
        """An unsolicited decoder event: ``DONE`` / ``ABORTED`` of our MOVE end it."""
        e: Reply = parse_reply(ev) if isinstance(ev, str) else ev
        if not isinstance(e, Event) or e.name not in ("DONE", "ABORTED"):
            return
        if self.state not in ("confirmed", "moving"):
            return
        seq = e.get("seq")
        if self.move_seq is not None and seq is not None and seq != str(self.move_seq):
            return
        t = self._last_t
        if e.name == "DONE":
            where = _mm(self.target.point_G) if self.target is not None else "?"
            self._to_idle(t, f"reached the pointed spot, G ({where}) mm")
        else:
            self._to_idle(t, f"the move was aborted ({e.get('reason', 'no reason given')})")

    def on_move_lost(self, t: float, why: str) -> None:
        """The MOVE's reply never came (link lost or timed out): back to idle."""
        if self.state in ("confirmed", "moving"):
            self._to_idle(t, f"the move is lost ({why}); the decoder halts the robot")

    def on_link_down(self, t: float) -> None:
        """The link dropped: whatever was moving is the decoder's to stop."""
        self.on_move_lost(t, "link lost")


def _mm(p: Iterable[float] | None) -> str:
    if p is None:
        return "?"
    return ", ".join(f"{float(c) * 1000:.0f}" for c in p)
