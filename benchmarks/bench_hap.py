"""Benchmark: HAP map build, coverage, peak memory and the dynamic-object update (issue 9).

Run:  python benchmarks/bench_hap.py [--skip-baseline] [--cases wall,nowall,fine,dynamic]

Every case runs in its own subprocess (clean peak RSS) and prints one JSON
line; the parent prints a Markdown table. Cases:

- ``wall``: chapter3_wall, 1,400 flange poses, real collision scene;
  in this process (1 worker) and on a 2-process fork pool.
- ``nowall``: the same task space, bench only (more poses reachable).
- ``fine``: the same space at 0.05 m (19 x 13 x 7 x 5 = 8,645 poses), ball
  radius 0.08 m (the 0.16 m ball of the 0.1 m grid scaled with the step:
  the same 18 neighbour positions).
- ``dynamic``: a 15 x 15 x 20 cm box moved to 20 positions over the wall
  scene map: median and worst update, and the one-off preparation.
- ``baseline``: the reference algorithm written plainly in the same run
  (eager segment check at every improving relaxation with
  ``CollisionModel.segment_in_collision``, per-neighbour Python branch
  matching, no tables or caches) on the wall scene, same parameters and
  roots policy; its dynamic update is a full rebuild.

Targets (2 cores): wall < 2 s, no wall < 5 s, fine < 30 s, update < 100 ms,
R* >= 500 poses on the wall scene.

Side by side: ``--against DIR [--rounds N] [--cases wall] [--against-workers K]`` runs every case
of this tree and of the source tree DIR (e.g. ``git archive <commit> | tar
x -C DIR``) alternately, N rounds, each run in its own process with
PYTHONPATH on its tree, and prints per tree the median and smallest wall and
CPU time, the load average (``/proc/loadavg``, 1 min) around each run and
whether the two trees built the same map (reachable poses, R*, subspace
sizes, R* min clearance, neighbour jumps). On a shared machine the CPU column
is the figure to compare, and the alternation exposes both trees to the same
load. ``--against-workers K`` builds on a fork pool of K processes instead
(``lfdia hap``'s default is one per core).
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

NOWALL_YAML = """
name: chapter3_nowall
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_model:
    name: workbench
    file: package://lfdia_drake_models/workcell/workbench.sdf
- add_weld:
    parent: world
    child: workbench::workbench
    X_PC:
      translation: [0.0, -0.35, 0.0]
