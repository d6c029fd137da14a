"""Fault scripts against the decoder, each printing its figure and its verdict.

``python tools/faults.py NAME [NAME ...]`` or ``all``:

- ``sigkill``: an owner in its own process refreshes ``JOG ttl=5`` every 50 ms and is
  SIGKILLed mid-jog: time from the kill until the robot is at rest, the tool's distance
  after the kill, the ``* WATCHDOG`` a monitor sees. Halted: at rest well before the jog's
  ttl, with a WATCHDOG.
- ``silent-owner``: the owner refreshes ``JOG ttl=2`` for 0.5 s, then says nothing: the
  ``* WATCHDOG`` time after its last line (goal <= 0.55 s) and the distance, without and
  with flooding connections (``--flood``).
- ``step-down``: ``HELLO role=control``, ``JOG ... ttl=5``, ``HELLO role=monitor``, silence:
  the motion must halt (time and distance after the step-down).
- ``restart``: the decoder SIGKILLed under a jogging owner and started again on its port:
  when the client saw the end, when it serves again, and that nothing moves after it.
- ``sigterm``: a decoder with ``--can-log`` SIGTERMed while both arms jog: its exit status,
  and in the bus log the last state every drive reported (each must be disabled) and when
  the last one was, after the signal.
- ``idle-squat``: 16 connections that never send a byte, then ``STOP`` from a 17th: its
  reply and time, the drives afterwards, and whether the server closes the squatters.
- ``stop-flood``: up to 15 connections (with and without HELLO) writing ``STATE`` x 50 as
  fast as they can (``tools/campaign.py flood``, a process of its own), then a fresh
  connection's ``STOP``: its reply time (``OK drives=disabled`` is sent once every drive
  reported disabled on the bus, so it bounds that too), p50 / p99 / max over repeats.

``restart`` and ``sigterm`` start decoders of their own (skipped with ``--connect``); the
others share one. Ends with a summary and a JSON ``campaign-result`` line. Exit status 0
when every verdict holds, 1 otherwise, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import time
from pathlib import Path

import can
import numpy as np

from decoder.can import cia402
from decoder.robot_config import load_robot_config
from gesture_bridge.evaluation.stats import percentile
from gesture_bridge_cli.bench import campaign as cg

FAULTS = ("sigkill", "silent-owner", "step-down", "restart", "sigterm", "idle-squat",
          "stop-flood")
OWN_DECODER = frozenset({"restart", "sigterm"})


class Verdict(Exception):
    """A fault script that could not run at all (not a failed verdict)."""


# --- helpers ----------------------------------------------------------------------------


async def control(target: cg.Target, tries: int = 100) -> tuple[cg.Conn, dict[str, str]]:
    """A connection holding control (retrying while another session still holds it)."""
    for _ in range(tries):
        conn = await cg.Conn.open(target.host, target.port)
        text = await conn.request(target.hello("control"), 30)
        if cg.reply_code(text) == "OK":
            return conn, cg.fields(text)
        await conn.close()
        await asyncio.sleep(0.1)
    raise Verdict(f"no control: {text}")


async def monitor(target: cg.Target) -> cg.Conn:
    conn = await cg.Conn.open(target.host, target.port)
    text = await conn.request(target.hello("monitor"), 30)
    if cg.reply_code(text) != "OK":
        raise Verdict(f"no monitor session: {text}")
    return conn


async def ready(target: cg.Target) -> list[str]:
    """Drives enabled, robot at rest, nobody in control; the robot's arms."""
    conn, f = await control(target)
    try:
        st = await cg.state(conn, 30)
        if st.get("drives") != "enabled":
            await conn.ok("ENABLE", 60)
        await conn.ok("HALT")
        await cg.wait_rest(conn)
        return f["arms"].split(",")
    finally:
        await conn.half_close(10)
        await conn.close()


