"""The voxel activation rule of thesis Section 3.4 on hand-made maps."""

import numpy as np
import pytest

from lfdia_drake.common.errors import InputError
from lfdia_drake.guidance.voxels import REASONS, VoxelMap, VoxelRule, activate, box_distance, forward_axis

S45 = np.sqrt(0.5)
DOWN = np.array([0.0, 0.0, -1.0])
TILT = np.array([S45, 0.0, -S45])  # 45 deg towards +x


def small_map():
    """Six voxels (x in 0, 0.1, 0.2; z in 0, 0.1), two orientations each."""
    centres = [(0.0, 0, 0), (0.1, 0, 0), (0.2, 0, 0), (0.0, 0, 0.1), (0.1, 0, 0.1), (0.2, 0, 0.1)]
    status_down = [0, 2, 3, 1, 0, 0]
    status_tilt = [1, 0, 3, 0, 0, 2]
    positions = np.array(centres * 2, float)
    axes = np.array([DOWN] * 6 + [TILT] * 6)
    status = np.array(status_down + status_tilt)
    return VoxelMap.from_poses(positions, axes, status, size=0.1)


def centres_of(vm, idx):
    return {tuple(np.round(vm.centres[i], 6)) for i in idx}


def test_orientation_threshold_selects_the_poses_of_the_device_orientation():
    vm = small_map()
    rule = VoxelRule(similarity=0.9, fade_distance_m=1.0, alert_distance_m=0.0)
    down = activate(vm, [0.1, 0.0, 0.1], DOWN, rule)
    assert centres_of(vm, down.active) == {(0.1, 0, 0), (0.2, 0, 0), (0.0, 0, 0.1)}
    tilt = activate(vm, [0.1, 0.0, 0.1], TILT, rule)
    assert centres_of(vm, tilt.active) == {(0.0, 0, 0), (0.2, 0, 0), (0.2, 0, 0.1)}
    # cos 45 deg = 0.707 passes a 0.7 threshold: both orientations' red voxels show
    both = activate(vm, [0.1, 0.0, 0.1], DOWN, VoxelRule(similarity=0.7, fade_distance_m=1.0))
    assert centres_of(vm, both.active) == centres_of(vm, down.active) | centres_of(vm, tilt.active)
    # pointing up matches nothing
    assert activate(vm, [0.1, 0.0, 0.1], -DOWN, rule).active.size == 0


def test_layers_above_the_device_are_hidden():
    vm = small_map()
    rule = VoxelRule(similarity=0.9, fade_distance_m=1.0)
    low = activate(vm, [0.1, 0.0, 0.04], DOWN, rule)
    assert centres_of(vm, low.active) == {(0.1, 0, 0), (0.2, 0, 0)}
    below_all = activate(vm, [0.1, 0.0, -0.01], DOWN, rule)
    assert below_all.active.size == 0
    margin = activate(vm, [0.1, 0.0, 0.04], DOWN, VoxelRule(similarity=0.9, fade_distance_m=1.0, height_margin_m=0.06))
    assert centres_of(vm, margin.active) == {(0.1, 0, 0), (0.2, 0, 0), (0.0, 0, 0.1)}


def test_distance_fade_splits_near_and_faded_by_box_distance():
    vm = small_map()
    # from (0.1, 0, 0.1): (0.1,0,0) and (0,0,0.1) are 0.05 m away (face), (0.2,0,0) 0.0707 m (edge)
    a = activate(vm, [0.1, 0.0, 0.1], DOWN, VoxelRule(similarity=0.9, fade_distance_m=0.06))
    assert centres_of(vm, a.near) == {(0.1, 0, 0), (0.0, 0, 0.1)}
    assert centres_of(vm, a.faded) == {(0.2, 0, 0)}
    assert not a.alert and a.inside == -1 and a.reason_text() == ""
    b = activate(vm, [0.1, 0.0, 0.1], DOWN, VoxelRule(similarity=0.9, fade_distance_m=0.04))
    assert b.near.size == 0 and centres_of(vm, b.faded) == centres_of(vm, a.active)


