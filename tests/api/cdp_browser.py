"""Headless Debian Chromium driven over the DevTools protocol (websockets): load a page, take
screenshots, type into a text box and click a button with real input events."""

from __future__ import annotations

import base64
import itertools
import json
import re
import subprocess
import time
import urllib.request
from pathlib import Path
from typing import Any

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-gpu-sandbox", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]


class Browser:
    """One Chromium page; every call raises AssertionError when the browser does not answer."""

    def __init__(self, profile: Path, width: int = 800, height: int = 600, timeout: float = 120.0) -> None:
        assert CHROMIUM.exists(), "Debian's chromium is needed at /usr/bin/chromium (apt-get install chromium)"
        profile.mkdir(parents=True, exist_ok=True)
        self.log_path = profile.parent / f"{profile.name}-chromium.log"
        self._log = open(self.log_path, "w")  # a file, not a pipe: chromium must never block on a full pipe
        self.proc = subprocess.Popen(
            [str(CHROMIUM), *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
             "--remote-debugging-port=0", "about:blank"], stdout=subprocess.DEVNULL, stderr=self._log)
        try:
            self._attach(profile, width, height, timeout)
        except BaseException:
            self.close()
            raise

    def _attach(self, profile: Path, width: int, height: int, timeout: float) -> None:
        from websockets.sync.client import connect

        port = self._devtools_port(profile, timeout)
        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                    pages = [t for t in json.loads(r.read()) if t.get("type") == "page"]
                if pages:
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, "chromium's DevTools endpoint did not come up"
            time.sleep(0.5)
        self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=timeout)
        self.timeout = timeout
        self._ids = itertools.count(1)
        self.call("Page.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)

    def _devtools_port(self, profile: Path, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        marker = profile / "DevToolsActivePort"
        while not marker.exists():
            assert self.proc.poll() is None, f"chromium exited ({self.proc.returncode}): {self.log_path.read_text()[-800:]}"
            assert time.monotonic() < deadline, "chromium did not start its DevTools server"
            time.sleep(0.2)
        time.sleep(0.2)  # the file is written in two lines
        m = re.match(r"\d+", marker.read_text())
        assert m, "unreadable DevToolsActivePort"
        return int(m.group())

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        i = next(self._ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        deadline = time.monotonic() + self.timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(deadline - time.monotonic(), 0.1)))
            if msg.get("id") == i:
                assert "error" not in msg, f"{method}: {msg['error']}"
                return msg.get("result", {})

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, js: str) -> Any:
        r = self.call("Runtime.evaluate", expression=js, returnByValue=True, awaitPromise=True)
        assert "exceptionDetails" not in r, r["exceptionDetails"]
        return r["result"].get("value")

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))
        return path

    def click(self, x: float, y: float) -> None:
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def centre_of(self, js_element: str) -> tuple[float, float] | None:
        """Centre (CSS px) of the element the JS expression finds, or None."""
        box = self.evaluate(f"(() => {{ const e = {js_element}; if (!e) return null; "
                            "const r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        return None if box is None else (float(box[0]), float(box[1]))

    def type_into(self, js_element: str, text: str) -> None:
        """Click the element, select its text and type ``text`` over it (real key events)."""
        centre = self.centre_of(js_element)
        assert centre is not None, f"no element for {js_element}"
        self.click(*centre)
        self.evaluate(f"{js_element}.select()")
        self.call("Input.insertText", text=text)

    def close(self) -> None:
        try:
            if hasattr(self, "ws"):
                self.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=20)
            self._log.close()
