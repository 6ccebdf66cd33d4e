"""The stand-in as a tracker: scheduled obstacle moves in its plant, all tracked poses published over LCM.

``lfdia ur-sim --move NAME@T:x,y,z[,yaw_deg]`` (repeatable) moves the
scenario obstacle NAME (a dynamic object, then a free body of the
stand-in's plant posed every cycle, and/or a superquadric of the field) starting at T s of
the stand-in's clock (``lfdia state`` ``t``) from where it is, in a straight
line at ``--move-speed`` (default 0.1 m/s; the yaw about z turns along);
moves of one obstacle run one after the other in T order. ``--publish-tracking
lcm:CHANNEL [--lcm-url URL]`` publishes every 20 ms an ``lcmt_viewer_draw``
(:mod:`lfdia_drake.common.tracker_message`) with the dice (``workpiece``,
when simulated), the jig (``assembly_point``) and every obstacle by name, at
their poses in the plant: what ``lfdia reproduce --track lcm:CHANNEL``
reads, so a moving-obstacle run needs no third program.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError

PUBLISH_PERIOD_S = 0.02  # on the stand-in's clock: 50 Hz
MOVE_SPEED_M_S = 0.1
CLEARANCE_RANGE_M = 0.2  # the plant-measured clearance counts distances up to this (m)


@dataclass(frozen=True)
class Move:
    """``name`` to ``p`` (3,) m, ``yaw`` rad (None: keep), starting at ``t_s`` of the stand-in's clock."""

    name: str
    t_s: float
    p: np.ndarray
    yaw: float | None


def parse_move(text: str) -> Move:
    """``NAME@T:x,y,z[,yaw_deg]`` (T s, x y z m, yaw deg)."""
    where = f"--move {text!r}"
    name, at, rest = text.partition("@")
    t, colon, pose = rest.partition(":")
    if not name or not at or not colon:
        raise InputError(f"{where}: expected NAME@T:x,y,z[,yaw_deg]")
    try:
        t_s, values = float(t), [float(v) for v in pose.split(",")]
    except ValueError:
        raise InputError(f"{where}: T and x,y,z[,yaw_deg] must be numbers") from None
    if len(values) not in (3, 4) or not np.all(np.isfinite([t_s, *values])) or t_s < 0:
        raise InputError(f"{where}: expected T >= 0 and 3 or 4 finite values x,y,z[,yaw_deg]")
    return Move(name, t_s, np.array(values[:3]), np.radians(values[3]) if len(values) == 4 else None)


def obstacle_poses(scenario) -> dict:
    """name -> (p, q) of the scenario's obstacles: dynamic objects and obstacle superquadrics (world frame)."""
    poses = {o.name: (np.asarray(o.position, float), np.asarray(o.quaternion, float))
             for o in scenario.dynamic_objects if o.enabled}
    for s in scenario.superquadrics:
        if s.role == "obstacle" and s.name not in poses and getattr(s, "frame", "world") == "world":
            poses[s.name] = (np.asarray(s.position, float), np.asarray(s.quaternion, float))
    return poses


class ObstacleSchedule:
    """Where each scheduled obstacle is at time t: its moves, one after the other, at ``speed`` m/s."""

    def __init__(self, moves, start: dict, *, speed: float = MOVE_SPEED_M_S):
        unknown = sorted({m.name for m in moves} - set(start))
        if unknown:
            raise InputError(f"--move: no obstacle named {unknown} in the scenario; have {sorted(start)}")
        if not speed > 0:
            raise InputError(f"--move-speed {speed} must be > 0 m/s")
        self.segments = {}  # name -> [(t0, t1, p0, p1, yaw0, yaw1)]
        for name in sorted({m.name for m in moves}):
            p, q = start[name]
            yaw, t_free = _yaw(q), 0.0
            segs = []
            for m in sorted((m for m in moves if m.name == name), key=lambda m: m.t_s):
                t0 = max(m.t_s, t_free)
                yaw1 = yaw if m.yaw is None else m.yaw
                t1 = t0 + max(np.linalg.norm(m.p - p), 0.1 * abs(yaw1 - yaw)) / speed
                segs.append((t0, t1, p, m.p, yaw, yaw1))
                p, yaw, t_free = m.p, yaw1, t1
            self.segments[name] = segs
        self.start = start

    def pose(self, name: str, t: float) -> tuple:
        p, q = self.start[name]
        for t0, t1, p0, p1, y0, y1 in self.segments.get(name, []):
            if t < t0:
                break
            s = 1.0 if t1 <= t0 else min((t - t0) / (t1 - t0), 1.0)
            p, q = p0 + s * (p1 - p0), _yaw_quaternion(y0 + s * (y1 - y0))
        return np.asarray(p, float), np.asarray(q, float)


