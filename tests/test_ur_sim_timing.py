"""``lfdia ur-sim`` keeps time: its controller cycle real-time by default (or one warning), and an honest account of
when it ran late, overall and per client run, which a client's arm verification puts first."""

from __future__ import annotations

import argparse
import os
import time
import types
import warnings

import pytest

from lfdia_drake.apps.ur_sim import DEFAULT_REALTIME_PRIORITY, LATE_LAG_S, UrSim, stand_in_late
from lfdia_drake.cli import main
from lfdia_drake.common.errors import InputError, LfdiaWarning
from tests.ur_sim_fixtures import random_loopback


def _bookkeeper(period=0.002):
    """A UrSim with only what its time keeping needs (no station): the cycle's accounting is tested without a clock."""
    sim = UrSim.__new__(UrSim)
    sim.period, sim.ticks, sim.late_ticks, sim.worst_lag_s = period, 0, 0, 0.0
    sim.realtime_priority, sim.realtime_applied = DEFAULT_REALTIME_PRIORITY, True
    sim.controller = types.SimpleNamespace(programs_started=0)
    sim._program = {"count": 0, "late_cycles": 0, "worst_lag_s": 0.0, "cycles": 0}
    return sim


def test_late_cycles_and_the_longest_lag_are_counted_overall_and_per_control_script():
    sim = _bookkeeper()
    sim._note_late(0.0004, 1)  # on time: inside its period
    sim._note_late(0.0101, 6)  # 10.1 ms after its slot: that cycle and 5 owed ones run now, 5 of them late
    t = sim.timing()
    assert (t["late_cycles"], t["worst_lag_s"]) == (5, 0.0101)
    assert t["program"] == {"cycles": 7, "late_cycles": 5, "worst_lag_s": 0.0101}
    sim.controller.programs_started = 1  # a client uploads its control script: its run is counted afresh
    assert sim.timing()["program"] == {"cycles": 0, "late_cycles": 0, "worst_lag_s": 0.0}
    sim._note_late(0.003, 2)
    t = sim.timing()
    assert t["program"] == {"cycles": 2, "late_cycles": 1, "worst_lag_s": 0.003}
    assert (t["late_cycles"], t["worst_lag_s"]) == (6, 0.0101)  # the stand-in's whole life
    assert t["realtime_priority"] == DEFAULT_REALTIME_PRIORITY


def test_a_stand_in_that_fell_behind_says_so_and_one_that_kept_time_says_nothing():
    assert stand_in_late({"cycles": 10_000, "late_cycles": 50, "worst_lag_s": 0.004}) is None  # 0.5 %: not more
    lagged = stand_in_late({"cycles": 10_000, "late_cycles": 3, "worst_lag_s": LATE_LAG_S})
    assert lagged.startswith("controller: the stand-in ran late") and "20 ms" in lagged and "not the client's" in lagged
    many = stand_in_late({"cycles": 10_000, "late_cycles": 51, "worst_lag_s": 0.004})
    assert many is not None and "51 of 10000 cycles" in many


def test_the_client_report_puts_the_stand_ins_lateness_first_and_never_invents_one():
    from lfdia_drake.apps.reproduce_job import _with_controller_timing

    late = {"timing": {"program": {"cycles": 5000, "late_cycles": 400, "worst_lag_s": 0.06}}}
    refused = _with_controller_timing({"accepted": False, "refused_because": ["stopped: controller state stale"]},
                                      late)
    assert refused["refused_because"][0].startswith("controller: ") and refused["refused_because"][1].startswith(
        "stopped:") and refused["controller_timing"]["worst_lag_s"] == 0.06
    accepted = _with_controller_timing({"accepted": True, "refused_because": []}, late)
    assert accepted["accepted"] and accepted["refused_because"] == [] and accepted["controller_late"] is not None
    on_time = {"timing": {"program": {"cycles": 5000, "late_cycles": 0, "worst_lag_s": 0.001}}}
    assert _with_controller_timing({"accepted": False, "refused_because": ["x"]}, on_time)["refused_because"] == ["x"]
    real = _with_controller_timing({"accepted": False, "refused_because": ["x"]}, None)  # a real controller
    assert real["controller_timing"] is None and real["controller_late"] is None and real["refused_because"] == ["x"]


def test_contradicting_or_out_of_range_priorities_are_refused_with_the_flag(capsys):
    host = random_loopback()
    assert main(["ur-sim", "--scenario", "pick_place_example", "--host", host, "--no-realtime",
                 "--realtime-priority", "50"]) == 2
    assert "--realtime-priority 50 and --no-realtime" in capsys.readouterr().err
    assert main(["ur-sim", "--scenario", "pick_place_example", "--host", host, "--realtime-priority", "0"]) == 2
    assert "--realtime-priority 0 must be in 1..99" in capsys.readouterr().err


def test_the_sender_process_priority_default_and_its_switch():
    from lfdia_drake.cli.reproduce_commands import sender_priority
    from lfdia_drake.hardware.servo_process import DEFAULT_PRIORITY

    assert DEFAULT_PRIORITY > DEFAULT_REALTIME_PRIORITY  # a sender's short send preempts a stand-in step, not back
    ns = argparse.Namespace
    assert sender_priority(ns(no_realtime=False, realtime_priority=None)) == DEFAULT_PRIORITY
    assert sender_priority(ns(no_realtime=False, realtime_priority=40)) == 40
    assert sender_priority(ns(no_realtime=True, realtime_priority=None)) is None
    with pytest.raises(InputError, match="--realtime-priority 40 and --no-realtime"):
        sender_priority(ns(no_realtime=True, realtime_priority=40))


