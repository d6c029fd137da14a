"""Soak the MCAP recorder: a whole session recorded at the sensors' rates, then checked.

A synthetic performer (body at 30 Hz as a Kinect, hands at ~110 Hz as a Leap, both for the
whole session) does body postures and hand swipes over and over for ``--minutes``, paced at
the sensor timestamps, through a real controller (body and hand vocabularies) against a
real decoder in its own process (``gesture-bridge decoder``), with ``controller --record``:
frames, gesture events, commands and their replies, feedback, and the decoder's STATE
stream (a monitor session at ``--state-rate``). Then:

- the file through the mcap library's reader (chunk CRCs checked): messages per topic, no
  gap in any channel's sequence numbers, the recorder's own drop count 0;
- every frame the source made is in the file, bit for bit (``replay:FILE.mcap`` against a
  fresh pass of the performer), and every command the controller sent;
- with ``--replay-commands``, the recording replayed through the controller again (as fast
  as possible) gives the live run's commands (judged when neither run dropped frames: the
  controller's frame topics are lossy, and a controller that falls behind the sensors on a
  loaded host recognizes from fewer frames than the file holds).

    python tools/soak_record.py --minutes 10
    python tools/soak_record.py --minutes 2 --replay-commands

Exit status 0 when nothing was dropped and the replay is identical, 1 otherwise. CPU time of
this process is printed beside the wall time (the machine is shared).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import math
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VOCABULARIES = [ROOT / "vocabularies" / "body_jog.yaml", ROOT / "vocabularies" / "hand_jog.yaml"]

_BLOCK = (  # one round: ~20 s of body postures, then hand swipes
    ("UP", 1.2), ("DOWN", 1.2), ("LEFT", 1.2), ("RIGHT", 1.2), ("FORWARD", 1.2),
    ("BACKWARD", 1.2),
)
_SWIPES = ("SWIPE_UP", "SWIPE_DOWN", "SWIPE_LEFT", "SWIPE_RIGHT")


def _round(lines: list[str]) -> None:
    lines.append("  - gesture: idle, for: 1.0s, modality: body")
    for name, hold in _BLOCK:
        lines += [f"  - gesture: {name}, for: {hold}s", "  - gesture: idle, for: 0.6s"]
    lines.append("  - gesture: idle, for: 1.0s, modality: hand")
    for name in _SWIPES:
        lines += [f"  - gesture: {name}", "  - gesture: idle, for: 0.8s"]


def session_script(minutes: float, seed: int = 7) -> str:
    """A performer script of at least ``minutes`` of sensor time (whole rounds)."""
    from gesture_bridge.sources.performer import Performer, load_script

    head = [f"description: soak_record, {minutes:g} min", f"performer: {{seed: {seed}}}",
            "steps:"]
    one: list[str] = []
    _round(one)
    per_round = Performer(load_script("\n".join(head + one) + "\n")).duration
    rounds = max(1, math.ceil(minutes * 60.0 / per_round))
    return "\n".join(head + one * rounds) + "\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def soak(args: argparse.Namespace, work: Path) -> int:
    from gesture_bridge.controller import ControllerDaemon, ControllerOptions
    from gesture_bridge.frames import frame_to_dict
    from gesture_bridge.recording import check_recording
    from gesture_bridge.sources import open_source

    script = work / "session.yaml"
    script.write_text(session_script(args.minutes))
    out = Path(args.output) if args.output else work / "session.mcap"
    port = _free_port()
    decoder = await asyncio.create_subprocess_exec(  # its own process, as deployed
        sys.executable, "-m", "gesture_bridge_cli", "decoder", "--port", str(port),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        banner = await asyncio.wait_for(decoder.stdout.readline(), 120)
        if b"listening on" not in banner:
            print(f"the decoder did not start: {banner.decode(errors='replace')}")
            return 1
        options = ControllerOptions(vocabularies=[str(v) for v in VOCABULARIES],
                                    source=f"synthetic:{script}",
                                    decoder=f"127.0.0.1:{port}", enable=True,
                                    record=None if args.without_recorder else str(out))
        ctl = ControllerDaemon(options, out=lambda line: None)
        if args.without_recorder:  # the baseline: the controller's own drops, unrecorded
            w0, c0 = time.perf_counter(), time.process_time()
            live = await ctl.run()
            print(f"without the recorder: wall {time.perf_counter() - w0:.1f} s, CPU "
                  f"{time.process_time() - c0:.1f} s of this process; {live.frames} frames, "
                  f"frames dropped by the controller {live.dropped_frames}, "
                  f"{live.commands_seen} commands")
            return 0
        ctl.observers[0].monitor.rate = args.state_rate
        recorder = ctl.observers[0].recorder
        print(f"recording {args.minutes:g} min of a synthetic session to {out} "
              f"(body 30 Hz, hands ~110 Hz, STATE {args.state_rate:g} Hz) ...", flush=True)
        w0, c0 = time.perf_counter(), time.process_time()
        live = await ctl.run()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        replay_report = None
        if args.replay_commands:
            replay_report = await ControllerDaemon(
                ControllerOptions(vocabularies=options.vocabularies, source=f"replay:{out}",
                                  decoder=options.decoder, enable=True, fast=True),
                out=lambda line: None).run()
    finally:
        decoder.terminate()
        await decoder.wait()

    c1 = time.process_time()
    check = check_recording(out)
    check_cpu = time.process_time() - c1
    counts = check.counts()
    frames_file = counts.get("/frames/body", 0) + counts.get("/frames/hand", 0)
    c2 = time.process_time()
    same = sum(1 for a, b in itertools.zip_longest(
        open_source(f"replay:{out}").iter_frames(),
        open_source(f"synthetic:{script}").iter_frames())
               if a is not None and b is not None and frame_to_dict(a) == frame_to_dict(b))
    replay_cpu = time.process_time() - c2
    size = out.stat().st_size
    print(f"\nlive run: wall {wall:.1f} s, CPU {cpu:.1f} s of this process (controller "
          f"and recorder); {live.frames} frames, {live.events_seen} gesture "
          f"events, {live.commands_seen} commands, frames dropped by the controller "
          f"{live.dropped_frames}")
    print(f"file: {size / 1e6:.1f} MB, {sum(counts.values())} messages; read back with CRCs "
          f"in {check_cpu:.1f} s CPU")
    width = max(map(len, counts))
    for topic, c in sorted(check.channels.items()):
        print(f"  {topic:{width}s} {c.schema:28s} {c.messages:7d} msgs  gaps {c.gaps}")
    print(f"recorder: items {sum(recorder.items.values())}, dropped {dict(check.dropped)}; "
          f"sequence gaps {check.gaps}")
    print(f"replay: {same} of {frames_file} frames identical to a fresh pass of the source "
          f"({replay_cpu:.1f} s CPU)")
    ok = (check.gaps == 0 and not check.dropped and frames_file == live.frames == same
          and counts.get("/commands", 0) == live.commands_seen == counts.get("/replies", 0)
          and counts.get("/decoder/state", 0) > 0)
    if replay_report is not None:
        def cmds(r):
            return [(round(x.command.t, 6), x.command.line) for x in r.commands]
        same_cmds = cmds(replay_report) == cmds(live)
        print(f"replayed through the controller: {replay_report.commands_seen} commands, "
              f"{'the same as' if same_cmds else 'different from'} the live run's")
        if live.dropped_frames or replay_report.dropped_frames:
            # the controller's own frame topics are lossy: a run that fell behind the
            # sensors (a loaded host) recognized from fewer frames than the file holds
            print(f"  not comparable: the controller dropped {live.dropped_frames} frames "
                  f"live and {replay_report.dropped_frames} on replay (it fell behind the "
                  "sensors; the recording holds every frame)")
        else:
            ok = ok and same_cmds
    print(json.dumps({"soak_record": {
        "minutes": args.minutes, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
        "frames": live.frames, "messages": sum(counts.values()), "bytes": size,
        "gaps": check.gaps, "dropped": dict(check.dropped), "identical_frames": same,
        "commands": live.commands_seen, "ok": ok}}))
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0,
                    help="session length, sensor time = wall time (default 10)")
    ap.add_argument("--state-rate", type=float, default=30.0,
                    help="STATE events a second recorded from the decoder (default 30)")
    ap.add_argument("--replay-commands", action="store_true",
                    help="also replay the recording through the controller and compare "
                         "its commands with the live run's")
    ap.add_argument("--without-recorder", action="store_true",
                    help="the baseline: the same session through the controller, unrecorded "
                         "(its own frame drops on this machine, for comparison)")
    ap.add_argument("-o", "--output", metavar="FILE.mcap",
                    help="keep the recording here (default: a temporary directory)")
    args = ap.parse_args()
    if args.minutes <= 0:
        ap.error("--minutes must be > 0")
    with tempfile.TemporaryDirectory(prefix="soak-record-") as tmp:
        return asyncio.run(soak(args, Path(tmp)))


if __name__ == "__main__":
    sys.exit(main())
