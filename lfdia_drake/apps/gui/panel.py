"""The operator interface of Fig. 6.1 as Meshcat controls.

Meshcat's control panel has buttons and sliders only, so:

- an action that is not enabled is not shown (Meshcat buttons cannot be
  greyed out); the panel always shows exactly
  :meth:`OperatorState.enabled`, in the order of Fig. 6.1;
- the series and task IDs are integer sliders;
- accuracy mode, reproduction mode and Simulation/Hardware are buttons
  whose label shows the current choice; a click selects the next one;
- the interface's indicative text and the reason a voxel is red are shown
  as labels (inert buttons, wrapped over several) at the top and bottom;
  with several nominal directions, a last line names the direction in use
  and warns when the demonstration has just required a configuration
  change (``lfdia_drake.guidance.directions``).

:class:`OperatorPanel` owns only the widgets; the app decides what an
event does (``lfdia_drake.apps.gui.app``).
"""

from __future__ import annotations

from lfdia_drake.guidance.operator import ACCURACY_MODES, BACKENDS, REPRODUCTION_MODES, OperatorState

LABELS = {"check": "Check", "record": "Record", "stop": "Stop", "learn": "Learn", "relocate": "Relocate",
          "done": "Done", "reproduce": "Reproduce"}
ORDER = ("check", "record", "stop", "learn", "relocate", "done", "reproduce")
SERIES_SLIDER, TASK_SLIDER = "Series ID", "Task ID"
STATUS_PREFIX, REASON_PREFIX, NOTICE_PREFIX = "\u2139 ", "Why red: ", "\u26a0 "
CONTINUATION = "\u2026 "  # an ellipsis starts the further lines of a wrapped text
WRAP = 40  # characters per label line: the panel is about that wide
CHOICES = {"accuracy": ("Accuracy: ", ACCURACY_MODES), "mode": ("Reproduction: ", REPRODUCTION_MODES),
           "backend": ("Run on: ", BACKENDS)}


def _label(text: str) -> str:
    """Button label safe for Meshcat's page (straight quotes do not reach it; typographic ones do)."""
    return text.replace("'", "\u2019").replace('"', "\u201d")


def _text(text: str) -> list:
    """Inert label lines of a text, wrapped to the panel's width."""
    import textwrap

    lines = textwrap.wrap(_label(text), WRAP) or [""]
    return [(line if k == 0 else CONTINUATION + line, None) for k, line in enumerate(lines)]


def text_of(labels) -> str:
    """The texts a panel shows, lines joined (for checks and tests)."""
    return " ".join(label[len(CONTINUATION):] if label.startswith(CONTINUATION) else label for label in labels)


def desired_controls(state: OperatorState, reason: str = "", *, robot_shown: bool | None = None,
                     notice: str = "") -> list:
    """Ordered ``(label, event)`` of the buttons the panel shows for ``state``.

    ``robot_shown`` adds the Show/Hide robot toggle (None: no toggle);
    ``notice`` a last text (direction in use, configuration-change warning).
    """
    enabled = state.enabled()
    out = _text(STATUS_PREFIX + state.message)
    out += [(LABELS[a], ("action", a)) for a in ORDER if a in enabled]
    if "learn" in enabled:
        out.append((CHOICES["accuracy"][0] + state.accuracy, ("cycle", "accuracy")))
    if "reproduce" in enabled:
        out.append((CHOICES["mode"][0] + state.reproduction_mode, ("cycle", "mode")))
        out.append((CHOICES["backend"][0] + state.backend, ("cycle", "backend")))
    if robot_shown is not None:
        out.append(("Hide robot" if robot_shown else "Show robot", ("toggle", "robot")))
    if reason:
        out += _text(REASON_PREFIX + reason)
    if notice:
        out += _text(NOTICE_PREFIX + notice)
    return _unique(out)


def _unique(controls: list) -> list:
    """Meshcat names buttons by label: repeat labels get trailing zero-width spaces."""
    seen, out = set(), []
    for label, event in controls:
        while label in seen:
            label += "\u200b"
        seen.add(label)
        out.append((label, event))
    return out


def next_choice(state: OperatorState, which: str) -> OperatorState:
    """``state`` with the next option of a selector."""
    options = CHOICES[which][1]
    if which == "accuracy":
        return state.with_accuracy(options[(options.index(state.accuracy) + 1) % len(options)])
    if which == "mode":
        return state.with_reproduction_mode(options[(options.index(state.reproduction_mode) + 1) % len(options)])
    return state.with_backend(options[(options.index(state.backend) + 1) % len(options)])


class OperatorPanel:
    """Meshcat widgets of the operator interface."""

    def __init__(self, meshcat, *, series_id: int = 1, task_id: int = 1):
        self.meshcat = meshcat
        meshcat.AddSlider(SERIES_SLIDER, 1, 99, 1, float(series_id))
        meshcat.AddSlider(TASK_SLIDER, 1, 99, 1, float(task_id))
        self._shown: list = []  # (label, event) in panel order
        self._clicks: dict[str, int] = {}

    def ids(self) -> tuple:
        return (str(int(round(self.meshcat.GetSliderValue(SERIES_SLIDER)))),
                str(int(round(self.meshcat.GetSliderValue(TASK_SLIDER)))))

    def show(self, state: OperatorState, reason: str = "", *, robot_shown: bool | None = None,
             notice: str = "") -> None:
        """Make the panel show exactly :func:`desired_controls` (re-adding from the first difference)."""
        want = desired_controls(state, reason, robot_shown=robot_shown, notice=notice)
        k = 0
        while k < min(len(want), len(self._shown)) and want[k][0] == self._shown[k][0]:
            k += 1
        for label, _ in self._shown[k:]:
            self.meshcat.DeleteButton(label)
            self._clicks.pop(label, None)
        for label, _ in want[k:]:
            self.meshcat.AddButton(label)
            self._clicks[label] = 0
        self._shown = want

    def labels(self) -> list:
        return [label for label, _ in self._shown]

    def events(self) -> list:
        """Events of the buttons clicked since the last call, in panel order."""
        out = []
        for label, event in self._shown:
            n = self.meshcat.GetButtonClicks(label)
            if n > self._clicks.get(label, 0):
                self._clicks[label] = n
                if event is not None:
                    out.append(event)
        return out
