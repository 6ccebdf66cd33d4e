"""The 500 Hz servoJ sender in a process of its own (issue 18, item 3).

A sender thread in the Diagram's process needs the GIL for every 2 ms tick
and waits for it while a Diagram step holds it (15 to 108 ms at p99 on a
loaded 2-core machine, docs/benchmarks.md). Here the sender is a child
process, started with the ``spawn`` context (a fresh interpreter: never a
fork of a process that runs Drake's and ur_rtde's threads). The child owns
ur_rtde's control, IO and a receive interface and runs the very loop of
:class:`~lfdia_drake.hardware.servo_sender.ServoSender` (read, check, clamp,
servoJ; its controller-fault stop, own-tick deadline, stale controller
clock, tracking-error and starvation stops) in its main thread, where no
other Python thread competes for its GIL.

Between the two processes (one writer per field, no locks):

- the Diagram's joint targets ``(t, q, gripper)`` go into a ring of
  :data:`RING` slots in shared memory, each slot stamped with its index
  (written last) so the child never takes a half-written one;
- the child publishes what it read (q, qd, TCP pose and wrench, status,
  what it sent, the gripper), its playback time and its counters under a
  sequence counter (a seqlock: odd while writing);
- a stop is a request word the parent sets; the child answers with its
  latched stop reason, whether the controller acknowledged the servoStop,
  and a detail text;
- everything else (moveJ to the start, setWatchdog, start streaming, the
  statistics, stopScript, disconnect) is a call over a ``Pipe``, made only
  from the parent's main thread, answered in order. From setWatchdog to the
  stream the child kicks the controller's watchdog (kickWatchdog, every
  20 ms at most): the parent prepares its Diagram meanwhile, and an ordinary
  process beside CPU hogs can take longer than the watchdog's period.

The child stops the arm (servoStop, latched, reported) when the parent asks,
when the parent ends streaming, when SIGTERM or SIGHUP reaches the child,
and when the parent is gone (its pid is no longer the child's parent,
checked every tick and every 10 ms while idle; or the pipe's end); then it
stops the control script, disconnects and exits. The child runs in a
session of its own (``setsid``): with autogroup scheduling the kernel
shares the CPU between sessions before tasks, so the sender is not weighed
against each CPU-bound process of the operator's session, and a terminal's
Ctrl-C or hangup reaches the parent only, which asks for the stop (SIGINT is
ignored in the child all the same).
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
import struct
import threading
import time
from multiprocessing import shared_memory

import numpy as np

from lfdia_drake.common.errors import HardwareError
from lfdia_drake.hardware.connection import RtdeLink, open_rtde
from lfdia_drake.hardware.gripper import DigitalOutputGripper, DigitalOutputMapping
from lfdia_drake.hardware.realtime import lock_memory, realtime_process, realtime_target
from lfdia_drake.hardware.safety import DeadlineWatchdog, JointLimits, StopReason, read_fault, settled_fault
from lfdia_drake.hardware.servo_sender import SenderStats, ServoSender

#: the sender process's SCHED_FIFO priority by default (``lfdia reproduce --backend rtde``): above a local
#: ``lfdia ur-sim``'s 80, so that a stand-in step on the sender's core cannot hold a send back (the stand-in moves to
#: the other core); its loop and ur_rtde's receive threads run there, its memory locked
DEFAULT_PRIORITY = 90
#: what the sender's receive interface subscribes to: what its tick reads (ServoSender._read, read_fault, the
#: gripper's state), no more -- a full recipe (about 60 variables at 500 Hz) costs its real-time receive thread a
#: quarter of a core on a small PC
SENDER_VARIABLES = ("timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "actual_TCP_force", "robot_mode",
                    "safety_status_bits", "runtime_state", "actual_digital_output_bits")
#: joint-target slots in the ring: at 100 Hz 2.56 s, far more than the sender's buffer delay lets the Diagram lead
RING = 256
_SLOT = 9  # t, q (6), gripper opening, the slot's index (written last)
_STOPS = list(StopReason)
_DETAIL_BYTES = 512
#: the longest wait (s) for a servoStop's answer before the script is stopped all the same
SETTLE_S = 10.0
#: how often (s) the child kicks the controller's RTDE watchdog between setWatchdog and the stream (at most)
WATCHDOG_KICK_S = 0.02
#: the scheduler slice (s) the sender process's loop asks for (realtime.short_slice): shorter than a CPU-bound
#: neighbour's, longer than a tick's own work, so a tick starts when its sleep ends and is rarely cut
SLICE_S = 0.0002

# control words: parent-written (targets written, stop request, its deceleration, end streaming), then child-written
_W, _REQ_STOP, _REQ_DECEL, _REQ_END = 0, 1, 2, 3
_STATE, _STOP_CODE, _STOP_ACK, _READ, _CONNECTED, _BEAT = 4, 5, 6, 7, 8, 9
IDLE, STREAMING, STOPPED, CLOSED = 0.0, 1.0, 2.0, 3.0
#: the published state, seqlocked: name -> size
_FIELDS = (("seq", 1), ("q", 6), ("qd", 6), ("tcp", 6), ("force", 6), ("status", 3), ("q_sent", 6),
           ("v_sent", 6), ("gripper", 2), ("stamp", 1), ("play_t", 1), ("ticks", 1), ("sent", 1),
           ("clamped", 1), ("missed", 1), ("starved", 1), ("paused_s", 1), ("max_err", 1), ("max_gap", 1))
_PUB = 16
_OFF = {}
_n = _PUB
for _name, _size in _FIELDS:
    _OFF[_name] = slice(_n, _n + _size)
    _n += _size
_RING0 = _n
_FLOATS = _RING0 + RING * _SLOT
_PUBLISHED = struct.Struct(f"={_RING0 - _OFF['seq'].start - 1}d")  # what publish() writes after the seq word


@dataclasses.dataclass(frozen=True)
class SenderConfig:
    """What the sender process needs of ``RtdeStationConfig`` (SI units), without Drake."""

    period: float = 0.002
    lookahead_time: float = 0.1
    gain: float = 300.0
    limits: JointLimits = dataclasses.field(default_factory=JointLimits)
    deadline_s: float = 0.02
    stale_s: float = 0.05
    stop_wait_s: float = 1.0
    realtime_priority: int | None = None  # the stream's SCHED_FIFO priority; set: the memory is locked at connect


class _Shared:
    """The shared block: float64 words and the detail text."""

    def __init__(self, shm):
        self.shm = shm
        self.f = np.ndarray((_FLOATS,), np.float64, buffer=shm.buf)
        self.detail = shm.buf[8 * _FLOATS:8 * _FLOATS + _DETAIL_BYTES]

    def field(self, name):
        return self.f[_OFF[name]]

    def write_detail(self, text: str) -> None:
        raw = text.encode("utf-8", "replace")[:_DETAIL_BYTES - 1]
        self.detail[:len(raw)] = raw
        self.detail[len(raw)] = 0

    def read_detail(self) -> str:
        raw = bytes(self.detail)
        return raw.split(b"\0", 1)[0].decode("utf-8", "replace")

    def release(self) -> None:
        del self.f
        self.detail.release()
        self.shm.close()


# -- the child ---------------------------------------------------------------------------------------------------


class _ChildSession:
    """The sender's view of the connection in the child (what ServoSender calls on its session): stops the arm
    once with servoStop, latches the reason and publishes it."""

    def __init__(self, link: RtdeLink, config: SenderConfig, gripper, shared: _Shared):
        self.link, self.config, self.gripper, self.shared = link, config, gripper, shared
        self.armed = False
        self.stop_reason, self.stop_detail = None, ""
        self.watchdog = DeadlineWatchdog(deadline_s=config.deadline_s, stale_s=config.stale_s)
        self.command_lock = threading.RLock()
        self.sent_count = self.clamped_count = 0
        self.max_tracking_error = 0.0
        self.deceleration = 4.0
        self._stopping = None  # the servoStop call, while the controller has not answered it
        self.memory_locked = False  # mlockall done (lock_memory), with a real-time stream
        self.realtime_applied = None  # the child under SCHED_FIFO since it connected (None: not asked for)
        self.kick_period_s = None  # set with the controller's watchdog: how often it is kicked while not streaming
        self._last_kick = 0.0

    def settle(self, timeout_s: float = SETTLE_S) -> None:
        """Wait for an unanswered servoStop before any other command: a stopScript sent meanwhile would
        overwrite the stop in the controller's command register before a slow controller read it."""
        if self._stopping is not None:
            self._stopping.join(timeout_s)

    def read_fault(self):
        return read_fault(self.link)

    def keep_watchdog(self, now: float) -> None:
        """Kick the controller's RTDE watchdog while armed and not streaming (between setWatchdog and the first
        servoJ, every servoJ kicks it): the Diagram's process prepares its stream meanwhile, and it is ordinary;
        beside CPU hogs it took longer than the watchdog's period and the controller stopped the program before
        the first servoJ. This process is the control client the watchdog watches, and it is alive."""
        if self.kick_period_s is None or now - self._last_kick < self.kick_period_s:
            return
        with self.command_lock:
            if self.armed and self.stop_reason is None:
                self.link.control.kickWatchdog()
                self._last_kick = now

    def settled_fault(self, wait_s: float = 0.02):
        return settled_fault(self.link, self.config.period, wait_s)

    def stop(self, reason: StopReason, detail: str = "") -> None:
        """servoStop once (its acknowledgement awaited at most ``stop_wait_s``), latched and published."""
        with self.command_lock:
            if self.stop_reason is not None:
                return
            self.stop_reason, self.stop_detail = reason, detail
            was_armed, self.armed = self.armed, False
        acked = -1.0
        if was_armed and reason is not StopReason.CONNECTION_LOST:
            done = []
            # real-time like the loop that asks for it (a thread does not inherit SCHED_FIFO with reset-on-fork):
            # an ordinary thread would wait behind every CPU hog before the stop even left for the controller
            priority = self.config.realtime_priority if self.realtime_applied else None
            worker = threading.Thread(target=realtime_target(
                priority, lambda: done.append(_quiet(self.link.control.servoStop, self.deceleration)),
                what="the sender's servoStop"), daemon=True)
            worker.start()
            self._stopping = worker
            worker.join(self.config.stop_wait_s)
            acked = 1.0 if done and done[0] else 0.0
            if worker.is_alive():
                note = "servoStop not acknowledged (the controller's watchdog stops the program)"
                self.stop_detail = f"{detail}; {note}" if detail else note
        sh = self.shared
        sh.write_detail(self.stop_detail)
        sh.f[_STOP_ACK] = acked
        sh.f[_STOP_CODE] = _STOPS.index(reason)
        sh.f[_STATE] = STOPPED


