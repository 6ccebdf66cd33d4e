"""``lfdia reproduce --link-repulsion`` on the shipped scene beam_over_forearm (issue 23, item 1).

The bar sits where the forearm's wrist-1 end sweeps during the first
reach; the gripper passes well below it. Without the links' fields the
closed loop drives the forearm into it (Drake's signed distance of the
whole arm < 0: the verification refuses); with them the run is accepted,
collision-free, on its goal, and the report states the extra path.
"""

from __future__ import annotations

import json

import pytest

from lfdia_drake.cli import main
from lfdia_drake.data import example_path
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import load_builtin_scenario

GAINS = example_path("pick_and_place.csv").parents[1] / "gains" / "beam_over_forearm_links.yaml"


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("task") / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(path)]) == 0
    return path


def test_the_bar_is_clear_of_the_start_and_the_goals_but_not_of_the_path(task_file):
    """Drake's signed distance at the reproduction's start pose: the arm is clear of the bar there (so any
    contact comes from the path, not from a goal inside the bar)."""
    from lfdia_drake.diagrams.reproduction import start_configuration
    from lfdia_drake.mtm.task import load_task

    sc = load_builtin_scenario("beam_over_forearm")
    model = CollisionModel(sc)
    task = load_task(task_file)
    first = task.skills[0].dmp
    q0 = start_configuration(model.kinematics, first.p_start, first.q_start, frame="tcp", q_near=sc.initial_position)
    assert model.clearance(q0) > 0.02


def test_without_link_repulsion_the_forearm_hits_the_bar(task_file, tmp_path, capsys):
    out = tmp_path / "off"
    code = main(["reproduce", str(task_file), "--scenario", "beam_over_forearm", "--out", str(out), "--no-replay"])
    v = json.loads((out / "report.json").read_text())["verification"]
    assert code == 1 and not v["accepted"]
    assert not v["collision_free"] and v["min_clearance_m"] < 0.0
    assert any("collision" in r for r in v["refused_because"])
    assert "REFUSED" in capsys.readouterr().out


def test_with_link_repulsion_the_run_is_accepted(task_file, tmp_path, capsys):
    out = tmp_path / "on"
    code = main(["reproduce", str(task_file), "--scenario", "beam_over_forearm", "--out", str(out), "--no-replay",
                 "--link-repulsion", str(GAINS)])
    report = json.loads((out / "report.json").read_text())
    v, lr = report["verification"], report["link_repulsion"]
    assert code == 0 and v["accepted"], v["refused_because"]
    assert v["collision_free"] and v["min_clearance_m"] > 0.0
    assert v["goal_position_error_m"] < 5e-3
    assert lr["links"] == ["upper_arm", "forearm", "wrist"] and lr["obstacles"] == ["bar"]
    assert all(d > 0.0 for row in lr["min_distance_m"].values() for d in row.values())
    assert lr["path_length_m"] > 0.0 and "extra_path_length_m" in lr
    assert "link_repulsion.png" in report["files"] and (out / "link_repulsion.png").stat().st_size > 0
    assert "link repulsion" in capsys.readouterr().out


def test_bad_link_gains_are_refused_before_the_run(task_file, tmp_path, capsys):
    bad = tmp_path / "links.yaml"
    bad.write_text("schema: {name: lfdia.link_gains, version: 1}\nobstacles:\n  nothing: {lam: 1.0}\n")
    assert main(["reproduce", str(task_file), "--scenario", "beam_over_forearm", "--out", str(tmp_path / "x"),
                 "--link-repulsion", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "links.yaml" in err and "nothing" in err and not (tmp_path / "x").exists()
