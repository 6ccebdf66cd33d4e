"""Superquadric recovery from virtual depth cameras and C3D import, against the true geometry (issue 22).

For the shipped scenarios' objects (block, wall, cylinder obstacle, dice,
jig) rendered by 1, 2 and 4 cameras with 1 mm depth noise and 5 % flying
pixels: surface error (RMS first-order distance from points sampled on the
true surfaces, above the bench's hidden centimetre, to the fitted surface),
volume ratio, centre error, CPU time of the fit, and the hand-written
superquadric of the scenario beside it where there is one. Then the fit
options side by side on the block cloud (radial vs Solina-Bajcsy residual,
EMS weights vs none). Then a 60 s, 100 Hz, 4-marker C3D import: time and
pose error against the generating motion.

With the fit's priors (free space along every camera ray, the bench plane
under standing objects: ``fit-scene``'s default) and with the points only
(``--no-priors``), side by side for 1 to 4 cameras. The jig's truth is its
plate and four rims (models/workcell/jig.sdf).

Run: ``python benchmarks/bench_perception.py`` (a few minutes) or
``python benchmarks/bench_perception.py --short`` (1 and 4 cameras, with
the priors only, no fit-option table). The fits hold OpenBLAS to one
thread themselves (threadpoolctl), so OMP_NUM_THREADS no longer matters.
Fit times are CPU seconds of the process per object; the load average is
printed before and after.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

# true geometry: (scenario, name in the fit, kind, centre, size) from the model files and scenarios
TRUTH = [
    ("pick_place_example", "block", "box", [0.5, -0.045, 0.06], [0.10, 0.10, 0.12]),
    ("lfdia_validation", "wall", "box", [0.0, -0.35, 0.0835], [0.6, 0.06, 0.167]),
    ("lfdia_validation", "obstacle", "cylinder", [-0.05, -0.48, 0.09], [0.033, 0.18]),
    ("lfdia_validation", "dice", "box", [0.2, -0.6, 0.04], [0.08, 0.08, 0.08]),
    ("lfdia_validation", "jig", "jig", [-0.25, -0.6, 0.01], [0.15, 0.15, 0.02]),
]
# models/workcell/jig.sdf: plate and four rims (centre, size) in the model frame, at (-0.25, -0.6, 0) in W
JIG_BOXES = [((0, 0, 0.005), (0.15, 0.15, 0.01)), ((0.06, 0, 0.015), (0.03, 0.15, 0.01)),
             ((-0.06, 0, 0.015), (0.03, 0.15, 0.01)), ((0, 0.06, 0.015), (0.09, 0.03, 0.01)),
             ((0, -0.06, 0.015), (0.09, 0.03, 0.01))]
JIG_VOLUME = 0.15 * 0.15 * 0.01 + 2 * 0.03 * 0.15 * 0.01 + 2 * 0.09 * 0.03 * 0.01


def _box_faces(centre, size, rng, n):
    s = np.asarray(size, float)
    areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
    axis = rng.choice(3, n, p=areas / areas.sum())
    p = rng.uniform(-0.5, 0.5, (n, 3)) * s
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -0.5, 0.5) * s[axis]
    return p + centre


def union_surface(boxes, rng, n=6000):
    """Points on the boundary of a union of boxes: each box's faces, less what lies in or on another box."""
    areas = [2 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2]) for _, s in boxes]
    out = []
    for k, (c, s) in enumerate(boxes):
        p = _box_faces(c, s, rng, int(n * areas[k] / sum(areas)) + 1)
        others = [j for j in range(len(boxes)) if j != k]
        inside = np.zeros(len(p), bool)
        for j in others:
            inside |= np.all(np.abs(p - boxes[j][0]) <= np.asarray(boxes[j][1]) / 2 + 1e-9, axis=1)
        out.append(p[~inside])
    return np.concatenate(out)


