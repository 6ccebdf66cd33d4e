"""The Chapter 3 validation can fail: the naive loop needs a configuration change, the operator
model sees only the guidance view, and the report's fields match independent checks."""

from __future__ import annotations

import ast
import inspect
import json
import math

import numpy as np
import pytest

from lfdia_drake.common.rotations import to_rigid_transform
from lfdia_drake.experiments import ch3_validation as ch3
from lfdia_drake.guidance import operator_model
from lfdia_drake.guidance.rendered import HeadlessView, RenderedFrame
from lfdia_drake.guidance.voxels import VoxelMap
from lfdia_drake.hap import build_hap_map
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.lift import continuous_lift
from lfdia_drake.robot.scenario import load_builtin_scenario


@pytest.fixture(scope="module")
def post():
    scenario = load_builtin_scenario(ch3.SCENARIO)
    return scenario, CollisionModel(scenario), build_hap_map(scenario)


def _tool_clearance_by_drake(model, q) -> float:
    """Signed distance of the RG6's geometry to non-robot geometry, from a fresh SceneGraph query."""
    ctx = model.diagram.CreateDefaultContext()
    plant_ctx = model.plant.GetMyMutableContextFromRoot(ctx)
    full = model.plant.GetPositions(plant_ctx)
    full[model.arm_position_indices] = q
    model.plant.SetPositions(plant_ctx, full)
    qo = model.plant.get_geometry_query_input_port().Eval(plant_ctx)
    ins = qo.inspector()
    out = math.inf
    for d in qo.ComputeSignedDistancePairwiseClosestPoints(0.05):
        names = (ins.GetName(d.id_A), ins.GetName(d.id_B))
        tool = [n.startswith("rg6::") for n in names]
        robot = [n.startswith(("rg6::", "ur5e::")) for n in names]
        if any(tool) and not all(robot):
            out = min(out, d.distance)
    return min(out, ch3.TOOL_CLEARANCE_RANGE_M)


def _every_branch_track_fails(model, P, Q) -> bool:
    """Follow each start branch continuously (nearest branch, steps <= 0.3 rad): does each collide or jump?"""
    kin = model.kinematics
    tracks = [b for b in kin.ik(to_rigid_transform(P[0], Q[0]), "flange")]
    for q in tracks:
        for p, r in zip(P[1:], Q[1:]):
            branches = kin.ik(to_rigid_transform(p, r), "flange")
            d = (branches - q + np.pi) % (2 * np.pi) - np.pi
            k = int(np.argmin(np.abs(d).max(axis=1)))
            if np.abs(d[k]).max() > 0.3 or model.in_collision(q + d[k]):
                break
            q = q + d[k]
        else:
            return False  # this branch followed the whole path collision-free
    return True


def test_naive_loop_keeps_clearance_but_needs_a_configuration_change(post):
    scenario, model, _ = post
    t, P, Q = ch3.naive_demonstration()
    assert _every_branch_track_fails(model, P, Q)
    assert not continuous_lift(model, P, Q).exists
    # the tool itself keeps >= 1 cm everywhere (any branch puts it at the same pose)
    clear = [_tool_clearance_by_drake(model, model.kinematics.ik(to_rigid_transform(p, q), "flange")[0])
             for p, q in zip(P[::3], Q[::3])]
    assert min(clear) >= 0.01
    # the post is the cause: the same loop in the plain wall scene has a continuous joint path
    wall = CollisionModel(load_builtin_scenario("chapter3_wall"))
    assert not _every_branch_track_fails(wall, P, Q)
    assert continuous_lift(wall, P, Q).exists


class _OnlyLook:
    """A view with one method; any other attribute raises (the operator may use nothing else)."""

    __slots__ = ("_inner", "calls")

    def __init__(self, inner):
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "calls", 0)

    def look(self, p, q):
        object.__setattr__(self, "calls", self.calls + 1)
        frame = self._inner.look(p, q)
        assert isinstance(frame, RenderedFrame)
        return frame

    def __getattribute__(self, name):
        if name not in ("look", "_inner", "calls", "__class__"):
            raise AssertionError(f"the operator read view.{name}")
        return object.__getattribute__(self, name)


def test_operator_model_sees_only_the_rendered_view(post):
    scenario, model, hap_map = post
    view = ch3.voxel_view(hap_map, scenario)
    spy = _OnlyLook(view)
    demo = operator_model.ViewGuidedOperator().demonstrate(spy, ch3.NAIVE_WAYPOINTS)
    assert spy.calls == demo.looks > 5
    # a map with scrambled configurations and branches that renders the same gives the same demonstration
    saved = hap_map.configurations
    try:
        hap_map.configurations = np.random.default_rng(0).uniform(-3, 3, saved.shape)
        same = operator_model.ViewGuidedOperator().demonstrate(ch3.voxel_view(hap_map, scenario), ch3.NAIVE_WAYPOINTS)
    finally:
        hap_map.configurations = saved
    np.testing.assert_array_equal(same.positions, demo.positions)
    np.testing.assert_array_equal(same.quaternions, demo.quaternions)
    # a frame carries what is drawn and nothing else
    assert set(RenderedFrame.__dataclass_fields__) == {"red_centres", "faded", "voxel_size", "alert"}
    # the operator's module imports nothing of the HAP map or the robot
    tree = ast.parse(inspect.getsource(operator_model))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m and (m.startswith("lfdia_drake.hap") or m.startswith("lfdia_drake.robot")) for m in imported)
    # and it steers: every waypoint it holds is a cell the view does not show red for its tilt
    for p, q in zip(demo.positions, demo.quaternions):
        assert not view.look(p + [0, 0, 0.05], q).device_in_red(p)


