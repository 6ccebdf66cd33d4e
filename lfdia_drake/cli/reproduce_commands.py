"""``lfdia reproduce``: a learned task in the closed-loop Drake Diagram (issue 10).

``lfdia reproduce TASK.json --scenario NAME_OR_FILE --out DIR [--mode ...]
[--taus ...] [--workpiece x,y,z,yaw_deg] [--assembly-point x,y,z,yaw_deg]
[--gains GAINS.yaml] [--map MAP.npz] [--no-replay]`` runs
:func:`lfdia_drake.apps.reproduce_job.run_reproduction` in simulation and
writes ``report.json`` (with ``verification``), ``trajectory.csv``, plots
and ``replay.html``. ``--backend rtde --robot-ip IP [--yes]`` then plays
the accepted reproduction on the UR arm (:func:`run_on_rtde`: moveJ to the
start after confirmation, servoJ streaming) and adds its figures to
``report.json`` under ``hardware`` (stop reason, tick cost and jitter,
measured tool tracking error).
"""

from __future__ import annotations

from pathlib import Path

from lfdia_drake.common.errors import InputError

MODES = ["testing", "collaborative", "industrial", "parameters"]


def register(subparsers) -> None:
    from lfdia_drake.cli.task_commands import add_relocation_arguments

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
    add_relocation_arguments(p)
    p.add_argument("--gains", type=Path, help="YAML mapping scenario superquadric names to field gains "
                                              "(lam, iota, eta, kappa, c0); couples the skills whose scene has them")
    p.add_argument("--map", type=Path, help="HAP map (NPZ) for the share of the path inside R*")
    p.add_argument("--demo", type=Path, help="the demonstration CSV the task was learned from: report each "
                                             "skill's deviation from it (report.json skills[].deviation)")
    p.add_argument("--no-replay", action="store_true", help="do not record replay.html")
    p.add_argument("--backend", choices=["sim", "rtde"], default="sim",
                   help="sim (default): the simulated station only; rtde: after the simulated run was accepted, "
                        "play the reproduction on the UR arm at --robot-ip (ur_rtde; `lfdia ur-sim` for a stand-in)")
    p.add_argument("--robot-ip", help="--backend rtde: the UR controller's address")
    p.add_argument("--yes", action="store_true", help="--backend rtde: do not ask before the arm moves")
    p.add_argument("--loop-deadline-s", type=float, default=0.02,
                   help="--backend rtde: stop the arm when two 2 ms ticks are further apart than this (default 0.02 s)")
    p.add_argument("--controller-watchdog-hz", type=float, default=10.0,
                   help="--backend rtde: the controller stops the program when no command came for 1/HZ s "
                        "(ur_rtde setWatchdog; default 10)")
    p.add_argument("--realtime-priority", type=int, metavar="N",
                   help="--backend rtde: run the 2 ms loop under SCHED_FIFO at priority N (1..99; needs root, "
                        "CAP_SYS_NICE or an rtprio limit; refused with a warning otherwise)")
    p.add_argument("--loop-cpu", type=int, metavar="N",
                   help="--backend rtde: give the 2 ms loop core N of its own (the process's other threads move "
                        "off it) and busy-wait between ticks: the fewest missed ticks on a machine with a core "
                        "to spare")
    p.add_argument("--stale-s", type=float, default=0.05,
                   help="--backend rtde: stop the arm when the controller's clock stands still this long "
                        "(default 0.05 s)")
    p.set_defaults(func=cmd_reproduce)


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


def load_gains(path):
    """The ``--gains`` YAML: superquadric name -> field gains (None without a path)."""
    import yaml

    if path is None:
        return None
    from lfdia_drake.common.inputs import read_input_text
    from lfdia_drake.fields.scene import field_gains_of

    try:
        data = yaml.safe_load(read_input_text(path, what="--gains"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"--gains {path}: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise InputError(f"--gains {path}: expected a mapping of shape name to gains")
    for name, g in data.items():  # a wrong field here, not as a TypeError in the field's constructor
        try:
            field_gains_of(name, g)
        except InputError as exc:
            raise InputError(f"--gains {path}: {exc}") from None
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


def _run_on_arm(args, scenario, result, staging) -> dict:
    """--backend rtde: the accepted reproduction on the arm; its figures go into report.json ('hardware')."""
    import sys

    from lfdia_drake.apps.reproduce_job import play_on_arm
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig

    confirmed = args.yes
    if result.report["verification"]["accepted"] and not confirmed and sys.stdin.isatty():
        confirmed = input(f"move the UR arm at {args.robot_ip}? [y/N] ").strip().lower() in ("y", "yes")
    config = RtdeStationConfig(deadline_s=args.loop_deadline_s, stale_s=args.stale_s,
                               controller_watchdog_hz=args.controller_watchdog_hz,
                               realtime_priority=args.realtime_priority, loop_cpu=args.loop_cpu)
    return play_on_arm(result, scenario, staging, robot_ip=args.robot_ip, confirmed=confirmed,
                       rtde_config=config)[0]


def cmd_reproduce(args) -> int:
    from lfdia_drake.apps.reproduce_job import run_reproduction, scenes_from_scenario, simulation_progress
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.cli.task_commands import relocation_from_args
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.common.outputs import staged_output_dir
    from lfdia_drake.robot.collision import CollisionModel

    if args.backend == "rtde" and not args.robot_ip:
        raise InputError("--backend rtde needs --robot-ip, the UR controller's address")
    if args.backend == "rtde" and args.loop_cpu is not None:
        from lfdia_drake.hardware.realtime import check_loop_cpu

        check_loop_cpu(args.loop_cpu, name="--loop-cpu")
    if not 0.5 <= args.controller_watchdog_hz <= 500.0:
        raise InputError(f"--controller-watchdog-hz {args.controller_watchdog_hz} must be in [0.5, 500]")
    for name in ("loop_deadline_s", "stale_s"):
        value = getattr(args, name)
        if not 0.002 < value <= 5.0:
            raise InputError(f"--{name.replace('_', '-')} {value} must be in (0.002, 5] s")
    task = load_task(args.model)
    scenario = _scenario(args.scenario)
    relocation = relocation_from_args(task, args)
    taus = None if args.taus is None else parse_vector(args.taus, n=len(task.skills), name="--taus")
    gains = load_gains(args.gains)
    field, scenes, skill_scenes = scenes_from_scenario(task, scenario, CollisionModel(scenario).kinematics, gains)
    hap_map = _hap_map(args.map, scenario)
    demo = None
    if args.demo is not None:
        from lfdia_drake.demonstration.csv_format import read_demonstration

        demo = read_demonstration(args.demo)
    with staged_output_dir(args.out) as staging, simulation_progress() as progress:
        result = run_reproduction(task, scenario, staging, mode=args.mode, taus=taus, relocation=relocation,
                                  field=field, scenes=scenes, skill_scenes=skill_scenes, hap_map=hap_map,
                                  record=not args.no_replay, progress=progress, demo=demo)
        hardware = None
        if args.backend == "rtde" and result.report["verification"]["accepted"]:
            hardware = _run_on_arm(args, scenario, result, staging)
    print_summary(result.report, args.out)
    if hardware is not None:
        print(f"UR arm at {hardware['robot_ip']}: {hardware['stop_reason']} after {hardware['ticks'] * 0.002:.1f} s; "
              f"tool within {hardware['max_tool_position_error_m'] * 1e3:.1f} mm of the reproduction")
        if hardware["stop_reason"] != "finished":
            return 1
    return 0 if result.report["verification"]["accepted"] else 1
