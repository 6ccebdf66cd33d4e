"""Can the UR5e do what a reproduced task asks? Checks before anything is written.

A relocated task can ask for the impossible (a workpiece 7 m away, a goal
under the bench) and still roll out as a smooth Cartesian trajectory. These
checks run on the reproduction and the scenario's robot:

* every skill goal has a closed-form IK solution for the tool's TCP and lies
  above the bench top;
* peak TCP speeds keep to the mode's caps (collaborative: the caps of
  Section 6.4; every mode: the UR5e's typical TCP speed), and the joint
  speeds along the whole path (closed-form IK, branch-continuous) keep to
  the UR5e's joint limits;
* every skill ends within the hand-over tolerance of its goal.

Each failure is a dict naming the skill, the goal pose and the reason.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import KinematicsError
from lfdia_drake.robot.kinematics import JOINT_VELOCITY_LIMIT

#: The UR5e's typical TCP speed (m/s, datasheet); industrial mode must keep to it.
UR5E_TCP_SPEED_LIMIT_M_S = 1.0
#: Bench top height in the world frame of the pick-and-place scenarios (m).
BENCH_TOP_Z_M = 0.0
#: A skill must end this close to its goal (m), as ``reproduce``'s hand-over tolerance.
HANDOVER_TOLERANCE_M = 0.005


def _failure(skill, k, goal, check, reason) -> dict:
    return {"skill": skill.name, "index": k, "check": check, "reason": reason,
            "goal_p_m": [round(float(v), 4) for v in goal[0]],
            "goal_q_wxyz": [round(float(v), 4) for v in goal[1]]}


def check_reproduction(run, kinematics, *, bench_top_z: float = BENCH_TOP_Z_M,
                       handover_tolerance_m: float = HANDOVER_TOLERANCE_M, frame: str = "tcp") -> list:
    """Failed checks of a :class:`~lfdia_drake.mtm.reproduction.TaskRollout` (empty list: all passed).

    ``kinematics``: the scenario robot's :class:`~lfdia_drake.robot.kinematics.RobotKinematics`;
    the reproduction's poses are of tool frame ``frame``.
    """
    failures = []
    for k, s in enumerate(run.skills):
        p, q = s.goal
        if p[2] < bench_top_z - 1e-3:
            failures.append(_failure(s, k, s.goal, "above_bench",
                                     f"goal z = {p[2]:.3f} m is below the bench top (z = {bench_top_z:g} m)"))
        if len(kinematics.ik(rot.to_rigid_transform(p, q), frame)) == 0:
            dist = float(np.linalg.norm(p))
            failures.append(_failure(s, k, s.goal, "reachable",
                                     f"out of the UR5e's reach: no IK solution ({dist:.2f} m from the world origin)"))
        cap = min(UR5E_TCP_SPEED_LIMIT_M_S, s.speed_cap_m_s or np.inf)
        if s.peak_speed_m_s > cap * 1.001:
            failures.append(_failure(s, k, s.goal, "tcp_speed",
                                     f"peak TCP speed {s.peak_speed_m_s:.3f} m/s exceeds {cap:.3f} m/s "
                                     f"({'mode cap' if cap == s.speed_cap_m_s else 'UR5e TCP speed'})"))
        if s.goal_position_error_m > handover_tolerance_m:
            failures.append(_failure(s, k, s.goal, "goal_reached",
                                     f"ends {s.goal_position_error_m * 1e3:.1f} mm from its goal "
                                     f"(hand-over tolerance {handover_tolerance_m * 1e3:.1f} mm)"))
    if not any(f["check"] == "reachable" for f in failures):
        failures += _joint_speed_failures(run, kinematics, frame)
    return failures


def _joint_speed_failures(run, kinematics, frame) -> list:
    from lfdia_drake.robot.motion import poses_to_joint_trajectory

    poses = [rot.to_rigid_transform(p, q) for p, q in zip(run.positions, run.quaternions)]
    start = kinematics.ik(poses[0], frame)
    if len(start) == 0:
        return []
    try:
        traj = poses_to_joint_trajectory(kinematics, run.t, poses, q_start=start[0], frame=frame)
    except KinematicsError as exc:
        k = 0
        s = run.skills[k]
        return [_failure(s, k, s.goal, "reachable", f"path leaves the UR5e's reach: {exc}")]
    ratio = np.max(np.abs(traj.q_dot) / JOINT_VELOCITY_LIMIT, axis=1)
    if ratio.max() <= 1.0:
        return []
    i = int(np.argmax(ratio))
    k = int(run.skill_index[i])
    s = run.skills[k]
    j = int(np.argmax(np.abs(traj.q_dot[i]) / JOINT_VELOCITY_LIMIT))
    return [_failure(s, k, s.goal, "joint_speed",
                     f"joint {j + 1} moves at {abs(traj.q_dot[i, j]):.2f} rad/s at t = {run.t[i]:.2f} s, "
                     f"above the UR5e's {JOINT_VELOCITY_LIMIT[j]:.2f} rad/s")]
