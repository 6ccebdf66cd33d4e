"""The skills' CDMPs as one discrete Drake system stepped at the control period.

:class:`SkillCdmpSystem` holds the fitted :class:`~lfdia_drake.cdmp.CartesianDmp`
of every skill and integrates the active one (input ``skill_index``) with
the classical Runge-Kutta step of the NumPy rollout
(:mod:`lfdia_drake.cdmp.rollout`), written as its affine map
``X+ = P X + G0 B(s_k) + Gm B(s_k+1/2) + G1 B(s_k+1)`` per dimension
(X = (y, z), eqs. 3.5 to 3.7 in error coordinates). Without coupling one
update is therefore the NumPy rollout's step exactly. The coupling terms
(eq. 5.26, 5.27) are read once per update and held over the step (a
discrete controller at the control period), where the NumPy rollout
calls its coupling at every Runge-Kutta stage.

tau, goal and start pose are inputs (from the :class:`SkillSequencer`), not
parameters. The state keeps the pose (p, q), not the error, so a goal that
changes during a skill moves the commanded pose without a jump. When
``skill_index`` changes the system restarts at ``start_pose`` at rest with
phase 1 (the sequencer's start pose is the CDMP's pose at the switch); at
initialisation it rests at ``start_pose``.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.state import angular_velocity
from lfdia_drake.cdmp.rollout import linear_step_maps, transformation_system_matrices  # the NumPy rollout's RK4 maps
from lfdia_drake.common.values import check_positive
from lfdia_drake.common.errors import InputError

# Discrete state layout: pose, tau-scaled velocity, phase, active skill,
# velocity, steps taken in the skill.
_P, _Q, _Z, _S, _K, _V, _J = slice(0, 3), slice(3, 7), slice(7, 13), 13, 14, slice(15, 21), 21
STATE_SIZE = 22
#: Steps of forcing values precomputed per (skill, tau) beyond tau.
_EXTRA_STEPS_FACTOR = 2.5


def _unit(q):
    return q / np.sqrt(q @ q)


_ZERO6 = np.zeros(6)
_ZERO6.flags.writeable = False


class SkillCdmpSystem(LeafSystem):
    """The CDMPs ``dmps`` (one per skill), one active at a time.

    Input ports
        ``skill_index`` (1), ``tau`` (1, s), ``goal_pose`` (7: p m, q),
        ``start_pose`` (7); ``coupling_acceleration`` and
        ``coupling_velocity`` (6 each, optional, default zero).
    Output ports (state only: no direct feedthrough)
        ``pose`` (RigidTransform X_WT), ``pose_vector`` (7), ``velocity``
        (6: v m/s then omega rad/s, world), ``phase`` (1), ``skill_index``
        (1: the skill the state belongs to, -1 before the first update),
        ``clock`` (3: that skill index, its phase s, and the control steps
        taken in it; the sequencer's measure of elapsed skill time).
    Output port ``error_state`` (12: y then z with the current goal, as
        :class:`CartesianDmpSystem`; depends on ``goal_pose``).
    """

    def __init__(self, dmps, *, period: float = 0.002):
        super().__init__()
        self._dmps = list(dmps)
        if not self._dmps:
            raise InputError("SkillCdmpSystem needs at least one CDMP")
        self.period = check_positive(period, name="period")
        x0 = np.zeros(STATE_SIZE)
        x0[_Q], x0[_S], x0[_K] = (1.0, 0.0, 0.0, 0.0), 1.0, -1.0
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        vec = {name: self.DeclareVectorInputPort(name, n) for name, n in (
            ("skill_index", 1), ("tau", 1), ("goal_pose", 7), ("start_pose", 7),
            ("coupling_acceleration", 6), ("coupling_velocity", 6))}
        self._in = vec
        state = {self.discrete_state_ticket(self._xd)}
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc=state)
        for name, n, calc in (("pose_vector", 7, self._calc_pose_vector), ("velocity", 6, self._calc_velocity),
                              ("phase", 1, self._calc_phase), ("skill_index", 1, self._calc_index),
                              ("clock", 3, self._calc_clock)):
            self.DeclareVectorOutputPort(name, n, calc, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("error_state", 12, self._calc_error_state,
                                     prerequisites_of_calc=state | {vec["goal_pose"].ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # Pure functions of their keys: safe to share between contexts.
        self._maps, self._y0, self._forcing = {}, {}, {}

    dmps = property(lambda self: list(self._dmps))

    # -- pieces of the step ---------------------------------------------------------
    def step_maps(self, k: int, tau: float):
        """``(P, Gsum, G0, Gm, G1)`` of skill k's RK4 step at ``tau``; P, Gsum
        (6, 2, 2), the G's their z-input columns (6, 2)."""
        key = (k, tau)
        if key not in self._maps:
            P, G0, Gm, G1 = linear_step_maps(transformation_system_matrices(self._dmps[k], tau), self.period, "rk4")
            self._maps[key] = (P, G0 + Gm + G1, G0[:, :, 1], Gm[:, :, 1], G1[:, :, 1])
        return self._maps[key]

    def forcing_table(self, k: int, tau: float) -> np.ndarray:
        """Forcing f (m, 3, 6) at the phases of steps j, j + 1/2, j + 1 (cached)."""
        key = (k, tau)
        table = self._forcing.get(key)
        if table is None:
            dmp = self._dmps[k]
            m = int(np.ceil(_EXTRA_STEPS_FACTOR * tau / self.period)) + 2
            h = np.arange(2 * m + 1) * 0.5
            f = dmp.forcing(np.exp(-dmp.alpha_s * h * self.period / tau))
            j = np.arange(m)
            table = self._forcing[key] = np.stack([f[2 * j], f[2 * j + 1], f[2 * j + 2]], axis=1)
        return table

    def _initial_error(self, k, start, goal):
        key = (k, start.tobytes(), goal.tobytes())
        y0 = self._y0.get(key)
        if y0 is None:
            if len(self._y0) > 64:
                self._y0.clear()
            y0 = self._y0[key] = self._dmps[k].initial_error(start[:3], start[3:], goal[:3], goal[3:])
        return y0

    def _vector(self, name, context, default):
        port = self._in[name]
        return port.Eval(context) if port.HasValue(context) else default

    def _initialize(self, context, discrete_state):
        """At rest at the ``start_pose`` input (so the pose output is valid at t = 0)."""
        x = context.get_discrete_state(self._xd).get_value().copy()
        start = self._in["start_pose"].Eval(context)
        x[_P], x[_Q], x[_Z], x[_S], x[_V], x[_J] = start[:3], _unit(start[3:]), 0.0, 1.0, 0.0, 0
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._xd).get_value().copy()
        k = int(round(self._in["skill_index"].Eval(context)[0]))
        if not 0 <= k < len(self._dmps):
            raise InputError(f"skill_index {k} out of range 0..{len(self._dmps) - 1}")
        tau = float(self._in["tau"].Eval(context)[0])
        goal = self._in["goal_pose"].Eval(context)
        start = self._in["start_pose"].Eval(context)
        if k != int(x[_K]):
            x[_P], x[_Q], x[_Z], x[_S], x[_K], x[_J] = start[:3], _unit(start[3:]), 0.0, 1.0, k, 0
        c_acc = self._vector("coupling_acceleration", context, None)
        c_vel = self._vector("coupling_velocity", context, None)
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            self.step(k, x, tau=tau, goal=goal, start=start, c_acc=c_acc, c_vel=c_vel))

    def step(self, k, x, *, tau, goal, start, c_acc=None, c_vel=None) -> np.ndarray:
        """One control period from state ``x`` of skill k: the new state."""
        dmp = self._dmps[k]
        p_goal, q_goal = goal[:3], _unit(goal[3:])
        y = np.empty(6)
        y[:3] = x[_P] - p_goal
        y[3:] = rot.orientation_error(q_goal, _unit(x[_Q]))
        z, s, j = x[_Z], x[_S], int(x[_J])
        y0 = self._initial_error(k, np.asarray(start, float), np.asarray(goal, float))
        P, Gsum, G0, Gm, G1 = self.step_maps(k, tau)
        decay = np.exp(-dmp.alpha_s * self.period / tau)
        table = self.forcing_table(k, tau)
        if j < len(table):
            f = table[j]
        else:  # a skill running on long after tau: evaluate the (vanishing) forcing directly
            f = dmp.forcing(np.array([s, s * np.sqrt(decay), s * decay]))
        phases = np.array([[s], [s * np.sqrt(decay)], [s * decay]])
        b = dmp.stiffness * (phases * y0 + f) / tau  # (3, 6): stages k, k + 1/2, k + 1
        y_new = P[:, 0, 0] * y + P[:, 0, 1] * z + G0[:, 0] * b[0] + Gm[:, 0] * b[1] + G1[:, 0] * b[2]
        z_new = P[:, 1, 0] * y + P[:, 1, 1] * z + G0[:, 1] * b[0] + Gm[:, 1] * b[1] + G1[:, 1] * b[2]
        cv = _ZERO6 if c_vel is None else c_vel
        if c_acc is not None or c_vel is not None:
            ca = _ZERO6 if c_acc is None else c_acc
            # held inputs B = (c_vel, c_acc) / tau over the step
            y_new += (Gsum[:, 0, 0] * cv + Gsum[:, 0, 1] * ca) / tau
            z_new += (Gsum[:, 1, 0] * cv + Gsum[:, 1, 1] * ca) / tau
        out = x.copy()
        out[_P] = y_new[:3] + p_goal
        out[_Q] = _unit(rot.multiply(rot.rotation_vector_to_quaternion(-y_new[3:]), q_goal))
        out[_Z], out[_S], out[_J] = z_new, s * decay, j + 1
        dy = (z_new + cv) / tau
        out[_V][:3] = dy[:3]
        out[_V][3:] = angular_velocity(y_new[3:], dy[3:])
        return out

    # -- outputs ----------------------------------------------------------------------
    def _x(self, context):
        return context.get_discrete_state(self._xd).get_value()

    def _calc_pose(self, context, output):
        x = self._x(context)
        output.set_value(RigidTransform(Quaternion(_unit(x[_Q])), x[_P]))

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(self._x(context)[:7])

    def _calc_velocity(self, context, output):
        output.SetFromVector(self._x(context)[_V])

    def _calc_phase(self, context, output):
        output.SetAtIndex(0, self._x(context)[_S])

    def _calc_index(self, context, output):
        output.SetAtIndex(0, self._x(context)[_K])

    def _calc_clock(self, context, output):
        x = self._x(context)
        output.SetFromVector([x[_K], x[_S], x[_J]])

    def _calc_error_state(self, context, output):
        x = self._x(context)
        goal = self._in["goal_pose"].Eval(context)
        y = np.concatenate([x[_P] - goal[:3], rot.orientation_error(_unit(goal[3:]), _unit(x[_Q]))])
        output.SetFromVector(np.concatenate([y, x[_Z]]))
