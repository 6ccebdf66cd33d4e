"""``lfdia analyse``: an MTM-1 analysis of a learned task with time-saving suggestions."""

from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "analyse", help="MTM-1 analysis of a learned task: elements, times, suggestions that save time",
        description="Per skill the MTM-1 element, class, TMU and seconds beside the demonstrated and reproduced "
                    "durations; suggestions with their saving: placements of workpiece and jig that shorten the "
                    "reach and move classes (checked on the scenario's robot and scene, and in R* with --map), "
                    "waits the robot can skip, skills it may run faster in industrial mode.")
    p.add_argument("model", type=Path, metavar="TASK.json", help="learned task JSON (schema 'task')")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--scenario", metavar="NAME_OR_FILE", help="check placements on this scenario's robot and scene")
    p.add_argument("--map", type=Path, metavar="MAP.npz", help="HAP map: placements must keep the goals in R*")
    p.add_argument("--demo", type=Path, metavar="DEMO.csv", help="the demonstration: count the rests before and after")
    p.add_argument("--radius", type=float, default=0.3, help="placement search radius around each object, m")
    p.add_argument("--step", type=float, default=0.05, help="placement grid step, m")
    p.set_defaults(func=cmd_analyse)


def cmd_analyse(args) -> int:
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.common.outputs import file_or_none, staged_output_dir
    from lfdia_drake.mtm.task import load_task

    if args.map is not None and args.scenario is None:
        raise InputError("--map needs --scenario (the map belongs to a scenario)")
    inputs = {"TASK.json": args.model, "--map": args.map, "--demo": args.demo,
              "--scenario": file_or_none(args.scenario)}
    task = load_task(args.model)
    scenario = hap_map = demo = None
    if args.scenario is not None:
        from lfdia_drake.cli.hap_commands import resolve_scenario

        scenario = resolve_scenario(args.scenario)
    if args.map is not None:
        from lfdia_drake.hap.map import HapMap

        hap_map = HapMap.load(args.map, scenario=scenario)
    if args.demo is not None:
        from lfdia_drake.demonstration import read_demonstration

        demo = read_demonstration(args.demo)
    from lfdia_drake.apps.analyse_job import run_analysis

    with staged_output_dir(args.out, inputs=inputs) as staging:
        report = run_analysis(task, scenario=scenario, hap_map=hap_map, demo=demo, out_dir=staging,
                              radius_m=args.radius, step_m=args.step)
    print(f"{'skill':<10} {'MTM-1':<18} {'TMU':>5} {'MTM s':>6} {'human s':>8} {'robot s':>8}")
    for r in report["skills"]:
        elements = " ".join(e["element"] for e in r["elements"])
        print(f"{r['skill']:<10} {elements:<18} {r['tmu']:>5.1f} {r['mtm_s']:>6.2f} {r['demonstrated_s']:>8.2f} "
              f"{r['reproduced_s']['industrial']:>8.2f}")
    print(f"total {report['total_tmu']:.1f} TMU = {report['total_mtm_s']:.2f} s; demonstrated "
          f"{report['total_demonstrated_s']:.2f} s")
    for s in report["suggestions"]:
        print(f"- save {s['saving_s']:.2f} s: {s['text']}")
    print(f"wrote {args.out}/")
    return 0
