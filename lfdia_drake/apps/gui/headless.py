"""Drive Debian's headless chromium over the Chrome DevTools protocol.

Used by the browser tests and the guidance benchmark: open the Meshcat
page, run JavaScript in it (press a control), take PNG screenshots, and
count the websocket frames the page receives. One websocket to the page's
DevTools target (``websocket-client``); no driver binary.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request

from lfdia_drake.common.errors import LfdiaError

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--no-default-browser-check", "--mute-audio")


class BrowserError(LfdiaError):
    """The headless browser could not be started or did not answer."""


def find_chromium() -> str | None:
    """Path of a chromium binary, or None."""
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name) if not os.path.isabs(name) else (name if os.access(name, os.X_OK) else None)
        if path:
            return path
    return None


def _free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class HeadlessPage:
    """One headless chromium with one page, controlled over CDP.

    Parameters
    ----------
    url : str
        Page to open.
    width, height : int
        Window size, px.
    timeout_s : float
        Bound on start-up and on every CDP call.
    """

    def __init__(self, url: str, *, width: int = 1024, height: int = 768, timeout_s: float = 30.0,
                 init_script: str | None = None):
        import websocket

        binary = find_chromium()
        if binary is None:
            raise BrowserError("no chromium found (Debian: apt-get install -y chromium)")
        self.timeout_s = timeout_s
        self._profile = tempfile.mkdtemp(prefix="lfdia-chromium-")
        port = _free_port()
        self._proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}", f"--remote-debugging-port={port}",
             "--remote-debugging-address=127.0.0.1", f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            ws_url = self._page_target(port)
            self._ws = websocket.create_connection(ws_url, timeout=timeout_s, suppress_origin=True)
        except BaseException:
            self.close()
            raise
        self._next_id = 0
        self.events: list[dict] = []
        self.call("Page.enable")
        self.call("Runtime.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        if init_script:
            self.call("Page.addScriptToEvaluateOnNewDocument", source=init_script)
        self.navigate(url)

    def _page_target(self, port: int) -> str:
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                raise BrowserError(f"chromium exited with code {self._proc.returncode}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    return pages[0]["webSocketDebuggerUrl"]
            except OSError:
                pass
            time.sleep(0.1)
        raise BrowserError(f"chromium did not open its DevTools port within {self.timeout_s} s")

    def call(self, method: str, **params):
        """Send one CDP command and return its result (events meanwhile are kept in ``events``)."""
        self._next_id += 1
        my_id = self._next_id
        self._ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            msg = json.loads(self._ws.recv())
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)
        raise BrowserError(f"{method}: no answer within {self.timeout_s} s")

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", url=url)
        self.wait_for("document.readyState === 'complete'")

    def evaluate(self, expression: str):
        """Value of a JavaScript expression in the page (awaits promises)."""
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"JavaScript error in {expression[:80]!r}: {r['exceptionDetails'].get('text')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, *, timeout_s: float | None = None, poll_s: float = 0.1):
        """Poll a JavaScript expression until it is truthy; returns its value."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise BrowserError(f"timed out waiting for {expression!r}")
            time.sleep(poll_s)

    def screenshot(self, path=None) -> bytes:
        """PNG of the viewport; also written to ``path`` if given."""
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            with open(path, "wb") as f:
                f.write(png)
        return png

    def click_control(self, label: str) -> None:
        """Press the Meshcat control (a dat.GUI button) whose label is ``label``."""
        ok = self.evaluate(
            "(() => { const li = Array.from(document.querySelectorAll('.dg li.function'))"
            f".find(li => li.textContent.trim() === {json.dumps(label)}); if (!li) return false; li.click(); return true; }})()")
        if not ok:
            raise BrowserError(f"no control labelled {label!r} in the page (controls: {self.control_labels()})")

    def control_labels(self) -> list:
        """Labels of the Meshcat buttons in the page, in order."""
        return self.evaluate("Array.from(document.querySelectorAll('.dg li.function'))"
                             ".map(li => li.textContent.trim())"
                             ".filter(t => !['save_scene', 'load_scene', 'save_image'].includes(t))")

    def set_slider(self, label: str, value: float) -> None:
        """Type ``value`` into the Meshcat slider labelled ``label``."""
        ok = self.evaluate(
            "(() => { const li = Array.from(document.querySelectorAll('.dg li.has-slider'))"
            f".find(li => li.querySelector('.property-name').textContent === {json.dumps(label)});"
            " if (!li) return false; const i = li.querySelector('input');"
            f" i.value = {json.dumps(str(value))}; i.dispatchEvent(new Event('change'));"
            " i.dispatchEvent(new Event('blur')); return true; })()")
        if not ok:
            raise BrowserError(f"no slider labelled {label!r} in the page")

    def close(self) -> None:
        ws = getattr(self, "_ws", None)
        if ws is not None:
            try:
                ws.close()
            except Exception:
                pass
            self._ws = None
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=5)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
