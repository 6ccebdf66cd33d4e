"""``lfdia ur-sim``: the simulated UR controller that ur_rtde connects to."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

from lfdia_drake.common.errors import InputError


def register(subparsers) -> None:
    from lfdia_drake.cli.task_commands import add_relocation_arguments

    p = subparsers.add_parser(
        "ur-sim", help="serve a simulated UR5e controller (RTDE, dashboard, script ports) on a loopback address",
        description="A UR e-Series controller stand-in backed by the Drake station stepping in real time: "
                    "RTDE on 30004, dashboard on 29999, script on 30003, so the unmodified ur_rtde client "
                    "(RTDEReceiveInterface, RTDEControlInterface, RTDEIOInterface) can be developed and tested "
                    "without a robot. ur_rtde hard-codes the ports: run several stand-ins on distinct addresses "
                    "(127.0.0.2, 127.0.0.3, ...). Stops on Ctrl-C or SIGTERM.")
    p.add_argument("--scenario", required=True, metavar="NAME_OR_FILE",
                   help="built-in scenario name or scenario YAML file")
    p.add_argument("--host", default="127.0.0.1", help="loopback address to listen on (default 127.0.0.1)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: run until stopped)")
    p.add_argument("--no-collision-stop", action="store_true",
                   help="do not raise a protective stop when an arm link penetrates the scene")
    p.add_argument("--task", type=Path, metavar="TASK.json",
                   help="simulate this learned task's workpiece: the dice at its (relocated) pose, the jig at the "
                        "(relocated) assembly point, grasped when the gripper closes on it; `lfdia state` on "
                        "the dashboard port reports where it is")
    add_relocation_arguments(p, "with --task: ")
    p.add_argument("--realtime-priority", type=int, metavar="N", default=None,
                   help="run the controller cycle under SCHED_FIFO at priority N, its socket threads at N - 1 "
                        "(default 80: a controller keeps perfect time; needs root, CAP_SYS_NICE or an rtprio limit, "
                        "else one warning and the stand-in runs unprioritised)")
    p.add_argument("--no-realtime", action="store_true",
                   help="run the controller cycle under the ordinary scheduler (it may then run late under load; "
                        "`lfdia state` and the exit line count its late cycles)")
    p.add_argument("--move", action="append", default=[], metavar="NAME@T:x,y,z[,yaw_deg]",
                   help="move the scenario obstacle NAME from T s of the stand-in's clock to x,y,z m (and yaw "
                        "deg) in a straight line at --move-speed; the plant's collision geometry moves with it "
                        "(repeatable; one obstacle's moves run in T order)")
    p.add_argument("--move-speed", type=float, default=0.1, metavar="M_PER_S",
                   help="speed of the --move motions (default 0.1 m/s)")
    p.add_argument("--publish-tracking", metavar="lcm:CHANNEL",
                   help="publish the dice, the jig and every obstacle by name every 20 ms as lcmt_viewer_draw "
                        "on CHANNEL (what `lfdia reproduce --track lcm:CHANNEL` reads)")
    p.add_argument("--move-from", choices=["start", "servo"], default="start",
                   help="--move: T counts from the stand-in's start (default) or from the first servoJ target "
                        "it receives (the live run's start, after its moveJ)")
    p.add_argument("--obstacles-from", metavar="lcm:CHANNEL",
                   help="pose the scenario's obstacles where lcmt_viewer_draw messages on CHANNEL put them (a "
                        "tracker in another process): the plant's collision geometry follows, so the clearance "
                        "`lfdia state` reports is against where the tracker says the obstacles are")
    p.add_argument("--lcm-url", help="--publish-tracking, --obstacles-from: LCM URL (default: LCM's default)")
    p.add_argument("--verbose", action="store_true", help="log controller events and connection errors")
    p.set_defaults(func=ur_sim_command)


def resolve_scenario(text: str):
    """A scenario from a YAML file path or a built-in name."""
    from lfdia_drake.robot.scenario import builtin_scenarios, load_builtin_scenario, load_scenario

    if Path(text).is_file():
        return load_scenario(text)
    if text in builtin_scenarios():
        return load_builtin_scenario(text)
    raise InputError(f"--scenario {text!r} is neither a file nor a built-in scenario "
                     f"(built-in: {', '.join(builtin_scenarios())})")


def _check_loopback(host: str) -> None:
    import ipaddress

    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback:
        raise InputError(f"--host {host!r}: the stand-in serves loopback addresses only (127.x.y.z)")


def _workpiece(args, scenario):
    """The WorkpieceSetup of ``--task`` (and its relocation options), or None."""
    if args.task is None:
        if args.workpiece is not None or args.assembly_point is not None:
            raise InputError("--workpiece and --assembly-point need --task (the task whose workpiece is simulated)")
        return None
    from lfdia_drake.cli.task_commands import relocation_from_args
    from lfdia_drake.diagrams.closed_loop_plan import workpiece_setup
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.robot.collision import CollisionModel

    from lfdia_drake.apps.reproduce_job import check_relocated_workpiece

    task = load_task(args.task)
    relocation = relocation_from_args(task, args)
    check_relocated_workpiece(task, relocation, scenario)
    X_FT = CollisionModel(scenario).kinematics.tool_transform("tcp")
    return workpiece_setup(task, relocation, X_FT)


def ur_sim_command(args) -> int:
    from lfdia_drake.apps.ur_sim import UrSim

    _check_loopback(args.host)
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration {args.duration} must be > 0 s")
    scenario = resolve_scenario(args.scenario)
    workpiece = _workpiece(args, scenario)
    log = (lambda text: print(f"ur-sim: {text}", file=sys.stderr, flush=True)) if args.verbose else None
    from lfdia_drake.apps.ur_sim_tracking import TrackingPublisher, parse_move

    moves = [parse_move(m) for m in args.move]
    if args.lcm_url is not None and args.publish_tracking is None and args.obstacles_from is None:
        raise InputError("--lcm-url applies to --publish-tracking or --obstacles-from lcm:CHANNEL only")
    publisher = None if args.publish_tracking is None else TrackingPublisher(args.publish_tracking, url=args.lcm_url)
    follower = None
    if args.obstacles_from is not None:
        from lfdia_drake.apps.ur_sim_tracking import ObstacleFollower, obstacle_poses

        follower = ObstacleFollower(args.obstacles_from, obstacle_poses(scenario), url=args.lcm_url)
    priority = _priority(args)
    sim = UrSim(scenario, host=args.host, collision_stop=not args.no_collision_stop, workpiece=workpiece,
                realtime_priority=priority, log=log, moves=moves, move_speed=args.move_speed,
                publisher=publisher, move_from=args.move_from, follower=follower)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        sim.start()
        import gc

        gc.freeze()  # the station and pydrake are never garbage: collections in the cycle's thread stay short

        def serve():
            print(f"lfdia ur-sim: scenario '{scenario.name}', listening on {sim.address}", flush=True)
            stop.wait(args.duration)

        # the main thread too (it takes the GIL for a signal): no thread of a real-time stand-in is ordinary,
        # from before it says it listens
        sim.realtime_target(serve)()
    finally:
        sim.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if args.verbose:
            for t, text in sim.controller.events:
                print(f"ur-sim: t = {t:.3f} s: {text}", file=sys.stderr)
    print(f"lfdia ur-sim: stopped after {timing_line(sim.timing())}", flush=True)
    return 0


def _priority(args) -> int | None:
    """The controller cycle's SCHED_FIFO priority: ``--realtime-priority``, the default, or None (``--no-realtime``)."""
    from lfdia_drake.apps.ur_sim import DEFAULT_REALTIME_PRIORITY

    if args.no_realtime:
        if args.realtime_priority is not None:
            raise InputError(f"--realtime-priority {args.realtime_priority} and --no-realtime contradict each other")
        return None
    if args.realtime_priority is None:
        return DEFAULT_REALTIME_PRIORITY
    if not 1 <= args.realtime_priority <= 99:
        raise InputError(f"--realtime-priority {args.realtime_priority} must be in 1..99 (SCHED_FIFO)")
    return args.realtime_priority


def timing_line(timing: dict) -> str:
    """How the stand-in kept time, in one line (its exit line; the client's report quotes the same figures)."""
    prio = timing["realtime_priority"]
    how = f"SCHED_FIFO {prio}" if prio is not None else "unprioritised"
    line = (f"{timing['steps']} steps, {timing['late_cycles']} cycles late, longest lag "
            f"{1e3 * timing['worst_lag_s']:.1f} ms ({how})")
    from lfdia_drake.apps.ur_sim import LATE_LAG_S

    if timing["worst_lag_s"] >= LATE_LAG_S:
        line += ": the stand-in fell behind the wall clock, a client's timing against it proves nothing"
    return line
