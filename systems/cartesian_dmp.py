"""Transformation systems of a Cartesian DMP as a Drake LeafSystem.

Thin over :class:`lfdia_drake.cdmp.model.CartesianDmp`: the same equations (see
that module's docstring), with the orientation kept as a quaternion in the
continuous state so the goal may change during a run without a jump in
pose. With a constant goal it is the NumPy rollout's system exactly.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp, angular_velocity
from lfdia_drake.cdmp.rollout import goal_forcing, rates
from lfdia_drake.cdmp.basis import check_positive

# Continuous state layout.
_X, _Q, _Z = slice(0, 3), slice(3, 7), slice(7, 13)


class CartesianDmpSystem(LeafSystem):
    """A fitted CDMP driven by an external phase.

    Input ports
        ``phase`` (1); ``tau`` (1, s: from the canonical system, the one
        copy of tau); ``goal_pose`` (RigidTransform X_WGoal; optional, default
        the demonstrated goal); ``coupling_acceleration`` (6) and
        ``coupling_velocity`` (6), translation then rotation in the DMP's
        error coordinates (optional, default zero).
    Output ports
        ``pose`` (RigidTransform X_WE of the reproduced frame E);
        ``spatial_velocity`` (SpatialVelocity V_WE, world frame);
        ``pose_vector`` (7: p_WE then q_WE as w, x, y, z; for logging);
        ``phase`` (1, passed through); ``error_state`` (12: y then z, the
        error coordinates and tau-scaled velocities).
    Continuous state: ``p_WE`` (3), ``q_WE`` (4), ``z`` (6).
    Numeric parameter: the start pose (7: p, q), set by :meth:`set_start`.
    """

    def __init__(self, dmp: CartesianDmp):
        super().__init__()
        self._dmp = dmp
        self._start_index = self.DeclareNumericParameter(BasicVector(np.concatenate([dmp.p_start, dmp.q_start])))
        self.DeclareContinuousState(BasicVector(np.concatenate([dmp.p_start, dmp.q_start, np.zeros(6)])))
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._tau = self.DeclareVectorInputPort("tau", 1)
        self._goal = self.DeclareAbstractInputPort("goal_pose", AbstractValue.Make(RigidTransform()))
        self._c_acc = self.DeclareVectorInputPort("coupling_acceleration", 6)
        self._c_vel = self.DeclareVectorInputPort("coupling_velocity", 6)
        self._default_goal = rot.to_rigid_transform(dmp.p_goal, dmp.q_goal)
        # Goal terms (goal pose and y0) in the context's cache: recomputed when
        # the goal input or the start parameter changes, not per derivative.
        goal_terms = self.DeclareCacheEntry(
            "goal terms", ValueProducer(allocate=lambda: AbstractValue.Make(None),
                                        calc=lambda ctx, out: out.set_value(self._calc_goal_terms(ctx))),
            prerequisites_of_calc={self.all_parameters_ticket(), self._goal.ticket()})
        self._goal_terms = goal_terms.Eval
        # Declared dependencies: pose and error_state do not depend on the
        # coupling inputs, so a coupling system fed by them forms no
        # algebraic loop; only spatial_velocity feeds coupling_velocity through.
        state = {self.all_state_ticket()}
        errors = state | {self.all_parameters_ticket(), self._goal.ticket()}
        velocity = errors | {self._tau.ticket(), self._c_vel.ticket()}
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc=state)
        self.DeclareAbstractOutputPort(
            "spatial_velocity", lambda: AbstractValue.Make(SpatialVelocity()), self._calc_velocity,
            prerequisites_of_calc=velocity)
        self.DeclareVectorOutputPort("pose_vector", 7, self._calc_pose_vector, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("phase", 1, self._calc_phase, prerequisites_of_calc={self._phase.ticket()})
        self.DeclareVectorOutputPort("error_state", 12, self._calc_error_state, prerequisites_of_calc=errors)

    @property
    def dmp(self) -> CartesianDmp:
        return self._dmp

    # -- parameters and state -------------------------------------------------
    def get_tau(self, context) -> float:
        """tau (s) on the ``tau`` input port."""
        return check_positive(float(self._tau.Eval(context)[0]), name="tau")

    def set_start(self, context, X_WStart: RigidTransform) -> None:
        """Start pose parameter and the state at rest there."""
        p, q = rot.from_rigid_transform(X_WStart)
        context.get_mutable_numeric_parameter(self._start_index).SetFromVector(np.concatenate([p, q]))
        context.SetContinuousState(np.concatenate([p, q, np.zeros(6)]))

    # -- evaluation -----------------------------------------------------------
    def _calc_goal_terms(self, context):
        """(p_goal, q_goal, y0) of the goal input (or the demonstrated goal) and the start parameter."""
        X = self._goal.Eval(context) if self._goal.HasValue(context) else self._default_goal
        start = context.get_numeric_parameter(self._start_index).CopyToVector()
        p_goal, q_goal = rot.from_rigid_transform(X)
        return p_goal, q_goal, self._dmp.initial_error(start[:3], rot.normalize(start[3:]), p_goal, q_goal)

    def _vector_or_zero(self, port, context):
        return port.Eval(context) if port.HasValue(context) else np.zeros(6)

    def _errors(self, context):
        """(y, z, y0, q) of the current context: state and goal only."""
        x = context.get_continuous_state_vector().CopyToVector()
        p_goal, q_goal, y0 = self._goal_terms(context)
        q = x[_Q] / np.linalg.norm(x[_Q])
        y = np.concatenate([x[_X] - p_goal, rot.orientation_error(q_goal, q)])
        return y, x[_Z], y0, q

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:  # noqa: N802
        y, z, y0, q = self._errors(context)
        s = float(self._phase.Eval(context)[0])
        c_vel = self._vector_or_zero(self._c_vel, context)
        tau = self.get_tau(context)
        b = goal_forcing(self._dmp, s, y0)[0]
        dy, dz = rates(self._dmp, y, z, b, tau, self._vector_or_zero(self._c_acc, context), c_vel)
        omega = angular_velocity(y[3:], dy[3:])
        dq = 0.5 * rot.multiply(np.concatenate([[0.0], omega]), q)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([dy[:3], dq, dz]))

    def _calc_pose(self, context, output) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        output.set_value(rot.to_rigid_transform(x[_X], x[_Q]))

    def _calc_pose_vector(self, context, output) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(np.concatenate([x[_X], rot.normalize(x[_Q])]))

    def _calc_velocity(self, context, output) -> None:
        y, z, _, _ = self._errors(context)
        dy = (z + self._vector_or_zero(self._c_vel, context)) / self.get_tau(context)
        output.set_value(SpatialVelocity(w=angular_velocity(y[3:], dy[3:]), v=dy[:3]))

    def _calc_phase(self, context, output) -> None:
        output.SetFromVector(self._phase.Eval(context))

    def _calc_error_state(self, context, output) -> None:
        y, z, *_ = self._errors(context)
        output.SetFromVector(np.concatenate([y, z]))
