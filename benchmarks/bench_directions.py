"""Benchmark: the two-direction HAP map and the guidance's per-frame cost (issue 23 item 2).

Run:  python benchmarks/bench_directions.py [--repeats 2]

Builds, alternately and in this process (1 worker), the one-direction map
of ``chapter3_wall`` (1,400 poses: down plus four 45 deg tilts) and the
two maps of ``chapter3_wall_directions`` (the same 1,400 plus 1,120
horizontal poses on the same grid), reporting wall and CPU time
(``time.process_time``: the figure to compare on a shared machine), the
load average, and then the cost of one ``DirectionalGuidance.update``
(direction choice, closed-form IK of the device pose, branch rule) over a
full turn of the tool about a point, and of the save/load round trip.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    from scipy.spatial.transform import Rotation

    from lfdia_drake.guidance.directions import DirectionalGuidance
    from lfdia_drake.hap import build_hap_map
    from lfdia_drake.hap.directions import MultiDirectionMap, build_direction_maps
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.scenario import load_builtin_scenario

    one, two = load_builtin_scenario("chapter3_wall"), load_builtin_scenario("chapter3_wall_directions")
    print(f"load average at start {os.getloadavg()[0]:.1f}")
    print("| case | poses | build wall (s) | build CPU (s) | R* per direction |")
    print("|---|---|---|---|---|")
    multi = None
    for _ in range(args.repeats):
        m, w, c = _timed(lambda: build_hap_map(one))
        print(f"| chapter3_wall, one direction | {len(m)} | {w:.2f} | {c:.2f} | {m.r_star_size} |")
        multi, w, c = _timed(lambda: build_direction_maps(two))
        sizes = ", ".join(f"{n} {mm.r_star_size}" for n, mm in zip(multi.names, multi.maps))
        print(f"| chapter3_wall_directions, two | {len(multi)} | {w:.2f} | {c:.2f} | {sizes} |")
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "two.npz")
        _, w_save, _ = _timed(lambda: multi.save(path))
        _, w_load, _ = _timed(lambda: MultiDirectionMap.load(path, scenario=two))
        size = os.path.getsize(path) / 1e6
    print(f"save {w_save:.2f} s, load {w_load:.2f} s, file {size:.1f} MB")
    kin = CollisionModel(two).kinematics
    g = DirectionalGuidance(multi, kin.ik, kin.lower, kin.upper)
    p = np.array([0.05, -0.55, 0.35])
    times, cpu = [], []
    thetas = np.radians(np.arange(0, 721, 2))
    c0 = time.process_time()
    for th in thetas:
        x, y, z, w = Rotation.from_euler("x", -th + math.pi).as_quat()
        t0 = time.perf_counter()
        g.update(p, np.array([w, x, y, z]))
        times.append(time.perf_counter() - t0)
    cpu_ms = 1e3 * (time.process_time() - c0) / len(thetas)
    t = 1e3 * np.array(times)
    print(f"DirectionalGuidance.update over {len(t)} frames: wall median {np.median(t):.2f} ms, "
          f"p95 {np.percentile(t, 95):.2f} ms, worst {t.max():.2f} ms; CPU mean {cpu_ms:.2f} ms; "
          f"configuration changes {g.changes}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
