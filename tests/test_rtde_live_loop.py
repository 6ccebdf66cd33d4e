"""The learned task's closed loop live on the arm (issue 18): the same Diagram as the verified simulated run,
with the hardware station, a 100 Hz Diagram feeding the 500 Hz ServoSender, checked against the verified run.

Against ``lfdia ur-sim`` (the real ur_rtde client) simulating the dice: the example task ends with the dice in
the jig as the stand-in's plant says; a verified path that ends early is left by the arm (tube exit, a latched
servoStop); an arm that lags the command beyond the sender's limit is stopped (tracking error). Without a
controller: the sender's interpolation, clamp and starvation stop (a fake link), the monitor's tube and
clearance checks (a fake session), the polyline distance against closed forms.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from lfdia_drake.diagrams.hardware_monitor import VerifiedPathMonitor, polyline_distance, verified_tool_path
from lfdia_drake.hardware.safety import JointLimits, StopReason
from lfdia_drake.hardware.servo_sender import ServoSender


# -- without a controller ---------------------------------------------------------------------------------------


def test_polyline_distance_matches_closed_forms():
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert polyline_distance(np.array([0.5, 0.3, 0.4]), path) == pytest.approx(0.5)  # off the first segment
    assert polyline_distance(np.array([2.0, 0.5, 0.0]), path) == pytest.approx(1.0)  # beside the second
    assert polyline_distance(np.array([-3.0, 4.0, 0.0]), path) == pytest.approx(5.0)  # beyond the first end
    assert polyline_distance(np.array([1.0, 0.2, 0.0]), path) == pytest.approx(0.0, abs=1e-12)
    assert polyline_distance(np.array([0.0, 0.0, 2.0]), path[:1]) == pytest.approx(2.0)


class _FakeSession:
    def __init__(self):
        self.armed, self.stop_reason, self.stop_detail = True, None, ""
        self.command_lock = threading.RLock()

    def stop(self, reason, detail=""):
        if self.stop_reason is None:
            self.stop_reason, self.stop_detail, self.armed = reason, detail, False


class _Kin:
    """FK of a 'robot' whose tool sits at the first three joint values (m)."""

    def fk(self, q, frame):
        from pydrake.math import RigidTransform

        return RigidTransform(np.asarray(q[:3], float))


class _Clearance:
    """A wall at x = 1 m: clearance 1 - x of the 'tool' at q[:3], obstacle poses recorded."""

    def __init__(self):
        self.dynamic_objects, self.moved = ["box"], []

    def move_dynamic_object(self, name, p, q):
        self.moved.append((name, np.array(p)))

    def clearance(self, q):
        return 1.0 - q[0]


def _monitor_run(q, v, box_p, *, tube_m=0.02, margin_m=0.05, verified=None, goal=False):
    session = _FakeSession()
    path = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    model = _Clearance()
    mon = VerifiedPathMonitor(_Kin(), path, session, period=0.01, tube_m=tube_m, tracked=("box",),
                              verified_poses={"box": ([1.2, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])}, collision=model,
                              margin_m=margin_m, clearance_every=1, goal_names=("box",) if goal else (),
                              **({} if verified is None else {"verified_t": verified[0], "verified_q": verified[1]}))
    b = DiagramBuilder()
    m = b.AddSystem(mon)
    for port, value in (("position_measured", q), ("velocity_estimated", v), ("box_pose", [*box_p, 1, 0, 0, 0])):
        src = b.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        b.Connect(src.get_output_port(), m.GetInputPort(port))
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.05)
    return session, mon, model


def test_monitor_stops_on_a_tube_exit_only_while_nothing_moved():
    still = [1.2, 0.0, 0.0]
    session, mon, _ = _monitor_run([0.25, 0.015, 0.0, 0, 0, 0], np.zeros(6), still)
    assert session.stop_reason is None and mon.max_tube_m == pytest.approx(0.015)
    session, mon, _ = _monitor_run([0.25, 0.025, 0.0, 0, 0, 0], np.zeros(6), still)
    assert session.stop_reason is StopReason.TUBE_EXIT and "25.0 mm" in session.stop_detail
    # the box (an obstacle) moved: the tube no longer applies, the clearance of a stop decided now does. The
    # tool at x = 0.25 m at 0.5 m/s goes on for the 0.25 s reaction (0.125 m), then brakes at 4 m/s^2 over
    # v^2 / 2a = 0.03125 m: it would rest at x = 0.40625 m, 1 - 0.40625 m from the wall, above the margin
    session, mon, model = _monitor_run([0.25, 0.025, 0.0, 0, 0, 0], [0.5, 0, 0, 0, 0, 0], [1.0, 0.0, 0.0])
    assert session.stop_reason is None and mon.moved == ["box"] and mon.clearance_checks > 0
    assert mon.min_clearance_m == pytest.approx(1.0 - 0.40625) and model.moved[0][0] == "box"
    report = mon.report()
    assert report["deviated_from_verified_plan"] and report["prediction"] == "braking"
    assert report["moves"][0]["name"] == "box" and report["moves"][0]["distance_m"] == pytest.approx(0.2)
    assert report["tube_suspended_at_s"] is not None


def test_the_prediction_follows_the_verified_joint_motion_from_the_measured_joints():
    # the verified run moves joint 0 at 0.5 rad/s ('tool' x at 0.5 m/s); measured at rest at x = 0.1 m off it
    t = np.array([0.0, 10.0])
    q = np.zeros((2, 6))
    q[:, 0] = [0.15, 5.15]
    session, mon, _ = _monitor_run([0.25, 0.0, 0.0, 0, 0, 0], np.zeros(6), [1.0, 0.0, 0.0], verified=(t, q),
                                   goal=True)
    # a moved goal, no obstacle: the verified motion predicts. The last check at t = 0.04 s: x = 0.25 + 0.5 * 1 s = 0.75 m in a second, 0.25 m from the wall (the
    # measured velocity, zero, is not what predicts)
    assert session.stop_reason is None and mon.min_clearance_m == pytest.approx(0.25)
    q[:, 0] = [0.15, 8.15]  # 0.8 rad/s: 5 cm past the wall within the second
    session, mon, _ = _monitor_run([0.25, 0.0, 0.0, 0, 0, 0], np.zeros(6), [1.0, 0.0, 0.0], verified=(t, q),
                                   goal=True)
    assert session.stop_reason is StopReason.CLEARANCE


def test_a_moving_obstacles_travel_counts_against_it_not_against_the_bench():
    """The box comes at 1 m/s toward a tool at rest beside a bench 10 mm away: the box's 0.25 m of travel in
    the stop's 0.25 s is taken from the distance to the box (0.9 m), not from the bench's 10 mm."""
    from pydrake.systems.framework import LeafSystem

    class Box(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("pose", 7, lambda ctx, out: out.SetFromVector(
                [1.2 - 1.0 * ctx.get_time(), 0, 0, 1, 0, 0, 0]))

    class Model:
        dynamic_objects = ["box"]

        def __init__(self):
            self.box_x = 1.2

        def move_dynamic_object(self, name, p, q):
            self.box_x = float(p[0])

        def closest_pairs(self, q, max_distance=0.25):
            return [("tool", "dynamic::box", self.box_x - q[0]), ("tool", "bench", 0.01)]

        def clearance(self, q):
            return min(d for _, _, d in self.closest_pairs(q))

    session, model = _FakeSession(), Model()
    mon = _box_run(Box(), model, session, wall_per_check_s=0.01)  # a Diagram keeping real time
    assert session.stop_reason is None and mon.clearance_checks > 3
    assert mon.min_clearance_m == pytest.approx(0.01)  # the bench; the box is 0.85 - 0.25 m away at least


class _ScriptedWall:
    """A wall clock advancing ``step`` s at each reading (the monitor reads it once per clearance check)."""

    def __init__(self, step):
        self.step, self.now = step, 0.0

    def __call__(self):
        self.now += self.step
        return self.now


def _box_run(box, model, session, *, wall_per_check_s, margin_m=0.005, until=0.1):
    mon = VerifiedPathMonitor(_Kin(), np.array([[0.0, 0, 0], [0.5, 0, 0]]), session, period=0.01,
                              tracked=("box",), verified_poses={"box": ([1.2, 0, 0], [1.0, 0, 0, 0])},
                              collision=model, margin_m=margin_m, clearance_every=1, goal_names=(),
                              clock=_ScriptedWall(wall_per_check_s))
    b = DiagramBuilder()
    m, box = b.AddSystem(mon), b.AddSystem(box)
    b.Connect(box.get_output_port(), m.GetInputPort("box_pose"))
    for port, value in (("position_measured", [0.25, 0, 0, 0, 0, 0]), ("velocity_estimated", np.zeros(6))):
        b.Connect(b.AddSystem(ConstantVectorSource(np.asarray(value, float))).get_output_port(), m.GetInputPort(port))
    Simulator(b.Build()).AdvanceTo(until)
    return mon


def test_a_late_diagram_measures_a_moving_obstacle_on_the_wall_clock():
    """A Diagram at a fifth of real time (each 10 ms check interval takes 50 ms of wall clock; the playback
    pauses the rest) and a box coming at 0.5 m/s of real time: 2.5 m/s on the Diagram's clock, which would take
    2.5 * 0.25 = 0.625 m off its distance. On the wall clock it is 0.5 m/s over the 0.25 s stop plus the 40 ms
    the next check comes later than the Diagram's clock says: 0.145 m."""
    from pydrake.systems.framework import LeafSystem

    class Box(LeafSystem):  # 2.5 m/s of Diagram time = 0.5 m/s of the scripted wall clock
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("pose", 7, lambda ctx, out: out.SetFromVector(
                [1.2 - 2.5 * ctx.get_time(), 0, 0, 1, 0, 0, 0]))

    class Model:
        dynamic_objects = ["box"]

        def move_dynamic_object(self, name, p, q):
            self.box_x = float(p[0])

        def closest_pairs(self, q, max_distance=0.25):
            return [("tool", "dynamic::box", self.box_x - q[0])]

    session = _FakeSession()
    mon = _box_run(Box(), Model(), session, wall_per_check_s=0.05, margin_m=0.1)
    last = 0.01 * (mon.steps - 1)  # the Diagram time of the last check (one every 10 ms from t = 0)
    assert session.stop_reason is None and mon.clearance_checks > 3
    assert mon.min_clearance_m == pytest.approx((1.2 - 2.5 * last - 0.25) - 0.5 * (0.25 + 0.04))
    assert mon.report()["max_check_lag_s"] == pytest.approx(0.04)
    # the same run on the Diagram's clock (a wall clock as slow as it): the box's 0.625 m stop the arm
    session = _FakeSession()
    _box_run(Box(), Model(), session, wall_per_check_s=0.01, margin_m=0.1)
    assert session.stop_reason is StopReason.CLEARANCE and "box moved" in session.stop_detail


