"""Behaviour of the CDMP core: imitation, convergence, scaling, rotations."""

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.cdmp.single import imitation_errors
from tests.cdmp_fixtures import fixed_axis_demo, min_jerk, wavy_demo


@pytest.fixture(scope="module")
def demo30():
    return wavy_demo(30.0)


@pytest.fixture(scope="module")
def dmp30(demo30):
    t, p, q = demo30
    return CartesianDmp.fit(t, p, q, n_basis=100, stiffness=100)


def test_imitation_error_falls_with_n_basis(demo30):
    """Measured on this 30 s, 100 Hz path: RMS position error 44.6 mm at
    N = 10 and 0.63 mm at N = 200 (orientation 7.1 and 0.03 deg); on the
    shipped noisy pick-and-place demo 66.5 and 5.7 mm (docs/benchmarks.md)."""
    t, p, q = demo30
    errs = {n: imitation_errors(CartesianDmp.fit(t, p, q, n_basis=n, stiffness=100), t, p, q)
            for n in (10, 50, 200)}
    rms = [errs[n]["rms_position_m"] for n in (10, 50, 200)]
    assert rms[0] > rms[1] > rms[2]
    assert rms[2] < 1e-3  # sub-millimetre with 200 RBFs on a smooth 30 s path
    rot_rms = [errs[n]["rms_orientation_rad"] for n in (10, 50, 200)]
    assert rot_rms[0] > rot_rms[2] and rot_rms[2] < np.radians(0.2)


def test_global_least_squares_imitates_better_than_lwr_at_low_n(demo30):
    t, p, q = demo30
    lwr = imitation_errors(CartesianDmp.fit(t, p, q, n_basis=50, stiffness=100), t, p, q)
    lsq = imitation_errors(CartesianDmp.fit(t, p, q, n_basis=50, stiffness=100, weights_method="lstsq"), t, p, q)
    assert lsq["rms_position_m"] < lwr["rms_position_m"]


@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_converges_to_goal(dmp30, method):
    r = dmp30.rollout(dt=0.01, duration=3 * dmp30.tau, method=method)
    assert np.linalg.norm(r.positions[-1] - dmp30.p_goal) < 1e-4
    assert rot.angle_between(r.quaternions[-1], dmp30.q_goal) < 1e-4
    assert np.linalg.norm(r.velocities[-1]) < 1e-4


def test_start_equal_to_goal_still_moves_and_returns():
    t = np.arange(0, 10.001, 0.01)
    m = min_jerk(t / 10)
    p = np.stack([0.4 + 0.1 * np.sin(2 * np.pi * m), 0.1 * (1 - np.cos(2 * np.pi * m)), 0.3 + 0 * m], 1)
    q = rot.from_axis_angle([0, 0, 1], 0.4 * np.sin(2 * np.pi * m))
    dmp = CartesianDmp.fit(t, p, q, n_basis=60, stiffness=100)
    err = imitation_errors(dmp, t, p, q)
    assert err["rms_position_m"] < 2e-3  # the loop is reproduced, not collapsed
    r = dmp.rollout(dt=0.01, duration=30.0)
    assert np.ptp(r.positions[:, 1]) > 0.15
    assert np.linalg.norm(r.positions[-1] - p[0]) < 1e-4


def test_spatial_scaling_reaches_new_goal_and_deviation_is_monotone_blend(dmp30):
    """Topological similarity: the change of path caused by new start/goal is a
    monotone blend from the start offset to the goal offset, per axis."""
    d_start = np.array([0.03, -0.02, 0.03])
    d_goal = np.array([0.1, 0.05, -0.04])
    base = dmp30.rollout(dt=0.01)
    moved = dmp30.rollout(dt=0.01, p_start=dmp30.p_start + d_start, p_goal=dmp30.p_goal + d_goal,
                          duration=3 * dmp30.tau)
    assert np.linalg.norm(moved.positions[-1] - (dmp30.p_goal + d_goal)) < 1e-4
    delta = moved.positions[: len(base.t)] - base.positions
    np.testing.assert_allclose(delta[0], d_start, atol=1e-12)
    for j in range(3):
        steps = np.diff(delta[:, j]) * np.sign(d_goal[j] - d_start[j])
        assert np.all(steps > -1e-12)
        lo, hi = sorted((d_start[j], d_goal[j]))
        assert np.all((delta[:, j] > lo - 1e-9) & (delta[:, j] < hi + 1e-9))


def test_new_goal_orientation_is_reached(dmp30):
    q_goal = rot.multiply(rot.from_axis_angle([0, 1, 0], 0.5), dmp30.q_goal)
    q_start = rot.multiply(rot.from_axis_angle([1, 0, 0], -0.3), dmp30.q_start)
    r = dmp30.rollout(dt=0.01, q_start=q_start, q_goal=q_goal, duration=3 * dmp30.tau)
    assert rot.angle_between(r.quaternions[0], q_start) < 1e-12
    assert rot.angle_between(r.quaternions[-1], q_goal) < 1e-4


