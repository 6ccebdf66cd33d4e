"""R*-consistent motion generator (thesis Section 3.5) and the Chapter 3 validation experiment."""

import json

import numpy as np
import pytest

from lfdia_drake.common.rotations import to_rigid_transform
from lfdia_drake.experiments import ch3_validation as ch3
from lfdia_drake.hap.voxel_paths import r_star_voxel_path
from lfdia_drake.hap.motion import RStarReference, TaskSpaceLocator, generate_r_star_motion
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.motion import poses_to_joint_trajectory
from tests.hap_fixtures import wall_map, wall_scenario


@pytest.fixture(scope="module")
def model():
    return CollisionModel(wall_scenario())


def _r_star_loop(m, model):
    """A loop through R* voxels behind the wall (shortest voxel path), kept 2 cm off the scene."""
    ok = np.zeros(len(m), bool)
    for i in np.flatnonzero(m.in_r_star):
        ok[i] = model.clearance(m.configurations[i], max_distance=0.02) >= 0.02

    def nearest(point, where):
        r = np.flatnonzero(m.in_r_star & where)
        d = np.linalg.norm(m.positions[r] - point, axis=1) - 1e-6 * np.abs(m.quaternions[r] @ [0, 1, 0, 0])
        return int(r[np.argmin(d)])

    start, goal = nearest([0.15, -0.25, 0.25], ok), nearest([-0.15, -0.25, 0.25], ok)
    behind = nearest([0.05, -0.45, 0.25], ok & (m.positions[:, 1] < -0.40))
    path = r_star_voxel_path(m, start, behind, allowed=ok) + r_star_voxel_path(m, behind, goal, allowed=ok)[1:]
    return ch3._timed_segments(m.positions[path], m.quaternions[path]), path


def _poses(P, Q):
    return [to_rigid_transform(p, q) for p, q in zip(P, Q)]


def _check_voxels(m, P, Q, voxel):
    """Each voxel is at a nearest grid position (ties allowed) with the nearest orientation there."""
    for p, q, v in zip(P, Q, voxel):
        d = np.linalg.norm(m.positions - p, axis=1)
        assert d[v] <= d.min() + 1e-9
        at = np.flatnonzero(np.all(np.isclose(m.positions, m.positions[v]), axis=1))
        assert abs(m.quaternions[v] @ q) >= np.max(np.abs(m.quaternions[at] @ q)) - 1e-12


def test_trajectory_inside_r_star_stays_on_the_map(model):
    m = wall_map()
    (t, P, Q), path = _r_star_loop(m, model)
    motion = generate_r_star_motion(m, model.kinematics, t, _poses(P, Q), collision_model=model)
    assert motion.inside.all() and motion.first_outside is None
    assert motion.first_collision is None and motion.continuous and motion.reproducible
    q = motion.trajectory.q
    assert np.abs(np.diff(q, axis=0)).max() < 0.1  # 50 Hz samples: no jump anywhere
    # at every voxel the path visits, the joint trajectory is the map's own configuration
    for v in path:
        k = np.flatnonzero(np.all(np.isclose(P, m.positions[v]), axis=1) & np.isclose(np.abs(Q @ m.quaternions[v]), 1))
        assert len(k)
        np.testing.assert_allclose(q[k], np.broadcast_to(m.configurations[v], (len(k), 6)), atol=1e-9)
    fk = np.array([model.kinematics.fk(qi).translation() for qi in q[::10]])
    np.testing.assert_allclose(fk, P[::10], atol=1e-9)


def test_trajectory_through_the_complement_reports_the_first_offending_sample(model):
    m = wall_map()
    t, P, Q = ch3.naive_demonstration(ch3.NAIVE_WAYPOINTS - [0, 0, 0.03])  # at the bench: through red voxels
    motion = generate_r_star_motion(m, model.kinematics, t, _poses(P, Q), collision_model=model)
    _check_voxels(m, P, Q, motion.voxel)
    outside = ~m.in_r_star[motion.voxel]
    assert outside.any()
    assert motion.first_outside == int(np.flatnonzero(outside)[0])
    assert not motion.reproducible


