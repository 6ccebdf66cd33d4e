"""Outputs of a task reproduction: ``trajectory.csv``, ``report.json`` and plots.

The trajectory CSV is the demonstration format (body ``device`` and the
``gripper`` column, 1 = closed) plus one ``skill`` column naming the skill
of each sample. The demonstration reader rejects unknown columns, so
:func:`read_rollout_csv` removes ``skill`` before reading the rest with it.

The report (schema ``task-rollout-report`` version 2) lists each skill with
its demonstrated (human) duration, MTM-1 standard time (Appendix C) and
reproduced (robot) duration, ``tau``, demonstrated and reproduced peak TCP
speeds, the speed cap in collaborative mode, goal errors, hand-over speed,
gripper instants and, given the demonstration, its largest deviation from
it with the direction relative to the skill's object and, after a release,
whether it moves towards the released part (:mod:`lfdia_drake.mtm.deviation`;
version 2 added these).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.demonstration.container import BodyTrajectory, Demonstration
from lfdia_drake.demonstration.csv_format import format_demonstration, read_demonstration_with_columns
from lfdia_drake.common.errors import DemonstrationError
from lfdia_drake.common.atomic_io import atomic_write_text, schema, write_json
from lfdia_drake.mtm.deviation import task_deviations

SKILL_COLUMN = "skill"


def rollout_demonstration(run, *, source: str = "task rollout") -> Demonstration:
    """The reproduced trajectory as a Demonstration (body ``device``, gripper)."""
    return Demonstration(run.t, {"device": BodyTrajectory(run.positions, run.quaternions, name="device")},
                         run.gripper, source)


def format_rollout_csv(run) -> str:
    """CSV text: the demonstration layout plus a last ``skill`` column."""
    lines = format_demonstration(rollout_demonstration(run)).splitlines()
    names = [s.name for s in run.skills]
    out = [lines[0] + f",{SKILL_COLUMN}"]
    out += [f"{line},{names[k]}" for line, k in zip(lines[1:], run.skill_index)]
    return "\n".join(out) + "\n"


def write_rollout_csv(path, run) -> Path:
    """Write :func:`format_rollout_csv` to ``path`` atomically."""
    return atomic_write_text(path, format_rollout_csv(run))


def read_rollout_csv(path) -> tuple:
    """``(Demonstration, skills (n,) of str)`` of a file written by :func:`write_rollout_csv`."""
    demo, extras = read_demonstration_with_columns(path, extra_columns=(SKILL_COLUMN,))
    if SKILL_COLUMN not in extras:
        raise DemonstrationError(f"no '{SKILL_COLUMN}' column", path=path, column=SKILL_COLUMN)
    return demo, extras[SKILL_COLUMN]


def _handover_speed(run, k):
    """Speed (m/s) at the end of skill k, where the next one starts from rest."""
    return float(np.linalg.norm(run.skills[k].rollout.velocities[-1]))


def rollout_report(task, run, *, relocation=None, demo=None) -> dict:
    """The ``report.json`` content of one reproduction; ``demo`` (the
    demonstration the task was learned from) adds each skill's ``deviation``."""
    skills = []
    deviations = task_deviations(task, run, demo, relocation=relocation)
    for k, (skill, sr) in enumerate(zip(task.skills, run.skills)):
        skills.append({
            "name": sr.name, "role": sr.role,
            "demonstrated_s": skill.t_end_s - skill.t_start_s,
            "mtm_s": skill.mtm.get("seconds"), "mtm_elements": [e["element"] for e in skill.mtm.get("elements", [])],
            "reproduced_s": sr.t_end_s - sr.t_start_s, "tau_s": sr.tau_s, "tau_demonstration_s": sr.tau_demonstration_s,
            "t_start_s": sr.t_start_s, "t_end_s": sr.t_end_s,
            "demonstrated_peak_speed_m_s": skill.demonstrated.get("peak_speed_m_s"),
            "peak_speed_m_s": sr.peak_speed_m_s, "speed_cap_m_s": sr.speed_cap_m_s,
            "goal_position_error_m": sr.goal_position_error_m,
            "goal_orientation_error_deg": sr.goal_orientation_error_deg,
            "handover_speed_m_s": _handover_speed(run, k),
            "goal": {"p_m": sr.goal[0], "q_wxyz": sr.goal[1]},
            "gripper": [{"action": a, "t_s": t} for a, t in sr.gripper],
            "n_basis": skill.dmp.n_basis, "stiffness": float(skill.dmp.stiffness[0]),
            "deviation": deviations[k],
        })
    total = lambda key: float(sum(s[key] for s in skills if s[key] is not None))  # noqa: E731
    return {
        "schema": schema("task-rollout-report", 2), "mode": run.mode, "source": task.source,
        "segmentation": task.segmentation.get("method"), "accuracy": task.accuracy, "parameters": task.parameters,
        "dt_s": float(run.t[1] - run.t[0]) if len(run.t) > 1 else 0.0,
        "demonstrated_s": total("demonstrated_s"), "mtm_s": total("mtm_s"), "reproduced_s": run.duration,
        "peak_speed_m_s": float(np.linalg.norm(run.velocities, axis=1).max()),
        "relocation": None if relocation is None else {
            k: None if getattr(relocation, k) is None else {"p_m": getattr(relocation, k)[0],
                                                            "q_wxyz": getattr(relocation, k)[1]}
            for k in ("workpiece", "assembly_point", "start", "end")},
        "unit_quaternions_max_deviation": float(np.abs(np.linalg.norm(run.quaternions, axis=1) - 1).max()),
        "mtm_note": "MTM-1 times from Appendix C for each segmented skill; the learned skills' transitions are "
                    "not MTM-1's (Section 4.3.2), so the comparison is indicative",
        "skills": skills,
        "skills_moving_towards_released_object": None if demo is None else [
            f"{k}:{s['name']}" for k, s in enumerate(skills)
            if s["deviation"] is not None and s["deviation"]["moves_towards_released_object"]],
    }


