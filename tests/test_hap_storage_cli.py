"""HAP maps on disk (NPZ, fingerprints) and the lfdia hap / hap-report commands."""

import dataclasses
import json

import numpy as np
import pytest

from lfdia_drake.cli import main
from lfdia_drake.common.errors import ScenarioError, SchemaError
from lfdia_drake.hap import HapMap, build_hap_map
from lfdia_drake.robot.scenario import DynamicObject, load_builtin_scenario
from tests.hap_fixtures import small_wall_scenario, tiny_task_space, wall_scenario


@pytest.fixture(scope="module")
def tiny():
    return build_hap_map(wall_scenario(), task_space=tiny_task_space())


def _assert_same(a, b):
    for name in ("positions", "quaternions", "status", "configurations", "branches", "free", "n_ik",
                 "branch_clearance", "clearance"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.parameters == b.parameters
    assert a.subspace_sizes == b.subspace_sizes


def test_save_load_round_trip_with_an_object(tiny, tmp_path):
    path = tmp_path / "tiny.npz"
    tiny.save(path)
    loaded = HapMap.load(path, scenario=wall_scenario(), task_space=tiny_task_space())
    _assert_same(tiny, loaded)
    box = DynamicObject(name="box", shape="box", size=[0.1, 0.1, 0.1], position=[0.45, -0.4, 0.15])
    tiny.set_dynamic_object(box)
    try:
        assert tiny.status[:8].tolist() != [0] * 8
        tiny.save(path)
        again = HapMap.load(path, scenario=wall_scenario(), task_space=tiny_task_space())
        assert [o.name for o in again.dynamic_objects] == ["box"]
        _assert_same(tiny, again)
    finally:
        tiny.remove_dynamic_object("box")
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temp file


def test_load_refuses_another_task_space_or_scene(tiny, tmp_path):
    path = tmp_path / "tiny.npz"
    tiny.save(path)
    with pytest.raises(ScenarioError, match="different task space"):
        HapMap.load(path, scenario=wall_scenario())  # the scenario's 1,400-pose task space
    other = load_builtin_scenario("lfdia_validation")  # bench, wall, dice and jig
    with pytest.raises(ScenarioError, match=r"different scene \(") as err:
        HapMap.load(path, scenario=other, task_space=tiny_task_space())
    assert "robot" not in str(err.value).split("different")[1].split("(")[0]


def test_load_refuses_other_files(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(SchemaError, match="not a HAP map"):
        HapMap.load(bad, scenario=wall_scenario())
    other = tmp_path / "other.npz"
    np.savez(other, meta=np.array(json.dumps({"schema": {"name": "lfdia-hap-map", "version": 99}})))
    with pytest.raises(SchemaError, match="version 99 is not supported"):
        HapMap.load(other, scenario=wall_scenario())


def test_cli_hap_and_report(tmp_path, capsys):
    from pydrake.common.yaml import yaml_dump_typed

    scenario_file = tmp_path / "small.yaml"
    scenario_file.write_text(yaml_dump_typed(small_wall_scenario()))
    out = tmp_path / "map.npz"
    plots = tmp_path / "plots"
    assert main(["hap", "--scenario", str(scenario_file), "--out", str(out), "--eps", "0.9", "--roots", "3",
                 "--clearance-margin", "0.01", "--plots", str(plots)]) == 0
    text = capsys.readouterr().out
    assert "R* (reproducible)" in text and str(out) in text
    assert sorted(p.name for p in plots.glob("*.png")) == ["hap_classes.png", "hap_orientations.png"]
    assert main(["hap-report", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["poses"] == 210 and report["scenario"] == "chapter3_wall" and report["eps_rad"] == 0.9
    assert report["parameters"]["n_roots"] == 3
    assert report["clearance_margin_m"] == 0.01 and report["eps_scope"] == "same_orientation"
    assert report["min_clearance_m"] is None or report["min_clearance_m"] >= 0.01
    assert report["max_neighbour_jump_rad"] <= 0.9
    assert report["neighbour_jumps"]["pairs_over_eps"] == 0
    assert report["subspace_sizes"] == sorted(report["subspace_sizes"], reverse=True)
    assert report["r_star_size"] == report["subspace_sizes"][0]
    assert report["r_star_size"] + sum(report["classes"].values()) == report["poses"]
    assert set(report["classes"]) == {"unreachable", "collision", "configuration_change"}
    assert report["build_time_s"] > 0
    loaded = HapMap.load(out, scenario=small_wall_scenario())
    assert loaded.r_star_size == report["r_star_size"]
    assert main(["hap-report", str(tmp_path / "missing.npz")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_scenario_hap_settings_are_the_default_parameters():
    from lfdia_drake.hap.builder import parameters_of
    from lfdia_drake.robot.scenario import HapSettings

    s = dataclasses.replace(wall_scenario(), hap=HapSettings(eps_rad=0.7, n_roots=2))
    p = parameters_of(s)
    assert p.eps_rad == 0.7 and p.n_roots == 2 and p.ball_radius_m == 0.16
