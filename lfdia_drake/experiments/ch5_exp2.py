"""Thesis Section 5.5, experiment 2 (Table B.4, Fig. 5.8, 5.9): full scene.

The demonstration ``z = 0.2 + exp(-0.1 (t - T/2)^2)``, ``x = 0.2 + t/T``
(T = 20 s) is reproduced among three obstacles, inside a workspace and
towards a goal, with and without the goal's attraction. The report gives
the time from which ``|p - p_goal| < 1 mm`` holds (NOTES erratum 3; thesis:
25.08 s with and 36.48 s without attraction, explicit Euler at dt = 0.01 s),
the minimum exact clearance per shape over the path (obstacles: signed
distance; workspace: clearance inside it), whether the path is penetration
free and inside the workspace, by the exact distances, and the same by the
radial distances the field uses.

Headline figures: explicit Euler at dt = 0.01 s with the thesis' gains;
``variants`` adds RK4 and rescaled rotational gains (NOTES erratum 8).
"""

from __future__ import annotations


import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.fields.scene import build_field
from . import ch5_plots
from lfdia_drake.fields.path_clearance import path_clearance
from .ch5_common import coupled_rollout, gain_ratio, quiet, setup, time_to_tolerance
from .ch5_tables import DT, EXP2, ROTATIONAL_GAIN_FACTOR, exp2_demonstration, rescaled

NAME = "ch5-exp2"
#: Allowed exact excursion (m) before "inside_workspace" is False; the
#: scene's start and goal poses are themselves 0.67 mm outside (see the
#: scenario file), so a strict 0 would fail at t = 0.
WORKSPACE_TOLERANCE_M = 1e-3


def _evaluate(run_, ee, shapes, p_goal, tol):
    r = run_.rollout
    clear, radial_min = {}, {}
    for j, name in enumerate(run_.names):
        shape, role = shapes[name]
        radial_min[name] = float(run_.distances[:, j].min())
        if role in ("obstacle", "workspace"):
            clear[name] = path_clearance(ee, shape, role, r.positions, r.quaternions)
    obstacles = [n for n in clear if shapes[n][1] == "obstacle"]
    workspaces = [n for n in clear if shapes[n][1] == "workspace"]
    return {
        "time_to_1mm_s": time_to_tolerance(r.t, r.positions, p_goal, tol),
        "min_exact_clearance_m": {n: clear[n]["min_m"] for n in clear},
        "time_of_min_exact_clearance_s": {n: float(r.t[clear[n]["index"]]) for n in clear},
        "penetration_free": all(clear[n]["all_positive"] for n in obstacles),
        "inside_workspace": all(clear[n]["min_m"] >= -WORKSPACE_TOLERANCE_M for n in workspaces),
        "penetration_free_radial": all(radial_min[n] > 0 for n in obstacles),
        "inside_workspace_radial": all(radial_min[n] > 0 for n in workspaces),
        "min_radial_distance_m": radial_min,
        "max_rotation_deg": float(np.degrees(rot.angle_between(r.quaternions, r.quaternions[0]).max())),
        "max_height_m": float(r.positions[:, 2].max()),
        "y_range_m": [float(r.positions[:, 1].min()), float(r.positions[:, 1].max())],
        "final_position_error_m": float(np.linalg.norm(r.positions[-1] - p_goal)),
    }


