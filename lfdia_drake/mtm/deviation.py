"""Each reproduced skill against its demonstration: largest deviation and its
direction relative to the object the skill concerns (issue 13).

A skill's *reference object* is the one its motion approaches or leaves:

* ``reach``, ``grasp``: the workpiece, at its pose before the grasp;
* ``move``, ``position``, ``release``: the assembly point the part goes to;
* a skill after a release (the final ``reach``, a ``generic`` one): the
  released part, at its pose after the release (``workpiece_final``).

At reproduction the objects are where the relocation put them; the released
part keeps its demonstrated pose relative to the assembly point it was
placed into (Section 4.3.3). Skills are compared at equal phase (``t_dem =
t_rep tau_dem / tau_rep``, so a slowed-down collaborative skill is compared
with the same moment of its demonstration), with both paths expressed in
their reference object's frame (world frame without one). In industrial
mode without relocation this is the plain world-frame deviation at the same
time into the skill.

The direction is the signed component of the deviation along the unit
vector from the object to the demonstrated end-effector at that instant:
negative means the reproduction is nearer the object than demonstrated.
Skills after a release also get the *approach* to the released part: the
largest decrease of the reproduced TCP's distance to it below its running
maximum (0 for a retreat that never comes back), flagged above
:data:`APPROACH_TOLERANCE_M`.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.mtm.task import ASSEMBLY, WORKPIECE, Relocation, compose, inverse

RELEASED = "workpiece_final"
#: Approach to the released part (m) above which a skill after a release is
#: flagged: twice the 0.5 mm tracking noise of the shipped demonstrations.
APPROACH_TOLERANCE_M = 1e-3
_OBJECT_OF_ROLE = {"reach": WORKPIECE, "grasp": WORKPIECE, "move": ASSEMBLY, "position": ASSEMBLY,
                   "release": ASSEMBLY}


def reference_objects(task, relocation=None) -> list:
    """Per skill ``(name, X_WO at demonstration, X_WO at reproduction)`` or None.

    Poses as ``(p (3,) m, q (4,) wxyz)``; see the module docstring for the choice.
    """
    released = False
    out = []
    for skill in task.skills:
        name = RELEASED if released else _OBJECT_OF_ROLE.get(skill.role)
        released = released or any(g.action == "open" for g in skill.gripper)
        if name is None or name not in task.objects:
            out.append(None)
            continue
        out.append((name, task.objects[name], _reproduced_pose(task, name, relocation)))
    return out


def _reproduced_pose(task, name, relocation):
    relocation = relocation or Relocation()
    if name != RELEASED:
        return task.frame_pose(name, relocation)
    if relocation.assembly_point is None:
        return task.objects[RELEASED]
    # the part keeps its pose in the assembly point it was placed into
    X_WA = task.frame_pose(ASSEMBLY, relocation)
    return compose(X_WA, compose(inverse(task.objects[ASSEMBLY]), task.objects[RELEASED]))


def skill_deviation(t_rep, p_rep, tau_rep: float, t_dem, p_dem, tau_dem: float, X_WO_dem=None,
                    X_WO_rep=None) -> dict:
    """Largest deviation of one reproduced skill from its demonstration.

    Parameters
    ----------
    t_rep : (m,) s into the reproduced skill; p_rep : (m, 3) m, its TCP positions.
    tau_rep, tau_dem : float, s. Reproduced and demonstrated temporal scales.
    t_dem : (n,) s into the demonstrated skill, increasing; p_dem : (n, 3) m.
    X_WO_dem, X_WO_rep : poses of the reference object at demonstration and
        at reproduction, or None (world frame, no direction).

    Returns
    -------
    dict
        ``max_m``; ``t_s`` (into the reproduced skill); ``vector_m`` (3,),
        reproduced minus demonstrated, in the world frame (through the
        reproduced object's rotation); ``along_object_direction_m`` (signed,
        negative = nearer the object) or None; ``distance_to_object_m``, the
        demonstrated distance at that instant, or None.
    """
    t_rep, p_rep = np.asarray(t_rep, float), np.asarray(p_rep, float)
    t_dem, p_dem = np.asarray(t_dem, float), np.asarray(p_dem, float)
    t_d = t_rep * (tau_dem / tau_rep)
    keep = t_d <= t_dem[-1] + 1e-9
    t_rep, p_rep, t_d = t_rep[keep], p_rep[keep], t_d[keep]
    p_d = np.column_stack([np.interp(t_d, t_dem, p_dem[:, j]) for j in range(3)])
    if X_WO_dem is None:
        e_frame, a_rep, a_dem, R = p_rep - p_d, None, None, np.eye(3)
    else:
        R = rot.to_rotation_matrix(X_WO_rep[1])
        a_rep = (p_rep - X_WO_rep[0]) @ R  # rows R^T (p - o): positions in the object frame
        a_dem = (p_d - X_WO_dem[0]) @ rot.to_rotation_matrix(X_WO_dem[1])
        e_frame = a_rep - a_dem
    d = np.linalg.norm(e_frame, axis=1)
    k = int(np.argmax(d))
    out = {"max_m": float(d[k]), "t_s": float(t_rep[k]), "vector_m": R @ e_frame[k],
           "along_object_direction_m": None, "distance_to_object_m": None}
    if a_dem is not None:
        r = float(np.linalg.norm(a_dem[k]))
        out["distance_to_object_m"] = r
        out["along_object_direction_m"] = float(e_frame[k] @ a_dem[k] / r) if r > 0 else 0.0
    return out


def approach(p, p_object) -> float:
    """Largest decrease (m) of ``|p - p_object|`` below its running maximum; p (m, 3)."""
    d = np.linalg.norm(np.asarray(p, float) - np.asarray(p_object, float), axis=1)
    return float(np.max(np.maximum.accumulate(d) - d))


def task_deviations(task, run, demo, *, relocation=None) -> list:
    """Per skill of ``run`` (a TaskRollout) the ``deviation`` record of the report.

    ``demo``: the demonstration the task was learned from (file clock); None
    gives None for every skill, as does a skill the demonstration does not
    cover (fewer than 2 samples in its interval) or that was not reproduced. Each record is :func:`skill_deviation`'s
    dict plus ``reference_object`` (name or None) and, for skills after a
    release, ``approach_to_released_object_m`` and
    ``moves_towards_released_object`` (approach above
    :data:`APPROACH_TOLERANCE_M`); both None otherwise.
    """
    if demo is None:
        return [None] * len(run.skills)
    refs = reference_objects(task, relocation)
    out = []
    for k, (skill, sr) in enumerate(zip(task.skills, run.skills)):
        mine = run.skill_index == k
        t_rep, p_rep = run.t[mine] - sr.t_start_s, run.positions[mine]
        inside = (demo.t >= skill.t_start_s) & (demo.t <= skill.t_end_s)
        if inside.sum() < 2 or not mine.any():
            out.append(None)
            continue
        ref = refs[k]
        rec = skill_deviation(t_rep, p_rep, sr.tau_s, demo.t[inside] - skill.t_start_s,
                              demo.device.positions[inside], sr.tau_demonstration_s,
                              *((ref[1], ref[2]) if ref else (None, None)))
        rec["reference_object"] = ref[0] if ref else None
        rec["approach_to_released_object_m"] = rec["moves_towards_released_object"] = None
        if ref and ref[0] == RELEASED:
            a = approach(p_rep, ref[2][0])
            rec["approach_to_released_object_m"] = a
            rec["moves_towards_released_object"] = bool(a > APPROACH_TOLERANCE_M)
        out.append(rec)
    return out