def test_temporal_scaling_half_tau_same_path_half_time(dmp30):
    full = dmp30.rollout(dt=0.02)
    half = dmp30.rollout(dt=0.01, tau=dmp30.tau / 2)
    assert half.t[-1] == pytest.approx(full.t[-1] / 2)
    np.testing.assert_allclose(half.positions, full.positions, atol=1e-12)
    np.testing.assert_allclose(half.velocities, 2 * full.velocities, atol=1e-10)
    assert np.max(rot.angle_between(half.quaternions, full.quaternions)) < 1e-10


def test_quaternions_stay_unit(dmp30):
    r = dmp30.rollout(dt=0.01, q_goal=rot.from_rpy(2.5, -0.4, 1.0), duration=40.0)
    np.testing.assert_allclose(np.linalg.norm(r.quaternions, axis=1), 1.0, atol=1e-12)


def test_sign_flips_in_demonstration_give_same_result(demo30):
    t, p, q = demo30
    flipped = q.copy()
    rng = np.random.default_rng(3)
    flipped[rng.random(len(q)) < 0.3] *= -1.0
    a = CartesianDmp.fit(t, p, q, n_basis=40, stiffness=100)
    b = CartesianDmp.fit(t, p, flipped, n_basis=40, stiffness=100)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-9)
    ra, rb = a.rollout(dt=0.01), b.rollout(dt=0.01)
    assert np.max(rot.angle_between(ra.quaternions, rb.quaternions)) < 1e-9


@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_fixed_axis_rotation_equals_1d_translational_system(method):
    """NOTES erratum 4: rotating about one axis is the 1-D system on the angle,
    also with a changed start (the consistent goal-scaling sign)."""
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    t, theta, q = fixed_axis_demo(axis, 0.2, 1.4)
    positions = np.zeros((len(t), 3))
    positions[:, 0] = theta  # the angle profile as a translation (units aside)
    dmp = CartesianDmp.fit(t, positions, q, n_basis=30, stiffness=100)
    theta_start = -0.3
    r = dmp.rollout(dt=0.01, method=method, p_start=[theta_start, 0, 0],
                    q_start=rot.from_axis_angle(axis, theta_start))
    rv = rot.quaternion_to_rotation_vector(r.quaternions)
    angle = rv @ axis
    np.testing.assert_allclose(np.cross(rv, axis), 0.0, atol=1e-12)  # stays on the axis
    np.testing.assert_allclose(angle, r.positions[:, 0], atol=1e-10)
    # No acceleration jump from the start change: at t = 0 the goal-scaling
    # term cancels the spring, so the first step is that of the unchanged start.
    # Euler's first step is exactly dt * acceleration(0) / tau.
    kw = dict(dt=0.01, duration=0.02, method="euler")
    first = dmp.rollout(p_start=[theta_start, 0, 0], q_start=rot.from_axis_angle(axis, theta_start), **kw)
    np.testing.assert_allclose(first.z[1], dmp.rollout(**kw).z[1], atol=1e-12)


def test_linear_fast_path_equals_literal_stepping(dmp30):
    zero = lambda state: (np.zeros(6), np.zeros(6))  # noqa: E731
    for method in ("rk4", "euler"):
        a = dmp30.rollout(dt=0.05, method=method, p_start=dmp30.p_start + 0.01)
        b = dmp30.rollout(dt=0.05, method=method, p_start=dmp30.p_start + 0.01, coupling=zero)
        np.testing.assert_allclose(a.y, b.y, atol=1e-12)
        np.testing.assert_allclose(a.z, b.z, atol=1e-12)


def test_rk4_is_more_accurate_than_euler(dmp30):
    ref = dmp30.rollout(dt=0.001).positions[::20]
    e_rk4 = np.abs(dmp30.rollout(dt=0.02).positions - ref).max()
    e_eul = np.abs(dmp30.rollout(dt=0.02, method="euler").positions - ref).max()
    assert e_rk4 < 1e-3 * e_eul


def test_constant_coupling_gives_closed_form_steady_state(dmp30):
    """tau dz = -K y - D z + c_acc and tau dy = z + c_vel settle at
    y = c_acc / K (acceleration level) and y = D c_vel / K (velocity level)."""
    c_acc = np.array([5.0, 0, 0, 0, 0, 0])
    c_vel = np.array([0, 0, 0, 0, 0, 0.02])
    r = dmp30.rollout(dt=0.01, duration=4 * dmp30.tau, coupling=lambda st: (c_acc, c_vel))
    y_end = r.y[-1]
    np.testing.assert_allclose(y_end[0], c_acc[0] / dmp30.stiffness[0], atol=1e-6)
    np.testing.assert_allclose(y_end[5], dmp30.damping[5] * c_vel[5] / dmp30.stiffness[5], atol=1e-6)
    np.testing.assert_allclose(r.coupling_acceleration[10], c_acc)


