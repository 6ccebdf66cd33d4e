"""A non-convex object on the bench cut at the levels of its top (perception/stepped_parts.py), against the
jig's known geometry (models/workcell/jig.sdf: a 15 x 15 x 1 cm plate and a 3 cm wide, 1 cm high rim),
sampled here on its own, not rendered."""

import numpy as np
import pytest

from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.perception import segmentation as seg
from lfdia_drake.perception import stepped_parts as sp
from lfdia_drake.perception.free_space import FreeRays
from lfdia_drake.perception.scene_fit import fit_scene

# models/workcell/jig.sdf (centre, size), m, model frame on the bench
JIG_BOXES = [((0, 0, 0.005), (0.15, 0.15, 0.01)), ((0.06, 0, 0.015), (0.03, 0.15, 0.01)),
             ((-0.06, 0, 0.015), (0.03, 0.15, 0.01)), ((0, 0.06, 0.015), (0.09, 0.03, 0.01)),
             ((0, -0.06, 0.015), (0.09, 0.03, 0.01))]
JIG_VOLUME = 0.15 * 0.15 * 0.01 + 2 * 0.03 * 0.15 * 0.01 + 2 * 0.09 * 0.03 * 0.01
PLANE = (np.array([0.0, 0.0, 1.0]), 0.0)


def _union_surface(boxes, rng, density=2.5e5):
    """Points (about ``density`` per m^2) on the boundary of a union of boxes: each box's faces less what
    lies in or on another box."""
    out = []
    for k, (c, s) in enumerate(boxes):
        c, s = np.asarray(c, float), np.asarray(s, float)
        for axis in range(3):
            for sign in (-1, 1):
                other = [j for j in range(3) if j != axis]
                n = int(density * s[other[0]] * s[other[1]]) + 1
                p = np.empty((n, 3))
                p[:, other] = rng.uniform(-0.5, 0.5, (n, 2)) * s[other]
                p[:, axis] = 0.5 * sign * s[axis]
                p += c
                inside = np.zeros(n, bool)
                for j, (c2, s2) in enumerate(boxes):
                    if j != k:
                        inside |= np.all(np.abs(p - np.asarray(c2)) <= np.asarray(s2) / 2 + 1e-9, axis=1)
                out.append(p[~inside])
    return np.concatenate(out)