async def track(conn: cg.Conn, t0: float, timeout: float, poll: float = 0.02,
                arm: str | None = None) -> dict:
    """Poll STATE from before ``t0`` until the robot rests (or ``timeout`` after ``t0``):
    when it last moved after ``t0``, and how far the tool went after ``t0``."""
    samples: list[tuple[float, list[float], dict[str, str]]] = []
    end = t0 + timeout
    rest_since = None
    while time.monotonic() < end:
        st = await cg.state(conn, 30)
        now = time.monotonic()
        pos = cg.positions(st)
        if samples and cg.moved(pos, samples[-1][1]) <= cg.REST_EPS:
            if rest_since is None:
                rest_since = samples[-1][0]
            if now > t0 and st.get("mode") in cg.REST_MODES and now - rest_since > 0.1:
                samples.append((now, pos, st))
                break
        else:
            rest_since = None
        samples.append((now, pos, st))
        await asyncio.sleep(poll)
    at_rest = rest_since is not None and samples[-1][2].get("mode") in cg.REST_MODES
    before = [s for s in samples if s[0] <= t0] or samples[:1]
    last_move = max((s[0] for a, s in zip(samples, samples[1:])
                     if cg.moved(a[1], s[1]) > cg.REST_EPS), default=t0)
    arm = arm or next(k.split(".")[0] for k in samples[0][2] if k.endswith(".tcp"))
    dist = float(np.linalg.norm(cg.tcp(samples[-1][2], arm) - cg.tcp(before[-1][2], arm)))
    return {"rest": at_rest, "halt_s": max(0.0, last_move - t0), "distance_m": dist,
            "mode": samples[-1][2].get("mode")}


def watchdog_after(conn: cg.Conn, t0: float) -> tuple[float, str] | None:
    for t, e in conn.events:
        if e.startswith("* WATCHDOG") and t >= t0 - 0.01:
            return t - t0, e
    return None


def line(name: str, text: str) -> None:
    print(f"  {name:<34} {text}")


# --- the faults ---------------------------------------------------------------------------


async def f_sigkill(target: cg.Target, args: argparse.Namespace) -> dict:
    runs = []
    for k in range(args.repeats):
        arms = await ready(target)
        obs = await monitor(target)
        axis = "+z" if k % 2 == 0 else "-z"
        jogger = cg.helper("jogger", target.host, target.port, arms[0], "--", axis, 5)  # "-z"
        try:
            await asyncio.to_thread(cg.wait_line, jogger, "jogging")
            await asyncio.sleep(0.3)
            t0 = time.monotonic()
            os.kill(jogger.pid, signal.SIGKILL)
            tr = await track(obs, t0, 8.0, arm=arms[0])
            wd = watchdog_after(obs, t0)
            tr["watchdog_s"] = wd[0] if wd else None
            tr["halted"] = bool(tr["rest"] and tr["halt_s"] < 2.5 and wd)
            runs.append(tr)
            line(f"run {k + 1}", f"halt {cg.ms(tr['halt_s'])} after the kill, "
                 f"{tr['distance_m'] * 1e3:.1f} mm; WATCHDOG "
                 f"{cg.ms(wd[0]) + ' ' + wd[1] if wd else 'none'}")
        finally:
            jogger.kill()
            jogger.wait()
            await obs.close()
    ok = all(r["halted"] for r in runs)
    return {"ok": ok, "runs": runs, "figure": _figure(runs, "halt_s", "halt after kill")}


async def _silent_once(target: cg.Target, arm: str, axis: str, ttl: float) -> dict:
    owner, _ = await control(target)
    obs = await monitor(target)
    try:
        for _ in range(10):
            owner.write(f"JOG arm={arm} axis={axis} ttl={ttl:g}")
            await asyncio.sleep(0.05)
        owner.write("PING")  # the last line
        await owner.writer.drain()
        t_last = time.monotonic()
        tr = await track(obs, t_last, ttl + 2.0, arm=arm)
        wd = watchdog_after(owner, t_last) or watchdog_after(obs, t_last)
        tr["watchdog_s"] = wd[0] if wd else None
        tr["watchdog"] = wd[1] if wd else None
        tr["fired"] = wd is not None
        return tr
    finally:
        await owner.close()
        await obs.close()


