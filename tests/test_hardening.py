"""Issue 10: nothing a client sends can delay a STOP, dodge the watchdog, squat the slots,
or make the server raise; small rules made consistent. End to end over real sockets."""

from __future__ import annotations

import asyncio
import contextlib
import time

import pytest
from conftest import LineClient, unique_channel

from decoder.server import DecoderServer, ServerLimits

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes

TOKEN = "correct-horse-battery"  # 21 characters


def ur5_decoder(**limits: float):
    from decoder.daemon import INPROC_FEEDBACK_LATE_S, DecoderDaemon, DecoderOptions

    return DecoderDaemon(DecoderOptions(
        robot="ur5", port=0, can_channel=unique_channel(), token=limits.pop("token", None),
        limits=ServerLimits(stop_confirm_s=INPROC_FEEDBACK_LATE_S, **limits)))


@pytest.fixture
async def ur5():
    d = ur5_decoder(hello_timeout_s=1.0)
    await d.start()
    yield d
    await d.close()


@pytest.fixture
async def ur5_token():
    d = ur5_decoder(token=TOKEN, auth_delay_s=0.05)
    await d.start()
    yield d
    await d.close()


async def owner(decoder, hello: str = "HELLO role=control") -> LineClient:
    c = await LineClient.connect(decoder.port)
    await c.ok(hello)
    return c


async def until_idle(c: LineClient, timeout: float = 10.0) -> dict[str, str]:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while loop.time() < end:
        st = await c.ok("STATE")
        if st["mode"] == "idle":
            return st
        await asyncio.sleep(0.02)
    raise AssertionError(f"robot still {st['mode']} after {timeout} s")


# --- 1. floods ---------------------------------------------------------------------------

async def test_a_flood_gets_one_err_rate_then_silence_then_is_closed_and_stop_still_works(ur5):
    async def flood() -> list[str]:
        reader, writer = await asyncio.open_connection("127.0.0.1", ur5.port)
        chunk = b"STATE\n" * 50
        replies: list[bytes] = []

        async def read() -> None:
            with contextlib.suppress(ConnectionError):
                while line := await reader.readline():
                    replies.append(line)

        reading = asyncio.create_task(read())
        try:
            for _ in range(2000):
                writer.write(chunk)
                await writer.drain()
                if reading.done():
                    break
        except ConnectionError:
            pass
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(reading, 5.0)
        writer.close()
        return [r.decode().strip() for r in replies]

    floods = [asyncio.create_task(flood()) for _ in range(3)]
    await asyncio.sleep(0.2)
    stopper = await LineClient.connect(ur5.port)
    reply = await stopper.request("7 STOP", timeout=5.0)
    assert reply == "7 OK drives=disabled"
    for replies in await asyncio.gather(*floods):
        rate = [r for r in replies if " ERR RATE " in r]
        # Before HELLO every line within the rate is an ERR STATE; over it, one ERR RATE
        # for the burst, then nothing, then the close for sustained abuse.
        assert len(rate) == 2, rate
        assert "dropped unanswered" in rate[0] and rate[1].endswith("closing")
        assert replies[-1] == rate[1]
    await stopper.close()


# --- 2. tokens ---------------------------------------------------------------------------

@pytest.mark.parametrize("token", ["", "short", "x" * 15])
async def test_an_empty_or_short_token_is_refused_at_start_up(ur5, token):
    with pytest.raises(ValueError, match="at least 16"):
        DecoderServer(ur5.robot, host="0.0.0.0", token=token)
    with pytest.raises(ValueError, match="at least 16"):
        DecoderServer(ur5.robot, token=token)


