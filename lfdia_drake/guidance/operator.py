"""The LfD-IA operator interface as a state machine (thesis Section 6.2, Fig. 6.1).

The operator enters a series ID and a task ID and presses **Check**. Check
either finds a recording of those IDs (then **Learn** is offered, and once a
task is learned **Relocate** and **Reproduce** too) or finds none (then
**Record** is offered). Record shows the guidance view and records until
**Stop**; Relocate shows the guidance view with the objects movable until
**Done**. Changing an ID withdraws everything but Check. The accuracy mode
(low / moderate / high) belongs to Learn, the reproduction mode (testing /
collaborative / industrial) and Simulation / Hardware to Reproduce.

:class:`OperatorState` is immutable; every transition returns a new state
and raises :class:`~lfdia_drake.common.errors.GuidanceError` for an action that is
not enabled, so the interface can only offer what the state allows. The
facts a transition needs (what Check found) are passed in; nothing here
touches files or screens.
"""

from __future__ import annotations

import dataclasses
import enum
import re

from lfdia_drake.common.errors import GuidanceError, InputError

ACTIONS = ("check", "record", "stop", "learn", "relocate", "done", "reproduce")
ACCURACY_MODES = ("low", "moderate", "high")
REPRODUCTION_MODES = ("testing", "collaborative", "industrial")
BACKENDS = ("simulation", "hardware")
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]{0,63}$")


class Phase(enum.Enum):
    """Where the operator is in the LfD procedure."""

    UNCHECKED = "unchecked"  # IDs entered, Check not pressed yet
    READY = "ready"  # Check done; the options depend on what it found
    RECORDING = "recording"
    RELOCATING = "relocating"


def check_id(kind: str, value: str) -> str:
    """Validate a series or task ID (letters, digits, '_' and '-', up to 64)."""
    value = str(value)
    if not _ID.fullmatch(value):  # fullmatch: "$" of match() also takes "1\n"
        raise InputError(f"{kind} ID {value!r}: use 1 to 64 letters, digits, '_' or '-' (starting with a letter or digit)")
    return value


@dataclasses.dataclass(frozen=True)
class OperatorState:
    """State of the operator interface; see the module docstring."""

    series_id: str = "1"
    task_id: str = "1"
    phase: Phase = Phase.UNCHECKED
    has_recording: bool = False
    has_task: bool = False
    accuracy: str = "moderate"
    reproduction_mode: str = "testing"
    backend: str = "simulation"
    message: str = "Enter a series ID and a task ID, then press Check."

    def enabled(self) -> frozenset:
        """Actions the interface offers in this state."""
        if self.phase is Phase.UNCHECKED:
            return frozenset({"check"})
        if self.phase is Phase.RECORDING:
            return frozenset({"stop"})
        if self.phase is Phase.RELOCATING:
            return frozenset({"done"})
        if not self.has_recording:
            return frozenset({"check", "record"})
        if not self.has_task:
            return frozenset({"check", "learn"})
        return frozenset({"check", "learn", "relocate", "reproduce"})

    def _require(self, action: str) -> None:
        if action not in ACTIONS:
            raise GuidanceError(f"unknown action {action!r} (actions: {', '.join(ACTIONS)})")
        if action not in self.enabled():
            raise GuidanceError(f"'{action}' is not enabled in phase '{self.phase.value}' "
                                f"(enabled: {', '.join(sorted(self.enabled()))})")

    def _next(self, **changes) -> "OperatorState":
        return dataclasses.replace(self, **changes)

    # -- IDs and selections --------------------------------------------------
    def with_ids(self, series_id: str, task_id: str) -> "OperatorState":
        """New IDs: everything but Check is withdrawn until Check runs again."""
        if self.phase in (Phase.RECORDING, Phase.RELOCATING):
            raise GuidanceError(f"cannot change the IDs while {self.phase.value}; press "
                                f"{'Stop' if self.phase is Phase.RECORDING else 'Done'} first")
        series_id, task_id = check_id("series", series_id), check_id("task", task_id)
        if (series_id, task_id) == (self.series_id, self.task_id):
            return self
        return self._next(series_id=series_id, task_id=task_id, phase=Phase.UNCHECKED, has_recording=False,
                          has_task=False, message=f"Series {series_id}, task {task_id}: press Check.")

    def with_accuracy(self, accuracy: str) -> "OperatorState":
        if accuracy not in ACCURACY_MODES:
            raise InputError(f"accuracy mode {accuracy!r}: expected one of {', '.join(ACCURACY_MODES)}")
        return self._next(accuracy=accuracy)

    def with_reproduction_mode(self, mode: str) -> "OperatorState":
        if mode not in REPRODUCTION_MODES:
            raise InputError(f"reproduction mode {mode!r}: expected one of {', '.join(REPRODUCTION_MODES)}")
        return self._next(reproduction_mode=mode)

    def with_backend(self, backend: str) -> "OperatorState":
        if backend not in BACKENDS:
            raise InputError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        return self._next(backend=backend)

    # -- actions ---------------------------------------------------------------
    def check(self, *, has_recording: bool, has_task: bool) -> "OperatorState":
        """Check found (or did not find) a recording and a learned task for the IDs."""
        self._require("check")
        if has_task and not has_recording:
            raise GuidanceError(f"series {self.series_id}, task {self.task_id}: a learned task without its recording")
        if not has_recording:
            msg = "No recording with these IDs yet: press Record to demonstrate."
        elif not has_task:
            msg = "Recording found: choose the accuracy mode and press Learn."
        else:
            msg = "Learned task found: Relocate the objects or Reproduce (or Learn again)."
        return self._next(phase=Phase.READY, has_recording=has_recording, has_task=has_task, message=msg)

    def record(self) -> "OperatorState":
        self._require("record")
        return self._next(phase=Phase.RECORDING,
                          message="Recording: demonstrate outside the red voxels, then press Stop.")

    def stop(self, *, samples: int) -> "OperatorState":
        """Recording ended with ``samples`` samples on disk."""
        self._require("stop")
        if samples < 2:
            return self._next(phase=Phase.READY, has_recording=True,
                              message=f"Only {samples} sample(s) recorded; choose new IDs and record again.")
        return self._next(phase=Phase.READY, has_recording=True, has_task=False,
                          message=f"Recorded {samples} samples: check the plots, then press Learn.")

    def learn(self, *, n_skills: int) -> "OperatorState":
        self._require("learn")
        return self._next(has_task=True, message=f"Learned {n_skills} skill(s) ({self.accuracy} accuracy): "
                                                 "Relocate or Reproduce.")

    def relocate(self) -> "OperatorState":
        self._require("relocate")
        return self._next(phase=Phase.RELOCATING,
                          message="Move the workpiece and assembly point outside the red voxels, then press Done.")

    def done(self) -> "OperatorState":
        self._require("done")
        return self._next(phase=Phase.READY, message="Relocation saved: press Reproduce.")

    def reproduce(self, *, summary: str) -> "OperatorState":
        self._require("reproduce")
        return self._next(message=f"Reproduced ({self.reproduction_mode}, {self.backend}): {summary}")
