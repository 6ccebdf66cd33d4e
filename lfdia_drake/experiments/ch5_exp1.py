"""Thesis Section 5.5, experiment 1 (Table B.3, Fig. 5.7): lambda settings.

A straight demonstration along x is reproduced past a box-like obstacle
with three repulsive-gain settings: translational only, rotational only and
both. For each, the report gives the minimum *exact* clearance between the
end-effector and obstacle superquadrics over the whole path (certified, see
:mod:`lfdia_drake.experiments.ch5_common`), the largest translational
deviation from the demonstrated line (perpendicular distance, m) and the
largest rotation away from the demonstrated orientation (deg).

Headline figures: explicit Euler at dt = 0.01 s with the thesis' gains (as
the thesis computed); ``variants`` adds RK4 and the rotational gains
rescaled for the e_q gradient (NOTES erratum 8; factor in
:mod:`lfdia_drake.experiments.ch5_tables`).
"""

from __future__ import annotations


import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.fields.scene import build_field
from . import ch5_plots
from lfdia_drake.fields.path_clearance import path_clearance
from .ch5_common import (coupled_rollout, exact_mode_field, exact_safety_of, gain_ratio, quiet, setup,
                         time_to_tolerance)
from .ch5_tables import DT, EXP1, ROTATIONAL_GAIN_FACTOR, exp1_demonstration, rescaled

NAME = "ch5-exp1"
SETTINGS = ("translational", "rotational", "both")
TOLERANCE_M = 1e-3  # goal tolerance of the time to 1 mm


def _deviation(P, p0, p1):
    """Distance (n,) m of points from the demonstrated line through p0 and p1.

    The line, not the segment: the CDMP itself over- or undershoots along
    the line by about 1 cm at the start (a property of the fit, not of
    the coupling), which is not a deviation in the sense of Fig. 5.7.
    """
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    r = P - p0
    return np.linalg.norm(r - np.outer(r @ u, u), axis=1)