async def test_an_owner_that_re_hellos_with_a_wrong_token_loses_control_and_its_jog_halts(
        ur5_token):
    c = await owner(ur5_token, f"HELLO role=control token={TOKEN}")
    mon = await owner(ur5_token, f"HELLO role=monitor token={TOKEN}")
    await c.ok("JOG arm=arm axis=+y ttl=5")
    reply = await c.request("HELLO role=control token=wrong-wrong-wrong")
    assert reply.startswith("- ERR AUTH wrong token"), reply
    event = await mon.wait_event("* WATCHDOG session=", timeout=2.0)
    assert "reason=stepped_down" in event
    assert (await c.request("JOG arm=arm axis=+y")).startswith("- ERR STATE")
    other = await owner(ur5_token, f"HELLO role=control token={TOKEN}")  # control is free
    await until_idle(other, timeout=3.0)  # long before the jog's 5 s ttl
    for x in (other, mon, c):
        await x.close()


async def test_wrong_tokens_are_answered_late_and_close_the_connection_after_three(ur5_token):
    c = await LineClient.connect(ur5_token.port)
    for n in range(1, 4):
        reply = await c.request(f"{n} HELLO role=monitor token=guess-{n}")
        assert reply.startswith(f"{n} ERR AUTH wrong token"), reply
    assert reply.endswith("3 wrong tokens, closing")
    await asyncio.wait_for(c.eof.wait(), 2.0)
    await c.close()


# --- 3. the watchdog follows the motion ---------------------------------------------------

async def test_stepping_down_halts_the_jog_it_started(ur5):
    c = await owner(ur5)
    await c.ok("JOG arm=arm axis=+y ttl=5")
    await c.ok("HELLO role=monitor")
    event = await c.wait_event("* WATCHDOG session=", timeout=2.0)
    assert "reason=stepped_down" in event
    await until_idle(c, timeout=3.0)  # long before the jog's 5 s ttl
    await c.close()


async def test_stepping_down_aborts_a_planned_motion_and_a_close_does_not_let_it_run(ur5):
    c = await owner(ur5)
    mon = await owner(ur5, "HELLO role=monitor")
    st = await mon.ok("STATE")
    x, y, z = (float(v) for v in st["arm.tcp"].split(",")[:3])
    moved = await c.ok(f"MOVE arm=arm {x} {y - 0.25} {z} speed=0.05")
    assert float(moved["duration"]) > 3.0
    await asyncio.sleep(0.2)
    await c.ok("HELLO role=monitor")
    await c.close()
    await mon.wait_event("* WATCHDOG session=", timeout=2.0)
    await until_idle(mon, timeout=3.0)
    await mon.close()


async def test_a_jog_whose_ttl_exceeds_the_watchdog_is_told_so(ur5):
    c = await owner(ur5)
    assert await c.ok("JOG arm=arm axis=+y ttl=2") == {"watchdog": "0.5"}
    assert await c.ok("JOG arm=arm axis=+y ttl=0.3") == {}
    await c.ok("HALT")
    await c.close()


# --- 4. slots ----------------------------------------------------------------------------

async def test_silent_sockets_are_closed_and_a_stop_past_the_limit_is_still_honoured(ur5):
    squatters = [await asyncio.open_connection("127.0.0.1", ur5.port) for _ in range(16)]
    stopper = await LineClient.connect(ur5.port)  # the 17th
    assert await stopper.request("STOP") == "- OK drives=disabled"
    await asyncio.wait_for(stopper.eof.wait(), 2.0)  # answered, then closed
    busy = await LineClient.connect(ur5.port)
    assert (await busy.request("PING")).startswith("- ERR BUSY too many connections")
    for reader, _ in squatters:  # no HELLO within hello_timeout_s: closed
        line = await asyncio.wait_for(reader.read(200), 5.0)
        assert b"ERR STATE no HELLO within 1 s; closing" in line
        assert await asyncio.wait_for(reader.read(), 2.0) == b""
    op = await owner(ur5)  # the operator gets in again
    assert (await op.ok("ENABLE"))["drives"] == "enabled"
    for _, writer in squatters:
        writer.close()
    await op.close()
    await stopper.close()
    await busy.close()


