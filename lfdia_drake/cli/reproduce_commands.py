"""``lfdia reproduce``: a learned task in the closed-loop Drake Diagram (issue 10).

``lfdia reproduce TASK.json --scenario NAME_OR_FILE --out DIR [--mode ...]
[--taus ...] [--workpiece x,y,z,yaw_deg] [--assembly-point x,y,z,yaw_deg]
[--gains GAINS.yaml] [--map MAP.npz [--no-voxels]] [--no-replay]`` runs
:func:`lfdia_drake.apps.reproduce_job.run_reproduction` in simulation and
writes ``report.json`` (with ``verification``), ``trajectory.csv``, plots
and ``replay.html``. ``--backend rtde --robot-ip IP [--yes]`` first checks
that the operator can confirm and that the arm answers and is ready, then
simulates, writes the simulated run and, when it was accepted and the
operator confirmed, plays it on the UR arm (:func:`run_on_rtde`: moveJ to
the start, servoJ streaming) and adds to ``report.json`` under ``hardware``
its figures (stop reason, tick cost and jitter, measured tool tracking
error) and its own verification (exit 1 when it refuses the arm run).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lfdia_drake.common.errors import InputError

MODES = ["testing", "collaborative", "industrial", "parameters"]


@dataclass(frozen=True)
class Bounds:
    """An interval a flag's value must lie in; ``str`` is its message form, e.g. ``(0, 1] m``."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    note: str = ""

    def __contains__(self, value) -> bool:  # NaN is outside
        above = self.lo < value if self.lo_open else self.lo <= value
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def __str__(self) -> str:
        text = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        return " ".join(part for part in (text, self.unit, self.note) if part)


@dataclass(frozen=True)
class Option:
    """One of reproduce's arm (``--backend rtde``) or tracking (``--track``) flags.

    ``bounds``: checked by :func:`check_bounds` (None: checked elsewhere or
    not at all); ``dest`` is argparse's, the flag without ``--``, ``_`` for ``-``.
    """

    flag: str
    type: type | None
    default: object
    help: str
    metavar: str | None = None
    bounds: Bounds | None = None

    @property
    def dest(self) -> str:
        return self.flag[2:].replace("-", "_")

    @property
    def tracking(self) -> bool:
        """Checked only with ``--track`` (by :func:`parse_track`)."""
        return self.flag.startswith("--track-")


