"""An MTM-1 analysis of a learned task, with suggestions that save time (thesis 7.2.3).

Per skill: its MTM-1 elements and classes (distance in inches, case), TMU
and seconds (Appendix C, :mod:`lfdia_drake.mtm.times`) beside the
demonstrated duration and the durations the robot reproduces it with in
industrial mode (``tau_rep = tau_dem``) and with the parameter set's own
time factor. Suggestions, each with its estimated saving:

- **placement**: where the workpiece and the assembly point could stand so
  that the reach to the workpiece and the move to the jig fall into shorter
  MTM-1 classes. Candidates lie on a grid around the demonstrated places,
  at the same height; a caller-supplied ``feasible(object, shift_W)`` keeps
  only those inside the robot's region R* and clear of the scene. A skill's new
  path length is its demonstrated path scaled by its new chord over its old
  one (the demonstration's detours kept in proportion).
- **wait**: time between skills, and before the first and after the last,
  in which the demonstrator's hand was still: the robot need not wait.
- **faster**: skills the demonstrator performed much slower than MTM-1's
  standard time that the robot may run faster in industrial mode: the
  gross motions (reach, move, the final reach), never grasp, position or
  release, whose duration is set by the accuracy they need; the saving is
  the demonstrated time above ``speedup_floor`` times the MTM-1 time.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.mtm.skills import nominal_tau, parameter_set
from lfdia_drake.mtm.task import ASSEMBLY, WORKPIECE, LearnedTask
from lfdia_drake.mtm.times import skill_mtm, tmu_to_s

#: Roles whose time is gross motion, which a robot may speed up; the others need their accuracy.
GROSS_MOTIONS = ("reach", "move", "reach_final")
MIN_SAVING_S = 0.05


def _skill_row(skill, params) -> dict:
    demo = skill.demonstrated
    mtm = skill_mtm(skill.role, demo["path_m"], demo.get("turn_deg", 0.0))
    return {
        "skill": skill.name, "role": skill.role,
        "elements": mtm["elements"], "tmu": mtm["tmu"], "mtm_s": mtm["seconds"],
        "path_m": demo["path_m"], "turn_deg": demo.get("turn_deg", 0.0),
        "demonstrated_s": demo["duration_s"],
        "reproduced_s": {"industrial": nominal_tau("industrial", skill.tau_demonstration_s, params[skill.role]),
                         "parameters": nominal_tau("parameters", skill.tau_demonstration_s, params[skill.role])},
        "demonstrated_over_mtm": demo["duration_s"] / mtm["seconds"] if mtm["seconds"] > 0 else None,
    }


def _chord(skill) -> float:
    return float(np.linalg.norm(np.asarray(skill.X_WGoal[0]) - np.asarray(skill.X_WStart[0])))


def _moved_tmu(task, rows, shift: dict) -> float:
    """Total TMU of the skills when objects are shifted by ``shift[name]`` (3,) m."""
    total = 0.0
    for skill, row in zip(task.skills, rows):
        start_shift = _shift_of(task, skill, shift)
        goal_shift = shift.get(skill.goal_frame, np.zeros(3))
        if not np.any(start_shift) and not np.any(goal_shift):
            total += row["tmu"]
            continue
        old = _chord(skill)
        new = float(np.linalg.norm(np.asarray(skill.X_WGoal[0]) + goal_shift - np.asarray(skill.X_WStart[0])
                                   - start_shift))
        path = row["path_m"] * (new / old if old > 1e-6 else 1.0)
        total += skill_mtm(skill.role, path, row["turn_deg"])["tmu"]
    return total


def _shift_of(task, skill, shift: dict) -> np.ndarray:
    """How far the start of ``skill`` moves: with the goal frame of the skill before it."""
    k = task.skills.index(skill)
    if k == 0:
        return np.zeros(3)
    return shift.get(task.skills[k - 1].goal_frame, np.zeros(3))


def placement_suggestions(task: LearnedTask, rows: list, *, feasible=None, radius_m: float = 0.3,
                          step_m: float = 0.05, separation_m: float = 0.15) -> list:
    """Best grid placement of each relocatable object (the other kept), and of both together.

    Two objects (new or kept places) stay ``separation_m`` apart (centres, m).
    """
    objects = [n for n in (WORKPIECE, ASSEMBLY) if n in task.objects and any(s.goal_frame == n for s in task.skills)]
    base = sum(r["tmu"] for r in rows)
    k = int(round(radius_m / step_m))
    offsets = [np.array([i * step_m, j * step_m, 0.0]) for i in range(-k, k + 1) for j in range(-k, k + 1)]
    candidates = {name: [d for d in offsets if feasible is None or feasible(name, d)] for name in objects}
    out = []
    def apart(shift):
        if len(objects) < 2:
            return True
        a, b = (np.asarray(task.objects[n][0], float) + shift.get(n, np.zeros(3)) for n in objects)
        return float(np.linalg.norm((a - b)[:2])) >= separation_m

    for name in objects:
        best = min((d for d in candidates[name] if apart({name: d})),
                   key=lambda d: (_moved_tmu(task, rows, {name: d}), np.linalg.norm(d)), default=None)
        if best is not None and np.any(best):
            tmu = _moved_tmu(task, rows, {name: best})
            if base - tmu > 0:
                out.append(_placement(task, {name: best}, base, tmu))
    if len(objects) == 2:
        a, b = objects
        best_pair = min(((da, db) for da in candidates[a] for db in candidates[b] if apart({a: da, b: db})),
                        key=lambda d: (_moved_tmu(task, rows, {a: d[0], b: d[1]}), np.linalg.norm(d[0]) + np.linalg.norm(d[1])),
                        default=None)
        if best_pair is not None:
            tmu = _moved_tmu(task, rows, {a: best_pair[0], b: best_pair[1]})
            if base - tmu > 0 and all(np.any(d) for d in best_pair):
                out.append(_placement(task, {a: best_pair[0], b: best_pair[1]}, base, tmu))
    return out


def _placement(task, shift: dict, base: float, tmu: float) -> dict:
    moves = {n: {"from_m": [float(v) for v in task.objects[n][0]],
                 "to_m": [float(v) for v in np.asarray(task.objects[n][0]) + d],
                 "shift_m": [float(v) for v in d]} for n, d in shift.items()}
    return {"kind": "placement", "objects": moves, "tmu_before": base, "tmu_after": tmu,
            "saving_tmu": base - tmu, "saving_s": tmu_to_s(base - tmu),
            "text": "place " + " and ".join(f"the {n} at {np.round(m['to_m'], 3).tolist()} m" for n, m in moves.items())
                    + f": {base - tmu:.1f} TMU ({tmu_to_s(base - tmu):.2f} s) less by MTM-1"}


def wait_suggestions(task: LearnedTask, *, demo_span=None) -> list:
    """Idle time between skills (and before the first / after the last when ``demo_span`` (t0, t1) s is given)."""
    out = []
    gaps = [(a.name, b.name, b.t_start_s - a.t_end_s) for a, b in zip(task.skills, task.skills[1:])]
    if demo_span is not None:
        gaps = [("start", task.skills[0].name, task.skills[0].t_start_s - demo_span[0])] + gaps + \
               [(task.skills[-1].name, "end", demo_span[1] - task.skills[-1].t_end_s)]
    for before, after, gap in gaps:
        if gap > MIN_SAVING_S:
            out.append({"kind": "wait", "between": [before, after], "saving_s": float(gap),
                        "text": f"the hand rested {gap:.2f} s between {before} and {after}: the robot goes on at once"})
    return out


def faster_suggestions(rows: list, *, speedup_floor: float = 2.0) -> list:
    """Gross-motion skills demonstrated over ``speedup_floor`` times their MTM-1 time."""
    out = []
    for k, r in enumerate(rows):
        if r["role"] not in GROSS_MOTIONS or r["mtm_s"] <= 0:
            continue
        target = speedup_floor * r["mtm_s"]
        saving = r["reproduced_s"]["industrial"] - target
        if saving > MIN_SAVING_S:
            out.append({"kind": "faster", "skill_index": k, "skill": r["skill"], "tau_s": target,
                        "saving_s": float(saving), "text": f"{r['skill']} (skill {k + 1}) took "
                        f"{r['demonstrated_s']:.2f} s against MTM-1's {r['mtm_s']:.2f} s: in industrial mode the robot "
                        f"may run it in {target:.2f} s ({speedup_floor:g}x MTM-1)"})
    return out


def analyse_task(task: LearnedTask, *, feasible=None, demo_span=None, radius_m: float = 0.3, step_m: float = 0.05,
                 speedup_floor: float = 2.0) -> dict:
    """The analysis as a dict: ``skills`` (one row each), totals and ``suggestions`` (largest saving first)."""
    if not task.skills:
        raise InputError("the task has no skills to analyse")
    if not (0 < step_m <= radius_m <= 2.0):
        raise InputError(f"placement grid: need 0 < step_m <= radius_m <= 2 m; got {step_m}, {radius_m}")
    params = parameter_set(task.parameters)
    rows = [_skill_row(s, params) for s in task.skills]
    suggestions = (placement_suggestions(task, rows, feasible=feasible, radius_m=radius_m, step_m=step_m)
                   + wait_suggestions(task, demo_span=demo_span) + faster_suggestions(rows, speedup_floor=speedup_floor))
    suggestions.sort(key=lambda s: -s["saving_s"])
    total_tmu = sum(r["tmu"] for r in rows)
    return {"skills": rows, "total_tmu": total_tmu, "total_mtm_s": tmu_to_s(total_tmu),
            "total_demonstrated_s": float(sum(r["demonstrated_s"] for r in rows)),
            "total_industrial_s": float(sum(r["reproduced_s"]["industrial"] for r in rows)),
            "suggestions": suggestions}
