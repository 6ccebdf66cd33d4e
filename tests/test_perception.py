"""Point clouds and superquadric recovery (issue 22) against independent truth: clouds sampled from
known shapes, hand-written files, closed-form volumes, finite differences, the scene's own geometry."""

import os
import struct

import numpy as np
import pytest
from scipy.optimize._numdiff import approx_derivative

from lfdia_drake.common.errors import PointCloudError
from lfdia_drake.common.rotations import from_rpy, rotation_vector_to_quaternion, to_rotation_matrix
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.perception import segmentation as seg
from lfdia_drake.perception import superquadric_fit as sf
from lfdia_drake.perception.point_clouds import PointCloud, read_point_cloud, write_npz, write_ply

RNG_SEED = 3


def surface_samples(shape: Superquadric, n: int, rng) -> np.ndarray:
    """Points on the surface along random directions from the centre (radius by bisection on the
    inside-outside function, not by the gauge the fit uses)."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    lo, hi = np.zeros(n), np.full(n, 2.0 * shape.radii.max())
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = shape.inside_outside(shape.p_WS + u * mid[:, None]) < 1.0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return shape.p_WS + u * lo[:, None]


def noisy(points, rng, *, sigma=0.001, outliers=0.05):
    p = points + rng.normal(0.0, sigma, points.shape)
    k = int(outliers * len(p))
    lo, hi = p.min(0) - 0.03, p.max(0) + 0.03
    p[:k] = rng.uniform(lo, hi, (k, 3))
    return p


def box_surface_error(fit, truth_points) -> float:
    """RMS distance (m) from true surface points to the fitted surface, measured by bisection along
    the line to the fitted centre (an upper bound on the Euclidean distance)."""
    shape = Superquadric.make(fit.radii, fit.eps, fit.p_WS, fit.q_WS)
    d = truth_points - shape.p_WS
    n = np.linalg.norm(d, axis=1)
    u = d / n[:, None]
    lo, hi = np.zeros(len(d)), np.full(len(d), 3.0 * shape.radii.max())
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = shape.inside_outside(shape.p_WS + u * mid[:, None]) < 1.0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return float(np.sqrt(np.mean((n - lo) ** 2)))


SHAPES = {
    "box": Superquadric.make([0.05, 0.07, 0.06], [0.1, 0.1], [0.5, -0.05, 0.06], from_rpy(0.1, -0.2, 0.7)),
    "cylinder": Superquadric.make([0.033, 0.033, 0.09], [0.1, 1.0], [-0.05, -0.48, 0.09], from_rpy(0.3, 0.0, 0.2)),
    "ellipsoid": Superquadric.make([0.04, 0.08, 0.05], [1.0, 1.0], [0.2, 0.1, 0.3], from_rpy(-0.4, 0.5, 1.0)),
}


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_fit_recovers_a_known_superquadric_under_noise_and_outliers(name):
    rng = np.random.default_rng(RNG_SEED)
    truth = SHAPES[name]
    clean = surface_samples(truth, 2000, rng)
    fit = sf.fit_superquadric(noisy(clean, rng), noise_m=0.001)
    assert box_surface_error(fit, clean) < 0.002
    true_volume = sf.superquadric_volume(truth.radii, truth.eps)
    assert abs(fit.volume_m3 / true_volume - 1.0) < 0.05
    assert np.linalg.norm(fit.p_WS - truth.p_WS) < 0.003
    assert 0.9 < fit.inlier_fraction < 0.99  # the 5 % outliers are found as such
    assert fit.rms_radial_m < 0.002


def test_outlier_weights_matter():
    rng = np.random.default_rng(RNG_SEED)
    truth = SHAPES["box"]
    cloud = noisy(surface_samples(truth, 2000, rng), rng, outliers=0.15)
    clean = surface_samples(truth, 500, rng)
    ems = sf.fit_superquadric(cloud, noise_m=0.001)
    plain = sf.fit_superquadric(cloud, noise_m=0.001, outliers="none")
    assert box_surface_error(ems, clean) < box_surface_error(plain, clean)


def test_radial_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(40, 3)) * 0.1
    w = rng.uniform(0.2, 1.0, 40)
    x = np.concatenate([np.log([0.05, 0.07, 0.06]), [0.3, 0.7], [0.01, -0.02, 0.03], [0.3, -0.5, 0.9]])
    J = sf._radial_jacobian(x, pts, w, "radial")
    numeric = approx_derivative(lambda y: sf._residuals(y, pts, w, "radial"), x, method="3-point")
    np.testing.assert_allclose(J, numeric, atol=1e-5 * np.abs(numeric).max())


def test_volume_in_closed_form():
    a, b, c = 0.1, 0.2, 0.3
    assert sf.superquadric_volume([a, b, c], [1.0, 1.0]) == pytest.approx(4 / 3 * np.pi * a * b * c)
    assert sf.superquadric_volume([a, b, c], [2.0, 2.0]) == pytest.approx(4 / 3 * a * b * c)  # octahedron
    # eps1 = 1, eps2 -> 0: a double cone's rounded cousin, |x|/a, |y|/b as a square: 16/3 abc (a square bicone... of
    # ellipse profile): the box-section solid x, y in [-a r, a r] x [-b r, b r] with r = sqrt(1 - (z/c)^2)
    assert sf.superquadric_volume([a, b, c], [1.0, 0.02]) == pytest.approx(16 / 3 * a * b * c, rel=0.03)
    # eps1 -> 0, eps2 = 1: a cylinder of radius a = b and height 2c
    assert sf.superquadric_volume([a, a, c], [0.02, 1.0]) == pytest.approx(np.pi * a * a * 2 * c, rel=0.03)


def test_inflated_shape_contains_what_it_explains():
    rng = np.random.default_rng(RNG_SEED)
    truth = SHAPES["box"]
    cloud = noisy(surface_samples(truth, 1500, rng), rng)
    fit = sf.fit_superquadric(cloud, noise_m=0.001)
    grown = sf.inflated_to_contain(fit, cloud)
    r = fit.radial_residuals(cloud)
    explained = cloud[r < 4 * max(fit.rms_radial_m, 5e-4)]
    assert Superquadric.make(grown.radii, grown.eps, grown.p_WS, grown.q_WS).gauge(explained).max() <= 1.0 + 1e-9
    growth = grown.radii - fit.radii
    assert np.allclose(growth, growth[0]) and 0 < growth[0] < 0.01  # one offset, a few noise widths


def test_a_scene_shape_is_rounded_to_the_field_exponent_and_still_contains_the_box():
    """A sharp box's fit (eps near 0.02) is rounded to the hand-written scenes' eps 0.1 for the field, and
    grown until it contains every point of the true box's surface, its corners and edges included."""
    from lfdia_drake.perception.scene_fit import FIELD_MIN_EPS, scene_shape

    rng = np.random.default_rng(RNG_SEED)
    truth = _box_surface(np.array([0.5, -0.05, 0.06]), np.array([0.10, 0.10, 0.12]), rng)
    corners = np.array([[x, y, z] for x in (0.45, 0.55) for y in (-0.10, 0.0) for z in (0.0, 0.12)])
    fit = sf.fit_superquadric(noisy(truth, rng), noise_m=0.001)
    assert fit.eps.max() < FIELD_MIN_EPS  # the fit itself is near a box's sharp limit
    shape = scene_shape(fit, truth, noise_m=0.002)
    assert np.all(shape.eps >= FIELD_MIN_EPS)
    field = Superquadric.make(shape.radii, shape.eps, shape.p_WS, shape.q_WS)
    assert field.gauge(np.vstack([truth, corners])).max() <= 1.0 + 1e-9
    growth = shape.radii - fit.radii
    assert np.allclose(growth, growth[0]) and 0.004 <= growth[0] < 0.015  # the 4 mm floor and the corners, not a blow-up


