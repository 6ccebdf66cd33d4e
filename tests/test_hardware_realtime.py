"""Real-time scheduling and a core of its own for the hardware loop's thread: applied and restored, or refused."""

import contextlib
import os
import threading

import pytest

from lfdia_drake.common.errors import InputError, LfdiaWarning
from lfdia_drake.hardware.realtime import check_loop_cpu, dedicated_core, policy_of, realtime_thread

needs_fifo = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no POSIX real-time scheduling")


def _in_thread(fn):
    """Run ``fn`` in a fresh thread (the policy is per thread: the test runner's own stays untouched)."""
    out = {}

    def body():
        try:
            out["value"] = fn()
        except BaseException as exc:  # re-raised in the test
            out["error"] = exc

    t = threading.Thread(target=body)
    t.start()
    t.join(10)
    if "error" in out:
        raise out["error"]
    return out["value"]


@needs_fifo
def test_fifo_is_applied_to_the_thread_and_restored_or_refused_with_a_warning():
    def run():
        before = policy_of(0)
        with pytest.warns(LfdiaWarning) if not _may_use_fifo() else contextlib.nullcontext():
            with realtime_thread(10) as applied:
                inside = policy_of(0), os.sched_getparam(0).sched_priority
                forked = _child_policy() if applied else None
        return before, applied, inside, policy_of(0), forked

    before, applied, inside, after, forked = _in_thread(run)
    assert after == before
    if applied:
        assert inside == (os.SCHED_FIFO, 10)
        assert forked == os.SCHED_OTHER  # a process started from a real-time loop does not inherit its policy
    else:
        assert inside[0] == before


