"""The fusion's per-frame arithmetic, compiled (numba): :mod:`gesture_bridge.tracking.fusion`
is the specification (its module docstring states every formula used here); this module holds
the loops that compute it, because on arrays of 5 fingers × 3 coordinates the cost of numpy
is its calls, not its arithmetic (issue 12's 50 µs per pair of frames was ~50× too little for
the ~400 small numpy calls a pair took; ``python tools/eval_fusion.py --bench``).

Each kernel is one call from Python per frame (or per fused hand) on plain arrays:

- :func:`geometry`: a hand's palm axes, bones and (θ_s, θ_l);
- :func:`track_update`: one sensor's 5-sample window of the 10 features, its averages,
  energies and STABLE/RISING/DECLINE statuses;
- :func:`line_of_sight`: which of a finger's PIP, DIP and tip a sensor has in sight;
- :func:`step`: one side's Algorithm 1 step, its completions, the line-of-sight gate and
  the element actions' starts and ends, on that side's state array;
- :func:`rebuild`: the palm sensor's fingers turned to the fused angles, their flags, the
  fused grab and pinch.

The kernels called from Python have explicit signatures, so they are compiled (or loaded from
numba's cache) when this module is imported, i.e. when the first fusion is built, never while
frames flow: float64 throughout, C-contiguous for the fusion's own buffers, any layout for the
arrays of a frame (a hand's joints, direction, normal and palm position).

Arithmetic is IEEE double without fast-math (no reassociation, no fused multiply-add), in the
order the numpy version used (commit 9a419af), so values agree with it to the last few ulps:
numba's transcendental functions and numpy's dot products may round differently
(tests/test_fusion_reference.py was refrozen for that, nothing else). Kernels are compiled
on first use and cached beside this file (``cache=True``); ``error_model="numpy"`` makes a
division by zero give inf/NaN as numpy does, never an exception.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}
_jit = numba.njit(**_OPTIONS)


def _entry(*signature):  # noqa: ANN202 (a decorator)
    """A kernel called from Python: compiled for ``signature`` at import."""
    return numba.njit(tuple(signature), **_OPTIONS)


_f, _i, _b = numba.float64, numba.int64, numba.boolean
_F1, _F2, _F3 = _f[::1], _f[:, ::1], _f[:, :, ::1]      # the fusion's own buffers
_I1, _B1 = _i[::1], _b[::1]
_A1, _A2, _A3 = _f[:], _f[:, :], _f[:, :, :]           # a frame's arrays, any layout

STABLE, RISING, DECLINE = 0, 1, -1

# --- the per-side state of :func:`step`: rows of one (ROWS, 10) float array -----------------
HELD, LAST_FIRST, LAST_SECOND, ACTIVE, PREV_B, PREV_S, START, START_VALUE, ENDING = range(9)
ROWS = 9
# and of its (FLAGS,) int array
HAS_HELD, LAST_PALM = 0, 1
"""``LAST_PALM``: the palm sensor of the last two-sensor step (0 B, 1 S) or −1: none."""
FLAGS = 2

# --- a hand's geometry: one flat array (:func:`geometry`) -----------------------------------
RAW, AXES, BONES, JOINTS, PALM_ANGLE, ALL_TRACKED, GEO = 0, 10, 19, 94, 154, 155, 156
"""Offsets: θ_s then θ_l (10), the palm axes d, n, t (3 × 3), per finger the unit bones
u₁..u₃, their lengths and w (5 × 15), the joints (5 × 4 × 3), θ_p for the sensor (1), 1 when
every θ_s is finite (1)."""
SIGHT = 73
"""The last fused hand for the line of sight: joints (60), palm (3), axes (9), 1 when set."""

# Algorithm 1 as a table, indexed 3·(B + 1) + (S + 1): 0 held, 1 the larger, 2 the smaller,
# 3 B's, 4 S's average; the two tables differ in the mixed rule only (module docstring of
# fusion.py): B's when ^Bθ_p <= ^Sθ_p, else S's.
RULE_B = np.array([2, 3, 3, 4, 0, 4, 3, 3, 1], dtype=np.int64)
RULE_S = np.array([2, 3, 4, 4, 0, 4, 4, 3, 1], dtype=np.int64)


@_jit
def _max_nan(x, y):
    """np.maximum: NaN if either is NaN."""
    if x != x or y != y:
        return math.nan
    return x if x >= y else y


@_jit
def _min_nan(x, y):
    """np.minimum: NaN if either is NaN."""
    if x != x or y != y:
        return math.nan
    return x if x <= y else y


@_jit
def _clip01(x):
    """np.clip(x, 0, 1), NaN kept."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@_jit
