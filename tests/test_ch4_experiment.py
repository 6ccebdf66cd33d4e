"""Experiment ch4-mtm (Section 4.4): properties the thesis reports, checked on our run."""

from __future__ import annotations

import json

import pytest

from lfdia_drake.experiments import ch4_mtm


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch4")
    rep = ch4_mtm.run(out)
    rep["_out"] = out
    return rep


def test_report_and_figures_are_written(report):
    out = report["_out"]
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk["schema"] == {"name": "experiment-ch4-mtm", "version": 2}
    for name in report["files"]:
        assert (out / name).stat().st_size > 1000
    assert {"fig_4_8.png", "fig_b3_all_models.png", "fig_6_6_learned_low_accuracy.png"} == set(report["plots"])


#: Thesis Table 4.4, typed from the thesis: N and tau_rep / tau_dem per MTM-1 skill
TABLE_4_4_N = {"reach": 10, "grasp": 200, "move": 10, "position": 200, "release": 200}
TABLE_4_4_TAU = {"reach": 0.5, "grasp": 1.0, "move": 0.5, "position": 1.0, "release": 1.0}


def test_skills_follow_table_4_4_and_time_saved_counts_only_its_skills(report):
    skills = report["skills"]
    # MTM-1 pick-and-place: the five elements of Table 4.4, then the reach away (not in the table)
    assert [s["name"] for s in skills] == ["reach", "grasp", "move", "position", "release", "reach"]
    for s in skills[:5]:
        assert s["n_basis"] == TABLE_4_4_N[s["name"]]
        assert s["tau_rep_s"] == pytest.approx(TABLE_4_4_TAU[s["name"]] * (s["t_end_s"] - s["t_start_s"]), rel=1e-9)
    saved = sum((1.0 - TABLE_4_4_TAU[s["name"]]) * (s["t_end_s"] - s["t_start_s"]) for s in skills[:5])
    t = report["time"]
    assert t["time_saved_s"] == pytest.approx(saved, abs=1e-6)
    final = skills[5]["t_end_s"] - skills[5]["t_start_s"] - skills[5]["tau_rep_s"]
    assert t["time_saved_final_reach_s"] == pytest.approx(final, abs=1e-6)
    assert t["time_saved_total_s"] == pytest.approx(saved + final, abs=1e-6)
    assert t["thesis_time_saved_s"] == 10.0  # Section 4.4: "a reduced reproduction time of 10 seconds"


def test_start_offset_is_removed_during_the_reach(report):
    off = report["start_offset"]
    assert off["offset_at_start_m"] == pytest.approx(0.03 * 3 ** 0.5, abs=2e-3)
    assert off["offset_at_reach_end_m"] < 5e-3


def test_single_low_precision_model_dips_where_precision_matters(report):
    dips = report["dips"]
    assert dips["N = 10"] > 1.5 * dips["mtm"]
    assert dips["N = 200"] < dips["N = 10"]


def test_low_rbf_counts_smooth_the_tremor(report):
    size = report["tremor"]["size_m"]
    assert size["demonstration"] > 2e-3  # the 4 mm tremor (Fig. 4.8, blue circles) is in the data
    assert size["mtm"] < 0.1 * size["demonstration"]
    assert size["N = 10"] < 0.1 * size["demonstration"]
    assert size["N = 200"] > size["N = 10"]


def test_fit_cost_is_the_dense_lwr_of_table_4_4_sizes(report):
    fit = report["fit_time"]
    skills = report["skills"]
    n_skills = len(skills)
    # kernel evaluations N x samples, from Table 4.4's N and the skill windows (100 Hz demonstration),
    # independent of the experiment's bookkeeping; +-1 sample per window at the slice ends
    rate = 100.0
    mtm = sum(s["n_basis"] * (s["t_end_s"] - s["t_start_s"]) * rate for s in skills)
    samples = fit["single_N=10"]["samples"]
    assert fit["single_N=10"]["kernel_evaluations"] == 10 * n_skills * samples
    assert fit["single_N=200"]["kernel_evaluations"] == 200 * n_skills * samples
    assert fit["mtm"]["kernel_evaluations"] == pytest.approx(mtm, rel=0.01)
    assert fit["kernel_evaluation_ratio_n200_over_n10"] == pytest.approx(20.0)
    # the dense weights are the windowed LWR's (same regression, the window only drops negligible kernels)
    for k in ("mtm", "single_N=10", "single_N=200"):
        assert fit[k]["max_relative_weight_difference"] < 1e-6
    # 20x the kernel evaluations cost clearly more in the dense LWR (a loose bound: loaded machines)
    assert fit["ratio_n200_over_n10"] > 3.0
    # the thesis' figures beside ours (Section 4.4: "36% higher", "only 6%")
    assert fit["thesis_ratio_n200_over_n10"] == 1.36 and fit["thesis_ratio_mtm_over_n10"] == 1.06


def test_lfdia_experiment_runs_ch4_mtm(tmp_path, capsys):
    from lfdia_drake.cli import main

    assert main(["experiment", "ch4-mtm", "--out", str(tmp_path)]) == 0
    assert "fig_4_8.png" in capsys.readouterr().out
    assert json.loads((tmp_path / "report.json").read_text())["experiment"] == "ch4-mtm"
