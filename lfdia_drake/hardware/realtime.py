"""Real-time scheduling of the hardware loop's thread (Linux ``SCHED_FIFO``).

A 2 ms loop under the default scheduler shares its core fairly with every
other runnable thread, so a busy machine delays its ticks. ``SCHED_FIFO``
at a priority above the ordinary threads lets the loop preempt them as soon
as its sleep ends (ur_rtde does the same for its own threads with its
``rt_priority`` argument). It needs the privilege to do so (root or
``CAP_SYS_NICE``, or an ``rtprio`` limit in ``/etc/security/limits.conf``);
without it the loop runs as before, with a warning.

Keep such a loop sleeping between ticks: Linux throttles real-time threads
that do not yield (by default they get at most 950 ms of each second), and
a busy-waiting FIFO thread would be stopped for 50 ms every second.
"""

from __future__ import annotations

import contextlib
import os
import warnings

from lfdia_drake.common.errors import InputError, LfdiaWarning


def _limits() -> tuple[int, int]:
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


@contextlib.contextmanager
def realtime_thread(priority: int | None):
    """Run the body with the calling thread under ``SCHED_FIFO`` at ``priority`` (None: unchanged).

    Yields True when the policy was applied, False when the system refused
    it (a :class:`LfdiaWarning` says why). The thread's previous policy and
    priority are restored afterwards.
    """
    if priority is None:
        yield False
        return
    if not hasattr(os, "SCHED_FIFO"):
        warnings.warn("real-time scheduling is not available on this system; the loop runs unprioritised",
                      LfdiaWarning, stacklevel=3)
        yield False
        return
    lo, hi = _limits()
    if not lo <= int(priority) <= hi:
        raise InputError(f"realtime_priority = {priority} must be in {lo}..{hi} (SCHED_FIFO)")
    before = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except OSError as exc:
        warnings.warn(f"SCHED_FIFO priority {priority} refused ({exc.strerror}); the loop runs unprioritised "
                      "(needs root, CAP_SYS_NICE or an rtprio limit)", LfdiaWarning, stacklevel=3)
        yield False
        return
    try:
        yield True
    finally:
        os.sched_setscheduler(0, before[0], before[1])
