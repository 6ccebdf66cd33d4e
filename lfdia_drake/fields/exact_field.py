"""Certified lower bounds on the exact distances, with gradients, for the fields.

The radial distance of thesis (5.12, 5.13) measures along the centre line,
so it can report clearance while the shapes overlap or the end-effector
leaves the workspace (NOTES erratum 10; thesis Section 7.2.3). This module
gives a drop-in replacement of :class:`~lfdia_drake.fields.radial_distance.RadialDistances`
whose repulsive rows are *certified lower bounds* on the exact distance:

obstacle
    the dual value of GJK (a separating plane):
    ``d = -h_E(n) - h_O(-n) <= exact distance`` (compiled,
    :mod:`lfdia_drake.fields.exact_distance_fast`); <= 0 when overlapping.
workspace
    the containment clearance of E in an inner polytope P of W
    (:class:`InnerPolytope`): P is the convex hull of points on W's
    surface, so ``P <= W`` and ``d = min_f (b_f - h_E(n_f))`` over P's
    facets is a lower bound on E's exact clearance inside W.

Gradients with respect to the tool pose (envelope theorem at the active
plane ``n``, support point ``x_E``; ``r = x_E - p_WT``): ``dd/dp_WT = -n``,
``dd/dtheta = n x r`` (obstacles with n from E towards O; workspaces with
n the facet's outward normal). The goal rows keep the radial measure
(5.14): attraction needs no safety bound.

A field built on these (``PotentialField(..., distance="exact")``) keeps
every lower bound, hence every exact clearance, > 0 as long as it keeps
its own distances > 0, which the repulsion's ``d^-(eta+1)`` growth does.
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit
from scipy.spatial import ConvexHull

from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.radial_distance import RadialDistances
from lfdia_drake.fields.exact_distance import FAST_SCAN, FAST_STARTS, fibonacci_sphere, support
from lfdia_drake.fields.exact_distance_fast import fibonacci_cached, pack
from lfdia_drake.fields.sphere_search import sd_kernel
from lfdia_drake.fields.exact_distance_fast import support as support_kernel


class InnerPolytope:
    """Halfspaces ``n_f . x <= b_f`` of a polytope inside a convex superquadric W.

    Built from the support points of ``n_normals`` directions (a
    Fibonacci set): they lie on W's surface and concentrate where its
    curvature is high (edges and corners of box-like shapes), so their hull
    is close to W. ``gap_m`` = ``max_f (h_W(n_f) - b_f)``, the largest
    shortfall of a facet against W's supporting plane of the same normal.
    """

    def __init__(self, W, *, n_normals: int = 6000):
        if n_normals < 100:
            raise InputError(f"n_normals must be >= 100; got {n_normals}")
        _, pts = support(W, fibonacci_sphere(n_normals))
        hull = ConvexHull(pts)
        eq = hull.equations  # (m, 4): n . x + e = 0, n outward unit
        self.normals = np.ascontiguousarray(eq[:, :3])
        self.offsets = np.ascontiguousarray(-eq[:, 3])
        self.gap_m = float(np.max(support(W, self.normals)[0] - self.offsets))
        self.shape = W


def inner_polytope(W, *, n_normals: int = 6000) -> InnerPolytope:
    """:class:`InnerPolytope` of W, built once per shape object (cached on it)."""
    cache = W.__dict__.get("_inner_polytopes")
    if cache is None:
        cache = {}
        object.__setattr__(W, "_inner_polytopes", cache)
    if n_normals not in cache:
        cache[n_normals] = InnerPolytope(W, n_normals=n_normals)
    return cache[n_normals]


@njit(cache=True)
def containment_lower_bound(E, normals, offsets, r_max, hint, out):
    """``min_f (b_f - h_E(n_f))`` over the facets; out = [value, facet, x_E (3)].

    Facets whose cheap bound ``b_f - n_f . p_E - r_max`` cannot beat the
    best value found are skipped (``r_max`` bounds E's points' distance
    from its centre); ``hint`` is a facet to try first (the last active one).
    """
    m = normals.shape[0]
    x = np.zeros(3)
    lin = np.empty(m)
    lo = 0
    for f in range(m):
        lin[f] = offsets[f] - (normals[f, 0] * E[0] + normals[f, 1] * E[1] + normals[f, 2] * E[2]) - r_max
        if lin[f] < lin[lo]:
            lo = f
    best = 1e300
    best_f = -1
    for f in (hint, lo):
        if 0 <= f < m:
            v = offsets[f] - support_kernel(E, normals[f, 0], normals[f, 1], normals[f, 2], x)
            if v < best:
                best, best_f = v, f
    for f in range(m):
        if lin[f] < best:
            v = offsets[f] - support_kernel(E, normals[f, 0], normals[f, 1], normals[f, 2], x)
            if v < best:
                best, best_f = v, f
    support_kernel(E, normals[best_f, 0], normals[best_f, 1], normals[best_f, 2], x)
    out[0] = best
    out[1] = best_f
    out[2:5] = x


class _WarmStart(threading.local):
    """Per-thread warm starts of :class:`ExactDistances`: separating directions (or the shapes' centres
    before the first query), active facets (-1: none yet) and the kernels' output buffer."""

    def __init__(self, centres):
        self.warm = [c.copy() for c in centres]
        self.hint = [-1] * len(centres)
        self.out = np.empty(12)

    def __reduce__(self):  # copies and pickles start cold (a thread-local has no state to carry over)
        return _WarmStart, ([np.asarray(w, float) for w in self.warm],)