async def f_silent_owner(target: cg.Target, args: argparse.Namespace) -> dict:
    out = {"ok": True, "cases": {}}
    for n in args.flood:
        runs = []
        flood = cg.helper("flood", target.host, target.port, n, "nohello") if n else None
        try:
            if flood:
                await asyncio.to_thread(cg.wait_line, flood, "flooding")
                await asyncio.sleep(0.3)
            for k in range(args.repeats):
                arms = await ready(target)
                tr = await _silent_once(target, arms[0], "+z" if k % 2 == 0 else "-z", 2.0)
                runs.append(tr)
        finally:
            if flood:
                cg.end_helper(flood)
        fired = [r["watchdog_s"] for r in runs if r["fired"]]
        case = f"flood {n}"
        line(case, f"WATCHDOG in {len(fired)}/{len(runs)} runs, after the last line "
             f"p50 {cg.ms(percentile(fired, 50))} max {cg.ms(max(fired, default=float('nan')))}"
             f" (goal <= 550 ms); distance after it max "
             f"{max(r['distance_m'] for r in runs) * 1e3:.1f} mm")
        out["cases"][case] = {"runs": runs, "fired": len(fired), "of": len(runs)}
        out["ok"] = out["ok"] and len(fired) == len(runs)
    out["figure"] = "; ".join(
        f"{c}: WATCHDOG {v['fired']}/{v['of']}, p50 "
        f"{cg.ms(percentile([r['watchdog_s'] for r in v['runs'] if r['fired']], 50))}"
        for c, v in out["cases"].items())
    return out


async def f_step_down(target: cg.Target, args: argparse.Namespace) -> dict:
    runs = []
    for k in range(args.repeats):
        arms = await ready(target)
        owner, _ = await control(target)
        obs = await monitor(target)
        try:
            axis = "+z" if k % 2 == 0 else "-z"
            await owner.ok(f"JOG arm={arms[0]} axis={axis} ttl=5")
            await asyncio.sleep(0.2)
            owner.write(target.hello("monitor"))
            await owner.writer.drain()
            t0 = time.monotonic()
            tr = await track(obs, t0, 6.5, arm=arms[0])
            bound = any("JOINT_BOUND" in e for t, e in obs.events if t >= t0)
            wd = watchdog_after(obs, t0)
            tr["watchdog_s"] = wd[0] if wd else None
            tr["joint_bound"] = bound
            tr["halted"] = bool(tr["rest"] and tr["halt_s"] < 2.5 and not bound)
            runs.append(tr)
            line(f"run {k + 1}", f"{'halted' if tr['halted'] else 'NOT halted'}: motion "
                 f"ended {cg.ms(tr['halt_s'])} after the step-down, "
                 f"{tr['distance_m'] * 1e3:.1f} mm; WATCHDOG "
                 f"{cg.ms(wd[0]) if wd else 'none'}{'; stopped at a joint bound' * bound}")
        finally:
            await owner.close()
            await obs.close()
    return {"ok": all(r["halted"] for r in runs), "runs": runs,
            "figure": _figure(runs, "halt_s", "motion end after step-down")}


async def f_restart(target: cg.Target, args: argparse.Namespace) -> dict:
    dec = cg.DecoderProcess(args.robot, list(args.decoder_arg),
                           source=args.decoder_source).start()
    t = cg.Target("127.0.0.1", dec.port, dec, dec.pid, args.token)
    try:
        arms = await ready(t)
        owner, _ = await control(t)
        await owner.ok(f"JOG arm={arms[0]} axis=+z ttl=5")
        await asyncio.sleep(0.2)
        t0 = time.monotonic()
        dec.proc.kill()
        await asyncio.to_thread(dec.proc.wait, 10)
        try:
            await asyncio.wait_for(owner.eof.wait(), 10)
        except asyncio.TimeoutError:
            pass
        eof_s = owner.eof_at - t0 if owner.eof_at else None
        await owner.close()
        t1 = time.monotonic()
        await asyncio.to_thread(dec.start)
        serving_s = time.monotonic() - t1
        obs = await monitor(t)
        first = await cg.state(obs)
        t2 = time.monotonic()
        tr = await track(obs, t2, 1.0)
        await obs.close()
        moving = tr["halt_s"] > 0 or first.get("mode") not in cg.REST_MODES
        line("client saw the end", f"after {cg.ms(eof_s) if eof_s is not None else 'never'}")
        line("serving again", f"{serving_s:.2f} s after the restart began (same port "
             f"{dec.port})")
        line("after restart", f"mode={first.get('mode')} drives={first.get('drives')}; "
             f"moving: {'yes' if moving else 'no'}")
        ok = eof_s is not None and not moving
        return {"ok": ok, "eof_s": eof_s, "serving_s": serving_s,
                "mode": first.get("mode"), "drives": first.get("drives"), "moving": moving,
                "figure": f"EOF {cg.ms(eof_s) if eof_s is not None else 'never'}, serving "
                          f"again {serving_s:.2f} s, moving after: {'yes' if moving else 'no'}"}
    finally:
        dec.close()