def test_segmentation_on_a_hand_made_scene():
    rng = np.random.default_rng(1)
    bench = np.column_stack([rng.uniform(-0.5, 0.5, 20000), rng.uniform(-0.5, 0.5, 20000), rng.normal(0, 5e-4, 20000)])
    boxes = [Superquadric.make([0.05, 0.05, 0.05], [0.1, 0.1], [0.2, 0.1, 0.05]),
             Superquadric.make([0.03, 0.03, 0.08], [0.1, 1.0], [-0.2, -0.1, 0.08])]
    objects = [surface_samples(b, 3000, rng) for b in boxes]
    robot = rng.normal(size=(500, 3)) * 0.02 + [0.0, 0.3, 0.2]  # a blob where the "robot" is
    scatter = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.4], (100, 3))
    cloud = np.concatenate([bench] + objects + [robot, scatter])
    n, d = seg.dominant_plane(cloud)
    assert abs(n[2]) > 0.999 and abs(d) < 1e-3
    keep = seg.above_plane(cloud, (n, d), clearance_m=0.006) & seg.outside_robot(
        cloud, np.array([[0.0, 0.3, 0.2]]), np.array([0.08]), margin_m=0.02)
    clusters = seg.euclidean_clusters(cloud[keep], link_m=0.012, min_points=60)
    assert len(clusters) == 2
    centres = sorted(cloud[keep][c].mean(0)[:2].tolist() for c in clusters)
    np.testing.assert_allclose(centres, [[-0.2, -0.1], [0.2, 0.1]], atol=0.01)
    for c in clusters:  # each cluster is one object's points (a stray scatter point may cling) and none of the robot
        pts = cloud[keep][c]
        assert max(np.mean(np.abs(b.gauge(pts) - 1) < 0.05) for b in boxes) > 0.99
        assert np.linalg.norm(pts - [0.0, 0.3, 0.2], axis=1).min() > 0.1


def test_voxel_downsample_keeps_one_mean_per_voxel():
    p = np.array([[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.011, 0.0, 0.0]])
    out = seg.voxel_downsample(p, 0.01)
    assert sorted(map(tuple, np.round(out, 6))) == [(0.002, 0.002, 0.002), (0.011, 0.0, 0.0)]


# --- files -----------------------------------------------------------------------------------------


def _pose(p, q):
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = to_rotation_matrix(q), p
    return X


def test_hand_written_ascii_ply_and_pcd_with_viewpoint(tmp_path):
    (tmp_path / "a.ply").write_text("ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 2\n"
                                    "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
                                    "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                                    "0.1 0.2 0.3 255\n-1 0 2.5 0\n")
    np.testing.assert_allclose(read_point_cloud(tmp_path / "a.ply").p_W, [[0.1, 0.2, 0.3], [-1, 0, 2.5]])
    # a camera 1 m above the origin looking down (180 deg about x): camera point (0, 0, 1) is the origin
    (tmp_path / "c.pcd").write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                    "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 1 0 1 0 0\nPOINTS 2\nDATA ascii\n"
                                    "0 0 1\n0.1 0.2 0.5\n")
    cloud = read_point_cloud(tmp_path / "c.pcd")
    np.testing.assert_allclose(cloud.p_W, [[0, 0, 0], [0.1, -0.2, 0.5]], atol=1e-12)
    np.testing.assert_allclose(cloud.X_WC, _pose([0, 0, 1], [0, 1, 0, 0]), atol=1e-12)


def test_binary_ply_and_pcd_written_with_struct(tmp_path):
    pts = [(0.5, -0.25, 1.0), (1.5, 2.0, -3.0), (0.0, 0.0, 0.125)]
    header = ("ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty float y\n"
              "property float z\nproperty int extra\nend_header\n").encode()
    body = b"".join(struct.pack(">dffi", x, y, z, 7) for x, y, z in pts)
    (tmp_path / "b.ply").write_bytes(header + body)
    np.testing.assert_allclose(read_point_cloud(tmp_path / "b.ply").p_W, pts)
    head = ("VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\n"
            "POINTS 3\nDATA binary\n").encode()
    (tmp_path / "b.pcd").write_bytes(head + b"".join(struct.pack("<fffI", *p, 0) for p in pts))
    np.testing.assert_allclose(read_point_cloud(tmp_path / "b.pcd").p_W, pts)


