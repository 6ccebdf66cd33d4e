"""A sampled tool-pose trajectory (and gripper signal) as a Drake source system."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePose

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError


class PoseTrajectorySource(LeafSystem):
    """Outputs ``pose`` (RigidTransform, linear in position, slerp in
    orientation between samples, held after the end) and ``pose_vector``
    (7: p then q as w, x, y, z), and ``gripper_opening`` (1, m: the
    sampled gripper signal, 1 = closed, held from each sample to the next
    and mapped linearly from ``open_width`` at 0 to ``closed_width`` at 1).

    ``t`` (n,) s, ``positions`` (n, 3) m, ``quaternions`` (n, 4),
    ``gripper`` (n,) in [0, 1] or None (always open).
    """

    def __init__(self, t, positions, quaternions, gripper=None, *, open_width: float = 0.1,
                 closed_width: float = 0.075):
        super().__init__()
        t = np.asarray(t, float)
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise InputError("pose trajectory needs >= 2 samples with strictly increasing t")
        self._t = t
        self._traj = PiecewisePose.MakeLinear(
            t.tolist(), [rot.to_rigid_transform(p, q) for p, q in zip(positions, quaternions)])
        g = np.zeros(len(t)) if gripper is None else np.asarray(gripper, float)
        self._opening = open_width + (closed_width - open_width) * g
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose)
        self.DeclareVectorOutputPort("pose_vector", 7, self._calc_pose_vector)
        self.DeclareVectorOutputPort("gripper_opening", 1, self._calc_gripper)

    @property
    def end_time(self) -> float:
        return float(self._t[-1])

    def _pose_at(self, context):
        return self._traj.GetPose(min(context.get_time(), self._t[-1]))

    def _calc_pose(self, context, output):
        output.set_value(self._pose_at(context))

    def _calc_pose_vector(self, context, output):
        p, q = rot.from_rigid_transform(self._pose_at(context))
        output.SetFromVector(np.concatenate([p, q]))

    def _calc_gripper(self, context, output):
        i = int(np.searchsorted(self._t, context.get_time(), side="right")) - 1
        output.SetFromVector([self._opening[max(i, 0)]])
