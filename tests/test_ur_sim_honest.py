"""``lfdia ur-sim`` cannot lie: what it does not simulate is refused to the unmodified ur_rtde client, a
second client's recipe writing the same inputs is refused as a UR controller refuses it (``IN_USE``),
and the joint torques and the tool's wrench come from the plant (issue 18, item 4)."""

import numpy as np
import pytest

from tests.ur_sim_fixtures import sim_state, ur_sim, wait_until

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")


# -- without the shared stand-in: first, before it starts (a stand-in steps its plant at 500 Hz also while idle,
# about a third of a core on a loaded machine, and the module's lives until the module ends) -------------------


@pytest.mark.timeout(90)
def test_the_stand_in_moves_an_obstacle_on_schedule_and_publishes_it():
    """``--move block@0.5:0.5,0.1,0.06,30`` at 0.1 m/s: the block leaves (0.50, -0.045, 0.06) at 0.5 s and
    arrives 0.145 m later, at 1.95 s; the published poses follow that line on the stand-in's clock and the
    plant's collision geometry ends there."""
    import random

    from pydrake.lcm import DrakeLcm

    from lfdia_drake.common.tracker_message import decode_tracker_message

    url = f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0"
    lcm, got = DrakeLcm(url), []
    lcm.Subscribe("UR_SIM_TRACK", lambda data: got.append(decode_tracker_message(data)))
    start, end = np.array([0.5, -0.045, 0.06]), np.array([0.5, 0.1, 0.06])
    with ur_sim(extra=["--move", "block@0.5:0.5,0.1,0.06,30", "--publish-tracking", "lcm:UR_SIM_TRACK",
                       "--lcm-url", url]) as host:
        assert wait_until(lambda: lcm.HandleSubscriptions(10) >= 0 and got and got[-1][0] > 2500, 30.0)
        state = sim_state(host)
    for stamp, poses in got:
        t = (stamp - 1) * 1e-3
        s = np.clip((t - 0.5) / 1.45, 0.0, 1.0)
        assert poses["block"][0] == pytest.approx(start + s * (end - start), abs=1e-6)
    yaw_end = 2 * np.arctan2(got[-1][1]["block"][1][3], got[-1][1]["block"][1][0])
    assert np.degrees(yaw_end) == pytest.approx(30.0, abs=1e-6)
    stamps = np.array([s for s, _ in got])
    # at most 50 Hz on its clock (fewer arrive when the loaded stand-in catches up several cycles at once)
    assert len(stamps) > 20 and np.diff(stamps).min() >= 19
    assert state["obstacle_geometry"]["block"]["p"] == pytest.approx(end.tolist(), abs=1e-9)


@pytest.mark.timeout(90)
def test_an_obstacle_moved_onto_the_arm_is_a_protective_stop():
    """``--move`` puts the block where the resting arm's wrist is (from a plant built here): the stand-in's
    collision detection sees it there, a protective stop naming the block."""
    from lfdia_drake.diagrams.station import MakeStation, station_plant
    from lfdia_drake.robot.scenario import load_builtin_scenario

    scenario = load_builtin_scenario("pick_place_example")
    plant = station_plant(MakeStation(scenario))
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, plant.GetModelInstanceByName("ur5e"), scenario.initial_position)
    p = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("wrist_2_link")).translation()
    with ur_sim(extra=["--move", "block@0.2:" + ",".join(f"{v:.4f}" for v in p), "--move-speed", "0.5"]) as host:
        assert wait_until(lambda: sim_state(host)["protective_stopped"], 20.0)
        state = sim_state(host)
    assert any("protective stop: collision of" in e and "block" in e for _, e in state["events"]), state["events"]


def test_the_plant_clearance_is_sampled_on_the_stand_ins_clock_however_many_cycles_a_step_covers():
    """A quiet stand-in steps once per 2 ms cycle; a starved one catches up 25 cycles (50 ms) in one step. Either
    way the plant's clearance is sampled every 50 ms of its clock (the count follows the run's length, not the
    load: counted in steps, the starved one sampled 25 times more rarely), never more than 100 ms apart."""
    from lfdia_drake.apps.example_job import SCENARIO
    from lfdia_drake.apps.ur_sim import CLEARANCE_PERIOD_S, UrSim
    from lfdia_drake.robot.scenario import load_builtin_scenario

    sim = UrSim(load_builtin_scenario(SCENARIO), collision_stop=False)  # not started: no sockets, no thread
    sim.servo_t0 = 0.0  # the live run counts from here (as after a first servoJ)
    counts = []
    for cycles, until in ((1, 1.0), (25, 2.0)):
        before = sim.clearance.samples
        while sim.controller.t < until - 1e-9:
            sim._step(cycles=cycles)
        counts.append(sim.clearance.samples - before)
    c = sim.clearance.report()
    assert counts[0] == pytest.approx(1.0 / CLEARANCE_PERIOD_S, abs=1) and counts[1] == pytest.approx(
        1.0 / CLEARANCE_PERIOD_S, abs=1), counts
    assert c["first_t_s"] <= 0.01 and c["last_t_s"] >= 1.9 and c["max_gap_s"] <= 2 * CLEARANCE_PERIOD_S + 1e-9
    assert c["min_arm_m"] > 0.0  # the arm at its start, clear of the bench


