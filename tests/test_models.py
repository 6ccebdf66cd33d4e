"""The shipped models: package lookup, UR5e/RG6 parameters, workcell sizes, filters."""

import math

import numpy as np
import pytest
from pydrake.geometry import Box, Role
from pydrake.multibody.parsing import LoadModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from lfdia_drake import models
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.kinematics import ARM_JOINTS
from lfdia_drake.robot.scenario import load_builtin_scenario

DIRECTIVES = sorted(p.relative_to(models.MODELS_DIR) for p in models.MODELS_DIR.rglob("*.dmd.yaml"))


def _parser(plant):
    parser = Parser(plant)
    models.add_package(parser)
    return parser


def test_package_resolves_from_package_xml():
    plant = MultibodyPlant(0.0)
    parser = _parser(plant)
    path = parser.package_map().GetPath(models.PACKAGE_NAME)
    assert models.MODELS_DIR.samefile(path)
    models.add_package(parser)  # idempotent


@pytest.mark.parametrize("directive", DIRECTIVES, ids=str)
def test_every_directive_file_loads(directive):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = _parser(plant)
    ProcessModelDirectives(LoadModelDirectives(str(models.MODELS_DIR / directive)), plant, parser)
    plant.Finalize()
    assert plant.num_model_instances() > 2


@pytest.fixture(scope="module")
def ur5e():
    plant = MultibodyPlant(0.001)
    instance = _parser(plant).AddModels(url="package://lfdia_drake_models/ur5e/ur5e.urdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", instance))
    plant.Finalize()
    return plant, instance


def test_ur5e_joints_limits_and_actuators(ur5e):
    plant, instance = ur5e
    assert plant.num_positions() == 6
    assert plant.num_actuators() == 6
    two_pi = 2 * math.pi
    expected_effort = [150, 150, 150, 28, 28, 28]
    for k, name in enumerate(ARM_JOINTS):
        joint = plant.GetJointByName(name, instance)
        assert joint.position_start() == k  # ARM_JOINTS is the plant's order
        limit = math.pi if name == "elbow_joint" else two_pi
        assert joint.position_lower_limits()[0] == pytest.approx(-limit)
        assert joint.position_upper_limits()[0] == pytest.approx(limit)
        assert joint.velocity_upper_limits()[0] == pytest.approx(math.pi)  # 180 deg/s
    for k, a in enumerate(plant.GetJointActuatorIndices(instance)):
        actuator = plant.get_joint_actuator(a)
        assert actuator.joint().name() == ARM_JOINTS[k]
        assert actuator.has_controller()
        assert actuator.effort_limit() == pytest.approx(expected_effort[k])
        assert actuator.default_gear_ratio() == pytest.approx(101.0)


def test_ur5e_masses_match_published_parameters(ur5e):
    plant, instance = ur5e
    ctx = plant.CreateDefaultContext()
    masses = {"shoulder_link": 3.761, "upper_arm_link": 8.058, "forearm_link": 2.846,
              "wrist_1_link": 1.37, "wrist_2_link": 1.3, "wrist_3_link": 0.365}
    for body, m in masses.items():
        assert plant.GetBodyByName(body, instance).get_mass(ctx) == pytest.approx(m)


@pytest.fixture(scope="module")
def cell():
    return CollisionModel(load_builtin_scenario("lfdia_validation"))


def _geometry(cell, scoped_name):
    inspector = cell.scene_graph.model_inspector()
    for gid in inspector.GetAllGeometryIds(Role.kProximity):
        if inspector.GetName(gid) == scoped_name:
            return gid, inspector
    raise AssertionError(f"no geometry {scoped_name}")


def _world_pose(cell, gid, inspector):
    plant = cell.plant
    ctx = plant.CreateDefaultContext()
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
    return plant.EvalBodyPoseInWorld(ctx, body) @ inspector.GetPoseInFrame(gid)


def test_wall_has_table_b5_extent(cell):
    gid, ins = _geometry(cell, "wall::wall_collision")
    shape = ins.GetShape(gid)
    assert isinstance(shape, Box)
    np.testing.assert_allclose(shape.size(), [0.6, 0.06, 0.167])
    X = _world_pose(cell, gid, ins)
    # Table B.5: centre [0, -0.35, 0.087], half-extents (0.3, 0.03, 0.08); top at 0.167
    np.testing.assert_allclose(X.translation()[:2], [0.0, -0.35], atol=1e-12)
    assert X.translation()[2] + 0.167 / 2 == pytest.approx(0.087 + 0.08)


