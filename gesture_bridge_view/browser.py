"""A headless Chromium driven over the Chrome DevTools protocol: load the view, look at it.

For the browser test (``tests/test_view.py``), the screenshot in the README
(``python -m gesture_bridge_view.browser URL -o docs/view.png``) and the latency bench's
``--with-view`` (a real client receiving every update). Debian's ``chromium`` package;
nothing is downloaded. The DevTools connection is the ``websockets`` library's client
(viser depends on it), the protocol is JSON messages with ids.

Chromium runs with its own throw-away profile, no sandbox (containers), no GPU (WebGL on
SwiftShader, the software rasterizer), and every background service off, so it makes no
connection of its own.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser",
                       "/usr/bin/google-chrome")
"""Where Debian (and the others) put the browser."""

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
         "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-extensions",
         "--disable-default-apps", "--mute-audio", "--remote-debugging-port=0")


class BrowserError(RuntimeError):
    """Chromium could not be started, or the page did not do what was awaited (says what)."""


def find_chromium() -> str | None:
    """The Chromium executable, or None where there is none."""
    for path in CHROMIUM_CANDIDATES:
        if Path(path).is_file():
            return path
    return shutil.which("chromium")


class HeadlessChromium:
    """One headless Chromium with one page, over CDP. Use ``async with``."""

    def __init__(self, *, width: int = 1024, height: int = 768,
                 executable: str | None = None, timeout: float = 180.0) -> None:
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("no Chromium found (tried " + ", ".join(CHROMIUM_CANDIDATES)
                               + "); on Debian: apt-get install -y chromium")
        self.width, self.height, self.timeout = width, height, timeout
        self._profile: tempfile.TemporaryDirectory | None = None
        self._proc: subprocess.Popen | None = None
        self._ws: Any = None
        self._ids = itertools.count(1)
        self._pending: dict[int, asyncio.Future] = {}
        self._events: list[dict] = []
        self._reader: asyncio.Task | None = None
        self._session: str | None = None

    async def __aenter__(self) -> HeadlessChromium:
        try:
            await self.start()
        except BaseException:
            await self.close()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def start(self) -> None:
        from websockets.asyncio.client import connect

        self._profile = tempfile.TemporaryDirectory(prefix="gb-chromium-",
                                                    ignore_cleanup_errors=True)
        profile = Path(self._profile.name)
        self._proc = subprocess.Popen(
            [self.executable, *FLAGS, f"--user-data-dir={profile}",
             f"--window-size={self.width},{self.height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout
        while not port_file.is_file() or len(port_file.read_text().splitlines()) < 2:
            if self._proc.poll() is not None:
                raise BrowserError(f"{self.executable} exited with {self._proc.returncode} "
                                   "before it opened its DevTools port")
            if time.monotonic() > deadline:
                raise BrowserError(f"{self.executable}: no DevTools port within "
                                   f"{self.timeout:g} s")
            await asyncio.sleep(0.05)
        port, path = port_file.read_text().splitlines()[:2]
        self._ws = await connect(f"ws://127.0.0.1:{port}{path}", max_size=64 * 2**20,
                                 ping_interval=None)
        self._reader = asyncio.create_task(self._read(), name="cdp-reader")
        target = await self.send("Target.createTarget", url="about:blank")
        attached = await self.send("Target.attachToTarget", targetId=target["targetId"],
                                   flatten=True)
        self._session = attached["sessionId"]
        await self.send("Page.enable")
        await self.send("Runtime.enable")
        await self.send("Emulation.setDeviceMetricsOverride", width=self.width,
                        height=self.height, deviceScaleFactor=1, mobile=False)

    async def close(self) -> None:
        if self._ws is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.send("Browser.close", session=False), 5.0)
            with contextlib.suppress(Exception):
                await self._ws.close()
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._reader
        if self._proc is not None:
            try:
                self._proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=5.0)
        if self._profile is not None:
            self._profile.cleanup()

    async def _read(self) -> None:
        async for raw in self._ws:
            msg = json.loads(raw)
            fut = self._pending.pop(msg.get("id", -1), None)
            if fut is None:
                if len(self._events) < 1000:
                    self._events.append(msg)
                continue
            if fut.done():
                continue
            if "error" in msg:
                fut.set_exception(BrowserError(f"CDP: {msg['error'].get('message')}"))
            else:
                fut.set_result(msg.get("result", {}))

    async def send(self, method: str, *, session: bool = True, **params: Any) -> dict:
        """One CDP command (to the page's session unless ``session=False``); its result."""
        msg_id = next(self._ids)
        msg: dict[str, Any] = {"id": msg_id, "method": method, "params": params}
        if session and self._session is not None:
            msg["sessionId"] = self._session
        fut = asyncio.get_running_loop().create_future()
        self._pending[msg_id] = fut
        await self._ws.send(json.dumps(msg))
        try:
            return await asyncio.wait_for(fut, self.timeout)
        except TimeoutError:
            self._pending.pop(msg_id, None)
            raise BrowserError(f"CDP {method}: no answer within {self.timeout:g} s") from None

    async def goto(self, url: str) -> None:
        await self.send("Page.navigate", url=url)

    async def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (awaited if a promise)."""
        result = await self.send("Runtime.evaluate", expression=expression,
                                 returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise BrowserError(f"{expression[:60]!r} threw: "
                               f"{result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    async def wait_for(self, expression: str, timeout: float = 60.0) -> Any:
        """Poll a JavaScript expression until it is truthy; its value."""
        deadline = time.monotonic() + timeout
        while True:
            with contextlib.suppress(BrowserError):
                value = await self.evaluate(expression)
                if value:
                    return value
            if time.monotonic() > deadline:
                raise BrowserError(f"the page never made {expression!r} true "
                                   f"within {timeout:g} s")
            await asyncio.sleep(0.2)

    async def screenshot(self) -> bytes:
        """The page as PNG bytes."""
        result = await self.send("Page.captureScreenshot", format="png", optimizeForSpeed=True)
        return base64.b64decode(result["data"])


async def _shoot(url: str, out: str, settle: float, width: int, height: int) -> None:
    async with HeadlessChromium(width=width, height=height) as browser:
        await browser.goto(url)
        await browser.wait_for("document.querySelector('canvas') !== null")
        await asyncio.sleep(settle)
        Path(out).write_bytes(await browser.screenshot())


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Screenshot a page (the view) in headless "
                                             "Chromium, e.g. docs/view.png.")
    ap.add_argument("url", help="e.g. http://127.0.0.1:8080/")
    ap.add_argument("-o", "--output", required=True, metavar="FILE.png")
    ap.add_argument("--settle", type=float, default=8.0,
                    help="seconds to let the scene arrive and render (default 8)")
    ap.add_argument("--size", default="1280x800", metavar="WxH")
    a = ap.parse_args(argv)
    w, _, h = a.size.partition("x")
    try:
        asyncio.run(_shoot(a.url, a.output, a.settle, int(w), int(h)))
    except (BrowserError, OSError, ValueError) as e:
        print(f"screenshot: {e}")
        return 1
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
