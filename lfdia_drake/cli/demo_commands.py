"""``lfdia generate-demo`` and ``lfdia inspect-demo``: synthetic and recorded demonstrations."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "generate-demo", help="write a synthetic pick-and-place demonstration CSV",
        description="Generate a human-like pick-and-place demonstration (device, workpiece, "
                    "assembly_point at 100 Hz, minimum-jerk motion, tracking noise) with ground truth.")
    p.add_argument("--out", type=Path, required=True, help="output CSV file")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--truth", type=Path, help="also write the ground truth (intervals, instants, poses) as JSON")
    p.add_argument("--speed", type=float, help="speed factor (default 1: a task of about 30 s)")
    p.add_argument("--rate", type=float, help="sample rate, Hz (default 100)")
    p.add_argument("--pause", type=float, nargs=2, metavar=("MIN", "MAX"),
                   help="pause length range between elements, s (default 0.15 0.35)")
    p.add_argument("--stop-pauses", action="store_true",
                   help="clear stops of 0.5 to 1 s between elements (for pause-based segmentation)")
    p.add_argument("--noise-mm", type=float, help="position noise std per axis, mm (default 0.5)")
    p.add_argument("--noise-deg", type=float, help="orientation noise std per axis, deg (default 0.115)")
    p.add_argument("--workpiece", metavar="X,Y,Z,YAW_DEG",
                   help="workpiece pose, m and deg, as for `lfdia rollout`; Z must be where the dice rests on "
                        "the table (table height + 0.04 m) (default: random)")
    p.add_argument("--assembly-point", "--assembly", dest="assembly", metavar="X,Y,Z,YAW_DEG",
                   help="jig pose, m and deg; Z = table height + 0.01 m, the recess floor (default: random)")
    p.add_argument("--start", metavar="X,Y,Z", help="device start position, m")
    p.add_argument("--table-z", type=float, help="table top height in the robot base frame, m (default 0)")
    p.add_argument("--jerk-mm", type=float, help="tremor amplitude during the move, mm (0: none; default 4)")
    p.add_argument("--failed-approach", action="store_true",
                   help="approach the workpiece, back off without grasping, then come back")
    p.add_argument("--no-gripper", action="store_true", help="record no gripper column")
    p.add_argument("--no-grasp", action="store_true", help="device wanders; the workpiece never moves")
    p.set_defaults(func=cmd_generate)

    p = subparsers.add_parser("inspect-demo", help="summarise a demonstration CSV",
                              description="Read and validate a demonstration CSV; print bodies, "
                                          "duration, rate, gripper and issues.")
    p.add_argument("demo", type=Path, help="demonstration CSV (NOTES format)")
    p.set_defaults(func=cmd_inspect)


def _placement(text, option: str, z_expected: float, what: str):
    """(x, y, yaw_deg) of an ``x,y,z,yaw_deg`` option whose z is fixed by the table."""
    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.common.errors import InputError

    from lfdia_drake.common.values import MAX_YAW_DEG, check_in_range, check_position

    x, y, z, yaw = parse_vector(text, n=4, name=option)
    check_position([x, y, z], name=f"{option} x,y,z")
    check_in_range(yaw, name=f"{option} yaw", low=-MAX_YAW_DEG, high=MAX_YAW_DEG, unit="deg", limit="MAX_YAW_DEG")
    if abs(z - z_expected) > 1e-3:
        raise InputError(f"{option} {text}: z = {z:g} m, but the {what} rests at z = {z_expected:g} m "
                         f"(table height + its offset)")
    return float(x), float(y), float(yaw)


def params_from_args(args: argparse.Namespace):
    """:class:`~lfdia_drake.demonstration.synthetic.generator.SyntheticParams` of ``generate-demo`` arguments."""
    import numpy as np

    from lfdia_drake.cdmp.single import parse_vector
    from lfdia_drake.demonstration.synthetic.generator import SyntheticParams
    from lfdia_drake.demonstration.synthetic.plan import DICE_EDGE, JIG_FLOOR

    table_z = SyntheticParams().table_z if args.table_z is None else args.table_z

    given = {
        "seed": args.seed, "speed": args.speed, "rate": args.rate, "table_z": args.table_z,
        "pause_range": None if args.pause is None else tuple(args.pause),
        "noise_position": None if args.noise_mm is None else args.noise_mm / 1000.0,
        "noise_orientation": None if args.noise_deg is None else float(np.radians(args.noise_deg)),
        "jerk_amplitude": None if args.jerk_mm is None else args.jerk_mm / 1000.0,
        "workpiece_pose": None if args.workpiece is None else
        _placement(args.workpiece, "--workpiece", table_z + DICE_EDGE / 2, "dice"),
        "assembly_pose": None if args.assembly is None else
        _placement(args.assembly, "--assembly-point", table_z + JIG_FLOOR, "jig's recess floor"),
        "start_position": None if args.start is None else tuple(parse_vector(args.start, n=3, name="--start")),
    }
    flags = {"stop_pauses": args.stop_pauses, "failed_approach": args.failed_approach,
             "gripper_signal": not args.no_gripper, "grasp": not args.no_grasp}
    return SyntheticParams(**{k: v for k, v in given.items() if v is not None}, **flags)


def cmd_generate(args) -> int:
    from lfdia_drake.demonstration.csv_format import write_demonstration
    from lfdia_drake.common.atomic_io import schema, write_json
    from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place

    from lfdia_drake.common.outputs import check_not_input, check_output_file

    check_output_file(args.out)
    if args.truth is not None:
        check_output_file(args.truth, option="--truth")
    check_not_input({"--out": args.out, "--truth": args.truth}, {})
    demo, truth = generate_pick_and_place(params_from_args(args))
    write_demonstration(args.out, demo)
    print(f"wrote {args.out}: {demo.n_samples} samples, {demo.duration:.2f} s at {demo.sample_rate:.0f} Hz, "
          f"bodies {', '.join(demo.body_names)}{', gripper' if demo.gripper is not None else ''}")
    for name, t0, t1 in truth.intervals:
        print(f"  {name:<9} {t0:7.2f} .. {t1:7.2f} s")
    if args.truth is not None:
        write_json(args.truth, {"schema": schema("lfdia.synthetic_truth"), **truth.to_dict()})
        print(f"wrote {args.truth}")
    return 0


def _closed_spans(t, gripper):
    import numpy as np

    closed = np.concatenate([[False], gripper >= 0.5, [False]])
    edges = np.flatnonzero(np.diff(closed.astype(int)))
    return [(t[a], t[b - 1]) for a, b in zip(edges[::2], edges[1::2])]


def describe(demo, caught=()) -> str:
    """Human-readable summary of a demonstration (used by ``inspect-demo``)."""
    import numpy as np

    from lfdia_drake.common import rotations

    lines = [f"source:   {demo.source}",
             f"samples:  {demo.n_samples}, t {demo.t[0]:.3f} .. {demo.t[-1]:.3f} s "
             f"(duration {demo.duration:.3f} s, median rate {demo.sample_rate:.2f} Hz)",
             "bodies:"]
    for name, body in demo.bodies.items():
        p = body.positions
        lo, hi = p.min(axis=0), p.max(axis=0)
        away = float(np.linalg.norm(p - p[0], axis=1).max())
        turn = float(np.degrees(rotations.angle_between(body.quaternions[0], body.quaternions)).max())
        ranges = " ".join(f"{a} [{lo[k]:.3f}, {hi[k]:.3f}]" for k, a in enumerate("xyz"))
        vis = "" if body.visible is None else f", visible {100 * body.visible.mean():.1f} %"
        lines.append(f"  {name:<15} {ranges} m; up to {away:.3f} m and {turn:.1f} deg from its start pose{vis}")
    if demo.gripper is None:
        lines.append("gripper:  not recorded")
    else:
        spans = _closed_spans(demo.t, demo.gripper)
        text = ", ".join(f"{a:.2f} .. {b:.2f} s" for a, b in spans) or "never"
        lines.append(f"gripper:  closed {text}")
    from lfdia_drake.demonstration.plausibility import check_plausibility

    issues = [str(w.message) for w in caught] + demo.issues() + \
        [f"implausible ({c.check}): {c.message}" for c in check_plausibility(demo)]
    lines.append("issues:   " + ("none" if not issues else ""))
    lines += [f"  - {i}" for i in issues]
    return "\n".join(lines)


def cmd_inspect(args) -> int:
    from lfdia_drake.demonstration.csv_format import read_demonstration_with_columns

    from lfdia_drake.common import progress

    progress.phase(f"reading {args.demo}")
    # a reproduced task's trajectory.csv carries a `skill` text column too
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        demo, extras = read_demonstration_with_columns(args.demo, extra_columns=("skill",))
    print(describe(demo, caught))
    if "skill" in extras:
        names = [s for i, s in enumerate(extras["skill"]) if i == 0 or s != extras["skill"][i - 1]]
        print("skills:   " + ", ".join(names))
    return 0
