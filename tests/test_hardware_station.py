"""The UR RTDE hardware station against ``lfdia ur-sim``: ports, the verification gate, streaming, faults."""

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from lfdia_drake.common.errors import HardwareError
from lfdia_drake.diagrams.hardware_loop import run_hardware
from lfdia_drake.diagrams.hardware_station import RtdeStationConfig, station_session
from lfdia_drake.diagrams.station import STATION_PORTS, MakeStation
from lfdia_drake.robot.scenario import load_builtin_scenario
from tests.ur_sim_fixtures import dashboard, random_loopback, sim_state, sim_targets, ur_sim, wait_until

pytest.importorskip("rtde_control")
PASSED = {"passed": True}
#: watchdogs widened (defaults: 0.02 s deadline, 0.05 s stale clock, 10 Hz controller watchdog) so that a
#: loaded, shared test machine (load averages of 7 on 2 cores were seen; at 10, a 0.3 s stale clock stopped the
#: tool-trajectory run) does not trip them in the functional tests; the watchdog tests set tight values themselves
TOLERANT = {"deadline_s": 1.0, "stale_s": 1.0, "controller_watchdog_hz": 1.0}


@pytest.fixture(scope="module")
def scenario():
    return load_builtin_scenario("pick_place_example")


@pytest.fixture(scope="module")
def host():
    with ur_sim() as h:
        yield h


def _diagram(station, q_of_t, opening=0.1, extra=()):
    """station driven by a joint trajectory q_of_t: (times, (6, n) knots) and a constant opening;
    ``extra`` systems are added beside them."""
    b = DiagramBuilder()
    st = b.AddSystem(station)
    for system in extra:
        b.AddSystem(system)
    times, knots = q_of_t
    traj = PiecewisePolynomial.FirstOrderHold(times, knots)
    src = b.AddSystem(TrajectorySource(traj))
    b.Connect(src.get_output_port(), st.GetInputPort("ur5e.position"))
    g = b.AddSystem(ConstantVectorSource([opening]))
    b.Connect(g.get_output_port(), st.GetInputPort("gripper.command"))
    sim = Simulator(b.Build())
    sim.Initialize()
    return sim


@contextlib.contextmanager
def _session(scenario, host, **config):
    """Yields ``(station, session, q0)``: a hardware station on ``host`` (:func:`_connect`), its session
    and the arm's joints at the start; the session is closed afterwards."""
    station = _connect(scenario, host, **config)
    session = station_session(station)
    try:
        yield station, session, np.array(session.link.receive.getActualQ())
    finally:
        session.close()


def _connect(scenario, host, **config):
    """Hardware station on ``host`` with the :data:`TOLERANT` watchdogs unless given."""
    config.update({k: v for k, v in TOLERANT.items() if k not in config})
    return MakeStation(scenario, hardware=True, robot_ip=host, rtde_config=RtdeStationConfig(**config))


# -- without the module's shared stand-in: first, before it starts (a stand-in steps its plant at 500 Hz also
# while idle, about a third of a core on a loaded machine, and the module's lives until the module ends) ------


def test_targets_beyond_the_limits_are_never_sent(scenario):
    """A command past wrist 3's limit (2 pi) from 0.8 rad below it: the stand-in receives only
    in-limit targets (and raises no protective stop, which an out-of-limit target would)."""
    with ur_sim() as h:
        with _session(scenario, h, move_speed=3.0, move_acceleration=6.0) as (station, session, q0):
            q0[5] = 2 * np.pi - 0.8
            wild = q0.copy()
            wild[5] = 7.5
            sim = _diagram(station, ([0.0, 0.2], np.c_[q0, wild]))
            session.move_to_start(q0, verification=PASSED, confirmed=True)
            run = run_hardware(sim, session, until=1.2)
            summary = sim_targets(h)
            assert run.stop_reason == "finished" and run.clamped > 0 and summary["count"] >= run.sent
            assert summary["max_beyond_limits_rad"] == 0.0
            state = sim_state(h)
            assert not state["protective_stopped"] and state["q"][5] == pytest.approx(2 * np.pi, abs=0.02)


@contextlib.contextmanager
def _faulted_run(scenario, hook: str, **config):
    """A fresh stand-in; the station moves every joint +0.3 rad over 3 s and the dashboard line ``hook``
    is sent 0.5 s in. Yields ``(host, simulator, session, run)``."""
    with ur_sim() as h:
        with _faulted(scenario, h, hook, **config) as (sim, session, run):
            yield h, sim, session, run


