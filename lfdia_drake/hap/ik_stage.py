"""Per-pose stage of HAP: all IK branches of every pose and their collision status.

Thesis Section 3.3: every pose of the discretised task space gets all its
IK solutions (the UR5e's closed form, up to 8 branches, inside the joint
limits); those in collision with the static scene are dropped; a pose
without any branch is unreachable, a pose whose branches all collide is a
collision pose (Fig. 3.4, blue and red voxels). "Collide" includes coming
closer than the clearance margin to the scene (:func:`branch_clearance`,
``HapParameters.clearance_margin_m``).

Robots without a closed form plug in here through ``ik_function``:
:class:`.drake_ik.NeighbourSeededIk` (Drake ``InverseKinematics`` seeded
from the neighbouring pose's configurations; ``build_hap_map(ik="drake")``,
``lfdia hap --ik drake``); the UR5e uses the closed form.
"""

from __future__ import annotations

import math

import numpy as np

#: Most IK branches a pose can have (UR closed form).
MAX_BRANCHES = 8


def solve_poses(model, X_WT, frame: str, *, ik_function=None):
    """IK branches and their static collision status for poses X_WT.

    Parameters
    ----------
    model : :class:`lfdia_drake.robot.collision.CollisionModel`
    X_WT : (n, 4, 4) array
        Tool poses in W (m).
    frame : str
        Tool frame of the poses ("flange", "tcp", "workpiece").
    ik_function : callable, optional
        ``ik_function(X_WT (4, 4), frame) -> (k, 6)`` rad; default the
        model's closed-form all-branch IK.

    Returns
    -------
    branches : (n, 8, 6) float, rad, NaN where a pose has fewer branches
    n_ik : (n,) int8, number of IK branches inside the joint limits
    free : (n, 8) bool, branch exists and is collision-free
    """
    ik = model.kinematics.ik if ik_function is None else ik_function
    n = len(X_WT)
    branches = np.full((n, MAX_BRANCHES, 6), np.nan)
    n_ik = np.zeros(n, dtype=np.int8)
    for i, X in enumerate(X_WT):
        Q = ik(X, frame)
        k = min(len(Q), MAX_BRANCHES)
        branches[i, :k] = Q[:k]
        n_ik[i] = k
    exists = np.arange(MAX_BRANCHES)[None, :] < n_ik[:, None]
    free = np.zeros((n, MAX_BRANCHES), dtype=bool)
    if exists.any():
        free[exists] = ~model.in_collision_batch(branches[exists])
    return branches, n_ik, free


def branch_clearance(model, branches, contact_free, *, horizon: float) -> np.ndarray:
    """Signed distance (m) of every contact-free branch to the static scene, (n, 8).

    Robot-scene geometry pairs (Drake ``ComputeSignedDistancePairwiseClosestPoints``
    in :meth:`~lfdia_drake.robot.collision.CollisionModel.clearance_batch`);
    exact below ``horizon`` m, ``inf`` beyond; NaN where the branch is
    missing or in contact (``contact_free`` False). A branch touching the
    scene that ``HasCollisions`` lets pass has a clearance of about 0 (or
    -1e-16), so the margin test ``clearance >= margin`` refuses it.
    """
    out = np.full(contact_free.shape, np.nan)
    if contact_free.any():
        out[contact_free] = model.clearance_batch(branches[contact_free], max_distance=horizon)
    return out


def wrapping_joints(lower, upper) -> np.ndarray:
    """(6,) bool: joints whose range exceeds one turn, so 2 pi shifts of a branch are usable."""
    return (np.asarray(upper) - np.asarray(lower)) > 2 * math.pi + 1e-9


def joint_difference(q_to, q_from, wraps) -> np.ndarray:
    """q_to - q_from, wrapped to (-pi, pi] on the joints in ``wraps`` (..., 6) rad.

    The nearest 2 pi copy of ``q_to`` on a wrapping joint is the one the
    arm reaches by this difference (same physical configuration).
    """
    d = np.subtract(q_to, q_from, dtype=float)
    w = np.asarray(wraps, dtype=float)  # 1 on wrapping joints
    d -= (2 * math.pi * w) * np.floor(d * (w / (2 * math.pi)) + 0.5)
    return d