def bus_log_states(path: Path, nodes: list[int], since_wall: float):
    """From a candump-style bus log: each node's last reported CiA 402 state, and the wall
    time (after ``since_wall``) from which every node's last TPDO1 was a disabled state."""
    last: dict[int, cia402.Cia402State] = {}
    all_disabled_at = None
    frames = 0
    for msg in can.LogReader(str(path)):
        frames += 1
        cob = msg.arbitration_id
        if cob & 0x780 != 0x180 or len(msg.data) < 2:
            continue
        node = cob & 0x7F
        if node not in nodes:
            continue
        word = int.from_bytes(bytes(msg.data[:2]), "little")
        try:
            last[node] = cia402.state_from_statusword(word)
        except ValueError:
            continue
        disabled = len(last) == len(nodes) and all(
            s in cia402.DISABLED_STATES for s in last.values())
        if not disabled:
            all_disabled_at = None
        elif all_disabled_at is None and msg.timestamp >= since_wall:
            all_disabled_at = msg.timestamp
    return last, all_disabled_at, frames


async def f_sigterm(target: cg.Target, args: argparse.Namespace) -> dict:
    dec = cg.DecoderProcess(args.robot, list(args.decoder_arg), source=args.decoder_source)
    log = dec.workdir / "bus.log"
    dec.extra += ["--can-log", str(log)]
    dec.start()
    t = cg.Target("127.0.0.1", dec.port, dec, dec.pid, args.token)
    try:
        arms = await ready(t)
        owner, _ = await control(t)
        arm = "both" if len(arms) > 1 else arms[0]
        await owner.ok(f"JOG arm={arm} axis=+z ttl=5")
        await asyncio.sleep(0.3)
        t_wall, t0 = time.time(), time.monotonic()
        dec.proc.send_signal(signal.SIGTERM)
        code = await asyncio.to_thread(dec.wait, 30)
        exit_s = time.monotonic() - t0
        await asyncio.sleep(0.1)
        shutdown = owner.event("* SHUTDOWN") is not None
        await owner.close()
    finally:
        dec.close()
    config = load_robot_config(args.robot)
    nodes = [j.node_id for j in config.actuated_joints()]
    last, disabled_at, frames = await asyncio.to_thread(bus_log_states, log, nodes, t_wall)
    off = [n for n in nodes if last.get(n) in cia402.DISABLED_STATES]
    on = {n: (last[n].name if n in last else "none") for n in nodes if n not in off}
    disabled_ms = (disabled_at - t_wall) * 1e3 if disabled_at else None
    line("exit", f"status {code} after {exit_s:.2f} s; * SHUTDOWN to the client: "
         f"{'yes' if shutdown else 'no'}")
    line("bus log", f"{frames} frames in {log}")
    line("drives disabled (last TPDO1)", f"{len(off)}/{len(nodes)}"
         + (f"; not: {on}" if on else ""))
    line("all disabled after SIGTERM", f"{disabled_ms:.1f} ms" if disabled_ms is not None
         else "never (in the log)")
    ok = code == 0 and len(off) == len(nodes)
    return {"ok": ok, "exit": code, "disabled": len(off), "nodes": len(nodes),
            "not_disabled": on, "all_disabled_ms": disabled_ms, "shutdown_event": shutdown,
            "figure": f"exit {code}, {len(off)}/{len(nodes)} drives disabled in the bus log"
                      + (f" {disabled_ms:.1f} ms after SIGTERM" if disabled_ms else "")}


