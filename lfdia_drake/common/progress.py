"""Progress on long work: phases and bars on a terminal, heartbeat lines in a log.

On a terminal (stderr is a tty) phases are announced, bars are tqdm's and
``ticking`` shows a status line updated in place within a second. Off a
terminal (a log, a pipe, a batch job) short phases stay silent, but long
work -- bars and ``ticking`` blocks -- prints one plain line at least every
:data:`LOG_PERIOD_S` seconds, and a command run through :func:`watched`
(every ``lfdia`` job) prints its current phase whenever that long passed
without a line, so a log is never silent for more than that (issue 24).
``lfdia --quiet`` switches everything off.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

_quiet = False
#: Longest silence, s, of a long phase in a log (off a terminal).
LOG_PERIOD_S = 30.0
#: The clock of every elapsed time here (replaced in tests).
clock = time.monotonic


def configure(*, quiet: bool) -> None:
    """Switch progress output off (``quiet``) or back to automatic."""
    global _quiet
    _quiet = bool(quiet)


def enabled() -> bool:
    """True when progress is shown on a terminal: not quiet and stderr is a terminal."""
    return not _quiet and sys.stderr.isatty()


def in_log() -> bool:
    """True when long work prints heartbeat lines: not quiet and stderr is not a terminal."""
    return not _quiet and not sys.stderr.isatty()


def phase(message: str) -> None:
    """Announce the start of a phase of a long job (on a terminal; in a log the
    command's watch names it if the phase runs long, see :func:`watched`)."""
    if _watch is not None:
        _watch.phase = message
    if enabled():
        print(f"... {message}", file=sys.stderr, flush=True)


def _heard() -> None:
    """A progress line was printed: the watch's silence starts again."""
    if _watch is not None:
        _watch.last = clock()


class _Watch:
    """A command's silence watch in a log: a line whenever :data:`LOG_PERIOD_S` passed
    without a progress line, naming the command and its current phase."""

    def __init__(self, label: str):
        self.label, self.phase = label, None
        self.start = self.last = clock()
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(_POLL_S):
            now = clock()
            if now - self.last >= LOG_PERIOD_S - _POLL_S:  # a poll late is still within the period
                self.last = now
                doing = f"{self.phase}; " if self.phase else ""
                print(f"... {self.label}: {doing}running ({now - self.start:.0f} s)", file=sys.stderr, flush=True)


_watch = None
#: How often, s of real time, the watch looks at the clock.
_POLL_S = 1.0


def watched(func, *args, label: str):
    """``func(*args)``; in a log (not quiet, stderr not a terminal) a line
    ``... LABEL: PHASE; running (60 s)`` whenever :data:`LOG_PERIOD_S` passes
    without another progress line, so no command is silent longer in a log."""
    global _watch
    if not in_log() or _watch is not None:
        return func(*args)
    watch = _watch = _Watch(label)
    thread = threading.Thread(target=watch.run, name="lfdia-watch", daemon=True)
    thread.start()
    try:
        return func(*args)
    finally:
        watch.stop.set()
        thread.join(timeout=2.0)
        _watch = None


def notice(message: str) -> None:
    """A line worth seeing on a terminal and in a log alike (a long silent step is
    about to start); nothing with --quiet."""
    if not _quiet:
        print(f"... {message}", file=sys.stderr, flush=True)
        _heard()


def number(x, decimals: int) -> str:
    """``x`` with ``decimals`` places (``0.48``, not ``0.48000000000000015``)."""
    return f"{x:.{decimals}f}"


class Heartbeat:
    """One plain line every ``period_s`` of :data:`clock` at most: ``... LABEL: TEXT (12 s)``.

    :meth:`poll` prints when the period has passed since the start or the
    last line; the text comes from a callable so it is built only then."""

    def __init__(self, label: str, *, period_s: float | None = None, stream=None):
        self.label, self.period_s = label, LOG_PERIOD_S if period_s is None else float(period_s)
        self.stream = stream
        self.start = self.last = clock()

    def poll(self, text=lambda: "running") -> bool:
        now = clock()
        if now - self.last < self.period_s:
            return False
        self.last = now
        print(f"... {self.label}: {text()} ({now - self.start:.0f} s)", file=self.stream or sys.stderr, flush=True)
        _heard()
        return True


class _LogBar:
    """The off-terminal stand-in of a tqdm bar: ``update``/``close``, a heartbeat line per period."""

    def __init__(self, *, total, desc: str, unit: str, decimals: int | None):
        self.total, self.desc, self.unit, self.decimals, self.n = total, desc, unit, decimals, 0
        self.heartbeat = Heartbeat(desc or "progress")

    def _text(self) -> str:
        fmt = (lambda x: number(x, self.decimals)) if self.decimals is not None else str
        if not self.total:
            return f"{fmt(self.n)} {self.unit}"
        return f"{fmt(self.n)}/{fmt(self.total)} {self.unit} ({100.0 * self.n / self.total:.0f} %)"

    def update(self, n=1) -> None:
        self.n += n
        self.heartbeat.poll(self._text)

    def refresh(self) -> None:
        self.heartbeat.poll(self._text)

    def close(self) -> None:
        pass


class _NoBar:
    """Progress off (--quiet): counts, shows nothing."""

    def __init__(self, total=None):
        self.total, self.n = total, 0

    def update(self, n=1) -> None:
        self.n += n

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass


def bar(iterable=None, *, total=None, desc: str = "", unit: str = "it", decimals: int | None = None):
    """A progress bar over ``iterable`` (or a manual one with ``total``): tqdm's on a terminal,
    heartbeat lines in a log, nothing with --quiet. ``decimals``: show the count and total
    with that many places (for float counts such as simulated seconds)."""
    if _watch is not None and desc:
        _watch.phase = desc
    if not enabled():
        made = _LogBar(total=total, desc=desc, unit=unit, decimals=decimals) if in_log() else _NoBar(total)
        if iterable is None:
            return made
        return _iterate(iterable, made)
    from tqdm import tqdm

    fmt = {}
    if decimals is not None and total is not None:
        d = int(decimals)
        fmt["bar_format"] = ("{desc}: {percentage:3.0f}%|{bar}| {n:.DF}/{total:.DF} {unit} "
                             "[{elapsed}<{remaining}]").replace("DF", f"{d}f")
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=True,
                **fmt)