async def test_a_client_that_keeps_asking_for_control_is_not_closed_as_a_squatter(ur5):
    # Found by tools/fuzz_decoder.py under load: its owner probe, refused with BUSY while
    # another session held control, was closed at the HELLO deadline ("no HELLO within")
    # although it had said HELLO every few lines. Each refused HELLO restarts the deadline.
    holder = await owner(ur5)
    waiter = await LineClient.connect(ur5.port)
    for _ in range(8):  # 1.6 s of asking, past the 1 s deadline
        assert (await waiter.request("HELLO role=control")).startswith("- ERR BUSY")
        await asyncio.sleep(0.2)
    assert not waiter.eof.is_set()
    await holder.close()  # control is free: the waiter gets it
    for _ in range(50):
        if " OK " in await waiter.request("HELLO role=control"):
            break
        await asyncio.sleep(0.05)
    else:
        raise AssertionError("control never passed on")
    await waiter.close()
    silent = await LineClient.connect(ur5.port)  # asks once, then says nothing: closed
    holder = await owner(ur5)
    assert (await silent.request("HELLO role=control")).startswith("- ERR BUSY")
    assert "no HELLO within 1 s; closing" in await silent.reply(timeout=5.0)
    await asyncio.wait_for(silent.eof.wait(), 2.0)
    await holder.close()
    await silent.close()


# --- 5. numbers that make sense ----------------------------------------------------------

async def test_absurd_speeds_are_refused_and_the_connection_lives_on(ur5):
    c = await owner(ur5)
    for speed in ("5e-324", "1e-310", "1e-7", "0"):
        reply = await c.request(f"MOVE arm=arm 0.4 0.1 0.4 speed={speed}")
        assert reply.startswith("- ERR BAD_ARG") and f"speed={speed}" in reply, reply
    assert (await c.request("PING")).startswith("- OK t=")
    await c.close()


async def test_a_motion_that_would_take_too_long_is_err_limit(ur5):
    c = await owner(ur5)
    await c.ok("SPEED 0.01")
    st = await c.ok("STATE")
    x, y, z = (float(v) for v in st["arm.tcp"].split(",")[:3])
    reply = await c.request(f"MOVE arm=arm {x} {y - 0.3} {z} speed=0.01")
    assert reply.startswith("- ERR LIMIT MOVE: would take") and "limit is 120 s" in reply, reply
    await c.close()


async def test_a_motion_not_planned_in_time_is_err_busy_and_never_runs_later():
    """HELLO states the planning bound (``plan_s``) a client's reply timeout must allow;
    past it the MOVE is answered ERR BUSY and the plan, when its thread ends, is dropped."""
    d = ur5_decoder(plan_s=1e-6)
    await d.start()
    try:
        c = await LineClient.connect(d.port)
        hello = await c.ok("HELLO role=control")
        assert hello["plan_s"] == "1e-06" and float(hello["enable_s"]) > 0
        st = await c.ok("STATE")
        x, y, z = (float(v) for v in st["arm.tcp"].split(",")[:3])
        reply = await c.request(f"MOVE arm=arm {x} {y - 0.05} {z}")
        assert reply.startswith("- ERR BUSY MOVE: not planned within 1e-06 s"), reply
        await asyncio.sleep(1.0)   # the planning thread has long ended
        after = await c.ok("STATE")
        assert after["mode"] == "idle" and after["arm.tcp"] == st["arm.tcp"]
        await c.close()
    finally:
        await d.close()


async def test_a_nearly_unit_quaternion_is_normalized_and_said_so(ur5):
    c = await owner(ur5)
    fields = await c.ok("FRAME g 0 0 0 0.7078 0 0 0.7071")
    assert fields["normalized"] == "1" and fields["qnorm"] == "1.000486"
    await c.ok("JOG arm=arm axis=+x frame=g ttl=0.05")
    await c.close()