@needs_fifo
def test_refusal_by_the_system_is_a_warning_and_the_body_still_runs(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.warns(LfdiaWarning, match="SCHED_FIFO priority 20 refused"):
        with realtime_thread(20) as applied:
            ran = True
    assert ran and applied is False


@needs_fifo
def test_none_changes_nothing_and_a_bad_priority_is_refused():
    with realtime_thread(None) as applied:
        assert applied is False
    with pytest.raises(InputError, match="realtime_priority = 500"):
        with realtime_thread(500):
            pass


def _child_policy() -> int:
    """The scheduling policy a process started now finds itself under."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"], capture_output=True,
                         text=True, timeout=60, check=True)
    return int(out.stdout)


def _may_use_fifo() -> bool:
    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            return False
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True

    return _in_thread(probe)



needs_two_cores = pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                                     reason="needs Linux and two usable cores")


def _affinity(tid: int) -> set:
    with open(f"/proc/self/task/{tid}/status") as f:
        line = next(l for l in f if l.startswith("Cpus_allowed_list"))
    cores = set()
    for part in line.split(":")[1].strip().split(","):
        lo, _, hi = part.partition("-")
        cores |= set(range(int(lo), int(hi or lo) + 1))
    return cores


@needs_two_cores
def test_dedicated_core_pins_the_caller_moves_the_other_threads_off_and_restores_both():
    cpu = max(os.sched_getaffinity(0))
    parked, done = threading.Event(), threading.Event()
    other = threading.Thread(target=lambda: (parked.set(), done.wait(10)))
    other.start()
    parked.wait(5)

    def run():
        me = threading.get_native_id()
        before = _affinity(me), _affinity(other.native_id)
        with dedicated_core(cpu) as rest:
            inside = _affinity(me), _affinity(other.native_id), os.sched_getaffinity(0)
        return before, rest, inside, (_affinity(me), _affinity(other.native_id))

    try:
        before, rest, inside, after = _in_thread(run)
    finally:
        done.set()
        other.join(5)
    assert inside[0] == {cpu} == inside[2]  # what the kernel reports for the caller, two ways
    assert cpu not in inside[1] and inside[1] == rest and rest
    assert after == before


def test_dedicated_core_refuses_a_core_the_process_may_not_use_and_none_changes_nothing():
    before = os.sched_getaffinity(0)
    with dedicated_core(None) as rest:
        assert rest is None and os.sched_getaffinity(0) == before
    with pytest.raises(InputError, match="loop_cpu = 4096 is not one of the cores"):
        with dedicated_core(4096):
            pass
    assert os.sched_getaffinity(0) == before


def test_check_loop_cpu_needs_another_core_for_the_other_threads(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3})
    with pytest.raises(InputError, match="--loop-cpu = 3: the process may use no other core"):
        check_loop_cpu(3, name="--loop-cpu")


@needs_fifo
def test_realtime_process_takes_every_thread_of_the_process_along_and_restores_them():
    """The sender process's receive threads (here: a helper thread that only waits) get the loop's policy for the
    body and their own back afterwards; refused, nothing changes and one warning says so."""
    from lfdia_drake.hardware.realtime import realtime_process

    go, tid = threading.Event(), []
    helper = threading.Thread(target=lambda: (tid.append(threading.get_native_id()), go.wait(10)), daemon=True)
    helper.start()
    while not tid:
        go.wait(0.001)

    def run():
        with pytest.warns(LfdiaWarning) if not _may_use_fifo() else contextlib.nullcontext():
            with realtime_process(12) as applied:
                inside = policy_of(tid[0]), os.sched_getparam(tid[0]).sched_priority
        return applied, inside, policy_of(tid[0])

    try:
        applied, inside, after = _in_thread(run)
    finally:
        go.set()
        helper.join(10)
    assert after == os.SCHED_OTHER
    assert inside == ((os.SCHED_FIFO, 12) if applied else (os.SCHED_OTHER, 0))


@needs_fifo
def test_a_thread_started_from_a_real_time_thread_starts_ordinary_unless_its_target_is_made_real_time():
    """Linux applies SCHED_RESET_ON_FORK to every task cloned from the thread, threads too: a real-time process's
    other threads are ordinary (and a GIL they hold is preempted by any CPU-bound neighbour) unless each sets its
    own policy, as :func:`realtime_target` makes it do, with the reset-on-fork flag kept."""
    from lfdia_drake.hardware.realtime import realtime_target

    if not _may_use_fifo():
        pytest.skip("SCHED_FIFO not allowed here")

    def policy_in_new_thread(target):
        out = []
        t = threading.Thread(target=target, args=(out,))
        t.start()
        t.join(10)
        return out[0]

    def report(out):
        raw = os.sched_getscheduler(0)
        out.append((policy_of(0), os.sched_getparam(0).sched_priority, bool(raw & os.SCHED_RESET_ON_FORK)))

    def run():
        with realtime_thread(10) as applied:
            plain = policy_in_new_thread(report)
            made = policy_in_new_thread(realtime_target(11, report))
        return applied, plain, made

    applied, plain, made = _in_thread(run)
    assert applied
    assert plain == (os.SCHED_OTHER, 0, False)
    assert made == (os.SCHED_FIFO, 11, True)
    assert realtime_target(None, report) is report  # None changes nothing


@needs_fifo
def test_the_sender_process_sends_its_servo_stop_from_a_real_time_thread():
    """The child's servoStop is sent from a worker thread (its wait for the answer is bounded); started from the
    real-time loop it would be ordinary (reset-on-fork) and wait behind every CPU hog. Here it runs under the
    stream's priority when the child is real-time, and unchanged when it is not."""
    import types

    import numpy as np

    from lfdia_drake.hardware import servo_process as sp
    from lfdia_drake.hardware.safety import StopReason

    if not _may_use_fifo():
        pytest.skip("SCHED_FIFO not allowed here")

    def stop_policy(applied):
        seen = []

        def servo_stop(deceleration):
            seen.append((policy_of(0), os.sched_getparam(0).sched_priority))
            return True

        link = types.SimpleNamespace(control=types.SimpleNamespace(servoStop=servo_stop))
        shared = types.SimpleNamespace(f=np.zeros(sp._FLOATS), write_detail=lambda text: None)
        session = sp._ChildSession(link, sp.SenderConfig(realtime_priority=13), None, shared)
        session.armed, session.realtime_applied = True, applied
        session.stop(StopReason.INTERRUPTED, "test")
        return seen[0], shared.f[sp._STOP_ACK]

    assert _in_thread(lambda: stop_policy(True)) == ((os.SCHED_FIFO, 13), 1.0)
    assert _in_thread(lambda: stop_policy(False)) == ((os.SCHED_OTHER, 0), 1.0)
