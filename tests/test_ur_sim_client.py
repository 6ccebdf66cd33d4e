"""The unmodified ur_rtde client against ``lfdia ur-sim`` on loopback (receive, control, IO, faults).

Tolerances are generous: the machine running the tests is shared; tight
timing figures are measured by benchmarks/bench_rtde_loop.py.
"""

import contextlib
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tests.ur_sim_fixtures import dashboard, sim_state, ur_sim, wait_until

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")
rtde_io = pytest.importorskip("rtde_io")


# -- each with a stand-in of its own: first, before the shared one below starts (a stand-in steps its plant at
# 500 Hz also while idle, about a third of a core on a loaded machine, and the module's lives until the module
# ends) ----------------------------------------------------------------------------------------------------------

_STREAMER = """
import sys, time, numpy as np, rtde_control, rtde_receive
host = sys.argv[1]
c = rtde_control.RTDEControlInterface(host, 500.0)
r = rtde_receive.RTDEReceiveInterface(host, 500.0)
q0 = np.array(r.getActualQ())
print("streaming", flush=True)
i = 0
while True:
    t0 = c.initPeriod()
    c.servoJ((q0 + np.array([0.8, 0, 0, 0, 0, 0]) * min(i * 0.002, 3.0) / 3.0).tolist(), 0.5, 0.5, 0.002, 0.1, 300)
    c.waitPeriod(t0)
    i += 1
"""


