"""The skills' CDMPs as one discrete Drake system stepped at the control period.

:class:`SkillCdmpSystem` holds the fitted :class:`~lfdia_drake.cdmp.CartesianDmp`
of every skill and integrates the active one (input ``skill_index``) with
the classical Runge-Kutta step of the NumPy rollout, the affine map
:func:`lfdia_drake.cdmp.rollout.step_map` per dimension (X = (y, z),
eqs. 3.5 to 3.7 in error coordinates) that the rollout itself steps with.
Without coupling one update is therefore the NumPy rollout's step. The coupling terms
(eq. 5.26, 5.27) are read once per update and held over the step (a
discrete controller at the control period), where the NumPy rollout
calls its coupling at every Runge-Kutta stage.

tau, goal and start pose are inputs (from the :class:`SkillSequencer`), not
parameters. The state keeps the pose (p, q), not the error, so a goal that
changes during a skill moves the commanded pose without a jump. When
``skill_index`` changes the system restarts at ``start_pose`` at rest with
phase 1 (the sequencer's start pose is the CDMP's pose at the switch); at
initialisation it rests at ``start_pose``. The active skill's step map and
initial error live in the context (discrete state group ``terms``), formed
when the skill, tau, goal or start pose changes.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.memo import BoundedMemo
from lfdia_drake.cdmp.state import left_jacobian_neg_apply
from lfdia_drake.cdmp.rollout import STEP_MAP_ROWS, step_map
from lfdia_drake.common.values import check_positive
from lfdia_drake.common.errors import InputError
from lfdia_drake.systems.state_views import span

#: The state: pose (p, q), tau-scaled velocity z, phase s, active skill k
#: (-1 before the first update), velocity (v m/s, omega rad/s, world) and
#: the control steps j taken in the skill.
CdmpState = namedview("CdmpState", ["p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z"]
                      + [f"z_{i}" for i in range(6)] + ["s", "k"]
                      + ["v_x", "v_y", "v_z", "w_x", "w_y", "w_z", "j"])
STATE_SIZE = len(CdmpState.get_fields())
#: The active skill's step terms: tau (s), y0 (6), the goal and start poses
#: (7 each) they were formed for, and the step map (14 x 6, row-major).
StepTerms = namedview("StepTerms", ["tau"] + [f"y0_{i}" for i in range(6)] + [f"goal_{i}" for i in range(7)]
                      + [f"start_{i}" for i in range(7)]
                      + [f"{row}_{i}" for row in STEP_MAP_ROWS for i in range(6)])


_P, _Q, _Z, _V = (span(CdmpState, n, c) for n, c in (("p_x", 3), ("q_w", 4), ("z_0", 6), ("v_x", 6)))
_S, _K, _J = (CdmpState.get_fields().index(n) for n in ("s", "k", "j"))
_Y0, _GOAL, _START = (span(StepTerms, n, c) for n, c in (("y0_0", 6), ("goal_0", 7), ("start_0", 7)))
_MAP = slice(StepTerms.get_fields().index("p_yy_0"), len(StepTerms.get_fields()))


#: The state output ports and the state entries each copies, in order.
_STATE_VIEWS = (("pose_vector", (_P, _Q)), ("velocity", (_V,)), ("phase", (_S,)), ("skill_index", (_K,)),
                ("clock", (_K, _S, _J)))


def _view(x, parts) -> list:
    """The entries ``parts`` (indices or slices) of the state ``x`` (a list or array), as one list."""
    out = []
    for part in parts:
        if isinstance(part, slice):
            out.extend(x[part])
        else:
            out.append(x[part])
    return list(out)


#: Length of the forcing tables, in multiples of tau (a braked skill runs on past tau).
_TABLE_TAUS = 2.5


def _unit(q):
    return q / math.sqrt(q @ q)


def _unit_floats(q) -> list:
    """:func:`_unit` as a list of floats. The norm stays NumPy's dot product (which rounds
    differently from a sum of squares in floats): the same bits as the array version."""
    q = np.asarray(q, dtype=float)
    n = math.sqrt(q @ q)
    return [v / n for v in q.tolist()]


def _floats(v) -> list:
    """A vector as a list of floats (a NumPy array or a list already)."""
    return v.tolist() if isinstance(v, np.ndarray) else list(v)


_MEMO_SIZE = 16  # entries a memo keeps (a tracked goal moving at every step must not grow it)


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
    Discrete state: :data:`CdmpState` and the step terms :data:`StepTerms`.
    ``taus`` (s, one per skill, optional): the temporal scales the sequencer
    will send; their forcing values are tabulated at construction (the same
    values, evaluated once instead of at every step).
    """

    def __init__(self, dmps, *, period: float = 0.002, taus=None):
        super().__init__()
        self._dmps = list(dmps)
        if not self._dmps:
            raise InputError("SkillCdmpSystem needs at least one CDMP")
        self.period = check_positive(period, name="period")
        # Forcing tables for the taus the sequencer will send (construction data, not a
        # cache): f at steps j, j + 1/2, j + 1; any other tau evaluates f per step.
        self._tables = [None] * len(self._dmps) if taus is None else [
            (check_positive(float(tau), name=f"taus[{k}]"), table, table.tolist())
            for k, (dmp, tau) in enumerate(zip(self._dmps, taus, strict=True))
            for table in (self._forcing_table(dmp, float(tau)),)]
        self._stiffness = [np.broadcast_to(np.asarray(dmp.stiffness, float), (6,)).tolist() for dmp in self._dmps]
        # pure-function memos of the step's per-skill constants (see _prepared); not state
        self._prepared_memo, self._goal_memo = BoundedMemo(_MEMO_SIZE), BoundedMemo(_MEMO_SIZE)
        self._error_memo = (None, None)
        x0 = CdmpState(np.zeros(STATE_SIZE))
        x0.q_w, x0.s, x0.k = 1.0, 1.0, -1.0
        self._xd = self.DeclareDiscreteState(BasicVector(x0[:]))
        self._terms = self.DeclareDiscreteState(len(StepTerms.get_fields()))
        vec = {name: self.DeclareVectorInputPort(name, n) for name, n in (
            ("skill_index", 1), ("tau", 1), ("goal_pose", 7), ("start_pose", 7),
            ("coupling_acceleration", 6), ("coupling_velocity", 6))}
        self._in = vec
        state = {self.discrete_state_ticket(self._xd)}
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc=state)
        # Outputs that are parts of the state come from copies of those parts, written with the state
        # (state output ports: Drake copies them without calling Python, issue 24).
        self._views = []
        for name, parts in _STATE_VIEWS:
            group = self.DeclareDiscreteState(BasicVector(_view(x0[:], parts)))
            self._views.append((group, parts))
            self.DeclareStateOutputPort(name, group)
        self.DeclareVectorOutputPort("error_state", 12, self._calc_error_state,
                                     prerequisites_of_calc=state | {vec["goal_pose"].ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)

    dmps = property(lambda self: list(self._dmps))

    def _forcing_table(self, dmp, tau) -> np.ndarray:
        """Forcing f (m, 3, 6) at the phases of steps j, j + 1/2, j + 1, for 2.5 tau."""
        m = int(np.ceil(_TABLE_TAUS * tau / self.period)) + 2
        f = dmp.forcing(np.exp(-dmp.alpha_s * (0.5 * np.arange(2 * m + 1)) * self.period / tau))
        j = np.arange(m)
        return np.stack([f[2 * j], f[2 * j + 1], f[2 * j + 2]], axis=1)

    def _vector(self, name, context, default):
        port = self._in[name]
        return port.Eval(context) if port.HasValue(context) else default

    def _initialize(self, context, discrete_state):
        """At rest at the ``start_pose`` input (so the pose output is valid at t = 0)."""
        x = CdmpState(context.get_discrete_state(self._xd).get_value().copy())
        start = self._in["start_pose"].Eval(context)
        x[_P], x[_Q], x[_Z], x[_V] = start[:3], _unit(start[3:]), 0.0, 0.0
        x.s, x.j = 1.0, 0.0
        self._set_state(discrete_state, x[:].tolist())

    def _set_state(self, discrete_state, x: list) -> None:
        """Write the state (:data:`CdmpState`, a list) and its copies for the state output ports
        (``set_value`` per group: one binding call instead of two, issue 24)."""
        discrete_state.set_value(self._xd, x)
        for group, parts in self._views:
            discrete_state.set_value(group, _view(x, parts))

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._xd).get_value().tolist()
        terms = context.get_discrete_state(self._terms).get_value()
        k = int(round(self._in["skill_index"].Eval(context)[0]))
        if not 0 <= k < len(self._dmps):
            raise InputError(f"skill_index {k} out of range 0..{len(self._dmps) - 1}")
        tau = float(self._in["tau"].Eval(context)[0])
        goal = self._in["goal_pose"].Eval(context)
        start = self._in["start_pose"].Eval(context)
        g, st = goal.tolist(), start.tolist()
        switched = k != int(x[_K])
        if switched:
            x[0:3], x[3:7], x[7:13] = st[:3], _unit_floats(start[3:]), [0.0] * 6
            x[_S], x[_K], x[_J] = 1.0, float(k), 0.0
        # lists compare as np.array_equal does (a NaN is unequal), without its NumPy overhead per step
        if switched or tau != terms[0] or g != terms[_GOAL].tolist() or st != terms[_START].tolist():
            terms = self.step_terms(k, tau, goal, start, None if switched else terms)
            discrete_state.set_value(self._terms, terms)
        self._set_state(discrete_state, self.step(
            k, x, terms, goal=goal, c_acc=self._vector("coupling_acceleration", context, None),
            c_vel=self._vector("coupling_velocity", context, None)))

    # -- the step -------------------------------------------------------------------
    def step_terms(self, k: int, tau: float, goal, start, previous=None) -> np.ndarray:
        """:data:`StepTerms` of skill k at ``tau`` for ``goal`` and ``start`` (7 each); the step
        map is taken from ``previous`` terms when they have the same tau."""
        check_positive(tau, name="tau")
        terms = np.empty(len(StepTerms.get_fields()))
        terms[0], terms[_GOAL], terms[_START] = tau, goal, start
        if previous is not None and previous[0] == tau:
            terms[_MAP] = previous[_MAP]
        else:
            terms[_MAP] = step_map(self._dmps[k], tau, self.period, "rk4").ravel()
        goal, start = np.asarray(goal, float), np.asarray(start, float)
        terms[_Y0] = self._dmps[k].initial_error(start[:3], _unit(start[3:]), goal[:3], _unit(goal[3:]))
        return terms

    def _prepared(self, k: int, terms) -> tuple:
        """``(tau, y0, the 14 step-map rows, decay, sqrt(decay))`` of skill k's ``terms`` as floats.

        A pure function of the terms (they change only when the skill, tau, goal or start
        does), remembered for the last few: converting 105 terms and forming the decay at
        every control step cost more than the step's arithmetic (issue 24)."""
        key = (k, terms.tobytes() if isinstance(terms, np.ndarray) else tuple(terms))

        def make():
            t = _floats(terms)
            M = tuple(tuple(t[i:i + 6]) for i in range(_MAP.start, _MAP.start + 6 * len(STEP_MAP_ROWS), 6))
            decay = math.exp(-self._dmps[k].alpha_s * self.period / t[0])
            return t[0], tuple(t[_Y0]), M, decay, math.sqrt(decay)

        return self._prepared_memo.get(key, make)

    def _goal_floats(self, goal) -> tuple:
        """``(p (3 floats), unit q (4 floats))`` of a goal pose (7), remembered for the last few goals."""
        key = tuple(_floats(goal))
        return self._goal_memo.get(key, lambda: (key[:3], tuple(_unit_floats(key[3:]))))

    def _orientation_error(self, goal, q) -> tuple:
        """``e_q`` (3 floats) of the state's quaternion ``q`` (4, unnormalised) to the goal pose's:
        computed by the ``error_state`` output and again by the step at the same state and goal,
        so the last one is remembered (a pure function of the two quaternions)."""
        key = (*_floats(goal[3:]), *_floats(q))
        if key != self._error_memo[0]:
            self._error_memo = (key, rot.orientation_error_floats(self._goal_floats(goal)[1], _unit_floats(key[4:])))
        return self._error_memo[1]

    def step(self, k, x, terms, *, goal, c_acc=None, c_vel=None) -> list:
        """One control period of skill k from state ``x`` (:data:`CdmpState`) with
        ``terms`` (:meth:`step_terms`): the new state (a list of floats).

        The arithmetic of :func:`~lfdia_drake.cdmp.rollout.goal_forcing`,
        :func:`~lfdia_drake.cdmp.rollout.step_input` and
        :func:`~lfdia_drake.cdmp.rollout.advance`, written out per dimension on
        floats: at every control period some fifty NumPy calls on 6-vectors
        cost more than the arithmetic (issue 24)."""
        dmp = self._dmps[k]
        x = _floats(x)
        tau, y0, M, decay, phase_factor = self._prepared(k, terms)
        p_goal, q_goal = self._goal_floats(goal)
        y = [x[0] - p_goal[0], x[1] - p_goal[1], x[2] - p_goal[2], *self._orientation_error(goal, x[_Q])]
        z = x[_Z]
        s = x[_S]
        phases = (s, s * phase_factor, s * decay)  # stages k, k + 1/2, k + 1
        table, j = self._tables[k], int(x[_J])
        if table is not None and table[0] == tau and j < len(table[2]):
            forcing = table[2][j]
        else:
            forcing = dmp.forcing(np.asarray(phases)).tolist()
        K = self._stiffness[k]
        # b_i = K (y0 s_i + f(s_i)) / tau at the three stages (goal_forcing / tau)
        b0, bm, b1 = ([Kd * (si * y0d + fd) / tau for Kd, y0d, fd in zip(K, y0, f)]
                      for si, f in zip(phases, forcing))
        M0, M1, M2, M3, M4, M5, M6, M7, M8, M9, M10, M11, M12, M13 = M
        cv = (0.0,) * 6 if c_vel is None else _floats(c_vel)
        ca = (0.0,) * 6 if c_acc is None else _floats(c_acc)
        y_new, z_new = [], []
        for d in range(6):
            u_y = M4[d] * b0[d] + M5[d] * bm[d] + M6[d] * b1[d]
            u_z = M7[d] * b0[d] + M8[d] * bm[d] + M9[d] * b1[d]
            if c_vel is not None:
                u_y += M10[d] * cv[d]
                u_z += M12[d] * cv[d]
            if c_acc is not None:
                u_y += M11[d] * ca[d]
                u_z += M13[d] * ca[d]
            y_new.append(M0[d] * y[d] + M1[d] * z[d] + u_y)
            z_new.append(M2[d] * y[d] + M3[d] * z[d] + u_z)
        p = [y_new[0] + p_goal[0], y_new[1] + p_goal[1], y_new[2] + p_goal[2]]
        q = _unit_floats(rot.multiply_floats(
            rot.exp_floats(0.5 * -y_new[3], 0.5 * -y_new[4], 0.5 * -y_new[5]), q_goal))
        dy = [zd / tau for zd in z_new] if c_vel is None else [(zd + cd) / tau for zd, cd in zip(z_new, cv)]
        w = left_jacobian_neg_apply(y_new[3:], dy[3:])  # omega = -J_l(-e_q) de_q (angular_velocity)
        return [*p, *q, *z_new, s * decay, x[_K], *dy[:3], -w[0], -w[1], -w[2], x[_J] + 1]

    # -- outputs ----------------------------------------------------------------------
    def _x(self, context):
        return context.get_discrete_state(self._xd).get_value()

    def _calc_pose(self, context, output):
        x = self._x(context)
        output.set_value(RigidTransform(Quaternion(_unit(x[_Q])), x[_P]))

    def _calc_error_state(self, context, output):
        xl = self._x(context).tolist()
        goal = self._in["goal_pose"].Eval(context)
        g = goal.tolist()  # floats: the same operations as on arrays, fewer calls
        output.SetFromVector([xl[0] - g[0], xl[1] - g[1], xl[2] - g[2], *self._orientation_error(g, xl[_Q]),
                              *xl[_Z]])
