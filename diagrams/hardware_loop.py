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

import gc
import time
from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.hardware.realtime import dedicated_core, keep_off_core, realtime_thread, rt_throttled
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
    # with a ServoSender (buffered): each Diagram step's cost (s), the longest gap between two sends (s),
    # the sends made from an empty buffer; ticks/cost/jitter are then the sender's
    diagram_step_s: np.ndarray | None = None
    max_send_gap_s: float | None = None
    starved_ticks: int = 0
    paused_s: float = 0.0  # how long the playback paused for a late Diagram (the run took that much longer)
    monitor: dict = field(default_factory=dict)  # the live run's check against the verified run, if any

    def summary(self) -> dict:
        c, j = self.tick_cost_s, self.tick_jitter_s
        pct = (lambda a, p: float(np.percentile(a, p)) if len(a) else 0.0)
        return {"stop_reason": self.stop_reason, "detail": self.detail, "duration_s": self.duration_s,
                "ticks": self.ticks, "sent": self.sent, "clamped": self.clamped, "missed_ticks": self.missed_ticks,
                "tick_cost_us": {"p50": 1e6 * pct(c, 50), "p99": 1e6 * pct(c, 99),
                                 "max": 1e6 * float(c.max()) if len(c) else 0.0},
                "tick_jitter_us": {"p50": 1e6 * pct(j, 50), "p99": 1e6 * pct(j, 99),
                                   "max": 1e6 * float(j.max()) if len(j) else 0.0},
                "max_tracking_error_rad": self.max_tracking_error_rad, "timing": self.timing,
                **self._buffered_summary()}

    def _buffered_summary(self) -> dict:
        if self.diagram_step_s is None:
            return {"monitor": self.monitor} if self.monitor else {}
        d = self.diagram_step_s
        pct = (lambda p: 1e6 * float(np.percentile(d, p)) if len(d) else 0.0)
        return {"diagram_step_us": {"p50": pct(50), "p99": pct(99), "max": 1e6 * float(d.max()) if len(d) else 0.0},
                "diagram_steps": int(len(d)), "max_send_gap_ms": 1e3 * (self.max_send_gap_s or 0.0),
                "starved_ticks": self.starved_ticks, "paused_s": self.paused_s, "monitor": self.monitor}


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
    missed ticks on a quiet machine (docs/benchmarks.md). With a control
    period (the buffered sender) ``spin_s`` stays 300 us on a core of its
    own too: the sender sleeps between sends and asks for a short scheduler
    slice, which on a loaded machine starts its ticks sooner than
    busy-waiting beside CPU-bound neighbours. ``on_tick(k)``, if
    given, is called after each tick (e.g. progress).
    """
    buffered = session is not None and session.config.control_period is not None  # None: a refusal test
    if spin_s is None:  # the buffered sender sleeps on its core too: a busy-waiting one competes with the load
        spin_s = period if cpu is not None and not buffered else DEFAULT_SPIN_S
    if not spin_s >= 0.0:
        raise InputError(f"run_hardware: spin_s = {spin_s} must be >= 0 s")
    if realtime_priority is not None and spin_s >= period and rt_throttled():
        raise InputError(f"run_hardware: realtime_priority = {realtime_priority} with spin_s = {spin_s} s "
                         "(busy-waiting the whole period): Linux would stop the loop for 50 ms every second "
                         "(kernel.sched_rt_runtime_us); sleep between ticks (a smaller spin_s) or drop the priority")
    if buffered:
        return _run_buffered(simulator, session, until=until, spin_s=spin_s, realtime_priority=realtime_priority,
                             cpu=cpu, on_tick=on_tick)
    with dedicated_core(cpu), realtime_thread(realtime_priority) as prioritised:
        run = _run(simulator, session, until=until, period=period, spin_s=spin_s, on_tick=on_tick)
    run.timing = {"period_s": period, "spin_s": spin_s, "cpu": cpu, "realtime_priority": realtime_priority,
                  "realtime_applied": prioritised, "command_latency_s": session.config.command_latency_s()}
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


def _run_buffered(simulator, session, *, until, spin_s, realtime_priority, cpu, on_tick) -> HardwareRun:
    """The Diagram at ``config.control_period``, a :class:`ServoSender` thread at ``config.period``.

    The Diagram computes its target for time t only once the sender's
    playback is within ``buffer_delay_s`` of t (it never runs further
    ahead); between steps this thread sleeps. The sender is real-time: its
    thread gets the core (``cpu``) and the priority; this thread runs at
    ``config.diagram_priority`` (SCHED_FIFO, below the sender's) when set,
    so that CPU-bound neighbours do not make the Diagram lag real time.
    """
    from lfdia_drake.hardware.servo_process import ProcessSender, sender_process_of
    from lfdia_drake.hardware.servo_sender import ServoSender

    c = session.config
    in_process = sender_process_of(session.link) is not None
    kind = ProcessSender if in_process else ServoSender
    sender = kind(session, delay=c.buffer_delay_s, starve_s=c.starve_s, max_tracking_error_rad=c.max_tracking_error_rad,
                  spin_s=spin_s, realtime_priority=realtime_priority, cpu=cpu)
    if c.diagram_priority is not None and (realtime_priority is None or c.diagram_priority >= realtime_priority):
        raise InputError(f"diagram_priority {c.diagram_priority} needs a sender's realtime_priority above it (have "
                         f"{realtime_priority}): a late Diagram must never hold a send back")
    with keep_off_core(cpu if in_process else None), \
            realtime_thread(c.diagram_priority, what="the control Diagram") as diagram_rt:
        # the sender process's core: none of this process's threads; this thread at the Diagram's priority
        run = _play_buffered(simulator, session, sender, until=until, on_tick=on_tick)
    run.timing = {"period_s": c.period, "control_period_s": c.control_period, "buffer_delay_s": c.buffer_delay_s,
                  "command_latency_s": c.command_latency_s(),
                  # under SCHED_FIFO the sender does not spin before its slots (ServoSender._loop)
                  "spin_s": 0.0 if sender.realtime_applied else spin_s, "cpu": cpu,
                  "realtime_priority": realtime_priority,
                  "realtime_applied": sender.realtime_applied, "sender": "process" if in_process else "thread",
                  "slice_s": sender._args["slice_s"] if in_process else None, "slice_applied": sender.slice_applied,
                  "memory_locked": bool(getattr(sender, "memory_locked", False)),
                  "diagram_priority": c.diagram_priority, "diagram_realtime_applied": diagram_rt}
    return run


def _play_buffered(simulator, session, sender, *, until, on_tick) -> HardwareRun:
    c = session.config
    cp, t0 = c.control_period, simulator.get_context().get_time()
    n = int(round(until / cp))
    steps = np.zeros(n)
    g0 = session.gripper.state()[0] if session.gripper is not None else 0.0
    # what exists now (the Diagram, pydrake, the plan) is never garbage: out of the collector's scans, so that
    # a full collection in the Diagram's thread (GIL held) stays short. No gc.collect() here: the controller's
    # RTDE watchdog is armed and waits for the first servoJ (the caller collects before the moveJ)
    gc.freeze()
    start, k, interrupt = time.perf_counter(), 0, None
    try:
        sender.start(t0, session.link.receive.getActualQ(), g0)
        session.sender = sender
        while k < n and session.stop_reason is None:
            while not sender.may_step_to(t0 + k * cp) and session.stop_reason is None:
                time.sleep(0.0005)
            begin = time.perf_counter()
            simulator.AdvanceTo(t0 + (k + 1) * cp)
            steps[k] = time.perf_counter() - begin
            k += 1
            if on_tick is not None:
                on_tick(k)
        # the last targets still in the buffer are played before the run ends
        while session.stop_reason is None and sender.playback_time() < sender.buffered_until() and sender.alive():
            time.sleep(0.002)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM/SIGHUP: stop the arm first
        interrupt = exc
        session.stop(StopReason.INTERRUPTED, detail=interrupt_detail(exc))
    finally:
        sender.join(5.0)
        session.sender = None
        gc.unfreeze()
    if session.stop_reason is None:
        session.stop(StopReason.FINISHED)
    st = sender.stats
    return HardwareRun(stop_reason=session.stop_reason.value, detail=session.stop_detail,
                       duration_s=time.perf_counter() - start, ticks=st.ticks, sent=st.sent, clamped=st.clamped,
                       missed_ticks=st.missed, tick_cost_s=np.array(st.cost), tick_jitter_s=np.array(st.jitter),
                       max_tracking_error_rad=st.max_tracking_error_rad, interrupt=interrupt,
                       diagram_step_s=steps[:k], max_send_gap_s=st.max_gap_s, starved_ticks=st.starved,
                       paused_s=st.paused_s)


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
