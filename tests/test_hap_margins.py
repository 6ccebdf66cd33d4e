"""HAP clearance margin and the eps bound between neighbouring poses (issue 19, thesis Section 3.3)."""

import dataclasses
import json

import numpy as np
import pytest

from lfdia_drake.cli import main
from lfdia_drake.common.errors import InputError, SchemaError
from lfdia_drake.hap import COLLISION, REPRODUCIBLE, HapMap, HapParameters, HapTaskSpace, build_hap_map
from lfdia_drake.robot.scenario import HapSettings
from tests.hap_fixtures import DOWN, wall_map, wall_scenario

#: flange heights (m) at x 0.4, y -0.45, tool down: at 0.25 m the RG6 fingertips rest on the bench top
HEIGHTS = (0.25, 0.252, 0.26, 0.30, 0.35, 0.40)


def _column():
    p = np.array([[x, -0.45, z] for x in (0.4, 0.5) for z in HEIGHTS])
    return HapTaskSpace(positions=p, quaternions=np.tile(DOWN, (len(p), 1)), frame="flange")


def _drake_clearance(configurations):
    """Robot-scene signed distance (m) at each configuration, straight from a fresh Drake diagram."""
    from pydrake.planning import RobotDiagramBuilder

    from lfdia_drake.robot.kinematics import ARM_JOINTS
    from lfdia_drake.robot.scenario import add_scenario_models, set_default_state

    scenario = wall_scenario()
    builder = RobotDiagramBuilder(time_step=0.0)
    instances = add_scenario_models(scenario, builder.plant(), builder.parser())
    builder.plant().Finalize()
    set_default_state(scenario, builder.plant(), instances)
    diagram = builder.Build()
    plant = diagram.plant()
    ctx = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    robot_bodies = {int(b) for b in plant.GetBodyIndices(instances.robot) + plant.GetBodyIndices(instances.gripper)}
    q_full = plant.GetPositions(plant_ctx).copy()
    arm = [plant.GetJointByName(n, instances.robot).position_start() for n in ARM_JOINTS]
    out = []
    for q in configurations:
        q_full[arm] = q
        plant.SetPositions(plant_ctx, q_full)
        query = plant.get_geometry_query_input_port().Eval(plant_ctx)
        inspector = query.inspector()

        def on_robot(g):
            return int(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()) in robot_bodies

        d = [p.distance for p in query.ComputeSignedDistancePairwiseClosestPoints(0.5)
             if on_robot(p.id_A) != on_robot(p.id_B)]
        out.append(min(d))
    return np.array(out)


@pytest.fixture(scope="module")
def column():
    return build_hap_map(wall_scenario(), task_space=_column())


def test_poses_within_the_margin_are_collision_not_r_star(column):
    m = column
    assert m.parameters.clearance_margin_m == 0.005  # the default
    at = {z: [i for i in range(len(m)) if abs(m.positions[i, 2] - z) < 1e-9] for z in HEIGHTS}
    # Drake's own signed distance, on a diagram built in this test: 0 at 0.25 m, 2 mm at 0.252 m, 10 mm at 0.26 m
    for z, expected in ((0.25, 0.0), (0.252, 0.002), (0.26, 0.01)):
        i = at[z][0]
        ok = ~np.isnan(m.branches[i, :, 0])
        d = _drake_clearance(m.branches[i, ok])
        assert np.max(d) == pytest.approx(expected, abs=1e-6)  # no branch is farther from the scene
        # the map's stored clearance of the contact-free branches equals Drake's
        stored = m.branch_clearance[i, ok]
        finite = np.isfinite(stored)
        np.testing.assert_allclose(stored[finite], d[finite], atol=1e-9)
    for z in (0.25, 0.252):  # touching, and 2 mm < 5 mm: collision, not in R*
        assert all(m.status[i] == COLLISION and not m.in_r_star[i] for i in at[z])
    for z in HEIGHTS[2:]:
        assert all(m.status[i] == REPRODUCIBLE for i in at[z])
    assert m.min_clearance_m == pytest.approx(0.01, abs=1e-6)
    stored, d = m.clearance[m.in_r_star], _drake_clearance(m.configurations[m.in_r_star])
    np.testing.assert_allclose(stored[np.isfinite(stored)], d[np.isfinite(stored)], atol=1e-9)
    assert np.all(d[~np.isfinite(stored)] >= 0.05 - 1e-9)  # beyond the stored horizon


def test_without_the_margin_the_2_mm_pose_is_in_r_star():
    """The margin is what takes the 2 mm pose out (with margin 0 it is reproducible)."""
    m = build_hap_map(wall_scenario(), task_space=_column(), parameters=HapParameters(clearance_margin_m=0.0))
    i = int(np.flatnonzero(np.isclose(m.positions[:, 2], 0.252))[0])
    assert m.status[i] == REPRODUCIBLE
    assert m.min_clearance_m < 0.005


