"""What one hand sensor sees of the performer's hand: occlusion by the hand itself (issue 12,
step 5; the multi-Leap paper's §2.1, reading notes 1.4).

The paper names two occlusions: *finger occlusion* (the palm turned toward 90° from the
sensor: the fingers hide one another) and *palm occlusion* (toward 180°: the palm hides the
curled fingers). Its Fig. 8 shows what the SDK then reports: a thumb extended that is not
(side grasp), a half grasp for a fist (palm up). This model reproduces that mechanism:

1. **Visibility** (:func:`visible_fraction`), by ray casting: each finger joint (PIP, DIP,
   tip) is seen when the segment to it from at least one of the sensor's two cameras
   (``baseline`` apart along the sensor's x, the Leap's 40 mm) misses the palm (a slab:
   a rectangle ``palm_half`` about the palm centre in the plane of d and t) and the bones
   of the other fingers (capsules of radius ``finger_radius``). A finger is *tracked* when
   at least ``seen_fraction`` of its three joints are seen.
2. **The SDK's guess** (:class:`SensorModel`, per finger and per joint: the MCP, PIP and
   DIP flexions and the MCP abduction of :class:`.hand.FingerAngles`): a tracked finger's
   reported angles follow the true ones; an untracked one's drift from their last tracked
   values, with time constant ``tau`` (0.3 s), toward what the SDK's hand model makes of
   them: for fingers 2-5, the mean angles, joint by joint, of those of them it does see
   (``coupled_fingers``: the model moves the four fingers together, so a fist seen by its
   little finger is guessed a fist), else, and for the thumb always, the prior pose
   (``prior_curl`` spread over the joints as a curl, a relaxed open hand, thumb out: the
   extended thumb of Fig. 8a, the half grasp of Fig. 8b); a finger on the edge of
   visibility flickers between the two.
3. **Noise**: every joint angle's own error, growing with the palm angle θ_p, ``noise_deg``
   at 0° to ``noise_deg_90`` at 90° and beyond (``occluded_noise_factor`` times that on an
   untracked finger), a *bias* drawn per joint for each :meth:`SensorModel.observe_angles`
   (an accuracy error, not jitter: the SDK's estimate is filtered, and a white error of a
   few degrees per frame would never let a held pose be STABLE by the paper's energy
   test, 0.0008 rad² ≈ σ 1.6°), plus a white ``jitter_deg`` per joint; the reported hand is
   rebuilt from the reported joint angles (:func:`.hand.hand_geometry`), so its extended
   flags, grab and pinch come from the corrupted geometry, as the SDK's do; plus
   ``joint_noise`` (m) on every joint and the palm.

The palm and finger dimensions are the fusion's own (:class:`gesture_bridge.tracking.fusion.
FusionConfig` ``palm_half``, ``finger_radius``: an adult hand, a palm 90 × 80 mm, fingers
18 mm thick), so that what the fusion's line of sight assumes is the hand the sensor sees.

The sensor reports the whole hand in G (its calibration applied): a simulated *calibrated*
sensor, what :class:`gesture_bridge.tracking.fusion.HandFusion` takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesture_bridge.frames import Finger, Hand, HandFrame

from .hand import FINGERS, FLEX_PER_CURL, FingerAngles, HandGeometry, hand_geometry

__all__ = ["OcclusionConfig", "SensorModel", "visible_fraction"]


@dataclass(frozen=True)
class OcclusionConfig:
    """Parameters of the occlusion model (module docstring)."""

    baseline: float = 0.040
    finger_radius: float = 0.009
    palm_half: tuple[float, float] = (0.045, 0.040)
    """Half length (along d) and half width (along t) of the palm slab, m."""
    palm_forward: float = 0.0
    """The slab's centre ahead of the palm centre along d, m."""
    seen_fraction: float = 0.3
    """A finger is tracked when at least this fraction of its PIP, DIP and tip are seen: one
    of the three (the SDK fits a whole hand to what it sees, so a knuckle in view holds its
    finger; the paper's §2.1 has the side sensor track the palm-up fist whose index the
    other curled fingers half hide from it). 0.5 (two of three) lost that index in most
    palm-up trials, contrary to §2.1."""
    tau: float = 0.3
    """s, the reading notes' 0.3 s. (A guess this fast is itself an element action, its
    5-frame variance above 0.0008 rad², that Algorithm 1 as printed trusts over the sensor
    that sees the finger; the fusion's line-of-sight test, not a slow guess, now keeps it out:
    :class:`gesture_bridge.tracking.fusion.FusionConfig` ``occlusion``.)"""
    prior_curl: tuple[float, ...] = (0.05, 0.35, 0.35, 0.35, 0.35)
    coupled_fingers: bool = True
    """The SDK's hand model couples fingers 2-5: a hidden one is guessed from those it
    sees (toward their mean curl, with ``tau``); False: toward ``prior_curl`` always."""
    noise_deg: float = 1.0
    """Per-joint angle error (σ, degrees, each of MCP, PIP, DIP and the abduction drawn on
    its own) with the palm facing the sensor: the reading notes' 1° (1.4 e, simulation)."""
    noise_deg_90: float = 5.0
    """The same at a palm angle of 90° and beyond (an oblique, self-occluded view): the
    reading notes' 5°."""
    occluded_noise_factor: float = 1.0
    """> 1 makes the error step when a finger is lost: a false element action (see tau)."""
    jitter_deg: float = 0.3
    joint_noise: float = 0.0001
    rate: float = 110.0


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(distance, s): the shortest distance between segments p0→p1 and q0→q1 (broadcast over
    leading axes) and the fraction s along p0→p1 of the closest point."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    denom = a * e - b * b
    s = np.where(denom > 1e-18, np.clip((b * f - c * e) / np.where(denom > 1e-18, denom, 1.0),
                                        0.0, 1.0), 0.0)
    t = (b * s + f) / np.where(e > 1e-18, e, 1.0)
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    closest = p0 + s[..., None] * d1 - (q0 + t_c[..., None] * d2)
    return np.linalg.norm(closest, axis=-1), s


