"""A CDMP driving the UR5e station: CDMP -> motion generator -> station.

``build_cdmp_station`` wires :class:`CanonicalSystem` and
:class:`CartesianDmpSystem` (the reproduced tool pose), a
:class:`MotionGenerator` (closed-form IK, branch continuity) and the
station of :func:`MakeStation`; ``simulate_cdmp_on_station`` runs it and
measures how well the arm's tool follows the CDMP, with Drake's FK of the
measured joints as the independent check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from lfdia_drake import rotations as rot
from lfdia_drake.collision import CollisionModel
from lfdia_drake.errors import KinematicsError
from lfdia_drake.motion import choose_branch
from lfdia_drake.diagrams.cdmp_diagram import add_cdmp
from lfdia_drake.diagrams.station import MakeStation, station_plant
from lfdia_drake.systems.motion_generator import MotionGenerator


@dataclass
class StationRun:
    """Logged run: ``t`` (n,) s; ``q`` (n, 6) measured joints, rad;
    ``tool_positions`` (n, 3) m and ``tool_quaternions`` (n, 4) from FK of
    ``q``; ``cdmp_positions``/``cdmp_quaternions`` the commanded poses;
    ``ik_ok`` False if the motion generator ever held its command."""

    t: np.ndarray
    q: np.ndarray
    tool_positions: np.ndarray
    tool_quaternions: np.ndarray
    cdmp_positions: np.ndarray
    cdmp_quaternions: np.ndarray
    ik_ok: bool
    html_path: str | None = None

    def tracking_error(self, *, skip_s: float = 0.0):
        """(max position error m, max orientation error rad) after ``skip_s``."""
        keep = self.t >= skip_s
        dp = np.linalg.norm(self.tool_positions[keep] - self.cdmp_positions[keep], axis=1)
        dq = rot.angle_between(self.tool_quaternions[keep], self.cdmp_quaternions[keep])
        return float(dp.max()), float(dq.max())


def start_configuration(kinematics, p_start, q_start, *, frame, q_near):
    """IK branch for the start pose nearest to ``q_near`` (6,) rad."""
    branches = kinematics.ik(rot.to_rigid_transform(p_start, q_start), frame)
    if len(branches) == 0:
        raise KinematicsError(f"start pose p = {np.round(p_start, 4).tolist()} m is unreachable for frame '{frame}'")
    return choose_branch(branches, np.asarray(q_near, float))[1]


def build_cdmp_station(dmp, scenario, *, q_initial, frame="tcp", period=0.002, log_period=0.01, meshcat=None):
    """Diagram and handles ``(diagram, parts)``; ``parts`` names the subsystems."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat=meshcat))
    canonical, cdmp = add_cdmp(builder, dmp)
    kinematics = CollisionModel(scenario).kinematics
    mg = builder.AddNamedSystem("motion_generator",
                                MotionGenerator(kinematics, q_initial=q_initial, frame=frame, period=period))
    builder.Connect(cdmp.GetOutputPort("pose"), mg.GetInputPort("pose"))
    builder.Connect(mg.GetOutputPort("position"), station.GetInputPort("ur5e.position"))
    opening = builder.AddSystem(ConstantVectorSource([scenario.initial_gripper_opening]))
    builder.Connect(opening.get_output_port(), station.GetInputPort("gripper.command"))
    q_log = builder.AddNamedSystem("q_log", VectorLogSink(6, log_period))
    builder.Connect(station.GetOutputPort("ur5e.position_measured"), q_log.get_input_port())
    pose_log = builder.AddNamedSystem("pose_log", VectorLogSink(7, log_period))
    builder.Connect(cdmp.GetOutputPort("pose_vector"), pose_log.get_input_port())
    status_log = builder.AddNamedSystem("status_log", VectorLogSink(1, log_period))
    builder.Connect(mg.GetOutputPort("status"), status_log.get_input_port())
    diagram = builder.Build()
    parts = dict(station=station, canonical=canonical, cdmp=cdmp, motion_generator=mg, kinematics=kinematics,
                 q_log=q_log, pose_log=pose_log, status_log=status_log)
    return diagram, parts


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
    if meshcat is not None and html_path is not None:
        from lfdia_drake.diagrams.meshcat_tools import simulate_and_record

        simulate_and_record(simulator, meshcat, until=duration, html_path=html_path)
    else:
        simulator.AdvanceTo(duration)
    return _collect(parts, root, frame, html_path)


def _set_start(parts, root, dmp, tau, p_start, q_start, p_goal, q_goal, q0):
    cdmp, canonical = parts["cdmp"], parts["canonical"]
    canonical.set_tau(canonical.GetMyMutableContextFromRoot(root), tau)
    cdmp_ctx = cdmp.GetMyMutableContextFromRoot(root)
    cdmp.set_tau(cdmp_ctx, tau)
    cdmp.set_start(cdmp_ctx, rot.to_rigid_transform(p_start, q_start))
    if p_goal is not None or q_goal is not None:
        goal = rot.to_rigid_transform(dmp.p_goal if p_goal is None else p_goal, dmp.q_goal if q_goal is None else q_goal)
        cdmp.GetInputPort("goal_pose").FixValue(cdmp_ctx, goal)
    station = parts["station"]
    plant = station_plant(station)
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    arm = plant.GetModelInstanceByName("ur5e")
    plant.SetPositions(plant_ctx, arm, q0)
    mg = parts["motion_generator"]
    mg.set_initial_position(mg.GetMyMutableContextFromRoot(root), q0)


def _collect(parts, root, frame, html_path) -> StationRun:
    q_log = parts["q_log"].FindLog(root)
    pose_log = parts["pose_log"].FindLog(root)
    status = parts["status_log"].FindLog(root).data()
    kin = parts["kinematics"]
    q = q_log.data().T
    tool = [rot.from_rigid_transform(kin.fk(qi, frame)) for qi in q]
    poses = pose_log.data().T
    n = min(len(q), len(poses))
    return StationRun(t=q_log.sample_times()[:n], q=q[:n], tool_positions=np.array([p for p, _ in tool])[:n],
                      tool_quaternions=np.array([qq for _, qq in tool])[:n], cdmp_positions=poses[:n, :3],
                      cdmp_quaternions=poses[:n, 3:], ik_ok=bool(status.min() > 0.5),
                      html_path=None if html_path is None else str(html_path))
