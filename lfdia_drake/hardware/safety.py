"""Safety logic of the UR RTDE station: limits, clamping, status decoding, stop reasons.

Pure functions and small state objects, no I/O: the hardware station calls
them every 2 ms tick, the simulated controller enforces the same limits, and
the tests check them without a robot.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.hardware.ur_constants import RuntimeState, SafetyStatusBit, bit_mask

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class JointLimits:
    """UR5e joint limits (UR5e technical specification; same values as models/ur5e/ur5e.urdf).

    ``lower``/``upper`` (6,) rad, ``velocity`` (6,) rad/s (180 deg/s on every
    joint), ``acceleration`` (6,) rad/s^2 (what the station lets itself
    command; UR's own script limit is 40 rad/s^2).
    """

    lower: tuple = (-TWO_PI, -TWO_PI, -np.pi, -TWO_PI, -TWO_PI, -TWO_PI)
    upper: tuple = (TWO_PI, TWO_PI, np.pi, TWO_PI, TWO_PI, TWO_PI)
    velocity: tuple = (np.pi,) * 6
    acceleration: tuple = (15.0,) * 6

    def as_floats(self) -> tuple:
        """Per joint ``(lower, upper, velocity, acceleration)`` as Python floats (cached)."""
        cached = self.__dict__.get("_floats")
        if cached is None:
            cached = tuple(zip(*(tuple(float(v) for v in a) for a in self.arrays())))
            object.__setattr__(self, "_floats", cached)
        return cached

    def arrays(self):
        return (np.asarray(self.lower, float), np.asarray(self.upper, float),
                np.asarray(self.velocity, float), np.asarray(self.acceleration, float))

    def scaled(self, *, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> "JointLimits":
        """Limits with velocity/acceleration scaled by factors in (0, 1]."""
        for name, s in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale)):
            if not 0.0 < s <= 1.0:
                raise InputError(f"JointLimits.scaled: {name} = {s} must be in (0, 1]")
        _, _, v, a = self.arrays()
        return JointLimits(self.lower, self.upper, tuple(v * velocity_scale), tuple(a * acceleration_scale))


def _braking_free(limits: JointLimits, dt: float) -> tuple:
    """Per joint, the room to a position limit (rad) from which the braking bound of :func:`clamp_joint_command`
    is at or above the joint's speed limit: ``a (sqrt(dt^2 + 2 d / a) - dt) >= v`` for ``d >= v^2 / (2 a) + v dt``
    (with a margin for rounding), cached per ``dt``."""
    cache = limits.__dict__.setdefault("_braking_free", {})
    free = cache.get(dt)
    if free is None:
        free = tuple(v * v / (2.0 * a) + v * dt + 1e-6 for _, _, v, a in limits.as_floats())
        cache[dt] = free
    return free


def _floats(values) -> list:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


def within_limits(q, limits: JointLimits, *, tol: float = 1e-9) -> bool:
    """True if every joint position of ``q`` (6,) or (n, 6) rad is inside the limits."""
    lo, hi, _, _ = limits.arrays()
    q = np.asarray(q, float)
    return bool(np.all(q >= lo - tol) and np.all(q <= hi + tol))


def clamp_joint_command(q_cmd, q_prev, v_prev, dt: float, limits: JointLimits):
    """The next joint position to send, within position, velocity and acceleration limits.

    The step toward ``q_cmd`` is limited so that |v| <= v_max,
    |v - v_prev| <= a_max dt, and the joint can still brake to rest before a
    position limit at a_max (v <= a (sqrt(dt^2 + 2 d / a) - dt) for a
    distance d to the limit after the step), so a position limit is never
    crossed while the acceleration bound holds.

    Parameters
    ----------
    q_cmd : (6,) rad, the commanded position (NaN refused).
    q_prev, v_prev : (6,) rad and rad/s, the last position sent and its velocity.
    dt : float, s, the tick period.

    Returns
    -------
    q : (6,) rad, position to send; v : (6,) rad/s; clamped : bool, True if any bound acted.
    """
    q_cmd = q_cmd.tolist() if isinstance(q_cmd, np.ndarray) and q_cmd.ndim == 1 else [float(x) for x in q_cmd]
    # one sum, not six isfinite calls: NaN and inf propagate through it (joint values cannot overflow it)
    if len(q_cmd) != 6 or not math.isfinite(sum(q_cmd)):
        raise HardwareError(f"joint command {q_cmd} must be 6 finite values, rad")
    dt = float(dt)
    if not dt > 0.0:
        raise InputError(f"clamp_joint_command: dt = {dt} must be > 0 s")
    # a scalar loop on Python floats (not numpy scalars): on 6 values it is ~10x faster than the
    # numpy expression, and this runs every 2 ms
    q_out, v_out = [0.0] * 6, [0.0] * 6
    clamped = False
    for i, (qc, qp, vp, (lo, hi, vmax, amax), free) in enumerate(zip(q_cmd, _floats(q_prev), _floats(v_prev),
                                                                         limits.as_floats(), _braking_free(limits, dt))):
        # conditional expressions, not min/max calls: half the cost of this loop
        target = lo if qc < lo else (hi if qc > hi else qc)
        dv = amax * dt
        v, v_min, v_max = (target - qp) / dt, vp - dv, vp + dv
        v = v_min if v < v_min else (v_max if v > v_max else v)
        v = -vmax if v < -vmax else (vmax if v > vmax else v)
        # braking-distance bound toward the limit in the direction of motion; it cannot bind (its bound is above
        # vmax, which |v| is already within) while the joint has ``free`` rad of room to both limits: skipped then
        room_up, room_lo = hi - qp, qp - lo
        if room_up < free or room_lo < free:
            v_up = amax * (math.sqrt(dt * dt + 2.0 * (room_up if room_up > 0.0 else 0.0) / amax) - dt)
            v_lo = amax * (math.sqrt(dt * dt + 2.0 * (room_lo if room_lo > 0.0 else 0.0) / amax) - dt)
            cap = v_up if v_up > v_min else v_min
            v = cap if cap < v else v
            floor = -v_lo if -v_lo < v_max else v_max
            v = floor if floor > v else v
        q = qp + v * dt
        q = lo if q < lo else (hi if q > hi else q)
        q_out[i], v_out[i] = q, (q - qp) / dt
        clamped = clamped or abs(q - qc) > 1e-12
    return np.array(q_out), np.array(v_out), clamped


class StopReason(str, Enum):
    """Why the hardware station stopped the arm."""

    FINISHED = "finished"
    CONNECTION_LOST = "connection lost"
    PROTECTIVE_STOP = "protective stop"
    EMERGENCY_STOP = "emergency stop"
    PROGRAM_STOPPED = "control program stopped on the controller"
    CONTROLLER_STALLED = "controller state stale (watchdog)"
    LOOP_OVERRUN = "loop missed its deadline (watchdog)"
    INTERRUPTED = "interrupted"
    TRACKING_ERROR = "arm does not follow the command (tracking error)"
    TUBE_EXIT = "tool left the verified path's tube"
    CLEARANCE = "predicted clearance below the margin after a tracked object moved"
    CONTROL_HALTED = "the control Diagram halted (motion generator stop)"
    TRACKER_STALE = "tracker stale (no tracked poses)"
    GOAL_UNREACHED = "a skill did not reach its goal, which the verified run reached"


_EMERGENCY_MASK = bit_mask(SafetyStatusBit.SYSTEM_EMERGENCY_STOPPED, SafetyStatusBit.ROBOT_EMERGENCY_STOPPED,
                           SafetyStatusBit.EMERGENCY_STOPPED)
_PROTECTIVE_MASK = bit_mask(SafetyStatusBit.PROTECTIVE_STOPPED, SafetyStatusBit.VIOLATION, SafetyStatusBit.FAULT,
                            SafetyStatusBit.STOPPED_DUE_TO_SAFETY)


def stop_reason_from_status(safety_status_bits: int, runtime_state: int | None = None):
    """The :class:`StopReason` a controller status demands, or None when all is well."""
    bits = int(safety_status_bits)
    if bits & _EMERGENCY_MASK:
        return StopReason.EMERGENCY_STOP
    if bits & _PROTECTIVE_MASK:
        return StopReason.PROTECTIVE_STOP
    if runtime_state is not None and int(runtime_state) != RuntimeState.PLAYING:
        return StopReason.PROGRAM_STOPPED
    return None


@dataclass
class DeadlineWatchdog:
    """Trips when ticks come later than ``deadline_s`` or the controller's clock stops.

    ``tick(now, controller_timestamp)`` is called once per loop iteration with
    the wall clock (s) and the RTDE ``timestamp`` (s); it returns a
    :class:`StopReason` once tripped, else None. The gap after the first
    ``grace_ticks`` ticks is not judged: a Diagram's first step pays
    one-off costs (first IK call, caches) while the arm still rests at its
    start configuration.
    """

    deadline_s: float = 0.02
    stale_s: float = 0.05
    grace_ticks: int = 1
    ticks: int = 0
    last_tick: float | None = None
    last_stamp: float | None = None
    last_stamp_change: float | None = None
    worst_gap_s: float = 0.0
    tripped: StopReason | None = field(default=None)

    def tick(self, now: float, controller_timestamp: float):
        if self.tripped is not None:
            return self.tripped
        self.ticks += 1
        if self.last_tick is not None and self.ticks > self.grace_ticks + 1:
            gap = now - self.last_tick
            self.worst_gap_s = max(self.worst_gap_s, gap)
            if gap > self.deadline_s:
                self.tripped = StopReason.LOOP_OVERRUN
        self.last_tick = now
        if self.last_stamp is None or controller_timestamp != self.last_stamp:
            self.last_stamp, self.last_stamp_change = controller_timestamp, now
        elif now - self.last_stamp_change > self.stale_s:
            self.tripped = StopReason.CONTROLLER_STALLED
        return self.tripped


def require_verified(verification, *, confirmed: bool) -> None:
    """Refuse motion unless the trajectory verification passed and the operator confirmed.

    ``verification`` is the verification result of the reproduction (an
    object or mapping with a boolean ``passed``, or else ``collision_free``;
    optional ``reasons``).
    """
    if verification is None:
        raise HardwareError("no motion before verification: no verification result was given")
    get = verification.get if isinstance(verification, dict) else (lambda k, d=None: getattr(verification, k, d))
    passed = get("passed", None)
    if passed is None:
        passed = get("collision_free", None)
    if passed is not True:
        reasons = get("reasons", None) or get("reason", None) or "passed is not True"
        raise HardwareError(f"no motion: the trajectory verification failed ({reasons})")
    if not confirmed:
        raise HardwareError("no motion: the operator did not confirm (pass --yes or confirm at the prompt)")


def read_fault(link) -> StopReason | None:
    """The stop reason the controller shows now over ``link`` (an :class:`~lfdia_drake.hardware.connection.RtdeLink`),
    or None. The runtime state is read first: the safety bits read after it are from the same or a newer
    package, so a protective stop is not mistaken for a plain program stop."""
    r = link.receive
    if not link.connected():
        return StopReason.CONNECTION_LOST
    runtime = r.getRuntimeState()
    return stop_reason_from_status(r.getSafetyStatusBits(), runtime)


def settled_fault(link, period: float, wait_s: float = 0.02) -> StopReason | None:
    """:func:`read_fault` once the receive interface has caught up (at most ``wait_s`` s of waiting).

    The control interface learns that the program stopped over its own
    connection, sometimes a package before the receive interface sees the
    safety bits that say why (an emergency stop, say): wait until the
    receive side's clock has advanced two packages (``period`` s each), or a
    fault shows.
    """
    r = link.receive
    stamp, deadline = r.getTimestamp(), time.perf_counter() + wait_s
    while True:
        reason = read_fault(link)
        caught_up = r.getTimestamp() - stamp >= 2 * period - 1e-9
        if reason not in (None, StopReason.PROGRAM_STOPPED) or caught_up or time.perf_counter() > deadline:
            return reason
        time.sleep(0.0005)