def _brute_force_jumps(positions, quaternions, configurations, members, radius):
    """Max L-inf joint jump per orientation over R* pairs within the radius, by a double loop."""
    idx = np.flatnonzero(members)
    per = {}
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            i, j = idx[a], idx[b]
            if abs(float(quaternions[i] @ quaternions[j])) < 1 - 1e-9:
                continue
            if np.linalg.norm(positions[i] - positions[j]) > radius + 1e-9:
                continue
            key = tuple(np.round(quaternions[i], 6))
            per[key] = max(per.get(key, 0.0), float(np.max(np.abs(configurations[i] - configurations[j]))))
    return per


def test_report_jumps_and_clearance_are_measured_on_the_stored_map(tmp_path, capsys):
    m = wall_map()
    path = tmp_path / "wall.npz"
    m.save(path)
    assert main(["hap-report", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    with np.load(path, allow_pickle=False) as z:  # recompute from the file's arrays only
        members = z["status"] == REPRODUCIBLE
        conf, pos, quat = z["configurations"], z["positions"], z["quaternions"]
        clearance = z["clearance"]
    per = _brute_force_jumps(pos, quat, conf, members, m.parameters.ball_radius_m)
    assert len(per) == 5 and len(report["neighbour_jumps"]["per_orientation"]) == 5
    assert report["max_neighbour_jump_rad"] == pytest.approx(max(per.values()), abs=1e-12)
    for row in report["neighbour_jumps"]["per_orientation"]:
        assert row["max_neighbour_jump_rad"] == pytest.approx(per[tuple(np.round(row["orientation_wxyz"], 6))],
                                                              abs=1e-12)
    assert report["min_clearance_m"] == pytest.approx(float(np.min(clearance[members])), abs=0)
    assert report["min_clearance_m"] >= report["clearance_margin_m"] == 0.005
    # and the stored clearance is Drake's for a sample of R* (the smallest and every 50th)
    idx = np.flatnonzero(members)
    sample = np.r_[idx[np.argmin(clearance[idx])], idx[::50]]
    d = _drake_clearance(conf[sample])
    stored = clearance[sample]
    np.testing.assert_allclose(stored[np.isfinite(stored)], d[np.isfinite(stored)], atol=1e-9)
    assert np.all(d[~np.isfinite(stored)] >= 0.05)


def test_with_enforcement_no_same_orientation_pair_exceeds_eps_and_without_some_do():
    m = wall_map()
    eps = m.parameters.eps_rad
    assert m.parameters.eps_scope == "same_orientation"  # the default
    per = _brute_force_jumps(m.positions, m.quaternions, m.configurations, m.in_r_star, m.parameters.ball_radius_m)
    assert max(per.values()) <= eps + 1e-12
    tree = build_hap_map(wall_scenario(), parameters=HapParameters(eps_scope="tree"))
    per_tree = _brute_force_jumps(tree.positions, tree.quaternions, tree.configurations, tree.in_r_star,
                                  tree.parameters.ball_radius_m)
    assert max(per_tree.values()) > eps  # the check above can fail: the reference's tree-only bound
    # the tree edges are within eps either way
    for hm in (m, tree):
        e = hm.tree_edges()
        assert np.max(np.abs(hm.configurations[e[:, 0]] - hm.configurations[e[:, 1]])) <= eps + 1e-12


@pytest.mark.parametrize("version", [1, 2])
def test_older_maps_are_refused_with_a_rebuild_hint(tmp_path, version):
    path = tmp_path / "old.npz"
    np.savez(path, meta=np.array(json.dumps({"schema": {"name": "lfdia-hap-map", "version": version},
                                             "scenario": "chapter3_wall"})))
    with pytest.raises(SchemaError, match=f"version {version} is not supported.*predates the clearance margins"
                                          ".*lfdia hap --scenario chapter3_wall"):
        HapMap.load(path, scenario=wall_scenario())


@pytest.mark.parametrize("field, value", [("clearance_margin_m", -0.001), ("clearance_margin_m", 0.2),
                                          ("eps_scope", "everything")])
def test_bad_margin_or_scope_names_the_field(field, value):
    with pytest.raises(InputError, match=field):
        HapParameters(**{field: value})


def test_scenario_hap_entry_sets_the_margin():
    from lfdia_drake.hap.builder import parameters_of

    s = dataclasses.replace(wall_scenario(), hap=HapSettings(clearance_margin_m=0.01, eps_scope="tree"))
    p = parameters_of(s)
    assert p.clearance_margin_m == 0.01 and p.eps_scope == "tree"
