"""Fixed-step integration of a :class:`~lfdia_drake.cdmp.model.CartesianDmp`.

Two methods:

``"euler"``
    Explicit Euler at step ``dt`` on phase and transformation systems: the
    scheme the thesis' tables were produced with (dt = sample time).
``"rk4"``
    Classical Runge-Kutta on the transformation systems, with the phase in
    closed form ``s = exp(-alpha_s t / tau)`` (the canonical system is
    linear and decoupled, so this is its exact solution).

Without coupling the transformation systems are linear with constant
coefficients, so one step of either method is the affine map
``X_{k+1} = P X_k + u_k`` per dimension (X = (y, z)). The maps are formed
once and the inputs ``u_k`` for all steps in one vectorised pass; results
are the same as stepping the method literally (tested), only faster. With a
coupling callable the method is stepped literally, calling the coupling at
every stage.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.state import DmpState, Rollout, angular_velocity
from lfdia_drake.cdmp.basis import check_positive, euler_phase
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.values import MAX_DURATION_S

#: Most steps of one rollout (an hour at 2 ms is 1.8e6).
MAX_ROLLOUT_STEPS = 2_000_000

METHODS = ("rk4", "euler")


def _resolve(dmp, tau, p_start, q_start, p_goal, q_goal, duration, dt):
    tau = dmp.tau if tau is None else check_positive(tau, name="tau")
    dt = check_positive(dt, name="dt")
    duration = tau if duration is None else check_positive(duration, name="duration")
    p_start = dmp.p_start if p_start is None else _vec3(p_start, "p_start")
    p_goal = dmp.p_goal if p_goal is None else _vec3(p_goal, "p_goal")
    q_start = dmp.q_start if q_start is None else _unit(q_start, "q_start")
    q_goal = dmp.q_goal if q_goal is None else _unit(q_goal, "q_goal")
    for name, v in (("tau", tau), ("duration", duration)):
        if v > MAX_DURATION_S:
            raise InputError(f"{name} = {v:g} s is more than {MAX_DURATION_S:g} s (MAX_DURATION_S)")
    if duration / dt > MAX_ROLLOUT_STEPS:  # refused before the arrays are allocated (1e9 steps ask 45 GiB)
        raise InputError(f"duration {duration:g} s at dt = {dt:g} s is {duration / dt:.3g} steps, more than "
                         f"MAX_ROLLOUT_STEPS = {MAX_ROLLOUT_STEPS:g}; use a larger dt")
    n_steps = max(1, int(round(duration / dt)))
    return tau, dt, n_steps, p_start, q_start, p_goal, q_goal


def _vec3(v, name):
    v = np.asarray(v, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be 3 finite values in m; got {v!r}")
    return v


def _unit(q, name):
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise InputError(f"{name} must be a quaternion (w, x, y, z); got {q!r}")
    return rot.check_unit(q, name=name)


def rollout(dmp, *, dt, tau=None, p_start=None, q_start=None, p_goal=None, q_goal=None,
            duration=None, coupling=None, method: str = "rk4") -> Rollout:
    """Integrate ``dmp`` from a start to a goal pose.

    Parameters
    ----------
    dt : float, s. Step and output sample time.
    tau : float, s. Temporal scale; default the demonstration's duration.
    p_start, p_goal : (3,) m; q_start, q_goal : (4,) unit (w, x, y, z).
        Default: the demonstrated ones.
    duration : float, s. Time integrated; default ``tau``.
    coupling : callable ``coupling(state: DmpState) -> (c_acc (6,), c_vel (6,))``
        or None. Called at every integration stage.
    method : "rk4" or "euler".
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}; got {method!r}")
    tau, dt, n, p_start, q_start, p_goal, q_goal = _resolve(
        dmp, tau, p_start, q_start, p_goal, q_goal, duration, dt)
    y0 = dmp.initial_error(p_start, q_start, p_goal, q_goal)
    t = dt * np.arange(n + 1)
    if method == "euler":
        s = euler_phase(n, dt=dt, tau=tau, alpha_s=dmp.alpha_s)
    else:
        s = np.exp(-dmp.alpha_s * t / tau)
    if coupling is None:
        y, z = _linear_rollout(dmp, y0, s, tau, dt, method)
        c_acc = np.zeros((n + 1, 6))
        c_vel = np.zeros((n + 1, 6))
    else:
        y, z, c_acc, c_vel = _coupled_rollout(dmp, y0, t, s, tau, dt, method, coupling, p_goal, q_goal)
    dy = (z + c_vel) / tau
    positions = y[:, :3] + p_goal
    quaternions = rot.multiply(rot.rotation_vector_to_quaternion(-y[:, 3:]), q_goal)
    return Rollout(t=t, positions=positions, quaternions=quaternions, velocities=dy[:, :3],
                   angular_velocities=angular_velocity(y[:, 3:], dy[:, 3:]), phase=s, y=y, z=z,
                   coupling_acceleration=c_acc, coupling_velocity=c_vel, tau=tau, method=method)


def transformation_system_matrices(dmp, tau):
    """Per-dimension ``A`` (6, 2, 2) of ``dX/dt = A X + B`` with X = (y, z).

    The linear part of the transformation systems (eqs. (3.5), (3.6)) at time
    scale ``tau`` (s); shared by the NumPy rollout and the CDMP LeafSystem.
    """
    K, D = dmp.stiffness, dmp.damping
    A = np.zeros((6, 2, 2))
    A[:, 0, 1] = 1.0 / tau
    A[:, 1, 0] = -K / tau
    A[:, 1, 1] = -D / tau
    return A


