"""The GUI's front (issue 20): only the operator's page presses the operator's controls.

Real websocket clients (websocket-client) against a real Meshcat behind a
real front, each test on its own loopback address. A refused upgrade is an
HTTP 403 and one logged line; a click counts only through the front with
the session's token and the front's own Origin; a message sent straight to
Meshcat's own port is counted by Meshcat (so it did arrive) and by nothing
the app reads.
"""

import logging
import math
import time

import msgpack
import numpy as np
import pytest
import websocket

from lfdia_drake.apps.gui.front import ControlRecords
from lfdia_drake.guidance.operator import Phase
from lfdia_drake.robot.scenario import load_builtin_scenario

from .gui_fixtures import FixedSource, HandMap, guarded_meshcat

FRONT_LOG = "lfdia_drake.apps.gui.front"


def make_app(controls, data_root):
    """An app whose panel shows Check (UNCHECKED): one counted click of Check makes it READY."""
    from lfdia_drake.apps.gui.app import GuiApp

    scenario = load_builtin_scenario("chapter3_wall")
    app = GuiApp(controls, scenario=scenario, hap_map=HandMap(scenario.task_space, lambda p, z: np.zeros(len(p), int)),
                 source=FixedSource([0.0, -0.5, 0.3], [0.0, 1.0, 0.0, 0.0]), data_root=data_root, show_scene=False,
                 background_updates=False)
    app.step()
    assert app.state.phase is Phase.UNCHECKED and "Check" in app.panel.labels()
    return app


def click(ws, label: str) -> None:
    ws.send_binary(msgpack.packb({"type": "button", "name": label}))


def slide(ws, label: str, value: float) -> None:
    ws.send_binary(msgpack.packb({"type": "slider", "name": label, "value": value}))


