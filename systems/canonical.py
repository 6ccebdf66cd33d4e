"""Canonical system of a DMP as a Drake LeafSystem (thesis eq. 3.2)."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

from lfdia_drake.cdmp.basis import ALPHA_S_DEFAULT, check_positive


class CanonicalSystem(LeafSystem):
    """Phase ``s`` with ``tau ds/dt = -alpha_s s``, starting at 1.

    Continuous state: ``s`` (1). Numeric parameter: ``tau`` (s), set with
    :meth:`set_tau`. Output ports ``phase`` (1) and ``tau`` (1, s): this
    parameter is the one copy of tau in a CDMP diagram; the transformation
    system and any coupling read it from this port.
    """

    def __init__(self, *, tau: float, alpha_s: float = ALPHA_S_DEFAULT):
        super().__init__()
        self._alpha_s = check_positive(alpha_s, name="alpha_s")
        self._tau_index = self.DeclareNumericParameter(BasicVector([check_positive(tau, name="tau")]))
        state_index = self.DeclareContinuousState(BasicVector([1.0]))
        self.DeclareStateOutputPort("phase", state_index)
        self.DeclareVectorOutputPort("tau", 1, lambda ctx, out: out.SetAtIndex(0, self.get_tau(ctx)),
                                     prerequisites_of_calc={self.all_parameters_ticket()})

    @property
    def alpha_s(self) -> float:
        return self._alpha_s

    def set_tau(self, context, tau: float) -> None:
        """Temporal scale (s) in ``context``; smaller tau runs faster."""
        context.get_mutable_numeric_parameter(self._tau_index).SetAtIndex(0, check_positive(tau, name="tau"))

    def get_tau(self, context) -> float:
        return context.get_numeric_parameter(self._tau_index).GetAtIndex(0)

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:  # noqa: N802
        s = context.get_continuous_state_vector().GetAtIndex(0)
        derivatives.get_mutable_vector().SetAtIndex(0, -self._alpha_s * s / self.get_tau(context))
