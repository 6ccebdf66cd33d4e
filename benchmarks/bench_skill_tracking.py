"""Per-skill tracking and the reach after release: Table B.5's N = sigma T vs the basis floor.

Run: ``python benchmarks/bench_skill_tracking.py``. For the shipped
``pick_and_place.csv`` and two hand-written pick-and-places
(tests/handwritten_demo.py), learns the task with ``phase_floor=False``
(the table's counts) and with the default floor
(:func:`lfdia_drake.mtm.skills.phase_basis_floor`), reproduces it in
industrial mode without relocation and prints, from the report's
``deviation`` records, each skill's largest deviation from the
demonstration (mm), the final reach's approach to the released part (mm),
its peak speed against the demonstrated one, and the fit time of the task.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.output import rollout_report
from lfdia_drake.mtm.reproduction import reproduce

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.handwritten_demo import handwritten_pick_and_place  # noqa: E402


def main():
    demos = {"shipped": read_demonstration(example_path("pick_and_place.csv")),
             "hand-written, seed 0": handwritten_pick_and_place(0),
             "hand-written, seed 1, 5 s retreat": handwritten_pick_and_place(1, retreat_s=5.0)}
    print("| demonstration | N rule | N per skill | largest deviation per skill (mm) | final reach: approach to "
          "released part (mm), peak / demonstrated speed (m/s) | fit time (ms) |")
    print("|---|---|---|---|---|---|")
    for name, demo in demos.items():
        for rule, floor in (("sigma T (Table B.5)", False), ("floor 22", True)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                task = learn_task(demo, phase_floor=floor)
            learn_ms = 1e3 * task.fit_seconds  # the CDMP fits only
            run = reproduce(task, mode="industrial")
            skills = rollout_report(task, run, demo=demo)["skills"]
            last = skills[-1]
            counts = "/".join(str(s["n_basis"]) for s in skills)
            worst = " / ".join(f"{1e3 * s['deviation']['max_m']:.1f}" for s in skills)
            print(f"| {name} | {rule} | {counts} | {worst} | "
                  f"{1e3 * last['deviation']['approach_to_released_object_m']:.2f}, "
                  f"{last['peak_speed_m_s']:.3f} / {last['demonstrated_peak_speed_m_s']:.3f} | {learn_ms:.1f} |")


if __name__ == "__main__":
    main()
