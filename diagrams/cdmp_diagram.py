"""Builder wiring a CanonicalSystem to a CartesianDmpSystem, and a runner.

The diagram exports the DMP's inputs (``goal_pose``, ``coupling_acceleration``,
``coupling_velocity``) and outputs (``pose``, ``spatial_velocity``,
``phase``, ``error_state``) under the same names, so a coupling system or a
station can be connected around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.systems.canonical import CanonicalSystem
from lfdia_drake.systems.cartesian_dmp import CartesianDmpSystem


def add_cdmp(builder: DiagramBuilder, dmp: CartesianDmp, *, name: str = "cdmp"):
    """Add and connect canonical + transformation systems; returns both."""
    canonical = builder.AddNamedSystem(f"{name}.canonical", CanonicalSystem(tau=dmp.tau, alpha_s=dmp.alpha_s))
    system = builder.AddNamedSystem(name, CartesianDmpSystem(dmp))
    builder.Connect(canonical.GetOutputPort("phase"), system.GetInputPort("phase"))
    builder.Connect(canonical.GetOutputPort("tau"), system.GetInputPort("tau"))
    return canonical, system


def build_cdmp_diagram(dmp: CartesianDmp):
    """A Diagram with one CDMP and its ports exported.

    Returns ``(diagram, canonical, system)``.
    """
    builder = DiagramBuilder()
    canonical, system = add_cdmp(builder, dmp)
    for port in ("goal_pose", "coupling_acceleration", "coupling_velocity"):
        builder.ExportInput(system.GetInputPort(port), port)
    for port in ("pose", "spatial_velocity", "phase", "error_state"):
        builder.ExportOutput(system.GetOutputPort(port), port)
    return builder.Build(), canonical, system


@dataclass
class SimulatedRollout:
    """Poses sampled from a Drake simulation: ``t`` (n,), ``positions`` (n,3), ``quaternions`` (n,4)."""

    t: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    phase: np.ndarray


def configure_cdmp(root, canonical, system, dmp: CartesianDmp, *, tau=None, p_start=None, q_start=None,
                   p_goal=None, q_goal=None):
    """Set tau (the canonical system's, the one copy every other system
    reads through its ``tau`` port) and the start pose in a root context;
    return the goal RigidTransform to fix on ``goal_pose`` (None: keep the
    demonstrated goal). Defaults as :meth:`CartesianDmp.rollout`."""
    tau = dmp.tau if tau is None else tau
    canonical.set_tau(canonical.GetMyMutableContextFromRoot(root), tau)
    sys_ctx = system.GetMyMutableContextFromRoot(root)
    system.set_start(sys_ctx, rot.to_rigid_transform(dmp.p_start if p_start is None else p_start,
                                                     dmp.q_start if q_start is None else q_start))
    if p_goal is None and q_goal is None:
        return None
    return rot.to_rigid_transform(dmp.p_goal if p_goal is None else p_goal, dmp.q_goal if q_goal is None else q_goal)


def simulate_cdmp(dmp: CartesianDmp, *, dt: float, tau=None, duration=None, p_start=None, q_start=None,
                  p_goal=None, q_goal=None, accuracy: float = 1e-8) -> SimulatedRollout:
    """Run the CDMP diagram in Drake's Simulator and sample it every ``dt`` s.

    Uses Drake's default error-controlled integrator at the given relative
    ``accuracy``. Arguments as :meth:`CartesianDmp.rollout`.
    """
    diagram, canonical, system = build_cdmp_diagram(dmp)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    duration = (dmp.tau if tau is None else tau) if duration is None else duration
    goal = configure_cdmp(root, canonical, system, dmp, tau=tau, p_start=p_start, q_start=q_start, p_goal=p_goal,
                          q_goal=q_goal)
    if goal is not None:
        diagram.GetInputPort("goal_pose").FixValue(root, goal)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()
    times = dt * np.arange(int(round(duration / dt)) + 1)
    pos, quat, phase = [], [], []
    pose_port = diagram.GetOutputPort("pose")
    phase_port = diagram.GetOutputPort("phase")
    for tk in times:
        simulator.AdvanceTo(tk)
        p, q = rot.from_rigid_transform(pose_port.Eval(root))
        pos.append(p)
        quat.append(q)
        phase.append(phase_port.Eval(root)[0])
    quat = rot.make_continuous(np.array(quat))
    return SimulatedRollout(t=times, positions=np.array(pos), quaternions=quat, phase=np.array(phase))
