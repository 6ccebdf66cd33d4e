"""A cell's point cloud to named superquadrics in the scenario's own format (thesis 7.2.4).

:func:`fit_scene` segments the cloud (:mod:`.segmentation`), fits one
superquadric per object (:mod:`.superquadric_fit`) and inflates each so
that the points it explains lie inside it: the field then keeps the arm
off everything that was seen. Objects are named after the nearest
hand-written shape of the scenario when one is given (so that
``lfdia reproduce --scene-from`` replaces it), else ``object_1``, ...
:func:`write_shapes` saves them as YAML (schema ``fitted-scene``) with a
``superquadrics:`` list as in a scenario file and a ``fit_report``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import yaml

from lfdia_drake.common.atomic_io import atomic_write_text
from lfdia_drake.common.errors import PointCloudError, SchemaError
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.perception import segmentation as seg
from lfdia_drake.perception.superquadric_fit import (SuperquadricFit, fit_superquadric, inflated_to_contain,
                                                     one_blas_thread)

SCHEMA = {"name": "fitted-scene", "version": 1}
#: fit_stepped's defaults: one assignment of the points (a second, to the fitted surfaces, moved the jig's
#: surface error by under 0.1 mm at twice the time) and at most 300 points per part
ROUNDS = 1
MAX_POINTS = 300


# the smallest exponent of a fitted shape in a scene: that of the scenarios' hand-written boxes (block,
# wall, post, bar), whose fields the example task's gains were tuned on
FIELD_MIN_EPS = 0.1


@dataclasses.dataclass(frozen=True)
class SegmentationSettings:
    """Segmentation parameters (m): voxel edge, plane tolerance and clearance, cluster link, robot margin."""

    voxel_m: float = 0.004
    plane_tolerance_m: float = 0.004
    plane_clearance_m: float = 0.006
    link_m: float = 0.012
    min_points: int = 60
    robot_margin_m: float = 0.02
    #: an object whose fit leaves an RMS surface distance above this (m) is split in two, recursively
    split_rms_m: float = 0.0015
    max_parts: int = 8


@dataclasses.dataclass
class FittedObject:
    """One object: its ``name``, the raw ``fit``, the ``shape`` used (inflated), its points and time (s)."""

    name: str
    fit: SuperquadricFit
    shape: SuperquadricFit
    points: np.ndarray
    seconds: float
    part_of: str | None = None

    def report(self) -> dict:
        part = {} if self.part_of is None else {"part_of": self.part_of}
        return {"name": self.name, **part, "points_used": int(len(self.points)),
                "rms_radial_residual_m": float(self.fit.rms_radial_m),
                "rms_surface_distance_m": float(self.fit.rms_distance_m),
                "inlier_fraction": float(self.fit.inlier_fraction),
                "volume_m3": float(self.shape.volume_m3), "fitted_volume_m3": float(self.fit.volume_m3),
                "inflation": float(self.shape.radii[0] / self.fit.radii[0]), "seconds": float(self.seconds)}

    def superquadric_entry(self) -> dict:
        s = self.shape
        part = {} if self.part_of is None else {"part_of": self.part_of}
        return {"name": self.name, **part, "role": "obstacle", "a": float(s.radii[0]), "b": float(s.radii[1]),
                "c": float(s.radii[2]), "eps1": float(s.eps[0]), "eps2": float(s.eps[1]),
                "position": [float(v) for v in s.p_WS], "quaternion": [float(v) for v in s.q_WS]}


@dataclasses.dataclass
class SceneFit:
    objects: list
    plane: tuple
    counts: dict


def fit_scene(p_W, *, robot_spheres=None, references=None, settings: SegmentationSettings = SegmentationSettings(),
              noise_m: float = 0.002, inflate: bool = True, progress=None, views=None, visibility: bool = True,
              support: bool = True) -> SceneFit:
    """Objects of a cell's cloud ``p_W`` (n, 3) m, each fitted with one superquadric.

    Parameters
    ----------
    robot_spheres : (centres (G, 3) m, radii (G,) m), optional
        The robot's covering spheres at the configuration it had when the
        cloud was taken; points inside them (plus the margin) are dropped.
    references : dict name -> position (3,) m, optional
        Hand-written shapes: an object whose centre is within 0.1 m of
        one takes its name.
    progress : callable(str), optional
        Told what is being done (one line per object).
    views : list of :class:`lfdia_drake.perception.free_space.View`, optional
        The raw points of each camera with its centre: with ``visibility``
        the space the cameras saw through bounds each fit (a partial view
        no longer makes an object deeper than it is).
    support : bool
        An object whose lowest points are within the plane clearance of the
        bench is fitted with its lowest point on the bench plane.
    """
    with one_blas_thread():
        return _fit_scene(p_W, robot_spheres=robot_spheres, references=references, settings=settings,
                          noise_m=noise_m, inflate=inflate, progress=progress, views=views, visibility=visibility,
                          support=support)


def _fit_scene(p_W, *, robot_spheres, references, settings, noise_m, inflate, progress, views, visibility,
               support) -> SceneFit:
    p = np.asarray(p_W, float)
    counts = {"points": int(len(p))}
    p = seg.voxel_downsample(p, settings.voxel_m)
    counts["downsampled"] = int(len(p))
    plane = seg.dominant_plane(p, tolerance_m=settings.plane_tolerance_m)
    p = p[seg.above_plane(p, plane, clearance_m=settings.plane_clearance_m)]
    counts["above_plane"] = int(len(p))
    if robot_spheres is not None:
        p = p[seg.outside_robot(p, *robot_spheres, margin_m=settings.robot_margin_m)]
    counts["outside_robot"] = int(len(p))
    clusters = seg.euclidean_clusters(p, link_m=settings.link_m, min_points=settings.min_points)
    for view in (views or []) if visibility else []:
        view.tree  # built once for all the objects' free rays (scene work, like the segmentation)
    counts["objects"] = len(clusters)
    objects, taken = [], set()
    for k, idx in enumerate(clusters):
        t0 = time.process_time()
        pts = p[idx]

        def fit_one(q, rests=None, part=False, rays=True):
            return _fit_object(q, plane, views if visibility and rays else None, support=support, noise_m=noise_m,
                               gap_m=settings.plane_clearance_m + 3 * noise_m, rests=rests, part=part)

        # an object on the bench whose top has several levels (a jig's rim and recess floor) is cut at them
        # into prisms; else one superquadric, split recursively if it does not explain the points
        rays = {}

        def object_rays(q=pts):  # the free rays about the object, gathered once (only if it is cut)
            if "free" not in rays:
                rays["free"] = (_free_rays_about(q, plane, views, noise_m=noise_m, part=True, far=False)
                                if views and visibility else None)
            return rays["free"]

        stepped = (_stepped(pts, plane, settings, noise_m, object_rays) if support and settings.max_parts > 1
                   else None)
        if stepped is not None:
            parts = fit_stepped(pts, stepped, plane, views if visibility else None, noise_m=noise_m,
                                gap_m=settings.plane_clearance_m + 3 * noise_m, free=object_rays())
            centre = np.mean(pts, axis=0)
        else:
            whole, parts = _fit_or_split(pts, fit_one, plane, settings, split_rays=bool(views and visibility))
            centre = whole.p_WS
        name = _name(centre, references or {}, taken) or f"object_{k + 1}"
        taken.add(name)
        seconds = (time.process_time() - t0) / len(parts)
        for j, (fit, q) in enumerate(parts):
            shape = scene_shape(fit, q, noise_m=noise_m) if inflate else fit
            objects.append(FittedObject(name=name if len(parts) == 1 else f"{name}_{j + 1}", fit=fit, shape=shape,
                                        points=q, seconds=seconds, part_of=None if len(parts) == 1 else name))
        if progress is not None:
            rms = np.sqrt(np.mean([f.rms_distance_m**2 for f, _ in parts]))
            progress(f"fitted {name}: {len(pts)} points, {len(parts)} superquadric(s), RMS {rms * 1e3:.1f} mm")
    return SceneFit(objects=objects, plane=plane, counts=counts)


def scene_shape(fit: SuperquadricFit, p_W, *, noise_m: float) -> SuperquadricFit:
    """The superquadric a scene uses for ``fit`` of the points ``p_W`` (n, 3) m: the fit inflated until it
    contains the points, by at least the prior noise ``noise_m`` plus 2 mm (where no camera looked, the
    face is at the last point seen). An exponent below :data:`FIELD_MIN_EPS` is rounded up to it first,
    and the rounded shape grown until it contains the sharp fit's surface as well (its corners stand for
    the object's, which the points may not reach).

    A box's fit comes out at eps near 0.02, whose field turns its normal across an edge within a
    millimetre; the coupling then holds a carried part back at the edge (the example's ``move`` stalled
    136 mm from its goal beside the fitted block, not beside the same block at eps 0.1).
    """
    floor = noise_m + 0.002
    if np.all(fit.eps >= FIELD_MIN_EPS):
        return inflated_to_contain(fit, p_W, min_offset_m=floor)
    corners = Superquadric.make(fit.radii, fit.eps, fit.p_WS, fit.q_WS).surface_points().reshape(-1, 3)
    rounded = dataclasses.replace(fit, eps=np.maximum(fit.eps, FIELD_MIN_EPS))
    return inflated_to_contain(rounded, p_W, min_offset_m=floor, must_contain=corners)


def _fit_or_split(pts, fit_one, plane, settings, *, split_rays: bool) -> tuple:
    """(the whole object's fit, [(fit, points)]): one superquadric, or the parts :func:`split_object` cuts it
    into."""
    whole = fit_one(pts)
    if settings.max_parts > 1 and split_rays and _rms_all(whole, pts) > settings.split_rms_m:
        # one superquadric does not explain it: a non-convex object, whose own rays (to a recess's floor)
        # say what its points do not; fitted again with all of them, in whose frame it is cut
        whole = fit_one(pts, part=True)
    if settings.max_parts <= 1:
        return whole, [(whole, pts)]
    return whole, split_object(pts, whole, fit_one, plane=plane, rms_m=settings.split_rms_m,
                               max_parts=settings.max_parts, min_points=settings.min_points)


def _stepped(pts, plane, settings, noise_m, free=None):
    """The prisms of :func:`lfdia_drake.perception.stepped_parts.stepped_parts` for an object standing on
    the bench (its lowest point within the plane clearance and 3 noise of it), else None."""
    from lfdia_drake.perception.stepped_parts import stepped_parts

    n, d = plane
    if float(np.min(pts @ n - d)) > settings.plane_clearance_m + 3 * noise_m or len(pts) < 3 * settings.min_points:
        return None
    return stepped_parts(pts, plane, noise_m=noise_m, min_points=settings.min_points, max_parts=settings.max_parts,
                         free=free)


def fit_stepped(pts, prisms, plane, views, *, noise_m: float, gap_m: float, rounds: int = ROUNDS,
                max_points: int = MAX_POINTS, free=None) -> list:
    """(fit, points) per prism of a stepped object (:mod:`lfdia_drake.perception.stepped_parts`).

    Each point goes to the prisms whose faces are nearest it (hard EM
    assignment, as the multi-superquadric EMS assigns points to the shape
    that explains them best); each prism's superquadric is fitted to its
    points from the prism's box, standing on the bench, with the free space
    of the rays near it; then the points are assigned again to the fitted
    surfaces and the fits run again from where they are (``rounds``).
    """
    from lfdia_drake.perception.stepped_parts import CELL_M, assign_points

    cell = CELL_M
    # the rays about the whole object, gathered once; each prism takes those that pass within 3 cm of its box
    if free is None and views:
        free = _free_rays_about(pts, plane, views, noise_m=noise_m, part=True, far=False)
    distances = np.array([prism.box_distance(pts) for prism in prisms])
    members = assign_points(pts, distances, tie_m=noise_m, reach_m=cell + 3 * noise_m)
    starts = [prism.start() for prism in prisms]
    fits = [None] * len(prisms)
    for r in range(rounds):
        for k, idx in enumerate(members):
            if len(idx) < 30:  # a prism with too few points of its own to fit (a hidden corner) is dropped
                continue
            mine = None if free is None else free.take(np.flatnonzero(
                prisms[k].rays_near(free, 0.03) if fits[k] is None else _rays_near_fit(free, fits[k], 0.03)))
            fits[k] = _fit_object(pts[idx], plane, views, support=True, noise_m=noise_m, gap_m=gap_m, rests=True,
                                  part=True, start=starts[k] if fits[k] is None else _as_start(fits[k]),
                                  max_eps2=1.0, max_points=max_points, free=mine, em_iterations=2)
        if r + 1 < rounds:
            distances = np.array([_distances(f, pts) if f is not None else prism.box_distance(pts)
                                  for f, prism in zip(fits, prisms)])
            members = assign_points(pts, distances, tie_m=noise_m, reach_m=3 * noise_m + 0.002)
    if free is not None:
        # a face is seen when any of the object's points lie on it (a rim's end on the jig's outer face went
        # to the rim across it)
        fits = [f if f is None else _unseen_faces_halfway(f, pts, free, noise_m) for f in fits]
    return [(f, pts[idx]) for f, idx in zip(fits, members) if f is not None]


def _unseen_faces_halfway(fit: SuperquadricFit, pts, free, noise_m: float) -> SuperquadricFit:
    """The fit with each side face no point lies on moved out halfway to the free space
    (:func:`lfdia_drake.perception.stepped_parts.unseen_face_offsets`)."""
    from lfdia_drake.common.rotations import to_rotation_matrix
    from lfdia_drake.perception.stepped_parts import unseen_face_offsets

    R = to_rotation_matrix(fit.q_WS)
    near = free.take(np.flatnonzero(_rays_near_fit(free, fit, 0.01)))
    moves = unseen_face_offsets(fit.radii, (pts - fit.p_WS) @ R, near.in_frame(fit.p_WS, R), noise_m=noise_m)
    radii, centre = fit.radii.copy(), np.zeros(3)
    for axis in range(2):
        radii[axis] += 0.5 * (moves[axis, 0] + moves[axis, 1])
        centre[axis] = 0.5 * (moves[axis, 1] - moves[axis, 0])
    return dataclasses.replace(fit, radii=radii, p_WS=fit.p_WS + R @ centre)


def _rays_near_fit(free, fit: SuperquadricFit, reach_m: float) -> np.ndarray:
    """Mask of the free rays that pass within ``reach_m`` of the box of a fit (its half sizes)."""
    from lfdia_drake.common.rotations import to_rotation_matrix

    return free.in_frame(fit.p_WS, to_rotation_matrix(fit.q_WS)).crossing_box(fit.radii + reach_m)


def _as_start(fit: SuperquadricFit) -> np.ndarray:
    from lfdia_drake.common.rotations import to_rotation_matrix
    from scipy.spatial.transform import Rotation

    return np.concatenate([np.log(fit.radii), fit.eps, fit.p_WS,
                           Rotation.from_matrix(to_rotation_matrix(fit.q_WS)).as_rotvec()])


def _distances(fit: SuperquadricFit, pts) -> np.ndarray:
    """First-order surface distance (m, + outside) of points to a fit."""
    from lfdia_drake.common.rotations import to_rotation_matrix
    from lfdia_drake.fields.superquadric import GaugeParams
    from lfdia_drake.perception.superquadric_fit import _surface_distance

    p_S = (np.asarray(pts, float) - fit.p_WS) @ to_rotation_matrix(fit.q_WS)
    return _surface_distance(p_S, GaugeParams(fit.radii, fit.eps))


def split_object(pts, fit: SuperquadricFit, fit_one, *, plane, rms_m: float, max_parts: int,
                 min_points: int, overlap_m: float = 0.005) -> list:
    """One object's points as (fit, points) parts when one superquadric does not explain them.

    Hierarchical splitting (Chevalier et al., 2003; the hierarchical EMS of
    Liu et al., 2022) of a cluster whose fit leaves an RMS surface distance
    (of all its points, each capped at 5 mm) above ``rms_m``: the points are cut in two by a plane across one of the
    whole fit's axes (:func:`_best_cut`), and each side again, while a
    side's points are farther than ``1.5 rms_m`` (RMS) from the faces of
    their own box and a cut lowers that by a tenth; then each part is
    fitted (``fit_one``). The cuts are chosen in the whole object's frame
    by the box distances, not by the parts' fits (a non-convex part's fit is
    no guide). The parts of an object standing on the bench stand on it too
    (a rim on the plate, which is solid down to the bench), so the union of
    the parts is the object: a non-convex jig comes out as its rims and the
    plate between them. The parts are kept if they explain the points better
    than the one fit.
    """
    if _rms_all(fit, pts) <= rms_m or len(pts) < 2 * min_points:
        return [(fit, pts)]
    from lfdia_drake.common.rotations import to_rotation_matrix

    n, dist = plane
    rests = float(np.min(pts @ n - dist)) < 0.02
    R = to_rotation_matrix(fit.q_WS)
    local = (pts - fit.p_WS) @ R
    up = int(np.argmax(np.abs(R.T @ n)))
    frame = (up, float(np.sign(R[:, up] @ n)), pts @ n - dist if rests else None)
    done, todo = [], [np.arange(len(pts))]
    while todo:
        idx = todo.pop(0)
        sse = _box_sse(local[idx], *_frame_take(frame, idx))
        if sse <= (1.5 * rms_m) ** 2 * len(idx) or len(done) + len(todo) + 2 > max_parts or len(idx) < 2 * min_points:
            done.append(idx)
            continue
        sides = _best_cut(local[idx], (up, frame[1], None if frame[2] is None else frame[2][idx]), rests, min_points)
        if sides is None or sides[1] > 0.9 * sse:
            done.append(idx)
            continue
        todo.extend(idx[m] for m in sides[0])
    if len(done) == 1:
        return [(fit, pts)]
    # each part takes the points within overlap_m of its box as well: the cut faces are nobody's surface,
    # and a part fitted to its side alone stops short of the cut (the unseen-face prior) and leaves a gap
    grown = []
    for idx in done:
        lo, hi = np.percentile(local[idx], [1, 99], axis=0)
        grown.append(np.flatnonzero(np.all((local >= lo - overlap_m) & (local <= hi + overlap_m), axis=1)))
    parts = [(_part_fit(fit_one, pts[idx], rests), pts[idx]) for idx in grown]
    if sum(_rms_all(g, q) ** 2 * len(q) for g, q in parts) >= _rms_all(fit, pts) ** 2 * len(pts):
        return [(fit, pts)]
    return parts


def _part_fit(fit_one, q, rests: bool) -> SuperquadricFit:
    """A part's fit; one whose centre falls outside its points' box grown by 1 cm (the free space of a recess
    can push a small part's fit off its points: a jig's corner was fitted 5 cm outside it) is fitted again
    from its points and the bench alone."""
    fit = fit_one(q, rests=rests, part=True)
    if np.all((fit.p_WS >= q.min(axis=0) - 0.01) & (fit.p_WS <= q.max(axis=0) + 0.01)):
        return fit
    return fit_one(q, rests=rests, part=True, rays=False)


def _rms_all(fit: SuperquadricFit, pts, cap_m: float = 0.005) -> float:
    """RMS surface distance (m) of all the points, each capped at ``cap_m``: the fit's own RMS counts its
    inliers only, and one superquadric over a jig takes the recess floor's points for outliers."""
    from lfdia_drake.common.rotations import to_rotation_matrix
    from lfdia_drake.fields.superquadric import GaugeParams
    from lfdia_drake.perception.superquadric_fit import _surface_distance

    p_S = (np.asarray(pts, float) - fit.p_WS) @ to_rotation_matrix(fit.q_WS)
    d = _surface_distance(p_S, GaugeParams(fit.radii, fit.eps))
    return float(np.sqrt(np.mean(np.minimum(np.abs(d), cap_m) ** 2)))


