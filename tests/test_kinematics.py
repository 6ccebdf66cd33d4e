"""Kinematics against independent references: DH FK, the plant, closed-form round trips, Drake IK."""

import itertools
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from lfdia_drake.robot import kinematics as K
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.common.errors import InputError
from lfdia_drake.robot.scenario import load_builtin_scenario

N = 1000  # fixed by the issue for FK and IK round trips


@pytest.fixture(scope="module")
def model():
    return CollisionModel(load_builtin_scenario("chapter3_wall"))


@pytest.fixture(scope="module")
def random_q():
    rng = np.random.default_rng(20240603)
    return rng.uniform(K.JOINT_LOWER, K.JOINT_UPPER, size=(N, 6))


def test_dh_fk_matches_textbook_product(random_q):
    """Our vectorised DH FK against a plain loop of DH matrices."""

    def dh(theta, d, a, alpha):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])

    X = K.dh_forward_kinematics(random_q[:50])
    for q, Xq in zip(random_q[:50], X):
        ref = np.eye(4)
        for i in range(6):
            ref = ref @ dh(q[i], K.DH_D[i], K.DH_A[i], K.DH_ALPHA[i])
        np.testing.assert_allclose(Xq, ref, atol=1e-14)


def test_plant_fk_equals_dh_fk(model, random_q):
    kin = model.kinematics
    X_WB = model.plant.CalcRelativeTransform(model.plant.CreateDefaultContext(), model.plant.world_frame(), kin.base)
    X_BW = X_WB.inverse()
    X_dh = K.dh_forward_kinematics(random_q)
    for q, X_ref in zip(random_q, X_dh):
        X_BF = (X_BW @ kin.fk(q)).GetAsMatrix4()
        np.testing.assert_allclose(X_BF[:3, 3], X_ref[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(X_BF[:3, :3], X_ref[:3, :3], rtol=0, atol=1e-9)


def test_base_stands_at_the_origin_facing_the_wall(model):
    # home pose: the tool hangs over the wall side of the bench (W y < 0)
    X = model.kinematics.fk(load_builtin_scenario("chapter3_wall").initial_position, "tcp")
    assert X.translation()[1] < -0.3
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-12)


def _contains(Q, q, tol=1e-6):
    return len(Q) > 0 and np.min(np.max(np.abs(K.wrap_to_pi(Q - q)), axis=1)) < tol


def test_closed_form_round_trip_1000_poses(random_q):
    X = K.dh_forward_kinematics(random_q)
    for q, Xq in zip(random_q, X):
        Q = K.closed_form_ik(Xq)
        assert 1 <= len(Q) <= 8
        assert _contains(Q, q), q  # the original configuration is a branch
        X_back = K.dh_forward_kinematics(Q)
        np.testing.assert_allclose(X_back[:, :3, 3], np.broadcast_to(Xq[:3, 3], (len(Q), 3)), atol=1e-9)
        np.testing.assert_allclose(X_back[:, :3, :3], np.broadcast_to(Xq[:3, :3], (len(Q), 3, 3)), atol=1e-9)


def test_world_frame_ik_round_trip_through_the_plant(model, random_q):
    kin = model.kinematics
    for q in random_q[:200]:
        for frame in ("flange", "tcp", "workpiece"):
            X = kin.fk(q, frame)
            Q = kin.ik(X, frame)
            assert _contains(Q, q)
            for branch in Q:
                X_b = kin.fk(branch, frame)
                assert np.linalg.norm(X_b.translation() - X.translation()) < 1e-9
                assert np.abs(X_b.rotation().matrix() - X.rotation().matrix()).max() < 1e-9


def test_axis_aligned_poses_keep_all_branches():
    """Regression: ur-analytic-ik alone drops branches when cos(q5) = 0 and sin(q6) = 0."""
    home = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    Q = K.closed_form_ik(K.dh_forward_kinematics(home))
    assert len(Q) == 8 and _contains(Q, home)
    values = [0.0, np.pi / 2, -np.pi / 2, np.pi / 4, np.pi, -np.pi / 4, 0.3]
    rng = np.random.default_rng(5)
    grid = np.array(list(itertools.product(values, repeat=6)))[rng.choice(7**6, 1500, replace=False)]
    checked = 0
    for q in grid:
        X = K.dh_forward_kinematics(q)
        wrist = X[:3, 3] - K.DH_D[5] * X[:3, 2]
        singular = (abs(math.sin(q[4])) < 1e-6 or abs(math.sin(q[2])) < 1e-6
                    or abs(wrist[0] ** 2 + wrist[1] ** 2 - K.DH_D[3] ** 2) < 1e-9)
        if singular:
            continue
        checked += 1
        assert _contains(K.closed_form_ik(X), q), q
    assert checked > 500


def test_unreachable_poses_return_no_branch(model):
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]
    assert K.closed_form_ik(far).shape == (0, 6)
    assert model.kinematics.ik(RigidTransform([0.0, -1.5, 0.3]), "tcp").shape == (0, 6)
    # wrist centre on the shoulder axis: d4 offset cannot be met
    inside = np.eye(4)
    inside[:3, 3] = [0.0, 0.0, 0.5]
    assert len(K.closed_form_ik(inside)) == 0