def test_dice_and_jig_recess_sizes(cell):
    gid, ins = _geometry(cell, "dice::dice_collision")
    np.testing.assert_allclose(ins.GetShape(gid).size(), [0.08, 0.08, 0.08])
    X_dice = _world_pose(cell, gid, ins)
    assert X_dice.translation()[2] == pytest.approx(0.04)  # resting on the bench
    # recess: inner faces of the four rims 0.09 apart, rim top 0.01 above the floor
    inner = []
    for rim, axis in (("px", 0), ("nx", 0), ("py", 1), ("ny", 1)):
        gid, ins = _geometry(cell, f"jig::rim_{rim}_collision")
        X = _world_pose(cell, gid, ins)
        half = ins.GetShape(gid).size()[axis] / 2
        centre = X.translation()[axis] - (-0.25 if axis == 0 else -0.6)
        inner.append(abs(centre) - half)
        top = X.translation()[2] + ins.GetShape(gid).size()[2] / 2
        assert top == pytest.approx(0.02)
    np.testing.assert_allclose(inner, 0.045)
    recess = cell.plant.GetFrameByName("recess", cell.plant.GetModelInstanceByName("jig"))
    p = recess.CalcPoseInWorld(cell.plant.CreateDefaultContext()).translation()
    np.testing.assert_allclose(p, [-0.25, -0.6, 0.01], atol=1e-12)


def test_gripper_opening_range_and_tcp(cell):
    plant, g = cell.plant, cell.instances.gripper
    assert plant.num_actuators(g) == 2
    np.testing.assert_allclose(plant.GetPositionLowerLimits()[-2:], [0.0, 0.0])
    np.testing.assert_allclose(plant.GetPositionUpperLimits()[-2:], [0.08, 0.08])  # opening 0..0.16 m
    X_FT = cell.kinematics.tool_transform("tcp")
    np.testing.assert_allclose(X_FT.rotation().matrix(), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(X_FT.translation(), [0.0, 0.0, 0.23], atol=1e-12)
    np.testing.assert_allclose(cell.kinematics.tool_transform("workpiece").translation(), [0, 0, 0.27])
    # fingers open along the flange x axis, each by half the opening
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, g, [0.05, 0.05])
    flange = plant.GetFrameByName("tool0", cell.instances.robot)
    for name, sign in (("rg6_left_finger", 1.0), ("rg6_right_finger", -1.0)):
        finger = plant.GetBodyByName(name, g).body_frame()
        p = plant.CalcRelativeTransform(ctx, flange, finger).translation()
        np.testing.assert_allclose(p, [sign * 0.05, 0.0, 0.16], atol=1e-12)


def _filtered(cell, a, b):
    ins = cell.scene_graph.model_inspector()
    ga, _ = _geometry(cell, a)
    gb, _ = _geometry(cell, b)
    return ins.CollisionFiltered(ga, gb)


def test_collision_filter_groups(cell):
    # always touching: shoulder group, wrist group, forearm-wrist 2, tool mount
    assert _filtered(cell, "ur5e::base_link_collision", "ur5e::upper_arm_tube_collision")
    assert _filtered(cell, "ur5e::wrist_1_j5_collision", "ur5e::wrist_3_flange_collision")
    assert _filtered(cell, "ur5e::forearm_j4_collision", "ur5e::wrist_2_stem_collision")
    assert _filtered(cell, "ur5e::wrist_2_j6_collision", "rg6::rg6_changer_collision")
    # real collisions stay checked
    assert not _filtered(cell, "ur5e::forearm_tube_collision", "ur5e::wrist_3_flange_collision")
    assert not _filtered(cell, "ur5e::forearm_j4_collision", "rg6::rg6_housing_collision")
    assert not _filtered(cell, "ur5e::base_link_collision", "rg6::rg6_left_finger_collision")
    assert not _filtered(cell, "rg6::rg6_left_finger_collision", "wall::wall_collision")


def test_no_unfiltered_self_pair_is_always_close(cell):
    """Every unfiltered robot-robot pair is more than 4 cm apart somewhere (clearance constraints stay feasible)."""
    rng = np.random.default_rng(7)
    Q = rng.uniform(cell.kinematics.lower, cell.kinematics.upper, size=(300, 6))
    counts = {}
    for q in Q:
        for a, b, _ in cell.closest_pairs(q, max_distance=0.04, include_self=True):
            if a.startswith(("ur5e::", "rg6::")) and b.startswith(("ur5e::", "rg6::")):
                counts[(a, b)] = counts.get((a, b), 0) + 1
    always = [pair for pair, n in counts.items() if n == len(Q)]
    assert not always