def test_alert_and_reason_when_entering_a_red_voxel():
    vm = small_map()
    rule = VoxelRule(similarity=0.9, fade_distance_m=1.0, alert_distance_m=0.03)
    inside = activate(vm, [0.1, 0.0, 0.04], DOWN, rule)
    assert inside.alert and centres_of(vm, [inside.inside]) == {(0.1, 0, 0)}
    assert inside.reason == 2 and inside.reason_text() == REASONS[2]
    near = activate(vm, [0.1, 0.0, 0.075], DOWN, rule)  # 0.025 m above the box: alert, not inside
    assert near.alert and near.inside == -1
    far = activate(vm, [0.1, 0.0, 0.085], DOWN, rule)  # 0.035 m above
    assert not far.alert
    # the most similar activated pose gives the reason: at (0.2, 0, 0.1) only the tilt pose is red
    mixed = activate(vm, [0.2, 0.0, 0.1], DOWN, VoxelRule(similarity=0.7, fade_distance_m=1.0))
    assert mixed.reason == 2


def test_rule_matches_a_brute_force_loop_on_random_maps():
    rng = np.random.default_rng(12)
    for _ in range(20):
        grid = np.stack(np.meshgrid(*(np.arange(4) * 0.05,) * 3, indexing="ij"), -1).reshape(-1, 3)
        axes = rng.normal(size=(3, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        positions = np.repeat(grid, 3, axis=0)
        forward = np.tile(axes, (len(grid), 1))
        status = rng.integers(0, 4, size=len(positions))
        vm = VoxelMap.from_poses(positions, forward, status, size=0.05)
        p = rng.uniform(-0.02, 0.17, size=3)
        z = rng.normal(size=3)
        rule = VoxelRule(similarity=rng.uniform(-0.5, 0.9), fade_distance_m=0.06, alert_distance_m=0.02)
        a = activate(vm, p, z, rule)
        expect_near, expect_faded = set(), set()
        for pos, f, s in zip(positions, forward, status):
            if s == 0 or f @ z / np.linalg.norm(z) < rule.similarity or pos[2] > p[2]:
                continue
            d = np.linalg.norm(np.maximum(np.abs(p - pos) - 0.025, 0.0))
            (expect_near if d <= 0.06 else expect_faded).add(tuple(np.round(pos, 9)))
        assert centres_of(vm, a.near) == {tuple(np.round(c, 6)) for c in expect_near}
        assert centres_of(vm, a.faded) == {tuple(np.round(c, 6)) for c in expect_faded}


def test_forward_axis_is_drakes_rotation_z_column():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng(3)
    q = rng.normal(size=(10, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for qi, z in zip(q, forward_axis(q)):
        np.testing.assert_allclose(z, RotationMatrix(Quaternion(qi)).matrix()[:, 2], atol=1e-12)
    np.testing.assert_allclose(forward_axis([0.0, 1.0, 0.0, 0.0]), DOWN, atol=1e-15)


def test_box_distance_closed_form():
    assert box_distance([0.0, 0.0, 0.0], [[0.0, 0.0, 0.0]], 0.05)[0] == 0.0
    assert box_distance([0.1, 0.0, 0.0], [[0.0, 0.0, 0.0]], 0.05)[0] == pytest.approx(0.05)
    assert box_distance([0.1, 0.1, 0.1], [[0.0, 0.0, 0.0]], 0.05)[0] == pytest.approx(0.05 * np.sqrt(3))


def test_bad_input_names_the_field():
    with pytest.raises(InputError, match="forward_axes\\[1\\]"):
        VoxelMap.from_poses(np.zeros((2, 3)), [[0, 0, 1.0], [0, 0, 2.0]], [0, 1], size=0.1)
    with pytest.raises(InputError, match="size"):
        VoxelMap.from_poses(np.zeros((1, 3)), [[0, 0, 1.0]], [0], size=0.0)
    with pytest.raises(InputError, match="similarity"):
        VoxelRule(similarity=1.5)
    with pytest.raises(InputError, match="forward axis"):
        activate(small_map(), [0, 0, 0], [0, 0, 0])


def test_fade_from_the_snapped_cell_changes_only_between_cells():
    from lfdia_drake.guidance.voxels import snap_to_grid

    vm = small_map()
    rule = VoxelRule(similarity=0.9, fade_distance_m=0.06)
    np.testing.assert_allclose(snap_to_grid(vm, [0.12, 0.03, 0.13]), [0.1, 0.0, 0.1])
    a = activate(vm, [0.12, 0.0, 0.1], DOWN, rule, fade_origin=snap_to_grid(vm, [0.12, 0.0, 0.1]))
    b = activate(vm, [0.1, 0.0, 0.1], DOWN, rule)
    assert centres_of(vm, a.near) == centres_of(vm, b.near) and centres_of(vm, a.faded) == centres_of(vm, b.faded)


def test_in_r_star_uses_the_voxel_and_its_most_similar_pose():
    from lfdia_drake.guidance.placements import in_r_star, voxel_index

    vm = small_map()
    down_q = [0.0, 1.0, 0.0, 0.0]
    assert voxel_index(vm, [[0.1, 0.0, 0.1], [0.12, 0.04, 0.06], [0.5, 0, 0]]).tolist() == [
        int(voxel_index(vm, [[0.1, 0, 0.1]])[0]), int(voxel_index(vm, [[0.1, 0, 0.1]])[0]), -1]
    # (0.1,0,0.1) is reproducible pointing down; (0.1,0,0) is not (collision); outside the map never is
    got = in_r_star(vm, [[0.1, 0.0, 0.1], [0.1, 0.0, 0.0], [0.9, 0.0, 0.0]], [down_q] * 3, similarity=0.9)
    assert got.tolist() == [True, False, False]
    # too far from every pose's axis (pointing up): not in R*
    assert not in_r_star(vm, [[0.1, 0.0, 0.1]], [[1.0, 0, 0, 0]], similarity=0.9)[0]


def test_recommended_placements_keep_the_motion_in_r_star():
    from lfdia_drake.guidance.placements import recommend_placements

    # a 5 x 5 x 1 map pointing down, reproducible only for x <= 0.2
    g = np.stack(np.meshgrid(np.arange(5) * 0.1, np.arange(5) * 0.1, [0.1], indexing="ij"), -1).reshape(-1, 3)
    vm = VoxelMap.from_poses(g, np.tile(DOWN, (len(g), 1)), np.where(g[:, 0] <= 0.2 + 1e-9, 0, 1), size=0.1)
    # the task: a 0.2 m stroke along the object's x at 0.1 m above it, pointing down
    p_OT = np.array([[0.0, 0, 0.1], [0.1, 0, 0.1], [0.2, 0, 0.1]])
    q_OT = np.tile([0.0, 1.0, 0.0, 0.0], (3, 1))
    best = recommend_placements(vm, p_OT, q_OT, xy_lower=[0, 0], xy_upper=[0.4, 0.4], z=0.0, step=0.1,
                                yaws_deg=(0.0, 90.0))
    full = [c for c in best if c.fraction_in_r_star == 1.0]
    # yaw 0: the stroke covers x0..x0+0.2, so only x0 = 0 fits; yaw 90: along y, any y0 <= 0.2 with x0 <= 0.2
    expect = {(0.0, y, 0.0) for y in (0.0, 0.1, 0.2, 0.3, 0.4)} | {(x, y, 90.0) for x in (0.0, 0.1, 0.2) for y in (0.0, 0.1, 0.2)}
    assert {(round(c.position[0], 6), round(c.position[1], 6), c.yaw_deg) for c in full} == expect
    assert best[0].fraction_in_r_star == 1.0 and best[-1].fraction_in_r_star == 0.0
