"""Shared steps of the Chapter 5 experiments: fit, coupled rollout, checks.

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

import warnings
from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..cdmp import CartesianDmp
from ..errors import LfdiaWarning
from ..superquadric_distance import containment_clearance, signed_distance


def fit_cdmp(t, p, q, cdmp_params: dict) -> CartesianDmp:
    """CDMP of a demonstration with a table's ``alpha_s``, ``stiffness``, ``n_basis``."""
    return CartesianDmp.fit(t, p, q, n_basis=int(cdmp_params["n_basis"]), stiffness=cdmp_params["stiffness"],
                            alpha_s=cdmp_params["alpha_s"])


@dataclass
class CoupledRun:
    """A coupled rollout and the field re-evaluated at its samples.

    ``rollout``: the :class:`lfdia_drake.cdmp.Rollout`; ``distances`` (n, m)
    radial distances and ``wrenches`` (n, m, 6) per shape (``names``); for
    explicit Euler these are exactly the terms the step used.
    """

    rollout: object
    names: list
    distances: np.ndarray
    wrenches: np.ndarray


def coupled_rollout(dmp, field, *, method: str, dt: float, duration: float, p_goal=None) -> CoupledRun:
    """Roll ``dmp`` out with ``field`` coupled in; check the start pose first."""
    p_start, q_start = dmp.p_start, dmp.q_start
    field.check_start(p_start, q_start)
    r = dmp.rollout(dt=dt, duration=duration, method=method, coupling=field.coupling(), p_goal=p_goal)
    R_goal = rot.to_rotation_matrix(dmp.q_goal)
    pg = dmp.p_goal if p_goal is None else np.asarray(p_goal, float)
    res = [field.evaluate_dmp(r.y[k], r.z[k], r.tau, pg, R_goal) for k in range(len(r.t))]
    return CoupledRun(r, list(field.names), np.array([x.distances for x in res]),
                      np.array([x.wrenches for x in res]))


def time_to_tolerance(t, positions, p_goal, tol: float):
    """First time (s) from which ``|p - p_goal| < tol`` holds to the end; None if never."""
    err = np.linalg.norm(np.asarray(positions) - np.asarray(p_goal), axis=1)
    bad = np.flatnonzero(err >= tol)
    if len(bad) == 0:
        return float(t[0])
    if bad[-1] == len(t) - 1:
        return None
    return float(t[bad[-1] + 1])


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


def gain_ratio(field, run: CoupledRun) -> dict:
    """Ratio of the thesis' rotational gradient (d/d(qx, qy, qz), qw implied)
    to ours (d/de_q) along a run, over the repulsive shapes while active.

    Returns median, min and max of ``|grad_thesis| / |grad_ours|``.
    """
    r = run.rollout
    ratios = []
    for k in range(0, len(r.t), 5):
        q = r.quaternions[k]
        R_WT = rot.to_rotation_matrix(q)
        gth = field.model.evaluate(r.positions[k], R_WT)[3]
        _, _, g = field.gradients(r.positions[k], R_WT, r.y[k, 3:])
        active = np.linalg.norm(run.wrenches[k, : field.n_rep], axis=1) > 0.0
        if not active.any():
            continue
        qs = rot.shortest(q)
        # d theta_W / d q_v with q_w = sqrt(1 - |q_v|^2) implied: row j is
        # 2 vec(dq_j * conj(q)) with dq_j = (-q_vj / q_w, e_j)
        dq = np.concatenate([(-qs[1:] / max(qs[0], 1e-9))[:, None], np.eye(3)], axis=1)
        J = 2.0 * rot.multiply(dq, rot.conjugate(qs))[:, 1:]  # row j: dtheta/dq_vj
        thesis = gth[: field.n_rep][active] @ J.T
        ours = g[: field.n_rep, 3:][active]
        nz = np.linalg.norm(ours, axis=1) > 1e-9
        ratios.extend(np.linalg.norm(thesis[nz], axis=1) / np.linalg.norm(ours[nz], axis=1))
    if not ratios:
        return {"median": None, "min": None, "max": None, "samples": 0}
    a = np.array(ratios)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()), "samples": int(len(a))}


def quiet(fn, *args, **kwargs):
    """Call ``fn`` and return ``(result, [warning messages])`` (LfdiaWarnings collected)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LfdiaWarning)
        out = fn(*args, **kwargs)
    return out, [str(w.message) for w in caught if issubclass(w.category, LfdiaWarning)]
