"""Three robot agents and their decoders as separate processes on separate hosts (issue 13).

Each robot (r1, r2, r3) is a host: a network namespace of its own (where root and ``ip
netns`` allow; :mod:`gesture_bridge_cli.cell_testbed`) running ``gesture-bridge decoder
--robot ur5`` and ``gesture-bridge agent`` on its own Kinect's recording, the agents
meeting on the Zenoh fabric across a switch. The person reaches towards r1, then r2, then
r3 (one performance, recorded on this machine's monotonic clock so the three replay it in
step); while r2 holds the selection the person points left: only r2 may jog. Every
agent drops, delays and duplicates its own election messages; r2's host is
cut off the switch once it holds the selection; r1 is killed as r3's election runs.
Checked from the agents' own lines (``holds/released the selection @T``, one monotonic
clock for every namespace of the machine): no two robots ever hold the selection at
once; r1 and r2 were selected when reached for; the cut-off r2 let go and said it lost
contact; with r1 dead and r2 cut off, r3 (alone, no majority) holds nothing for long.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gesture_bridge.sources.performer.selection import Act, Kinect
from gesture_bridge.sources.replay import record
from gesture_bridge_cli.cell_testbed import NetnsCell, namespaces_unavailable
from gesture_bridge_cli.demo_cell import KinectSource, cell_performance

pytestmark = pytest.mark.e2e

ROBOTS = ("r1", "r2", "r3")
LEASE = 2.0  # the default: a loaded 2-core machine stalls a process for a second
EXCLUDE = 5.0
NS_WHY = namespaces_unavailable()
LINE = re.compile(r"cell (r\d): (holds|released) the selection @([0-9.]+)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Host:
    """One robot's processes (decoder, agent), their output collected line by line."""

    def __init__(self, name: str, prefix: list[str], workdir: Path) -> None:
        self.name, self.prefix, self.workdir = name, prefix, workdir
        self.procs: list[subprocess.Popen] = []
        self.lines: list[str] = []
        self.killed_at: float | None = None

    def start(self, argv: list[str], collect: bool) -> subprocess.Popen:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen(self.prefix + [sys.executable, "-m", "gesture_bridge_cli",
                                               *argv],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, text=True, env=env,
                                cwd=Path(__file__).resolve().parents[1])
        self.procs.append(proc)
        sink = self.lines if collect else []
        threading.Thread(target=lambda: [sink.append(x.rstrip()) for x in proc.stdout],
                         daemon=True).start()
        return proc

    def wait_for(self, pattern: str, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(pattern in x for x in self.lines):
                return True
            time.sleep(0.05)
        return False

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _lead() -> float:
    """Seconds between starting the agents and the person's first move: 12 s on an idle
    machine, up to 40 s on one whose load average is ten times its cores (the load average
    lags: 8 s at "load 4" on 2 cores were too few once, with other work niced beside it)."""
    load = os.getloadavg()[0] / (os.cpu_count() or 1)
    return min(40.0, max(12.0, 4.0 * load))


def _intervals(hosts: dict[str, Host], end: float) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    for name, h in hosts.items():
        spans, since = [], None
        for line in h.lines:
            m = LINE.search(line)
            if not m:
                continue
            t = float(m.group(3))
            if m.group(2) == "holds":
                since = t
            elif since is not None:
                spans.append((since, t))
                since = None
        if since is not None:
            spans.append((since, h.killed_at or end))
        out[name] = spans
    return out


@pytest.fixture(params=["netns", "loopback"])
def bed(request, tmp_path):
    if request.param == "netns":
        if NS_WHY:
            pytest.skip(f"namespaced hosts unavailable: {NS_WHY}; the loopback variant runs")
        cell = NetnsCell(len(ROBOTS)).open()
        yield "netns", cell
        cell.close()
    else:
        if NS_WHY is None:
            pytest.skip("the namespaced variant runs here (root and ip netns available); "
                        "the loopback one adds nothing")
        yield "loopback", None


def test_agents_on_separate_hosts_never_select_two_robots_under_faults(bed, tmp_path):
    mode, cell = bed
    hosts: dict[str, Host] = {}
    if cell is not None:
        prefix = {r: cell.command(k, []) for k, r in enumerate(ROBOTS, 1)}
        dec_port = dict.fromkeys(ROBOTS, 5500)
        fabric = {r: f"tcp/{cell.ip(k)}:7447" for k, r in enumerate(ROBOTS, 1)}
    else:
        prefix = dict.fromkeys(ROBOTS, [])
        dec_port = {r: _free_port() for r in ROBOTS}
        fabric = {r: f"tcp/127.0.0.1:{_free_port()}" for r in ROBOTS}
    try:
        for r in ROBOTS:
            hosts[r] = Host(r, prefix[r], tmp_path)
            hosts[r].start(["decoder", "--robot", "ur5", "--port", str(dec_port[r])],
                           collect=True)
        for r in ROBOTS:
            assert hosts[r].wait_for("listening on", 90), f"{r}'s decoder did not start: " \
                + "\n".join(hosts[r].lines[-20:])
            hosts[r].lines.clear()
        kinects = [Kinect(r, (x, 2.0, 0.7), 0.0, noise=0.01, acquisition_failure=0.0)
                   .facing((0.0, 0.0, 1.1)) for r, x in zip(ROBOTS, (-2.0, 0.0, 2.0),
                                                             strict=True)]
        # the robots 2 m apart, as the paper's at the user; the arm on the target's side
        # (the person faces +y: r1 is on their left)
        story = [[Act("reach", 1.0, target="r1", arm="left")],
                 [Act("reach", 1.0, target="r2", arm="right"), Act("point_left", 1.0)],
                 [Act("reach", 1.0, target="r3", arm="right")]]
        # the agents start and meet before the person begins: a few seconds on an idle
        # machine, tens on a loaded one (python's imports), so the lead follows the load
        t0 = time.monotonic() + _lead()
        frames, labels, _ = cell_performance(story, t0, seed=11, kinects=kinects)
        reaches = [lab for lab in labels if lab.gesture == "reach"]
        for r in ROBOTS:
            record(KinectSource(r, frames[r], labels), tmp_path / f"{r}.jsonl")
        for k, r in enumerate(ROBOTS, 1):
            argv = ["agent", "--robot-id", r, "--cell", f"bed{os.getpid()}",
                    "--roster", ",".join(ROBOTS), "--decoder", f"127.0.0.1:{dec_port[r]}",
                    "--source", f"replay:{tmp_path / f'{r}.jsonl'}", "--replay-clock",
                    "monotonic", "--fabric-listen", fabric[r],
                    "--fabric-fault", f"drop=0.1,dup=0.1,delay=0.02,seed={k}",
                    "--hold-lease", str(LEASE), "--exclude-after", str(EXCLUDE),
                    "--linger", "1.0"]
            for other in ROBOTS:
                if other != r:
                    argv += ["--fabric-connect", fabric[other]]
            hosts[r].start(argv, collect=True)
        for r in ROBOTS:
            assert hosts[r].wait_for("link: connected", reaches[0].start - time.monotonic()), \
                f"{r}'s agent was not up before the person began (load " \
                f"{os.getloadavg()[0]:.0f}):\n" + "\n".join(hosts[r].lines[-20:])
        # r2 selected, then pointed at (only r2 may jog), then its host cut off the switch
        # (netns only: loopback has no cable to pull)
        r2 = hosts["r2"]
        assert r2.wait_for("holds the selection", reaches[1].end - time.monotonic() + 5), \
            "r2 was never selected:\n" + "\n".join(r2.lines[-30:])
        point = next(lab for lab in labels if lab.gesture == "point_left")
        assert r2.wait_for("point_left: JOG", point.end - time.monotonic() + 5), \
            "r2 did not jog on point_left:\n" + "\n".join(r2.lines[-30:])
        cut = time.monotonic()
        if cell is not None:
            cell.partition(2)
        # r1 killed as r3's election runs (its reach held 0.5 s)
        delay = reaches[2].start + 0.45 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        hosts["r1"].procs[-1].kill()
        hosts["r1"].killed_at = time.monotonic()
        time.sleep(max(0.0, reaches[2].end + LEASE + 1.5 - time.monotonic()))
        end = time.monotonic()
    finally:
        for h in hosts.values():
            h.stop()
    for r, h in hosts.items():
        (tmp_path / f"{r}.log").write_text("\n".join(h.lines) + "\n")
    spans = _intervals(hosts, end)
    print(f"{mode}: selections held (monotonic s): "
          + "; ".join(f"{r} " + ", ".join(f"{a:.2f}-{b:.2f}" for a, b in ss)
                      for r, ss in spans.items()))
    flat = sorted((a, b, r) for r, ss in spans.items() for a, b in ss)
    for (a1, b1, r1), (a2, b2, r2_) in zip(flat, flat[1:], strict=False):
        assert r1 == r2_ or a2 >= b1, f"{r1} held {a1:.3f}-{b1:.3f} while {r2_} held from " \
                                      f"{a2:.3f} ({mode})"
    for r in ("r1", "r3"):  # they saw the point too, but were not selected
        assert not any("point_left: JOG" in x for x in hosts[r].lines), \
            f"{r} jogged without the selection:\n" + "\n".join(hosts[r].lines[-30:])
    assert any(a <= reaches[0].end + 1.0 for a, _ in spans["r1"]), spans
    assert any(reaches[1].start <= a for a, _ in spans["r2"]), spans
    if cell is None:
        return
    assert any("lost contact" in x for x in r2.lines), "\n".join(r2.lines[-20:])
    assert all(b <= cut + LEASE + 0.5 for _, b in spans["r2"]), spans
    late = hosts["r1"].killed_at + LEASE + 0.6
    assert all(b <= late for _, b in spans["r3"]), \
        f"r3 held past {late:.3f} with r1 dead and r2 cut off: {spans['r3']}"
