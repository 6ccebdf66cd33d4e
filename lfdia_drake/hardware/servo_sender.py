"""The lean 500 Hz servoJ sender: a thread that plays a short buffer of joint targets (issue 18, item 3).

The control Diagram (sequencer, CDMP, coupling, motion generator) runs at
its own control rate (100 Hz, the simulated run's period) and pushes one
joint target ``(t, q, gripper)`` per step into a bounded buffer. This
thread reads the arm every 2 ms, checks it, interpolates the buffer
linearly at its playback time ``t_play = t0 + (now - start) - delay``,
clamps the result (:func:`~lfdia_drake.hardware.safety.clamp_joint_command`:
position, velocity, acceleration, braking distance) and sends it with
``servoJ``. The Diagram stays at most ``delay`` ahead of the playback, so a
Python stall of the Diagram shorter than ``delay`` costs nothing; a longer
one empties the buffer: the playback then pauses at the newest target (its
clock slips by the stall, reported as ``paused_s``), the sender keeps
sending that target at 500 Hz (the clamp brakes the arm to it, the
controller sees no gap) and resumes where it paused once the Diagram
pushes again. A Diagram silent for ``starve_s`` stops the arm.

Safety stays here, at the sender, whatever the Diagram does: the clamp, the
stop on a controller fault, the watchdog on the sender's own ticks
(``deadline_s``) and on the controller clock (``stale_s``), and the
measured-vs-sent tracking-error stop (``max_tracking_error_rad``). Every
stop goes through :meth:`RtdeSession.stop` (servoStop, latched).

The thread is Python: it needs the GIL for each tick. While it runs, the
interpreter's switch interval is lowered to ``switch_interval_s`` so that a
Diagram step holding the GIL yields it within that time (Python's default
is 5 ms, more than two ticks).
"""

from __future__ import annotations

import bisect
import math
import operator
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.hardware.realtime import dedicated_core, realtime_thread, short_slice
from lfdia_drake.hardware.safety import StopReason, clamp_joint_command, stop_reason_from_status


#: how long after a controller state package arrives the sender's tick starts (s): the receive thread has parsed it
SYNC_AFTER_S = 0.0001


def wait_until(slot: float, spin_s: float) -> None:
    """Sleep until ``spin_s`` s before ``slot`` (a ``time.perf_counter`` time), then spin to it.

    The spin yields the GIL on every turn (``time.sleep(0)``): a spinning
    sender must not keep the Diagram's thread from running.
    """
    delay = slot - time.perf_counter()
    if delay > spin_s:
        time.sleep(delay - spin_s)
    while time.perf_counter() < slot:
        time.sleep(0)


@dataclass
class SenderStats:
    """What the sender did; times in s. ``cost`` the sender's own work per send (read, check, clamp,
    servoJ), ``jitter`` each tick's start minus its slot, ``gaps`` the time between two sends."""

    ticks: int = 0
    sent: int = 0
    clamped: int = 0
    missed: int = 0
    starved: int = 0
    paused_s: float = 0.0
    max_tracking_error_rad: float = 0.0
    cost: list = field(default_factory=list)
    jitter: list = field(default_factory=list)
    max_gap_s: float = 0.0