def _yaw(q) -> float:
    w, x, y, z = np.asarray(q, float)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def _yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([np.cos(0.5 * yaw), 0.0, 0.0, np.sin(0.5 * yaw)])


class PlantObstacles:
    """The stand-in plant's movable dynamic objects (``MakeStation(movable=...)``: free bodies), posed in
    its context every cycle with zero velocity (kinematic: pushed by nothing, fall by nothing)."""

    def __init__(self, plant, names):
        self._plant = plant
        self.bodies = {n: plant.GetBodyByName(n, plant.GetModelInstanceByName(f"dynamic::{n}")) for n in names}

    def move(self, plant_context, name: str, p, q) -> None:
        from pydrake.multibody.math import SpatialVelocity

        body = self.bodies[name]
        self._plant.SetFreeBodyPose(plant_context, body, rot.to_rigid_transform(p, q))
        self._plant.SetFreeBodySpatialVelocity(body, SpatialVelocity.Zero(), plant_context)

    def poses(self, plant_context) -> dict:
        """name -> {"p", "q"} of each movable object's collision geometry in W, from the plant's geometry
        query (what collision detection sees)."""
        query = self._plant.get_geometry_query_input_port().Eval(plant_context)
        out = {}
        for name, body in self.bodies.items():
            for gid in self._plant.GetCollisionGeometriesForBody(body):
                p, q = rot.from_rigid_transform(query.GetPoseInWorld(gid))
                out[name] = {"p": p.tolist(), "q": q.tolist()}
        return out


class TrackingPublisher:
    """Publishes the stand-in's tracked poses on an LCM channel (``lcm:CHANNEL``)."""

    def __init__(self, spec: str, *, url: str | None = None):
        from lfdia_drake.common.lcm_links import lcm_channel, open_lcm

        self.channel = lcm_channel(spec, option="--publish-tracking")
        self.lcm = open_lcm(url)
        self.published = 0

    def publish(self, poses: dict, t_s: float) -> None:
        from lfdia_drake.common.tracker_message import encode_tracker_message

        self.lcm.Publish(self.channel, encode_tracker_message(poses, timestamp_ms=int(round(t_s * 1000)) + 1))
        self.published += 1


class ObstacleFollower:
    """The stand-in's obstacles where an outside tracker puts them: ``lfdia ur-sim --obstacles-from lcm:CHANNEL``.

    Subscribes to ``lcmt_viewer_draw`` messages (:mod:`lfdia_drake.common.tracker_message`) on CHANNEL and
    keeps the last pose of each body named like a scenario obstacle; the stand-in poses its plant's obstacles
    there every cycle (:meth:`poll` never blocks). So a tracker in another process moves the obstacle both
    for ``lfdia reproduce --track`` and in the plant that measures the arm's clearance."""

    def __init__(self, spec: str, names, *, url: str | None = None):
        from lfdia_drake.common.lcm_links import lcm_channel, open_lcm

        self.channel = lcm_channel(spec, option="--obstacles-from")
        self.lcm = open_lcm(url)
        self.names, self.poses, self.received = set(names), {}, 0
        self.lcm.Subscribe(self.channel, self._receive)

    def _receive(self, data: bytes) -> None:
        from lfdia_drake.common.tracker_message import decode_tracker_message

        try:
            _, poses = decode_tracker_message(data)
        except InputError:
            return  # a malformed message moves nothing
        self.received += 1
        for name, (p, q) in poses.items():
            if name in self.names:
                self.poses[name] = (np.asarray(p, float), np.asarray(q, float))

    def poll(self) -> None:
        self.lcm.HandleSubscriptions(0)


