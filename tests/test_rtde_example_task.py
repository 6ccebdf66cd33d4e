"""The README's learned example task, reproduced, played on the hardware station against the stand-in.

The hardware twin of the example job's station run: the same reproduction
(learned from the shipped demonstration, relocated, with the block field)
goes through :func:`run_on_rtde` to ``lfdia ur-sim`` via the real ur_rtde
client, after the example job's own arm-path check passed: its reach, grasp
and move play to their end on the arm, tool on the reproduced path, gripper
signal through the tool output. (The first three skills: 16.7 s of the
task's 29.3 s; the run is real time, and the stand-in's 500 Hz plant runs
all along. The whole task live, the dice carried into the jig with the
stand-in simulating it, is tests/test_rtde_live_loop.py and
tests/test_rtde_reproduce_cli.py.)
"""

import dataclasses

import numpy as np
import pytest

from lfdia_drake.apps.example_job import AVOIDING_ROLES, SCENARIO, block_field, relocation_of
from lfdia_drake.common import rotations as rot
from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.diagrams.hardware_reproduction import run_on_rtde
from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import load_builtin_scenario
from tests.ur_sim_fixtures import sim_state, ur_sim

pytest.importorskip("rtde_control")


def _arm_path_check(model, run, stride: int = 5) -> dict:
    """The arm's joint path (closed-form IK, branch-continuous) and its clearance to the scene."""
    from lfdia_drake.diagrams.reproduction import start_configuration
    from lfdia_drake.robot.motion import poses_to_joint_trajectory

    kin = model.kinematics
    idx = np.arange(0, len(run.t), stride)
    poses = [rot.to_rigid_transform(run.positions[i], run.quaternions[i]) for i in idx]
    q0 = start_configuration(kin, run.positions[0], run.quaternions[0], frame="tcp",
                             q_near=model.scenario.initial_position)
    jt = poses_to_joint_trajectory(kin, run.t[idx], poses, q_start=q0, frame="tcp")
    clearance = min(model.clearance(q) for q in jt.q)
    return {"collision_free": bool(clearance > 0.0), "min_arm_clearance_m": float(clearance)}
# a functional test of a real-time run on a shared machine: the watchdogs are tested elsewhere
# (test_hardware_station.py), here they are widened so that a starved process does not end the run (load
# averages of 8 on 2 cores were seen; at 11 to 13 the controller's 0.5 s watchdog of 2 Hz stopped it): the
# values of the other functional runs (test_hardware_station.py, test_rtde_live_loop.py)
TOLERANT = RtdeStationConfig(deadline_s=1.0, stale_s=1.0, controller_watchdog_hz=1.0)


def test_learned_example_task_runs_to_its_end_on_the_stand_in():
    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    task = dataclasses.replace(task, skills=task.skills[:3])
    assert [s.role for s in task.skills] == ["reach", "grasp", "move"]  # the gripper closes; move is avoiding
    scenario = load_builtin_scenario(SCENARIO)
    model = CollisionModel(scenario)
    field = block_field(scenario, model.kinematics)
    avoiding = [i for i, s in enumerate(task.skills) if s.role in AVOIDING_ROLES]
    run = reproduce(task, mode="collaborative", relocation=relocation_of(task),
                    couplings={i: field.coupling() for i in avoiding})
    verification = _arm_path_check(model, run)
    assert verification["collision_free"]
    with ur_sim(SCENARIO) as host:
        station_run, hw = run_on_rtde(run.t, run.positions, run.quaternions, scenario, robot_ip=host,
                                      verification=verification, confirmed=True, gripper=run.gripper,
                                      rtde_config=TOLERANT)
        state = sim_state(host)
    assert hw.stop_reason == "finished", (hw.summary(), state["events"])
    assert hw.ticks * 0.002 == pytest.approx(run.t[-1] - run.t[0] + 0.5, abs=0.01)
    # servoJ follows with a lag of about tau = 0.1 s (lookahead 0.1 s, gain 300): a tool error of
    # about v tau at the tool speed v. The median error must stay within it (+ 5 mm); the maximum is
    # dominated by the machine's load (a starved stand-in catches up in jumps: 4 to 9 cm were seen at
    # load averages of 8 on 2 cores), so it is only bounded loosely.
    err = np.linalg.norm(station_run.tool_positions - station_run.commanded_positions, axis=1)
    speed = np.linalg.norm(np.gradient(station_run.commanded_positions, station_run.t, axis=0), axis=1)
    assert station_run.ik_ok and np.median(err) < np.median(speed) * 0.1 + 0.005
    assert station_run.tracking_error(skip_s=0.1)[0] < 0.15
    assert np.linalg.norm(station_run.tool_positions[-1] - run.positions[-1]) < 5e-3
    assert not state["protective_stopped"]
    assert (np.asarray(run.gripper) > 0.5).any()
    assert (station_run.gripper_opening < 0.01).any()  # the grasp went through the tool output
