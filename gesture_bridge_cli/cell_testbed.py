"""A test bed of hosts for the cell: one Linux network namespace per robot, joined by veth links.

Where the machine allows it (root, ``ip netns``), :class:`NetnsCell` builds ``n`` hosts,
each a network namespace with its own loopback and one interface ``eth0``
(``10.X.Y.k/24``), all cabled by veth pairs to a bridge that lives in a namespace of its
own (the *switch*): nothing is added to the machine's own namespace, so the cell's
traffic stays inside the bed. A process started with :meth:`NetnsCell.command` runs on
host ``k``; a decoder there listens on that host's 127.0.0.1, its agent reaches the
other agents only across the switch, so the fabric really crosses hosts.
:meth:`NetnsCell.partition` takes a host's cable down (``ip link set eth0 down`` on that
host) and :meth:`NetnsCell.heal` puts it back. :meth:`NetnsCell.close` deletes every
namespace (their interfaces go with them); it runs at exit too, so a crashed test
leaves nothing behind. Names carry the process id and a random tag, so parallel runs
do not collide.

:func:`namespaces_unavailable` says why the bed cannot be built here (None: it can);
callers fall back to loopback and say so.
"""

from __future__ import annotations

import atexit
import os
import secrets
import shutil
import subprocess
from collections.abc import Sequence

__all__ = ["NetnsCell", "namespaces_unavailable"]


def _run(*argv: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, check=check, timeout=20)


def namespaces_unavailable() -> str | None:
    """Why network namespaces cannot be used here, or None when they can."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"gbprobe{os.getpid()}{secrets.token_hex(2)}"
    try:
        r = _run("ip", "netns", "add", probe, check=False)
        if r.returncode != 0:
            return f"ip netns add failed: {r.stderr.strip() or r.returncode}"
        r = _run("ip", "-n", probe, "link", "add", "p0", "type", "veth", "peer", "name", "p1",
                 check=False)
        if r.returncode != 0:
            return f"veth links are not available: {r.stderr.strip() or r.returncode}"
        return None
    finally:
        _run("ip", "netns", "del", probe, check=False)


class NetnsCell:
    """``n`` namespaced hosts on one switch (see the module docstring)."""

    def __init__(self, n: int) -> None:
        if not 1 <= n <= 50:
            raise ValueError(f"a test bed of 1-50 hosts, got {n}")
        self.n = n
        tag = f"{os.getpid() % 10000:04d}{secrets.token_hex(2)}"
        self.tag = tag
        self.switch = f"gbsw{tag}"
        self.hosts = [f"gbh{tag}-{k}" for k in range(1, n + 1)]
        b = secrets.randbelow(250) + 1
        self._subnet = f"10.{200 + secrets.randbelow(50)}.{b}"
        self._made: list[str] = []
        self._closed = False

    def ip(self, k: int) -> str:
        """Host ``k``'s address (1-based)."""
        return f"{self._subnet}.{k}"

    def namespace(self, k: int) -> str:
        return self.hosts[k - 1]

    def open(self) -> NetnsCell:
        atexit.register(self.close)
        try:
            _run("ip", "netns", "add", self.switch)
            self._made.append(self.switch)
            _run("ip", "-n", self.switch, "link", "add", "br0", "type", "bridge")
            _run("ip", "-n", self.switch, "link", "set", "br0", "up")
            for k, ns in enumerate(self.hosts, 1):
                _run("ip", "netns", "add", ns)
                self._made.append(ns)
                _run("ip", "-n", ns, "link", "set", "lo", "up")
                _run("ip", "-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name",
                     f"port{k}", "netns", self.switch)
                _run("ip", "-n", self.switch, "link", "set", f"port{k}", "master", "br0")
                _run("ip", "-n", self.switch, "link", "set", f"port{k}", "up")
                _run("ip", "-n", ns, "addr", "add", f"{self.ip(k)}/24", "dev", "eth0")
                _run("ip", "-n", ns, "link", "set", "eth0", "up")
        except BaseException:
            self.close()
            raise
        return self

    def command(self, k: int, argv: Sequence[str]) -> list[str]:
        """``argv`` to run on host ``k``."""
        return ["ip", "netns", "exec", self.namespace(k), *argv]

    def partition(self, k: int) -> None:
        """Cut host ``k`` off the switch (its cable down)."""
        _run("ip", "-n", self.namespace(k), "link", "set", "eth0", "down")

    def heal(self, k: int) -> None:
        _run("ip", "-n", self.namespace(k), "link", "set", "eth0", "up")

    def close(self) -> None:
        """Delete every namespace of the bed (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for ns in reversed(self._made):
            _run("ip", "netns", "del", ns, check=False)
        self._made.clear()

    def __enter__(self) -> NetnsCell:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()
