"""CDMP rollouts with the superquadric coupling: NumPy and the Drake diagram."""

import warnings

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.diagrams.reproduction_coupled import build_coupled_cdmp_diagram, simulate_coupled_cdmp
from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.coupled_rollout import coupled_rollout
from lfdia_drake.fields.path_clearance import path_clearance
from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.fields.exact_distance import signed_distance
from lfdia_drake.systems.superquadric_coupling import SuperquadricCoupling

T = 4.0
DT = 0.02


@pytest.fixture(scope="module")
def straight():
    """A 0.8 m minimum-jerk demonstration along x in 4 s, its CDMP and an end-effector."""
    t = np.arange(0.0, T + 1e-9, 0.01)
    s = t / T
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    P = np.stack([0.8 * h, 0 * h, 0 * h], axis=1)
    Q = np.tile([1.0, 0, 0, 0], (len(t), 1))
    dmp = CartesianDmp.fit(t, P, Q, n_basis=30, stiffness=600.0, alpha_s=7.0)
    ee = EndEffectorShape.make([0.05, 0.05, 0.1], [1.0, 1.0])
    return dmp, ee


def _placements(dmp, ee, n, seed):
    """Random obstacles the uncoupled reproduction runs into or passes within 3 cm
    (radial distance), clear of the start and goal poses by 5 cm (exact)."""
    rng = np.random.default_rng(seed)
    free = dmp.rollout(dt=DT, duration=1.5 * T, method="rk4")
    out = []
    while len(out) < n:
        obs = Superquadric.make(rng.uniform(0.03, 0.1, 3), rng.uniform(0.1, 1.0, 2),
                                [rng.uniform(0.25, 0.55), rng.uniform(-0.15, 0.15), rng.uniform(-0.2, 0.2)],
                                rot.normalize(rng.normal(size=4)), name="obstacle")
        field = PotentialField(ee, [FieldShape(obs, "obstacle", lam=[2.0] * 3 + [60.0] * 3, iota=2.0, eta=2.0)])
        d_free = min(field.distances(p, q)[0] for p, q in zip(free.positions[::5], free.quaternions[::5]))
        ends = [signed_distance(ee.in_world(p, [1, 0, 0, 0]), obs).distance for p in (dmp.p_start, dmp.p_goal)]
        if d_free < 0.03 and min(ends) > 0.05:
            out.append(field)
    return out


def test_50_random_obstacles_no_penetration_convergence_no_nan(straight):
    dmp, ee = straight
    clearances = []
    for field in _placements(dmp, ee, 50, seed=100):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no clamping warning either: never at or below d_min
            run = coupled_rollout(dmp, field, method="rk4", dt=DT, duration=2 * T)
        r = run.rollout
        assert np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.coupling_acceleration))
        c = path_clearance(ee, field.active[0].shape, "obstacle", r.positions, r.quaternions)
        assert c["all_positive"], f"penetration: exact clearance {c['min_m']:.4g} m at sample {c['index']}"
        assert np.linalg.norm(r.positions[-1] - dmp.p_goal) < 2e-3
        assert rot.angle_between(r.quaternions[-1], dmp.q_goal) < np.radians(0.5)
        clearances.append(c["min_m"])
    assert min(clearances) > 0.005


def test_start_inside_an_obstacle_is_an_error(straight):
    dmp, ee = straight
    obs = Superquadric.make([0.1] * 3, [1, 1], [0.05, 0, 0], name="box")
    field = PotentialField(ee, [FieldShape(obs, "obstacle", lam=1.0)])
    with pytest.raises(InputError, match="starts inside obstacle 'box'"):
        coupled_rollout(dmp, field, method="euler", dt=DT, duration=T)


def _field_exp1():
    from lfdia_drake.experiments.ch5_tables import EXP1
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from lfdia_drake.fields.scene import build_field

    return build_field(load_builtin_scenario("ch5_exp1"), EXP1["settings"]["both"])


