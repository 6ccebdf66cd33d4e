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


class PointCloudError(InputError):
    """A point cloud (PLY, PCD, NPZ file or arrays) is malformed or cannot be segmented or fitted."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived; raised like Ctrl-C's KeyboardInterrupt.

    The ``lfdia`` command line (:func:`lfdia_drake.cli.main`) installs a
    handler for SIGTERM and SIGHUP (unless the signal is ignored, e.g. under
    ``nohup``) that raises this exception **in the main thread**, at the
    next Python bytecode the main thread runs, so every ``finally`` and
    ``except KeyboardInterrupt`` / ``except BaseException`` cleanup runs as
    for Ctrl-C (staging folders removed; an arm run stopping the arm). It
    is raised once per run: a second SIGTERM or SIGHUP while the first is
    being handled is ignored, so the cleanup is not cut short (Ctrl-C and
    SIGKILL still end the process). ``except Exception`` does not catch it.
    The CLI exits with ``128 + signum`` (143 for SIGTERM, 129 for SIGHUP).

    Attributes
    ----------
    signum : int
        The signal's number (``signal.SIGTERM`` or ``signal.SIGHUP``).
    """

    def __init__(self, signum: int):
        super().__init__(int(signum))
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        import signal

        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"
