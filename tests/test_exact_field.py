"""Exact-safety field mode: certified lower bounds, their gradients, and 50 seeded random scenes."""

import warnings

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.exact_field import ExactDistances, inner_polytope
from lfdia_drake.fields.path_clearance import exact_safety, path_clearance
from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.fields.exact_distance import containment_clearance, signed_distance

DT = 0.01


def _random_case(rng):
    ee = EndEffectorShape.make(rng.uniform(0.03, 0.08, 3), rng.uniform(0.3, 1.8, 2), rng.normal(size=3) * 0.03,
                               rot.normalize(rng.normal(size=4)))
    obst = Superquadric.make(rng.uniform(0.05, 0.15, 3), rng.uniform(0.1, 1.8, 2), [0.4, 0.0, 0.3],
                             rot.normalize(rng.normal(size=4)), name="o")
    ws = Superquadric.make([0.7, 0.6, 0.6], rng.uniform(0.1, 0.5, 2), [0.2, 0.0, 0.3], name="w")
    return ee, obst, ws


def test_lower_bounds_bracket_the_exact_distances_and_gradients_match_finite_differences():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        ee, obst, ws = _random_case(rng)
        model = ExactDistances(ee, [obst, ws], ["obstacle", "workspace"], n_normals=3000)
        gap = model.polytope_gap_m[1]
        p, q = np.array([0.15, 0.0, 0.3]) + rng.normal(size=3) * 0.1, rot.normalize(rng.normal(size=4))
        R = rot.to_rotation_matrix(q)
        d, _, gp, gth = model.evaluate(p, R)
        E = ee.in_world(p, q)
        sd = signed_distance(E, obst, backend="reference")
        if sd.distance <= 0.01:
            continue
        checked += 1
        assert d[0] == pytest.approx(sd.distance, abs=1e-7)
        c_ws, _ = containment_clearance(E, ws)
        assert c_ws - gap - 1e-9 <= d[1] <= c_ws + 1e-9  # certified, within the polytope's gap
        h = 1e-4  # GJK converges to 1e-9 m: a smaller step would difference its noise
        facet = model._state.hint[1]

        def fd(plus, minus):
            # the workspace bound is a min over facets: compare where the active facet stays
            dp = model.evaluate(*plus)[0]
            same = model._state.hint[1] == facet
            dm = model.evaluate(*minus)[0]
            same &= model._state.hint[1] == facet
            return (dp - dm) / (2 * h), same

        for k in range(3):
            e = np.eye(3)[k]
            g, same = fd((p + h * e, R), (p - h * e, R))
            np.testing.assert_allclose(gp[: 1 + same, k], g[: 1 + same], atol=1e-4)
            Rp = rot.to_rotation_matrix(rot.rotation_vector_to_quaternion(h * e)) @ R
            Rm = rot.to_rotation_matrix(rot.rotation_vector_to_quaternion(-h * e)) @ R
            g, same = fd((p, Rp), (p, Rm))
            np.testing.assert_allclose(gth[: 1 + same, k], g[: 1 + same], atol=1e-4)
    assert checked > 20


def test_inner_polytope_is_inside_and_close():
    W = Superquadric.make([0.6, 0.5, 0.5], [0.1, 0.1], [0.7, 0, 0.6], name="workspace")
    poly = inner_polytope(W)
    assert 0.0 <= poly.gap_m < 2e-3
    assert inner_polytope(W) is poly  # cached on the shape
    # every facet plane lies within W's supporting plane of the same normal
    from lfdia_drake.fields.exact_distance import support
    assert np.all(poly.offsets <= support(W, poly.normals)[0] + 1e-12)


