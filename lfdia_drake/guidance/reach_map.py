"""A reachability-and-collision map with the HapMap interface, for the GUI without HAP.

Until the HAP map (``lfdia_drake.hap``, thesis Section 3.3) is available,
:class:`ReachabilityMap` gives the guidance view a map with the same
attributes and dynamic update: every task-space pose gets all closed-form
IK branches; status 1 (unreachable) when there is none, 2 (collision) when
every branch collides, else 0. It does **not** find configuration changes
(status 3, the part of R* that needs the eps-GHA mapping), so it shows a
superset of R*. The dynamic update re-checks the stored branches of every
pose against the moved object (the update of Section 3.3: iterate over the
configurations, drop those now in collision).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.rotations import to_rigid_transform
from lfdia_drake.guidance.voxels import STATUS_COLLISION, STATUS_REPRODUCIBLE, STATUS_UNREACHABLE, forward_axis

STATUS_NAMES = {0: "reproducible", 1: "unreachable", 2: "collision", 3: "configuration_change"}


class ReachabilityMap:
    """Status per task-space pose from IK and collision checks (see module docstring).

    Parameters
    ----------
    scenario : Scenario
        Needs a ``task_space``.
    progress : callable(done, total), optional
        Called while the branches are checked.
    """

    def __init__(self, scenario, *, progress=None):
        from lfdia_drake.robot.collision import CollisionModel

        ts = scenario.task_space
        if ts is None:
            raise InputError(f"scenario '{scenario.name}': task_space is missing; the map needs one")
        P, Q = ts.positions(), ts.quaternions()
        self.positions = np.repeat(P, len(Q), axis=0)
        self.quaternions = np.tile(Q, (len(P), 1))
        self.forward_axes = forward_axis(self.quaternions)
        self.step = float(ts.step)
        self.model = CollisionModel(scenario)
        kin = self.model.kinematics
        n = len(self.positions)
        self._branches = np.full((n, 8, 6), np.nan)
        for i in range(n):
            B = kin.ik(to_rigid_transform(self.positions[i], self.quaternions[i]), frame=ts.frame)
            self._branches[i, : len(B)] = B
        self._free = np.zeros((n, 8), dtype=bool)
        self._check(np.arange(n), progress)
        self.configurations = np.full((n, 6), np.nan)

    def _check(self, poses, progress=None) -> None:
        flat = self._branches[poses].reshape(-1, 6)
        ok = ~np.isnan(flat[:, 0])
        free = np.zeros(len(flat), dtype=bool)
        rows = np.flatnonzero(ok)
        chunk = 2000
        for k in range(0, len(rows), chunk):
            part = rows[k:k + chunk]
            free[part] = ~self.model.in_collision_batch(flat[part])
            if progress is not None:
                progress(min(k + chunk, len(rows)), len(rows))
        self._free[poses] = free.reshape(len(poses), 8)

    @property
    def status(self) -> np.ndarray:
        has_branch = ~np.isnan(self._branches[:, :, 0]).all(axis=1)
        s = np.full(len(self.positions), STATUS_UNREACHABLE, dtype=np.int8)
        s[has_branch] = STATUS_COLLISION
        s[self._free.any(axis=1)] = STATUS_REPRODUCIBLE
        return s

    @property
    def in_r_star(self) -> np.ndarray:
        return self.status == STATUS_REPRODUCIBLE

    def set_dynamic_object(self, obj) -> np.ndarray:
        """Add or move a dynamic object; returns the indices whose status changed."""
        before = self.status
        if obj.name in self.model.dynamic_objects:
            self.model.move_dynamic_object(obj.name, obj.position, obj.quaternion)
        else:
            self.model.add_dynamic_object(dataclasses.replace(obj, enabled=True))
        self._check(np.arange(len(self.positions)))
        return np.flatnonzero(self.status != before)

    def remove_dynamic_object(self, name: str) -> np.ndarray:
        before = self.status
        self.model.remove_dynamic_object(name)
        self._check(np.arange(len(self.positions)))
        return np.flatnonzero(self.status != before)