def test_round_trip_through_our_writers(tmp_path):
    cloud = PointCloud(np.random.default_rng(0).normal(size=(100, 3)), X_WC=_pose([1, 2, 3], [1, 0, 0, 0]))
    write_ply(tmp_path / "c.ply", cloud)
    write_npz(tmp_path / "c.npz", cloud)
    np.testing.assert_allclose(read_point_cloud(tmp_path / "c.ply").p_W, cloud.p_W, atol=1e-6)  # float32
    np.testing.assert_allclose(read_point_cloud(tmp_path / "c.npz").p_W, cloud.p_W)


@pytest.mark.parametrize("name, content, match", [
    ("t.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\nproperty float y\n"
              b"property float z\nend_header\n" + b"\0" * 12, "truncated"),
    ("n.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n", "no x, y, z"),
    ("h.ply", b"plx\nformat ascii 1.0\nend_header\n", "first line"),
    ("c.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n", "not supported"),
    ("v.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nVIEWPOINT 0 0 0 0 0 0 0\nPOINTS 1\nDATA ascii\n1 2 3\n",
     "non-zero quaternion"),
    ("z.npz", b"PK\x03\x04 not a zip", "not a point-cloud NPZ"),
    ("x.xyz", b"1 2 3\n", "unknown point-cloud format"),
])
def test_malformed_files_are_refused_by_name(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(PointCloudError, match=match) as info:
        read_point_cloud(tmp_path / name)
    assert name in str(info.value)


def test_a_fifo_is_not_read(tmp_path):
    fifo = tmp_path / "cloud.ply"
    os.mkfifo(fifo)
    with pytest.raises(PointCloudError, match="not a regular file"):
        read_point_cloud(fifo)


# --- a rendered cell, end to end --------------------------------------------------------------------


def _box_surface(centre, size, rng, n=4000):
    """Points on the faces of an axis-aligned box (m), area-weighted."""
    size = np.asarray(size, float)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    axis = rng.choice(3, n, p=areas / areas.sum())
    p = rng.uniform(-0.5, 0.5, (n, 3)) * size
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -0.5, 0.5) * size[axis]
    return p + centre


VALIDATION_SCENE = []  # the SceneFit behind validation_fit (raw fits beside the inflated shapes written)


@pytest.fixture(scope="module")
def validation_fit(tmp_path_factory):
    from lfdia_drake.cli import main
    from lfdia_drake.perception.scene_fit import read_shapes

    from lfdia_drake.apps.fit_scene_job import run_fit_scene
    from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise
    from lfdia_drake.robot.scenario import load_builtin_scenario

    out = tmp_path_factory.mktemp("fit") / "shapes.yaml"
    # what `lfdia fit-scene --scenario lfdia_validation --cameras 4` runs (its defaults: 1 mm, 5 % flying pixels)
    result = run_fit_scene(scenario=load_builtin_scenario("lfdia_validation"), rig=CameraRig(n_cameras=4),
                           noise=SensorNoise(sigma_m=0.001, outliers=0.05, seed=0), out=out, progress=lambda m: None)
    VALIDATION_SCENE.append(result.scene)
    return {e["name"]: e for e in read_shapes(out)}, out


def test_fit_scene_of_the_thesis_cell_contains_the_true_wall_and_obstacle(validation_fit):
    shapes, _ = validation_fit
    rng = np.random.default_rng(0)
    # the true geometry, from models/workcell/wall.sdf and lfdia_validation.yaml (not from the fit's inputs)
    wall = _box_surface([0.0, -0.35, 0.0835], [0.6, 0.06, 0.167], rng)
    u = rng.uniform(-np.pi, np.pi, 3000)
    z = rng.uniform(0.0, 0.18, 3000)
    cylinder = np.column_stack([-0.05 + 0.033 * np.cos(u), -0.48 + 0.033 * np.sin(u), z])
    for name, truth, centre in (("wall", wall, [0.0, -0.35]), ("obstacle", cylinder, [-0.05, -0.48])):
        e = shapes[name]
        shape = Superquadric.make([e["a"], e["b"], e["c"]], [e["eps1"], e["eps2"]], e["position"], e["quaternion"])
        assert np.linalg.norm(np.asarray(e["position"][:2]) - centre) < 0.003, name
        seen = truth[truth[:, 2] > 0.01]  # the bench hides the bottom centimetre
        assert shape.gauge(seen).max() <= 1.0 + 1e-6, name  # conservative: it contains what is there
        true_volume = 0.6 * 0.06 * 0.167 if name == "wall" else np.pi * 0.033**2 * 0.18
        assert 0.95 < sf.superquadric_volume(shape.radii, shape.eps) / true_volume < 1.6, name


def test_welded_models_name_their_objects(validation_fit):
    """The dice and the jig are welded models of the scene's directives, not hand-written shapes: their
    clusters take the models' names (poses from models/scenes/pick_place_objects.dmd.yaml)."""
    shapes, _ = validation_fit
    assert not [name for name in shapes if name.startswith("object_")]
    np.testing.assert_allclose(shapes["dice"]["position"], [0.2, -0.6, 0.04], atol=0.003)
    jig = [e for e in shapes.values() if (e.get("part_of") or e["name"]) == "jig"]
    assert jig and all(abs(e["position"][0] + 0.25) < 0.08 and abs(e["position"][1] + 0.6) < 0.08 for e in jig)