class PlantClearance:
    """The arm's exact clearance in the stand-in's plant (SceneGraph signed distances), sampled.

    ``arm``: the arm's and the gripper's bodies; ``dice``: the simulated workpiece's body or None;
    ``obstacles``: names of the scenario's dynamic objects. Per sample: the smallest distance (m) of an arm
    geometry to any geometry that is neither the arm's nor the dice's (the bench, the jig, the obstacles),
    and, while the dice is grasped, of the dice to the obstacles (the carried dice hitting the block is a
    collision too; its contacts with the fingers, the bench and the jig are not). Distances beyond
    :data:`CLEARANCE_RANGE_M` count as that. What counts is what happened after the first servoJ
    (``since``): the live run, not the moveJ to its start. A sample is :meth:`due` every ``period_s`` s of
    the stand-in's clock (so the count follows the run's length, not the machine's load); the report says
    which stretch the samples covered and their largest gap."""

    def __init__(self, plant, arm, dice, obstacles, *, period_s: float = 0.05):
        self._plant = plant
        self._arm = {g for b in arm for g in plant.GetCollisionGeometriesForBody(b)}
        self._dice = set() if dice is None else set(plant.GetCollisionGeometriesForBody(dice))
        self._obstacles = set()
        for name in obstacles:
            instance = plant.GetModelInstanceByName(f"dynamic::{name}")
            for i in plant.GetBodyIndices(instance):
                self._obstacles.update(plant.GetCollisionGeometriesForBody(plant.get_body(i)))
        self.samples, self.period_s = 0, float(period_s)
        self._next, self.first_t, self.last_t, self.max_gap = -np.inf, None, None, 0.0
        self.min_arm = (CLEARANCE_RANGE_M, None, None)  # (m, t s, pair)
        self.min_carried = (CLEARANCE_RANGE_M, None, None)

    def due(self, t: float) -> bool:
        """True when a sample is due at stand-in time ``t`` (s): ``period_s`` after the last one."""
        return t >= self._next

    def sample(self, plant_context, t: float, *, grasped: bool, since) -> None:
        if since is None or t < since:
            return
        if self.last_t is not None:
            self.max_gap = max(self.max_gap, t - self.last_t)
        self.first_t = t if self.first_t is None else self.first_t
        self.last_t, self._next = float(t), t + self.period_s - 1e-9
        query = self._plant.get_geometry_query_input_port().Eval(plant_context)
        inspector = query.inspector()
        arm, carried = self.min_arm, self.min_carried
        for d in query.ComputeSignedDistancePairwiseClosestPoints(CLEARANCE_RANGE_M):
            a, b = d.id_A, d.id_B
            if (a in self._arm) != (b in self._arm):
                if a in self._dice or b in self._dice:
                    continue  # the fingers on the dice: the grasp
                if d.distance < arm[0]:
                    arm = (float(d.distance), float(t), sorted((inspector.GetName(a), inspector.GetName(b))))
            elif grasped and ((a in self._dice and b in self._obstacles) or (b in self._dice and a in self._obstacles)):
                value = _exact_if_boxes(query, inspector, d)
                if value < carried[0]:
                    carried = (value, float(t), sorted((inspector.GetName(a), inspector.GetName(b))))
        self.min_arm, self.min_carried = arm, carried
        self.samples += 1

    def report(self) -> dict:
        """``min_arm_m`` / ``min_carried_m`` (m, capped at the range), when (``*_t_s``) and between what."""
        return {"samples": self.samples, "range_m": CLEARANCE_RANGE_M, "period_s": self.period_s,
                "first_t_s": self.first_t, "last_t_s": self.last_t, "max_gap_s": self.max_gap,
                "min_arm_m": self.min_arm[0], "min_arm_t_s": self.min_arm[1], "min_arm_pair": self.min_arm[2],
                "min_carried_m": self.min_carried[0], "min_carried_t_s": self.min_carried[1],
                "min_carried_pair": self.min_carried[2]}


def _exact_if_boxes(query, inspector, pair) -> float:
    """The pair's signed distance (m); for two separated boxes the exact one
    (:func:`~lfdia_drake.robot.collision.box_box_distance`: SceneGraph's box-box value can be too large)."""
    from pydrake.geometry import Box

    from lfdia_drake.robot.collision import box_box_distance

    A, B = inspector.GetShape(pair.id_A), inspector.GetShape(pair.id_B)
    if pair.distance <= 0.0 or not (isinstance(A, Box) and isinstance(B, Box)):
        return float(pair.distance)
    XA, XB = query.GetPoseInWorld(pair.id_A), query.GetPoseInWorld(pair.id_B)
    return box_box_distance(XA.rotation().matrix(), XA.translation(), 0.5 * A.size(),
                            XB.rotation().matrix(), XB.translation(), 0.5 * B.size())
