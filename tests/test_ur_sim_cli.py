"""``lfdia ur-sim``: bad arguments refused clearly; prints its address; SIGTERM stops it cleanly."""

import signal
import subprocess
import sys

from lfdia_drake.cli import main
from tests.ur_sim_fixtures import _drain, _wait_for_line, dashboard, random_loopback


def test_refuses_a_non_loopback_host_and_an_unknown_scenario(capsys):
    assert main(["ur-sim", "--scenario", "pick_place_example", "--host", "10.1.2.3"]) == 2
    assert "--host '10.1.2.3'" in capsys.readouterr().err
    assert main(["ur-sim", "--scenario", "no_such_scenario", "--host", "127.0.0.1"]) == 2
    assert "neither a file nor a built-in scenario" in capsys.readouterr().err


def test_prints_its_address_serves_and_stops_on_sigterm():
    host = random_loopback()
    proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", "ur-sim", "--scenario", "pick_place_example",
                             "--host", host], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = _drain(proc.stdout)
    _drain(proc.stderr)
    try:
        line = _wait_for_line(lines, "listening on", 90.0)
        assert line is not None and host in line and "RTDE 30004" in line
        assert dashboard(host, "robotmode") == "Robotmode: RUNNING"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0 and _wait_for_line(lines, "stopped after", 5.0) is not None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def test_a_taken_port_is_refused_with_the_address(capsys):
    import socket

    host = random_loopback()
    with socket.socket() as s:
        s.bind((host, 29999))
        s.listen(1)
        assert main(["ur-sim", "--scenario", "pick_place_example", "--host", host]) == 2
    assert f"cannot listen on {host}:29999" in capsys.readouterr().err


def test_reproduce_backend_rtde_needs_an_address(capsys):
    assert main(["reproduce", "task.json", "--scenario", "pick_place_example", "--out", "x", "--backend", "rtde"]) == 2
    assert "--robot-ip" in capsys.readouterr().err


def test_ur_sim_workpiece_options_need_a_task(capsys):
    assert main(["ur-sim", "--scenario", "pick_place_example", "--workpiece", "0.5,-0.2,0.04,20"]) == 2
    assert "need --task" in capsys.readouterr().err


def test_reproduce_rtde_watchdog_options_are_checked(capsys):
    assert main(["reproduce", "task.json", "--scenario", "pick_place_example", "--out", "x", "--backend", "rtde",
                 "--robot-ip", "127.0.0.1", "--stale-s", "0"]) == 2
    assert "--stale-s 0.0 must be in (0.002, 5] s" in capsys.readouterr().err