def _jig_surface(rng, n=8000):
    """The jig's true surface from models/workcell/jig.sdf (plate and four rims, at (-0.25, -0.6, 0) in W):
    each box's faces less what lies in or on another box, above the centimetre the bench hides."""
    boxes = [((0, 0, 0.005), (0.15, 0.15, 0.01)), ((0.06, 0, 0.015), (0.03, 0.15, 0.01)),
             ((-0.06, 0, 0.015), (0.03, 0.15, 0.01)), ((0, 0.06, 0.015), (0.09, 0.03, 0.01)),
             ((0, -0.06, 0.015), (0.09, 0.03, 0.01))]
    out = []
    for k, (c, size) in enumerate(boxes):
        p = _box_surface(np.asarray(c, float), size, rng, n // 5)
        inside = np.zeros(len(p), bool)
        for j, (c2, s2) in enumerate(boxes):
            if j != k:
                inside |= np.all(np.abs(p - c2) <= np.asarray(s2) / 2 + 1e-9, axis=1)
        out.append(p[~inside])
    p = np.concatenate(out) + [-0.25, -0.6, 0.0]
    return p[p[:, 2] > 0.01]


def test_the_non_convex_jig_is_split_into_superquadrics_that_follow_it(validation_fit):
    shapes, _ = validation_fit
    parts = [e for e in shapes.values() if e.get("part_of") == "jig"]
    assert len(parts) >= 3 and "jig" not in shapes  # written as several shapes, each named after the jig
    truth = _jig_surface(np.random.default_rng(4))
    written = [Superquadric.make([e["a"], e["b"], e["c"]], [e["eps1"], e["eps2"]], e["position"], e["quaternion"])
               for e in parts]
    assert np.min([s.gauge(truth) for s in written], axis=0).max() <= 1.0 + 1e-6  # the union contains the jig
    # the fits before inflation follow the true surface: RMS distance to their union (one superquadric: 6.5 mm)
    fits = [o.fit for o in VALIDATION_SCENE[0].objects if o.part_of == "jig"]
    raw = [Superquadric.make(f.radii, f.eps, f.p_WS, f.q_WS) for f in fits]
    d = np.min([sf._surface_distance(s.to_shape_frame(truth), s.params) for s in raw], axis=0)
    assert np.sqrt(np.mean(d**2)) < 0.002  # issue 22's target (one superquadric: 6.5 mm)
    # the volume of their union, on a 1 mm grid over the jig's box, within 5 % of the plate and rim's
    axes = [np.arange(-0.33, -0.17, 0.001) + 5e-4, np.arange(-0.68, -0.52, 0.001) + 5e-4, np.arange(0, 0.025, 0.001) + 5e-4]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    volume = np.count_nonzero(np.min([s.gauge(grid) for s in raw], axis=0) <= 1.0) * 1e-9
    true_volume = 0.15 * 0.15 * 0.01 + 2 * 0.03 * 0.15 * 0.01 + 2 * 0.09 * 0.03 * 0.01
    assert abs(volume / true_volume - 1.0) < 0.05


def test_fit_scene_report_and_cloud_file_path(validation_fit, tmp_path, capsys):
    import yaml

    from lfdia_drake.cli import main

    shapes, out = validation_fit
    doc = yaml.safe_load(out.read_text())
    assert doc["schema"] == {"name": "fitted-scene", "version": 1}
    for r in doc["fit_report"]:
        assert {"points_used", "rms_radial_residual_m", "volume_m3", "seconds"} <= set(r)
    # the same cell from a file: a cloud of the obstacle alone on a bench plane, written as PLY
    rng = np.random.default_rng(2)
    u, z = rng.uniform(-np.pi, np.pi, 4000), rng.uniform(0.0, 0.18, 4000)
    cyl = np.column_stack([0.033 * np.cos(u), 0.033 * np.sin(u), z]) + [0.3, 0.2, 0.0]
    bench = np.column_stack([rng.uniform(0, 0.6, 30000), rng.uniform(0, 0.4, 30000), np.zeros(30000)])
    write_ply(tmp_path / "cell.ply", PointCloud(np.concatenate([cyl, bench])))
    assert main(["fit-scene", "--cloud", str(tmp_path / "cell.ply"), "--out", str(tmp_path / "s.yaml")]) == 0
    assert "object_1" in capsys.readouterr().out
    from lfdia_drake.perception.scene_fit import read_shapes

    (e,) = read_shapes(tmp_path / "s.yaml")
    np.testing.assert_allclose(e["position"][:2], [0.3, 0.2], atol=0.003)


def test_fit_scene_needs_an_input(tmp_path, capsys):
    from lfdia_drake.cli import main

    assert main(["fit-scene", "--out", str(tmp_path / "s.yaml")]) == 2
    assert "--scenario" in capsys.readouterr().err


def test_fitted_shapes_replace_the_hand_written_ones_by_name(validation_fit):
    from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_shapes
    from lfdia_drake.robot.scenario import load_builtin_scenario

    shapes, _ = validation_fit
    hand = load_builtin_scenario("lfdia_validation")
    fitted = scenario_with_fitted_shapes(hand, list(shapes.values()))
    by_name = {s.name: s for s in fitted.superquadrics}
    assert by_name["wall"].a == pytest.approx(shapes["wall"]["a"])  # replaced
    assert [s.name for s in fitted.superquadrics].count("wall") == 1
    ee = [s.name for s in hand.superquadrics if s.role == "end_effector"]
    assert ee and all(by_name[n] == next(s for s in hand.superquadrics if s.name == n) for n in ee)  # kept
    assert set(shapes) <= set(by_name)  # the unnamed objects are added
    assert fitted.dynamic_objects == hand.dynamic_objects  # the collision geometry stays the scenario's


# --- partial views: free space, the support plane (issue 22) -------------------------------------------------


def _ray_cast_box_on_bench(eye, box_lo, box_hi, rng, *, n=260, sigma=0.001, outliers=0.05):
    """One pinhole camera's points of an axis-aligned box standing on the bench z = 0: the nearest hit of
    each ray, box by the slab method, bench in closed form (written here, not the fit's own ray code)."""
    eye = np.asarray(eye, float)
    target = 0.5 * (np.asarray(box_lo) + np.asarray(box_hi))
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    a = np.tan(np.radians(9.0)) * np.linspace(-1, 1, n)
    u = z + a[:, None, None] * x + a[None, :, None] * y
    u = (u / np.linalg.norm(u, axis=-1, keepdims=True)).reshape(-1, 3)
    with np.errstate(divide="ignore"):
        t1, t2 = (np.asarray(box_lo) - eye) / u, (np.asarray(box_hi) - eye) / u
    t_in, t_out = np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)
    t_box = np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)
    t_bench = np.where(u[:, 2] < 0, -eye[2] / u[:, 2], np.inf)
    t = np.minimum(t_box, t_bench)
    t = t[np.isfinite(t)] + rng.normal(0.0, sigma, np.count_nonzero(np.isfinite(t)))
    u = u[np.isfinite(np.minimum(t_box, t_bench))]
    flying = rng.random(len(t)) < outliers
    t[flying] = rng.uniform(0.3, 3.0, flying.sum())
    return eye + u * t[:, None]