class ExactDistances:
    """Certified lower bounds on exact distances (obstacle, workspace) and the
    radial goal distance, with the interface of :class:`RadialDistances`.

    Parameters
    ----------
    end_effector : EndEffectorShape.
    shapes, roles : as for RadialDistances.
    n_normals : directions sampled to build each workspace's inner polytope.
    """

    def __init__(self, end_effector, shapes, roles, *, n_normals: int = 6000):
        shapes, roles = list(shapes), list(roles)
        self.radial = RadialDistances(end_effector, shapes, roles)  # validates; goal rows
        self._goals = [i for i, r in enumerate(roles) if r == "goal"]
        self._goal_model = RadialDistances(end_effector, [shapes[i] for i in self._goals], ["goal"] * len(self._goals))
        self.end_effector = end_effector
        self.n = len(shapes)
        self.roles = roles
        ee = end_effector.shape
        self._ee_tail = pack(ee)[12:]  # radii and dual exponents
        self._r_max = float(np.linalg.norm(ee.radii))
        self._packed = [pack(s) for s in shapes]
        self._centres = np.array([s.p_WS for s in shapes], float).reshape(-1, 3)
        self._poly = [inner_polytope(s, n_normals=n_normals) if r == "workspace" else None
                      for s, r in zip(shapes, roles)]
        # warm starts (last separating direction, last active facet) and the kernels' output buffer, per
        # thread: they change how fast a query converges, not its answer (tests/test_exact_field.py)
        self._state = _WarmStart([np.asarray(s.p_WS, float) for s in shapes])
        self._scan = fibonacci_cached(FAST_SCAN)

    @property
    def polytope_gap_m(self) -> dict:
        """Conservativeness (m) of each workspace's inner polytope."""
        return {i: p.gap_m for i, p in enumerate(self._poly) if p is not None}

    def _ee_packed(self, p_WT, R_WT):
        p_WE, R_WE = self.end_effector.world_pose(p_WT, R_WT)
        return np.concatenate([p_WE, R_WE.reshape(9), self._ee_tail]), p_WE

    def evaluate(self, p_WT, R_WT, *, with_gradient: bool = True):
        """As :meth:`RadialDistances.evaluate`; repulsive rows are lower bounds.

        ``L`` (centre distances) is returned for every row, as there."""
        p_WT = np.asarray(p_WT, float)
        E, p_WE = self._ee_packed(p_WT, R_WT)
        c = p_WE - self._centres
        L = np.sqrt(np.einsum("ij,ij->i", c, c))
        d = np.empty(self.n)
        gp = np.empty((self.n, 3))
        gth = np.empty((self.n, 3))
        if self._goals:
            res = self._goal_model.evaluate(p_WT, R_WT, with_gradient=with_gradient)
            d[self._goals] = res[0]
            if with_gradient:
                gp[self._goals], gth[self._goals] = res[2], res[3]
        st = self._state
        out = st.out
        for i, role in enumerate(self.roles):
            if role == "goal":
                continue
            if role == "obstacle":
                w = st.warm[i] - p_WE if st.hint[i] < 0 else st.warm[i]
                w = w / max(np.linalg.norm(w), 1e-300)
                sd_kernel(E, self._packed[i], w, self._scan, FAST_STARTS, 1e-9, 200, out)
                n, x = out[2:5].copy(), out[5:8].copy()
                st.warm[i], st.hint[i] = n, 0
            else:
                poly = self._poly[i]
                containment_lower_bound(E, poly.normals, poly.offsets, self._r_max, st.hint[i], out)
                f = int(out[1])
                st.hint[i] = f
                n, x = poly.normals[f], out[2:5].copy()
            d[i] = out[0]
            if with_gradient:
                gp[i] = -n
                r0, r1, r2 = x[0] - p_WT[0], x[1] - p_WT[1], x[2] - p_WT[2]
                gth[i] = (n[1] * r2 - n[2] * r1, n[2] * r0 - n[0] * r2, n[0] * r1 - n[1] * r0)  # n x r
        if not with_gradient:
            return d, L
        return d, L, gp, gth
