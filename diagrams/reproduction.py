"""Reproductions driving the UR5e station: pose source -> motion generator -> station.

The pose source is either a CDMP in the diagram (:func:`build_cdmp_station`:
:class:`CanonicalSystem` + :class:`CartesianDmpSystem`) or a sampled
trajectory such as a reproduced MTM task (:func:`build_trajectory_station`:
:class:`PoseTrajectorySource`, which also commands the gripper). A
:class:`MotionGenerator` (closed-form IK, branch continuity) turns poses
into joint commands for the station of :func:`MakeStation`. The
``simulate_*`` functions run them and measure how well the arm's tool
follows, with Drake's FK of the measured joints as the independent check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from lfdia_drake.common import rotations as rot
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.common.errors import KinematicsError
from lfdia_drake.robot.motion import choose_branch
from lfdia_drake.diagrams.cdmp_diagram import add_cdmp, configure_cdmp
from lfdia_drake.diagrams.station import MakeStation, station_plant
from lfdia_drake.systems.motion_generator import MotionGenerator
from lfdia_drake.systems.pose_trajectory_source import PoseTrajectorySource
from lfdia_drake.systems.status import RunStatus


@dataclass
class StationRun:
    """Logged run: ``t`` (n,) s; ``q`` (n, 6) measured joints, rad;
    ``tool_positions`` (n, 3) m and ``tool_quaternions`` (n, 4) from FK of
    ``q``; ``commanded_positions``/``commanded_quaternions`` the poses the
    source commanded; ``gripper_opening`` (n,) m measured; ``ik_ok`` False
    if the motion generator ever held its command."""

    t: np.ndarray
    q: np.ndarray
    tool_positions: np.ndarray
    tool_quaternions: np.ndarray
    commanded_positions: np.ndarray
    commanded_quaternions: np.ndarray
    ik_ok: bool
    gripper_opening: np.ndarray | None = None
    html_path: str | None = None
    tracked_poses: dict | None = None  # name -> (n, 7) what a live tracker gave at each t (p m, q wxyz)
    commanded_q: np.ndarray | None = None  # (n, 6) rad the motion generator's joint command at each t, if logged

    def tracking_error(self, *, skip_s: float = 0.0, latency_s: float = 0.0):
        """(max position error m, max orientation error rad) after ``skip_s``; see :meth:`tracking_errors`."""
        dp, dq = self.tracking_errors(latency_s=latency_s)
        keep = self.t >= skip_s
        return float(dp[keep].max()), float(dq[keep].max())

    def tracking_errors(self, *, latency_s: float = 0.0):
        """Per sample: the tool's distance (m) and angle (rad) from the pose commanded ``latency_s`` s before
        (the command's designed way to the arm, e.g. ``RtdeStationConfig.command_latency_s()``: the arm is
        meant to be where it was told that long ago; before the first command, from the first), (n,) each.
        Positions are interpolated in time, orientations the nearest sample's."""
        t = np.asarray(self.t, float)
        if latency_s <= 0.0 or len(t) < 2:
            p_cmd, q_cmd = self.commanded_positions, self.commanded_quaternions
        else:
            before = t - latency_s
            p_cmd = np.column_stack([np.interp(before, t, self.commanded_positions[:, k]) for k in range(3)])
            j = np.clip(np.searchsorted(t, before + 0.5 * (t[1] - t[0])) - 1, 0, len(t) - 1)
            q_cmd = self.commanded_quaternions[j]
        dp = np.linalg.norm(self.tool_positions - p_cmd, axis=1)
        dq = rot.angle_between(self.tool_quaternions, q_cmd) if len(dp) else np.zeros(0)
        return dp, dq

    def joint_errors(self, *, latency_s: float = 0.0):
        """Per sample: the largest |measured - commanded| joint (rad), the command taken ``latency_s`` s
        before (interpolated; before the first, the first); None without :attr:`commanded_q`."""
        if self.commanded_q is None:
            return None
        t, c = np.asarray(self.t, float), np.asarray(self.commanded_q, float)
        if latency_s > 0.0 and len(t) >= 2:
            c = np.column_stack([np.interp(t - latency_s, t, c[:, k]) for k in range(c.shape[1])])
        return np.abs(np.asarray(self.q, float) - c).max(axis=1)


