"""Smooth motion primitives: minimum-jerk moves, arcs, slow wander and tremor.

Everything here is a pure function of time, evaluated on arrays of sample times,
so that a trajectory is defined once and sampled at any sensor rate.

Minimum-jerk (Flash & Hogan 1985): a move from ``a`` to ``b`` over ``T`` follows

    q(t) = a + (b − a) · s(τ),   s(τ) = 10τ³ − 15τ⁴ + 6τ⁵,   τ = (t − t_b) / T ∈ [0, 1]

with zero velocity and acceleration at both ends; the peak speed along the path is
``1.875 · |b − a| / T`` at τ = ½.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MINJERK_PEAK", "ArcTrack", "CycleTrack", "MoveTrack", "Tremor", "Wander", "minjerk"]

#: Peak of ds/dτ for the minimum-jerk profile: max speed = MINJERK_PEAK · distance / T.
MINJERK_PEAK = 1.875


def minjerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ clipped to [0, 1]."""
    x = np.clip(tau, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclass(slots=True)
class MoveTrack:
    """A D-dimensional value that holds, then moves by minimum jerk to a new target.

    Moves are added in time order and do not overlap: each starts from the previous
    target, so the track is continuous (C²) except at a zero-duration move, which is
    a deliberate jump (used only while the tracked thing is out of view).
    """

    initial: np.ndarray
    _tb: list[float] = field(default_factory=list)
    _te: list[float] = field(default_factory=list)
    _targets: list[np.ndarray] = field(default_factory=list)
    _arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def current(self) -> np.ndarray:
        """The value once every move so far has finished."""
        return self._targets[-1] if self._targets else self.initial

    @property
    def end_time(self) -> float:
        return self._te[-1] if self._te else -np.inf

    def move(self, t_begin: float, t_end: float, target: np.ndarray) -> None:
        """Move to ``target`` over [t_begin, t_end] (t_end == t_begin: jump)."""
        if t_end < t_begin:
            raise ValueError("a move cannot end before it begins")
        if self._te and t_begin < self._te[-1] - 1e-9:
            raise ValueError(f"move at {t_begin:.3f} s overlaps the one ending at "
                             f"{self._te[-1]:.3f} s")
        self._tb.append(float(t_begin))
        self._te.append(float(t_end))
        self._targets.append(np.asarray(target, dtype=float).copy())
        self._arrays = None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Values at times ``t`` (F,), shape (F, D)."""
        if self._arrays is None:
            starts = [self.initial, *self._targets[:-1]]
            self._arrays = (np.array(self._tb), np.array(self._te),
                            np.array(starts).reshape(len(starts), -1) if starts else
                            np.empty((0, self.initial.size)),
                            np.array(self._targets).reshape(len(self._targets), -1)
                            if self._targets else np.empty((0, self.initial.size)))
        tb, te, q0, q1 = self._arrays
        t = np.asarray(t, dtype=float)
        out = np.broadcast_to(self.initial, (t.size, self.initial.size)).copy()
        if tb.size == 0:
            return out
        k = np.searchsorted(tb, t, side="right") - 1
        active = k >= 0
        ka = k[active]
        dur = np.maximum(te[ka] - tb[ka], 1e-12)
        s = minjerk((t[active] - tb[ka]) / dur)
        s = np.where(t[active] >= te[ka], 1.0, s)
        out[active] = q0[ka] + (q1[ka] - q0[ka]) * s[:, None]
        return out


@dataclass(slots=True)
class ArcTrack:
    """Sideways bulges added to a path: ``offset · sin(π s(τ))`` during each span.

    With s the minimum-jerk progress, the bulge starts and ends with zero value and
    zero velocity, so it bends a straight move into a natural arc without a kink.
    """

    dim: int
    _tb: list[float] = field(default_factory=list)
    _te: list[float] = field(default_factory=list)
    _offsets: list[np.ndarray] = field(default_factory=list)

    def add(self, t_begin: float, t_end: float, offset: np.ndarray) -> None:
        if t_end <= t_begin:
            raise ValueError("an arc needs a positive duration")
        self._tb.append(float(t_begin))
        self._te.append(float(t_end))
        self._offsets.append(np.asarray(offset, dtype=float))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, self.dim))
        if not self._tb:
            return out
        tb, te, off = np.array(self._tb), np.array(self._te), np.array(self._offsets)
        k = np.searchsorted(tb, t, side="right") - 1
        active = (k >= 0) & (t < te[np.maximum(k, 0)])
        ka = k[active]
        s = minjerk((t[active] - tb[ka]) / (te[ka] - tb[ka]))
        out[active] = off[ka] * np.sin(np.pi * s)[:, None]
        return out


@dataclass(slots=True)
class CycleTrack:
    """Periodic offsets added to a path during spans: ``a_d · sin(2π n h_d s(τ))`` per
    dimension d, n cycles, harmonic h_d, s the minimum-jerk progress over the span.

    Zero with zero velocity and acceleration at both ends of a span, so a figure-eight
    (x: h = 1, z: h = 2) or a roll back and forth starts and ends at rest, without a kink.
    """

    dim: int
    _spans: list[tuple[float, float, np.ndarray, np.ndarray, float]] = field(
        default_factory=list)

    def add(self, t_begin: float, t_end: float, amplitude: np.ndarray, harmonic: np.ndarray,
            cycles: float = 1.0) -> None:
        if t_end <= t_begin:
            raise ValueError("a cycle needs a positive duration")
        self._spans.append((float(t_begin), float(t_end), np.asarray(amplitude, float),
                            np.asarray(harmonic, float), float(cycles)))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, self.dim))
        for tb, te, amp, harm, n in self._spans:
            k = (t >= tb) & (t < te)
            if k.any():
                s = minjerk((t[k] - tb) / (te - tb))
                out[k] += amp * np.sin(2.0 * np.pi * n * s[:, None] * harm)
        return out


@dataclass(frozen=True, slots=True)
class Wander:
    """Slow natural drift: a sum of sinusoids per dimension.

    w_d(t) = Σ_i a_{d,i} sin(2π f_{d,i} t + φ_{d,i}); smooth, bounded by Σ|a|.
    """

    amplitude: np.ndarray
    """(D, K) amplitudes."""
    freq: np.ndarray
    """(D, K) frequencies, Hz."""
    phase: np.ndarray
    """(D, K) phases, rad."""

    @classmethod
    def random(cls, rng: np.random.Generator, amplitude: np.ndarray | float, dim: int,
               *, f_lo: float = 0.08, f_hi: float = 0.5, k: int = 3) -> Wander:
        """Drift of total amplitude ``amplitude`` (scalar or per-dimension) at f_lo..f_hi Hz."""
        amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (dim,))
        w = rng.uniform(0.5, 1.0, (dim, k))
        w /= w.sum(axis=1, keepdims=True)
        return cls(amplitude=amp[:, None] * w, freq=rng.uniform(f_lo, f_hi, (dim, k)),
                   phase=rng.uniform(0.0, 2.0 * np.pi, (dim, k)))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Values at times ``t`` (F,), shape (F, D)."""
        arg = 2.0 * np.pi * np.asarray(t, dtype=float)[:, None, None] * self.freq + self.phase
        return (self.amplitude * np.sin(arg)).sum(axis=2)


@dataclass(frozen=True, slots=True)
class Tremor:
    """Physiological tremor: a 3-D oscillation at 8–12 Hz with slowly varying amplitude.

    x_d(t) = A · (0.75 + 0.25 sin(2π f_m t + ψ)) · sin(2π f t + φ_d), metres.
    """

    amplitude: float
    freq: float
    phase: np.ndarray
    mod_freq: float
    mod_phase: float

    @classmethod
    def random(cls, rng: np.random.Generator, amplitude: float) -> Tremor:
        return cls(amplitude=float(amplitude), freq=float(rng.uniform(8.0, 12.0)),
                   phase=rng.uniform(0.0, 2.0 * np.pi, 3), mod_freq=float(rng.uniform(0.2, 0.6)),
                   mod_phase=float(rng.uniform(0.0, 2.0 * np.pi)))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Displacements at times ``t`` (F,), shape (F, 3), metres."""
        t = np.asarray(t, dtype=float)
        env = self.amplitude * (0.75 + 0.25 * np.sin(2.0 * np.pi * self.mod_freq * t
                                                     + self.mod_phase))
        return env[:, None] * np.sin(2.0 * np.pi * self.freq * t[:, None] + self.phase)