def _scene(seed):
    """A demonstration past an obstacle placed at 0..2 cm exact clearance from
    the demonstrated path, inside a box-like workspace 2..4 cm above and below the path."""
    rng = np.random.default_rng(seed)
    ee = EndEffectorShape.make(rng.uniform([0.03, 0.03, 0.05], [0.05, 0.05, 0.08]), rng.uniform(0.5, 1.5, 2))
    p0 = np.array([0.0, 0.0, 0.3])
    u = rng.normal(size=2)
    u /= np.linalg.norm(u)
    p1 = p0 + rng.uniform(0.4, 0.6) * np.array([u[0], u[1], 0.0])
    T = 3.0
    t = DT * np.arange(int(T / DT) + 1)
    s = t / T
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    p = p0 + h[:, None] * (p1 - p0)
    p[:, 2] += rng.uniform(0.0, 0.1) * np.sin(np.pi * h)
    q = np.tile(rot.normalize(np.array([1.0, 0, 0, 0]) + 0.1 * rng.normal(size=4)), (len(t), 1))
    dmp = CartesianDmp.fit(t, p, q, n_basis=30, stiffness=400.0)
    ext = np.abs(rot.to_rotation_matrix(q[0])) @ ee.shape.radii
    lo, hi = p.min(0) - ext - rng.uniform(0.02, 0.04, 3), p.max(0) + ext + rng.uniform(0.02, 0.04, 3)
    # tight (2..4 cm) above and below the path; 5 cm more sideways, so that an
    # obstacle beside the path cannot close the corridor (a trap for any field)
    lo[:2] -= 0.05
    hi[:2] += 0.05
    ws = Superquadric.make((hi - lo) / 2, rng.uniform(0.1, 0.3, 2), (hi + lo) / 2, name="workspace")
    k = len(t) // 2 + int(rng.integers(-50, 50))
    side = np.array([-u[1], u[0], 0.0]) * rng.choice([-1, 1]) if rng.random() > 0.3 else np.array([0, 0, 1.0])
    obst = Superquadric.make(rng.uniform(0.03, 0.07, 3), rng.uniform(0.1, 1.5, 2), p[k] + 0.3 * side,
                             rot.normalize(rng.normal(size=4)), name="obstacle")
    target, A = rng.uniform(0.0, 0.02), ee.in_world(p[k], q[k])
    for _ in range(30):  # slide the obstacle along `side` to the target clearance
        obst = obst.moved(p_WS=obst.p_WS - 0.9 * side * (signed_distance(A, obst).distance - target))
    goal = Superquadric.make(ee.shape.radii, ee.shape.eps, p1, q[-1], name="goal")
    shapes = [FieldShape(obst, "obstacle", lam=[3, 3, 3, 0.2, 0.2, 0.2], iota=1.0, eta=1.0),
              FieldShape(ws, "workspace", lam=[1.0, 1.0, 1.0, 0.1, 0.1, 0.1], iota=1.0, eta=1.0),
              FieldShape(goal, "goal", kappa=[10, 10, 10, 0, 0, 0], c0=0.05)]
    return dmp, ee, shapes, p1, target


@pytest.mark.parametrize("block", range(5))
def test_exact_mode_keeps_50_random_scenes_penetration_free_and_inside_and_converges(block):
    near = 0
    for seed in range(10 * block, 10 * block + 10):
        dmp, ee, shapes, p_goal, target = _scene(seed)
        field = PotentialField(ee, shapes, goal_attraction="acceleration", distance="exact")
        field.check_start(dmp.p_start, dmp.q_start)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no clamping warning: the bound never reached d_min
            r = dmp.rollout(dt=DT, duration=10.0, method="euler", coupling=field.coupling())
        assert np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.quaternions)), seed
        safety = exact_safety(ee, {s.name: (s.shape, s.role) for s in shapes}, r.t, r.positions,
                              r.quaternions, p_goal)
        assert safety["penetration_free"] and safety["inside_workspace_exact"], (seed, safety)
        assert min(safety["min_exact_clearance_m"].values()) > 0.0, seed
        assert safety["time_to_1mm_s"] is not None and safety["final_position_error_m"] < 1e-3, (seed, safety)
        near += target < 0.005
    assert near >= 1  # some demonstrated paths graze their obstacle


def test_exact_mode_bad_input():
    ee = EndEffectorShape.make([0.05] * 3, [1, 1])
    with pytest.raises(InputError, match="distance"):
        PotentialField(ee, [], distance="euclid")
    ws = Superquadric.make([0.3] * 3, [0.1, 0.1], name="w")
    field = PotentialField(ee, [FieldShape(ws, "workspace", lam=1.0)], distance="exact")
    with pytest.raises(InputError, match="outside workspace 'w' \\(exact distance"):
        field.check_start([0.28, 0, 0], [1, 0, 0, 0])  # radial reads inside, exact does not
    with pytest.raises(InputError, match="workspace_bound"):
        path_clearance(ee, ws, "workspace", np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)), workspace_bound="x")


def test_warm_starts_change_speed_not_answers_and_are_per_thread():
    """One model queried along a path equals a cold model per query (GJK converges to 1e-9 m from any
    start; the facet search is exact); another thread starts cold; copies work."""
    import copy
    import pickle
    import threading

    rng = np.random.default_rng(11)
    ee, obst, ws = _random_case(rng)
    warm = ExactDistances(ee, [obst, ws], ["obstacle", "workspace"], n_normals=2000)
    poses = [(np.array([0.1, 0.0, 0.3]) + 0.01 * k * np.array([1.0, 0.5, 0.2]),
              rot.to_rotation_matrix(rot.rotation_vector_to_quaternion([0.0, 0.02 * k, 0.0]))) for k in range(15)]
    path = [warm.evaluate(p, R) for p, R in poses]
    for (p, R), got in zip(poses, path):
        cold = copy.deepcopy(warm)  # a copy starts cold: its own state, the same polytopes
        ref = cold.evaluate(p, R)
        np.testing.assert_allclose(got[0][0], ref[0][0], atol=1e-8)
        assert got[0][1] == pytest.approx(ref[0][1], abs=1e-12)
    assert pickle.loads(pickle.dumps(warm)).evaluate(*poses[3])[0] == pytest.approx(path[3][0], abs=1e-8)
    seen = {}
    t = threading.Thread(target=lambda: seen.update(hint=list(warm._state.hint)))
    t.start()
    t.join(10)
    assert seen["hint"] == [-1, -1] and warm._state.hint != [-1, -1]  # the other thread's starts are its own
