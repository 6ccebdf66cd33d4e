"""Exception and warning types of lfdia-drake.

Every error the project raises on bad input derives from :class:`LfdiaError`
so callers can catch the project's errors in one place. Messages name the
field (file, row, column, parameter) and the offending value.
"""

from __future__ import annotations


class LfdiaError(Exception):
    """Base class of all lfdia-drake errors."""


class InputError(LfdiaError, ValueError):
    """A parameter or array given to a function is invalid."""


class DemonstrationError(InputError):
    """A demonstration (file or arrays) is malformed.

    Attributes
    ----------
    path : str or None
        File the problem was found in, if any.
    row : int or None
        1-based data row (header excluded), if the problem is row-specific.
    column : str or None
        Column name, if the problem is column-specific.
    """

    def __init__(self, message: str, *, path=None, row=None, column=None):
        where = []
        if path is not None:
            where.append(f"file {path}")
        if row is not None:
            where.append(f"row {row}")
        if column is not None:
            where.append(f"column '{column}'")
        prefix = (", ".join(where) + ": ") if where else ""
        super().__init__(prefix + message)
        self.path = None if path is None else str(path)
        self.row = row
        self.column = column


class SchemaError(InputError):
    """A saved file (JSON/YAML/NPZ) has a missing or unsupported schema."""


class ScenarioError(InputError):
    """A scenario or model-directive file is malformed or names unknown items."""


class ModelError(LfdiaError):
    """A robot or scene model could not be built or queried."""


class KinematicsError(LfdiaError):
    """Inverse kinematics failed where a solution was required."""


class SegmentationError(LfdiaError):
    """A demonstration could not be segmented into skills."""


class HardwareError(LfdiaError):
    """Communication with real hardware (UR RTDE, gripper) failed."""


class OutputError(InputError):
    """An output path cannot be written (a file where a folder is meant, read-only, ...)."""


class CheckFailed(LfdiaError):
    """A result failed its checks (unreachable goal, speed over a limit, ...);
    ``failures`` lists each failed check as a dict."""

    def __init__(self, message: str, failures=()):
        super().__init__(message)
        self.failures = list(failures)


class LfdiaWarning(UserWarning):
    """Base class of lfdia-drake warnings (e.g. a quaternion renormalised)."""


class GuidanceError(LfdiaError):
    """An operator-interface action is not possible in the current state."""


class Terminated(KeyboardInterrupt):
    """The process was asked to end by a signal (SIGTERM, SIGHUP): handled like Ctrl-C.

    Raised in the main thread by the CLI's signal handler, so every
    ``except KeyboardInterrupt`` (the arm stopping, staging folders removed)
    runs for it too; the CLI exits with 128 + ``signum``.
    """

    def __init__(self, signum: int, *args):
        super().__init__(*args)
        self.signum = int(signum)