@contextlib.contextmanager
def _faulted(scenario, host, hook: str, **config):
    """The run of :func:`_faulted_run` against the stand-in at ``host``: yields ``(simulator, session, run)``."""
    with _session(scenario, host, **config) as (station, session, q0):
        sim = _diagram(station, ([0.0, 3.0], np.c_[q0, q0 + 0.3]))
        session.move_to_start(q0, verification=PASSED, confirmed=True)
        threading.Timer(0.5, dashboard, args=(host, hook)).start()
        yield sim, session, run_hardware(sim, session, until=3.0)


def test_server_stall_trips_the_station_watchdog(scenario):
    """The stand-in stops for 2 s, 0.5 s in: the controller clock stands still > 0.6 s -> stop, during the stall.

    (A stale limit of 0.6 s, not the 50 ms default: a stand-in starved by a loaded machine stood still for
    over 50 ms on its own, and 0.3 s was not out of reach beside two CPU-bound processes; the stall, not the
    load, must trip it.)"""
    with _faulted_run(scenario, "lfdia stall 2.0", stale_s=0.6) as (_, _, _, run):
        assert run.stop_reason == "controller state stale (watchdog)", run.summary()
        assert 1.0 < run.duration_s < 3.0


def _settled_count(host) -> int:
    """The stand-in's count of received joint targets once it stopped changing (0.1 s apart, at most 2 s)."""
    last = sim_targets(host)["count"]
    for _ in range(20):
        time.sleep(0.1)
        now = sim_targets(host)["count"]
        if now == last:
            return now
        last = now
    return last


def test_protective_stop_mid_run_ends_the_run_and_nothing_more_is_sent(scenario):
    with _faulted_run(scenario, "lfdia protective stop") as (h, sim, session, run):
        assert run.stop_reason == "protective stop" and run.ticks * 0.002 < 2.0
        count = _settled_count(h)  # a command sent before the stop may still be on its way on a loaded machine
        sim.AdvanceTo(sim.get_context().get_time() + 0.2)  # the Diagram keeps running: nothing is sent
        time.sleep(0.1)
        assert sim_targets(h)["count"] == count and session.sent_count == run.sent


def _connection_loss_child(host: str) -> None:
    """The unplugged run in a child process; prints its stop reason and ticks as JSON."""
    with _faulted(load_builtin_scenario("pick_place_example"), host, "lfdia unplug 3") as (_, _, run):
        print(json.dumps({"stop_reason": run.stop_reason, "ticks": run.ticks}), flush=True)


def test_connection_loss_stops_with_the_reason():
    """The link goes down for 3 s: connections drop and reconnects are refused.

    ur_rtde 1.6.5's control interface then reconnects from its own receive
    thread while servoJ runs in ours, which sometimes crashes the client
    with a segmentation fault (a ur_rtde defect, docs/ur_rtde.md). So the
    client runs in a child process: either it reports a connection fault
    within 2 s, or it crashed; either way the arm must stop (the
    controller ends the program when its script connection drops).
    """
    with ur_sim() as h:
        child = subprocess.run([sys.executable, "-c", "from tests.test_hardware_station import "
                                f"_connection_loss_child as run; run({h!r})"],
                               capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1])
        if child.returncode != -signal.SIGSEGV:
            assert child.returncode == 0, child.stderr[-2000:]
            run = json.loads(child.stdout.strip().splitlines()[-1])
            assert run["stop_reason"] in ("connection lost", "control program stopped on the controller",
                                          "controller state stale (watchdog)")
            assert run["ticks"] * 0.002 < 2.0
        assert wait_until(lambda: max(abs(v) for v in sim_state(h)["qd"]) < 1e-3, 3.0)


def test_a_silent_peer_times_out_instead_of_hanging(scenario):
    """A server that accepts TCP on the RTDE port and never answers: a HardwareError within the timeout."""
    host = random_loopback()
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((host, 30004))
    server.listen(4)
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except socket.timeout:
                pass

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        start = time.perf_counter()
        with pytest.raises(HardwareError, match="no answer.*within 0.5 s"):
            _connect(scenario, host, connect_timeout_s=0.5)
        assert time.perf_counter() - start < 2.0 and accepted
        with pytest.raises(HardwareError, match="cannot connect"):
            _connect(scenario, random_loopback(), connect_timeout_s=0.5)  # nobody listens
    finally:
        stop.set()
        t.join(2)
        server.close()
        for c in accepted:
            c.close()


# -- against the module's shared stand-in --------------------------------------------------------------------


