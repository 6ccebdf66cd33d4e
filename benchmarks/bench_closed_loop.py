"""Closed-loop reproduction (issues 10, 24): real-time factor, per-step cost, side by side.

Run: ``python benchmarks/bench_closed_loop.py [--repeat 3] [--baseline /path/to/other/checkout]
[--example]``. Prints Markdown; figures go to docs/benchmarks.md by hand.

- The closed-loop ``lfdia example`` simulation (sequencer, CDMPs, coupling
  scenes, motion generator, station with the carried dice; the reproduce
  job's control period and plant step; no replay) as a real-time factor by
  CPU time and by wall time, side by side with the NumPy reproduction of
  the same task in the same process.
- With ``--baseline DIR``: the same measured for the code in DIR (e.g. a
  checkout of main) in a child process with ``PYTHONPATH=DIR``, runs
  alternating with this checkout's, with the load average (/proc/loadavg)
  before each; and the verification figures of both runs (skill end
  distances, grasp offsets, where the dice ended) so a speed-up that
  changes behaviour shows. ``--example`` also times the whole
  ``lfdia example`` job (CPU of the child process and its children, wall)
  for both, each checkout with its own numba and bytecode caches, filled by
  a first run (with ``PYTHONDONTWRITEBYTECODE`` unset for the job: set, the
  bytecode cache stayed empty and every run compiled all its Python
  libraries, some 6 s above a user's warm run); ``--cold`` times that first
  run too (empty caches: a first run after a fresh install).
- Per control step of the coupled move (block field, carried-dice scene):
  the Drake skill controller (SkillSequencer + SkillCdmpSystem +
  SuperquadricCoupling, Simulator overhead included) against the NumPy
  rollout's step (RK4 with the coupling at each of its four stages); the
  same without coupling (the reach). Skipped with ``--baseline``.

CPU time (``time.process_time`` in the child, ``RUSAGE_CHILDREN`` for the
job) is the fairer measure on a shared machine: wall time also counts the
time other processes held the cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def load() -> float:
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), out


def _example_setup():
    from lfdia_drake.apps.example_job import example_scenes, relocation_of
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration.csv_format import read_demonstration
    from lfdia_drake.mtm.learning import learn_task
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.scenario import load_builtin_scenario

    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    scenario = load_builtin_scenario("pick_place_example")
    kin = CollisionModel(scenario).kinematics
    field, scenes, skill_scenes = example_scenes(task, scenario, kin)
    return task, scenario, kin, field, scenes, skill_scenes, relocation_of(task)


def child() -> None:
    """One closed-loop run of the example in this process; prints one JSON line."""
    import numpy as np

    from lfdia_drake.apps import reproduce_job
    from lfdia_drake.diagrams.closed_loop import simulate_closed_loop
    from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings, plan_task
    from lfdia_drake.mtm.reproduction import reproduce

    task, scenario, kin, field, scenes, skill_scenes, rel = _example_setup()
    period, plant_dt = reproduce_job.CONTROL_PERIOD_S, reproduce_job.PLANT_TIME_STEP_S
    c0, w0 = time.process_time(), time.perf_counter()
    ref = reproduce(task, mode="collaborative", relocation=rel, dt=period,
                    couplings=numpy_couplings(field, scenes, skill_scenes))
    c1, w1 = time.process_time(), time.perf_counter()
    plan = plan_task(task, taus=[s.tau_s for s in ref.skills], relocation=rel, field=field, scenes=scenes,
                     skill_scenes=skill_scenes, X_FT=kin.tool_transform("tcp"), workpiece=True,
                     open_width_m=scenario.initial_gripper_opening)
    c2, w2 = time.process_time(), time.perf_counter()
    run = simulate_closed_loop(plan, scenario, kinematics=kin, period=period, plant_time_step=plant_dt)
    c3, w3 = time.process_time(), time.perf_counter()
    print(json.dumps({
        "numpy_cpu_s": c1 - c0, "numpy_wall_s": w1 - w0, "numpy_simulated_s": ref.duration,
        "cpu_s": c3 - c2, "wall_s": w3 - w2, "loop_wall_s": run.wall_s, "simulated_s": float(run.t[-1]),
        "loop_cpu_s": getattr(run, "cpu_s", None),  # the simulation without the build (None: older checkouts)
        "plant_time_step_s": plant_dt, "status": run.status,
        "end_distance_mm": [None if s["end_distance_m"] is None else 1e3 * s["end_distance_m"] for s in run.skills],
        "grasp_offsets_mm": [1e3 * e[2] for e in run.grasp_events],
        "dice_end_m": np.asarray(run.workpiece["p"][-1]).tolist()}))


def run_child(path: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(path))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child"], env=env, check=True,
                         capture_output=True, text=True, timeout=1800, cwd=tempfile.gettempdir()).stdout
    return json.loads(out.strip().splitlines()[-1])


def run_example(path: Path, caches: Path | None = None) -> dict:
    """``lfdia example`` of the checkout at ``path`` in a child process: CPU, wall, report figures.

    ``caches``: a folder for numba's cache and the bytecode (``NUMBA_CACHE_DIR``,
    ``PYTHONPYCACHEPREFIX``); empty, the run is a first run after a fresh install."""
    env = dict(os.environ, PYTHONPATH=str(path))
    if caches is not None:
        env.update(NUMBA_CACHE_DIR=str(caches / "numba"), PYTHONPYCACHEPREFIX=str(caches / "pyc"))
        # PYTHONDONTWRITEBYTECODE (set in some shells and CI) would leave the prefix empty: every
        # "warm" run then compiled all of NumPy, SciPy, Matplotlib and pydrake's Python from source
        # (about 6 s of CPU more than a user's warm run, who has the bytecode pip wrote)
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        # cwd = tmp: with ``-m`` the working directory comes first on sys.path, before PYTHONPATH
        done = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "example", "--out", f"{tmp}/example"],
                              env=env, capture_output=True, text=True, timeout=1800, cwd=tmp)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode not in (0, 1):  # 1: verification refused, the report is still written
            raise RuntimeError(f"lfdia example exited {done.returncode}: {done.stderr.strip().splitlines()[-1:]}")
        report = json.loads(Path(f"{tmp}/example/report.json").read_text())
    v, cl = report["verification"], report["closed_loop"]
    if done.returncode:
        print(f"lfdia example ({path}) exited 1: {v.get('refused_because')}", file=sys.stderr)
    return {"cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), "wall_s": wall,
            "closed_loop_wall_s": cl["wall_s"], "goal_error_mm": 1e3 * v["goal_position_error_m"],
            "clearance_mm": 1e3 * v["min_clearance_m"], "dice_in_jig_mm": 1e3 * v["workpiece_in_jig_error_m"],
            "dice_yaw_deg": v["workpiece_in_jig_yaw_error_deg"], "accepted": v["accepted"]}


def compare(baseline: Path, repeat: int, example: bool, cold: bool = False) -> None:
    rows = {"baseline": [], "this": []}
    jobs = {"baseline": [], "this": []}
    colds = {}
    tmp = tempfile.TemporaryDirectory()
    caches = {name: Path(tmp.name) / name for name in rows}  # one numba + bytecode cache per checkout
    if example:
        for name, path in (("baseline", baseline), ("this", HERE)):
            # the first run on an empty cache: timed with --cold, else only to fill the cache
            la = load()
            e = run_example(path, caches[name])
            e["load"] = la
            if cold:
                colds[name] = e
            print(f"{name}: load {la:.1f}, lfdia example {'cold' if cold else '(filling the caches)'} "
                  f"{e['cpu_s']:.1f} s CPU, {e['wall_s']:.1f} s wall", file=sys.stderr)
    for i in range(repeat):
        for name, path in (("baseline", baseline), ("this", HERE)):
            la = load()
            r = run_child(path)
            r["load"] = la
            rows[name].append(r)
            print(f"[{i + 1}/{repeat}] {name}: load {la:.1f}, closed loop {r['cpu_s']:.2f} s CPU, "
                  f"{r['wall_s']:.2f} s wall", file=sys.stderr)
            if example:
                la = load()
                e = run_example(path, caches[name])
                e["load"] = la
                jobs[name].append(e)
                print(f"[{i + 1}/{repeat}] {name}: load {la:.1f}, lfdia example {e['cpu_s']:.1f} s CPU, "
                      f"{e['wall_s']:.1f} s wall", file=sys.stderr)

    def med(name, key, src=rows):
        return statistics.median(r[key] for r in src[name])

    def least(name, key, src=rows):  # the run least disturbed by other processes
        return min(r[key] for r in src[name])

    sim = rows["this"][0]["simulated_s"]
    loads = [r["load"] for v in (*rows.values(), *jobs.values()) for r in v] + [e["load"] for e in colds.values()]
    print(f"\nmachine: {platform.machine()}, {os.cpu_count()} cores; median of {repeat} alternating runs; "
          f"load average before the runs {min(loads):.1f} to {max(loads):.1f}\n")
    print("| closed loop of `lfdia example` | baseline | this checkout | this / baseline |")
    print("|---|---|---|---|")
    print(f"| plant time step (s) | {rows['baseline'][0]['plant_time_step_s']} | {rows['this'][0]['plant_time_step_s']} | |")
    for key, label in (("cpu_s", "build + simulate, CPU (s)"), ("wall_s", "build + simulate, wall (s)"),
                       ("numpy_cpu_s", "NumPy collaborative reproduction, CPU (s)")):
        a, b = med("baseline", key), med("this", key)
        print(f"| {label} | {a:.2f} | {b:.2f} | {b / a:.2f} |")
    a, b = sim / med("baseline", "cpu_s"), sim / med("this", "cpu_s")
    print(f"| real-time factor by CPU ({sim:.2f} s simulated) | {a:.1f}x | {b:.1f}x | {b / a:.2f} |")
    a, b = least("baseline", "cpu_s"), least("this", "cpu_s")
    print(f"| build + simulate, least CPU of the runs (s) | {a:.2f} | {b:.2f} | {b / a:.2f} |")
    print(f"| real-time factor by least CPU | {sim / a:.1f}x | {sim / b:.1f}x | {a / b:.2f} |")
    a, b = sim / med("baseline", "wall_s"), sim / med("this", "wall_s")
    print(f"| real-time factor by wall | {a:.1f}x | {b:.1f}x | {b / a:.2f} |")
    loop = {name: [r["loop_cpu_s"] for r in v if r.get("loop_cpu_s") is not None] for name, v in rows.items()}
    cells = [f"{statistics.median(v):.2f} ({sim / statistics.median(v):.1f}x)" if v else "n/a" for v in loop.values()]
    print(f"| simulation alone (no build), CPU, median (s; real-time factor) | {cells[0]} | {cells[1]} | |")
    print("\n| verification (last run) | baseline | this checkout |")
    print("|---|---|---|")
    A, B = rows["baseline"][-1], rows["this"][-1]
    print(f"| status | {A['status']} | {B['status']} |")
    print(f"| skill end distances (mm) | {', '.join(f'{d:.2f}' for d in A['end_distance_mm'])} | "
          f"{', '.join(f'{d:.2f}' for d in B['end_distance_mm'])} |")
    print(f"| grasp / release offset (mm) | {', '.join(f'{d:.2f}' for d in A['grasp_offsets_mm'])} | "
          f"{', '.join(f'{d:.2f}' for d in B['grasp_offsets_mm'])} |")
    d = 1e3 * max(abs(x - y) for x, y in zip(A["dice_end_m"], B["dice_end_m"]))
    print(f"| dice end position (m) | {[round(x, 5) for x in A['dice_end_m']]} | "
          f"{[round(x, 5) for x in B['dice_end_m']]} (differs by {d:.2f} mm) |")
    if example:
        print(f"\n| `lfdia example` (whole job, replay recorded; median of {repeat}) | baseline | this checkout | "
          "this / baseline |")
        print("|---|---|---|---|")
        for key, label in (("cpu_s", "CPU (s)"), ("wall_s", "wall (s)"), ("closed_loop_wall_s", "closed loop wall (s)")):
            a, b = med("baseline", key, jobs), med("this", key, jobs)
            print(f"| warm: {label} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
        for key, label in (("cpu_s", "CPU (s)"), ("wall_s", "wall (s)")):
            a, b = least("baseline", key, jobs), least("this", key, jobs)
            print(f"| warm: least {label} of the runs | {a:.1f} | {b:.1f} | {b / a:.2f} |")
        if colds:
            a, b = colds["baseline"], colds["this"]
            print(f"| cold (empty numba and bytecode caches): CPU (s) | {a['cpu_s']:.1f} | {b['cpu_s']:.1f} | "
                  f"{b['cpu_s'] / a['cpu_s']:.2f} |")
            print(f"| cold: wall (s) | {a['wall_s']:.1f} | {b['wall_s']:.1f} | {b['wall_s'] / a['wall_s']:.2f} |")
            print(f"| cold: load average before | {a['load']:.1f} | {b['load']:.1f} | |")
        print(f"| warm: load average before (median) | {med('baseline', 'load', jobs):.1f} | "
              f"{med('this', 'load', jobs):.1f} | |")
        A, B = jobs["baseline"][-1], jobs["this"][-1]
        for key, label in (("goal_error_mm", "goal error (mm)"), ("clearance_mm", "arm clearance (mm)"),
                           ("dice_in_jig_mm", "dice from its place in the jig (mm)"),
                           ("dice_yaw_deg", "dice yaw error (deg)")):
            print(f"| {label} | {A[key]:.2f} | {B[key]:.2f} | |")
        print(f"| verification accepted | {A['accepted']} | {B['accepted']} | |")


def per_step(repeat: int) -> None:
    """This checkout alone: real-time factors and per-step cost (the issue-10 tables)."""
    from lfdia_drake.apps.reproduce_job import CONTROL_PERIOD_S, PLANT_TIME_STEP_S
    from lfdia_drake.diagrams.closed_loop import simulate_closed_loop
    from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings, plan_task, scene_field
    from lfdia_drake.diagrams.skill_controller import simulate_skill_controller
    from lfdia_drake.mtm.reproduction import reproduce

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {load():.1f}; best / median of {repeat}")
    task, scenario, kin, field, scenes, skill_scenes, rel = _example_setup()

    def numpy_run():
        return reproduce(task, mode="collaborative", relocation=rel, dt=CONTROL_PERIOD_S,
                         couplings=numpy_couplings(field, scenes, skill_scenes))

    t_np, t_np_med, ref = best(numpy_run, repeat)
    taus = [s.tau_s for s in ref.skills]
    plan = plan_task(task, taus=taus, relocation=rel, field=field, scenes=scenes, skill_scenes=skill_scenes,
                     X_FT=kin.tool_transform("tcp"), workpiece=True, open_width_m=scenario.initial_gripper_opening)
    t_cl, t_cl_med, run = best(lambda: simulate_closed_loop(plan, scenario, kinematics=kin, period=CONTROL_PERIOD_S,
                                                            plant_time_step=PLANT_TIME_STEP_S), repeat)
    sim = run.t[-1]
    print("\n| run | simulated (s) | wall best / median (s) | real-time factor |")
    print("|---|---|---|---|")
    print(f"| NumPy reproduction (collaborative tau search, dt 10 ms) | {ref.duration:.1f} | "
          f"{t_np:.2f} / {t_np_med:.2f} | {ref.duration / t_np:.0f}x |")
    print(f"| closed-loop Diagram with station and dice (status {run.status}) | {sim:.1f} | "
          f"{t_cl:.2f} / {t_cl_med:.2f} | {sim / t_cl:.1f}x |")

    move, reach = 2, 0
    rows = []
    for k, coupled in ((move, True), (reach, False)):
        goal, start = plan.steps[k].goal, (ref.skills[k].start if k else plan.start_pose)
        dmp, tau = task.skills[k].dmp, taus[k]
        coupling = scene_field(field, scenes[skill_scenes[k]]).coupling() if coupled else None
        n = int(round(tau / CONTROL_PERIOD_S))
        t_numpy, _, _ = best(lambda: dmp.rollout(dt=CONTROL_PERIOD_S, tau=tau, p_start=start[0], q_start=start[1],
                                                 p_goal=goal[0], q_goal=goal[1], coupling=coupling), repeat)
        one = plan_task(task, taus=taus, relocation=rel, field=field if coupled else None, scenes=scenes,
                        skill_scenes={k: skill_scenes[k]} if coupled else {})
        one.steps[:] = [one.steps[k]]
        one.dmps[:] = [one.dmps[k]]
        one.start_pose = start
        t_drake, _, out = best(lambda: simulate_skill_controller(one, period=CONTROL_PERIOD_S,
                                                                 max_time_s=n * CONTROL_PERIOD_S, chunk_s=1e3),
                               repeat)
        steps = len(out.t) - 1
        rows.append((task.skills[k].name, coupled, 1e6 * t_numpy / n, 1e6 * t_drake / steps))
    print("\n| skill | coupled | NumPy step (us) | Drake controller step (us) | ratio |")
    print("|---|---|---|---|---|")
    for name, coupled, a, b in rows:
        print(f"| {name} | {'yes' if coupled else 'no'} | {a:.0f} | {b:.0f} | {b / a:.1f}x |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout to run side by side (e.g. main)")
    ap.add_argument("--example", action="store_true", help="with --baseline: also time the whole lfdia example")
    ap.add_argument("--cold", action="store_true",
                    help="with --example: also time each checkout's first lfdia example on empty caches")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child()
    elif args.baseline is not None:
        compare(args.baseline.resolve(), args.repeat, args.example or args.cold, args.cold)
    else:
        per_step(args.repeat)


if __name__ == "__main__":
    main()