def plot_task_rollout(task, run, out_dir, *, demo=None, stem: str = "task") -> list:
    """Position over time of the reproduction (and demonstration) with skill lines."""
    from lfdia_drake.common.plotting import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    if demo is not None:
        t0 = task.skills[0].t_start_s
        for j, ax in enumerate(axes[:3]):
            ax.plot(demo.t - t0, demo.device.positions[:, j], color="0.6", label="demonstration")
    for j, ax in enumerate(axes[:3]):
        ax.plot(run.t, run.positions[:, j], label=f"reproduction ({run.mode})")
        ax.set_ylabel(f"{'xyz'[j]} (m)")
    axes[3].plot(run.t, np.linalg.norm(run.velocities, axis=1), label="TCP speed")
    axes[3].plot(run.t, 0.1 * run.gripper, label="gripper (x 0.1)")
    axes[3].set_ylabel("speed (m/s)")
    axes[3].set_xlabel("t (s)")
    for s in run.skills:
        for ax in axes:
            ax.axvline(s.t_start_s, color="r", lw=0.6)
        axes[0].text(s.t_start_s, axes[0].get_ylim()[1], s.name, fontsize=8, va="top")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[3].legend(loc="upper right", fontsize=8)
    return [save_figure(fig, Path(out_dir) / f"{stem}_time.png")]


def write_task_outputs(out_dir, task, run, *, relocation=None, demo=None, checks=None) -> dict:
    """Write ``trajectory.csv``, ``report.json`` and ``task_time.png``; return the report.

    ``checks``, if given, is recorded as the report's ``checks`` object
    (``passed``, ``failed``: the failures of the robot checks).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = rollout_report(task, run, relocation=relocation, demo=demo)
    if checks is not None:
        report["checks"] = checks
    write_rollout_csv(out / "trajectory.csv", run)
    plots = plot_task_rollout(task, run, out, demo=demo)
    report["files"] = ["trajectory.csv", "report.json", *[p.name for p in plots]]
    write_json(out / "report.json", report)
    return report