async def f_idle_squat(target: cg.Target, args: argparse.Namespace) -> dict:
    await ready(target)
    squat = [await asyncio.open_connection(target.host, target.port)
             for _ in range(args.squatters)]
    await asyncio.sleep(0.3)
    t0 = time.monotonic()
    stopper = await cg.Conn.open(target.host, target.port)
    stopper.write("STOP")
    try:
        t_reply, reply = await stopper.reply(30)
        reply_s = t_reply - t0
    except asyncio.TimeoutError:
        reply, reply_s = "(none within 30 s)", None
    await stopper.close()
    end = time.monotonic() + args.squat_seconds

    async def closed_at(r: asyncio.StreamReader) -> float | None:
        """When the server closed this squatter (seconds after the STOP), None if not."""
        try:
            while await asyncio.wait_for(r.read(4096), max(0.01, end - time.monotonic())):
                pass
        except asyncio.TimeoutError:
            return None
        except ConnectionError:
            pass
        return time.monotonic() - t0

    closed = await asyncio.gather(*(closed_at(r) for r, _ in squat))
    for _, w in squat:
        w.close()
    await asyncio.sleep(0.3)
    obs = await monitor(target)
    drives = (await cg.state(obs)).get("drives")
    await obs.close()
    got = [c for c in closed if c is not None]
    honoured = cg.reply_code(reply) == "OK" and drives in ("disabled", "disabling")
    line(f"STOP from connection {args.squatters + 1}",
         f"{reply!r} after {cg.ms(reply_s) if reply_s is not None else '-'}; drives "
         f"afterwards: {drives}")
    line("squatters closed by the server", f"{len(got)}/{len(squat)}"
         + (f", after {min(got):.2f}..{max(got):.2f} s" if got else
            f" within {args.squat_seconds:g} s"))
    return {"ok": honoured, "reply": reply, "reply_s": reply_s, "drives": drives,
            "squatters_closed": len(got),
            "figure": f"17th STOP {reply.split(' ', 2)[1] if ' ' in reply else reply} "
                      f"({cg.ms(reply_s) if reply_s is not None else '-'}), drives {drives}, "
                      f"squatters closed {len(got)}/{len(squat)}"}


async def f_stop_flood(target: cg.Target, args: argparse.Namespace) -> dict:
    out = {"ok": True, "cases": {}}
    for n in args.flooders:
        for hello in args.hello:
            times, bad = [], []
            for _ in range(args.repeats):
                await ready(target)
                flood = cg.helper("flood", target.host, target.port, n, hello)
                try:
                    await asyncio.to_thread(cg.wait_line, flood, "flooding")
                    await asyncio.sleep(0.3)
                    conn = await cg.Conn.open(target.host, target.port, timeout=60)
                    t0 = time.monotonic()
                    conn.write("STOP")
                    try:
                        t, reply = await conn.reply(60)
                    except asyncio.TimeoutError:
                        t, reply = None, "(none within 60 s)"
                    await conn.close()
                finally:
                    cg.end_helper(flood)
                if t is not None and reply.split()[1:3] == ["OK", "drives=disabled"]:
                    times.append(t - t0)
                else:
                    bad.append(reply)
            case = f"{n} flooders {hello}"
            line(case, f"STOP -> OK drives=disabled p50 {cg.ms(percentile(times, 50))} "
                 f"p99 {cg.ms(percentile(times, 99))} max "
                 f"{cg.ms(max(times, default=float('nan')))} over {len(times)}"
                 + (f"; {len(bad)} not OK, e.g. {bad[0]!r}" if bad else "")
                 + " (goal p99 <= 5 ms)")
            out["cases"][case] = {"times_s": times, "not_ok": bad}
            out["ok"] = out["ok"] and not bad
    out["figure"] = "; ".join(f"{c}: p99 {cg.ms(percentile(v['times_s'], 99))}"
                              for c, v in out["cases"].items())
    return out


RUNNERS = {"sigkill": f_sigkill, "silent-owner": f_silent_owner, "step-down": f_step_down,
           "restart": f_restart, "sigterm": f_sigterm, "idle-squat": f_idle_squat,
           "stop-flood": f_stop_flood}


