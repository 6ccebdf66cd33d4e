"""A cell's point cloud split into objects: downsample, bench plane and robot out, Euclidean clusters.

Each step is a pure function of arrays so that it can be tested on its own:
:func:`voxel_downsample` keeps one point (the mean) per cubic voxel;
:func:`dominant_plane` finds the bench top by RANSAC and
:func:`above_plane` keeps what stands on it; :func:`outside_robot` drops
the points inside the robot's covering spheres (its known geometry at its
known configuration, :class:`lfdia_drake.hap.bounding.RobotSpheres`);
:func:`euclidean_clusters` links points closer than a distance and keeps
the connected groups that are large enough (isolated outliers fall out).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from lfdia_drake.common.errors import PointCloudError


def voxel_downsample(p_W: np.ndarray, voxel_m: float) -> np.ndarray:
    """The mean point of every occupied cubic voxel of edge ``voxel_m`` (m); (k, 3)."""
    if not voxel_m > 0:
        raise PointCloudError(f"voxel_m must be > 0 m; got {voxel_m!r}")
    p = np.asarray(p_W, float)
    if len(p) == 0:
        return p.reshape(0, 3)
    cells = np.floor(p / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    if np.prod(span.astype(float)) > 2.0**62:
        raise PointCloudError(f"cloud spans {np.ptp(p, axis=0).tolist()} m: too large for {voxel_m} m voxels")
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]  # one integer per voxel
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse.ravel(), p)
    return sums / counts[:, None]


def dominant_plane(p_W: np.ndarray, *, tolerance_m: float = 0.004, iterations: int = 200,
                   max_tilt_deg: float = 20.0, seed: int = 0) -> tuple:
    """RANSAC plane with the most points within ``tolerance_m``: (unit normal n (3,), offset d), n . p = d.

    Only planes tilted less than ``max_tilt_deg`` from horizontal count (a
    bench, not a wall); the normal points up (+z). The winner is refined by
    least squares on its inliers.
    """
    p = np.asarray(p_W, float)
    if len(p) < 3:
        raise PointCloudError(f"a plane needs >= 3 points; got {len(p)}")
    rng = np.random.default_rng(seed)
    cos_tilt = np.cos(np.radians(max_tilt_deg))
    best, best_count = None, -1
    for _ in range(iterations):
        a, b, c = p[rng.choice(len(p), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n = n / norm
        if abs(n[2]) < cos_tilt:
            continue
        count = int(np.count_nonzero(np.abs(p @ n - n @ a) < tolerance_m))
        if count > best_count:
            best, best_count = (n, float(n @ a)), count
    if best is None:
        raise PointCloudError(f"no plane within {max_tilt_deg} deg of horizontal in {len(p)} points")
    n, d = best
    inliers = p[np.abs(p @ n - d) < tolerance_m]
    centre = inliers.mean(axis=0)
    n = np.linalg.svd(inliers - centre, full_matrices=False)[2][2]
    n = n if n[2] > 0 else -n
    return n, float(n @ centre)


def above_plane(p_W: np.ndarray, plane: tuple, *, clearance_m: float) -> np.ndarray:
    """Mask (n,) of the points more than ``clearance_m`` above the plane ``(n, d)``."""
    n, d = plane
    return np.asarray(p_W, float) @ n - d > clearance_m


def outside_robot(p_W: np.ndarray, spheres_W: np.ndarray, radii: np.ndarray, *, margin_m: float) -> np.ndarray:
    """Mask (n,) of the points outside every robot sphere (centres (G, 3) m, radii (G,)) grown by ``margin_m``."""
    p = np.asarray(p_W, float)
    keep = np.ones(len(p), bool)
    reach = np.asarray(radii, float) + margin_m
    tree = cKDTree(p)
    for c, r in zip(np.asarray(spheres_W, float), reach):
        keep[tree.query_ball_point(c, r)] = False
    return keep


def euclidean_clusters(p_W: np.ndarray, *, link_m: float, min_points: int) -> list:
    """Index arrays of the groups of points linked by distances <= ``link_m``, largest first, >= ``min_points`` each."""
    p = np.asarray(p_W, float)
    if len(p) == 0:
        return []
    pairs = cKDTree(p).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    _, label = connected_components(graph, directed=False)
    groups = [np.flatnonzero(label == k) for k in np.unique(label)]
    return sorted((g for g in groups if len(g) >= min_points), key=len, reverse=True)
