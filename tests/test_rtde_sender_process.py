"""The 500 Hz servoJ sender in a process of its own (issue 18): against ``lfdia ur-sim`` with the real ur_rtde client.

A joint ramp played by the sender process while the Diagram reads the measured state it publishes; the parent
ended by SIGTERM (the child's servoStop, logged by the stand-in) and killed by SIGKILL (the child notices and
stops the arm); a Diagram that stalls longer than the buffer while holding its process's GIL (the playback
pauses, the sender goes on sending the held target: its counters read within the stall, the stand-in's count of
the servoJ it received); a Diagram that stalls
longer than ``starve_s`` (the sender stops the arm). Timing is judged by the stand-in and the sender, never by
the wall clock of this process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rtde_control")

from tests.ur_sim_fixtures import sim_state, sim_targets, ur_sim, wait_until  # noqa: E402

#: the loop deadline and the controller clock widened for a loaded 2-core machine (their stops are tested in
#: test_hardware_station.py); the sender's buffer, starvation and tracking limits stay as given per test
WIDE = dict(deadline_s=1.0, stale_s=1.0, controller_watchdog_hz=2.0)

#: builds the station Diagram: a joint ramp of joint 0 (``ramp`` rad over ``ramp_s`` s from the stand-in's start
#: configuration), a GIL-holding stall of ``stall_s`` s at Diagram time ``stall_at``; logs the measured joints
DIAGRAM = textwrap.dedent('''
    import time
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
    from pydrake.systems.primitives import VectorLogSink
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig, station_session
    from lfdia_drake.diagrams.station import MakeStation
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from lfdia_drake.diagrams.joint_playback import station_on_joint_trajectory


    class Stall(LeafSystem):
        """Once, at ``at`` s of Diagram time: at least ``seconds`` in C calls that never give up the GIL
        (``sum`` over a range runs no bytecode, so the interpreter cannot switch threads; a thread sender would
        stand still meanwhile); ``held_s`` is how long it took, ``before`` / ``after`` the sender process's
        counters (its published state) read just before and after it with the GIL still held."""

        def __init__(self, at, seconds, session):
            super().__init__()
            self.at, self.seconds, self.done, self.held_s = at, seconds, False, 0.0
            self.session, self.before, self.after = session, None, None
            begin = time.perf_counter()
            sum(range(2_000_000))
            self.n = int(2_000_000 * seconds / max(time.perf_counter() - begin, 1e-6))
            self.DeclarePeriodicPublishEvent(0.01, 0.0, self._tick)

        def _tick(self, context):
            if not self.done and context.get_time() >= self.at:
                self.done = True
                sender = self.session.sender
                self.before = sender.counters() if hasattr(sender, "counters") else None
                begin = time.perf_counter()
                while time.perf_counter() - begin < self.seconds:  # calibrated on a machine as loaded as now or not:
                    sum(range(self.n))                              # one or a few such calls, each GIL-held
                self.held_s = time.perf_counter() - begin
                self.after = sender.counters() if hasattr(sender, "counters") else None
            return EventStatus.Succeeded()


    def build(host, config, *, ramp=0.2, ramp_s=2.0, hold_s=0.5, stall_at=None, stall_s=0.0):
        scenario = load_builtin_scenario("pick_place_example")
        station = MakeStation(scenario, hardware=True, robot_ip=host, rtde_config=RtdeStationConfig(**config))
        session = station_session(station)
        q0 = np.array(session.link.receive.getActualQ())
        t = np.array([0.0, ramp_s, ramp_s + hold_s])
        knots = np.stack([q0, q0 + np.r_[ramp, np.zeros(5)], q0 + np.r_[ramp, np.zeros(5)]], axis=1)
        b = DiagramBuilder()
        st = station_on_joint_trajectory(b, station, t, knots, scenario.initial_gripper_opening)
        log = b.AddSystem(VectorLogSink(6, 0.01))
        b.Connect(st.GetOutputPort("ur5e.position_measured"), log.get_input_port())
        sent = b.AddSystem(VectorLogSink(6, 0.01))
        b.Connect(st.GetOutputPort("ur5e.position_sent"), sent.get_input_port())
        log.sent = sent
        log.stall = b.AddSystem(Stall(stall_at, stall_s, session)) if stall_at is not None else None
        sim = Simulator(b.Build())
        session.move_to_start(q0, verification={"passed": True}, confirmed=True)
        sim.Initialize()
        return sim, session, log, q0, float(t[-1])
''')


def _build(host, config, **kw):
    scope = {}
    exec(compile(DIAGRAM, "<station diagram>", "exec"), scope)  # noqa: S102 - the test's own code, shared with
    return scope["build"](host, config, **kw)                     # the subprocess scripts below


def _run(host, config, **kw):
    from lfdia_drake.diagrams.hardware_loop import run_hardware

    sim, session, log, q0, until = _build(host, config, **kw)
    try:
        hw = run_hardware(sim, session, until=until)
    finally:
        session.close()
    _run.stall = log.stall
    return hw, log.FindLog(sim.get_context()), q0, log.sent.FindLog(sim.get_context())


@pytest.mark.timeout(240)
def test_the_sender_process_plays_a_ramp_and_the_diagram_reads_what_it_measured():
    with ur_sim() as host:
        hw, log, q0, sent = _run(host, dict(WIDE, control_period=0.01))
        state, targets = sim_state(host), sim_targets(host)
    assert hw.timing["sender"] == "process" and hw.stop_reason == "finished", hw.summary()
    # the sender process streamed the ramp to its end (0.2 rad on joint 0, the rest unmoved) as the Diagram
    # reads it back from the published state, and the stand-in received it as servoJ (11)
    q_sent = sent.data()
    assert q_sent[0, -1] - q0[0] == pytest.approx(0.2, abs=1e-3) and np.allclose(q_sent[1:, -1], q0[1:], atol=1e-6)
    assert 11 in targets["commands"] and targets["servoj_count"] > 100
    # the stand-in's arm moved along it (on a starved stand-in its plant lags: short of the end when stopped)
    q_end = np.array(state["q"])
    assert q_end[0] - q0[0] > 0.1 and np.allclose(q_end[1:], q0[1:], atol=5e-3)
    # what the Diagram read came from the sender process and is the arm's: the measured joints it logged start
    # at rest, rise, never go back, never lead the command sent at the same step (a ramp from rest), lag it
    # somewhere (not a copy of it) and never pass where the stand-in's plant ended
    q = log.data()
    assert np.allclose(q[:, 0], q0, atol=1e-3) and np.all(np.diff(q[0]) > -1e-3) and q[0, -1] - q0[0] > 0.05
    lag = q_sent[0] - q[0]
    assert lag.min() > -2e-3 and lag.max() > 1e-3 and q[0, -1] <= q_end[0] + 2e-3
    # the events say: the watchdog set, servoJ streamed, then the client's servoStop before the script stopped
    events = [e for _, e in state["events"]]
    stop = next(i for i, e in enumerate(events) if e.startswith("servoStop"))
    assert stop < next(i for i, e in enumerate(events) if "stopScript" in e)
    assert hw.sent > 0 and len(hw.tick_cost_s) == hw.sent


@pytest.mark.timeout(240)
def test_a_diagram_stall_longer_than_the_buffer_pauses_the_playback_without_a_gap_at_the_controller():
    """About 0.6 s with the Diagram process's GIL held against a 40 ms buffer: the sender process keeps sending
    the newest target (the playback pauses), and every send reaches the controller.

    Counted, not timed (how long the scheduler lets the sender run within the stall is the load's business,
    docs/testing.md): while the GIL was held the sender process read the controller and sent, those sends
    were holds of the paused playback (from an empty buffer, once the 40 ms buffer ran out), and the
    stand-in counted as many servoJ as the sender says it sent. A sender that stood still in the stall (a
    thread of the Diagram's process) would have sent nothing then."""
    with ur_sim() as host:
        hw, _, q0, sent = _run(host, dict(WIDE, control_period=0.01, buffer_delay_s=0.04, starve_s=5.0),
                               stall_at=1.0, stall_s=0.6)
        targets = sim_targets(host)
    stall = _run.stall
    held, before, after = stall.held_s, stall.before, stall.after
    assert hw.stop_reason == "finished", hw.summary()
    assert held > 0.2, held  # the stall happened, longer than the buffer many times over
    assert hw.paused_s >= 0.5 * held and hw.starved_ticks > 0  # the sender's own account: it paused for it
    during = {k: after[k] - before[k] for k in before}
    # within the stall the sender process went on: it read the controller (its clock moved on) and sent, and
    # all but the buffer's worth of those sends (40 ms at 2 ms, and the send under way) were holds
    assert during["stamp"] > 0.0 and during["sent"] > 0, (during, held)
    assert during["starved"] >= during["sent"] - (0.04 / 0.002 + 2), during
    # the controller's own count of what it received: every send of the run (none lost in the stall)
    assert targets["servoj_count"] == hw.sent, (targets, hw.sent)
    assert sent.data()[0, -1] - q0[0] == pytest.approx(0.2, abs=1e-3)  # the ramp still played to its end


@pytest.mark.timeout(240)
def test_a_diagram_silent_longer_than_starve_s_is_stopped_by_the_sender_process():
    with ur_sim() as host:
        hw, _, _, _ = _run(host, dict(WIDE, control_period=0.01, starve_s=0.3), stall_at=0.5, stall_s=3.0)
        assert wait_until(lambda: any(e.startswith("servoStop") for _, e in sim_state(host)["events"]), 10.0)
    assert hw.stop_reason == "loop missed its deadline (watchdog)" and "no joint target" in hw.detail, hw.summary()


#: the parent of a sender process: prints its child's pid, then streams a ramp long enough to be interrupted
PARENT = DIAGRAM + textwrap.dedent('''
    import sys
    from lfdia_drake.cli import signals_as_interrupts
    from lfdia_drake.diagrams.hardware_loop import run_hardware
    from lfdia_drake.hardware.servo_process import sender_process_of

    if __name__ == "__main__":  # the sender process is spawned: it imports this script, which must not run again
        host = sys.argv[1]
        sim, session, log, q0, until = build(host, dict(deadline_s=1.0, stale_s=1.0, controller_watchdog_hz=2.0,
                                                        control_period=0.01), ramp=1.0, ramp_s=60.0)
        print("child", sender_process_of(session.link).process.pid, flush=True)
        with signals_as_interrupts():
            try:
                hw = run_hardware(sim, session, until=until)
            finally:
                session.close()
        print("stopped", hw.stop_reason, hw.detail, flush=True)
        sys.exit(143 if hw.interrupt is not None else 0)
''')


def _start_parent(host, tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    out = open(tmp_path / "parent.out", "w")
    proc = subprocess.Popen([sys.executable, str(script), host], stdout=out, stderr=subprocess.STDOUT,
                            cwd=Path(__file__).parents[1])
    moving = (lambda: proc.poll() is not None or max(abs(v) for v in sim_state(host)["qd"]) > 1e-3)
    assert wait_until(moving, 180.0, 0.2) and proc.poll() is None, (tmp_path / "parent.out").read_text()[-2000:]
    child = int(next(line.split()[1] for line in (tmp_path / "parent.out").read_text().splitlines()
                     if line.startswith("child ")))
    return proc, child


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped) is gone too
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.timeout(300)
def test_sigterm_to_the_parent_stops_the_arm_with_the_childs_servostop(tmp_path):
    with ur_sim() as host:
        proc, child = _start_parent(host, tmp_path)
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(60)
        finally:
            if proc.poll() is None:
                proc.kill()
        state = sim_state(host)
        assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 10.0)
    text = (tmp_path / "parent.out").read_text()
    assert code == 143 and "stopped interrupted SIGTERM" in text, text[-2000:]
    events = [e for _, e in state["events"]]
    stop = next(i for i, e in enumerate(events) if e.startswith("servoStop"))  # the child's stop, latched
    assert not any("watchdog:" in e for e in events[:stop])  # not the controller's own watchdog
    assert any("stopScript" in e for e in events[stop:])  # the script stopped after it, not before
    assert wait_until(lambda: _gone(child), 20.0)  # the child ended with its parent's session


@pytest.mark.timeout(300)
def test_a_parent_killed_by_sigkill_leaves_a_child_that_stops_the_arm(tmp_path):
    """No cleanup runs in the parent: the child sees its parent gone (its parent pid changes) and stops the arm."""
    with ur_sim() as host:
        proc, child = _start_parent(host, tmp_path)
        proc.kill()
        proc.wait(30)
        assert wait_until(lambda: any(e.startswith("servoStop") for _, e in sim_state(host)["events"]), 20.0), \
            sim_state(host)["events"]
        assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 10.0)
        assert wait_until(lambda: _gone(child), 20.0)
        events = [e for _, e in sim_state(host)["events"]]
    stop = next(i for i, e in enumerate(events) if e.startswith("servoStop"))
    assert not any("watchdog:" in e for e in events[:stop])  # the child's stop, not the controller's watchdog