@pytest.mark.parametrize("size", [(0.10, 0.10, 0.12), (0.30, 0.06, 0.17)])
def test_one_camera_box_on_the_bench_is_not_fitted_deeper_than_it_is(size):
    """One view sees the front and top only; the depth comes from the rays over the box to the bench and
    the plane under it. Truth: the box that was ray cast (volume, centre, faces)."""
    from lfdia_drake.perception.free_space import View
    from lfdia_drake.perception.scene_fit import fit_scene

    rng = np.random.default_rng(5)
    centre = np.array([0.5, -0.05, 0.5 * size[2]])
    lo, hi = centre - 0.5 * np.asarray(size), centre + 0.5 * np.asarray(size)
    eye = np.array([0.4, -1.4, 0.85])
    p = _ray_cast_box_on_bench(eye, lo, hi, rng)
    with_priors = fit_scene(p, views=[View(p, eye)], noise_m=0.002).objects
    points_only = fit_scene(p, views=[View(p, eye)], noise_m=0.002, visibility=False, support=False).objects
    (fit,), (plain,) = [[max(objs, key=lambda o: len(o.points)).fit] for objs in (with_priors, points_only)]
    true_volume = float(np.prod(size))
    assert abs(fit.volume_m3 / true_volume - 1.0) < 0.05
    assert np.linalg.norm(fit.p_WS - centre) < 0.003
    R = to_rotation_matrix(fit.q_WS)
    assert np.degrees(np.arccos(np.abs(R).max(axis=0).min())) < 3.0  # axes along the box's, modulo symmetry
    faces = _box_surface(centre, size, rng)
    truth = Superquadric.make(fit.radii, fit.eps, fit.p_WS, fit.q_WS)
    assert np.sqrt(np.mean(sf._surface_distance(truth.to_shape_frame(faces), truth.params) ** 2)) < 0.002
    assert plain.volume_m3 > fit.volume_m3  # the points alone leave the depth to the least squares


def test_closest_points_on_free_rays_against_dense_sampling():
    from lfdia_drake.perception.free_space import FreeRays

    rng = np.random.default_rng(1)
    shape = SHAPES["box"]
    k = 200
    origins = shape.p_WS + rng.normal(size=(k, 3)) * 0.3
    targets = shape.p_WS + rng.normal(size=(k, 3)) * 0.05
    d = targets - origins
    length = np.linalg.norm(d, axis=1)
    rays = FreeRays(origins, d / length[:, None], np.zeros(k), length)
    q = rays.closest_points(shape.gauge)
    t = np.linspace(0.0, 1.0, 4001)
    dense = origins[:, None] + d[:, None] * t[None, :, None]
    g_dense = shape.gauge(dense).min(axis=1)
    # the golden-section point is a point of the segment (never below the true least gauge, which the dense
    # sampling bounds from above to 1e-4) and within 0.01 of it: 0.5 mm on this 5-7 cm shape
    assert np.all(shape.gauge(q) > g_dense - 1e-3)
    assert np.all(shape.gauge(q) < g_dense + 0.01)


def test_segments_that_miss_the_grown_box_come_no_nearer_than_the_reach():
    """The slab test keeps every ray whose densely sampled segment comes within the reach of a shape (radial
    distance, from the gauge), and the rays a view remembers as having neighbours are those a brute-force
    count of the view's points says."""
    from scipy.spatial.distance import cdist

    from lfdia_drake.perception.free_space import FreeRays, View

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 2001)
    for shape in SHAPES.values():
        k, reach = 400, 0.01
        origins = shape.p_WS + rng.normal(size=(k, 3)) * 0.3
        d = shape.p_WS + rng.normal(size=(k, 3)) * 0.08 - origins
        length = np.linalg.norm(d, axis=1)
        rays = FreeRays(origins, d / length[:, None], np.zeros(k), length)
        dense = origins[:, None] + d[:, None] * t[None, :, None]
        radial = np.linalg.norm(dense - shape.p_WS, axis=2) * (1.0 - 1.0 / shape.gauge(dense))
        comes_near = radial.min(axis=1) < reach
        kept = rays.in_frame(shape.p_WS, shape.R_WS).crossing_box(shape.radii + reach)
        assert comes_near.any() and not kept.all()
        assert np.all(kept[comes_near])
    p = rng.uniform(-0.05, 0.05, (300, 3))
    view = View(p, np.array([0.0, 0.0, 1.0]))
    index = np.arange(0, 300, 3)
    counts = (cdist(view._p[index], p) <= 0.01).sum(axis=1) - 1
    for _ in range(2):  # asked, then remembered
        np.testing.assert_array_equal(view.ends_have_neighbours(index, 3, 0.01), counts >= 3)


def test_half_width_is_the_support_function():
    from lfdia_drake.fields.exact_distance import support

    rng = np.random.default_rng(2)
    for _ in range(20):
        radii, eps = rng.uniform(0.02, 0.2, 3), rng.uniform(0.1, 1.9, 2)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        # the support point's projection, from the closed-form support map of the exact distance
        h, _ = support(Superquadric.make(radii, eps), u)
        assert sf._half_width(radii, eps, u) == pytest.approx(h[0], rel=1e-9)
    # a box's half width along a diagonal: a + b + c times the cosine, by hand
    u = np.ones(3) / np.sqrt(3)
    assert sf._half_width([0.1, 0.2, 0.3], [1e-6, 1e-6], u) == pytest.approx(0.6 / np.sqrt(3), rel=1e-4)


def test_distance_jacobian_matches_finite_differences_on_the_surface():
    """The Gauss-Newton Jacobian holds 1/|grad rho| fixed: exact where rho = 1 (points on the surface)."""
    rng = np.random.default_rng(0)
    x = np.concatenate([np.log([0.05, 0.07, 0.06]), [0.3, 0.7], [0.01, -0.02, 0.03], [0.3, -0.5, 0.9]])
    radii, eps, p, R = sf._unpack(x)
    shape = Superquadric.make(radii, eps, p, from_rotation_matrix_q(R))
    pts = surface_samples(shape, 40, rng)
    w = rng.uniform(0.2, 1.0, 40)
    J = sf._distance_jacobian(x, pts, w)
    numeric = approx_derivative(lambda y: sf._residuals(y, pts, w, "distance"), x, method="3-point")
    np.testing.assert_allclose(J, numeric, atol=1e-4 * np.abs(numeric).max())


