"""Soak: 16 clients × N requests at R/s each against the decoder, every reply matched by seq.

The first client says ``HELLO role=control`` (the decoder keeps its last connection slot
for the owner), the others ``HELLO role=monitor``; each then sends ``SEQ PING`` (every
``--state-every``-th request ``SEQ STATE``) on its own schedule, R per second; a client
that falls behind (a stalled host) resumes from now instead of bursting to catch up, so no
client ever writes faster than R/s. Every reply is matched to its request by its seq:

- ``lost``: requests with no reply when the run ends (after a drain of ``--drain`` s);
- ``duplicated``: a seq answered twice; ``reordered``: a reply whose seq is lower than one
  already answered on that connection (replies keep their request's order, README);
- ``ERR RATE`` and any other ERR by code;
- rtt (request written → its reply read) p50 / p99 / max, over every request;
- the decoder's RSS (``VmRSS`` of ``/proc/PID/status``) over time: start, max, end and a
  timeline (with ``--connect``, give ``--pid``).

Defaults: 16 clients × 10 000 requests at 150/s (about 67 s); ``--quick`` 300 requests
each. Prints a table and a JSON ``campaign-result`` line. Exit status 0 when nothing was
lost, duplicated or reordered and no ERR came back, 1 otherwise, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

from decoder import protocol as p
from gesture_bridge.evaluation.stats import percentile
from gesture_bridge_cli.bench import campaign as cg

BEHIND_S = 0.05
"""A client this far behind its schedule resumes from now (no catch-up burst)."""


@dataclass
class ClientResult:
    sent: int = 0
    answered: set[int] = field(default_factory=set)
    duplicated: int = 0
    reordered: int = 0
    unexpected: int = 0
    codes: Counter = field(default_factory=Counter)
    rtts: list[float] = field(default_factory=list)
    hello: str = ""
    eof: bool = False


async def client(target: cg.Target, index: int, args: argparse.Namespace,
                 start_at: float) -> ClientResult:
    r = ClientResult()
    conn = await cg.Conn.open(target.host, target.port)
    sent_at: dict[int, float] = {}
    try:
        # One owner (the decoder keeps its last slot for control), the rest monitors.
        role = "control" if index == 0 else "monitor"
        r.hello = await conn.request(target.hello(role, seq=0), timeout=30)
        if role == "control" and cg.reply_code(r.hello) == "BUSY":  # --connect: held
            r.hello = await conn.request(target.hello("monitor", seq=0), timeout=30)
        last = 0

        async def read() -> None:
            nonlocal last
            while True:
                t, text = await conn.replies.get()
                seq = cg.reply_seq(text)
                r.codes[cg.reply_code(text)] += 1
                if seq is None or seq not in sent_at:
                    r.unexpected += 1
                    continue
                if seq in r.answered:
                    r.duplicated += 1
                    continue
                r.answered.add(seq)
                r.rtts.append(t - sent_at[seq])
                if seq < last:
                    r.reordered += 1
                last = max(last, seq)

        reader = asyncio.create_task(read())
        await asyncio.sleep(max(0.0, start_at - time.monotonic()))
        period = 1.0 / args.rate
        next_t = time.monotonic() + index * period / args.clients  # spread the clients
        for seq in range(1, args.requests + 1):
            delay = next_t - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            elif delay < -BEHIND_S:
                next_t = time.monotonic()
            verb = p.State if args.state_every and seq % args.state_every == 0 else p.Ping
            line = p.format_request(verb(seq=seq)) + "\n"
            sent_at[seq] = time.monotonic()
            conn.write(line.encode())
            r.sent += 1
            next_t += period
            if conn.eof.is_set():
                break
        end = time.monotonic() + args.drain
        while len(r.answered) < r.sent and time.monotonic() < end and not conn.eof.is_set():
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)  # a late duplicate would show here
        reader.cancel()
        r.eof = conn.eof.is_set()
    finally:
        await conn.half_close(5)
        await conn.close()
    return r


async def rss_sampler(pid: int | None, every: float, out: list[tuple[float, int]],
                      done: asyncio.Event) -> None:
    t0 = time.monotonic()
    while not done.is_set():
        kib = cg.rss_kib(pid)
        if kib is not None:
            out.append((time.monotonic() - t0, kib))
        try:
            await asyncio.wait_for(done.wait(), every)
        except asyncio.TimeoutError:
            pass
    kib = cg.rss_kib(pid)
    if kib is not None:
        out.append((time.monotonic() - t0, kib))


async def soak(target: cg.Target, args: argparse.Namespace):
    rss: list[tuple[float, int]] = []
    done = asyncio.Event()
    sampler = asyncio.create_task(rss_sampler(target.pid, args.rss_every, rss, done))
    start_at = time.monotonic() + 0.5
    t0 = time.monotonic()
    results = await asyncio.gather(*(client(target, k, args, start_at)
                                     for k in range(args.clients)))
    elapsed = time.monotonic() - t0
    done.set()
    await sampler
    return results, rss, elapsed


def report(results: list[ClientResult], rss: list[tuple[float, int]], elapsed: float,
           target: cg.Target, args: argparse.Namespace) -> dict:
    codes: Counter = Counter()
    for r in results:
        codes.update(r.codes)
    sent = sum(r.sent for r in results)
    lost = sum(r.sent - len(r.answered) for r in results)
    dup = sum(r.duplicated for r in results)
    reord = sum(r.reordered for r in results)
    unexpected = sum(r.unexpected for r in results)
    rtts = [x for r in results for x in r.rtts]
    errs = {k: v for k, v in codes.items() if k != "OK"}
    where = (f"own decoder pid {target.decoder.pid}, {target.decoder.robot}"
             if target.decoder else f"{target.host}:{target.port}")
    print(f"\nsoak: {args.clients} clients x {args.requests} requests at {args.rate:g}/s each "
          f"(PING, every {args.state_every}th STATE) in {elapsed:.1f} s against {where}")
    bad_hello = [r.hello for r in results if cg.reply_code(r.hello) != "OK"]
    if bad_hello:
        print(f"  HELLO refused on {len(bad_hello)} clients, e.g. {bad_hello[0]}")
    print(f"  requests {sent}, replies {sum(codes.values())}: "
          + ", ".join(f"{k} {v}" for k, v in codes.most_common()))
    rate_errs = codes.get("RATE", 0)
    print(f"  lost {lost}   duplicated {dup}   reordered {reord}   unexpected {unexpected}   "
          f"ERR RATE {rate_errs}   other ERR {sum(errs.values()) - rate_errs}")
    p50, p99 = percentile(rtts, 50) * 1e3, percentile(rtts, 99) * 1e3
    mx = max(rtts) * 1e3 if rtts else float("nan")
    print(f"  rtt p50 {p50:.2f} ms   p99 {p99:.2f} ms   max {mx:.2f} ms   (goal p99 <= 5 ms)")
    if rss:
        mib = [k / 1024 for _, k in rss]
        step = max(1, len(rss) // 10)
        line = ", ".join(f"{t:.1f}s {k / 1024:.1f}" for t, k in rss[::step])
        print(f"  decoder RSS MiB: start {mib[0]:.1f}  max {max(mib):.1f}  end {mib[-1]:.1f}  "
              f"(+{mib[-1] - mib[0]:.1f});  {line}")
    else:
        print("  decoder RSS: unknown (give --pid with --connect)")
    result = {"tool": "soak", "clients": args.clients, "requests": sent, "lost": lost,
              "duplicated": dup, "reordered": reord, "unexpected": unexpected,
              "rate_errors": codes.get("RATE", 0), "errors": errs,
              "rtt_p50_ms": round(p50, 3), "rtt_p99_ms": round(p99, 3),
              "rtt_max_ms": round(mx, 3),
              "rss_kib": [k for _, k in rss[:1] + rss[-1:]], "seconds": round(elapsed, 2)}
    print("campaign-result " + json.dumps(result))
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clients", type=int, default=16, help="connections (default 16)")
    ap.add_argument("--requests", type=int, default=10_000,
                    help="requests per client (default 10000)")
    ap.add_argument("--rate", type=float, default=150.0,
                    help="requests/s per client (default 150)")
    ap.add_argument("--state-every", type=int, default=10,
                    help="every Nth request is STATE, the rest PING (0: PING only)")
    ap.add_argument("--drain", type=float, default=10.0,
                    help="s to wait for the last replies (default 10)")
    ap.add_argument("--rss-every", type=float, default=1.0, help="RSS sample period, s")
    ap.add_argument("--quick", action="store_true", help="300 requests per client")
    cg.add_target_arguments(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.requests = min(a.requests, 300)
        a.rss_every = min(a.rss_every, 0.25)
    if not 1 <= a.clients <= 16:
        ap.error("--clients must be 1..16 (the decoder's connection limit)")
    if a.requests < 1 or not a.rate > 0 or a.state_every < 0:
        ap.error("--requests >= 1, --rate > 0, --state-every >= 0")
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with cg.decoder_target(args) as target:
        results, rss, elapsed = asyncio.run(soak(target, args))
    r = report(results, rss, elapsed, target, args)
    bad = r["lost"] or r["duplicated"] or r["reordered"] or r["unexpected"] or r["errors"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