def _frame_take(frame, idx):
    up, up_sign, height = frame
    return (None if height is None else height[idx]), up, up_sign


def _best_cut(local, frame, rests: bool, min_points: int, candidates: int = 19, min_width_m: float = 0.02):
    """(masks of the two sides, their squared box distance) of the best cut of ``local`` (fit frame), or None.

    The cut is across one of the fit's axes at one of ``candidates`` evenly
    spaced offsets and minimises the two sides' squared distances to their
    own boxes. An object on the bench is cut upright only, and its sides'
    boxes reach down to the bench: a thin horizontal slab has every point
    near a face, so a horizontal cut would always look good.
    """
    up, up_sign, height = frame
    best, best_sse = None, np.inf
    for axis in range(3):
        if rests and axis == up:
            continue
        lo, hi = np.percentile(local[:, axis], [1, 99])
        for cut in lo + (hi - lo) * np.arange(1, candidates + 1) / (candidates + 1):
            left = local[:, axis] < cut
            # no side thinner than min_width_m: every point of a thin slice is near one of its faces
            if min(left.sum(), (~left).sum()) < min_points or min(cut - lo, hi - cut) < min_width_m:
                continue
            sse = sum(_box_sse(local[m], None if height is None else height[m], up, up_sign) for m in (left, ~left))
            if sse < best_sse:
                best, best_sse = (left, ~left), sse
    return None if best is None else (best, best_sse)