def _quiet(fn, *args):
    try:
        return fn(*args)
    except RuntimeError:
        return False


class _ChildSender(ServoSender):
    """The ServoSender loop fed from the shared ring; publishes each read; asks its parent and signals each tick."""

    def __init__(self, session: _ChildSession, parent_pid: int, signalled: list, **kw):
        super().__init__(session, **kw)
        self.sh, self.parent_pid, self.signalled = session.shared, parent_pid, signalled
        self._next = int(self.sh.f[_W])  # targets already in the ring before the start are not played

    def _realtime(self):
        """The whole sender process real-time: the loop and ur_rtde's receive threads, which deliver what it reads
        (ordinary threads starve beside CPU-bound neighbours: the controller clock then seems to stand still)."""
        return realtime_process(self.realtime_priority, what="the 500 Hz sender process")

    def _poll(self):
        f = self.sh.f
        if self.signalled:
            return StopReason.INTERRUPTED, f"{signal.Signals(self.signalled[0]).name} to the sender process"
        if os.getppid() != self.parent_pid:
            return StopReason.INTERRUPTED, f"the control process (pid {self.parent_pid}) ended"
        if f[_REQ_STOP]:
            self.session.deceleration = float(f[_REQ_DECEL]) or self.session.deceleration
            return StopReason.INTERRUPTED, "stop requested by the control process"
        if f[_REQ_END]:
            return StopReason.FINISHED, ""
        self._drain()
        return None

    def _drain(self) -> None:
        f, written = self.sh.f, int(self.sh.f[_W])
        while self._next < written:
            k = self._next
            slot = f[_RING0 + (k % RING) * _SLOT:_RING0 + (k % RING + 1) * _SLOT]
            if int(slot[8]) != k:  # overwritten or not yet complete: taken at the next tick
                return
            t, q, g = float(slot[0]), slot[1:7].copy(), float(slot[7])
            if int(slot[8]) != k:
                return
            self.push(t, q, g)
            self._next = k + 1
        f[_READ] = self._next

    def _read(self):
        fault = super()._read()
        self.publish()
        return fault

    def publish(self) -> None:
        """The last read, what was sent, the playback time and the counters, in one write under the seqlock."""
        f, st = self.sh.f, self.stats
        q, qd, tcp, force, status, q_sent, v_sent, g = self._snapshot
        # one flat list of floats (numpy takes it in one assignment): no small-array concatenation at 500 Hz
        values = [*q, *qd, *tcp, *force, *status, *q_sent.tolist(), *v_sent.tolist(), *g, self._stamp,
                  self.playback_time(), st.ticks, st.sent, st.clamped, st.missed, st.starved, st.paused_s,
                  st.max_tracking_error_rad, st.max_gap_s]
        seq = _OFF["seq"].start
        f[seq] += 1  # odd: being written
        # packed straight into the shared block (native float64, the array's layout): a third of the cost of
        # numpy's conversion of a list into the slice
        _PUBLISHED.pack_into(self.sh.shm.buf, 8 * (seq + 1), *values)
        f[seq] += 1
        f[_BEAT] = time.perf_counter()