def start_configuration(kinematics, p_start, q_start, *, frame, q_near):
    """IK branch for the start pose nearest to ``q_near`` (6,) rad."""
    branches = kinematics.ik(rot.to_rigid_transform(p_start, q_start), frame)
    if len(branches) == 0:
        raise KinematicsError(f"start pose p = {np.round(p_start, 4).tolist()} m is unreachable for frame '{frame}'")
    return choose_branch(branches, np.asarray(q_near, float))[1]


def _add_follower(builder, scenario, *, pose_port, pose_vector_port, opening_port, q_initial, frame, period,
                  log_period, meshcat):
    """Add station, motion generator and logs behind a pose source; returns the parts."""
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat=meshcat))
    kinematics = CollisionModel(scenario).kinematics
    mg = builder.AddNamedSystem("motion_generator",
                                MotionGenerator(kinematics, q_initial=q_initial, frame=frame, period=period))
    builder.Connect(pose_port, mg.GetInputPort("pose"))
    builder.Connect(mg.GetOutputPort("position"), station.GetInputPort("ur5e.position"))
    if opening_port is None:
        opening_port = builder.AddSystem(ConstantVectorSource([scenario.initial_gripper_opening])).get_output_port()
    builder.Connect(opening_port, station.GetInputPort("gripper.command"))
    logs = {}
    for name, port, size in (("q_log", station.GetOutputPort("ur5e.position_measured"), 6),
                             ("pose_log", pose_vector_port, 7), ("status_log", mg.GetOutputPort("status"), 1),
                             ("gripper_log", station.GetOutputPort("gripper.state"), 2)):
        logs[name] = builder.AddNamedSystem(name, VectorLogSink(size, log_period))
        builder.Connect(port, logs[name].get_input_port())
    return dict(station=station, motion_generator=mg, kinematics=kinematics, **logs)


def build_cdmp_station(dmp, scenario, *, q_initial, frame="tcp", period=0.002, log_period=0.01, meshcat=None):
    """Diagram and handles ``(diagram, parts)``; ``parts`` names the subsystems."""
    builder = DiagramBuilder()
    canonical, cdmp = add_cdmp(builder, dmp)
    parts = _add_follower(builder, scenario, pose_port=cdmp.GetOutputPort("pose"),
                          pose_vector_port=cdmp.GetOutputPort("pose_vector"), opening_port=None,
                          q_initial=q_initial, frame=frame, period=period, log_period=log_period, meshcat=meshcat)
    return builder.Build(), dict(parts, canonical=canonical, cdmp=cdmp)


def build_trajectory_station(source, scenario, *, q_initial, frame="tcp", period=0.002, log_period=0.01,
                             meshcat=None):
    """Like :func:`build_cdmp_station` for a :class:`PoseTrajectorySource`."""
    builder = DiagramBuilder()
    builder.AddNamedSystem("trajectory", source)
    parts = _add_follower(builder, scenario, pose_port=source.GetOutputPort("pose"),
                          pose_vector_port=source.GetOutputPort("pose_vector"),
                          opening_port=source.GetOutputPort("gripper_opening"), q_initial=q_initial, frame=frame,
                          period=period, log_period=log_period, meshcat=meshcat)
    return builder.Build(), dict(parts, source=source)