def wait_until(condition, what: str, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def ws_url(front, token=None) -> str:
    base = f"ws://{front.host}:{front.port}/"
    return base if token is None else f"{base}?token={token}"


@pytest.mark.parametrize("host, case", [("127.0.0.41", "foreign origin"), ("127.0.0.42", "no token"),
                                        ("127.0.0.43", "wrong token")])
def test_a_foreign_page_or_a_missing_or_wrong_token_is_refused_logged_and_clicks_nothing(host, case, tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger=FRONT_LOG)
    with guarded_meshcat(host) as (meshcat, front, controls):
        app = make_app(controls, tmp_path)
        own = f"http://{host}:{front.port}"
        url, origin = {"foreign origin": (ws_url(front, front.token), "http://evil.example"),
                       "no token": (ws_url(front), own),
                       "wrong token": (ws_url(front, front.token[:-1] + ("A" if front.token[-1] != "A" else "B")), own)}[case]
        with pytest.raises(websocket.WebSocketBadStatusException) as refused:
            websocket.create_connection(url, origin=origin, timeout=10)
        assert refused.value.status_code == 403
        wait_until(lambda: front.refused == 1, "the refusal was not counted")
        lines = [r.getMessage() for r in caplog.records if r.name == FRONT_LOG]
        assert len(lines) == 1 and "refused websocket" in lines[0] and host in lines[0], lines
        assert {"foreign origin": "'http://evil.example'", "no token": "no token",
                "wrong token": "wrong token"}[case] in lines[0]
        assert front.token not in lines[0]  # the log does not give the token away
        for _ in range(3):
            app.step()
        assert controls.GetButtonClicks("Check") == 0 and app.state.phase is Phase.UNCHECKED
        app.close()


def test_the_operators_page_clicks_exactly_once_and_moves_sliders(tmp_path):
    with guarded_meshcat("127.0.0.44") as (meshcat, front, controls):
        app = make_app(controls, tmp_path)
        ws = websocket.create_connection(front.url.replace("http://", "ws://"), origin=f"http://127.0.0.44:{front.port}",
                                         timeout=10)
        try:
            click(ws, "Check")
            slide(ws, "Task ID", 7.2)  # Meshcat's rule: rounded to the slider's step (1)
            wait_until(lambda: meshcat.GetButtonClicks("Check") == 1, "the click was not forwarded to Meshcat")
            wait_until(lambda: controls.GetSliderValue("Task ID") == 7.0, "the slider value was not recorded")
            time.sleep(0.3)  # nothing more arrives: one message, one click (the front records before it forwards)
            assert controls.GetButtonClicks("Check") == 1 and meshcat.GetButtonClicks("Check") == 1
            app.step()
            assert app.state.phase is Phase.READY and app.state.task_id == "7", app.state
        finally:
            ws.close()
        app.close()


def test_the_page_load_sets_a_strict_cookie_that_the_websocket_then_carries(tmp_path):
    import urllib.request

    with guarded_meshcat("127.0.0.45") as (meshcat, front, controls):
        controls.AddButton("Reproduce")
        with urllib.request.urlopen(front.url, timeout=10) as page:
            assert page.status == 200 and b"meshcat" in page.read().lower()
            cookie = page.headers["Set-Cookie"]
        parts = [p.strip().lower() for p in cookie.split(";")]
        assert parts[0] == f"{front.cookie}={front.token}".lower()
        assert "httponly" in parts and "samesite=strict" in parts
        ws = websocket.create_connection(ws_url(front), origin=f"http://127.0.0.45:{front.port}",
                                         cookie=f"{front.cookie}={front.token}", timeout=10)
        try:
            click(ws, "Reproduce")
            wait_until(lambda: controls.GetButtonClicks("Reproduce") == 1, "the cookie's websocket click was not counted")
        finally:
            ws.close()
        with pytest.raises(urllib.error.HTTPError) as no_token:  # the page itself needs the token too
            urllib.request.urlopen(f"http://127.0.0.45:{front.port}/", timeout=10)
        assert no_token.value.code == 403


def test_a_message_straight_to_meshcats_own_port_clicks_nothing_in_the_app(tmp_path):
    with guarded_meshcat("127.0.0.46") as (meshcat, front, controls):
        app = make_app(controls, tmp_path)
        series = controls.GetSliderValue("Series ID")
        ws = websocket.create_connection(meshcat.ws_url(), timeout=10)  # any local process can do this
        try:
            click(ws, "Check")
            slide(ws, "Series ID", 9.0)
            wait_until(lambda: meshcat.GetButtonClicks("Check") == 1 and meshcat.GetSliderValue("Series ID") == 9.0,
                       "Meshcat did not get the bare websocket's messages")
        finally:
            ws.close()
        for _ in range(3):
            app.step()
        assert controls.GetButtonClicks("Check") == 0 and controls.GetSliderValue("Series ID") == series
        assert app.state.phase is Phase.UNCHECKED and app.state.series_id == str(int(series))
        app.close()


def test_page_slider_values_follow_meshcats_own_rounding():
    """The front snaps a page's value as Drake's Meshcat does (compared with Meshcat's SetSliderValue)."""
    with guarded_meshcat("127.0.0.47") as (meshcat, front, controls):
        for lo, hi, step in ((0.0, 1.0, 0.1), (0.05, 1.0, 0.1), (-0.5, 0.5, 0.005), (1, 99, 1)):
            controls.AddSlider("s", lo, hi, step, lo)
            for v in (0.33, 5.0, -1.0, 0.77, 0.1234, 42.6):
                front.records.receive({"type": "slider", "name": "s", "value": v})
                assert controls.GetSliderValue("s") == meshcat.SetSliderValue("s", v)
            controls.DeleteSlider("s")


def test_records_ignore_what_is_not_a_control_message_of_a_known_control():
    records = ControlRecords()
    records.add_button("Go")
    records.add_slider("x", 0.0, 1.0, 0.1, 0.5)
    for junk in ([1, 2], "button", {"type": "button"}, {"type": "button", "name": "Other"},
                 {"type": "slider", "name": "x", "value": True}, {"type": "slider", "name": "x", "value": math.nan},
                 {"type": "slider", "name": "x", "value": "0.9"}, {"type": "gamepad", "name": "Go"},
                 {"type": "button", "name": ["Go"]}, {"type": "slider", "name": {"x": 1}, "value": 0.1}):
        assert not records.receive(junk)
    assert records.clicks("Go") == 0 and records.value("x") == 0.5 and records.received == 0
    records.add_button("Go")  # re-added (as the panel does): counted afresh, as Meshcat does
    assert records.receive({"type": "button", "name": "Go"}) and records.clicks("Go") == 1
    records.forget("Go")
    assert not records.receive({"type": "button", "name": "Go"})
    from lfdia_drake.apps.gui.front import GuiFront

    front = GuiFront("http://127.0.0.1:1", records=records)  # frames that are not msgpack maps: nothing recorded
    records.add_button("Go")
    for frame in (b"", b"\xc1", b"\x92\x01", msgpack.packb({"type": "button", "name": "Go"}) + b"x",
                  b"\xdd\xff\xff\xff\xff"):
        front._from_page(frame)
    assert records.clicks("Go") == 0
    front._from_page(msgpack.packb({"type": "button", "name": "Go"}))
    assert records.clicks("Go") == 1


def test_lfdia_gui_serves_the_token_url_and_logs_a_refused_page(tmp_path):
    """End to end: `lfdia gui` prints the front's URL; a foreign page is refused and the refusal is on stderr."""
    import re
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "chapter3_wall", "--host",
                             "127.0.0.48", "--port", "0", "--data", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "LfD-IA interface" not in line:
            assert time.monotonic() < deadline and proc.poll() is None, "lfdia gui did not start"
            line = proc.stdout.readline()
        url = re.search(r"http://127\.0\.0\.48:(\d+)/\?token=(\S+)", line)
        assert url, line
        with pytest.raises(websocket.WebSocketBadStatusException) as refused:
            websocket.create_connection(url.group(0).replace("http://", "ws://"), origin="http://evil.example", timeout=10)
        assert refused.value.status_code == 403
        ok = websocket.create_connection(url.group(0).replace("http://", "ws://"),
                                         origin=f"http://127.0.0.48:{url.group(1)}", timeout=10)
        assert ok.recv()  # the page's own websocket gets Meshcat's scene
        ok.close()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=90)
        err = proc.stderr.read()
        assert code == 130, err
        refusals = [x for x in err.splitlines() if "refused websocket" in x]
        assert len(refusals) == 1 and "http://evil.example" in refusals[0] and url.group(2) not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_a_page_retrying_is_refused_every_time_and_logged_once(tmp_path, caplog):
    """A tab left open from an earlier session reconnects every second: each try refused, one line for them."""
    caplog.set_level(logging.WARNING, logger=FRONT_LOG)
    with guarded_meshcat("127.0.0.49") as (meshcat, front, controls):
        for _ in range(5):
            with pytest.raises(websocket.WebSocketBadStatusException):
                websocket.create_connection(ws_url(front, "an-old-token"), origin=f"http://127.0.0.49:{front.port}",
                                            timeout=10)
        assert front.refused == 5
        lines = [r.getMessage() for r in caplog.records if r.name == FRONT_LOG]
        assert len(lines) == 1 and "wrong token" in lines[0], lines


