"""The MTM-1 task forms of ``lfdia learn`` and ``lfdia rollout`` (issue 5).

``lfdia learn DEMO.csv --out TASK.json --segmentation auto|pauses
[--accuracy low|moderate|high]`` segments the demonstration into skills and
prints them with their intervals; ``lfdia rollout TASK.json [--mode ...]
[--workpiece x,y,z,yaw_deg] [--assembly-point x,y,z,yaw_deg] --out DIR``
reproduces the task. :mod:`lfdia_drake.cli.dmp_commands` owns the parsers
and dispatches here (``--segmentation none`` and ``cdmp`` files stay
single-CDMP).
"""

from __future__ import annotations

import warnings
from pathlib import Path

from lfdia_drake.common.errors import InputError

ACCURACIES = ["low", "moderate", "high"]
MODES = ["testing", "collaborative", "industrial", "parameters"]
# single-CDMP rollout options that have no meaning for a task, with their task counterparts
_CDMP_ONLY = {"tau": "--taus", "duration": None, "start_rpy": None, "goal_rpy": None}


def add_learn_arguments(p) -> None:
    p.add_argument("--accuracy", choices=ACCURACIES, default="moderate",
                   help="RBFs per second for grasp, position, release: 1/5/10 (default moderate); table-b5 skills "
                        "get at least 22 (mtm.skills.phase_basis_floor)")
    p.add_argument("--parameters", choices=["table-b5", "table-4.4"], default="table-b5",
                   help="skill parameter table (default table-b5, Appendix B.5)")
    p.add_argument("--plots", type=Path, help="also write verification plots (Fig. 6.4, 6.5) into this folder")


def add_relocation_arguments(p, note: str = "") -> None:
    """``--workpiece`` and ``--assembly-point`` (read by :func:`relocation_from_args`); ``note`` starts their help."""
    p.add_argument("--workpiece", help=f"{note}new workpiece position and yaw, x,y,z,yaw_deg")
    p.add_argument("--assembly-point", help=f"{note}new assembly point position and yaw, x,y,z,yaw_deg")


def add_rollout_arguments(p) -> None:
    p.add_argument("--mode", choices=MODES, help="task files: reproduction mode (default industrial)")
    p.add_argument("--taus", help="task files: custom tau per skill, s, comma-separated (overrides --mode)")
    add_relocation_arguments(p, "task files: ")
    p.add_argument("--scenario", default="pick_place",
                   help="task files: scenario whose robot the reproduction is checked on (goals reachable, "
                        "above the bench, speeds within limits; default pick_place)")
    p.add_argument("--write-anyway", action="store_true",
                   help="task files: write the outputs even when checks fail (the report lists the failures)")
    p.add_argument("--speedup", action="store_true",
                   help="task files, collaborative mode: also speed slower skills up to their cap "
                        "(default: the cap only slows skills down, NOTES erratum 5)")


def refuse_implausible(demo, *, allow: bool) -> None:
    """InputError listing the failed plausibility checks, unless ``allow`` (then they are printed)."""
    from lfdia_drake.demonstration.plausibility import check_plausibility

    failed = check_plausibility(demo)
    if not failed:
        return
    text = "; ".join(f"{c.check}: {c.message}" for c in failed)
    if not allow:
        raise InputError(f"{demo.source}: implausible demonstration ({text}); fix the file or pass "
                         f"--allow-implausible")
    print(f"warning: implausible demonstration, learning anyway: {text}")


def _print_skills(task) -> None:
    print(f"{'skill':<10} {'start (s)':>9} {'end (s)':>9} {'human (s)':>9} {'MTM-1 (s)':>9} {'N':>4}  gripper")
    for s in task.skills:
        grip = ", ".join(f"{g.action} at {g.t_s:.2f} s (phase {g.phase:.4f})" for g in s.gripper)
        print(f"{s.name:<10} {s.t_start_s:9.2f} {s.t_end_s:9.2f} {s.t_end_s - s.t_start_s:9.2f} "
              f"{s.mtm.get('seconds', float('nan')):9.2f} {s.dmp.n_basis:4d}  {grip}")


def learn_task_command(args) -> int:
    from lfdia_drake.demonstration.csv_format import read_demonstration
    from lfdia_drake.mtm.task import save_task
    from lfdia_drake.mtm.learning import SKILL_WEIGHTS_METHOD, learn_task

    from lfdia_drake.common import progress

    progress.phase(f"reading {args.demo}")
    demo = read_demonstration(args.demo, min_samples=10)
    refuse_implausible(demo, allow=args.allow_implausible)
    progress.phase(f"segmenting {demo.duration:.0f} s of demonstration and fitting one CDMP per skill")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        task = learn_task(demo, segmentation=args.segmentation, accuracy=args.accuracy, parameters=args.parameters,
                          weights_method=args.weights or SKILL_WEIGHTS_METHOD,
                          differentiation=args.differentiation)
    for w in caught:
        print(f"warning: {w.message}")
    save_task(args.out, task)
    seg = task.segmentation
    print(f"segmentation '{seg['method']}' of {args.demo}: {len(task.skills)} skill(s), motion "
          f"{seg['crop_s'][0]:.2f} .. {seg['crop_s'][1]:.2f} s, gripper from {seg['gripper_source'] or '-'}")
    _print_skills(task)
    if args.plots is not None:
        from lfdia_drake.mtm.plots import plot_learning

        paths = plot_learning(demo, task, args.plots)
        print(f"wrote {', '.join(str(p) for p in paths)}")
    print(f"wrote {args.out}")
    return 0


