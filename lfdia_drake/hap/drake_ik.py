"""The IK stage for robots without a closed form: Drake ``InverseKinematics`` seeded from a neighbour.

Thesis Section 3.3 needs every IK solution of every pose. A numerical
solver finds one solution per start, near the start, so the branches of a
pose are collected from several starts: first the solutions already found
at the nearest pose solved before it (a neighbour on the task-space grid:
its branches continue into this pose's), then the robot's initial
configuration and ``n_random_seeds`` seeded draws inside the joint limits
(without them, on the Chapter 3 wall scene, neighbour seeding alone finds
about half the branches; with 16 it finds 89 % (every 7th pose of the
task space) to 98 % (consecutive poses) of the closed form's, and the same
reachable poses, for about 18 solves per pose, 0.1 s). A branch no start
finds is a gap in the map, so raise ``n_random_seeds`` for a robot whose
branches are far apart. Solutions closer than ``same_branch_rad`` (L-inf,
after wrapping whole turns on joints whose range exceeds one) are one
branch. The UR5e keeps its closed form (:mod:`.ik_stage`); this module is
the seam :func:`.ik_stage.solve_poses` takes as ``ik_function``, and the
tests check it against the closed form.

The sweep is sequential within a chunk of poses, so the map's IK stage uses
fixed chunks (:data:`DRAKE_IK_CHUNK`) whatever the executor: the same
poses are solved from the same seeds, and the maps agree between a
process pool, Dask and this process.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.hap.ik_stage import MAX_BRANCHES, joint_difference, wrapping_joints

#: Poses per IK task with Drake IK (independent of the number of workers: see the module docstring).
DRAKE_IK_CHUNK = 64


class NeighbourSeededIk:
    """``ik_function(X_WT (4, 4), frame) -> (k, 6)`` rad for :func:`.ik_stage.solve_poses`.

    Parameters
    ----------
    kinematics : :class:`~lfdia_drake.robot.kinematics.RobotKinematics`
    q_home : (6,) rad, always tried as a start (the scenario's initial position).
    n_random_seeds : starts drawn in the joint limits (fixed seed), tried at every pose after the neighbour's.
    same_branch_rad : solutions within this L-inf distance are the same branch (rad).
    position_tolerance : m, orientation_tolerance : rad, of each solve (verified by FK).
    """

    def __init__(self, kinematics, *, q_home, n_random_seeds: int = 16, same_branch_rad: float = 1e-3,
                 position_tolerance: float = 1e-5, orientation_tolerance: float = 1e-4, solver: str = "snopt"):
        self.kinematics = kinematics
        self.q_home = np.asarray(q_home, float)
        self.wraps = wrapping_joints(kinematics.lower, kinematics.upper)
        rng = np.random.default_rng(0)
        self.random_seeds = rng.uniform(np.maximum(kinematics.lower, -np.pi), np.minimum(kinematics.upper, np.pi),
                                        size=(n_random_seeds, 6))
        self.same_branch_rad = same_branch_rad
        self.tolerances = (position_tolerance, orientation_tolerance)
        self.solver = solver
        self._solved: list = []  # (p_WT (3,), branches (k, 6)) of the poses solved so far
        self.solves = 0

    def __call__(self, X_WT, frame: str) -> np.ndarray:
        X_WT = np.asarray(X_WT, float)
        found = []
        for seed in self._seeds(X_WT[:3, 3]):
            q = self._solve(X_WT, frame, seed)
            if q is not None and not any(self._same(q, b) for b in found):
                found.append(q)
            if len(found) == MAX_BRANCHES:
                break
        Q = np.array(found, float).reshape(-1, 6)
        self._solved.append((X_WT[:3, 3].copy(), Q))
        return Q

    def _seeds(self, p_WT):
        """Starts for a pose at ``p_WT``: the nearest solved pose's branches, home, the random draws."""
        near = min(self._solved, key=lambda s: float(np.linalg.norm(s[0] - p_WT)), default=(None, ()))[1]
        return [*near, self.q_home, *self.random_seeds]

    def _solve(self, X_WT, frame, seed):
        self.solves += 1
        pos_tol, rot_tol = self.tolerances
        result = self.kinematics.solve_ik(X_WT, frame=frame, q_seed=seed, position_tolerance=pos_tol,
                                          orientation_tolerance=rot_tol, solver=self.solver, restarts=0)
        return np.asarray(result.q, float) if result.success else None

    def _same(self, q_a, q_b) -> bool:
        return float(np.max(np.abs(joint_difference(q_a, q_b, self.wraps)))) < self.same_branch_rad
