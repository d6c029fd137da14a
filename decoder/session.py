"""Session state of one decoder connection, and who owns motion: pure state machines.

A connection goes ``CONNECTED → (HELLO) MONITOR | CONTROL → CLOSED``
(h11-style: the state is an enum, transitions are methods that either succeed
or return the ``Err`` to send). The asyncio server owns the sockets; this
module owns the rules:

- Before ``HELLO`` only ``HELLO``, ``PING``, ``STOP``, ``HALT`` and ``QUIT`` are
  allowed. ``STOP`` is allowed to anyone connected, always (DESIGN.md §8), even before
  authentication and even when the connection is over its rate limit.
- When the server requires a token, ``HELLO`` must carry it (compared in
  constant time); a wrong token answers ``ERR AUTH`` and leaves the session
  unauthenticated, and an owner that re-HELLOs with a wrong token loses control
  (the server then halts what it set moving).
- One control owner at a time (:class:`Ownership`); a second ``HELLO
  role=control`` gets ``ERR BUSY``. Monitors read state (``SPEED`` without a value
  included), subscribe, and may ``HALT`` or ``STOP``; requests that move the robot
  (:attr:`Request.needs_control <decoder.protocol.Request.needs_control>`) need the
  control role.
"""

from __future__ import annotations

import enum
import hmac
from dataclasses import dataclass, field

from decoder.protocol import (
    Err,
    ErrorCode,
    Halt,
    Hello,
    Ping,
    Quit,
    Request,
    Stop,
)


class SessionState(enum.Enum):
    CONNECTED = "connected"
    MONITOR = "monitor"
    CONTROL = "control"
    CLOSED = "closed"


PRE_HELLO_ALLOWED: tuple[type[Request], ...] = (Hello, Ping, Stop, Halt, Quit)


class Ownership:
    """Which session holds the control role; at most one."""

    def __init__(self) -> None:
        self.owner: int | None = None

    def acquire(self, session_id: int) -> bool:
        if self.owner is None or self.owner == session_id:
            self.owner = session_id
            return True
        return False

    def release(self, session_id: int) -> bool:
        """Drop ownership if ``session_id`` holds it; True if it did."""
        if self.owner == session_id:
            self.owner = None
            return True
        return False


@dataclass
class Session:
    """Protocol-level state of one connection."""

    session_id: int
    peer: str
    token: str | None = None
    """The token the server requires, or None when it requires none."""
    state: SessionState = SessionState.CONNECTED
    frame: str = "base"
    """Frame of JOG axes when a JOG names none (selected with ``FRAME NAME``)."""
    state_rate: float = 0.0
    """``SUBSCRIBE state`` rate in Hz; 0 means not subscribed."""
    counters: dict[str, int] = field(default_factory=dict)
    auth_failures: int = 0
    """Wrong tokens sent on this connection (the server throttles and then closes)."""

    @property
    def is_owner(self) -> bool:
        return self.state is SessionState.CONTROL

    @property
    def greeted(self) -> bool:
        return self.state in (SessionState.MONITOR, SessionState.CONTROL)

    def admit(self, req: Request) -> Err | None:
        """Whether this session may send ``req`` now; the Err to reply if not."""
        if self.state is SessionState.CLOSED:
            return Err(req.seq, ErrorCode.STATE, "session is closed")
        if not self.greeted and not isinstance(req, PRE_HELLO_ALLOWED):
            hint = " with token=..." if self.token is not None else ""
            return Err(req.seq, ErrorCode.STATE, f"send HELLO role=control|monitor{hint} first")
        if req.needs_control and not self.is_owner:
            return Err(
                req.seq, ErrorCode.STATE,
                f"{req.VERB} needs the control role (HELLO role=control); this session is "
                f"{self.state.value}",
            )
        return None

    def hello(self, req: Hello, ownership: Ownership) -> Err | None:
        """Apply HELLO: authenticate, take or give back the control role.

        A wrong token leaves the session unauthenticated (``CONNECTED``): an owner that
        sends one loses control."""
        if self.token is not None:
            given = (req.token or "").encode()
            if not hmac.compare_digest(given, self.token.encode()):
                self.auth_failures += 1
                ownership.release(self.session_id)
                self.state = SessionState.CONNECTED
                return Err(req.seq, ErrorCode.AUTH,
                           "wrong token" if req.token else "this server needs HELLO token=...")
        if req.role == "control":
            if not ownership.acquire(self.session_id):
                return Err(req.seq, ErrorCode.BUSY,
                           f"control is held by session {ownership.owner}; "
                           "HELLO role=monitor to watch, STOP is always allowed")
            self.state = SessionState.CONTROL
        else:
            ownership.release(self.session_id)
            self.state = SessionState.MONITOR
        return None

    def close(self, ownership: Ownership) -> bool:
        """Close; True if this session held control (so the caller halts a moving robot)."""
        was_owner = ownership.release(self.session_id)
        self.state = SessionState.CLOSED
        return was_owner


class RateLimiter:
    """Token bucket: ``rate`` requests per second sustained, bursts of ``burst``.

    Time is passed in (seconds, monotonic), so tests drive it. The default
    (500/s, burst 200) leaves a controller refreshing jogs at the body frame
    rate (30 Hz) or a benchmark client at 200 commands/s far inside the limit,
    and bounds what one connection can cost the servo loop.
    """

    def __init__(self, rate: float = 500.0, burst: float = 200.0) -> None:
        if rate <= 0 or burst < 1:
            raise ValueError("rate must be > 0 and burst >= 1")
        self.rate = rate
        self.burst = burst
        self._tokens = burst
        self._last: float | None = None

    def allow(self, now: float, need: float = 1.0) -> bool:
        """Take one token if at least ``need`` are there (``need`` > 1: only once the
        client has slowed down enough to refill the bucket that far)."""
        if self._last is not None:
            self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
        self._last = now
        if self._tokens >= need:
            self._tokens -= 1.0
            return True
        return False


__all__ = ["PRE_HELLO_ALLOWED", "Ownership", "RateLimiter", "Session", "SessionState"]