def true_surface(kind, centre, size, rng, n=6000):
    if kind == "jig":
        p = union_surface(JIG_BOXES, rng, n) + [-0.25, -0.6, 0.0]
        return p[p[:, 2] > 0.01]
    if kind == "cylinder":
        r, h = size
        u, z = rng.uniform(-np.pi, np.pi, n), rng.uniform(-h / 2, h / 2, n)
        side = np.column_stack([r * np.cos(u), r * np.sin(u), z])
        rr, uu = r * np.sqrt(rng.random(n // 4)), rng.uniform(-np.pi, np.pi, n // 4)
        cap = np.column_stack([rr * np.cos(uu), rr * np.sin(uu), np.full(n // 4, h / 2)])
        p = np.concatenate([side, cap])
    else:
        s = np.asarray(size, float)
        areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
        axis = rng.choice(3, n, p=areas / areas.sum())
        p = rng.uniform(-0.5, 0.5, (n, 3)) * s
        p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -0.5, 0.5) * s[axis]
    p = p + centre
    return p[p[:, 2] > 0.01]


def true_volume(kind, size):
    if kind == "jig":
        return JIG_VOLUME
    return np.pi * size[0] ** 2 * size[1] if kind == "cylinder" else float(np.prod(size))


def orientation_error_deg(kind, q_WS) -> float:
    """Angle (deg) from the fitted frame to the true one (axis-aligned in W) modulo the shape's symmetry:
    a box's axes up to a signed permutation, a cylinder's axis only."""
    from lfdia_drake.common.rotations import to_rotation_matrix

    R = to_rotation_matrix(q_WS)
    if kind == "cylinder":
        return float(np.degrees(np.arccos(min(1.0, np.abs(R[2]).max()))))
    # each fitted axis against the world axis nearest it; the largest of the three angles
    return float(np.degrees(np.arccos(min(1.0, np.abs(R).max(axis=0).min()))))


def surface_rms(shapes, points):
    """RMS first-order distance (m) of points to a shape, or to the union of several (min of the distances)."""
    from lfdia_drake.perception.superquadric_fit import _surface_distance
    from lfdia_drake.fields.superquadric import GaugeParams

    shapes = shapes if isinstance(shapes, list) else [shapes]
    d = np.min([_surface_distance(s.to_shape_frame(points), GaugeParams(s.radii, s.eps)) for s in shapes], axis=0)
    return float(np.sqrt(np.mean(d**2)))


def as_superquadric(entry_or_fit):
    from lfdia_drake.fields.superquadric import Superquadric

    f = entry_or_fit
    if isinstance(f, dict):
        return Superquadric.make([f["a"], f["b"], f["c"]], [f["eps1"], f["eps2"]], f["position"],
                                 f.get("quaternion", [1, 0, 0, 0]))
    return Superquadric.make(f.radii, f.eps, f.p_WS, f.q_WS)


def union_metrics(shapes, kind, centre, size, step=0.001):
    """(volume ratio, centre error m) of the union of ``shapes`` (Superquadric) against the true object, on
    a grid of ``step`` (m) over the true object's box grown by 2 cm: the volume is the grid's cells inside
    any shape, the centre their mean, each against the same of the true object's cells."""
    if kind == "jig":
        boxes = [(np.asarray(c, float) + [-0.25, -0.6, 0.0], np.asarray(s, float)) for c, s in JIG_BOXES]
        lo, hi = np.array([-0.325, -0.675, 0.0]), np.array([-0.175, -0.525, 0.02])
    else:
        boxes = [(np.asarray(centre, float), np.asarray(size, float))]
        lo, hi = boxes[0][0] - boxes[0][1] / 2, boxes[0][0] + boxes[0][1] / 2
    axes = [np.arange(a - 0.02, b + 0.02, step) + step / 2 for a, b in zip(lo, hi)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    g = g[g[:, 2] > 0.0]  # the bench
    truth = np.zeros(len(g), bool)
    for c, s in boxes:
        truth |= np.all(np.abs(g - c) <= s / 2, axis=1)
    inside = np.min([s.gauge(g) for s in shapes], axis=0) <= 1.0
    return inside.sum() / truth.sum(), float(np.linalg.norm(g[inside].mean(axis=0) - g[truth].mean(axis=0)))


def scene_rows(n_cameras, priors=True, seed=1, objects=None, aimed=False):
    from lfdia_drake.apps.fit_scene_job import run_fit_scene
    from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise
    from lfdia_drake.perception.superquadric_fit import superquadric_volume
    from lfdia_drake.robot.scenario import load_builtin_scenario

    rng = np.random.default_rng(0)
    rows, fits = [], {}
    truth_rows = [t for t in TRUTH if objects is None or t[1] in objects]
    # one render of each scenario, or (aimed) one per object with the one camera's rig centred on it: the
    # default rig's first camera, aimed at (0.4, -0.3), has part of the jig outside its image
    for scenario_name, name, kind, centre, size in truth_rows:
        key = (scenario_name, name if aimed else None)
        if key in fits:
            continue
        s = load_builtin_scenario(scenario_name)
        rig = CameraRig(n_cameras=n_cameras, target=tuple(centre)) if aimed else CameraRig(n_cameras=n_cameras)
        result = run_fit_scene(scenario=s, rig=rig, priors=priors,
                               noise=SensorNoise(sigma_m=0.001, outliers=0.05, seed=seed), progress=lambda m: None)
        fits[key] = (s, result.scene.objects)
    for scenario_name, name, kind, centre, size in truth_rows:
        s, objects = fits[(scenario_name, name if aimed else None)]
        parts = [o for o in objects if o.part_of == name]  # an object split into several superquadrics
        obj = min(objects, key=lambda o: np.linalg.norm(o.fit.p_WS[:2] - centre[:2]), default=None)
        if not parts and (obj is None or np.linalg.norm(obj.fit.p_WS[:2] - centre[:2]) > 0.05):
            rows.append((n_cameras, name, None))
            continue
        parts = parts or [obj]
        truth = true_surface(kind, np.asarray(centre, float), size, rng)
        fitted = [as_superquadric(o.fit) for o in parts]
        hand = next((h for h in s.superquadrics if h.name == name and h.role == "obstacle"), None)
        n_points = len(np.unique(np.concatenate([o.points for o in parts]), axis=0))
        # a split object's parts overlap: its volume and centre are its union's (on a 1 mm grid), its angle
        # the worst part's (each part of a jig is a box along the jig's axes)
        union = union_metrics(fitted, kind, centre, size) if len(parts) > 1 else None
        rows.append((n_cameras, name, {
            "points": n_points, "parts": len(parts), "surface_rms_mm": 1e3 * surface_rms(fitted, truth),
            "volume_ratio": obj.fit.volume_m3 / true_volume(kind, size) if union is None else union[0],
            "centre_mm": 1e3 * float(np.linalg.norm(obj.fit.p_WS - centre)) if union is None else 1e3 * union[1],
            "angle_deg": max(orientation_error_deg(kind, o.fit.q_WS) for o in parts),
            # the object's CPU time: a split object's segmentation into parts and all their fits
            "fit_cpu_s": sum(o.seconds for o in parts),
            "inflated_contains": bool(np.min([as_superquadric(o.shape).gauge(truth) for o in parts], axis=0).max()
                                      <= 1.0 + 1e-6),
            "hand_surface_rms_mm": None if hand is None else 1e3 * surface_rms(as_superquadric(
                {"a": hand.a, "b": hand.b, "c": hand.c, "eps1": hand.eps1, "eps2": hand.eps2,
                 "position": hand.position, "quaternion": hand.quaternion}), truth),
            "hand_volume_ratio": None if hand is None else superquadric_volume(
                [hand.a, hand.b, hand.c], [hand.eps1, hand.eps2]) / true_volume(kind, size),
        }))
    return rows


def method_rows():
    from lfdia_drake.apps.fit_scene_job import run_fit_scene
    from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise
    from lfdia_drake.perception.superquadric_fit import fit_superquadric
    from lfdia_drake.robot.scenario import load_builtin_scenario

    s = load_builtin_scenario("pick_place_example")
    scene = run_fit_scene(scenario=s, rig=CameraRig(n_cameras=4), noise=SensorNoise(0.001, 0.0, 0.15, seed=2),
                          progress=lambda m: None).scene
    pts = next(o for o in scene.objects if o.name == "block").points
    truth = true_surface("box", np.array([0.5, -0.045, 0.06]), [0.1, 0.1, 0.12], np.random.default_rng(0))
    out = []
    for residual in ("distance", "radial", "solina"):
        for outliers in ("ems", "none"):
            t0 = time.process_time()
            f = fit_superquadric(pts, residual=residual, outliers=outliers, noise_m=0.001)
            out.append((residual, outliers, 1e3 * surface_rms(as_superquadric(f), truth), time.process_time() - t0))
    return out


def c3d_row():
    import ezc3d

    from lfdia_drake.common import rotations as rot
    from lfdia_drake.demonstration.c3d_import import read_c3d_demonstration

    rate, t = 100.0, np.arange(0, 60.0, 0.01)
    markers_B = np.array([[0, 0, 0], [0.12, 0, 0], [0.03, 0.09, 0], [0.05, 0.04, 0.07]])
    p = np.stack([0.4 + 0.1 * np.cos(t), -0.2 + 0.1 * np.sin(t), 0.3 + 0.05 * np.sin(2 * t)], axis=1)
    q = rot.from_axis_angle(np.broadcast_to([0.0, 0.6, 0.8], (len(t), 3)), 0.8 * np.sin(0.5 * t))
    P = np.einsum("nij,kj->nki", rot.to_rotation_matrix(q), markers_B) + p[:, None]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["M1", "M2", "M3", "M4"]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    data = np.ones((4, 4, len(t)))
    data[:3] = np.transpose(P * 1000, (2, 1, 0))
    c["data"]["points"] = data
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "m.c3d")
        c.write(path)
        t0 = time.perf_counter()
        demo = read_c3d_demonstration(path, {"device": ["M1", "M2", "M3", "M4"]})
        wall = time.perf_counter() - t0
    body = demo.bodies["device"]
    return wall, 1e3 * np.abs(body.positions - p).max(), float(np.degrees(rot.angle_between(body.quaternions, q)).max())


def _print_row(tag, name, label, r):
    hand = (f"{r['hand_surface_rms_mm']:>12.2f} {r['hand_volume_ratio']:>8.3f}"
            if r.get("hand_surface_rms_mm") is not None else f"{'-':>12} {'-':>8}")
    print(f"{tag:>8} {name:<10} {label:<11} {r['points']:>6} {r['parts']:>5} {r['surface_rms_mm']:>8.2f} "
          f"{r['volume_ratio']:>6.3f} {r['centre_mm']:>9.2f} {r['angle_deg']:>5.2f} {r['fit_cpu_s']:>6.3f} "
          f"{str(r['inflated_contains']):>8} | {hand}", flush=True)


def _combine(rows, how):
    """The mean, or the worst (largest error; the volume ratio farthest from 1), of several seeds' rows."""
    out = {}
    for key in ("points", "parts", "surface_rms_mm", "centre_mm", "angle_deg", "fit_cpu_s"):
        values = [r[key] for r in rows]
        out[key] = np.mean(values) if how == "mean" else max(values)
    vols = [r["volume_ratio"] for r in rows]
    out["volume_ratio"] = np.mean(vols) if how == "mean" else max(vols, key=lambda v: abs(v - 1))
    out["points"], out["parts"] = int(round(out["points"])), int(round(out["parts"]))
    out["inflated_contains"] = all(r["inflated_contains"] for r in rows)
    out["hand_surface_rms_mm"] = None
    return out


def main(argv=None):
    import argparse
    import time as _time

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true",
                        help="1 and 4 cameras with the priors only; no fit-option table")
    parser.add_argument("--seeds", default="1", help="sensor-noise seeds, comma-separated (default 1); with "
                        "several, each row is given per seed and then as mean and worst")
    parser.add_argument("--objects", default=None, help="only these objects (comma-separated, e.g. jig)")
    parser.add_argument("--cameras", default=None, help="only these rigs (comma-separated of 1, 1*, 2, 3, 4; "
                        "1*: one camera aimed at the object)")
    args = parser.parse_args(argv)
    seeds = [int(v) for v in args.seeds.split(",")]
    objects = None if args.objects is None else set(args.objects.split(","))
    cameras, modes = ((1, "1*", 4), (True,)) if args.short else ((1, "1*", 2, 3, 4), (True, False))
    if args.cameras is not None:
        cameras = tuple(v if v == "1*" else int(v) for v in args.cameras.split(","))
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    print(f"machine: {os.cpu_count()} cores, load {open('/proc/loadavg').read().split()[:3]}, "
          f"{_time.strftime('%Y-%m-%d %H:%M UTC', _time.gmtime())}")
    print("priors: free space along the camera rays + bench plane (fit-scene's default); "
          "points only: fit-scene --no-priors")
    print(f"{'cams':>8} {'object':<10} {'priors':<11} {'points':>6} {'parts':>5} {'surf mm':>8} {'vol':>6} {'centre mm':>9} "
          f"{'deg':>5} {'fit s':>6} {'contains':>8} | {'hand surf mm':>12} {'hand vol':>8}")
    print("cams 1*: one camera aimed at the object (the default rig's first camera, aimed at (0.4, -0.3), "
          "has part of the jig outside its image); seed: sensor noise")
    for n in cameras:
        for priors in modes:
            summary = {}
            for seed in seeds:
                for cams, name, r in scene_rows(1 if n == "1*" else n, priors, seed=seed, objects=objects,
                                                aimed=n == "1*"):
                    label = "ray+plane" if priors else "points only"
                    tag = f"{n}" + (f" s{seed}" if len(seeds) > 1 else "")
                    if r is None:
                        print(f"{tag:>6} {name:<10} {label:<11} not found")
                        continue
                    summary.setdefault(name, []).append(r)
                    _print_row(tag, name, label, r)
            if len(seeds) > 1:
                for name, rs in summary.items():
                    for how in ("mean", "worst"):
                        _print_row(f"{n} {how}", name, label, _combine(rs, how))
    if not args.short:
        print("\nfit options on the block (4 cameras, 15 % flying pixels, points only):")
        for residual, outliers, rms, cpu in method_rows():
            print(f"  residual {residual:<8} outliers {outliers:<5} surface RMS {rms:6.2f} mm  CPU {cpu:.3f} s")
    wall, dp, dq = c3d_row()
    print(f"\nC3D import, 60 s at 100 Hz, 4 markers: {wall:.2f} s wall; max error {dp:.2e} mm, {dq:.2e} deg")
    print(f"\nwhole run: {time.perf_counter() - t_wall:.0f} s wall, {time.process_time() - t_cpu:.0f} s CPU; "
          f"load {open('/proc/loadavg').read().split()[:3]}")


if __name__ == "__main__":
    main()
