"""``lfdia analyse``: the MTM-1 analysis of a learned task, placements checked on the robot and the scene.

A placement of the workpiece or the assembly point is feasible when every
skill goal that moves with it is reached by the closed-form IK with a
collision-free configuration (the scenario's collision model), when the
object keeps 6 cm from every obstacle superquadric of the scenario, and,
with a HAP map, when those goals lie in R* (thesis Chapter 3).
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.mtm.analysis import analyse_task

OBJECT_CLEARANCE_M = 0.06


def placement_check(task, scenario, *, hap_map=None):
    """``feasible(object, shift (3,) m) -> bool`` for :func:`lfdia_drake.mtm.analysis.analyse_task`."""
    from lfdia_drake.common.rotations import from_rigid_transform, to_rigid_transform
    from lfdia_drake.fields.superquadric import Superquadric
    from lfdia_drake.robot.collision import CollisionModel

    model = CollisionModel(scenario)
    kin = model.kinematics
    obstacles = [Superquadric.make(np.array([s.a, s.b, s.c]) + OBJECT_CLEARANCE_M, [s.eps1, s.eps2], s.position,
                                   s.quaternion) for s in scenario.superquadrics
                 if s.role == "obstacle" and s.frame == "world"]
    locator = None
    if hap_map is not None:
        from lfdia_drake.hap.motion import TaskSpaceLocator

        locator = TaskSpaceLocator(hap_map)
        X_TM = kin.tool_transform("tcp").inverse() @ kin.tool_transform(hap_map.task_space.frame)

    def feasible(name, shift) -> bool:
        p_obj = np.asarray(task.objects[name][0], float) + shift
        if any(o.gauge(p_obj) <= 1.0 for o in obstacles):
            return False
        for skill in task.skills:
            if skill.goal_frame != name:
                continue
            X_WT = to_rigid_transform(np.asarray(skill.X_WGoal[0]) + shift, skill.X_WGoal[1])
            branches = kin.ik(X_WT, "tcp")
            if not any(not model.in_collision(q) for q in branches):
                return False
            if locator is not None:
                p, q = from_rigid_transform(X_WT @ X_TM)
                v = int(locator.locate(p[None], q[None])[0])
                if not hap_map.in_r_star[v] or np.linalg.norm(hap_map.positions[v] - p) > hap_map.task_space.step:
                    return False
        return True

    return feasible


def run_analysis(task, *, scenario=None, hap_map=None, demo=None, out_dir, radius_m=0.3, step_m=0.05) -> dict:
    """Analyse ``task`` and write ``report.json`` (schema ``mtm-analysis``) and ``mtm_analysis.png`` to ``out_dir``."""
    feasible = placement_check(task, scenario, hap_map=hap_map) if scenario is not None else None
    span = (float(demo.t[0]), float(demo.t[-1])) if demo is not None else None
    analysis = analyse_task(task, feasible=feasible, demo_span=span, radius_m=radius_m, step_m=step_m)
    report = {"schema": schema("mtm-analysis"), "task": task.source,
              "placements_checked_on": None if scenario is None else scenario.name,
              "hap_map": hap_map is not None, **analysis, "plots": ["mtm_analysis.png"]}
    _plot(analysis, out_dir / "mtm_analysis.png")
    write_json(out_dir / "report.json", report)
    return report


def _plot(analysis, path) -> None:
    import matplotlib.pyplot as plt

    rows = analysis["skills"]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(x - 0.27, [r["demonstrated_s"] for r in rows], 0.27, label="demonstrated")
    ax.bar(x, [r["reproduced_s"]["industrial"] for r in rows], 0.27, label="robot, industrial")
    ax.bar(x + 0.27, [r["mtm_s"] for r in rows], 0.27, label="MTM-1")
    ax.set_xticks(x, [f"{r['skill']}\n{' '.join(e['element'].split(' ')[0] for e in r['elements'])}" for r in rows])
    ax.set_ylabel("duration (s)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
