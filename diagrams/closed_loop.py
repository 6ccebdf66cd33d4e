"""A learned task reproduced in one closed-loop Drake Diagram (thesis Section 6.4).

::

    SkillSequencer ──tau, goal, start, skill, scene──▶ SkillCdmpSystem ──pose──▶ MotionGenerator ──q──▶ station
        ▲   ▲  └──────────────gripper opening──────────────────────────────────────────────────────────▶ │
        │   └────────── pose, velocity ◀──────────┘  ▲  │                    ▲                             │
        │                                            │  ▼                    └──── measured joints ◀───────┤
        └──────── motion status ◀───── MotionGenerator   SuperquadricCoupling (tau, scene from the sequencer)

All control systems update at one period (2 ms, RTDE's 500 Hz); the
station's plant steps at the scenario's time step. The sequencer is the
only owner of tau, goals, start pose, gripper phases and scenes.
:func:`simulate_closed_loop` runs the Diagram in chunks of ``chunk_s``
and between chunks lets a :class:`~lfdia_drake.diagrams.grasp.GraspLatch`
switch the grasp weld from measurements; it stops when the sequence is
done and the workpiece has had ``settle_s`` to come to rest, when the
motion generator has latched a stop, or at ``max_time_s``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, VectorLogSink

from lfdia_drake.common import rotations as rot
from lfdia_drake.diagrams.reproduction import start_configuration
from lfdia_drake.diagrams.grasp import GraspLatch, workpiece_body
from lfdia_drake.diagrams.station import MakeStation, station_plant
from lfdia_drake.diagrams.skill_controller import add_skill_controller, feed_tracked
from lfdia_drake.robot.motion import COMMAND_ACCELERATION_LIMIT, max_joint_step
from lfdia_drake.systems.motion_generator import MotionGenerator
from lfdia_drake.systems.skill_sequencer import TRACKED_FRAMES
from lfdia_drake.systems.status import RunStatus

def build_closed_loop(plan, scenario, kinematics, *, q_initial, period: float = 0.01, log_period: float = 0.01,
                      meshcat=None, collision=None, tracked=(), reference=None, link_repulsion=None,
                      tracker=None, station=None, monitor=None):
    """The Diagram and a dict of its parts (``station``, ``sequencer``,
    ``cdmp``, ``coupling`` or None, ``motion_generator``, ``logs``: signal
    name -> :class:`LogRows`, its rows of the one log sink).

    ``link_repulsion``: a :class:`~lfdia_drake.robot.link_repulsion.LinkRepulsion`
    whose term adds to the coupling's (:mod:`lfdia_drake.diagrams.link_repulsion_loop`;
    part ``links``, log ``link_distances``).

    ``tracked``: names in :data:`~lfdia_drake.systems.skill_sequencer.TRACKED_FRAMES` whose poses become exported
    inputs ``<name>_pose`` (7: p, q); goals in those frames follow them.
    ``reference``: the MotionGenerator's branch reference (e.g. R*'s
    configurations, :func:`lfdia_drake.apps.reproduce_job.r_star_reference`).
    ``tracker``: a system with outputs ``<name>_pose`` (names in
    :data:`~lfdia_drake.systems.skill_sequencer.TRACKED_FRAMES`) and optionally ``shape_poses`` (e.g.
    :class:`~lfdia_drake.systems.tracked_poses.LcmTrackedPoses`), wired to the
    sequencer and the coupling: goals follow the objects, fields the shapes.
    ``station``: the station to drive, by default the simulated one of
    ``MakeStation(scenario, workpiece=plan.workpiece)``; pass
    ``MakeStation(scenario, hardware=True, ...)`` to run the same
    sequencer, CDMP, coupling and motion generator on the arm (the ports
    are the same). ``monitor``: a system with inputs ``position_measured``,
    ``velocity_estimated`` and the tracked ``<name>_pose`` (e.g.
    :class:`~lfdia_drake.diagrams.hardware_monitor.VerifiedPathMonitor`),
    fed from the station and the tracked inputs.
    """
    b = DiagramBuilder()
    if station is None:
        station = MakeStation(scenario, meshcat=meshcat, workpiece=plan.workpiece)
    station = b.AddNamedSystem("station", station)
    seq, cdmp, coupling = add_skill_controller(b, plan, period=period)
    # a step per control period beyond the UR5e's joint speed limits is a stop, in simulation as on the arm;
    # the command's joint acceleration stays within the arm's (the coupling can ask for more for a moment)
    mg = b.AddNamedSystem("motion_generator", MotionGenerator(kinematics, q_initial=q_initial, frame="tcp",
                                                              period=period, collision=collision, interpolate=True,
                                                              reference=reference,
                                                              max_step_rad=max_joint_step(period),
                                                              max_acceleration_rad_s2=COMMAND_ACCELERATION_LIMIT))
    b.Connect(cdmp.GetOutputPort("pose"), mg.GetInputPort("pose"))
    b.Connect(station.GetOutputPort("ur5e.position_measured"), mg.GetInputPort("position_measured"))
    b.Connect(mg.GetOutputPort("position"), station.GetInputPort("ur5e.position"))
    b.Connect(mg.GetOutputPort("status"), seq.GetInputPort("motion_status"))
    b.Connect(seq.GetOutputPort("gripper_opening"), station.GetInputPort("gripper.command"))
    for name in tracked:
        b.ExportInput(seq.GetInputPort(f"{name}_pose"), f"{name}_pose")
    links = None
    if link_repulsion is not None:  # issue 23: the arm's links repel too, through the tool
        from lfdia_drake.diagrams.link_repulsion_loop import add_link_repulsion

        links = add_link_repulsion(b, link_repulsion, cdmp=cdmp, coupling=coupling,
                                   position_port=mg.GetOutputPort("position"), tau_port=seq.GetOutputPort("tau"))
    if tracker is not None:
        _connect_tracker(b, tracker, seq, coupling)
    if monitor is not None:
        monitor = b.AddNamedSystem("monitor", monitor)
        b.Connect(station.GetOutputPort("ur5e.position_measured"), monitor.GetInputPort("position_measured"))
        b.Connect(station.GetOutputPort("ur5e.velocity_estimated"), monitor.GetInputPort("velocity_estimated"))
        for name in tracked:
            if monitor.HasInputPort(f"{name}_pose"):
                b.ConnectInput(f"{name}_pose", monitor.GetInputPort(f"{name}_pose"))
        if monitor.HasInputPort("gripper_state"):
            b.Connect(station.GetOutputPort("gripper.state"), monitor.GetInputPort("gripper_state"))
        if tracker is not None:  # the monitor sees what the sequencer and the coupling see
            for name in (*TRACKED_FRAMES, "shape_poses"):
                port = name if name == "shape_poses" else f"{name}_pose"
                if tracker.HasOutputPort(port) and monitor.HasInputPort(port) and name not in tracked:
                    b.Connect(tracker.GetOutputPort(port), monitor.GetInputPort(port))
    sources = [("q", station.GetOutputPort("ur5e.position_measured")),
               ("v", station.GetOutputPort("ur5e.velocity_estimated")), ("q_cmd", mg.GetOutputPort("position")),
               ("pose", cdmp.GetOutputPort("pose_vector")), ("skill", cdmp.GetOutputPort("skill_index")),
               ("gripper", station.GetOutputPort("gripper.state")), ("status", mg.GetOutputPort("status"))]
    if coupling is not None:
        sources.append(("distances", coupling.GetOutputPort("distances")))
    if links is not None:
        sources.append(("link_distances", links.GetOutputPort("distances")))
    if tracker is not None:  # what the tracker gave, for verification against the poses of the time (item 2)
        sources += [(f"tracked.{port}", tracker.GetOutputPort(port)) for port in
                    [*(f"{n}_pose" for n in TRACKED_FRAMES), "shape_poses"] if tracker.HasOutputPort(port)]
    logs = add_signal_log(b, sources, log_period)
    diagram = b.Build()
    return diagram, dict(station=station, sequencer=seq, cdmp=cdmp, coupling=coupling, motion_generator=mg,
                         logs=logs, links=links, monitor=monitor, tracker=tracker)


def add_signal_log(b, sources, period: float) -> dict:
    """Log the output ports ``sources`` (``(name, port)`` pairs) every ``period`` s through one
    Multiplexer into one VectorLogSink; returns name -> :class:`LogRows`.

    One sink instead of one per signal: each sink costs a publish event, a next-update-time query
    and a log append per step (about 2 % of the example's loop, issue 24); the logged values are
    the same (the multiplexer copies its inputs)."""
    mux = b.AddNamedSystem("log.signals", Multiplexer([port.size() for _, port in sources]))
    sink = b.AddNamedSystem("log", VectorLogSink(mux.get_output_port().size(), period))
    b.Connect(mux.get_output_port(), sink.get_input_port())
    logs, start = {}, 0
    for i, (name, port) in enumerate(sources):
        b.Connect(port, mux.get_input_port(i))
        logs[name] = LogRows(sink, start, start + port.size())
        start += port.size()
    return logs


class LogRows:
    """One signal of the closed loop's log: rows ``[start, stop)`` of a VectorLogSink's log.

    ``FindLog(root)`` gives what a VectorLogSink's does for that signal alone
    (``data()`` (size, n), ``sample_times()``, ``num_samples()``)."""

    def __init__(self, sink, start: int, stop: int):
        self.sink, self.start, self.stop = sink, start, stop

    def FindLog(self, root) -> _LogRowsView:  # noqa: N802 (VectorLogSink's name)
        return _LogRowsView(self.sink.FindLog(root), self.start, self.stop)


class _LogRowsView:
    def __init__(self, log, start: int, stop: int):
        self._log, self._rows = log, slice(start, stop)

    def data(self) -> np.ndarray:
        return self._log.data()[self._rows]

    def sample_times(self) -> np.ndarray:
        return self._log.sample_times()

    def num_samples(self) -> int:
        return self._log.num_samples()


def _connect_tracker(b, tracker, seq, coupling) -> None:
    b.AddNamedSystem("tracker", tracker)
    for name in TRACKED_FRAMES:
        if tracker.HasOutputPort(f"{name}_pose"):
            b.Connect(tracker.GetOutputPort(f"{name}_pose"), seq.GetInputPort(f"{name}_pose"))
    if tracker.HasOutputPort("shape_poses") and coupling is not None:
        b.Connect(tracker.GetOutputPort("shape_poses"), coupling.GetInputPort("shape_poses"))


@dataclass
class ClosedLoopRun:
    """A closed-loop run, logged every ``log_period``.

    ``t`` (n,) s; ``q``, ``v``, ``q_cmd`` (n, 6) measured joints (rad),
    velocities (rad/s) and commands; ``pose`` (n, 7) commanded TCP pose
    (p, q); ``skill`` (n,) int; ``gripper_opening`` (n,) m measured;
    ``distances`` (n, m) radial distances or None; ``skills`` the
    sequencer's log (see :meth:`SkillSequencer.skill_log`);
    ``status`` "done", "halted" (stop latched, ``stop_reason``),
    "timeout" (``max_time_s`` reached); ``grasp_events``; ``workpiece``
    dict (``t`` (m,), ``p`` (m, 3), ``q`` (m, 4): the dice's measured pose
    every chunk) or None; ``wall_s`` wall time and ``cpu_s`` this process's CPU time of the
    simulation (s; the Diagram's build not included).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_cmd: np.ndarray
    pose: np.ndarray
    skill: np.ndarray
    gripper_opening: np.ndarray
    distances: np.ndarray | None
    skills: list
    status: str
    stop_reason: str
    max_joint_step_rad: float
    grasp_events: list = field(default_factory=list)
    max_command_lag_rad: float = 0.0  # largest distance of a command from its IK solution (acceleration bound)
    workpiece: dict | None = None
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU time (s) of this process during the simulation (time.process_time), as wall_s
    html_path: str | None = None
    link_distances: np.ndarray | None = None  # (n, links x obstacles) m, with link repulsion
    tracked_poses: dict | None = None  # name -> (n, 7) p m, q wxyz: what a tracker gave at each t, or None

    @property
    def real_time_factor(self) -> float:
        return float(self.t[-1] / self.wall_s) if self.wall_s > 0 else float("inf")


def initialize(diagram, parts, plan, scenario, kinematics, q0, root) -> GraspLatch | None:
    """Arm at rest at q0, fingers at the scenario's opening, grasp off."""
    plant = station_plant(parts["station"])
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pctx, plant.GetModelInstanceByName("ur5e"), q0)
    gripper = plant.GetModelInstanceByName("rg6")
    if plant.num_positions(gripper) == 2:
        plant.SetPositions(pctx, gripper, np.full(2, 0.5 * scenario.initial_gripper_opening))
    mg = parts["motion_generator"]
    mg.set_initial_position(mg.GetMyMutableContextFromRoot(root), q0)
    if plan.workpiece is None:
        return None
    latch = GraspLatch(parts["station"], plan.workpiece)
    latch.set_active(root, False)
    return latch


def simulate_closed_loop(plan, scenario, *, kinematics=None, q_near=None, period: float = 0.01,
                         plant_time_step: float | None = None,
                         log_period: float = 0.01, chunk_s: float = 0.02, settle_s: float = 1.0,
                         max_time_s: float | None = None, meshcat=None, html_path=None, collision=None,
                         tracked=None, progress=None, reference=None, link_repulsion=None,
                         tracker=None) -> ClosedLoopRun:
    """Run ``plan`` on the simulated station; see the module docstring.

    ``tracked``: optional callable ``t -> {name: (p, q)}`` giving tracked
    object poses (names in :data:`~lfdia_drake.systems.skill_sequencer.TRACKED_FRAMES`), applied every chunk.
    ``progress``: optional callable ``(t_s, expected_s)``, ``expected_s`` the
    run's expected length (the taus plus ``settle_s``; the run can go on
    longer, up to ``max_time_s``).
    ``tracker``: see :func:`build_closed_loop`; its ``stop_reason()`` (a
    stale tracker) halts the run between chunks, and the run is paced to
    real time, the tracker's clock.
    ``period`` (s): control period of sequencer, CDMP, coupling and motion
    generator (0.01: the NumPy reproduction's dt; use 0.002 for RTDE).
    ``plant_time_step`` (s): overrides the scenario's station step.
    ``reference``: the MotionGenerator's branch reference ``(X_WT, q) -> q_ref``
    (TCP poses); the start configuration is then the branch nearest to it.
    ``link_repulsion``: see :func:`build_closed_loop` (``run.link_distances``).
    """
    if plant_time_step is not None:
        scenario = dataclasses.replace(scenario, plant_time_step=float(plant_time_step))
    if kinematics is None:
        from lfdia_drake.robot.collision import CollisionModel

        kinematics = CollisionModel(scenario).kinematics
    if q_near is None and reference is not None:
        q_near = reference(rot.to_rigid_transform(*plan.start_pose), None)
    q_near = scenario.initial_position if q_near is None else q_near
    q0 = start_configuration(kinematics, *plan.start_pose, frame="tcp", q_near=q_near)
    names = tuple(sorted(tracked(0.0))) if tracked is not None else ()
    diagram, parts = build_closed_loop(plan, scenario, kinematics, q_initial=q0, period=period,
                                       log_period=log_period, meshcat=meshcat, collision=collision, tracked=names,
                                       reference=reference, link_repulsion=link_repulsion, tracker=tracker)
    simulator = Simulator(diagram)
    if tracker is not None:
        simulator.set_target_realtime_rate(1.0)
    root = simulator.get_mutable_context()
    latch = initialize(diagram, parts, plan, scenario, kinematics, q0, root)
    if max_time_s is None:
        max_time_s = sum(plan.settings.timeout_s(s.tau_s) for s in plan.steps) + settle_s
    # what progress counts towards: the skills' taus and the settling, not the timeout cap
    expected_s = min(max_time_s, sum(s.tau_s for s in plan.steps) + settle_s)
    seq, seq_ctx = parts["sequencer"], parts["sequencer"].GetMyContextFromRoot(root)
    dice = _DiceLog(parts["station"], root) if plan.workpiece is not None else None
    recording = meshcat is not None and html_path is not None
    if recording:
        meshcat.StartRecording(frames_per_second=32.0, set_visualizations_while_recording=False)
    wall, cpu, t, t_done, status, stop_reason = time.perf_counter(), time.process_time(), 0.0, None, "timeout", None
    try:
        simulator.Initialize()
        while t < max_time_s - 1e-9:
            feed_tracked(diagram, root, tracked, t)
            t = min(t + chunk_s, max_time_s)
            simulator.AdvanceTo(t)
            if latch is not None:
                latch.update(root)
            if dice is not None:
                dice.sample(root)
            if progress is not None:
                progress(t, expected_s)
            s = seq.status(seq_ctx)
            if tracker is not None and tracker.stop_reason() is not None:
                status, stop_reason = "halted", tracker.stop_reason()
                break
            if s == RunStatus.HALTED:
                status = "halted"
                break
            if s == RunStatus.DONE:
                t_done = t if t_done is None else t_done
                if t - t_done >= settle_s - 1e-9:
                    status = "done"
                    break
    finally:
        if recording:
            meshcat.StopRecording()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    if recording:
        from lfdia_drake.diagrams.meshcat_tools import write_static_html

        meshcat.PublishRecording()
        write_static_html(meshcat, html_path)
    run = _collect(parts, root, status, latch, dice, wall, html_path)
    run.cpu_s = cpu
    if stop_reason is not None:
        run.stop_reason = stop_reason
    return run


class _DiceLog:
    def __init__(self, station, root):
        self._plant, self._body = station_plant(station), workpiece_body(station)
        self.t, self.p, self.q = [], [], []
        self.sample(root)

    def sample(self, root):
        X = self._plant.EvalBodyPoseInWorld(self._plant.GetMyContextFromRoot(root), self._body)
        p, q = rot.from_rigid_transform(X)
        self.t.append(root.get_time())
        self.p.append(p)
        self.q.append(q)


def _collect(parts, root, status, latch, dice, wall, html_path) -> ClosedLoopRun:
    data = {name: log.FindLog(root) for name, log in parts["logs"].items()}
    n = min(d.num_samples() for d in data.values())
    arr = {name: d.data()[:, :n].T for name, d in data.items()}
    mg = parts["motion_generator"]
    mg_ctx = mg.GetMyContextFromRoot(root)
    return ClosedLoopRun(
        t=data["q"].sample_times()[:n], q=arr["q"], v=arr["v"], q_cmd=arr["q_cmd"], pose=arr["pose"],
        skill=arr["skill"][:, 0].astype(int), gripper_opening=arr["gripper"][:, 0],
        distances=arr.get("distances"), skills=parts["sequencer"].skill_log(parts["sequencer"].GetMyContextFromRoot(root)),
        status=status, stop_reason=mg.stop_reason(mg_ctx),
        max_joint_step_rad=float(mg.GetOutputPort("max_step").Eval(mg_ctx)[0]),
        max_command_lag_rad=float(mg.GetOutputPort("max_lag").Eval(mg_ctx)[0]),
        grasp_events=[] if latch is None else list(latch.events),
        workpiece=None if dice is None else {"t": np.array(dice.t), "p": np.array(dice.p),
                                             "q": rot.make_continuous(np.array(dice.q))},
        wall_s=wall, html_path=None if html_path is None else str(html_path), link_distances=arr.get("link_distances"),
        tracked_poses=tracked_pose_log(parts, arr))


def tracked_pose_log(parts, arr) -> dict | None:
    """name -> (n, 7) logged poses of a tracker's bodies (``tracked.*`` logs of :func:`build_closed_loop`;
    its superquadrics by name from ``shape_poses``), or None without a tracker."""
    tracker = parts.get("tracker")
    if tracker is None:
        return None
    out = {}
    for name in TRACKED_FRAMES:
        if f"tracked.{name}_pose" in arr:
            out[name] = arr[f"tracked.{name}_pose"]
    shapes = arr.get("tracked.shape_poses")
    if shapes is not None:
        for i, name in enumerate(getattr(tracker, "shape_names", [])):
            out[name] = shapes[:, 7 * i:7 * i + 7]
    return out