@pytest.mark.timeout(180)
def test_refused_real_time_is_one_warning_and_the_stand_in_still_serves(monkeypatch):
    """Where SCHED_FIFO is not allowed (no root, no CAP_SYS_NICE, rtprio 0) the stand-in warns once, runs its cycles
    unprioritised and its account says so."""
    from lfdia_drake.robot.scenario import load_builtin_scenario

    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    sim = UrSim(load_builtin_scenario("pick_place_example"), host=random_loopback(),
                realtime_priority=DEFAULT_REALTIME_PRIORITY)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.start()
    try:
        deadline = time.monotonic() + 60.0
        while sim.ticks < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert sim.ticks >= 5  # the cycle runs all the same
    finally:
        sim.close()
    ours = [w for w in caught if issubclass(w.category, LfdiaWarning)]
    assert len(ours) == 1 and "stand-in's controller cycle" in str(ours[0].message)
    assert not sim.realtime_applied and sim.timing()["realtime_priority"] is None


@pytest.mark.timeout(180)
def test_the_stand_in_runs_its_cycle_real_time_by_default_where_allowed():
    """``lfdia ur-sim`` as the README runs it: its account names the priority when the system allows SCHED_FIFO,
    and none (with the warning on its stderr) when it does not."""
    from tests.test_hardware_realtime import _may_use_fifo
    from tests.ur_sim_fixtures import sim_state, ur_sim

    with ur_sim() as host:
        timing = sim_state(host)["timing"]
    assert timing["realtime_priority"] == (DEFAULT_REALTIME_PRIORITY if _may_use_fifo() else None)
    assert set(timing["program"]) == {"cycles", "late_cycles", "worst_lag_s"}


def _policy(tid: int) -> tuple:
    """(policy without the reset-on-fork flag, priority, reset-on-fork kept) of thread ``tid``, from the kernel."""
    raw = os.sched_getscheduler(tid)
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    return raw & ~reset, os.sched_getparam(tid).sched_priority, bool(raw & reset)


def _connect(host: str, port: int):
    import socket

    s = socket.create_connection((host, port), timeout=10)
    return s


@pytest.mark.timeout(180)
def test_every_thread_of_a_real_time_stand_in_is_real_time_with_reset_on_fork():
    """No thread of a real-time stand-in is ordinary: an ordinary one holding the GIL (or the stand-in's lock) is
    preempted by every CPU-bound neighbour and the real-time cycle waits for it (stop 27: 41-60 ms lags under
    SCHED_FIFO 80). The cycle at the priority, the accepting threads and one thread per connection (a thread
    started by a real-time thread does not inherit its policy) one below; none passes it on to a process."""
    import sys
    import threading

    from tests.test_hardware_realtime import _may_use_fifo
    from lfdia_drake.robot.scenario import load_builtin_scenario

    if not _may_use_fifo():
        pytest.skip("SCHED_FIFO not allowed here")
    switch = sys.getswitchinterval()
    before = {t.native_id for t in threading.enumerate()}
    host = random_loopback()
    sim = UrSim(load_builtin_scenario("pick_place_example"), host=host, realtime_priority=DEFAULT_REALTIME_PRIORITY)
    sim.start()
    sockets = []
    try:
        sockets = [_connect(host, 30004), _connect(host, 29999)]  # an RTDE and a dashboard client
        ours = lambda: [t.native_id for t in threading.enumerate()  # noqa: E731
                        if t.native_id is not None and t.native_id not in before]
        deadline = time.monotonic() + 60.0
        while len(ours()) < 6 and time.monotonic() < deadline:  # 3 accepting, the cycle, 2 connections
            time.sleep(0.01)
        policies = [_policy(tid) for tid in ours()]
        inside = sys.getswitchinterval()
    finally:
        for s in sockets:
            s.close()
        sim.close()
    assert len(policies) >= 6
    assert sorted(p[1] for p in policies).count(DEFAULT_REALTIME_PRIORITY) == 1  # the cycle
    assert all(p == (os.SCHED_FIFO, DEFAULT_REALTIME_PRIORITY - 1, True) for p in policies
               if p[1] != DEFAULT_REALTIME_PRIORITY), policies
    assert (os.SCHED_FIFO, DEFAULT_REALTIME_PRIORITY, True) in policies
    assert inside <= 0.001 < switch  # a socket thread holding the GIL yields it to the cycle within 1 ms ...
    assert sys.getswitchinterval() == switch  # ... and the interpreter's own is back after close


@pytest.mark.timeout(180)
def test_the_stand_in_commands_main_thread_is_real_time_too():
    """``lfdia ur-sim``'s main thread (it waits, and takes the GIL for a signal) runs one below the cycle."""
    from tests.test_hardware_realtime import _may_use_fifo
    from tests.ur_sim_fixtures import ur_sim

    if not _may_use_fifo():
        pytest.skip("SCHED_FIFO not allowed here")
    with ur_sim() as host:
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit() and _cmdline(int(p)).endswith(f"--host\0{host}\0")]
        assert len(pids) == 1
        threads = {int(t): _policy(int(t)) for t in os.listdir(f"/proc/{pids[0]}/task")}
    assert threads[pids[0]] == (os.SCHED_FIFO, DEFAULT_REALTIME_PRIORITY - 1, True)
    assert [p[1] for p in threads.values()].count(DEFAULT_REALTIME_PRIORITY) == 1


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            return f.read()
    except OSError:
        return ""
