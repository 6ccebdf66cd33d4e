"""Certified exact clearance of an end-effector superquadric along a path.

The exact clearance of a whole reproduced path is found without an exact
distance query at every sample: exact values at every ``stride``-th sample
bound all others from below, because the signed distance (and the
containment clearance) changes by at most ``|dp| + r_max * dangle`` between
two poses of the end-effector shape (``r_max = |(a, b, c)|`` bounds its
points' distance from its centre). Samples whose bound is below the
smallest exact value found so far (or below zero) are then evaluated
exactly, until none is left. The minimum is therefore the exact minimum
over all samples, and "penetration free" is certified by separating planes.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.fields.exact_distance import containment_clearance, signed_distance


def ee_poses(ee, positions, quaternions):
    """World poses of the end-effector shape: centres (n, 3), quaternions (n, 4)."""
    R_WT = rot.to_rotation_matrix(quaternions)
    p_WE = positions + R_WT @ ee.p_TE
    R_WE = R_WT @ ee.R_TE
    return p_WE, rot.from_rotation_matrix(R_WE)


def path_clearance(ee, shape, role: str, positions, quaternions, *, stride: int = 50):
    """Exact minimum clearance (m) of the end-effector shape along a path.

    ``role`` "obstacle": signed distance (> 0 separated); "workspace":
    containment clearance (> 0 inside). Returns a dict with
    ``min_m``, ``index`` (sample of the minimum), ``all_positive`` (every
    sample certified > 0; for a workspace only the minimum is sought, so
    this may be False while ``min_m`` > 0 is the answer) and ``n_exact``
    (exact queries made).
    """
    p_WE, q_WE = ee_poses(ee, np.asarray(positions, float), np.asarray(quaternions, float))
    n = len(p_WE)
    r_max = float(np.linalg.norm(ee.shape.radii))
    exact = np.full(n, np.nan)
    normals = {}

    def query(i, warm):
        A = ee.shape.moved(p_WE[i], q_WE[i])
        if role == "obstacle":
            res = signed_distance(A, shape, warm_start=warm)
            exact[i], normals[i] = res.distance, res.normal
        else:
            exact[i], normals[i] = containment_clearance(A, shape, warm_start=warm)

    warm = None
    coarse = list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else [])
    for i in coarse:
        query(i, warm)
        warm = normals[i]
    certify = role == "obstacle"
    while True:
        done = np.flatnonzero(~np.isnan(exact))
        # Lipschitz bound from the nearest exactly evaluated sample on each side
        pos = np.searchsorted(done, np.arange(n))
        lo = done[np.clip(pos - 1, 0, len(done) - 1)]
        hi = done[np.clip(pos, 0, len(done) - 1)]
        bound = np.maximum(_bound(exact, p_WE, q_WE, r_max, lo), _bound(exact, p_WE, q_WE, r_max, hi))
        bound[done] = exact[done]
        best = np.nanmin(exact)
        open_ = np.isnan(exact) & ((bound < best) | ((bound <= 0.0) & certify))
        todo = np.flatnonzero(open_)
        if len(todo) == 0:
            break
        # per contiguous run of open samples: its lowest bound and every 8th sample
        runs = np.split(todo, np.flatnonzero(np.diff(todo) > 1) + 1)
        picks = set()
        for r in runs:
            picks.add(int(r[np.argmin(bound[r])]))
            picks.update(int(i) for i in r[::8])
        for i in sorted(picks):
            j = lo[i] if abs(lo[i] - i) <= abs(hi[i] - i) else hi[i]
            query(i, normals[j])
    k = int(np.nanargmin(exact))
    return {"min_m": float(exact[k]), "index": k, "all_positive": bool(np.all(bound > 0.0)),
            "n_exact": int(np.count_nonzero(~np.isnan(exact)))}


def _bound(exact, p, q, r_max, j):
    return exact[j] - np.linalg.norm(p - p[j], axis=1) - r_max * rot.angle_between(q, q[j])