async def test_a_bug_inside_a_request_answers_internal_halts_and_keeps_the_connection(
        ur5, monkeypatch):
    c = await owner(ur5)
    await c.ok("JOG arm=arm axis=+y ttl=5")

    def broken(req):
        raise ValueError("profile needs finite peak")

    monkeypatch.setattr(ur5.robot, "plan", broken)
    reply = await c.request("MOVE arm=arm 0.4 0.1 0.4")
    assert reply.startswith("- ERR INTERNAL MOVE failed in the decoder (ValueError"), reply
    await until_idle(c, timeout=3.0)
    assert (await c.request("PING")).startswith("- OK t=")
    await c.close()


# --- 6. small rules ----------------------------------------------------------------------

async def test_blank_lines_are_ignored_but_control_bytes_get_parse(ur5):
    c = await LineClient.connect(ur5.port)
    c.write(b"\n   \n\r\n")
    for line in (b"\x0b\n", b"\x0c\n", b"\t\n"):
        reply = await c.request(line)
        assert reply.startswith("- ERR PARSE control character"), (line, reply)
    assert (await c.request("1 PING")).startswith("1 OK")  # nothing owed for the blanks
    await c.close()


async def test_halt_is_allowed_before_hello_like_stop_and_monitors_read_speed(ur5):
    c = await LineClient.connect(ur5.port)
    assert await c.request("4 HALT") == "4 OK"
    await c.ok("HELLO role=monitor")
    assert 0 < float((await c.ok("SPEED"))["speed"]) <= 1
    assert (await c.request("SPEED 0.5")).startswith("- ERR STATE SPEED needs the control role")
    await c.close()


def test_the_token_comes_from_the_flag_a_file_or_the_environment(tmp_path):
    from gesture_bridge_cli import TOKEN_ENV, build_parser, resolve_token

    parser = build_parser()
    path = tmp_path / "token"
    path.write_text(f"{TOKEN}\nignored\n")
    env = {TOKEN_ENV: "from-the-environment"}
    assert resolve_token(parser.parse_args(["decoder", "--token", "x"]), env) == "x"
    assert resolve_token(parser.parse_args(["decoder", "--token", ""]), env) == ""
    assert resolve_token(parser.parse_args(["decoder", "--token-file", str(path)]), env) == TOKEN
    assert resolve_token(parser.parse_args(["decoder"]), env) == "from-the-environment"
    assert resolve_token(parser.parse_args(["decoder"]), {}) is None
    path.write_text("\n")
    with pytest.raises(ValueError, match="first line is empty"):
        resolve_token(parser.parse_args(["decoder", "--token-file", str(path)]), env)
    with pytest.raises(SystemExit):  # one or the other
        parser.parse_args(["decoder", "--token", "x", "--token-file", str(path)])


async def test_stop_then_quit_in_one_write_answers_the_stop_before_closing():
    # Found by tools/fuzz_decoder.py: QUIT closed the connection before STOP's reply,
    # which waits for the drives' confirmation, was sent. stop_inline_s=0: the reply
    # always waits for the confirmation off the loop (as when the drives are slow).
    ur5 = ur5_decoder(stop_inline_s=0.0)
    await ur5.start()
    confirm = ur5.robot.wait_disabled

    def slow_drives(timeout: float) -> list[str]:  # they confirm 0.2 s late, so a QUIT
        time.sleep(0.2)  # that did not wait for STOP's reply closes before it, every time
        return confirm(timeout)

    ur5.robot.wait_disabled = slow_drives
    c = await LineClient.connect(ur5.port)
    c.write("1 HELLO role=monitor\n2 STOP\n3 QUIT\n")
    replies = [await c.reply() for _ in range(3)]
    # STOP's reply may overtake HELLO's (README); QUIT's comes last, after it.
    assert sorted(r.split()[0] for r in replies) == ["1", "2", "3"], replies
    assert "2 OK drives=disabled" in replies and replies[-1] == "3 OK bye=1"
    await asyncio.wait_for(c.eof.wait(), 2.0)
    await c.close()
    await ur5.close()


