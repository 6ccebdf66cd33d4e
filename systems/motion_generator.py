"""Pose to joint positions for the UR5e, as a discrete Drake system.

Thin over :func:`lfdia_drake.robot.motion.choose_branch` and the closed-form IK
of :class:`lfdia_drake.robot.kinematics.RobotKinematics` (thesis Section 3.5's
motion generator): every ``period`` seconds the commanded tool pose is
solved for all IK branches and the branch nearest to the last command is
kept, so the arm never jumps between branches.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from lfdia_drake.robot.motion import MAX_JOINT_STEP_RAD, choose_branch


class MotionGenerator(LeafSystem):
    """Input ``pose`` (RigidTransform X_WT of tool frame T); outputs
    ``position`` (6, rad: the joint command) and ``status`` (1: 1 while
    every pose so far had an IK solution within ``MAX_JOINT_STEP_RAD`` of
    the last command, 0 after the first that did not; the command then
    holds its last value).

    Discrete state: the joint command q (6) and the status (1), updated
    every ``period`` s (e.g. 0.002 for a 500 Hz RTDE loop).
    """

    def __init__(self, kinematics, *, q_initial, frame: str = "tcp", period: float = 0.002):
        super().__init__()
        self._kinematics = kinematics
        self._frame = frame
        kinematics.tool_transform(frame)  # validates the name
        self._pose = self.DeclareAbstractInputPort("pose", AbstractValue.Make(RigidTransform()))
        self._q = self.DeclareDiscreteState(BasicVector(np.asarray(q_initial, float)))
        self._ok = self.DeclareDiscreteState(BasicVector([1.0]))
        self.DeclareStateOutputPort("position", self._q)
        self.DeclareStateOutputPort("status", self._ok)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)

    def set_initial_position(self, context, q) -> None:
        context.SetDiscreteState(self._q, np.asarray(q, float))
        context.SetDiscreteState(self._ok, [1.0])

    def _update(self, context, discrete_state):
        q_prev = context.get_discrete_state(self._q).CopyToVector()
        branches = self._kinematics.ik(self._pose.Eval(context), self._frame)
        if len(branches):
            _, q = choose_branch(branches, q_prev)
            if np.max(np.abs(q - q_prev)) <= MAX_JOINT_STEP_RAD:
                discrete_state.get_mutable_vector(self._q).SetFromVector(q)
                return EventStatus.Succeeded()
        discrete_state.get_mutable_vector(self._ok).SetFromVector([0.0])
        return EventStatus.Succeeded()
