"""Self-calibration of two hand sensors from the hand itself: ᴬT_B from simultaneous frames.

The multi-Leap paper (../shared/papers/multi-leapmotion-fusion.md, §2.2, eq. 1) holds a
flat hand in view of both sensors, forms ᴮT_S,i = ᴮT_H,i · (ˢT_H,i)⁻¹ for every
simultaneous frame i, and averages the positions and Euler angles of those matrices.
Averaging Euler angles is wrong near their wrap-around and weights nothing by how well a
frame fits, so here (issue 12):

1. **Pairing** (:func:`pair_frames`). Frames of A and B are matched by timestamp,
   ``t_B − offset`` nearest ``t_A`` within ``tolerance`` (default 5 ms), each frame used at
   most once. ``offset`` is B's clock minus A's when the two clocks differ (recordings of
   independent sensors); :func:`estimate_clock_offset` finds it from the palm speed, which
   is the same seen from either sensor.
2. **Points** (:func:`pair_points`). For every hand side seen by both sensors in a pair:
   the palm position and the MCP, PIP, DIP and tip of the five fingers (21 points a hand),
   those finite in both. The hand need not be rigid over time: within one pair both
   sensors see the same hand.
3. **Consensus** (RANSAC over pairs). One pair is a minimal sample (its 21 points fix a
   rigid transform by Kabsch). ``ransac_trials`` pairs, drawn with a seeded generator, each
   give a candidate; a pair is an inlier of it when its points' RMS residual is below
   ``inlier_mm``. The candidate with the most inliers wins.
4. **Refinement** (iterative trimming). One Kabsch over *all* points of all inlier pairs
   (one SVD of the pooled cross-covariance, the least-squares rotation of every pair at
   once, which is what a quaternion average approximates); then pairs whose RMS residual
   exceeds ``max(median + trim_factor · 1.4826 · MAD, inlier_mm / 4)`` (median and median
   absolute deviation of the inliers' pair residuals: a robust 3σ by default) are dropped and
   the fit repeated until the inlier set no longer changes (at most ``max_iterations``).

Kabsch (Umeyama without scale): with centroids ā, b̄ and H = Σ (b − b̄)(a − ā)ᵀ = U S Vᵀ,
R = V · diag(1, 1, det(V Uᵀ)) · Uᵀ and t = ā − R b̄ minimize Σ ‖R b + t − a‖², so that
``p_A = R · p_B + t``: the returned matrix is ᴬT_B, and a cell gets
``T_G_B = T_G_A · ᴬT_B``.

Refusals (:class:`SelfCalibrationError`, with ``reason`` one of :data:`REASONS`):

- ``too_few_pairs``: fewer than ``min_pairs`` pairs (or usable ones) within the tolerance;
- ``no_consensus``: fewer than ``min_inlier_fraction`` of the pairs agree on a transform
  (different hands, a wrong clock offset, a side mix-up);
- ``degenerate``: the inlier points are (nearly) collinear, so a rotation about their line
  is free (``min_spread_mm`` along the second principal axis);
- ``no_clock_match`` (:func:`estimate_clock_offset` only): the palm speeds seen by the two
  sensors do not correlate at any lag;
- ``no_motion``: the hand neither moved (palm travel, the largest extent of the palm
  positions, below ``min_travel``) nor rotated (largest angle of a palm normal from their
  mean below ``min_rotation_deg``): every pair then repeats one pose, and a pose-dependent
  sensor error cannot average out.

Residuals: ``residual_mm``, the RMS distance of the inlier points from their image
(``‖R b + t − a‖``); ``residual_deg``, the RMS geodesic angle between each inlier pair's
own Kabsch rotation and R.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gesture_bridge.frames import HandFrame

from .calibration import CalibrationError

__all__ = [
    "REASONS",
    "SelfCalConfig",
    "SelfCalibration",
    "SelfCalibrationError",
    "calibrate_pair",
    "estimate_clock_offset",
    "kabsch",
    "pair_frames",
    "pair_points",
    "rotation_angle",
]

REASONS = ("too_few_pairs", "no_consensus", "degenerate", "no_motion", "no_clock_match")


class SelfCalibrationError(CalibrationError):
    """The frames cannot determine ᴬT_B; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class SelfCalConfig:
    """Parameters of :func:`calibrate_pair` (defaults: the reading notes' suggestions, §1.3)."""

    tolerance: float = 0.005
    """Largest |t_A − (t_B − offset)| of a pair, s (half a Leap frame period at 110 Hz)."""
    offset: float = 0.0
    """B's clock minus A's, s."""
    min_pairs: int = 100
    """Fewest usable pairs (≈ 1 s of both sensors at 110 Hz)."""
    inlier_mm: float = 15.0
    """RANSAC inlier bound on a pair's RMS point residual, mm (Leap noise is a few mm)."""
    min_inlier_fraction: float = 0.5
    """Fewest inliers, as a fraction of the usable pairs, for a consensus."""
    ransac_trials: int = 64
    trim_factor: float = 3.0
    """Refinement drops pairs above the median pair residual + this many robust σ (MAD)."""
    max_iterations: int = 10
    min_spread_mm: float = 10.0
    """Least RMS extent of the pooled inlier points along their second principal axis, mm."""
    min_travel: float = 0.05
    """Palm travel (largest extent of the palm positions, m) that counts as moving."""
    min_rotation_deg: float = 15.0
    """Largest palm-normal angle from the mean normal that counts as rotating, degrees."""
    seed: int = 0

    def __post_init__(self) -> None:
        checks = (("tolerance", self.tolerance >= 0.0), ("min_pairs", self.min_pairs >= 1),
                  ("inlier_mm", self.inlier_mm > 0.0),
                  ("min_inlier_fraction", 0.0 < self.min_inlier_fraction <= 1.0),
                  ("ransac_trials", self.ransac_trials >= 1),
                  ("trim_factor", self.trim_factor > 0.0),
                  ("max_iterations", self.max_iterations >= 1),
                  ("offset", math.isfinite(self.offset)))
        for name, ok in checks:
            if not ok:
                raise CalibrationError(
                    f"SelfCalConfig.{name} = {getattr(self, name)!r} is out of range")