async def test_requests_cancelled_by_another_connections_stop_keep_their_place():
    # Found by tools/fuzz_decoder.py (148 missing replies in 300 s on Baxter): another
    # connection's STOP took this one's waiting requests out of its queue and answered
    # them only once the drives confirmed; this connection answered what came after them
    # first (unnumbered lines got each other's replies) and, closing before the
    # confirmation, lost them. Now each cancelled reply takes its request's place.
    from decoder import protocol as p

    ur5 = ur5_decoder(stop_inline_s=0.0)
    await ur5.start()
    confirm = ur5.robot.wait_disabled

    def slow_drives(timeout: float) -> list[str]:  # confirmed 0.2 s late, every time
        time.sleep(0.2)
        return confirm(timeout)

    ur5.robot.wait_disabled = slow_drives
    plan = ur5.robot.plan

    def slow_plan(req):  # as long as Baxter's can take: the MOVE is still being planned
        time.sleep(0.5)  # when the STOP comes
        return plan(req)

    ur5.robot.plan = slow_plan
    c = await LineClient.connect(ur5.port)
    session = int((await c.ok("HELLO role=control"))["session"])
    x, y, z = (float(v) for v in (await c.ok("STATE"))["arm.tcp"].split(",")[:3])
    # unnumbered: only the order tells which reply is whose
    c.write(f"MOVE arm=arm {x:.4f} {y - 0.1:.4f} {z:.4f}\nJOG arm=arm axis=+z ttl=2\n"
            "PING\nQUIT\n")
    conn = ur5.server.connections[session]
    end = time.monotonic() + 10.0
    while not (isinstance(conn.current, p.Move) and any(isinstance(r, p.Quit) for r in conn.queue)):
        assert time.monotonic() < end, (conn.current, list(conn.queue))
        await asyncio.sleep(0.0002)  # the MOVE is being planned, the rest wait behind it
    other = await LineClient.connect(ur5.port)
    assert (await other.request("STOP")) == "- OK drives=disabled"
    replies = [await c.reply(5.0) for _ in range(4)]
    assert replies[0].startswith("- ERR STATE MOVE: "), replies
    assert replies[1].startswith("- ERR STATE JOG: cancelled by STOP"), replies
    assert replies[2].startswith("- OK"), replies
    assert replies[3] == "- OK bye=1", replies
    await asyncio.wait_for(c.eof.wait(), 2.0)
    await other.close()
    await c.close()
    await ur5.close()


async def test_past_the_queue_bound_requests_get_busy_in_their_turn():
    # Found by tools/soak.py: ERR BUSY went out at once, ahead of the replies queued
    # before it (19 776 replies out of order in a 16-client soak).
    ur5 = ur5_decoder(max_queue=4)
    await ur5.start()
    c = await owner(ur5)
    st = await c.ok("STATE")
    x, y, z = (float(v) for v in st["arm.tcp"].split(",")[:3])
    lines = [f"1 MOVE arm=arm {x} {y - 0.1} {z}"] + [f"{n} PING" for n in range(2, 14)]
    c.write("\n".join(lines) + "\n")
    replies = [await c.reply() for _ in lines]
    seqs = [int(r.split()[0]) for r in replies]
    assert seqs == sorted(seqs), seqs
    busy = [r for r in replies if " ERR BUSY " in r]
    assert busy and all("4 requests are waiting" in r for r in busy)
    await c.ok("HALT")
    await c.close()
    await ur5.close()


async def test_a_line_that_only_looks_like_stop_is_rate_limited(ur5):
    # A seq past MAX_SEQ makes the line no STOP (the parser refuses it), so it must not get
    # STOP's exemption from the rate limit: before, every one of them was parsed and answered.
    c = await LineClient.connect(ur5.port)
    c.write(b"99999999999999999999 STOP\n" * 1500)
    replies = []
    with contextlib.suppress(TimeoutError):
        while True:
            replies.append(await c.reply(timeout=1.0))
    assert len([r for r in replies if " ERR RATE " in r]) == 2, replies[-3:]
    assert len(replies) < 300 and replies[-1].endswith("closing")
    assert ur5.robot.bus.all_enabled()  # and none of them stopped the robot
    await c.close()