def test_ports_are_those_of_the_simulated_station_and_nothing_moves_unverified(scenario, host):
    with _session(scenario, host) as (station, session, q0):
        for name, (direction, size, _) in STATION_PORTS.items():
            port = station.GetInputPort(name) if direction == "input" else station.GetOutputPort(name)
            assert port.size() == size
        before = sim_targets(host)["count"]
        sim = _diagram(station, ([0.0, 1.0], np.c_[q0 + 0.5, q0 + 0.5]))
        sim.AdvanceTo(0.2)  # not armed: the driver reads, never sends
        out = station.GetOutputPort("ur5e.position_measured").Eval(
            station.GetMyContextFromRoot(sim.get_context()))
        assert np.allclose(out, q0, atol=1e-6)
        ctx = station.GetMyContextFromRoot(sim.get_context())
        status = station.GetOutputPort("ur5e.status").Eval(ctx)
        assert status.tolist() == [7, 1, 2]  # running, normal safety, control script playing
        from lfdia_drake.hardware.ur_outputs import pose_vector, ur5e_flange_pose
        tcp = station.GetOutputPort("ur5e.tcp_pose_measured").Eval(ctx)
        assert np.allclose(tcp, pose_vector(*ur5e_flange_pose(q0)), atol=1e-6)  # the stand-in's flange FK
        with pytest.raises(HardwareError, match="verification failed"):
            session.move_to_start(q0 + 0.1, verification={"passed": False, "reasons": "clearance"}, confirmed=True)
        with pytest.raises(HardwareError, match="operator"):
            session.move_to_start(q0 + 0.1, verification=PASSED, confirmed=False)
        assert sim_targets(host)["count"] == before and session.sent_count == 0


def test_streams_a_trajectory_and_ends_on_target(scenario, host):
    with _session(scenario, host) as (station, session, q0):
        q1 = q0 + np.array([0.15, -0.1, 0.1, 0.1, 0.1, -0.1])
        q2 = q1 + np.array([0.2, 0.1, -0.1, 0.0, 0.2, 0.2])
        sim = _diagram(station, ([0.0, 1.5], np.c_[q1, q2]), opening=0.0)
        session.move_to_start(q1, verification=PASSED, confirmed=True)
        run = run_hardware(sim, session, until=2.0)
        assert run.stop_reason == "finished" and run.sent == run.ticks > 900
        assert wait_until(lambda: np.abs(np.array(sim_state(host)["q"]) - q2).max() < 5e-3, 2.0)
        assert run.max_tracking_error_rad < 0.1
        assert wait_until(lambda: sim_state(host)["gripper_opening"] < 0.01, 2.0)  # opening 0 -> tool out 0 high


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two usable cores")
def test_on_a_core_of_its_own_the_loop_runs_there_and_ur_rtde_threads_elsewhere(scenario, host):
    cpu = max(os.sched_getaffinity(0))
    seen = {}

    def on_tick(k):
        if k == 100:  # mid-run: where this thread may run, and ur_rtde's threads (all but this one)
            me = threading.get_native_id()
            seen["loop"] = os.sched_getaffinity(0)
            seen["others"] = [os.sched_getaffinity(int(t)) for t in os.listdir("/proc/self/task") if int(t) != me]

    with _session(scenario, host) as (station, session, q0):
        before = os.sched_getaffinity(0)
        sim = _diagram(station, ([0.0, 0.5], np.c_[q0, q0 + 0.05]))
        session.move_to_start(q0, verification=PASSED, confirmed=True)
        run = run_hardware(sim, session, until=0.6, cpu=cpu, on_tick=on_tick)
        assert run.stop_reason == "finished" and run.sent == run.ticks == 300
        assert run.timing == {"period_s": 0.002, "spin_s": 0.002, "cpu": cpu, "realtime_priority": None,
                              "realtime_applied": False,  # a core of its own busy-waits the period
                              "command_latency_s": pytest.approx(0.1 + 0.002)}  # servoJ's lag and a cycle
        assert seen["loop"] == {cpu} and seen["others"] and all(cpu not in a for a in seen["others"])
        assert os.sched_getaffinity(0) == before


class _SlowOnce(LeafSystem):
    """A Diagram computation that takes 0.6 s once, at t = 0.4 s (far past the test's 0.25 s deadline, which no
    scheduler delay of a loaded machine reaches on its own)."""

    def __init__(self):
        super().__init__()
        self.DeclarePeriodicPublishEvent(0.002, 0.0, self._publish)

    def _publish(self, context):
        if abs(context.get_time() - 0.4) < 1e-9:
            time.sleep(0.6)


def test_a_missed_deadline_trips_the_loop_watchdog(scenario, host):
    with _session(scenario, host, deadline_s=0.25) as (station, session, q0):
        sim = _diagram(station, ([0.0, 2.0], np.c_[q0, q0]), extra=[_SlowOnce()])
        session.move_to_start(q0, verification=PASSED, confirmed=True)
        run = run_hardware(sim, session, until=2.0)
        assert run.stop_reason == "loop missed its deadline (watchdog)"
        assert run.ticks * 0.002 == pytest.approx(0.404, abs=0.01) and run.missed_ticks >= 1
        assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 2.0)