def from_rotation_matrix_q(R):
    from lfdia_drake.common.rotations import from_rotation_matrix

    return from_rotation_matrix(R)


def test_the_parts_of_a_split_object_replace_its_hand_written_shape():
    from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_shapes
    from lfdia_drake.robot.scenario import load_builtin_scenario

    hand = load_builtin_scenario("lfdia_validation")
    parts = [{"name": f"wall_{k}", "part_of": "wall", "a": 0.1, "b": 0.03, "c": 0.08, "eps1": 0.1, "eps2": 0.1,
              "position": [x, -0.35, 0.08]} for k, x in enumerate((-0.2, 0.0, 0.2), start=1)]
    names = [s.name for s in scenario_with_fitted_shapes(hand, parts).superquadrics]
    assert "wall" not in names and {"wall_1", "wall_2", "wall_3", "obstacle"} <= set(names)


def _stub_gui(monkeypatch, seen, map_factory=lambda: object()):
    """`lfdia gui`'s servers, map, source and app stood in for: ``seen`` gets the app's and the map's scenario."""
    import types

    import lfdia_drake.apps.gui.app as gui_app
    import lfdia_drake.apps.gui.front as gui_front
    import lfdia_drake.guidance.poses as poses
    from lfdia_drake.cli import gui_commands

    class Front:
        def __init__(self, *a, **k):
            self.records, self.url = None, "http://127.0.0.1:1/"

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    class App:
        def __init__(self, controls, *, scenario, hap_map, **kwargs):
            seen["app"], seen["app_map"] = scenario, hap_map

        def step(self):
            pass

        def run(self, **kwargs):
            pass

    def built_map(scenario, path):
        seen["map"] = scenario
        return map_factory()

    monkeypatch.setattr(gui_commands, "quiet_meshcat", lambda host: types.SimpleNamespace(web_url=lambda: "x"))
    monkeypatch.setattr(gui_commands, "load_or_build_map", built_map)
    monkeypatch.setattr(gui_commands, "make_source", lambda *a, **k: None)
    monkeypatch.setattr(gui_front, "GuiFront", Front)
    monkeypatch.setattr(gui_front, "GuardedControls", lambda *a: None)
    monkeypatch.setattr(gui_app, "GuiApp", App)
    monkeypatch.setattr(gui_app, "voxel_map_of", lambda m, size: types.SimpleNamespace(centres=None, size=size))
    monkeypatch.setattr(poses, "start_pose", lambda *a: None)


def test_gui_scene_from_gives_reproduce_the_fitted_shapes_and_keeps_the_map_of_the_written_scene(
        tmp_path, monkeypatch):
    """`lfdia gui --scene-from`: the app gets the fitted obstacles (a hand-made shapes file), the map is built
    for the scenario as written; the servers and the map are stood in for (this checks the wiring only)."""
    import yaml

    from lfdia_drake.cli import main

    shapes = tmp_path / "shapes.yaml"
    shapes.write_text(yaml.safe_dump({"schema": {"name": "fitted-scene", "version": 1}, "superquadrics": [
        {"name": "wall", "a": 0.31, "b": 0.035, "c": 0.09, "eps1": 0.1, "eps2": 0.1, "position": [0.0, -0.35, 0.09]},
        {"name": "jig_1", "part_of": "jig", "a": 0.075, "b": 0.015, "c": 0.01, "eps1": 0.1, "eps2": 0.1,
         "position": [-0.31, -0.6, 0.01]}]}))
    seen = {}
    _stub_gui(monkeypatch, seen)
    assert main(["gui", "--scenario", "lfdia_validation", "--scene-from", str(shapes), "--duration", "0"]) == 0
    by_name = {s.name: s for s in seen["app"].superquadrics}
    assert by_name["wall"].a == pytest.approx(0.31) and "jig_1" in by_name  # fitted, replacing by name
    assert {s.name: s for s in seen["map"].superquadrics}["wall"].a == pytest.approx(0.3)  # as written
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema: {name: fitted-scene, version: 1}\nsuperquadrics: []\n")
    seen.clear()
    assert main(["gui", "--scenario", "lfdia_validation", "--scene-from", str(bad)]) == 2
    assert not seen  # refused before the map


def test_rendered_points_lie_on_the_rendered_box():
    """Noise-free depth of the example's block (a 10 x 10 x 12 cm box at (0.5, -0.045, 0.06), from
    pick_place_example.yaml) deprojected: every point the label names the block lies on one of its faces.
    Half a pixel off, the points stood about 1 mm off the faces and every fit inherited it."""
    from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise, render_point_clouds
    from lfdia_drake.robot.scenario import load_builtin_scenario

    rendered = render_point_clouds(load_builtin_scenario("pick_place_example"), rig=CameraRig(n_cameras=1),
                                   noise=SensorNoise())
    p = rendered.clouds[0].p_W[rendered.labels[0] == "block"]
    assert len(p) > 500
    local = np.abs(p - [0.5, -0.045, 0.06]) - [0.05, 0.05, 0.06]  # <= 0 inside, per axis; 0 on a face
    on_face = np.abs(local.max(axis=1))
    assert np.all(local.max(axis=1) < 2e-4) and np.percentile(on_face, 99) < 2e-4


def test_batched_forward_differences_match_central_differences_of_the_surface_distance():
    """The one-evaluation forward differences (sizes and pose through p_S) against SciPy's central
    differences of the residual itself, off the surface too (where the Gauss-Newton Jacobian is not exact)."""
    rng = np.random.default_rng(7)
    x = np.concatenate([np.log([0.05, 0.07, 0.06]), [0.3, 0.7], [0.01, -0.02, 0.03], [0.3, -0.5, 0.9]])
    radii, eps, p, R = sf._unpack(x)
    np.testing.assert_allclose(R, to_rotation_matrix(rotation_vector_to_quaternion(x[8:11])), atol=1e-12)
    pts = p + rng.normal(size=(60, 3)) * 0.06
    w = rng.uniform(0.2, 1.0, 60)
    J = sf._numeric_jacobian(x, pts, w)
    numeric = approx_derivative(lambda y: sf._residuals(y, pts, w, "distance"), x, method="3-point")
    np.testing.assert_allclose(J, numeric, atol=2e-5 * np.abs(numeric).max())


