"""Link repulsion (issue 23, item 1; thesis 7.2.3): link shapes, frames, gradients, the coupled run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.link_repulsion import LinkObstacle, LinkRepulsion, link_repulsion_from_scenario
from lfdia_drake.robot.link_shapes import ArmFrames, ur5e_link_shapes
from lfdia_drake.robot.scenario import load_builtin_scenario

URDF_LINKS = {"upper_arm": "upper_arm_link", "forearm": "forearm_link", "wrist": "wrist_1_link"}
Q_TEST = np.array([[0.3, -1.2, 1.4, -1.6, -1.5, 0.2], [-0.8, -2.0, -1.1, 0.4, 1.2, -2.5],
                   [2.0, -0.6, 2.2, -2.6, 0.7, 1.1]])


@pytest.fixture(scope="module")
def model():
    return CollisionModel(load_builtin_scenario("beam_over_forearm"))


@pytest.fixture(scope="module")
def frames(model):
    k = model.kinematics
    return ArmFrames(np.linalg.inv(k._X_BW), k.tool_transform("tcp").GetAsMatrix4())


def test_link_frames_and_tool_match_drakes_plant(model, frames):
    k = model.kinematics
    for q in Q_TEST:
        X, axes, origins = frames.evaluate(q)
        k.set_positions(q)
        for ls in ur5e_link_shapes():
            body = k.plant.GetBodyByName(URDF_LINKS[ls.name], k.robot)
            X_drake = k.plant.EvalBodyPoseInWorld(k.context, body).GetAsMatrix4()
            assert np.allclose(frames.link(ls, X, axes, origins)[0], X_drake, atol=1e-12)
        X_WT, J_T = frames.tool(X, axes, origins)
        assert np.allclose(X_WT, k.fk(q, "tcp").GetAsMatrix4(), atol=1e-12)
        # the tool Jacobian against Drake's own
        from pydrake.multibody.tree import JacobianWrtVariable

        tcp = k.plant.GetFrameByName("tcp")
        Jd = k.plant.CalcJacobianSpatialVelocity(k.context, JacobianWrtVariable.kQDot, tcp, np.zeros(3),
                                                 k.plant.world_frame(), k.plant.world_frame())
        Jd = Jd[:, k.arm_position_indices]
        assert np.allclose(J_T[:3], Jd[3:], atol=1e-9) and np.allclose(J_T[3:], Jd[:3], atol=1e-9)


def _link_geometry_ids(model, urdf_link):
    k = model.kinematics
    body = k.plant.GetBodyByName(urdf_link, k.robot)
    return set(k.plant.GetCollisionGeometriesForBody(body))


def test_link_shapes_contain_the_urdf_collision_geometry(model):
    """Every point of each link superquadric's surface is outside the link's collision geometry (Drake signed
    distance > 0), and each geometry's centre is inside the superquadric: so the geometry is inside."""
    k = model.kinematics
    q = Q_TEST[0]
    k.set_positions(q)
    query = k.plant.get_geometry_query_input_port().Eval(k.context)
    for ls in ur5e_link_shapes():
        ids = _link_geometry_ids(model, URDF_LINKS[ls.name])
        X_WL = k.plant.EvalBodyPoseInWorld(k.context, k.plant.GetBodyByName(URDF_LINKS[ls.name], k.robot))
        X = X_WL.GetAsMatrix4()
        surface = ls.shape.surface_points(30, 60).reshape(-1, 3)
        worst = math.inf
        for p_L in surface[::3]:
            p_W = X[:3, :3] @ p_L + X[:3, 3]
            for sd in query.ComputeSignedDistanceToPoint(p_W, 0.05):
                if sd.id_G in ids:
                    worst = min(worst, sd.distance)
        assert worst > 0.0, (ls.name, worst)
        for prim in ls.primitives:
            assert ls.shape.gauge(prim["X_LG"][:3, 3]) < 1.0


def _ik_near(kin, X_WT, q_ref):
    sols = kin.ik(X_WT, "tcp")
    return sols[np.argmin(np.linalg.norm(sols - q_ref, axis=1))]


