"""Write a demonstration to disk while it is being recorded (thesis Section 6.2).

:class:`DemonstrationRecorder` writes the project's CSV layout (spec
NOTES.md, "Demonstration file format", the layout of
:func:`lfdia_drake.demonstration.csv_format.format_demonstration`) as samples
arrive: the header at once, then the samples in chunks, each chunk one
``write`` on an append-only descriptor followed by ``fsync``. A process
killed mid-recording therefore loses at most the unflushed chunk; every
flushed sample is on disk and the file reads with ``read_demonstration``.

This file is deliberately not written atomically (temp + rename): the
point is that the partial recording survives. A write cut short by a power
loss could leave half a line; :func:`repair_recording` drops such a tail.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lfdia_drake.demonstration import DEVICE, POSE_FIELDS
from lfdia_drake.common.errors import DemonstrationError, InputError
from lfdia_drake.demonstration.csv_format import POSE_FORMAT


class DemonstrationRecorder:
    """Append samples of tracked bodies to a demonstration CSV file.

    Parameters
    ----------
    path : str or Path
        Target CSV file; must not exist (a recording is never overwritten).
    bodies : sequence of str
        Tracked body names; ``"device"`` must be among them (written first).
    gripper : bool
        Whether a gripper column is recorded.
    chunk_size : int
        Samples per flushed chunk (e.g. 10 at 100 Hz: at most 0.1 s lost).
    """

    def __init__(self, path, *, bodies=(DEVICE,), gripper: bool = False, chunk_size: int = 10):
        self.path = Path(path)
        bodies = list(bodies)
        if DEVICE not in bodies:
            raise InputError(f"bodies = {bodies}: must include '{DEVICE}'")
        if len(set(bodies)) != len(bodies):
            raise InputError(f"bodies = {bodies}: names must be unique")
        if chunk_size < 1:
            raise InputError(f"chunk_size = {chunk_size}: must be >= 1")
        self.bodies = [DEVICE] + [b for b in bodies if b != DEVICE]
        self.gripper = bool(gripper)
        self.chunk_size = int(chunk_size)
        self.samples_written = 0
        self._rows: list[str] = []
        self._last_t = -np.inf
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644)
        except FileExistsError:
            raise InputError(f"{self.path}: a recording already exists there; choose new series/task IDs") from None
        header = ["t"] + [f"{b}.{f}" for b in self.bodies for f in POSE_FIELDS] + (["gripper"] if gripper else [])
        self._write(",".join(header) + "\n")
        _fsync_dir(self.path.parent)

    def append(self, t: float, poses: dict, gripper: float | None = None) -> None:
        """Add one sample: time ``t`` (s), ``poses[name] = (p (3,) m, q (4,) wxyz)``."""
        if self._fd is None:
            raise InputError(f"{self.path}: the recording is closed")
        t = float(t)
        if not t > self._last_t:
            raise DemonstrationError(f"t = {t!r} does not increase (previous {self._last_t!r})", path=self.path)
        cells = [repr(t)]
        for b in self.bodies:
            if b not in poses:
                raise InputError(f"sample at t = {t}: no pose for body '{b}'")
            p, q = poses[b]
            v = np.concatenate([np.asarray(p, float).reshape(3), np.asarray(q, float).reshape(4)])
            if not np.all(np.isfinite(v)):
                raise InputError(f"sample at t = {t}: body '{b}' pose {v} is not finite")
            cells += [POSE_FORMAT % x for x in v]
        if self.gripper:
            g = 0.0 if gripper is None else float(gripper)
            if not 0.0 <= g <= 1.0:
                raise InputError(f"sample at t = {t}: gripper = {g} outside [0, 1]")
            cells.append(POSE_FORMAT % g)
        self._rows.append(",".join(cells) + "\n")
        self._last_t = t
        if len(self._rows) >= self.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Write the buffered samples as one chunk and fsync the file."""
        if self._rows and self._fd is not None:
            self._write("".join(self._rows))
            self.samples_written += len(self._rows)
            self._rows = []

    def close(self) -> Path:
        """Flush the last chunk and close; returns the path."""
        if self._fd is not None:
            self.flush()
            os.close(self._fd)
            self._fd = None
        return self.path

    def _write(self, text: str) -> None:
        data = text.encode("ascii")
        while data:
            n = os.write(self._fd, data)
            data = data[n:]
        os.fsync(self._fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def repair_recording(path) -> int:
    """Cut a trailing partial line off a recording; returns the bytes removed."""
    path = Path(path)
    data = path.read_bytes()
    keep = data.rfind(b"\n") + 1
    if keep == len(data):
        return 0
    with open(path, "r+b") as f:
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    return len(data) - keep


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
