"""The controller's link: session info after start, pipelining, timeouts, reconnect, bad lines."""

from __future__ import annotations

import asyncio

import pytest

from decoder import protocol as p
from gesture_bridge.link import DecoderLink, LinkError, LinkTimeout

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes


async def test_start_returns_after_hello_with_the_session_info(decoder):
    link = DecoderLink("127.0.0.1", decoder.port)
    await link.start()
    assert link.session_info["arms"] == "left,right" and link.generation == 1
    futures = [link.send("PING") for _ in range(20)]          # pipelined
    replies = await asyncio.gather(*futures)
    assert all(isinstance(r, p.Ok) for r in replies)
    assert len({r.seq for r in replies}) == 20
    assert len([rt for rt in link.rtts if rt.verb == "PING"]) == 20
    await link.close()


async def test_a_bad_command_line_fails_before_it_is_sent(decoder):
    link = DecoderLink("127.0.0.1", decoder.port)
    await link.start()
    with pytest.raises(p.ProtocolError) as e:
        link.send("JOG arm=left axis=sideways")
    assert e.value.code is p.ErrorCode.BAD_ARG
    await link.close()


async def test_a_silent_server_times_out_and_the_link_reconnects():
    hellos = 0
    silent = asyncio.Event()

    async def serve(reader, writer):
        nonlocal hellos
        while line := await reader.readline():
            req = p.parse_request(line)
            if isinstance(req, p.Hello):
                hellos += 1
                writer.write(f"{req.seq} OK session={hellos} robot=fake arms=a\n".encode())
            elif not silent.is_set():
                writer.write(f"{req.seq} OK\n".encode())

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = DecoderLink("127.0.0.1", port, timeout=0.2, heartbeat=10, backoff=(0.01, 0.05))
    await link.start()
    assert isinstance(await link.request("PING"), p.Ok)
    silent.set()
    with pytest.raises(LinkTimeout, match="no reply within 0.2 s"):
        await link.request("PING")
    for _ in range(200):
        if link.generation >= 2:
            break
        await asyncio.sleep(0.01)
    assert link.generation >= 2 and hellos >= 2
    await link.close()
    server.close()
    await server.wait_closed()


async def test_replies_the_decoder_holds_by_design_are_awaited_not_taken_for_a_dead_link():
    """ENABLE may wait for the drives for HELLO's ``enable_s``, STOP for ``stop_s``, a MOVE
    for its plan ``plan_s``: a reply later than ``timeout`` but within that bound is no
    reason to drop the connection, nor is one pipelined behind it; past the bound the link
    still gives up."""
    hold = {"ENABLE": 0.6, "PING": 0.0, "MOVE": 0.6}

    async def serve(reader, writer):
        while line := await reader.readline():
            req = p.parse_request(line)
            if isinstance(req, p.Hello):
                writer.write(f"{req.seq} OK session=1 robot=fake arms=a enable_s=1 "
                             f"stop_s=0.5 plan_s=1\n".encode())
                continue
            await asyncio.sleep(hold.get(req.VERB, 0.0))  # in order, like the decoder
            writer.write(f"{req.seq} OK\n".encode())

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = DecoderLink("127.0.0.1", port, timeout=0.3, heartbeat=10, backoff=(0.01, 0.05))
    await link.start()
    assert isinstance(await link.request("MOVE arm=a 0.5 0 0.2"), p.Ok)  # nothing ahead
    enable, ping = link.send("ENABLE"), link.send("PING")  # the PING waits behind ENABLE
    assert isinstance(await enable, p.Ok) and isinstance(await ping, p.Ok)
    assert link.generation == 1
    hold["ENABLE"] = 5.0  # past enable_s + timeout: a decoder that does not answer
    with pytest.raises(LinkTimeout, match=r"ENABLE seq=\d+: no reply within 1.3 s"):
        await link.request("ENABLE")
    await link.close()
    server.close()
    await server.wait_closed()


async def test_a_request_sent_after_a_held_one_was_answered_gets_only_its_own_timeout():
    """The allowance of a request pipelined behind a held one (ENABLE's enable_s) ends with
    that request: once ENABLE is answered, a PING that gets no reply is given up on after the
    link's own timeout, not the ENABLE's."""
    hold = {"PING": 5.0}

    async def serve(reader, writer):
        while line := await reader.readline():
            req = p.parse_request(line)
            if isinstance(req, p.Hello):
                writer.write(f"{req.seq} OK session=1 robot=fake arms=a enable_s=2\n".encode())
                continue
            await asyncio.sleep(hold.get(req.VERB, 0.0))
            writer.write(f"{req.seq} OK\n".encode())

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = DecoderLink("127.0.0.1", port, timeout=0.3, heartbeat=10, backoff=(0.01, 0.05))
    await link.start()
    assert isinstance(await link.request("ENABLE"), p.Ok)   # answered at once, due 2.3 s out
    t0 = asyncio.get_running_loop().time()
    with pytest.raises(LinkTimeout, match=r"PING seq=\d+: no reply within 0.3 s"):
        await link.request("PING")
    assert asyncio.get_running_loop().time() - t0 < 1.5
    await link.close()
    server.close()
    await server.wait_closed()


async def test_unreachable_decoder_is_a_clear_error():
    link = DecoderLink("127.0.0.1", 1, backoff=(0.01, 0.02))
    with pytest.raises(LinkError, match="not reachable within 0.2 s"):
        await link.start(wait=0.2)
    await link.close()


async def test_a_stop_is_written_ahead_of_everything_the_link_holds_back():
    """A decoder that reads slower than the link writes: later requests wait in the
    link's outbox, and a STOP goes out before every one of them."""
    reading = asyncio.Event()
    received: list[str] = []

    async def serve(reader, writer):
        line = await reader.readline()                      # HELLO
        seq = line.split()[0].decode()
        writer.write(f"{seq} OK proto=1 session=1 role=control robot=x arms=left\n".encode())
        await writer.drain()
        await reading.wait()                                # then stop reading for a while
        while line := await reader.readline():
            received.append(line.decode().strip())

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = DecoderLink("127.0.0.1", port, timeout=30.0, heartbeat=60.0)
    await link.start()
    sent = 0
    while not link._outbox and sent < 400_000:            # until the socket refuses more
        link.send(f"FRAME f{sent} 0 0 0").add_done_callback(lambda f: f.exception())
        sent += 1
        if sent % 500 == 0:
            await asyncio.sleep(0)
    assert link._outbox, "the socket never filled"
    held = [b.decode().strip() for b in link._outbox]
    link.send("STOP").add_done_callback(lambda f: f.exception())
    reading.set()
    loop = asyncio.get_running_loop()
    end = loop.time() + 30
    while held[-1] not in received and loop.time() < end:
        await asyncio.sleep(0.01)
    stop_at = next(i for i, line in enumerate(received) if line.endswith(" STOP"))
    assert all(received.index(line) > stop_at for line in held)
    await link.close()
    server.close()