def _child_main(conn, shm_name: str, host: str, frequency: float, timeout_s: float, config: SenderConfig,
                mapping, parent_pid: int) -> None:
    """The sender process: connect, then serve the parent's calls until it disconnects or is gone."""
    signalled = []
    with contextlib.suppress(OSError):
        # a session of its own: with autogroup scheduling (the Linux default; on here) the kernel shares the CPU
        # between sessions first, so the sender's few percent are not weighed against every CPU-bound process
        # of the operator's session; the terminal's signals (Ctrl-C, hangup) then reach the parent only
        os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it asks for the stop
    for s in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, lambda signum, frame: signalled.append(signum) if not signalled else None)
    shared = _Shared(shared_memory.SharedMemory(name=shm_name))
    try:
        try:
            link = open_rtde(host, frequency=frequency, timeout_s=timeout_s, control=True, io=True,
                             variables=SENDER_VARIABLES)
        except HardwareError as exc:
            conn.send((0, "error", str(exc)))
            return
        gripper = DigitalOutputGripper(link.io, link.receive, mapping) if link.io is not None else None
        session = _ChildSession(link, config, gripper, shared)
        with contextlib.ExitStack() as realtime:
            if config.realtime_priority is not None:
                # now, long before the controller's watchdog is armed (locking takes tens of ms): then no tick of
                # the real-time loop waits for a page fault
                session.memory_locked = lock_memory()
                # the whole child real-time from here on, not only its loop: the moveJ, the start of the stream
                # (placed after a few controller packages, watched for) and ur_rtde's threads; it sleeps otherwise
                session.realtime_applied = realtime.enter_context(
                    realtime_process(config.realtime_priority, what="the 500 Hz sender process"))
            shared.f[_CONNECTED] = 1.0
            conn.send((0, "ok", None))
            try:
                _serve(conn, session, parent_pid, signalled)
            finally:
                _end(session)
    finally:
        shared.f[_STATE] = CLOSED
        shared.release()
        conn.close()


