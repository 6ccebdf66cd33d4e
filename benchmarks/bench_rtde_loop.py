"""Benchmark: the hardware station's 2 ms tick against the ``lfdia ur-sim`` stand-in (issue 11).

Run:  python benchmarks/bench_rtde_loop.py [--seconds 10] [--scenario pick_place_example]

Starts a stand-in on a random loopback address (its own process), then, in
this process and against it, times two 500 Hz loops of the same length:

- baseline: the bare ur_rtde loop a hand-written driver would run
  (``getActualQ``, ``getActualQd``, ``servoJ``, ``waitPeriod``), no Drake;
- station: :func:`run_hardware` on a Diagram of the hardware station and a
  joint trajectory source: read state + safety checks, Diagram step, clamp,
  servoJ, gripper, in one ``Simulator.AdvanceTo`` per tick.

Each pair runs four times: waiting for the slot by sleeping, then
busy-waiting ur_rtde's 300 us slack (the default of :func:`run_hardware`);
by busy-waiting the whole period; sleeping under SCHED_FIFO (when the
system allows it); and busy-waiting on a core of the loop's own
(``cpu=``: the loop thread pinned to the last core, ur_rtde's threads and a
second stand-in on the others, as a controller has its own hardware).
Prints per-tick cost (the loop's own work, wait excluded), start jitter
(actual start minus its slot), missed ticks (started a period late), the
episodes they come in and how many of those passed without the guest
kernel ever switching the loop thread out (getrusage after every tick: the
virtual core itself stopped), how often the kernel preempted the loop
thread, and the time the hypervisor reports taking from each virtual core
(steal, /proc/stat).
The machine's own floor: a bare Python loop busy on the loop's core for as
long, counting its gaps over one period (nothing of ours runs on that core).
Target (issue 11): station cost < 200 us per tick, no missed tick in 60 s
on a quiet machine.

``--senders [--load 2] [--runs 2] [--seconds 60] [--tolerant]`` (issue 18): side by side in one run, under
``--load`` CPU hogs, the bare ur_rtde servoJ loop for ``--seconds``, then the live closed loop of the example
task ``--runs`` times with the 500 Hz sender as a thread of the Diagram's process and as a process of its own
(:mod:`lfdia_drake.hardware.servo_process`): own cost per send, late sends, missed cycles and the largest gap
at the controller (the stand-in's record of the servoJ it received). ``--readme-runs N``: the README's RTDE
line N times in a row as written (default watchdogs; "y" typed at its prompt), watchdog stops counted.

``--live [--load 2] [--runs 1] [--seconds 30]`` (issue 18): while ``--load``
CPU-bound processes run (started and killed by this script), the bare
ur_rtde servoJ loop for ``--seconds`` and the live closed loop of the
README's example task (verified in simulation first; the 100 Hz Diagram
filling the ServoSender's buffer, 500 Hz servoJ), each against a fresh
stand-in simulating the dice: late and starved sends at the client, missed
cycles and the largest gap between servoJ arrivals at the controller, the
sender's own cost per send, the Diagram's step at its rate.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import signal
import subprocess
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


from lfdia_drake.diagrams.hardware_loop import wait_until  # noqa: E402
from lfdia_drake.hardware.realtime import check_loop_cpu, dedicated_core, realtime_thread  # noqa: E402

PERIOD = 0.002
from lfdia_drake.hardware.servo_process import DEFAULT_PRIORITY  # noqa: E402


def _stats(a) -> str:
    a = np.asarray(a) * 1e6
    return f"{np.percentile(a, 50):7.0f} / {np.percentile(a, 99):7.0f} / {a.max():8.0f}"


def _steal_ms() -> list[float]:
    """Time taken from each virtual core by the hypervisor since boot (ms)."""
    hz = os.sysconf("SC_CLK_TCK")
    with open("/proc/stat") as f:
        return [1e3 * int(line.split()[8]) / hz for line in f if line.startswith("cpu") and line[3] != " "]


def _preempted() -> int:
    import resource

    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


def _episode_starts(jitter) -> np.ndarray:
    late = np.asarray(jitter) > PERIOD
    return np.nonzero(late & ~np.r_[False, late[:-1]])[0]


class SwitchLog:
    """The loop thread's context switches (voluntary and involuntary, getrusage) at the end of each tick."""

    def __init__(self, n: int):
        self.count = np.zeros(n + 1, np.int64)

    def __call__(self, k: int) -> None:  # run_hardware's on_tick(k): tick k - 1 just ended
        import resource

        u = resource.getrusage(resource.RUSAGE_THREAD)
        self.count[k] = u.ru_nvcsw + u.ru_nivcsw

    def missed(self, jitter, busy: bool) -> str:
        """Missed ticks, their episodes, and (for a busy-waiting loop, which otherwise never leaves its core)
        the episodes in which the guest kernel never switched the loop thread out, from the start of the
        tick before to the end of the late one: its virtual core itself stopped. A sleeping loop switches
        out every tick, so there the split says nothing ("-")."""
        starts = [k for k in _episode_starts(jitter) if k >= 1]
        unswitched = sum(int(self.count[k + 1] == self.count[k - 1]) for k in starts) if busy else "-"
        return f"{int(np.sum(np.asarray(jitter) > PERIOD))} ({len(_episode_starts(jitter))}; {unswitched})"