def rule(status_b, status_s, palm_b, palm_s):
    """Algorithm 1's candidate (0..4, see :data:`RULE_B`) for one pair of statuses."""
    k = (status_b + 1) * 3 + (status_s + 1)
    return RULE_B[k] if palm_b <= palm_s else RULE_S[k]


@_jit
def candidate(c, avg_b, avg_s, held):
    if c == 0:
        return held
    if c == 1:
        return _max_nan(avg_b, avg_s)
    if c == 2:
        return _min_nan(avg_b, avg_s)
    if c == 3:
        return avg_b
    return avg_s


@_entry(_I1, _I1, _F1, _F1, _f, _f, _F1)
def algorithm1(status_b, status_s, avg_b, avg_s, palm_b, palm_s, held):
    """Algorithm 1 element-wise over 1-D arrays of equal length (the caller broadcasts)."""
    out = np.empty(avg_b.shape[0])
    for i in range(out.shape[0]):
        out[i] = candidate(rule(status_b[i], status_s[i], palm_b, palm_s),
                           avg_b[i], avg_s[i], held[i])
    return out


# --- features -------------------------------------------------------------------------------

@_entry(_F1, _A2, _A2, _A2, _A2, _A2, _A1, _A1, _b, _A1, _f)
def geometry(geo, j0, j1, j2, j3, j4, direction, normal, right, minus_y, norm_y):
    """Fill ``geo`` (:data:`GEO`,) with a hand's joints (five (4, 3) arrays, thumb to
    pinky), palm axes, bones, (θ_s, θ_l) and θ_p for the sensor whose −Y axis in G is
    ``minus_y`` (of length ``norm_y``)."""
    joints = geo[JOINTS:PALM_ANGLE].reshape((5, 4, 3))
    for f, src in enumerate((j0, j1, j2, j3, j4)):
        for k in range(4):
            for i in range(3):
                joints[f, k, i] = src[k, i]
    x, y, z = direction[0], direction[1], direction[2]
    r = math.sqrt(x * x + y * y + z * z)
    r = r if r > 0.0 else 1.0
    d0, d1, d2 = x / r, y / r, z / r
    x, y, z = normal[0], normal[1], normal[2]
    r = math.sqrt(x * x + y * y + z * z)
    r = r if r > 0.0 else 1.0
    c = (x / r * minus_y[0] + y / r * minus_y[1] + z / r * minus_y[2]) / norm_y
    geo[PALM_ANGLE] = math.acos(max(-1.0, min(1.0, c)))
    p = normal[0] * d0 + normal[1] * d1 + normal[2] * d2
    x, y, z = normal[0] - p * d0, normal[1] - p * d1, normal[2] - p * d2
    r = math.sqrt(x * x + y * y + z * z)
    r = r if r > 0.0 else 1.0
    n0, n1, n2 = x / r, y / r, z / r
    t0, t1, t2 = d1 * n2 - d2 * n1, d2 * n0 - d0 * n2, d0 * n1 - d1 * n0
    if not right:
        t0, t1, t2 = -t0, -t1, -t2
    geo[AXES], geo[AXES + 1], geo[AXES + 2] = d0, d1, d2
    geo[AXES + 3], geo[AXES + 4], geo[AXES + 5] = n0, n1, n2
    geo[AXES + 6], geo[AXES + 7], geo[AXES + 8] = t0, t1, t2
    bones = geo[BONES:JOINTS].reshape((5, 15))
    for f in range(5):
        for k in range(3):
            x = joints[f, k + 1, 0] - joints[f, k, 0]
            y = joints[f, k + 1, 1] - joints[f, k, 1]
            z = joints[f, k + 1, 2] - joints[f, k, 2]
            r = math.sqrt(x * x + y * y + z * z)
            bones[f, 9 + k] = r
            r = r if r > 0.0 else 1.0
            bones[f, 3 * k], bones[f, 3 * k + 1], bones[f, 3 * k + 2] = x / r, y / r, z / r
        u0, u1, u2 = bones[f, 0], bones[f, 1], bones[f, 2]
        lat = math.atan2(u0 * t0 + u1 * t1 + u2 * t2, u0 * d0 + u1 * d1 + u2 * d2)
        c, s = math.cos(lat), math.sin(lat)
        w0, w1, w2 = c * d0 + s * t0, c * d1 + s * t1, c * d2 + s * t2
        bones[f, 12], bones[f, 13], bones[f, 14] = w0, w1, w2
        # a = unit(w × n)
        x, y, z = w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0
        r = math.sqrt(x * x + y * y + z * z)
        r = r if r > 0.0 else 1.0
        a0, a1, a2 = x / r, y / r, z / r
        # MCP, PIP, DIP: signed angles about a from (w, u1, u2) to (u1, u2, u3)
        p0, p1, p2 = w0, w1, w2
        theta = 0.0
        for k in range(3):
            q0, q1, q2 = bones[f, 3 * k], bones[f, 3 * k + 1], bones[f, 3 * k + 2]
            x, y, z = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
            angle = math.atan2(a0 * x + a1 * y + a2 * z, p0 * q0 + p1 * q1 + p2 * q2)
            theta = angle if k == 0 else theta + angle
            p0, p1, p2 = q0, q1, q2
        geo[RAW + f] = theta
        geo[RAW + 5 + f] = lat
    tracked = 1.0
    for f in range(5):
        if not math.isfinite(geo[RAW + f]):
            tracked = 0.0
    geo[ALL_TRACKED] = tracked


