"""Superquadric potential-field coupling of a CDMP as a Drake LeafSystem.

Thin over :class:`lfdia_drake.fields.potential_fields.PotentialField`: the field's
math is there; this system holds the scene as parameters and maps ports.
Skill-dependent scenes (thesis Section 6.4, Fig. 6.8, Table B.5) are
:class:`CouplingScene` s, each an end-effector shape (with or without the
grasped workpiece, its own TCP offset) and the set of shapes switched on;
the input ``scene`` selects one at run time, so a sequencer switches scenes
without rebuilding the Diagram.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from lfdia_drake.cdmp.basis import check_positive
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.memo import BoundedMemo
from lfdia_drake.fields.potential_fields import PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape

#: the scene fields kept per coupling, by shape poses and switches (a moving tracked shape makes a new entry
#: every step; shapes standing still reuse theirs)
SCENE_FIELDS_KEPT = 8


@dataclass(frozen=True)
class CouplingScene:
    """One skill's scene: ``end_effector`` (None: the field's) and the names
    of the shapes switched on (None: those enabled in the field)."""

    end_effector: EndEffectorShape | None = None
    enabled: tuple | None = None


class SuperquadricCoupling(LeafSystem):
    """Repulsive and attractive coupling terms (thesis 5.19 to 5.27) for a CDMP.

    Input ports
        ``pose`` (RigidTransform X_WT of the tool frame the CDMP moves);
        ``error_state`` (12: ``y = [x - x_T, e_q]`` then the tau-scaled
        velocities ``z``; the CDMP velocity is ``z / tau``), as the CDMP
        systems' ``error_state`` output; ``tau`` (1, s: the CDMP's temporal
        scale, from the system that owns it); ``scene`` (1, optional:
        index into ``scenes``, -1 = no coupling; default 0); ``shape_poses``
        (7 n, optional: each shape's pose p (m), q (w, x, y, z) in W, in the
        order of ``names``; unconnected: the field's poses), how tracked
        obstacles move the field (:class:`~lfdia_drake.systems.tracked_poses.LcmTrackedPoses`).
    Output ports
        ``coupling_acceleration`` (6), ``coupling_velocity`` (6): in the
        CDMP's error coordinates, to its inputs of the same names;
        ``distances`` (n): radial distances (m) of all n scene shapes to the
        active scene's end-effector, switched off or not; ``wrenches``
        (6 n): each shape's term (repulsive: acceleration, goal:
        velocity), zero when off.
    Numeric parameter
        ``enabled`` (n, 1 = on; ANDed with the scene's set), set with
        :meth:`set_enabled`.

    Penetration warnings (a shape's distance at or below ``d_min``): with
    ``period``, once per shape and simulation (the shapes already reported
    are part of the discrete state, so every context starts afresh); without,
    at every evaluation that clamps.

    With ``period`` (s) the terms are computed at that rate (a discrete
    update, as a 500 Hz RTDE loop would) and held in between: the outputs
    then do not depend on the inputs directly. With ``period=None`` they
    are computed from the inputs when asked (direct feedthrough), which
    suits a discrete CDMP that reads them once per step.
    """

    def __init__(self, field: PotentialField, *, scenes=None, period: float | None = 0.002):
        super().__init__()
        self._shapes = list(field.shapes)
        self._d_min = field.d_min
        n = self.n = len(self._shapes)
        self.names = [s.name for s in self._shapes]
        default = tuple(s.name for s in self._shapes if s.enabled)
        self.scenes = [CouplingScene(sc.end_effector or field.end_effector,
                                     default if sc.enabled is None else tuple(sc.enabled))
                       for sc in (scenes or [CouplingScene()])]
        for i, sc in enumerate(self.scenes):
            unknown = set(sc.enabled) - set(self.names)
            if unknown:
                raise InputError(f"scenes[{i}] enables unknown shapes {sorted(unknown)}; have {self.names}")
        # Every scene's field over all shapes (distances of those switched off) is fixed;
        # the fields of the shapes switched on depend on the ``enabled`` parameter and
        # live in the context's cache.
        self._all = [PotentialField(sc.end_effector, [dataclasses.replace(s, enabled=True) for s in self._shapes],
                                    d_min=self._d_min) for sc in self.scenes]
        # rows of each all-shapes field's distances in the order of ``names``
        self._all_rows = [np.array([f.names.index(nm) for nm in self.names], dtype=int) for f in self._all]
        self._enabled = self.DeclareNumericParameter(BasicVector(np.ones(n)))
        self._pose = self.DeclareAbstractInputPort("pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareVectorInputPort("error_state", 12)
        self._tau = self.DeclareVectorInputPort("tau", 1)
        self._scene = self.DeclareVectorInputPort("scene", 1)
        self._shape_poses = self.DeclareVectorInputPort("shape_poses", 7 * n)
        scene_fields = self.DeclareCacheEntry(
            "scene fields", ValueProducer(allocate=lambda: AbstractValue.Make(None),
                                          calc=lambda ctx, out: out.set_value(self._calc_scene_fields(ctx))),
            prerequisites_of_calc={self.all_parameters_ticket(),
                                   self.input_port_ticket(self._shape_poses.get_index())})
        self._scene_fields = scene_fields.Eval
        self._memo = BoundedMemo(SCENE_FIELDS_KEPT)  # (shape_poses bytes, enabled bytes) -> scene fields
        self._size = 12 + 7 * n
        if period is None:
            deps = {self.all_input_ports_ticket(), self.all_parameters_ticket()}
            cache = self.DeclareCacheEntry(
                "field evaluation",
                ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(self._size)),
                              calc=lambda ctx, out: out.set_value(self._compute(ctx, warn=True)[0])),
                prerequisites_of_calc=deps)
            self._values = lambda ctx: cache.Eval(ctx)
            deps = {cache.ticket()}
        else:
            period = check_positive(period, name="period")
            xd = self._xd = self.DeclareDiscreteState(self._size + n)  # values, then "reported" flags
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareInitializationDiscreteUpdateEvent(self._update)
            self._values = lambda ctx: ctx.get_discrete_state(xd).get_value()[: self._size]
            deps = {self.discrete_state_ticket(xd)}
        self.period = period
        self.DeclareVectorOutputPort("coupling_acceleration", 6, lambda c, o: o.SetFromVector(self._values(c)[:6]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("coupling_velocity", 6, lambda c, o: o.SetFromVector(self._values(c)[6:12]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("distances", n, lambda c, o: o.SetFromVector(self._values(c)[12:12 + n]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("wrenches", 6 * n, lambda c, o: o.SetFromVector(self._values(c)[12 + n:]),
                                     prerequisites_of_calc=deps)

    # -- parameters -----------------------------------------------------------
    def set_enabled(self, context, name: str, enabled: bool) -> None:
        """Switch the shape ``name`` on or off in ``context`` (all scenes)."""
        if name not in self.names:
            raise InputError(f"no shape named {name!r}; have {self.names}")
        context.get_mutable_numeric_parameter(self._enabled).SetAtIndex(self.names.index(name), float(bool(enabled)))

    def enabled(self, context, scene: int = 0) -> list:
        on = context.get_numeric_parameter(self._enabled).get_value()
        allowed = set(self.scenes[scene].enabled) if scene >= 0 else set()
        return [v > 0.5 and nm in allowed for v, nm in zip(on, self.names)]

    # -- evaluation -------------------------------------------------------------
    def _shapes_at(self, context) -> list | None:
        """The shapes moved to the ``shape_poses`` input; None when it is unconnected or holds the nominal poses."""
        if not self._shape_poses.HasValue(context):
            return None
        poses = self._shape_poses.Eval(context)
        moved = [dataclasses.replace(s, shape=s.shape.moved(poses[7 * i:7 * i + 3], poses[7 * i + 3:7 * i + 7]))
                 for i, s in enumerate(self._shapes)]
        same = all(np.array_equal(m.shape.p_WS, s.shape.p_WS) and np.array_equal(m.shape.q_WS, s.shape.q_WS)
                   for m, s in zip(moved, self._shapes))
        return None if same else moved

    def _calc_scene_fields(self, context) -> list:
        """Per scene ``(mask, field of the shapes switched on or None, their rows in names, the field of
        all shapes)`` for the ``enabled`` parameter and the ``shape_poses`` input.

        A pure function of those two values, memoised by them (:data:`SCENE_FIELDS_KEPT` entries): a tracker
        rewrites ``shape_poses`` every step, which invalidates the cache entry although the shapes mostly stand
        still, and building the fields anew each time was half a live Diagram step's cost."""
        poses = self._shape_poses.Eval(context).tobytes() if self._shape_poses.HasValue(context) else None
        key = (poses, context.get_numeric_parameter(self._enabled).get_value().tobytes())
        return self._memo.get(key, lambda: self._build_scene_fields(context))

    def _build_scene_fields(self, context) -> list:
        moved = self._shapes_at(context)
        base = self._shapes if moved is None else moved
        out = []
        for scene in range(len(self.scenes)):
            mask = tuple(self.enabled(context, scene))
            shapes = [dataclasses.replace(s, enabled=m) for s, m in zip(base, mask)]
            field = PotentialField(self.scenes[scene].end_effector, shapes, d_min=self._d_min) if any(mask) else None
            rows = None if field is None else np.array([self.names.index(nm) for nm in field.names], dtype=int)
            everything = self._all[scene] if moved is None else PotentialField(
                self.scenes[scene].end_effector, [dataclasses.replace(s, enabled=True) for s in moved],
                d_min=self._d_min)
            out.append((mask, field, rows, everything))
        return out

    def field(self, context, scene: int) -> PotentialField | None:
        """The field of ``scene`` in ``context`` (its shapes switched on; None: none is)."""
        return self._scene_fields(context)[scene][1]

    def _scene_index(self, context) -> int:
        if not self._scene.HasValue(context):
            return 0
        k = int(round(self._scene.Eval(context)[0]))
        if k >= len(self.scenes):
            raise InputError(f"scene {k} out of range: {len(self.scenes)} scene(s)")
        return k

    def _compute(self, context, *, warn: bool = False):
        """``(values, FieldResult or None)`` at the context's inputs."""
        n = self.n
        out = np.zeros(self._size)
        scene = self._scene_index(context)
        X = self._pose.Eval(context)
        p, R = X.translation(), X.rotation().matrix()
        fields = self._scene_fields(context)
        mask, field, rows, everything = fields[scene] if scene >= 0 else ((False,) * n, None, None, fields[0][3])
        if field is None or len(rows) < n:  # distances of the shapes switched off too
            d_all, _ = everything.model.evaluate(p, R, with_gradient=False)
            out[12:12 + n] = d_all[self._all_rows[max(scene, 0)]]
        if field is None:
            return out, None
        s = self._state.Eval(context)
        tau = check_positive(float(self._tau.Eval(context)[0]), name="tau")
        res = field.evaluate(p, R, s[3:6], s[6:] / tau, tau)
        if warn and res.clamped:
            field.report_clamped(res)
        out[:6], out[6:12] = res.c_acc, res.c_vel
        if len(rows) == n:
            out[12 + rows] = res.distances
        out[12 + n:].reshape(n, 6)[rows] = res.wrenches
        return out, res

    def _update(self, context, discrete_state) -> None:
        values, res = self._compute(context)
        reported = context.get_discrete_state(self._xd).get_value()[self._size:] > 0.5
        if res is not None:
            new = [nm for nm in res.clamped if not reported[self.names.index(nm)]]
            if new:
                self.field(context, self._scene_index(context)).report_clamped(res, set(res.clamped) - set(new))
                for nm in new:
                    reported[self.names.index(nm)] = True
        discrete_state.get_mutable_vector(self._xd).SetFromVector(np.concatenate([values, reported.astype(float)]))
