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

from lfdia_drake.common.errors import CheckFailed, LfdiaError

#: Exit codes of every subcommand (also in ``lfdia --help`` and docs/cli.md).
EXIT_CODES = {
    0: "success",
    1: "the result failed its checks (nothing written unless --write-anyway)",
    2: "bad input: a file, option or value was refused (the message names it)",
    3: "operating-system error: a file or folder could not be read or written",
    4: "out of memory or another resource limit",
    130: "interrupted (Ctrl-C); nothing half-written is left behind",
}

# Order is the order in `lfdia --help`. Add a module here to add commands.
SUBCOMMAND_MODULES = [
    "lfdia_drake.cli.dmp_commands",
    "lfdia_drake.cli.reproduce_commands",
    "lfdia_drake.cli.demo_commands",
    "lfdia_drake.cli.experiment_commands",
    "lfdia_drake.cli.gui_commands",
    "lfdia_drake.cli.hardware_commands",
    "lfdia_drake.cli.hap_commands",
]


#: Commands that serve until stopped (a browser, an RTDE client): silence is their normal state.
SERVERS = {"gui", "ur-sim"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lfdia",
        description="Learning from demonstration for industrial assembly on a UR5e (Drake).",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument("--debug", action="store_true", help="show a traceback for every error")
    parser.add_argument("--quiet", action="store_true", help="no progress output (also when not on a terminal)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def _version() -> str:
    from .. import __version__

    return f"lfdia-drake {__version__}"


def _plain_numbers() -> None:
    """Messages show NumPy scalars as ``4.0``, not ``np.float64(4.0)`` (NumPy >= 2 repr)."""
    import numpy as np

    if int(np.__version__.split(".")[0]) >= 2:
        np.set_printoptions(legacy="1.25")


def _choose_plot_backend() -> None:
    """The command line has no display to draw on: Agg, unless the user set MPLBACKEND."""
    import os

    if "MPLBACKEND" not in os.environ:
        import matplotlib

        matplotlib.use("Agg")


def _one_line_warnings() -> None:
    """Warnings as one ``warning: MESSAGE`` line on stderr, without Python's file path and
    source line (``--debug`` keeps Python's form). Filters are untouched: what Python would
    not show stays hidden."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        try:
            print(f"warning: {' '.join(str(message).split())}", file=file or sys.stderr)
        except OSError:  # stderr gone (a closed pipe): a warning is not worth an error
            pass

    warnings.showwarning = show


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # after parsing: `--help` and refused options import neither matplotlib nor NumPy (issue 24)
    _choose_plot_backend()
    _plain_numbers()
    if not args.debug:
        _one_line_warnings()
    from lfdia_drake.common import progress

    progress.configure(quiet=args.quiet)
    try:
        if args.command in SERVERS:
            result = args.func(args)
        else:  # a job: in a log, a line at least every 30 s
            result = progress.watched(args.func, args, label=f"lfdia {args.command}")
    except BaseException as exc:  # noqa: BLE001  (sorted into exit codes below; real bugs re-raised)
        code = _exit_code(exc)
        if args.debug or code is None:
            raise
        print(f"lfdia {args.command}: {_one_line(exc)}", file=sys.stderr)
        return code
    return int(result or 0)


def _exit_code(exc: BaseException):
    """The documented exit code of an expected failure; None for a bug (traceback)."""
    if isinstance(exc, CheckFailed):
        return 1
    if isinstance(exc, LfdiaError):
        return 2
    if isinstance(exc, KeyboardInterrupt):
        return 130
    if isinstance(exc, MemoryError):
        return 4
    if isinstance(exc, OSError):
        return 3
    return None


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    if isinstance(exc, MemoryError):
        return ("out of memory" + (f" ({exc})" if str(exc) else "") +
                "; try a shorter demonstration or fewer basis functions")
    if isinstance(exc, OSError) and not isinstance(exc, LfdiaError):
        where = f"'{exc.filename}': " if exc.filename else ""
        return f"error: {where}{exc.strerror or exc}"
    return f"error: {' '.join(str(exc).split())}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