@dataclass(frozen=True, slots=True)
class SelfCalibration:
    """The result: ᴬT_B and how well it fits."""

    transform: np.ndarray
    """ᴬT_B (4×4): ``p_A = R · p_B + t``, metres."""
    residual_mm: float
    """RMS point residual over the inlier pairs, mm."""
    residual_deg: float
    """RMS angle between each inlier pair's own rotation and the estimate, degrees."""
    pairs_used: int
    """Inlier pairs the estimate rests on."""
    pairs_total: int
    """Usable pairs found by timestamp (inliers + rejected outliers)."""
    points_used: int
    travel: float
    """Palm travel over the inlier pairs, m."""
    rotation_deg: float
    """Palm rotation span over the inlier pairs, degrees."""
    hand_scale: float = 1.0
    """A's hand size over B's (least squares over each inlier pair's points about their own
    centroid, after R): 1 when both sensors measure the hand alike. Kabsch assumes 1; two
    trackers fitting different hand models show here, not in the transform."""

    def summary(self) -> str:
        """One line for a console."""
        return (f"residual {self.residual_mm:.2f} mm / {self.residual_deg:.2f} deg over "
                f"{self.pairs_used} of {self.pairs_total} pairs ({self.points_used} points; "
                f"palm travel {self.travel * 1000:.0f} mm, rotation {self.rotation_deg:.0f} deg;"
                f" hand scale A/B {self.hand_scale:.3f})")


# --- maths -------------------------------------------------------------------------------