def test_tool_gradient_is_the_finite_difference_through_the_arm(model, frames):
    """dd/dx_T by J_L^T and J_T^-T equals a central difference of the link distance along tool moves (closed-form IK)."""
    from pydrake.math import RigidTransform

    sc = model.scenario
    lf = link_repulsion_from_scenario(sc, model.kinematics, {"bar": {"lam": 1.0}}, distance="radial", damping=0.0)
    q = np.array([0.1, -1.4, 1.5, -1.7, -1.6, 0.3])
    d, gx = lf.tool_gradients(q)
    X0 = frames.tool(*frames.evaluate(q))[0]
    h = 1e-5
    for axis in range(6):
        fd = []
        for s in (1.0, -1.0):
            X = X0.copy()
            if axis < 3:
                X[axis, 3] += s * h
            else:
                w = np.zeros(3)
                w[axis - 3] = s * h
                X[:3, :3] = _exp(w) @ X0[:3, :3]
            fd.append(lf.distances(_ik_near(model.kinematics, RigidTransform(X), q)))
        num = (fd[0] - fd[1]) / (2 * h)
        assert np.allclose(gx[..., axis], num, atol=1e-5), (axis, gx[..., axis], num)


def _exp(w):
    a = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return np.eye(3) + math.sin(a) / a * K + (1 - math.cos(a)) / a**2 * K @ K


def test_repulsion_is_the_gated_negative_potential_gradient(model):
    """c_acc = lam (-cos th) eta |v| d^-(eta+1) dd/dy for one link and one obstacle (5.20), with dd/dy from a
    finite difference of the link distance in joint space mapped by J_T^-1 (e_q = 0: dd/de_q = -dd/dtheta)."""
    sc = model.scenario
    base = link_repulsion_from_scenario(sc, model.kinematics, {"bar": {"lam": 2.0, "eta": 1.5}}, links=["forearm"],
                                        distance="radial", damping=0.0)
    q = np.array([0.1, -1.4, 1.5, -1.7, -1.6, 0.3])
    h = 1e-6
    gq = np.array([(base.distances(q + h * e) - base.distances(q - h * e))[0, 0] / (2 * h) for e in np.eye(6)])
    X, axes, origins = base.frames.evaluate(q)
    J_T = base.frames.tool(X, axes, origins)[1]
    gx = np.linalg.solve(J_T.T, gq)
    g = np.concatenate([gx[:3], -gx[3:]])
    d = base.distances(q)[0, 0]
    v = -0.2 * g / np.linalg.norm(g) + 0.05 * np.array([0, 0, 0, 1.0, 0, 0])  # approaching
    res = base.evaluate(q, np.zeros(3), v)
    cos = g @ v / (np.linalg.norm(g) * np.linalg.norm(v))
    expected = 2.0 * (-cos) * 1.5 * np.linalg.norm(v) * d ** -2.5 * g
    assert cos < 0 and np.allclose(res.c_acc, expected, rtol=1e-4, atol=1e-9)
    assert np.allclose(base.evaluate(q, np.zeros(3), -v).c_acc, 0.0)  # moving away: no repulsion


def test_link_obstacle_gains_are_checked():
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.fields.superquadric import Superquadric

    sq = Superquadric.make([0.1, 0.1, 0.1], [1, 1], name="o")
    with pytest.raises(InputError, match="eta"):
        LinkObstacle(sq, lam=1.0, eta=0.0)
    with pytest.raises(InputError, match="distance"):
        LinkRepulsion([], [LinkObstacle(sq, lam=1.0)], ArmFrames(), distance="nearest")


@pytest.mark.parametrize("distance", ["radial", "exact"])
def test_compiled_step_equals_the_numpy_path(model, distance):
    from lfdia_drake.fields.superquadric import Superquadric

    obstacles = {"bar": {"lam": [1.0, 2.0, 3.0, 0.5, 0.5, 0.5], "eta": 1.5}}
    lf = link_repulsion_from_scenario(model.scenario, model.kinematics, obstacles, distance=distance)
    extra = Superquadric.make([0.2, 0.1, 0.05], [0.5, 1.0], [0.4, 0.1, 0.3], name="slab")
    lf = LinkRepulsion(lf.links, lf.obstacles + [LinkObstacle(extra, lam=2.0, iota=2.0)], lf.frames, distance=distance)
    rng = np.random.default_rng(3)
    for q in Q_TEST:
        e_q, dy = rng.normal(0, 0.2, 3), rng.normal(0, 0.3, 6)
        fast, ref = lf.evaluate(q, e_q, dy), lf.evaluate_numpy(q, e_q, dy)
        # exact rows: GJK stops at a distance tolerance, so the separating normal (the gradient) of two
        # warm-started calls agrees to ~1e-4 only
        tol = 1e-9 if distance == "radial" else 1e-3
        assert np.allclose(fast.distances, ref.distances, atol=1e-9)
        assert np.allclose(fast.gradients, ref.gradients, atol=tol)
        assert np.allclose(fast.c_acc, ref.c_acc, rtol=tol * 10, atol=1e-9)