def test_equivalent_and_nearest_configurations():
    q = np.array([0.5, -1.0, 2.0, 3.0, -3.0, 0.0])
    E = K.equivalent_configurations(q)
    assert len(E) == 2 * 2 * 1 * 2 * 2 * 3  # elbow: no copy inside +-pi; 0 has copies at +-2 pi
    np.testing.assert_allclose(K.wrap_to_pi(E - q), 0.0, atol=1e-12)
    ref = np.array([6.0, -1.0, 2.0, -3.0, 3.0, 0.1])
    n = K.nearest_equivalent(q, ref)
    # 0.5 + 2 pi would be nearer to 6.0 but lies outside +-2 pi
    np.testing.assert_allclose(n, [0.5, -1.0, 2.0, 3.0 - 2 * np.pi, -3.0 + 2 * np.pi, 0.0], atol=1e-12)
    n = K.nearest_equivalent([-0.5, 0, 0, 0, 0, 0], [5.0, 0, 0, 0, 0, 0])
    assert n[0] == pytest.approx(2 * np.pi - 0.5)
    with pytest.raises(InputError):
        K.dh_forward_kinematics([0, 1, 2])


def _reachable_free_poses(model, n, seed):
    rng = np.random.default_rng(seed)
    kin, out = model.kinematics, []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 6)
        if not model.in_collision(q) and model.clearance(q, include_self=True) > 0.02:
            out.append((q, kin.fk(q, "tcp")))
    return out


def test_drake_ik_meets_its_constraints_where_closed_form_has_solutions(model):
    kin = model.kinematics
    rng = np.random.default_rng(11)
    for q, X in _reachable_free_poses(model, 8, seed=3):
        assert len(kin.ik(X, "tcp")) > 0  # the closed form says a solution exists
        seed = q + rng.normal(0.0, 0.1, 6)
        r = kin.solve_ik(X, frame="tcp", q_seed=seed, q_ref=q)
        assert r.success, r
        assert r.position_error <= 1e-4 + 1e-9
        assert r.orientation_error <= 1e-3 + 1e-9
        assert np.all(r.q >= kin.lower) and np.all(r.q <= kin.upper)


def test_drake_ik_respects_the_clearance_constraint(model):
    kin = model.kinematics
    # tcp 6 cm in front of the wall's face, fingers opening towards the wall:
    # the pads come within 5 mm of it
    R = RotationMatrix.MakeZRotation(np.pi / 2) @ RotationMatrix.MakeXRotation(np.pi)
    X = RigidTransform(R, [0.0, -0.26, 0.12])
    q0 = next(q for q in kin.ik(X, "tcp") if not model.in_collision(q))
    assert model.clearance(q0, include_self=True) == pytest.approx(0.005, abs=1e-6)
    free = kin.solve_ik(X, frame="tcp", q_seed=q0, orientation_tolerance=np.pi)
    assert free.success and model.clearance(free.q, include_self=True) < 0.01
    for solver in ("snopt",):  # NLopt and IPOPT fail from this infeasible seed
        r = kin.solve_ik(X, frame="tcp", q_seed=q0, min_distance=0.03, orientation_tolerance=np.pi, solver=solver)
        assert r.success, (solver, r)
        assert r.position_error <= 1e-4 + 1e-9
        assert model.clearance(r.q, include_self=True) >= 0.03 - 1e-4


