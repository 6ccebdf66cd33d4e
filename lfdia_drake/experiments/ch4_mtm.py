"""Experiment of thesis Section 4.4: MTM-inspired CDMPs vs one-model-fits-all CDMPs.

On the shipped ``pick_and_place_no_gripper.csv`` (synthetic, about 30 s; the
worker marks the transitions by brief stops, as in the thesis' kinaesthetic
demonstration, so it is segmented by pauses):

* **MTM framework** (Table 4.4 via :data:`lfdia_drake.mtm.skills.TABLE_4_4`):
  one CDMP per skill, K = 100, N = 10 (reach, move) or 200 (grasp,
  position, release), ``tau_rep = tau_dem / 2`` for reach and move, start
  offset +3 cm per axis, each skill starting where the previous ended;
* **single N = 10 and N = 200**: one CDMP over the whole motion with N RBFs
  *per skill*, i.e. ``N x (number of skills)`` in total, K = 100, no
  spatial or temporal scaling.

Reported (thesis values beside): reproduction time saved (10 s) on what
Table 4.4 changes (tau halved for reaching and moving; the final reach
after the release, which Table 4.4 does not list and the parameter set
gives the reach column, is reported apart), the start offset removed during
reaching, position error in the grasp, position and release windows (the
single N = 10 model's "dips"), the tremor of the demonstration (Fig. 4.8's
jerk, from the generator's ground truth) and its size in each reproduction,
the cost of computing the weights (thesis: +36 % for N = 200, +6 % for MTM
over N = 10), plus Fig. 4.8, its all-models version (Appendix B.3) and Fig.
6.6 (learning outcome, Table B.5 low accuracy, no scaling).

Fit cost: the project's LWR (:func:`lfdia_drake.cdmp.basis.fit_weights_lwr`)
sums each sample into at most 41 basis functions (a window of +-20 around
the nearest centre), so its time barely depends on N and its ratios say
nothing about the thesis'. The ratios are measured on the dense LWR the
thesis' weight computation stands for (every kernel evaluated at every
sample, O(N x samples); :func:`dense_lwr_weights`), on the same phases and
targets, with its weights checked against the windowed ones; the report
gives the kernel evaluations of each model beside the times. The thesis
does not say what its MATLAB timing included, so its ratios are beside ours,
not a target.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lfdia_drake.cdmp.model import CartesianDmp
from ..data import example_path
from lfdia_drake.demonstration.processing import resample_uniform
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.common.plotting import pyplot, save_figure
from lfdia_drake.mtm.skills import TABLE_4_4
from lfdia_drake.mtm.task import Relocation
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce

NAME = "ch4-mtm"
DEMO_FILE = "pick_and_place_no_gripper.csv"
GENERATOR = {"seed": 3, "gripper_signal": False, "stop_pauses": True}  # regenerates DEMO_FILE (data README)
THESIS = {"time_saved_s": 10.0, "fit_ratio_n200_over_n10": 1.36, "fit_ratio_mtm_over_n10": 1.06,
          "start_offset_m": [0.03, 0.03, 0.03]}
FINE = ("grasp", "position", "release")
FIT_REPEATS = 7


def _interp(t_src, values, t):
    return np.stack([np.interp(t, t_src, values[:, j]) for j in range(values.shape[1])], axis=1)


def _median_time(fn, repeats=FIT_REPEATS):
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - tic)
    return float(np.median(times)), out


def _single(demo, t0, t1, n_basis):
    part = demo.slice_time(t0, t1)
    p = TABLE_4_4["reach"]
    return CartesianDmp.fit(part.t, part.device.positions, part.device.quaternions, n_basis=n_basis,
                            stiffness=p.stiffness, alpha_s=p.alpha_s)


def dense_lwr_weights(basis, s, f_target) -> np.ndarray:
    """LWR weights with every kernel at every sample (the thesis' O(N m) computation).

    ``w_n = sum_i psi_n(s_i) s_i f_i / sum_i psi_n(s_i) s_i^2`` with
    ``psi_n(s) = exp(-h_n (s - c_n)^2)`` (thesis (3.4)); ``s`` (m,),
    ``f_target`` (m, d); returns (N, d). The windowed
    :func:`~lfdia_drake.cdmp.basis.fit_weights_lwr` gives the same weights
    up to the kernels it leaves out (below exp(-20^2 h ...) of the peak).
    """
    psi = np.exp(-basis.widths[None, :] * (s[:, None] - basis.centers[None, :]) ** 2)  # (m, N)
    num = (psi * s[:, None]).T @ f_target
    den = psi.T @ (s * s)
    return num / np.maximum(den, 1e-300)[:, None]


def _regression_inputs(part, dmp):
    """Phases s (m,) of a segment's samples and a target (m, 6) for timing the weights.

    The cost of LWR depends on N and the number of samples only, not on the
    values, so the target is the demonstration's error to the goal (the
    forcing target without its derivative terms)."""
    t = part.t
    s = np.exp(-dmp.alpha_s * (t - t[0]) / dmp.tau)
    y = np.hstack([part.device.positions - part.device.positions[-1], np.zeros((len(t), 3))])
    return s, y


def _weights_cost(segments):
    """Median time (s) of the dense and the windowed LWR weights over ``segments``
    [(basis, s, f)], their kernel evaluations (dense: N x m per segment) and the
    largest relative difference of their weights."""
    from lfdia_drake.cdmp.basis import fit_weights_lwr

    dense_s, dense = _median_time(lambda: [dense_lwr_weights(b, s, f) for b, s, f in segments])
    windowed_s, windowed = _median_time(lambda: [fit_weights_lwr(b, s, f) for b, s, f in segments])
    diff = max(float(np.max(np.abs(a - w)) / max(float(np.max(np.abs(a))), 1e-300)) for a, w in zip(dense, windowed))
    return {"dense_s": dense_s, "windowed_s": windowed_s,
            "kernel_evaluations": int(sum(b.n_basis * len(s) for b, s, _ in segments)),
            "samples": int(sum(len(s) for _, s, _ in segments)), "max_relative_weight_difference": diff}


def _tremor_size(t, positions, window, margin=0.3):
    """Largest distance (m) of the positions from a per-axis cubic fitted over the
    tremor window widened by ``margin`` s: the size of a short disturbance."""
    keep = (t >= window[0] - margin) & (t <= window[1] + margin)
    tt = t[keep] - t[keep].mean()
    res = [positions[keep, j] - np.polyval(np.polyfit(tt, positions[keep, j], 3), tt) for j in range(3)]
    inside = (t[keep] >= window[0]) & (t[keep] <= window[1])
    return float(np.linalg.norm(np.stack(res, 1)[inside], axis=1).max())


def _tremor_window():
    from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place

    _, truth = generate_pick_and_place(**GENERATOR)
    return truth.events.get("jerk")


def _skill_errors(demo, task, run):
    """Per skill: RMS / max position error and max |z| error (m) of the MTM
    reproduction against the demonstration, aligned by phase within the skill."""
    out = {}
    for k, (skill, sr) in enumerate(zip(task.skills, run.skills)):
        part = demo.slice_time(skill.t_start_s, skill.t_end_s)
        u = (part.t - skill.t_start_s) * sr.tau_s / skill.dmp.tau
        p = _interp(sr.rollout.t, sr.rollout.positions, u)
        e = p - part.device.positions
        out[f"{k}:{skill.name}"] = {"rms_m": float(np.sqrt(np.mean(np.sum(e**2, 1)))),
                                    "max_m": float(np.linalg.norm(e, axis=1).max()),
                                    "max_z_m": float(np.abs(e[:, 2]).max())}
    return out


def _window_errors(demo, t_rel, positions, task):
    """Same measures for a single model (time-aligned) in each skill window."""
    out = {}
    t0 = task.skills[0].t_start_s
    for k, skill in enumerate(task.skills):
        part = demo.slice_time(skill.t_start_s, skill.t_end_s)
        e = _interp(t_rel, positions, part.t - t0) - part.device.positions
        out[f"{k}:{skill.name}"] = {"rms_m": float(np.sqrt(np.mean(np.sum(e**2, 1)))),
                                    "max_m": float(np.linalg.norm(e, axis=1).max()),
                                    "max_z_m": float(np.abs(e[:, 2]).max())}
    return out


def _offset_removal(demo, task, run):
    """Distance (m) of the MTM reach from the demonstrated reach, phase-aligned."""
    skill, sr = task.skills[0], run.skills[0]
    part = demo.slice_time(skill.t_start_s, skill.t_end_s)
    u = (part.t - skill.t_start_s) * sr.tau_s / skill.dmp.tau
    d = np.linalg.norm(_interp(sr.rollout.t, sr.rollout.positions, u) - part.device.positions, axis=1)
    below = np.flatnonzero(d < 0.005)
    return {"offset_at_start_m": float(d[0]), "offset_at_reach_end_m": float(d[-1]),
            "first_below_5mm_fraction_of_reach": None if len(below) == 0 else float(below[0] / (len(d) - 1))}


def _plots(out, demo, task, run, singles, t_ref):
    plt = pyplot()
    paths = []
    for stem, models in (("fig_4_8", ("N = 10",)), ("fig_b3_all_models", ("N = 10", "N = 200"))):
        fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(demo.t - t_ref, demo.device.positions[:, j], color="0.55", lw=2, label="demonstration")
            ax.plot(run.t, run.positions[:, j], label="MTM framework (Table 4.4)")
            for name in models:
                r = singles[name]["rollout"]
                ax.plot(r.t, r.positions[:, j], label=f"one model, {name} per skill")
            for s in run.skills:
                ax.axvline(s.t_start_s, color="tab:blue", lw=0.6, ls=":")
            for s in task.skills:
                ax.axvline(s.t_start_s - t_ref, color="0.5", lw=0.6, ls="--")
            ax.set_ylabel(f"{'xyz'[j]} (m)")
        axes[0].legend(fontsize=8, loc="best")
        axes[-1].set_xlabel("t (s) from the start of the motion")
        fig.suptitle("translational dimensions: demonstration vs MTM-inspired and one-model-fits-all CDMPs")
        paths.append(save_figure(fig, out / f"{stem}.png"))
    return paths


def run(out_dir) -> dict:
    """Run the experiment, write its figures and ``report.json`` into ``out_dir``."""
    from lfdia_drake.mtm.plots import plot_learned

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demo = resample_uniform(read_demonstration(example_path(DEMO_FILE)))
    task = learn_task(demo, segmentation="pauses", parameters=TABLE_4_4, weights_method="lwr")
    mtm_cost = _weights_cost([(s.dmp.basis, *_regression_inputs(demo.slice_time(s.t_start_s, s.t_end_s), s.dmp))
                              for s in task.skills])
    t0, t1 = task.segmentation["crop_s"]
    n_skills = len(task.skills)
    start = (task.start[0] + np.asarray(TABLE_4_4.start_offset_m), task.start[1])
    mtm = reproduce(task, mode="parameters", relocation=Relocation(start=start), dt=1.0 / demo.sample_rate)
    singles = {}
    for label, n in (("N = 10", 10), ("N = 200", 200)):
        dmp = _single(demo, t0, t1, n * n_skills)
        r = dmp.rollout(dt=1.0 / demo.sample_rate)
        cost = _weights_cost([(dmp.basis, *_regression_inputs(demo.slice_time(t0, t1), dmp))])
        singles[label] = {"n_basis": n * n_skills, "cost": cost, "rollout": r,
                          "errors": _window_errors(demo, r.t, r.positions, task)}
    window = _tremor_window()
    report = {
        "schema": schema("experiment-ch4-mtm", 2), "experiment": NAME, "demonstration": DEMO_FILE,
        "skills": [{"name": s.name, "t_start_s": s.t_start_s, "t_end_s": s.t_end_s, "n_basis": s.dmp.n_basis,
                    "tau_rep_s": sr.tau_s} for s, sr in zip(task.skills, mtm.skills)],
        "time": _time_saved(task, mtm),
        "start_offset": {"offset_m": list(TABLE_4_4.start_offset_m), **_offset_removal(demo, task, mtm)},
        "tracking_errors": {"mtm": _skill_errors(demo, task, mtm),
                            **{k: v["errors"] for k, v in singles.items()}},
        "fit_time": _fit_time_report(mtm_cost, singles),
        "single_model_n_basis": {k: v["n_basis"] for k, v in singles.items()},
    }
    report["dips"] = _dips(report["tracking_errors"])
    if window is not None:
        report["tremor"] = _tremor_report(demo, task, mtm, singles, window, t0)
    figs = _plots(out, demo, task, mtm, singles, t0)
    low = learn_task(demo, segmentation="pauses", accuracy="low", weights_method="lwr")
    figs.append(plot_learned(demo, low, out / "fig_6_6_learned_low_accuracy.png"))
    report["plots"] = [p.name for p in figs]
    report["files"] = report["plots"] + ["report.json"]
    write_json(out / "report.json", report)
    return report


def _time_saved(task, mtm) -> dict:
    """Reproduction time saved, on the skills Table 4.4 parameterises and apart on the final reach.

    Table 4.4 lists one reaching, grasping, moving, positioning and releasing
    skill and halves tau for reaching and moving; the final reach after the
    release is not in it (the parameter set gives it the reach column, so it
    is halved too, and that part of the saving is not the thesis')."""
    from lfdia_drake.mtm.skills import roles

    rows = []
    for role, skill, sr in zip(roles([s.name for s in task.skills]), task.skills, mtm.skills):
        demonstrated = float(skill.t_end_s - skill.t_start_s)
        rows.append({"role": role, "demonstrated_s": demonstrated, "reproduced_s": float(sr.tau_s),
                     "saved_s": demonstrated - float(sr.tau_s)})
    in_table = [r for r in rows if r["role"] != "reach_final"]
    return {
        "per_skill": rows,
        "demonstrated_s": float(sum(r["demonstrated_s"] for r in rows)),
        "mtm_reproduction_s": mtm.duration,
        "time_saved_s": float(sum(r["saved_s"] for r in in_table)),
        "time_saved_final_reach_s": float(sum(r["saved_s"] for r in rows if r["role"] == "reach_final")),
        "time_saved_total_s": float(sum(r["saved_s"] for r in rows)),
        "thesis_time_saved_s": THESIS["time_saved_s"],
        "note": "time_saved_s covers the skills of Table 4.4 (reach and move at tau/2); the final reach "
                "after the release is not in Table 4.4, its halving is time_saved_final_reach_s",
    }


def _fit_time_report(mtm_cost, singles) -> dict:
    n10, n200 = singles["N = 10"]["cost"], singles["N = 200"]["cost"]
    return {
        "method": "dense LWR weights (every kernel at every sample, O(N x samples)), median of "
                  f"{FIT_REPEATS}; the project's windowed LWR (at most 41 kernels per sample) is timed beside "
                  "but its fit time hardly depends on N, so no ratio is formed from it",
        "repeats": FIT_REPEATS,
        "mtm": mtm_cost, "single_N=10": n10, "single_N=200": n200,
        "ratio_n200_over_n10": n200["dense_s"] / n10["dense_s"],
        "ratio_mtm_over_n10": mtm_cost["dense_s"] / n10["dense_s"],
        "kernel_evaluation_ratio_n200_over_n10": n200["kernel_evaluations"] / n10["kernel_evaluations"],
        "kernel_evaluation_ratio_mtm_over_n10": mtm_cost["kernel_evaluations"] / n10["kernel_evaluations"],
        "thesis_ratio_n200_over_n10": THESIS["fit_ratio_n200_over_n10"],
        "thesis_ratio_mtm_over_n10": THESIS["fit_ratio_mtm_over_n10"],
        "note": "the thesis does not say what its MATLAB timing included; a dense LWR's cost grows with "
                "N x samples (kernel_evaluation ratios), which the thesis' +36 % for 20x the kernels does not "
                "show, so its ratios are beside ours, not a target",
    }


def _dips(errors):
    """Largest |z| error (m) over the grasp, position and release windows, per model."""
    return {model: max(v["max_z_m"] for k, v in errs.items() if k.split(":")[1] in FINE)
            for model, errs in errors.items()}


def _tremor_report(demo, task, mtm, singles, window, t0):
    size = {"demonstration": _tremor_size(demo.t, demo.device.positions, window)}
    move = next(k for k, s in enumerate(task.skills) if s.name == "move")
    skill, sr = task.skills[move], mtm.skills[move]
    scale = sr.tau_s / skill.dmp.tau
    w = tuple(sr.t_start_s + (x - skill.t_start_s) * scale for x in window)
    size["mtm"] = _tremor_size(mtm.t, mtm.positions, w, margin=0.3 * scale)
    for k, v in singles.items():
        r = v["rollout"]
        size[k] = _tremor_size(r.t, r.positions, (window[0] - t0, window[1] - t0))
    return {"window_s": list(window), "size_m": size}
