"""Progress on long work: phases and bars on a terminal, silence otherwise.

Shown only when stderr is a terminal and the user did not ask for quiet
(``lfdia --quiet``), so logs, pipes and tests stay clean. Bars are tqdm's.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

_quiet = False


def configure(*, quiet: bool) -> None:
    """Switch progress output off (``quiet``) or back to automatic."""
    global _quiet
    _quiet = bool(quiet)


def enabled() -> bool:
    """True when progress is shown: not quiet and stderr is a terminal."""
    return not _quiet and sys.stderr.isatty()


def phase(message: str) -> None:
    """Announce the start of a phase of a long job."""
    if enabled():
        print(f"... {message}", file=sys.stderr, flush=True)


def bar(iterable=None, *, total=None, desc: str = "", unit: str = "it"):
    """A tqdm progress bar over ``iterable`` (or a manual one with ``total``), disabled when not shown."""
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=not enabled(), file=sys.stderr,
                leave=False, dynamic_ncols=True)


@contextmanager
def ticking(label: str, *, period_s: float = 0.5):
    """While the block runs, show ``... label  12 s`` on a terminal, updated in place
    (for long work with no natural steps to count); nothing when progress is off."""
    if not enabled():
        yield
        return
    stop = threading.Event()
    start = time.monotonic()

    def tick():
        while not stop.wait(period_s):
            print(f"\r... {label}  {time.monotonic() - start:5.0f} s", end="", file=sys.stderr, flush=True)

    thread = threading.Thread(target=tick, name="lfdia-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=1.0)
        print(f"\r... {label}  done in {time.monotonic() - start:.0f} s", file=sys.stderr, flush=True)


class StageProgress:
    """A progress callback ``(done, total)`` or ``(stage, done, total)`` for long
    staged work (the HAP map build): one tqdm bar per stage, off when progress is."""

    def __init__(self, label: str, *, unit: str = "pose"):
        self.label, self.unit, self.stage, self.bar, self.done = label, unit, None, None, 0

    def __call__(self, *args) -> None:
        stage, done, total = args if len(args) == 3 else (self.label, *args)
        if stage != self.stage:
            self.close()
            self.stage, self.done = stage, 0
            self.bar = bar(total=total, desc=stage, unit=self.unit)
        self.bar.update(done - self.done)
        self.done = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