# --- status window --------------------------------------------------------------------------

@_jit
def track_update(buf, meta, count, ready, status, avg, geo, threshold, hysteresis):
    """One sensor's window (``buf`` (n, 10), ``meta`` [pos, full], ``count`` and ``ready``
    (10,)) takes the features of ``geo`` (:func:`geometry`; NaN: not tracked); ``avg`` and
    ``status`` (10,) become its averages and statuses. All in place."""
    x = geo[RAW:RAW + 10]
    n = buf.shape[0]
    pos = meta[0]
    m = x.shape[0]
    ok_all = True
    for j in range(m):
        if not math.isfinite(x[j]):
            ok_all = False
    steady = meta[1] == 1 and ok_all
    if steady:
        for j in range(m):
            buf[pos, j] = x[j]
    else:
        full = True
        for j in range(m):
            ok = math.isfinite(x[j])
            if ok and count[j] == 0:
                for i in range(n):
                    buf[i, j] = x[j]
            if ok:
                buf[pos, j] = x[j]
                count[j] = min(count[j] + 1, n)
            else:
                count[j] = 0
            ready[j] = count[j] >= n
            full = full and ready[j]
        meta[1] = 1 if full else 0
    pos = (pos + 1) % n
    meta[0] = pos
    newest = (pos - 1) % n
    for j in range(m):
        mean = buf[0, j]
        for i in range(1, n):
            mean += buf[i, j]
        mean /= n
        avg[j] = mean if (steady or math.isfinite(x[j])) else math.nan
        e = 0.0
        for i in range(n):
            dev = buf[i, j] - mean
            e = dev * dev if i == 0 else e + dev * dev
        energy = e / n
        change = buf[newest, j] - buf[pos, j]
        s = status[j]
        if s == RISING:
            rising = change > -hysteresis or change >= 0.0
        elif s == DECLINE:
            rising = change >= hysteresis
        else:
            rising = change >= 0.0
        dynamic = energy >= threshold
        if meta[1] == 0:
            dynamic = dynamic and ready[j]
        status[j] = (RISING if rising else DECLINE) if dynamic else STABLE


