"""Pose to joint positions for the UR5e, as a discrete Drake system.

Thin over :func:`lfdia_drake.robot.motion.choose_branch` and the closed-form IK
of :class:`lfdia_drake.robot.kinematics.RobotKinematics` (thesis Section 3.5's
motion generator): every ``period`` seconds the commanded tool pose is
solved for all IK branches and the branch nearest to the arm's measured
configuration (input ``position_measured``; the last command while it is
not connected) is kept, so the arm never jumps between branches.

A stop latches. Once a pose has no IK solution, the nearest solution is
more than ``max_step_rad`` from the last command, the command would put
the arm in collision (with a ``collision`` model), or the measured arm
lags the command by more than ``max_tracking_error_rad``, the command
holds and stays held, whatever later poses do, until :meth:`reset` is
called: a real arm must not resume on its own.

With ``interpolate=True`` the ``position`` output ramps linearly from the
previous to the new command over one period (as UR's ``servoJ`` smooths
its set points), so a controller sampling faster than ``period`` sees a
continuous command with piecewise-constant velocity, one period late.

With ``max_acceleration_rad_s2`` the command's joint acceleration (second
difference over the period) stays within that bound: where the IK solution
would need more, the command follows it at the bound and closes the gap no
faster than it can still brake onto it (overshoot under ``a h^2 / 2``, h
the period); elsewhere it is the IK solution itself. Output ``max_lag``
says how far (rad) the command fell behind the IK solution at most. A coupling field that stops a fast
approach within millimetres of a shape asks for such spikes for one or
two periods (ch6-validation: 52 rad/s^2 for 20 ms); the arm cannot follow them.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from lfdia_drake.common.values import check_positive
from lfdia_drake.robot.kinematics import nearest_branch
from lfdia_drake.robot.motion import MAX_JOINT_STEP_RAD
from lfdia_drake.systems.status import RunStatus

#: Stop reasons (output ``stop_reason``).
OK, NO_IK, JOINT_JUMP, COLLISION, TRACKING = 0, 1, 2, 3, 4
_RUNNING, _HALTED = float(RunStatus.RUNNING), float(RunStatus.HALTED)  # as stored (an enum lookup costs)
_SUCCEEDED = EventStatus.Succeeded()  # an immutable value: made once, not at every step
STOP_NAMES = {OK: "ok", NO_IK: "no IK solution", JOINT_JUMP: "joint jump beyond the limit",
              COLLISION: "command in collision", TRACKING: "arm does not follow the command"}


class MotionGenerator(LeafSystem):
    """Input ``pose`` (RigidTransform X_WT of tool frame T) and, optionally,
    ``position_measured`` (6, rad); outputs ``position`` (6, rad: the joint
    command), ``status`` (1: :class:`RunStatus` RUNNING or HALTED), ``stop_reason`` (1:
    see :data:`STOP_NAMES`) and ``max_step`` (1, rad: largest joint change
    between consecutive commands so far).

    Discrete state: the command q (6), the previous command (6), status,
    stop reason, stop time (s), the largest step and the update count,
    updated every ``period`` s (0.002 for a 500 Hz RTDE loop). ``collision``: an object with ``in_collision(q) -> bool``
    (e.g. :class:`lfdia_drake.robot.collision.CollisionModel`), checked every
    ``collision_every`` updates.

    ``reference``, if given, is ``reference(X_WT, q) -> q_ref`` (6,) rad,
    called with the configuration the branch would otherwise be chosen
    near; the branch nearest to q_ref is taken instead, e.g.
    :class:`lfdia_drake.hap.motion.RStarReference` (the HAP map's R*
    configurations, Section 3.5). The step from the last command is still
    bounded by ``max_step_rad``.
    """

    def __init__(self, kinematics, *, q_initial, frame: str = "tcp", period: float = 0.002,
                 max_step_rad: float = MAX_JOINT_STEP_RAD, max_tracking_error_rad: float | None = 0.3,
                 collision=None, collision_every: int = 5, interpolate: bool = False, reference=None,
                 max_acceleration_rad_s2: float | None = None):
        super().__init__()
        self._kinematics = kinematics
        self._reference = reference
        self._frame = frame
        kinematics.tool_transform(frame)  # validates the name
        self.period = check_positive(period, name="period")
        self.max_step_rad = check_positive(max_step_rad, name="max_step_rad")
        self.max_tracking_error_rad = max_tracking_error_rad
        self.max_acceleration = None if max_acceleration_rad_s2 is None else check_positive(
            max_acceleration_rad_s2, name="max_acceleration_rad_s2")
        self._collision, self._collision_every = collision, max(1, int(collision_every))
        self._pose = self.DeclareAbstractInputPort("pose", AbstractValue.Make(RigidTransform()))
        self._measured = self.DeclareVectorInputPort("position_measured", 6)
        q0 = np.asarray(q_initial, float)
        self._q = self.DeclareDiscreteState(BasicVector(np.concatenate([q0, q0, [0.0], q0])))
        # status, stop reason, stop time, largest step, update count, largest lag
        self._s = self.DeclareDiscreteState(BasicVector([float(RunStatus.RUNNING), OK, np.nan, 0.0, 0.0, 0.0]))
        self._interpolate = bool(interpolate)
        deps = {self.discrete_state_ticket(self._q)} | ({self.time_ticket()} if interpolate else set())
        self.DeclareVectorOutputPort("position", 6, self._calc_position, prerequisites_of_calc=deps)
        state = {self.discrete_state_ticket(self._s)}
        # the status read at every step is a copy of status[0] written with it: a state output port,
        # which Drake copies without calling Python (issue 24)
        self._status_copy = self.DeclareDiscreteState(BasicVector([float(RunStatus.RUNNING)]))
        self.DeclareStateOutputPort("status", self._status_copy)
        for name, i in (("stop_reason", 1), ("max_step", 3), ("max_lag", 5)):
            self.DeclareVectorOutputPort(name, 1, lambda c, o, i=i: o.SetAtIndex(0, self._status(c)[i]),
                                         prerequisites_of_calc=state)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)

    def _calc_position(self, context, out):
        x = context.get_discrete_state(self._q).get_value()
        if not self._interpolate:
            out.SetFromVector(x[:6])
            return
        # ramp from the previous command (at the last update, time x[12]) to the new one
        x = x.tolist()
        a = min(1.0, max(0.0, (context.get_time() - x[12]) / self.period))
        out.SetFromVector([p + a * (q - p) for q, p in zip(x[:6], x[6:12])])

    def _status(self, context):
        return context.get_discrete_state(self._s).get_value()

    def set_initial_position(self, context, q) -> None:
        """Start (or restart) at q (6,) rad with the stop cleared."""
        self.reset(context, q)

    def reset(self, context, q=None) -> None:
        """Clear a latched stop in ``context``; the command becomes ``q`` (default: held)."""
        if q is not None:
            q = np.asarray(q, float)
            context.SetDiscreteState(self._q, np.concatenate([q, q, [context.get_time()], q]))
        context.SetDiscreteState(self._s, [float(RunStatus.RUNNING), OK, np.nan, 0.0, 0.0, 0.0])
        context.SetDiscreteState(self._status_copy, [float(RunStatus.RUNNING)])

    def stop_reason(self, context) -> str:
        return STOP_NAMES[int(self._status(context)[1])]

    def _update(self, context, discrete_state):
        # One control step on lists of floats: a few dozen NumPy calls on 6-vectors cost more
        # than the IK itself at every period (issue 24); the arithmetic is the same.
        s = self._status(context)
        if s[0] != _RUNNING:
            return EventStatus.DidNothing()
        status = s.tolist()
        x = context.get_discrete_state(self._q).get_value().tolist()
        q_prev, t = x[:6], context.get_time()
        measured = self._measured.Eval(context).tolist() if self._measured.HasValue(context) else None
        reason, target = self._solve(self._pose.Eval(context), q_prev, measured, int(status[4]))
        status[4] += 1
        # set_value per group: one binding call instead of two (issue 24)
        if reason == OK:
            q = target if self.max_acceleration is None else self._limited(target, x)
            status[3] = max(status[3], max(abs(a - b) for a, b in zip(q, q_prev)))
            status[5] = max(status[5], max(abs(a - b) for a, b in zip(target, q)))
            discrete_state.set_value(self._q, q + q_prev + [t] + target)
        else:
            discrete_state.set_value(self._q, q_prev + q_prev + [t] + x[13:])
            status[:3] = (_HALTED, reason, t)
        discrete_state.set_value(self._s, status)
        discrete_state.set_value(self._status_copy, status[:1])
        return _SUCCEEDED

    def _limited(self, target, x):
        """The next command towards the IK solution ``target`` (6 floats, rad) within the acceleration
        bound; ``x`` the command state (:attr:`_q`'s 19 floats).

        Per joint: the velocity that reaches the target's path in one period
        (the target's own velocity plus the gap over the period), but closing
        the gap no faster than the bound can still brake from in whole periods
        (``v^2 / 2a + v h / 2 <= gap``), then the change from the last
        command's velocity clipped to ``a h``. Unbounded, this is the target
        itself; bounded, it overshoots by less than ``a h^2 / 2``.
        """
        h, a = self.period, self.max_acceleration
        out = []
        for j in range(6):
            q_prev, v_prev = x[j], (x[j] - x[6 + j]) / h
            v_target = (target[j] - x[13 + j]) / h
            gap = target[j] - q_prev - h * v_target
            g = abs(gap)
            closing = min(g / h, a * (math.sqrt(0.25 * h * h + 2.0 * g / a) - 0.5 * h))
            v = v_target + (1.0 if gap > 0 else -1.0 if gap < 0 else 0.0) * closing
            dv = min(max(v - v_prev, -a * h), a * h)
            out.append(q_prev + h * (v_prev + dv))
        return out

    def _solve(self, X_WT, q_prev, measured, count):
        """``(reason, q)``: the next command (6 floats), or why there is none (q_prev)."""
        if measured is not None and self.max_tracking_error_rad is not None:
            if max(abs(a - b) for a, b in zip(measured, q_prev)) > self.max_tracking_error_rad:
                return TRACKING, q_prev
        branches = self._kinematics.ik_rows(X_WT, self._frame)
        if len(branches) == 0:
            return NO_IK, q_prev
        ref = q_prev if measured is None else measured
        if self._reference is not None:
            ref = np.asarray(self._reference(X_WT, np.array(ref)), float).tolist()
        q = nearest_branch(branches, ref)  # each branch's 2 pi shift nearest ref, the nearest of them
        if max(abs(a - b) for a, b in zip(q, q_prev)) > self.max_step_rad:
            return JOINT_JUMP, q_prev
        if self._collision is not None and count % self._collision_every == 0 \
                and self._collision.in_collision(np.array(q)):
            return COLLISION, q_prev
        return OK, q