def test_monitor_stops_when_the_predicted_clearance_falls_below_the_margin():
    # tool at x = 0.25 m at 1.5 m/s: 0.375 m in the 0.25 s reaction, then 1.5^2 / 8 = 0.28125 m braking: at
    # rest at x = 0.90625 m, 0.09375 m from the wall, above the margin; at 2 m/s: 0.5 + 0.5 m, 0.25 m past it
    session, mon, _ = _monitor_run([0.25, 0.0, 0.0, 0, 0, 0], [1.5, 0, 0, 0, 0, 0], [1.0, 0.0, 0.0])
    assert session.stop_reason is None and mon.min_clearance_m == pytest.approx(0.09375)
    session, mon, _ = _monitor_run([0.25, 0.0, 0.0, 0, 0, 0], [2.0, 0, 0, 0, 0, 0], [1.0, 0.0, 0.0])
    assert session.stop_reason is StopReason.CLEARANCE and "box moved" in session.stop_detail
    assert "stopping now" in session.stop_detail and mon.min_clearance_m == pytest.approx(-0.25)


class _FakeReceive:
    def __init__(self, q):
        self.q, self.t0 = list(q), time.perf_counter()

    def getActualQ(self):
        return list(self.q)

    def getActualQd(self):
        return [0.0] * 6

    def getActualTCPPose(self):
        return [0.0] * 6

    def getActualTCPForce(self):
        return [0.0] * 6

    def getRuntimeState(self):
        return 2

    def getRobotMode(self):
        return 7

    def getSafetyStatusBits(self):
        return 1

    def getTimestamp(self):
        return round((time.perf_counter() - self.t0) / 0.002) * 0.002


