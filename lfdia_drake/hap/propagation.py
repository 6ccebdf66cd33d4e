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
from operator import add, gt, lt, neg, sub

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
    pruned: bool = False  # abandoned once its objective could no longer beat ``bound`` (arrays partial)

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
        # segment_samples(q_a, d, step, interior=True), rows middle first (the ends are free, so collisions
        # are likeliest far from them): the same fractions and products, on Python floats where it is cheaper
        n = max(1, int(math.ceil(max(map(abs, d)) / self.step)))
        ok = True
        if n > 1:
            samples = np.asarray(q_a, dtype=float) + _interior_middle_first(n) * np.asarray(d, dtype=float)
            hit = self.model.first_collision(samples)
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


_INTERIOR: dict = {}


def _interior_middle_first(n: int) -> np.ndarray:
    """The interior fractions of :func:`segment_samples` for n steps, (n - 1, 1), middle first (cached)."""
    s = _INTERIOR.get(n)
    if s is None:
        s = _INTERIOR[n] = np.linspace(0.0, 1.0, n + 1)[1:-1][_middle_first(n - 1)][:, None]
    return s


def segment_samples(q_a, d, step: float, *, interior: bool = False) -> np.ndarray:
    """Samples of q_a + s d, s in [0, 1], no more than ``step`` rad apart in any joint, (m, 6)."""
    n = max(1, int(math.ceil(float(np.abs(d).max()) / step)))  # as CollisionModel.segment_in_collision
    s = _FRACTIONS.get(n)
    if s is None:
        s = _FRACTIONS[n] = np.linspace(0.0, 1.0, n + 1)[:, None]
    if interior:
        s = s[1:-1]
    return q_a + s * d