def _box_sse(local, height, up: int, up_sign: float) -> float:
    """Squared distances (m^2) of points to the faces of their box (1-99 % extents) in the fit's frame;
    with ``height`` (above the bench, m) the box's bottom is the bench."""
    lo, hi = np.percentile(local, [1, 99], axis=0)
    if height is not None:
        drop = max(float(np.percentile(height, 1)), 0.0)
        if up_sign > 0:
            lo[up] -= drop
        else:
            hi[up] += drop
    gap = np.minimum(local - lo, hi - local)  # > 0 inside, per axis
    outside = np.linalg.norm(np.maximum(-gap, 0.0), axis=1)
    d = np.where(outside > 0, outside, np.maximum(gap.min(axis=1), 0.0))
    # truncated at 5 mm: a flying pixel inside the box must not count as much as a recess's floor
    return float(np.sum(np.minimum(d, 0.005) ** 2))


def _fit_object(pts, plane, views, *, support: bool, noise_m: float, gap_m: float, rests=None,
                part: bool = False, start=None, max_eps2=None, max_points: int = 600, free=None,
                em_iterations: int = 3) -> SuperquadricFit:
    """One object's fit with the priors the sensor gives: the seen-through space and the bench it stands on
    (``rests``: whether it stands on it; None: if its lowest point is within ``gap_m`` of it).

    A whole object's fit keeps a quarter of the rays that end on its own points (on a convex object they say
    what its points say); a ``part`` keeps them all: the rays to a jig's floor bound its rims' inner faces."""
    n, d = plane
    if rests is None:
        rests = float(np.min(pts @ n - d)) < gap_m
    rests = support and rests
    if free is None and views:
        free = _free_rays_about(pts, plane, views, noise_m=noise_m, part=part)
    # a whole object on the bench has a box's or a cylinder's section (eps2 <= 1); a part may be a corner's
    fit = fit_superquadric(pts, noise_m=noise_m, free_space=free, support_plane=plane if rests else None,
                           max_eps2=1.0 if rests and not part else max_eps2, start=start, max_points=max_points,
                           em_iterations=em_iterations)
    return fit if rests else resting_on(fit, plane, gap_m=gap_m)