class _FakeControl:
    def __init__(self, receive):
        self.sent, self.receive = [], receive

    def servoJ(self, q, v, a, t, lookahead, gain):
        self.sent.append(list(q))
        self.receive.q = list(q)  # a perfect arm
        return True

    def servoStop(self, a):
        return True


def _fake_session(q0):
    from lfdia_drake.diagrams.hardware_station import RtdeSession, RtdeStationConfig

    class Link:
        def __init__(self):
            self.receive = _FakeReceive(q0)
            self.control = _FakeControl(self.receive)

        def connected(self):
            return True

    config = RtdeStationConfig(deadline_s=5.0, stale_s=5.0, control_period=0.01)
    session = RtdeSession(Link(), config, None)
    session.armed = True
    return session


@pytest.mark.timeout(60)
def test_sender_plays_the_buffer_on_the_pushed_segments_within_the_speed_limit():
    q0 = np.zeros(6)
    session = _fake_session(q0)
    sender = ServoSender(session, delay=0.04, starve_s=10.0)
    sender.start(0.0, q0, 0.1)
    # a ramp of joint 0 at 1 rad/s (within pi rad/s), pushed 10 ms apart as the Diagram would
    for k in range(1, 31):
        while not sender.may_step_to(k * 0.01):
            time.sleep(0.001)
        sender.push(k * 0.01, np.r_[k * 0.01, np.zeros(5)], 0.1)
    sent = session.link.control.sent
    deadline = time.monotonic() + 30.0  # the sender holds the last target: it gets there, however loaded
    while not (sent and sent[-1][0] > 0.3 - 1e-9) and time.monotonic() < deadline:
        time.sleep(0.005)
    session.stop(StopReason.FINISHED)
    sender.join(5.0)
    sent = np.array(session.link.control.sent)
    assert len(sent) > 10 and np.all(sent[:, 1:] == 0.0), (session.stop_reason, session.stop_detail)
    # each send is on the ramp: from 0 to its end, plus the braking distance v^2 / (2 a) at 15 rad/s^2 from
    # 1 rad/s once the targets stop; no step exceeds the joint speed limit per tick
    assert np.all((sent[:, 0] >= -1e-12) & (sent[:, 0] <= 0.3 + 1.0 / 30.0 + np.pi * 0.002))
    assert sent[-1, 0] > 0.29, (session.stop_reason, session.stop_detail, len(sent), sender.stats.missed)
    assert np.max(np.abs(np.diff(sent[:, 0]))) <= np.pi * 0.002 + 1e-9
    assert len(sender._times) <= 10  # bounded: played targets are dropped


