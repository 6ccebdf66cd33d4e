"""A CDMP rolled out with a potential field coupled in, and what the thesis'
Chapter 5 measures on it: the field's terms along the path, the time to a
goal tolerance, and the ratio of the thesis' rotational gradient to ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfdia_drake.common import rotations as rot


@dataclass
class CoupledRun:
    """A coupled rollout and the field re-evaluated at its samples.

    ``rollout``: the :class:`lfdia_drake.cdmp.model.Rollout`; ``distances`` (n, m)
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
