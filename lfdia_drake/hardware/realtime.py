"""Real-time scheduling of the hardware loop's thread: ``SCHED_FIFO``, and a core of its own (Linux).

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

A loop that busy-waits instead wants a core of its own
(:func:`dedicated_core`): the loop thread is pinned to one core and every
other thread of the process (ur_rtde's receive threads among them) is moved
off it, so nothing of ours competes for that core.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import warnings

from lfdia_drake.common.errors import InputError, LfdiaWarning


_RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)


def policy_of(tid: int = 0) -> int:
    """The scheduling policy of thread ``tid`` (0: the caller) without the reset-on-fork flag."""
    return os.sched_getscheduler(tid) & ~_RESET_ON_FORK


def _limits() -> tuple[int, int]:
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


@contextlib.contextmanager
def realtime_thread(priority: int | None, *, what: str = "the loop"):
    """Run the body with the calling thread under ``SCHED_FIFO`` at ``priority`` (None: unchanged).

    Yields True when the policy was applied, False when the system refused
    it (a one-line :class:`LfdiaWarning` says why, naming ``what`` runs
    unprioritised). The thread's previous policy and priority are restored
    afterwards. Threads started inside the body do *not* keep the policy:
    it is set with ``SCHED_RESET_ON_FORK``, which Linux applies to every task
    cloned from the thread, threads as well as processes; a thread of a
    real-time process sets its own (:func:`realtime_target`).
    """
    if priority is None:
        yield False
        return
    if not hasattr(os, "SCHED_FIFO"):
        warnings.warn(f"real-time scheduling is not available on this system; {what} runs unprioritised",
                      LfdiaWarning, stacklevel=3)
        yield False
        return
    lo, hi = _limits()
    if not lo <= int(priority) <= hi:
        raise InputError(f"realtime_priority = {priority} must be in {lo}..{hi} (SCHED_FIFO)")
    before = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        # reset on fork: a process started from here (a CPU-bound helper, a compiler) must not inherit a real-time
        # policy that would let it take a core from everything else; threads started here start SCHED_OTHER too
        os.sched_setscheduler(0, os.SCHED_FIFO | _RESET_ON_FORK, os.sched_param(int(priority)))
    except OSError as exc:
        warnings.warn(f"SCHED_FIFO priority {priority} refused ({exc.strerror}); {what} runs unprioritised "
                      "(needs root, CAP_SYS_NICE or an rtprio limit)", LfdiaWarning, stacklevel=3)
        yield False
        return
    try:
        yield True
    finally:
        os.sched_setscheduler(0, before[0], before[1])


def realtime_target(priority: int | None, target, *, what: str = "a thread"):
    """``target`` wrapped to run under :func:`realtime_thread` ``(priority)`` in the thread that calls it (None:
    ``target`` itself): the body of each thread a real-time process starts.

    The threads of a real-time process must all be real-time, not only its
    loop: a thread under the ordinary scheduler that holds the GIL (or a
    lock the loop takes) is preempted by every CPU-bound neighbour, and the
    loop waits for it as long (a priority inversion through the GIL). A
    thread started from a real-time thread does not inherit its policy
    (``SCHED_RESET_ON_FORK``), so each sets its own when it starts.
    """
    if priority is None:
        return target

    @functools.wraps(target)
    def run(*args, **kwargs):
        with realtime_thread(priority, what=what):
            return target(*args, **kwargs)

    return run


@contextlib.contextmanager
def realtime_process(priority: int | None, *, what: str = "the loop"):
    """:func:`realtime_thread` for the calling thread, and every other thread of the process (those alive now)
    under ``SCHED_FIFO`` at the same priority for the body; each thread's policy is restored afterwards.

    For a process that is all real-time loop (the sender process): ur_rtde's
    receive threads, started when it connected, deliver the state the loop
    reads; left to the ordinary scheduler they starve beside CPU-bound
    neighbours and the loop sees a controller clock that stands still.
    """
    with realtime_thread(priority, what=what) as applied:
        saved = {}
        if applied:
            for tid in _other_threads():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    saved[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
                    os.sched_setscheduler(tid, os.SCHED_FIFO | _RESET_ON_FORK, os.sched_param(int(priority)))
        try:
            yield applied
        finally:
            for tid, (policy, param) in saved.items():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.sched_setscheduler(tid, policy, param)


def lock_memory() -> bool:
    """Lock this process's pages in RAM, present and future (``mlockall``), so that a real-time loop never waits
    for a page fault; True when locked, False when the system refused (too low ``ulimit -l``, no privilege):
    then nothing changes and the caller runs as before."""
    import ctypes

    MCL_CURRENT, MCL_FUTURE = 1, 2
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0
    except (OSError, AttributeError):
        return False


def rt_throttled() -> bool:
    """True when Linux limits real-time threads to part of each second (``kernel.sched_rt_runtime_us`` != -1)."""
    try:
        with open("/proc/sys/kernel/sched_rt_runtime_us") as f:
            return int(f.read()) >= 0
    except (OSError, ValueError):
        return True


def _other_threads() -> list[int]:
    me = threading.get_native_id()
    return [int(t) for t in os.listdir("/proc/self/task") if int(t) != me]


def check_loop_cpu(cpu: int, *, name: str = "loop_cpu") -> set[int]:
    """The cores left to the other threads when the loop takes ``cpu``; InputError naming ``name`` if it cannot."""
    if not hasattr(os, "sched_setaffinity") or not os.path.isdir("/proc/self/task"):
        raise InputError(f"{name} = {cpu}: pinning threads to cores needs Linux")
    allowed = os.sched_getaffinity(0)
    if cpu not in allowed:
        raise InputError(f"{name} = {cpu} is not one of the cores this process may use {sorted(allowed)}")
    if not allowed - {cpu}:
        raise InputError(f"{name} = {cpu}: the process may use no other core for its other threads")
    return allowed - {cpu}


@contextlib.contextmanager
def dedicated_core(cpu: int | None):
    """Run the body with the calling thread pinned to core ``cpu`` and the process's other threads off it.

    None changes nothing. ``cpu`` must be one of the cores the process may
    use, and at least one other must remain for the other threads (an
    :class:`InputError` names the value otherwise). Threads started inside
    the body inherit the caller's core. Every affinity is restored
    afterwards (of the threads still alive). Yields the set of cores left to
    the other threads.
    """
    if cpu is None:
        yield None
        return
    rest = check_loop_cpu(cpu)
    me = threading.get_native_id()
    plan = [(me, lambda _: {cpu}), *((tid, lambda cores: cores - {cpu} or rest) for tid in _other_threads())]
    with _affinities(plan):
        yield rest


@contextlib.contextmanager
def keep_off_core(cpu: int | None):
    """Run the body with every thread of this process (those alive now) off core ``cpu``; None changes nothing.

    For a loop that runs in another process on that core (the sender
    process, :mod:`lfdia_drake.hardware.servo_process`): nothing of this
    process competes with it there. Affinities are restored afterwards.
    """
    if cpu is None:
        yield None
        return
    rest = check_loop_cpu(cpu)
    plan = [(tid, lambda cores: cores - {cpu} or rest) for tid in [threading.get_native_id(), *_other_threads()]]
    with _affinities(plan):
        yield rest


@contextlib.contextmanager
def _affinities(plan):
    """Give each thread of ``plan`` (``(native thread id, new_cores(old_cores))`` pairs) its new cores for the
    body; every affinity changed is restored afterwards (threads that ended meanwhile are skipped)."""
    saved = {}
    try:
        for tid, new_cores in plan:
            with contextlib.suppress(ProcessLookupError):  # a thread that just ended
                saved[tid] = os.sched_getaffinity(tid)
                os.sched_setaffinity(tid, new_cores(saved[tid]))
        yield
    finally:
        for tid, cores in saved.items():
            with contextlib.suppress(ProcessLookupError):
                os.sched_setaffinity(tid, cores)


_SCHED_ATTR = "IIQiIQQQ"  # struct sched_attr up to sched_period (SCHED_ATTR_SIZE_VER0, 48 bytes)
_SYS_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274}
_SYS_SCHED_GETATTR = {"x86_64": 315, "aarch64": 275}


def _sched_attr(call: str, attr: bytes | None = None):
    import ctypes
    import platform
    import struct

    nr = (_SYS_SCHED_SETATTR if call == "set" else _SYS_SCHED_GETATTR).get(platform.machine())
    if nr is None:
        raise OSError(38, "sched_setattr: unknown system call number on this machine")
    libc = ctypes.CDLL(None, use_errno=True)
    size = struct.calcsize(_SCHED_ATTR)
    buf = ctypes.create_string_buffer(attr if attr is not None else size, size)
    args = (nr, 0, buf, 0) if call == "set" else (nr, 0, buf, size, 0)
    if libc.syscall(*args) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err))
    return struct.unpack(_SCHED_ATTR, buf.raw)


@contextlib.contextmanager
def short_slice(slice_s: float | None):
    """Run the body with the calling thread asking the scheduler for time slices of ``slice_s`` s (Linux >= 6.12).

    Linux's EEVDF scheduler lets a waking thread whose requested slice is
    shorter than the running one's preempt it at once (``sched_setattr``
    with ``sched_runtime`` on a normal thread; no privilege needed, 0.1 to
    100 ms). A 2 ms loop that sleeps between ticks then starts its tick when
    its sleep ends, not when a CPU-bound neighbour's 1.4 ms slice (the
    default on 2 cores) runs out. Yields True when applied, False when the
    kernel has no such setting (older kernels take the value and ignore it:
    then True says only that it was accepted). None changes nothing.
    """
    if slice_s is None:
        yield False
        return
    if not 1e-4 <= slice_s <= 0.1:
        raise InputError(f"slice_s = {slice_s} s must be in [0.0001, 0.1] (the kernel's range)")
    import struct

    try:
        before = _sched_attr("get")
        size, policy, flags, nice, prio, _, deadline, period = before
        if policy != 0:  # SCHED_FIFO/RR (realtime_thread) need no slice; SCHED_OTHER only
            yield False
            return
        _sched_attr("set", struct.pack(_SCHED_ATTR, struct.calcsize(_SCHED_ATTR), 0, 0, nice, 0,
                                       int(slice_s * 1e9), 0, 0))
    except OSError as exc:
        warnings.warn(f"a {slice_s * 1e3:g} ms scheduler slice refused ({exc.strerror}); the loop runs with the "
                      "default slice", LfdiaWarning, stacklevel=3)
        yield False
        return
    try:
        yield True
    finally:
        with contextlib.suppress(OSError):
            _sched_attr("set", struct.pack(_SCHED_ATTR, struct.calcsize(_SCHED_ATTR), 0, 0, nice, 0,
                                           before[5], 0, 0))