@pytest.mark.timeout(60)
def test_sender_stops_the_arm_when_the_diagram_sends_no_more_targets():
    session = _fake_session(np.zeros(6))
    sender = ServoSender(session, delay=0.02, starve_s=0.05)
    sender.start(0.0, np.zeros(6), 0.1)
    deadline = time.monotonic() + 30.0
    while session.stop_reason is None and time.monotonic() < deadline:
        time.sleep(0.01)
    sender.join(5.0)
    assert session.stop_reason is StopReason.LOOP_OVERRUN and "no joint target" in session.stop_detail
    assert sender.stats.starved > 0


def test_joint_limits_bound_a_tick_to_the_ur5e_speed():
    from lfdia_drake.hardware.safety import clamp_joint_command

    q, v, clamped = clamp_joint_command(np.full(6, 0.5), np.zeros(6), np.full(6, np.pi), 0.002, JointLimits())
    assert clamped and np.allclose(q, np.pi * 0.002)


def test_the_arm_run_gets_the_verified_runs_reference_link_repulsion_and_a_fresh_tracker(tmp_path, monkeypatch):
    """play_on_arm hands the live Diagram what the verified run had (--map's R* reference, --link-repulsion)
    and a tracker of its own (a system lives in one Diagram); a run that cannot start is written as such."""
    from lfdia_drake.apps import reproduce_job
    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.diagrams import hardware_reproduction
    from lfdia_drake.robot.scenario import load_builtin_scenario

    seen = {}

    def fake(plan, scenario, verified_run, **kw):
        seen.update(kw)
        raise HardwareError("no arm here")

    monkeypatch.setattr(hardware_reproduction, "run_closed_loop_on_rtde", fake)
    reference, links, made = object(), object(), []
    result = reproduce_job.Reproduction(report={"schema": {"name": "task-rollout-report", "version": 1},
                                                "verification": {"accepted": True}}, rollout=None, run=None,
                                        plan=None, reference=None,
                                        live={"reference": reference, "link_repulsion": links,
                                              "tracker": lambda: made.append(object()) or made[-1]})
    with pytest.raises(HardwareError):
        reproduce_job.play_on_arm(result, load_builtin_scenario("pick_place_example"), tmp_path,
                                  robot_ip="127.0.0.1", confirmed=True)
    assert seen["reference"] is reference and seen["link_repulsion"] is links
    assert len(made) == 1 and seen["tracker"] is made[0]
    assert '"stop_reason": "not started"' in (tmp_path / "report.json").read_text()


