"""The HAP IK stage with Drake InverseKinematics (robots without a closed form), against the UR5e's closed form."""

import numpy as np
import pytest

from lfdia_drake.hap.drake_ik import NeighbourSeededIk
from lfdia_drake.hap.ik_stage import joint_difference, solve_poses, wrapping_joints
from lfdia_drake.hap.task_space import HapTaskSpace, task_space_of
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import load_builtin_scenario


@pytest.fixture(scope="module")
def wall():
    scenario = load_builtin_scenario("chapter3_wall")
    model = CollisionModel(scenario)
    ts = task_space_of(scenario)
    # every 7th pose of the reference task space: reachable and unreachable ones, near and far from the wall
    idx = np.arange(0, len(ts), 7)[:36]
    return scenario, model, HapTaskSpace(ts.positions[idx], ts.quaternions[idx], frame=ts.frame)


def test_drake_branches_are_closed_form_branches_and_reach_the_same_poses(wall):
    scenario, model, ts = wall
    X = ts.transforms()
    closed, n_closed, _ = solve_poses(model, X, ts.frame)
    ik = NeighbourSeededIk(model.kinematics, q_home=scenario.initial_position)
    drake, n_drake, free = solve_poses(model, X, ts.frame, ik_function=ik)
    assert (n_closed > 0).sum() >= 10 and (n_closed == 0).sum() >= 5  # both kinds of pose are in the sample
    np.testing.assert_array_equal(n_drake > 0, n_closed > 0)  # reachable by one iff by the other
    wraps = wrapping_joints(model.kinematics.lower, model.kinematics.upper)
    for i in np.flatnonzero(n_drake):
        for q in drake[i, :n_drake[i]]:
            # FK of every Drake branch is the pose (Drake's own plant), and it is one of the closed form's
            X_fk = model.kinematics.fk(q, ts.frame).GetAsMatrix4()
            np.testing.assert_allclose(X_fk, X[i], atol=2e-4)
            gaps = [np.max(np.abs(joint_difference(q, c, wraps))) for c in closed[i, :n_closed[i]]]
            assert min(gaps) < 2e-3
    assert n_drake.sum() >= 0.85 * n_closed.sum()  # seeded starts find most branches (measured 89 % here)
    assert free.shape == (len(X), 8) and not free[n_drake == 0].any()


def test_a_map_built_with_drake_ik_matches_the_closed_form_map(wall):
    from lfdia_drake.hap.builder import build_hap_map

    scenario, _, _ = wall
    full = task_space_of(scenario)
    # a connected block of the reference task space: the poses within 12 cm of the centre of its R*
    centre = full.positions[build_hap_map(scenario).subspaces[0].mapped].mean(axis=0)
    idx = np.flatnonzero(np.linalg.norm(full.positions - centre, axis=1) <= 0.12)
    block = HapTaskSpace(full.positions[idx], full.quaternions[idx], frame=full.frame)
    ref = build_hap_map(scenario, task_space=block)
    num = build_hap_map(scenario, task_space=block, ik="drake")
    np.testing.assert_array_equal(num.n_ik > 0, ref.n_ik > 0)
    a, b = ref.subspaces[0].mapped, num.subspaces[0].mapped
    assert len(idx) >= 20 and a.sum() >= 0.5 * len(idx)
    assert np.sum(a != b) <= 2  # measured: the same R* (28 of 30 poses)


def test_unknown_ik_method_is_refused():
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.hap.builder import build_hap_map

    with pytest.raises(InputError, match="ik = 'newton'"):
        build_hap_map(load_builtin_scenario("chapter3_wall"), ik="newton")
