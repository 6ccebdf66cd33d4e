"""A non-convex object standing on the bench cut at its concavities: prisms under the levels of its top.

One superquadric cannot follow a jig (a plate with a rim around a recess).
The published multi-superquadric recoveries split the points: recursively
by a cut plane where one fit leaves a large error (the hierarchical EMS of
Liu et al., CVPR 2022; Chevalier et al., 2003), or at the concave creases
of the surface (Leonardis, Jaklic and Solina, 1997, recover-and-select),
or, from a volume (an SDF), by carving connected regions that one shape
each fills (Marching-Primitives, Liu et al., CVPR 2023). A recursive cut of
the points alone measured badly here: a cut's sides are judged by their own
fits, whose thin slabs and partial views a few points leave loose, and it
cost 3 s for the jig.

What the cameras give for an object on the bench is nearer to the volume
Marching-Primitives starts from: looking down, they see its top surface,
and everything from the bench up to that top is solid (no overhang: a cell's
objects stand on the bench). So the object's *top levels* (the heights where
many points lie: the rim's top and the recess floor of a jig) cut it at its
concavities. :func:`stepped_parts` finds them from the points' heights,
maps the top onto a grid in the object's footprint frame (the minimum-area
rectangle of the points seen from above), labels each cell with the
highest level seen in it, and covers the cells of each level, highest
first, by the fewest largest rectangles inside the region at or above it
(the plate under a rim is as solid as the recess floor: the plate's
rectangle covers the whole footprint, overlapping the rims). Each rectangle
is a prism from the bench to its level: a :class:`Part` whose box starts
its superquadric fit, and whose points are those nearest its faces
(:func:`assign_points`). A top with one level is a convex object's: None.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.common.rotations import from_rotation_matrix

#: the height map's cell (m): a 4 mm voxel grid turned against it leaves no 6 mm cell of a seen top empty
CELL_M = 0.006


@dataclasses.dataclass(frozen=True)
class Part:
    """A prism standing on the bench: the box ``lo``-``hi`` (3,) m in the frame ``R_WF`` (3, 3) at ``p_WF``
    (3,) m (F's z along the bench normal, its origin on the bench plane); ``level`` its top's height (m)."""

    lo: np.ndarray
    hi: np.ndarray
    R_WF: np.ndarray
    p_WF: np.ndarray
    level: float

    def start(self, eps=(0.1, 0.1)) -> np.ndarray:
        """The part's box as a parameter vector of :func:`lfdia_drake.perception.superquadric_fit.fit_superquadric`
        (log half sizes, eps1, eps2, centre, rotation vector)."""
        from scipy.spatial.transform import Rotation

        half = np.maximum(0.5 * (self.hi - self.lo), 2e-3)
        centre = self.p_WF + self.R_WF @ (0.5 * (self.lo + self.hi))
        return np.concatenate([np.log(half), eps, centre, Rotation.from_matrix(self.R_WF).as_rotvec()])

    @property
    def q_WF(self) -> np.ndarray:
        return from_rotation_matrix(self.R_WF)

    def rays_near(self, free, reach_m: float) -> np.ndarray:
        """Mask of the segments of ``free`` (:class:`lfdia_drake.perception.free_space.FreeRays`) that pass
        within ``reach_m`` of the part's box."""
        centre = self.p_WF + self.R_WF @ (0.5 * (self.lo + self.hi))
        return free.in_frame(centre, self.R_WF).crossing_box(0.5 * (self.hi - self.lo) + reach_m)

    def box_distance(self, p_W) -> np.ndarray:
        """Signed distance (m, + outside) of points (n, 3) to the part's box."""
        local = (np.asarray(p_W, float) - self.p_WF) @ self.R_WF
        c, h = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)
        q = np.abs(local - c) - h
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)


def footprint_frame(p_W, plane) -> tuple:
    """(R_WF (3, 3), p_WF (3,)) of the minimum-area rectangle of the points seen from above the plane:
    F's z along the normal, x and y along the rectangle's sides, the origin on the plane below its centre.

    The smallest rectangle about the convex hull has a side on one of the hull's edges (Freeman and
    Shapira, 1975): every edge's direction is tried."""
    from scipy.spatial import ConvexHull

    n, d = plane
    n = np.asarray(n, float)
    x0 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    x0 /= np.linalg.norm(x0)
    B = np.column_stack([x0, np.cross(n, x0)])
    flat = np.asarray(p_W, float) @ B
    hull = flat[ConvexHull(flat).vertices]
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2)
    best = None
    for a in np.unique(np.round(angles, 4)):
        c, s = np.cos(a), np.sin(a)
        uv = hull @ np.array([[c, -s], [s, c]])
        area = float(np.prod(np.ptp(uv, axis=0)))
        if best is None or area < best[0]:
            best = (area, a, 0.5 * (uv.min(axis=0) + uv.max(axis=0)))
    _, a, mid = best
    c, s = np.cos(a), np.sin(a)
    R2 = np.array([[c, -s], [s, c]])
    R = np.column_stack([B @ R2, n])
    centre = B @ (R2 @ mid)
    p_WF = centre + n * (d - centre @ n)
    return R, p_WF


