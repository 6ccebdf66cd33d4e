"""The README's main job on the shipped example demonstration.

Learn a CDMP from ``pick_and_place.csv`` (device body), reproduce it from a
start shifted by +3 cm in each axis (the offset of thesis Section 4.4), to a
goal moved by 5 cm and turned by 20 degrees about world z, in 80 % of the
demonstrated time; run the same reproduction through the Drake diagram and
report both, with plots, in the output folder.
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot
from .data import example_path
from .demonstration import read_demonstration
from .single_cdmp import FitSettings, fit_body, imitation_errors, rollout_report, write_rollout_outputs

START_OFFSET_M = np.array([0.03, 0.03, 0.03])
GOAL_OFFSET_M = np.array([0.05, -0.05, 0.0])
GOAL_YAW_DEG = 20.0
TAU_FACTOR = 0.8


def run_example(out_dir, *, demo_name: str = "pick_and_place.csv", settings: FitSettings = FitSettings()) -> dict:
    from lfdia_drake.cdmp_io import save_cdmp
    from lfdia_drake.diagrams.cdmp_diagram import simulate_cdmp

    demo = read_demonstration(example_path(demo_name))
    dmp = fit_body(demo, settings=settings)
    save_cdmp(f"{out_dir}/cdmp.json", dmp)
    dev = demo.device
    errors = imitation_errors(dmp, demo.t, dev.positions, dev.quaternions)
    p_start = dmp.p_start + START_OFFSET_M
    p_goal = dmp.p_goal + GOAL_OFFSET_M
    q_goal = rot.multiply(rot.from_axis_angle([0, 0, 1], np.radians(GOAL_YAW_DEG)), dmp.q_goal)
    tau = TAU_FACTOR * dmp.tau
    kwargs = dict(tau=tau, p_start=p_start, p_goal=p_goal, q_goal=q_goal)
    r = dmp.rollout(dt=0.01, **kwargs)
    sim = simulate_cdmp(dmp, dt=0.01, accuracy=1e-6, **kwargs)
    report = rollout_report(dmp, r, p_goal=p_goal, q_goal=q_goal, demo_errors=errors)
    report["example"] = {"demonstration": demo_name, "start_offset_m": START_OFFSET_M,
                         "goal_offset_m": GOAL_OFFSET_M, "goal_yaw_deg": GOAL_YAW_DEG, "tau_factor": TAU_FACTOR}
    report["drake_check"] = {
        "integrator": "Drake default (RK3, error-controlled), target accuracy 1e-6",
        "max_position_difference_m": float(np.abs(sim.positions - r.positions).max()),
        "max_orientation_difference_deg": float(np.degrees(rot.angle_between(sim.quaternions, r.quaternions)).max()),
    }
    report = write_rollout_outputs(out_dir, dmp, r, report, demo=demo)
    return report
