"""MTM-1 skills (issue 5): segmentation, learning and reproduction times on the shipped demonstrations.

Prints a Markdown table (median of REPEATS runs). Run: ``python benchmarks/bench_mtm.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.mtm.segmentation import segment
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce

REPEATS = 5


def median_ms(fn):
    times = []
    for _ in range(REPEATS):
        tic = time.perf_counter()
        fn()
        times.append(time.perf_counter() - tic)
    return 1e3 * float(np.median(times))


def main():
    rows = []
    for name, method in (("pick_and_place.csv", "auto"), ("pick_and_place_no_gripper.csv", "pauses")):
        demo = read_demonstration(example_path(name))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seg_ms = median_ms(lambda: segment(demo, method))
            task = learn_task(demo, segmentation=method)
            learn_ms = median_ms(lambda: learn_task(demo, segmentation=method))
            fit_ms = 1e3 * task.fit_seconds
            modes = {m: median_ms(lambda m=m: reproduce(task, mode=m)) for m in ("industrial", "testing", "collaborative")}
            runs = {m: reproduce(task, mode=m).duration for m in modes}
        rows.append((name, method, demo.duration, seg_ms, learn_ms, fit_ms, modes, runs))
    print("| demonstration | segmentation | duration (s) | segment (ms) | learn total (ms) | of which CDMP fits (ms) "
          "| reproduce industrial / testing / collaborative (ms) | reproduced duration (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, method, dur, seg_ms, learn_ms, fit_ms, modes, runs in rows:
        print(f"| `{name}` | {method} | {dur:.2f} | {seg_ms:.0f} | {learn_ms:.0f} | {fit_ms:.0f} | "
              f"{modes['industrial']:.0f} / {modes['testing']:.0f} / {modes['collaborative']:.0f} | "
              f"{runs['industrial']:.2f} / {runs['testing']:.2f} / {runs['collaborative']:.2f} |")


if __name__ == "__main__":
    main()