def machine_floor(cpu: int, seconds: float):
    """Gaps over one period (s) of a bare busy loop pinned to ``cpu`` for ``seconds``: what the machine
    takes from a thread that has a core to itself."""
    gaps = []
    with dedicated_core(cpu):
        prev = start = time.perf_counter()
        while prev - start < seconds:
            now = time.perf_counter()
            if now - prev > PERIOD:
                gaps.append(now - prev)
            prev = now
    return np.array(gaps)


def baseline_loop(host: str, seconds: float, spin_s: float, cpu=None, priority=None):
    """The bare ur_rtde servoJ loop; ``priority``: it and ur_rtde's threads under SCHED_FIFO (as the sender process)."""
    from lfdia_drake.hardware.realtime import realtime_process

    with realtime_process(priority, what="the bare loop"):
        return _baseline_loop(host, seconds, spin_s, cpu)


def _baseline_loop(host: str, seconds: float, spin_s: float, cpu=None):
    import rtde_control
    import rtde_receive

    r = rtde_receive.RTDEReceiveInterface(host, 500.0)
    c = rtde_control.RTDEControlInterface(host, 500.0)
    q0 = np.array(r.getActualQ())
    n = int(seconds * 500)
    cost, jitter, switches = np.zeros(n), np.zeros(n), SwitchLog(n)
    switches(0)
    with dedicated_core(cpu):
        start = time.perf_counter()
        for k in range(n):
            slot = start + k * PERIOD
            wait_until(slot, spin_s)
            begin = time.perf_counter()
            jitter[k] = begin - slot
            q, qd = r.getActualQ(), r.getActualQd()
            c.servoJ((q0 + 0.05 * np.sin(k * PERIOD)).tolist(), 0.5, 0.5, PERIOD, 0.1, 300)
            del q, qd
            cost[k] = time.perf_counter() - begin
            switches(k + 1)
    c.servoStop(4.0)
    c.stopScript()
    c.disconnect()
    r.disconnect()
    return cost, jitter, switches


def station_loop(scenario, host: str, seconds: float, spin_s: float, realtime_priority=None, cpu=None):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from lfdia_drake.diagrams.hardware_loop import run_hardware
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig, station_session
    from lfdia_drake.diagrams.station import MakeStation
    from lfdia_drake.diagrams.joint_playback import station_on_joint_trajectory

    station = MakeStation(scenario, hardware=True, robot_ip=host,
                          rtde_config=RtdeStationConfig(deadline_s=0.5, stale_s=0.5))
    session = station_session(station)
    q0 = np.array(session.link.receive.getActualQ())
    t = np.linspace(0.0, seconds, 50)
    knots = q0[:, None] + 0.05 * np.sin(t)[None, :]
    b = DiagramBuilder()
    station_on_joint_trajectory(b, station, t, knots, scenario.initial_gripper_opening)
    sim = Simulator(b.Build())
    sim.Initialize()
    session.move_to_start(q0, verification={"passed": True}, confirmed=True)
    switches = SwitchLog(int(round(seconds / PERIOD)))
    switches(0)
    run = run_hardware(sim, session, until=seconds, spin_s=spin_s, realtime_priority=realtime_priority, cpu=cpu,
                       on_tick=switches)
    session.close()
    return run, switches