def _end(session: _ChildSession) -> None:
    """Whatever ended the child: the arm stopped (servoStop if it may move), the script stopped, disconnected."""
    if session.stop_reason is None and session.armed:
        session.stop(StopReason.INTERRUPTED, "the sender process ended")
    link = session.link
    session.settle()
    try:
        if link.control is not None and link.control.isConnected():
            link.control.stopScript()
    except RuntimeError:
        pass
    link.close()
    session.shared.f[_CONNECTED] = 0.0


def _serve(conn, session: _ChildSession, parent_pid: int, signalled: list) -> None:
    f = session.shared.f
    while True:
        gone = os.getppid() != parent_pid
        if gone or signalled:
            why = (f"the control process (pid {parent_pid}) ended" if gone
                   else f"{signal.Signals(signalled[0]).name} to the sender process")
            session.stop(StopReason.INTERRUPTED, why)
            return
        if f[_REQ_STOP] and session.stop_reason is None:
            session.deceleration = float(f[_REQ_DECEL]) or session.deceleration
            session.stop(StopReason.INTERRUPTED, "stop requested by the control process")
        f[_CONNECTED] = 1.0 if session.link.connected() else 0.0
        f[_BEAT] = time.perf_counter()
        session.keep_watchdog(f[_BEAT])
        try:
            if not conn.poll(0.01):
                continue
            call, op, args = conn.recv()
        except (EOFError, OSError):  # the parent's end of the pipe is closed: it is gone
            session.stop(StopReason.INTERRUPTED, f"the control process (pid {parent_pid}) closed the pipe")
            return
        try:
            value = _call(session, op, args, parent_pid, signalled)
            answer = (call, "ok", value)
        except (RuntimeError, HardwareError) as exc:
            answer = (call, "error", f"{op}: {exc}")
        try:
            conn.send(answer)
        except OSError:  # the parent is gone (its stop was the last thing this child did for it)
            return
        if op == "disconnect":
            return