def test_coupling_sees_consistent_state(dmp30):
    seen = []

    def spy(state):
        seen.append((state.p.copy(), state.q.copy(), state.v.copy(), state.omega.copy()))
        return np.zeros(6), np.zeros(6)

    r = dmp30.rollout(dt=0.1, method="euler", coupling=spy)
    p, q, v, w = seen[7]
    np.testing.assert_allclose(p, r.positions[7], atol=1e-12)
    assert rot.angle_between(q, r.quaternions[7]) < 1e-12
    np.testing.assert_allclose(v, r.velocities[7], atol=1e-12)
    np.testing.assert_allclose(w, r.angular_velocities[7], atol=1e-12)


def test_angular_velocity_matches_finite_difference_of_quaternions(dmp30):
    r = dmp30.rollout(dt=0.001, duration=5.0)
    k = np.arange(100, 4900, 250)
    dq = (r.quaternions[k + 1] - r.quaternions[k - 1]) / 0.002
    omega_fd = 2 * rot.multiply(dq, rot.conjugate(r.quaternions[k]))[:, 1:]
    np.testing.assert_allclose(omega_fd, r.angular_velocities[k], atol=1e-5)
    v_fd = (r.positions[k + 1] - r.positions[k - 1]) / 0.002
    np.testing.assert_allclose(v_fd, r.velocities[k], atol=1e-5)


def test_noisy_demo_settles_after_tau_thanks_to_rest_padding():
    """On the shipped noisy 30 s demonstration the motion must not wander
    away from the goal after t = tau (see CartesianDmp.fit, rest_padding)."""
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration.csv_format import read_demonstration

    demo = read_demonstration(example_path("pick_and_place.csv"))
    dev = demo.device

    def wander(rest_padding, n_basis):
        dmp = CartesianDmp.fit(demo.t, dev.positions, dev.quaternions, n_basis=n_basis, stiffness=100,
                               rest_padding=rest_padding)
        r = dmp.rollout(dt=0.01, tau=20.0, duration=50.0)
        after = r.t >= 25.0
        return np.linalg.norm(r.positions[after] - dmp.p_goal, axis=1).max()

    # Measured: 1.6 mm (N=60) and 12 mm (N=200) padded, against 12 cm and
    # 41 cm without. At N=200 the last basis spans only ~0.15 s of the
    # demonstration, whose acceleration noise tau^2/K amplifies (30 s demo).
    for n, limit in ((60, 5e-3), (200, 2e-2)):
        padded, bare = wander(0.1, n), wander(0.0, n)
        assert padded < limit
        assert bare > 5 * padded


@pytest.mark.parametrize("n_basis", [1, 9, 41, 42, 200])
def test_forcing_equals_the_dense_feature_product(n_basis):
    """The forcing (windowed, or all functions at once for small N) is ``features @ w`` (eq. 3.3)
    with the features ``psi_n s / sum psi`` written out here."""
    from lfdia_drake.cdmp.basis import RbfBasis

    basis = RbfBasis(n_basis)
    w = np.random.default_rng(n_basis).normal(scale=50.0, size=(n_basis, 6))
    s = np.exp(-np.linspace(0.0, 12.0, 301))  # past the last centre too
    psi = np.exp(-basis.widths * (s[:, None] - basis.centers) ** 2)
    dense = (psi * (s / psi.sum(axis=1))[:, None]) @ w
    # rows where the sum of psi underflows in this naive form are left out
    ok = psi.sum(axis=1) > 1e-200
    # all functions at once (N <= 41): to rounding; the window leaves out terms of ~1e-10
    atol = 1e-10 if n_basis <= 2 * basis.WINDOW + 1 else 1e-7
    np.testing.assert_allclose(basis.evaluate(s, w)[ok], dense[ok], rtol=1e-10, atol=atol)


def test_angular_velocity_of_one_state_equals_the_batched_form():
    from lfdia_drake.cdmp.state import angular_velocity

    rng = np.random.default_rng(3)
    e, de = rng.normal(size=(40, 3)), rng.normal(size=(40, 3))
    e[:3] *= 1e-9  # the small-angle branch
    single = np.array([angular_velocity(a, b) for a, b in zip(e, de)])
    np.testing.assert_allclose(single, angular_velocity(e, de), atol=1e-14)
    # omega = J_l(-e) (-de/dt): against the left Jacobian's matrix form
    np.testing.assert_allclose(single[5], -rot.left_jacobian(-e[5]) @ de[5], atol=1e-14)
