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
    assert on_disk["schema"] == {"name": "experiment-ch4-mtm", "version": 1}
    for name in report["files"]:
        assert (out / name).stat().st_size > 1000
    assert {"fig_4_8.png", "fig_b3_all_models.png", "fig_6_6_learned_low_accuracy.png"} == set(report["plots"])


def test_time_saved_is_half_of_reach_and_move(report):
    skills = report["skills"]
    halves = sum(0.5 * (s["t_end_s"] - s["t_start_s"]) for s in skills if s["name"] in ("reach", "move"))
    assert report["time"]["time_saved_s"] == pytest.approx(halves, abs=0.1)
    assert [s["n_basis"] for s in skills] == [10, 200, 10, 200, 200, 10]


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


def test_fit_times_are_reported(report):
    fit = report["fit_time"]
    assert fit["mtm_s"] > 0 and fit["ratio_n200_over_n10"] > 0 and fit["ratio_mtm_over_n10"] > 0
    assert fit["thesis_ratio_n200_over_n10"] == 1.36


def test_lfdia_experiment_runs_ch4_mtm(tmp_path, capsys):
    from lfdia_drake.cli import main

    assert main(["experiment", "ch4-mtm", "--out", str(tmp_path)]) == 0
    assert "fig_4_8.png" in capsys.readouterr().out
    assert json.loads((tmp_path / "report.json").read_text())["experiment"] == "ch4-mtm"
