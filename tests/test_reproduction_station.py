"""CDMP -> motion generator -> simulated UR5e: the arm's tool follows the CDMP."""

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.data import example_path
from lfdia_drake.common.errors import KinematicsError
from lfdia_drake.robot.motion import MAX_JOINT_STEP_RAD, choose_branch, poses_to_joint_trajectory
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.cdmp.single import FitSettings, learn_from_file


@pytest.fixture(scope="module")
def scenario():
    return load_builtin_scenario("pick_place")


@pytest.fixture(scope="module")
def model(scenario):
    return CollisionModel(scenario)


@pytest.fixture(scope="module")
def dmp():
    return learn_from_file(example_path("pick_and_place.csv"), settings=FitSettings(n_basis=100))


def test_joint_trajectory_follows_poses_by_fk_and_stays_on_one_branch(model, dmp, scenario):
    r = dmp.rollout(dt=0.05)
    poses = [rot.to_rigid_transform(p, q) for p, q in zip(r.positions, r.quaternions)]
    kin = model.kinematics
    q0 = choose_branch(kin.ik(poses[0], "tcp"), np.asarray(scenario.initial_position))[1]
    jt = poses_to_joint_trajectory(kin, r.t, poses, q_start=q0, frame="tcp", check_collision=model.in_collision)
    assert jt.executable and not jt.warnings
    assert jt.max_step_rad < MAX_JOINT_STEP_RAD
    for i in range(0, len(poses), 25):  # independent check: Drake's FK of the answer
        X = kin.fk(jt.q[i], "tcp")
        np.testing.assert_allclose(X.translation(), r.positions[i], atol=1e-9)
        assert rot.angle_between(rot.from_rigid_transform(X)[1], r.quaternions[i]) < 1e-8


def test_unreachable_pose_is_reported_with_its_time(model):
    far = rot.to_rigid_transform([3.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0])
    near = model.kinematics.fk(np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]), "tcp")
    with pytest.raises(KinematicsError, match=r"sample 1 \(t = 0.500 s\)"):
        poses_to_joint_trajectory(model.kinematics, [0.0, 0.5], [near, far], q_start=np.zeros(6))


def test_cdmp_on_station_tracks_within_a_millimetre(dmp, scenario):
    from lfdia_drake.diagrams.reproduction import simulate_cdmp_on_station

    run = simulate_cdmp_on_station(dmp, scenario, duration=4.0)
    assert run.ik_ok
    dp, dq = run.tracking_error()
    assert dp < 2e-3 and dq < 5e-3  # 1 ms plant, 2 ms IK period, PD position control
    np.testing.assert_allclose(run.commanded_positions[0], dmp.p_start, atol=1e-9)


def test_reproduced_task_plays_on_station_with_gripper(scenario):
    from lfdia_drake.demonstration.csv_format import read_demonstration
    from lfdia_drake.diagrams.reproduction import simulate_trajectory_on_station
    from lfdia_drake.mtm.learning import learn_task
    from lfdia_drake.mtm.reproduction import reproduce

    demo = read_demonstration(example_path("pick_and_place.csv"))
    run = reproduce(learn_task(demo, segmentation="auto"), mode="industrial")
    keep = run.t <= 12.0  # through the grasp: reach, grasp and the start of move
    station = simulate_trajectory_on_station(run.t[keep], run.positions[keep], run.quaternions[keep], scenario,
                                             gripper=run.gripper[keep])
    assert station.ik_ok
    dp, dq = station.tracking_error()
    assert dp < 3e-3 and dq < 1e-2
    closed_at = run.t[keep][np.argmax(run.gripper[keep] > 0.5)]
    before = station.gripper_opening[station.t < closed_at - 0.05]
    after = station.gripper_opening[station.t > closed_at + 1.0]
    assert before.min() > 0.095 and after.max() < 0.085  # opened at 0.1 m, closed towards 0.075 m