def test_drake_ik_input_errors(model):
    with pytest.raises(InputError, match="solver 'cplex' unknown"):
        model.kinematics.solve_ik(RigidTransform(), q_seed=np.zeros(6), solver="cplex")
    with pytest.raises(InputError, match="unknown tool frame 'tip'"):
        model.kinematics.ik(RigidTransform(), "tip")
    with pytest.raises(InputError, match=r"shape \(6,\)"):
        model.kinematics.fk(np.zeros(5))


def test_row_forms_give_the_same_numbers_as_the_array_forms(model, random_q):
    """ik_rows / nearest_equivalent_row (the motion generator's per-step forms, issue 24) equal ik /
    nearest_equivalent bit for bit, also where a wrap crosses +-pi or a joint limit."""
    kin = model.kinematics
    rng = np.random.default_rng(7)
    for q in random_q[:50]:
        X = kin.fk(q, "tcp")
        rows = kin.ik_rows(X, "tcp")
        assert rows == kin.ik(X, "tcp").tolist()
        for b in rows:
            ref = (np.array(b) + rng.choice([-1.0, 0.0, 1.0], 6) * rng.uniform(2.5, 7.0, 6)).tolist()
            assert K.nearest_equivalent_row(b, ref) == K.nearest_equivalent(b, ref).tolist()
        # the branch the motion generator keeps: argmin over the shifted branches on arrays
        ref = np.array(q) + rng.normal(0.0, 0.3, 6)
        shifted = K.nearest_equivalent(np.array(rows), ref)
        assert K.nearest_branch(rows, ref.tolist()) == shifted[np.argmin(np.sum((shifted - ref) ** 2, axis=1))].tolist()
    # the hand-made cases of test_equivalent_and_nearest_configurations
    q, ref = [0.5, -1.0, 2.0, 3.0, -3.0, 0.0], [6.0, -1.0, 2.0, -3.0, 3.0, 0.1]
    np.testing.assert_allclose(K.nearest_equivalent_row(q, ref), [0.5, -1.0, 2.0, 3.0 - 2 * np.pi, -3.0 + 2 * np.pi, 0.0],
                               atol=1e-12)
    assert K.nearest_equivalent_row([-0.5, 0, 0, 0, 0, 0], [5.0, 0, 0, 0, 0, 0])[0] == pytest.approx(2 * np.pi - 0.5)
    assert kin.ik_rows(RigidTransform([5.0, 0.0, 0.0]), "tcp") == []  # out of reach
    assert K.nearest_branch([], [0.0] * 6) is None


def test_nearest_branch_against_a_full_argmin_with_ties_and_nan_rows():
    """nearest_branch stops summing a branch once it is no nearer (issue 24): on random rows with
    duplicates (ties: the first wins) and NaN rows (never chosen) it picks what np.argmin over the
    full squared distances of nearest_equivalent picks."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        rows = rng.uniform(-np.pi, np.pi, (int(rng.integers(1, 9)), 6))
        if rng.random() < 0.3:
            rows = np.vstack([rows, rows[int(rng.integers(len(rows)))]])  # an exact tie
        if rng.random() < 0.3:
            rows[int(rng.integers(len(rows))), int(rng.integers(6))] = np.nan
        ref = rng.uniform(-7.0, 7.0, 6)
        shifted = K.nearest_equivalent(rows, ref)
        d = np.sum((shifted - ref) ** 2, axis=1)
        got = K.nearest_branch(rows.tolist(), ref.tolist())
        if np.all(np.isnan(d)):
            assert got is None
        else:
            assert got == shifted[np.nanargmin(d)].tolist()
