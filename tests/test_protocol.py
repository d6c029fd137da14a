"""Protocol v1 without sockets: every verb, every error code the parser gives, framing,
properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from decoder import protocol as p
from decoder.protocol import ErrorCode


def err(line: bytes | str) -> p.ProtocolError:
    with pytest.raises(p.ProtocolError) as info:
        p.parse_request(line)
    return info.value


# --- requests: every verb -------------------------------------------------------

@pytest.mark.parametrize("line, expected", [
    ("HELLO role=control", p.Hello(role="control")),
    ("hello", p.Hello(role="monitor")),
    ("1 HELLO role=monitor token=s3cr=t", p.Hello(seq=1, role="monitor", token="s3cr=t")),
    ("HELLO role=control proto=1", p.Hello(role="control")),
    ("PING", p.Ping()),
    ("42 ping", p.Ping(seq=42)),
    ("STATE", p.State()),
    ("JOG arm=left axis=+x", p.Jog(arm="left", axis="+x")),
    ("7 jog arm=Both axis=-RZ frame=tool speed=0.5 ttl=0.2",
     p.Jog(seq=7, arm="both", axis="-rz", frame="tool", speed=0.5, ttl=0.2)),
    ("JOG   axis=+y    arm=right  ", p.Jog(arm="right", axis="+y")),
    ("HALT", p.Halt()),
    ("3 halt arm=Left", p.Halt(seq=3, arm="left")),
    ("HALT arm=both", p.Halt()),
    ("STOP", p.Stop()),
    ("ENABLE", p.Enable()),
    ("SPEED 0.2", p.Speed(value=0.2)),
    ("SPEED", p.Speed()),
    ("SPEED value=1", p.Speed(value=1.0)),
    ("FRAME table", p.FrameRequest(name="table")),
    ("FRAME base", p.FrameRequest(name="base")),
    ("FRAME t2 0.5 -0.1 0.2", p.FrameRequest(name="t2", pose=(0.5, -0.1, 0.2, 0.0, 0.0, 0.0, 1.0))),
    ("FRAME t3 1 2 3 0 0 0.7071068 0.7071068",
     p.FrameRequest(name="t3", pose=(1.0, 2.0, 3.0, 0.0, 0.0, 0.7071068, 0.7071068))),
    ("SUBSCRIBE state rate=50", p.Subscribe(topic="state", rate=50.0)),
    ("SUBSCRIBE topic=state", p.Subscribe(topic="state", rate=10.0)),
    ("SUBSCRIBE state rate=0", p.Subscribe(topic="state", rate=0.0)),
    ("QUIT", p.Quit()),
    ("MOVE arm=left 0.6 -0.1 0.02", p.Move(arm="left", x=0.6, y=-0.1, z=0.02)),
    ("5 move arm=right 1 2 3 frame=table approach=0.1 speed=0.5",
     p.Move(seq=5, arm="right", x=1.0, y=2.0, z=3.0, frame="table", approach=0.1, speed=0.5)),
    ("GRIP arm=left open", p.Grip(arm="left", action="open")),
    ("GRIP arm=right CLOSE", p.Grip(arm="right", action="close")),
    ("GRIP arm=right width=0.01", p.Grip(arm="right", width=0.01)),
    ("BI_APPROACH", p.BiApproach()),
    ("bi_move_away arm=both", p.BiMoveAway()),
    ("BI_INSERT arm=left", p.BiInsert(arm="left")),
    ("BI_EXTRACT", p.BiExtract()),
    ("OPEN_GRIPPERS", p.OpenGrippers()),
    ("CLOSE_GRIPPERS arm=right", p.CloseGrippers(arm="right")),
    ("ROTATE dir=RIGHT", p.Rotate(direction="right")),
    (b"3 PING\r\n", p.Ping(seq=3)),
    (b"PING\n", p.Ping()),
])
def test_every_verb_parses(line, expected):
    assert p.parse_request(line) == expected


def test_verbs_are_the_v1_core_set():
    assert p.VERBS == {"HELLO", "PING", "STATE", "JOG", "HALT", "STOP", "ENABLE", "SPEED",
                       "FRAME", "SUBSCRIBE", "QUIT", "MOVE", "SERVO", "GRIP", "ROTATE",
                       "BI_APPROACH",
                       "BI_INSERT", "BI_EXTRACT", "BI_MOVE_AWAY", "OPEN_GRIPPERS",
                       "CLOSE_GRIPPERS"}


# --- requests: every error branch ------------------------------------------------

@pytest.mark.parametrize("line, code, needle, seq", [
    (b"\xff\xfe PING\n", ErrorCode.PARSE, "invalid UTF-8 at byte 0", None),
    (b"PING \xc3\n", ErrorCode.PARSE, "invalid UTF-8", None),
    ("PI\x00NG", ErrorCode.PARSE, "control character 0x00 at column 3", None),
    ("PING\tx", ErrorCode.PARSE, "0x09", None),
    ("PING\x7f", ErrorCode.PARSE, "0x7f", None),
    ("", ErrorCode.PARSE, "empty line", None),
    ("    ", ErrorCode.PARSE, "empty line", None),
    ("12", ErrorCode.PARSE, "without a verb", 12),
    ("5 JOG =x", ErrorCode.PARSE, "no key", 5),
    ("FOO", ErrorCode.UNKNOWN_VERB, "'FOO'", None),
    ("9 MOVEJ 1 2", ErrorCode.UNKNOWN_VERB, "'MOVEJ'", 9),
    ("-1 PING", ErrorCode.UNKNOWN_VERB, "'-1'", None),
    ("J0G arm=left", ErrorCode.UNKNOWN_VERB, "'J0G'", None),
    ("99999999999999999999 PING", ErrorCode.BAD_ARG, "larger than", None),
    ("HELLO role=admin", ErrorCode.BAD_ARG, "role='admin'", None),
    ("HELLO token=", ErrorCode.BAD_ARG, "token= is empty", None),
    ("HELLO proto=2", ErrorCode.BAD_ARG, "proto='2'", None),
    ("HELLO role=control role=monitor", ErrorCode.BAD_ARG, "role= given twice", None),
    ("HELLO extra", ErrorCode.BAD_ARG, "unexpected argument 'extra'", None),
    ("4 HALT left", ErrorCode.BAD_ARG, "HALT: unexpected argument 'left'", 4),
    ("HALT arm=", ErrorCode.BAD_ARG, "HALT: arm= '' is not a name", None),
    ("HALT arm=l-eft", ErrorCode.BAD_ARG, "arm= 'l-eft' is not a name", None),
    ("HALT arm=left arm=right", ErrorCode.BAD_ARG, "HALT: arm= given twice", None),
    ("HALT arm=left now=1", ErrorCode.BAD_ARG, "HALT: unknown option now=", None),
    ("PING now", ErrorCode.BAD_ARG, "unexpected argument 'now'", None),
    ("STOP please=1", ErrorCode.BAD_ARG, "unknown option please=", None),
    ("4 JOG axis=+x", ErrorCode.BAD_ARG, "missing arm=", 4),
    ("JOG arm=left", ErrorCode.BAD_ARG, "missing axis=", None),
    ("JOG arm=left axis=x", ErrorCode.BAD_ARG, "axis='x'", None),
    ("JOG arm=left axis=+w", ErrorCode.BAD_ARG, "axis='+w'", None),
    ("JOG arm=le-ft axis=+x", ErrorCode.BAD_ARG, "is not a name", None),
    ("JOG arm=left axis=+x frame=", ErrorCode.BAD_ARG, "is not a name", None),
    ("JOG arm=left axis=+x speed=0", ErrorCode.BAD_ARG, "out of range [0.01, 1]", None),
    ("MOVE arm=left 0.5 0 0.3 speed=5e-324", ErrorCode.BAD_ARG, "out of range [0.01, 1]", None),
    ("MOVE arm=left 0.5 0 0.3 speed=1e-7", ErrorCode.BAD_ARG, "speed=1e-7", None),
    ("JOG arm=left axis=+x speed=1.5", ErrorCode.BAD_ARG, "speed=1.5", None),
    ("JOG arm=left axis=+x speed=fast", ErrorCode.BAD_ARG, "not a number", None),
    ("JOG arm=left axis=+x speed=nan", ErrorCode.BAD_ARG, "not a finite number", None),
    ("JOG arm=left axis=+x ttl=0", ErrorCode.BAD_ARG, "ttl=0", None),
    ("JOG arm=left axis=+x ttl=9", ErrorCode.BAD_ARG, "ttl=9", None),
    ("JOG arm=left axis=+x bogus=1", ErrorCode.BAD_ARG, "unknown option bogus=", None),
    ("SPEED 0", ErrorCode.BAD_ARG, "out of range [0.01, 1]", None),
    ("SPEED 2", ErrorCode.BAD_ARG, "value=2", None),
    ("SPEED 0.5 0.6", ErrorCode.BAD_ARG, "unexpected argument '0.6'", None),
    ("FRAME", ErrorCode.BAD_ARG, "missing frame name", None),
    ("FRAME tool 1 2 3", ErrorCode.BAD_ARG, "built in", None),
    ("FRAME t 1 2", ErrorCode.BAD_ARG, "needs x y z", None),
    ("FRAME t 1 2 3 0 0 0 2", ErrorCode.BAD_ARG, "quaternion norm", None),
    ("FRAME t 1 2 x", ErrorCode.BAD_ARG, "z='x'", None),
    ("FRAME 9t", ErrorCode.BAD_ARG, "not a name", None),
    ("SUBSCRIBE", ErrorCode.BAD_ARG, "missing topic", None),
    ("SUBSCRIBE joints", ErrorCode.BAD_ARG, "topic 'joints'", None),
    ("SUBSCRIBE state rate=-1", ErrorCode.BAD_ARG, "rate=-1", None),
    ("SUBSCRIBE state rate=5000", ErrorCode.BAD_ARG, "rate=5000", None),
    ("MOVE arm=left 1 2", ErrorCode.BAD_ARG, "needs the target x y z", None),
    ("MOVE 1 2 3", ErrorCode.BAD_ARG, "missing arm=", None),
    ("MOVE arm=left 1 2 30", ErrorCode.BAD_ARG, "z=30", None),
    ("MOVE arm=left 1 2 3 4", ErrorCode.BAD_ARG, "unexpected argument '4'", None),
    ("MOVE arm=left 1 2 3 approach=2", ErrorCode.BAD_ARG, "approach=2", None),
    ("GRIP arm=left", ErrorCode.BAD_ARG, "exactly one of", None),
    ("GRIP arm=left open width=0.1", ErrorCode.BAD_ARG, "exactly one of", None),
    ("GRIP arm=left wide", ErrorCode.BAD_ARG, "'wide' is not open|close", None),
    ("ROTATE", ErrorCode.BAD_ARG, "missing dir=", None),
    ("ROTATE dir=up", ErrorCode.BAD_ARG, "dir='up'", None),
    ("BI_INSERT depth=3", ErrorCode.BAD_ARG, "unknown option depth=", None),
    (b"P" * 600, ErrorCode.TOO_LONG, "600 bytes", None),
])
def test_every_error_branch(line, code, needle, seq):
    e = err(line)
    assert e.code is code
    assert needle in e.message
    assert e.seq == seq
    assert e.reply() == p.Err(seq, code, e.message)


def test_error_reply_echoes_seq_or_dash():
    assert p.format_reply(err("8 JOG arm=left").reply()).startswith(
        "8 ERR BAD_ARG JOG: missing axis=")
    assert p.format_reply(err("FOO").reply()) == "- ERR UNKNOWN_VERB unknown verb 'FOO'"


# --- replies ----------------------------------------------------------------------

def test_reply_formats():
    assert p.format_reply(p.Ok(3)) == "3 OK"
    assert p.format_reply(p.Ok(None, (("speed", "0.2"),))) == "- OK speed=0.2"
    assert p.format_reply(p.Err(4, ErrorCode.BUSY, "held\nby  3")) == "4 ERR BUSY held by 3"
    assert p.format_reply(p.Event("status", (("code", "JOINT_BOUND"), ("arm", "left")))) == \
        "* STATUS code=JOINT_BOUND arm=left"


@pytest.mark.parametrize("bad", [p.Ok(1, (("a b", "1"),)), p.Ok(1, (("a", "x y"),)),
                                 p.Ok(1, (("a", ""),)), p.Event("no-dash")])
def test_format_refuses_values_that_would_break_the_line(bad):
    with pytest.raises(p.ProtocolError) as info:
        p.format_reply(bad)
    assert info.value.code is ErrorCode.INTERNAL


@pytest.mark.parametrize("line, expected", [
    ("5 OK a=1 b=x,y", p.Ok(5, (("a", "1"), ("b", "x,y")))),
    ("- OK", p.Ok(None)),
    ("6 ERR STATE drives are disabled (STOP); send ENABLE",
     p.Err(6, ErrorCode.STATE, "drives are disabled (STOP); send ENABLE")),
    ("- ERR RATE", p.Err(None, ErrorCode.RATE, "")),
    ("* WATCHDOG session=2", p.Event("WATCHDOG", (("session", "2"),))),
    (b"* DRIVES state=disabled\r\n", p.Event("DRIVES", (("state", "disabled"),))),
])
def test_parse_reply(line, expected):
    assert p.parse_reply(line) == expected


@pytest.mark.parametrize("line", ["OK", "x OK", "5 MAYBE", "5 ERR", "5 ERR NOPE x", "5 OK a",
                                  "* 9x", "5 OK =1"])
def test_parse_reply_rejects(line):
    with pytest.raises(p.ProtocolError):
        p.parse_reply(line)


# --- framing ----------------------------------------------------------------------

def test_framer_splits_lines_across_chunks():
    f = p.LineFramer()
    assert f.feed(b"PING\nSTA") == [b"PING\n"]
    assert f.pending == 3
    assert f.feed(b"TE\r\n\nHALT\n") == [b"STATE\r\n", b"\n", b"HALT\n"]


def test_framer_flags_oversize_line_without_waiting_for_its_end():
    f = p.LineFramer()
    out = f.feed(b"x" * 513)
    assert out == [p.TooLong(513)]
    assert f.spent and f.feed(b"PING\n") == []


def test_framer_accepts_exactly_max_line():
    f = p.LineFramer()
    line = b"P" * (p.MAX_LINE - 1) + b"\n"
    assert f.feed(line) == [line]
    assert p.LineFramer().feed(b"P" * p.MAX_LINE + b"\n") == [p.TooLong(p.MAX_LINE + 1)]


# --- properties -------------------------------------------------------------------

names = st.from_regex(r"[a-z_][a-z0-9_]{0,31}", fullmatch=True)
seqs = st.none() | st.integers(0, p.MAX_SEQ)
unit = st.floats(p.MIN_SPEED, 1.0, allow_nan=False)  # JOG and MOVE speed=
coords = st.floats(-1e3, 1e3, allow_nan=False)


@st.composite
def frames(draw):
    name = draw(names.filter(lambda n: n not in ("base", "tool")))
    if draw(st.booleans()):
        return p.FrameRequest(seq=draw(seqs), name=name)
    q = draw(st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
        lambda q: sum(v * v for v in q) > 1e-3))
    n = math.sqrt(sum(v * v for v in q))
    quat = tuple(v / n for v in q)
    if abs(math.sqrt(sum(v * v for v in quat)) - 1) > 1e-3:
        quat = (0.0, 0.0, 0.0, 1.0)
    xyz = draw(st.tuples(coords, coords, coords))
    return p.FrameRequest(seq=draw(seqs), name=name, pose=(*xyz, *quat))


requests = st.one_of(
    st.builds(p.Hello, seq=seqs, role=st.sampled_from(p.ROLES),
              token=st.none() | st.from_regex(r"[!-~]{1,40}", fullmatch=True)),
    st.builds(p.Ping, seq=seqs), st.builds(p.State, seq=seqs),
    st.builds(p.Halt, seq=seqs, arm=st.none() | names.filter(lambda n: n != "both")),
    st.builds(p.Stop, seq=seqs), st.builds(p.Enable, seq=seqs), st.builds(p.Quit, seq=seqs),
    st.builds(p.Jog, seq=seqs, arm=names, axis=st.sampled_from(p.AXES),
              frame=st.none() | names, speed=unit,
              ttl=st.none() | st.floats(0.0, p.MAX_TTL, exclude_min=True, allow_nan=False)),
    st.builds(p.Speed, seq=seqs, value=st.none() | st.floats(0.01, 1.0, allow_nan=False)),
    st.builds(p.Subscribe, seq=seqs, topic=st.just("state"),
              rate=st.floats(0.0, p.MAX_SUBSCRIBE_RATE, allow_nan=False)),
    frames(),
    st.builds(p.Move, seq=seqs, arm=names, x=st.floats(-10, 10, allow_nan=False),
              y=st.floats(-10, 10, allow_nan=False), z=st.floats(-10, 10, allow_nan=False),
              frame=names, approach=st.floats(0, 1, allow_nan=False), speed=unit),
    st.builds(p.Servo, seq=seqs, arm=names,
              xyz=st.tuples(*[st.floats(-10, 10, allow_nan=False)] * 3),
              quat=st.none() | st.just((0.0, 0.0, 0.0, 1.0)) | st.just((0.5, -0.5, 0.5, 0.5)),
              grip=st.none() | st.floats(0, 0.5, allow_nan=False), frame=names, speed=unit,
              ttl=st.none() | st.floats(0.0, p.MAX_TTL, exclude_min=True, allow_nan=False)),
    st.builds(p.Servo, seq=seqs, arm=names, grip=st.floats(0, 0.5, allow_nan=False)),
    st.builds(p.Grip, seq=seqs, arm=names, action=st.sampled_from(["open", "close"])),
    st.builds(p.Grip, seq=seqs, arm=names, width=st.floats(0, 0.5, allow_nan=False)),
    *[st.builds(t, seq=seqs, arm=st.none() | names.filter(lambda n: n != "both"))
      for t in p.PRIMITIVE_TYPES if t is not p.Rotate],
    st.builds(p.Rotate, seq=seqs, arm=st.none() | names.filter(lambda n: n != "both"),
              direction=st.sampled_from(["left", "right"])),
)


@pytest.mark.slow
@given(requests)
@settings(max_examples=400)
def test_parse_of_format_is_identity(req):
    line = p.format_request(req)
    assert p.parse_request(line) == req
    assert p.parse_request((line + "\r\n").encode()) == req


values = st.from_regex(r"[!-~]{1,20}", fullmatch=True)
replies = st.one_of(
    st.builds(p.Ok, seq=seqs, fields=st.lists(st.tuples(names, values), max_size=5).map(tuple)),
    st.builds(p.Err, seq=seqs, code=st.sampled_from(list(ErrorCode)),
              message=st.from_regex(r"([!-~]{1,10}( [!-~]{1,10}){0,4})?", fullmatch=True)),
    st.builds(p.Event, name=st.from_regex(r"[A-Z_]{1,16}", fullmatch=True),
              fields=st.lists(st.tuples(names, values), max_size=5).map(tuple)),
)


@pytest.mark.slow
@given(replies)
@settings(max_examples=400)
def test_parse_reply_of_format_is_identity(reply):
    assert p.parse_reply(p.format_reply(reply)) == reply


@given(st.binary(max_size=700))
@settings(max_examples=1000)
def test_no_byte_string_makes_the_parser_raise_anything_else(data):
    try:
        p.parse_request(data)
    except p.ProtocolError as e:
        assert isinstance(e.code, ErrorCode)
    try:
        p.parse_reply(data)
    except p.ProtocolError:
        pass


@given(st.text(max_size=300))
@settings(max_examples=500)
def test_no_text_makes_the_parser_raise_anything_else(text):
    try:
        p.parse_request(text)
    except p.ProtocolError:
        pass


@given(st.lists(st.binary(max_size=200), max_size=10))
def test_framer_never_loses_or_invents_bytes(chunks):
    f = p.LineFramer()
    out = []
    for c in chunks:
        out += f.feed(c)
    data = b"".join(chunks)
    if any(isinstance(x, p.TooLong) for x in out):
        return
    assert b"".join(out) + data[len(data) - f.pending:] == data


@pytest.mark.parametrize("line, blank", [
    (b"\n", True), (b"   \r\n", True), (b"", True), (b"\t\n", False), (b"\x0b\n", False),
    (b"\x0c\n", False), (b" PING\n", False),
])
def test_blank_lines_are_only_spaces_and_control_bytes_are_not_blank(line, blank):
    assert p.is_blank(line) is blank
    if not blank and line.strip(b" \r\n") != b"PING":
        with pytest.raises(p.ProtocolError) as e:
            p.parse_request(line)
        assert e.value.code is ErrorCode.PARSE


@pytest.mark.parametrize("line, seq, verb", [
    (b"STOP\n", None, "STOP"), (b"17 stop\r\n", 17, "STOP"), (b"  3   HALT now\n", 3, "HALT"),
    (b"STOPPED\n", None, "STOPPED"), (b"STOP=1\n", None, ""), (b"\xff STOP\n", None, ""),
    (b"99999999999999999999 STOP\n", None, ""),  # a seq the parser refuses: no exemption
    (b"0000000000000000000000007 STOP\n", 7, "STOP"),
    (b"", None, ""),
])
def test_peek_verb_finds_seq_and_verb_without_parsing(line, seq, verb):
    assert p.peek_verb(line) == (seq, verb)


@given(st.binary(max_size=600))
def test_peek_verb_never_raises_and_agrees_with_the_parser_on_stop(data):
    seq, verb = p.peek_verb(data)
    try:
        req = p.parse_request(data)
    except p.ProtocolError:
        return
    if isinstance(req, p.Stop):
        assert verb == "STOP"  # a STOP is never taken for something the rate limiter drops


def test_touches_arm_says_which_requests_a_per_arm_halt_cancels():
    assert p.touches_arm(p.Servo(arm="left", grip=0.0), "left")
    assert not p.touches_arm(p.Servo(arm="right", grip=0.0), "left")
    assert p.touches_arm(p.Jog(arm="both", axis="+x"), "left")
    assert p.touches_arm(p.BiApproach(), "right")  # bimanual: both arms
    assert not p.touches_arm(p.Move(arm="left"), "right")
    assert p.touches_arm(p.Move(arm="left"), None)  # a plain HALT: every arm
