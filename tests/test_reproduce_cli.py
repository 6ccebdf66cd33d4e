"""``lfdia reproduce``: the closed-loop Diagram from the command line (issue 10)."""

from __future__ import annotations

import json

import pytest

from lfdia_drake.cli import main
from lfdia_drake.data import example_path


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("task") / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(path)]) == 0
    return path


def test_reproduce_refuses_a_run_that_hits_the_block(task_file, tmp_path, capsys):
    """Without a field the carried dice meets the example's block: refused, with the reasons."""
    out = tmp_path / "rep"
    code = main(["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(out),
                 "--mode", "collaborative", "--no-replay"])
    assert code == 1
    report = json.loads((out / "report.json").read_text())
    v = report["verification"]
    assert not v["accepted"] and v["refused_because"]
    assert not v["collision_free"] or v["workpiece_in_jig_error_m"] > 5e-3
    assert set(v) >= {"collision_free", "min_clearance_m", "goal_position_error_m", "goal_orientation_error_deg",
                      "max_joint_step_rad", "in_region_fraction", "peak_tcp_speed_mps", "workpiece_in_jig_error_m",
                      "skills"}
    assert [s["name"] for s in v["skills"]] == ["reach", "grasp", "move", "position", "release", "reach"]
    assert all(s["demonstrated_s"] > 0 and s["reproduced_s"] > 0 for s in v["skills"])
    assert (out / "trajectory.csv").is_file() and "REFUSED" in capsys.readouterr().out


def test_reproduce_reports_bad_input(task_file, tmp_path, capsys):
    assert main(["reproduce", str(task_file), "--scenario", "no_such_scene", "--out", str(tmp_path)]) == 2
    assert "no_such_scene" in capsys.readouterr().err
    assert main(["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(tmp_path),
                 "--gains", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    # --backend rtde's loop options are checked before anything runs (no controller at this address)
    rtde = ["--backend", "rtde", "--robot-ip", "127.0.0.1"]
    assert main(["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(tmp_path / "x"),
                 *rtde, "--loop-cpu", "4096"]) == 2
    assert "--loop-cpu = 4096 is not one of the cores" in capsys.readouterr().err
    assert main(["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(tmp_path / "x"),
                 *rtde, "--stale-s", "0"]) == 2
    assert "--stale-s 0.0 must be in" in capsys.readouterr().err and not (tmp_path / "x").exists()