def simulate_trajectory_on_station(t, positions, quaternions, scenario, *, gripper=None, frame="tcp",
                                   settle_s: float = 0.5, meshcat=None, html_path=None) -> StationRun:
    """Play a sampled tool-pose trajectory (e.g. a reproduced task) on the
    simulated station, the arm starting at rest at its first pose; runs
    ``settle_s`` beyond the last sample."""
    kin = CollisionModel(scenario).kinematics
    q0 = start_configuration(kin, positions[0], quaternions[0], frame=frame, q_near=scenario.initial_position)
    source = PoseTrajectorySource(np.asarray(t, float) - t[0], positions, quaternions, gripper,
                                  open_width=scenario.initial_gripper_opening)
    diagram, parts = build_trajectory_station(source, scenario, q_initial=q0, frame=frame, meshcat=meshcat)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    _set_arm(parts, root, q0)
    simulator.Initialize()
    _advance(simulator, meshcat, html_path, source.end_time + settle_s)
    return _collect(parts, root, frame, html_path)


def _advance(simulator, meshcat, html_path, until):
    if meshcat is not None and html_path is not None:
        from lfdia_drake.diagrams.meshcat_tools import simulate_and_record

        simulate_and_record(simulator, meshcat, until=until, html_path=html_path)
    else:
        simulator.AdvanceTo(until)


def _set_arm(parts, root, q0):
    plant = station_plant(parts["station"])
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), plant.GetModelInstanceByName("ur5e"), q0)
    mg = parts["motion_generator"]
    mg.set_initial_position(mg.GetMyMutableContextFromRoot(root), q0)


def simulate_cdmp_on_station(dmp, scenario, *, tau=None, p_start=None, q_start=None, p_goal=None, q_goal=None,
                             duration=None, frame="tcp", meshcat=None, html_path=None) -> StationRun:
    """Reproduce ``dmp`` on the simulated station; the arm starts at rest at the
    start pose (IK branch nearest the scenario's initial configuration)."""
    tau = dmp.tau if tau is None else tau
    duration = tau if duration is None else duration
    p_start = dmp.p_start if p_start is None else np.asarray(p_start, float)
    q_start = dmp.q_start if q_start is None else np.asarray(q_start, float)
    kin = CollisionModel(scenario).kinematics
    q0 = start_configuration(kin, p_start, q_start, frame=frame, q_near=scenario.initial_position)
    diagram, parts = build_cdmp_station(dmp, scenario, q_initial=q0, frame=frame, meshcat=meshcat)
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    _set_start(parts, root, dmp, tau, p_start, q_start, p_goal, q_goal, q0)
    simulator.Initialize()
    _advance(simulator, meshcat, html_path, duration)
    return _collect(parts, root, frame, html_path)


def _set_start(parts, root, dmp, tau, p_start, q_start, p_goal, q_goal, q0):
    cdmp = parts["cdmp"]
    goal = configure_cdmp(root, parts["canonical"], cdmp, dmp, tau=tau, p_start=p_start, q_start=q_start,
                          p_goal=p_goal, q_goal=q_goal)
    if goal is not None:
        cdmp.GetInputPort("goal_pose").FixValue(cdmp.GetMyMutableContextFromRoot(root), goal)
    _set_arm(parts, root, q0)


def _collect(parts, root, frame, html_path) -> StationRun:
    q_log = parts["q_log"].FindLog(root)
    pose_log = parts["pose_log"].FindLog(root)
    status = parts["status_log"].FindLog(root).data()
    opening = parts["gripper_log"].FindLog(root).data()[0]
    kin = parts["kinematics"]
    q = q_log.data().T
    tool = [rot.from_rigid_transform(kin.fk(qi, frame)) for qi in q]
    poses = pose_log.data().T
    n = min(len(q), len(poses))
    return StationRun(t=q_log.sample_times()[:n], q=q[:n], tool_positions=np.array([p for p, _ in tool])[:n],
                      tool_quaternions=np.array([qq for _, qq in tool])[:n], commanded_positions=poses[:n, :3],
                      commanded_quaternions=poses[:n, 3:], ik_ok=bool(np.all(status != RunStatus.HALTED)),
                      gripper_opening=opening[:n],
                      html_path=None if html_path is None else str(html_path))