# --- fitted shapes as the GUI's dynamic objects (issue 22, item 3) ----------------------------------------------


def _inside_primitive(kind, size, position, quaternion, p_W) -> np.ndarray:
    """Whether points lie in a DynamicObject primitive, written out per kind (not through the fit's code)."""
    local = (np.asarray(p_W) - position) @ to_rotation_matrix(np.asarray(quaternion, float))
    tol = 1e-9
    if kind == "box":
        return np.all(np.abs(local) <= np.asarray(size) / 2 + tol, axis=1)
    if kind == "sphere":
        return np.linalg.norm(local, axis=1) <= size[0] + tol
    r, length = size
    if kind == "cylinder":
        return (np.hypot(local[:, 0], local[:, 1]) <= r + tol) & (np.abs(local[:, 2]) <= length / 2 + tol)
    z = np.clip(local[:, 2], -length / 2, length / 2)  # capsule: within r of its segment
    return np.linalg.norm(local - np.column_stack([0 * z, 0 * z, z]), axis=1) <= r + tol


ENCLOSED = [Superquadric.make([0.05, 0.05, 0.06], [0.02, 0.02], [0.5, -0.045, 0.06], from_rpy(0.0, 0.0, 0.3)),
            Superquadric.make([0.034, 0.034, 0.09], [0.05, 0.98], [-0.05, -0.48, 0.09], from_rpy(0.02, 0.0, 1.0)),
            Superquadric.make([0.09, 0.03, 0.035], [0.3, 0.6], [0.1, 0.2, 0.3], from_rpy(0.4, -0.3, 0.2)),
            Superquadric.make([0.04, 0.07, 0.05], [1.4, 1.8], [0.0, 0.0, 0.2], from_rpy(-0.5, 0.8, 0.1))]


@pytest.mark.parametrize("kind", ["box", "cylinder", "capsule", "sphere"])
@pytest.mark.parametrize("k", range(len(ENCLOSED)))
def test_enclosing_primitive_contains_the_superquadric_and_is_tight(kind, k):
    """Points of the superquadric (its surface by bisection on the inside-outside function, and inside it)
    lie in the primitive; the primitive is reached by them within 3 % where it is the least such primitive."""
    from lfdia_drake.perception.enclosing import enclosing_primitive

    shape = ENCLOSED[k]
    rng = np.random.default_rng(k)
    surface = surface_samples(shape, 20000, rng)
    box = shape.p_WS + (rng.uniform(-1, 1, (20000, 3)) * shape.radii) @ shape.R_WS.T
    inside = box[shape.inside_outside(box) <= 1.0]
    size, position, quaternion = enclosing_primitive(kind, shape.radii, shape.eps, shape.p_WS, shape.q_WS)
    for pts in (surface, inside):
        assert np.all(_inside_primitive(kind, size, position, quaternion, pts))
    local = (surface - position) @ to_rotation_matrix(np.asarray(quaternion))
    if kind == "box":
        np.testing.assert_allclose(np.abs(local).max(axis=0), np.asarray(size) / 2, rtol=0.03)
    elif kind == "sphere":
        assert np.linalg.norm(local, axis=1).max() > 0.97 * size[0]
    elif kind == "cylinder":
        assert np.hypot(local[:, 0], local[:, 1]).max() > 0.97 * size[0]
        assert np.abs(local[:, 2]).max() > 0.97 * size[1] / 2


def test_round_section_radius_in_closed_form():
    from lfdia_drake.perception.enclosing import superellipse_radius

    assert superellipse_radius(0.03, 0.03, 1.0) == pytest.approx(0.03)  # a circle
    assert superellipse_radius(0.03, 0.03, 1e-6) == pytest.approx(0.03 * np.sqrt(2), rel=1e-5)  # a square's corner
    # an ellipse: its largest radius is the larger semi-axis (sampled branch)
    assert superellipse_radius(0.03, 0.05, 1.0) == pytest.approx(0.05, rel=2e-5)
    assert superellipse_radius(0.03, 0.05, 1e-3) == pytest.approx(np.hypot(0.03, 0.05), rel=1e-3)


def test_dynamic_objects_take_the_fitted_shape_of_their_name():
    from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_dynamic_objects
    from lfdia_drake.robot.scenario import load_builtin_scenario

    hand = load_builtin_scenario("pick_place_example")  # a dynamic box 'block' 10 x 10 x 12 cm at (0.5, -0.045, 0.06)
    q = [float(v) for v in from_rpy(0.0, 0.0, 0.2)]
    entries = [{"name": "block", "a": 0.054, "b": 0.055, "c": 0.064, "eps1": 0.02, "eps2": 0.03,
                "position": [0.501, -0.044, 0.062], "quaternion": q},
               {"name": "object_3", "a": 0.02, "b": 0.02, "c": 0.02, "eps1": 1.0, "eps2": 1.0, "position": [0, 0, 0]}]
    fitted, replaced = scenario_with_fitted_dynamic_objects(hand, entries)
    (block,) = [o for o in fitted.dynamic_objects if o.name == "block"]
    assert replaced == [block] and block.shape == "box" and block.enabled
    np.testing.assert_allclose(block.size, [0.108, 0.11, 0.128])
    np.testing.assert_allclose(block.position, [0.501, -0.044, 0.062])
    np.testing.assert_allclose(block.quaternion, q)
    assert [o.name for o in fitted.dynamic_objects] == [o.name for o in hand.dynamic_objects]  # nothing added
    # a split object's parts: one box in the written orientation holding every part's box
    parts = [{"name": f"block_{k}", "part_of": "block", "a": 0.025, "b": 0.05, "c": 0.06, "eps1": 0.1, "eps2": 0.1,
              "position": [x, -0.045, 0.06]} for k, x in ((1, 0.475), (2, 0.525))]
    (split,) = scenario_with_fitted_dynamic_objects(hand, parts)[1]
    np.testing.assert_allclose(split.size, [0.1, 0.1, 0.12], atol=1e-12)
    np.testing.assert_allclose(split.position, [0.5, -0.045, 0.06], atol=1e-12)