#: (name, busy-wait before the slot s, SCHED_FIFO priority, own core): ur_rtde's slack (the default), the whole
#: period, the default under real-time scheduling (needs root or CAP_SYS_NICE; refused with a warning
#: otherwise), and the whole period on a core of the loop's own
WAITS = (("sleep + 300 us busy-wait (default)", 0.0003, None, False), ("busy-wait the period", PERIOD, None, False),
         ("sleep, SCHED_FIFO 50", 0.0003, 50, False), ("own core, busy-wait the period", PERIOD, None, True))


def _measure(scenario, host, seconds, spin_s, priority, cpu, steal_core):
    """Both loops in one mode: two table rows and the median costs."""
    from tests.ur_sim_fixtures import sim_state

    s0, p0 = _steal_ms(), _preempted()
    with realtime_thread(priority):
        b_cost, b_jit, b_sw = baseline_loop(host, seconds, spin_s, cpu)
    s1, p1 = _steal_ms(), _preempted()
    late_before = sim_state(host)["late_ticks"]
    run, sw = station_loop(scenario, host, seconds, spin_s, priority, cpu)
    s2, p2 = _steal_ms(), _preempted()
    late = sim_state(host)["late_ticks"] - late_before

    def steal(a, b):
        if steal_core is not None:
            return f"{b[steal_core] - a[steal_core]:.0f}"
        return " / ".join(f"{y - x:.0f}" for x, y in zip(a, b))

    print(f"stop reason {run.stop_reason}; {run.sent} commands sent, {run.clamped} clamped", file=sys.stderr)
    busy = spin_s >= PERIOD
    rows = [f"| {_stats(b_cost)} | {_stats(b_jit)} | {b_sw.missed(b_jit, busy)} | {p1 - p0} | {steal(s0, s1)} | |",
            f"| {_stats(run.tick_cost_s)} | {_stats(run.tick_jitter_s)} | {sw.missed(run.tick_jitter_s, busy)} | "
            f"{p2 - p1} | {steal(s1, s2)} | {late} |"]
    return rows, (np.median(b_cost), np.median(run.tick_cost_s))


@contextlib.contextmanager
def cpu_hogs(n: int):
    """``n`` CPU-bound processes (``python -c 'while 1: pass'``) for the body's duration, killed by pid."""
    # each in a session of its own, as other users' or other terminals' programs are: with autogroup scheduling
    # (Linux's default) hogs in this script's session would take their CPU from this session's processes only
    procs = [subprocess.Popen([sys.executable, "-c", "while 1: pass"], start_new_session=True) for _ in range(n)]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(10)


def _verified_example():
    """The README's example task, reproduced and verified in the simulated closed loop (as `lfdia reproduce`);
    returns ``(result, scenario, model, stand-in arguments)``."""
    import tempfile

    from lfdia_drake.apps.example_job import verified_example

    ex = verified_example(tempfile.mkdtemp(prefix="bench_rtde_live_"))
    return ex.result, ex.scenario, ex.model, ex.stand_in


