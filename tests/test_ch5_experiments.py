"""The thesis' Chapter 5 experiments through ``lfdia experiment``: qualitative claims."""

import json

import pytest

from lfdia_drake.cli import main
from lfdia_drake.experiments import EXPERIMENTS, radial_vs_exact
from lfdia_drake.common.atomic_io import read_json


@pytest.fixture(scope="module")
def exp1(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5_exp1")
    assert main(["experiment", "ch5-exp1", "--out", str(out)]) == 0
    return out, read_json(out / "report.json", schema="ch5-exp1-report")


@pytest.fixture(scope="module")
def exp2(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5_exp2")
    assert main(["experiment", "ch5-exp2", "--out", str(out)]) == 0
    return out, read_json(out / "report.json", schema="ch5-exp2-report")


def test_registry_and_unknown_name(tmp_path, capsys):
    assert {"ch5-exp1", "ch5-exp2"} <= set(EXPERIMENTS)
    assert main(["experiment", "ch5-exp9", "--out", str(tmp_path)]) == 2
    assert "unknown experiment 'ch5-exp9'" in capsys.readouterr().err


def test_exp1_all_settings_avoid_penetration_and_both_deviates_least(exp1):
    out, r = exp1
    for setting in ("translational", "rotational", "both"):
        s = r[setting]
        assert set(s) >= {"min_exact_clearance_m", "max_translational_deviation_m", "max_rotation_deg",
                          "penetration_free"}
        assert s["penetration_free"] and s["min_exact_clearance_m"] > 0.0
        assert s["final_position_error_m"] < 1e-3
    # pure translation does not rotate, pure rotation does not translate (Fig. 5.7a, b)
    assert r["translational"]["max_rotation_deg"] < 1e-6
    assert r["rotational"]["max_translational_deviation_m"] < 1e-9
    assert r["translational"]["max_translational_deviation_m"] > 0.02
    assert r["rotational"]["max_rotation_deg"] > 5.0
    # the combination deviates less in both than either alone (Fig. 5.7c), for every variant,
    # read off each variant's measured deviations, not off the experiment's own claims
    assert set(r["variants"]) == {"euler/thesis", "rk4/thesis", "euler/rescaled", "rk4/rescaled"}
    for key, v in r["variants"].items():
        assert all(v[s]["min_exact_clearance_m"] > 0.0 for s in ("translational", "rotational", "both")), key
        assert v["both"]["max_translational_deviation_m"] < v["translational"]["max_translational_deviation_m"], key
        assert v["both"]["max_rotation_deg"] < v["rotational"]["max_rotation_deg"], key
        assert r["claims"][key] == {"all_penetration_free": True, "both_deviates_least": True}, key
    assert r["gain_rescaling"]["factor"] == 2.0
    ratio = r["gain_rescaling"]["measured_gradient_ratio_thesis_over_ours"]["thesis/rotational"]
    assert ratio["median"] == pytest.approx(2.0, rel=0.02)
    assert r["parameters"]["cdmp"] == {"alpha_s": 7.0, "stiffness": 600.0, "n_basis": 40}
    assert all((out / p).is_file() for p in r["plots"]) and len(r["plots"]) == 3


def test_exp2_claims(exp2):
    out, r = exp2
    assert r["penetration_free"]
    assert all(v > 0.0 for k, v in r["min_exact_clearance_m"].items() if k.startswith("obstacle"))
    assert set(r["min_exact_clearance_m"]) == {"obstacle_1", "obstacle_2", "obstacle_3", "workspace"}
    # inside_workspace is the thesis' radial measure; by exact distance the path
    # leaves the box by about 2 cm (NOTES erratum 10)
    assert r["inside_workspace"] and not r["inside_workspace_exact"]
    assert -0.03 < r["min_exact_clearance_m"]["workspace"] < -0.015
    assert "erratum 10" in r["workspace_measure"]
    tw, two = r["time_to_1mm_with_goal_s"], r["time_to_1mm_without_goal_s"]
    assert 20.0 < tw < two < r["parameters"]["rollout_duration_s"]
    assert r["goal_attraction_faster"]
    assert set(r["variants"]) == {"thesis", "eq_5_26", "project_defaults", "rk4", "rescaled_gains"}
    for key, v in r["variants"].items():
        assert v["goal_attraction_faster"], key
        assert v["with_goal"]["penetration_free"] and v["without_goal"]["penetration_free"], key
        assert set(v["parameters"]) == {"goal_attraction", "fit", "method", "gains"}, key
        assert v["min_exact_workspace_clearance_m"] < 0.0, key
    # the workspace caps the height near 1 m although the demonstration rises to 1.2 m (Fig. 5.8c)
    assert r["variants"]["thesis"]["with_goal"]["max_height_m"] < 1.1
    assert r["thesis"] == {"time_to_1mm_with_goal_s": 25.08, "time_to_1mm_without_goal_s": 36.48}
    assert all((out / p).is_file() for p in r["plots"]) and len(r["plots"]) == 3
    json.dumps(r, allow_nan=False)


def test_exp2_thesis_configuration_reproduces_the_thesis_times_within_2_percent(exp2):
    _, r = exp2
    assert r["variants"]["thesis"]["parameters"]["goal_attraction"] == "acceleration"
    assert r["variants"]["thesis"]["parameters"]["fit"]["rest_padding"] == 0.0
    assert r["time_to_1mm_with_goal_s"] == pytest.approx(25.08, rel=0.02)
    assert r["time_to_1mm_without_goal_s"] == pytest.approx(36.48, rel=0.02)


def test_exp2_literal_eq_5_26_is_slower_than_the_thesis_configuration(exp2):
    # the same fit, attraction at velocity level: kappa acts as kappa / tau, so
    # the goal pulls less and the run with attraction takes longer; without
    # attraction the two configurations are the same system
    _, r = exp2
    lit, th = r["variants"]["eq_5_26"], r["variants"]["thesis"]
    assert lit["time_to_1mm_with_goal_s"] > th["time_to_1mm_with_goal_s"]
    assert lit["time_to_1mm_without_goal_s"] == th["time_to_1mm_without_goal_s"]


def test_radial_vs_exact_report(tmp_path):
    r = radial_vs_exact.run(tmp_path, n=25)
    rows = {(row["elongation"], tuple(row["eps"])): row for row in r["rows"]}
    sphere = rows[(1.0, (1.0, 1.0))]
    assert abs(sphere["radial_minus_exact_m"]["max"]) < 1e-9 and sphere["overlapping_but_radial_positive"] == 0
    for row in r["rows"]:
        assert row["radial_minus_exact_m"]["min"] > -1e-9  # never below the exact distance
    assert rows[(8.0, (1.0, 1.0))]["radial_minus_exact_m"]["max"] > 0.02
    assert read_json(tmp_path / "report.json", schema="radial-vs-exact-report")["rows"]
    # its plot, as the README says of every experiment: a PNG file of a real figure
    assert r["plots"] == ["radial_vs_exact.png"]
    png = (tmp_path / "radial_vs_exact.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def _check_exact_safety(block, shapes):
    assert set(block["min_exact_clearance_m"]) == shapes
    assert all(v > 0.0 for v in block["min_exact_clearance_m"].values())  # workspace included
    assert block["penetration_free"] and block["inside_workspace_exact"]


def test_exp1_exact_safety_mode(exp1):
    _, r = exp1
    e = r["exact_safety"]
    _check_exact_safety(e, {"obstacle"})
    for s in ("translational", "rotational", "both"):
        assert e[s]["final_position_error_m"] < 1e-3 and e[s]["time_to_1mm_s"] is not None
        assert e[s]["time_to_1mm_radial_mode_s"] is not None


def test_exp2_exact_safety_mode_stays_inside_where_the_radial_mode_does_not(exp2):
    _, r = exp2
    e = r["exact_safety"]
    _check_exact_safety(e, {"obstacle_1", "obstacle_2", "obstacle_3", "workspace"})
    assert e["min_exact_clearance_m"]["workspace"] > 0.0 > r["min_exact_clearance_m"]["workspace"]
    for key in ("with_goal", "without_goal"):
        assert e[key]["time_to_1mm_s"] is not None and e[key]["final_position_error_m"] < 1e-3
    assert e["with_goal"]["time_to_1mm_s"] < e["without_goal"]["time_to_1mm_s"]
    assert e["with_goal"]["time_to_1mm_radial_mode_s"] == r["time_to_1mm_with_goal_s"]
    assert 0.0 < e["polytope_gap_m"] < 2e-3