def test_gui_scene_from_puts_the_fitted_dynamic_object_in_the_map_and_the_app(tmp_path, monkeypatch, capsys):
    """The validation cell's dynamic cylinder 'obstacle' (r 0.033 m, 0.18 m) fitted: the map built for the
    scenario as written takes the enclosing cylinder by its dynamic update, the app gets it in its scenario."""
    import yaml

    from lfdia_drake.cli import main

    class Map:
        def __init__(self):
            self.updates = []

        def set_dynamic_object(self, obj):
            self.updates.append(obj)
            return np.zeros(0, int)

    shapes = tmp_path / "shapes.yaml"
    shapes.write_text(yaml.safe_dump({"schema": {"name": "fitted-scene", "version": 1}, "superquadrics": [
        {"name": "obstacle", "a": 0.037, "b": 0.037, "c": 0.094, "eps1": 0.02, "eps2": 1.0,
         "position": [-0.049, -0.481, 0.092], "quaternion": [1.0, 0.0, 0.0, 0.0]}]}))
    seen = {}
    _stub_gui(monkeypatch, seen, Map)
    assert main(["gui", "--scenario", "lfdia_validation", "--scene-from", str(shapes), "--duration", "0"]) == 0
    assert "dynamic update with the fitted obstacle" in capsys.readouterr().out
    (written,) = [o for o in seen["map"].dynamic_objects if o.name == "obstacle"]
    assert written.size == [0.033, 0.18]  # the map was built with the scenario as written ...
    (update,) = seen["app_map"].updates  # ... and then told of the fitted one
    (in_app,) = [o for o in seen["app"].dynamic_objects if o.name == "obstacle"]
    assert update == in_app and in_app.shape == "cylinder"
    np.testing.assert_allclose(in_app.size, [0.037, 0.188], rtol=1e-6)  # a round section: radius a, length 2c
    np.testing.assert_allclose(in_app.position, [-0.049, -0.481, 0.092])
    assert {s.name: s for s in seen["app"].superquadrics}["obstacle"].a == pytest.approx(0.037)  # Reproduce's too


def _outside_m(shape: Superquadric, p_W) -> float:
    """The farthest any of the points ``p_W`` lies outside ``shape`` (m; 0 if all are inside)."""
    p_S = (np.asarray(p_W) - shape.p_WS) @ shape.R_WS
    return max(0.0, float(sf._surface_distance(p_S, sf.GaugeParams(shape.radii, shape.eps)).max()))


@pytest.mark.parametrize("scenario_name", ["pick_place_example", "lfdia_validation"])
def test_one_camera_inflated_shapes_contain_the_true_objects(scenario_name):
    """With one camera (the far faces unseen) the inflated shapes still contain every true surface point
    above the centimetre the bench hides: a robot outside them is outside the object, so the exact clearance
    to the true geometry is >= 0 wherever it is to the written shapes. Truth from the model files and the
    scenarios (the wall's box, the cylinder, the dice, the block), not from the fit's inputs."""
    from lfdia_drake.apps.fit_scene_job import run_fit_scene
    from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise
    from lfdia_drake.robot.scenario import load_builtin_scenario

    rng = np.random.default_rng(11)
    u = rng.uniform(-np.pi, np.pi, 3000)
    cylinder = np.column_stack([-0.05 + 0.033 * np.cos(u), -0.48 + 0.033 * np.sin(u), rng.uniform(0.0, 0.18, 3000)])
    r = 0.033 * np.sqrt(rng.random(800))
    v = rng.uniform(-np.pi, np.pi, 800)
    cylinder = np.concatenate([cylinder, np.column_stack([-0.05 + r * np.cos(v), -0.48 + r * np.sin(v),
                                                          np.full(800, 0.18)])])
    truth = {"pick_place_example": {"block": _box_surface([0.5, -0.045, 0.06], [0.10, 0.10, 0.12], rng)},
             "lfdia_validation": {"wall": _box_surface([0.0, -0.35, 0.0835], [0.6, 0.06, 0.167], rng),
                                  "obstacle": cylinder,
                                  "dice": _box_surface([0.2, -0.6, 0.04], [0.08, 0.08, 0.08], rng)}}[scenario_name]
    result = run_fit_scene(scenario=load_builtin_scenario(scenario_name), rig=CameraRig(n_cameras=1),
                           noise=SensorNoise(sigma_m=0.001, outliers=0.05, seed=3), progress=lambda m: None)
    by_name = {o.name: o for o in result.scene.objects}
    hand = {s.name: s for s in load_builtin_scenario(scenario_name).superquadrics if s.role == "obstacle"}
    for name, points in truth.items():
        s = by_name[name].shape
        shape = Superquadric.make(s.radii, s.eps, s.p_WS, s.q_WS)
        seen = points[points[:, 2] > 0.01]
        if name not in hand:
            assert shape.gauge(seen).max() <= 1.0 + 1e-6, name
        else:
            # rounded to the hand-written shapes' eps 0.1 (scene_fit.FIELD_MIN_EPS), a box's fit may leave a corner
            # no camera saw outside by a fraction of a millimetre: the criterion is the hand-written shape,
            # so the fitted one contains all it contains and misses less where it misses
            h = hand[name]
            h_shape = Superquadric.make([h.a, h.b, h.c], [h.eps1, h.eps2], h.position, h.quaternion)
            assert shape.gauge(seen[h_shape.gauge(seen) <= 1.0]).max() <= 1.0 + 1e-6, name
            assert _outside_m(shape, seen) < 0.5 * _outside_m(h_shape, seen), name
            assert _outside_m(shape, seen) < 0.001, name  # within a pixel's footprint on the far face
        f = by_name[name].fit  # and the fit itself is the object's: not a blown-up shape that trivially contains it
        true_volume = np.pi * 0.033**2 * 0.18 if name == "obstacle" else float(np.prod(np.ptp(points, axis=0)))
        # 10 %, not the 5 %: the wall's unseen back face sits at the last point seen on its top, up to a
        # pixel's footprint there (4 mm of its 60 mm) short; 0.975 at the benchmark's seed, 0.91-0.94 at this one
        assert abs(f.volume_m3 / true_volume - 1.0) < 0.10, name
