"""Session rules without sockets: HELLO, roles, ownership, auth, rate limit."""

from decoder import protocol as p
from decoder.protocol import ErrorCode
from decoder.session import Ownership, RateLimiter, Session, SessionState


def test_before_hello_only_hello_ping_stop_halt_quit_are_admitted():
    # HALT is allowed wherever STOP is (issue 10: it was refused before HELLO).
    s = Session(1, "peer")
    for req in (p.Hello(), p.Ping(), p.Stop(), p.Halt(), p.Quit()):
        assert s.admit(req) is None
    for req in (p.State(seq=3), p.Jog(seq=3, arm="left", axis="+x"), p.Speed(seq=3),
                p.Subscribe(seq=3)):
        e = s.admit(req)
        assert e.code is ErrorCode.STATE and e.seq == 3 and "HELLO" in e.message


def test_monitor_may_read_and_stop_but_not_move():
    own = Ownership()
    s = Session(1, "peer")
    assert s.hello(p.Hello(role="monitor"), own) is None
    assert s.state is SessionState.MONITOR and own.owner is None
    for req in (p.State(), p.Subscribe(), p.Halt(), p.Stop(), p.Ping(), p.Speed()):
        assert s.admit(req) is None  # SPEED without a value reads the override
    for req in (p.Jog(arm="left", axis="+x"), p.Enable(), p.Speed(value=0.5),
                p.FrameRequest(name="t")):
        e = s.admit(req)
        assert e.code is ErrorCode.STATE and "control role" in e.message


def test_one_control_owner_second_gets_busy_until_the_first_leaves():
    own = Ownership()
    a, b = Session(1, "a"), Session(2, "b")
    assert a.hello(p.Hello(role="control"), own) is None
    e = b.hello(p.Hello(seq=5, role="control"), own)
    assert e.code is ErrorCode.BUSY and e.seq == 5 and "session 1" in e.message
    assert b.state is SessionState.CONNECTED
    assert a.close(own) is True
    assert b.hello(p.Hello(role="control"), own) is None and own.owner == 2


def test_owner_can_step_down_to_monitor():
    own = Ownership()
    a = Session(1, "a")
    a.hello(p.Hello(role="control"), own)
    a.hello(p.Hello(role="monitor"), own)
    assert own.owner is None and a.close(own) is False


def test_token_is_required_and_checked():
    own = Ownership()
    s = Session(1, "a", token="s3cret")
    e = s.hello(p.Hello(role="control"), own)
    assert e.code is ErrorCode.AUTH and "token" in e.message
    e = s.hello(p.Hello(role="control", token="guess"), own)
    assert e.code is ErrorCode.AUTH and e.message == "wrong token"
    assert not s.greeted and own.owner is None
    assert s.admit(p.Stop()) is None  # anyone connected may STOP
    assert s.hello(p.Hello(role="control", token="s3cret"), own) is None and s.is_owner


def test_closed_session_admits_nothing():
    own = Ownership()
    s = Session(1, "a")
    s.close(own)
    assert s.admit(p.Stop()).code is ErrorCode.STATE


def test_rate_limiter_bursts_then_refills_with_time():
    r = RateLimiter(rate=10.0, burst=3)
    assert [r.allow(0.0) for _ in range(4)] == [True, True, True, False]
    assert r.allow(0.05) is False      # half a token
    assert r.allow(0.1) is True        # one token back after 0.1 s at 10/s
    assert [r.allow(10.0) for _ in range(4)] == [True, True, True, False]  # capped at burst


def test_an_owner_that_re_hellos_with_a_wrong_token_loses_control():
    own = Ownership()
    s = Session(1, "peer", token="a-sixteen-char-token")
    assert s.hello(p.Hello(role="control", token="a-sixteen-char-token"), own) is None
    assert s.is_owner and own.owner == 1
    e = s.hello(p.Hello(role="control", token="wrong"), own)
    assert e.code is ErrorCode.AUTH and s.auth_failures == 1
    assert not s.is_owner and own.owner is None and s.state is SessionState.CONNECTED
    assert s.admit(p.Jog(seq=4, arm="left", axis="+x")).code is ErrorCode.STATE
