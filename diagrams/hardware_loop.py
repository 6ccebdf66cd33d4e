"""Running a Diagram that contains the hardware station, one 2 ms tick at a time, in real time.

Each tick advances the Simulator by one period, which runs the driver's
update (read state, check, clamp, servoJ) and whatever the user's Diagram
computes; the loop then sleeps to the next slot. Tick cost and start jitter
are recorded; a tick starting a whole period late counts as missed. The
run ends at ``until``, on the first fault the session latched, or on
Ctrl-C, SIGTERM or SIGHUP (any KeyboardInterrupt: the arm is stopped with
``servoStop`` first, the interrupt is kept in :attr:`HardwareRun.interrupt`
for the caller to re-raise once it has written its report).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.hardware.realtime import dedicated_core, realtime_thread, rt_throttled
from lfdia_drake.hardware.safety import StopReason

#: default busy-wait before each slot (s): ur_rtde's slack in its own waitPeriod
DEFAULT_SPIN_S = 0.0003


@dataclass
class HardwareRun:
    """Outcome of :func:`run_hardware`; times in s, errors in rad."""

    stop_reason: str
    detail: str
    duration_s: float
    ticks: int
    sent: int
    clamped: int
    missed_ticks: int
    tick_cost_s: np.ndarray
    tick_jitter_s: np.ndarray
    max_tracking_error_rad: float
    timing: dict = field(default_factory=dict)  # how the loop waited: spin_s, cpu, realtime_priority (applied?)
    interrupt: BaseException | None = None  # the KeyboardInterrupt (Ctrl-C, a signal) that ended the run, if any

    def summary(self) -> dict:
        c, j = self.tick_cost_s, self.tick_jitter_s
        pct = (lambda a, p: float(np.percentile(a, p)) if len(a) else 0.0)
        return {"stop_reason": self.stop_reason, "detail": self.detail, "duration_s": self.duration_s,
                "ticks": self.ticks, "sent": self.sent, "clamped": self.clamped, "missed_ticks": self.missed_ticks,
                "tick_cost_us": {"p50": 1e6 * pct(c, 50), "p99": 1e6 * pct(c, 99),
                                 "max": 1e6 * float(c.max()) if len(c) else 0.0},
                "tick_jitter_us": {"p50": 1e6 * pct(j, 50), "p99": 1e6 * pct(j, 99),
                                   "max": 1e6 * float(j.max()) if len(j) else 0.0},
                "max_tracking_error_rad": self.max_tracking_error_rad, "timing": self.timing}


def wait_until(slot: float, spin_s: float) -> None:
    """Sleep until ``spin_s`` s before ``slot`` (a ``time.perf_counter`` time), then busy-wait to it.

    The sleep gives the core away; the busy-wait ends the wait on time
    (ur_rtde's ``waitPeriod`` does the same with 300 us plus the cycle's
    own duration). ``spin_s`` >= the period never sleeps: the loop keeps its
    core, and on a virtual machine its code stays in cache, which makes a
    tick several times cheaper than after a sleep (docs/benchmarks.md).
    """
    delay = slot - time.perf_counter()
    if delay > spin_s:
        time.sleep(delay - spin_s)
    while time.perf_counter() < slot:
        pass


def run_hardware(simulator, session, *, until: float, period: float = 0.002, spin_s: float | None = None,
                 realtime_priority: int | None = None, cpu: int | None = None, on_tick=None) -> HardwareRun:
    """Advance ``simulator`` (already initialised) in real time until ``until`` s of Diagram time.

    Each tick waits for its slot with :func:`wait_until`: it sleeps, then
    busy-waits the last ``spin_s`` s (default None: 300 us, ur_rtde's own
    slack). ``spin_s = period`` never sleeps: on a core of its own a tick is
    then about half as dear (its code stays in cache), but on a shared
    machine the scheduler preempts a thread that never yields and ticks are
    missed (docs/benchmarks.md). ``realtime_priority`` runs the loop thread
    under ``SCHED_FIFO`` (:func:`~lfdia_drake.hardware.realtime.realtime_thread`),
    which on a loaded machine cuts the missed ticks most; keep it sleeping
    (Linux throttles a real-time thread that never yields, and such a
    combination is refused while the kernel's throttling is on). ``cpu``
    gives the loop a core of its own
    (:func:`~lfdia_drake.hardware.realtime.dedicated_core`) and then
    busy-waits the whole period unless ``spin_s`` says otherwise: the fewest
    missed ticks on a quiet machine (docs/benchmarks.md). ``on_tick(k)``, if
    given, is called after each tick (e.g. progress).
    """
    if spin_s is None:
        spin_s = period if cpu is not None else DEFAULT_SPIN_S
    if not spin_s >= 0.0:
        raise InputError(f"run_hardware: spin_s = {spin_s} must be >= 0 s")
    if realtime_priority is not None and spin_s >= period and rt_throttled():
        raise InputError(f"run_hardware: realtime_priority = {realtime_priority} with spin_s = {spin_s} s "
                         "(busy-waiting the whole period): Linux would stop the loop for 50 ms every second "
                         "(kernel.sched_rt_runtime_us); sleep between ticks (a smaller spin_s) or drop the priority")
    with dedicated_core(cpu), realtime_thread(realtime_priority) as prioritised:
        run = _run(simulator, session, until=until, period=period, spin_s=spin_s, on_tick=on_tick)
    run.timing = {"period_s": period, "spin_s": spin_s, "cpu": cpu, "realtime_priority": realtime_priority,
                  "realtime_applied": prioritised}
    return run


def _run(simulator, session, *, until, period, spin_s, on_tick) -> HardwareRun:
    n = int(round(until / period))
    cost, jitter = np.zeros(n), np.zeros(n)
    t0 = simulator.get_context().get_time()
    start = time.perf_counter()
    k = 0
    try:
        while k < n and session.stop_reason is None:
            slot = start + k * period
            wait_until(slot, spin_s)
            begin = time.perf_counter()
            jitter[k] = begin - slot
            simulator.AdvanceTo(t0 + (k + 1) * period)
            cost[k] = time.perf_counter() - begin
            k += 1
            if on_tick is not None:
                on_tick(k)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP (the CLI's Terminated): stop the arm first
        interrupt = exc
        session.stop(StopReason.INTERRUPTED, detail=interrupt_detail(exc))
    else:
        interrupt = None
    if session.stop_reason is None:
        session.stop(StopReason.FINISHED)
    cost, jitter = cost[:k], jitter[:k]
    return HardwareRun(stop_reason=session.stop_reason.value, detail=session.stop_detail,
                       duration_s=time.perf_counter() - start, ticks=k, sent=session.sent_count,
                       clamped=session.clamped_count, missed_ticks=int(np.sum(jitter > period)),
                       tick_cost_s=cost, tick_jitter_s=jitter, max_tracking_error_rad=session.max_tracking_error,
                       interrupt=interrupt)


def interrupt_detail(exc: BaseException) -> str:
    """What interrupted: "SIGTERM" / "SIGHUP" for a signal (an exception with ``signum``), else "Ctrl-C"."""
    import signal

    signum = getattr(exc, "signum", None)
    if signum is None:
        return "Ctrl-C"
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"