def test_reference_plugs_into_poses_to_joint_trajectory(model):
    m = wall_map()
    (t, P, Q), _ = _r_star_loop(m, model)
    poses = _poses(P, Q)
    ref = RStarReference(m, model.kinematics, k=4)
    direct = poses_to_joint_trajectory(model.kinematics, t, poses, q_start=ref(poses[0]), frame="flange",
                                       reference=ref.for_poses(poses))
    plain = poses_to_joint_trajectory(model.kinematics, t, poses, q_start=ref(poses[0]), frame="flange")
    np.testing.assert_allclose(direct.q, generate_r_star_motion(m, model.kinematics, t, poses).trajectory.q)
    # the same trajectory from a reference written differently: brute-force nearest R* poses (no
    # KD-tree), each branch compared with each candidate by wrapped joint distance
    members = np.flatnonzero(m.in_r_star)

    def brute_reference(i, q_prev):
        p, q = P[i], Q[i]
        angle = 2.0 * np.arccos(np.clip(np.abs(m.quaternions[members] @ q), 0.0, 1.0))
        cost = np.linalg.norm(m.positions[members] - p, axis=1) + 0.1 * angle
        candidates = m.configurations[members[np.argsort(cost, kind="stable")[:4]]]
        branches = model.kinematics.ik(poses[i], m.task_space.frame)
        gaps = [[np.linalg.norm((b - c + np.pi) % (2 * np.pi) - np.pi) for b in branches] for c in candidates]
        return candidates[int(np.argmin(np.min(gaps, axis=1)))]

    brute = poses_to_joint_trajectory(model.kinematics, t, poses, q_start=brute_reference(0, None),
                                      frame="flange", reference=brute_reference)
    np.testing.assert_allclose(direct.q, brute.q, atol=1e-9)
    # the k nearest R* poses are the nearest by the combined metric, position first
    near = ref.nearest(P[0], Q[0])
    assert len(near) == 4 and m.in_r_star[near].all()
    assert np.linalg.norm(m.positions[near[0]] - P[0]) <= np.min(np.linalg.norm(m.positions[m.in_r_star] - P[0],
                                                                                axis=1)) + 1e-9
    assert plain.q.shape == direct.q.shape


def test_locator_matches_brute_force_on_random_poses():
    m = wall_map()
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.5, -0.9, 0.1], [0.5, -0.2, 0.5], (200, 3))
    Q = m.quaternions[rng.integers(0, len(m), 200)] + rng.normal(0, 0.05, (200, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    _check_voxels(m, P, Q, TaskSpaceLocator(m).locate(P, Q))


def test_motion_generator_system_follows_the_r_star_reference(model):
    from pydrake.systems.framework import DiagramBuilder

    from lfdia_drake.systems.motion_generator import MotionGenerator

    m = wall_map()
    v = int(np.flatnonzero(m.in_r_star)[10])
    X = to_rigid_transform(m.positions[v], m.quaternions[v])
    calls = []
    ref = RStarReference(m, model.kinematics, k=3)

    def spy(X_WT, q_prev):
        calls.append(np.array(q_prev))
        return ref(X_WT, q_prev)

    q0 = m.configurations[v] + 0.05
    gen = MotionGenerator(model.kinematics, q_initial=q0, frame="flange", reference=spy)
    ctx = gen.CreateDefaultContext()
    gen.get_input_port(0).FixValue(ctx, X)
    state = gen.AllocateDiscreteVariables()
    gen.CalcForcedDiscreteVariableUpdate(ctx, state)
    np.testing.assert_allclose(state.get_vector(0).CopyToVector()[:6], m.configurations[v], atol=1e-12)
    assert state.get_vector(1).CopyToVector()[0] == 1.0  # running, no stop
    np.testing.assert_allclose(calls[0], q0)
