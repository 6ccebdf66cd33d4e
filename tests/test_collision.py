"""Collision checks, clearance and run-time dynamic objects."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.common.errors import InputError
from lfdia_drake.robot.scenario import DynamicObject, load_builtin_scenario

DOWN = RotationMatrix.MakeXRotation(np.pi)  # tool z along -W z


@pytest.fixture(scope="module")
def wall():
    return CollisionModel(load_builtin_scenario("chapter3_wall"))


@pytest.fixture(scope="module")
def bench():
    """Bench, dice and jig, no wall, no dynamic objects."""
    return CollisionModel(load_builtin_scenario("pick_place"))


def _branches(model, p, frame="tcp", R=DOWN):
    Q = model.kinematics.ik(RigidTransform(R, p), frame)
    assert len(Q) >= 4
    return Q


def _free_branch(model, p):
    return next(q for q in _branches(model, p) if not model.in_collision(q))


def test_gripper_inside_the_wall_collides_for_every_branch(wall):
    for q in _branches(wall, [0.0, -0.35, 0.1]):
        assert wall.in_collision(q)
        assert wall.clearance(q) < 0.0
    q = _branches(wall, [0.0, -0.35, 0.1])[0]
    assert any("wall::wall_collision" in pair for pair in wall.colliding_pairs(q))


def test_gripper_below_the_bench_top_collides(wall):
    q = _branches(wall, [0.2, -0.6, -0.01])[0]
    assert wall.in_collision(q)
    assert any("workbench::top_collision" in pair for pair in wall.colliding_pairs(q))


def test_home_and_free_poses_are_free(wall):
    home = np.array(load_builtin_scenario("chapter3_wall").initial_position)
    assert not wall.in_collision(home)
    assert wall.clearance(home) > 0.0
    q = _free_branch(wall, [0.0, -0.5, 0.3])  # above the bench behind the wall
    assert wall.clearance(q) > 0.05


def test_clearance_equals_the_fingertip_height_above_the_bench(bench):
    # tool straight down over free bench: nearest points are the finger tips
    # (0.25 m below the flange); expected clearance is closed form as long
    # as it is below the shoulder's 0.09 m height above the bench
    for h in (0.02, 0.05, 0.08):
        X = RigidTransform(DOWN, [0.25, -0.3, 0.25 + h])
        Q = bench.kinematics.ik(X, "flange")
        q = next(q for q in Q if bench.clearance(q, include_self=True) > 0.0)
        assert bench.clearance(q) == pytest.approx(h, abs=1e-9)


def test_batch_clearance_and_margin_test_match_the_fingertip_height(bench):
    # closed form as above: flange 0.25 m + h over the bench, tool down -> clearance h
    heights = np.array([0.002, 0.004, 0.006, 0.02, 0.08])
    Q = []
    for h in heights:
        branches = bench.kinematics.ik(RigidTransform(DOWN, [0.25, -0.3, 0.25 + h]), "flange")
        Q.append(next(q for q in branches if not bench.in_collision(q)))
    Q = np.array(Q)
    c = bench.clearance_batch(Q, max_distance=0.05)
    np.testing.assert_allclose(c[:4], heights[:4], atol=1e-9)
    assert c[4] == np.inf  # beyond the 5 cm horizon
    np.testing.assert_array_equal(bench.within_margin_batch(Q, 0.005), [True, True, False, False, False])
    # contact counts whatever the margin: a branch inside the bench
    below = bench.kinematics.ik(RigidTransform(DOWN, [0.25, -0.3, 0.2]), "flange")[0]
    assert bench.within_margin_batch(below[None], 0.0)[0]


def test_self_collision_is_found(wall):
    # elbow folded back: the wrist lies on the shoulder, nothing touches the scene
    q = np.array([0.72, -0.73, 3.12, 3.02, 1.17, 0.95])
    assert wall.in_collision(q)
    assert wall.clearance(q, include_self=True) < 0.0
    assert wall.clearance(q) > 0.0  # the scene is not the reason
    pairs = wall.colliding_pairs(q)
    assert ("ur5e::forearm_j4_collision", "ur5e::shoulder_j1_collision") in pairs


def test_batch_matches_single_and_drake_checker(wall):
    from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

    from lfdia_drake.robot.scenario import add_scenario_models, set_default_state

    rng = np.random.default_rng(3)
    Q = rng.uniform(wall.kinematics.lower, wall.kinematics.upper, size=(300, 6))
    batch = wall.in_collision_batch(Q)
    single = np.array([wall.in_collision(q) for q in Q])
    np.testing.assert_array_equal(batch, single)
    assert 0.2 < batch.mean() < 0.9  # a meaningful mix
    # independent reference: Drake's own SceneGraphCollisionChecker on a fresh model
    scenario = load_builtin_scenario("chapter3_wall")
    builder = RobotDiagramBuilder(time_step=0.0)
    inst = add_scenario_models(scenario, builder.plant(), builder.parser())
    builder.plant().Finalize()
    set_default_state(scenario, builder.plant(), inst)
    checker = SceneGraphCollisionChecker(
        model=builder.Build(), robot_model_instances=[inst.robot, inst.gripper], edge_step_size=0.05,
        env_collision_padding=0.0, self_collision_padding=0.0,
    )
    full = checker.plant().GetDefaultPositions()
    ref = []
    for q in Q:
        full[wall.arm_position_indices] = q
        ref.append(not checker.CheckConfigCollisionFree(full))
    np.testing.assert_array_equal(batch, ref)


def test_segment_check(wall):
    free = _free_branch(wall, [0.0, -0.5, 0.3])
    inside = _branches(wall, [0.0, -0.35, 0.1])
    hit = min(inside, key=lambda q: np.abs(q - free).max())
    assert wall.segment_in_collision(free, hit)
    assert not wall.segment_in_collision(free, free + 0.01)
    with pytest.raises(InputError):
        wall.in_collision_batch(np.zeros((3, 5)))


def test_dynamic_object_added_and_removed_at_run_time():
    model = CollisionModel(load_builtin_scenario("chapter3_wall"))
    q = _free_branch(model, [0.3, -0.6, 0.15])
    tcp = model.kinematics.fk(q, "tcp").translation()
    before = (model.in_collision(q), model.clearance(q))
    assert not before[0]
    box = DynamicObject(name="box", shape="box", size=[0.1, 0.1, 0.1], position=list(tcp))
    model.add_dynamic_object(box)
    assert model.dynamic_objects == ["box"]
    assert model.in_collision(q)
    assert model.clearance(q) < 0.0
    assert any("dynamic::box" in pair for pair in model.colliding_pairs(q))
    model.move_dynamic_object("box", tcp + [0.0, -0.12, 0.0])  # 12 cm away from the tcp
    assert not model.in_collision(q)
    assert 0.0 < model.clearance(q) <= before[1]
    assert model.closest_pairs(q)[0][2] == pytest.approx(model.clearance(q))
    removed = model.remove_dynamic_object("box")
    assert removed.name == "box" and model.dynamic_objects == []
    assert (model.in_collision(q), model.clearance(q)) == before
    with pytest.raises(InputError, match="no dynamic object named 'box'"):
        model.remove_dynamic_object("box")
    model.add_dynamic_object(box)
    with pytest.raises(InputError, match="already in the scene"):
        model.add_dynamic_object(box)
    with pytest.raises(InputError, match="shape"):
        model.add_dynamic_object(DynamicObject(name="bad", shape="torus"))


def test_dynamic_object_resting_on_the_bench_is_not_a_collision():
    # the Chapter 6 obstacle stands on the bench and near the wall
    model = CollisionModel(load_builtin_scenario("lfdia_validation"))
    assert model.dynamic_objects == ["obstacle"]
    home = np.array(model.scenario.initial_position)
    assert not model.in_collision(home)
    q = _free_branch(model, [0.3, -0.6, 0.2])
    assert not model.in_collision(q)


def test_drake_ik_clearance_sees_dynamic_objects():
    model = CollisionModel(load_builtin_scenario("chapter3_wall"))
    kin = model.kinematics
    X = RigidTransform(DOWN, [0.3, -0.55, 0.2])
    q0 = next(q for q in kin.ik(X, "tcp") if not model.in_collision(q))
    # a post a few mm beside the fingers
    model.add_dynamic_object(DynamicObject(name="post", shape="cylinder", size=[0.02, 0.4],
                                           position=[0.38, -0.53, 0.2]))
    c0 = model.clearance(q0)
    assert 0.0 < c0 < 0.03
    r = kin.solve_ik(X, frame="tcp", q_seed=q0, min_distance=0.03, orientation_tolerance=np.pi)
    assert r.success
    assert model.clearance(r.q) >= 0.03 - 1e-4


def test_gripper_opening_changes_the_answer(bench):
    X = RigidTransform(DOWN, [0.2, -0.6, 0.04])  # tcp at the dice centre
    q = next(iter(bench.kinematics.ik(X, "tcp")))
    bench.set_gripper_opening(0.12)  # fingers clear the 8 cm dice
    open_ = bench.colliding_pairs(q)
    bench.set_gripper_opening(0.04)  # fingers inside the dice
    closed = bench.colliding_pairs(q)
    bench.set_gripper_opening(0.1)
    assert not any("finger" in a + b and "dice" in a + b for a, b in open_)
    assert any("finger" in a + b and "dice" in a + b for a, b in closed)
    with pytest.raises(InputError):
        bench.set_gripper_opening(0.3)


def test_carried_clearance_is_the_exact_box_distance_to_the_named_objects_only():
    """An 8 cm cube against a 10 x 10 x 12 cm block: face to face above it (closed form z - 0.04 - 0.06),
    turned 45 deg about z beside it (its edge 0.04 sqrt 2 from its centre), overlapping (0); an object
    without a pose takes no part."""
    import numpy as np
    from pydrake.math import RigidTransform, RotationMatrix

    from lfdia_drake.robot.collision import CarriedClearance
    from lfdia_drake.robot.scenario import DynamicObject

    block = DynamicObject(name="block", shape="box", size=[0.1, 0.1, 0.12], position=[0.0, 0.0, 0.0])
    c = CarriedClearance([0.08] * 3, [block])
    at = {"block": ([0.3, 0.2, 0.06], [1.0, 0.0, 0.0, 0.0])}
    assert c.distance(RigidTransform([0.3, 0.2, 0.06 + 0.25]), at) == pytest.approx(0.25 - 0.04 - 0.06, abs=1e-9)
    turned = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 4), [0.3 + 0.2, 0.2, 0.06])
    assert c.distance(turned, at) == pytest.approx(0.2 - 0.05 - 0.04 * np.sqrt(2), abs=1e-6)
    assert c.distance(RigidTransform([0.3, 0.2, 0.06 + 0.09]), at) == 0.0  # overlapping boxes: contact, no depth
    assert c.distance(RigidTransform([0.3, 0.2, 0.06]), {}) == float("inf")
    # beyond max_distance (0.5 m by default) nothing is measured, as SceneGraph measures nothing further; just
    # inside it the exact distance: 0.52 - 0.04 - 0.05 = 0.43 m face to face (bounding spheres 0.36 m apart)
    beside = RigidTransform([0.3 + 0.52, 0.2, 0.06])
    assert c.distance(beside, at) == pytest.approx(0.52 - 0.04 - 0.05, abs=1e-9)
    assert c.distance(beside, at, max_distance=0.2) == float("inf")


def test_box_box_distance_against_dense_surface_samples():
    """Random separated boxes: the exact distance is at most the smallest distance between points sampled on
    the two surfaces, and within the sampling's resolution of it."""
    import numpy as np
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from lfdia_drake.robot.collision import box_box_distance

    rng = np.random.default_rng(3)

    def surface(R, p, half, n=40):
        u = np.linspace(-1.0, 1.0, n)
        a, b = np.meshgrid(u, u)
        pts = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                face = np.zeros((a.size, 3))
                others = [k for k in range(3) if k != axis]
                face[:, axis], face[:, others[0]], face[:, others[1]] = sign, a.ravel(), b.ravel()
                pts.append(face * half)
        return p + np.vstack(pts) @ R.T

    for _ in range(15):
        hA, hB = rng.uniform(0.02, 0.08, 3), rng.uniform(0.02, 0.08, 3)
        RA, RB = Rotation.random(random_state=rng).as_matrix(), Rotation.random(random_state=rng).as_matrix()
        pA, pB = np.zeros(3), rng.normal(size=3)
        pB *= rng.uniform(0.2, 0.35) / np.linalg.norm(pB)
        d = box_box_distance(RA, pA, hA, RB, pB, hB)
        sampled = cKDTree(surface(RA, pA, hA)).query(surface(RB, pB, hB))[0].min()
        resolution = 2 * np.sqrt(2) * 2 * 0.08 / 39  # two half-diagonals of a sample cell
        assert d <= sampled + 1e-9 and sampled - d < resolution, (d, sampled)