class ServoSender:
    """Plays pushed joint targets at ``session.config.period`` (500 Hz) in its own thread.

    ``slice_s`` (class attribute, s): the scheduler slice the loop asks for
    (:func:`~lfdia_drake.hardware.realtime.short_slice`); None here, where
    the GIL, not the scheduler, delays the thread; the sender process sets it.

    ``delay`` (s): how far the playback trails the newest target the
    Diagram may push (its stall budget); ``starve_s`` (s): how long the
    buffer may stay empty before the arm is stopped; ``max_tracking_error_rad``:
    the largest tolerated |measured - sent| of any joint (None: not checked).
    """

    slice_s: float | None = None

    def __init__(self, session, *, delay: float = 0.04, starve_s: float = 1.0,
                 max_tracking_error_rad: float | None = 0.3, spin_s: float = 0.0003,
                 realtime_priority: int | None = None, cpu: int | None = None, switch_interval_s: float = 0.0005):
        if not delay > 0.0 or not starve_s > 0.0:
            raise InputError(f"ServoSender: delay = {delay} s and starve_s = {starve_s} s must be > 0")
        self.session, self.delay, self.starve_s = session, float(delay), float(starve_s)
        self.max_tracking_error_rad = max_tracking_error_rad
        self.spin_s, self.realtime_priority, self.cpu = spin_s, realtime_priority, cpu
        self.switch_interval_s = switch_interval_s
        self.stats = SenderStats()
        self.realtime_applied = self.slice_applied = False
        self._times: list[float] = []
        self._targets: list = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._snapshot = None
        self._t0 = 0.0
        self._slip = 0.0
        self._start = None
        self._error: BaseException | None = None

    # -- the Diagram's side ----------------------------------------------------------------

    def push(self, t: float, q, gripper: float) -> None:
        """Append the target for Diagram time ``t`` (s): joints ``q`` (6,) rad, gripper opening m."""
        q = np.asarray(q, float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise HardwareError(f"joint target {q.tolist()} at t = {t:.3f} s must be 6 finite values, rad")
        with self._lock:
            if self._times and t <= self._times[-1]:
                return
            self._times.append(float(t))
            self._targets.append((q, float(gripper)))
            # bounded: only what the playback can still reach is kept
            keep = bisect.bisect_right(self._times, self.playback_time()) - 1
            if keep > 0:
                del self._times[:keep], self._targets[:keep]

    def snapshot(self):
        """The last state read: ``(q, qd, tcp_pose, tcp_force, status (3,), q_sent, v_sent, gripper (2,))``, arrays."""
        raw = self._snapshot
        return None if raw is None else tuple(np.array(x, float) for x in raw)

    def playback_time(self) -> float:
        """The Diagram time the sender plays now (s); before :meth:`start`, ``-inf``."""
        if self._start is None:
            return -np.inf
        return self._t0 + (time.perf_counter() - self._start) - self.delay - self._slip

    def may_step_to(self, t: float) -> bool:
        """True when the Diagram may compute its target for time ``t``: at most ``delay`` ahead of playback.

        Targets must come at most ``delay`` apart (a control period <= the
        delay, as ``RtdeStationConfig`` checks): while the playback pauses at
        the newest target, only a target within ``delay`` of it may be computed.
        """
        return t <= self.playback_time() + self.delay + 1e-9

    def buffered_until(self) -> float:
        with self._lock:
            return self._times[-1] if self._times else -np.inf

    # -- life cycle ------------------------------------------------------------------------

    def start(self, t0: float, q_start, gripper: float) -> None:
        """Start playing from Diagram time ``t0`` at ``q_start`` (the arm's configuration)."""
        self._prepare(t0, q_start, gripper)
        self._thread = threading.Thread(target=self._main, name="servo-sender", daemon=True)
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(self.switch_interval_s)
        self._thread.start()

    def _prepare(self, t0: float, q_start, gripper: float) -> None:
        """The buffer held at ``q_start`` up to ``t0``, the state read, the playback's clock started."""
        q_start = np.asarray(q_start, float)
        self._t0 = float(t0)
        with self._lock:
            # held from the playback's start to t0: the Diagram's first target (for t0 + its period) comes
            # within ``delay`` of the last one here, so it may always compute it (no wait on an empty buffer)
            self._times = [self._t0 - self.delay, self._t0]
            self._targets = [(q_start, float(gripper)), (q_start, float(gripper))]
        self._q_sent, self._v_sent = q_start.copy(), np.zeros(6)
        self._read()
        self._start = self._aligned_start(time.perf_counter())

    def _aligned_start(self, now: float) -> float:
        """The first slot, at or after ``now``, just after a controller state package arrives (SYNC_AFTER_S): each
        servoJ then reaches the controller in the middle of its cycle, not at its edge, where a little jitter
        would put two sends in one cycle and none in the next (what the controller counts as a missed cycle).
        The packages' wall-clock phase is taken from a few arrivals, watched for at most 8 periods; ``now`` when
        none came (a stalled controller: the watchdogs judge that)."""
        period, r = self.session.config.period, self.session.link.receive
        arrivals, last, end = [], r.getTimestamp(), now + 8 * period
        while len(arrivals) < 5 and time.perf_counter() < end:
            stamp = r.getTimestamp()
            if stamp != last:
                arrivals.append(time.perf_counter())
                last = stamp
        if not arrivals:
            return now
        # the circular mean of the arrival phases (an arrival near the period's wrap must not average to its middle)
        angles = [2.0 * math.pi * (a % period) / period for a in arrivals]
        phase = period * (math.atan2(sum(map(math.sin, angles)), sum(map(math.cos, angles))) / (2.0 * math.pi))
        t = time.perf_counter()
        return t + (phase + SYNC_AFTER_S - t) % period

    def join(self, timeout: float | None = None) -> None:
        """Stop the thread (after the stop the session latched, if any) and restore the switch interval."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            sys.setswitchinterval(self._switch)
        if self._error is not None:
            raise self._error

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- the thread --------------------------------------------------------------------------

    def _main(self) -> None:
        try:
            with dedicated_core(self.cpu), self._realtime() as applied, short_slice(self.slice_s) as self.slice_applied:
                self.realtime_applied = applied
                self._loop()
        except (RuntimeError, HardwareError) as exc:  # ur_rtde raises on a broken connection
            self.session.stop(StopReason.CONNECTION_LOST, detail=f"sender: {exc}")
        except BaseException as exc:  # noqa: BLE001 - kept for join() to re-raise in the caller's thread
            self._error = exc
            self.session.stop(StopReason.CONNECTION_LOST, detail=f"sender failed: {exc!r}")

    def _loop(self) -> None:
        s, c = self.session, self.session.config
        period, k, last_send, starved_since = c.period, 0, None, None
        # under SCHED_FIFO the sleep ends on time (no timer slack, nothing ordinary runs first): a spin would only
        # spend real-time budget, which Linux caps per core (kernel.sched_rt_runtime_us) for every FIFO thread there
        spin_s = 0.0 if self.realtime_applied else self.spin_s
        while not self._stop.is_set() and s.stop_reason is None:
            slot = self._start + k * period
            wait_until(slot, spin_s)
            begin = time.perf_counter()
            k += 1
            st = self.stats
            st.ticks += 1
            st.jitter.append(begin - slot)
            if begin - slot > period:
                st.missed += 1
                k = int((begin - self._start) / period) + 1  # skip the slots already past: no burst of sends
            request = self._poll()
            if request is not None:
                s.stop(*request)
                break
            fault = self._read()
            if fault is None:
                fault = s.watchdog.tick(begin, self._stamp)
            if fault is not None:
                s.stop(fault, detail=f"sender at t = {self.playback_time():.3f} s")
                break
            q_target, gripper, starving = self._target()
            if starving:
                st.starved += 1
                starved_since = begin if starved_since is None else starved_since
                if begin - starved_since > self.starve_s:
                    s.stop(StopReason.LOOP_OVERRUN, detail=f"no joint target from the Diagram for "
                                                           f"{begin - starved_since:.3f} s (starve_s {self.starve_s} s)")
                    break
            else:
                starved_since = None
            q, v, clamped = clamp_joint_command(q_target, self._q_sent, self._v_sent, period, c.limits)
            err = max(map(abs, map(operator.sub, self._q, self._q_sent.tolist())))  # floats: no small-array ops
            st.max_tracking_error_rad = max(st.max_tracking_error_rad, err)
            if self.max_tracking_error_rad is not None and err > self.max_tracking_error_rad:
                s.stop(StopReason.TRACKING_ERROR, detail=f"a measured joint {err:.3f} rad from the one sent "
                                                         f"(limit {self.max_tracking_error_rad:g} rad)")
                break
            with s.command_lock:  # a stop latched meanwhile (the Diagram's monitor, a signal): send nothing
                if not s.armed:
                    break
                ok = s.link.control.servoJ(q.tolist(), 0.5, 0.5, period, c.lookahead_time, c.gain)
            if not ok:
                s.stop(s.settled_fault() or StopReason.PROGRAM_STOPPED, detail="servoJ refused by the controller")
                break
            now = time.perf_counter()
            if last_send is not None:
                st.max_gap_s = max(st.max_gap_s, now - last_send)
            last_send = now
            self._q_sent, self._v_sent = q, v
            st.sent += 1
            st.clamped += int(clamped)
            if s.gripper is not None:
                s.gripper.command(gripper)
            st.cost.append(time.perf_counter() - begin)
            s.sent_count, s.clamped_count = st.sent, st.clamped
            s.max_tracking_error = st.max_tracking_error_rad

    def _realtime(self):
        """The real-time context of the loop: this thread alone (the process sender's child: all its threads)."""
        return realtime_thread(self.realtime_priority, what="the 500 Hz sender")

    def _poll(self):
        """Once per tick, before the read: ``(StopReason, detail)`` to stop with, or None (the process sender's
        child asks its parent and its signals here; the thread has nothing to ask)."""
        return None

    def _read(self):
        """Read the arm into the snapshot; the fault it shows, or None."""
        s = self.session
        if not s.link.connected():
            return StopReason.CONNECTION_LOST
        r = s.link.receive
        # plain lists, as ur_rtde returns them: converted to arrays only when the Diagram asks (snapshot(), 100 Hz),
        # not at every 500 Hz read (six small-array conversions cost more than the reads themselves)
        self._q = r.getActualQ()
        qd, tcp, force = r.getActualQd(), r.getActualTCPPose(), r.getActualTCPForce()
        runtime = r.getRuntimeState()  # before the safety bits: see UrRtdeDriver._read
        status = (r.getRobotMode(), r.getSafetyStatusBits(), runtime)
        self._stamp = r.getTimestamp()
        g = s.gripper.state() if s.gripper is not None else (0.0, 0.0)
        # q_sent / v_sent are replaced at each send, never changed in place: references suffice
        self._snapshot = (self._q, qd, tcp, force, status, self._q_sent, self._v_sent, g)
        return stop_reason_from_status(status[1], status[2])

    def _target(self):
        """``(q, gripper, starving)``: the buffer interpolated at the playback time; past the newest target the
        playback pauses there (the clock slips) and that target is held."""
        with self._lock:
            t = self.playback_time()
            times, targets = self._times, self._targets
            if t >= times[-1]:
                late = t - times[-1]
                self._slip += late
                self.stats.paused_s += late
                q, g = targets[-1]
                return q, g, late > 0.0
            i = bisect.bisect_right(times, t)
            if i == 0:
                q, g = targets[0]
                return q, g, False
            a = (t - times[i - 1]) / (times[i] - times[i - 1])
            (q0, g0), (q1, _) = targets[i - 1], targets[i]
            return q0 + a * (q1 - q0), g0, False