def kabsch(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The rigid 4×4 T minimizing Σ ‖R b_k + t − a_k‖² over (N, 3) point sets (N ≥ 3)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (b - cb).T @ (a - ca)
    u, _, vt = np.linalg.svd(h)
    d = 1.0 if np.linalg.det(vt.T @ u.T) >= 0.0 else -1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = ca - r @ cb
    return m


def rotation_angle(r: np.ndarray) -> float:
    """The angle (rad) of a 3×3 rotation: arccos((tr R − 1) / 2)."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0)))


# --- pairing -----------------------------------------------------------------------------

def pair_frames(a: Sequence[HandFrame], b: Sequence[HandFrame], *, tolerance: float = 0.005,
                offset: float = 0.0) -> list[tuple[HandFrame, HandFrame]]:
    """Frames of A and B taken at the same instant: for each frame of A (in time order) the
    B frame whose ``timestamp − offset`` is nearest, if within ``tolerance`` s and not
    already taken by a nearer A frame."""
    if not a or not b:
        return []
    ta = np.array([f.timestamp for f in a])
    tb = np.array([f.timestamp for f in b]) - offset
    order_b = np.argsort(tb, kind="stable")
    tbs = tb[order_b]
    k = np.clip(np.searchsorted(tbs, ta), 1, len(tbs) - 1) if len(tbs) > 1 else np.zeros(
        len(ta), dtype=int)
    if len(tbs) > 1:
        left_closer = np.abs(ta - tbs[k - 1]) <= np.abs(ta - tbs[k])
        k = np.where(left_closer, k - 1, k)
    gap = np.abs(ta - tbs[k])
    best: dict[int, int] = {}  # B index -> A index, the nearest A wins
    for i in np.argsort(gap, kind="stable"):
        if gap[i] > tolerance:
            break
        j = int(order_b[k[i]])
        best.setdefault(j, int(i))
    return [(a[i], b[j]) for j, i in sorted(best.items(), key=lambda kv: kv[1])]


def pair_points(fa: HandFrame, fb: HandFrame) -> tuple[np.ndarray, np.ndarray]:
    """Corresponding points (N, 3) of one pair: palm and finger joints of each hand side both
    frames have, finite in both. N = 0 when the frames share no hand."""
    pa: list[np.ndarray] = []
    pb: list[np.ndarray] = []
    for ha in fa.hands:
        hb = fb.hand(ha.side)
        if hb is None:
            continue
        pa.append(ha.palm_position[None, :])
        pb.append(hb.palm_position[None, :])
        for f_a, f_b in zip(ha.fingers, hb.fingers, strict=True):
            pa.append(f_a.joints)
            pb.append(f_b.joints)
    if not pa:
        return np.empty((0, 3)), np.empty((0, 3))
    xa, xb = np.concatenate(pa), np.concatenate(pb)
    ok = np.all(np.isfinite(xa), axis=1) & np.all(np.isfinite(xb), axis=1)
    return xa[ok], xb[ok]


def _palm_speed(frames: Sequence[HandFrame], step: float = 0.005,
                baseline: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """(times, palm speeds m/s) on a ``step`` grid: the palm position median-filtered over 9
    frames, resampled, averaged over ``baseline`` s, and differenced over ``baseline`` s (raw
    110 Hz differences are all noise for a slowly moving hand)."""
    t, p = [], []
    for f in frames:
        if f.hands and np.all(np.isfinite(f.hands[0].palm_position)):
            t.append(f.timestamp)
            p.append(f.hands[0].palm_position)
    ta = np.array(t)
    if ta.size < 3 or not np.all(np.diff(ta) > 0.0) or ta[-1] - ta[0] < 4 * baseline:
        return np.empty(0), np.empty(0)
    # a running median over 9 frames first: a mistracked frame must not become a speed spike
    pa = np.median(np.lib.stride_tricks.sliding_window_view(np.array(p), 9, axis=0), axis=-1) \
        if len(p) >= 9 else np.array(p)
    ta = ta[4:len(ta) - 4] if len(p) >= 9 else ta
    grid = np.arange(ta[0], ta[-1], step)
    n = max(1, int(round(baseline / step)))
    box = np.ones(n) / n
    smooth = np.stack([np.convolve(np.interp(grid, ta, pa[:, k]), box, mode="valid")
                       for k in range(3)], axis=1)
    centre = grid[(n - 1) // 2:(n - 1) // 2 + len(smooth)]
    speed = np.linalg.norm(smooth[n:] - smooth[:-n], axis=1) / (n * step)
    return centre[n // 2:n // 2 + len(speed)], speed


def _lag_scores(ta: np.ndarray, va: np.ndarray, tb: np.ndarray, vb: np.ndarray,
                lags: np.ndarray, grid: np.ndarray) -> np.ndarray:
    sa = np.interp(grid, ta, va)
    out = np.full(lags.size, -np.inf)
    for i, lag in enumerate(lags):
        g = grid + lag
        m = (g >= tb[0]) & (g <= tb[-1])
        if m.sum() < grid.size // 2:
            continue
        x, y = sa[m], np.interp(g[m], tb, vb)
        sx, sy = x.std(), y.std()
        if sx > 0.0 and sy > 0.0:
            out[i] = float(np.mean((x - x.mean()) * (y - y.mean())) / (sx * sy))
    return out


def estimate_clock_offset(frames_a: Sequence[HandFrame], frames_b: Sequence[HandFrame], *,
                          max_offset: float = 1.0, resolution: float = 0.0005,
                          min_correlation: float = 0.8) -> float:
    """B's clock minus A's (s), from the hand's palm speed, which a rigid transform between
    the sensors does not change: the lag within ±``max_offset`` that best correlates the two
    speed profiles (Pearson, over at least half of A's span), found on a 5 ms grid and refined
    to ``resolution``. Raises :class:`SelfCalibrationError` (``no_clock_match``) when the
    best correlation is below ``min_correlation`` (a hand that did not move, or two
    different motions)."""
    ta, va = _palm_speed(frames_a)
    tb, vb = _palm_speed(frames_b)
    if ta.size < 10 or tb.size < 10:
        raise SelfCalibrationError("no_clock_match", "too few frames with a hand (or not in "
                                   "time order) to match the two sensors' clocks")
    grid = np.arange(ta[0], ta[-1], 0.005)
    coarse = np.arange(-max_offset, max_offset + 1e-12, 0.005)
    scores = _lag_scores(ta, va, tb, vb, coarse, grid)
    best = float(coarse[int(np.argmax(scores))])
    fine = np.arange(best - 0.005, best + 0.005 + 1e-12, resolution)
    fine_scores = _lag_scores(ta, va, tb, vb, fine, np.arange(ta[0], ta[-1], resolution))
    k = int(np.argmax(fine_scores))
    peak = float(fine_scores[k])
    if not peak >= min_correlation:
        raise SelfCalibrationError(
            "no_clock_match",
            f"the two sensors' palm speeds correlate at most {max(peak, -1.0):.2f} (need "
            f"{min_correlation:g}) within ±{max_offset:g} s: move the hand more, or give the "
            "offset")
    return float(fine[k])


# --- the estimate ------------------------------------------------------------------------

def _pair_rms(t: np.ndarray, a: np.ndarray, b: np.ndarray, index: np.ndarray,
              n_pairs: int) -> np.ndarray:
    """RMS residual (m) of each pair under T, from pooled points and their pair index."""
    d2 = np.sum((b @ t[:3, :3].T + t[:3, 3] - a) ** 2, axis=1)
    sums = np.bincount(index, weights=d2, minlength=n_pairs)
    counts = np.bincount(index, minlength=n_pairs)
    return np.sqrt(sums / np.maximum(counts, 1))


def calibrate_pair(frames_a: Sequence[HandFrame], frames_b: Sequence[HandFrame],
                   config: SelfCalConfig = SelfCalConfig()) -> SelfCalibration:
    """ᴬT_B from two sensors' frames of the same hand (see the module docstring).

    Frames are in each sensor's own coordinates (open sources with ``frame="sensor"``), or in
    any frame per sensor: the result maps B's coordinates into A's. Raises
    :class:`SelfCalibrationError` with the reason when the frames cannot determine it.
    """
    pairs = pair_frames(frames_a, frames_b, tolerance=config.tolerance, offset=config.offset)
    pts_a: list[np.ndarray] = []
    pts_b: list[np.ndarray] = []
    palm_a: list[np.ndarray] = []
    normal_a: list[np.ndarray] = []
    for fa, fb in pairs:
        xa, xb = pair_points(fa, fb)
        if len(xa) < 4:
            continue
        pts_a.append(xa)
        pts_b.append(xb)
        h = next(h for h in fa.hands if fb.hand(h.side) is not None)
        palm_a.append(h.palm_position)
        normal_a.append(h.palm_normal)
    n = len(pts_a)
    if n < config.min_pairs:
        raise SelfCalibrationError(
            "too_few_pairs",
            f"only {n} usable frame pairs (of {len(frames_a)} and {len(frames_b)} frames, "
            f"{len(pairs)} paired within {config.tolerance * 1000:g} ms at offset "
            f"{config.offset * 1000:g} ms, a usable pair has one hand seen by both sensors "
            f"with at least 4 joints); need {config.min_pairs}: record longer with the hand "
            "in view of both sensors, or fix --offset/--tolerance")
    index = np.concatenate([np.full(len(x), i) for i, x in enumerate(pts_a)])
    a, b = np.concatenate(pts_a), np.concatenate(pts_b)

    rng = np.random.default_rng(config.seed)
    bound = config.inlier_mm / 1000.0
    best_in = np.zeros(n, dtype=bool)
    trials = rng.choice(n, size=min(config.ransac_trials, n), replace=False)
    for i in trials:
        cand = kabsch(pts_b[i], pts_a[i])
        inl = _pair_rms(cand, a, b, index, n) < bound
        if inl.sum() > best_in.sum():
            best_in = inl
    need = math.ceil(config.min_inlier_fraction * n)
    if best_in.sum() < need:
        raise SelfCalibrationError(
            "no_consensus",
            f"no transform fits {need} of the {n} pairs within {config.inlier_mm:g} mm (best: "
            f"{int(best_in.sum())}): do both sensors see the same hand, with the clocks "
            "paired right (--offset)?")

    inliers = best_in
    t = np.eye(4)
    for _ in range(config.max_iterations):
        sel = inliers[index]
        t = kabsch(b[sel], a[sel])
        rms = _pair_rms(t, a, b, index, n)
        med = float(np.median(rms[inliers]))
        mad = float(np.median(np.abs(rms[inliers] - med)))
        cut = max(med + config.trim_factor * 1.4826 * mad, bound / 4.0)
        new = rms <= cut
        if np.array_equal(new, inliers) or new.sum() < need:
            break
        inliers = new
    sel = inliers[index]
    t = kabsch(b[sel], a[sel])

    inlier_a = a[sel]
    centred = inlier_a - inlier_a.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False) / math.sqrt(len(centred))
    if sv[1] * 1000.0 < config.min_spread_mm:
        raise SelfCalibrationError(
            "degenerate",
            f"the {len(centred)} points span {sv[1] * 1000:.1f} mm across their main line "
            f"(need {config.min_spread_mm:g}): a rotation about that line is undetermined; "
            "calibrate with the fingers tracked, the hand open")
    idx = np.flatnonzero(inliers)
    palms = np.array([palm_a[i] for i in idx])
    normals = np.array([normal_a[i] for i in idx])
    travel = float(np.max(np.ptp(palms, axis=0)))
    mean_n = normals.mean(axis=0)
    mean_n /= max(float(np.linalg.norm(mean_n)), 1e-12)
    cosines = np.clip(normals @ mean_n / np.maximum(np.linalg.norm(normals, axis=1), 1e-12),
                      -1.0, 1.0)
    rotation = math.degrees(float(np.max(np.arccos(cosines))))
    if travel < config.min_travel and rotation < config.min_rotation_deg:
        raise SelfCalibrationError(
            "no_motion",
            f"the hand neither moved (palm travel {travel * 1000:.0f} mm, need "
            f"{config.min_travel * 1000:g}) nor rotated ({rotation:.1f} deg, need "
            f"{config.min_rotation_deg:g}): move the flat hand slowly through the shared "
            "view while recording")

    residual_mm = math.sqrt(float(np.mean(
        np.sum((b[sel] @ t[:3, :3].T + t[:3, 3] - a[sel]) ** 2, axis=1)))) * 1000.0
    angles = [rotation_angle(kabsch(pts_b[i], pts_a[i])[:3, :3] @ t[:3, :3].T) for i in idx]
    residual_deg = math.degrees(math.sqrt(float(np.mean(np.square(angles)))))
    num = den = 0.0
    for i in idx:
        ca, cb = pts_a[i] - pts_a[i].mean(axis=0), pts_b[i] - pts_b[i].mean(axis=0)
        rb = cb @ t[:3, :3].T
        num += float(np.sum(ca * rb))
        den += float(np.sum(rb * rb))
    return SelfCalibration(transform=t, residual_mm=residual_mm, residual_deg=residual_deg,
                           pairs_used=int(inliers.sum()), pairs_total=n,
                           points_used=int(sel.sum()), travel=travel, rotation_deg=rotation,
                           hand_scale=num / den if den > 0.0 else math.nan)