def _jig_cloud(rng, yaw=0.0, offset=(0.3, -0.2), noise_m=0.001):
    """The jig's surface above the bench, turned by ``yaw`` (rad), 1 mm noise, 2 % outliers in its box, and
    the bench around it; the true surface (above the 1 cm the bench hides) and the rotation with it."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    surface = _union_surface(JIG_BOXES, rng)
    surface = surface[surface[:, 2] > 1e-6]  # the bottom face lies on the bench
    p = surface @ R.T + [offset[0], offset[1], 0.0]
    truth = p[p[:, 2] > 0.01]
    noisy = p + rng.normal(0.0, noise_m, p.shape)
    outliers = np.column_stack([rng.uniform(-0.08, 0.08, (len(p) // 50, 2)) @ R[:2, :2].T + offset,
                                rng.uniform(0.0, 0.03, len(p) // 50)])
    bench = np.column_stack([rng.uniform(-0.3, 0.3, 40000) + offset[0], rng.uniform(-0.3, 0.3, 40000) + offset[1],
                             rng.normal(0.0, noise_m, 40000)])
    return np.concatenate([noisy, outliers, bench]), truth, R


def _shapes(fits):
    return [Superquadric.make(f.radii, f.eps, f.p_WS, f.q_WS) for f in fits]


def _surface_rms(shapes, points):
    from lfdia_drake.perception.superquadric_fit import _surface_distance

    d = np.min([_surface_distance(s.to_shape_frame(points), s.params) for s in shapes], axis=0)
    return float(np.sqrt(np.mean(d**2)))


def _union_volume(shapes, lo, hi, step=0.001):
    axes = [np.arange(a, b, step) + step / 2 for a, b in zip(lo, hi)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return np.count_nonzero(np.min([s.gauge(g) for s in shapes], axis=0) <= 1.0) * step**3


def test_top_levels_are_the_heights_where_upward_faces_crowd():
    rng = np.random.default_rng(0)
    # a floor at 10 mm and a top at 20 mm (1 mm noise), and side points spread evenly between them
    h = np.concatenate([rng.normal(0.010, 0.001, 400), rng.normal(0.020, 0.001, 600), rng.uniform(0.006, 0.02, 150)])
    levels = sp.top_levels(h, noise_m=0.002, min_points=40)
    assert len(levels) == 2
    np.testing.assert_allclose(levels, [0.010, 0.020], atol=0.0005)
    # one flat top over sides: one level (a convex object's)
    h = np.concatenate([rng.normal(0.12, 0.001, 500), rng.uniform(0.006, 0.12, 800)])
    assert len(sp.top_levels(h, noise_m=0.002, min_points=40)) == 1


def test_the_largest_rectangles_of_a_ring_are_its_four_sides():
    ring = np.zeros((20, 20), bool)
    ring[:4], ring[-4:], ring[:, :4], ring[:, -4:] = True, True, True, True
    covered = np.zeros_like(ring)
    rects = []
    while (ring & ~covered).sum() > 0:
        r0, r1, c0, c1 = sp._largest_rectangle(ring, ring & ~covered)
        assert ring[r0:r1, c0:c1].all()  # inside the ring (no slack needed on a clean mask)
        covered[r0:r1, c0:c1] = True
        rects.append((r1 - r0) * (c1 - c0))
    assert len(rects) == 4 and rects[0] == 80 and rects[1] == 80  # two full sides, then the two between them


def test_the_footprint_frame_follows_a_turned_rectangle():
    rng = np.random.default_rng(1)
    yaw = np.radians(23.0)
    local = np.column_stack([rng.uniform(-0.1, 0.1, 3000), rng.uniform(-0.04, 0.04, 3000), rng.uniform(0, 0.02, 3000)])
    c, s = np.cos(yaw), np.sin(yaw)
    p = local @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.5, 0.1, 0.0]
    R, p_WF = sp.footprint_frame(p, PLANE)
    angle = np.degrees(np.arctan2(R[1, 0], R[0, 0])) % 90.0
    assert min(abs(angle - 23.0), abs(angle - 23.0 + 90.0), abs(angle - 23.0 - 90.0)) < 0.5
    np.testing.assert_allclose(p_WF, [0.5, 0.1, 0.0], atol=0.002)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0])
def test_stepped_parts_of_the_jig_are_prisms_under_its_two_levels(yaw_deg):
    rng = np.random.default_rng(2)
    cloud, truth, R = _jig_cloud(rng, yaw=np.radians(yaw_deg))
    q = seg.voxel_downsample(cloud, 0.004)
    q = q[seg.above_plane(q, PLANE, clearance_m=0.006)]
    (idx,) = seg.euclidean_clusters(q, link_m=0.012, min_points=60)[:1]
    parts = sp.stepped_parts(q[idx], PLANE, noise_m=0.002, min_points=60)
    assert parts is not None and 4 <= len(parts) <= 6
    levels = sorted({round(p.level, 4) for p in parts})
    assert len(levels) == 2 and abs(levels[0] - 0.01) < 0.001 and abs(levels[1] - 0.02) < 0.001
    # every prism stands on the bench, and together they hold the jig's top (to the grid's cell, 6 mm)
    assert all(p.lo[2] == 0.0 for p in parts)
    top = truth[truth[:, 2] > 0.0195]
    assert np.min([p.box_distance(top) for p in parts], axis=0).max() < 0.006


def test_a_box_on_the_bench_is_not_cut():
    rng = np.random.default_rng(3)
    box = _union_surface([((0, 0, 0.06), (0.1, 0.1, 0.12))], rng)
    box = box[box[:, 2] > 0.006] + rng.normal(0.0, 0.001, (len(box[box[:, 2] > 0.006]), 3))
    assert sp.stepped_parts(seg.voxel_downsample(box, 0.004), PLANE, noise_m=0.002, min_points=60) is None


def test_points_go_to_the_parts_whose_faces_they_lie_on():
    # distances (m) of four points to two parts: on both faces; inside part 0 on its face and 1.5 mm past part
    # 1's end (a rim's top past another rim); an outlier; nearer part 1
    D = np.array([[0.0, 0.0, 0.03, 0.004], [0.0002, 0.0015, 0.03, 0.0]])
    members = sp.assign_points(np.zeros((4, 3)), D, tie_m=0.002, reach_m=0.01)
    assert list(members[0]) == [0, 1] and list(members[1]) == [0, 3]


def test_an_unseen_face_moves_halfway_to_the_first_free_ray_past_it():
    radii = np.array([0.05, 0.02, 0.01])
    rng = np.random.default_rng(4)
    # points on the top and on the -x face only: +x, +-y faces unseen
    top = np.column_stack([rng.uniform(-0.05, 0.05, 400), rng.uniform(-0.02, 0.02, 400), np.full(400, 0.01)])
    side = np.column_stack([np.full(100, -0.05), rng.uniform(-0.02, 0.02, 100), rng.uniform(-0.01, 0.01, 100)])
    # vertical rays down to the bench 4 mm past the +x face, and 10 mm past the +y face (beyond the cap)
    origins = np.array([[0.054, 0.0, 0.5], [0.0, 0.03, 0.5]])
    rays = FreeRays(origins, np.array([[0.0, 0.0, -1.0]] * 2), np.zeros(2), np.full(2, 0.5 - 0.005))
    moves = sp.unseen_face_offsets(radii, np.concatenate([top, side]), rays, noise_m=0.001, max_move_m=0.004)
    assert moves[0, 0] == 0.0  # -x: seen
    assert moves[0, 1] == pytest.approx(0.002, abs=1e-9)  # +x: half the 4 mm gap
    assert moves[1, 1] == pytest.approx(0.004)  # +y: 10 mm gap, capped
    assert moves[1, 0] == 0.0  # -y: no ray bounds it


@pytest.mark.timeout(300)
def test_fit_scene_recovers_the_jig_as_the_union_of_its_prisms():
    """The targets of issue 22 on a cloud sampled from the jig's own geometry (every face seen, no
    cameras): surface RMS < 2 mm, volume of the union within 5 %, parts along the jig's axes."""
    rng = np.random.default_rng(5)
    yaw = np.radians(20.0)
    cloud, truth, R = _jig_cloud(rng, yaw=yaw)
    scene = fit_scene(cloud, noise_m=0.002)
    (name,) = {o.part_of for o in scene.objects}
    assert name == "object_1" and len(scene.objects) >= 4
    shapes = _shapes([o.fit for o in scene.objects])
    assert _surface_rms(shapes, truth) < 0.002
    # the jig's box (the 15 cm square turned by 20 deg lies within +-0.09 m) on a 1 mm grid
    lo, hi = np.array([0.3 - 0.09, -0.2 - 0.09, 0.0]), np.array([0.3 + 0.09, -0.2 + 0.09, 0.022])
    assert abs(_union_volume(shapes, lo, hi) / JIG_VOLUME - 1.0) < 0.05
    for o in scene.objects:  # each part a box along the jig's axes (a signed permutation of R's columns)
        from lfdia_drake.common.rotations import to_rotation_matrix

        cos = np.abs(R.T @ to_rotation_matrix(o.fit.q_WS)).max(axis=0)
        assert np.degrees(np.arccos(min(1.0, cos.min()))) < 3.0
    # the inflated shapes together hold the jig
    assert np.min([s.gauge(truth) for s in _shapes([o.shape for o in scene.objects])], axis=0).max() <= 1.0 + 1e-6


