"""What a depth camera knows besides its points: the space in front of them is empty.

Every measured point ``p`` was seen along the ray from the camera's centre
``c``: nothing solid lies on the segment from ``c`` to ``p`` short of the
noise. A partial view (one camera sees a box's front and top only) leaves
the depth of an object unobserved, and a least-squares fit to the visible
faces alone makes it deeper than it is; the rays that pass over and beside
the object to the bench behind it bound that depth. This is the visibility
(free-space) constraint of occlusion-aware shape fitting (e.g. the
"free-space violation" term of Bohg et al. and of KinectFusion-style
carving; in superquadric recovery, the visibility prior of Vezzani et al.
and Makhal et al.).

:func:`free_rays` keeps the parts of the views' rays inside a box around
one object, for :func:`lfdia_drake.perception.superquadric_fit.fit_superquadric`'s
``free_space``: there each ray's point deepest in the current shape is held
outside it. Rays to isolated points (flying pixels, which a depth
sensor puts at a random depth: one beyond an object would "carve" it) are
not used: a ray counts only when its end point has neighbours.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from lfdia_drake.common.errors import PointCloudError


@dataclasses.dataclass(frozen=True)
class View:
    """The points ``p_W`` (n, 3) m one camera measured and its optical centre ``p_WC`` (3,) m."""

    p_W: np.ndarray
    p_WC: np.ndarray

    def __post_init__(self):
        p = np.asarray(self.p_W, float)
        c = np.asarray(self.p_WC, float)
        if p.ndim != 2 or p.shape[1] != 3 or c.shape != (3,) or not np.all(np.isfinite(c)):
            raise PointCloudError(f"a view needs points (n, 3) and a finite camera centre (3,); "
                                  f"got {p.shape} and {c.shape}")
        p = p[np.all(np.isfinite(p), axis=1)]
        object.__setattr__(self, "p_W", p)
        object.__setattr__(self, "p_WC", c)
        # every ray's end, unit direction and length, once, in a seeded random order: each object's boxes
        # test them, and a box that a few thousand rays of a view's hundred thousands cross enough tests a
        # prefix of them (a uniform sample) instead of all
        shuffled = p[np.random.default_rng(0).permutation(len(p))]
        d = shuffled - c
        length = np.linalg.norm(d, axis=1)
        object.__setattr__(self, "_p", shuffled)
        object.__setattr__(self, "_length", length)
        object.__setattr__(self, "_u", d / np.maximum(length, 1e-12)[:, None])
        object.__setattr__(self, "_tree", None)
        object.__setattr__(self, "_solid", {})

    @property
    def tree(self) -> cKDTree:
        """A k-d tree of the view's points, built once: every object's rays ask it for their ends' neighbours."""
        if self._tree is None:
            object.__setattr__(self, "_tree", cKDTree(self.p_W))
        return self._tree

    def ends_have_neighbours(self, index, count: int, radius_m: float) -> np.ndarray:
        """Mask: has the end of each ray ``index`` (into the shuffled rays) at least ``count`` other points
        of the view within ``radius_m``? Asked once per ray and remembered: the fits of one object (a
        split jig's ten) and of its neighbours ask about the same rays."""
        known = self._solid.setdefault((count, radius_m), np.full(len(self._p), -1, np.int8))
        ask = index[known[index] < 0]
        if len(ask):
            # the count + 1 nearest (the point itself among them) within the radius: a count of the ball
            # would visit the 20 to 70 points a centimetre holds on a dense view
            d, _ = self.tree.query(self._p[ask], k=count + 1, distance_upper_bound=radius_m)
            known[ask] = np.isfinite(np.asarray(d).reshape(len(ask), -1)[:, -1])
        return known[index] == 1

    def crossing(self, lo, hi, margin_m: float, count: int, start: int = 0):
        """(index, t0, t1) of the shuffled rays ``start`` to ``start + count`` (cyclic) whose part ``margin_m``
        short of its end crosses the box ``[lo, hi]`` (W, m), with that part's ray parameters (m)."""
        c = self.p_WC
        centre, reach = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
        n = len(self._p)
        window = np.arange(n) if count >= n else (start + np.arange(count)) % n
        u, length = self._u[window], self._length[window]
        # only the rays that pass within the box's bounding sphere can cross it (a dot product per ray,
        # where the slab test over every pixel of every view was half of a fit's time)
        s_c = u @ (centre - c)
        near = np.flatnonzero((float((centre - c) @ (centre - c)) - s_c**2 <= reach**2) & (length >= s_c - reach))
        t0, t1, _, _ = _segment_in_box(c, self._p[near], lo, hi, u[near], length[near])
        t1 = np.minimum(t1, length[near] - margin_m)
        keep = t1 > t0
        return window[near[keep]], t0[keep], t1[keep]


