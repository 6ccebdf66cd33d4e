"""Recommended object placements: where on the bench a task's motion stays in R*.

The user study of Section 3.6.2 asked for suggestions where to place an
object (the weld box) so that the motion done on it can be reproduced.
Given the motion relative to the object frame O (tool poses ``p_OT``,
``q_OT``) and candidate object poses ``X_WO`` on the bench, a candidate
is scored by the fraction of the motion's samples whose pose lies in R*:
the sample's position must fall in a voxel of the map (inside the task
space) and that voxel's pose most similar in forward axis must be in R*
and within the similarity threshold of the activation rule. Candidates
with every sample in R* are recommended.

The tool poses are compared with the map's poses as they are: the map's
tool frame (``task_space.frame``) is the frame the motion is given in.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError
from lfdia_drake.guidance.voxels import STATUS_REPRODUCIBLE, VoxelMap, forward_axis


@dataclasses.dataclass(frozen=True)
class Placement:
    """A candidate object pose and how much of the motion stays in R* there."""

    position: np.ndarray  # (3,) m, W
    quaternion: np.ndarray  # (4,) wxyz, W
    yaw_deg: float
    fraction_in_r_star: float


def voxel_index(voxels: VoxelMap, points) -> np.ndarray:
    """Voxel containing each point (M,) int, -1 outside every voxel (L-inf within half a step)."""
    pts = np.atleast_2d(np.asarray(points, float))
    origin = voxels.centres[0]
    cells = np.round((voxels.centres - origin) / voxels.size).astype(np.int64)
    table = {tuple(c): i for i, c in enumerate(cells)}
    keys = np.round((pts - origin) / voxels.size).astype(np.int64)
    return np.array([table.get(tuple(k), -1) for k in keys], dtype=np.int64)


def in_r_star(voxels: VoxelMap, positions, quaternions, *, similarity: float) -> np.ndarray:
    """Whether each tool pose (M,) lies in R* by the map's nearest pose (see module docstring)."""
    p = np.atleast_2d(np.asarray(positions, float))
    z = forward_axis(np.atleast_2d(np.asarray(quaternions, float)))
    vox = voxel_index(voxels, p)
    out = np.zeros(len(p), dtype=bool)
    order = np.argsort(voxels.voxel_of_pose, kind="stable")
    starts = np.searchsorted(voxels.voxel_of_pose[order], np.arange(len(voxels.centres) + 1))
    for i in np.flatnonzero(vox >= 0):
        poses = order[starts[vox[i]]:starts[vox[i] + 1]]
        dots = voxels.forward_axes[poses] @ z[i]
        best = int(np.argmax(dots))
        out[i] = dots[best] >= similarity and voxels.status[poses[best]] == STATUS_REPRODUCIBLE
    return out


def recommend_placements(voxels: VoxelMap, p_OT, q_OT, *, xy_lower, xy_upper, z: float, step: float,
                         yaws_deg=(0.0, 90.0, 180.0, 270.0), similarity: float = 0.8660254037844387) -> list:
    """Score object poses on a bench grid; best first.

    Parameters
    ----------
    voxels : VoxelMap
    p_OT, q_OT : array_like, shapes (M, 3) m and (M, 4) wxyz
        The task's tool poses in the object frame O.
    xy_lower, xy_upper : (2,) m
        Bench area searched (W x, y); ``z`` (m) is the object frame's height.
    step : float
        Grid step of the search, m.
    yaws_deg : sequence of float
        Object yaws about W z tried at each position, deg.

    Returns
    -------
    list of Placement
        Sorted by fraction in R* (descending), then by distance from the
        area's centre.
    """
    p_OT = np.atleast_2d(np.asarray(p_OT, float))
    q_OT = rot.normalize(np.atleast_2d(np.asarray(q_OT, float)))
    if p_OT.shape[1] != 3 or q_OT.shape != (len(p_OT), 4):
        raise InputError(f"p_OT, q_OT: expected shapes (M, 3) and (M, 4), got {p_OT.shape} and {q_OT.shape}")
    if not step > 0.0:
        raise InputError(f"step = {step}: must be > 0 m")
    lo, hi = np.asarray(xy_lower, float), np.asarray(xy_upper, float)
    xs = np.arange(lo[0], hi[0] + 1e-9, step)
    ys = np.arange(lo[1], hi[1] + 1e-9, step)
    centre = 0.5 * (lo + hi)
    out = []
    for yaw in yaws_deg:
        q_WO = rot.from_axis_angle([0.0, 0.0, 1.0], math.radians(yaw))
        R = rot.to_rotation_matrix(q_WO)
        q_WT = rot.multiply(np.broadcast_to(q_WO, q_OT.shape), q_OT)
        for x in xs:
            for y in ys:
                p_WO = np.array([x, y, z])
                ok = in_r_star(voxels, p_WO + p_OT @ R.T, q_WT, similarity=similarity)
                out.append(Placement(p_WO, q_WO, float(yaw), float(ok.mean())))
    out.sort(key=lambda c: (-c.fraction_in_r_star, float(np.hypot(*(c.position[:2] - centre)))))
    return out