def test_client_dropped_mid_trajectory_stops_the_arm():
    """A client killed while streaming: the script connection drops, the program stops and the arm
    comes to rest within 0.5 s (controller stop at 10 rad/s^2 from ~0.27 rad/s takes 0.03 s + plant lag)."""
    with ur_sim() as h:
        proc = subprocess.Popen([sys.executable, "-c", _STREAMER, h], stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "streaming"
            assert wait_until(lambda: abs(sim_state(h)["qd"][0]) > 0.1, 5.0)
        finally:
            proc.kill()
            proc.wait(10)
        t_kill = time.perf_counter()
        assert wait_until(lambda: max(abs(v) for v in sim_state(h)["qd"]) < 1e-3, 3.0)
        assert time.perf_counter() - t_kill < 0.5 + 0.3  # plus polling and a loaded machine
        state = sim_state(h)
        assert not state["program_running"]
        assert any("closed" in text for _, text in state["events"])


def test_upper_range_registers_and_async_movej_progress():
    """ur_rtde with FLAG_UPPER_RANGE_REGISTERS (registers 24..47) and an asynchronous moveJ whose
    progress register reports running, then finished."""
    F = rtde_control.RTDEControlInterface
    with ur_sim() as h:
        c = F(h, 500.0, F.FLAGS_DEFAULT | F.FLAG_UPPER_RANGE_REGISTERS)
        r = rtde_receive.RTDEReceiveInterface(h, 125.0, [], False, True)
        try:
            q = np.array(r.getActualQ()) + 0.1
            assert c.moveJ(q.tolist(), 1.0, 2.0)
            assert wait_until(lambda: np.abs(np.array(r.getActualQ()) - q).max() < 5e-3, 1.0)
            assert c.moveJ((q - 0.1).tolist(), 1.0, 2.0, True)  # returns at once
            assert wait_until(lambda: c.getAsyncOperationProgressEx().isAsyncOperationRunning(), 0.5)
            assert wait_until(lambda: not c.getAsyncOperationProgressEx().isAsyncOperationRunning(), 3.0)
            assert wait_until(lambda: np.abs(np.array(r.getActualQ()) - (q - 0.1)).max() < 5e-3, 1.0)
        finally:
            c.disconnect()
            r.disconnect()


# -- against one shared stand-in ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def host():
    with ur_sim() as h:
        yield h


def _rates(r, seconds):
    stamps, last = [], None
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        ts = r.getTimestamp()
        if ts != last:
            stamps.append((time.perf_counter(), ts))
            last = ts
        time.sleep(0.0002)
    return np.array(stamps)


def test_actual_q_matches_the_simulated_plant(host):
    r = rtde_receive.RTDEReceiveInterface(host, 125.0)
    try:
        q_client = np.array(r.getActualQ())
        q_plant = np.array(sim_state(host)["q"])
        assert np.abs(q_client - q_plant).max() < 1e-6  # arm at rest: the same numbers
        assert r.getRobotMode() == 7 and r.getSafetyMode() == 1 and r.isConnected()
    finally:
        r.disconnect()


@pytest.mark.parametrize("frequency", [125.0, 500.0])
def test_recipes_deliver_at_the_requested_frequency(host, frequency):
    """Controller timestamps step by whole 2 ms cycles and follow the controller's clock; every package
    is a distinct cycle. The delivered rate and the clock against the wall are timing: they depend on
    the scheduler (a fresh 2-core CI machine delivered 312 of 500 packages a second), so
    benchmarks/bench_rtde_loop.py measures them; here only that packages keep coming."""
    r = rtde_receive.RTDEReceiveInterface(host, frequency, ["timestamp", "actual_q"])
    try:
        a = _rates(r, 1.5)
    finally:
        r.disconnect()
    cycles = np.diff(a[:, 1]) / 0.002
    assert np.all(cycles > 0.5) and np.all(np.abs(cycles - np.round(cycles)) < 1e-6)
    assert len(a) >= 10 and a[-1, 1] > a[0, 1]


@contextlib.contextmanager
def _running(control, host, frequency):
    """A running control program and a receive interface at ``frequency`` Hz, disconnected afterwards."""
    _ensure_running(control, host)
    r = rtde_receive.RTDEReceiveInterface(host, frequency)
    try:
        yield r
    finally:
        r.disconnect()


def _ensure_running(control, host):
    """Each control test starts from a running program, whatever an earlier (failed) test left."""
    if dashboard(host, "safetystatus") != "Safetystatus: NORMAL":
        dashboard(host, "unlock protective stop")
    if not control.isProgramRunning():
        assert control.reuploadScript() and wait_until(control.isProgramRunning, 5.0)


@pytest.fixture(scope="module")
def control(host):
    c = rtde_control.RTDEControlInterface(host, 500.0)
    yield c
    c.disconnect()


def test_movej_reaches_its_target(host, control):
    with _running(control, host, 125.0) as r:
        q0 = np.array(r.getActualQ())
        q1 = q0 + np.array([0.3, -0.2, 0.25, 0.1, -0.1, 0.2])
        t = r.getTimestamp()
        assert control.moveJ(q1.tolist(), 1.0, 2.0)
        elapsed = r.getTimestamp() - t  # on the controller's clock: load on the machine does not enter
        # closed form: trapezoid of 0.3 rad at 1 rad/s, 2 rad/s^2 -> 2 sqrt(0.3 / 2) = 0.775 s (+ the
        # command hand-shake, a few 2 ms cycles)
        assert elapsed == pytest.approx(0.775, abs=0.06)
        assert wait_until(lambda: np.abs(np.array(r.getActualQ()) - q1).max() < 2e-3, 1.0)
        assert np.abs(np.array(sim_state(host)["q"]) - q1).max() < 2e-3


def test_servoj_stream_tracks_a_joint_trajectory(host, control):
    """2 s of servoJ at 500 Hz (lookahead 0.1 s, gain 300): the plant follows a 0.1 rad, 0.5 Hz sine
    with the lag of a first-order follower of 0.1 s (A w tau = 0.031 rad)."""
    with _running(control, host, 500.0) as r:
        q0 = np.array(r.getActualQ())
        errors = []
        for i in range(1000):
            t0 = control.initPeriod()
            target = q0 + 0.1 * np.sin(np.pi * i * 0.002) * np.array([1, -1, 1, 1, -1, 1])
            assert control.servoJ(target.tolist(), 0.5, 0.5, 0.002, 0.1, 300)
            if i > 100:
                errors.append(np.abs(np.array(r.getActualQ()) - target).max())
            control.waitPeriod(t0)
        assert control.servoStop(4.0)
        # it tracks, with a real lag: the median within 1.5 A w tau; the maximum is load-dominated
        # (0.064 and 0.118 rad were seen at load averages of 6 to 7 on 2 cores)
        assert 0.005 < np.median(errors) < 0.047 and max(errors) < 0.2


def test_tool_digital_output_drives_the_simulated_gripper(host):
    io = rtde_io.RTDEIOInterface(host)
    try:
        assert io.setToolDigitalOut(0, True)
        assert wait_until(lambda: sim_state(host)["gripper_opening"] < 0.01, 3.0)
        assert sim_state(host)["digital_out"] & (1 << 16)
        assert io.setToolDigitalOut(0, False)
        assert wait_until(lambda: sim_state(host)["gripper_opening"] > 0.07, 3.0)
    finally:
        io.disconnect()


def test_dashboard_protective_stop_unlock_cycle(host, control):
    with _running(control, host, 125.0) as r:
        assert dashboard(host, "lfdia protective stop") == "protective stop"
        assert wait_until(lambda: r.getSafetyStatusBits() & (1 << 2), 1.0)
        assert wait_until(lambda: r.isProtectiveStopped() and not control.isProgramRunning(), 1.0)
        assert not control.moveJ(r.getActualQ(), 0.5, 0.5)  # refused while stopped
        assert dashboard(host, "unlock protective stop") == "Protective stop releasing"
        assert wait_until(lambda: r.getSafetyStatusBits() == 1, 1.0)
        assert control.reuploadScript() and wait_until(control.isProgramRunning, 5.0)
        assert control.moveJ(r.getActualQ(), 0.5, 0.5)


def test_movel_moves_the_tcp_on_a_line(host, control):
    """moveL 5 cm along base x: the reported TCP pose ends there and the path stays on the line (2 mm)."""
    with _running(control, host, 500.0) as r:
        p0 = np.array(r.getActualTCPPose())
        p1 = p0 + np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
        path = []
        done = threading.Event()

        def sample():
            while not done.is_set():
                path.append(r.getActualTCPPose()[:3])
                time.sleep(0.005)

        sampler = threading.Thread(target=sample)
        sampler.start()
        try:
            assert control.moveL(p1.tolist(), 0.1, 0.5)
        finally:
            done.set()
            sampler.join()
        assert wait_until(lambda: np.abs(np.array(r.getActualTCPPose())[:3] - p1[:3]).max() < 2e-3, 1.0)
        off_line = np.abs(np.array(path)[:, 1:] - p0[1:3]).max()
        assert off_line < 2e-3


def test_speedj_then_stopj(host, control):
    with _running(control, host, 500.0) as r:
        assert control.speedJ([0.2, 0, 0, 0, 0, 0], 1.0, 0.0)
        assert wait_until(lambda: abs(r.getActualQd()[0] - 0.2) < 0.02, 2.0)
        control.stopJ(2.0)
        assert wait_until(lambda: abs(r.getActualQd()[0]) < 1e-3, 2.0)


def test_controller_watchdog_stops_the_program_when_the_client_goes_quiet(host, control):
    _ensure_running(control, host)
    assert control.setWatchdog(5.0)  # 0.2 s: longer than a starved stand-in's catch-up (50 ms)
    for _ in range(30):
        assert control.kickWatchdog()
        time.sleep(0.01)
    assert control.isProgramRunning()
    t = time.perf_counter()
    assert wait_until(lambda: not control.isProgramRunning(), 2.0)  # 0.2 s without a kick
    assert time.perf_counter() - t > 0.15
    assert any("watchdog" in text for _, text in sim_state(host)["events"])
    assert control.reuploadScript() and wait_until(control.isProgramRunning, 5.0)


def test_collision_with_the_bench_is_a_protective_stop(host, control):
    with _running(control, host, 125.0) as r:
        q = np.array(r.getActualQ())
        q[1] = 0.6  # shoulder lift: the upper arm swings down through the bench top
        control.moveJ(q.tolist(), 1.0, 2.0)
        assert wait_until(r.isProtectiveStopped, 3.0)
        state = sim_state(host)
        assert any("collision" in text for _, text in state["events"])
        assert np.abs(np.array(state["q_ref"]) - np.array(state["q"])).max() < 0.01  # holds where it hit
        assert dashboard(host, "unlock protective stop") == "Protective stop releasing"
