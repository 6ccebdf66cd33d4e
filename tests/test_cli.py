"""The `lfdia` command line: help everywhere, learn/rollout round trip, example job."""

import json

import numpy as np
import pytest

from lfdia_drake.cli import build_parser, main
from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration


def subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return sorted(action.choices)


@pytest.mark.parametrize("name", subcommands())
def test_every_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "usage: lfdia " + name in capsys.readouterr().out


def test_learn_then_rollout_reaches_new_goal(tmp_path, capsys):
    model = tmp_path / "cdmp.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(model), "--segmentation", "none",
                 "--n-basis", "60"]) == 0
    assert json.loads(model.read_text())["schema"]["name"] == "cdmp"
    out = tmp_path / "run"
    assert main(["rollout", str(model), "--out", str(out), "--tau", "20", "--duration", "40",
                 "--goal", "0.35,-0.05,0.31", "--goal-rpy", "180,0,20"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["final_position_error_m"] < 1e-4
    assert report["final_orientation_error_deg"] < 0.05
    traj = read_demonstration(out / "trajectory.csv")
    assert traj.duration == pytest.approx(40.0)
    np.testing.assert_allclose(traj.device.positions[-1], [0.35, -0.05, 0.31], atol=1e-4)
    for name in report["files"]:
        assert (out / name).stat().st_size > 0


def test_bad_argument_gives_clear_error_and_exit_code_2(tmp_path, capsys):
    model = tmp_path / "cdmp.json"
    main(["learn", str(example_path("pick_and_place.csv")), "--out", str(model), "--segmentation", "none"])
    code = main(["rollout", str(model), "--out", str(tmp_path / "r"), "--goal", "1,2"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--goal" in err and "'1,2'" in err
    assert not (tmp_path / "r" / "report.json").exists()


def test_missing_demo_file_is_reported(tmp_path, capsys):
    code = main(["learn", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "m.json"), "--segmentation", "none"])
    assert code == 2
    assert "nope.csv" in capsys.readouterr().err


def test_example_job_reproduces_the_task_in_the_changed_scene(tmp_path, capsys):
    out = tmp_path / "example"
    assert main(["example", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    e = report["example"]
    assert [s["name"] for s in report["skills"]] == ["reach", "grasp", "move", "position", "release", "reach"]
    for k in ("grasp", "release"):  # relocation keeps the tool's pose relative to the moved object
        assert e["object_offsets"][k]["offset_change_m"] < 3e-3
        assert e["object_offsets"][k]["offset_change_deg"] < 1.5
    # the block: hit without the field (exact superquadric distance), cleared with it
    assert not e["block_clearance"]["without_field"]["penetration_free"]
    assert e["block_clearance"]["with_field"]["min_exact_clearance_m"] > 0.005
    # the same skills with the field on certified exact distances: clear, and at the goal
    x = e["exact_safety"]
    assert x["penetration_free"] and x["inside_workspace_exact"] and min(x["min_exact_clearance_m"].values()) > 0
    assert set(x["skills"]) == {"2:move", "3:position", "5:reach"}
    for name, s in x["skills"].items():  # wherever the radial field reaches 1 mm, the exact one does too
        assert s["time_to_1mm_radial_mode_s"] is None or s["time_to_1mm_s"] is not None, name
    # closed loop on the simulated UR5e, verified from the plant (issue 10)
    v = report["verification"]
    assert v["accepted"] and v["collision_free"] and v["min_clearance_m"] > 0.0, v["refused_because"]
    assert v["workpiece_in_jig_error_m"] < 5e-3 and v["workpiece_in_jig_yaw_error_deg"] < 5.0  # dice in the jig
    assert v["workpiece_start_to_end_m"] > 0.25  # carried, not left on the bench
    assert v["in_region_fraction"] is None  # no HAP map
    assert [s["end"] for s in v["skills"]] == ["settled"] * 6
    diff = report["closed_loop"]["numpy_reference"]["max_position_difference_m"]
    assert max(diff[:2]) < 1e-9 and max(diff) < 6e-3  # uncoupled skills exact, coupled within 6 mm
    html = (out / "replay.html").read_text()
    assert len(html) > 100_000 and "<html" in html.lower()
    for cap_skill in report["skills"]:
        assert cap_skill["peak_speed_m_s"] <= 1.02 * cap_skill["speed_cap_m_s"]  # finite differences of 10 ms
    assert set(report["files"]) >= {"trajectory.csv", "report.json", "replay.html"}
    assert "verification: accepted" in capsys.readouterr().out