# -- against the stand-in -----------------------------------------------------------------------------------------

rtde = pytest.importorskip("rtde_control")

from lfdia_drake.apps.example_job import SCENARIO, verified_example  # noqa: E402
from lfdia_drake.diagrams.hardware_reproduction import run_closed_loop_on_rtde  # noqa: E402
from lfdia_drake.diagrams.hardware_station import RtdeStationConfig  # noqa: E402
from tests.ur_sim_fixtures import sim_state, ur_sim  # noqa: E402

#: functional runs on a loaded 2-core machine: the controller clock and the loop deadline widened (they are
#: tested in test_hardware_station.py), and the sender's starvation limit (tested in test_rtde_sender_process.py:
#: at a load of 20 the Diagram's process went 0.54 s without a step); the tracking limit stays at its default
TOLERANT = dict(deadline_s=1.0, stale_s=1.0, controller_watchdog_hz=1.0, buffer_delay_s=0.1, starve_s=3.0)


@pytest.fixture(scope="module")
def verified(tmp_path_factory):
    """The README's example task, reproduced and verified in the simulated closed loop; the stand-in's arguments."""
    ex = verified_example(tmp_path_factory.mktemp("verified"))
    assert ex.result.report["verification"]["accepted"]
    return ex.result, ex.scenario, ex.model, ex.stand_in, ex.relocation


@pytest.mark.timeout(600)  # the verified fixture: about 5 min of simulation at a load of 20
def test_the_verified_closed_loop_runs_live_and_the_dice_ends_in_the_jig(verified):
    res, scenario, model, stand_in, _ = verified
    with ur_sim(SCENARIO, extra=stand_in) as host:
        before = sim_state(host)["workpiece"]
        station_run, hw = run_closed_loop_on_rtde(res.plan, scenario, res.run, robot_ip=host,
                                                  verification={"passed": True}, confirmed=True,
                                                  kinematics=model.kinematics, collision=model,
                                                  rtde_config=RtdeStationConfig(**TOLERANT))
        after = sim_state(host)
    assert hw.stop_reason == "finished", (hw.summary(), after["events"])
    wp = after["workpiece"]
    assert [e["event"] for e in wp["grasp_events"]] == ["grasp", "release"] and not wp["grasped"]
    assert wp["workpiece_in_jig_error_m"] < 5e-3 and np.linalg.norm(np.array(wp["p"]) - before["p"]) > 0.25
    assert not after["protective_stopped"]
    # the live Diagram ran at the verified run's 10 ms period, as long as it, inside the 20 mm tube
    assert hw.timing["control_period_s"] == 0.01 and hw.diagram_step_s is not None
    assert len(hw.diagram_step_s) == pytest.approx((res.run.t[-1] + 0.5) / 0.01, abs=1)
    assert hw.monitor["max_distance_from_verified_path_m"] < 0.02 and not hw.monitor["deviated_from_verified_plan"]
    assert station_run.ik_ok and hw.sent > 0.9 * hw.ticks


