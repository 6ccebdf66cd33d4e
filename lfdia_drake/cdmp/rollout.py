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
    scale ``tau`` (s).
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


# -- the transformation step: one definition for the NumPy rollouts and the Drake systems --------

#: Rows of a :func:`step_map` (each (6,), one entry per dimension).
STEP_MAP_ROWS = ("p_yy", "p_yz", "p_zy", "p_zz", "g_y0", "g_ym", "g_y1", "g_z0", "g_zm", "g_z1",
                 "c_yv", "c_ya", "c_zv", "c_za")


def step_map(dmp, tau, h, method: str = "rk4") -> np.ndarray:
    """One step of ``h`` s of the transformation systems (eqs. (3.5), (3.6)) at ``tau`` (s), (14, 6).

    Per dimension (rows :data:`STEP_MAP_ROWS`)::

        y+ = p_yy y + p_yz z + g_y0 b(t) + g_ym b(t + h/2) + g_y1 b(t + h) + c_yv c_vel + c_ya c_acc
        z+ = p_zy y + p_zz z + g_z0 b(t) + g_zm b(t + h/2) + g_z1 b(t + h) + c_zv c_vel + c_za c_acc

    with ``b = K (y0 s + f(s)) / tau`` (:func:`goal_forcing` / tau) and the
    coupling terms (eqs. 5.26, 5.27) held over the step. ``method``: "rk4"
    (classical Runge-Kutta, exact as a linear map) or "euler".
    """
    P, G0, Gm, G1 = linear_step_maps(transformation_system_matrices(dmp, tau), h, method)
    Gs = (G0 + Gm + G1) / tau
    return np.ascontiguousarray(np.stack([
        P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1], G0[:, 0, 1], Gm[:, 0, 1], G1[:, 0, 1],
        G0[:, 1, 1], Gm[:, 1, 1], G1[:, 1, 1], Gs[:, 0, 0], Gs[:, 0, 1], Gs[:, 1, 0], Gs[:, 1, 1]]))


def goal_forcing(dmp, s, y0, forcing=None) -> np.ndarray:
    """``K (y0 s + f(s))`` (m, 6): goal scaling and forcing of eq. (3.6) at phases ``s`` (m,);
    ``forcing``: f(s) (m, 6) if already known."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    return dmp.stiffness * (np.outer(s, y0) + (dmp.forcing(s) if forcing is None else forcing))


def step_input(M, b0, bm, b1, c_vel=None, c_acc=None):
    """``(u_y, u_z)``: the inputs of one :func:`step_map` ``M`` step (any leading shape, last axis 6)."""
    u_y = M[4] * b0 + M[5] * bm + M[6] * b1
    u_z = M[7] * b0 + M[8] * bm + M[9] * b1
    if c_vel is not None:
        u_y += M[10] * c_vel
        u_z += M[12] * c_vel
    if c_acc is not None:
        u_y += M[11] * c_acc
        u_z += M[13] * c_acc
    return u_y, u_z


def advance(M, y, z, u_y, u_z):
    """``(y+, z+)`` of one :func:`step_map` ``M`` step from ``(y, z)`` with inputs from :func:`step_input`."""
    return M[0] * y + M[1] * z + u_y, M[2] * y + M[3] * z + u_z


def rates(dmp, y, z, b, tau, c_acc, c_vel):
    """``(dy/dt, dz/dt)`` of eqs. (3.5), (3.6) with coupling (5.26, 5.27); ``b`` from :func:`goal_forcing`."""
    return (z + c_vel) / tau, (b - dmp.stiffness * y - dmp.damping * z + c_acc) / tau


def _linear_rollout(dmp, y0, s, tau, dt, method):
    n = len(s) - 1
    M = step_map(dmp, tau, dt, method)
    b = goal_forcing(dmp, s, y0) / tau  # (n+1, 6)
    if method == "rk4":
        b_mid = goal_forcing(dmp, s[:-1] * np.exp(-dmp.alpha_s * dt / (2.0 * tau)), y0) / tau
    else:
        b_mid = 0.0
    u_y, u_z = step_input(M, b[:-1], b_mid, b[1:])  # all steps at once: (n, 6) each
    y = np.empty((n + 1, 6))
    z = np.empty((n + 1, 6))
    y[0], z[0] = y0, 0.0
    yk, zk = y[0].copy(), z[0].copy()
    for k in range(n):  # the recurrence itself: 2x2 maps per dimension
        yk, zk = advance(M, yk, zk, u_y[k], u_z[k])
        y[k + 1] = yk
        z[k + 1] = zk
    return y, z


def _coupled_rollout(dmp, y0, t, s, tau, dt, method, coupling, p_goal, q_goal):
    n = len(t) - 1
    y = np.empty((n + 1, 6))
    z = np.empty((n + 1, 6))
    c_acc = np.zeros((n + 1, 6))
    c_vel = np.zeros((n + 1, 6))
    y[0], z[0] = y0, 0.0
    # The phase is known in closed form at every stage, so the goal-scaling
    # and forcing terms are evaluated for all stages at once, up front.
    b = goal_forcing(dmp, s, y0)
    s_mid = s[:-1] * np.exp(-dmp.alpha_s * dt / (2.0 * tau))
    b_mid = goal_forcing(dmp, s_mid, y0) if method == "rk4" else None

    def deriv(tk, sk, bk, yk, zk):
        ca, cv = _call_coupling(coupling, DmpState(tk, sk, yk, zk, tau, p_goal, q_goal))
        return (*rates(dmp, yk, zk, bk, tau, ca, cv), ca, cv)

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
