"""Drake CanonicalSystem / CartesianDmpSystem against the NumPy core."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.diagrams.cdmp_diagram import build_cdmp_diagram, simulate_cdmp
from lfdia_drake.systems.canonical import CanonicalSystem
from lfdia_drake.systems.cartesian_dmp import CartesianDmpSystem
from tests.cdmp_fixtures import wavy_demo

# Tolerances of Simulator (error-controlled RK3, target accuracy 1e-8)
# against the NumPy RK4 rollout at dt = 0.01 s:
POSITION_TOL_M = 1e-6
ANGLE_TOL_RAD = 1e-6


@pytest.fixture(scope="module")
def dmp():
    t, p, q = wavy_demo(6.0)
    return CartesianDmp.fit(t, p, q, n_basis=40, stiffness=100)


def test_ports_and_sizes(dmp):
    system = CartesianDmpSystem(dmp)
    inputs = {system.get_input_port(i).get_name(): system.get_input_port(i) for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i)
               for i in range(system.num_output_ports())}
    assert set(inputs) == {"phase", "tau", "goal_pose", "coupling_acceleration", "coupling_velocity"}
    assert set(outputs) == {"pose", "pose_vector", "spatial_velocity", "phase", "error_state"}
    assert inputs["coupling_acceleration"].size() == 6 and inputs["coupling_velocity"].size() == 6
    assert outputs["error_state"].size() == 12
    canonical = CanonicalSystem(tau=2.0)
    assert canonical.GetOutputPort("phase").get_name() == "phase"


def test_canonical_phase_matches_closed_form():
    canonical = CanonicalSystem(tau=4.0, alpha_s=6.9)
    sim = Simulator(canonical)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.AdvanceTo(4.0)
    s = canonical.GetOutputPort("phase").Eval(sim.get_context())[0]
    assert s == pytest.approx(np.exp(-6.9), rel=1e-7)


def test_simulator_agrees_with_numpy_rollout(dmp):
    kw = dict(p_start=dmp.p_start + [0.03, 0.03, 0.03], q_start=rot.from_rpy(np.pi, 0.2, -0.1),
              p_goal=dmp.p_goal + [0.05, -0.05, 0.0],
              q_goal=rot.multiply(rot.from_axis_angle([0, 0, 1], 0.35), dmp.q_goal), tau=0.8 * dmp.tau)
    numpy_run = dmp.rollout(dt=0.01, **kw)
    drake_run = simulate_cdmp(dmp, dt=0.01, accuracy=1e-8, **kw)
    assert np.abs(drake_run.positions - numpy_run.positions).max() < POSITION_TOL_M
    assert rot.angle_between(drake_run.quaternions, numpy_run.quaternions).max() < ANGLE_TOL_RAD
    np.testing.assert_allclose(drake_run.phase, numpy_run.phase, atol=1e-8)


def test_constant_coupling_ports_match_numpy_coupling(dmp):
    c_acc = np.array([2.0, 0, -1.0, 0, 0.5, 0])
    c_vel = np.array([0, 0.01, 0, 0.02, 0, 0])
    diagram, canonical, system = build_cdmp_diagram(dmp)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.GetInputPort("coupling_acceleration").FixValue(ctx, c_acc)
    diagram.GetInputPort("coupling_velocity").FixValue(ctx, c_vel)
    sim.get_mutable_integrator().set_target_accuracy(1e-7)
    sim.AdvanceTo(3.0)
    p, q = rot.from_rigid_transform(diagram.GetOutputPort("pose").Eval(ctx))
    V = diagram.GetOutputPort("spatial_velocity").Eval(ctx)
    ref = dmp.rollout(dt=0.001, duration=3.0, coupling=lambda st: (c_acc, c_vel))
    np.testing.assert_allclose(p, ref.positions[-1], atol=1e-6)
    assert rot.angle_between(q, ref.quaternions[-1]) < 1e-6
    np.testing.assert_allclose(V.translational(), ref.velocities[-1], atol=1e-6)
    np.testing.assert_allclose(V.rotational(), ref.angular_velocities[-1], atol=1e-6)


def test_goal_port_change_keeps_pose_continuous_and_converges(dmp):
    diagram, canonical, system = build_cdmp_diagram(dmp)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(2.0)
    before = diagram.GetOutputPort("pose").Eval(ctx).translation().copy()
    new_goal = RigidTransform(rot.to_rigid_transform(dmp.p_goal + [0.1, 0.0, 0.05], dmp.q_goal))
    diagram.GetInputPort("goal_pose").FixValue(ctx, new_goal)
    after = diagram.GetOutputPort("pose").Eval(ctx).translation()
    np.testing.assert_allclose(after, before, atol=1e-12)
    sim.AdvanceTo(3 * dmp.tau)
    final = diagram.GetOutputPort("pose").Eval(ctx)
    np.testing.assert_allclose(final.translation(), new_goal.translation(), atol=1e-4)


def test_tau_parameter_scales_time(dmp):
    fast = simulate_cdmp(dmp, dt=0.1, tau=dmp.tau / 2, accuracy=1e-7)
    slow = simulate_cdmp(dmp, dt=0.2, accuracy=1e-7)
    np.testing.assert_allclose(fast.positions, slow.positions, atol=1e-6)


def test_pose_and_error_state_have_no_feedthrough_from_coupling(dmp):
    """A coupling system fed by pose/error_state must not form an algebraic loop."""
    system = CartesianDmpSystem(dmp)
    for out in ("pose", "pose_vector", "error_state"):
        o = system.GetOutputPort(out).get_index()
        for inp in ("coupling_acceleration", "coupling_velocity", "phase"):
            assert not system.HasDirectFeedthrough(system.GetInputPort(inp).get_index(), o), (inp, out)
    v = system.GetOutputPort("spatial_velocity").get_index()
    assert system.HasDirectFeedthrough(system.GetInputPort("coupling_velocity").get_index(), v)
    assert not system.HasDirectFeedthrough(system.GetInputPort("coupling_acceleration").get_index(), v)