@_entry(_F1, _A2, _A2, _A2, _A2, _A2, _A1, _A1, _b, _A1, _f, _F2, _I1, _I1, _B1, _I1, _F1,
        _f, _f)
def observe(geo, j0, j1, j2, j3, j4, direction, normal, right, minus_y, norm_y, buf, meta,
            count, ready, status, avg, threshold, hysteresis):
    """:func:`geometry` of one sensor's hand, then :func:`track_update` of its window with
    it: what the fusion does with each hand of each sensor frame, in one call."""
    geometry(geo, j0, j1, j2, j3, j4, direction, normal, right, minus_y, norm_y)
    track_update(buf, meta, count, ready, status, avg, geo, threshold, hysteresis)


# --- line of sight --------------------------------------------------------------------------

@_jit
def _seen(joints, palm, axes, origin, radius, half_d, half_t, needed, skip, out):
    """The number of each finger's PIP, DIP and tip in the sight of a sensor at ``origin``
    into ``out`` (5,); with ``needed`` > 0 only whether it reaches ``needed`` is exact (a
    finger's joints are tested until that is decided); a finger ``skip`` marks is not
    tested (0)."""
    o0, o1, o2 = origin[0], origin[1], origin[2]
    # per bone (15: finger k // 3, joint k % 3 to the next): its vector E, origin − start G,
    # E·E, E·G and 1/E·E (the division the closest points take, once a bone, not a pair)
    bone = np.empty((15, 9))
    for k in range(15):
        fk, jk = k // 3, k % 3
        e0 = joints[fk, jk + 1, 0] - joints[fk, jk, 0]
        e1 = joints[fk, jk + 1, 1] - joints[fk, jk, 1]
        e2 = joints[fk, jk + 1, 2] - joints[fk, jk, 2]
        g0, g1, g2 = o0 - joints[fk, jk, 0], o1 - joints[fk, jk, 1], o2 - joints[fk, jk, 2]
        e = e0 * e0 + e1 * e1 + e2 * e2
        bone[k, 0], bone[k, 1], bone[k, 2] = e0, e1, e2
        bone[k, 3], bone[k, 4], bone[k, 5] = g0, g1, g2
        bone[k, 6] = e
        bone[k, 7] = e0 * g0 + e1 * g1 + e2 * g2
        bone[k, 8] = 1.0 / (e if e > 1e-18 else 1.0)
    for fi in range(5):
        out[fi] = 0.0
    # the palm plane: (palm − origin)·n
    pn = ((palm[0] - o0) * axes[1, 0] + (palm[1] - o1) * axes[1, 1]
          + (palm[2] - o2) * axes[1, 2])
    r2 = radius * radius
    for i in range(15):
        fi, ji = i // 3, i % 3 + 1
        if skip[fi] or needed > 0 and (out[fi] >= needed or out[fi] + (4 - ji) < needed):
            continue   # not asked, or decided
        q0, q1, q2 = joints[fi, ji, 0], joints[fi, ji, 1], joints[fi, ji, 2]
        if not (math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2)):
            continue
        r0, r1, r2_ = q0 - o0, q1 - o1, q2 - o2
        a = r0 * r0 + r1 * r1 + r2_ * r2_
        length = math.sqrt(a)
        margin = 1.0 - radius / (length if length > 0.0 else 1.0)
        denom = r0 * axes[1, 0] + r1 * axes[1, 1] + r2_ * axes[1, 2]
        s = pn / (denom if abs(denom) > 1e-12 else 1e-12)
        h0 = (o0 - palm[0]) + s * r0
        h1 = (o1 - palm[1]) + s * r1
        h2 = (o2 - palm[2]) + s * r2_
        if (s > 0.0 and s < margin
                and abs(h0 * axes[0, 0] + h1 * axes[0, 1] + h2 * axes[0, 2]) <= half_d
                and abs(h0 * axes[2, 0] + h1 * axes[2, 1] + h2 * axes[2, 2]) <= half_t):
            continue
        inv_a = 1.0 / (a if a > 1e-18 else 1.0)
        blocked = False
        for k in range(15):
            if k // 3 == fi:
                continue
            e0, e1, e2 = bone[k, 0], bone[k, 1], bone[k, 2]
            g0, g1, g2 = bone[k, 3], bone[k, 4], bone[k, 5]
            e, f = bone[k, 6], bone[k, 7]
            c = r0 * g0 + r1 * g1 + r2_ * g2
            b = r0 * e0 + r1 * e1 + r2_ * e2
            # the ray's parameter of the point closest to the bone lies between those of its
            # ends' projections, −c/a and (b − c)/a: both past the margin, it cannot block
            if -c * inv_a >= margin and (b - c) * inv_a >= margin:
                continue
            den = a * e - b * b
            # the closest points of the ray (sc) and the bone (tc), clipped to both
            sc = _clip01((b * f - c * e) / (den if den > 1e-18 else 1.0))
            tc = _clip01((b * sc + f) * bone[k, 8])
            sc = _clip01((b * tc - c) * inv_a)
            if sc >= margin:
                continue
            x = g0 + sc * r0 - tc * e0
            y = g1 + sc * r1 - tc * e1
            z = g2 + sc * r2_ - tc * e2
            if x * x + y * y + z * z < r2:
                blocked = True
                break
        if not blocked:
            out[fi] += 1.0