EVIL_PAGE = """<html><body><script>
window.result = null;
const ws = new WebSocket(%s);
ws.onopen = () => { ws.send(new Uint8Array(%s)); window.result = 'open'; };
ws.onerror = () => { window.result = window.result || 'refused'; };
</script></body></html>"""


def test_another_site_in_the_browser_is_refused_even_with_the_token(tmp_path, caplog):
    """A real chromium on another origin (a page that even knows the token): the front refuses it by Origin."""
    import functools
    import http.server
    import json
    import threading

    from lfdia_drake.apps.gui.headless import HeadlessPage, find_chromium

    if find_chromium() is None:
        pytest.skip("needs chromium (.ci/run installs it)")
    caplog.set_level(logging.WARNING, logger=FRONT_LOG)
    with guarded_meshcat("127.0.0.50") as (meshcat, front, controls):
        app = make_app(controls, tmp_path)
        frame = list(msgpack.packb({"type": "button", "name": "Check"}))
        (tmp_path / "evil.html").write_text(EVIL_PAGE % (json.dumps(front.url.replace("http://", "ws://")), frame))
        handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
        handler.log_message = lambda *a: None
        evil = http.server.ThreadingHTTPServer(("127.0.0.51", 0), handler)
        threading.Thread(target=evil.serve_forever, daemon=True).start()
        try:
            with HeadlessPage(f"http://127.0.0.51:{evil.server_address[1]}/evil.html", timeout_s=60) as page:
                assert page.wait_for("window.result", timeout_s=30) == "refused"
        finally:
            evil.shutdown()
            evil.server_close()
        lines = [r.getMessage() for r in caplog.records if r.name == FRONT_LOG]
        assert len(lines) == 1 and f"'http://127.0.0.51:{evil.server_address[1]}'" in lines[0], lines
        app.step()
        assert controls.GetButtonClicks("Check") == 0 and app.state.phase is Phase.UNCHECKED
        app.close()


def test_lfdia_gui_refuses_a_wildcard_host_and_a_busy_port_before_any_work(tmp_path):
    import socket
    import subprocess
    import sys

    def gui(*extra):
        return subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "chapter3_wall",
                               "--duration", "1", "--data", str(tmp_path / "data"), *extra],
                              capture_output=True, text=True, timeout=120)

    wildcard = gui("--host", "0.0.0.0")  # the Origin check needs the address the browser opens
    assert wildcard.returncode == 2 and wildcard.stderr.count("\n") == 1 and "--host 0.0.0.0" in wildcard.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.53", 0))
        busy.listen()
        port = busy.getsockname()[1]
        taken = gui("--host", "127.0.0.53", "--port", str(port))
    assert taken.returncode == 3 and taken.stderr.count("\n") == 1, taken.stderr
    assert f"--host 127.0.0.53 --port {port}" in taken.stderr and "in use" in taken.stderr
    assert "LfD-IA interface" not in taken.stdout and not (tmp_path / "data").exists()