def test_drake_diagram_matches_numpy_rollout(straight):
    dmp, _ = straight
    field = PotentialField(EndEffectorShape.make([0.05, 0.05, 0.1], [1, 1]),
                           [FieldShape(Superquadric.make([0.1, 0.5, 0.1], [0.1, 0.1], [0.4, 0.0, -0.2], name="obstacle"),
                                       "obstacle", lam=[2.0] * 3 + [60.0] * 3, iota=2.0, eta=2.0)])
    ref = dmp.rollout(dt=0.002, duration=T, method="rk4", coupling=field.coupling())
    sim = simulate_coupled_cdmp(dmp, field, dt=0.1, duration=T, period=0.002)
    k = np.round(sim.t / 0.002).astype(int)
    assert np.abs(ref.positions[k] - ref.positions[0]).max() > 0.5  # it moved
    assert np.abs(ref.positions[k, 2]).max() > 0.01  # and was deflected
    # the diagram holds the coupling for 2 ms (sampled, as a 500 Hz loop); the
    # NumPy rollout evaluates it at every RK4 stage: sub-millimetre difference
    np.testing.assert_allclose(sim.positions, ref.positions[k], atol=5e-4)
    assert rot.angle_between(sim.quaternions, ref.quaternions[k]).max() < np.radians(0.1)
    # the obstacle switched off through the coupling's parameter: the uncoupled CDMP
    off = simulate_coupled_cdmp(dmp, field, dt=0.1, duration=T, disabled=["obstacle"])
    free = dmp.rollout(dt=0.002, duration=T, method="rk4")
    np.testing.assert_allclose(off.positions, free.positions[k], atol=1e-5)
    assert off.distances.shape == (len(off.t), 1) and np.all(np.isfinite(off.distances))


def test_coupling_system_outputs_equal_the_field():
    field = _field_exp1()
    system = SuperquadricCoupling(field, period=None)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("tau").FixValue(ctx, [10.0])
    p, q = np.array([0.3, 0.0, 0.02]), rot.from_axis_angle([0, 1, 0], 0.2)
    q_goal = np.array([1.0, 0, 0, 0])
    e_q = rot.orientation_error(q_goal, q)
    y = np.concatenate([p - [1.0, 0, 0], e_q])
    z = np.array([1.0, 0.0, -0.3, 0.0, 0.4, 0.0])
    system.GetInputPort("pose").FixValue(ctx, rot.to_rigid_transform(p, q))
    system.GetInputPort("error_state").FixValue(ctx, np.concatenate([y, z]))
    ref = field.evaluate(p, rot.to_rotation_matrix(q), e_q, z / 10.0, 10.0)
    np.testing.assert_allclose(system.GetOutputPort("coupling_acceleration").Eval(ctx), ref.c_acc, rtol=1e-12)
    np.testing.assert_allclose(system.GetOutputPort("coupling_velocity").Eval(ctx), ref.c_vel)
    np.testing.assert_allclose(system.GetOutputPort("distances").Eval(ctx), ref.distances, rtol=1e-12)
    np.testing.assert_allclose(system.GetOutputPort("wrenches").Eval(ctx), ref.wrenches.ravel(), rtol=1e-12)
    assert np.any(ref.c_acc != 0)
    system.set_enabled(ctx, "obstacle", False)
    assert np.all(system.GetOutputPort("coupling_acceleration").Eval(ctx) == 0)
    np.testing.assert_allclose(system.GetOutputPort("distances").Eval(ctx), ref.distances, rtol=1e-12)
    with pytest.raises(InputError, match="no shape named"):
        system.set_enabled(ctx, "wall", False)


def test_diagram_builds_with_sampled_coupling(straight):
    dmp, _ = straight
    diagram, canonical, system, coupling = build_coupled_cdmp_diagram(dmp, _field_exp1(), period=0.002)
    assert coupling.period == 0.002
    assert {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())} >= {
        "pose", "distances", "wrenches", "coupling_acceleration", "coupling_velocity"}


def test_task_warns_when_a_coupled_skill_is_held_short_of_its_goal():
    """A field that brakes the move in front of the example's block leaves the
    move short of its goal; the hand-over must say so. The lifting gains of
    the main job do not."""
    import warnings as _w

    from lfdia_drake.apps import example_job as ej
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration.csv_format import read_demonstration
    from lfdia_drake.common.errors import LfdiaWarning
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from lfdia_drake.mtm.learning import learn_task
    from lfdia_drake.mtm.reproduction import reproduce

    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    scenario = load_builtin_scenario(ej.SCENARIO)
    kin = CollisionModel(scenario).kinematics
    relocation = ej.relocation_of(task)
    move = [s.name for s in task.skills].index("move")

    def handover_warnings(gains):
        saved = dict(ej.BLOCK_GAINS["block"])
        ej.BLOCK_GAINS["block"].update(gains)
        try:
            field = ej.block_field(scenario, kin)
        finally:
            ej.BLOCK_GAINS["block"].clear()
            ej.BLOCK_GAINS["block"].update(saved)
        with _w.catch_warnings(record=True) as caught:
            _w.simplefilter("always")
            reproduce(task, mode="industrial", relocation=relocation, couplings={move: field.coupling()})
        return [str(w.message) for w in caught if issubclass(w.category, LfdiaWarning) and "handover" in str(w.message)]

    braking = handover_warnings({"lam": [10.0] * 3 + [0.0] * 3})
    assert braking and "'move'" in braking[0]
    assert handover_warnings({}) == []