def live_comparison(seconds_bare: float, load: int, runs: int, tolerant: bool = False) -> None:
    """Issue 18: the bare ur_rtde servoJ loop and the live closed loop (100 Hz Diagram + 500 Hz ServoSender) of
    the example task, each against a fresh stand-in, while ``load`` CPU-bound processes run; figures at the
    client (sender) and at the controller (the stand-in's servoJ arrivals)."""
    from lfdia_drake.diagrams.hardware_reproduction import run_closed_loop_on_rtde
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
    from tests.ur_sim_fixtures import sim_state, sim_targets, ur_sim

    res, scenario, model, stand_in = _verified_example()
    print(f"verified: {res.report['verification']['accepted']}, task {res.run.t[-1]:.1f} s; {load} CPU hogs")
    rows = []
    with cpu_hogs(load) as pids:
        print(f"hogs {pids}; load average {os.getloadavg()[0]:.2f}", file=sys.stderr)
        for i in range(runs):
            with ur_sim("pick_place_example") as host:
                cost, jitter, _ = baseline_loop(host, seconds_bare, DEFAULT_SPIN)
                tg = sim_targets(host)
            rows.append(("bare ur_rtde servoJ loop", "-", int(np.sum(jitter > PERIOD)), len(jitter), tg,
                         cost, None, os.getloadavg()[0]))
            with ur_sim("pick_place_example", extra=stand_in) as host:
                _, hw = run_closed_loop_on_rtde(res.plan, scenario, res.run, robot_ip=host,
                                                verification={"passed": True}, confirmed=True,
                                                kinematics=model.kinematics, collision=model,
                                                rtde_config=RtdeStationConfig(**(TOLERANT if tolerant else {})))
                tg, st = sim_targets(host), sim_state(host)
            print(f"live run: {hw.stop_reason} ({hw.detail}); paused {hw.paused_s:.3f} s", file=sys.stderr)
            wp = (st.get("workpiece") or {}).get("workpiece_in_jig_error_m")
            rows.append((f"live closed loop ({hw.stop_reason}; dice {1e3 * wp:.1f} mm from the jig)"
                         if wp is not None else f"live closed loop ({hw.stop_reason})", hw.starved_ticks,
                         hw.missed_ticks, hw.ticks, tg, hw.tick_cost_s, hw.diagram_step_s, os.getloadavg()[0]))
        print(f"load average {os.getloadavg()[0]:.2f} at the end (hogs killed next)", file=sys.stderr)
    print("\n| loop | sends | late sends (client) | starved | missed cycles at the controller | largest gap at "
          "the controller (ms) | own cost per send p50 / p99 (us) | Diagram step at 100 Hz p50 / p99 / max (us) "
          "| load |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, starved, late, ticks, tg, cost, steps, la in rows:
        c = np.asarray(cost) * 1e6 if len(cost) else np.zeros(1)
        d = "-" if steps is None or not len(steps) else " / ".join(f"{v:.0f}" for v in (
            np.percentile(steps, 50) * 1e6, np.percentile(steps, 99) * 1e6, np.max(steps) * 1e6))
        missed = tg["servoj_missed_cycles"]
        print(f"| {name} | {tg['servoj_count']} | {late} of {ticks} | {starved} | {missed} "
              f"({missed / max(1, tg['servoj_count'] + missed):.2%}) | {1e3 * tg['servoj_max_gap_s']:.1f} | "
              f"{np.percentile(c, 50):.0f} / {np.percentile(c, 99):.0f} | {d} | {la:.1f} |")


def _sender_row(name, tg, late, ticks, cost, la, extra="") -> str:
    """One row of the senders' table: figures at the controller (the stand-in's record) and at the client."""
    c = np.asarray(cost) * 1e6 if len(cost) else np.zeros(1)
    missed = tg["servoj_missed_cycles"]
    return (f"| {name} | {tg['servoj_count']} | {late} of {ticks} ({late / max(1, ticks):.2%}) | {missed} "
            f"({missed / max(1, tg['servoj_count'] + missed):.2%}) | {1e3 * tg['servoj_max_gap_s']:.1f} | "
            f"{np.percentile(c, 50):.0f} / {np.percentile(c, 99):.0f} | {extra} | {la:.1f} |")


def _stand_in(state: dict) -> str:
    """The stand-in's own account of the run: its priority, its late cycles and longest lag."""
    t = state.get("timing") or {}
    p = t.get("program") or {}
    prio = t.get("realtime_priority")
    return (f"{'SCHED_FIFO ' + str(prio) if prio is not None else 'unprioritised'}, {p.get('late_cycles', '?')} "
            f"cycles late, lag <= {1e3 * p.get('worst_lag_s', float('nan')):.1f} ms")


def senders_comparison(seconds_bare: float, load: int, runs: int, tolerant: bool) -> list:
    """Issue 18, side by side under ``load`` CPU hogs: the bare ur_rtde servoJ loop (``seconds_bare``), then the
    live closed loop of the example task ``runs`` times with the sender as a thread and as a process, each against
    a fresh stand-in. Returns the table's rows."""
    from lfdia_drake.diagrams.hardware_reproduction import run_closed_loop_on_rtde
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
    from tests.ur_sim_fixtures import sim_state, sim_targets, ur_sim

    res, scenario, model, stand_in = _verified_example()
    print(f"verified: {res.report['verification']['accepted']}, task {res.run.t[-1]:.1f} s; {load} CPU hogs",
          file=sys.stderr)
    rows = []
    with cpu_hogs(load):
        for priority in (None, DEFAULT_PRIORITY):
            with ur_sim("pick_place_example", own_session=True) as host:
                la0 = os.getloadavg()[0]
                cost, jitter, _ = baseline_loop(host, seconds_bare, DEFAULT_SPIN, priority=priority)
                tg, st = sim_targets(host), sim_state(host)
            rows.append(_sender_row(f"bare ur_rtde servoJ loop, {seconds_bare:g} s, "
                                    f"{'unprioritised' if priority is None else f'SCHED_FIFO {priority}'}; stand-in "
                                    f"{_stand_in(st)}", tg, int(np.sum(jitter > PERIOD)), len(jitter), cost,
                                    max(la0, os.getloadavg()[0])))
        for sender in ("thread", "process"):
            for i in range(runs):
                # the CLI's default priority (lfdia reproduce --backend rtde), for the thread sender's thread too
                config = RtdeStationConfig(sender=sender, control_period=0.01, realtime_priority=DEFAULT_PRIORITY,
                                           **(TOLERANT if tolerant else {}))
                with ur_sim("pick_place_example", extra=stand_in, own_session=True) as host:
                    la0 = os.getloadavg()[0]
                    _, hw = run_closed_loop_on_rtde(res.plan, scenario, res.run, robot_ip=host,
                                                    verification={"passed": True}, confirmed=True,
                                                    kinematics=model.kinematics, collision=model, rtde_config=config)
                    tg, st = sim_targets(host), sim_state(host)
                wp = (st.get("workpiece") or {}).get("workpiece_in_jig_error_m")
                d = hw.diagram_step_s
                steps = "-" if d is None or not len(d) else " / ".join(
                    f"{1e6 * v:.0f}" for v in (np.percentile(d, 50), np.percentile(d, 99), d.max()))
                what = hw.stop_reason if hw.stop_reason == "finished" else f"{hw.stop_reason}: {hw.detail}"
                print(f"{sender} sender run {i + 1}: {what}; {hw.duration_s:.1f} s, paused {hw.paused_s:.3f} s, "
                      f"slice {hw.timing.get('slice_applied')}", file=sys.stderr)
                name = (f"live closed loop, sender {sender} ({what if hw.stop_reason != 'finished' else 'finished'}"
                        f"{'' if wp is None else f'; dice {1e3 * wp:.1f} mm from the jig'}; {hw.duration_s:.1f} s; "
                        f"stand-in {_stand_in(st)})")
                rows.append(_sender_row(name, tg, hw.missed_ticks, hw.ticks, hw.tick_cost_s,
                                        max(la0, os.getloadavg()[0]), steps))
    header = ("| loop | servoJ received | late sends at the client | missed 2 ms cycles at the controller | largest "
              "gap at the controller (ms) | own cost per send p50 / p99 (us) | Diagram step at 100 Hz p50 / p99 / "
              "max (us) | load |\n|---|---|---|---|---|---|---|---|")
    print("\n" + header)
    print("\n".join(rows))
    return rows


#: the README's RTDE lines (the stand-in, then the live run on it); the address is the run's own loopback
README_STAND_IN = "lfdia ur-sim --scenario pick_place_example --host {host}"
README_RTDE = ("lfdia reproduce {task} --scenario pick_place_example --out {out} --backend rtde "
               "--gains lfdia_drake/data/gains/pick_place_example.yaml --robot-ip {host} --loop-cpu 1")
WATCHDOG_STOPS = ("controller state stale (watchdog)", "loop missed its deadline (watchdog)")


def readme_runs(n: int, load: int, unprioritised: bool = False) -> None:
    """The README's RTDE line ``n`` times in a row, as written (default watchdogs, the operator's "y" typed at its
    prompt through a terminal), each against a fresh ``lfdia ur-sim``, while ``load`` CPU hogs run.

    ``unprioritised``: both lines with ``--no-realtime`` (the stand-in's cycle and the sender process under the
    ordinary scheduler), the A/B of their real-time defaults."""
    import json
    import pty
    import random
    import shlex
    import tempfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    tmp = Path(tempfile.mkdtemp(prefix="bench_readme_rtde_"))
    lfdia = [sys.executable, "-m", "lfdia_drake.cli"]
    task = tmp / "task.json"
    subprocess.run([*lfdia, "learn", "lfdia_drake/data/demonstrations/pick_and_place.csv", "--out", str(task)],
                   cwd=root, check=True, capture_output=True)
    outcomes = []
    with cpu_hogs(load):
        for i in range(n):
            host = f"127.{random.randint(1, 254)}.{random.randint(0, 254)}.{random.randint(2, 254)}"
            out = tmp / f"arm{i}"
            # the stand-in "in a second shell" (README): a session of its own
            off = ["--no-realtime"] if unprioritised else []
            sim = subprocess.Popen([*lfdia, *shlex.split(README_STAND_IN.format(host=host))[1:], *off], cwd=root,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True)
            for line in sim.stdout:  # wait for the stand-in, then let its output go
                if "listening on" in line:
                    break
            threading.Thread(target=lambda f=sim.stdout: [None for _ in f], daemon=True).start()
            master, slave = pty.openpty()
            la0 = os.getloadavg()[0]
            with open(tmp / f"arm{i}.log", "w") as log:
                run = subprocess.Popen([*lfdia, *shlex.split(README_RTDE.format(task=task, out=out, host=host))[1:],
                                        *off], cwd=root, stdin=slave, stdout=log, stderr=subprocess.STDOUT)
                os.close(slave)
                os.write(master, b"y\n")  # the operator's answer, read at the prompt
                code = run.wait(1800)
            os.close(master)
            sim.send_signal(signal.SIGTERM)
            sim.wait(30)
            try:
                hw = json.loads((out / "report.json").read_text())["hardware"]
            except (OSError, ValueError, KeyError):
                hw = {"stop_reason": "no report", "detail": (tmp / f"arm{i}.log").read_text()[-300:]}
            la = max(la0, os.getloadavg()[0])
            outcomes.append((code, hw, la))
            print(f"README run {i + 1}: exit {code}, {hw.get('stop_reason')} {hw.get('detail', '')!r}, "
                  f"sender {hw.get('timing', {}).get('sender')}, load {la:.1f}", file=sys.stderr)
    stops = sum(1 for _, hw, _ in outcomes if hw.get("stop_reason") in WATCHDOG_STOPS)
    print(f"\nREADME RTDE line, {n} runs in a row, {load} CPU hogs: {sum(c == 0 for c, _, _ in outcomes)} exit 0, "
          f"{stops} watchdog stops")
    print("| run | exit | stop reason | sends | missed 2 ms cycles at the client | own cost per send p50 / p99 (us) "
          "| sender real-time | stand-in late cycles, longest lag (ms) | load |\n|---|---|---|---|---|---|---|---|---|")
    for i, (code, hw, la) in enumerate(outcomes):
        cost = hw.get("tick_cost_us", {})
        why = hw.get("stop_reason") if hw.get("stop_reason") == "finished" else \
            f"{hw.get('stop_reason')}: {hw.get('detail', '')}"
        ct = (hw.get("verification") or {}).get("controller_timing") or {}
        late = f"{ct['late_cycles']} of {ct['cycles']}, {1e3 * ct['worst_lag_s']:.1f}" if ct else "-"
        rt = hw.get("timing", {})
        print(f"| {i + 1} | {code} | {why} | {hw.get('sent', 0)} | {hw.get('missed_ticks', 0)} of {hw.get('ticks', 0)} "
              f"| {cost.get('p50', 0):.0f} / {cost.get('p99', 0):.0f} | {rt.get('realtime_priority')} "
              f"({'applied' if rt.get('realtime_applied') else 'not applied'}) | {late} | {la:.1f} |")


DEFAULT_SPIN = 0.0003
#: --tolerant: the watchdogs widened (the loop's deadline, the controller clock, the controller's own watchdog) so
#: that a run on an overloaded machine plays to its end and its figures can be read
TOLERANT = {"deadline_s": 0.5, "stale_s": 0.5, "controller_watchdog_hz": 2.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="pick_place_example")
    ap.add_argument("--only", choices=[w[0] for w in WAITS], action="append", help="run only these modes")
    ap.add_argument("--live", action="store_true",
                    help="issue 18: the bare loop beside the live closed loop of the example task (ServoSender)")
    ap.add_argument("--load", type=int, default=2, help="--live: CPU-bound processes running meanwhile")
    ap.add_argument("--runs", type=int, default=1, help="--live: pairs of runs")
    ap.add_argument("--tolerant", action="store_true", help="--live/--senders: widened watchdogs (see TOLERANT)")
    ap.add_argument("--senders", action="store_true",
                    help="issue 18: the bare loop, the thread sender and the process sender side by side (--load "
                         "hogs; --seconds for the bare loop; --runs live runs of the task per sender)")
    ap.add_argument("--readme-runs", type=int, default=0, metavar="N",
                    help="issue 18: the README's RTDE line N times in a row under --load hogs, watchdog stops counted")
    ap.add_argument("--unprioritised", action="store_true",
                    help="--readme-runs: both README lines with --no-realtime (the A/B of their SCHED_FIFO defaults)")
    args = ap.parse_args()
    if args.senders or args.readme_runs:
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, kernel "
              f"{platform.release()}, load average {os.getloadavg()[0]:.2f} at start, "
              f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
        if args.senders:
            senders_comparison(args.seconds, args.load, args.runs, args.tolerant)
        if args.readme_runs:
            readme_runs(args.readme_runs, args.load, args.unprioritised)
        print(f"load average {os.getloadavg()[0]:.2f} at end, {time.strftime('%H:%M UTC', time.gmtime())}")
        return
    if args.live:
        live_comparison(args.seconds, args.load, args.runs, args.tolerant)
        return
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from tests.ur_sim_fixtures import ur_sim

    scenario = load_builtin_scenario(args.scenario)
    cpu = max(os.sched_getaffinity(0))
    rest = check_loop_cpu(cpu)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start; {args.seconds:g} s per loop at 500 Hz")
    rows, medians, floor = [], {}, None
    # the stand-in's controller cycles run under SCHED_FIFO 60 (when allowed), above the client's 50:
    # a controller's own loop is real-time on its own hardware
    sim_args = ["--realtime-priority", "60"]
    for wait, spin_s, priority, own in WAITS:
        if args.only and wait not in args.only:
            continue
        with ur_sim(args.scenario, extra=sim_args, cpus=rest if own else None) as host:
            if own and floor is None:
                floor = machine_floor(cpu, args.seconds)
            pair, medians[wait] = _measure(scenario, host, args.seconds, spin_s, priority, cpu if own else None,
                                           cpu if own else None)
        rows += [f"| bare ur_rtde (baseline), {wait} {pair[0]}", f"| hardware station Diagram, {wait} {pair[1]}"]
    print("\n| loop, wait | cost per tick p50 / p99 / max (us) | jitter p50 / p99 / max (us) | missed ticks "
          "(episodes; of them with the thread never switched out) | loop thread preempted "
          "| steal (ms, per core or the loop's) | stand-in late cycles |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    if floor is not None:
        print(f"\nmachine floor: a bare busy loop on core {cpu} for {args.seconds:g} s (a stand-in on the others) "
              f"stalled {len(floor)} times for over {PERIOD * 1e3:g} ms"
              + (f", longest {floor.max() * 1e3:.1f} ms" if len(floor) else ""))
    for wait, (b, st) in medians.items():
        print(f"\n{wait}: station / baseline median cost {st / b:.1f}x", end="")
    print(f"\nload average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
