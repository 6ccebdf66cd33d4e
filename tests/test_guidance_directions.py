"""Several nominal directions (issue 23 item 2): scenario task_spaces, the multi-direction map,
direction hysteresis, closed-form branch ids, the branch rule and the tracked configuration changes."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfdia_drake.common.errors import ScenarioError, SchemaError
from lfdia_drake.common.rotations import to_rigid_transform
from lfdia_drake.guidance.directions import BranchTracker, DirectionSelector, branch_status
from lfdia_drake.hap.map import COLLISION, CONFIGURATION_CHANGE, REPRODUCIBLE, UNREACHABLE
from lfdia_drake.robot.kinematics import closed_form_ik, configuration_branch, dh_forward_kinematics
from lfdia_drake.robot.scenario import load_builtin_scenario, load_scenario, nominal_direction, task_spaces_of

#: The wall scene's point the scripted rotations turn about (m, W), tool flange.
POINT = np.array([0.05, -0.55, 0.35])


def about_x(theta: float) -> np.ndarray:
    """Tool orientation (w, x, y, z) turned by theta (rad) about W x from pointing down."""
    x, y, z, w = Rotation.from_euler("x", theta + math.pi).as_quat()
    return np.array([w, x, y, z])


# -- scenario ---------------------------------------------------------------------------
TWO = """
name: two
directives: []
task_spaces:
- {name: down, lower: [0, 0, 0], upper: [0.1, 0, 0], step: 0.1, orientations: [[0, 1, 0, 0]]}
- {name: side, lower: [0, 0, 0], upper: [0.1, 0, 0], step: 0.1, orientations: [[0.7071, 0.7071, 0, 0]]%s}
"""


def test_task_spaces_load_with_their_directions():
    s = load_scenario(text=TWO % ", direction: [0, -2, 0]")
    spaces = task_spaces_of(s)
    assert [t.name for t in spaces] == ["down", "side"] and s.task_space is None
    np.testing.assert_allclose(nominal_direction(spaces[0]), [0, 0, -1], atol=1e-12)  # z axis of (0, 1, 0, 0)
    np.testing.assert_allclose(nominal_direction(spaces[1]), [0, -1, 0], atol=1e-12)  # given, normalised
    one = load_builtin_scenario("chapter3_wall")
    assert task_spaces_of(one) == [one.task_space]


@pytest.mark.parametrize("text, field", [
    (TWO.replace("name: side", "name: down") % "", "task_spaces[1] ('down').name"),
    (TWO.replace("step: 0.1, orientations: [[0.7071", "step: 0.05, orientations: [[0.7071") % "", ".step"),
    (TWO % ", direction: [0, 0, 0]", ".direction"),
    (TWO % "" + "task_space: {lower: [0, 0, 0], upper: [0, 0, 0]}\n", "task_spaces"),
])
def test_bad_task_spaces_are_refused_naming_the_field(text, field):
    with pytest.raises(ScenarioError, match=field.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
                       .replace("]", r"\]")):
        load_scenario(text=text)


# -- branch ids -------------------------------------------------------------------------------
def test_the_eight_closed_form_branches_have_eight_ids():
    rng = np.random.default_rng(7)
    full = 0
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, 6)
        Q = closed_form_ik(dh_forward_kinematics(q))
        ids = configuration_branch(Q)
        assert configuration_branch(q) in ids  # the configuration's own branch is among them
        if len(Q) == 8:
            full += 1
            assert sorted(ids.tolist()) == list(range(8))
            # the closed form's structure: q1 depends on the shoulder choice only, q5 on shoulder and wrist
            shoulder, wrist = ids // 4, ids % 2
            for b in (0, 1):
                assert np.ptp(Q[shoulder == b, 0]) < 1e-9
                for w in (0, 1):
                    assert np.ptp(Q[(shoulder == b) & (wrist == w), 4]) < 1e-9
            assert abs(Q[shoulder == 0, 0][0] - Q[shoulder == 1, 0][0]) > 1e-6
    assert full > 50
    assert configuration_branch(np.full(6, np.nan)) == -1


# -- hysteresis ----------------------------------------------------------------------------------
def _axis(deg_from_down_towards_minus_y: float) -> np.ndarray:
    a = math.radians(deg_from_down_towards_minus_y)
    return np.array([0.0, -math.sin(a), -math.cos(a)])


def test_direction_hysteresis_does_not_flicker_between_two():
    sel = DirectionSelector([[0, 0, -1], [0, -1, 0]], hysteresis_rad=math.radians(10))
    assert sel.choose(_axis(40)) == 0  # nearest at the start
    # dithering about the bisector (45 deg) by +-4 deg: angles differ by at most 8 deg < 10 deg
    seen = [sel.choose(_axis(45 + 4 * (-1) ** k)) for k in range(50)]
    assert set(seen) == {0}
    assert sel.choose(_axis(49.0)) == 0  # 41 vs 49 deg: 8 deg nearer, not enough
    assert sel.choose(_axis(51.0)) == 1  # 39 vs 51 deg: 12 deg nearer
    seen = [sel.choose(_axis(45 + 4 * (-1) ** k)) for k in range(50)]
    assert set(seen) == {1}  # and it stays there
    assert sel.choose(_axis(41.0)) == 1 and sel.choose(_axis(39.0)) == 0  # 8 deg nearer: stays; 12: back
    sel0 = DirectionSelector([[0, 0, -1], [0, -1, 0]], hysteresis_rad=0.0)
    assert [sel0.choose(_axis(45 + 4 * (-1) ** k)) for k in range(4)] == [1, 0, 1, 0]  # without: flicker


# -- the branch rule on hand-made tables ------------------------------------------------------------
def test_branch_status_on_hand_made_poses():
    ids = np.full((5, 8), -1)
    free = np.zeros((5, 8), dtype=bool)
    n_ik = np.array([8, 8, 2, 8, 0])
    ids[[0, 1, 3]] = np.arange(8)
    ids[2, :2] = [3, 6]
    free[0] = True                        # every branch free
    free[1, [0, 1]] = True                # only branches 0 and 1
    free[2, 1] = True                     # branch id 6 (second stored) free
    # pose 3: every branch in contact; pose 4: no IK
    np.testing.assert_array_equal(branch_status(free, ids, n_ik, 6),
                                  [REPRODUCIBLE, CONFIGURATION_CHANGE, REPRODUCIBLE, COLLISION, UNREACHABLE])
    np.testing.assert_array_equal(branch_status(free, ids, n_ik, 1),
                                  [REPRODUCIBLE, REPRODUCIBLE, CONFIGURATION_CHANGE, COLLISION, UNREACHABLE])


# -- the tracked configuration: a known branch change of the closed form ------------------------------
@pytest.fixture(scope="module")
def kinematics():
    from lfdia_drake.robot.collision import CollisionModel

    return CollisionModel(load_builtin_scenario("chapter3_wall")).kinematics


def _q4_unwrapped(kin, thetas, q0):
    """Branch 6's wrist_1 angle along the rotation, unwrapped from q0's value (no joint limit applied)."""
    out = [q0[3]]
    for th in thetas[1:]:
        Q = kin.ik(to_rigid_transform(POINT, about_x(th)).GetAsMatrix4(), "flange")
        q4 = Q[configuration_branch(Q) == 6][0, 3]
        out.append(out[-1] + (q4 - out[-1] + math.pi) % (2 * math.pi) - math.pi)
    return np.array(out)


@pytest.mark.parametrize("way", [-1, +1])
def test_rotating_about_a_point_one_way_needs_a_configuration_change_the_other_not(kinematics, way):
    """Start tool down on branch 6 (the down R*'s) over the wall scene and turn the tool a full turn
    about W x. Turning towards -y winds wrist_1 down: the branch's continuous q4 passes -2 pi (its
    limit) and the robot must change configuration there; turning the other way it stays inside."""
    kin = kinematics
    thetas = way * np.radians(np.arange(0, 361, 4))
    Q0 = kin.ik(to_rigid_transform(POINT, about_x(0.0)).GetAsMatrix4(), "flange")
    q0 = Q0[configuration_branch(Q0) == 6][0]
    q4 = _q4_unwrapped(kin, thetas, q0)
    past = np.flatnonzero((q4 < kin.lower[3]) | (q4 > kin.upper[3]))
    tracker = BranchTracker(kin.ik, kin.lower, kin.upper, frame="flange", jump_rad=1.0)
    tracker.reset(q0)
    steps = [tracker.update(to_rigid_transform(POINT, about_x(th)).GetAsMatrix4()) for th in thetas]
    changes = [k for k, s in enumerate(steps) if s.configuration_change]
    assert all(s.reachable for s in steps)
    if way < 0:
        assert len(past), "the scripted turn should take wrist_1 past its limit"
        assert changes and changes[0] == past[0]  # at the first sample the branch cannot continue
        assert steps[changes[0]].branch != 6
        assert steps[changes[0] - 1].branch == 6 and steps[changes[0]].jump_rad > 1.0
    else:
        assert not len(past) and changes == []
        assert {s.branch for s in steps} == {6}
        assert max(s.jump_rad for s in steps) < 0.3  # smooth all the way


# -- the multi-direction map ------------------------------------------------------------------------
SMALL = """
name: small_two
directives:
- add_directives: {file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml}
- add_directives: {file: package://lfdia_drake_models/scenes/workbench_wall.dmd.yaml}
task_spaces:
- name: down
  lower: [-0.05, -0.65, 0.25]
  upper: [0.15, -0.45, 0.35]
  step: 0.1
  orientations: [[0, 1, 0, 0]]
- name: horizontal
  direction: [0, -1, 0]
  lower: [-0.05, -0.65, 0.25]
  upper: [0.15, -0.45, 0.35]
  step: 0.1
  orientations: [[0.707106781, 0.707106781, 0, 0]]
"""


@pytest.fixture(scope="module")
def small_map():
    from lfdia_drake.hap.directions import build_direction_maps

    scenario = load_scenario(text=SMALL)
    return scenario, build_direction_maps(scenario)


def test_one_r_star_per_direction_equal_to_the_one_direction_maps(small_map, tmp_path):
    from lfdia_drake.hap import build_hap_map
    from lfdia_drake.hap.directions import MultiDirectionMap, load_map_file
    from lfdia_drake.hap.task_space import task_space_from

    scenario, multi = small_map
    assert multi.names == ["down", "horizontal"] and len(multi) == 2 * 18
    np.testing.assert_allclose(multi.directions, [[0, 0, -1], [0, -1, 0]], atol=1e-9)
    for k, ts in enumerate(scenario.task_spaces):
        alone = build_hap_map(scenario, task_space=task_space_from(ts))
        np.testing.assert_array_equal(multi.status[multi.direction_poses(k)], alone.status)
        assert (multi.direction_of_pose[multi.direction_poses(k)] == k).all()
    # branch ids of the stored branches name each stored configuration's own branch
    has = multi.branch_ids >= 0
    assert np.array_equal(has, np.isfinite(multi.branches[..., 0]))
    path = tmp_path / "two.npz"
    multi.save(path)
    back = load_map_file(path, scenario=scenario)
    assert isinstance(back, MultiDirectionMap) and back.names == multi.names
    np.testing.assert_array_equal(back.status, multi.status)
    np.testing.assert_array_equal(back.branch_ids, multi.branch_ids)
    from lfdia_drake.hap import HapMap

    with pytest.raises(SchemaError, match="multi-direction map"):
        HapMap.load(path, scenario=scenario)
    other = load_scenario(text=SMALL.replace("name: horizontal", "name: sideways"))
    with pytest.raises(ScenarioError, match="sideways"):
        load_map_file(path, scenario=other)


def test_a_one_direction_map_file_still_loads_as_before(tmp_path):
    from lfdia_drake.hap import HapMap, build_hap_map
    from lfdia_drake.hap.directions import load_map_file

    text = SMALL.split("task_spaces:")[0] + (
        "task_space: {lower: [-0.05, -0.65, 0.35], upper: [0.05, -0.55, 0.35], step: 0.1, "
        "orientations: [[0, 1, 0, 0]]}\n")
    scenario = load_scenario(text=text)
    m = build_hap_map(scenario)
    m.save(tmp_path / "one.npz")
    back = load_map_file(tmp_path / "one.npz", scenario=scenario)
    assert isinstance(back, HapMap)
    np.testing.assert_array_equal(back.status, m.status)


def test_lfdia_hap_and_hap_report_on_a_two_direction_scenario(tmp_path, capsys, small_map):
    import json

    from lfdia_drake.cli import main
    from lfdia_drake.hap.directions import load_map_file

    scenario, multi = small_map
    yaml_path = tmp_path / "small_two.yaml"
    yaml_path.write_text(SMALL)
    out = tmp_path / "two.npz"
    assert main(["hap", "--scenario", str(yaml_path), "--out", str(out), "--workers", "1"]) == 0
    assert "direction 'horizontal'" in capsys.readouterr().out
    assert main(["hap-report", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["schema"]["name"] == "lfdia-hap-directions-report"
    assert [d["name"] for d in report["directions"]] == ["down", "horizontal"]
    back = load_map_file(out, scenario=load_scenario(yaml_path))
    for k, d in enumerate(report["directions"]):
        status = back.status[back.direction_poses(k)]
        assert d["report"]["poses"] == len(status) == 18
        assert d["report"]["r_star_size"] == int(np.count_nonzero(status == REPRODUCIBLE))
    np.testing.assert_array_equal(back.status, multi.status)  # the same build as in this process
    one = tmp_path / "one.yaml"
    one.write_text(SMALL.split("task_spaces:")[0] + (
        "task_space: {lower: [-0.05, -0.65, 0.35], upper: [0.05, -0.55, 0.35], step: 0.1, "
        "orientations: [[0, 1, 0, 0]]}\n"))
    assert main(["gui", "--scenario", str(one), "--map", str(out), "--duration", "0", "--host", "127.0.0.124"]) == 2
    assert "a map of 2 task spaces (down, horizontal)" in capsys.readouterr().err


# -- DirectionalGuidance on a real map and on a hand-made one -------------------------------------------
def test_guidance_starts_on_r_stars_branch_and_draws_the_branch_rule(small_map, kinematics):
    from lfdia_drake.guidance.directions import DirectionalGuidance

    _, multi = small_map
    g = DirectionalGuidance(multi, kinematics.ik, kinematics.lower, kinematics.upper)
    p = np.array([0.05, -0.55, 0.35])  # a grid point of both task spaces
    f = g.update(p, about_x(0.0))
    assert f.name == "down" and not f.track.configuration_change
    i = int(np.flatnonzero(np.all(np.abs(multi.positions - p) < 1e-9, axis=1) & (multi.direction_of_pose == 0))[0])
    assert multi.in_r_star[i]
    assert f.track.branch == multi.branch_ids[i, multi.r_star_branch[i]]  # R*'s branch at the device's pose
    np.testing.assert_allclose(f.track.q, multi.branches[i, multi.r_star_branch[i]], atol=1e-6)
    s = multi.direction_poses(0)
    expected = branch_status(multi.free[s], multi.branch_ids[s], multi.n_ik[s], f.track.branch)
    np.testing.assert_array_equal(f.status[s], expected)
    assert np.all(f.status[multi.direction_poses(1)] == REPRODUCIBLE)  # the other direction draws nothing
    f = g.update(p, about_x(-math.pi / 2))  # pointing along -y: horizontal
    assert f.name == "horizontal" and np.all(f.status[s] == REPRODUCIBLE)


def test_a_branch_the_scene_blocks_at_the_devices_voxel_forces_a_warned_change(kinematics):
    """Hand-made: in the down direction the start branch 6 is blocked (scene) at x = 0.15 m and free
    elsewhere. Moving the device, tool down, from x = -0.05 to 0.15 m along the grid: the tracker must
    leave branch 6 on entering that voxel, with a configuration change (another branch is > eps away)."""
    from lfdia_drake.guidance.directions import DirectionalGuidance

    from .gui_fixtures import HandDirectionMap

    scenario = load_builtin_scenario("chapter3_wall_directions")

    def free_of(k, P, Z, ids):
        free = ids >= 0
        if k == 0:
            free &= ~((np.abs(P[:, 0] - 0.15) < 1e-6)[:, None] & (ids == 6))
        return free

    hand = HandDirectionMap(scenario, kinematics, free_of, r_star_branch_id=6)
    g = DirectionalGuidance(hand, kinematics.ik, kinematics.lower, kinematics.upper, jump_rad=1.0)
    xs = np.arange(-0.05, 0.1501, 0.02)  # -0.05 ... 0.09, then 0.11 in the voxel of x = 0.15 (0.10 to 0.20)
    frames = [g.update(np.array([x, -0.55, 0.35]), about_x(0.0)) for x in xs]
    enter = int(np.argmax(xs > 0.10))
    assert [f.track.branch for f in frames[:enter]] == [6] * enter
    assert not any(f.track.configuration_change for f in frames[:enter])
    last = frames[enter]
    assert last.track.branch != 6 and last.track.configuration_change and "configuration change" in last.warning
    assert not any(f.track.configuration_change for f in frames[enter + 1:])  # and it stays on the new one
    # independent: every other branch of that pose is more than eps from branch 6's configuration there
    # (differences wrapped to (-pi, pi]: never larger than the true joint motion)
    X = to_rigid_transform([xs[enter], -0.55, 0.35], about_x(0.0)).GetAsMatrix4()
    Q = kinematics.ik(X, "flange")
    ids = configuration_branch(Q)
    q6 = Q[ids == 6][0]
    d = np.abs((Q[ids != 6] - q6 + math.pi) % (2 * math.pi) - math.pi).max(axis=1)
    assert d.min() > 1.0
    assert g.changes == 1


def test_a_dynamic_object_updates_every_direction_as_its_own_map_would():
    from lfdia_drake.hap import build_hap_map
    from lfdia_drake.hap.directions import build_direction_maps
    from lfdia_drake.hap.task_space import task_space_from
    from lfdia_drake.robot.scenario import DynamicObject

    scenario = load_scenario(text=SMALL)
    multi = build_direction_maps(scenario)
    box = DynamicObject(name="box", shape="box", size=[0.15, 0.15, 0.1], position=[0.05, -0.55, 0.12])
    changed = multi.set_dynamic_object(box)
    assert len(changed)
    for k, ts in enumerate(scenario.task_spaces):
        alone = build_hap_map(scenario, task_space=task_space_from(ts))
        alone.set_dynamic_object(box)
        s = multi.direction_poses(k)
        np.testing.assert_array_equal(multi.status[s], alone.status)
        assert not np.any(multi.free[s] & ~alone.free)  # the box blocks branches; it frees none
    multi.remove_dynamic_object("box")
    assert multi.dynamic_objects == []


def test_an_edited_multi_direction_file_is_refused_by_name(small_map, tmp_path):
    import json

    from lfdia_drake.hap.directions import load_map_file

    scenario, multi = small_map
    path = tmp_path / "two.npz"
    multi.save(path)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    edited = dict(arrays)
    edited["d1/status"] = (arrays["d1/status"] + 1) % 4
    np.savez(tmp_path / "status.npz", **edited)
    with pytest.raises(SchemaError, match="'status' is not the one saved"):
        load_map_file(tmp_path / "status.npz", scenario=scenario)
    meta = json.loads(str(arrays["meta"]))
    meta["directions"][1] = [0.0, 1.0, 0.0]
    edited = dict(arrays, meta=np.array(json.dumps(meta)))
    np.savez(tmp_path / "meta.npz", **edited)
    with pytest.raises(SchemaError, match="'meta' is not the one saved"):
        load_map_file(tmp_path / "meta.npz", scenario=scenario)
