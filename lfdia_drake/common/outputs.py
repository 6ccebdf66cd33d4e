"""Output paths that are checked before work starts, and output folders that
appear complete or not at all.

:func:`staged_output_dir` runs a job in a staging folder beside the target
and swaps it in only when the job succeeded, so a killed or failed run
never leaves a plausible-looking partial report, and one run's files are
never mixed with an earlier run's. The previous folder is kept until the
swap succeeds.

An existing folder is replaced only when lfdia wrote it: it holds the
marker :data:`MARKER` (schema ``lfdia.output``) and nothing but the files
the marker lists, or it is empty (:func:`check_replaceable_dir`). The
current folder, its parents, the home folder and ``/`` are never replaced,
and no output may be an input of the same command (:func:`check_not_input`).
Staging folders of killed runs (``.NAME.staging-PID-*``,
``.NAME.previous-PID-*``) are removed by the next run for the same target
when they are ours and their process is gone.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from lfdia_drake.common.errors import OutputError

#: Marker file written into every staged output folder.
MARKER = ".lfdia-output.json"
MARKER_SCHEMA = "lfdia.output"
# entries named in a refusal; the rest are counted
_SHOWN = 5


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
    """``path`` as a Path if a folder can be made or written into there; OutputError otherwise.

    For a folder that will be replaced as a whole use :func:`check_replaceable_dir`.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: is a file; give a folder")
    _check_parent(path, option)
    if path.exists() and not os.access(path.absolute().parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: its parent folder is not writable, so the folder cannot be replaced")
    return path


def list_files(folder) -> list:
    """Every file below ``folder``, as sorted POSIX paths relative to it (the marker left out)."""
    folder = Path(folder)
    return sorted(rel for rel in (p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
                  if rel != MARKER)


def _entries(folder: Path) -> list:
    """Every file, folder and link below ``folder`` (links not followed), relative POSIX paths, marker left out."""
    def unreadable(err):  # a folder that cannot be listed is not known to be empty
        raise err

    found = []
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=False, onerror=unreadable):
        rel = Path(dirpath).relative_to(folder)
        found += [(rel / n).as_posix() for n in dirnames + filenames]
    return sorted(e for e in found if e != MARKER)


def _listed_json(path: Path):
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _files_written_by_us(folder: Path):
    """The files lfdia wrote into ``folder`` (a set of relative paths), or None when it is not lfdia's.

    lfdia's folders hold :data:`MARKER`; folders of versions before the
    marker are recognised by a complete ``report.json`` listing its files.
    """
    from lfdia_drake.common.atomic_io import check_schema
    from lfdia_drake.common.errors import SchemaError

    marker = _listed_json(folder / MARKER)
    if marker is not None:
        try:
            check_schema(marker, schema=MARKER_SCHEMA, where=str(folder / MARKER))
        except SchemaError:
            return None
        files = marker.get("files")
        return set(files) if isinstance(files, list) and all(isinstance(f, str) for f in files) else None
    report = _listed_json(folder / "report.json")
    if report is not None and report.get("complete") is True and isinstance(report.get("files"), list) \
            and all(isinstance(f, str) for f in report["files"]):
        return set(report["files"])
    return None


def _foreign_entries(folder: Path) -> list:
    """What in ``folder`` lfdia did not write (empty list: the folder may be replaced)."""
    entries = _entries(folder)
    if not entries:
        return []
    ours = _files_written_by_us(folder)
    if ours is None:
        return entries
    allowed = set(ours) | {p.as_posix() for f in ours for p in Path(f).parents if p != Path(".")}
    return [e for e in entries if e not in allowed]


def _refuse_protected(path: Path, option: str) -> None:
    """The current folder, its parents, the home folder and / are never replaced."""
    target = path.resolve()
    try:
        cwd = Path.cwd().resolve()
    except OSError:  # the current folder was removed
        cwd = None
    if cwd is not None and target == cwd:
        raise OutputError(f"{option} {path}: is the current folder, which is never replaced; give a new folder")
    if cwd is not None and target in cwd.parents:
        raise OutputError(f"{option} {path}: is a parent of the current folder, which is never replaced; "
                          f"give a new folder")
    if target == Path.home().resolve():
        raise OutputError(f"{option} {path}: is the home folder, which is never replaced; give a new folder")
    if target == Path(target.anchor):
        raise OutputError(f"{option} {path}: is the root folder, which is never replaced; give a new folder")


def _refuse_foreign(path: Path, option: str, foreign: list, when: str = "") -> None:
    shown = ", ".join(foreign[:_SHOWN]) + (f" and {len(foreign) - _SHOWN} more" if len(foreign) > _SHOWN else "")
    why = "was not written by lfdia" if not (path / MARKER).exists() else "holds files lfdia did not write"
    raise OutputError(f"{option} {path}: the folder exists and {why} ({shown}){when}; it is replaced only when "
                      f"empty or an earlier lfdia output; give a new folder or empty it yourself")


def check_replaceable_dir(path, *, option: str = "--out", inputs=None) -> Path:
    """``path`` as a Path if a folder may be made or replaced there; OutputError (before any work) otherwise.

    An existing folder may be replaced only when it is empty or lfdia wrote
    it and it holds nothing else (:data:`MARKER`); never the current
    folder, a parent of it, the home folder or ``/``; never a symbolic link;
    never a folder holding one of ``inputs`` (flag -> path, see
    :func:`check_not_input`).
    """
    path = check_output_dir(path, option=option)
    if path.is_symlink():
        raise OutputError(f"{option} {path}: is a symbolic link; give the folder it points to, or a new folder")
    _refuse_protected(path, option)
    check_not_input({option: path}, inputs or {}, replaced=(option,))
    if path.exists():
        foreign = _foreign_entries(path)
        if foreign:
            _refuse_foreign(path, option, foreign)
    return path


def _same_path(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(item: Path, folder: Path) -> bool:
    """True when ``item`` lies in ``folder`` (by its written path, ``..`` folded, or the resolved one)."""
    def written(p):
        return Path(os.path.normpath(p.absolute()))

    for i, f in ((written(item), written(folder)), (item.resolve(), folder.resolve())):
        if i == f or f in i.parents:
            return True
    return False


def file_or_none(text):
    """``text`` as a Path when it names an existing file (e.g. a scenario given by file, not by name), else None."""
    return Path(text) if text is not None and Path(text).is_file() else None


def check_not_input(outputs, inputs, *, replaced=()) -> None:
    """OutputError unless no output of a command is one of its inputs, or another of its outputs.

    ``outputs`` and ``inputs`` map a flag (``"--out"``, ``"DEMO"``) to a
    path (None entries and inputs that do not exist are skipped). An output must not be the same file as
    an input (same resolved path or :func:`os.path.samefile`); an output
    folder whose flag is in ``replaced`` is replaced as a whole, so it must
    not hold an input either. Call it before any work.
    """
    outs = [(flag, Path(p)) for flag, p in outputs.items() if p is not None]
    # a missing input loses nothing; the command's own message about it is the better one
    ins = [(flag, Path(p)) for flag, p in inputs.items() if p is not None and os.path.lexists(p)]
    for out_flag, out in outs:
        for in_flag, inp in ins:
            if _same_path(out, inp):
                raise OutputError(f"{out_flag} {out}: is the input {in_flag} {inp}; an output must not "
                                  f"overwrite an input, give another {out_flag}")
            if out_flag in replaced and _inside(inp, out):
                raise OutputError(f"{out_flag} {out}: holds the input {in_flag} {inp} and would be replaced; "
                                  f"give another {out_flag}")
    for k, (flag_a, a) in enumerate(outs):
        for flag_b, b in outs[k + 1:]:
            if _same_path(a, b):
                raise OutputError(f"{flag_a} {a} and {flag_b} {b}: name the same path; give two different ones")


def _write_marker(folder: Path, *, complete: bool) -> None:
    from lfdia_drake.common.atomic_io import schema, write_json

    write_json(folder / MARKER, {
        "schema": schema(MARKER_SCHEMA), "pid": os.getpid(),
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "complete": complete, "files": list_files(folder) if complete else [],
    })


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


def _pid_alive(pid: int) -> bool:
    if pid <= 0 or pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    except (OverflowError, OSError):  # not a pid a process can have
        return False
    return True


def remove_stale_staging(target) -> list:
    """Remove the staging and previous folders of killed runs for ``target``; returns what was removed.

    A folder ``.NAME.staging-PID-*`` or ``.NAME.previous-PID-*`` beside
    ``target`` is removed only when its process PID is no longer alive and
    it is ours: it holds lfdia's marker (or an older complete report) or is
    empty. Anything else is left alone.
    """
    target = Path(target)
    parent = target.parent
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(?:staging|previous)-(\d+)-")
    removed = []
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None or not entry.is_dir(follow_symlinks=False) or _pid_alive(int(m.group(1))):
            continue
        folder = Path(entry.path)
        try:
            if _entries(folder) and _files_written_by_us(folder) is None:
                continue
        except OSError:
            continue
        shutil.rmtree(folder, ignore_errors=True)
        removed.append(folder)
    return removed


def _swap_in(staging: Path, target: Path, option: str, shown: Path) -> None:
    """Replace ``target`` by ``staging``; an existing target is checked again (files may have appeared)."""
    if not target.exists():
        os.replace(staging, target)
        return
    foreign = _foreign_entries(target)
    if foreign:
        _refuse_foreign(shown, option, foreign, when=" (they appeared during the run; its results are discarded)")
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.previous-{os.getpid()}-", dir=target.parent))
    os.rmdir(old)
    os.replace(target, old)
    try:
        os.replace(staging, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def staged_output_dir(path, *, option: str = "--out", report_name: str = "report.json", inputs=None):
    """Yield a fresh staging folder; on success it replaces ``path``.

    ``path`` is checked first (:func:`check_replaceable_dir`, with
    ``inputs`` mapping flag -> input path), stale staging folders of killed
    runs for it are removed (:func:`remove_stale_staging`), and the staging
    folder gets the marker with this process's pid. On success the report
    (if the job wrote one) is completed with the list of every file in the
    folder and ``"complete": true``, the marker lists the files, then the
    folder is swapped in. On any exception (interrupt and
    :class:`~lfdia_drake.common.errors.Terminated` included) the staging
    folder is removed and ``path`` is left as it was.
    """
    path = check_replaceable_dir(path, option=option, inputs=inputs)
    target = path.resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(target)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-{os.getpid()}-", dir=target.parent))
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(staging, 0o777 & ~mask)  # mkdtemp makes 0700; the folder gets the usual mode
        _write_marker(staging, complete=False)
        yield staging
        _complete_report(staging, report_name)
        _write_marker(staging, complete=True)
        _swap_in(staging, target, option, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