"""


def _scenario(case):
    from lfdia_drake.robot.scenario import TaskSpace, load_builtin_scenario, load_scenario

    s = load_builtin_scenario("chapter3_wall")
    if case == "nowall":
        return dataclasses.replace(load_scenario(text=NOWALL_YAML), task_space=s.task_space)
    if case == "fine":
        ts = s.task_space
        return dataclasses.replace(s, task_space=TaskSpace(lower=ts.lower, upper=ts.upper, step=0.05,
                                                           orientations=ts.orientations, frame=ts.frame))
    return s


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (pool workers)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_case(case: str, workers: int) -> dict:
    from lfdia_drake.hap import HapParameters, build_hap_map
    from lfdia_drake.hap.executor import ProcessPoolHapExecutor, SerialExecutor

    scenario = _scenario("wall" if case in ("dynamic", "baseline") else case)
    params = HapParameters(ball_radius_m=0.08) if case == "fine" else HapParameters()
    if case == "baseline":
        return naive_baseline(scenario, params)
    ex = ProcessPoolHapExecutor(workers, mp_context="fork") if workers > 1 else SerialExecutor()
    t, c = time.perf_counter(), _cpu_s()
    m = build_hap_map(scenario, parameters=params, executor=ex)
    build = time.perf_counter() - t
    ex.close()
    cpu = _cpu_s() - c
    out = {"case": case, "workers": workers, "poses": len(m), "build_s": build, "cpu_s": cpu,
           "reachable": int(m.free.any(axis=1).sum()), "r_star": m.r_star_size, "subspaces": m.subspace_sizes,
           "peak_rss_mb": _peak_mb()}
    if hasattr(m, "neighbour_jumps"):  # issue 19 maps (the script also runs on older code for comparison)
        j = m.neighbour_jumps()
        out.update(min_clearance_m=m.min_clearance_m, max_neighbour_jump_rad=j["max_neighbour_jump_rad"],
                   pairs_over_eps=j["pairs_over_eps"], margin_m=m.parameters.clearance_margin_m,
                   eps_scope=m.parameters.eps_scope)
    if case == "dynamic":
        from lfdia_drake.robot.scenario import DynamicObject

        t = time.perf_counter()
        m.prepare_dynamic()
        out["prepare_s"] = time.perf_counter() - t
        rng = np.random.default_rng(0)
        times, cpu, changed = [], [], []
        for _ in range(20):
            p = [rng.uniform(-0.4, 0.4), rng.uniform(-0.8, -0.3), rng.uniform(0.05, 0.3)]
            obj = DynamicObject(name="box", shape="box", size=[0.15, 0.15, 0.2], position=p)
            t, c = time.perf_counter(), time.process_time()
            changed.append(len(m.set_dynamic_object(obj)))
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        t = time.perf_counter()
        m.remove_dynamic_object("box")
        out.update(update_median_ms=1e3 * statistics.median(times), update_max_ms=1e3 * max(times),
                   update_cpu_median_ms=1e3 * statistics.median(cpu), update_cpu_max_ms=1e3 * max(cpu),
                   remove_ms=1e3 * (time.perf_counter() - t), changed_median=statistics.median(changed))
    return out


def naive_baseline(scenario, params) -> dict:
    """The reference algorithm, plainly: see the module docstring."""
    from lfdia_drake.hap.task_space import task_space_of
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.kinematics import nearest_equivalent

    t0, c0 = time.perf_counter(), _cpu_s()
    model = CollisionModel(scenario)
    ts = task_space_of(scenario)
    X = ts.transforms()
    sols = []
    for x in X:
        Q = model.kinematics.ik(x, ts.frame)
        sols.append([q for q in Q if not model.in_collision(q)])
    n = len(sols)
    P = ts.positions
    nbrs = [np.flatnonzero((np.linalg.norm(P - P[i], axis=1) <= params.ball_radius_m + 1e-9)
                           & (np.arange(n) != i)) for i in range(n)]
    rng = np.random.default_rng(params.seed)
    covered = np.zeros(n, bool)
    sizes, mean0 = [], None
    for _k in range(params.n_subspaces):
        pairs = [(i, j) for i in range(n) if not covered[i] for j in range(len(sols[i]))
                 if mean0 is None or np.linalg.norm(nearest_equivalent(sols[i][j], mean0) - mean0) <= params.zeta]
        if not pairs:
            break
        roots = [pairs[r] for r in rng.choice(len(pairs), size=min(params.n_roots, len(pairs)), replace=False)]
        best = None
        for r, b in roots:
            f, cost = {r: sols[r][b]}, {r: 0.0}
            heap, done = [(0.0, r)], set()
            while heap:
                c, u = heapq.heappop(heap)
                if u in done:
                    continue
                done.add(u)
                for v in nbrs[u]:
                    if v in done or not sols[v]:
                        continue
                    cands = [nearest_equivalent(q, f[u]) for q in sols[v]]
                    cands = [q for q in cands if np.max(np.abs(q - f[u])) <= params.eps_rad]
                    if not cands:
                        continue
                    q = min(cands, key=lambda q: np.linalg.norm(q - f[u]))
                    cn = c + np.linalg.norm(q - f[u]) + (params.c_max if covered[v] else 0.0)
                    if cn < cost.get(v, np.inf) and not model.segment_in_collision(
                            f[u], q, step=params.interpolation_step_rad):
                        f[v], cost[v] = q, cn
                        heapq.heappush(heap, (cn, v))
            objective = sum(cost.values()) + params.c_max * (n - len(cost))
            if best is None or objective < best[0]:
                best = (objective, f)
        mapped = np.zeros(n, bool)
        mapped[list(best[1])] = True
        sizes.append(int(mapped.sum()))
        covered |= mapped
        if mean0 is None:
            mean0 = np.mean([best[1][i] for i in best[1]], axis=0)
    build = time.perf_counter() - t0
    return {"case": "baseline", "workers": 1, "poses": n, "build_s": build, "cpu_s": _cpu_s() - c0,
            "reachable": int(sum(1 for s in sols if s)), "r_star": max(sizes),
            "subspaces": sorted(sizes, reverse=True), "peak_rss_mb": _peak_mb(), "update_median_ms": 1e3 * build}


def _run_in(tree: str, case: str, workers: int) -> dict:
    """One case in a fresh process importing ``tree``'s lfdia_drake (this file's code runs the case)."""
    env = dict(os.environ, PYTHONPATH=tree)
    load0 = os.getloadavg()[0]
    proc = subprocess.run([sys.executable, __file__, "--case", case, "--workers", str(workers)], env=env,
                          capture_output=True, text=True, check=True, cwd=tree)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["load"] = (load0 + os.getloadavg()[0]) / 2
    return out


_SAME_MAP = ("reachable", "r_star", "subspaces", "min_clearance_m", "max_neighbour_jump_rad", "pairs_over_eps")


def side_by_side(against: str, cases, rounds: int, workers: int = 1) -> None:
    """See the module docstring (``--against``)."""
    import statistics as st

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    trees = {"this tree": here, f"against ({against})": os.path.abspath(against)}
    rows = {(name, c): [] for name in trees for c in cases}
    print(f"machine: {os.cpu_count()} cores; {rounds} rounds, trees alternating, {workers} worker(s); load average "
          f"at the start {os.getloadavg()[0]:.1f}")
    for k in range(rounds):
        order = list(trees.items()) if k % 2 == 0 else list(trees.items())[::-1]
        for c in cases:
            for name, tree in order:
                r = _run_in(tree, c, workers)
                rows[(name, c)].append(r)
                print(f"# round {k + 1} {name} {c}: wall {r['build_s']:.2f} s, CPU {r['cpu_s']:.2f} s, "
                      f"load {r['load']:.1f}", file=sys.stderr)
    print("| code | case | runs | build wall median / min (s) | build CPU median / min (s) | load during runs | "
          "reachable | R* | subspaces |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (name, c), rs in rows.items():
        w, cpu, load = [r["build_s"] for r in rs], [r["cpu_s"] for r in rs], [r["load"] for r in rs]
        print(f"| {name} | {c} | {len(rs)} | {st.median(w):.2f} / {min(w):.2f} | {st.median(cpu):.2f} / "
              f"{min(cpu):.2f} | {min(load):.1f} to {max(load):.1f} | {rs[0]['reachable']} | {rs[0]['r_star']} | "
              f"{', '.join(map(str, rs[0]['subspaces']))} |")
    for c in cases:
        maps = [{k: r.get(k) for k in _SAME_MAP} for name in trees for r in rows[(name, c)]]
        print(f"\n{c}: the same map in every run of both trees: {all(m == maps[0] for m in maps)}")
        a, b = (st.median([r["cpu_s"] for r in rows[(name, c)]]) for name in trees)
        print(f"{c}: CPU median ratio this tree / against = {a / b:.3f}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", help=argparse.SUPPRESS)
    parser.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--cases", default="wall,nowall,fine,dynamic,baseline")
    parser.add_argument("--skip-baseline", action="store_true")
    parser.add_argument("--against", metavar="DIR", help="a source tree to run side by side (see the docstring)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--against-workers", type=int, default=1, metavar="N",
                        help="with --against: build in N processes (a fork pool; 1 = in the process)")
    args = parser.parse_args(argv)
    if args.case:
        print(json.dumps(run_case(args.case, args.workers)))
        return
    if args.against:
        side_by_side(args.against, [c for c in args.cases.split(",") if c != "baseline"], args.rounds,
                     args.against_workers)
        return
    plan = []
    for case in args.cases.split(","):
        if case == "baseline" and args.skip_baseline:
            continue
        plan += [(case, 1)] + ([(case, 2)] if case in ("wall", "nowall", "fine") else [])
    rows = []
    for case, workers in plan:
        proc = subprocess.run([sys.executable, __file__, "--case", case, "--workers", str(workers)],
                              capture_output=True, text=True, check=True)
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        print(f"# {case} x{workers}: {rows[-1]}", file=sys.stderr)
    base = next((r for r in rows if r["case"] == "baseline"), None)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end")
    for r in rows:
        if "margin_m" in r:
            print(f"# {r['case']} x{r['workers']}: margin {r['margin_m'] * 1e3:.1f} mm, eps on {r['eps_scope']}: "
                  f"R* min clearance {r['min_clearance_m']}, max same-orientation neighbour jump "
                  f"{r['max_neighbour_jump_rad']:.3f} rad, {r['pairs_over_eps']} pairs over eps")
    print("| case | workers | poses | build wall (s) | build CPU (s) | reachable | R* | subspaces | peak RSS (MB) "
          "| CPU / baseline CPU |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{r['cpu_s'] / base['cpu_s']:.3f}" if base and r["case"] in ("wall", "dynamic") else "-"
        print(f"| {r['case']} | {r['workers']} | {r['poses']} | {r['build_s']:.2f} | {r['cpu_s']:.2f} | "
              f"{r['reachable']} | {r['r_star']} | {', '.join(map(str, r['subspaces']))} | {r['peak_rss_mb']:.0f} "
              f"| {ratio} |")
    for r in rows:
        if r["case"] == "dynamic":
            b = f"; baseline (full rebuild) {base['build_s'] * 1e3:.0f} ms" if base else ""
            print(f"\ndynamic update (box moved to 20 places): median {r['update_median_ms']:.1f} ms, worst "
                  f"{r['update_max_ms']:.1f} ms (CPU median {r['update_cpu_median_ms']:.1f} ms, worst "
                  f"{r['update_cpu_max_ms']:.1f} ms), remove {r['remove_ms']:.1f} ms, one-off preparation "
                  f"{r['prepare_s'] * 1e3:.0f} ms, median {r['changed_median']:.0f} poses changed{b}")


if __name__ == "__main__":
    main()
