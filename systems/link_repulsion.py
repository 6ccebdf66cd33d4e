"""Link repulsion (thesis 7.2.3) as a Drake LeafSystem beside the end-effector's coupling.

Thin over :class:`lfdia_drake.robot.link_repulsion.LinkRepulsion`: the
links' distances to the obstacles, their gradients through ``J_L^T`` and the
damped ``J_T^-T``, and the repulsive term in the CDMP's error coordinates
are computed there; this system maps ports.

Input ports
    ``position`` (6: the arm's joint positions, rad; in the closed loop the
    motion generator's command, the configuration of the CDMP's last pose);
    ``error_state`` (12: ``y = [x - x_T, e_q]`` and ``z``, as the CDMP
    systems' output); ``tau`` (1, s).
Output ports
    ``coupling_acceleration`` (6): to add to the end-effector coupling's
    term at the CDMP's input of that name (:mod:`lfdia_drake.diagrams.link_repulsion_loop`);
    ``distances`` (links x obstacles, row-major): link-obstacle distances, m.

Direct feedthrough (computed from the inputs when asked, cached), as the
end-effector coupling with ``period=None``: the discrete CDMP reads the
term once per step. Penetrations (a distance at or below ``d_min``) are
warned about once per link-obstacle pair and system.
"""

from __future__ import annotations

import warnings

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from lfdia_drake.cdmp.basis import check_positive
from lfdia_drake.common.errors import LfdiaWarning


class LinkRepulsionSystem(LeafSystem):
    """See the module docstring; ``link_field`` a LinkRepulsion."""

    def __init__(self, link_field):
        super().__init__()
        self.link_field = link_field
        nl, no = link_field.shape
        self.n = nl * no
        self._warned = set()
        self._q = self.DeclareVectorInputPort("position", 6)
        self._state = self.DeclareVectorInputPort("error_state", 12)
        self._tau = self.DeclareVectorInputPort("tau", 1)
        cache = self.DeclareCacheEntry(
            "link field", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(6 + self.n)),
                                        calc=lambda ctx, out: out.set_value(self._compute(ctx))),
            prerequisites_of_calc={self.all_input_ports_ticket()})
        deps = {cache.ticket()}
        self.DeclareVectorOutputPort("coupling_acceleration", 6,
                                     lambda c, o: o.SetFromVector(cache.Eval(c)[:6]), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("distances", self.n,
                                     lambda c, o: o.SetFromVector(cache.Eval(c)[6:]), prerequisites_of_calc=deps)

    def _compute(self, context) -> np.ndarray:
        q = self._q.Eval(context)
        s = self._state.Eval(context)
        tau = check_positive(float(self._tau.Eval(context)[0]), name="tau")
        res = self.link_field.evaluate(q, s[3:6], s[6:] / tau)
        for pair in res.clamped:
            if pair not in self._warned:
                self._warned.add(pair)
                warnings.warn(f"link '{pair[0]}' penetrates obstacle '{pair[1]}' ({self.link_field.distance} distance "
                              f"<= d_min = {self.link_field.d_min} m); distance clamped in the link field",
                              LfdiaWarning, stacklevel=2)
        return np.concatenate([res.c_acc, res.distances.ravel()])