def test_a_rectangle_bridges_what_no_camera_saw_but_not_what_was_seen_empty():
    side = np.zeros((20, 20), bool)
    side[:, :4] = True
    side[8:12, :4] = False  # a 4-cell stretch of the rim without points
    gap = ~side
    gap[:, 4:] = False
    # unseen (no ray crossed it low): one rectangle over the whole side, its 16 unseen cells at half cost
    assert sp._largest_rectangle(side, side, unknown=gap) == (0, 20, 0, 4)
    # seen empty (the rays reached the bench there): the larger of the two pieces only
    r0, r1, c0, c1 = sp._largest_rectangle(side, side)
    assert (c0, c1) == (0, 4) and (r1 - r0) == 8 and side[r0:r1, c0:c1].all()
    # nothing wanted beyond the rim: no rectangle reaches into unseen cells around it
    around = np.zeros((20, 20), bool)
    around[:, 4:8] = True
    assert sp._largest_rectangle(side, side, unknown=gap | around)[2:] == (0, 4)


def test_cells_crossed_low_by_a_free_ray_are_seen_empty():
    # one ray down through the cell (2, 3) of a 6 mm grid from (0, 0), to the bench
    x, y = 2.5 * 0.006, 3.5 * 0.006
    rays = FreeRays(np.array([[x, y, 0.5]]), np.array([[0.0, 0.0, -1.0]]), np.zeros(1), np.full(1, 0.5))
    crossed = sp._crossed_low(rays, np.eye(3), np.zeros(3), np.zeros(2), 0.006, (6, 6), 0.008)
    assert crossed.sum() == 1 and crossed[2, 3]
    # ending above the height (on a rim's top at 20 mm), it says nothing about the cells below 8 mm
    rays = FreeRays(np.array([[x, y, 0.5]]), np.array([[0.0, 0.0, -1.0]]), np.zeros(1), np.full(1, 0.48))
    assert not sp._crossed_low(rays, np.eye(3), np.zeros(3), np.zeros(2), 0.006, (6, 6), 0.008).any()
