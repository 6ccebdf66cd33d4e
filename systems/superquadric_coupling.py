"""Superquadric potential-field coupling of a CDMP as a Drake LeafSystem.

Thin over :class:`lfdia_drake.fields.potential_fields.PotentialField`: the field's
math is there; this system holds the scene as parameters and maps ports.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from lfdia_drake.cdmp.basis import check_positive
from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.potential_fields import PotentialField


class SuperquadricCoupling(LeafSystem):
    """Repulsive and attractive coupling terms (thesis 5.19 to 5.27) for a CDMP.

    Input ports
        ``pose`` (RigidTransform X_WT of the tool frame the CDMP moves);
        ``error_state`` (12: ``y = [x - x_T, e_q]`` then the tau-scaled
        velocities ``z``; the CDMP velocity is ``z / tau``), as
        :class:`CartesianDmpSystem`'s ``error_state`` output.
    Output ports
        ``coupling_acceleration`` (6), ``coupling_velocity`` (6): in the
        CDMP's error coordinates, to its inputs of the same names;
        ``distances`` (n): radial distances (m) of all n scene shapes,
        switched off or not; ``wrenches`` (6 n): each shape's term
        (repulsive: acceleration, goal: velocity), zero when off.
    Numeric parameters
        ``tau`` (s, the CDMP's temporal scale), ``enabled`` (n, 1 = on),
        set with :meth:`set_tau` and :meth:`set_enabled`.

    Penetration warnings (a shape's distance at or below ``d_min``): with
    ``period``, once per shape and simulation (the shapes already reported
    are part of the discrete state, so every context starts afresh); without,
    at every evaluation that clamps.

    With ``period`` (s) the terms are computed at that rate (a discrete
    update, as a 500 Hz RTDE loop would) and held in between: the outputs
    then do not depend on the inputs directly, which breaks the loop with
    a CDMP system whose outputs declare feedthrough from its coupling
    inputs. With ``period=None`` they are computed continuously (direct
    feedthrough from both inputs).
    """

    def __init__(self, field: PotentialField, *, tau: float, period: float | None = 0.002):
        super().__init__()
        self._shapes = list(field.shapes)
        self._ee = field.end_effector
        self._d_min = field.d_min
        self._fields = {}
        n = self.n = len(self._shapes)
        self.names = [s.name for s in self._shapes]
        self._all = PotentialField(self._ee, [dataclasses.replace(s, enabled=True) for s in self._shapes],
                                   d_min=self._d_min)
        self._tau = self.DeclareNumericParameter(BasicVector([check_positive(tau, name="tau")]))
        self._enabled = self.DeclareNumericParameter(BasicVector([1.0 if s.enabled else 0.0 for s in self._shapes]))
        self._pose = self.DeclareAbstractInputPort("pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareVectorInputPort("error_state", 12)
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
            xd = self.DeclareDiscreteState(self._size + n)  # values, then "reported" flags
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
    def set_tau(self, context, tau: float) -> None:
        context.get_mutable_numeric_parameter(self._tau).SetAtIndex(0, check_positive(tau, name="tau"))

    def set_enabled(self, context, name: str, enabled: bool) -> None:
        """Switch the shape ``name`` on or off in ``context``."""
        if name not in self.names:
            raise InputError(f"no shape named {name!r}; have {self.names}")
        context.get_mutable_numeric_parameter(self._enabled).SetAtIndex(self.names.index(name), float(bool(enabled)))

    def enabled(self, context) -> list:
        return [v > 0.5 for v in context.get_numeric_parameter(self._enabled).get_value()]

    # -- evaluation -------------------------------------------------------------
    def _field(self, mask) -> PotentialField:
        key = tuple(mask)
        if key not in self._fields:
            shapes = [dataclasses.replace(s, enabled=m) for s, m in zip(self._shapes, key)]
            self._fields[key] = PotentialField(self._ee, shapes, d_min=self._d_min)
        return self._fields[key]

    def _compute(self, context, *, warn: bool = False):
        """``(values, FieldResult)`` at the context's inputs."""
        X = self._pose.Eval(context)
        s = self._state.Eval(context)
        tau = context.get_numeric_parameter(self._tau).GetAtIndex(0)
        mask = self.enabled(context)
        field = self._field(mask)
        p, R = X.translation(), X.rotation().matrix()
        res = field.evaluate(p, R, s[3:6], s[6:] / tau, tau)
        if warn and res.clamped:
            field.report_clamped(res)
        out = np.zeros(self._size)
        out[:6], out[6:12] = res.c_acc, res.c_vel
        d_all, _ = self._all.model.evaluate(p, R, with_gradient=False)
        order = [self._all.names.index(nm) for nm in self.names]
        out[12:12 + self.n] = d_all[order]
        W = np.zeros((self.n, 6))
        for j, nm in enumerate(res.names):
            W[self.names.index(nm)] = res.wrenches[j]
        out[12 + self.n:] = W.ravel()
        return out, res

    def _update(self, context, discrete_state) -> None:
        values, res = self._compute(context)
        reported = context.get_discrete_state(0).get_value()[self._size:] > 0.5
        new = [nm for nm in res.clamped if not reported[self.names.index(nm)]]
        if new:
            self._field(self.enabled(context)).report_clamped(res, set(res.clamped) - set(new))
            for nm in new:
                reported[self.names.index(nm)] = True
        discrete_state.get_mutable_vector().SetFromVector(np.concatenate([values, reported.astype(float)]))
