"""Relocation (Section 4.3.3, Fig. 4.6/6.7): grasp and release land on the moved objects.

Expected poses come from the generator's ground truth: the true TCP pose at
the true grasp (release) instant relative to the true workpiece (assembly
point) pose, carried to the new object pose. Tolerances: 3 mm and 1.5 deg
(tracking noise 0.5 mm / 0.11 deg enters the learned rest poses; the grasp
and release CDMPs end within about 0.5 mm of their goals).
"""

from __future__ import annotations

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError
from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place
from lfdia_drake.mtm.task import Relocation, compose, inverse, pose_from_xyz_yaw, yaw_of
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce

POS_TOL, ANG_TOL_DEG = 3e-3, 1.5


@pytest.fixture(scope="module")
def scene():
    demo, truth = generate_pick_and_place(seed=2)
    return demo, truth, learn_task(demo)


def _true_tcp(truth, t):
    clean = truth.clean
    i = int(np.argmin(np.abs(clean.t - t)))
    return clean.device.positions[i], clean.device.quaternions[i]


def _pose_at(run, t):
    i = int(np.argmin(np.abs(run.t - t)))
    return run.positions[i], run.quaternions[i]


def _moved(X, dxyz, dyaw_deg):
    return pose_from_xyz_yaw(X[0] + np.asarray(dxyz), np.degrees(yaw_of(X[1])) + dyaw_deg, X[1])


def _assert_pose(actual, expected):
    dp = np.linalg.norm(actual[0] - expected[0])
    da = np.degrees(rot.angle_between(actual[1], expected[1]))
    assert dp < POS_TOL, f"position off by {dp * 1e3:.2f} mm"
    assert da < ANG_TOL_DEG, f"orientation off by {da:.2f} deg"
    dyaw = (np.degrees(yaw_of(actual[1]) - yaw_of(expected[1])) + 180) % 360 - 180
    assert abs(dyaw) < ANG_TOL_DEG


CASES = {
    "thesis Fig. 6.7": ((-0.15, 0.0, 0.0, 0.0), (0.0, -0.05, 0.0, 30.0)),
    "workpiece turned": ((0.05, 0.08, 0.0, -40.0), None),
    "jig moved and turned": (None, (0.06, 0.04, 0.0, -25.0)),
    "both, raised table": ((0.02, -0.1, 0.03, 20.0), (-0.05, 0.05, 0.03, 15.0)),
}


@pytest.mark.parametrize("name", CASES)
def test_grasp_and_release_land_on_moved_objects(scene, name):
    demo, truth, task = scene
    wp_move, ap_move = CASES[name]
    X_WO = _moved(truth.workpiece_start, wp_move[:3], wp_move[3]) if wp_move else None
    X_WA = _moved(truth.assembly_point, ap_move[:3], ap_move[3]) if ap_move else None
    reloc = Relocation(
        workpiece=None if X_WO is None else _moved(task.objects["workpiece"], wp_move[:3], wp_move[3]),
        assembly_point=None if X_WA is None else _moved(task.objects["assembly_point"], ap_move[:3], ap_move[3]))
    run = reproduce(task, relocation=reloc)
    X_WO = truth.workpiece_start if X_WO is None else X_WO
    X_WA = truth.assembly_point if X_WA is None else X_WA
    grasp = compose(X_WO, compose(inverse(truth.workpiece_start), _true_tcp(truth, truth.grasp_time)))
    release = compose(X_WA, compose(inverse(truth.assembly_point), _true_tcp(truth, truth.release_time)))
    t_close = run.skills[1].gripper[0][1]
    t_open = run.skills[4].gripper[0][1]
    _assert_pose(_pose_at(run, t_close), grasp)
    _assert_pose(_pose_at(run, t_open), release)
    # goal frames: reach and grasp follow the workpiece, move..release the assembly point
    goals = task.goals(reloc)
    for k in (0, 1):
        rel = compose(inverse(reloc.workpiece or task.objects["workpiece"]), goals[k])
        np.testing.assert_allclose(rel[0], task.skills[k].X_FGoal[0], atol=1e-12)
    for k in (2, 3, 4):
        rel = compose(inverse(reloc.assembly_point or task.objects["assembly_point"]), goals[k])
        np.testing.assert_allclose(rel[0], task.skills[k].X_FGoal[0], atol=1e-12)
    np.testing.assert_allclose(goals[5][0], task.skills[5].X_WGoal[0])  # the final reach's goal stays


def test_new_start_and_end_poses(scene):
    _, _, task = scene
    start = (task.start[0] + [0.03, 0.03, 0.03], task.start[1])
    end = (task.end[0] + [-0.05, 0.04, 0.02], rot.multiply(rot.from_axis_angle([0, 0, 1.0], 0.3), task.end[1]))
    run = reproduce(task, relocation=Relocation(start=start, end=end))
    np.testing.assert_allclose(run.positions[0], start[0], atol=1e-12)
    assert np.linalg.norm(run.positions[-1] - end[0]) < POS_TOL
    assert np.degrees(rot.angle_between(run.quaternions[-1], end[1])) < ANG_TOL_DEG
    plain = reproduce(task)
    # the start offset is removed during the reach: grasp and later skills are unaffected
    assert np.linalg.norm(run.skills[1].rollout.positions[-1] - plain.skills[1].rollout.positions[-1]) < 1e-3


def test_pose_from_xyz_yaw_keeps_the_tilt():
    tilt = rot.from_axis_angle([1.0, 0.0, 0.0], 0.2)
    q = rot.multiply(rot.from_axis_angle([0.0, 0.0, 1.0], 0.4), tilt)
    p, q_new = pose_from_xyz_yaw([0.1, 0.2, 0.3], 70.0, q)
    assert np.degrees(yaw_of(q_new)) == pytest.approx(70.0)
    z_old = rot.to_rotation_matrix(q)[:, 2]
    z_new = rot.to_rotation_matrix(q_new)[:, 2]
    assert z_new[2] == pytest.approx(z_old[2])  # same inclination of the body's z axis


def test_relocating_an_untracked_object_is_an_error():
    demo, _ = generate_pick_and_place(seed=1, grasp=False)
    with pytest.warns(UserWarning):
        task = learn_task(demo)
    with pytest.raises(InputError, match="relocation of 'workpiece' moves no skill goal"):
        task.goals(Relocation(workpiece=(np.zeros(3), np.array([1.0, 0, 0, 0]))))
    from lfdia_drake.demonstration import Demonstration

    only = Demonstration(demo.t, {"device": demo.device}, None, "device only")
    with pytest.warns(UserWarning):
        task = learn_task(only, segmentation="pauses")
    with pytest.raises(InputError, match="the task has no such object"):
        task.goals(Relocation(assembly_point=(np.zeros(3), np.array([1.0, 0, 0, 0]))))