_RTDE = "--backend rtde: "
_REFUSED = _RTDE + "the arm run is refused when "
#: in ``lfdia reproduce --help`` order
ARM_AND_TRACK_OPTIONS = (
    Option("--loop-deadline-s", float, 0.02,
           _RTDE + "stop the arm when two 2 ms ticks are further apart than this (default 0.02 s)",
           bounds=Bounds(0.002, 5.0, lo_open=True, unit="s")),
    Option("--controller-watchdog-hz", float, 10.0,
           _RTDE + "the controller stops the program when no command came for 1/HZ s (ur_rtde setWatchdog; "
           "default 10)", bounds=Bounds(0.5, 500.0)),
    Option("--realtime-priority", int, None,
           _RTDE + "run the 500 Hz sender process (its loop and ur_rtde's receive threads) under SCHED_FIFO at "
           "priority N, its memory locked (default 90), and the control Diagram's thread at min(40, N - 1), "
           "below it (needs root, CAP_SYS_NICE or an rtprio limit, else one warning each and they run "
           "unprioritised)", metavar="N", bounds=Bounds(1, 99)),
    Option("--no-realtime", None, False,
           _RTDE + "run the 500 Hz sender under the ordinary scheduler (a loaded machine then delays its sends)"),
    Option("--loop-cpu", int, None,
           _RTDE + "give the 500 Hz sender process core N of its own (the Diagram's threads move off it; it "
           "sleeps between sends)", metavar="N"),
    Option("--stale-s", float, 0.05,
           _RTDE + "stop the arm when the controller's clock stands still this long (default 0.05 s)",
           bounds=Bounds(0.002, 5.0, lo_open=True, unit="s")),
    Option("--arm-max-tool-error-m", float, 0.05,
           _REFUSED + "the measured tool was further than this from the commanded pose (default 0.05 m)",
           metavar="M", bounds=Bounds(0.0, 1.0, lo_open=True, unit="m")),
    Option("--arm-max-tool-error-rad", float, 0.1,
           _REFUSED + "the measured tool's orientation was further than this from the commanded one "
           "(default 0.1 rad)", metavar="RAD", bounds=Bounds(0.0, 3.2, lo_open=True, unit="rad")),
    Option("--arm-max-joint-error-rad", float, 0.15,
           _REFUSED + "a measured joint was further than this from the joint streamed (default 0.15 rad)",
           metavar="RAD", bounds=Bounds(0.0, 3.2, lo_open=True, unit="rad")),
    Option("--arm-max-missed-ticks", float, 0.02,
           _REFUSED + "more than this fraction of the 2 ms ticks started late (default 0.02)",
           metavar="FRACTION", bounds=Bounds(0.0, 1.0, lo_open=True)),
    Option("--track", None, None,
           "tracked objects live: poses of the workpiece, the assembly point and the scenario's superquadrics "
           "(by name) from Drake lcmt_viewer_draw messages on CHANNEL; goals follow the objects, fields the "
           "obstacles (the run is paced to real time)", metavar="lcm:CHANNEL"),
    Option("--lcm-url", None, None,
           "--track: LCM URL (default: LCM's default; e.g. udpm://239.255.76.67:7667?ttl=0)"),
    Option("--track-stale-s", float, 0.2,
           "--track: stop the run when no tracker message came for this long (default 0.2 s)",
           bounds=Bounds(0.0, 10.0, lo_open=True, unit="s")),
    Option("--track-max-speed", float, 1.0,
           "--track: refuse (hold) a tracked pose that moved faster than this (default 1 m/s)",
           metavar="M_PER_S", bounds=Bounds(0.0, 100.0, lo_open=True, unit="m/s")),
    Option("--arm-tube-m", float, 0.02,
           _RTDE + "stop the arm (servoStop) when the measured tool leaves the verified simulated run's tool "
           "path by more than this while no tracked object moved (default 0.02 m)",
           metavar="M", bounds=Bounds(0.0, 1.0, lo_open=True, unit="m")),
    Option("--arm-clearance-margin-m", float, 0.0,
           _RTDE + "after a tracked object moved, stop the arm when the exact arm clearance predicted for the "
           "next second falls below this (default 0 m: contact)", metavar="M", bounds=Bounds(0.0, 0.5, unit="m")),
    Option("--arm-starve-s", float, 1.0,
           _RTDE + "stop the arm when the 100 Hz control Diagram gave the 500 Hz sender no joint target for this "
           "long (default 1 s)", metavar="S", bounds=Bounds(0.05, 10.0, unit="s")),
    Option("--arm-buffer-s", float, 0.04,
           _RTDE + "how far the 100 Hz control Diagram runs ahead of the 500 Hz servoJ sender (its stall "
           "budget, default 0.04 s)", metavar="S",
           bounds=Bounds(0.01, 0.5, unit="s", note="(at least one 10 ms control period)")),
)


def check_bounds(args, *, tracking: bool) -> None:
    """Each bounded option of :data:`ARM_AND_TRACK_OPTIONS` (the tracking ones or the others) in its interval."""
    for option in ARM_AND_TRACK_OPTIONS:
        if option.bounds is None or option.tracking != tracking:
            continue
        value = getattr(args, option.dest)
        if value is None:  # not given, and no default: the flag's absence means something of its own
            continue
        if value not in option.bounds:
            raise InputError(f"{option.flag} {value} must be in {option.bounds}")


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
    p.add_argument("--scene-from", type=Path, metavar="SHAPES.yaml",
                   help="the scene's obstacle superquadrics from `lfdia fit-scene` (they replace the scenario's "
                        "by name; --gains given for a name apply to its fitted shape)")
    p.add_argument("--link-repulsion", type=Path, metavar="LINK_GAINS.yaml",
                   help="repel the arm's upper arm, forearm and wrist from the obstacle superquadrics named in this "
                        "YAML (per obstacle: lam, iota, eta; optional links, distance), through the tool (issue 23; "
                        "report.json link_repulsion)")
    p.add_argument("--map", type=Path,
                   help="HAP map (NPZ) of the scenario: the complement of R* near the path becomes obstacles of the "
                        "skills' scenes (gains 'voxels' in --gains, default Table B.5's), R*'s configurations the "
                        "motion generator's reference, and runs that leave R* are refused")
    p.add_argument("--no-voxels", action="store_true",
                   help="with --map: no voxel obstacles (R* reference and the R* check stay)")
    p.add_argument("--demo", type=Path, help="the demonstration CSV the task was learned from: report each "
                                             "skill's deviation from it (report.json skills[].deviation)")
    p.add_argument("--no-replay", action="store_true", help="do not record replay.html")
    p.add_argument("--backend", choices=["sim", "rtde"], default="sim",
                   help="sim (default): the simulated station only; rtde: after the simulated run was accepted, "
                        "play the reproduction on the UR arm at --robot-ip (ur_rtde; `lfdia ur-sim` for a stand-in)")
    p.add_argument("--robot-ip", help="--backend rtde: the UR controller's address")
    p.add_argument("--yes", action="store_true", help="--backend rtde: do not ask before the arm moves")
    for option in ARM_AND_TRACK_OPTIONS:
        if option.default is False:  # a switch
            p.add_argument(option.flag, action="store_true", help=option.help)
            continue
        p.add_argument(option.flag, type=option.type, default=option.default, metavar=option.metavar,
                       help=option.help)
    p.set_defaults(func=cmd_reproduce)