def facing_up(p_W, normal, *, neighbours: int = 12, min_cos: float = 0.9) -> np.ndarray:
    """Mask (n,) of the points on a face whose normal is within ``acos(min_cos)`` of ``normal``: the
    smallest principal axis of each point's ``neighbours`` nearest (a local plane's normal)."""
    from scipy.spatial import cKDTree

    p = np.asarray(p_W, float)
    k = min(neighbours, len(p))
    _, idx = cKDTree(p).query(p, k=k)
    q = p[idx] - p[idx].mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", q, q))
    return np.abs(vecs[:, :, 0] @ np.asarray(normal, float)) > min_cos


def top_levels(height, *, noise_m: float, min_points: int, bin_m: float = 0.001, smooth_m: float = 0.002,
               contrast: float = 3.0) -> list:
    """Heights (m) where the points of faces looking up crowd: an object's flat tops, lowest first.

    ``height`` (n,) m above the bench of the upward-facing points. A level is
    a peak of their histogram (``bin_m`` bins summed over ``+-smooth_m``: the
    4 mm voxels of the segmentation alias the heights with that period) with
    at least ``min_points`` and ``contrast`` times the least count between it
    and every level kept before it (most points first), at least
    ``2 noise_m + 2 mm`` from them.
    """
    h = np.asarray(height, float)
    if len(h) == 0:
        return []
    edges = np.arange(float(h.min()) - smooth_m, float(h.max()) + smooth_m + bin_m, bin_m)
    counts, _ = np.histogram(h, edges)
    k = max(0, int(round(smooth_m / bin_m)))
    window = np.convolve(counts, np.ones(2 * k + 1), mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    kept = []
    for i in np.argsort(-window, kind="stable"):
        if window[i] < min_points:
            break
        if any(abs(i - j) * bin_m < 2 * noise_m + 0.002 for j in kept):
            continue
        if all(window[i] >= contrast * window[min(i, j):max(i, j) + 1].min() for j in kept):
            kept.append(i)
    return sorted(float(np.median(h[np.abs(h - centres[i]) <= smooth_m + 0.5 * bin_m])) for i in kept)


def _largest_rectangle(allowed: np.ndarray, wanted: np.ndarray, slack: float = 0.05, unknown=None,
                       unknown_cost: float = 0.5):
    """(r0, r1, c0, c1) (half-open cell ranges) of the rectangle with the most ``wanted`` cells (the larger on a
    tie) of those whose cells are ``allowed`` but for a ``slack`` fraction (a ragged edge of the height map),
    or None; every rectangle is tried through 2-D prefix sums."""
    rows, cols = allowed.shape

    def prefix(m):
        s = np.zeros((rows + 1, cols + 1))
        s[1:, 1:] = np.cumsum(np.cumsum(m, axis=0), axis=1)
        return s

    unknown = np.zeros_like(allowed) if unknown is None else unknown & ~allowed
    A, W, U = prefix(allowed.astype(float)), prefix((wanted & allowed).astype(float)), prefix(unknown.astype(float))
    r0, r1 = np.triu_indices(rows + 1, 1)
    c0, c1 = np.triu_indices(cols + 1, 1)
    a, b, c, d = r0[:, None], r1[:, None], c0[None], c1[None]  # every row range against every column range
    area = (b - a) * (d - c)
    unseen = U[b, d] - U[a, d] - U[b, c] + U[a, c]
    bad = area - (A[b, d] - A[a, d] - A[b, c] + A[a, c]) - unseen
    ok = bad <= slack * area
    # a cell no camera saw (neither a point nor a ray through it) may lie inside, at a cost: a rim's stretch
    # that every view missed is bridged, but no rectangle reaches out into what nobody saw for nothing
    got = np.where(ok, W[b, d] - W[a, d] - W[b, c] + W[a, c] - bad - unknown_cost * unseen, -1.0)
    i, j = np.unravel_index(int(np.argmax(got * 1e6 + area * ok)), got.shape)
    best, best_key = (int(r0[i]), int(r1[i]), int(c0[j]), int(c1[j])), (float(got[i, j]), 0.0)
    return best if best_key[0] > 0 else None


def stepped_parts(p_W, plane, *, noise_m: float, cell_m: float = CELL_M, min_points: int = 40,
                  min_cells: int = 8, max_parts: int = 8, probe_points: int = 800, free=None) -> list | None:
    """Prisms (:class:`Part`) under the levels of the top of an object standing on the plane, or None
    when its top has one level (a convex object's) or no rectangle is left.

    ``cell_m`` is the grid's cell (m); a level's cells fewer than
    ``min_cells`` after the higher levels' rectangles are left uncovered
    (the fits' faces are placed by the points, the grid only starts them).
    """
    from scipy.ndimage import binary_closing, binary_fill_holes

    n, d = plane
    p = np.asarray(p_W, float)
    height = p @ np.asarray(n, float) - d
    if len(p) > 2 * probe_points:
        # most objects are convex, with one level: a seeded sample tells (a 60 cm wall's 8,000 points took
        # 50 ms), the whole cloud then places the levels
        probe = np.random.default_rng(0).choice(len(p), probe_points, replace=False)
        scale = probe_points / len(p)
        if len(top_levels(height[probe][facing_up(p[probe], n)], noise_m=noise_m,
                          min_points=max(10, int(min_points * scale)))) < 2:
            return None
    up = facing_up(p, n)
    levels = top_levels(height[up], noise_m=noise_m, min_points=min_points)
    if len(levels) < 2:
        return None
    R, p_WF = footprint_frame(p, plane)
    local = (p - p_WF) @ R
    lo = np.percentile(local[:, :2], 0.5, axis=0)
    cells = np.floor((local[:, :2] - lo) / cell_m).astype(int)
    keep = np.all(cells >= 0, axis=1)
    shape = tuple(cells[keep].max(axis=0) + 1)
    cells = np.clip(cells, 0, np.array(shape) - 1)
    # each cell's label: the highest level with at least a third of the cell's points near a level
    near = (np.abs(height[:, None] - np.asarray(levels)[None]) < 3 * noise_m) & up[:, None]
    counts = np.zeros(shape + (len(levels),))
    np.add.at(counts, (cells[:, 0], cells[:, 1]), near.astype(float))
    seen = counts.sum(axis=2) > 0
    strong = counts >= np.maximum(1.0, counts.max(axis=2, keepdims=True) / 3)
    label = np.where(seen, len(levels) - 1 - np.argmax(strong[:, :, ::-1], axis=2), -1)
    # cells no camera saw inside the footprint (a rim's shadow on the floor): at least the lowest level
    occupied = np.bincount(cells[:, 0] * shape[1] + cells[:, 1], minlength=shape[0] * shape[1]).reshape(shape) > 0
    # a closing bridges the cells the voxels' grid, rotated against this one, left empty
    footprint = binary_fill_holes(binary_closing(np.pad(occupied, 1), np.ones((3, 3)))[1:-1, 1:-1] | occupied)
    label = _filled(label, footprint)
    unknown = None
    if free is not None:
        rays = free() if callable(free) else free
        unknown = ~footprint & ~_crossed_low(rays, R, p_WF, lo, cell_m, shape, levels[0] - 2 * noise_m)
    # what is left of a level after its rectangles is a ragged edge when fewer than 4 % of the footprint's cells
    min_cells = max(min_cells, int(0.04 * footprint.sum()))
    parts, covered = [], np.zeros(shape, bool)
    for k in range(len(levels) - 1, -1, -1):
        allowed = label >= k
        while len(parts) < max_parts:
            wanted = allowed & ~covered
            if wanted.sum() < min_cells:
                break
            rect = _largest_rectangle(allowed, wanted, unknown=unknown)
            if rect is None:
                break
            r0, r1, c0, c1 = rect
            new = int(wanted[r0:r1, c0:c1].sum())
            covered[r0:r1, c0:c1] = True
            if new < min_cells or new < 0.1 * (r1 - r0) * (c1 - c0) or min(r1 - r0, c1 - c0) < 2:
                continue  # a sliver, or a rectangle over what others cover: a ragged edge of the height map
            box_lo = np.array([lo[0] + r0 * cell_m, lo[1] + c0 * cell_m, 0.0])
            box_hi = np.array([lo[0] + r1 * cell_m, lo[1] + c1 * cell_m, levels[k]])
            parts.append(Part(lo=box_lo, hi=box_hi, R_WF=R, p_WF=p_WF, level=levels[k]))
    stepped_parts.last_label = label  # for the plots and tests
    return parts if len(parts) >= 2 else None


def _crossed_low(rays, R, p_WF, lo, cell_m: float, shape, height_m: float, samples: int = 6) -> np.ndarray:
    """Mask of the grid's cells that a free ray crosses below ``height_m`` (m above the bench): seen empty."""
    crossed = np.zeros(shape, bool)
    if rays is None or len(rays) == 0 or height_m <= 0:
        return crossed
    local = rays.in_frame(p_WF, R)
    oz, uz = local.origins[:, 2], local.directions[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (height_m - oz) / uz, (0.0 - oz) / uz
    t0 = np.fmax(np.fmin(ta, tb), local.t_near)
    t1 = np.fmin(np.fmax(ta, tb), local.t_far)
    keep = np.flatnonzero(t1 > t0)
    for f in (np.arange(samples) + 0.5) / samples:
        q = local.at_index(keep, t0[keep] + f * (t1[keep] - t0[keep]))
        cells = np.floor((q[:, :2] - lo) / cell_m).astype(int)
        inside = np.all((cells >= 0) & (cells < np.array(shape)), axis=1)
        crossed[cells[inside, 0], cells[inside, 1]] = True
    return crossed


def _filled(label: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """The labels with the footprint's unseen cells (-1: a rim's shadow on the floor, a voxel gap) at the
    lowest level (of the shapes the views allow, the smallest), then each cell the commonest label of its
    3 x 3 (the lower on a tie: a lone cell of another level, or a gap in a rim's top, is the height map's noise)."""
    out = np.where(footprint & (label < 0), 0, label)
    padded = np.pad(out, 1, constant_values=-1)
    votes = np.zeros(out.shape + (int(out.max()) + 1,))
    for dr in range(3):
        for dc in range(3):
            window = padded[dr:dr + out.shape[0], dc:dc + out.shape[1]]
            for k in range(votes.shape[2]):
                votes[..., k] += window == k
    return np.where(footprint, np.argmax(votes, axis=2), -1)


def assign_points(p_W, distances, *, tie_m: float, reach_m: float, outside_m: float = 5e-4) -> list:
    """Index arrays: per part the points nearest it (``distances`` (parts, n) m, + outside), and those within
    ``tie_m`` of their least that lie inside it or on it (at most ``outside_m`` out); none farther than
    ``reach_m`` from every part (outliers).

    A point on a face two parts share (a jig's outer face, rim above and
    plate below; a rim's top where two rims overlap at a corner) goes to
    both; a point on one rim's top just past another rim's end goes to its
    own only (taken by both, it would draw the other rim's top on over the
    recess).
    """
    D = np.asarray(distances, float)
    A = np.abs(D)
    best = A.min(axis=0)
    return [np.flatnonzero(((A[k] <= best) | ((A[k] <= best + tie_m) & (D[k] <= outside_m))) & (A[k] < reach_m))
            for k in range(len(D))]


def unseen_face_offsets(radii, p_S_points, rays_S, *, noise_m: float, min_points: int = 8,
                        max_move_m: float = 0.005) -> np.ndarray:
    """Outward moves (2, 2) m of the +-x and +-y faces (rows x, y; columns -, +) of a box-like part that no
    point lies on: half the gap to the nearest free ray past the face.

    A face no camera saw is bounded inside by the last point seen on the
    neighbouring face (the smallest-shape prior puts it there) and outside
    by the first ray that passed it; on one camera's view of a far rim's
    top, 0 to 4 mm apart (a pixel's footprint on a surface seen at 36 deg).
    The face's true place is anywhere between (uniformly): the middle is the
    unbiased estimate. ``p_S_points`` (n, 3) and the rays
    (:class:`lfdia_drake.perception.free_space.FreeRays`) are in the part's
    frame, ``radii`` its half sizes (m). A face with ``min_points`` within
    ``2 noise_m`` of its plane was seen and stays; a move is capped at ``max_move_m``.
    """
    r = np.asarray(radii, float)
    moves = np.zeros((2, 2))
    for axis in range(2):
        other = [j for j in range(3) if j != axis]
        on_face_area = np.all(np.abs(p_S_points[:, other]) <= r[other] - 2 * noise_m, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            # the part of every segment inside the slab of the two other axes: t in [ta, tb]
            lo_t, hi_t = rays_S.t_near.copy(), rays_S.t_far.copy()
            for j in other:
                a = (-r[j] - rays_S.origins[:, j]) / rays_S.directions[:, j]
                b = (r[j] - rays_S.origins[:, j]) / rays_S.directions[:, j]
                lo_t = np.fmax(lo_t, np.fmin(a, b))
                hi_t = np.fmin(hi_t, np.fmax(a, b))
        inside = hi_t > lo_t
        x_a = rays_S.origins[inside, axis] + lo_t[inside] * rays_S.directions[inside, axis]
        x_b = rays_S.origins[inside, axis] + hi_t[inside] * rays_S.directions[inside, axis]
        for col, sign in enumerate((-1.0, 1.0)):
            face = sign * p_S_points[:, axis]
            if np.count_nonzero(on_face_area & (np.abs(face - r[axis]) < 2 * noise_m)) >= min_points:
                continue
            near = np.minimum(sign * x_a, sign * x_b) - r[axis]  # how far past the face each ray stays
            gaps = near[near > -5e-4]
            if len(gaps):
                moves[axis, col] = float(np.clip(0.5 * gaps.min(), 0.0, max_move_m))
    return moves