def test_headless_view_draws_what_the_activation_rule_says():
    """Two poses, one red for tool down only: the frame shows it for down and hides it for the tilt."""
    down, tilt = np.array([0.0, 0.0, -1.0]), np.array([0.0, -math.sqrt(0.5), -math.sqrt(0.5)])
    voxels = VoxelMap.from_poses([[0, 0, 0], [0, 0, 0], [0.1, 0, 0], [0.1, 0, 0]], [down, tilt, down, tilt],
                                 [2, 0, 0, 0], size=0.1)
    view = HeadlessView(voxels)
    f = view.look([0.0, 0.0, 0.05], [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(f.red_centres, [[0, 0, 0]])
    assert f.device_in_red([0.0, 0.0, 0.04]) and not f.device_in_red([0.1, 0.0, 0.0]) and f.alert
    q_tilt = np.array([0.382683432, 0.923879533, 0.0, 0.0])  # forward axis (0, -0.707, -0.707): 45 deg off down
    assert len(view.look([0.0, 0.0, 0.05], q_tilt).red_centres) == 0


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from lfdia_drake.cli import main

    out = tmp_path_factory.mktemp("ch3")
    assert main(["experiment", "ch3-validation", "--out", str(out)]) == 0
    return out, json.loads((out / "report.json").read_text())


def test_report_fields_match_independent_checks(report, post):
    from lfdia_drake.demonstration import read_demonstration

    out, r = report
    scenario, model, hap_map = post
    naive, guided, study = r["naive"], r["guided"], r["user_study"]
    assert naive["max_joint_jump_rad"] > 1.0 or naive["halted"]
    assert not naive["reproducible"] and not naive["lift"]["exists"]
    joints = np.load(out / "joints.npz")
    assert str(joints["schema"]) == "lfdia-ch3-joints/1"
    q = joints["q_naive"]
    assert np.abs(np.diff(q, axis=0)).max() == pytest.approx(naive["max_joint_jump_rad"], abs=1e-12)
    demo = read_demonstration(out / "naive_demonstration.csv")
    P = demo.device.positions
    # the jump is a configuration change, not a deviation: the follower stays on the path
    fk = np.array([model.kinematics.fk(qi).translation() for qi in q[::25]])
    np.testing.assert_allclose(fk, P[:len(q)][::25], atol=1e-6)
    clear = min(_tool_clearance_by_drake(model, qi) for qi in q[::5])
    assert naive["min_tool_clearance_m"] >= 0.01 and clear == pytest.approx(naive["min_tool_clearance_m"], abs=2e-3)
    # DifferentialIK, the second opinion, runs the arm into the scene
    diff = joints["q_naive_diff_ik"]
    assert naive["diff_ik"]["halted"] and model.in_collision(diff[naive["diff_ik"]["halt_sample"]])
    qg = joints["q_guided"]
    assert np.abs(np.diff(qg, axis=0)).max() == pytest.approx(guided["max_joint_jump_rad"], abs=1e-12)
    gd = read_demonstration(out / "guided_demonstration.csv")
    statuses = _voxel_status_brute_force(hap_map, gd.device.positions, gd.device.quaternions)
    assert guided["complement_voxels_crossed"] == len({i for i, s in statuses if s != 0})
    assert int(model.in_collision_batch(qg).sum()) == guided["collisions"]
    # with the map's clearance margin and eps between same-orientation neighbours (issue 19, item 1) the
    # guided demonstration is reproduced faithfully: continuous, collision-free, on the path
    assert guided["reproducible"] and guided["complement_voxels_crossed"] == 0
    assert guided["max_joint_jump_rad"] <= ch3.MAX_JOINT_STEP_RAD and guided["collisions"] == 0
    fk = np.array([model.kinematics.fk(qi).translation() for qi in qg[::25]])
    np.testing.assert_allclose(fk, gd.device.positions[::25], atol=1e-3)
    assert study["success_rate_guided"] > study["success_rate_unguided"]
    attempts = study["attempt_list"]
    assert study["attempts"] == len(attempts) >= 36
    for g, key in ((True, "success_rate_guided"), (False, "success_rate_unguided")):
        assert study[key] == pytest.approx(np.mean([a["success"] for a in attempts if a["guided"] == g]))
    assert study["thesis"]["attempts"] == 36 and study["thesis"]["successful"] == 13
    assert set(r["plots"]) == {"ch3_demonstrations.png", "ch3_joints.png"}


def _voxel_status_brute_force(m, P, Q):
    out = []
    for p, q in zip(P, Q):
        d = np.linalg.norm(m.positions - p, axis=1)
        at = np.flatnonzero(d <= d.min() + 1e-9)
        v = at[np.argmax(np.abs(m.quaternions[at] @ q))]
        out.append((int(v), int(m.status[v])))
    return out


def test_lift_stops_where_no_configuration_reaches(post):
    """A straight tool-down line out past the UR5e's reach: the lift breaks at the first pose without IK."""
    from lfdia_drake.robot.lift import densify

    _, model, _ = post
    P, Q = densify([[0.0, -0.6, 0.4], [0.0, -1.3, 0.4]], [[0, 1, 0, 0]] * 2, step_m=0.01)
    lift = continuous_lift(model, P, Q)
    assert not lift.exists and lift.free_branches[lift.breaks[-1]] == 0
    k = lift.breaks[-1]
    assert len(model.kinematics.ik(to_rigid_transform(P[k], Q[k]), "flange")) == 0
    assert len(model.kinematics.ik(to_rigid_transform(P[k - 1], Q[k - 1]), "flange")) > 0
    short = continuous_lift(model, P[:k // 2], Q[:k // 2])  # the reachable half, in the open above the bench
    assert short.exists and short.breaks == () and short.first_break is None
