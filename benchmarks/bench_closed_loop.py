"""Closed-loop reproduction (issue 10): real-time factor and per-step cost.

Run: ``python benchmarks/bench_closed_loop.py [--repeat 3]``. Prints
Markdown; figures go to docs/benchmarks.md by hand.

- The closed-loop ``lfdia example`` simulation (sequencer, CDMPs, coupling
  scenes, motion generator, station with the carried dice; 10 ms control
  period, 5 ms plant step; no replay) as a real-time factor, side by side
  with the NumPy reproduction of the same task in the same run.
- Per control step of the coupled move (block field, carried-dice scene):
  the Drake skill controller (SkillSequencer + SkillCdmpSystem +
  SuperquadricCoupling, one discrete update every 10 ms, Simulator
  overhead included) against the NumPy rollout's step (RK4 with the
  coupling at each of its four stages). Target: within 5x.
- The same without coupling (the reach).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from lfdia_drake.apps.example_job import example_scenes, relocation_of
from lfdia_drake.apps.reproduce_job import CONTROL_PERIOD_S, PLANT_TIME_STEP_S
from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.diagrams.closed_loop import simulate_closed_loop
from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings, plan_task, scene_field
from lfdia_drake.diagrams.skill_controller import simulate_skill_controller
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import load_builtin_scenario


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}; best / median of {args.repeat}")
    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    scenario = load_builtin_scenario("pick_place_example")
    model = CollisionModel(scenario)
    kin = model.kinematics
    field, scenes, skill_scenes = example_scenes(task, scenario, kin)
    rel = relocation_of(task)

    def numpy_run():
        return reproduce(task, mode="collaborative", relocation=rel, dt=CONTROL_PERIOD_S,
                         couplings=numpy_couplings(field, scenes, skill_scenes))

    t_np, t_np_med, ref = best(numpy_run, args.repeat)
    taus = [s.tau_s for s in ref.skills]
    plan = plan_task(task, taus=taus, relocation=rel, field=field, scenes=scenes, skill_scenes=skill_scenes,
                     X_FT=kin.tool_transform("tcp"), workpiece=True, open_width_m=scenario.initial_gripper_opening)
    t_cl, t_cl_med, run = best(lambda: simulate_closed_loop(plan, scenario, kinematics=kin, period=CONTROL_PERIOD_S,
                                                            plant_time_step=PLANT_TIME_STEP_S), args.repeat)
    sim = run.t[-1]
    print("\n| run | simulated (s) | wall best / median (s) | real-time factor |")
    print("|---|---|---|---|")
    print(f"| NumPy reproduction (collaborative tau search, dt 10 ms) | {ref.duration:.1f} | "
          f"{t_np:.2f} / {t_np_med:.2f} | {ref.duration / t_np:.0f}x |")
    print(f"| closed-loop Diagram with station and dice (status {run.status}) | {sim:.1f} | "
          f"{t_cl:.2f} / {t_cl_med:.2f} | {sim / t_cl:.1f}x |")

    # per control step: the coupled move alone, and the uncoupled reach
    move, reach = 2, 0
    rows = []
    for k, coupled in ((move, True), (reach, False)):
        goal, start = plan.steps[k].goal, (ref.skills[k].start if k else plan.start_pose)
        dmp, tau = task.skills[k].dmp, taus[k]
        coupling = scene_field(field, scenes[skill_scenes[k]]).coupling() if coupled else None
        n = int(round(tau / CONTROL_PERIOD_S))
        t_numpy, _, _ = best(lambda: dmp.rollout(dt=CONTROL_PERIOD_S, tau=tau, p_start=start[0], q_start=start[1],
                                                 p_goal=goal[0], q_goal=goal[1], coupling=coupling), args.repeat)
        one = plan_task(task, taus=taus, relocation=rel, field=field if coupled else None, scenes=scenes,
                        skill_scenes={k: skill_scenes[k]} if coupled else {})
        one.steps[:] = [one.steps[k]]
        one.dmps[:] = [one.dmps[k]]
        one.start_pose = start
        t_drake, _, out = best(lambda: simulate_skill_controller(one, period=CONTROL_PERIOD_S,
                                                                 max_time_s=n * CONTROL_PERIOD_S, chunk_s=1e3),
                               args.repeat)
        steps = len(out.t) - 1
        rows.append((task.skills[k].name, coupled, 1e6 * t_numpy / n, 1e6 * t_drake / steps))
    print("\n| skill | coupled | NumPy step (us) | Drake controller step (us) | ratio |")
    print("|---|---|---|---|---|")
    for name, coupled, a, b in rows:
        print(f"| {name} | {'yes' if coupled else 'no'} | {a:.0f} | {b:.0f} | {b / a:.1f}x |")


if __name__ == "__main__":
    main()
