"""The ``lfdia`` command line: one subcommand module per topic.

Each module in :data:`SUBCOMMAND_MODULES` exposes ``register(subparsers)``
which adds its subcommands and sets ``func`` on their parsers. The CLI holds
no logic of its own: every command calls library functions that the tests,
notebooks and GUI call too.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from lfdia_drake.common.errors import LfdiaError

# Order is the order in `lfdia --help`. Add a module here to add commands.
SUBCOMMAND_MODULES = [
    "lfdia_drake.cli.dmp_commands",
    "lfdia_drake.cli.demo_commands",
    "lfdia_drake.cli.experiment_commands",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lfdia",
        description="Learning from demonstration for industrial assembly on a UR5e (Drake).",
    )
    parser.add_argument("--version", action="version", version=_version())
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def _version() -> str:
    from .. import __version__

    return f"lfdia-drake {__version__}"


def _choose_plot_backend() -> None:
    """The command line has no display to draw on: Agg, unless the user set MPLBACKEND."""
    import os

    if "MPLBACKEND" not in os.environ:
        import matplotlib

        matplotlib.use("Agg")


def main(argv=None) -> int:
    _choose_plot_backend()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except LfdiaError as exc:
        print(f"lfdia {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lfdia {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
