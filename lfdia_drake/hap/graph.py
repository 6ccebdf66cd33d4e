"""Task-space graph of HAP and the nearest-branch tables of its edges (Section 3.3).

Poses whose positions lie within the ball radius are neighbours. For every
directed edge u -> v and every branch b_u of u, the table holds the branch
b_v of v that HAP would map v to from b_u: among v's collision-free
branches within eps of b_u (L-infinity joint distance, 2 pi shifts taken
on wrapping joints) the nearest in the Euclidean joint distance, which is
also the edge's path cost (rad). Collision of the joint segment is not in
the table; the map generation checks it lazily.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from scipy.spatial import cKDTree

from lfdia_drake.hap.ik_stage import MAX_BRANCHES

TWO_PI = 2.0 * np.pi


@dataclasses.dataclass
class PoseGraph:
    """Directed CSR adjacency with per-branch nearest-branch tables.

    ``ptr`` (N+1,), ``dst`` (M,) int32: edges ptr[u]..ptr[u+1] leave u;
    ``rev`` (M,): index of the opposite edge; ``best_branch`` (M, 8) int8
    (-1: none within eps); ``best_cost`` (M, 8) float (inf: none);
    ``same_orientation`` (M,) bool: both ends have the same orientation.
    """

    ptr: np.ndarray
    dst: np.ndarray
    rev: np.ndarray
    best_branch: np.ndarray
    best_cost: np.ndarray
    same_orientation: np.ndarray

    @property
    def n_edges(self) -> int:
        return len(self.dst)

    def edges_from(self, u: int) -> slice:
        return slice(int(self.ptr[u]), int(self.ptr[u + 1]))

    @functools.cached_property
    def neighbour_lists(self) -> list:
        """``neighbours[u]``: row u's edge ends as Python lists, CSR order (a list index costs a tenth
        of a NumPy gather on these short rows)."""
        ptr, dst = self.ptr.tolist(), self.dst.tolist()
        return [dst[ptr[u]:ptr[u + 1]] for u in range(len(ptr) - 1)]

    @functools.cached_property
    def edge_lists(self) -> tuple:
        """``(ptr, rev)`` as Python lists."""
        return self.ptr.tolist(), self.rev.tolist()

    @functools.cached_property
    def same_orientation_arrays(self) -> list:
        """``neighbours[u]``: u's neighbours of its own orientation (int arrays for fancy indexing, CSR order)."""
        sel = self.same_orientation
        ends = np.concatenate([[0], np.cumsum(sel)])[self.ptr].tolist()
        d = self.dst[sel].astype(np.intp)
        return [d[ends[u]:ends[u + 1]] for u in range(len(ends) - 1)]

    @functools.cached_property
    def relax_lists(self) -> tuple:
        """Row u's edges that have a branch within eps from branch b of u, ``(neighbours[u][b], cost[u][b],
        branch[u][b])`` (CSR order; about half of a row: the others can never be relaxed from b)."""
        n = len(self.ptr) - 1
        out = ([[None] * MAX_BRANCHES for _ in range(n)] for _ in range(3))
        out_w, out_c, out_b = out
        for b in range(MAX_BRANCHES):
            sel = self.best_branch[:, b] >= 0
            ends = np.concatenate([[0], np.cumsum(sel)])[self.ptr].tolist()
            ws, cs = self.dst[sel].tolist(), self.best_cost[sel, b].tolist()
            bs = self.best_branch[sel, b].astype(np.int64).tolist()
            for u in range(n):
                s, e = ends[u], ends[u + 1]
                out_w[u][b], out_c[u][b], out_b[u][b] = ws[s:e], cs[s:e], bs[s:e]
        return out_w, out_c, out_b

    def branch_lists(self, branches) -> list:
        """``branches`` (N, 8, 6) as nested lists, cached for the array object the graph was built on."""
        return self._cached_lists("_branch_lists", branches, lambda a: np.asarray(a).tolist())

    def free_lists(self, free) -> list:
        """``free`` (N, 8) as lists of each pose's free branch indices (ascending), cached like :meth:`branch_lists`."""
        return self._cached_lists("_free_lists", free, lambda a: [np.flatnonzero(r).tolist() for r in np.asarray(a)])

    def _cached_lists(self, name, array, convert):
        cached = self.__dict__.get(name)
        if cached is None or cached[0] is not array:
            cached = self.__dict__[name] = (array, convert(array))
        return cached[1]


