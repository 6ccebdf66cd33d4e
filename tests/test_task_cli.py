"""`lfdia learn` (auto | pauses | none) and `lfdia rollout` of task files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfdia_drake.cli import main
from lfdia_drake.data import example_path
from lfdia_drake.mtm.task import load_task, yaw_of
from lfdia_drake.mtm.output import read_rollout_csv

DEMO = str(example_path("pick_and_place.csv"))


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("task") / "task.json"
    assert main(["learn", DEMO, "--out", str(path), "--accuracy", "low"]) == 0
    return path


def test_learn_prints_the_skills_and_writes_a_task(task_file, tmp_path, capsys):
    data = json.loads(task_file.read_text())
    assert data["schema"]["name"] == "task"
    assert [s["name"] for s in data["skills"]] == ["reach", "grasp", "move", "position", "release", "reach"]
    out = tmp_path / "t.json"
    assert main(["learn", DEMO, "--out", str(out), "--plots", str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    for name in ("reach", "grasp", "move", "position", "release"):
        assert name in text
    assert "close at" in text and "open at" in text
    assert {p.name for p in (tmp_path / "plots").iterdir()} == {"demonstration.png", "distances.png", "learned.png"}


def test_learn_by_pauses_and_none(tmp_path, capsys):
    stops = str(example_path("pick_and_place_no_gripper.csv"))
    assert main(["learn", stops, "--out", str(tmp_path / "p.json"), "--segmentation", "pauses"]) == 0
    assert load_task(tmp_path / "p.json").segmentation["method"] == "pauses"
    assert main(["learn", DEMO, "--out", str(tmp_path / "c.json"), "--segmentation", "none"]) == 0
    assert json.loads((tmp_path / "c.json").read_text())["schema"]["name"] == "cdmp"


def test_rollout_of_a_task_with_relocation_and_mode(task_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["rollout", str(task_file), "--out", str(out), "--mode", "collaborative",
                 "--workpiece", "0.45,-0.1,0.04,30", "--assembly-point", "0.45,0.2,0.01,-20"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["schema"]["name"] == "task-rollout-report" and report["mode"] == "collaborative"
    for s in report["skills"]:
        assert {"demonstrated_s", "mtm_s", "reproduced_s", "peak_speed_m_s", "goal_position_error_m"} <= set(s)
        assert s["peak_speed_m_s"] <= s["speed_cap_m_s"]
    demo, skills = read_rollout_csv(out / "trajectory.csv")
    assert list(dict.fromkeys(skills)) == ["reach", "grasp", "move", "position", "release"]
    assert demo.gripper is not None and demo.gripper.max() == 1.0
    # the grasp happens at the new workpiece position, turned to its new yaw
    task = load_task(task_file)
    i = int(np.argmax(demo.gripper >= 0.5))
    X_OG = task.skills[1].X_FGoal
    expected = _world(X_OG, [0.45, -0.1, 0.04], 30.0, task)
    assert np.linalg.norm(demo.device.positions[i] - expected) < 3e-3
    assert "human (s)" in capsys.readouterr().out
    for name in report["files"]:
        assert (out / name).stat().st_size > 0


def _world(X_OG, xyz, yaw_deg, task):
    from lfdia_drake.mtm.task import compose, pose_from_xyz_yaw

    X_WO = pose_from_xyz_yaw(xyz, yaw_deg, task.objects["workpiece"][1])
    assert np.degrees(yaw_of(X_WO[1])) == pytest.approx(yaw_deg)
    return compose(X_WO, X_OG)[0]


def test_rollout_testing_mode_and_custom_taus(task_file, tmp_path):
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "t"), "--mode", "testing"]) == 0
    report = json.loads((tmp_path / "t" / "report.json").read_text())
    assert report["reproduced_s"] == pytest.approx(4 * report["demonstrated_s"], abs=0.15)
    taus = ",".join(["2"] * 6)
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "c"), "--taus", taus]) == 0
    report = json.loads((tmp_path / "c" / "report.json").read_text())
    assert report["mode"] == "custom" and report["reproduced_s"] == pytest.approx(12.0, abs=0.1)


def test_rollout_bad_arguments(task_file, tmp_path, capsys):
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "a"), "--workpiece", "1,2,3"]) == 2
    assert "--workpiece" in capsys.readouterr().err
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "b"), "--tau", "3"]) == 2
    assert "--taus" in capsys.readouterr().err
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "c"), "--taus", "1,2"]) == 2
    assert "--taus" in capsys.readouterr().err
    bogus = tmp_path / "x.json"
    bogus.write_text(json.dumps({"schema": {"name": "scenario", "version": 1}}))
    assert main(["rollout", str(bogus), "--out", str(tmp_path / "d")]) == 2
    assert "expected 'cdmp' or 'task'" in capsys.readouterr().err
    assert not (tmp_path / "a" / "report.json").exists()


def test_cdmp_rollout_rejects_task_options(tmp_path, capsys):
    model = tmp_path / "c.json"
    assert main(["learn", DEMO, "--out", str(model), "--segmentation", "none", "--n-basis", "20"]) == 0
    assert main(["rollout", str(model), "--out", str(tmp_path / "r"), "--mode", "testing"]) == 2
    assert "--mode applies to task files" in capsys.readouterr().err


def test_learn_auto_needs_the_objects(tmp_path, capsys):
    from lfdia_drake.demonstration import Demonstration, read_demonstration, write_demonstration

    demo = read_demonstration(DEMO)
    only = tmp_path / "device.csv"
    write_demonstration(only, Demonstration(demo.t, {"device": demo.device}, demo.gripper))
    assert main(["learn", str(only), "--out", str(tmp_path / "t.json")]) == 2
    err = capsys.readouterr().err
    assert "workpiece" in err and "pauses" in err


def test_learn_reports_nan_and_too_short_files(tmp_path, capsys):
    lines = (example_path("pick_and_place.csv")).read_text().splitlines()
    cells = lines[101].split(",")
    cells[3] = "nan"
    bad = tmp_path / "nan.csv"
    bad.write_text("\n".join(lines[:101] + [",".join(cells)] + lines[102:]) + "\n")
    assert main(["learn", str(bad), "--out", str(tmp_path / "t.json")]) == 2
    err = capsys.readouterr().err
    assert "row 101" in err and "device.z" in err and "not finite" in err
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:6]) + "\n")
    assert main(["learn", str(short), "--out", str(tmp_path / "s.json")]) == 2
    assert "at least 10 needed" in capsys.readouterr().err
    assert not (tmp_path / "t.json").exists() and not (tmp_path / "s.json").exists()
