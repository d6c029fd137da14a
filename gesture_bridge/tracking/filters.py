"""Speed-adaptive low-pass filtering of tracking frames: the 1€ filter and the frame filter.

The Leap/UR10 paper (leap-client-server-ur10.md §3.1, eq. 1–5) smooths palm
position and directions with a low-pass filter whose cut-off frequency rises
with the palm's speed. That is the 1€ filter of Casiez, Roussel and Vogel
("1€ Filter: A Simple Speed-based Low-pass Filter for Noisy Input in
Interactive Systems", CHI 2012), implemented here exactly:

    Te      = 1 / freq                    (freq updated to 1/(t − t_prev) on every timestamp)
    α(fc)   = 1 / (1 + τ/Te),  τ = 1/(2π·fc)                      (eq. 2, 3)
    dx      = (x − x̂_prev) · freq        (derivative of the signal, x̂_prev filtered)
    d̂x      = α(dcutoff)·dx + (1 − α(dcutoff))·d̂x_prev            (derivative low-passed)
    fc      = mincutoff + β·|d̂x|                                   (eq. 4)
    x̂       = α(fc)·x + (1 − α(fc))·x̂_prev                        (eq. 1)

On the first sample x̂ = x and d̂x = 0.

:class:`FrameFilter` applies one such filter to every joint of body frames and
to the palm and finger joints of hand frames, drops frames whose timestamps do
not increase (counted in ``dropped_out_of_order``), and re-creates a joint's
state when the joint drops out. Filtering is kept apart from parsing: sources
yield raw frames, the controller puts a :class:`FrameFilter` behind them.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from gesture_bridge.frames import BodyFrame, Finger, Hand, HandFrame, TrackingFrame

log = logging.getLogger(__name__)

SpeedMode = Literal["component", "norm", "palm"]
_SPEED_MODES: tuple[str, ...] = ("component", "norm", "palm")

def smoothing_factor(cutoff: float | np.ndarray, freq: float) -> float | np.ndarray:
    """α = 1 / (1 + τ/Te) with τ = 1/(2π·cutoff) and Te = 1/freq (paper eq. 2–3).

    ``cutoff`` and ``freq`` in Hz; α in (0, 1].
    """
    return 1.0 / (1.0 + freq / (2.0 * math.pi * cutoff))


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


class OneEuroFilter:
    """The 1€ filter (Casiez, Roussel, Vogel, CHI 2012) for a scalar or an array signal.

    Parameters (the CHI'12 names):

    - ``freq``: nominal sampling rate, Hz. Used until two timestamps are known;
      each call with a timestamp sets ``freq = 1/(t − t_prev)``.
    - ``mincutoff``: cut-off frequency at zero speed, Hz (the paper's f_cmin).
    - ``beta``: speed coefficient, Hz per (signal unit / s): fc = mincutoff + β·|d̂x|.
    - ``dcutoff``: cut-off frequency of the derivative's low-pass, Hz; None: no
      low-pass (the raw derivative, as the Leap/UR10 paper's eq. 4).
    - ``speed``: how |d̂x| is taken for an array signal.
      ``"component"`` filters every element independently, each with its own
      |d̂x_i| (the CHI'12 filter applied per coordinate). ``"norm"`` treats the
      last axis as a vector (a position, shape (3,) or (N, 3)) and uses the
      Euclidean norm ‖d̂x‖, its speed, for all of its components; this is what
      the Leap/UR10 paper's eq. 4 uses (|V̂_i| is "the velocity of palm", a
      speed). For a scalar both are the same. ``"palm"``: one cut-off for the
      whole (N, 3) signal from the speed of its first row (the palm), as the
      paper's eq. 1-4 filter its vector X (palm, directions) with one α.

    ``filter(value, timestamp)`` returns the filtered value (a float for a
    scalar, a new array otherwise). Timestamps are seconds and must increase
    strictly; a repeated or earlier timestamp raises ``ValueError`` (the frame
    filter drops such frames before they get here).

    Dropouts: an element ("component") or vector row ("norm") that is NaN comes
    out NaN and its state is cleared, so when it comes back it starts afresh
    (x̂ = x, d̂x = 0), as a newly created filter would.

    The derivative uses the previous *filtered* value x̂_prev, as the CHI'12
    pseudo-code (``xfilt.hatxprev()``); the authors' first reference code used
    the previous raw sample instead.
    """

    __slots__ = ("_complete", "_dx_hat", "_shape", "_t_prev", "_x_hat", "beta", "dcutoff",
                 "freq", "mincutoff", "speed")

    def __init__(
        self,
        freq: float,
        mincutoff: float = 1.0,
        beta: float = 0.0,
        dcutoff: float | None = 1.0,
        *,
        speed: SpeedMode = "component",
    ) -> None:
        self.freq = _check_positive("freq", freq)
        self.mincutoff = _check_positive("mincutoff", mincutoff)
        self.dcutoff = None if dcutoff is None else _check_positive("dcutoff", dcutoff)
        b = float(beta)
        if not (math.isfinite(b) and b >= 0.0):
            raise ValueError(f"beta must be a finite number >= 0, got {beta!r}")
        self.beta = b
        if speed not in _SPEED_MODES:
            raise ValueError(f"speed must be one of {_SPEED_MODES}, got {speed!r}")
        self.speed: SpeedMode = speed
        self._x_hat: np.ndarray | None = None
        self._dx_hat: np.ndarray | None = None
        self._t_prev: float | None = None
        self._shape: tuple[int, ...] | None = None
        self._complete = False  # every element has state (no first sample, no dropout pending)

    def reset(self) -> None:
        """Forget all state: the next sample is a first sample."""
        self._x_hat = None
        self._dx_hat = None
        self._t_prev = None
        self._shape = None
        self._complete = False

    @property
    def last_timestamp(self) -> float | None:
        """Timestamp of the last sample, seconds, or None."""
        return self._t_prev

    @overload
    def filter(self, value: float, timestamp: float | None = None) -> float: ...
    @overload
    def filter(self, value: np.ndarray, timestamp: float | None = None) -> np.ndarray: ...

    def filter(self, value, timestamp=None):
        """Filter one sample taken at ``timestamp`` (seconds); see the class docstring."""
        x = np.array(value, dtype=float)  # a copy: the caller's array is never kept
        if self._shape is None:
            if self.speed == "norm" and x.ndim == 0:
                raise ValueError("speed='norm' needs a vector signal (last axis = components)")
            if self.speed == "palm" and x.ndim != 2:
                raise ValueError("speed='palm' needs an (N, 3) signal (row 0 = the palm)")
            self._shape = x.shape
        elif x.shape != self._shape:
            raise ValueError(f"signal shape changed from {self._shape} to {x.shape}")
        if timestamp is not None:
            t = float(timestamp)
            if not math.isfinite(t):
                raise ValueError(f"timestamp must be finite, got {timestamp!r}")
            if self._t_prev is not None:
                dt = t - self._t_prev
                if not dt > 0.0:
                    raise ValueError(
                        f"timestamps must increase: got {t!r} after {self._t_prev!r}"
                    )
                self.freq = 1.0 / dt
            self._t_prev = t

        finite = np.isfinite(x)
        if self._complete and finite.all():
            # Common case: every element has state and a value; same maths, fewer passes.
            x_hat_prev, dx_hat_prev = self._x_hat, self._dx_hat
            a_d = 1.0 if self.dcutoff is None else smoothing_factor(self.dcutoff, self.freq)
            dx_hat = a_d * ((x - x_hat_prev) * self.freq) + (1.0 - a_d) * dx_hat_prev
            if self.speed == "norm":
                rate = np.sqrt(np.sum(dx_hat * dx_hat, axis=-1, keepdims=True))
            elif self.speed == "palm":
                rate = np.sqrt(np.sum(dx_hat[:1] * dx_hat[:1], axis=-1, keepdims=True))
            else:
                rate = np.abs(dx_hat)
            a = smoothing_factor(self.mincutoff + self.beta * rate, self.freq)
            x_hat = a * x + (1.0 - a) * x_hat_prev
            self._x_hat, self._dx_hat = x_hat, dx_hat
            return float(x_hat) if x_hat.ndim == 0 else x_hat.copy()

        if self.speed in ("norm", "palm"):
            missing = ~np.all(finite, axis=-1, keepdims=True)
            missing = np.broadcast_to(missing, x.shape)
        else:
            missing = ~finite

        if self._x_hat is None:
            x_hat_prev = np.full(x.shape, math.nan)
            dx_hat_prev = np.zeros(x.shape)
        else:
            x_hat_prev, dx_hat_prev = self._x_hat, self._dx_hat
        # Elements without state (first sample, or back after a dropout) start afresh.
        fresh = ~np.isfinite(x_hat_prev)

        dx = (x - np.where(fresh, x, x_hat_prev)) * self.freq
        a_d = 1.0 if self.dcutoff is None else smoothing_factor(self.dcutoff, self.freq)
        dx_hat = np.where(fresh, 0.0, a_d * dx + (1.0 - a_d) * dx_hat_prev)
        if self.speed == "norm":
            rate = np.sqrt(np.sum(dx_hat * dx_hat, axis=-1, keepdims=True))
        elif self.speed == "palm":  # a palm that drops out counts as still
            palm = np.nan_to_num(dx_hat[:1])
            rate = np.sqrt(np.sum(palm * palm, axis=-1, keepdims=True))
        else:
            rate = np.abs(dx_hat)
        cutoff = self.mincutoff + self.beta * rate
        a = smoothing_factor(cutoff, self.freq)
        x_hat = np.where(fresh, x, a * x + (1.0 - a) * x_hat_prev)

        x_hat = np.where(missing, math.nan, x_hat)
        dx_hat = np.where(missing, 0.0, dx_hat)
        self._x_hat, self._dx_hat = x_hat, dx_hat
        self._complete = not bool(missing.any())
        if x_hat.ndim == 0:
            return float(x_hat)
        return x_hat.copy()

    __call__ = filter


# --- presets ------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class FilterPreset:
    """1€ filter parameters: ``mincutoff`` Hz, ``beta`` Hz per (m/s), ``dcutoff`` Hz (None:
    no derivative low-pass), and ``speed``: None takes the frame filter's, ``"palm"`` one
    cut-off from the palm's speed for a whole hand (see :class:`OneEuroFilter`)."""

    mincutoff: float = 1.0
    beta: float = 0.0
    dcutoff: float | None = 1.0
    speed: SpeedMode | None = None

    def __post_init__(self) -> None:
        _check_positive("mincutoff", self.mincutoff)
        if self.dcutoff is not None:
            _check_positive("dcutoff", self.dcutoff)
        if self.speed is not None and self.speed not in _SPEED_MODES:
            raise ValueError(f"speed must be one of {_SPEED_MODES}, got {self.speed!r}")
        if not (math.isfinite(self.beta) and self.beta >= 0.0):
            raise ValueError(f"beta must be a finite number >= 0, got {self.beta!r}")

    def make(self, freq: float, *, speed: SpeedMode = "norm") -> OneEuroFilter:
        """A fresh :class:`OneEuroFilter` with these parameters (its own speed mode, if it
        has one)."""
        return OneEuroFilter(freq, self.mincutoff, self.beta, self.dcutoff,
                             speed=self.speed or speed)

    def lag(self, speed: float, freq: float = 110.0) -> float:
        """The steady lag L (s) behind a ramp at ``speed`` m/s sampled at ``freq`` Hz (Te =
        1/freq): ``L = Te·(1 − α)/α`` with α at ``fc = mincutoff + β·|d̂x|``, where the
        filter's speed estimate, taken from the lagging estimate (``(x − x̂_prev)/Te``, the
        derivative's low-pass settled), is ``speed·(1 + L/Te)``: solved by fixed point."""
        te, lag = 1.0 / freq, 0.0
        for _ in range(200):
            a = smoothing_factor(self.mincutoff + self.beta * speed * (1.0 + lag / te), freq)
            new = te * (1.0 - a) / a
            if abs(new - lag) < 1e-12:
                break
            lag = new
        return lag

    def describe(self, freq: float = 110.0) -> str:
        """One line: the cut-off law and the lag at a few palm speeds."""
        d = "no derivative cut-off" if self.dcutoff is None else f"dcutoff {self.dcutoff:g} Hz"
        one = ", one cut-off from the palm speed" if self.speed == "palm" else ""
        lags = ", ".join(f"{self.lag(v, freq) * 1000:.1f} ms at {v * 1000:.0f} mm/s"
                         for v in (0.01, 0.05, 0.2, 0.5))
        return (f"f_c = {self.mincutoff:g} Hz + {self.beta:g} Hz/(m/s)·|v|{one}, {d}; lag at "
                f"{freq:g} Hz: {lags}")


#: The Leap/UR10 paper's eq. 5: f_cmin = 1 Hz, β = 0.5, derivative cut-off 1 Hz
#: (the CHI'12 default; the paper does not give one).
#:
#: Unit of β: we apply it to the speed in m/s, so fc = 1 Hz + 0.5 Hz·s/m · |V̂|.
#: Everything past the source boundary is SI (DESIGN.md §2) and the paper does
#: not state the unit of |V̂|, so the preset keeps the paper's numbers in our
#: units. Beware that this is a strong filter for hands: at 1 m/s the cut-off
#: is only 1.5 Hz (τ ≈ 0.11 s). If the paper fed raw Leap SDK speeds (mm/s) its
#: β corresponds to 500 Hz·s/m in SI: that reading is :data:`PAPER_LEAP_UR10_MM`.
PAPER_LEAP_UR10 = FilterPreset(mincutoff=1.0, beta=0.5, dcutoff=1.0)

#: The paper's eq. 5 read with |V̂| in mm/s (the Leap SDK's unit): β = 0.5 Hz per
#: mm/s = 500 Hz per m/s. Jitter at rest is cut at 1 Hz as with
#: :data:`PAPER_LEAP_UR10`, but motion above ~0.1 m/s passes almost unfiltered.
PAPER_LEAP_UR10_MM = FilterPreset(mincutoff=1.0, beta=500.0, dcutoff=1.0)

#: Named presets a configuration may refer to; ``None`` means no filtering.
#: The paper's filter exactly, for teleoperation (eq. 1-5): one cut-off for the whole hand
#: vector (palm, palm velocity, finger joints, palm normal and directions) from the palm's
#: speed, no derivative low-pass (eq. 4 takes V̂ = dX̂/dt as it is), |V̂| in mm/s as the Leap
#: SDK gives it (β = 500 Hz per m/s, the reading-notes' plausible one for teleop: at
#: 1 Hz + 0.5 Hz·s/m a moving hand lags 100 ms and more). Selecting it by name also
#: filters the directions (the paper's X has them); body frames get the 1€ filter with
#: the same numbers.
PAPER_LEAP_UR10_TELEOP = FilterPreset(mincutoff=1.0, beta=500.0, dcutoff=None, speed="palm")

PRESETS: dict[str, FilterPreset | None] = {
    "paper_leap_ur10": PAPER_LEAP_UR10,
    "paper_leap_ur10_mm": PAPER_LEAP_UR10_MM,
    "paper_leap_ur10_teleop": PAPER_LEAP_UR10_TELEOP,
    "none": None,
}

_PRESET_KEYS = ("preset", "mincutoff", "beta", "dcutoff")
_CONFIG_KEYS = ("preset", "mincutoff", "beta", "dcutoff", "body", "hand", "speed", "directions")


def _preset_from(spec: object, where: str, base: FilterPreset | None) -> FilterPreset | None:
    """A preset from a name, a FilterPreset, None, or a mapping {preset?, mincutoff?, ...}."""
    if spec is None or isinstance(spec, FilterPreset):
        return spec
    if isinstance(spec, str):
        if spec not in PRESETS:
            raise ValueError(f"{where}: unknown filter preset {spec!r} (known: {sorted(PRESETS)})")
        return PRESETS[spec]
    if isinstance(spec, Mapping):
        unknown = [k for k in spec if k not in _PRESET_KEYS]
        if unknown:
            raise ValueError(
                f"{where}: unknown key {unknown[0]!r} (expected one of {list(_PRESET_KEYS)})"
            )
        start = base
        if "preset" in spec:
            start = _preset_from(spec["preset"], f"{where}.preset", None)
        numbers = {k: spec[k] for k in ("mincutoff", "beta", "dcutoff") if k in spec}
        if not numbers:
            return start
        for k, v in numbers.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{where}.{k}: expected a number, got {v!r}")
        try:
            return dataclasses.replace(start or FilterPreset(), **numbers)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    raise ValueError(f"{where}: expected a preset name or a mapping, got {spec!r}")


@dataclass(frozen=True, slots=True)
class FrameFilterConfig:
    """What :class:`FrameFilter` does to each kind of frame.

    ``body`` / ``hand``: the 1€ parameters for body joints and for hand palm and
    finger joints, or None to pass that kind through unfiltered. ``speed``:
    ``"norm"`` (default, the paper's eq. 4: one cut-off per 3-D point from its
    speed) or ``"component"`` (per coordinate). ``directions``: also filter the
    palm normal, the hand direction and the finger directions (the paper's X_i
    includes them) and re-normalize them to unit length.
    """

    body: FilterPreset | None = PAPER_LEAP_UR10
    hand: FilterPreset | None = PAPER_LEAP_UR10
    speed: SpeedMode = "norm"
    directions: bool = False

    @classmethod
    def from_config(
        cls, config: FrameFilterConfig | FilterPreset | str | Mapping | None, *,
        where: str = "filter",
    ) -> FrameFilterConfig:
        """Build from a preset name, a :class:`FilterPreset`, None (defaults) or a mapping.

        Mapping keys: ``preset``, ``mincutoff``, ``beta``, ``dcutoff`` (for both
        kinds), ``body`` and ``hand`` (a preset name or a mapping of the same four
        keys, overriding the shared ones), ``speed`` and ``directions``. An unknown
        key is an error, reported with ``where`` (e.g. ``"sources.leap.filter"``).
        """
        if config is None:
            return cls()
        if isinstance(config, FrameFilterConfig):
            return config
        if isinstance(config, (str, FilterPreset)):
            p = _preset_from(config, where, None)
            return cls(body=p, hand=p, directions=p is not None and p.speed == "palm")
        if not isinstance(config, Mapping):
            raise ValueError(f"{where}: expected a preset name or a mapping, got {config!r}")
        unknown = [k for k in config if k not in _CONFIG_KEYS]
        if unknown:
            raise ValueError(
                f"{where}: unknown key {unknown[0]!r} (expected one of {list(_CONFIG_KEYS)})"
            )
        shared_spec = {k: config[k] for k in _PRESET_KEYS if k in config}
        shared = _preset_from(shared_spec, where, PAPER_LEAP_UR10) if shared_spec else (
            PAPER_LEAP_UR10)
        body = _preset_from(config["body"], f"{where}.body", shared) if "body" in config else (
            shared)
        hand = _preset_from(config["hand"], f"{where}.hand", shared) if "hand" in config else (
            shared)
        speed = config.get("speed", "norm")
        if speed not in _SPEED_MODES:
            raise ValueError(f"{where}.speed: expected one of {list(_SPEED_MODES)}, got {speed!r}")
        directions = config.get("directions", False)
        if not isinstance(directions, bool):
            raise ValueError(f"{where}.directions: expected true or false, got {directions!r}")
        return cls(body=body, hand=hand, speed=speed, directions=directions)


# --- ordering -----------------------------------------------------------------

class MonotonicGate:
    """Admits a frame only if its timestamp is later than the last admitted one of its stream.

    Streams are body frames per ``body_id`` and hand frames. A frame with an
    equal, earlier or non-finite timestamp is refused and counted in
    ``dropped_out_of_order``; it never raises.
    """

    def __init__(self) -> None:
        self.dropped_out_of_order = 0
        self._last: dict[tuple, float] = {}

    @staticmethod
    def stream_key(frame: TrackingFrame) -> tuple:
        if isinstance(frame, BodyFrame):
            return ("body", frame.body_id)
        return ("hand",)

    def admit(self, frame: TrackingFrame) -> bool:
        """True and remember the timestamp if ``frame`` is in order; else False and count it."""
        key = self.stream_key(frame)
        t = frame.timestamp
        last = self._last.get(key)
        if not math.isfinite(t) or (last is not None and not t > last):
            self.dropped_out_of_order += 1
            log.debug("dropped %s frame at t=%r (last admitted t=%r)", key[0], t, last)
            return False
        self._last[key] = t
        return True

    def reset(self) -> None:
        self._last.clear()


# --- the frame filter -----------------------------------------------------------

_NOMINAL_FREQ = {"body": 30.0, "hand": 110.0}


class FrameFilter:
    """Orders and smooths a stream of frames; one instance per source.

    ``process(frame)`` returns a new, filtered frame (the input is not changed),
    or None when the frame is out of order (counted in ``dropped_out_of_order``).

    Body frames: every joint is a 3-D point with its own 1€ state (vectorized
    over the (N, 3) array, equal to N independent filters); a joint that is not
    tracked (confidence 0 or NaN) comes out NaN and its state is re-created when
    it returns. One state per ``(layout, body_id)``.

    Hand frames: per hand (keyed by side and ``hand_id``), the palm position, the
    palm velocity (m/s) and the 4 × 5 finger joints each have their own 1€
    state; with ``directions`` also the palm normal, hand direction and finger
    directions (re-normalized). The palm velocity uses the same preset, so there
    β multiplies |d̂v|, an acceleration in m/s². A hand that leaves the frame
    loses its state.
    Grab and pinch strengths and extended flags pass through unchanged.

    The 1€ filter with ``speed="norm"`` commutes with rigid transforms, so it
    does not matter whether frames are filtered before or after calibration.
    """

    def __init__(
        self, config: FrameFilterConfig | FilterPreset | str | Mapping | None = None
    ) -> None:
        self.config = FrameFilterConfig.from_config(config)
        self.gate = MonotonicGate()
        self.frames_in = 0
        self.frames_out = 0
        self._body: dict[tuple[str, int], OneEuroFilter] = {}
        self._hands: dict[tuple[str, int], OneEuroFilter] = {}

    @property
    def dropped_out_of_order(self) -> int:
        """Frames refused because their timestamp did not increase."""
        return self.gate.dropped_out_of_order

    def reset(self) -> None:
        """Forget all filter state and ordering (e.g. when the source restarts)."""
        self.gate.reset()
        self._body.clear()
        self._hands.clear()

    def process(self, frame: TrackingFrame) -> TrackingFrame | None:
        self.frames_in += 1
        if not self.gate.admit(frame):
            return None
        out = self._body_frame(frame) if isinstance(frame, BodyFrame) else self._hand_frame(frame)
        self.frames_out += 1
        return out

    __call__ = process

    def apply(self, frames: Iterable[TrackingFrame]) -> Iterator[TrackingFrame]:
        """Filter an iterable of frames, skipping the dropped ones."""
        for frame in frames:
            out = self.process(frame)
            if out is not None:
                yield out

    def _body_frame(self, frame: BodyFrame) -> BodyFrame:
        preset = self.config.body
        if preset is None:
            return dataclasses.replace(frame, joints=frame.joints.copy(),
                                       confidence=frame.confidence.copy())
        key = (frame.layout, frame.body_id)
        flt = self._body.get(key)
        if flt is None:
            if preset.speed == "palm":  # a body has no palm: the same numbers per joint
                preset = dataclasses.replace(preset, speed=None)
            flt = self._body[key] = preset.make(_NOMINAL_FREQ["body"], speed=self.config.speed)
        joints = np.array(frame.joints, dtype=float)
        joints[~(frame.confidence > 0.0)] = math.nan
        filtered = flt.filter(joints, frame.timestamp)
        return dataclasses.replace(frame, joints=filtered, confidence=frame.confidence.copy())

    def _hand_frame(self, frame: HandFrame) -> HandFrame:
        preset = self.config.hand
        if preset is None:
            return dataclasses.replace(frame, hands=tuple(_copy_hand(h) for h in frame.hands))
        seen: set[tuple[str, int]] = set()
        hands = []
        for hand in frame.hands:
            key = (hand.side, hand.hand_id)
            seen.add(key)
            rows = _hand_rows(hand, self.config.directions)
            flt = self._hands.get(key)
            if flt is None or flt._shape != rows.shape:
                flt = self._hands[key] = preset.make(_NOMINAL_FREQ["hand"],
                                                     speed=self.config.speed)
            hands.append(_hand_from_rows(hand, flt.filter(rows, frame.timestamp),
                                         self.config.directions))
        for key in [k for k in self._hands if k not in seen]:
            del self._hands[key]
        return dataclasses.replace(frame, hands=tuple(hands))


#: Alias: the controller's per-source filtering stage.
FramePipeline = FrameFilter


def _hand_rows(hand: Hand, directions: bool) -> np.ndarray:
    """Rows: palm position, palm velocity, 5 × 4 finger joints [, normal, direction, 5 × dir]."""
    parts = [hand.palm_position.reshape(1, 3), hand.palm_velocity.reshape(1, 3)]
    parts += [f.joints.reshape(4, 3) for f in hand.fingers]
    if directions:
        parts += [hand.palm_normal.reshape(1, 3), hand.direction.reshape(1, 3)]
        parts += [f.direction.reshape(1, 3) for f in hand.fingers]
    return np.concatenate(parts, axis=0).astype(float)


def _renormalized(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0.0 and math.isfinite(n) else v


def _hand_from_rows(hand: Hand, rows: np.ndarray, directions: bool) -> Hand:
    nf = len(hand.fingers)
    fingers = []
    for i, f in enumerate(hand.fingers):
        direction = (_renormalized(rows[2 + 4 * nf + 2 + i]) if directions
                     else f.direction.copy())
        fingers.append(Finger(name=f.name, extended=f.extended,
                              joints=rows[2 + 4 * i: 6 + 4 * i].copy(), direction=direction))
    if directions:
        normal = _renormalized(rows[2 + 4 * nf])
        direction = _renormalized(rows[2 + 4 * nf + 1])
    else:
        normal, direction = hand.palm_normal.copy(), hand.direction.copy()
    return dataclasses.replace(
        hand, palm_position=rows[0].copy(), palm_velocity=rows[1].copy(), palm_normal=normal,
        direction=direction, fingers=tuple(fingers),
    )


def _copy_hand(hand: Hand) -> Hand:
    return _hand_from_rows(hand, _hand_rows(hand, True), False)