@_entry(_F3, _A1, _F2, _F1, _f, _f, _f)
def line_of_sight(joints, palm, axes, origin, radius, half_d, half_t):
    """(5,): the fraction of each finger's PIP, DIP and tip that a sensor at ``origin`` has in
    sight (``fusion.line_of_sight``); ``axes`` rows d, n, t."""
    out = np.empty(5)
    _seen(joints, palm, axes, origin, radius, half_d, half_t, 0, np.zeros(5, dtype=np.bool_),
          out)
    for fi in range(5):
        out[fi] /= 3.0
    return out


# --- one side's Algorithm 1 step ------------------------------------------------------------

@_jit
def _finite_or(x, other):
    return x if math.isfinite(x) else other


@_jit
def step(state, flags, sight, geo, palm_pos, stat_b, stat_s, avg_b, avg_s, palm_b, palm_s,
         palm_is_b, occlusion, origins, radius, half_d, half_t, seen_fraction, now):
    """One two-sensor step of one side (``fusion.HandFusion._algorithm``): ``state`` (ROWS,
    10) and ``flags`` (FLAGS,) updated in place, the fused values in ``state[HELD]``;
    ``stat_*`` already gated (palm gate); with ``occlusion``, each sensor (``origins`` rows
    B, S) sees a finger when ``seen_fraction`` of it is in its line of sight on ``sight``
    (:data:`SIGHT`: the last fused hand) or, before there is one, on ``geo`` and
    ``palm_pos``. Returns the number of element actions ending, marked in
    ``state[ENDING]``."""
    raw = geo[RAW:RAW + 10]
    sight_b = np.ones(5, dtype=np.bool_)
    sight_s = np.ones(5, dtype=np.bool_)
    if occlusion:
        if sight[SIGHT - 1] == 1.0:
            joints = sight[0:60].reshape((5, 4, 3))
            palm = sight[60:63]
            axes = sight[63:72].reshape((3, 3))
        else:
            joints = geo[JOINTS:PALM_ANGLE].reshape((5, 4, 3))
            palm = palm_pos
            axes = geo[AXES:BONES].reshape((3, 3))
        # a finger is seen with ``needed`` of its 3 joints, the least k with k/3 >= fraction
        needed = 3
        while needed > 1 and (needed - 1) / 3.0 >= seen_fraction:
            needed -= 1
        # the palm sensor's sight of every finger; the other's only where it decides
        # something: the palm sensor does not see the finger (the best view may be the
        # other's), or the other's status of the finger is moving (its gate); elsewhere it is
        # taken as seen, which changes nothing (a gate on a STABLE status, a best view the
        # palm sensor already gives)
        count = np.empty(5)
        skip = np.zeros(5, dtype=np.bool_)
        p, o = (0, 1) if palm_is_b else (1, 0)
        sight_p, sight_o = (sight_b, sight_s) if palm_is_b else (sight_s, sight_b)
        stat_o = stat_s if palm_is_b else stat_b
        _seen(joints, palm, axes, origins[p], radius, half_d, half_t, needed, skip, count)
        for f in range(5):
            sight_p[f] = count[f] >= needed
            skip[f] = sight_p[f] and stat_o[f] == STABLE and stat_o[5 + f] == STABLE
        _seen(joints, palm, axes, origins[o], radius, half_d, half_t, needed, skip, count)
        for f in range(5):
            sight_o[f] = skip[f] or count[f] >= needed
    palm = 0 if palm_is_b else 1
    has_last = flags[LAST_PALM] == palm
    has_held = flags[HAS_HELD] == 1
    ending_count = 0
    for j in range(10):
        sb, ss = stat_b[j], stat_s[j]
        ab, as_ = avg_b[j], avg_s[j]
        first = ab if palm_is_b else as_
        second = as_ if palm_is_b else ab
        if occlusion:
            see_b, see_s = sight_b[j % 5], sight_s[j % 5]
            if not see_b:
                sb = STABLE
            if not see_s:
                ss = STABLE
            see_palm = see_b if palm_is_b else see_s
            see_other = see_s if palm_is_b else see_b
            use_second = (not see_palm) and see_other
            view = see_palm or see_other
            lead = second if use_second else first
            fallback = _finite_or(lead, _finite_or(first if use_second else second, raw[j]))
            if has_last:
                drift = (second - state[LAST_SECOND, j] if use_second
                         else first - state[LAST_FIRST, j])
                drift = 0.0 if drift != drift else drift
            else:
                drift = 0.0
        else:
            view = False
            lead = 0.0
            fallback = _finite_or(first, _finite_or(second, raw[j]))
            if has_last:
                drift = first - state[LAST_FIRST, j]
                drift = 0.0 if drift != drift else drift
            else:
                drift = 0.0
        held = _finite_or(state[HELD, j], fallback) if has_held else fallback
        state[LAST_FIRST, j] = first
        state[LAST_SECOND, j] = second
        active = state[ACTIVE, j] != 0.0
        both_stable = sb == STABLE and ss == STABLE
        hold = held + drift
        ending = active and both_stable
        if ending:
            hold = candidate(rule(int(state[PREV_B, j]), int(state[PREV_S, j]), palm_b, palm_s),
                             ab, as_, held)
        if occlusion and view:
            hold = lead
        hold = _finite_or(hold, fallback)
        state[PREV_B, j] = sb
        state[PREV_S, j] = ss
        value = _finite_or(candidate(rule(sb, ss, palm_b, palm_s), ab, as_, hold), fallback)
        moving = not both_stable
        if moving and not active:
            state[START, j] = now
            state[START_VALUE, j] = held
        state[ENDING, j] = 1.0 if ending else 0.0
        if ending:
            ending_count += 1
        state[ACTIVE, j] = 1.0 if moving else 0.0
        state[HELD, j] = value
    flags[HAS_HELD] = 1
    flags[LAST_PALM] = palm
    return ending_count


