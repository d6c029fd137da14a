"""The fusion gives what it gave before, to the last few ulps (issue 12, the 50 µs goal):
every fused frame, element action and event of the shipped Leap recordings and of the
performer seen by the paper's two sensors, hashed, against frozen digests
(``python tests/test_fusion_reference.py`` prints them; a change that alters a fused value
on purpose must say why and refreeze). Frozen first from the per-finger implementation of
commit 5e9a3e2; refrozen at 2bfa43a, whose default fusion consults each sensor's line of
sight and takes the best view at rest (issue 12: Algorithm 1 as printed trusted the blind
sensor), so every fused value may change there and nowhere else; refrozen again when the
arithmetic moved into compiled kernels (gesture_bridge/tracking/_fusion_kernels.py): the same
operations in the same order, but libm's atan2/cos/acos and scalar dot products round the
last bit differently from numpy's vectorised ones. Before refreezing, both versions fused
the same 120 scenario runs (these six, 36 trials of the occlusion model, three fusion
configurations): no status, palm sensor, element action, event or extended flag differed,
and no value by more than 2.6e-15.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from gesture_bridge.evaluation import two_sensors as sim
from gesture_bridge.frames import HandFrame
from gesture_bridge.sources.leap import LeapFileSource
from gesture_bridge.tracking.fusion import HandFusion

DATA = Path(__file__).resolve().parent / "data" / "leap_v6"
RECORDINGS = ("grab.json", "pinch.json", "HandSplay-110fps.json", "test-paddle-rightwards.json")
SENSORS = sim.paper_sensors()
RATE = 110.0

FROZEN = {
    "grab.json":
        "ff38b5450812666affb141842f9f602f0091b7cbd7dc001d79e29053c2becb7b",
    "pinch.json":
        "de4b4ad7168f7aec2d26f7f74e3e757604a2eefb09884a2ea27652d36c1f5f77",
    "HandSplay-110fps.json":
        "29d4808b7f4c231f0485ba189a397cc554332e89bb16ec633385ef0bafe1bd58",
    "test-paddle-rightwards.json":
        "b24d30091394c809547a3a85836c7cb3b95c778e54177ecb3884699e81637e4c",
    "performer-push":
        "0a0a539aafc77f5ea8eb77d90ce90680374761aea916dbe2aad62e09ac5bb994",
    "performer-tick":
        "80550cc13dff423557f0aea2b5c84f3efb2d0918dabaf46d5f79835fa245971f",
}


class _Digest:
    def __init__(self) -> None:
        self.h = hashlib.sha256()

    def floats(self, *values: object) -> None:
        for v in values:
            self.h.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())

    def text(self, s: str) -> None:
        self.h.update(s.encode())

    def frame(self, f: HandFrame) -> None:
        self.floats(f.timestamp)
        self.text(f.frame_id)
        for h in f.hands:
            self.text(h.side)
            self.floats(h.palm_position, h.palm_normal, h.direction, h.palm_velocity,
                        h.grab_strength, h.pinch_strength, h.confidence, h.hand_id)
            for g in h.fingers:
                self.text(g.name + ("+" if g.extended else "-"))
                self.floats(g.joints, g.direction)

    def fusion(self, fusion: HandFusion) -> str:
        for a in fusion.actions:
            self.text(a.side + a.feature)
            self.floats(a.start, a.end, a.start_value, a.end_value)
        for e in fusion.events:
            self.text(e.sensor + e.kind)
            self.floats(e.t)
        return self.h.hexdigest()


def _recording(name: str) -> str:
    """The recording as the bottom sensor and, as the side one, the same hand 3 frames later
    with 1.5 mm of noise, a ring finger lost for 40 frames and a 0.2 s stall."""
    frames = [f for f in LeapFileSource(DATA / name).iter_frames() if f.hands][:400]
    rng = np.random.default_rng(7)
    side = [sim.view(f, np.eye(4), noise=0.0015, rng=rng, frame_id="G") for f in frames]
    for f in side[100:140]:
        for h in f.hands:
            h.fingers[3].joints = np.full((4, 3), np.nan)
    fusion = HandFusion(SENSORS)
    d = _Digest()
    for k in range(len(frames) + 3):
        now = k / RATE
        if k < len(frames):
            d.frame(fusion.push("bottom", HandFrame(timestamp=now, hands=frames[k].hands), now))
        j = k - 3
        if 0 <= j < len(side) and not 200 <= j < 222:
            d.frame(fusion.push("side", HandFrame(timestamp=now, hands=side[j].hands), now))
    return d.fusion(fusion)


def _performer(tick: bool) -> str:
    """The performer's right hand closing and opening while it rolls 0 → 150° → 0, the paper's
    two sensors with 1 mm of noise each, the side one 2 frames late; a left hand the side
    sensor alone sees for a while."""
    n = 600
    k = np.arange(n)
    phase = 2.0 * math.pi * k / n
    states = np.zeros((n, 11))
    states[:, 2] = 0.2
    states[:, 5] = np.radians(75.0) * (1.0 - np.cos(phase))
    states[:, 6:11] = (0.5 - 0.5 * np.cos(phase * 5.0))[:, None]
    states[:, 6] *= 0.7
    truth = sim.hand_frames(states, k / RATE)
    left = sim.hand_frames(states[:, :] * np.r_[np.ones(5), 0.0, np.full(5, 0.5)],
                           k / RATE, side="left")
    rng = np.random.default_rng(11)
    bottom = [sim.view(f, np.eye(4), noise=0.001, rng=rng, frame_id="G") for f in truth]
    side = [sim.view(f, np.eye(4), noise=0.001, rng=rng, frame_id="G") for f in truth]
    for i in range(300, 360):
        side[i].hands = side[i].hands + left[i].hands
    fusion = HandFusion(SENSORS)
    d = _Digest()
    for i in range(n + 2):
        now = i / RATE
        fb = bottom[i] if i < n else None
        fs = side[i - 2] if i >= 2 else None
        if tick:
            if fb is not None:
                fusion.update("bottom", HandFrame(timestamp=now, hands=fb.hands), now)
            if fs is not None:
                fusion.update("side", HandFrame(timestamp=now, hands=fs.hands), now)
            d.frame(fusion.fused(now))
        else:
            if fb is not None:
                d.frame(fusion.push("bottom", HandFrame(timestamp=now, hands=fb.hands), now))
            if fs is not None:
                d.frame(fusion.push("side", HandFrame(timestamp=now, hands=fs.hands), now))
    return d.fusion(fusion)


def digests() -> dict[str, str]:
    out = {name: _recording(name) for name in RECORDINGS}
    out["performer-push"] = _performer(False)
    out["performer-tick"] = _performer(True)
    return out


@pytest.mark.parametrize("name", RECORDINGS)
def test_a_recording_fuses_to_the_frozen_reference(name):
    assert _recording(name) == FROZEN[name]


@pytest.mark.parametrize("tick", [False, True], ids=["push", "tick"])
def test_the_performer_fuses_to_the_frozen_reference(tick):
    assert _performer(tick) == FROZEN["performer-tick" if tick else "performer-push"]


if __name__ == "__main__":
    for key, value in digests().items():
        print(f'    "{key}": "{value}",')
