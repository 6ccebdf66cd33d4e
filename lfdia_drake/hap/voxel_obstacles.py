"""The complement of R* as imaginary obstacles for reproduction (thesis Section 6.4, Fig. 6.8).

"The artificial workspace shape is extended by imaginary obstacles
representing the discrete voxels" of the region of non-reproducible motion:
a task-space position cell (a voxel of the HAP grid) becomes an obstacle
when a path sample near it would be located there (nearest map pose in the
metric of :func:`lfdia_drake.diagrams.verification.in_region_fraction`:
position distance + 0.1 m/rad x rotation angle, among the cell's
orientations) in a pose outside R*. Adjacent obstacle cells are merged
into larger boxes, greedily along x, then y, then z, so a wall of red
voxels is a few shapes, not dozens; each box is a box-like superquadric
(Table B.5: eps 0.1, 0.1) whose half-extent is the cells' minus the gap
Table B.5 leaves (voxel radii 0.04 m on the 0.1 m grid: 1 cm per side).

Positions are those of the map's task-space frame (e.g. "workpiece"), so the
end-effector shape that feels these obstacles sits at that frame (Table
B.5's "for voxels" shape: a 4 cm cube at the workpiece).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.superquadric import Superquadric

#: Table B.5, "voxels": radii 0.04 m on the 0.1 m grid (the gap per side is step/2 - 0.04) and eps 0.1, 0.1.
VOXEL_RADIUS_FRACTION = 0.4
VOXEL_EPS = (0.1, 0.1)
#: Table B.5's voxel gains (thesis eq. 5.19): repulsion along z only, iota = eta = 1.
VOXEL_GAINS = {"lam": [0.0, 0.0, 5.0, 0.0, 0.0, 0.0], "iota": 1.0, "eta": 1.0}
#: Table B.5's end-effector shape "for voxels": a 4 cm cube (radii, m) at the workpiece, eps 0.1, 0.1.
VOXEL_END_EFFECTOR_RADII = (0.04, 0.04, 0.04)
ORIENTATION_WEIGHT_M_PER_RAD = 0.1


@dataclass(frozen=True)
class VoxelBox:
    """Obstacle cells merged into one box: ``lower``/``upper`` cell centres (3,) m, ``cells`` merged."""

    lower: np.ndarray
    upper: np.ndarray
    cells: int

    def superquadric(self, step, *, name: str) -> Superquadric:
        """The box as a superquadric (Table B.5: eps 0.1; the cells' half-extent minus Table B.5's gap)."""
        step = np.asarray(step, float)
        radii = (self.upper - self.lower) / 2.0 + VOXEL_RADIUS_FRACTION * step
        return Superquadric.make(radii, VOXEL_EPS, (self.lower + self.upper) / 2.0, name=name)


def grid_step(positions) -> np.ndarray:
    """Grid step per axis (3,) m of a HAP position grid (smallest spacing of its coordinates)."""
    out = np.empty(3)
    for a in range(3):
        u = np.unique(np.round(np.asarray(positions, float)[:, a], 9))
        d = np.diff(u)
        out[a] = d.min() if len(d) else 0.1
    return out


def obstacle_cells(hap_map, positions, quaternions, *, near_m: float = 0.15) -> np.ndarray:
    """Grid positions (m, 3) m of the cells outside R* near a path.

    A cell counts when, for some path sample (``positions`` (n, 3) m and
    ``quaternions`` (n, 4) of the map's task-space frame) within ``near_m``
    of its centre, the cell's pose nearest to the sample's orientation is
    not in R*.
    """
    P, Q = np.asarray(hap_map.positions, float), np.asarray(hap_map.quaternions, float)
    inside = np.asarray(hap_map.in_r_star, bool)
    cells, cell_of = np.unique(np.round(P, 9), axis=0, return_inverse=True)
    cell_of = cell_of.ravel()
    members = [np.flatnonzero(cell_of == c) for c in range(len(cells))]
    p = np.asarray(positions, float).reshape(-1, 3)
    q = np.asarray(quaternions, float).reshape(-1, 4)
    if len(p) != len(q):
        raise InputError(f"positions ({len(p)}) and quaternions ({len(q)}) must have the same length")
    near = cKDTree(p).query_ball_point(cells, r=float(near_m))
    marked = []
    for c, samples in enumerate(near):
        if not samples:
            continue
        dots = np.abs(Q[members[c]] @ q[samples].T)  # (orientations of the cell, samples)
        nearest = members[c][np.argmax(dots, axis=0)]
        if not inside[nearest].all():
            marked.append(c)
    return cells[marked]


def merge_cells(cells, step) -> list:
    """Adjacent cells (m, 3) of a grid with ``step`` (3,) merged into boxes (:class:`VoxelBox` list).

    Greedy: from the lowest unused cell, grow along x while cells are
    there, then along y while every x-row is full, then along z.
    """
    step = np.asarray(step, float)
    if len(cells) == 0:
        return []
    origin = np.asarray(cells, float).min(axis=0)
    ijk = np.round((np.asarray(cells, float) - origin) / step).astype(int)
    free = {tuple(c) for c in ijk}
    boxes = []
    for start in sorted(free, key=lambda c: (c[2], c[1], c[0])):
        if start not in free:
            continue
        i0, j0, k0 = start
        i1 = i0
        while (i1 + 1, j0, k0) in free:
            i1 += 1
        j1 = j0
        while all((i, j1 + 1, k0) in free for i in range(i0, i1 + 1)):
            j1 += 1
        k1 = k0
        while all((i, j, k1 + 1) in free for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)):
            k1 += 1
        block = {(i, j, k) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1) for k in range(k0, k1 + 1)}
        free -= block
        boxes.append(VoxelBox(origin + step * np.array([i0, j0, k0]), origin + step * np.array([i1, j1, k1]),
                              len(block)))
    return boxes


def voxel_obstacles(hap_map, positions, quaternions, *, near_m: float = 0.15, prefix: str = "voxels") -> list:
    """Superquadrics (named ``voxels_0``, ...) of the merged complement-of-R* cells near a path."""
    step = grid_step(hap_map.positions)
    boxes = merge_cells(obstacle_cells(hap_map, positions, quaternions, near_m=near_m), step)
    return [b.superquadric(step, name=f"{prefix}_{i}") for i, b in enumerate(boxes)]
