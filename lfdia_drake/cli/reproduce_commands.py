"""``lfdia reproduce``: a learned task in the closed-loop Drake Diagram (issue 10).

``lfdia reproduce TASK.json --scenario NAME_OR_FILE --out DIR [--mode ...]
[--taus ...] [--workpiece x,y,z,yaw_deg] [--assembly-point x,y,z,yaw_deg]
[--gains GAINS.yaml] [--map MAP.npz] [--no-replay]`` runs
:func:`lfdia_drake.apps.reproduce_job.run_reproduction` in simulation and
writes ``report.json`` (with ``verification``), ``trajectory.csv``, plots
and ``replay.html``. The hardware backend plugs in here (``--hardware``,
later: the same Diagram on ``MakeStation(hardware=True)`` after the
simulated run was accepted).
"""

from __future__ import annotations

from pathlib import Path

from lfdia_drake.common.errors import InputError

MODES = ["testing", "collaborative", "industrial", "parameters"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce", help="reproduce a learned task in the closed-loop Drake Diagram (simulated UR5e)",
        description="Run a learned task (from `lfdia learn`) in the closed-loop Diagram: skill sequencer, CDMPs, "
                    "couplings, motion generator and the simulated station with the workpiece carried into the "
                    "jig; verify it (report.json 'verification') and save a Meshcat replay.")
    p.add_argument("model", type=Path, help="learned task JSON (schema 'task')")
    p.add_argument("--scenario", required=True, help="built-in scenario name or scenario YAML file")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--mode", choices=MODES, default="industrial", help="reproduction mode (default industrial)")
    p.add_argument("--taus", help="custom tau per skill, s, comma-separated (overrides --mode)")
    p.add_argument("--workpiece", help="new workpiece position and yaw, x,y,z,yaw_deg")
    p.add_argument("--assembly-point", help="new assembly point position and yaw, x,y,z,yaw_deg")
    p.add_argument("--gains", type=Path, help="YAML mapping scenario superquadric names to field gains "
                                              "(lam, iota, eta, kappa, c0); couples the skills whose scene has them")
    p.add_argument("--map", type=Path, help="HAP map (NPZ) for the share of the path inside R*")
    p.add_argument("--no-replay", action="store_true", help="do not record replay.html")
    p.set_defaults(func=cmd_reproduce, start=None, goal=None)


def _scenario(text):
    from lfdia_drake.robot.scenario import builtin_scenarios, load_builtin_scenario, load_scenario

    if text in builtin_scenarios():
        return load_builtin_scenario(text)
    path = Path(text)
    if not path.is_file():
        raise InputError(f"--scenario {text!r}: neither a built-in scenario ({', '.join(builtin_scenarios())}) "
                         "nor a file")
    return load_scenario(path)


def _hap_map(path, scenario):
    if path is None:
        return None
    try:
        from lfdia_drake.hap import HapMap
    except ImportError:
        raise InputError(f"--map {path}: HAP maps need lfdia_drake.hap.HapMap, not in this installation") from None
    return HapMap.load(path, scenario=scenario)


def _gains(path):
    import yaml

    if path is None:
        return None
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"--gains {path}: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"--gains {path}: expected a mapping of shape name to gains")
    return data


def print_summary(report, out) -> None:
    """The skills and the verification of a report, on stdout."""
    v = report["verification"]
    print(f"{'skill':<10} {'human (s)':>9} {'robot (s)':>9}  end")
    for s in v["skills"]:
        rep = "-" if s["reproduced_s"] is None else f"{s['reproduced_s']:9.2f}"
        dist = "" if s["end_distance_m"] is None else f" ({s['end_distance_m'] * 1e3:.1f} mm from goal)"
        print(f"{s['name']:<10} {s['demonstrated_s']:9.2f} {rep:>9}  {s['end']}{dist}")
    cl = report["closed_loop"]
    wp = v["workpiece_in_jig_error_m"]
    print(f"closed loop: {cl['status']}, {cl['simulated_s']:.1f} s simulated at {cl['real_time_factor']:.1f}x real "
          f"time; arm clearance {v['min_clearance_m'] * 1e3:.1f} mm; goal error {v['goal_position_error_m'] * 1e3:.1f} mm"
          + ("" if wp is None else f"; workpiece {wp * 1e3:.1f} mm / {v['workpiece_in_jig_yaw_error_deg']:.1f} deg "
                                   "from its place in the jig"))
    if v["accepted"]:
        print("verification: accepted")
    else:
        print("verification: REFUSED: " + "; ".join(v["refused_because"]))
    from lfdia_drake.common.outputs import list_files

    files = list_files(out) if Path(out).is_dir() else report["files"]
    print(f"wrote {out}/ ({', '.join(files)})")


def cmd_reproduce(args) -> int:
    from lfdia_drake.apps.reproduce_job import run_reproduction, scenes_from_scenario, simulation_progress
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.cli.task_commands import relocation_from_args
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.common.outputs import staged_output_dir
    from lfdia_drake.robot.collision import CollisionModel

    task = load_task(args.model)
    scenario = _scenario(args.scenario)
    relocation = relocation_from_args(task, args)
    taus = None if args.taus is None else parse_vector(args.taus, n=len(task.skills), name="--taus")
    gains = _gains(args.gains)
    field, scenes, skill_scenes = (None, (), {}) if gains is None else \
        scenes_from_scenario(task, scenario, CollisionModel(scenario).kinematics, gains)
    hap_map = _hap_map(args.map, scenario)
    with staged_output_dir(args.out) as staging, simulation_progress() as progress:
        result = run_reproduction(task, scenario, staging, mode=args.mode, taus=taus, relocation=relocation,
                                  field=field, scenes=scenes, skill_scenes=skill_scenes, hap_map=hap_map,
                                  record=not args.no_replay, progress=progress)
    print_summary(result.report, args.out)
    return 0 if result.report["verification"]["accepted"] else 1
