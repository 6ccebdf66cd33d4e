"""Shared steps of the Chapter 5 experiments: set-up, fit, warnings.

Coupled rollouts and their checks are :mod:`lfdia_drake.fields.coupled_rollout`.

The certified clearance of a whole path is :mod:`lfdia_drake.fields.path_clearance`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.common.errors import LfdiaWarning
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.fields.coupled_rollout import CoupledRun, coupled_rollout, gain_ratio, time_to_tolerance  # noqa: F401
from lfdia_drake.fields.scene import scene_shapes
from .ch5_tables import DT


def setup(out_dir, params: dict, demonstration):
    """The steps every Chapter 5 experiment starts with: ``(out_dir, scenario,
    dmp, end_effector, shapes)`` from a parameter table and its demonstration."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_builtin_scenario(params["scenario"])
    t, p, q = demonstration(DT)
    dmp = fit_cdmp(t, p, q, params["cdmp"])
    ees, shapes = scene_shapes(scenario)
    return out_dir, scenario, dmp, ees["end_effector"], shapes


def fit_cdmp(t, p, q, cdmp_params: dict) -> CartesianDmp:
    """CDMP of a demonstration with a table's ``alpha_s``, ``stiffness``, ``n_basis``."""
    return CartesianDmp.fit(t, p, q, n_basis=int(cdmp_params["n_basis"]), stiffness=cdmp_params["stiffness"],
                            alpha_s=cdmp_params["alpha_s"])


def quiet(fn, *args, **kwargs):
    """Call ``fn`` and return ``(result, [warning messages])`` (LfdiaWarnings collected)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LfdiaWarning)
        out = fn(*args, **kwargs)
    return out, [str(w.message) for w in caught if issubclass(w.category, LfdiaWarning)]
