"""Scene sampling and the device's motion plan for synthetic demonstrations.

Used by :mod:`lfdia_drake.demonstration.synthetic.generator`; poses are ``(p, q)`` pairs, p (3,) in
m and q (4,) (w, x, y, z), in the robot base (world) frame.

Frames: the workpiece (8 cm dice) frame sits at the dice centre, z up; the
assembly point frame sits at the centre of the floor of the jig's 9 x 9 x 1 cm
recess, z up (the jig is 2 cm thick: a 1 cm floor under the recess); the
device frame is the TCP between the fingers of the mock-up gripper, z along
the tool axis (pointing down when grasping from above).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common import rotations
from lfdia_drake.common.errors import InputError
from lfdia_drake.demonstration.synthetic.minimum_jerk import pose_segment

DICE_EDGE = 0.08  # m
JIG_FLOOR = 0.01  # m, height of the recess floor above the table
Z_AXIS = np.array([0.0, 0.0, 1.0])


# -- pose algebra ---------------------------------------------------------------
compose = rotations.compose_poses
invert = rotations.invert_pose


def yaw_q(yaw: float) -> np.ndarray:
    return rotations.from_axis_angle(Z_AXIS, yaw)


def tool_down(yaw: float) -> np.ndarray:
    """Orientation of a tool pointing down (tool z = -world z) turned by ``yaw`` (rad)."""
    return rotations.multiply(yaw_q(yaw), rotations.from_axis_angle([1.0, 0.0, 0.0], np.pi))


def nearest_quarter_turn(yaw: float, target: float) -> float:
    """``yaw + k pi/2`` closest to ``target`` (the dice and recess are 4-fold symmetric)."""
    return yaw + np.pi / 2 * np.round((target - yaw) / (np.pi / 2))


def _horizontal_tilt(rng, low_deg: float, high_deg: float) -> np.ndarray:
    """Rotation vector about a random horizontal axis, angle uniform in the range."""
    a = rng.uniform(0.0, 2.0 * np.pi)
    return np.deg2rad(rng.uniform(low_deg, high_deg)) * np.array([np.cos(a), np.sin(a), 0.0])


# -- scene ------------------------------------------------------------------
@dataclass
class Scene:
    """True object and key device poses of one synthetic pick-and-place."""

    workpiece: tuple
    assembly_point: tuple
    workpiece_final: tuple
    tcp_to_workpiece: tuple  # pose of the workpiece in the TCP frame while grasped
    start: tuple
    end: tuple
    extra: dict = field(default_factory=dict)


def _place_xy(rng, given, bounds_x, bounds_y):
    if given is not None:
        return float(given[0]), float(given[1]), float(np.deg2rad(given[2]))
    return rng.uniform(*bounds_x), rng.uniform(*bounds_y), None


def sample_scene(rng, params) -> Scene:
    """Object placements, start/end poses and human grasp/place errors."""
    for _ in range(1000):
        wx, wy, wyaw = _place_xy(rng, params.workpiece_pose, params.bounds_x, params.bounds_y)
        ax, ay, ayaw = _place_xy(rng, params.assembly_pose, params.bounds_x, params.bounds_y)
        if np.hypot(wx - ax, wy - ay) >= params.min_separation:
            break
    else:
        raise InputError(f"workpiece and jig centres must be at least min_separation = "
                         f"{params.min_separation} m apart; placements {(wx, wy)} and {(ax, ay)}")
    wyaw = rng.uniform(-np.pi / 4, np.pi / 4) if wyaw is None else wyaw
    ayaw = rng.uniform(-np.pi / 6, np.pi / 6) if ayaw is None else ayaw
    z0 = params.table_z
    workpiece = (np.array([wx, wy, z0 + DICE_EDGE / 2]), yaw_q(wyaw))
    assembly = (np.array([ax, ay, z0 + JIG_FLOOR]), yaw_q(ayaw))

    if params.start_position is None:
        start_p = np.array([0.30, 0.0, z0 + 0.30]) + rng.uniform(-0.03, 0.03, 3)
    else:
        start_p = np.asarray(params.start_position, dtype=float)
    start_yaw = rng.uniform(-0.3, 0.3)
    start = (start_p, rotations.multiply(rotations.rotation_vector_to_quaternion(
        _horizontal_tilt(rng, 2.0, 6.0)), tool_down(start_yaw)))
    end = (start_p + rng.uniform([-0.05, -0.05, -0.02], [0.05, 0.05, 0.04]),
           tool_down(start_yaw + rng.uniform(-0.3, 0.3)))

    # grasp: TCP near the dice centre, turned by a quarter turn closest to the start yaw
    grasp_yaw = nearest_quarter_turn(wyaw, start_yaw) - wyaw + np.deg2rad(rng.uniform(-3, 3))
    wp_to_tcp = (rng.uniform([-0.003, -0.003, -0.002], [0.003, 0.003, 0.004]),
                 rotations.multiply(yaw_q(grasp_yaw), rotations.from_axis_angle([1.0, 0.0, 0.0], np.pi)))
    # final workpiece pose: seated in the recess, within the recess clearance
    final_yaw = nearest_quarter_turn(ayaw, wyaw) + np.deg2rad(rng.uniform(-1.5, 1.5))
    offset = rotations.to_rotation_matrix(assembly[1]) @ np.array(
        [*rng.uniform(-0.0015, 0.0015, 2), DICE_EDGE / 2])
    final = (assembly[0] + offset, yaw_q(final_yaw))
    return Scene(workpiece, assembly, final, invert(wp_to_tcp), start, end, {"wp_to_tcp": wp_to_tcp})


# -- timeline ---------------------------------------------------------------
class Timeline:
    """Piecewise rest-to-rest device motion: motions and holds in sequence."""

    def __init__(self, t0: float, pose):
        self.t = float(t0)
        self.pose = (np.asarray(pose[0], float), np.asarray(pose[1], float))
        self.phases = []  # (t0, t1, p0, p1, q0, q1, options); holds have p0 = p1

    def hold(self, duration: float):
        """Stay at the current pose; returns the (t0, t1) of the hold."""
        t0 = self.t
        self.t += float(duration)
        return t0, self.t

    def go(self, duration: float, pose, **options):
        """Minimum-jerk motion to ``pose``; options go to :func:`pose_segment`."""
        t0 = self.t
        p1, q1 = np.asarray(pose[0], float), np.asarray(pose[1], float)
        self.phases.append((t0, t0 + duration, self.pose[0], p1, self.pose[1], q1, options))
        self.t += float(duration)
        self.pose = (p1, q1)
        return t0, self.t

    def evaluate(self, t: np.ndarray, start_pose):
        """Positions (n, 3) and quaternions (n, 4) at times ``t`` (s)."""
        pos = np.tile(np.asarray(start_pose[0], float), (len(t), 1))
        quat = np.tile(np.asarray(start_pose[1], float), (len(t), 1))
        for t0, t1, p0, p1, q0, q1, opts in self.phases:
            during = (t >= t0) & (t < t1)
            p, q = pose_segment((t[during] - t0) / (t1 - t0), p0, p1, q0, q1, **opts)
            pos[during], quat[during] = p, q
            after = t >= t1
            pos[after], quat[after] = p1, q1
        return pos, quat