# --- the fused fingers ----------------------------------------------------------------------

@_entry(_A1, _f)
def grab(theta, fist):
    """clip((mean curl of fingers 2–5 − 0.05) / 0.85), curl = θ_s / ``fist`` (NaN as 0)."""
    total = 0.0
    for f in range(1, 5):
        c = theta[f] / fist
        c = 0.0 if c != c else c
        total = c if f == 1 else total + c
    return min(1.0, max(0.0, (total / 4.0 - 0.05) / 0.85))


@_entry(_A2)
def pinch(tips):
    """clip(1 − (d − 0.02) / 0.05), d the shortest thumb-tip to fingertip distance (m); 0
    when no distance is finite."""
    nearest = math.nan
    for f in range(1, 5):
        x = tips[f, 0] - tips[0, 0]
        y = tips[f, 1] - tips[0, 1]
        z = tips[f, 2] - tips[0, 2]
        dist = math.sqrt(x * x + y * y + z * z)
        if dist == dist and not dist >= nearest:
            nearest = dist
    if nearest != nearest:
        return 0.0
    return min(1.0, max(0.0, 1.0 - (nearest - 0.02) / 0.05))


@_jit
def _rotate(v0, v1, v2, k0, k1, k2, angle):
    """Rodrigues: v cos α + (k × v) sin α + k (k·v)(1 − cos α), k unit."""
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = k1 * v2 - k2 * v1, k2 * v0 - k0 * v2, k0 * v1 - k1 * v0
    p, q = k0 * v0 + k1 * v1 + k2 * v2, 1.0 - c
    return v0 * c + x * s + k0 * p * q, v1 * c + y * s + k1 * p * q, v2 * c + z * s + k2 * p * q