def _call(session: _ChildSession, op: str, args, parent_pid: int, signalled: list):
    c = session.link.control
    if op == "moveJ":
        return bool(c.moveJ(*args))
    if op == "setWatchdog":
        ok = bool(c.setWatchdog(*args))
        session.armed = session.armed or ok  # the parent arms streaming once the controller's watchdog is set
        if ok and args[0] > 0:  # kicked (until the stream) five times per watchdog period, at most every poll
            session.kick_period_s, session._last_kick = min(WATCHDOG_KICK_S, 0.2 / float(args[0])), time.perf_counter()
        return ok
    if op == "stream":
        return _stream(session, parent_pid, signalled, **args)
    if op == "stats":
        return session.last_stats
    if op == "stopScript":
        if session.stop_reason is None and session.armed:
            session.stop(StopReason.FINISHED, "")
        session.settle()
        c.stopScript()
        return None
    if op == "disconnect":
        return None
    raise HardwareError(f"the sender process has no call {op!r}")


def _stream(session: _ChildSession, parent_pid, signalled, *, t0, q_start, gripper, delay, starve_s,
            max_tracking_error_rad, spin_s, realtime_priority, cpu, slice_s) -> bool:
    """Stream from the ring until a stop (each one a servoStop); the statistics are kept for the "stats" call."""
    if session.realtime_applied is False:  # refused when it connected (one warning then): not asked again
        realtime_priority = None
    sender = _ChildSender(session, parent_pid, signalled, delay=delay, starve_s=starve_s,
                          max_tracking_error_rad=max_tracking_error_rad, spin_s=spin_s,
                          realtime_priority=realtime_priority, cpu=cpu)
    sender.slice_s = slice_s
    session.armed = True
    sender._prepare(t0, q_start, gripper)
    sender.publish()
    session.shared.f[_STATE] = STREAMING
    try:
        sender._main()
    finally:
        if session.stop_reason is None:  # the loop ended without a stop latched (an error): stop the arm
            session.stop(StopReason.CONNECTION_LOST if not session.link.connected() else StopReason.INTERRUPTED,
                         "the sender's loop ended")
        sender.publish()
        st = sender.stats
        session.last_stats = {"ticks": st.ticks, "sent": st.sent, "clamped": st.clamped, "missed": st.missed,
                              "starved": st.starved, "paused_s": st.paused_s,
                              "max_tracking_error_rad": st.max_tracking_error_rad, "cost": list(st.cost),
                              "jitter": list(st.jitter), "max_gap_s": st.max_gap_s,
                              "realtime_applied": sender.realtime_applied, "slice_applied": sender.slice_applied,
                              "memory_locked": session.memory_locked,
                              "error": None if sender._error is None else repr(sender._error)}
    return True