def propagate(graph, branches, free, *, root: int, root_branch: int, eps: float, wraps, lower, upper,
              penalty, c_max: float, segments: SegmentChecker, bound_same_orientation: bool = False,
              bound: float = math.inf) -> Subspace:
    """Grow one eps-GHA map from (root, root_branch); see the module docstring.

    ``penalty`` (N,) rad added to the cost of entering each pose.
    ``bound_same_orientation``: a candidate configuration of v must also lie
    within eps (L-inf, the joint values themselves, no 2 pi wrapping: the
    arm's actual motion) of every already mapped neighbour of v with v's
    orientation; else it is rejected like a colliding segment.
    ``bound``: give up (``Subspace.pruned``, objective inf) as soon as the
    objective is sure to exceed it; the caller passes the best objective of
    a competing root, so an abandoned run could not have been chosen.

    The per-candidate work is on Python floats (lists): on six joints a
    NumPy call costs more than the arithmetic; the results are the same
    IEEE operations in the same order as the array form.
    """
    n = len(branches)
    tent = [math.inf] * n  # tentative cost; -1 once fixed
    fixed_branch = [-1] * n
    cost = np.full(n, np.inf)
    conf = np.full((n, 6), np.nan)
    branch = np.full(n, -1, dtype=np.int8)
    parent = np.full(n, -1, dtype=np.int32)
    failed: dict = {}  # (u, v) -> branches of v whose segment from f(u) collides or leaves the limits
    alt: dict = {}  # v -> {j: (branch, edge cost)}: best candidate from v's j-th neighbour after a failure
    nbr = graph.neighbour_lists
    r_nbr, r_cost, r_branch = graph.relax_lists
    e_ptr = graph.edge_lists[0]
    dst, rev, best_cost, best_branch = graph.dst, graph.rev, graph.best_cost, graph.best_branch
    cost_l = [math.inf] * n  # cost, as a list
    pen = np.asarray(penalty, dtype=float).tolist()
    W = (2 * math.pi * np.asarray(wraps, dtype=float)).tolist()
    WI = (np.asarray(wraps, dtype=float) / (2 * math.pi)).tolist()
    wrap_j = [j for j in range(6) if W[j] != 0.0]  # elsewhere x = 0.5 below: nothing to subtract
    B = graph.branch_lists(branches)  # B[v][b]: branch b of v (NaN for missing branches, never candidates)
    F = graph.free_lists(free)  # F[v]: v's free branches
    C: list = [None] * n  # C[v]: f(v) as a list, once fixed
    floor, sqrt, inf = math.floor, math.sqrt, math.inf
    heappush, heappop = heapq.heappush, heapq.heappop
    heap = [(0.0, 0, root, root_branch, -1)]
    counter = 1
    tent[root] = 0.0
    # lower bound of the objective while growing: fixed poses' costs, c_max for every pose without a free
    # branch or with a penalty of c_max (mapped, its cost includes the penalty), at least min(c, c_max) for
    # every other pose (Dijkstra fixes the rest at costs >= c, the cost of the pop)
    usable = free.any(axis=1)
    full = (usable & (np.asarray(penalty) >= c_max)).tolist()
    n_open = int(np.count_nonzero(usable)) - sum(full)
    settled = c_max * (n - n_open)
    check_bound = math.isfinite(bound)

    def wrapped(b, cu):
        """b - cu, wrapped on the wrapping joints: the difference the arm moves by (as joint_difference)."""
        d = list(map(sub, b, cu))
        for j in wrap_j:
            x = d[j] * WI[j] + 0.5
            if x < 0.0 or x >= 1.0:  # else floor(x) = 0: nothing to subtract
                d[j] -= W[j] * floor(x)
        return d

    def next_candidate(u, v):
        """u's best branch for v (and the edge cost) among those not yet failed, skipping those
        outside v's admissible box now (they would fail at their pop: the box only narrows).
        The first of the lowest costs, as an argmin over the branches would take it."""
        bx = box[v].tolist()
        cu, lv, hv, gone = C[u], bx[:6], [-x for x in bx[6:]], failed[(u, v)]
        best_b, best_c = -1, inf
        for bb in F[v]:
            if bb in gone:
                continue
            d = wrapped(B[v][bb], cu)
            if max(map(abs, d)) > eps:
                continue
            q = list(map(add, cu, d))
            if any(map(lt, q, lv)) or any(map(gt, q, hv)):
                continue
            sq = d[0] * d[0]  # summed in joint order, as graph.py's edge costs
            for x in d[1:]:
                sq += x * x
            ce = sqrt(sq)
            if ce < best_c:
                best_b, best_c = bb, ce
        return best_b, best_c

    # Admissible box of each pose's configuration, lo[v] <= f(v) <= hi[v]: the joint limits, narrowed with
    # bound_same_orientation to [conf_w - eps, conf_w + eps] of every mapped same-orientation neighbour w
    # (|q - conf_w|_inf <= eps for all w, one test). Row v of ``box`` is (lo[v], -hi[v]), so one maximum
    # narrows both sides (negation is exact; min(a, b) = -max(-a, -b)); only unfixed poses' rows are read.
    box = np.tile(np.concatenate([np.asarray(lower, dtype=float), -np.asarray(upper, dtype=float)]), (n, 1))
    so_nbr = graph.same_orientation_arrays if bound_same_orientation else None

    while heap:
        c, _, v, bv, u = heappop(heap)
        if fixed_branch[v] >= 0:
            continue
        if check_bound and settled + n_open * min(c, c_max) > bound:
            return Subspace(configuration=conf, branch=branch, parent=parent, cost=cost, root=root,
                            objective=math.inf, pruned=True)
        b = B[v][bv]
        if u < 0:
            q = list(b)
        else:
            if bv in failed.get((u, v), ()):
                continue  # a stale duplicate of a rejected candidate
            cu = C[u]
            d = wrapped(b, cu)
            q = list(map(add, cu, d))  # the configuration it leads to: in v's box?
            bx = box[v].tolist()
            outside = any(map(lt, q, bx[:6])) or any(map(gt, q, map(neg, bx[6:])))
            bu = fixed_branch[u]
            key = (u, bu, v, bv) if u < v else (v, bv, u, bu)
            if outside or not segments.free(key, cu, d):
                failed.setdefault((u, v), set()).add(bv)
                # alt[v][j]: the best not-yet-failed candidate from v's j-th neighbour
                av = alt.setdefault(v, {})
                av[nbr[v].index(u)] = next_candidate(u, v)
                # v's best remaining candidate over its fixed neighbours w (one push; others are
                # recomputed if it fails too, and later neighbours push when they improve on it):
                # cost(w) + the table's edge cost from f(w) (edge w -> v: rev of v's edge), or alt's;
                # inf for unfixed w (cost inf); the first of the lowest path costs (argmin)
                e0, e1 = e_ptr[v], e_ptr[v + 1]
                ws, ie = dst[e0:e1], rev[e0:e1]
                bws = branch[ws]
                total = cost[ws] + best_cost[ie, bws]
                for j, (bj, ce) in av.items():
                    total[j] = cost_l[nbr[v][j]] + ce
                top_j = int(total.argmin())
                top = float(total[top_j])
                if top < inf:
                    top_b = av[top_j][0] if top_j in av else int(best_branch[ie[top_j], bws[top_j]])
                    tent[v] = top + pen[v]
                    heappush(heap, (tent[v], counter, v, top_b, nbr[v][top_j]))
                    counter += 1
                else:
                    tent[v] = inf
                continue
        conf[v], branch[v], parent[v], cost[v] = q, bv, u, c
        C[v], fixed_branch[v], cost_l[v] = q, bv, c
        if full[v]:
            settled += c - c_max
        else:
            settled += c
            n_open -= 1
        tent[v] = -1.0  # fixed: never improved again
        if bound_same_orientation:  # narrow the boxes of v's same-orientation neighbours (fixed ones: unread)
            ws = so_nbr[v]
            box[ws] = np.maximum(box[ws], [x - eps for x in q] + [-(x + eps) for x in q])
        # relax v's edges that have a branch within eps of f(v) (plain Python numbers in the heap: NumPy
        # scalars make every push and comparison slower)
        for w, ce, bw in zip(r_nbr[v][bv], r_cost[v][bv], r_branch[v][bv]):
            cw = c + ce + pen[w]
            if cw < tent[w]:
                tent[w] = cw
                heappush(heap, (cw, counter, w, bw, v))
                counter += 1
    mapped = branch >= 0
    objective = float(np.sum(cost[mapped]) + c_max * np.count_nonzero(~mapped))
    return Subspace(configuration=conf, branch=branch, parent=parent, cost=cost, root=root, objective=objective)
