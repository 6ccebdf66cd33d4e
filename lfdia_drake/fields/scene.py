"""Potential-field scenes from scenario files (:mod:`lfdia_drake.robot.scenario`).

A scenario's ``superquadrics`` list holds the shapes' geometry and roles
(obstacle, workspace, goal, end_effector); end-effector shapes are given in
frame "flange", i.e. relative to the tool frame T the CDMP moves, all others
in "world". The field parameters (thesis Tables B.3 to B.5) are not part of
the scenario schema; they are passed as a mapping from shape name to
:class:`FieldGains`, so one table module holds them (see
:mod:`lfdia_drake.experiments.ch5_tables`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common.skill_names import check_role
from lfdia_drake.common.errors import ScenarioError
from lfdia_drake.common.values import show
from lfdia_drake.fields.potential_fields import D_MIN_DEFAULT, FieldShape, PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric


@dataclass
class FieldGains:
    """Field parameters of one shape: repulsive ``lam`` (6,), ``iota``,
    ``eta``; attractive ``kappa`` (6,), ``c0`` (m); ``enabled``."""

    lam: list = field(default_factory=lambda: [0.0] * 6)
    iota: float = 1.0
    eta: float = 1.0
    kappa: list = field(default_factory=lambda: [0.0] * 6)
    c0: float = 0.0
    enabled: bool = True


def field_gains_of(name: str, g) -> FieldGains:
    """``g`` (a FieldGains or a mapping of its fields) as FieldGains; ScenarioError naming the shape and the
    field otherwise (a gains YAML's ``lambda:`` for ``lam:``)."""
    if isinstance(g, FieldGains):
        return g
    known = [f.name for f in dataclasses.fields(FieldGains)]
    if not isinstance(g, dict):
        raise ScenarioError(f"gains of {name!r}: expected a mapping of {', '.join(known)}; got {show(g)}")
    unknown = [k for k in g if k not in known]
    if unknown:
        raise ScenarioError(f"gains of {name!r}: unknown field {unknown[0]!r} (known: {', '.join(known)})")
    return FieldGains(**g)


def superquadric_of(entry, *, renormalize: bool = False) -> Superquadric:
    """A :class:`Superquadric` from a scenario entry (its pose in the entry's frame)."""
    return Superquadric.make([entry.a, entry.b, entry.c], [entry.eps1, entry.eps2], entry.position,
                             entry.quaternion, name=entry.name, renormalize=renormalize)


def scene_shapes(scenario, *, skill: str | None = None, renormalize: bool = False):
    """``(end_effectors, shapes)`` of a scenario, as dicts name -> object.

    ``end_effectors`` maps names to :class:`EndEffectorShape`; ``shapes``
    maps names to ``(Superquadric, role)``. With ``skill``, entries whose
    ``skills`` list is non-empty and lacks it are left out; ``skill`` is a
    role name of :mod:`lfdia_drake.common.skill_names`.
    """
    if skill is not None:
        check_role(skill, field="skill")
    ees, shapes = {}, {}
    for i, e in enumerate(scenario.superquadrics):
        if skill is not None and e.skills and skill not in e.skills:
            continue
        where = f"scenario '{scenario.name}': superquadrics[{i}] ('{e.name}')"
        try:
            sq = superquadric_of(e, renormalize=renormalize)
        except Exception as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        if e.role == "end_effector":
            if e.frame != "flange":
                raise ScenarioError(f"{where}.frame = {e.frame!r}: an end-effector shape must be given in frame 'flange'")
            ees[e.name] = EndEffectorShape(sq)
        else:
            if e.frame != "world":
                raise ScenarioError(f"{where}.frame = {e.frame!r}: a {e.role} shape must be given in frame 'world'")
            shapes[e.name] = (sq, e.role)
    return ees, shapes


def build_field(scenario, gains, *, end_effector: str | None = None, skill: str | None = None,
                renormalize: bool = False, d_min: float = D_MIN_DEFAULT,
                goal_attraction: str = "velocity", distance: str = "radial") -> PotentialField:
    """The :class:`PotentialField` of a scenario with per-shape ``gains``.

    Parameters
    ----------
    scenario : lfdia_drake.robot.scenario.Scenario.
    gains : mapping shape name -> FieldGains (or a dict of its fields). Exactly
        the shapes named here take part; each must exist in the scenario.
    end_effector : name of the end-effector shape; may be omitted when the
        scenario (after the ``skill`` filter) has exactly one.
    renormalize : accept non-unit quaternions, renormalised with a warning.
    goal_attraction : "velocity" (eq. 5.26) or "acceleration" (the thesis'
        figures); see :class:`~lfdia_drake.fields.potential_fields.PotentialField`.
    distance : "radial" (thesis) or "exact" (certified lower bounds, same class).
    """
    ees, shapes = scene_shapes(scenario, skill=skill, renormalize=renormalize)
    if end_effector is None:
        if len(ees) != 1:
            raise ScenarioError(f"scenario '{scenario.name}': name the end-effector shape; found {sorted(ees)}")
        end_effector = next(iter(ees))
    if end_effector not in ees:
        raise ScenarioError(f"scenario '{scenario.name}': no end-effector shape named {end_effector!r}; have {sorted(ees)}")
    field_shapes = []
    for name, g in gains.items():
        if name not in shapes:
            raise ScenarioError(f"scenario '{scenario.name}': gains given for unknown shape {name!r}; have {sorted(shapes)}")
        g = field_gains_of(name, g)
        sq, role = shapes[name]
        try:
            field_shapes.append(FieldShape(sq, role, lam=np.asarray(g.lam, float), iota=g.iota, eta=g.eta,
                                           kappa=np.asarray(g.kappa, float), c0=g.c0, enabled=g.enabled))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ScenarioError):
                raise
            raise ScenarioError(f"gains of {name!r}: {exc}") from None
    return PotentialField(ees[end_effector], field_shapes, d_min=d_min, goal_attraction=goal_attraction,
                          distance=distance)