# -- the parent --------------------------------------------------------------------------------------------------


class SenderProcess:
    """The parent's handle on the sender process: its pipe, the shared block, bounded waits on both."""

    def __init__(self, host: str, *, frequency: float, timeout_s: float, config: SenderConfig,
                 mapping: DigitalOutputMapping, start_timeout_s: float = 120.0):
        ctx = multiprocessing.get_context("spawn")
        self._shm = shared_memory.SharedMemory(create=True, size=8 * _FLOATS + _DETAIL_BYTES)
        self.shared = _Shared(self._shm)
        self.shared.f[:] = 0.0
        self.shared.f[_STOP_CODE] = -1.0
        self.shared.f[_RING0 + 8::_SLOT] = -1.0  # no slot holds a target yet
        self._conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_child_main, name="lfdia-servo-sender", daemon=True,
                                   args=(child, self._shm.name, host, float(frequency), float(timeout_s), config,
                                         mapping, os.getpid()))
        self._calls = 0
        self.host, self.start_timeout_s = host, start_timeout_s
        self.process.start()
        child.close()

    def wait_ready(self) -> None:
        """Wait (at most ``start_timeout_s``) until the child has connected; HardwareError if it could not."""
        try:
            self._wait_reply(0, self.start_timeout_s, f"the sender process connecting to {self.host}")
        except BaseException:
            self.close(timeout_s=2.0)
            raise

    def alive(self) -> bool:
        return self.process.is_alive() and self.shared.f[_STATE] != CLOSED

    def call(self, op: str, args=(), *, timeout_s: float = 60.0):
        """Ask the sender process to do ``op`` and wait (at most ``timeout_s``) for its answer."""
        if not self.alive():
            raise HardwareError(f"{op}: the sender process has ended (exit code {self.process.exitcode})")
        self._calls += 1
        try:
            self._conn.send((self._calls, op, args))
        except OSError as exc:
            raise HardwareError(f"{op}: the sender process is gone ({exc})") from exc
        return self._wait_reply(self._calls, timeout_s, op)

    def _wait_reply(self, call: int, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise HardwareError(f"{what}: no answer from the sender process within {timeout_s:g} s")
            try:
                ready = self._conn.poll(min(left, 0.1))  # short waits: a signal's exception is raised promptly
                if not ready:
                    if not self.process.is_alive():
                        raise HardwareError(f"{what}: the sender process ended (exit code "
                                            f"{self.process.exitcode})")
                    continue
                got, status, value = self._conn.recv()
            except (EOFError, OSError) as exc:
                raise HardwareError(f"{what}: the sender process ended ({exc!r})") from exc
            if got != call:  # the answer to a call the caller stopped waiting for (an interrupt)
                continue
            if status == "error":
                raise HardwareError(value)
            return value

    def request_stop(self, deceleration: float) -> None:
        f = self.shared.f
        f[_REQ_DECEL] = float(deceleration)
        f[_REQ_STOP] = 1.0

    def stopped(self):
        """``(StopReason, detail, acknowledged)`` once the child latched a stop, else None."""
        f = self.shared.f
        code = int(f[_STOP_CODE])
        if code < 0:
            return None
        return _STOPS[code], self.shared.read_detail(), f[_STOP_ACK] > 0

    def wait_stopped(self, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = self.stopped()
            if got is not None or not self.alive():
                return got
            time.sleep(0.001)
        return self.stopped()

    def close(self, timeout_s: float = 10.0) -> None:
        """Disconnect the child (it stops the arm and the script first) and end it, within bounded waits."""
        if self.process.is_alive():
            try:
                self.call("disconnect", timeout_s=timeout_s)
            except HardwareError:
                pass
            self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()  # SIGTERM: the child stops the arm and ends
            self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5.0)
        self._conn.close()
        if self.shared is not None:
            self.shared.release()
            self.shared = None
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass


class ControlProxy:
    """What :class:`RtdeSession` calls on ``link.control``, served by the sender process.

    moveJ and setWatchdog are calls; servoStop is the shared stop request,
    answered by the child's latched stop (True when the controller
    acknowledged it); servoJ is the child's alone.
    """

    def __init__(self, process: SenderProcess):
        self.process = process

    def moveJ(self, q, speed, acceleration):
        return self.process.call("moveJ", (list(q), speed, acceleration), timeout_s=600.0)

    def setWatchdog(self, frequency):
        return self.process.call("setWatchdog", (float(frequency),))

    def servoJ(self, *args):
        raise HardwareError("servoJ: with a sender process only the sender process streams")

    def servoStop(self, deceleration=4.0):
        p = self.process
        if p.shared is None:
            return False
        p.request_stop(deceleration)
        got = p.wait_stopped(30.0)
        return bool(got and got[2])

    def stopScript(self):
        if self.process.alive():
            self.process.call("stopScript", timeout_s=30.0)

    def isConnected(self):
        p = self.process
        return bool(p.shared is not None and p.alive() and p.shared.f[_CONNECTED] > 0)

    def disconnect(self):
        self.process.close()


def open_with_sender_process(host: str, *, frequency: float = 500.0, timeout_s: float = 2.0,
                             config: SenderConfig | None = None,
                             mapping: DigitalOutputMapping | None = None) -> RtdeLink:
    """The link of a station whose sender is a process: a receive interface here, control and IO in the child.

    ``link.control`` is a :class:`ControlProxy`; ``link.io`` is None (the
    child drives the gripper output through ``mapping``).
    """
    process = SenderProcess(host, frequency=frequency, timeout_s=timeout_s, config=config or SenderConfig(),
                            mapping=mapping or DigitalOutputMapping())
    try:  # the parent's receive interface connects while the child starts and connects its own; it reads the same
        # few variables (the station's read, the gripper's state, the start check), so it subscribes to those only
        link = open_rtde(host, frequency=frequency, timeout_s=timeout_s, control=False, io=False,
                         variables=SENDER_VARIABLES)
    except BaseException:
        process.close(timeout_s=2.0)
        raise
    try:
        process.wait_ready()
    except BaseException:
        link.close()
        raise
    link.control = ControlProxy(process)
    return link


def sender_process_of(link) -> SenderProcess | None:
    control = getattr(link, "control", None)
    return control.process if isinstance(control, ControlProxy) else None


class ProcessSender:
    """The :class:`ServoSender` interface (what the Diagram's loop and driver call) over the sender process."""

    def __init__(self, session, *, delay: float = 0.04, starve_s: float = 1.0,
                 max_tracking_error_rad: float | None = 0.3, spin_s: float = 0.0003,
                 realtime_priority: int | None = None, cpu: int | None = None, slice_s: float | None = None):
        self.session, self.process = session, sender_process_of(session.link)
        self.delay = float(delay)
        self._args = dict(delay=self.delay, starve_s=float(starve_s), max_tracking_error_rad=max_tracking_error_rad,
                          spin_s=float(spin_s), realtime_priority=realtime_priority, cpu=cpu,
                          slice_s=SLICE_S if slice_s is None else slice_s)
        self.slice_applied = self.memory_locked = False
        self.stats = SenderStats()
        self.realtime_applied = False
        self._last = -np.inf
        self._streaming = False
        self._buf = np.zeros(_FLOATS)

    # -- the Diagram's side ----------------------------------------------------------------

    def push(self, t: float, q, gripper: float) -> None:
        q = np.asarray(q, float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise HardwareError(f"joint target {q.tolist()} at t = {t:.3f} s must be 6 finite values, rad")
        if t <= self._last:
            return
        f = self.process.shared.f
        k = int(f[_W])
        if k - int(f[_READ]) >= RING - 1:
            raise HardwareError(f"the sender process took no joint target for {RING} targets (t = {t:.3f} s)")
        i = _RING0 + (k % RING) * _SLOT
        f[i + 8] = -1.0  # invalid while written
        f[i:i + 8] = (t, *q, gripper)
        f[i + 8] = k
        f[_W] = k + 1
        self._last = float(t)

    def _published(self):
        """A consistent copy of the published state (seqlock)."""
        f, buf, seq = self.process.shared.f, self._buf, _OFF["seq"].start
        for _ in range(10000):  # bounded: a child that died mid-write leaves the counter odd
            s0 = f[seq]
            if int(s0) % 2 == 0:
                buf[_PUB:_RING0] = f[_PUB:_RING0]
                if f[seq] == s0:
                    return buf
            time.sleep(0)
        return buf

    def snapshot(self):
        self._relay()
        if self.process.shared is None:
            return None
        b = self._published()
        return tuple(b[_OFF[n]].copy() for n in ("q", "qd", "tcp", "force", "status", "q_sent", "v_sent",
                                                  "gripper"))

    def counters(self) -> dict:
        """What the sender process has done so far, from its published state (no call: readable while this
        process holds its GIL): ``sent`` and ``starved`` sends (from an empty buffer: the playback paused),
        ``ticks``, and ``stamp``, the controller's clock (s) at its last read."""
        b = self._published()
        return {name: float(b[_OFF[name]][0]) for name in ("sent", "starved", "ticks", "stamp")}

    def playback_time(self) -> float:
        if not self._streaming or self.process.shared is None:
            return -np.inf
        return float(self._published()[_OFF["play_t"]][0])

    def may_step_to(self, t: float) -> bool:
        self._relay()
        return t <= self.playback_time() + self.delay + 1e-9

    def buffered_until(self) -> float:
        return self._last

    def _relay(self) -> None:
        """A stop the child latched by itself (a fault, a watchdog, starvation, a signal) becomes the session's."""
        s, p = self.session, self.process
        if s.stop_reason is not None or p.shared is None:
            return
        got = p.stopped()
        if got is not None:
            s.stop(got[0], detail=got[1])
        elif not p.process.is_alive():
            s.stop(StopReason.CONNECTION_LOST, detail=f"the sender process ended (exit code {p.process.exitcode})")

    # -- life cycle ------------------------------------------------------------------------

    def start(self, t0: float, q_start, gripper: float) -> None:
        self._last = float(t0)
        self.process._calls += 1
        call = self.process._calls
        args = dict(self._args, t0=float(t0), q_start=np.asarray(q_start, float).tolist(), gripper=float(gripper))
        self.process._conn.send((call, "stream", args))
        self._stream_call = call
        deadline = time.monotonic() + 30.0
        while self.process.shared.f[_STATE] != STREAMING and self.process.stopped() is None:
            if time.monotonic() > deadline or not self.process.process.is_alive():
                raise HardwareError("the sender process did not start streaming within 30 s")
            time.sleep(0.0005)
        self._streaming = True

    def join(self, timeout: float | None = None) -> None:
        """End streaming (the child stops the arm: servoStop) and fetch the sender's statistics."""
        p = self.process
        if not self._streaming:
            return
        self._relay()  # a stop the child latched by itself is the run's reason, not the end asked for here
        timeout = 30.0 if timeout is None else timeout
        p.shared.f[_REQ_END] = 1.0
        self._streaming = False
        try:
            p._wait_reply(self._stream_call, timeout, "ending the stream")
            st = p.call("stats", timeout_s=timeout)
        except HardwareError as exc:  # the arm is stopped by the child or, failing that, the controller's watchdog
            self._relay()
            self.session.stop_detail += f"; no statistics from the sender process ({exc})"
            return
        if st is None:
            return
        self.realtime_applied, self.slice_applied = bool(st["realtime_applied"]), bool(st["slice_applied"])
        self.memory_locked = bool(st.get("memory_locked"))
        self.stats = SenderStats(ticks=st["ticks"], sent=st["sent"], clamped=st["clamped"], missed=st["missed"],
                                 starved=st["starved"], paused_s=st["paused_s"],
                                 max_tracking_error_rad=st["max_tracking_error_rad"], cost=st["cost"],
                                 jitter=st["jitter"], max_gap_s=st["max_gap_s"])
        if st["error"] is not None:
            raise HardwareError(f"the sender process failed: {st['error']}")

    def alive(self) -> bool:
        return self._streaming and self.process.alive() and self.process.shared.f[_STATE] == STREAMING
