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
        from pydrake.lcm import DrakeLcm

        kind, _, self.channel = spec.partition(":")
        if kind != "lcm" or not self.channel:
            raise InputError(f"--publish-tracking {spec!r}: expected lcm:CHANNEL")
        try:
            self.lcm = DrakeLcm() if url is None else DrakeLcm(url)
        except RuntimeError as exc:
            raise InputError(f"--lcm-url {url}: {exc}") from None
        self.published = 0

    def publish(self, poses: dict, t_s: float) -> None:
        from lfdia_drake.common.tracker_message import encode_tracker_message

        self.lcm.Publish(self.channel, encode_tracker_message(poses, timestamp_ms=int(round(t_s * 1000)) + 1))
        self.published += 1
