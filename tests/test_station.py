"""The simulated station: ports, 1 s of joint-trajectory tracking, Meshcat replay."""

import base64
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from lfdia_drake.diagrams.meshcat_tools import simulate_and_record, start_meshcat
from lfdia_drake.diagrams.station import STATION_PORTS, MakeStation, station_plant
from lfdia_drake.common.errors import HardwareError
from lfdia_drake.robot.kinematics import ARM_JOINTS
from lfdia_drake.robot.scenario import load_builtin_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_builtin_scenario("lfdia_validation")


def _ports(system):
    inputs = {system.get_input_port(i).get_name(): system.get_input_port(i).size() for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i).size()
               for i in range(system.num_output_ports())}
    return inputs, outputs


def test_ports_are_exactly_the_station_ports(scenario):
    station = MakeStation(scenario)
    inputs, outputs = _ports(station)
    assert inputs == {k: n for k, (d, n, _) in STATION_PORTS.items() if d == "input"}
    assert outputs == {k: n for k, (d, n, _) in STATION_PORTS.items() if d == "output"}
    assert inputs == {"ur5e.position": 6, "gripper.command": 1}
    assert outputs == {"ur5e.position_measured": 6, "ur5e.velocity_estimated": 6, "gripper.state": 2}
    plant = station_plant(station)
    robot = plant.GetModelInstanceByName("ur5e")
    # the arm's state port lists the joints in ARM_JOINTS order
    starts = [plant.GetJointByName(n, robot).position_start() for n in ARM_JOINTS]
    assert starts == sorted(starts)
    assert plant.time_step() == scenario.plant_time_step


def test_hardware_branch_needs_an_address_and_refuses_sim_only_arguments(scenario):
    with pytest.raises(HardwareError, match="robot_ip"):
        MakeStation(scenario, hardware=True)
    with pytest.raises(HardwareError, match="hardware=True only"):
        MakeStation(scenario, robot_ip="127.0.0.1")


def _tracking_diagram(scenario, q1, opening, meshcat=None):
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario, meshcat=meshcat))
    q0 = np.asarray(scenario.initial_position)
    traj = PiecewisePolynomial.CubicHermite([0.0, 1.0], np.stack([q0, q1], axis=1), np.zeros((6, 2)))
    source = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(source.get_output_port(), station.GetInputPort("ur5e.position"))
    grip = builder.AddSystem(ConstantVectorSource([opening]))
    builder.Connect(grip.get_output_port(), station.GetInputPort("gripper.command"))
    return builder.Build(), station, traj


def test_station_tracks_a_joint_trajectory_for_one_second(scenario):
    q1 = np.asarray(scenario.initial_position) + np.array([0.3, -0.2, 0.25, 0.2, -0.3, 0.5])
    diagram, station, traj = _tracking_diagram(scenario, q1, opening=0.05)
    simulator = Simulator(diagram)
    context = station.GetMyContextFromRoot(simulator.get_mutable_context())
    worst = 0.0
    for t in np.linspace(0.05, 1.0, 20):
        simulator.AdvanceTo(t)
        q = station.GetOutputPort("ur5e.position_measured").Eval(context)
        worst = max(worst, np.abs(q - traj.value(t).ravel()).max())
    assert simulator.get_context().get_time() == pytest.approx(1.0)
    assert worst < 2e-3  # rad, while moving at up to 0.75 rad/s
    v = station.GetOutputPort("ur5e.velocity_estimated").Eval(context)
    assert np.abs(v).max() < 0.05  # the trajectory ends at rest
    opening, rate = station.GetOutputPort("gripper.state").Eval(context)
    assert opening == pytest.approx(0.05, abs=1e-4) and abs(rate) < 1e-2
    simulator.AdvanceTo(1.5)  # gravity compensated: no steady-state sag
    q = station.GetOutputPort("ur5e.position_measured").Eval(context)
    np.testing.assert_allclose(q, q1, atol=1e-5)


def _embedded_commands(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]


def test_meshcat_replay_is_a_self_contained_html_file(scenario, tmp_path):
    meshcat = start_meshcat()
    assert meshcat.web_url().startswith("http://localhost:")
    q1 = np.asarray(scenario.initial_position) + 0.3
    diagram, _, _ = _tracking_diagram(scenario, q1, opening=0.1, meshcat=meshcat)
    path = simulate_and_record(Simulator(diagram), meshcat, until=0.5, html_path=tmp_path / "replay" / "run.html")
    assert path.is_file() and path.stat().st_size > 100_000
    html = path.read_text(encoding="utf-8")
    assert html.lstrip().startswith("<!DOCTYPE html>")
    commands = _embedded_commands(html)
    animation = [c for c in commands if b"set_animation" in c]
    assert animation, "no recorded animation in the replay"
    assert b"ur5e" in animation[-1] and b"wrist_3_link" in animation[-1]
    assert not list(tmp_path.joinpath("replay").glob(".*.tmp"))  # written atomically
