"""Series/task folders of the operator interface (thesis Section 6.2).

One folder per (series ID, task ID): ``ROOT/series_<S>/task_<T>/`` holds
``demonstration.csv`` (written while recording, see
:mod:`lfdia_drake.guidance.recording`), ``task.json`` (the learned task),
``relocation.json`` and the verification images. Check looks here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from lfdia_drake.guidance.operator import check_id

DEMONSTRATION = "demonstration.csv"
TASK = "task.json"
RELOCATION = "relocation.json"


@dataclasses.dataclass(frozen=True)
class TaskFolder:
    """Paths of one series/task; ``root`` is the interface's data folder."""

    root: Path
    series_id: str
    task_id: str

    def __post_init__(self):
        object.__setattr__(self, "root", Path(self.root))
        check_id("series", self.series_id)
        check_id("task", self.task_id)

    @property
    def folder(self) -> Path:
        return self.root / f"series_{self.series_id}" / f"task_{self.task_id}"

    @property
    def demonstration(self) -> Path:
        return self.folder / DEMONSTRATION

    @property
    def task(self) -> Path:
        return self.folder / TASK

    @property
    def relocation(self) -> Path:
        return self.folder / RELOCATION

    def check(self) -> dict:
        """What exists: ``{"has_recording": bool, "has_task": bool}``."""
        return {"has_recording": self.demonstration.is_file(), "has_task": self.task.is_file()}
