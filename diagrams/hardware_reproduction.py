"""A reproduced task on the UR RTDE station: the Diagram of the simulated run, with the real arm.

:func:`run_on_rtde` is :func:`~lfdia_drake.diagrams.reproduction.simulate_trajectory_on_station`
for the hardware: pose source -> motion generator -> hardware station,
``moveJ`` to the start configuration only after the verification passed and
the operator confirmed, then servoJ streaming in real time. It returns the
same :class:`~lfdia_drake.diagrams.reproduction.StationRun` (measured tool
poses from FK of the measured joints) plus the hardware run's figures (stop
reason, tick cost and jitter, clamped and sent counts). ``lfdia reproduce
--backend rtde --robot-ip IP`` calls it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from lfdia_drake.common import rotations as rot
from lfdia_drake.diagrams.hardware_loop import HardwareRun, interrupt_detail, run_hardware
from lfdia_drake.diagrams.hardware_station import station_session
from lfdia_drake.diagrams.reproduction import StationRun, start_configuration
from lfdia_drake.diagrams.station import MakeStation
from lfdia_drake.hardware.safety import StopReason
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.motion import max_joint_step
from lfdia_drake.systems.motion_generator import MotionGenerator
from lfdia_drake.systems.pose_trajectory_source import PoseTrajectorySource
from lfdia_drake.systems.status import RunStatus


def run_on_rtde(t, positions, quaternions, scenario, *, robot_ip: str, verification, confirmed: bool,
                gripper=None, frame: str = "tcp", settle_s: float = 0.5, rtde_config=None, log_period=0.01,
                station=None, on_tick=None) -> tuple[StationRun, HardwareRun]:
    """Play a sampled tool-pose trajectory (n,) s, (n, 3) m, (n, 4) wxyz on the arm at ``robot_ip``.

    ``gripper`` (n,) the gripper signal in [0, 1], 1 = closed (as for
    :class:`PoseTrajectorySource`; None: always open); ``station`` an already built hardware station (else one is
    connected). The session is closed at the end (arm stopped, control
    script stopped, connections closed). An interrupt (Ctrl-C, SIGTERM)
    while streaming ends the run (``HardwareRun.interrupt``); during the
    moveJ to the start it is re-raised once the session is closed.
    """
    t = np.asarray(t, float)
    kin = CollisionModel(scenario).kinematics
    q0 = start_configuration(kin, positions[0], quaternions[0], frame=frame, q_near=scenario.initial_position)
    source = PoseTrajectorySource(t - t[0], positions, quaternions, gripper,
                                  open_width=scenario.initial_gripper_opening)
    if station is None:
        station = MakeStation(scenario, hardware=True, robot_ip=robot_ip, rtde_config=rtde_config)
    session = station_session(station)
    try:
        builder = DiagramBuilder()
        builder.AddNamedSystem("trajectory", source)
        st = builder.AddNamedSystem("station", station)
        mg = builder.AddNamedSystem("motion_generator", MotionGenerator(kin, q_initial=q0, frame=frame,
                                                                        period=session.config.period,
                                                                        max_step_rad=max_joint_step(
                                                                            session.config.period)))
        builder.Connect(source.GetOutputPort("pose"), mg.GetInputPort("pose"))
        builder.Connect(mg.GetOutputPort("position"), st.GetInputPort("ur5e.position"))
        builder.Connect(source.GetOutputPort("gripper_opening"), st.GetInputPort("gripper.command"))
        logs = {}
        for name, port, size in (("q", st.GetOutputPort("ur5e.position_measured"), 6),
                                 ("pose", source.GetOutputPort("pose_vector"), 7),
                                 ("status", mg.GetOutputPort("status"), 1),
                                 ("gripper", st.GetOutputPort("gripper.state"), 2)):
            logs[name] = builder.AddSystem(VectorLogSink(size, log_period))
            builder.Connect(port, logs[name].get_input_port())
        diagram = builder.Build()
        simulator = Simulator(diagram)
        root = simulator.get_mutable_context()
        mg.set_initial_position(mg.GetMyMutableContextFromRoot(root), q0)
        try:
            session.move_to_start(q0, verification=verification, confirmed=confirmed)
        except KeyboardInterrupt as exc:  # the blocking moveJ has returned: latch why before closing
            session.stop(StopReason.INTERRUPTED, detail=f"{interrupt_detail(exc)} during the moveJ to the start")
            raise
        simulator.Initialize()
        hw = run_hardware(simulator, session, until=source.end_time + settle_s, period=session.config.period,
                          spin_s=session.config.spin_s, realtime_priority=session.config.realtime_priority,
                          cpu=session.config.loop_cpu,
                          on_tick=on_tick)
    finally:
        session.close()
    return _collect(logs, root, kin, frame), hw


def _collect(logs, root, kin, frame) -> StationRun:
    q_log, pose_log = logs["q"].FindLog(root), logs["pose"].FindLog(root)
    q, poses = q_log.data().T, pose_log.data().T
    q_cmd = logs["q_cmd"].FindLog(root).data().T if "q_cmd" in logs else None  # the live loop's joint command
    n = min(len(q), len(poses), len(q) if q_cmd is None else len(q_cmd))
    tool = [rot.from_rigid_transform(kin.fk(qi, frame)) for qi in q[:n]]
    status = logs["status"].FindLog(root).data()
    return StationRun(t=q_log.sample_times()[:n], q=q[:n], tool_positions=np.array([p for p, _ in tool]).reshape(-1, 3),
                      tool_quaternions=np.array([qq for _, qq in tool]).reshape(-1, 4),
                      commanded_positions=poses[:n, :3], commanded_quaternions=poses[:n, 3:],
                      ik_ok=bool(np.all(status != RunStatus.HALTED)),
                      gripper_opening=logs["gripper"].FindLog(root).data()[0][:n],
                      commanded_q=None if q_cmd is None else q_cmd[:n])


#: control period of the live closed loop on the arm (s): the simulated run's, so the same Diagram steps alike
LIVE_CONTROL_PERIOD_S = 0.01


def run_closed_loop_on_rtde(plan, scenario, verified_run, *, robot_ip: str, verification, confirmed: bool,
                            kinematics=None, rtde_config=None, tube_m: float | None = None, margin_m: float = 0.0,
                            tracked=None, verified_poses=None, collision=None, settle_s: float = 0.5,
                            log_period: float = 0.01, station=None, on_tick=None, tracker=None, reference=None,
                            link_repulsion=None) -> tuple[StationRun, HardwareRun]:
    """The closed loop of the verified simulated run (``verified_run``, a ClosedLoopRun of ``plan``), live on the arm.

    The same :func:`~lfdia_drake.diagrams.closed_loop.build_closed_loop`
    Diagram (sequencer, CDMP, coupling, motion generator) with the hardware
    station in place of the simulated one, at :data:`LIVE_CONTROL_PERIOD_S`,
    fed with ``ur5e.position_measured``; a
    :class:`~lfdia_drake.diagrams.hardware_monitor.VerifiedPathMonitor`
    stops the arm when the tool leaves the verified path's tube (``tube_m``,
    default 20 mm) while no tracked object moved, or when after a move the
    predicted clearance falls below ``margin_m``. ``tracked``: optional
    callable ``t -> {name: (p, q)}`` (names in
    :data:`~lfdia_drake.systems.skill_sequencer.TRACKED_FRAMES`) applied every
    control step; ``verified_poses`` where the verified run had them
    (default ``tracked(0)``). ``tracker``: a live tracker system
    (:class:`~lfdia_drake.systems.tracked_poses.LcmTrackedPoses`, a new one:
    a system lives in one Diagram) wired as in the simulated run, to the
    sequencer, the coupling's ``shape_poses`` and the monitor, whose
    verified poses are then the tracker's nominal ones (where the verified
    run had them); a stale tracker stops the arm (:attr:`StopReason.TRACKER_STALE`).
    Its poses are logged (``StationRun.tracked_poses``). ``reference``
    (the MotionGenerator's R* reference, ``--map``) and ``link_repulsion``
    (``--link-repulsion``): as in the verified run, so that the live Diagram
    is the verified one. ``rtde_config``'s ``control_period`` is set to
    the live period when it is None (a :class:`ServoSender` sends at 500 Hz).
    Moves only after ``verification`` passed and ``confirmed``.
    """
    import dataclasses

    from lfdia_drake.diagrams.closed_loop import build_closed_loop
    from lfdia_drake.diagrams.hardware_monitor import TUBE_M, VerifiedPathMonitor, verified_tool_path
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
    from lfdia_drake.diagrams.skill_controller import feed_tracked
    from lfdia_drake.systems.skill_sequencer import HALTED

    config = rtde_config or RtdeStationConfig()
    if config.control_period is None:
        config = dataclasses.replace(config, control_period=LIVE_CONTROL_PERIOD_S)
    kin = kinematics or CollisionModel(scenario).kinematics
    q0 = np.asarray(verified_run.q[0], float)
    if station is None:
        station = MakeStation(scenario, hardware=True, robot_ip=robot_ip, rtde_config=config)
    session = station_session(station)
    names = tuple(sorted(tracked(0.0))) if tracked is not None else ()
    plan = _halt_where_verified_settled(plan, verified_run)
    try:
        monitor = VerifiedPathMonitor(kin, verified_tool_path(kin, verified_run.q), session,
                                      period=config.control_period, tube_m=TUBE_M if tube_m is None else tube_m,
                                      tracked=names + _tracker_objects(tracker, names),
                                      verified_poses=verified_poses or _verified_poses(tracked, tracker, verified_run),
                                      collision=collision, margin_m=margin_m, verified_t=verified_run.t,
                                      verified_q=verified_run.q, shape_names=getattr(tracker, "shape_names", ()),
                                      stop_deceleration=config.stop_deceleration,
                                      reaction_s=_reaction_s(config), **_carried(plan, scenario))
        diagram, parts = build_closed_loop(plan, scenario, kin, q_initial=q0, period=config.control_period,
                                           log_period=log_period, tracked=names, station=station, monitor=monitor,
                                           tracker=tracker, reference=reference, link_repulsion=link_repulsion)
        simulator = Simulator(diagram)
        root = simulator.get_mutable_context()
        mg = parts["motion_generator"]
        mg.set_initial_position(mg.GetMyMutableContextFromRoot(root), q0)  # no plant here: the arm is measured
        feed_tracked(diagram, root, tracked, 0.0)
        import gc

        gc.collect()  # now, not once the controller's watchdog is armed (the sender freezes what is left)
        try:
            session.move_to_start(q0, verification=verification, confirmed=confirmed)
        except KeyboardInterrupt as exc:
            session.stop(StopReason.INTERRUPTED, detail=f"{interrupt_detail(exc)} during the moveJ to the start")
            raise
        simulator.Initialize()
        seq = parts["sequencer"]
        seq_ctx, mg_ctx = seq.GetMyContextFromRoot(root), mg.GetMyContextFromRoot(root)

        def step(k):
            t = root.get_time()
            feed_tracked(diagram, root, tracked, t)
            if tracker is not None and tracker.stop_reason() is not None and session.stop_reason is None:
                session.stop(StopReason.TRACKER_STALE, detail=f"at t = {t:.2f} s: {tracker.stop_reason()}")
            if seq.status(seq_ctx) == HALTED and session.stop_reason is None:
                reason = mg.stop_reason(mg_ctx)
                late = [s for s in seq.skill_log(seq_ctx) if s["reason"] == "timeout"]
                if reason == "ok" and late:  # the sequencer's halt: a skill that cannot reach its goal
                    s = late[-1]
                    session.stop(StopReason.GOAL_UNREACHED, detail=(
                        f"at t = {t:.2f} s: skill {s['name']} ended {s['end_distance_m'] * 1e3:.0f} mm from its goal "
                        "at its timeout, which the verified run reached; the sequence is not continued"))
                else:
                    session.stop(StopReason.TRACKING_ERROR if reason == "arm does not follow the command"
                                 else StopReason.CONTROL_HALTED, detail=f"at t = {t:.2f} s: motion generator: {reason}")
            if on_tick is not None:
                on_tick(k)

        hw = run_hardware(simulator, session, until=float(verified_run.t[-1]) + settle_s, period=config.period,
                          spin_s=config.spin_s, realtime_priority=config.realtime_priority, cpu=config.loop_cpu,
                          on_tick=step)
        hw.monitor = monitor.report()
    finally:
        session.close()
    logs = parts["logs"]
    run = _collect({"q": logs["q"], "pose": logs["pose"], "status": logs["status"], "gripper": logs["gripper"],
                    "q_cmd": logs["q_cmd"]}, root, kin, "tcp")
    if tracker is not None:
        from lfdia_drake.diagrams.closed_loop import tracked_pose_log

        n = len(run.t)
        run.tracked_poses = tracked_pose_log(parts, {k: v.FindLog(root).data()[:, :n].T for k, v in logs.items()
                                                     if k.startswith("tracked.")})
        hw.monitor["tracker"] = tracker.summary()
    return run, hw


def _halt_where_verified_settled(plan, verified_run):
    """``plan`` whose sequencer halts (instead of handing over) at the timeout of each skill that settled in
    the verified run: live, such a skill not reaching its goal (an obstacle moved onto it, say) is a stop,
    not a next skill started from the wrong place (the release opening above the obstacle)."""
    import dataclasses

    settled = tuple(k for k, s in enumerate(getattr(verified_run, "skills", []) or []) if s.get("reason") == "settled")
    return dataclasses.replace(plan, settings=dataclasses.replace(plan.settings, halt_on_timeout=settled))


def _tracker_objects(tracker, names) -> tuple:
    """The tracker's task objects (workpiece, assembly point) the monitor watches besides ``names``."""
    return tuple(n for n in getattr(tracker, "object_names", ()) if n not in names)


def _verified_poses(tracked, tracker, verified_run) -> dict:
    """Where the verified run had the tracked bodies: ``tracked(0)``; what its own tracker gave last (a
    tracked verified run); else the tracker's nominal poses (the scenario's, the relocation's)."""
    out = dict(tracked(0.0)) if tracked is not None else {}
    for name, x in (getattr(verified_run, "tracked_poses", None) or {}).items():
        if len(x):
            out.setdefault(name, (x[-1, :3], x[-1, 3:]))
    if tracker is not None:
        x = tracker.nominal
        for i, name in enumerate(tracker.names):
            out.setdefault(name, (x[7 * i:7 * i + 3], x[7 * i + 3:7 * i + 7]))
    return out


def _carried(plan, scenario) -> dict:
    """The monitor's carried workpiece: the dice (a cube at the TCP) against the scenario's dynamic objects
    while the gripper is closed (below the middle of its open and closed widths); nothing without a dice."""
    objects = [o for o in scenario.dynamic_objects if o.enabled]
    if plan.workpiece is None:
        return {}
    from lfdia_drake.diagrams.station import DICE_EDGE_M
    from lfdia_drake.robot.collision import CarriedClearance

    half = 0.5 * (plan.settings.open_width_m + plan.settings.closed_width_m)
    return {"carried": CarriedClearance([DICE_EDGE_M] * 3, objects) if objects else None, "closed_below_m": half}


def _reaction_s(config) -> float:
    """s from the measured state the monitor sees to a servoStop taking effect: up to its next check (5
    control periods), one control period to send the stop, two controller cycles. The sender's buffer and
    servoJ's lookahead are no part of it: servoStop brakes from where the arm is and how fast it goes."""
    cp = config.control_period or 0.01
    return 5 * cp + cp + 2 * config.period