def test_link_term_adds_to_the_end_effector_coupling_at_the_cdmp(model):
    """With an end-effector coupling present, the CDMP's coupling_acceleration input is the sum of the
    coupling's and the link system's outputs (the Adder replaces the one connection)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from lfdia_drake.cdmp import CartesianDmp
    from lfdia_drake.diagrams.cdmp_diagram import add_cdmp, configure_cdmp
    from lfdia_drake.diagrams.link_repulsion_loop import add_link_repulsion
    from lfdia_drake.diagrams.reproduction_coupled import add_superquadric_coupling
    from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
    from lfdia_drake.fields.radial_distance import EndEffectorShape
    from lfdia_drake.fields.superquadric import Superquadric

    q = np.array([0.1, -1.4, 1.5, -1.7, -1.6, 0.3])
    k = model.kinematics
    X = k.fk(q, "tcp")
    p0, R0 = X.translation(), X.rotation().matrix()
    from lfdia_drake.common import rotations as rot

    q_W = rot.from_rotation_matrix(R0)
    t = np.linspace(0.0, 2.0, 201)
    P = p0 + np.outer(t / 2.0, [0.0, 0.0, 0.1])
    dmp = CartesianDmp.fit(t, P, np.tile(q_W, (len(t), 1)), n_basis=10, stiffness=100)
    field = PotentialField(EndEffectorShape.make([0.05, 0.05, 0.05], [1, 1]),
                           [FieldShape(Superquadric.make([0.05, 0.05, 0.05], [1, 1], p0 + [0, 0, 0.2], name="o"),
                                       "obstacle", lam=np.full(6, 1.0))])
    lf = link_repulsion_from_scenario(model.scenario, k, {"bar": {"lam": 1.0}}, distance="radial")
    b = DiagramBuilder()
    canonical, cdmp = add_cdmp(b, dmp)
    coupling = add_superquadric_coupling(b, cdmp, field, tau_port=canonical.GetOutputPort("tau"), period=None)
    qs = b.AddSystem(ConstantVectorSource(q))
    links = add_link_repulsion(b, lf, cdmp=cdmp, coupling=coupling, position_port=qs.get_output_port(),
                               tau_port=canonical.GetOutputPort("tau"))
    diagram = b.Build()
    root = diagram.CreateDefaultContext()
    goal = configure_cdmp(root, canonical, cdmp, dmp)
    cdmp.GetInputPort("goal_pose").FixValue(cdmp.GetMyMutableContextFromRoot(root),
                                            goal or rot.to_rigid_transform(dmp.p_goal, dmp.q_goal))
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram, root)
    sim.AdvanceTo(0.5)  # moving: both terms are gated by the velocity
    c_ee = coupling.GetOutputPort("coupling_acceleration").Eval(coupling.GetMyContextFromRoot(root))
    c_links = links.GetOutputPort("coupling_acceleration").Eval(links.GetMyContextFromRoot(root))
    total = cdmp.GetInputPort("coupling_acceleration").Eval(cdmp.GetMyContextFromRoot(root))
    assert np.linalg.norm(c_links) > 0 and np.linalg.norm(c_ee) > 0
    assert np.allclose(total, c_ee + c_links)
    d = links.GetOutputPort("distances").Eval(links.GetMyContextFromRoot(root))
    assert np.allclose(d, lf.distances(q).ravel())


def test_exact_link_distances_are_lower_bounds_of_the_sampled_distance(model):
    """Near pairs (GJK) and far pairs (box to bounding sphere) alike stay below the distance between dense
    surface samples of the two shapes (itself at or above the true distance), and near pairs are tight."""
    from scipy.spatial import cKDTree

    from lfdia_drake.common import rotations as rot
    from lfdia_drake.fields.superquadric import Superquadric

    lf = link_repulsion_from_scenario(model.scenario, model.kinematics, {"bar": {"lam": 1.0}}, distance="exact")
    bar = lf.obstacles[0].shape
    tree = cKDTree(bar.surface_points(60, 120).reshape(-1, 3))
    for q in (*Q_TEST, np.array([0.1, -1.4, 1.5, -1.7, -1.6, 0.3])):
        d = lf.evaluate(q, np.zeros(3), np.zeros(6)).distances[:, 0]
        X_WS = lf._centres(q)[0]
        for a, ls in enumerate(lf.links):
            S = Superquadric.make(ls.shape.radii, ls.shape.eps, X_WS[a, :3, 3],
                                  rot.from_rotation_matrix(X_WS[a, :3, :3]))
            sampled = tree.query(S.surface_points(60, 120).reshape(-1, 3))[0].min()
            assert d[a] <= sampled + 1e-9
            if d[a] <= lf.model.far_m:
                assert d[a] > sampled - 0.01  # GJK: the exact distance (sampling gaps ~ mm)
