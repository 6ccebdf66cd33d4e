"""Shared steps of the Chapter 5 experiments: fit, coupled rollout, checks.

The certified clearance of a whole path is :mod:`lfdia_drake.path_clearance`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..cdmp import CartesianDmp
from ..errors import LfdiaWarning
from ..scenario import load_builtin_scenario
from ..path_clearance import exact_safety, time_to_tolerance  # noqa: F401  (re-exported for the experiments)
from ..potential_fields import PotentialField
from ..superquadric import Superquadric
from ..superquadric_scene import scene_shapes
from .ch5_tables import DT


def setup(out_dir, params: dict, demonstration, *, fit: dict | None = None):
    """The steps every Chapter 5 experiment starts with: ``(out_dir, scenario,
    dmp, end_effector, shapes)`` from a parameter table and its demonstration
    (``fit``: options of :meth:`CartesianDmp.fit`, default the project's)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_builtin_scenario(params["scenario"])
    t, p, q = demonstration(DT)
    dmp = fit_cdmp(t, p, q, params["cdmp"], fit=fit)
    ees, shapes = scene_shapes(scenario)
    return out_dir, scenario, dmp, ees["end_effector"], shapes


def fit_cdmp(t, p, q, cdmp_params: dict, *, fit: dict | None = None) -> CartesianDmp:
    """CDMP of a demonstration with a table's ``alpha_s``, ``stiffness``, ``n_basis``
    and the fit options ``fit`` (``weights_method``, ``differentiation``,
    ``rest_padding``; default the project's)."""
    return CartesianDmp.fit(t, p, q, n_basis=int(cdmp_params["n_basis"]), stiffness=cdmp_params["stiffness"],
                            alpha_s=cdmp_params["alpha_s"], **(fit or {}))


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


def exact_mode_field(radial_field, *, workspace_extension_m: float = 0.0):
    """The exact-safety twin of a radial field: same shapes and gains,
    ``distance="exact"``; each workspace optionally extended by
    ``workspace_extension_m`` downwards (bottom face lowered, top kept), for
    scenes whose start or goal already touch the bottom by exact distance."""
    shapes = []
    for s in radial_field.shapes:
        sq = s.shape
        if s.role == "workspace" and workspace_extension_m > 0.0:
            h = workspace_extension_m / 2.0
            sq = Superquadric.make(sq.radii + [0.0, 0.0, h], sq.eps, sq.p_WS - sq.R_WS @ [0.0, 0.0, h], sq.q_WS,
                                   name=sq.name)
        shapes.append(dataclasses.replace(s, shape=sq))
    return PotentialField(radial_field.end_effector, shapes, d_min=radial_field.d_min,
                          goal_attraction=radial_field.goal_attraction, distance="exact")


def exact_safety_of(run_: CoupledRun, field, p_goal, tol: float) -> dict:
    """:func:`lfdia_drake.path_clearance.exact_safety` of a coupled run, against the field's own shapes."""
    r = run_.rollout
    shapes = {s.name: (s.shape, s.role) for s in field.shapes}
    return exact_safety(field.end_effector, shapes, r.t, r.positions, r.quaternions, p_goal, tol=tol)