def _segment_in_box(c, p, lo, hi, u=None, length=None):
    """Ray parameters ``t0, t1`` (k,) m of the part of segments c -> p inside the box; t along the unit ray."""
    if u is None:
        d = p - c
        length = np.linalg.norm(d, axis=1)
        u = d / np.maximum(length, 1e-12)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - c) / u, (hi - c) / u
    t_near = np.nanmax(np.minimum(ta, tb), axis=1)
    t_far = np.nanmin(np.maximum(ta, tb), axis=1)
    return np.maximum(t_near, 0.0), np.minimum(t_far, length), u, length


@dataclasses.dataclass(frozen=True)
class FreeRays:
    """Segments known to be empty: ``origins + t * directions`` (W, m, unit directions) for t in
    ``[t_near, t_far]`` (k,) m."""

    origins: np.ndarray
    directions: np.ndarray
    t_near: np.ndarray
    t_far: np.ndarray

    def __len__(self) -> int:
        return len(self.t_near)

    @classmethod
    def concatenated(cls, parts) -> "FreeRays":
        parts = list(parts)
        if not parts:
            return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        return cls(*(np.concatenate([getattr(p, k) for p in parts])
                     for k in ("origins", "directions", "t_near", "t_far")))

    def take(self, index) -> "FreeRays":
        return FreeRays(self.origins[index], self.directions[index], self.t_near[index], self.t_far[index])

    def in_frame(self, p_WS, R_WS) -> "FreeRays":
        """The segments expressed in the frame S at ``p_WS`` (3,) m, orientation ``R_WS`` (3, 3)."""
        return FreeRays((self.origins - p_WS) @ R_WS, self.directions @ R_WS, self.t_near, self.t_far)

    def crossing_box(self, half) -> np.ndarray:
        """Mask (k,) of the segments that meet the box ``|x_i| <= half_i`` (m) centred at the frame's origin.

        A vectorised slab test: a superquadric with half sizes ``radii`` lies in the box ``radii``, and a
        point's radial distance to it is at least its distance to that box, so a segment that misses the box
        grown by ``reach`` has no point within ``reach`` of the shape.
        """
        half = np.asarray(half, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (-half - self.origins) / self.directions, (half - self.origins) / self.directions
        # a direction component of 0 gives +-inf (inside that slab) or nan (on its face): nan is ignored
        t_in = np.fmax(np.nanmax(np.minimum(ta, tb), axis=1), self.t_near)
        t_out = np.fmin(np.nanmin(np.maximum(ta, tb), axis=1), self.t_far)
        return t_in <= t_out

    def closest_points(self, gauge_of, iterations: int = 16) -> np.ndarray:
        """On each segment the point (k, 3) m where ``gauge_of`` (points (k, 3) -> (k,)) is least.

        A superquadric's gauge is a norm of the shape-frame point, so it is
        convex along a line: a golden-section search on every segment at
        once finds its minimum, the point of the segment deepest in (or
        nearest to) the shape.
        """
        lo, hi = self.t_near.copy(), self.t_far.copy()
        g = 0.5 * (np.sqrt(5.0) - 1.0)
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        fa, fb = gauge_of(self.at(a)), gauge_of(self.at(b))
        for _ in range(iterations):
            left = fa < fb  # the minimum is in [lo, b]
            hi = np.where(left, b, hi)
            lo = np.where(left, lo, a)
            a_new = np.where(left, hi - g * (hi - lo), b)
            b_new = np.where(left, a, lo + g * (hi - lo))
            fa_new = np.where(left, np.nan, fb)
            fb_new = np.where(left, fa, np.nan)
            need_a, need_b = np.isnan(fa_new), np.isnan(fb_new)
            t_eval = np.where(need_a, a_new, b_new)
            f_eval = gauge_of(self.at(t_eval))
            fa = np.where(need_a, f_eval, fa_new)
            fb = np.where(need_b, f_eval, fb_new)
            a, b = a_new, b_new
        return self.at(0.5 * (lo + hi))

    def at_index(self, index, t) -> np.ndarray:
        """Points (k, 3) m at ray parameters ``t`` (k,) m on the segments ``index`` (k,)."""
        return self.origins[index] + self.directions[index] * np.asarray(t)[:, None]

    def at(self, t) -> np.ndarray:
        return self.origins + self.directions * np.asarray(t)[:, None]


def free_rays(views, lo, hi, *, margin_m: float = 0.005, neighbour_radius_m: float = 0.01,
              min_neighbours: int = 3, max_rays: int = 30000, seed: int = 0, surface=None,
              surface_radius_m: float = 0.006, surface_fraction: float = 0.25) -> FreeRays:
    """The parts inside the box ``[lo, hi]`` (W, m) of the views' rays, each ending ``margin_m`` short of its point.

    Only rays whose end point has at least ``min_neighbours`` other points
    of the same view within ``neighbour_radius_m`` are used (a flying
    pixel's ray would cut through what is there); at most ``max_rays`` per
    view (a seeded subsample: neighbouring pixels see through the same space).
    With ``surface`` (the object's points (k, 3) m) only ``surface_fraction``
    of the rays that end within ``surface_radius_m`` of them are kept (a
    seeded sample): their free part lies in front of a surface the points
    themselves place, so it is the rays that pass the object that bound what
    the cameras did not see; the sample keeps a non-convex object's recess
    free (the rays to a jig's floor). On one camera's view of a box the
    rays to the box were two thirds of those near it, each searched at every solve.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    rng = np.random.default_rng(seed)
    on_surface = None if surface is None or len(surface) == 0 else cKDTree(np.asarray(surface, float))
    # the surface sample below keeps about a quarter of the rays that end on the object: ask for 4x the cap
    need = (4 if on_surface is not None else 1) * max_rays
    parts = []
    for view in views:
        n = len(view._p)
        # a 64th, an 8th or all of the (shuffled) rays from a seeded start: the first that holds enough
        # crossing rays, so that a box most rays cross (the wide box around a 60 cm wall) is not tested ray by
        # ray to keep 750; the start differs per call, as the samples of the full search did (one fixed
        # window for all of a split jig's fits left its 4-camera surface error 1-2 mm worse in 4 of 4 seeds)
        start = int(rng.integers(max(n, 1)))
        for count in (n // 64, n // 8, n):
            if count < need and count < n:
                continue
            crosses, t0, t1 = view.crossing(lo, hi, margin_m, count, start)
            if len(crosses) >= need:
                break
        if len(crosses) == 0:
            continue
        pick = np.arange(len(crosses))
        if on_surface is not None:
            if len(pick) > need:  # the cap below keeps at most max_rays: ask about a sample only
                pick = rng.choice(pick, need, replace=False)
            d, _ = on_surface.query(view._p[crosses[pick]], distance_upper_bound=surface_radius_m)
            pick = pick[~np.isfinite(d) | (rng.random(len(pick)) < surface_fraction)]
        if len(pick) > max_rays:
            pick = rng.choice(pick, max_rays, replace=False)
        # a true end point has the neighbouring pixels' points about it; a flying pixel has none
        pick = pick[view.ends_have_neighbours(crosses[pick], min_neighbours, neighbour_radius_m)]
        parts.append((np.broadcast_to(view.p_WC, (len(pick), 3)), view._u[crosses[pick]], t0[pick], t1[pick]))
    return FreeRays.concatenated(FreeRays(*part) for part in parts)


