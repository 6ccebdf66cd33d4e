"""The skill controller alone: sequencer, CDMP and coupling, without the arm.

:func:`add_skill_controller` wires a :class:`SkillSequencer`, a
:class:`SkillCdmpSystem` and (with a field) a :class:`SuperquadricCoupling`
into a builder; the closed loop (:mod:`lfdia_drake.diagrams.closed_loop`)
adds the motion generator and the station around them.
:func:`simulate_skill_controller` runs the controller on its own (the
commanded poses only), which is what the tests compare with the NumPy
reproduction and what the benchmark times per control step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, VectorLogSink

from lfdia_drake.systems.skill_cdmp import SkillCdmpSystem
from lfdia_drake.systems.skill_sequencer import SkillSequencer
from lfdia_drake.systems.status import RunStatus
from lfdia_drake.systems.superquadric_coupling import SuperquadricCoupling


def add_skill_controller(b: DiagramBuilder, plan, *, period: float = 0.01):
    """Sequencer, CDMP and (with ``plan.field``) coupling, wired; returns them."""
    seq = b.AddNamedSystem("sequencer", SkillSequencer(plan.steps, start_pose=plan.start_pose,
                                                       gripper_initial=plan.gripper_initial, period=period,
                                                       settings=plan.settings))
    cdmp = b.AddNamedSystem("cdmp", SkillCdmpSystem(plan.dmps, period=period, taus=[s.tau_s for s in plan.steps]))
    for port in ("skill_index", "tau", "goal_pose", "start_pose"):
        b.Connect(seq.GetOutputPort(port), cdmp.GetInputPort(port))
    b.Connect(cdmp.GetOutputPort("pose_vector"), seq.GetInputPort("cdmp_pose"))
    b.Connect(cdmp.GetOutputPort("velocity"), seq.GetInputPort("cdmp_velocity"))
    b.Connect(cdmp.GetOutputPort("clock"), seq.GetInputPort("cdmp_clock"))
    coupling = None
    if plan.field is not None:
        coupling = b.AddNamedSystem("coupling", SuperquadricCoupling(plan.field, scenes=plan.scenes, period=None))
        b.Connect(cdmp.GetOutputPort("pose"), coupling.GetInputPort("pose"))
        b.Connect(cdmp.GetOutputPort("error_state"), coupling.GetInputPort("error_state"))
        b.Connect(seq.GetOutputPort("tau"), coupling.GetInputPort("tau"))
        b.Connect(seq.GetOutputPort("scene"), coupling.GetInputPort("scene"))
        sources = [coupling]
        if getattr(plan, "voxel_field", None) is not None:
            # the HAP voxels act on their own end-effector shape (Table B.5 "for voxels"): a second
            # coupling on the same scene index, summed with the first
            voxels = b.AddNamedSystem("voxel_coupling", SuperquadricCoupling(plan.voxel_field,
                                                                             scenes=plan.voxel_scenes, period=None))
            for port in ("pose", "error_state"):
                b.Connect(cdmp.GetOutputPort(port), voxels.GetInputPort(port))
            b.Connect(seq.GetOutputPort("tau"), voxels.GetInputPort("tau"))
            b.Connect(seq.GetOutputPort("scene"), voxels.GetInputPort("scene"))
            sources.append(voxels)
        for port in ("coupling_acceleration", "coupling_velocity"):
            if len(sources) == 1:
                b.Connect(coupling.GetOutputPort(port), cdmp.GetInputPort(port))
                continue
            adder = b.AddNamedSystem(f"{port}_sum", Adder(len(sources), 6))
            for i, src in enumerate(sources):
                b.Connect(src.GetOutputPort(port), adder.get_input_port(i))
            b.Connect(adder.get_output_port(), cdmp.GetInputPort(port))
    return seq, cdmp, coupling



@dataclass
class ControllerRun:
    """Commanded poses every control period: ``t`` (n,) s, ``pose`` (n, 7),
    ``skill`` (n,) int (the CDMP's state's skill), ``skills`` the sequencer's log."""

    t: np.ndarray
    pose: np.ndarray
    skill: np.ndarray
    skills: list


def build_skill_controller(plan, *, period: float = 0.01, tracked=()):
    """A Diagram of the controller with logs; ``tracked`` poses are exported inputs."""
    b = DiagramBuilder()
    seq, cdmp, coupling = add_skill_controller(b, plan, period=period)
    for name in tracked:
        b.ExportInput(seq.GetInputPort(f"{name}_pose"), f"{name}_pose")
    logs = {}
    for name, port in (("pose", cdmp.GetOutputPort("pose_vector")), ("skill", cdmp.GetOutputPort("skill_index"))):
        logs[name] = b.AddNamedSystem(f"log.{name}", VectorLogSink(port.size(), period))
        b.Connect(port, logs[name].get_input_port())
    return b.Build(), dict(sequencer=seq, cdmp=cdmp, coupling=coupling, logs=logs)


def simulate_skill_controller(plan, *, period: float = 0.01, max_time_s: float | None = None, tracked=None,
                              chunk_s: float = 0.1, diagram=None, context=None) -> ControllerRun:
    """Run the controller until the sequence is done (or halts, or ``max_time_s``).

    ``tracked``: optional callable ``t -> {name: (p, q)}`` applied every
    ``chunk_s``. ``diagram``: ``(diagram, parts)`` of
    :func:`build_skill_controller` to reuse, ``context`` one of its contexts.
    """
    names = tuple(sorted(tracked(0.0))) if tracked is not None else ()
    diagram, parts = diagram or build_skill_controller(plan, period=period, tracked=names)
    simulator = Simulator(diagram, context) if context is not None else Simulator(diagram)
    root = simulator.get_mutable_context()
    if max_time_s is None:
        max_time_s = sum(plan.settings.timeout_s(s.tau_s) for s in plan.steps)
    seq = parts["sequencer"]
    simulator.Initialize()
    t = 0.0
    while t < max_time_s - 1e-9:
        feed_tracked(diagram, root, tracked, t)
        t = min(t + chunk_s, max_time_s)
        simulator.AdvanceTo(t)
        if seq.status(seq.GetMyContextFromRoot(root)) in (RunStatus.DONE, RunStatus.HALTED):
            break
    pose, skill = (parts["logs"][n].FindLog(root) for n in ("pose", "skill"))
    n = min(pose.num_samples(), skill.num_samples())
    return ControllerRun(t=pose.sample_times()[:n], pose=pose.data()[:, :n].T, skill=skill.data()[0, :n].astype(int),
                         skills=seq.skill_log(seq.GetMyContextFromRoot(root)))


def feed_tracked(diagram, root, tracked, t: float) -> None:
    """Fix the diagram's ``NAME_pose`` inputs (7: p m, q wxyz) to the tracked objects' poses at
    time ``t`` (s); ``tracked(t) -> {name: (p, q)}``, or None for no tracked objects."""
    if tracked is None:
        return
    for name, (p, q) in tracked(t).items():
        diagram.GetInputPort(f"{name}_pose").FixValue(root, np.concatenate([p, q]))

