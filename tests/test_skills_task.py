"""Skill parameters (Tables 4.4, B.5), learning a task, sequencing, gripper phases, JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError, SchemaError
from lfdia_drake.mtm.segmentation import SEQUENCE
from lfdia_drake.mtm.skills import TABLE_4_4, TABLE_B5, nominal_tau, parameter_set, phase_basis_floor, roles
from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place
from lfdia_drake.mtm.task import load_task, save_task, task_from_dict, task_to_dict
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce


@pytest.fixture(scope="module")
def learned():
    demo, truth = generate_pick_and_place(seed=2)
    return demo, truth, learn_task(demo, accuracy="moderate")


def test_table_b5_values_and_basis_counts():
    assert TABLE_B5["reach"].stiffness == 70.0 and TABLE_B5["reach_final"].stiffness == 500.0
    assert TABLE_B5["move"].stiffness == 500.0 and TABLE_B5["position"].stiffness == 500.0
    assert all(TABLE_B5[r].alpha_s == 6.9 for r in TABLE_B5.roles)
    for mode, sigma in (("low", 1), ("moderate", 5), ("high", 10)):
        assert TABLE_B5["grasp"].basis_count(3.0, mode) == 3 * sigma
        assert TABLE_B5["reach"].basis_count(4.4, mode) == 4  # 1 per second in every mode
    assert TABLE_B5["grasp"].basis_count(0.4, "low") == 2  # at least 2
    # the learner's floor: centres at most a third of the phase time constant tau / alpha_s apart
    n = phase_basis_floor(6.9)
    assert 1.0 / (n - 1) <= 1.0 / (3 * 6.9) < 1.0 / (n - 2)
    assert TABLE_B5["reach"].basis_count(4.4, "high", phase_floor=True) == n == 22
    assert TABLE_B5["grasp"].basis_count(3.0, "high", phase_floor=True) == 30  # above the floor: sigma T
    assert TABLE_4_4["reach"].basis_count(4.4, "low", phase_floor=True) == 10  # fixed counts stay
    assert TABLE_B5["reach"].speed_cap_m_s == 0.25 and TABLE_B5["release"].speed_cap_m_s == 0.10
    with pytest.raises(InputError, match="accuracy"):
        TABLE_B5["grasp"].basis_count(3.0, "ultra")


def test_table_4_4_values():
    assert [TABLE_4_4[r].n_basis for r in SEQUENCE[:5]] == [10, 200, 10, 200, 200]
    assert [TABLE_4_4[r].tau_factor for r in SEQUENCE[:5]] == [0.5, 1, 0.5, 1, 1]
    assert all(TABLE_4_4[r].stiffness == 100.0 for r in TABLE_4_4.roles)
    assert TABLE_4_4.start_offset_m == (0.03, 0.03, 0.03)
    assert nominal_tau("parameters", 4.0, TABLE_4_4["reach"]) == 2.0
    assert nominal_tau("testing", 4.0, TABLE_4_4["grasp"]) == 16.0
    assert parameter_set("table-4.4") is TABLE_4_4
    with pytest.raises(InputError, match="parameter set"):
        parameter_set("table-9")


def test_roles_distinguish_the_final_reach():
    assert roles(list(SEQUENCE)) == ["reach", "grasp", "move", "position", "release", "reach_final"]
    with pytest.raises(InputError, match="unknown skill name 'screw'"):
        roles(["reach", "screw"])


def test_learned_skills_follow_segmentation_and_parameters(learned):
    demo, truth, task = learned
    assert task.names == SEQUENCE
    for skill in task.skills:
        n = TABLE_B5[skill.role].basis_count(skill.t_end_s - skill.t_start_s, "moderate", phase_floor=True)
        assert skill.dmp.n_basis == n
        assert skill.dmp.stiffness[0] == TABLE_B5[skill.role].stiffness
        assert skill.dmp.tau == pytest.approx(skill.t_end_s - skill.t_start_s, abs=0.011)
        assert skill.mtm["seconds"] > 0
    # skill intervals on the demonstration file's clock, within the tolerance of the segmentation
    for (name, _, t1), skill in zip(truth.intervals[:-1], task.skills[:-1]):
        assert skill.name == name and abs(skill.t_end_s - t1) < 0.25
    # gripper actions stored as phases inside the skill they happen in
    close = task.skills[1].gripper
    open_ = task.skills[4].gripper
    assert [g.action for g in close] == ["close"] and [g.action for g in open_] == ["open"]
    for skill, g in ((task.skills[1], close[0]), (task.skills[4], open_[0])):
        t_into = g.time_into_skill(skill.dmp.tau, skill.dmp.alpha_s)
        assert skill.t_start_s + t_into == pytest.approx(g.t_s, abs=1e-9)
    assert abs(close[0].t_s - truth.grasp_time) < 0.011 and abs(open_[0].t_s - truth.release_time) < 0.011
    assert set(task.objects) == {"workpiece", "workpiece_final", "assembly_point"}
    np.testing.assert_allclose(task.objects["workpiece"][0], truth.workpiece_start[0], atol=5e-4)


def test_sequencing_hands_over_at_the_previous_end(learned):
    _, _, task = learned
    run = reproduce(task, mode="industrial")
    for a, b in zip(run.skills, run.skills[1:]):
        np.testing.assert_allclose(b.start[0], a.rollout.positions[-1], atol=1e-12)
        assert b.t_start_s == pytest.approx(a.t_end_s)
    assert np.all(np.diff(run.t) > 0)
    jumps = np.linalg.norm(np.diff(run.positions, axis=0), axis=1)
    assert jumps.max() < 0.3 * 0.01  # continuous: no step larger than 0.3 m/s * dt
    # the skill column and gripper follow the phases
    assert list(dict.fromkeys(run.skill_index)) == list(range(6))
    t_close = run.skills[1].gripper[0][1]
    assert run.gripper[run.t < t_close - 1e-6].max() == 0.0 and run.gripper[np.searchsorted(run.t, t_close)] == 1.0


def test_gripper_phases_stay_right_under_temporal_scaling(learned):
    _, _, task = learned
    fast, slow = reproduce(task, mode="industrial"), reproduce(task, mode="testing")
    for k in (1, 4):
        a, b = fast.skills[k], slow.skills[k]
        frac_a = (a.gripper[0][1] - a.t_start_s) / a.tau_s
        frac_b = (b.gripper[0][1] - b.t_start_s) / b.tau_s
        assert frac_a == pytest.approx(frac_b, rel=1e-12)
        # the reproduced TCP is at the same place at the action in both (time scaling only)
        pa = fast.positions[np.searchsorted(fast.t, a.gripper[0][1])]
        pb = slow.positions[np.searchsorted(slow.t, b.gripper[0][1])]
        assert np.linalg.norm(pa - pb) < 1e-3


def test_task_json_round_trip(learned, tmp_path):
    _, _, task = learned
    path = tmp_path / "task.json"
    save_task(path, task)
    data = json.loads(path.read_text())
    assert data["schema"] == {"name": "task", "version": 1}
    assert [(s["name"], s["t_start_s"], s["t_end_s"]) for s in data["skills"]] == \
        [(s.name, s.t_start_s, s.t_end_s) for s in task.skills]
    again = load_task(path)
    r1, r2 = reproduce(task, mode="collaborative"), reproduce(again, mode="collaborative")
    np.testing.assert_array_equal(r1.positions, r2.positions)
    np.testing.assert_array_equal(r1.gripper, r2.gripper)


def test_task_json_errors(learned):
    _, _, task = learned
    data = task_to_dict(task)
    with pytest.raises(SchemaError, match="version 2"):
        task_from_dict({**data, "schema": {"name": "task", "version": 2}})
    broken = json.loads(json.dumps(data, default=lambda o: o.tolist()))
    del broken["skills"][2]["cdmp"]
    with pytest.raises(SchemaError, match="'cdmp'"):
        task_from_dict(broken)
    broken = json.loads(json.dumps(data, default=lambda o: o.tolist()))
    broken["skills"][1]["gripper"][0]["phase"] = 2.0
    with pytest.raises(SchemaError, match="phase"):
        task_from_dict(broken)


def test_generic_skill_is_parameterised_as_moving():
    demo, _ = generate_pick_and_place(seed=1, grasp=False)
    with pytest.warns(UserWarning, match="generic"):
        task = learn_task(demo, accuracy="high")
    (skill,) = task.skills
    assert skill.name == "generic" and skill.dmp.stiffness[0] == TABLE_B5["move"].stiffness
    assert skill.dmp.n_basis == TABLE_B5["move"].basis_count(skill.t_end_s - skill.t_start_s, "high", phase_floor=True)
    run = reproduce(task)
    assert rot.angle_between(run.quaternions[-1], task.end[1]) < np.radians(1.0)


def test_learning_bad_input():
    demo, _ = generate_pick_and_place(seed=2)
    with pytest.raises(InputError, match="accuracy"):
        learn_task(demo, accuracy="max")
    with pytest.raises(InputError, match="samples"):
        learn_task(demo.take(slice(0, 5)))
