"""Benchmark: the hardware station's 2 ms tick against the ``lfdia ur-sim`` stand-in (issue 11).

Run:  python benchmarks/bench_rtde_loop.py [--seconds 10] [--scenario pick_place_example]

Starts a stand-in on a random loopback address (its own process), then, in
this process and against it, times two 500 Hz loops of the same length:

- baseline: the bare ur_rtde loop a hand-written driver would run
  (``getActualQ``, ``getActualQd``, ``servoJ``, ``waitPeriod``), no Drake;
- station: :func:`run_hardware` on a Diagram of the hardware station and a
  joint trajectory source: read state + safety checks, Diagram step, clamp,
  servoJ, gripper, in one ``Simulator.AdvanceTo`` per tick.

Each pair runs three times: waiting for the slot by sleeping, then
busy-waiting ur_rtde's 300 us slack (the default of :func:`run_hardware`);
by busy-waiting the whole period; and sleeping under SCHED_FIFO (when the
system allows it). Prints per-tick cost (the loop's own work, wait excluded), start jitter
(actual start minus its slot) and missed ticks (started a period late).
Target (issue 11): station cost < 200 us per tick, no missed tick in 60 s
on a quiet machine. The stand-in's own load (a Drake plant at 500 Hz in
Python) shares the cores.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


from lfdia_drake.diagrams.hardware_loop import wait_until  # noqa: E402
from lfdia_drake.hardware.realtime import realtime_thread  # noqa: E402


def _stats(a) -> str:
    a = np.asarray(a) * 1e6
    return f"{np.percentile(a, 50):7.0f} / {np.percentile(a, 99):7.0f} / {a.max():8.0f}"


def baseline_loop(host: str, seconds: float, spin_s: float):
    import rtde_control
    import rtde_receive

    r = rtde_receive.RTDEReceiveInterface(host, 500.0)
    c = rtde_control.RTDEControlInterface(host, 500.0)
    q0 = np.array(r.getActualQ())
    n = int(seconds * 500)
    cost, jitter = np.zeros(n), np.zeros(n)
    start = time.perf_counter()
    for k in range(n):
        slot = start + k * 0.002
        wait_until(slot, spin_s)
        begin = time.perf_counter()
        jitter[k] = begin - slot
        q, qd = r.getActualQ(), r.getActualQd()
        c.servoJ((q0 + 0.05 * np.sin(k * 0.002)).tolist(), 0.5, 0.5, 0.002, 0.1, 300)
        del q, qd
        cost[k] = time.perf_counter() - begin
    c.servoStop(4.0)
    c.stopScript()
    c.disconnect()
    r.disconnect()
    return cost, jitter


def station_loop(scenario, host: str, seconds: float, spin_s: float, realtime_priority=None):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from lfdia_drake.diagrams.hardware_loop import run_hardware
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig, station_session
    from lfdia_drake.diagrams.station import MakeStation

    station = MakeStation(scenario, hardware=True, robot_ip=host,
                          rtde_config=RtdeStationConfig(deadline_s=0.5, stale_s=0.5))
    session = station_session(station)
    q0 = np.array(session.link.receive.getActualQ())
    t = np.linspace(0.0, seconds, 50)
    knots = q0[:, None] + 0.05 * np.sin(t)[None, :]
    b = DiagramBuilder()
    st = b.AddSystem(station)
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, knots)))
    b.Connect(src.get_output_port(), st.GetInputPort("ur5e.position"))
    g = b.AddSystem(ConstantVectorSource([scenario.initial_gripper_opening]))
    b.Connect(g.get_output_port(), st.GetInputPort("gripper.command"))
    sim = Simulator(b.Build())
    sim.Initialize()
    session.move_to_start(q0, verification={"passed": True}, confirmed=True)
    run = run_hardware(sim, session, until=seconds, spin_s=spin_s, realtime_priority=realtime_priority)
    session.close()
    return run


#: (name, busy-wait before the slot s, SCHED_FIFO priority): ur_rtde's slack (the default), the whole period,
#: and the default under real-time scheduling (needs root or CAP_SYS_NICE; refused with a warning otherwise)
WAITS = (("sleep", 0.0003, None), ("spin", 0.002, None), ("sleep + SCHED_FIFO 50", 0.0003, 50))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="pick_place_example")
    args = ap.parse_args()
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from tests.ur_sim_fixtures import sim_state, ur_sim

    scenario = load_builtin_scenario(args.scenario)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start; {args.seconds:g} s per loop at 500 Hz")
    rows, medians = [], {}
    # the stand-in's controller cycles run under SCHED_FIFO 60 (when allowed), above the client's 50:
    # a controller's own loop is real-time on its own hardware
    with ur_sim(args.scenario, extra=["--realtime-priority", "60"]) as host:
        for wait, spin_s, priority in WAITS:
            with realtime_thread(priority):
                b_cost, b_jit = baseline_loop(host, args.seconds, spin_s)
            late_before = sim_state(host)["late_ticks"]
            run = station_loop(scenario, host, args.seconds, spin_s, priority)
            late = sim_state(host)["late_ticks"] - late_before
            medians[wait] = (np.median(b_cost), np.median(run.tick_cost_s))
            rows.append(f"| bare ur_rtde (baseline), {wait} | {_stats(b_cost)} | {_stats(b_jit)} | "
                        f"{int(np.sum(b_jit > 0.002))} | |")
            rows.append(f"| hardware station Diagram, {wait} | {_stats(run.tick_cost_s)} | "
                        f"{_stats(run.tick_jitter_s)} | {run.missed_ticks} | {late} |")
            print(f"{wait}: stop reason {run.stop_reason}; {run.sent} commands sent, {run.clamped} clamped",
                  file=sys.stderr)
    print("\n| loop, wait | cost per tick p50 / p99 / max (us) | jitter p50 / p99 / max (us) | missed ticks "
          "| stand-in late cycles |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    for wait, (b, st) in medians.items():
        print(f"\n{wait}: station / baseline median cost {st / b:.1f}x", end="")
    print(f"\nload average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