def _iterate(iterable, made):
    for item in iterable:
        yield item
        made.update(1)
    made.close()


@contextmanager
def ticking(label: str, *, period_s: float = 0.5):
    """While the block runs, show ``... label  12 s`` on a terminal, updated in place
    (for long work with no natural steps to count); in a log a line every
    :data:`LOG_PERIOD_S`; nothing with --quiet."""
    if _watch is not None:
        _watch.phase = label
    if not enabled() and not in_log():
        yield
        return
    stop = threading.Event()
    start = clock()
    heartbeat = None if enabled() else Heartbeat(label)

    def tick():
        while not stop.wait(period_s):
            if heartbeat is not None:
                heartbeat.poll()
            else:
                print(f"\r... {label}  {clock() - start:5.0f} s", end="", file=sys.stderr, flush=True)

    thread = threading.Thread(target=tick, name="lfdia-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=1.0)
        if heartbeat is None:
            print(f"\r... {label}  done in {clock() - start:.0f} s", file=sys.stderr, flush=True)
        elif clock() - start >= heartbeat.period_s:  # a log that heard of the work hears it end
            print(f"... {label}: done in {clock() - start:.0f} s", file=sys.stderr, flush=True)


class StageProgress:
    """A progress callback ``(done, total)`` or ``(stage, done, total)`` for long
    staged work (the HAP map build): one bar per stage (see :func:`bar`)."""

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