def linear_step_maps(A, h, method):
    """One step of ``h`` s as ``X+ = P X + G0 B(t) + Gm B(t+h/2) + G1 B(t+h)``; each (6, 2, 2).

    ``method``: "euler" or "rk4" (RK4 written as linear maps of the state and
    of the forcing at the step's start, middle and end).
    """
    eye = np.broadcast_to(np.eye(2), A.shape)
    if method == "euler":
        zero = np.zeros_like(A)
        return eye + h * A, h * eye, zero, zero
    # RK4 stages as linear maps of (X, B0, Bm, B1).
    k1 = (A, eye, 0 * A, 0 * A)
    k2 = tuple(A @ (h / 2 * k) for k in k1)
    k2 = (A + k2[0], k2[1], k2[2] + eye, k2[3])
    k3 = tuple(A @ (h / 2 * k) for k in k2)
    k3 = (A + k3[0], k3[1], k3[2] + eye, k3[3])
    k4 = tuple(A @ (h * k) for k in k3)
    k4 = (A + k4[0], k4[1], k4[2], k4[3] + eye)
    comb = [h / 6 * (a + 2 * b + 2 * c + d) for a, b, c, d in zip(k1, k2, k3, k4)]
    return eye + comb[0], comb[1], comb[2], comb[3]


def _linear_rollout(dmp, y0, s, tau, dt, method):
    n = len(s) - 1
    A = transformation_system_matrices(dmp, tau)
    P, G0, Gm, G1 = linear_step_maps(A, dt, method)
    K = dmp.stiffness
    # B = (0, b/tau) with b = K (y0 s + f(s)); only column 1 of each G acts.
    b = K * (np.outer(s, y0) + dmp.forcing(s)) / tau  # (n+1, 6)
    u = G0[None, :, :, 1] * b[:-1, :, None] + G1[None, :, :, 1] * b[1:, :, None]  # (n, 6, 2)
    if method == "rk4":
        s_mid = s[:-1] * np.exp(-dmp.alpha_s * dt / (2.0 * tau))
        b_mid = K * (np.outer(s_mid, y0) + dmp.forcing(s_mid)) / tau
        u += Gm[None, :, :, 1] * b_mid[:, :, None]
    X = np.empty((n + 1, 6, 2))
    X[0, :, 0] = y0
    X[0, :, 1] = 0.0
    # The recurrence itself: a tight loop of 2x2 products per dimension.
    p00, p01, p10, p11 = P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1]
    yk, zk = X[0, :, 0].copy(), X[0, :, 1].copy()
    for k in range(n):
        yk, zk = p00 * yk + p01 * zk + u[k, :, 0], p10 * yk + p11 * zk + u[k, :, 1]
        X[k + 1, :, 0] = yk
        X[k + 1, :, 1] = zk
    return X[:, :, 0], X[:, :, 1]


def _coupled_rollout(dmp, y0, t, s, tau, dt, method, coupling, p_goal, q_goal):
    n = len(t) - 1
    y = np.empty((n + 1, 6))
    z = np.empty((n + 1, 6))
    c_acc = np.zeros((n + 1, 6))
    c_vel = np.zeros((n + 1, 6))
    y[0], z[0] = y0, 0.0
    K, D = dmp.stiffness, dmp.damping
    # The phase is known in closed form at every stage, so the goal-scaling
    # and forcing terms are evaluated for all stages at once, up front.
    b = K * (np.outer(s, y0) + dmp.forcing(s))
    s_mid = s[:-1] * np.exp(-dmp.alpha_s * dt / (2.0 * tau))
    b_mid = K * (np.outer(s_mid, y0) + dmp.forcing(s_mid)) if method == "rk4" else None

    def deriv(tk, sk, bk, yk, zk):
        ca, cv = _call_coupling(coupling, DmpState(tk, sk, yk, zk, tau, p_goal, q_goal))
        return (zk + cv) / tau, (bk - K * yk - D * zk + ca) / tau, ca, cv

    for k in range(n):
        dy1, dz1, ca, cv = deriv(t[k], s[k], b[k], y[k], z[k])
        c_acc[k], c_vel[k] = ca, cv
        if method == "euler":
            y[k + 1] = y[k] + dt * dy1
            z[k + 1] = z[k] + dt * dz1
            continue
        h2 = dt / 2
        dy2, dz2, _, _ = deriv(t[k] + h2, s_mid[k], b_mid[k], y[k] + h2 * dy1, z[k] + h2 * dz1)
        dy3, dz3, _, _ = deriv(t[k] + h2, s_mid[k], b_mid[k], y[k] + h2 * dy2, z[k] + h2 * dz2)
        dy4, dz4, _, _ = deriv(t[k + 1], s[k + 1], b[k + 1], y[k] + dt * dy3, z[k] + dt * dz3)
        y[k + 1] = y[k] + dt / 6 * (dy1 + 2 * dy2 + 2 * dy3 + dy4)
        z[k + 1] = z[k] + dt / 6 * (dz1 + 2 * dz2 + 2 * dz3 + dz4)
    ca, cv = _call_coupling(coupling, DmpState(t[n], s[n], y[n], z[n], tau, p_goal, q_goal))
    c_acc[n], c_vel[n] = ca, cv
    return y, z, c_acc, c_vel


def _call_coupling(coupling, state):
    out = coupling(state)
    try:
        ca, cv = out
        ca = np.asarray(ca, dtype=float).reshape(6)
        cv = np.asarray(cv, dtype=float).reshape(6)
    except (TypeError, ValueError):
        raise InputError("coupling must return (c_acc (6,), c_vel (6,))") from None
    if not np.isfinite(ca.sum() + cv.sum()):
        raise InputError(f"coupling returned non-finite values at t = {state.t:.6g} s")
    return ca, cv
