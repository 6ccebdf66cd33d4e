"""Shared steps of the Chapter 5 experiments: set-up, fit, warnings.

Coupled rollouts and their checks are :mod:`lfdia_drake.fields.coupled_rollout`.

The certified clearance of a whole path is :mod:`lfdia_drake.fields.path_clearance`.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.common.errors import LfdiaWarning
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.fields.coupled_rollout import CoupledRun, coupled_rollout, gain_ratio, time_to_tolerance  # noqa: F401
from lfdia_drake.fields.scene import scene_shapes
from lfdia_drake.fields.path_clearance import exact_safety
from lfdia_drake.fields.potential_fields import PotentialField
from lfdia_drake.fields.superquadric import Superquadric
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
    """:func:`lfdia_drake.fields.path_clearance.exact_safety` of a coupled run, against the field's own shapes."""
    r = run_.rollout
    shapes = {s.name: (s.shape, s.role) for s in field.shapes}
    return exact_safety(field.end_effector, shapes, r.t, r.positions, r.quaternions, p_goal, tol=tol)