def run(out_dir, *, methods=("euler", "rk4"), gain_variants=("thesis", "rescaled")) -> dict:
    """Run the experiment, write ``out_dir/report.json`` and plots; return the report."""
    params = EXP1
    out_dir, scenario, dmp, ee, shapes = setup(out_dir, params, exp1_demonstration)
    obstacle = shapes["obstacle"][0]
    p0, p1 = np.asarray(params["demonstration"]["p_start"]), np.asarray(params["demonstration"]["p_goal"])
    q_demo = np.asarray(params["demonstration"]["q"])
    variants, runs, warnings_seen, ratios = {}, {}, [], {}
    for gv in gain_variants:
        for method in methods:
            key = f"{method}/{gv}"
            variants[key] = {}
            for setting in SETTINGS:
                gains = params["settings"][setting]
                gains = gains if gv == "thesis" else rescaled(gains)
                field = build_field(scenario, gains)
                run_, msgs = quiet(coupled_rollout, dmp, field, method=method, dt=DT,
                                   duration=params["rollout_duration_s"])
                warnings_seen += msgs
                r = run_.rollout
                clear = path_clearance(ee, obstacle, "obstacle", r.positions, r.quaternions)
                variants[key][setting] = {
                    "min_exact_clearance_m": clear["min_m"],
                    "max_translational_deviation_m": float(_deviation(r.positions, p0, p1).max()),
                    "max_rotation_deg": float(np.degrees(rot.angle_between(r.quaternions, q_demo).max())),
                    "penetration_free": clear["all_positive"],
                    "min_radial_distance_m": float(run_.distances[:, 0].min()),
                    "final_position_error_m": float(np.linalg.norm(r.positions[-1] - p1)),
                    "exact_distance_queries": clear["n_exact"],
                }
                runs[(key, setting)] = run_
                if method == "euler" and setting != "translational":
                    ratios[f"{gv}/{setting}"] = gain_ratio(field, run_)
    head_key = f"{methods[0]}/{gain_variants[0]}"
    head = variants[head_key]
    exact = {"field": "distance='exact': certified lower bounds on the exact distance (lfdia_drake.fields.exact_field)",
             "configuration": head_key}
    for setting in SETTINGS:
        field = exact_mode_field(build_field(scenario, params["settings"][setting]))
        run_, msgs = quiet(coupled_rollout, dmp, field, method=methods[0], dt=DT,
                           duration=params["rollout_duration_s"])
        warnings_seen += msgs
        exact[setting] = exact_safety_of(run_, field, p1, TOLERANCE_M)
        radial = runs[(head_key, setting)].rollout
        exact[setting]["time_to_1mm_radial_mode_s"] = time_to_tolerance(radial.t, radial.positions, p1, TOLERANCE_M)
    exact["min_exact_clearance_m"] = {"obstacle": min(exact[s]["min_exact_clearance_m"]["obstacle"] for s in SETTINGS)}
    exact["penetration_free"] = all(exact[s]["penetration_free"] for s in SETTINGS)
    exact["inside_workspace_exact"] = all(exact[s]["inside_workspace_exact"] for s in SETTINGS)  # no workspace
    exact["time_to_1mm_s"] = {s: exact[s]["time_to_1mm_s"] for s in SETTINGS}
    claims = {
        key: {
            "all_penetration_free": all(v[s]["penetration_free"] for s in SETTINGS),
            "both_deviates_least": bool(
                v["both"]["max_translational_deviation_m"] < v["translational"]["max_translational_deviation_m"]
                and v["both"]["max_rotation_deg"] < v["rotational"]["max_rotation_deg"]),
        }
        for key, v in variants.items()
    }
    report = {
        "schema": schema("ch5-exp1-report"),
        "experiment": NAME,
        "headline": f"{head_key} (explicit Euler at dt = {DT} s, thesis gains: the thesis' setup)",
        **{s: head[s] for s in SETTINGS},
        "claims": claims,
        "variants": variants,
        "exact_safety": exact,
        "gain_rescaling": {
            "factor": ROTATIONAL_GAIN_FACTOR,
            "why": "thesis differentiates w.r.t. (qx, qy, qz) with qw implied, we w.r.t. e_q (NOTES erratum 8); "
                   "q_v ~ theta/2 near identity, so the thesis' rotational gradient is ~2x ours",
            "measured_gradient_ratio_thesis_over_ours": ratios,
        },
        "parameters": {
            "table": "B.3", "scenario": f"models/scenarios/{params['scenario']}.yaml", "dt_s": DT,
            "cdmp": params["cdmp"], "demonstration": params["demonstration"],
            "rollout_duration_s": params["rollout_duration_s"], "settings": params["settings"],
            "tau_s": dmp.tau, "velocity_in_field": "dy/dt of the CDMP state (m/s, rad/s of e_q)",
        },
        "warnings": sorted(set(warnings_seen)),
        "plots": [],
    }
    _plots(out_dir, report, runs, head_key, ee, obstacle)
    write_json(out_dir / "report.json", report)
    return report


def _plots(out_dir, report, runs, key, ee, obstacle):
    scene = [(obstacle, "obstacle")]
    panels = [(f"{s} ({key})", runs[(key, s)].rollout.positions, runs[(key, s)].rollout.quaternions)
              for s in SETTINGS]
    f1 = ch5_plots.path_figure(out_dir / "fig5_7_paths.png", panels, scene, ee.in_world,
                               title="ch5-exp1: lambda settings (cf. thesis Fig. 5.7)")
    first = runs[(key, SETTINGS[0])]
    f2 = ch5_plots.wrench_figure(out_dir / "wrenches.png",
                                 [(s, runs[(key, s)].rollout.t, runs[(key, s)].names, runs[(key, s)].wrenches)
                                  for s in SETTINGS], title="ch5-exp1: repulsive coupling terms")
    f3 = ch5_plots.distance_figure(out_dir / "radial_distance.png", first.rollout.t,
                                   [(s, runs[(key, s)].distances[:, 0]) for s in SETTINGS],
                                   title="ch5-exp1: radial distance to the obstacle (eq. 5.12)")
    report["plots"] = [f1.name, f2.name, f3.name]