def neighbour_pairs(positions, radius: float) -> np.ndarray:
    """Pairs (P, 2) of pose indices i < j with |p_i - p_j| <= radius (m)."""
    pairs = cKDTree(np.asarray(positions, dtype=float)).query_pairs(radius + 1e-9, output_type="ndarray")
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def build_pose_graph(positions, branches, free, *, radius: float, eps: float, wraps, orientation=None,
                     chunk: int = 8192) -> PoseGraph:
    """The HAP graph over poses that have at least one collision-free branch.

    Parameters
    ----------
    positions : (N, 3) m; branches : (N, 8, 6) rad (NaN padded);
    free : (N, 8) bool; radius : ball radius (m); eps : rad;
    wraps : (6,) bool joints with 2 pi shifts;
    orientation : (N,) int labels (equal: same orientation), optional (default: all different).
    """
    n = len(positions)
    usable = free.any(axis=1)
    pairs = neighbour_pairs(positions, radius)
    pairs = pairs[usable[pairs[:, 0]] & usable[pairs[:, 1]]]
    P = len(pairs)
    fwd_b = np.full((P, MAX_BRANCHES), -1, dtype=np.int8)
    fwd_c = np.full((P, MAX_BRANCHES), np.inf)
    bwd_b = np.full((P, MAX_BRANCHES), -1, dtype=np.int8)
    bwd_c = np.full((P, MAX_BRANCHES), np.inf)
    wraps = np.asarray(wraps, dtype=bool)
    k = free.sum(axis=1)
    free_first = np.argsort(~free, axis=1, kind="stable")  # row u: u's free branches first, ascending
    joints = np.ascontiguousarray(np.asarray(branches, dtype=float).reshape(-1, 6).T)  # (6, N * 8)
    for s in range(0, P, chunk):
        u, v = pairs[s:s + chunk, 0], pairs[s:s + chunk, 1]
        # only the (free branch of u, free branch of v) entries (a fifth of the 8 x 8 on chapter3_wall):
        # entry t of pair i is u's (t // k_v)-th and v's (t % k_v)-th free branch
        m = k[u] * k[v]
        i = np.repeat(np.arange(len(u)), m)
        t = np.arange(len(i)) - np.repeat(np.cumsum(m) - m, m)
        a, b = free_first[u[i], t // k[v[i]]], free_first[v[i], t % k[v[i]]]
        ia, ib = u[i] * MAX_BRANCHES + a, v[i] * MAX_BRANCHES + b  # rows of the (N * 8, 6) branches
        linf = np.zeros(len(i))
        sq = np.zeros(len(i))
        for j in range(6):  # joint by joint: d = branch b of v minus branch a of u
            d = joints[j].take(ib) - joints[j].take(ia)
            if wraps[j]:
                d -= TWO_PI * np.floor(d * (1.0 / TWO_PI) + 0.5)
            np.maximum(linf, np.abs(d), out=linf)
            d *= d
            sq += d
        c = np.sqrt(sq)
        c[~(linf <= eps)] = np.inf
        cost = np.full((len(u), MAX_BRANCHES, MAX_BRANCHES), np.inf)  # [k, a, b]; inf: a or b not free
        cost[i, a, b] = c
        _fill(cost, fwd_b[s:s + chunk], fwd_c[s:s + chunk], axis=2)  # u -> v: for each a, best b
        _fill(cost, bwd_b[s:s + chunk], bwd_c[s:s + chunk], axis=1)  # v -> u: for each b, best a
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    bb = np.concatenate([fwd_b, bwd_b])
    bc = np.concatenate([fwd_c, bwd_c])
    order = np.argsort(src, kind="stable")
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    opposite = np.concatenate([np.arange(P) + P, np.arange(P)])  # in the unsorted numbering
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(ptr, src + 1, 1)
    same = np.zeros(len(src), dtype=bool) if orientation is None else (
        np.asarray(orientation)[src] == np.asarray(orientation)[dst])
    return PoseGraph(
        same_orientation=same[order],
        ptr=np.cumsum(ptr),
        dst=dst[order].astype(np.int32),
        rev=inverse[opposite[order]],
        best_branch=bb[order],
        best_cost=bc[order],
    )


def _fill(cost, out_branch, out_cost, *, axis: int) -> None:
    best = np.argmin(cost, axis=axis)
    value = np.take_along_axis(cost, np.expand_dims(best, axis), axis).squeeze(axis)  # = the min (no NaN)
    out_branch[:] = np.where(np.isfinite(value), best, -1)
    out_cost[:] = value