def _object_pose(text, name, like_q):
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.mtm.task import pose_from_xyz_yaw

    from lfdia_drake.common.values import MAX_YAW_DEG, check_in_range, check_position

    v = parse_vector(text, n=4, name=name)
    xyz = check_position(v[:3], name=f"{name} x,y,z")
    yaw = check_in_range(v[3], name=f"{name} yaw", low=-MAX_YAW_DEG, high=MAX_YAW_DEG, unit="deg",
                         limit="MAX_YAW_DEG")
    return pose_from_xyz_yaw(xyz, yaw, like_q)


def relocation_from_args(task, args):
    """A :class:`~lfdia_drake.mtm.task.Relocation` from the relocation options (and rollout's --start/--goal)."""
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.mtm.task import Relocation

    def obj(attr, name, key):
        text = getattr(args, attr)
        if text is None:
            return None
        if key not in task.objects:
            raise InputError(f"{name}: the task has no {key} (objects: {', '.join(task.objects) or 'none'})")
        return _object_pose(text, name, task.objects[key][1])

    # --start and --goal belong to `lfdia rollout`; the other commands relocate the objects only
    start_text, goal_text = getattr(args, "start", None), getattr(args, "goal", None)
    from lfdia_drake.common.values import check_position

    start = None if start_text is None else (
        check_position(parse_vector(start_text, n=3, name="--start"), name="--start"), task.start[1])
    end = None if goal_text is None else (
        check_position(parse_vector(goal_text, n=3, name="--goal"), name="--goal"), task.end[1])
    return Relocation(workpiece=obj("workpiece", "--workpiece", "workpiece"),
                      assembly_point=obj("assembly_point", "--assembly-point", "assembly_point"),
                      start=start, end=end)


def _checks(run, scenario_name) -> list:
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.scenario import load_scenario
    from lfdia_drake.robot.task_checks import check_reproduction

    scenario = load_scenario(scenario_name) if scenario_name.endswith((".yaml", ".yml")) else None
    if scenario is None:
        from lfdia_drake.robot.scenario import load_builtin_scenario

        scenario = load_builtin_scenario(scenario_name)
    return check_reproduction(run, CollisionModel(scenario).kinematics)


def rollout_task_command(args) -> int:
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.mtm.output import write_task_outputs
    from lfdia_drake.mtm.reproduction import reproduce

    for attr, alt in _CDMP_ONLY.items():
        if getattr(args, attr, None) is not None:
            flag = "--" + attr.replace("_", "-")
            hint = f"; use {alt}" if alt else ""
            raise InputError(f"{flag} applies to single-CDMP files, not to task {args.model}{hint}")
    from lfdia_drake.common import progress

    task = load_task(args.model)
    relocation = relocation_from_args(task, args)
    progress.phase(f"reproducing {len(task.skills)} skills")
    taus = None if args.taus is None else parse_vector(args.taus, n=len(task.skills), name="--taus")
    run = reproduce(task, mode=args.mode or "industrial", taus=taus, relocation=relocation, dt=args.dt,
                    method=args.method, allow_speedup=args.speedup)
    progress.phase(f"checking the reproduction on the UR5e of scenario '{args.scenario}'")
    failures = _checks(run, args.scenario)
    if failures and not args.write_anyway:
        from lfdia_drake.common.errors import CheckFailed

        lines = "; ".join(f"skill {f['index']} '{f['skill']}' (goal p = {f['goal_p_m']} m): {f['reason']}"
                          for f in failures)
        raise CheckFailed(f"{len(failures)} check(s) failed, nothing written: {lines}; "
                          f"--write-anyway writes the outputs with the failures in the report", failures)
    from lfdia_drake.common.outputs import staged_output_dir

    with staged_output_dir(args.out) as staging:
        report = write_task_outputs(staging, task, run, relocation=relocation,
                                    checks={"passed": not failures, "scenario": args.scenario, "failed": failures})
    print(f"{'skill':<10} {'human (s)':>9} {'MTM-1 (s)':>9} {'robot (s)':>9} {'peak (m/s)':>10} {'goal err (mm)':>13}")
    for s in report["skills"]:
        print(f"{s['name']:<10} {s['demonstrated_s']:9.2f} {s['mtm_s']:9.2f} {s['reproduced_s']:9.2f} "
              f"{s['peak_speed_m_s']:10.3f} {1e3 * s['goal_position_error_m']:13.2f}")
    print(f"mode {report['mode']}: {report['reproduced_s']:.2f} s (demonstrated {report['demonstrated_s']:.2f} s, "
          f"MTM-1 {report['mtm_s']:.2f} s); wrote {args.out}/")
    return 0