def _figure(runs: list[dict], key: str, what: str) -> str:
    vals = [r[key] for r in runs]
    return f"{what} p50 {cg.ms(percentile(vals, 50))} max {cg.ms(max(vals))}"


async def run_all(names: list[str], args: argparse.Namespace, target: cg.Target) -> dict:
    results = {}
    for name in names:
        print(f"\n--- {name}", flush=True)
        if name in OWN_DECODER and target.decoder is None:
            print("  skipped: needs a decoder started here (not --connect)")
            results[name] = {"ok": None, "figure": "skipped"}
            continue
        t0 = time.monotonic()
        try:
            results[name] = await RUNNERS[name](target, args)
        except (Verdict, RuntimeError, OSError, asyncio.TimeoutError) as e:
            results[name] = {"ok": False, "figure": f"could not run: {type(e).__name__}: {e}"}
            print(f"  could not run: {type(e).__name__}: {e}")
        res = results[name]
        print(f"  verdict: {'ok' if res['ok'] else 'skipped' if res['ok'] is None else 'FAILED'}"
              f"  ({time.monotonic() - t0:.1f} s)", flush=True)
        if target.decoder is not None and not target.decoder.alive():
            print("  the shared decoder died: restarting it")
            target.decoder.start()
            target.pid = target.decoder.pid
    return results


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.split("\n")[2:23]))
    ap.add_argument("faults", nargs="+", metavar="FAULT", choices=[*FAULTS, "all"],
                    help=f"one or more of {', '.join(FAULTS)}, or all")
    ap.add_argument("--repeats", type=int, default=5, help="runs per fault (default 5)")
    ap.add_argument("--flood", type=lambda s: [int(x) for x in s.split(",")],
                    default=[0, 3], help="silent-owner: flooding connections per case "
                                         "(default 0,3)")
    ap.add_argument("--flooders", type=lambda s: [int(x) for x in s.split(",")],
                    default=[1, 3, 6, 15], help="stop-flood: flooding connections per case "
                                                "(default 1,3,6,15; at most 15)")
    ap.add_argument("--hello", type=lambda s: s.split(","), default=["nohello", "hello"],
                    help="stop-flood: flooders without and/or with HELLO (default both)")
    ap.add_argument("--squatters", type=int, default=16,
                    help="idle-squat: connections that never send a byte (default 16)")
    ap.add_argument("--squat-seconds", type=float, default=10.0,
                    help="idle-squat: how long to wait for the server to close them")
    ap.add_argument("--quick", action="store_true",
                    help="one run each, stop-flood with 3 flooders only, shorter waits")
    cg.add_target_arguments(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.repeats = min(a.repeats, 1)
        a.flood = a.flood[-1:]
        a.flooders = [3]
        a.squat_seconds = min(a.squat_seconds, 6.0)
    if a.repeats < 1 or any(not 0 <= n <= 15 for n in a.flooders + a.flood) \
            or not set(a.hello) <= {"hello", "nohello"} or not 1 <= a.squatters <= 64:
        ap.error("--repeats >= 1, flooders 0..15, --hello of hello,nohello, squatters 1..64")
    a.names = list(FAULTS) if "all" in a.faults else list(dict.fromkeys(a.faults))
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with cg.decoder_target(args) as target:
        where = (f"own decoder pid {target.decoder.pid}, {args.robot}" if target.decoder
                 else f"{target.host}:{target.port}")
        print(f"faults: {', '.join(args.names)} against {where}")
        results = asyncio.run(run_all(args.names, args, target))
        tracebacks = target.decoder.tracebacks() if target.decoder else None
    print("\nsummary")
    for name, res in results.items():
        v = "ok" if res["ok"] else "skipped" if res["ok"] is None else "FAILED"
        print(f"  {name:<14} {v:<8} {res['figure']}")
    if tracebacks is not None:
        print(f"  decoder output: {tracebacks} tracebacks")
    print("campaign-result " + json.dumps({"tool": "faults", "tracebacks": tracebacks,
                                           "faults": results}, default=str))
    return 0 if all(r["ok"] is not False for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
