"""The decoder as a user starts it: the console script in its own process, driven over TCP."""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import sys

import pytest
from conftest import LineClient

pytestmark = pytest.mark.e2e  # real sockets, a whole decoder or processes


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def test_decoder_subprocess_serves_and_shuts_down_cleanly_on_sigterm():
    port = free_port()
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "gesture_bridge_cli", "decoder", "--port", str(port),
        "--robot", "ur5", stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        banner = await asyncio.wait_for(proc.stdout.readline(), 60)
        assert b"listening on 127.0.0.1:" in banner, banner
        c = await LineClient.connect(port)
        f = await c.ok("HELLO role=control")
        assert f["robot"] == "ur5"
        arm = f["arms"].split(",")[0]
        await c.ok(f"JOG arm={arm} axis=+z ttl=0.2")
        proc.send_signal(signal.SIGTERM)
        await asyncio.wait_for(c.eof.wait(), 10)
        assert "* SHUTDOWN" in c.events
        rest = await asyncio.wait_for(proc.stdout.read(), 20)
        assert b"shutting down" in rest
        assert await asyncio.wait_for(proc.wait(), 20) == 0
        await c.close()
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
