"""``lfdia learn``, ``lfdia rollout`` and ``lfdia example``.

``learn --segmentation auto|pauses`` (default auto) learns an MTM-1 task
(:mod:`lfdia_drake.cli.task_commands`); ``--segmentation none`` learns one
CDMP. ``rollout`` dispatches on the file's schema name: ``cdmp`` or ``task``.
"""

from __future__ import annotations

import json
from pathlib import Path

# Nothing heavy at module level: `lfdia --help` builds this parser (issue 24).
from lfdia_drake.cdmp.settings import FitSettings
from . import task_commands

# `none` learns one CDMP for the whole demonstration; the others an MTM-1 task.
SEGMENTATIONS = ["auto", "pauses", "none"]


def register(subparsers) -> None:
    p = subparsers.add_parser("learn", help="learn MTM-1 skills (or one CDMP) from a demonstration CSV",
                              description="Segment a demonstration into MTM-1 skills and fit one CDMP per skill "
                                          "(task JSON), or with --segmentation none fit one CDMP to a body.")
    p.add_argument("demo", type=Path, help="demonstration CSV (NOTES format)")
    p.add_argument("--out", type=Path, required=True, help="output JSON file")
    p.add_argument("--segmentation", choices=SEGMENTATIONS, default="auto",
                   help="'auto': from object distances (default); 'pauses': transitions marked by stops; "
                        "'none': one CDMP for the whole demonstration")
    task_commands.add_learn_arguments(p)
    _add_fit_arguments(p)
    p.add_argument("--allow-implausible", action="store_true",
                   help="learn even when the demonstration fails the plausibility checks of inspect-demo "
                        "(units, sample rate, motion)")
    p.set_defaults(func=cmd_learn)

    p = subparsers.add_parser("rollout", help="reproduce a learned task or CDMP",
                              description="Reproduce a learned task (schema 'task') or CDMP (schema 'cdmp'); "
                                          "writes trajectory.csv, report.json, plots.")
    p.add_argument("model", type=Path, help="learned task or CDMP JSON (from `lfdia learn`)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    _add_rollout_arguments(p)
    task_commands.add_rollout_arguments(p)
    p.set_defaults(func=cmd_rollout)

    p = subparsers.add_parser(
        "example", help="run the main job on the shipped example demonstration",
        description="Learn the MTM-1 task of the shipped pick-and-place demonstration, reproduce it in "
                    "collaborative mode with the workpiece and jig moved and a block avoided by a potential field, "
                    "in the closed-loop Drake Diagram on the simulated UR5e (the dice carried into the jig), "
                    "verify it and save a Meshcat replay.")
    p.add_argument("--out", type=Path, default=Path("out/example"), help="output folder (default: out/example)")
    p.add_argument("--no-replay", action="store_true", help="skip the station simulation and its replay.html")
    p.set_defaults(func=cmd_example)


def _add_fit_arguments(p):
    d = FitSettings()
    p.add_argument("--body", default="device", help="--segmentation none: tracked body to learn (default: device)")
    p.add_argument("--n-basis", type=int, default=d.n_basis,
                   help=f"--segmentation none: RBFs per dimension (default {d.n_basis})")
    p.add_argument("--stiffness", type=float, default=d.stiffness,
                   help=f"--segmentation none: K (default {d.stiffness})")
    p.add_argument("--alpha-s", type=float, default=d.alpha_s,
                   help=f"--segmentation none: canonical decay (default {d.alpha_s})")
    p.add_argument("--weights", choices=["lwr", "lstsq"],
                   help="locally weighted regression (thesis) or global least squares; default lwr for "
                        "--segmentation none, lstsq for skills (with the 5 to 9 RBFs of a low-accuracy skill "
                        "LWR swings up to 8 cm the wrong way at the skill's start)")
    p.add_argument("--differentiation", choices=["savgol", "spline", "gradient"], default=d.differentiation,
                   help="velocities and accelerations of the demonstration for the fit: Savitzky-Golay "
                        "(default), smoothing spline, or central differences")


def _add_rollout_arguments(p):
    p.add_argument("--dt", type=float, default=0.01, help="output/integration step, s (default 0.01)")
    p.add_argument("--tau", type=float, help="CDMP files: temporal scale, s (default: demonstrated duration)")
    p.add_argument("--duration", type=float, help="CDMP files: time integrated, s (default: tau)")
    p.add_argument("--start", help="new start position x,y,z in m (task: of the first reach)")
    p.add_argument("--goal", help="new goal position x,y,z in m (task: of the last skill)")
    p.add_argument("--start-rpy", help="CDMP files: new start orientation roll,pitch,yaw in deg")
    p.add_argument("--goal-rpy", help="CDMP files: new goal orientation roll,pitch,yaw in deg")
    p.add_argument("--method", choices=["rk4", "euler"], default="rk4")


def _settings(args) -> FitSettings:
    return FitSettings(n_basis=args.n_basis, stiffness=args.stiffness, alpha_s=args.alpha_s,
                       weights_method=args.weights or FitSettings().weights_method, differentiation=args.differentiation)


def cmd_learn(args) -> int:
    from lfdia_drake.cdmp.json_io import save_cdmp

    from lfdia_drake.common.outputs import check_not_input, check_output_file

    check_output_file(args.out)
    if getattr(args, "plots", None) is not None:
        from lfdia_drake.common.outputs import check_output_dir

        check_output_dir(args.plots, option="--plots")
    check_not_input({"--out": args.out, "--plots": getattr(args, "plots", None)}, {"DEMO": args.demo})
    if args.segmentation != "none":
        return task_commands.learn_task_command(args)
    from lfdia_drake.cdmp.single import fit_body
    from lfdia_drake.demonstration.csv_format import read_demonstration

    demo = read_demonstration(args.demo, min_samples=4, required_bodies=(args.body,))
    task_commands.refuse_implausible(demo, allow=args.allow_implausible)
    dmp = fit_body(demo, body=args.body, settings=_settings(args))
    save_cdmp(args.out, dmp)
    print(f"learned CDMP of '{args.body}' from {args.demo}: tau {dmp.tau:.3f} s, N {dmp.n_basis}; wrote {args.out}")
    return 0


def _rpy_quaternion(text, name):
    import numpy as np

    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.common import rotations as rot

    return rot.from_rpy(*np.radians(parse_vector(text, n=3, name=name)))


def _schema_name(path) -> str:
    from lfdia_drake.common.errors import SchemaError

    from lfdia_drake.common.json_schema import load_json_text

    data = load_json_text(path)
    name = data.get("schema", {}).get("name") if isinstance(data, dict) and isinstance(data.get("schema"), dict) \
        else None
    if name not in ("cdmp", "task"):
        raise SchemaError(f"{path}: schema name is {name!r}; expected 'cdmp' or 'task'")
    return name


def cmd_rollout(args) -> int:
    from lfdia_drake.cdmp.json_io import load_cdmp
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.cdmp.single import parse_vector, rollout_report, write_rollout_outputs

    from lfdia_drake.common.outputs import check_replaceable_dir, file_or_none

    check_replaceable_dir(args.out, inputs={"MODEL": args.model, "--scenario": file_or_none(args.scenario)})
    if _schema_name(args.model) == "task":
        return task_commands.rollout_task_command(args)
    for flag in ("mode", "taus", "workpiece", "assembly_point"):
        if getattr(args, flag) is not None:
            raise InputError(f"--{flag.replace('_', '-')} applies to task files, not to the CDMP {args.model}")
    dmp = load_cdmp(args.model)
    p_start = None if args.start is None else parse_vector(args.start, n=3, name="--start")
    p_goal = dmp.p_goal if args.goal is None else parse_vector(args.goal, n=3, name="--goal")
    q_start = None if args.start_rpy is None else _rpy_quaternion(args.start_rpy, "--start-rpy")
    q_goal = dmp.q_goal if args.goal_rpy is None else _rpy_quaternion(args.goal_rpy, "--goal-rpy")
    r = dmp.rollout(dt=args.dt, tau=args.tau, duration=args.duration, p_start=p_start, q_start=q_start,
                    p_goal=p_goal, q_goal=q_goal, method=args.method)
    from lfdia_drake.common.outputs import staged_output_dir

    with staged_output_dir(args.out) as staging:
        report = write_rollout_outputs(staging, dmp, r, rollout_report(dmp, r, p_goal=p_goal, q_goal=q_goal))
    print(json.dumps({k: report[k] for k in ("duration_s", "final_position_error_m", "peak_speed_m_per_s")}))
    print(f"wrote {args.out}/")
    return 0


def cmd_example(args) -> int:
    from lfdia_drake.common import progress

    progress.phase("loading Drake and the scene models")  # the imports below take seconds
    from lfdia_drake.apps.example_job import run_example
    from lfdia_drake.apps.reproduce_job import simulation_progress
    from lfdia_drake.cli.reproduce_commands import print_summary
    from lfdia_drake.common.outputs import staged_output_dir

    with staged_output_dir(args.out) as staging, simulation_progress() as progress:
        report = run_example(staging, record=not args.no_replay, progress=progress)
    e = report["example"]
    c = e["block_clearance"]
    print(f"block: {c['without_field']['min_exact_clearance_m'] * 1e3:.1f} mm clearance without the field, "
          f"{c['with_field']['min_exact_clearance_m'] * 1e3:.1f} mm with it; tool pose in the moved object's "
          f"frame within {e['object_offsets']['grasp']['offset_change_m'] * 1e3:.1f} mm of the demonstrated one "
          f"at the grasp, {e['object_offsets']['release']['offset_change_m'] * 1e3:.1f} mm at the release "
          "(example.object_offsets)")
    print_summary(report, args.out)
    return 0
