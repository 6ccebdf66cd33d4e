"""Map generation of HAP from one root (thesis Section 3.3).

A Dijkstra-like propagation over the pose graph: the popped pose u with
configuration f(u) maps each neighbour v to v's nearest collision-free
branch within eps of f(u) (:mod:`.graph`), and fixes f(v) when this lowers
v's path cost (sum of Euclidean joint distances from the root, rad, plus
``penalty`` for entering a pose an earlier subspace already maps). An edge
counts only if its straight joint segment is collision-free; segments are
checked lazily, when the pose they lead to is about to be fixed, so only
segments of the final tree and its rejected rivals are ever checked. When
a segment collides the next-nearest branch within eps is tried, and v is
re-relaxed from all its fixed neighbours, so the result is exactly the
shortest-path tree over the collision-free edges.

eps is a bound on the tree edges by construction. With
``bound_same_orientation`` (``HapParameters.eps_scope = "same_orientation"``,
the default) a candidate is also rejected, like a colliding segment, when
its configuration is farther than eps from any already mapped neighbour of
the same orientation; then every same-orientation neighbour pair of the
map is within eps (thesis Section 3.3: "neighbouring poses, i.e. those
connected by an edge, are within some specified bounded distance"), and the
tree is the shortest-path tree among the configurations that keep this
bound, given the order in which Dijkstra fixes the poses (greedy, not a
global optimum).
"""

from __future__ import annotations

import dataclasses
import heapq
import math

import numpy as np



@dataclasses.dataclass
class Subspace:
    """One eps-GHA map: ``configuration`` (N, 6) rad (NaN unmapped), ``branch``
    (N,) int8 (-1), ``parent`` (N,) int32 (-1 for the root and unmapped),
    ``cost`` (N,) path cost (rad, inf unmapped), ``root`` pose index,
    ``objective`` (sum of path costs + c_max per unmapped pose)."""

    configuration: np.ndarray
    branch: np.ndarray
    parent: np.ndarray
    cost: np.ndarray
    root: int
    objective: float

    @property
    def mapped(self) -> np.ndarray:
        return self.branch >= 0

    @property
    def size(self) -> int:
        return int(np.count_nonzero(self.branch >= 0))


class SegmentChecker:
    """Cached collision checks of joint segments at a fixed resolution.

    ``model`` answers ``in_collision_batch``; a segment is free when every
    interior sample (spaced at most ``step`` rad in every joint) is free;
    the end configurations are the map's own, already checked. The cache
    key is the pair of (pose, branch) ends: a segment between two 2 pi
    shifts of the same branches is the same physical motion.
    """

    def __init__(self, model, step: float):
        self.model = model
        self.step = float(step)
        self.cache: dict = {}
        self.checked = 0
        self.samples = 0
        self.colliding = 0

    def free(self, key, q_a, d) -> bool:
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        samples = segment_samples(q_a, d, self.step, interior=True)
        ok = True
        if len(samples):
            # middle first: the ends are free, so collisions are likeliest far from them
            hit = self.model.first_collision(samples[_middle_first(len(samples))])
            ok = hit < 0
            self.samples += len(samples) if ok else hit + 1
        self.checked += 1
        self.colliding += not ok
        self.cache[key] = ok
        return ok


_ORDERS: dict = {}
_FRACTIONS: dict = {}


def _middle_first(n: int) -> np.ndarray:
    """Sample indices 0..n-1 ordered by distance from the middle (cached)."""
    order = _ORDERS.get(n)
    if order is None:
        order = _ORDERS[n] = np.argsort(np.abs(np.arange(n) - 0.5 * (n - 1)), kind="stable")
    return order


def segment_samples(q_a, d, step: float, *, interior: bool = False) -> np.ndarray:
    """Samples of q_a + s d, s in [0, 1], no more than ``step`` rad apart in any joint, (m, 6)."""
    n = max(1, int(math.ceil(float(np.max(np.abs(d))) / step)))  # as CollisionModel.segment_in_collision
    s = _FRACTIONS.get(n)
    if s is None:
        s = _FRACTIONS[n] = np.linspace(0.0, 1.0, n + 1)[:, None]
    if interior:
        s = s[1:-1]
    return q_a + s * d


