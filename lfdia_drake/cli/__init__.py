"""The ``lfdia`` command line: one subcommand module per topic.

Each module in :data:`SUBCOMMAND_MODULES` exposes ``register(subparsers)``
which adds its subcommands and sets ``func`` on their parsers. The CLI holds
no logic of its own: every command calls library functions that the tests,
notebooks and GUI call too.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from contextlib import contextmanager

from lfdia_drake.common.errors import CheckFailed, LfdiaError, Terminated

#: Exit codes of every subcommand (also in ``lfdia --help`` and docs/cli.md).
EXIT_CODES = {
    0: "success",
    1: "the result failed its checks (nothing written unless --write-anyway)",
    2: "bad input: a file, option or value was refused (the message names it)",
    3: "operating-system error: a file or folder could not be read or written",
    4: "out of memory or another resource limit",
    129: "hung up (SIGHUP), handled as Ctrl-C",
    130: "interrupted (Ctrl-C); nothing half-written is left behind",
    143: "terminated (SIGTERM), handled as Ctrl-C",
}

#: Signals handled like Ctrl-C: they raise :class:`~lfdia_drake.common.errors.Terminated` in the main thread.
TERMINATING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)

# Order is the order in `lfdia --help`. Add a module here to add commands.
SUBCOMMAND_MODULES = [
    "lfdia_drake.cli.dmp_commands",
    "lfdia_drake.cli.reproduce_commands",
    "lfdia_drake.cli.demo_commands",
    "lfdia_drake.cli.experiment_commands",
    "lfdia_drake.cli.gui_commands",
    "lfdia_drake.cli.hardware_commands",
    "lfdia_drake.cli.hap_commands",
    "lfdia_drake.cli.scene_commands",
    "lfdia_drake.cli.c3d_commands",
    "lfdia_drake.cli.analyse_commands",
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
        with signals_as_interrupts():
            if args.command in SERVERS:
                result = args.func(args)
            else:  # a job: in a log, a line at least every 30 s
                result = progress.watched(args.func, args, label=f"lfdia {args.command}")
    except BaseException as exc:  # noqa: BLE001  (sorted into exit codes below; real bugs re-raised)
        exc = _interruption(exc) or exc
        code = _exit_code(exc)
        if args.debug or code is None:
            raise
        print(f"lfdia {args.command}: {_one_line(exc)}", file=sys.stderr)
        return code
    return int(result or 0)


@contextmanager
def signals_as_interrupts():
    """SIGTERM and SIGHUP raise :class:`Terminated` in the main thread while the block runs.

    So a command killed by ``kill``, ``timeout`` or a closed terminal cleans
    up as on Ctrl-C (staging folders removed, the arm stopped). A signal
    that is ignored when the block starts (``nohup``) stays ignored; only
    the first signal raises, later ones are ignored until the block ends so
    the cleanup is not cut short. The previous handlers are restored after
    the block; a process forked inside it (a HAP pool worker) starts with
    them too. Outside the main thread (where Python cannot install
    handlers) the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = []

    def handler(signum, frame):
        if raised:
            return
        raised.append(signum)
        raise Terminated(signum)

    previous = {}
    for s in TERMINATING_SIGNALS:
        if signal.getsignal(s) != signal.SIG_IGN:
            previous[s] = signal.signal(s, handler)
    _INSTALLED.update(previous)
    try:
        yield
    finally:
        _restore(previous)


# signal -> the handler it had before signals_as_interrupts, while the block runs
_INSTALLED = {}


def _restore(previous) -> None:
    for s, old in previous.items():
        signal.signal(s, signal.SIG_DFL if old is None else old)
        _INSTALLED.pop(s, None)


def _default_signals_in_child() -> None:
    """A forked child (a HAP pool worker) dies on SIGTERM/SIGHUP as before, not by raising Terminated."""
    try:
        _restore(dict(_INSTALLED))
    except ValueError:  # not the child's main thread
        pass


os.register_at_fork(after_in_child=_default_signals_in_child)


def _interruption(exc: BaseException):
    """The Ctrl-C or :class:`Terminated` behind ``exc``, if any.

    An interrupt that arrives while an extension module initialises (a
    pydrake import) comes out wrapped, as ``ImportError: initialization
    failed`` caused by it; it is still an interrupt, not a bug.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__  # an explicit "raise ... from": not any error raised while cleaning up
    return None


def _exit_code(exc: BaseException):
    """The documented exit code of an expected failure; None for a bug (traceback)."""
    if isinstance(exc, Terminated):
        return 128 + exc.signum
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
        # a job may say what it did on the way out (an arm run: stopped by servoStop, report written)
        what = f"terminated by {exc.signal_name}" if isinstance(exc, Terminated) else "interrupted"
        detail = "" if isinstance(exc, Terminated) and exc.args == (exc.signum,) else " ".join(str(exc).split())
        return f"{what}: {detail}" if detail else what
    if isinstance(exc, MemoryError):
        return ("out of memory" + (f" ({exc})" if str(exc) else "") +
                "; try a shorter demonstration or fewer basis functions")
    if isinstance(exc, OSError) and not isinstance(exc, LfdiaError):
        where = f"'{exc.filename}': " if exc.filename else ""
        return f"error: {where}{exc.strerror or exc}"
    return f"error: {' '.join(str(exc).split())}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