def test_emergency_stop_mid_run_ends_the_run_with_the_reason(scenario, host):
    from lfdia_drake.hardware.connection import probe_arm, stand_in_state

    ready = probe_arm(host)  # what `lfdia reproduce --backend rtde` checks before its simulation
    assert ready["robot_mode"] == "RUNNING" and ready["safety_status"] == "NORMAL" and ready["stand_in"]
    assert stand_in_state(host)["program_running"] in (True, False)  # the stand-in-only query answers
    try:
        with _session(scenario, host) as (station, session, q0):
            sim = _diagram(station, ([0.0, 3.0], np.c_[q0, q0 - 0.2]))
            session.move_to_start(q0, verification=PASSED, confirmed=True)
            threading.Timer(0.4, dashboard, args=(host, "lfdia emergency stop")).start()
            run = run_hardware(sim, session, until=3.0)
            assert run.stop_reason == "emergency stop" and run.ticks * 0.002 < 2.0
            assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 2.0)
            with pytest.raises(HardwareError, match="emergency stop before moveJ"):
                session.move_to_start(q0, verification=PASSED, confirmed=True)
            with pytest.raises(HardwareError, match="safety status 'ROBOT_EMERGENCY_STOP', not NORMAL"):
                probe_arm(host)
    finally:
        dashboard(host, "lfdia release emergency stop")


def test_run_on_rtde_plays_a_tool_trajectory_and_reports_tracking(scenario, host):
    """A 10 cm minimum-jerk line of the TCP in 2 s, gripper closing at 1.5 s, on the stand-in."""
    from lfdia_drake.common import rotations as rot
    from lfdia_drake.diagrams.hardware_reproduction import run_on_rtde
    from lfdia_drake.robot.collision import CollisionModel

    kin = CollisionModel(scenario).kinematics
    p0, q0 = rot.from_rigid_transform(kin.fk(np.asarray(scenario.initial_position), "tcp"))
    t = np.linspace(0.0, 2.0, 201)
    s = 10 * (t / 2) ** 3 - 15 * (t / 2) ** 4 + 6 * (t / 2) ** 5
    positions = p0 + np.outer(s, [0.10, 0.0, 0.0])
    quats = np.tile(q0, (len(t), 1))
    closed = np.where(t < 1.5, 0.0, 1.0)  # the source's gripper signal: 1 = closed
    with pytest.raises(HardwareError, match="verification failed"):
        run_on_rtde(t, positions, quats, scenario, robot_ip=host, verification={"passed": False},
                    confirmed=True, rtde_config=RtdeStationConfig(**TOLERANT))
    run, hw = run_on_rtde(t, positions, quats, scenario, robot_ip=host, verification=PASSED, confirmed=True,
                          gripper=closed, rtde_config=RtdeStationConfig(**TOLERANT))
    assert hw.stop_reason == "finished" and run.ik_ok
    # servoJ lags by about 0.1 s (lookahead 0.1 s, gain 300): ~1 cm at the 0.094 m/s peak speed. The median
    # error must stay within it; the maximum depends on the machine's load (a starved stand-in catches up in
    # jumps), so it is bounded loosely
    err = np.linalg.norm(run.tool_positions - run.commanded_positions, axis=1)
    assert np.median(err[run.t >= 0.1]) < 0.094 * 0.1 + 0.005
    dp, dq = run.tracking_error(skip_s=0.1)
    assert dp < 0.1 and dq < 0.1
    assert np.linalg.norm(run.tool_positions[-1] - positions[-1]) < 3e-3
    assert run.gripper_opening[-1] == 0.0 and run.gripper_opening[0] > 0.05


def test_a_terminating_signal_mid_run_stops_the_arm_with_servostop(scenario, host):
    """Any KeyboardInterrupt (here the CLI's Terminated for SIGTERM) ends the run: servoStop, then the reason."""
    from lfdia_drake.common.errors import Terminated

    def on_tick(k):
        if k == 200:
            raise Terminated(signal.SIGTERM)

    with _session(scenario, host) as (station, session, q0):
        sim = _diagram(station, ([0.0, 2.0], np.c_[q0, q0 + 0.3]))
        t_start = sim_state(host)["t"]  # the stand-in's clock: its events of this run come after
        session.move_to_start(q0, verification=PASSED, confirmed=True)
        run = run_hardware(sim, session, until=2.0, on_tick=on_tick)
        assert run.stop_reason == "interrupted" and run.detail == "SIGTERM" and run.ticks == 200
        assert isinstance(run.interrupt, Terminated) and run.interrupt.signum == signal.SIGTERM
        events = [text for t, text in sim_state(host)["events"] if t > t_start]
        assert any(text.startswith("servoStop at 4 rad/s^2") for text in events)  # the station's stop_deceleration
        assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 2.0)
