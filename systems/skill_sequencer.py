"""The learned task's skill sequence as a Drake LeafSystem (thesis Sections 4.3.2, 6.4).

:class:`SkillSequencer` is the one source of truth of a closed-loop
reproduction: it holds each skill's temporal scale tau, goal, gripper
phases and coupling scene as parameters, and in its discrete state the
active skill, the time it started and the pose it started from. The CDMP
(:class:`~lfdia_drake.systems.skill_cdmp.SkillCdmpSystem`) and the coupling
read tau, goal, start pose and scene from its output ports; nothing else
stores them.

Switching (hand-over at near rest, Section 4.3.2): skill k hands over when
its phase has run out (the CDMP has taken ``round(tau_k / period)``
control steps in it, as the NumPy rollout does) and the CDMP has settled
(position within ``handover_tolerance_m`` of the goal, speed at most
``settle_speed_m_s``). A skill that a field brakes short of its goal
therefore runs on; when it has not settled ``timeout_s(tau_k)`` after its
start the sequencer hands over anyway and records the reason (code
:data:`TIMEOUT`) and the distance it was left from its goal, so the next
skill never starts far away without saying so (a skill listed in
``halt_on_timeout`` halts the sequence instead). A stop of the motion
generator (input ``motion_status`` = :data:`RunStatus.HALTED`) stops the
sequence (:data:`STOPPED`).

The decision is a pure function of the state and the inputs (the skill's
clock is the CDMP's: its phase and step count, input ``cdmp_clock``), so
the outputs at a switching instant already show the new skill and the
CDMP updated at the same instant starts it without a control period of
delay; and nothing is recomputed between control steps. The gripper
command follows the phase of the CDMP (thesis Section 6.3: gripper
actions are stored as phases).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.basis import ALPHA_S_DEFAULT
from lfdia_drake.common.values import check_positive
from lfdia_drake.common.errors import InputError
from lfdia_drake.systems.status import RunStatus

#: Per-skill end reasons recorded in the state.
PENDING, SETTLED, TIMEOUT, STOPPED = 0, 1, 2, 3
REASON_NAMES = {PENDING: "pending", SETTLED: "settled", TIMEOUT: "timeout", STOPPED: "stopped"}
#: Sequence status (output ``status``), as every control system's.
RUNNING, DONE, HALTED = RunStatus.RUNNING, RunStatus.DONE, RunStatus.HALTED
#: Tracked objects whose pose may come from an input port.
TRACKED_FRAMES = ("workpiece", "assembly_point")


@dataclass(frozen=True)
class SkillStep:
    """One skill as the sequencer runs it.

    ``tau_s`` (s) temporal scale; ``goal`` (p (3,) m, q (4,)) world goal
    used while no tracked pose of ``goal_frame`` is connected; ``X_FGoal``
    the goal in ``goal_frame`` (``workpiece``, ``assembly_point`` or
    ``world``); ``gripper`` ((action, phase), ...) with action ``close`` or
    ``open``; ``scene`` index of the coupling scene (-1: uncoupled).
    """

    name: str
    tau_s: float
    goal: tuple
    goal_frame: str = "world"
    X_FGoal: tuple | None = None
    gripper: tuple = ()
    scene: int = -1
    alpha_s: float = ALPHA_S_DEFAULT


@dataclass(frozen=True)
class SequencerSettings:
    """Hand-over and gripper settings.

    ``handover_tolerance_m`` (m) and ``settle_speed_m_s`` (m/s): settled;
    a skill that has not settled ``timeout_factor tau + timeout_min_s``
    (s) after its start times out. ``open_width_m`` and
    ``closed_width_m`` (m): gripper opening commanded open and closed.
    """

    handover_tolerance_m: float = 5e-3
    settle_speed_m_s: float = 0.01
    timeout_factor: float = 1.0
    timeout_min_s: float = 2.0
    open_width_m: float = 0.1
    closed_width_m: float = 0.075
    # indices of skills whose timeout halts the sequence instead of handing over (the live arm: a skill the
    # verified run completed that now cannot reach its goal, e.g. an obstacle on it, must not go on to the next)
    halt_on_timeout: tuple = ()

    def timeout_s(self, tau_s: float) -> float:
        return tau_s + self.timeout_factor * tau_s + self.timeout_min_s


@dataclass
class _Decision:
    k: int
    t_start: float
    grip: float
    status: float
    start: np.ndarray
    log: np.ndarray
    reason: int = PENDING
    dist: float = np.nan
    goal: np.ndarray | None = None  # outputs goal_pose and gripper_opening (m), formed once per decision
    opening: float = 0.0


class SkillSequencer(LeafSystem):
    """Runs :class:`SkillStep` s one after the other.

    Input ports (all optional)
        ``cdmp_pose`` (7: p, q of the CDMP; needed for hand-over),
        ``cdmp_velocity`` (6: v m/s, omega rad/s), ``cdmp_clock`` (3: the
        CDMP's skill index, phase and steps in the skill; needed for
        hand-over and gripper), ``motion_status`` (1: a
        :class:`RunStatus`; HALTED stops the sequence), ``workpiece_pose`` and ``assembly_point_pose``
        (7 each: tracked object poses; goals in that frame follow them).
    Output ports
        ``skill_index`` (1), ``tau`` (1, s), ``goal_pose`` (7),
        ``start_pose`` (7), ``gripper_opening`` (1, m), ``scene`` (1),
        ``status`` (1: a :class:`RunStatus`).
    Discrete state
        ``[k, t_start, gripper at skill start, status]``, the start pose
        (7) and per skill ``[t_start, t_end, reason, distance to goal at
        the end (m)]``; read it with :meth:`skill_log`.
    """

    def __init__(self, steps, *, start_pose, gripper_initial: float = 0.0, period: float = 0.002,
                 settings: SequencerSettings = SequencerSettings()):
        super().__init__()
        if not steps:
            raise InputError("SkillSequencer needs at least one skill")
        self._steps = list(steps)
        for i, s in enumerate(self._steps):
            check_positive(s.tau_s, name=f"steps[{i}].tau_s")
            if s.goal_frame in TRACKED_FRAMES and s.X_FGoal is None:
                raise InputError(f"steps[{i}] ('{s.name}'): goal_frame {s.goal_frame!r} needs X_FGoal")
        self.settings = settings
        self.period = check_positive(period, name="period")
        # per skill: the control steps after which its phase has run out and it times out (fixed)
        self._run_steps = [max(1, int(round(s.tau_s / self.period))) for s in self._steps]
        self._timeout_steps = [int(round(settings.timeout_s(s.tau_s) / self.period)) for s in self._steps]
        n = self.n = len(self._steps)
        self._goals = np.array([np.concatenate([s.goal[0], rot.normalize(s.goal[1])]) for s in self._steps])
        p0, q0 = start_pose
        init = np.concatenate([[0.0, 0.0, float(gripper_initial >= 0.5), float(RUNNING)], p0, rot.normalize(q0),
                               np.zeros(4 * n)])
        self._xd = self.DeclareDiscreteState(BasicVector(init))
        self._in = {name: self.DeclareVectorInputPort(name, size) for name, size in (
            ("cdmp_pose", 7), ("cdmp_velocity", 6), ("cdmp_clock", 3), ("motion_status", 1),
            *((f"{frame}_pose", 7) for frame in TRACKED_FRAMES))}
        decision = self.DeclareCacheEntry(
            "decision", ValueProducer(allocate=lambda: AbstractValue.Make(None),
                                      calc=lambda ctx, out: out.set_value(self._decide(ctx))),
            prerequisites_of_calc={self.all_state_ticket(), self.all_input_ports_ticket()})
        self._decision = lambda ctx: decision.Eval(ctx)
        for name, size, calc in (("skill_index", 1, self._calc_index), ("tau", 1, self._calc_tau),
                                 ("goal_pose", 7, self._calc_goal), ("start_pose", 7, self._calc_start),
                                 ("gripper_opening", 1, self._calc_gripper), ("scene", 1, self._calc_scene),
                                 ("status", 1, self._calc_status)):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc={decision.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    steps = property(lambda self: list(self._steps))

    # -- the decision -------------------------------------------------------------
    def _input(self, name, context):
        port = self._in[name]
        return port.Eval(context) if port.HasValue(context) else None

    def goal_of(self, k: int, context) -> np.ndarray:
        """World goal (7) of skill k in ``context`` (tracked object or fixed)."""
        step = self._steps[k]
        if step.goal_frame in TRACKED_FRAMES:
            tracked = self._input(f"{step.goal_frame}_pose", context)
            if tracked is not None:
                p_WF, q_WF = tracked[:3], rot.normalize(tracked[3:])
                p = p_WF + rot.to_rotation_matrix(q_WF) @ step.X_FGoal[0]
                q = rot.multiply(q_WF, step.X_FGoal[1])
                return np.concatenate([p, q / np.linalg.norm(q)])
        return self._goals[k]

    @staticmethod
    def _clock(clock, k):
        """(phase, steps) of skill k from the CDMP's clock (input ``cdmp_clock``, or None): (1, 0)
        until the CDMP runs it."""
        if clock is None or int(round(clock[0])) != k:
            return 1.0, 0
        return float(clock[1]), int(round(clock[2]))

    def _decide(self, context) -> _Decision:
        """The state after this control instant (``log`` entries get their times in the update) and
        the outputs that need more than it (the goal, the gripper opening), formed once for all
        the ports reading them."""
        clock = self._input("cdmp_clock", context)  # read once for the hand-over and the gripper
        d = self._next_state(context, clock)
        d.goal = self.goal_of(d.k, context)
        grip = d.grip if d.status != RUNNING else self._gripper_after(d.k, d.grip, self._clock(clock, d.k)[0])
        cfg = self.settings
        d.opening = cfg.closed_width_m if grip >= 0.5 else cfg.open_width_m
        return d

    def _next_state(self, context, clock) -> _Decision:
        """The state after this control instant (see :meth:`_decide`); ``clock`` the ``cdmp_clock`` input."""
        x = context.get_discrete_state(self._xd).get_value()
        d = _Decision(int(x[0]), float(x[1]), float(x[2]), float(x[3]), x[4:11], x[11:])
        d.reason = PENDING
        if d.status != RUNNING:
            return d
        k, step, cfg = d.k, self._steps[d.k], self.settings
        motion = self._input("motion_status", context)
        if motion is not None and int(round(motion[0])) == HALTED:
            d.reason, d.dist, d.status = STOPPED, np.nan, HALTED
            return d
        _, steps = self._clock(clock, k)
        # the phase has run out after the NumPy rollout's max(1, round(tau / dt)) steps
        ran_out = steps >= self._run_steps[k]
        timed_out = steps >= self._timeout_steps[k]
        if not (ran_out or timed_out):
            return d
        pose = self._input("cdmp_pose", context)  # read only when a hand-over is possible
        if pose is None:
            return d
        dp = pose[:3] - self.goal_of(k, context)[:3]
        dist = float(np.sqrt(dp @ dp))
        v = self._input("cdmp_velocity", context)
        speed = 0.0 if v is None else float(np.sqrt(v[:3] @ v[:3]))
        if ran_out and dist <= cfg.handover_tolerance_m and speed <= cfg.settle_speed_m_s:
            d.reason = SETTLED
        elif timed_out:
            d.reason = TIMEOUT
            if k in cfg.halt_on_timeout:
                d.dist, d.status = dist, HALTED
                return d
        else:
            return d
        d.dist, d.grip = dist, self._gripper_after(k, d.grip, 0.0)
        if k == self.n - 1:
            d.status = DONE
        else:
            d.k = k + 1
            d.start = np.concatenate([pose[:3], pose[3:] / np.sqrt(pose[3:] @ pose[3:])])
        return d

    def _gripper_after(self, k, grip, s) -> float:
        """Gripper state (0 open, 1 closed) in skill k at phase s."""
        for action, phase in self._steps[k].gripper:
            if s <= phase:
                grip = 1.0 if action == "close" else 0.0
        return grip


    # -- outputs ------------------------------------------------------------------
    def _calc_index(self, context, out):
        out.SetAtIndex(0, self._decision(context).k)

    def _calc_tau(self, context, out):
        out.SetAtIndex(0, self._steps[self._decision(context).k].tau_s)

    def _calc_goal(self, context, out):
        out.SetFromVector(self._decision(context).goal)

    def _calc_start(self, context, out):
        out.SetFromVector(self._decision(context).start)

    def _calc_gripper(self, context, out):
        out.SetAtIndex(0, self._decision(context).opening)

    def _calc_scene(self, context, out):
        out.SetAtIndex(0, self._steps[self._decision(context).k].scene)

    def _calc_status(self, context, out):
        out.SetAtIndex(0, self._decision(context).status)

    def _update(self, context, discrete_state):
        d = self._decision(context)
        if d.reason == PENDING:
            return
        t, k_old, log = context.get_time(), int(context.get_discrete_state(self._xd).get_value()[0]), d.log.copy()
        log[4 * k_old + 1: 4 * k_old + 4] = (t, d.reason, d.dist)
        t_start = d.t_start
        if d.k != k_old:
            t_start = log[4 * d.k] = t
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            np.concatenate([[d.k, t_start, d.grip, d.status], d.start, log]))

    # -- reading the state ----------------------------------------------------------
    def status(self, context) -> RunStatus:
        return RunStatus(int(context.get_discrete_state(self._xd).get_value()[3]))

    def skill_log(self, context) -> list:
        """Per skill: dict ``name``, ``t_start_s``, ``t_end_s`` (None while
        running), ``reason`` (see :data:`REASON_NAMES`), ``end_distance_m``."""
        x = context.get_discrete_state(self._xd).get_value()
        k_now, log = int(x[0]), x[11:].reshape(self.n, 4)
        out = []
        for k, (t0, t1, reason, dist) in enumerate(log):
            started = k <= k_now
            out.append({"name": self._steps[k].name, "t_start_s": float(t0) if started else None,
                        "t_end_s": float(t1) if reason != PENDING else None,
                        "reason": REASON_NAMES[int(reason)],
                        "end_distance_m": None if reason in (PENDING, STOPPED) else float(dist)})
        return out