def visible_fraction(geom: HandGeometry, t_g_sensor: np.ndarray,
                     config: OcclusionConfig = OcclusionConfig()) -> np.ndarray:
    """(F, 5): the fraction of each finger's PIP, DIP and tip that at least one of the
    sensor's cameras sees past the palm and the other fingers (module docstring, step 1)."""
    t = np.asarray(t_g_sensor, dtype=float)
    origin, xaxis = t[:3, 3], t[:3, 0]
    cams = np.stack([origin - 0.5 * config.baseline * xaxis,
                     origin + 0.5 * config.baseline * xaxis])          # (2, 3)
    joints = geom.joints                                                # (F, 5, 4, 3)
    nf = joints.shape[0]
    query = joints[:, :, 1:].reshape(nf, 15, 3)                         # PIP, DIP, tip
    owner = np.repeat(np.arange(5), 3)
    bones0 = joints[:, :, :3].reshape(nf, 15, 3)
    bones1 = joints[:, :, 1:].reshape(nf, 15, 3)
    bone_owner = np.repeat(np.arange(5), 3)
    # palm slab
    n = geom.normal
    d = geom.direction
    tt = np.cross(d, n)
    centre = geom.palm + config.palm_forward * d
    seen = np.zeros((nf, 2, 15), dtype=bool)
    for k in range(2):
        c = cams[k]
        ray = query - c                                                 # (F, 15, 3)
        denom = np.sum(ray * n[:, None, :], axis=-1)
        s = np.sum((centre - c) * n, axis=-1)[:, None] / np.where(
            np.abs(denom) > 1e-12, denom, 1e-12)
        hit = centre[:, None, :] - (c + s[..., None] * ray)
        in_slab = ((np.abs(np.sum(hit * d[:, None, :], axis=-1)) <= config.palm_half[0])
                   & (np.abs(np.sum(hit * tt[:, None, :], axis=-1)) <= config.palm_half[1]))
        length = np.linalg.norm(ray, axis=-1)
        margin = 1.0 - config.finger_radius / np.maximum(length, 1e-9)
        palm_block = in_slab & (s > 0.0) & (s < margin)
        # other fingers' bones: (F, 15 queries, 15 bones)
        dist, sb = _segment_distance(np.broadcast_to(c, query.shape)[:, :, None, :],
                                     query[:, :, None, :], bones0[:, None, :, :],
                                     bones1[:, None, :, :])
        other = owner[:, None] != bone_owner[None, :]
        finger_block = np.any(other & (dist < config.finger_radius)
                              & (sb < margin[:, :, None]), axis=-1)
        seen[:, k] = ~(palm_block | finger_block)
    visible = np.any(seen, axis=1)                                      # (F, 15)
    return visible.reshape(nf, 5, 3).mean(axis=2)


def _palm_angle(normal: np.ndarray, t_g_sensor: np.ndarray) -> np.ndarray:
    minus_y = -np.asarray(t_g_sensor, dtype=float)[:3, 1]
    return np.arccos(np.clip(normal @ minus_y, -1.0, 1.0))


