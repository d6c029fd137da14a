"""Two hand sensors as one: per-finger features, element actions and Algorithm 1 of the
multi-Leap paper (../shared/papers/multi-leapmotion-fusion.md, §3; reading notes 1.1 e–h).

Pure and incremental: :meth:`HandFusion.push` takes one sensor's frame (in G, its
calibration applied) and the caller's clock, and returns one fused :class:`HandFrame` in G,
an ordinary frame that every recognizer reads unchanged (or :meth:`HandFusion.update` per
sensor frame and :meth:`HandFusion.fused` on the caller's tick, the reading notes' 100 Hz,
which costs one fused frame per tick instead of one per sensor frame). Nothing here sleeps
or reads a clock; one thread calls it.

Per sensor j and hand side, every frame:

1. **Features** (:func:`finger_features`, from joint positions, never the SDK's flags).
   The palm frame is d (hand direction), n (palm normal, made ⟂ d) and the thumb-side axis
   t = ±d × n (+ for a right hand). Bones u₁..u₃ (proximal, middle, distal) are the unit
   vectors MCP→PIP→DIP→tip; the metacarpal direction is d for every finger (protocol v6
   has no carpal positions; for the thumb, whose metacarpal the paper takes as 0-length,
   the anatomical splay then sits in its θ_l: fusion compares a sensor with the other, so a
   constant offset is harmless). θ_l = atan2(u₁·t, u₁·d), the MCP lateral angle in the palm
   plane (signed, + toward the thumb). The flexion plane is spanned by w = cos θ_l d +
   sin θ_l t and n, its axis a = unit(w × n); the joint angles are signed angles about a,
   MCP = ∠(w, u₁), PIP = ∠(u₁, u₂), DIP = ∠(u₂, u₃), ∠(x, y) = atan2(a·(x × y), x·y), and
   θ_s = MCP + PIP + DIP (rad, + toward the palm; a fist is ≈ 4.3 rad).
2. **Palm angle** θ_p = ∠(palm normal, −Y of that sensor), both in G: 0 with the palm flat
   facing the sensor (§2.1).
3. **Smoothing and status** over the last ``window`` (5) raw samples of each feature: the
   average (the paper's recursive average, computed over the window) and the short-time
   energy, here the *variance* of the raw window in rad² (``energy_threshold`` 0.0008 rad²
   means σ ≈ 1.6°; the paper does not define its energy). STABLE when the energy is below
   the threshold, else RISING or DECLINE by the sign of the change across the window
   (newest − oldest raw sample), with hysteresis: a dynamic status keeps its direction
   until the change reverses by more than ``direction_hysteresis``. A feature with fewer
   than ``window`` samples (start, a finger the sensor lost) reports no element action:
   it counts as STABLE.

Per feature, the two sensors' statuses then give the fused value by **Algorithm 1**
(:func:`algorithm1`), the first sensor given being the paper's B (it wins ties):

- both STABLE: the last fused value is held. The paper's loop leaves θ unassigned there;
  *completed*: (i) when an action ends, the value is recorded as the status becomes stable
  again (§3.2): the rule of the last dynamic statuses applied to the current averages;
  (ii) while held, the value follows the palm sensor's drift (the change of its average
  from one frame to the next) and keeps the correction the last action made. A slow drift
  (under 0.0008 rad² in 5 frames at 110 Hz, i.e. under ~1.6° a frame, e.g. the thumb's
  lateral angle while it curls) never becomes an element action, and a value frozen at the
  last action would go stale for good. Before any value exists: the palm sensor's average;
- both RISING: the larger average; both DECLINE: the smaller;
- B moving, S STABLE: B's average; B STABLE, S moving: S's average;
- one RISING, one DECLINE: the average of the sensor with the smaller θ_p, B when
  ^Bθ_p ≤ ^Sθ_p *and S otherwise*: the printed algorithm has no else branch, and
  completing it with S is the only reading that takes "the sensor with the smaller angle".

**Occlusion** (``FusionConfig.occlusion``, on by default; off is Algorithm 1 as above).
The paper's rules assume a sensor's element actions are the hand's; a Leap that cannot see
a finger reports the SDK's guess (a finger drifting toward its model's pose, flickering at
the edge of sight), and the printed rules take it: "B moving, S stable → B" hands the fused
value to the blind sensor, and "both RISING → the larger" to the noisier one (on the
simulation, Algorithm 1 as printed fused the palm-up grasp worse than the side sensor
alone). So each sensor's *line of sight* to each finger (:func:`line_of_sight`, on the last
fused hand, from the sensor's position in G: the segment to the PIP, DIP and tip crossing
neither the palm nor another finger's bones, a finger in sight when ≥ ``seen_fraction`` of
the three are) is a per-sensor, per-finger confidence the rules consult, unchanged:

- a finger out of a sensor's sight gives no element action from that sensor (its status
  counts as STABLE for Algorithm 1 and for the start and end of actions);
- both STABLE (where the printed loop assigns nothing): the *best view* of each finger, the
  average of the sensor with the smaller θ_p if it sees the finger, else of the other if it
  does, rather than holding the last fused value (which keeps the max/min rule's pick of
  the noisier sensor at the key point); held and following the drift of the palm sensor
  only for a finger neither sees. θ_p is the arbiter the paper itself uses (its mixed rule,
  the palm pose).
With ``occlusion=False`` both-STABLE keeps the completions (i) and (ii) above. Departures
from the paper, all documented here and in ``FusionConfig``: the line-of-sight gate and the
best view at rest; ``trust_palm_deg`` (a palm gate, off by default) is a coarser version.

**Element actions** (:class:`ElementAction`): per side and feature, an action starts when
the first sensor leaves STABLE and ends when the last one returns (Fig. 7b: this absorbs the
sensors' delay without timestamps); its start and end fused values are recorded.

**The fused hand.** Palm pose (position, normal, direction, velocity, confidence) from the
*palm sensor*: the one with the smaller θ_p, switching only when the other's is smaller by
``palm_hysteresis_deg`` (10°). Each finger is rebuilt on the palm sensor's finger from the
fused angles: its bones are turned about the palm normal by Δθ_l and then about the flexion
axis by k·Δθ_s/3 for bone k (the difference spread evenly over MCP, PIP and DIP), keeping
the MCP position and the bone lengths, where Δ = fused − that sensor's raw angle; so two
identical sensors give back their input. (Fingers 2–5 bend in the plane of w and n, so the
rebuilt finger has the fused angles exactly; the thumb curls across the palm, out of that
plane, and gets them to within a few degrees.) The extended flags, grab and pinch are recomputed
from the fused geometry: extended when the MCP→tip chord is within ``extended_chord_deg``
(40°, the performer's rule) of w; grab = clip((mean curl of fingers 2–5 − 0.05) / 0.85),
curl = θ_s / :data:`FIST_THETA_S`; pinch = clip(1 − (d − 0.02 m) / 0.05 m), d the shortest
thumb-tip to fingertip distance (both the performer's definitions, hand size 1). The fused
hand keeps one ``hand_id`` while either sensor sees that side.

**Degrading.** A sensor whose last frame is older than ``stale_after`` s of the caller's
clock is dropped (its windows reset, an event ``stale`` recorded, ``live`` when it
returns); with one sensor the fused hand is that sensor's, its fingers unchanged (Δ = 0),
flags recomputed. A hand side one sensor does not report is fused from the other alone; a
finger the palm sensor does not track (NaN joints) is rebuilt on the other sensor's.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gesture_bridge.errors import GestureBridgeError
from gesture_bridge.frames import FINGER_NAMES, Finger, Hand, HandFrame

__all__ = [
    "FIST_THETA_S",
    "ElementAction",
    "FusionConfig",
    "FusionError",
    "FusionEvent",
    "HandFusion",
    "Status",
    "algorithm1",
    "finger_features",
    "line_of_sight",
    "palm_angle",
    "rebuild_fingers",
]

#: θ_s of the performer's full curl (80° + 100° + 65°), rad: curl 1 for grab strength.
FIST_THETA_S = math.radians(245.0)

FEATURES: tuple[str, ...] = tuple(f"theta_s_{f}" for f in FINGER_NAMES) + tuple(
    f"theta_l_{f}" for f in FINGER_NAMES)
"""The 10 fused features, in their array order: θ_s then θ_l, thumb to pinky."""


class FusionError(GestureBridgeError, ValueError):
    """A fusion that cannot be set up, or a frame it cannot take (unknown sensor, not in G)."""


class Status(enum.IntEnum):
    """A feature's element-action status (Algorithm 1)."""

    DECLINE = -1
    STABLE = 0
    RISING = 1


