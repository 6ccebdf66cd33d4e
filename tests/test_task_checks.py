"""A relocated task that the UR5e cannot do is refused before anything is written."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lfdia_drake.data import example_path
from lfdia_drake.mtm import learn_task, reproduce, save_task
from lfdia_drake.mtm.task import Relocation, pose_from_xyz_yaw
from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.robot.task_checks import UR5E_TCP_SPEED_LIMIT_M_S, check_reproduction


@pytest.fixture(scope="module")
def task():
    return learn_task(read_demonstration(example_path("pick_and_place.csv")))


@pytest.fixture(scope="module")
def kinematics():
    return CollisionModel(load_builtin_scenario("pick_place")).kinematics


def _relocated(task, xyz, yaw=0.0):
    return Relocation(workpiece=pose_from_xyz_yaw(np.array(xyz), yaw, task.objects["workpiece"][1]))


def test_the_demonstrated_task_passes(task, kinematics):
    assert check_reproduction(reproduce(task), kinematics) == []


def test_a_workpiece_out_of_reach_fails_reach_speed_and_goal(task, kinematics):
    run = reproduce(task, relocation=_relocated(task, [5.0, 5.0, 0.04]))
    failed = {(f["skill"], f["check"]) for f in check_reproduction(run, kinematics)}
    assert {("reach", "reachable"), ("grasp", "reachable"), ("reach", "tcp_speed")} <= failed
    # independent of the IK: 7 m is far beyond the UR5e's 0.85 m reach, and the speed is the rollout's own
    assert np.linalg.norm(run.skills[0].goal[0]) > 5 and run.skills[0].peak_speed_m_s > UR5E_TCP_SPEED_LIMIT_M_S


def test_a_goal_under_the_bench_fails(task, kinematics):
    run = reproduce(task, relocation=_relocated(task, [0.55, -0.2, -1.0], 20.0))
    failed = check_reproduction(run, kinematics)
    assert any(f["check"] == "above_bench" and f["skill"] == "grasp" for f in failed)


def test_the_cli_writes_nothing_unless_told(tmp_path, task):
    path = save_task(tmp_path / "task.json", task)
    lfdia = [sys.executable, "-m", "lfdia_drake.cli", "rollout", str(path), "--workpiece", "5,5,0.04,0"]
    res = subprocess.run([*lfdia, "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 1 and not (tmp_path / "o").exists()
    assert "skill 0 'reach' (goal p = [5.0" in res.stderr and "out of the UR5e's reach" in res.stderr
    res = subprocess.run([*lfdia, "--out", str(tmp_path / "w"), "--write-anyway"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0
    checks = json.loads((tmp_path / "w" / "report.json").read_text())["checks"]
    assert checks["passed"] is False and any(f["check"] == "reachable" for f in checks["failed"])