def propagate(graph, branches, free, *, root: int, root_branch: int, eps: float, wraps, lower, upper,
              penalty, c_max: float, segments: SegmentChecker, bound_same_orientation: bool = False) -> Subspace:
    """Grow one eps-GHA map from (root, root_branch); see the module docstring.

    ``penalty`` (N,) rad added to the cost of entering each pose.
    ``bound_same_orientation``: a candidate configuration of v must also lie
    within eps (L-inf, the joint values themselves, no 2 pi wrapping: the
    arm's actual motion) of every already mapped neighbour of v with v's
    orientation; else it is rejected like a colliding segment.
    """
    n = len(branches)
    tent = np.full(n, np.inf)
    cost = np.full(n, np.inf)
    conf = np.full((n, 6), np.nan)
    branch = np.full(n, -1, dtype=np.int8)
    parent = np.full(n, -1, dtype=np.int32)
    failed: dict = {}  # (u, v) -> branches of v whose segment from f(u) collides or leaves the limits
    alt: dict = {}  # v -> {j: (branch, edge cost)}: best candidate from v's j-th neighbour after a failure
    ptr, dst, rev, best_b, best_c = graph.ptr, graph.dst, graph.rev, graph.best_branch, graph.best_cost
    w_2pi = 2 * math.pi * np.asarray(wraps, dtype=float)
    w_inv = np.asarray(wraps, dtype=float) / (2 * math.pi)
    heap = [(0.0, 0, root, root_branch, -1)]
    counter = 1
    tent[root] = 0.0

    def next_candidate(u, v):
        """u's best branch for v (and the edge cost) among those not yet failed, skipping those
        outside v's admissible box now (they would fail at their pop: the box only narrows)."""
        d = branches[v] - conf[u]
        d -= w_2pi * np.floor(d * w_inv + 0.5)
        q = conf[u] + d
        ok = (np.max(np.abs(d), axis=1) <= eps) & free[v] & np.all((q >= lo[v]) & (q <= hi[v]), axis=1)
        c = np.where(ok, np.sqrt(np.sum(d * d, axis=1)), np.inf)
        c[list(failed[(u, v)])] = np.inf
        b = int(np.argmin(c))
        return (b, float(c[b])) if np.isfinite(c[b]) else (-1, math.inf)

    # Admissible box of each pose's configuration: the joint limits, narrowed with
    # bound_same_orientation to [conf_w - eps, conf_w + eps] of every mapped
    # same-orientation neighbour w (|q - conf_w|_inf <= eps for all w, one test).
    lo = np.tile(np.asarray(lower, dtype=float), (n, 1))
    hi = np.tile(np.asarray(upper, dtype=float), (n, 1))
    if bound_same_orientation:
        so_dst = dst[graph.same_orientation]  # same-orientation neighbours, CSR (so_ptr)
        src = np.repeat(np.arange(n), np.diff(ptr))
        so_ptr = np.concatenate([[0], np.cumsum(np.bincount(src[graph.same_orientation], minlength=n))])

    while heap:
        c, _, v, bv, u = heapq.heappop(heap)
        if branch[v] >= 0:
            continue
        if u < 0:
            q = branches[v, bv].copy()
        else:
            if bv in failed.get((u, v), ()):
                continue  # a stale duplicate of a rejected candidate
            d = branches[v, bv] - conf[u]
            d -= w_2pi * np.floor(d * w_inv + 0.5)
            q = conf[u] + d
            key = (u, int(branch[u]), v, bv) if u < v else (v, bv, u, int(branch[u]))
            if (q < lo[v]).any() or (q > hi[v]).any() or not segments.free(key, conf[u], d):
                failed.setdefault((u, v), set()).add(bv)
                sl = slice(ptr[v], ptr[v + 1])
                ws = dst[sl]
                # alt[v][j]: the best not-yet-failed candidate from v's j-th neighbour
                alt.setdefault(v, {})[int(np.flatnonzero(ws == u)[0])] = next_candidate(u, v)
                # v's best remaining candidate over its fixed neighbours (one push; others are
                # recomputed if it fails too, and later neighbours push when they improve on it)
                bw = branch[ws]
                fixed = bw >= 0
                e_wv = rev[sl]
                cb = np.where(fixed, best_b[e_wv, np.maximum(bw, 0)], -1)
                cc = np.where(fixed, best_c[e_wv, np.maximum(bw, 0)], np.inf)
                for j, (b, ce) in alt[v].items():
                    cb[j], cc[j] = b, ce
                total = np.where(cb >= 0, cost[ws] + cc, np.inf)
                j = int(np.argmin(total))
                if np.isfinite(total[j]):
                    tent[v] = float(total[j] + penalty[v])
                    heapq.heappush(heap, (tent[v], counter, v, int(cb[j]), int(ws[j])))
                    counter += 1
                else:
                    tent[v] = math.inf
                continue
        conf[v], branch[v], parent[v], cost[v] = q, bv, u, c
        tent[v] = -1.0  # fixed: never improved again
        if bound_same_orientation:
            ws = so_dst[so_ptr[v]:so_ptr[v + 1]]
            lo[ws] = np.maximum(lo[ws], q - eps)
            hi[ws] = np.minimum(hi[ws], q + eps)
        sl = slice(ptr[v], ptr[v + 1])
        ws = dst[sl]
        cn = c + best_c[sl, bv] + penalty[ws]
        better = np.flatnonzero(cn < tent[ws])
        if len(better):
            tent[ws[better]] = cn[better]
            # plain Python numbers in the heap: numpy scalars make every push and comparison slower
            for cj, w, bj in zip(cn[better].tolist(), ws[better].tolist(), best_b[sl.start + better, bv].tolist()):
                heapq.heappush(heap, (cj, counter, w, bj, v))
                counter += 1
    mapped = branch >= 0
    objective = float(np.sum(cost[mapped]) + c_max * np.count_nonzero(~mapped))
    return Subspace(configuration=conf, branch=branch, parent=parent, cost=cost, root=root, objective=objective)
