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

Headline figures: the "thesis" variant -- goal attraction at acceleration
level and the forcing-term fit without rest padding (NOTES errata 9, 11),
explicit Euler at dt = 0.01 s, the thesis' gains. ``variants`` gives the
same figures for eq. (5.26) as printed (velocity level), the project's
defaults, RK4 and rescaled rotational gains (NOTES erratum 8), each with its
parameters (:data:`~lfdia_drake.experiments.ch5_tables.EXP2_VARIANTS`).

``inside_workspace`` is the thesis' radial measure (5.13);
``inside_workspace_exact`` and the workspace's exact clearance show the
excursion the radial measure does not see (NOTES erratum 10).
"""

from __future__ import annotations


import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.fields.scene import build_field
from . import ch5_plots
from lfdia_drake.fields.path_clearance import path_clearance
from .ch5_common import (coupled_rollout, exact_mode_field, exact_safety_of, fit_cdmp, gain_ratio, quiet, setup,
                         time_to_tolerance)
from .ch5_tables import DT, EXP2, EXP2_VARIANTS, ROTATIONAL_GAIN_FACTOR, exp2_demonstration, rescaled

NAME = "ch5-exp2"
#: The workspace's bottom face is lowered by this much (m) for the exact-safety
#: mode: the scene's start and goal touch it (0.67 mm outside by exact
#: distance), so no field could keep them inside.
EXACT_WORKSPACE_EXTENSION_M = 0.02
#: Rollout duration (s) of the exact-safety mode: without goal attraction the
#: workspace's repulsion brakes the final descent to the goal (its bottom face
#: is 2 cm below the end-effector there), so it takes longer than 50 s.
EXACT_ROLLOUT_DURATION_S = 90.0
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
        "inside_workspace": all(radial_min[n] > 0 for n in workspaces),
        "inside_workspace_exact": all(clear[n]["min_m"] >= -WORKSPACE_TOLERANCE_M for n in workspaces),
        "penetration_free_radial": all(radial_min[n] > 0 for n in obstacles),
        "min_radial_distance_m": radial_min,
        "max_rotation_deg": float(np.degrees(rot.angle_between(r.quaternions, r.quaternions[0]).max())),
        "max_height_m": float(r.positions[:, 2].max()),
        "y_range_m": [float(r.positions[:, 1].min()), float(r.positions[:, 1].max())],
        "final_position_error_m": float(np.linalg.norm(r.positions[-1] - p_goal)),
    }


def _run_variant(cfg, *, scenario, dmp, ee, shapes, params, runs, key, warnings_seen):
    gains = params["gains"] if cfg["gains"] == "thesis" else rescaled(params["gains"])
    p_goal = np.asarray(params["p_goal"], float)
    entry = {"parameters": {k: cfg[k] for k in ("goal_attraction", "fit", "method", "gains")}, "why": cfg["why"]}
    for goal in (True, False):
        g = {k: v for k, v in gains.items() if goal or shapes[k][1] != "goal"}
        field = build_field(scenario, g, goal_attraction=cfg["goal_attraction"])
        run_, msgs = quiet(coupled_rollout, dmp, field, method=cfg["method"], dt=DT,
                           duration=params["rollout_duration_s"], p_goal=p_goal)
        warnings_seen += msgs
        runs[(key, goal)] = run_
        entry["with_goal" if goal else "without_goal"] = _evaluate(run_, ee, shapes, p_goal, params["tolerance_m"])
        if goal and cfg["method"] == "euler":
            entry["gradient_ratio_thesis_over_ours"] = gain_ratio(field, run_)
    w, wo = entry["with_goal"], entry["without_goal"]
    entry["time_to_1mm_with_goal_s"] = w["time_to_1mm_s"]
    entry["time_to_1mm_without_goal_s"] = wo["time_to_1mm_s"]
    entry["min_exact_workspace_clearance_m"] = min(w["min_exact_clearance_m"]["workspace"],
                                                   wo["min_exact_clearance_m"]["workspace"])
    entry["goal_attraction_faster"] = bool(
        w["time_to_1mm_s"] is not None and (wo["time_to_1mm_s"] is None or w["time_to_1mm_s"] < wo["time_to_1mm_s"]))
    return entry


def _exact_safety(thesis, *, scenario, dmp, params, runs, warnings_seen):
    """The 'thesis' variant with the field on certified exact distances."""
    cfg = EXP2_VARIANTS["thesis"]
    p_goal = np.asarray(params["p_goal"], float)
    out = {"field": "distance='exact': certified lower bounds on the exact distance (lfdia_drake.fields.exact_field)",
           "configuration": "as variant 'thesis'",
           "scene_change": f"workspace bottom lowered by {EXACT_WORKSPACE_EXTENSION_M} m: the scene's start and goal "
                           "touch the bottom face (0.67 mm outside by exact distance)",
           "rollout_duration_s": EXACT_ROLLOUT_DURATION_S}
    for goal in (True, False):
        g = {k: v for k, v in params["gains"].items() if goal or k != "goal"}
        field = exact_mode_field(build_field(scenario, g, goal_attraction=cfg["goal_attraction"]),
                                 workspace_extension_m=EXACT_WORKSPACE_EXTENSION_M)
        run_, msgs = quiet(coupled_rollout, dmp, field, method=cfg["method"], dt=DT,
                           duration=EXACT_ROLLOUT_DURATION_S, p_goal=p_goal)
        warnings_seen += msgs
        runs[("exact", goal)] = run_
        key = "with_goal" if goal else "without_goal"
        out[key] = exact_safety_of(run_, field, p_goal, params["tolerance_m"])
        out[key]["time_to_1mm_radial_mode_s"] = thesis[key]["time_to_1mm_s"]
        out["polytope_gap_m"] = max(field.model.polytope_gap_m.values())
    out["min_exact_clearance_m"] = {n: min(out["with_goal"]["min_exact_clearance_m"][n],
                                           out["without_goal"]["min_exact_clearance_m"][n])
                                    for n in out["with_goal"]["min_exact_clearance_m"]}
    out["penetration_free"] = out["with_goal"]["penetration_free"] and out["without_goal"]["penetration_free"]
    out["inside_workspace_exact"] = (out["with_goal"]["inside_workspace_exact"]
                                     and out["without_goal"]["inside_workspace_exact"])
    out["time_to_1mm_s"] = out["with_goal"]["time_to_1mm_s"]
    out["time_to_1mm_without_goal_s"] = out["without_goal"]["time_to_1mm_s"]
    return out


def run(out_dir, *, variants=tuple(EXP2_VARIANTS)) -> dict:
    """Run the experiment, write ``out_dir/report.json`` and plots; return the report.

    ``variants``: names in :data:`~lfdia_drake.experiments.ch5_tables.EXP2_VARIANTS`
    ("thesis", the headline, always runs).
    """
    params = EXP2
    names = ["thesis"] + [v for v in variants if v != "thesis"]
    out_dir, scenario, _, ee, shapes = setup(out_dir, params, exp2_demonstration)
    t, p, q = exp2_demonstration(DT)
    dmps, report_variants, runs, warnings_seen = {}, {}, {}, []
    for name in names:
        cfg = EXP2_VARIANTS[name]
        fkey = tuple(sorted(cfg["fit"].items()))
        if fkey not in dmps:
            dmps[fkey] = fit_cdmp(t, p, q, params["cdmp"], fit=cfg["fit"])
        report_variants[name] = _run_variant(cfg, scenario=scenario, dmp=dmps[fkey], ee=ee, shapes=shapes,
                                             params=params, runs=runs, key=name, warnings_seen=warnings_seen)
    exact = _exact_safety(report_variants["thesis"], scenario=scenario,
                          dmp=dmps[tuple(sorted(EXP2_VARIANTS["thesis"]["fit"].items()))], params=params,
                          runs=runs, warnings_seen=warnings_seen)
    head = report_variants["thesis"]
    hw, hwo = head["with_goal"], head["without_goal"]
    report = {
        "schema": schema("ch5-exp2-report"),
        "experiment": NAME,
        "headline": f"variant 'thesis' ({EXP2_VARIANTS['thesis']['why']}; explicit Euler at dt = {DT} s, "
                    "thesis gains); clearances, workspace and penetration of both runs",
        "time_to_1mm_with_goal_s": head["time_to_1mm_with_goal_s"],
        "time_to_1mm_without_goal_s": head["time_to_1mm_without_goal_s"],
        "min_exact_clearance_m": {n: min(hw["min_exact_clearance_m"][n], hwo["min_exact_clearance_m"][n])
                                  for n in hw["min_exact_clearance_m"]},
        "inside_workspace": hw["inside_workspace"] and hwo["inside_workspace"],
        "inside_workspace_exact": hw["inside_workspace_exact"] and hwo["inside_workspace_exact"],
        "penetration_free": hw["penetration_free"] and hwo["penetration_free"],
        "penetration_free_radial": hw["penetration_free_radial"] and hwo["penetration_free_radial"],
        "goal_attraction_faster": head["goal_attraction_faster"],
        "workspace_measure": "inside_workspace is the thesis' radial measure (eq. 5.13); it does not imply "
                             "containment: the radial distance measures along the centre line, so the path can "
                             "leave the box by exact distance while the radial clearance is positive (NOTES "
                             "erratum 10); see min_exact_clearance_m['workspace'] and inside_workspace_exact",
        "thesis": params["thesis"],
        "variants": report_variants,
        "exact_safety": exact,
        "gain_rescaling": {
            "factor": ROTATIONAL_GAIN_FACTOR,
            "why": "thesis differentiates w.r.t. (qx, qy, qz) with qw implied, we w.r.t. e_q (NOTES erratum 8); "
                   "q_v ~ theta/2 near identity, so the thesis' rotational gradient is ~2x ours",
        },
        "parameters": {
            "table": "B.4", "scenario": f"models/scenarios/{params['scenario']}.yaml", "dt_s": DT,
            "cdmp": params["cdmp"], "demonstration": params["demonstration"], "p_goal": params["p_goal"],
            "rollout_duration_s": params["rollout_duration_s"], "gains": params["gains"],
            "tau_s": next(iter(dmps.values())).tau,
            "stop_criterion": "|p - p_goal| < 1 mm from then on (NOTES erratum 3)",
            "workspace_tolerance_m": WORKSPACE_TOLERANCE_M,
            "velocity_in_field": "dy/dt of the CDMP state (m/s, rad/s of e_q), with the attractive term "
                                 "when it acts at velocity level",
        },
        "warnings": sorted(set(warnings_seen)),
        "plots": [],
    }
    _plots(out_dir, report, runs, "thesis", ee, shapes)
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
