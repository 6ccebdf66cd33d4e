"""Where the demonstration device is: pose sources without a tracker.

A pose source answers ``pose(t) -> (p_WD (3,) m, q_WD (4,) wxyz)`` for the
device frame D in W at wall-clock time ``t`` (s since the source started),
plus ``objects(t)`` for other tracked bodies (name -> pose). Sources here
are pure: playback of a recorded demonstration CSV and the pose given by
six slider values. The Meshcat sliders and the LCM tracker bridge that feed
them live in :mod:`lfdia_drake.apps.gui`.
"""

from __future__ import annotations

import math

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.demonstration.processing import slerp_series
from lfdia_drake.demonstration import DEVICE
from lfdia_drake.common.errors import InputError

#: Slider names and ranges (m, rad) of the teleoperated device.
SLIDERS = (("x", -1.0, 1.0), ("y", -1.0, 1.0), ("z", 0.0, 1.0),
           ("roll", -math.pi, math.pi), ("pitch", -math.pi, math.pi), ("yaw", -math.pi, math.pi))
#: Device orientation pointing its forward (z) axis straight down: roll = pi.
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def pose_from_sliders(x, y, z, roll, pitch, yaw) -> tuple:
    """Device pose from slider values: position (m) and extrinsic x-y-z angles (rad)."""
    values = np.array([x, y, z, roll, pitch, yaw], dtype=float)
    if not np.all(np.isfinite(values)):
        raise InputError(f"slider values {values} must be finite")
    return values[:3], rot.from_rpy(roll, pitch, yaw)


def sliders_from_pose(p, q) -> dict:
    """Slider values (x, y, z, roll, pitch, yaw) of a pose; inverse of :func:`pose_from_sliders`."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    rpy = RollPitchYaw(RotationMatrix(rot.to_drake_quaternion(q)))
    return dict(zip(("x", "y", "z", "roll", "pitch", "yaw"), [*np.asarray(p, float), *rpy.vector()]))


def start_pose(centres, size: float) -> tuple:
    """Device start pose: pointing down, over the middle of the task space, at its top layer.

    ``centres`` (V, 3) are the voxel centres (m); the device sits half a
    voxel above the top layer so that every layer is shown (none is above it).
    """
    c = np.asarray(centres, float)
    lo, hi = c.min(axis=0), c.max(axis=0)
    return np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2] + 0.5 * size]), DOWN.copy()


class Playback:
    """Replays a recorded demonstration at ``speed`` times real time.

    ``pose(t)`` interpolates the device linearly in position and on the
    shorter arc in orientation (slerp); ``loop`` restarts at the end.
    """

    def __init__(self, demo, *, body: str = DEVICE, speed: float = 1.0, loop: bool = True):
        if body not in demo.bodies:
            raise InputError(f"body '{body}' is not in the demonstration (bodies: {', '.join(demo.bodies)})")
        if not speed > 0.0:
            raise InputError(f"speed = {speed}: must be > 0")
        self.demo, self.body, self.speed, self.loop = demo, body, float(speed), bool(loop)
        self.duration = float(demo.t[-1] - demo.t[0])

    def _time(self, t: float) -> float:
        s = self.speed * float(t)
        if self.loop and self.duration > 0.0:
            s = math.fmod(s, self.duration)
        return self.demo.t[0] + min(max(s, 0.0), self.duration)

    def _pose_of(self, name: str, t: float) -> tuple:
        traj = self.demo.bodies[name]
        tt = np.array([self._time(t)])
        p = np.array([np.interp(tt[0], self.demo.t, traj.positions[:, j]) for j in range(3)])
        return p, slerp_series(self.demo.t, traj.quaternions, tt)[0]

    def pose(self, t: float) -> tuple:
        return self._pose_of(self.body, t)

    def objects(self, t: float) -> dict:
        return {name: self._pose_of(name, t) for name in self.demo.bodies if name != self.body}

    def gripper(self, t: float) -> float | None:
        if self.demo.gripper is None:
            return None
        return float(np.interp(self._time(t), self.demo.t, self.demo.gripper))