def _free_rays_about(pts, plane, views, *, noise_m: float, part: bool, far: bool = True):
    """The free rays (:class:`lfdia_drake.perception.free_space.FreeRays`) a fit of the points ``pts`` uses.

    Every ray that passes near the object (a shape deeper than the object cuts those that graze its unseen
    edges: the points' box grown by 3 cm), and (``far``) a sample of those through the space a fit could
    reach at all (grown by the points' extent, the largest half size a fit may take); not below the bench.
    A whole object keeps a quarter of the rays that end on its own points, a ``part`` all of them.
    """
    from lfdia_drake.perception.free_space import FreeRays, free_rays

    lo, hi = pts.min(axis=0), pts.max(axis=0)
    boxes = [(lo - 0.03, hi + 0.03, 24000 // len(views))]
    if far:
        boxes.append((lo - np.max(hi - lo) - 0.01, hi + np.max(hi - lo) + 0.01, 3000 // len(views)))
    parts = []
    for b_lo, b_hi, max_rays in boxes:
        b_lo[2] = max(b_lo[2], _plane_height(plane, 0.5 * (b_lo + b_hi)))
        parts.append(free_rays(views, b_lo, b_hi, margin_m=3 * noise_m + 0.002, max_rays=max_rays,
                               surface=None if part else pts, surface_radius_m=2 * noise_m + 0.002))
    return FreeRays.concatenated(parts)


def _plane_height(plane, p) -> float:
    """World z (m) of the plane below the point ``p`` (its normal is near vertical)."""
    n, d = plane
    return float((d - n[0] * p[0] - n[1] * p[1]) / n[2])


def resting_on(fit: SuperquadricFit, plane: tuple, *, gap_m: float, max_tilt_deg: float = 10.0) -> SuperquadricFit:
    """The fit extended down to the bench plane when it stands on it.

    The plane's points are removed up to a clearance, so an object on the
    bench is seen without its lowest few millimetres and its fit floats
    above the bench by about that much. If one of the shape's axes is
    within ``max_tilt_deg`` of the plane's normal and the shape's lowest
    point is less than ``gap_m`` above the plane, the shape is stretched
    along that axis to reach the plane (its top stays where it was).
    """
    from lfdia_drake.common.rotations import to_rotation_matrix

    n, d = plane
    R = to_rotation_matrix(fit.q_WS)
    k = int(np.argmax(np.abs(R.T @ n)))
    if abs(R[:, k] @ n) < np.cos(np.radians(max_tilt_deg)):
        return fit
    height = float(fit.p_WS @ n - d)
    bottom = height - fit.radii[k]
    if not 0.0 < bottom < gap_m:
        return fit
    radii = fit.radii.copy()
    radii[k] += 0.5 * bottom
    return dataclasses.replace(fit, radii=radii, p_WS=fit.p_WS - 0.5 * bottom * n)


def _name(centre, references: dict, taken: set) -> str | None:
    best, best_d = None, 0.1
    for name, position in references.items():
        d = float(np.linalg.norm(np.asarray(position, float) - centre))
        if d < best_d and name not in taken:
            best, best_d = name, d
    return best


def write_shapes(path, scene: SceneFit, *, source: str) -> None:
    """Save the fitted shapes as YAML: ``schema``, ``source``, ``superquadrics`` (scenario format), ``fit_report``."""
    doc = {"schema": dict(SCHEMA), "source": source,
           "superquadrics": [o.superquadric_entry() for o in scene.objects],
           "fit_report": [o.report() for o in scene.objects],
           "segmentation": {"bench_plane": {"normal": [float(v) for v in scene.plane[0]],
                                            "offset_m": float(scene.plane[1])}, "counts": scene.counts}}
    atomic_write_text(path, "# lfdia fit-scene: superquadrics fitted to a point cloud (metres, quaternions w x y z)\n"
                      + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))


def read_shapes(path) -> list:
    """The ``superquadrics`` entries (dicts in the scenario's format) of a file :func:`write_shapes` wrote."""
    from lfdia_drake.common.atomic_io import check_schema

    from lfdia_drake.common.inputs import read_input_text

    try:
        doc = yaml.safe_load(read_input_text(path, what="--scene-from", error=SchemaError))
    except FileNotFoundError:
        raise PointCloudError(f"{path}: file not found") from None
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SchemaError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    check_schema(doc, schema=SCHEMA["name"], where=str(path))
    entries = doc.get("superquadrics")
    if not isinstance(entries, list) or not entries:
        raise SchemaError(f"{path}: 'superquadrics' must be a non-empty list")
    keys = {"name", "part_of", "role", "a", "b", "c", "eps1", "eps2", "position", "quaternion"}
    for k, e in enumerate(entries):
        if not isinstance(e, dict) or set(e) - keys or not {"name", "a", "b", "c", "eps1", "eps2", "position"} <= set(e):
            raise SchemaError(f"{path}: superquadrics[{k}] must have name, a, b, c, eps1, eps2, position "
                              f"(and optionally part_of, role, quaternion); got {e!r}")
    return entries
