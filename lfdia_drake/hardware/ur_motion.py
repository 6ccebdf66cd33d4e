"""Joint motion of the simulated UR controller: movej profiles, servoj tracking, stops.

The stand-in controller (``lfdia ur-sim``) turns the script commands it
receives into a joint reference q_ref(t) for the simulated station. The
shapes follow the UR script manual's description: ``movej`` moves every
joint on one trapezoidal velocity profile (leading axis at speed v and
acceleration a, the others scaled to arrive together); ``servoj`` follows a
streamed target with a lookahead-time smoothing; ``speedj`` ramps to a joint
velocity; ``stopj(a)`` decelerates at a. These are models for testing a
client, not UR's exact trajectory generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfdia_drake.common.errors import InputError


@dataclass(frozen=True)
class Trapezoid:
    """Time-optimal rest-to-rest profile s(t) in [0, 1] for a distance ``D`` (rad or m).

    ``v``, ``a`` peak speed and acceleration (units/s, units/s^2); if the
    distance is too short to reach ``v`` the profile is triangular.
    """

    D: float
    v: float
    a: float

    def __post_init__(self):
        for name in ("v", "a"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"Trapezoid: {name} = {getattr(self, name)} must be > 0")

    @property
    def t_ramp(self) -> float:
        return min(self.v / self.a, np.sqrt(max(self.D, 0.0) / self.a))

    @property
    def duration(self) -> float:
        if self.D <= 0.0:
            return 0.0
        tr = self.t_ramp
        v_peak = self.a * tr
        return 2.0 * tr + (self.D - v_peak * tr) / v_peak

    def distance(self, t: float) -> float:
        """Distance travelled at time ``t`` (s) from the start."""
        if self.D <= 0.0:
            return 0.0
        tr, T = self.t_ramp, self.duration
        t = min(max(t, 0.0), T)
        vp = self.a * tr
        if t < tr:
            return 0.5 * self.a * t * t
        if t <= T - tr:
            return 0.5 * vp * tr + vp * (t - tr)
        tb = T - t
        return self.D - 0.5 * self.a * tb * tb


class JointMove:
    """``movej``: q(t) = q0 + (q1 - q0) s(t) / D with D the largest joint distance, eq. of the UR manual."""

    def __init__(self, q0, q1, *, v: float, a: float):
        self.q0, self.q1 = np.asarray(q0, float), np.asarray(q1, float)
        self.profile = Trapezoid(float(np.max(np.abs(self.q1 - self.q0))), v, a)

    def position(self, t: float) -> np.ndarray:
        D = self.profile.D
        if D <= 0.0:
            return self.q1.copy()
        return self.q0 + (self.q1 - self.q0) * (self.profile.distance(t) / D)

    def done(self, t: float) -> bool:
        return t >= self.profile.duration


def servoj_time_constant(lookahead_time: float, gain: float) -> float:
    """servoJ's time constant (s) as :func:`servo_step` models it: ``lookahead_time * 300 / gain``.

    The UR defaults (0.1 s, gain 300) give 0.1 s; a higher gain tracks more
    stiffly. A first-order follower of a target moving at constant speed
    trails it by this time: the arm is where the target was that long ago.
    """
    return lookahead_time * 300.0 / max(gain, 1.0)


def servo_step(q_ref, v_ref, target, dt: float, *, lookahead_time: float, gain: float, vmax, amax):
    """One ``servoj`` tick: first-order tracking of ``target``, velocity and acceleration limited,
    with the time constant :func:`servoj_time_constant` (at least ``dt``). Returns (q_ref, v_ref) after ``dt``.
    """
    tau = max(servoj_time_constant(lookahead_time, gain), dt)
    v_des = (np.asarray(target, float) - q_ref) / tau
    return limited_step(q_ref, v_ref, v_des, dt, vmax=vmax, amax=amax)


def limited_step(q_ref, v_ref, v_des, dt: float, *, vmax, amax):
    """Move toward velocity ``v_des`` with |dv/dt| <= amax and |v| <= vmax; returns (q, v)."""
    v = np.clip(v_des, v_ref - amax * dt, v_ref + amax * dt)
    v = np.clip(v, -vmax, vmax)
    return q_ref + v * dt, v


def stop_step(q_ref, v_ref, dt: float, *, deceleration):
    """One tick of ``stopj(a)``: decelerate every joint toward rest at ``deceleration`` rad/s^2."""
    dv = np.clip(-v_ref, -deceleration * dt, deceleration * dt)
    v = v_ref + dv
    return q_ref + v * dt, v
