"""``lfdia import-c3d``: a Vicon (C3D) recording to the demonstration CSV."""

from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-c3d", help="convert a Vicon C3D recording (markers) to a demonstration CSV",
        description="Fit each body's pose to its markers (least squares, metres, quaternions w-first), bridge "
                    "short gaps, take the gripper from an analog channel or events, and write the demonstration "
                    "CSV that inspect-demo and learn read. A body's frame: origin at its first marker, x towards "
                    "the second, z normal to the plane of the first three.")
    p.add_argument("c3d", type=Path, metavar="FILE.c3d")
    p.add_argument("--body", action="append", required=True, metavar="NAME=M1,M2,M3[,...]",
                   help="a tracked body and its markers (repeat; 'device' is required)")
    p.add_argument("--out", type=Path, required=True, metavar="DEMO.csv")
    p.add_argument("--max-gap", type=float, default=0.1, metavar="S",
                   help="longest gap (s) with fewer than 3 markers of a body that is bridged (default 0.1)")
    p.add_argument("--gripper-analog", metavar="CHANNEL[:THRESHOLD]",
                   help="gripper closed while the analog channel is above THRESHOLD (default 2.5)")
    p.add_argument("--gripper-events", metavar="CLOSE,OPEN", help="event labels that close and open the gripper")
    p.set_defaults(func=cmd_import_c3d)


def _bodies(values) -> dict:
    from lfdia_drake.common.errors import InputError

    out = {}
    for v in values:
        name, sep, markers = v.partition("=")
        if not sep or not name or not markers:
            raise InputError(f"--body {v!r}: expected NAME=M1,M2,M3[,...]")
        if name in out:
            raise InputError(f"--body {name}: given twice")
        out[name] = [m.strip() for m in markers.split(",") if m.strip()]
    return out


def _gripper(args):
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.demonstration.c3d_import import GripperSource

    if args.gripper_analog and args.gripper_events:
        raise InputError("give --gripper-analog or --gripper-events, not both")
    if args.gripper_analog:
        channel, _, threshold = args.gripper_analog.partition(":")
        try:
            return GripperSource(analog=channel, threshold=float(threshold) if threshold else 2.5)
        except ValueError:
            raise InputError(f"--gripper-analog {args.gripper_analog!r}: THRESHOLD must be a number") from None
    if args.gripper_events:
        close, sep, open_ = args.gripper_events.partition(",")
        if not sep or not close or not open_:
            raise InputError(f"--gripper-events {args.gripper_events!r}: expected CLOSE,OPEN")
        return GripperSource(close_event=close, open_event=open_)
    return GripperSource()


def cmd_import_c3d(args) -> int:
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.common.outputs import check_not_input, check_output_file
    from lfdia_drake.demonstration import write_demonstration
    from lfdia_drake.demonstration.c3d_import import read_c3d_demonstration

    check_output_file(args.out)
    check_not_input({"--out": args.out}, {"FILE.c3d": args.c3d})
    if not 0.0 <= args.max_gap <= 10.0:
        raise InputError(f"--max-gap {args.max_gap}: must be in [0, 10] s")
    demo = read_c3d_demonstration(args.c3d, _bodies(args.body), max_gap_s=args.max_gap, gripper=_gripper(args))
    write_demonstration(args.out, demo)
    bridged = {n: int((~b.visible).sum()) for n, b in demo.bodies.items() if b.visible is not None}
    print(f"wrote {args.out}: {len(demo.t)} samples at {1.0 / (demo.t[1] - demo.t[0]):.0f} Hz, bodies "
          + ", ".join(f"{n} ({k} bridged)" for n, k in bridged.items())
          + ("" if demo.gripper is None else ", gripper"))
    return 0