def _early_ending(run, t_end: float):
    """The verified run with its joint path cut at ``t_end`` s (held there afterwards)."""
    q = run.q.copy()
    k = int(np.searchsorted(run.t, t_end))
    q[k:] = q[k]
    return dataclasses.replace(run, q=q), k


@pytest.mark.timeout(600)  # the verified fixture: about 5 min of simulation at a load of 20
def test_leaving_the_verified_tube_stops_the_arm_latched(verified):
    """The 'verified' path ends at t = 2 s while the task goes on: the arm leaves the 20 mm tube and is stopped."""
    res, scenario, model, stand_in, _ = verified
    cut, k = _early_ending(res.run, 2.0)
    path = verified_tool_path(model.kinematics, cut.q)
    # where the real task's tool goes 20 mm beyond the cut path: the earliest the stop may come
    tool = np.array([model.kinematics.fk(q, "tcp").translation() for q in res.run.q])
    leaves = next(i for i in range(k, len(tool)) if polyline_distance(tool[i], path) > 0.02)
    with ur_sim(SCENARIO, extra=stand_in) as host:
        _, hw = run_closed_loop_on_rtde(res.plan, scenario, cut, robot_ip=host, verification={"passed": True},
                                        confirmed=True, kinematics=model.kinematics,
                                        rtde_config=RtdeStationConfig(**TOLERANT))
        time.sleep(0.5)
        state = sim_state(host)
    assert hw.stop_reason == StopReason.TUBE_EXIT.value and "from the verified path" in hw.detail, hw.summary()
    t_stop = float(hw.detail.split("t = ")[1].split(" s")[0])
    assert t_stop >= res.run.t[leaves] - 0.2  # servoJ lags the command: never before the plan leaves the tube
    assert any("servoStop" in e[1] for e in state["events"])  # the client's stop, not the program ending
    assert max(abs(v) for v in state["qd"]) < 1e-3  # at rest


@pytest.mark.timeout(600)  # the verified fixture: about 5 min of simulation at a load of 20
def test_an_arm_lagging_the_command_is_stopped_by_the_sender(verified):
    res, scenario, model, stand_in, _ = verified
    config = RtdeStationConfig(**{**TOLERANT, "max_tracking_error_rad": 0.002})
    with ur_sim(SCENARIO, extra=stand_in) as host:
        _, hw = run_closed_loop_on_rtde(res.plan, scenario, res.run, robot_ip=host, verification={"passed": True},
                                        confirmed=True, kinematics=model.kinematics, rtde_config=config)
        time.sleep(0.5)
        state = sim_state(host)
    assert hw.stop_reason == StopReason.TRACKING_ERROR.value and "(limit 0.002 rad)" in hw.detail, hw.summary()
    assert any("servoStop" in e[1] for e in state["events"])
    assert hw.max_tracking_error_rad > 0.002 and hw.ticks * 0.002 < res.run.t[-1]