class SensorModel:
    """One simulated calibrated hand sensor (module docstring): performer states (and, when
    given, the fingers' joint angles) in, the hand frames this sensor reports out, in G."""

    def __init__(self, t_g_sensor: np.ndarray, config: OcclusionConfig | None = None,
                 *, rng: np.random.Generator | None = None, side: str = "right") -> None:
        self.t_g_sensor = np.asarray(t_g_sensor, dtype=float)
        self.config = config if config is not None else OcclusionConfig()
        self.rng = rng if rng is not None else np.random.default_rng()
        self.side = side

    def observe_angles(self, states: np.ndarray, angles: FingerAngles | None = None
                       ) -> tuple[FingerAngles, np.ndarray, np.ndarray]:
        """(reported joint angles, tracked (F, 5) bool, θ_p (F,) rad) for the true hand
        ``states`` (F, 11) with ``angles`` (default: the states' curls) at the config's rate,
        starting from a hand seen as it is. Every joint angle (MCP, PIP, DIP flexion and the
        MCP abduction) is the SDK's own: followed while the finger is tracked, guessed (the
        module docstring, step 2) while it is not, each with its own error (step 3)."""
        cfg = self.config
        states = np.atleast_2d(states)
        nf = states.shape[0]
        if angles is None:
            angles = FingerAngles.from_curls(states[:, 6:11])
        elif len(angles) == 1 and nf > 1:
            angles = angles.repeat(nf)
        geom = hand_geometry(states, self.side, angles=angles)
        tracked = visible_fraction(geom, self.t_g_sensor, cfg) >= cfg.seen_fraction
        theta_p = _palm_angle(geom.normal, self.t_g_sensor)
        sigma = np.radians(cfg.noise_deg + (cfg.noise_deg_90 - cfg.noise_deg) * np.clip(
            theta_p / (math.pi / 2), 0.0, 1.0))                         # (F,) rad per joint
        jitter = math.radians(cfg.jitter_deg)
        alpha = 1.0 - math.exp(-1.0 / (cfg.rate * cfg.tau))
        # per finger: MCP, PIP, DIP flexion and the MCP abduction, (F, 5, 4)
        true = np.concatenate((angles.flexion, angles.abduction[:, :, None]), axis=2)
        prior = np.concatenate((np.asarray(cfg.prior_curl, dtype=float)[:, None]
                                * FLEX_PER_CURL, np.zeros((5, 1))), axis=1)
        reported = np.empty_like(true)
        held = true[0].copy()
        bias = self.rng.normal(0.0, 1.0, (5, 4))
        coupled = np.zeros(5, dtype=bool)
        coupled[1:] = cfg.coupled_fingers
        for k in range(nf):
            seen = tracked[k]
            # the hand model's guess: the four fingers move together, so a hidden one goes
            # toward the mean joint angles of the fingers 2-5 in sight; the thumb (and a
            # hand with none of them in sight) toward the prior
            target = prior
            visible = seen & coupled
            if visible.any():
                target = np.where(coupled[:, None], true[k][visible].mean(axis=0), prior)
            held = np.where(seen[:, None], true[k], held + alpha * (target - held))
            scale = sigma[k] * np.where(seen, 1.0, cfg.occluded_noise_factor)[:, None]
            reported[k] = held + bias * scale + self.rng.normal(0.0, jitter, (5, 4))
        flex = np.clip(reported[:, :, :3], -math.radians(10.0), FLEX_PER_CURL[None] * 1.1)
        return FingerAngles(flex, reported[:, :, 3]), tracked, theta_p

    def observe(self, states: np.ndarray, angles: FingerAngles | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`observe_angles` with the reported angles as states (F, 11): their curls
        the reported fingers' equivalent curls (:meth:`FingerAngles.curls`)."""
        reported, tracked, theta_p = self.observe_angles(states, angles)
        out = np.array(np.atleast_2d(states), dtype=float)
        out[:, 6:11] = np.clip(reported.curls(), 0.0, 1.0)
        return out, tracked, theta_p

    def frames(self, states: np.ndarray, times: np.ndarray,
               angles: FingerAngles | None = None) -> list[HandFrame]:
        """The frames (in G) this sensor reports of the hand in ``states`` (fingers from
        ``angles`` when given, else the states' curls) at ``times``."""
        reported, _, _ = self.observe_angles(states, angles)
        geom = hand_geometry(states, self.side, angles=reported)
        sigma = self.config.joint_noise
        out = []
        for k, t in enumerate(times):
            joints = geom.joints[k] + self.rng.normal(0.0, sigma, (5, 4, 3))
            fdir = joints[:, 3] - joints[:, 2]
            fdir = fdir / np.linalg.norm(fdir, axis=1, keepdims=True)
            fingers = tuple(Finger(name=FINGERS[i], extended=bool(geom.extended[k, i]),
                                   joints=joints[i], direction=fdir[i]) for i in range(5))
            hand = Hand(side=self.side,  # type: ignore[arg-type]
                        palm_position=geom.palm[k] + self.rng.normal(0.0, sigma, 3),
                        palm_normal=geom.normal[k].copy(), direction=geom.direction[k].copy(),
                        palm_velocity=np.zeros(3), grab_strength=float(geom.grab[k]),
                        fingers=fingers, pinch_strength=float(geom.pinch[k]), hand_id=1)
            out.append(HandFrame(timestamp=float(t), hands=(hand,)))
        return out
