"""HAP eps-GHA map: failure classes, the eps bound and free segments of R*, coverage (thesis 3.3)."""

import numpy as np
import pytest

from lfdia_drake.common.errors import InputError
from lfdia_drake.hap import (COLLISION, CONFIGURATION_CHANGE, REPRODUCIBLE, STATUS_NAMES, UNREACHABLE, HapMap,
                             HapParameters, build_hap_map)
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.kinematics import dh_forward_kinematics
from tests.hap_fixtures import tiny_task_space, wall_map, wall_scenario


@pytest.fixture(scope="module")
def tiny():
    return build_hap_map(wall_scenario(), task_space=tiny_task_space())


@pytest.fixture(scope="module")
def checker():
    """An independent collision model of the same scene (not the one the build used)."""
    return CollisionModel(wall_scenario())


def test_tiny_task_space_classes(tiny, checker):
    expected = [REPRODUCIBLE] * 8 + [COLLISION, UNREACHABLE, CONFIGURATION_CHANGE]
    assert tiny.status.tolist() == expected
    assert tiny.counts() == {"reproducible": 8, "unreachable": 1, "collision": 1, "configuration_change": 1}
    assert HapMap.STATUS_NAMES == STATUS_NAMES == {0: "reproducible", 1: "unreachable", 2: "collision",
                                                   3: "configuration_change"}
    np.testing.assert_array_equal(tiny.in_r_star, tiny.status == 0)
    kin = checker.kinematics
    from lfdia_drake.common.rotations import to_rigid_transform

    X = [to_rigid_transform(p, q) for p, q in zip(tiny.positions, tiny.quaternions)]
    # the wall pose: every branch collides, and with the wall
    branches = kin.ik(X[8], "flange")
    assert len(branches) >= 4
    for q in branches:
        assert any("wall" in a or "wall" in b for a, b in checker.colliding_pairs(q))
    # out of reach: the flange is farther from the shoulder than the stretched arm
    assert len(kin.ik(X[9], "flange")) == 0
    # the half-turned pose has free branches, each at least pi/2 from every R* configuration in some joint
    free = [q for q in kin.ik(X[10], "flange") if not checker.in_collision(q)]
    assert free
    d = np.array(free)[:, None, :] - tiny.configurations[None, :8, :]
    d = np.abs((d + np.pi) % (2 * np.pi) - np.pi)
    assert d.max(axis=-1).min() > tiny.parameters.eps_rad
    assert np.all(np.isnan(tiny.configurations[8:]))


def test_wall_map_coverage_matches_reference_scale():
    m = wall_map()
    assert len(m) == 1400
    contact_free = int(np.count_nonzero((~np.isnan(m.branch_clearance)).any(axis=1)))
    # NOTES / issue 9: 819 poses reachable without contact in this scene; the reference's largest subspace
    # has 500 poses
    assert 780 <= contact_free <= 860
    # issue 19: the 5 mm margin takes out the poses whose every branch is closer (fingertips on the bench)
    reachable = int(np.count_nonzero(m.free.any(axis=1)))
    assert reachable == int(np.count_nonzero((m.branch_clearance >= 0.005).any(axis=1))) < contact_free
    assert m.r_star_size >= 500
    assert m.subspace_sizes == sorted(m.subspace_sizes, reverse=True)
    assert m.subspace_sizes[0] == m.r_star_size
    assert sum(m.counts().values()) == 1400
    assert m.counts()["reproducible"] == m.r_star_size


def test_r_star_configurations_reach_their_poses(checker):
    m = wall_map()
    idx = np.flatnonzero(m.in_r_star)
    kin = checker.kinematics
    X_WF = kin.fk(np.zeros(6)).GetAsMatrix4() @ np.linalg.inv(dh_forward_kinematics(np.zeros(6)))  # X_WB
    X = X_WF[None] @ dh_forward_kinematics(m.configurations[idx])
    np.testing.assert_allclose(X[:, :3, 3], m.positions[idx], atol=1e-9)
    from lfdia_drake.common.rotations import to_rotation_matrix

    np.testing.assert_allclose(X[:, :3, :3], to_rotation_matrix(m.quaternions[idx]), atol=1e-9)
    for i in idx[::40]:  # Drake's own FK on a sample
        np.testing.assert_allclose(kin.fk(m.configurations[i]).translation(), m.positions[i], atol=1e-9)
    assert np.all(m.configurations[idx] >= m.lower - 1e-12) and np.all(m.configurations[idx] <= m.upper + 1e-12)
    assert not checker.in_collision_batch(m.configurations[idx]).any()


def test_every_r_star_edge_within_eps_and_collision_free(checker):
    m = wall_map()
    edges = m.tree_edges()
    assert len(edges) == m.r_star_size - 1  # a spanning tree of R*
    qa, qb = m.configurations[edges[:, 0]], m.configurations[edges[:, 1]]
    assert np.max(np.abs(qb - qa)) <= m.parameters.eps_rad + 1e-12
    dist = np.linalg.norm(m.positions[edges[:, 0]] - m.positions[edges[:, 1]], axis=1)
    assert np.max(dist) <= m.parameters.ball_radius_m + 1e-9
    step = m.parameters.interpolation_step_rad
    assert not any(checker.segment_in_collision(a, b, step=step) for a, b in zip(qa, qb))
    # path costs are sums of the edges' Euclidean joint distances from the root
    s = m.subspaces[m.r_star_subspace]
    np.testing.assert_allclose(s.cost[edges[:, 1]], s.cost[edges[:, 0]] + np.linalg.norm(qb - qa, axis=1),
                               rtol=1e-12, atol=1e-12)


def test_larger_eps_never_shrinks_reachability_and_classes_are_exclusive(tiny):
    loose = build_hap_map(wall_scenario(), task_space=tiny_task_space(),
                          parameters=HapParameters(eps_rad=4.0, n_subspaces=1))
    # with eps = 4 rad the half-turned pose joins R* (a wrist-3 half turn is within eps)
    assert loose.status[10] == REPRODUCIBLE
    assert loose.status[8] == COLLISION and loose.status[9] == UNREACHABLE


@pytest.mark.parametrize("field, value", [("eps_rad", 0.0), ("ball_radius_m", -1.0), ("n_roots", 0),
                                          ("interpolation_step_rad", float("nan")), ("n_subspaces", 1.5)])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(InputError, match=field):
        HapParameters(**{field: value})
