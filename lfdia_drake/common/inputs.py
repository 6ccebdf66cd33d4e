"""Opening the files a user gives: regular files only, read with a size bound.

A FIFO without a writer blocks ``open`` forever and ``/dev/zero`` never
ends, so every loader asks :func:`check_input_file` (or reads through
:func:`read_input_bytes` / :func:`read_input_text`) before it reads. The
check opens without blocking (``O_NONBLOCK``) and looks at the opened file
(``fstat``), so a path swapped between a check and an open cannot slip past.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from lfdia_drake.common.errors import InputError

#: Largest input file read, bytes (1 GiB: an hour of 1 kHz demonstration CSV is about 0.4 GiB).
MAX_INPUT_BYTES = 1 << 30

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((text for test, text in _KINDS if test(mode)), "not a regular file")


def _refuse(path, what: str, problem: str, error) -> None:
    raise error(f"{what} {path}: {problem}")


def _check_stat(st, path, what, limit, error) -> None:
    if not stat.S_ISREG(st.st_mode):
        _refuse(path, what, f"is {_kind(st.st_mode)}, not a regular file", error)
    if st.st_size > limit:
        _refuse(path, what, f"is {st.st_size} bytes, more than the {limit} byte limit (MAX_INPUT_BYTES)", error)


def check_input_file(path, *, what: str = "file", limit: int = MAX_INPUT_BYTES, error=InputError) -> Path:
    """``Path(path)`` if it is a regular file of at most ``limit`` bytes.

    ``error`` (an :class:`InputError` type) names ``what`` and the path
    otherwise; a missing file raises FileNotFoundError as ``open`` would.
    Nothing is opened, so a FIFO is refused without blocking.
    """
    path = Path(path)
    _check_stat(os.stat(path), path, what, limit, error)
    return path


def read_input_bytes(path, *, what: str = "file", limit: int = MAX_INPUT_BYTES, error=InputError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`check_input_file`)."""
    path = Path(path)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        _check_stat(os.fstat(fd), path, what, limit, error)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, "rb") as f:
        data = f.read(limit + 1)
    if len(data) > limit:  # grew while read
        _refuse(path, what, f"is more than the {limit} byte limit (MAX_INPUT_BYTES)", error)
    return data


def read_input_text(path, *, what: str = "file", limit: int = MAX_INPUT_BYTES, error=InputError,
                    encoding: str = "utf-8") -> str:
    """:func:`read_input_bytes` decoded (UnicodeDecodeError as ``Path.read_text``)."""
    return read_input_bytes(path, what=what, limit=limit, error=error).decode(encoding)