@dataclass(frozen=True, slots=True)
class FusionConfig:
    """Parameters of :class:`HandFusion` (see the module docstring)."""

    window: int = 5
    """Samples in the averaging and energy window (the paper's 5 frames)."""
    energy_threshold: float = 0.0008
    """STABLE below this variance of the raw window, rad² (the paper's 0.0008)."""
    direction_hysteresis: float = math.radians(0.5)
    """A dynamic status flips direction only past this reverse change across the window, rad."""
    palm_hysteresis_deg: float = 10.0
    """The palm sensor changes when the other's θ_p is smaller by this much, degrees."""
    stale_after: float = 0.1
    """A sensor silent for longer than this (s, caller's clock) is dropped until it returns."""
    extended_chord_deg: float = 40.0
    occlusion: bool = True
    """Consult each sensor's line of sight to each finger (:func:`line_of_sight`, on the
    last fused hand): a finger a sensor cannot see gives no element action from that sensor,
    and the held value follows the drift of a sensor that sees it (module docstring,
    *Occlusion*). False: Algorithm 1 on every sensor's statuses, as the paper prints it."""
    finger_radius: float = 0.009
    """Radius of a finger's bones for :func:`line_of_sight`, m (a finger ~18 mm thick)."""
    palm_half: tuple[float, float] = (0.045, 0.040)
    """Half length (along d) and half width (along t) of the palm for :func:`line_of_sight`,
    m (a palm 90 x 80 mm)."""
    seen_fraction: float = 0.5
    """A sensor sees a finger when at least this fraction of its PIP, DIP and tip are in
    its line of sight."""
    trust_palm_deg: float | None = None
    """None: Algorithm 1 exactly. A number: a sensor whose θ_p is above it (the palm turned
    away: the paper's §2.1 has one sensor working well below 60°, finger occlusion near 90°,
    palm occlusion near 180°) counts as STABLE for Algorithm 1 and the element actions, so
    that a finger it flickers on or guesses cannot take the fused value from the sensor that
    sees it (an extension of the paper, not its rule)."""

    def __post_init__(self) -> None:
        if self.window < 2:
            raise FusionError(f"FusionConfig.window must be >= 2, got {self.window}")
        if self.trust_palm_deg is not None and not (0.0 < self.trust_palm_deg <= 180.0):
            raise FusionError("FusionConfig.trust_palm_deg must be in (0, 180] or None, got "
                              f"{self.trust_palm_deg!r}")
        if not 0.0 < self.seen_fraction <= 1.0:
            raise FusionError("FusionConfig.seen_fraction must be in (0, 1], got "
                              f"{self.seen_fraction!r}")
        if len(self.palm_half) != 2 or not all(math.isfinite(h) and h > 0.0
                                                for h in self.palm_half):
            raise FusionError("FusionConfig.palm_half must be two lengths > 0 (m), got "
                              f"{self.palm_half!r}")
        for name in ("energy_threshold", "direction_hysteresis", "palm_hysteresis_deg",
                     "stale_after", "extended_chord_deg", "finger_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise FusionError(f"FusionConfig.{name} must be finite and >= 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class ElementAction:
    """One fused element action of one feature: stable → dynamic → stable."""

    side: str
    feature: str
    """One of :data:`FEATURES`, e.g. ``theta_s_index``."""
    start: float
    """Caller's clock when the first sensor left STABLE, s."""
    end: float
    """When the last sensor returned to STABLE, s."""
    start_value: float
    """Fused value before the action, rad."""
    end_value: float
    """Fused value at its end, rad."""


@dataclass(frozen=True, slots=True)
class FusionEvent:
    """A sensor dropped (``stale``) or back (``live``), at the caller's time ``t``."""

    t: float
    sensor: str
    kind: str


# --- features -----------------------------------------------------------------------------
#
# The arithmetic of every step below is a compiled kernel of :mod:`._fusion_kernels` (one call
# per frame or fused hand, on plain arrays): on arrays of five fingers the cost of numpy is
# the number of its calls, not the arithmetic, and ~400 calls a pair of frames were ~50× the
# 50 µs of issue 12 (``python tools/eval_fusion.py --bench``). The kernels are imported on
# first use (numba's import takes ~0.6 s: a controller without two hand sensors never pays
# it) and compiled once, then cached beside their module.

_KERNELS = None


def _kernels():  # noqa: ANN202 (the module)
    global _KERNELS
    if _KERNELS is None:
        from gesture_bridge.tracking import _fusion_kernels
        _KERNELS = _fusion_kernels
    return _KERNELS


class _Geometry:
    """A hand's joints, palm axes, bones, features (θ_s, θ_l) and, for the sensor that saw
    it, palm angle θ_p, in one flat array (module docstring, steps 1 and 2;
    :func:`._fusion_kernels.geometry`)."""

    __slots__ = ("geo",)

    def __init__(self, hand: Hand, axis: _SensorAxis | None = None) -> None:
        k = _kernels()
        self.geo = np.empty(k.GEO)
        f0, f1, f2, f3, f4 = hand.fingers
        k.geometry(self.geo, f0.joints, f1.joints, f2.joints, f3.joints, f4.joints,
                   np.asarray(hand.direction, dtype=float),
                   np.asarray(hand.palm_normal, dtype=float), hand.side == "right",
                   _MINUS_Y if axis is None else axis.minus_y,
                   1.0 if axis is None else axis.norm)

    @property
    def raw(self) -> np.ndarray:
        """(θ_s, θ_l), (10,) rad."""
        return self.geo[:10]

    @property
    def theta_s(self) -> np.ndarray:
        return self.geo[:5]

    @property
    def theta_l(self) -> np.ndarray:
        return self.geo[5:10]

    @property
    def joints(self) -> np.ndarray:
        k = _kernels()
        return self.geo[k.JOINTS:k.PALM_ANGLE].reshape(5, 4, 3)

    @property
    def axes(self) -> np.ndarray:
        """Rows d, n, t."""
        k = _kernels()
        return self.geo[k.AXES:k.BONES].reshape(3, 3)

    @property
    def d(self) -> np.ndarray:
        return self.axes[0]

    @property
    def n(self) -> np.ndarray:
        return self.axes[1]

    @property
    def t(self) -> np.ndarray:
        return self.axes[2]


_MINUS_Y = np.array([0.0, -1.0, 0.0])


def finger_features(hand: Hand) -> tuple[np.ndarray, np.ndarray]:
    """(θ_s, θ_l), each (5,) rad, thumb to pinky; NaN for a finger the sensor did not track."""
    g = _Geometry(hand)
    return g.theta_s, g.theta_l


class _SensorAxis:
    """A sensor's −Y axis in G and its length, for :func:`palm_angle`."""

    __slots__ = ("minus_y", "norm")

    def __init__(self, t_g_sensor: np.ndarray) -> None:
        self.minus_y = -np.asarray(t_g_sensor, dtype=float)[:3, 1]
        self.norm = float(np.linalg.norm(self.minus_y))

    def angle(self, palm_normal: np.ndarray) -> float:
        x, y, z = np.asarray(palm_normal, dtype=float).tolist()
        r = math.sqrt(x * x + y * y + z * z)
        r = r if r > 0.0 else 1.0
        m = self.minus_y
        c = (x / r * m[0] + y / r * m[1] + z / r * m[2]) / self.norm
        return math.acos(max(-1.0, min(1.0, float(c))))


def palm_angle(palm_normal: np.ndarray, t_g_sensor: np.ndarray) -> float:
    """θ_p (rad): the angle between a palm normal in G and the sensor's −Y axis in G."""
    return _SensorAxis(t_g_sensor).angle(palm_normal)


def line_of_sight(joints: np.ndarray, palm: np.ndarray, d: np.ndarray, n: np.ndarray,
                  t: np.ndarray, origin: np.ndarray, *, radius: float = 0.009,
                  half: tuple[float, float] = (0.045, 0.040)) -> np.ndarray:
    """(5,): the fraction of each finger's PIP, DIP and tip that a sensor at ``origin`` (G)
    has in sight: the segment from ``origin`` to the joint crosses neither the palm (the
    rectangle ``half`` about ``palm`` in the plane of d and t, normal n) nor comes within
    ``radius`` of another finger's bones (``joints`` (5, 4, 3), MCP..tip, in G), the
    closest points of the two segments clipped to them. One viewpoint, the sensor's centre;
    a joint that is not finite is not in sight."""
    f = np.ascontiguousarray
    return _kernels().line_of_sight(f(joints, dtype=float), f(palm, dtype=float),
                                    np.array((d, n, t), dtype=float), f(origin, dtype=float),
                                    float(radius), float(half[0]), float(half[1]))


def _fingers(hand: Hand, joints: np.ndarray, direction: np.ndarray,
             bits: list[int]) -> tuple[Finger, ...]:
    """``hand``'s fingers with the rebuilt ``joints`` and distal ``direction`` and the flags
    of :func:`._fusion_kernels.rebuild` (``bits``: extended 0..4, tracked 5..9); an untracked
    finger stays as it was."""
    return tuple([Finger(f.name, e == 1, j, d) if ok else f
                  for f, j, d, e, ok in zip(hand.fingers, joints, direction, bits[:5], bits[5:])])


_NO_SIGHT = np.empty(0)


def rebuild_fingers(hand: Hand, theta_s: np.ndarray, theta_l: np.ndarray,
                    extended_chord_deg: float = 40.0,
                    geometry: _Geometry | None = None) -> tuple[Finger, ...]:
    """``hand``'s fingers turned to the angles (θ_s, θ_l) (see the module docstring), with
    their extended flags recomputed from the new geometry. Untracked fingers stay as they are.
    ``geometry``: ``hand``'s, if already computed."""
    g = geometry if geometry is not None else _Geometry(hand)
    fused = np.concatenate((np.asarray(theta_s, dtype=float), np.asarray(theta_l, dtype=float)))
    joints, distal, bits = np.empty((5, 4, 3)), np.empty((5, 3)), np.empty(10, dtype=np.int64)
    _kernels().rebuild(g.geo, fused, joints, distal, bits,
                       math.cos(math.radians(extended_chord_deg)), FIST_THETA_S, _NO_SIGHT,
                       np.asarray(hand.palm_position, dtype=float))
    return _fingers(hand, joints, distal, bits.tolist())


# --- Algorithm 1 --------------------------------------------------------------------------

_STABLE, _RISING, _DECLINE = int(Status.STABLE), int(Status.RISING), int(Status.DECLINE)


def algorithm1(status_b: np.ndarray | int, status_s: np.ndarray | int,
               avg_b: np.ndarray | float, avg_s: np.ndarray | float, palm_b: float,
               palm_s: float, held: np.ndarray | float) -> np.ndarray:
    """The fused feature values by Algorithm 1 (module docstring), element-wise over arrays
    of statuses (:class:`Status` values) and averages; ``palm_*`` are θ_p (rad). The table
    itself is :data:`._fusion_kernels.RULE_B` / ``RULE_S``."""
    sb, ss, ab, as_, h = np.broadcast_arrays(np.asarray(status_b, dtype=np.int64),
                                             np.asarray(status_s, dtype=np.int64),
                                             np.asarray(avg_b, dtype=float),
                                             np.asarray(avg_s, dtype=float),
                                             np.asarray(held, dtype=float))
    out = _kernels().algorithm1(sb.ravel(), ss.ravel(), ab.ravel(), as_.ravel(),
                                float(palm_b), float(palm_s), h.ravel())
    return out.reshape(sb.shape)


class _Track:
    """One sensor's window of the 10 features of one hand side
    (:func:`._fusion_kernels.track_update`, in place)."""

    __slots__ = ("avg", "buf", "count", "meta", "ready", "status")

    def __init__(self, window: int) -> None:
        self.buf = np.zeros((window, 10))
        self.meta = np.zeros(2, dtype=np.int64)
        """[the next slot of ``buf``, 1 when every feature has ``window`` samples]."""
        self.count = np.zeros(10, dtype=np.int64)
        self.ready = np.zeros(10, dtype=bool)
        self.avg = np.full(10, math.nan)
        self.status = np.zeros(10, dtype=np.int64)

    def observe(self, hand: Hand, axis: _SensorAxis, config: FusionConfig) -> np.ndarray:
        """``hand``'s geometry (:class:`_Geometry`'s array) as ``axis``'s sensor sees it, taken
        into the window."""
        k = _kernels()
        geo = np.empty(k.GEO)
        f0, f1, f2, f3, f4 = hand.fingers
        k.observe(geo, f0.joints, f1.joints, f2.joints, f3.joints, f4.joints,
                  np.asarray(hand.direction, dtype=float),
                  np.asarray(hand.palm_normal, dtype=float), hand.side == "right",
                  axis.minus_y, axis.norm, self.buf, self.meta, self.count, self.ready,
                  self.status, self.avg, config.energy_threshold,
                  config.direction_hysteresis)
        return geo


class _Side:
    """What the fusion holds of one hand side between frames (:func:`._fusion_kernels.step`'s
    state, and the last fused hand for the line of sight), forgotten when both sensors lose
    that hand."""

    __slots__ = ("flags", "hand_id", "palm_sensor", "sight", "state")

    def __init__(self, hand_id: int) -> None:
        k = _kernels()
        self.state = np.zeros((k.ROWS, 10))
        self.flags = np.array([0, -1], dtype=np.int64)
        self.sight = np.zeros(k.SIGHT)
        self.hand_id = hand_id
        self.palm_sensor: str | None = None

    def one_sensor(self, held: np.ndarray | None) -> None:
        """One sensor sees this side: ``held`` (or what was), no action, no drift reference."""
        k = _kernels()
        if held is not None:
            self.state[k.HELD] = held
            self.flags[k.HAS_HELD] = 1
        self.state[k.ACTIVE] = 0.0
        self.state[k.PREV_B] = 0.0
        self.state[k.PREV_S] = 0.0
        self.flags[k.LAST_PALM] = -1


# --- the fusion ---------------------------------------------------------------------------

class HandFusion:
    """Frames of two calibrated hand sensors in, one fused :class:`HandFrame` out.

    ``sensors``: ``T_G_sensor`` (4×4) of exactly two sensors by name, the paper's B first
    (it wins Algorithm 1's ties). Frames must already be in G.
    """

    def __init__(self, sensors: Mapping[str, np.ndarray],
                 config: FusionConfig | None = None) -> None:
        if len(sensors) != 2:
            raise FusionError(f"fusion needs exactly two sensors, got {list(sensors)}")
        self.names: tuple[str, str] = tuple(sensors)  # type: ignore[assignment]
        self.transforms = {k: np.asarray(v, dtype=float) for k, v in sensors.items()}
        self._origins = np.array([v[:3, 3] for v in self.transforms.values()], dtype=float)
        """Rows B, S: each sensor's position in G, for the line of sight."""
        self._axes = {k: _SensorAxis(v) for k, v in self.transforms.items()}
        self.config = config if config is not None else FusionConfig()
        self._k = _kernels()
        self._cos_chord = math.cos(math.radians(self.config.extended_chord_deg))
        self._bits = np.zeros(10, dtype=np.int64)
        self._occlusion = bool(self.config.occlusion)
        limit = self.config.trust_palm_deg
        self._trust_palm = None if limit is None else math.radians(limit)
        self._hysteresis = math.radians(self.config.palm_hysteresis_deg)
        self._obs: dict[str, tuple[tuple[Hand, np.ndarray] | None, ...]] = {
            s: (None, None) for s in self.names}
        """Per sensor, its latest frame's left and right hands with their geometry (the
        array of :class:`_Geometry`)."""
        self._seen: dict[str, float | None] = dict.fromkeys(self.names)
        self._tracks: dict[tuple[str, str], _Track] = {}
        self._sides: dict[str, _Side] = {}
        self._next_id = 1
        self._dropped: set[str] = set()
        self.actions: list[ElementAction] = []
        """Finished element actions, oldest first (the caller drains it)."""
        self.events: list[FusionEvent] = []
        """Sensors dropped and back, oldest first (the caller drains it)."""

    def live(self, now: float) -> list[str]:
        """The sensors heard from within ``stale_after`` of ``now``."""
        b, s = self.names
        tb, ts, limit = self._seen[b], self._seen[s], self.config.stale_after
        live_b = tb is not None and now - tb <= limit
        live_s = ts is not None and now - ts <= limit
        return [b, s] if live_b and live_s else [b] if live_b else [s] if live_s else []

    def statuses(self, sensor: str, side: str) -> np.ndarray | None:
        """The 10 features' :class:`Status` values of ``sensor``'s ``side`` hand (order of
        :data:`FEATURES`), or None when that sensor has no window of that hand."""
        track = self._tracks.get((sensor, side))
        return None if track is None else track.status.copy()

    def palm_sensor(self, side: str) -> str | None:
        """The sensor the ``side`` hand's palm pose comes from now."""
        state = self._sides.get(side)
        return None if state is None else state.palm_sensor

    def push(self, sensor: str, frame: HandFrame, now: float | None = None) -> HandFrame:
        """:meth:`update` then :meth:`fused`: one fused frame per sensor frame."""
        t = self.update(sensor, frame, now)
        return self.fused(t, arrival_ns=frame.arrival_ns)

    def update(self, sensor: str, frame: HandFrame, now: float | None = None) -> float:
        """Take ``sensor``'s ``frame`` (in G) at the caller's time ``now`` (s): its features
        and statuses. Returns the time used. ``now`` defaults to the frame's arrival time
        (``arrival_ns``, the local monotonic clock every source stamps, common to both
        sensors), or, for a frame without one (0: read with ``iter_frames``), its sensor
        timestamp, which is right only when both sensors share a clock (one recording)."""
        if sensor not in self.transforms:
            raise FusionError(f"unknown sensor {sensor!r} (fusing {', '.join(self.names)})")
        if frame.frame_id != "G":
            raise FusionError(f"sensor {sensor}: fusion takes frames in G, got frame_id "
                             f"{frame.frame_id!r}; apply its calibration first")
        if now is not None:
            t = float(now)
        else:
            t = frame.arrival_ns * 1e-9 if frame.arrival_ns > 0 else frame.timestamp
        self._seen[sensor] = t
        self._refresh(t)
        left = right = None
        for hand in frame.hands:   # the first of each side, as HandFrame.hand gives it
            if hand.side == "right":
                right = right or hand
            elif hand.side == "left":
                left = left or hand
        obs = []
        for side, hand in (("left", left), ("right", right)):
            key = (sensor, side)
            if hand is None:
                self._tracks.pop(key, None)
                obs.append(None)
                continue
            track = self._tracks.get(key)
            if track is None:
                track = self._tracks[key] = _Track(self.config.window)
            obs.append((hand, track.observe(hand, self._axes[sensor], self.config)))
        self._obs[sensor] = tuple(obs)
        return t

    def fused(self, now: float, *, arrival_ns: int = 0) -> HandFrame:
        """The fused frame at the caller's time ``now`` from each live sensor's latest frame;
        its ``timestamp`` is ``now`` (the sensors' own clocks differ, so the fused frame keeps
        the one clock its caller fuses on).
        Algorithm 1 and the element actions advance at each call: call it after every
        :meth:`update` (as :meth:`push` does) or on a fixed tick. No live sensor: no hands."""
        live = self._refresh(now)
        hands = []
        obs = [self._obs[s] for s in live]
        for i, side in enumerate(("left", "right")):
            seen = [(s, o[i]) for s, o in zip(live, obs) if o[i] is not None]
            if not seen:  # the hand is gone: what is held of it goes too
                if side in self._sides:
                    del self._sides[side]
                continue
            hands.append(self._fuse_side(side, seen, now))
        return HandFrame(timestamp=now, hands=tuple(hands), arrival_ns=arrival_ns, frame_id="G")

    def _refresh(self, t: float) -> list[str]:
        """The live sensors at ``t``; records ``stale``/``live`` events, resets dropped windows."""
        live = self.live(t)
        if len(live) == 2 and not self._dropped:
            return live
        for s in self.names:
            if s in live and s in self._dropped:
                self._dropped.discard(s)
                self.events.append(FusionEvent(t, s, "live"))
            elif s not in live and self._seen[s] is not None and s not in self._dropped:
                self._dropped.add(s)
                self.events.append(FusionEvent(t, s, "stale"))
                for side in ("left", "right"):
                    self._tracks.pop((s, side), None)
        return live

    # -- one side

    def _fuse_side(self, side: str, seen: list[tuple[str, tuple[Hand, np.ndarray]]],
                   now: float) -> Hand:
        """``seen``: (sensor, (hand, its geometry array)) of the live sensors that see
        ``side``, B first."""
        k = self._k
        state = self._sides.get(side)
        if state is None:
            state = self._sides[side] = _Side(self._next_id)
            self._next_id += 1
        joints, distal, bits = np.empty((5, 4, 3)), np.empty((5, 3)), self._bits
        if len(seen) == 1:
            palm, (ref, geo) = seen[0]
            state.palm_sensor = palm
            raw = geo[:10]
            track = self._tracks.get((palm, side))
            state.one_sensor(None if track is None else np.where(track.ready, track.avg, raw))
            grab, pinch = k.rebuild(geo, raw, joints, distal, bits, self._cos_chord,
                                    FIST_THETA_S, state.sight if self._occlusion else _NO_SIGHT,
                                    ref.palm_position)
        else:
            # the palm sensor: the smaller θ_p, changing only past the hysteresis
            (b, (hand_b, geom_b)), (s, (hand_s, geom_s)) = seen
            angle_b = geom_b.item(k.PALM_ANGLE)
            angle_s = geom_s.item(k.PALM_ANGLE)
            palm = state.palm_sensor
            if palm is None:
                palm = b if angle_b <= angle_s else s
            elif palm == b:
                palm = s if angle_s < angle_b - self._hysteresis else b
            else:
                palm = b if angle_b < angle_s - self._hysteresis else s
            state.palm_sensor = palm
            ref, geo = (hand_b, geom_b) if palm == b else (hand_s, geom_s)
            if geo.item(k.ALL_TRACKED) != 1.0:
                # a finger the palm sensor lost is taken from the other sensor (both in G)
                other = hand_s if palm == b else hand_b
                ref = dataclasses.replace(ref, fingers=tuple(
                    f if np.all(np.isfinite(f.joints)) else g
                    for f, g in zip(ref.fingers, other.fingers, strict=True)))
                geo = _Geometry(ref).geo
            grab, pinch = self._algorithm(side, state, palm == b, angle_b, angle_s, now,
                                          geo, ref, joints, distal)
        fingers = _fingers(ref, joints, distal, bits.tolist())
        return Hand(ref.side, ref.palm_position.copy(), ref.palm_normal.copy(),
                    ref.direction.copy(), ref.palm_velocity.copy(), grab, fingers, pinch,
                    ref.confidence, state.hand_id)

    def _algorithm(self, side: str, state: _Side, palm_is_b: bool, angle_b: float,
                   angle_s: float, now: float, geo: np.ndarray, ref: Hand,
                   joints: np.ndarray, distal: np.ndarray) -> tuple[float, float]:
        """Algorithm 1 with its completions and the line-of-sight gate, one step of one side,
        and the fingers rebuilt on the fused angles into ``joints`` and ``distal``
        (:func:`._fusion_kernels.fuse`). Returns (grab, pinch)."""
        tracks, (b, s) = self._tracks, self.names
        tb, ts = tracks.get((b, side)), tracks.get((s, side))
        stat_b, avg_b = (tb.status, tb.avg) if tb is not None else (_NO_STATUS, _NO_VALUE)
        stat_s, avg_s = (ts.status, ts.avg) if ts is not None else (_NO_STATUS, _NO_VALUE)
        limit = self._trust_palm
        if limit is not None:
            if angle_b > limit:
                stat_b = _NO_STATUS
            if angle_s > limit:
                stat_s = _NO_STATUS
        k, cfg, st = self._k, self.config, state.state
        ending, grab, pinch = k.fuse(
            st, state.flags, state.sight, geo, ref.palm_position, stat_b, stat_s, avg_b,
            avg_s, angle_b, angle_s, palm_is_b, self._occlusion, self._origins,
            cfg.finger_radius, cfg.palm_half[0], cfg.palm_half[1], cfg.seen_fraction, now,
            joints, distal, self._bits, self._cos_chord, FIST_THETA_S)
        if ending:
            fused = st[k.HELD]
            for j in np.flatnonzero(st[k.ENDING]).tolist():
                self.actions.append(ElementAction(
                    side=side, feature=FEATURES[j], start=float(st[k.START, j]), end=now,
                    start_value=float(st[k.START_VALUE, j]), end_value=float(fused[j])))
        return grab, pinch


_NO_STATUS = np.zeros(10, dtype=np.int64)
_NO_VALUE = np.full(10, math.nan)
"""A sensor without a window of a side: no status, no value (the kernels only read them)."""


def _grab(theta_s: np.ndarray) -> float:
    """clip((mean curl of fingers 2–5 − 0.05) / 0.85), curl = θ_s / FIST_THETA_S."""
    return float(_kernels().grab(np.asarray(theta_s, dtype=float), FIST_THETA_S))


def _pinch(tips: np.ndarray) -> float:
    """clip(1 − (d − 0.02 m) / 0.05 m), d the shortest thumb-tip to fingertip distance."""
    return float(_kernels().pinch(np.asarray(tips, dtype=float)))
