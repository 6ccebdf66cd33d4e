"""A CDMP with superquadric potential-field coupling as a Drake Diagram.

``add_superquadric_coupling`` wires a :class:`SuperquadricCoupling` around
a :class:`CartesianDmpSystem` (its ``pose`` and ``error_state`` in, the
coupling terms back to its inputs); ``build_coupled_cdmp_diagram`` builds
the canonical system, the CDMP and the coupling, exporting ``goal_pose``
and the outputs ``pose``, ``phase``, ``error_state``, ``distances`` and
``wrenches``; ``simulate_coupled_cdmp`` runs it and samples the outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.diagrams.cdmp_diagram import add_cdmp, configure_cdmp
from lfdia_drake.fields.potential_fields import PotentialField
from lfdia_drake.systems.superquadric_coupling import SuperquadricCoupling


def add_superquadric_coupling(builder: DiagramBuilder, cdmp_system, field: PotentialField, *, tau_port,
                              period: float | None = 0.002, name: str = "superquadric_coupling"):
    """Add a coupling for ``cdmp_system`` (a CartesianDmpSystem) and connect it
    both ways; its tau comes from ``tau_port`` (the canonical system's)."""
    coupling = builder.AddNamedSystem(name, SuperquadricCoupling(field, period=period))
    builder.Connect(tau_port, coupling.GetInputPort("tau"))
    builder.Connect(cdmp_system.GetOutputPort("pose"), coupling.GetInputPort("pose"))
    builder.Connect(cdmp_system.GetOutputPort("error_state"), coupling.GetInputPort("error_state"))
    builder.Connect(coupling.GetOutputPort("coupling_acceleration"), cdmp_system.GetInputPort("coupling_acceleration"))
    builder.Connect(coupling.GetOutputPort("coupling_velocity"), cdmp_system.GetInputPort("coupling_velocity"))
    return coupling


def build_coupled_cdmp_diagram(dmp: CartesianDmp, field: PotentialField, *, period: float | None = 0.002):
    """Diagram of canonical system, CDMP and coupling; returns
    ``(diagram, canonical, cdmp_system, coupling)``."""
    builder = DiagramBuilder()
    canonical, system = add_cdmp(builder, dmp)
    coupling = add_superquadric_coupling(builder, system, field, tau_port=canonical.GetOutputPort("tau"),
                                         period=period)
    builder.ExportInput(system.GetInputPort("goal_pose"), "goal_pose")
    for port in ("pose", "phase", "error_state"):
        builder.ExportOutput(system.GetOutputPort(port), port)
    for port in ("distances", "wrenches", "coupling_acceleration", "coupling_velocity"):
        builder.ExportOutput(coupling.GetOutputPort(port), port)
    return builder.Build(), canonical, system, coupling


@dataclass
class CoupledSimulation:
    """Sampled outputs: ``t`` (n,) s, ``positions`` (n, 3) m, ``quaternions``
    (n, 4), ``distances`` (n, m) m of the coupling's shapes ``names``."""

    t: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    distances: np.ndarray
    names: list


def simulate_coupled_cdmp(dmp: CartesianDmp, field: PotentialField, *, dt: float, duration=None, tau=None,
                          p_start=None, q_start=None, p_goal=None, q_goal=None, period: float | None = 0.002,
                          disabled=(), accuracy: float = 1e-6) -> CoupledSimulation:
    """Run the coupled diagram in Drake's Simulator and sample it every ``dt`` s.

    ``disabled``: names of shapes switched off through the coupling's
    parameter. Other arguments as :meth:`CartesianDmp.rollout`.
    """
    diagram, canonical, system, coupling = build_coupled_cdmp_diagram(dmp, field, period=period)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    tau = dmp.tau if tau is None else tau
    duration = tau if duration is None else duration
    goal = configure_cdmp(root, canonical, system, dmp, tau=tau, p_start=p_start, q_start=q_start, p_goal=p_goal,
                          q_goal=q_goal)
    cpl_ctx = coupling.GetMyMutableContextFromRoot(root)
    for name in disabled:
        coupling.set_enabled(cpl_ctx, name, False)
    diagram.GetInputPort("goal_pose").FixValue(root, goal or rot.to_rigid_transform(dmp.p_goal, dmp.q_goal))
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()
    times = dt * np.arange(int(round(duration / dt)) + 1)
    pos, quat, dist = [], [], []
    pose_port, dist_port = diagram.GetOutputPort("pose"), diagram.GetOutputPort("distances")
    for tk in times:
        simulator.AdvanceTo(tk)
        p, q = rot.from_rigid_transform(pose_port.Eval(root))
        pos.append(p)
        quat.append(q)
        dist.append(dist_port.Eval(root).copy())
    return CoupledSimulation(t=times, positions=np.array(pos), quaternions=rot.make_continuous(np.array(quat)),
                             distances=np.array(dist), names=list(coupling.names))
