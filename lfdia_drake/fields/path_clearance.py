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
from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.coupled_rollout import time_to_tolerance
from lfdia_drake.fields.exact_distance import containment_clearance, signed_distance


def ee_poses(ee, positions, quaternions):
    """World poses of the end-effector shape: centres (n, 3), quaternions (n, 4)."""
    R_WT = rot.to_rotation_matrix(quaternions)
    p_WE = positions + R_WT @ ee.p_TE
    R_WE = R_WT @ ee.R_TE
    return p_WE, rot.from_rotation_matrix(R_WE)


def path_clearance(ee, shape, role: str, positions, quaternions, *, stride: int = 50,
                   workspace_bound: str = "estimate"):
    """Exact minimum clearance (m) of the end-effector shape along a path.

    ``role`` "obstacle": signed distance (> 0 separated); "workspace":
    containment clearance (> 0 inside). Returns a dict with
    ``min_m``, ``index`` (sample of the minimum), ``all_positive`` (every
    sample certified > 0; for a workspace with the "estimate" bound only the
    minimum is sought, so this may be False while ``min_m`` > 0 is the
    answer) and ``n_exact`` (exact queries made).

    ``workspace_bound``: "estimate" -- the containment clearance maximised
    over directions (an upper bound, exact to the optimiser's tolerance);
    "certified" -- the lower bound of :class:`lfdia_drake.fields.exact_field.InnerPolytope`
    (conservative by at most its ``gap_m``), and every sample certified.
    """
    if workspace_bound not in ("estimate", "certified"):
        raise InputError(f"workspace_bound must be 'estimate' or 'certified'; got {workspace_bound!r}")
    p_WE, q_WE = ee_poses(ee, np.asarray(positions, float), np.asarray(quaternions, float))
    n = len(p_WE)
    r_max = float(np.linalg.norm(ee.shape.radii))
    exact = np.full(n, np.nan)
    normals = {}

    certified_ws = role == "workspace" and workspace_bound == "certified"
    if certified_ws:
        from lfdia_drake.fields.exact_field import containment_lower_bound, inner_polytope
        from lfdia_drake.fields.exact_distance_fast import pack

        poly, out = inner_polytope(shape), np.empty(12)

    def query(i, warm):
        A = ee.shape.moved(p_WE[i], q_WE[i])
        if certified_ws:
            containment_lower_bound(pack(A), poly.normals, poly.offsets, r_max, -1, out)
            exact[i], normals[i] = out[0], None
        elif role == "obstacle":
            res = signed_distance(A, shape, warm_start=warm)
            exact[i], normals[i] = res.distance, res.normal
        else:
            exact[i], normals[i] = containment_clearance(A, shape, warm_start=warm)

    warm = None
    coarse = list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else [])
    for i in coarse:
        query(i, warm)
        warm = normals[i]
    certify = role == "obstacle" or certified_ws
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


def exact_safety(ee, shapes: dict, t, positions, quaternions, p_goal, *, tol: float = 1e-3) -> dict:
    """Exact-distance safety of a reproduced path: the report's ``exact_safety`` entry.

    Parameters
    ----------
    ee : EndEffectorShape; shapes : name -> (Superquadric, role) (goals ignored).
    t (n,) s; positions (n, 3) m; quaternions (n, 4) tool poses; p_goal (3,) m.
    tol : m, the goal tolerance of ``time_to_1mm_s``.

    Returns
    -------
    dict with ``min_exact_clearance_m`` per obstacle (certified signed
    distance) and workspace (certified lower bound, inner polytope),
    ``penetration_free``, ``inside_workspace_exact`` (every sample certified
    > 0), ``time_to_1mm_s`` (None if never) and ``final_position_error_m``.
    """
    clear = {}
    for name, (shape, role) in shapes.items():
        if role in ("obstacle", "workspace"):
            clear[name] = (role, path_clearance(ee, shape, role, positions, quaternions,
                                                workspace_bound="certified"))
    return {
        "min_exact_clearance_m": {n: c["min_m"] for n, (_, c) in clear.items()},
        "penetration_free": all(c["all_positive"] for r, c in clear.values() if r == "obstacle"),
        "inside_workspace_exact": all(c["all_positive"] for r, c in clear.values() if r == "workspace"),
        "time_to_1mm_s": time_to_tolerance(t, positions, p_goal, tol),
        "final_position_error_m": float(np.linalg.norm(np.asarray(positions)[-1] - np.asarray(p_goal))),
    }
