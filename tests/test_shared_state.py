"""Fields and systems hold no state across rollouts, contexts or simulations."""

import dataclasses
import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.common.value import AbstractValue

from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import LfdiaWarning
from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.systems.superquadric_coupling import SuperquadricCoupling

EE = EndEffectorShape.make([0.05, 0.05, 0.1], [1, 1])


def _shapes():
    return [FieldShape(Superquadric.make([0.1, 0.5, 0.1], [0.1, 0.1], [0.5, 0.0, 0.0], name="block"),
                       "obstacle", lam=[2.0] * 3 + [10.0] * 3, iota=1.0, eta=1.0),
            FieldShape(Superquadric.make([0.05, 0.05, 0.05], [1, 1], [1.0, 0.0, 0.0], name="goal"),
                       "goal", kappa=[5.0] * 6, c0=0.8)]


def _clamp_warnings(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn()
    return [w for w in caught if issubclass(w.category, LfdiaWarning) and "penetrates" in str(w.message)]


def test_switching_a_shape_off_leaves_other_fields_and_the_shapes_alone():
    shapes = _shapes()
    a, b = PotentialField(EE, shapes), PotentialField(EE, shapes)
    a.set_enabled("block", False)
    assert shapes[0].enabled and b.names == ["block", "goal"] and a.names == ["goal"]
    v = np.array([1.0, 0, 0, 0, 0, 0])
    assert b.evaluate(np.array([0.2, 0, 0]), np.eye(3), np.zeros(3), v).c_acc[0] < 0.0


def test_every_rollout_through_an_obstacle_warns_again():
    t = np.linspace(0.0, 2.0, 201)
    p = np.outer(t / 2.0, [1.0, 0.0, 0.0])
    q = np.tile([1.0, 0, 0, 0], (len(t), 1))
    dmp = CartesianDmp.fit(t, p, q, n_basis=20, stiffness=100.0)
    field = PotentialField(EE, _shapes()[:1], d_min=0.5)  # d_min so large that the path is "inside"
    run = lambda: dmp.rollout(dt=0.01, coupling=field.coupling(), method="euler")  # noqa: E731
    assert len(_clamp_warnings(run)) == 1
    assert len(_clamp_warnings(run)) == 1  # not silenced by the first rollout


def _set_inputs(system, ctx, p, q, z, tau):
    q_goal = np.array([1.0, 0, 0, 0])
    y = np.concatenate([p - [1.0, 0, 0], rot.orientation_error(q_goal, q)])
    system.GetInputPort("pose").FixValue(ctx, rot.to_rigid_transform(p, q))
    system.GetInputPort("error_state").FixValue(ctx, np.concatenate([y, z]))
    system.GetInputPort("tau").FixValue(ctx, [tau])
    return y


def test_two_contexts_of_one_coupling_system_are_independent():
    field = PotentialField(EE, _shapes())
    system = SuperquadricCoupling(field, period=None)
    c1, c2 = system.CreateDefaultContext(), system.CreateDefaultContext()
    cases = {id(c1): (np.array([0.25, 0.02, 0.0]), rot.from_axis_angle([0, 0, 1], 0.3),
                      np.array([1.0, 0.1, 0, 0, 0, 0.2]), 5.0),
             id(c2): (np.array([0.85, -0.05, 0.02]), rot.from_axis_angle([1, 0, 0], -0.2),
                      np.array([0.4, 0, 0.1, 0.1, 0, 0]), 2.0)}
    ys = {k: _set_inputs(system, c, *cases[id(c)]) for k, c in ((id(c1), c1), (id(c2), c2))}
    system.set_enabled(c2, "goal", False)
    for _ in range(2):  # interleaved evaluations give each context its own answer
        for ctx in (c1, c2):
            p, q, z, tau = cases[id(ctx)]
            ref_field = PotentialField(EE, _shapes())
            if ctx is c2:
                ref_field.set_enabled("goal", False)
            y = ys[id(ctx)]
            ref = ref_field.evaluate(p, rot.to_rotation_matrix(q), y[3:], z / tau, tau)
            np.testing.assert_allclose(system.GetOutputPort("coupling_acceleration").Eval(ctx), ref.c_acc,
                                       rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(system.GetOutputPort("coupling_velocity").Eval(ctx), ref.c_vel,
                                       rtol=1e-12, atol=1e-9)
    assert np.any(system.GetOutputPort("coupling_velocity").Eval(c1) != 0)
    assert np.all(system.GetOutputPort("coupling_velocity").Eval(c2) == 0)


@pytest.mark.parametrize("period", [0.01])
def test_each_simulation_of_a_sampled_coupling_reports_penetration(period):
    field = PotentialField(EE, _shapes()[:1], d_min=0.5)
    builder = DiagramBuilder()
    system = builder.AddSystem(SuperquadricCoupling(field, period=period))
    tau = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(tau.get_output_port(), system.GetInputPort("tau"))
    pose = builder.AddSystem(ConstantValueSource(AbstractValue.Make(rot.to_rigid_transform([0.3, 0, 0], [1, 0, 0, 0]))))
    state = builder.AddSystem(ConstantVectorSource(np.r_[-0.7, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0]))
    builder.Connect(pose.get_output_port(), system.GetInputPort("pose"))
    builder.Connect(state.get_output_port(), system.GetInputPort("error_state"))
    diagram = builder.Build()

    def simulate():
        sim = Simulator(diagram)
        sim.Initialize()
        sim.AdvanceTo(0.1)

    assert len(_clamp_warnings(simulate)) == 1  # once per simulation, not at each of the 11 updates
    assert len(_clamp_warnings(simulate)) == 1  # and again in a new simulation


def test_a_tracker_rewriting_the_same_shape_poses_does_not_rebuild_the_fields(monkeypatch):
    """A tracker writes ``shape_poses`` every step; the same poses again reuse the fields built for them (a
    count of the PotentialFields the coupling builds), new poses build new ones, and two contexts at
    different poses each get the field of theirs (the closed form: a PotentialField of the moved shapes)."""
    import lfdia_drake.systems.superquadric_coupling as coupling_module

    built = []

    class Counted(PotentialField):
        def __init__(self, *args, **kwargs):
            built.append(1)
            super().__init__(*args, **kwargs)

    system = SuperquadricCoupling(PotentialField(EE, _shapes()), period=None)
    monkeypatch.setattr(coupling_module, "PotentialField", Counted)
    nominal = np.concatenate([np.r_[s.shape.p_WS, s.shape.q_WS] for s in _shapes()])
    moved = nominal.copy()
    moved[0:3] += [-0.1, 0.05, 0.0]  # the block 11 cm nearer the tool
    c1, c2 = system.CreateDefaultContext(), system.CreateDefaultContext()
    case = (np.array([0.25, 0.02, 0.0]), rot.from_axis_angle([0, 0, 1], 0.3), np.array([1.0, 0.1, 0, 0, 0, 0.2]), 5.0)
    y = {id(c): _set_inputs(system, c, *case) for c in (c1, c2)}
    out = system.GetOutputPort("coupling_acceleration")
    for _ in range(5):  # a tracker's steps: the values written again, the cache entry invalidated each time
        system.GetInputPort("shape_poses").FixValue(c1, nominal.copy())
        system.GetInputPort("shape_poses").FixValue(c2, moved.copy())
        a1, a2 = out.Eval(c1), out.Eval(c2)
    # once per poses, not per step: at the nominal poses the field of the shapes switched on (that of all of
    # them is the coupling's own), at the moved ones both (15 without the memo)
    assert len(built) == 1 + 2
    p, q, z, tau = case
    shapes = _shapes()
    ref_moved = PotentialField(EE, [dataclasses.replace(shapes[0], shape=shapes[0].shape.moved(moved[0:3], moved[3:7])),
                                    shapes[1]])
    for a, ref in ((a1, PotentialField(EE, shapes)), (a2, ref_moved)):
        want = ref.evaluate(p, rot.to_rotation_matrix(q), y[id(c1)][3:], z / tau, tau)
        np.testing.assert_allclose(a, want.c_acc, rtol=1e-12, atol=1e-9)
    assert not np.allclose(a1, a2)  # the move mattered