@pytest.mark.timeout(600)  # the verified fixture: about 5 min of simulation at a load of 20
def test_a_tracked_goal_that_moves_is_followed_live_and_checked_by_clearance(verified):
    """The assembly point is tracked and rises 2 cm at t = 10 s (before the dice is placed): the live loop
    places 2 cm higher than the verified run did, the tube no longer applies, the predicted clearance does."""
    res, scenario, model, stand_in, reloc = verified
    p_A, q_A = np.asarray(reloc.assembly_point[0], float), np.asarray(reloc.assembly_point[1], float)

    def tracked(t):
        return {"assembly_point": (p_A + (np.array([0.0, 0.0, 0.02]) if t >= 10.0 else 0.0), q_A)}

    with ur_sim(SCENARIO, extra=stand_in) as host:
        station_run, hw = run_closed_loop_on_rtde(res.plan, scenario, res.run, robot_ip=host,
                                                  verification={"passed": True}, confirmed=True,
                                                  kinematics=model.kinematics, collision=model, tracked=tracked,
                                                  verified_poses={"assembly_point": (p_A, q_A)},
                                                  rtde_config=RtdeStationConfig(**TOLERANT))
        state = sim_state(host)
    assert hw.stop_reason == "finished", f"{hw.stop_reason}: {hw.detail}; {hw.monitor}; {hw.summary()['diagram_step_us']}"
    m = hw.monitor
    assert m["moved"] == ["assembly_point"] and m["deviated_from_verified_plan"]
    assert m["clearance_checks"] > 0 and m["min_predicted_clearance_m"] > 0.0
    # the lowest commanded tool point after the move (the placing) is the moved goal's: 2 cm higher, within the
    # sequencer's 5 mm hand-over tolerance
    late_live = station_run.commanded_positions[station_run.t >= 10.0, 2].min()
    late_verified = res.run.pose[res.run.t >= 10.0, 2].min()
    assert late_live - late_verified == pytest.approx(0.02, abs=0.006)


def _probe_diagram():
    """A Diagram whose one system records, at each 10 ms step, the scheduling policy and priority of the thread
    that runs it."""
    import os

    from pydrake.systems.framework import LeafSystem

    class Probe(LeafSystem):
        def __init__(self):
            super().__init__()
            self.seen = []
            self.DeclarePeriodicPublishEvent(0.01, 0.0, self._look)

        def _look(self, context):
            policy = os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
            self.seen.append((policy, os.sched_getparam(0).sched_priority))

    b = DiagramBuilder()
    probe = b.AddSystem(Probe())
    sim = Simulator(b.Build())
    sim.Initialize()
    probe.seen.clear()  # the publish at t = 0 of Initialize, on this thread before the run
    return sim, probe


@pytest.mark.timeout(60)
def test_the_control_diagram_runs_at_its_priority_below_the_senders_and_is_restored():
    import dataclasses
    import os
    import warnings

    from lfdia_drake.common.errors import InputError
    from lfdia_drake.diagrams.hardware_loop import run_hardware

    session = _fake_session(np.zeros(6))
    session.config = dataclasses.replace(session.config, diagram_priority=40, starve_s=0.3)
    sim, _ = _probe_diagram()
    with pytest.raises(InputError, match="diagram_priority 40 needs a sender's realtime_priority above it"):
        run_hardware(sim, session, until=0.05, period=0.002, realtime_priority=None)
    with pytest.raises(InputError, match="diagram_priority 40 needs"):
        run_hardware(sim, session, until=0.05, period=0.002, realtime_priority=40)
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    session = _fake_session(np.zeros(6))
    session.config = dataclasses.replace(session.config, diagram_priority=40, starve_s=0.3)
    sim, probe = _probe_diagram()
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        hw = run_hardware(sim, session, until=0.05, period=0.002, realtime_priority=60)
    assert probe.seen  # the Diagram stepped (then the sender, given no targets, stopped the run)
    if hw.timing["diagram_realtime_applied"]:
        assert set(probe.seen) == {(os.SCHED_FIFO, 40)}
    else:  # the system refused real-time scheduling (no root, CAP_SYS_NICE or rtprio limit): one warning
        assert {p for p, _ in probe.seen} == {before[0]}
    assert hw.timing["diagram_priority"] == 40
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before  # restored
