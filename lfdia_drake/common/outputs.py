"""Output paths that are checked before work starts, and output folders that
appear complete or not at all.

:func:`staged_output_dir` runs a job in a staging folder beside the target
and swaps it in only when the job succeeded, so a killed or failed run
never leaves a plausible-looking partial report, and one run's files are
never mixed with an earlier run's. The previous folder is kept until the
swap succeeds.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from lfdia_drake.common.errors import OutputError


def _first_existing_parent(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(".")


def _check_parent(path: Path, option: str) -> None:
    parent = _first_existing_parent(path.absolute())
    if not parent.is_dir():
        raise OutputError(f"{option} {path}: '{parent}' is a file, so nothing can be created under it")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: '{parent}' is not writable")


def check_output_file(path, *, option: str = "--out") -> Path:
    """``path`` as a Path if a file can be written there; OutputError naming ``option`` otherwise."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{option} {path}: exists and is not writable")
    _check_parent(path, option)
    return path


def check_output_dir(path, *, option: str = "--out") -> Path:
    """``path`` as a Path if a folder can be made or replaced there; OutputError otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: is a file; give a folder")
    _check_parent(path, option)
    if path.exists() and not os.access(path.absolute().parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: its parent folder is not writable, so the folder cannot be replaced")
    return path


def list_files(folder) -> list:
    """Every file below ``folder``, as sorted POSIX paths relative to it."""
    folder = Path(folder)
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _complete_report(folder: Path, report_name: str) -> None:
    """Make the report list every file of the run (itself included) and mark it complete."""
    from lfdia_drake.common.atomic_io import atomic_write_text

    path = folder / report_name
    if not path.exists():
        return
    report = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(report, dict):
        return
    report["files"] = list_files(folder)
    report["complete"] = True
    atomic_write_text(path, json.dumps(report, indent=2, allow_nan=False) + "\n")


@contextmanager
def staged_output_dir(path, *, option: str = "--out", report_name: str = "report.json"):
    """Yield a fresh staging folder; on success it replaces ``path``.

    On success the report (if the job wrote one) is completed with the list
    of every file in the folder and ``"complete": true``, then the folder is
    swapped in. On any exception (interrupt included) the staging folder is
    removed and ``path`` is left as it was.
    """
    path = check_output_dir(path, option=option)
    parent = path.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.staging-", dir=parent))
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(staging, 0o777 & ~mask)  # mkdtemp makes 0700; the folder gets the usual mode
    try:
        yield staging
        _complete_report(staging, report_name)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.previous-", dir=parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(staging, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
