"""Scenario files: shipped scenarios, Table B.5 data, and errors that say where."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.common.errors import InputError, ScenarioError
from lfdia_drake.robot.scenario import (
    DynamicObject,
    Scenario,
    TaskSpace,
    add_scenario_models,
    builtin_scenarios,
    load_builtin_scenario,
    load_scenario,
)

ROBOT = """
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
"""


def test_builtin_scenarios_load():
    assert {"chapter3_wall", "lfdia_validation", "pick_place"} <= set(builtin_scenarios())
    for name in builtin_scenarios():
        s = load_builtin_scenario(name)
        assert s.name == name
        assert s.robot == "ur5e" and s.gripper == "rg6"


def test_chapter3_task_space_is_the_hap_example_grid():
    ts = load_builtin_scenario("chapter3_wall").task_space
    P = ts.positions()
    assert P.shape == (280, 3)  # 10 x 7 x 4
    assert len(ts.orientations) == 5  # 1,400 poses
    np.testing.assert_allclose(P.min(axis=0), [-0.45, -0.85, 0.15])
    np.testing.assert_allclose(P.max(axis=0), [0.45, -0.25, 0.45])
    # tool axis: straight down, then four 45 degree tilts
    from lfdia_drake.common.rotations import to_rotation_matrix

    z = to_rotation_matrix(ts.quaternions())[:, :, 2]
    np.testing.assert_allclose(z[0], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(np.degrees(np.arccos(-z[1:, 2])), 45.0, atol=1e-6)


def test_lfdia_validation_carries_table_b5_superquadrics():
    s = load_builtin_scenario("lfdia_validation")
    sq = {q.name: q for q in s.superquadrics}
    wall = sq["wall"]
    assert (wall.role, wall.a, wall.b, wall.c, wall.eps1, wall.eps2) == ("obstacle", 0.3, 0.03, 0.08, 0.1, 0.1)
    assert wall.position == [0.0, -0.35, 0.087]
    assert (sq["obstacle"].eps1, sq["obstacle"].eps2) == (0.1, 1.0)
    assert sq["workspace"].role == "workspace" and sq["workspace"].position == [0.0, -0.58, 0.213]
    assert sq["goal"].role == "goal"
    ee = sq["ee_positioning"]
    assert (ee.role, ee.frame, ee.skills, ee.position) == ("end_effector", "flange", ["position"], [0, 0, 0.27])
    assert [o.name for o in s.dynamic_objects] == ["obstacle"]
    assert s.task_space.frame == "workpiece"


def test_named_scenario_in_a_file_of_several(tmp_path):
    f = tmp_path / "many.yaml"
    f.write_text("first:\n  name: one\nsecond:\n  name: two\n  plant_time_step: 0.002\n")
    assert load_scenario(f, name="second").plant_time_step == 0.002
    with pytest.raises(ScenarioError, match=r"no scenario named 'third' \(available: first, second\)"):
        load_scenario(f, name="third")


@pytest.mark.parametrize(
    "text, message",
    [
        ("name: x\nsuperquadrics:\n- {name: w, role: obstacle, epsilon1: 1}\n",
         r"<text>:3:29: superquadrics\[0\]\.epsilon1: unknown field \(known: name, role"),
        ("task_space:\n  lower: [0, 0, zero]\n", r"<text>:2:17: task_space\.lower\[2\]: expected a number, got 'zero'"),
        ("directives:\n- add_weld: {parent: world, chld: x}\n", r"directives\[0\]\.add_weld\.chld: unknown field"),
        ("directives:\n- add_weld:\n    parent: world\n    child: x\n    X_PC: {rotation: !Rpy {dg: [0, 0, 1]}}\n",
         r"<text>:5:28: directives\[0\]\.add_weld\.X_PC\.rotation\.dg: unknown field \(known: deg\)"),
        ("dynamic_objects:\n  name: box\n", r"<text>:2:3: dynamic_objects: expected a list, got a mapping"),
        ("superquadrics:\n- {name: w, role: wall}\n", r"superquadrics\[0\] \('w'\)\.role = 'wall': unknown role"),
        ("superquadrics:\n- {name: w, a: -0.3}\n", r"superquadrics\[0\] \('w'\)\.a = -0\.3: must be > 0"),
        ("dynamic_objects:\n- {name: b, shape: cube}\n", r"dynamic_objects\[0\] \('b'\)\.shape = 'cube': unknown shape"),
        ("dynamic_objects:\n- {name: b, shape: cylinder, size: [0.1]}\n",
         r"dynamic_objects\[0\] \('b'\)\.size = \[0\.1\]: a cylinder needs 2 positive lengths"),
        ("task_space: {lower: [0, 0, 1], upper: [1, 1, 0]}\n", r"task_space\.lower = \[0\.0, 0\.0, 1\.0\]: must not exceed"),
        ("superquadrics:\n- {name: e, role: end_effector, frame: flange, skills: [move, positioning]}\n",
         r"superquadrics\[0\] \('e'\)\.skills\[1\] = 'positioning': unknown skill; expected one of reach, grasp"),
        ("plant_time_step: 0\n", r"plant_time_step = 0\.0: must be > 0 s"),
        ("initial_position: [0, 0]\n", r"initial_position = \[0\.0, 0\.0\]: needs 6 joint positions"),
        ("name: [1, 2\n", r"<text>: not valid YAML"),
    ],
)
def test_malformed_scenarios_say_where(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text=text)


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ScenarioError, match="nope.yaml: cannot read scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nrobott: ur5e\n")
    with pytest.raises(ScenarioError, match=r"bad\.yaml:2:1: robott: unknown field"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="no built-in scenario named 'moon'"):
        load_builtin_scenario("moon")
    with pytest.raises(ScenarioError, match="exactly one of"):
        load_scenario()


def test_unknown_model_instance_names():
    s = load_scenario(text="name: typo\nrobot: ur10\ndirectives:" + ROBOT)
    plant = MultibodyPlant(0.0)
    with pytest.raises(ScenarioError, match=r"scenario 'typo': robot = 'ur10' is not a model instance .*instances: .*ur5e"):
        add_scenario_models(s, plant, Parser(plant))
    s = load_scenario(text="name: typo\ngripper: rg2\ndirectives:" + ROBOT)
    with pytest.raises(ScenarioError, match=r"gripper = 'rg2'"):
        CollisionModel(s)


def test_missing_model_file_is_a_scenario_error():
    s = load_scenario(text="name: lost\ndirectives:\n- add_model: {name: m, file: package://lfdia_drake_models/nope.urdf}\n")
    with pytest.raises(ScenarioError, match=r"scenario 'lost': directives: .*nope\.urdf"):
        CollisionModel(s)


def test_initial_position_outside_limits():
    s = load_scenario(text="name: far\ninitial_position: [0, 0, 4.0, 0, 0, 0]\ndirectives:" + ROBOT)
    with pytest.raises(ScenarioError, match="outside the joint limits"):
        CollisionModel(s)


def test_dataclass_defaults_are_usable_in_code():
    s = Scenario(name="code", dynamic_objects=[DynamicObject(name="b")], task_space=TaskSpace(upper=[0.2, 0.0, 0.0]))
    assert s.task_space.positions().shape == (3, 3)
    assert s.initial_position[1] == pytest.approx(-np.pi / 2)
    with pytest.raises(InputError):
        CollisionModel(Scenario(name="empty", directives=[]))


def test_one_skill_vocabulary_for_field_scenes():
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.fields.scene import scene_shapes
    from lfdia_drake.mtm.skills import ROLES

    scenario = load_builtin_scenario("pick_place_example")
    with pytest.raises(InputError, match="skill = 'moving': unknown skill"):
        scene_shapes(scenario, skill="moving")
    carried = {r: "ee_carrying" in scene_shapes(scenario, skill=r)[0] for r in ROLES}
    assert carried == {"reach": False, "grasp": False, "move": True, "position": True, "release": False,
                       "reach_final": False, "generic": False}
    # after the release the final reach sees the empty gripper (Section 6.4's skill-dependent scenes)
    assert list(scene_shapes(scenario, skill="reach_final")[0]) == ["ee_gripper"]


def test_example_block_is_one_pose_for_the_station_and_the_field():
    s = load_builtin_scenario("pick_place_example")
    box = next(o for o in s.dynamic_objects if o.name == "block")
    field = next(q for q in s.superquadrics if q.name == "block")
    assert list(field.position) == list(box.position)
    # the superquadric's half sizes are the box's
    assert [field.a, field.b, field.c] == [0.5 * v for v in box.size]
