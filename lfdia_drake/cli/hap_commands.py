"""``lfdia hap`` and ``lfdia hap-report``: build a HAP map of reproducible motions and summarise it."""

from __future__ import annotations

import json
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "hap", help="build the HAP eps-GHA map of reproducible motions (R*) of a scenario",
        description="Compute the HAP map (thesis Section 3.3) of the scenario's task space and save it as NPZ. "
                    "A scenario with task_spaces (several nominal directions) gets one map and R* per "
                    "direction, in one file. Parameters default to the scenario's 'hap' entry, else the "
                    "reference values.")
    p.add_argument("--scenario", required=True, metavar="NAME_OR_FILE", help="built-in scenario name or YAML file")
    p.add_argument("--out", type=Path, required=True, metavar="MAP.npz", help="output map file")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (1 = in this process; default: 1 below 4,000 task-space "
                        "poses, where a pool costs more than it saves, else one per core)")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--eps", type=float, help="eps, rad (L-inf joint distance of neighbours; default 1.0)")
    p.add_argument("--ball-radius", type=float, help="neighbour ball radius, m (default 0.16)")
    p.add_argument("--step", type=float, help="segment collision resolution, rad (default 0.1)")
    p.add_argument("--subspaces", type=int, help="number of subspaces (default 5)")
    p.add_argument("--roots", type=int, help="roots per subspace (default 5)")
    p.add_argument("--c-max", type=float, help="cost of an unreached pose (default 5.0)")
    p.add_argument("--zeta", type=float, help="root distance bound of later subspaces, rad (default 6.0)")
    p.add_argument("--seed", type=int, help="seed of the root draws (default 0)")
    p.add_argument("--clearance-margin", type=float, metavar="M",
                   help="a configuration closer than this to the scene (signed distance, m) counts as in "
                        "collision (default 0.005; 0 = contact only)")
    p.add_argument("--eps-scope", choices=["same-orientation", "tree"],
                   help="neighbour pairs eps bounds: every same-orientation pair within the ball (default) "
                        "or the spanning-tree edges only (the HAP reference implementation)")
    p.add_argument("--ik", choices=["closed-form", "drake"], default="closed-form",
                   help="IK of the per-pose stage: the UR5e's closed form (default) or Drake InverseKinematics "
                        "seeded from neighbouring poses (robots without a closed form; about 100x slower)")
    p.add_argument("--plots", type=Path, metavar="DIR", help="also write plots of R* and the classes")
    p.set_defaults(func=cmd_hap)
    r = subparsers.add_parser("hap-report", help="coverage and failure classes of a HAP map",
                              description="Print a HAP map's coverage, subspace sizes and failure classes.")
    r.add_argument("map", type=Path, metavar="MAP.npz")
    r.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    r.set_defaults(func=cmd_hap_report)


def resolve_scenario(arg: str):
    """A built-in scenario by name, or a scenario YAML file."""
    from lfdia_drake.robot.scenario import load_builtin_scenario, load_scenario

    path = Path(arg)
    if path.suffix in (".yaml", ".yml") or path.exists():  # exists: a FIFO is refused by the loader
        return load_scenario(path)
    return load_builtin_scenario(arg)


def _parameters(args, scenario):
    import dataclasses

    from lfdia_drake.hap.builder import parameters_of

    base = parameters_of(scenario)
    over = {"eps_rad": args.eps, "ball_radius_m": args.ball_radius, "interpolation_step_rad": args.step,
            "n_subspaces": args.subspaces, "n_roots": args.roots, "c_max": args.c_max, "zeta": args.zeta,
            "seed": args.seed, "clearance_margin_m": args.clearance_margin,
            "eps_scope": None if args.eps_scope is None else args.eps_scope.replace("-", "_")}
    from lfdia_drake.common.errors import InputError

    flags = {"eps_rad": "--eps", "ball_radius_m": "--ball-radius", "interpolation_step_rad": "--step",
             "n_subspaces": "--subspaces", "n_roots": "--roots", "c_max": "--c-max", "zeta": "--zeta",
             "seed": "--seed", "clearance_margin_m": "--clearance-margin", "eps_scope": "--eps-scope"}
    given = {k: v for k, v in over.items() if v is not None}
    try:
        return dataclasses.replace(base, **given)
    except InputError as exc:
        named = [flags[k] for k in given if k in str(exc)]
        raise InputError(f"{named[0]}: {exc}" if named else str(exc)) from None


def _pose_count(scenario) -> int:
    """Task-space poses of the whole build (every nominal direction's, when it has several)."""
    from lfdia_drake.hap.task_space import task_space_from

    spaces = scenario.task_spaces or ([scenario.task_space] if scenario.task_space is not None else [])
    return sum(len(task_space_from(ts)) for ts in spaces)


def cmd_hap(args) -> int:
    from lfdia_drake.hap import build_hap_map
    from lfdia_drake.hap.executor import default_workers, make_executor
    from lfdia_drake.hap.report import format_report, map_report
    from lfdia_drake.common.outputs import check_not_input, check_output_dir, check_output_file, file_or_none

    # checked before the (long) build
    check_output_file(args.out)
    if args.plots is not None:
        check_output_dir(args.plots, option="--plots")
    check_not_input({"--out": args.out, "--plots": args.plots}, {"--scenario": file_or_none(args.scenario)})
    scenario = resolve_scenario(args.scenario)
    params = _parameters(args, scenario)
    from lfdia_drake.common.progress import StageProgress

    workers = args.workers if args.workers is not None else default_workers(_pose_count(scenario))
    executor = make_executor(workers=workers, scheduler=args.scheduler)
    bar = StageProgress("map")
    try:
        if scenario.task_spaces:
            from lfdia_drake.hap.directions import build_direction_maps

            hap_map = build_direction_maps(scenario, parameters=params, executor=executor, progress=bar,
                                           ik=args.ik.replace("-", "_"))
        else:
            hap_map = build_hap_map(scenario, parameters=params, executor=executor, progress=bar,
                                    ik=args.ik.replace("-", "_"))
    finally:
        bar.close()
        executor.close()
    hap_map.save(args.out)
    print(format_report(map_report(args.out)))
    print(f"wrote {args.out}")
    if args.plots:
        from lfdia_drake.hap.plots import plot_map

        names = getattr(hap_map, "names", None)  # several directions: one set of plots each
        for k, one in enumerate(getattr(hap_map, "maps", [hap_map])):
            for path in plot_map(one, args.plots, stem="hap" if names is None else f"hap_{names[k]}"):
                print(f"wrote {path}")
    return 0


def cmd_hap_report(args) -> int:
    from lfdia_drake.hap.report import format_report, map_report

    report = map_report(args.map)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0