def parse_track(args) -> dict | None:
    """``--track lcm:CHANNEL`` and its options as run_reproduction's ``track``; None without --track."""
    if args.track is None:
        if args.lcm_url is not None:
            raise InputError("--lcm-url applies to --track lcm:CHANNEL only")
        return None
    from lfdia_drake.common.lcm_links import check_lcm_url, lcm_channel

    channel = lcm_channel(args.track, option="--track")
    check_lcm_url(args.lcm_url)  # before the verification's minutes, not when the arm is about to start
    check_bounds(args, tracking=True)
    return {"channel": channel, "url": args.lcm_url, "stale_s": args.track_stale_s,
            "max_speed_m_s": args.track_max_speed}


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
    from lfdia_drake.apps.reproduce_job import load_gains as load

    return load(path, flag="--gains")


def load_link_gains(path) -> dict | None:
    """The ``--link-repulsion`` YAML (schema lfdia.link_gains): ``{"obstacles": {name: gains}, "links": [...]
    or None, "distance": "exact" or "radial"}``; None without a path."""
    import yaml

    from lfdia_drake.common.atomic_io import check_schema

    if path is None:
        return None
    where = f"--link-repulsion {path}"
    from lfdia_drake.common.inputs import read_input_text

    try:
        data = yaml.safe_load(read_input_text(path, what="--link-repulsion"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{where}: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a mapping with 'obstacles'")
    check_schema(data, schema="lfdia.link_gains", where=where)
    unknown = set(data) - {"schema", "obstacles", "links", "distance"}
    if unknown:
        raise InputError(f"{where}: unknown fields {sorted(unknown)} (obstacles, links, distance)")
    obstacles = data.get("obstacles")
    if not isinstance(obstacles, dict) or not obstacles:
        raise InputError(f"{where}: 'obstacles' must map obstacle superquadric names to gains (lam, iota, eta)")
    if any(not isinstance(g, dict) for g in obstacles.values()):
        raise InputError(f"{where}: every entry of 'obstacles' must be a mapping of gains (lam, iota, eta)")
    return {"obstacles": obstacles, "links": data.get("links"), "distance": data.get("distance", "exact")}


def link_repulsion_from_args(path, scenario, kinematics):
    """The LinkRepulsion of ``--link-repulsion`` (None without it)."""
    from lfdia_drake.robot.link_repulsion import link_repulsion_from_scenario

    cfg = load_link_gains(path)
    if cfg is None:
        return None
    try:
        return link_repulsion_from_scenario(scenario, kinematics, cfg["obstacles"], links=cfg["links"],
                                            distance=cfg["distance"])
    except InputError as exc:
        raise InputError(f"--link-repulsion {path}: {exc}") from None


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
    if v.get("in_region_fraction") is not None:
        vox = report.get("voxels") or {}
        print(f"HAP map: {v['in_region_fraction'] * 100:.1f} % of the path inside R*; "
              f"{vox.get('count', 0)} voxel obstacle(s) in the skills' scenes; "
              f"largest joint step {v['max_joint_step_rad']:.3f} rad")
    lr = report.get("link_repulsion")
    if lr is not None:
        closest = min(d for row in lr["min_distance_m"].values() for d in row.values())
        print(f"link repulsion ({', '.join(lr['links'])} vs {', '.join(lr['obstacles'])}): closest link "
              f"{closest * 1e3:.1f} mm ({lr['distance']}); tool path {lr['path_length_m']:.3f} m, "
              f"{lr['extra_path_length_m'] * 1e3:+.1f} mm against the reference without links")
    tr = cl.get("tracking")
    if tr:
        used = ", ".join(f"{n} at ({', '.join(f'{x:.3f}' for x in u['p'])})" for n, u in tr["used"].items())
        print(f"tracking: {tr['messages']} message(s) on LCM channel {tr['channel']}; used {used or 'no pose'}; "
              f"{tr['refused_count']} refused" + (f"; stopped: {tr['stop_reason']}" if tr["stop_reason"] else ""))
    if v["accepted"]:
        print("verification: accepted")
    else:
        print("verification: REFUSED: " + "; ".join(v["refused_because"]))
    from lfdia_drake.common.outputs import list_files

    files = list_files(out) if Path(out).is_dir() else report["files"]
    print(f"wrote {out}/ ({', '.join(files)})")


def _check_arm_first(args) -> dict | None:
    """--backend rtde, before the simulation: the confirmation path exists and the arm answers, ready.

    No terminal to ask at and no ``--yes``: refused at once (exit 2), not
    after the simulated run. The arm is probed with socket timeouts only
    (:func:`~lfdia_drake.hardware.connection.probe_arm`: RTDE, dashboard and
    script ports, robot mode RUNNING, safety status NORMAL).
    """
    import sys

    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.hardware.connection import probe_arm

    if args.backend != "rtde":
        return None
    if not args.yes and not sys.stdin.isatty():
        raise InputError("--backend rtde: no terminal to confirm the arm's motion at; pass --yes to move it "
                         "without asking")
    try:
        return probe_arm(args.robot_ip)
    except HardwareError as exc:
        raise HardwareError(f"--robot-ip {args.robot_ip}: {exc}") from None


def sender_priority(args) -> int | None:
    """The sender process's SCHED_FIFO priority: ``--realtime-priority``, its default, or None (``--no-realtime``)."""
    from lfdia_drake.hardware.servo_process import DEFAULT_PRIORITY

    if args.no_realtime:
        if args.realtime_priority is not None:
            raise InputError(f"--realtime-priority {args.realtime_priority} and --no-realtime contradict each other")
        return None
    return DEFAULT_PRIORITY if args.realtime_priority is None else args.realtime_priority


#: the control Diagram's SCHED_FIFO priority under the sender's default 90 (and under a local stand-in's 80)
DIAGRAM_PRIORITY = 40


def diagram_priority(sender: int | None) -> int | None:
    """The control Diagram's SCHED_FIFO priority for a sender at ``sender``: :data:`DIAGRAM_PRIORITY`, below the
    sender's; None with an unprioritised sender (``--no-realtime``) or one at the lowest priority."""
    if sender is None or sender <= 1:
        return None
    return min(DIAGRAM_PRIORITY, sender - 1)


def _confirm(args) -> bool:
    """The operator's yes, asked on its own line after the summary it is about (or ``--yes``)."""
    import sys

    if args.yes:
        return True
    sys.stdout.flush()
    try:
        answer = input(f"move the UR arm at {args.robot_ip} through this reproduction? [y/N] ")
    except EOFError:
        answer = ""
    return answer.strip().lower() in ("y", "yes")


def _run_on_arm(args, scenario, result, controller) -> dict:
    """--backend rtde: the accepted reproduction on the arm; its figures and verification go into
    ``args.out/report.json`` ('hardware'), beside the simulated run's, which is already written."""
    from lfdia_drake.apps.reproduce_job import play_on_arm
    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
    from lfdia_drake.diagrams.hardware_verification import ArmAcceptance

    if not _confirm(args):
        raise HardwareError(f"the arm at {args.robot_ip} was not moved: the operator did not confirm "
                            f"(the simulated run is in {args.out}/)")
    config = RtdeStationConfig(deadline_s=args.loop_deadline_s, stale_s=args.stale_s,
                               controller_watchdog_hz=args.controller_watchdog_hz,
                               realtime_priority=sender_priority(args), loop_cpu=args.loop_cpu,
                               control_period=0.01, buffer_delay_s=args.arm_buffer_s, starve_s=args.arm_starve_s,
                               diagram_priority=diagram_priority(sender_priority(args)))
    acceptance = ArmAcceptance(max_tool_position_error_m=args.arm_max_tool_error_m,
                               max_tool_orientation_error_rad=args.arm_max_tool_error_rad,
                               max_joint_error_rad=args.arm_max_joint_error_rad,
                               max_missed_tick_fraction=args.arm_max_missed_ticks)
    try:
        return play_on_arm(result, scenario, args.out, robot_ip=args.robot_ip, confirmed=True,
                           rtde_config=config, acceptance=acceptance, controller=controller, tube_m=args.arm_tube_m,
                           margin_m=args.arm_clearance_margin_m)[0]
    except KeyboardInterrupt as exc:  # the arm is stopped and the report written: say so in the exit line
        exc.args = (f"the arm at {args.robot_ip} was stopped (servoStop); {args.out}/report.json has the run",)
        raise


def cmd_reproduce(args) -> int:
    from lfdia_drake.apps.reproduce_job import (run_reproduction, scenes_from_scenario, simulation_progress,
                                                split_voxel_gains)
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.cli.task_commands import relocation_from_args
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.common.outputs import check_replaceable_dir, file_or_none, staged_output_dir
    from lfdia_drake.robot.collision import CollisionModel

    check_replaceable_dir(args.out, inputs={"TASK": args.model, "--scenario": file_or_none(args.scenario),
                                            "--gains": args.gains, "--map": args.map, "--demo": args.demo,
                                            "--scene-from": args.scene_from,
                                            "--link-repulsion": args.link_repulsion})
    if args.backend == "rtde" and not args.robot_ip:
        raise InputError("--backend rtde needs --robot-ip, the UR controller's address")
    if args.backend == "rtde" and args.loop_cpu is not None:
        from lfdia_drake.hardware.realtime import check_loop_cpu

        check_loop_cpu(args.loop_cpu, name="--loop-cpu")
    check_bounds(args, tracking=False)
    track = parse_track(args)
    controller = _check_arm_first(args)  # before any long work: the confirmation path and the arm itself
    task = load_task(args.model)
    scenario = _scenario(args.scenario)
    hap_map = _hap_map(args.map, scenario)  # the map belongs to the scenario as written, not to a fitted scene
    if args.scene_from is not None:
        from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_shapes
        from lfdia_drake.perception.scene_fit import read_shapes

        scenario = scenario_with_fitted_shapes(scenario, read_shapes(args.scene_from))
    relocation = relocation_from_args(task, args)
    taus = None if args.taus is None else parse_vector(args.taus, n=len(task.skills), name="--taus")
    gains, voxel_gains = split_voxel_gains(load_gains(args.gains))
    kinematics = CollisionModel(scenario).kinematics
    field, scenes, skill_scenes = scenes_from_scenario(task, scenario, kinematics, gains, relocation)
    link_repulsion = link_repulsion_from_args(args.link_repulsion, scenario, kinematics)
    demo = None
    if args.demo is not None:
        from lfdia_drake.demonstration.csv_format import read_demonstration

        demo = read_demonstration(args.demo)
    with staged_output_dir(args.out) as staging:
        with simulation_progress() as progress:
            result = run_reproduction(task, scenario, staging, mode=args.mode, taus=taus, relocation=relocation,
                                      field=field, scenes=scenes, skill_scenes=skill_scenes, hap_map=hap_map,
                                      record=not args.no_replay, progress=progress, demo=demo,
                                      map_obstacles=not args.no_voxels, voxel_gains=voxel_gains,
                                      link_repulsion=link_repulsion, track=track)
    # the simulated run is written (and stays, whatever happens on the arm); the prompt comes after its summary
    print_summary(result.report, args.out)
    if args.backend != "rtde" or not result.report["verification"]["accepted"]:
        return 0 if result.report["verification"]["accepted"] else 1
    return _report_arm(_run_on_arm(args, scenario, result, controller))


def _report_arm(hardware: dict) -> int:
    """One line on what the arm did and whether its verification accepted it; the exit code."""
    v = hardware["verification"]
    print(f"UR arm at {hardware['robot_ip']}: {hardware['stop_reason']} after {hardware['ticks'] * 0.002:.1f} s; "
          f"tool within {hardware['max_tool_position_error_m'] * 1e3:.1f} mm of the reproduction; "
          f"{hardware['missed_ticks']} of {hardware['ticks']} ticks missed")
    d = hardware.get("deviation") or {}
    if d.get("deviated_from_verified_plan"):
        print(f"deviated from the verified plan: {d['why']}; tube check {d['tube_check']}")
    if v["accepted"]:
        print("arm verification: accepted")
        return 0
    print("arm verification: REFUSED: " + "; ".join(v["refused_because"]))
    return 1
