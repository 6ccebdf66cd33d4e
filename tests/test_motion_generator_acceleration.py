"""The MotionGenerator's joint acceleration bound (issue 19 item 3: a coupling spike the arm cannot follow).

Commands are sampled between updates and their second differences checked
against the bound; the IK solution they should follow is computed here from
the closed form (nearest branch), not taken from the generator.
"""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.kinematics import nearest_equivalent
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.systems.motion_generator import MotionGenerator

H = 0.01  # s, the closed loop's control period
A_MAX = 38.0  # rad/s^2


@pytest.fixture(scope="module")
def kin():
    return CollisionModel(load_builtin_scenario("chapter3_wall")).kinematics


def _run(kin, poses, *, a_max):
    """Commands after each of ``len(poses)`` updates, each pose held for one period."""
    q0 = np.array(load_builtin_scenario("chapter3_wall").initial_position)
    mg = MotionGenerator(kin, q_initial=q0, frame="tcp", period=H, max_acceleration_rad_s2=a_max,
                         max_tracking_error_rad=None)
    sim = Simulator(mg)
    ctx = sim.get_mutable_context()
    mg.set_initial_position(ctx, q0)
    out = []
    for k, X in enumerate(poses):
        mg.GetInputPort("pose").FixValue(ctx, X)
        sim.AdvanceTo((k + 0.5) * H)  # the update at k H has run, the next has not
        out.append(mg.GetOutputPort("position").Eval(ctx).copy())
    return np.array(out), float(mg.GetOutputPort("max_lag").Eval(ctx)[0]), mg.stop_reason(ctx)


def _ik_near(kin, X, q):
    shifted = nearest_equivalent(kin.ik(X, "tcp"), q)
    return shifted[np.argmin(np.sum((shifted - q) ** 2, axis=1))]


def _start(kin):
    return kin.fk(np.array(load_builtin_scenario("chapter3_wall").initial_position), "tcp")


def test_a_smooth_motion_is_followed_exactly(kin):
    X0 = _start(kin)
    t = np.arange(100) * H
    # 5 cm at 0.2 Hz: joint accelerations far below the bound
    poses = [RigidTransform(X0.rotation(), X0.translation() + [0.05 * np.sin(0.4 * np.pi * ti), 0, 0]) for ti in t]
    q, lag, reason = _run(kin, poses, a_max=A_MAX)
    assert reason == "ok" and lag < 1e-9
    for qi, X in zip(q, poses):
        assert np.linalg.norm(kin.fk(qi, "tcp").translation() - X.translation()) < 1e-9


def test_a_pose_step_is_followed_within_the_bound_with_a_small_overshoot(kin):
    X0 = _start(kin)
    X1 = RigidTransform(X0.rotation(), X0.translation() + [0.0, 0.0, 0.03])  # 3 cm up at once
    poses = [X0] * 3 + [X1] * 60
    q, lag, reason = _run(kin, poses, a_max=A_MAX)
    assert reason == "ok"
    acc = np.diff(q, 2, axis=0) / H**2
    assert np.abs(acc).max() <= A_MAX * (1 + 1e-9)
    target = _ik_near(kin, X1, q[2])
    start_gap = target - q[2]
    assert np.abs(start_gap).max() > 0.02  # the step needs far more than one period at the bound
    # each joint moves onto its target overshooting by less than half a period at the bound
    gaps = (target - q[3:]) * np.sign(start_gap)
    assert gaps.min() >= -0.5 * A_MAX * H**2
    np.testing.assert_allclose(q[-1], target, atol=1e-9)
    assert lag == pytest.approx(np.abs(target - q[3]).max(), rel=1e-6)
    # unbounded, the same step is taken in one period
    q_free, lag_free, _ = _run(kin, poses, a_max=None)
    np.testing.assert_allclose(q_free[3], target, atol=1e-9)
    assert lag_free == 0.0 and np.abs(np.diff(q_free, 2, axis=0)).max() / H**2 > 10 * A_MAX


def test_each_command_is_the_bounded_step_of_the_docstring(kin):
    """Every command of a jerky pose sequence against the rule written out here on arrays (the
    generator computes it on floats, issue 24): the nearest IK branch, then per joint the velocity
    reaching the target's path, closing the gap no faster than the bound can brake from, the
    change of velocity clipped to a h."""
    X0 = _start(kin)
    rng = np.random.default_rng(3)
    offsets = np.cumsum(rng.normal(0.0, 0.004, (80, 3)), axis=0)
    offsets[40:] += [0.0, 0.02, -0.01]  # a step the bound has to spread over several periods
    poses = [RigidTransform(X0.rotation(), X0.translation() + d) for d in offsets]
    q, _, reason = _run(kin, poses, a_max=A_MAX)
    assert reason == "ok"
    h, a = H, A_MAX
    q0 = np.array(load_builtin_scenario("chapter3_wall").initial_position)
    q1, q2, t_prev = q0, q0, q0  # last command, the one before, the last IK solution
    bounded = 0
    for X, qk in zip(poses, q):
        t = _ik_near(kin, X, q1)
        v_prev, v_t = (q1 - q2) / h, (t - t_prev) / h
        gap = t - q1 - h * v_t
        closing = np.minimum(np.abs(gap) / h, a * (np.sqrt(h * h / 4 + 2 * np.abs(gap) / a) - h / 2))
        dv = v_t + np.sign(gap) * closing - v_prev
        bounded += bool(np.any(np.abs(dv) > a * h))
        expected = q1 + h * (v_prev + np.clip(dv, -a * h, a * h))
        np.testing.assert_allclose(qk, expected, rtol=0, atol=1e-12)
        q1, q2, t_prev = expected, q1, t
    assert bounded >= 2  # the bound was active, not only the unbounded path tested
