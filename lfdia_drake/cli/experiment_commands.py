"""``lfdia experiment NAME --out DIR``: reproduce one of the thesis' experiments.

The names come from :data:`lfdia_drake.experiments.EXPERIMENTS`; the module
is imported only when its experiment runs.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from lfdia_drake.common.errors import InputError
from ..experiments import EXPERIMENTS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "experiment", help="reproduce a thesis experiment (report.json and plots)",
        description="Run one of the thesis' experiments and write DIR/report.json (schema-versioned) and its "
                    "plots. Known: " + ", ".join(sorted(EXPERIMENTS)) + ".")
    p.add_argument("name", metavar="NAME", help="experiment name: " + ", ".join(sorted(EXPERIMENTS)))
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=cmd_experiment)


def run_experiment(name: str, out_dir) -> dict:
    """Run the registered experiment ``name`` into ``out_dir``; returns its report."""
    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; known: {', '.join(sorted(EXPERIMENTS))}")
    module = importlib.import_module(EXPERIMENTS[name])
    return module.run(Path(out_dir))


def cmd_experiment(args) -> int:
    from lfdia_drake.common.outputs import staged_output_dir

    if args.name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {args.name!r}; known: {', '.join(sorted(EXPERIMENTS))}")
    from lfdia_drake.common import progress

    with staged_output_dir(args.out) as staging, progress.ticking(f"experiment {args.name}"):
        report = run_experiment(args.name, staging)
    print(f"{args.name}: wrote {Path(args.out) / 'report.json'}" +
          (f" and {', '.join(report.get('plots', []))}" if report.get("plots") else ""))
    return 0