@_entry(_F1, _F1, _F3, _F2, _I1, _f, _f, _F1, _A1)
def rebuild(geo, fused, out, distal, bits, cos_chord, fist, sight, palm_pos):
    """The fingers of a hand (``geo``, :func:`geometry`) turned to the ``fused`` angles (10,)
    (``fusion._rebuilt``): their joints into ``out`` (5, 4, 3), distal directions into
    ``distal`` (5, 3), in ``bits`` (10,) extended (0..4) and tracked (5..9: every rebuilt
    joint finite; an untracked finger keeps its own tip for the pinch); with a ``sight``
    buffer (:data:`SIGHT`; empty: none) the fused hand is kept there for the next line of
    sight. Returns (grab, pinch)."""
    raw = geo[RAW:RAW + 10]
    joints = geo[JOINTS:PALM_ANGLE].reshape((5, 4, 3))
    d0, d1, d2 = geo[AXES], geo[AXES + 1], geo[AXES + 2]
    n0, n1, n2 = geo[AXES + 3], geo[AXES + 4], geo[AXES + 5]
    t0, t1, t2 = geo[AXES + 6], geo[AXES + 7], geo[AXES + 8]
    bones = geo[BONES:JOINTS].reshape((5, 15))
    # k_lat = unit(d × t)
    x, y, z = d1 * t2 - d2 * t1, d2 * t0 - d0 * t2, d0 * t1 - d1 * t0
    r = math.sqrt(x * x + y * y + z * z)
    r = r if r > 0.0 else 1.0
    k0, k1, k2 = x / r, y / r, z / r
    for f in range(5):
        for j in range(4):
            for i in range(3):
                out[f, j, i] = joints[f, j, i]
    tips = np.empty((5, 3))
    u = np.empty((3, 3))
    for f in range(5):
        flex = fused[f] - raw[f]
        flex = 0.0 if flex != flex else flex
        lat = fused[5 + f] - raw[5 + f]
        lat = 0.0 if lat != lat else lat
        for b in range(3):
            u[b, 0], u[b, 1], u[b, 2] = _rotate(bones[f, 3 * b], bones[f, 3 * b + 1],
                                                bones[f, 3 * b + 2], k0, k1, k2, lat)
        w0, w1, w2 = _rotate(bones[f, 12], bones[f, 13], bones[f, 14], k0, k1, k2, lat)
        x, y, z = w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0
        r = math.sqrt(x * x + y * y + z * z)
        r = r if r > 0.0 else 1.0
        a0, a1, a2 = x / r, y / r, z / r
        c0 = c1 = c2 = 0.0
        for b in range(3):
            u0, u1, u2 = _rotate(u[b, 0], u[b, 1], u[b, 2], a0, a1, a2,
                                 flex * ((b + 1) / 3.0))
            length = bones[f, 9 + b]
            if b == 0:
                c0, c1, c2 = u0 * length, u1 * length, u2 * length
            else:
                c0, c1, c2 = c0 + u0 * length, c1 + u1 * length, c2 + u2 * length
            out[f, b + 1, 0] = joints[f, 0, 0] + c0
            out[f, b + 1, 1] = joints[f, 0, 1] + c1
            out[f, b + 1, 2] = joints[f, 0, 2] + c2
            if b == 2:
                distal[f, 0], distal[f, 1], distal[f, 2] = u0, u1, u2
        x = out[f, 3, 0] - out[f, 0, 0]
        y = out[f, 3, 1] - out[f, 0, 1]
        z = out[f, 3, 2] - out[f, 0, 2]
        r = math.sqrt(x * x + y * y + z * z)
        r = r if r > 0.0 else 1.0
        bits[f] = 1 if (x / r) * w0 + (y / r) * w1 + (z / r) * w2 >= cos_chord else 0
        ok = True
        for j in range(4):
            for i in range(3):
                if not math.isfinite(out[f, j, i]):
                    ok = False
        bits[5 + f] = 1 if ok else 0
        src = out if ok else joints
        tips[f, 0], tips[f, 1], tips[f, 2] = src[f, 3, 0], src[f, 3, 1], src[f, 3, 2]
    if sight.shape[0] > 0:   # element by element: a slice assignment compiles its checks
        for f in range(5):
            for j in range(4):
                for i in range(3):
                    sight[12 * f + 3 * j + i] = out[f, j, i]
        for i in range(3):
            sight[60 + i] = palm_pos[i]
        for i in range(9):
            sight[63 + i] = geo[AXES + i]
        sight[SIGHT - 1] = 1.0
    return grab(fused, fist), pinch(tips)


@_entry(_F2, _I1, _F1, _F1, _A1, _I1, _I1, _F1, _F1, _f, _f, _b, _b, _F2, _f, _f, _f, _f, _f,
        _F3, _F2, _I1, _f, _f)
def fuse(state, flags, sight, geo, palm_pos, stat_b, stat_s, avg_b, avg_s, palm_b, palm_s,
         palm_is_b, occlusion, origins, radius, half_d, half_t, seen_fraction, now, out,
         distal, bits, cos_chord, fist):
    """:func:`step` then :func:`rebuild` on the fused values (the last fused hand kept in
    ``sight`` when ``occlusion``): one call per fused hand. Returns (the number of element
    actions ending, grab, pinch)."""
    ending = step(state, flags, sight, geo, palm_pos, stat_b, stat_s, avg_b, avg_s, palm_b,
                  palm_s, palm_is_b, occlusion, origins, radius, half_d, half_t,
                  seen_fraction, now)
    grab_, pinch_ = rebuild(geo, state[HELD], out, distal, bits, cos_chord, fist,
                            sight if occlusion else sight[:0], palm_pos)
    return ending, grab_, pinch_