# -- against one shared stand-in ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def host():
    with ur_sim() as h:
        yield h


@pytest.fixture
def clients(host):
    c = rtde_control.RTDEControlInterface(host)
    r = rtde_receive.RTDEReceiveInterface(host, 125.0)
    try:
        yield c, r
    finally:
        c.disconnect()
        r.disconnect()


@pytest.mark.timeout(60)
def test_an_unsimulated_script_command_fails_at_the_client_with_its_name(host, clients):
    c, _ = clients
    assert c.isProgramRunning()
    assert c.zeroFtSensor() is False  # a real controller zeroes its sensor; the stand-in has none
    assert not c.isProgramRunning()
    events = [text for _, text in sim_state(host)["events"]]
    assert any("script error: command 8 (zeroFtSensor) is not simulated" in e for e in events), events
    assert not any("acknowledged" in e for e in events)
    # the program can be started again and a simulated command then works
    assert c.reuploadScript() and wait_until(c.isProgramRunning, 5.0)
    assert c.servoStop(4.0)


@pytest.mark.timeout(60)
def test_a_second_control_client_is_refused_while_the_first_writes_the_registers(host, clients):
    c, _ = clients
    with pytest.raises(RuntimeError, match="already in use"):
        rtde_control.RTDEControlInterface(host)
    assert c.isConnected() and c.isProgramRunning()  # the first client is not disturbed
    # once the first is gone, the inputs are free again
    c.disconnect()
    second = rtde_control.RTDEControlInterface(host)
    try:
        assert second.isProgramRunning()
    finally:
        second.disconnect()


def _holding_torques(q, opening):
    """The torques that hold the arm (with the gripper at ``opening``) still at q: Drake's gravity
    generalized forces of a plant built here, negated."""
    from lfdia_drake.diagrams.station import MakeStation, station_plant
    from lfdia_drake.robot.scenario import load_builtin_scenario

    plant = station_plant(MakeStation(load_builtin_scenario("pick_place_example")))
    ctx = plant.CreateDefaultContext()
    arm = plant.GetModelInstanceByName("ur5e")
    plant.SetPositions(ctx, arm, q)
    gripper = plant.GetModelInstanceByName("rg6")
    plant.SetPositions(ctx, gripper, np.full(2, 0.5 * opening))
    tau = -plant.CalcGravityGeneralizedForces(ctx)
    return plant.GetVelocitiesFromArray(arm, tau), plant.CalcTotalMass(ctx, [gripper])


@pytest.mark.timeout(90)
def test_joint_torques_and_tool_force_are_the_plants(host, clients):
    """At rest at two configurations the reported torques are gravity's (Drake's own
    CalcGravityGeneralizedForces), differ between the two, and the tool force is the gripper's weight."""
    c, r = clients
    q0 = np.array(r.getActualQ())
    seen = []
    for dq in (np.zeros(6), np.array([0.0, 0.5, -0.6, 0.4, 0.3, 0.0])):
        target = q0 + dq
        assert c.moveJ(target.tolist(), 1.0, 2.0)
        assert wait_until(lambda: np.abs(np.array(r.getActualQd())).max() < 1e-3, 5.0)
        assert wait_until(lambda: np.abs(np.array(r.getActualQ()) - target).max() < 2e-3, 5.0)
        state = sim_state(host)
        expected, tool_mass = _holding_torques(np.array(state["q"]), state["gripper_opening"])
        moment = np.array(r.getTargetMoment())
        assert np.abs(moment - expected).max() < 0.02 * np.abs(expected).max() + 0.05, (moment, expected)
        force = np.array(r.getActualTCPForce())
        # the tool's weight, pulling down (the base frame's z is up here)
        assert force[:3] == pytest.approx([0.0, 0.0, -9.81 * tool_mass], abs=0.05 * 9.81 * tool_mass)
        seen.append(moment)
    assert np.abs(seen[0] - seen[1]).max() > 5.0  # not constants: the shoulder's load changed by newtons-metres
