"""Reproduce a :class:`~lfdia_drake.mtm.task.LearnedTask`: modes, relocation, sequencing.

:func:`reproduce` rolls the skills out one after the other; each starts at
the pose where the previous one ended (hand-over at near rest, Section
4.3.2), with its goal relocated (:meth:`LearnedTask.goals`). The temporal
scale ``tau_rep`` of each skill comes from the reproduction mode (Section
6.4, NOTES erratum 5):

* ``"testing"``: ``4 tau_dem`` (four times slower than demonstrated);
* ``"industrial"``: ``tau_dem`` (the demonstrated speed);
* ``"collaborative"``: the peak TCP speed, coupling deviations included,
  scaled to the skill's cap (0.25 m/s reach and move, 0.10 m/s grasp,
  position, release): see :func:`collaborative_tau`;
* ``"parameters"``: the parameter set's own ``tau_factor`` (Table 4.4);
* custom: ``taus`` (s), one per skill.

Gripper actions are stored as phases, so under ``tau_rep`` an action at
phase ``s_a`` happens ``-ln(s_a) tau_rep / alpha_s`` after the skill starts.

Force-aware positioning hook (off by default): with ``wrench`` given, the
positioning skill gets an admittance coupling, ``c_vel = tau A w`` for the
measured contact wrench ``w`` (see :func:`force_coupling`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError, LfdiaWarning
from lfdia_drake.common.values import MAX_DURATION_S
from lfdia_drake.mtm.skills import REPRODUCTION_MODES, nominal_tau, parameter_set
from lfdia_drake.mtm.task import LearnedTask, Relocation

MAX_TAU_ITERATIONS = 12
MAX_SLOWDOWN = 20.0    # collaborative: tau_rep never above 20 tau_dem
SPEED_RTOL = 0.01      # collaborative: accept a peak within 1 % below the cap
STILL_SPEED_M_S = 1e-3  # a skill whose peak speed is below this keeps tau_dem in collaborative mode


@dataclass(frozen=True)
class ForceHook:
    """Admittance gains of the force-aware positioning hook.

    ``translation_m_per_s_per_n``: velocity yielded per newton of contact
    force, m/s/N; ``rotation_rad_per_s_per_nm``: angular velocity per N m,
    rad/s/(N m); ``skills``: skill names it acts in.
    """

    translation_m_per_s_per_n: float = 0.002
    rotation_rad_per_s_per_nm: float = 0.02
    skills: tuple = ("position",)


def force_coupling(wrench, hook: ForceHook = ForceHook(), t_offset: float = 0.0):
    """Coupling ``state -> (c_acc, c_vel)`` yielding to a measured contact wrench.

    ``wrench(t_s, p (3,), q (4,)) -> (6,)``: force (N) and torque (N m) on
    the TCP in the world frame, ``t_s`` on the reproduction clock
    (``t_offset`` + time into the skill). The TCP then moves with the extra
    velocity ``v = A_t f`` and angular velocity ``w = A_r torque``; in the
    DMP's error coordinates ``c_vel = tau [v, -J_l(-e_q)^-1 w]`` (eq. 5.26's
    velocity coupling). With a constant force the translational steady
    state is offset by ``D tau A_t f / K`` from the goal.
    """
    def coupling(state):
        w = np.asarray(wrench(t_offset + state.t, state.p, state.q), float).reshape(6)
        v = hook.translation_m_per_s_per_n * w[:3]
        omega = hook.rotation_rad_per_s_per_nm * w[3:]
        de_q = -np.linalg.solve(rot.left_jacobian(-state.e_q), omega)
        return np.zeros(6), state.tau * np.concatenate([v, de_q])

    return coupling


@dataclass
class SkillRun:
    """One reproduced skill: its rollout and summary (times on the reproduction clock, s)."""

    name: str
    role: str
    tau_s: float
    tau_demonstration_s: float
    t_start_s: float
    t_end_s: float
    start: tuple
    goal: tuple
    rollout: object
    peak_speed_m_s: float
    speed_cap_m_s: float | None
    gripper: list = field(default_factory=list)  # [(action, t_s)]
    tau_iterations: int = 1

    @property
    def goal_position_error_m(self) -> float:
        return float(np.linalg.norm(self.rollout.positions[-1] - self.goal[0]))

    @property
    def goal_orientation_error_deg(self) -> float:
        return float(np.degrees(rot.angle_between(self.rollout.quaternions[-1], self.goal[1])))


@dataclass
class TaskRollout:
    """The reproduced task sampled every ``dt``.

    ``t`` (n,) s; ``positions`` (n, 3) m; ``quaternions`` (n, 4);
    ``velocities`` (n, 3) m/s; ``angular_velocities`` (n, 3) rad/s;
    ``skill_index`` (n,) int; ``gripper`` (n,) in {0, 1}; ``skills``
    list of SkillRun; ``mode`` str.
    """

    t: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray
    skill_index: np.ndarray
    gripper: np.ndarray
    skills: list
    mode: str

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def peak_speed(r) -> float:
    """Largest TCP speed (m/s) of a rollout, coupling velocity included."""
    return float(np.linalg.norm(r.velocities, axis=1).max())


def collaborative_tau(dmp, cap_m_s: float, *, dt: float, coupling=None, method: str = "rk4",
                      allow_speedup: bool = False, **poses) -> tuple:
    """``(tau, rollout, iterations)`` with the rollout's peak TCP speed at ``cap_m_s`` (m/s).

    Without coupling the speed scales exactly as ``1/tau``, so one rollout
    at ``tau_dem`` gives ``tau = tau_dem v_peak / cap`` and a second
    verifies it. With coupling the scaling is not exact: ``tau`` is updated
    by the same rule until the peak is within ``SPEED_RTOL`` below the cap
    (at most ``MAX_TAU_ITERATIONS`` rollouts, ``tau <= MAX_SLOWDOWN tau_dem``);
    when slowing down no longer lowers the peak (a coupling velocity that
    does not scale with ``tau``) or the cap cannot be met, a warning says so.
    ``allow_speedup=False`` (default) never makes a skill faster than
    demonstrated: NOTES erratum 5 reads the collaborative speeds as caps.
    ``True`` also scales slower skills up to their cap (the thesis' "scales
    the reproduction speed to a maximum speed").
    ``poses``: ``p_start``, ``q_start``, ``p_goal``, ``q_goal``.
    """
    tau = dmp.tau
    r = dmp.rollout(dt=dt, tau=tau, coupling=coupling, method=method, **poses)
    v = peak_speed(r)
    if v < STILL_SPEED_M_S:
        return tau, r, 1
    rollouts = 1
    for _ in range(1, MAX_TAU_ITERATIONS):
        if v <= cap_m_s and (v >= (1 - SPEED_RTOL) * cap_m_s or (not allow_speedup and tau <= dmp.tau)):
            return tau, r, rollouts
        # aim 0.2 % below the cap so that sampling differences do not overshoot it
        new_tau = min(tau * v / cap_m_s * (1 + 0.2 * SPEED_RTOL), MAX_SLOWDOWN * dmp.tau)
        if not allow_speedup:
            new_tau = max(new_tau, dmp.tau)
        if new_tau == tau:
            break
        r_new = dmp.rollout(dt=dt, tau=new_tau, coupling=coupling, method=method, **poses)
        v_new, rollouts = peak_speed(r_new), rollouts + 1
        if new_tau > tau and v_new > v * (1 - 0.5 * (1 - tau / new_tau)):
            tau, r, v = new_tau, r_new, v_new  # slowing down barely helps: the coupling sets the speed
            break
        tau, r, v = new_tau, r_new, v_new
    if v > cap_m_s:
        warnings.warn(f"collaborative mode: peak speed {v:.4f} m/s still above the cap {cap_m_s:g} m/s "
                      f"(tau {tau:.3f} s = {tau / dmp.tau:.2f} tau_dem); the coupling adds speed that "
                      "temporal scaling cannot remove", LfdiaWarning, stacklevel=2)
    return tau, r, rollouts


def _check_taus(taus, n):
    taus = np.asarray(taus, float)
    if taus.shape != (n,) or not np.all(np.isfinite(taus)) or np.any(taus <= 0) or np.any(taus > MAX_DURATION_S):
        raise InputError(f"taus must be {n} positive durations up to {MAX_DURATION_S:g} s (MAX_DURATION_S), "
                         f"one per skill; got {taus.tolist()!r}")
    return taus


def reproduce(task: LearnedTask, *, mode: str = "industrial", taus=None, relocation: Relocation = Relocation(),
              dt: float = 0.01, method: str = "rk4", wrench=None, force_hook: ForceHook = ForceHook(),
              couplings=None, allow_speedup: bool = False, handover_tolerance_m: float = 5e-3) -> TaskRollout:
    """Reproduce ``task``; see the module docstring.

    Parameters
    ----------
    mode : {"testing", "collaborative", "industrial", "parameters"}
        Ignored when ``taus`` is given.
    taus : sequence of float, optional
        Custom ``tau_rep`` per skill, s.
    relocation : Relocation
    dt : float
        Output and integration step, s.
    wrench : callable, optional
        Measured contact wrench for the force-aware positioning hook.
    couplings : dict, optional
        Extra couplings ``{skill index: coupling}`` (e.g. collision avoidance).
    handover_tolerance_m : float
        A coupled skill that ends farther than this from its goal (m) hands
        the next skill a start it did not expect (a field braked it in
        front of an obstacle): a warning names the skill and the distance.
    """
    if taus is None and mode not in (*REPRODUCTION_MODES, "parameters"):
        raise InputError(f"mode must be one of {(*REPRODUCTION_MODES, 'parameters')}; got {mode!r}")
    custom = None if taus is None else _check_taus(taus, len(task.skills))
    params = parameter_set(task.parameters)
    goals = task.goals(relocation)
    p, q = task.start_pose(relocation)
    runs, t0 = [], 0.0
    for k, (skill, goal) in enumerate(zip(task.skills, goals)):
        coupling = _coupling(k, skill, couplings, wrench, force_hook, t0)
        poses = {"p_start": p, "q_start": q, "p_goal": goal[0], "q_goal": goal[1]}
        cap, iterations = params[skill.role].speed_cap_m_s, 1
        if custom is not None:
            tau = float(custom[k])
        elif mode == "collaborative":
            tau, r, iterations = collaborative_tau(skill.dmp, cap, dt=dt, coupling=coupling, method=method,
                                                   allow_speedup=allow_speedup, **poses)
        else:
            tau = nominal_tau(mode, skill.dmp.tau, params[skill.role])
        if custom is not None or mode != "collaborative":
            r = skill.dmp.rollout(dt=dt, tau=tau, coupling=coupling, method=method, **poses)
        if coupling is not None:
            _check_handover(k, skill, r, goal, handover_tolerance_m)
        grip = [(g.action, t0 + g.time_into_skill(tau, skill.dmp.alpha_s)) for g in skill.gripper]
        runs.append(SkillRun(skill.name, skill.role, tau, skill.dmp.tau, t0, t0 + float(r.t[-1]), (p, q), goal, r,
                             peak_speed(r), cap if mode == "collaborative" and custom is None else None, grip,
                             iterations))
        t0 += float(r.t[-1])
        p, q = r.positions[-1].copy(), rot.normalize(r.quaternions[-1])
    return _concatenate(task, runs, "custom" if custom is not None else mode)


def _check_handover(k, skill, r, goal, tolerance) -> None:
    miss = float(np.linalg.norm(r.positions[-1] - goal[0]))
    if miss > tolerance:
        warnings.warn(f"skill {k} '{skill.name}' ends {miss:.3f} m from its goal (> handover_tolerance_m = "
                      f"{tolerance:g} m): its coupling held it back, and the next skill starts there",
                      LfdiaWarning, stacklevel=3)


def _coupling(k, skill, couplings, wrench, hook, t0):
    parts = []
    if couplings and k in couplings:
        parts.append(couplings[k])
    if wrench is not None and skill.name in hook.skills:
        parts.append(force_coupling(wrench, hook, t0))
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]

    def combined(state):
        out = [c(state) for c in parts]
        return sum(np.asarray(a, float) for a, _ in out), sum(np.asarray(v, float) for _, v in out)

    return combined


def _concatenate(task, runs, mode) -> TaskRollout:
    pieces = {"t": [], "positions": [], "quaternions": [], "velocities": [], "angular_velocities": [], "skill": []}
    for k, run in enumerate(runs):
        r, first = run.rollout, (0 if k == 0 else 1)  # later skills drop their first sample (= previous last)
        pieces["t"].append(run.t_start_s + r.t[first:])
        for name in ("positions", "quaternions", "velocities", "angular_velocities"):
            pieces[name].append(getattr(r, name)[first:])
        pieces["skill"].append(np.full(len(r.t) - first, k))
    t = np.concatenate(pieces["t"])
    gripper = np.full(len(t), float(task.gripper_initial >= 0.5))
    events = sorted((ts, action) for run in runs for action, ts in run.gripper)
    for ts, action in events:
        gripper[t >= ts - 1e-9] = 1.0 if action == "close" else 0.0
    return TaskRollout(t=t, positions=np.vstack(pieces["positions"]),
                       quaternions=rot.make_continuous(np.vstack(pieces["quaternions"])),
                       velocities=np.vstack(pieces["velocities"]),
                       angular_velocities=np.vstack(pieces["angular_velocities"]),
                       skill_index=np.concatenate(pieces["skill"]), gripper=gripper, skills=runs, mode=mode)
