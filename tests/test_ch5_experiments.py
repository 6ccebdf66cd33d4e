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
    # the combination deviates less in both than either alone (Fig. 5.7c) - for every variant
    for key, claims in r["claims"].items():
        assert claims == {"all_penetration_free": True, "both_deviates_least": True}, key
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
    # the field keeps the radial workspace distance positive; the exact clearance
    # is not (the radial distance of 5.13 is not conservative near the corners)
    assert r["inside_workspace_radial"]
    assert r["inside_workspace"] == (r["min_exact_clearance_m"]["workspace"] >= -r["parameters"]["workspace_tolerance_m"])
    # goal attraction converges faster, both converge
    tw, two = r["time_to_1mm_with_goal_s"], r["time_to_1mm_without_goal_s"]
    assert tw is not None and two is not None
    assert 20.0 < tw < two < r["parameters"]["rollout_duration_s"]
    assert r["goal_attraction_faster"]
    for key, v in r["variants"].items():
        assert v["goal_attraction_faster"], key
        assert v["with_goal"]["penetration_free"] and v["without_goal"]["penetration_free"], key
    # the workspace caps the height near 1 m although the demonstration rises to 1.2 m (Fig. 5.8c)
    assert r["variants"]["euler/thesis"]["with_goal"]["max_height_m"] < 1.1
    assert r["thesis"] == {"time_to_1mm_with_goal_s": 25.08, "time_to_1mm_without_goal_s": 36.48}
    assert all((out / p).is_file() for p in r["plots"]) and len(r["plots"]) == 3
    json.dumps(r, allow_nan=False)


def test_radial_vs_exact_report(tmp_path):
    r = radial_vs_exact.run(tmp_path, n=25)
    rows = {(row["elongation"], tuple(row["eps"])): row for row in r["rows"]}
    sphere = rows[(1.0, (1.0, 1.0))]
    assert abs(sphere["radial_minus_exact_m"]["max"]) < 1e-9 and sphere["overlapping_but_radial_positive"] == 0
    for row in r["rows"]:
        assert row["radial_minus_exact_m"]["min"] > -1e-9  # never below the exact distance
    assert rows[(8.0, (1.0, 1.0))]["radial_minus_exact_m"]["max"] > 0.02
    assert read_json(tmp_path / "report.json", schema="radial-vs-exact-report")["rows"]
