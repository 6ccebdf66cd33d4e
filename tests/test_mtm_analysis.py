"""``lfdia analyse`` (issue 23, item 3) against MTM-1 values worked by hand from Appendix C."""

import json
import math

import numpy as np
import pytest

from lfdia_drake.cli import main
from lfdia_drake.data import example_path
from lfdia_drake.mtm.analysis import analyse_task
from lfdia_drake.mtm.task import load_task

INCH = 0.0254
# Appendix C, Table II (Move), case C, typed from the thesis; odd inches interpolated as the module documents
MOVE_C = {10: 13.5, 12: 15.2, 14: 16.9, 16: 18.7, 18: 20.4, 20: 22.7}
# Table I (Reach): case B and case E rows used here
REACH_B = {18: 17.2, 20: 18.6}
REACH_E = {12: 11.8, 14: 13.0}


def by_hand(table, path_m):
    d = math.ceil(path_m / INCH - 1e-9)
    if d in table:
        return table[d]
    return 0.5 * (table[d - 1] + table[d + 1])


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    out = tmp_path_factory.mktemp("analyse") / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(out)]) == 0
    return load_task(out), out


def test_skill_rows_are_the_mtm1_table(task):
    t, _ = task
    rows = analyse_task(t)["skills"]
    reach, move, final = rows[0], rows[2], rows[5]
    assert reach["elements"][0]["element"] == f"R{math.ceil(reach['path_m'] / INCH - 1e-9)}B"
    assert reach["tmu"] == pytest.approx(by_hand(REACH_B, reach["path_m"]))
    assert move["tmu"] == pytest.approx(by_hand(MOVE_C, move["path_m"]))
    assert final["tmu"] == pytest.approx(by_hand(REACH_E, final["path_m"]))
    assert rows[3]["tmu"] == pytest.approx(6.6)  # P1SSE: loose fit, semi-symmetric, easy
    assert [e["tmu"] for e in rows[1]["elements"]][-1] == pytest.approx(1.7)  # G1A
    for r in rows:
        assert r["mtm_s"] == pytest.approx(r["tmu"] * 0.036)
        assert r["reproduced_s"]["industrial"] == pytest.approx(r["demonstrated_s"], rel=1e-6)


def test_a_placement_saving_worked_by_hand(task):
    t, _ = task
    shift = np.array([0.0, -0.1, 0.0])  # the jig 10 cm towards the workpiece
    ok = {("assembly_point", tuple(shift)), ("assembly_point", (0.0, 0.0, 0.0)), ("workpiece", (0.0, 0.0, 0.0))}

    def feasible(name, d):
        return (name, tuple(np.round(d, 9) + 0.0)) in ok

    report = analyse_task(t, feasible=feasible, radius_m=0.1, step_m=0.1)
    (placement,) = [s for s in report["suggestions"] if s["kind"] == "placement"]
    assert placement["objects"]["assembly_point"]["shift_m"] == pytest.approx(shift.tolist())
    # by hand: the move's chord from the grasp's end to the shifted jig goal, its path scaled with it
    move, final = t.skills[2], t.skills[5]
    old = np.linalg.norm(np.subtract(move.X_WGoal[0], move.X_WStart[0]))
    new = np.linalg.norm(np.asarray(move.X_WGoal[0]) + shift - move.X_WStart[0])
    move_path = move.demonstrated["path_m"] * new / old
    # the final reach starts at the release's end, which moves with the jig
    old_f = np.linalg.norm(np.subtract(final.X_WGoal[0], final.X_WStart[0]))
    new_f = np.linalg.norm(np.asarray(final.X_WGoal[0]) - shift - final.X_WStart[0])
    final_path = final.demonstrated["path_m"] * new_f / old_f
    saving = (by_hand(MOVE_C, move.demonstrated["path_m"]) - by_hand(MOVE_C, move_path)
              + by_hand(REACH_E, final.demonstrated["path_m"]) - by_hand(REACH_E, final_path))
    assert saving > 0
    assert placement["saving_tmu"] == pytest.approx(saving)
    assert placement["saving_s"] == pytest.approx(saving * 0.036)


def test_faster_and_wait_suggestions(task):
    t, _ = task
    report = analyse_task(t, demo_span=(0.0, 30.48))
    faster = {s["skill_index"]: s for s in report["suggestions"] if s["kind"] == "faster"}
    assert set(faster) <= {0, 2, 5}  # gross motions only, never grasp / position / release
    for k, s in faster.items():
        r = report["skills"][k]
        assert s["tau_s"] == pytest.approx(2.0 * r["mtm_s"])
        assert s["saving_s"] == pytest.approx(r["demonstrated_s"] - 2.0 * r["mtm_s"])
    waits = [s for s in report["suggestions"] if s["kind"] == "wait"]
    assert waits[0]["saving_s"] == pytest.approx(max(t.skills[0].t_start_s, 30.48 - t.skills[-1].t_end_s))
    savings = [s["saving_s"] for s in report["suggestions"]]
    assert savings == sorted(savings, reverse=True)


def test_cli_with_the_scenario_checks_placements_on_the_robot(task, tmp_path, capsys):
    _, path = task
    out = tmp_path / "an"
    assert main(["analyse", str(path), "--scenario", "pick_place_example", "--out", str(out),
                 "--radius", "0.1", "--step", "0.05"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["schema"] == {"name": "mtm-analysis", "version": 1}
    assert (out / "mtm_analysis.png").is_file()
    block = np.array([0.50, -0.045, 0.06])
    for s in report["suggestions"]:
        if s["kind"] == "placement":
            for name, m in s["objects"].items():
                assert np.linalg.norm(np.subtract(m["to_m"], block)[:2]) > 0.05  # not on the block
            if len(s["objects"]) == 2:
                a, b = (np.array(m["to_m"]) for m in s["objects"].values())
                assert np.linalg.norm((a - b)[:2]) >= 0.15
    assert "wrote" in capsys.readouterr().out
