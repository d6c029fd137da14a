"""Write throughput of the two MCAP writers the recorder could use: ``mcap`` and ``foxglove-sdk``.

The payload is what the recorder writes for one Leap frame: a two-hand frame as
:func:`gesture_bridge.frames.frame_to_dict` makes it (JSON, ~3 kB), on one channel with
zstd-compressed 1 MiB chunks, the two libraries' defaults. Each writer gets the same
already-encoded bytes, so the figure is the writer's own cost (framing, chunking,
compression, indexes, CRCs), measured in CPU seconds of this process (the machine is shared:
wall time is noisy). foxglove-sdk compresses on its own threads, so its process CPU time
counts those too.

    python tools/bench_mcap_write.py --messages 60000
    python tools/bench_mcap_write.py --recorder     # gesture-bridge's recorder, per frame

Only the standard library and the two writers are imported, so it runs in any venv that has
them (foxglove-sdk is not a dependency of gesture-bridge: ``pip install foxglove-sdk`` in a
scratch venv to compare).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import tempfile
import time


def hand_frame_payload(i: int, rng: random.Random) -> bytes:
    """A two-hand frame shaped as frame_to_dict writes it, floats as repr writes them."""

    def v3() -> list[float]:
        return [rng.uniform(-0.3, 0.3) for _ in range(3)]

    hands = [{"side": side, "id": k, "palm_position": v3(), "palm_normal": v3(),
              "direction": v3(), "palm_velocity": v3(), "grab": rng.random(),
              "pinch": rng.random(), "confidence": 1.0,
              "fingers": [{"name": n, "extended": bool(rng.getrandbits(1)),
                           "joints": [v3() for _ in range(4)], "direction": v3()}
                          for n in ("thumb", "index", "middle", "ring", "pinky")]}
             for k, side in enumerate(("left", "right"))]
    d = {"kind": "hand", "t": i / 110.0, "frame_id": "G", "hands": hands}
    return json.dumps(d, separators=(",", ":")).encode()


SCHEMA = json.dumps({"title": "gesture_bridge.HandFrame", "type": "object"}).encode()


def bench_mcap(path: str, payloads: list[bytes]) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="bench")
        sid = w.register_schema("gesture_bridge.HandFrame", "jsonschema", SCHEMA)
        cid = w.register_channel("/hands/raw", "json", sid)
        for i, data in enumerate(payloads):
            t = i * 9_090_909
            w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=i)
        w.finish()


def bench_foxglove(path: str, payloads: list[bytes]) -> None:
    import foxglove
    from foxglove import Schema

    os.remove(path)
    with foxglove.open_mcap(path):
        ch = foxglove.Channel("/hands/raw", message_encoding="json",
                              schema=Schema(name="gesture_bridge.HandFrame",
                                            encoding="jsonschema", data=SCHEMA))
        for i, data in enumerate(payloads):
            ch.log(data, log_time=i * 9_090_909)


def bench_recorder(repeat: int) -> int:
    from pathlib import Path

    from gesture_bridge.frames import HandFrame
    from gesture_bridge.recording import McapRecorder
    from gesture_bridge.sources import open_source
    from gesture_bridge.sources.replay import _Writer

    script = Path(__file__).resolve().parents[1] / "vocabularies" / "scripts" / "demo_all.yaml"
    src = open_source(f"synthetic:{script}")
    frames = list(src.iter_frames())
    hands = [f for f in frames if isinstance(f, HandFrame) and f.hands]
    bodies = [f for f in frames if not isinstance(f, HandFrame)]
    print(f"{len(hands)} hand frames with a hand, {len(bodies)} body frames (demo_all)")
    with tempfile.TemporaryDirectory() as tmp:
        for label, sample in (("hand frame", hands), ("body frame", bodies)):
            for name in ("McapRecorder", "JSON Lines"):
                best = float("inf")
                for _ in range(repeat):
                    path = Path(tmp) / ("x.mcap" if name == "McapRecorder" else "x.jsonl")
                    c0 = time.process_time()
                    w = (McapRecorder(path, block=True) if name == "McapRecorder"
                         else _Writer(path, src, None))
                    for f in sample:
                        w.frame(f)
                    w.close()
                    best = min(best, time.process_time() - c0)
                print(f"{name:13s} {label}: {best / len(sample) * 1e6:6.1f} us CPU each "
                      f"(both threads), {os.path.getsize(path) / len(sample):6.0f} B each")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=60_000,
                    help="messages per writer (default 60000: 9 min of Leap frames)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per writer; the best is shown")
    ap.add_argument("--recorder", action="store_true",
                    help="instead: CPU per frame of gesture-bridge's McapRecorder (raw frame "
                         "+ scene entities, encoded, chunked, compressed) and of the JSON "
                         "Lines writer, on the synthetic performer's frames (needs the project)")
    args = ap.parse_args()
    if args.recorder:
        return bench_recorder(args.repeat)
    rng = random.Random(1)
    payloads = [hand_frame_payload(i, rng) for i in range(args.messages)]
    mb = sum(map(len, payloads)) / 1e6
    print(f"{args.messages} messages, {mb:.1f} MB of JSON, zstd chunks of 1 MiB")
    for name, fn in (("mcap", bench_mcap), ("foxglove-sdk", bench_foxglove)):
        try:
            __import__("mcap" if name == "mcap" else "foxglove")
        except ImportError:
            print(f"{name:13s} not installed")
            continue
        best_cpu = best_wall = float("inf")
        size = 0
        for _ in range(args.repeat):
            with tempfile.NamedTemporaryFile(suffix=".mcap", delete=False) as tmp:
                path = tmp.name
            c0, w0 = time.process_time(), time.perf_counter()
            fn(path, payloads)
            best_cpu = min(best_cpu, time.process_time() - c0)
            best_wall = min(best_wall, time.perf_counter() - w0)
            size = os.path.getsize(path)
            os.remove(path)
        print(f"{name:13s} cpu {best_cpu:6.3f} s ({best_cpu / args.messages * 1e6:5.1f} us/msg, "
              f"{args.messages / best_cpu:8.0f} msg/s), wall {best_wall:6.3f} s, "
              f"file {size / 1e6:5.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