def run(out_dir, *, methods=("euler", "rk4"), gain_variants=("thesis", "rescaled")) -> dict:
    """Run the experiment, write ``out_dir/report.json`` and plots; return the report."""
    params = EXP2
    out_dir, scenario, dmp, ee, shapes = setup(out_dir, params, exp2_demonstration)
    p_goal = np.asarray(params["p_goal"], float)
    tol = params["tolerance_m"]
    variants, runs, warnings_seen, ratios = {}, {}, [], {}
    for gv in gain_variants:
        gains = params["gains"] if gv == "thesis" else rescaled(params["gains"])
        for method in methods:
            key = f"{method}/{gv}"
            entry = {}
            for goal in (True, False):
                g = {k: v for k, v in gains.items() if goal or shapes[k][1] != "goal"}
                field = build_field(scenario, g)
                run_, msgs = quiet(coupled_rollout, dmp, field, method=method, dt=DT,
                                   duration=params["rollout_duration_s"], p_goal=p_goal)
                warnings_seen += msgs
                runs[(key, goal)] = run_
                entry["with_goal" if goal else "without_goal"] = _evaluate(run_, ee, shapes, p_goal, tol)
                if goal and method == "euler":
                    ratios[gv] = gain_ratio(field, run_)
            w, wo = entry["with_goal"], entry["without_goal"]
            entry["time_to_1mm_with_goal_s"] = w["time_to_1mm_s"]
            entry["time_to_1mm_without_goal_s"] = wo["time_to_1mm_s"]
            entry["goal_attraction_faster"] = bool(
                w["time_to_1mm_s"] is not None and (wo["time_to_1mm_s"] is None or w["time_to_1mm_s"] < wo["time_to_1mm_s"]))
            variants[key] = entry
    head_key = f"{methods[0]}/{gain_variants[0]}"
    head = variants[head_key]
    hw, hwo = head["with_goal"], head["without_goal"]
    report = {
        "schema": schema("ch5-exp2-report"),
        "experiment": NAME,
        "headline": f"{head_key} (explicit Euler at dt = {DT} s, thesis gains: the thesis' setup); "
                    "clearances, workspace and penetration of the run with goal attraction",
        "time_to_1mm_with_goal_s": head["time_to_1mm_with_goal_s"],
        "time_to_1mm_without_goal_s": head["time_to_1mm_without_goal_s"],
        "min_exact_clearance_m": hw["min_exact_clearance_m"],
        "inside_workspace": hw["inside_workspace"] and hwo["inside_workspace"],
        "penetration_free": hw["penetration_free"] and hwo["penetration_free"],
        "inside_workspace_radial": hw["inside_workspace_radial"] and hwo["inside_workspace_radial"],
        "penetration_free_radial": hw["penetration_free_radial"] and hwo["penetration_free_radial"],
        "goal_attraction_faster": head["goal_attraction_faster"],
        "thesis": params["thesis"],
        "variants": variants,
        "gain_rescaling": {
            "factor": ROTATIONAL_GAIN_FACTOR,
            "why": "thesis differentiates w.r.t. (qx, qy, qz) with qw implied, we w.r.t. e_q (NOTES erratum 8); "
                   "q_v ~ theta/2 near identity, so the thesis' rotational gradient is ~2x ours",
            "measured_gradient_ratio_thesis_over_ours": ratios,
        },
        "parameters": {
            "table": "B.4", "scenario": f"models/scenarios/{params['scenario']}.yaml", "dt_s": DT,
            "cdmp": params["cdmp"], "demonstration": params["demonstration"], "p_goal": params["p_goal"],
            "rollout_duration_s": params["rollout_duration_s"], "gains": params["gains"], "tau_s": dmp.tau,
            "stop_criterion": "|p - p_goal| < 1 mm from then on (NOTES erratum 3)",
            "workspace_tolerance_m": WORKSPACE_TOLERANCE_M,
            "velocity_in_field": "dy/dt of the CDMP state (m/s, rad/s of e_q), with the attractive term",
        },
        "warnings": sorted(set(warnings_seen)),
        "plots": [],
    }
    _plots(out_dir, report, runs, head_key, ee, shapes)
    write_json(out_dir / "report.json", report)
    return report


def _plots(out_dir, report, runs, key, ee, shapes):
    scene = [(s, role) for s, role in shapes.values()]
    panels = [(f"{'with' if g else 'without'} goal attraction ({key})", runs[(key, g)].rollout.positions,
               runs[(key, g)].rollout.quaternions) for g in (True, False)]
    f1 = ch5_plots.path_figure(out_dir / "fig5_8_paths.png", panels, scene, ee.in_world, planes=("xz", "xy"),
                               title="ch5-exp2: reproduction in the Table B.4 scene (cf. thesis Fig. 5.8)", n_snap=12)
    marks = (5.0, 10.0, 15.0, 20.0)
    f2 = ch5_plots.wrench_figure(
        out_dir / "fig5_9_wrenches.png",
        [(f"{'with' if g else 'without'} goal", runs[(key, g)].rollout.t, runs[(key, g)].names,
          runs[(key, g)].wrenches) for g in (True, False)], marks=marks,
        title="ch5-exp2: repulsive (acceleration) and attractive (velocity) terms (cf. thesis Fig. 5.9)")
    r = runs[(key, True)]
    f3 = ch5_plots.distance_figure(out_dir / "radial_distances.png", r.rollout.t,
                                   [(n, r.distances[:, j]) for j, n in enumerate(r.names)],
                                   title="ch5-exp2: radial distances (eqs. 5.12 to 5.14), with goal")
    report["plots"] = [f1.name, f2.name, f3.name]
