"""Paths through R*'s voxels: what a guided demonstrator can trace (thesis Sections 3.4, 3.6.1).

A guided operator moves the tool only through voxels of R*: translating
between grid neighbours along one axis with the orientation held, or
pivoting the wrist in place between two orientations of R* (Fig. 3.8:
"by pivoting the wrist forward, several red voxels disappear"). Such moves
never enter another voxel on the way, so a demonstration along the path
stays in R*. :func:`r_star_voxel_path` finds the shortest such path (SciPy's
Dijkstra on the graph of these moves).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from lfdia_drake.common.errors import InputError


def r_star_voxel_path(hap_map, start: int, goal: int, *, step: float | None = None,
                      pivot_cost_m: float = 0.05, max_pivot_rad: float = 0.8, allowed=None) -> list:
    """Pose indices from ``start`` to ``goal`` (both in R*) through R* only.

    Translations cost their length (m), pivots ``pivot_cost_m``; a pivot
    turns the tool by at most ``max_pivot_rad`` (a larger turn sweeps
    through other orientations' voxels). ``step`` is the grid spacing (m;
    default the nearest-neighbour distance). ``allowed`` (N,) bool narrows
    R* further (e.g. to voxels with clearance). Raises InputError if either
    end is outside or no path exists.
    """
    inside = hap_map.in_r_star if allowed is None else hap_map.in_r_star & np.asarray(allowed, bool)
    for name, i in (("start", start), ("goal", goal)):
        if not inside[i]:
            raise InputError(f"{name} pose {i} is not an allowed R* pose "
                             f"(status {hap_map.STATUS_NAMES[int(hap_map.status[i])]})")
    P = np.round(hap_map.positions, 9)
    if step is None:
        cells = np.unique(P, axis=0)
        d = np.linalg.norm(cells[:, None] - cells[None], axis=-1)
        step = float(np.min(d[d > 1e-9]))
    graph = _move_graph(hap_map, P, np.flatnonzero(inside), step, pivot_cost_m, max_pivot_rad)
    dist, prev = dijkstra(graph, directed=False, indices=start, return_predecessors=True)
    if not np.isfinite(dist[goal]):
        raise InputError(f"no path through R* from pose {start} to pose {goal}")
    path = [goal]
    while path[-1] != start:
        path.append(int(prev[path[-1]]))
    return path[::-1]


def _move_graph(hap_map, P, members, step, pivot_cost_m, max_pivot_rad):
    """Sparse (N, N) graph of the allowed moves between ``members``: translations and pivots, with their costs."""
    by_pos: dict = {}
    for i in members:
        by_pos.setdefault(tuple(P[i]), []).append(i)
    key_q = {i: _orientation_key(hap_map.quaternions[i]) for i in members}
    lookup = {(tuple(P[i]), key_q[i]): i for i in members}
    rows, cols, costs = [], [], []
    for u in members:
        qu = hap_map.quaternions[u]
        for w in by_pos[tuple(P[u])]:
            if w > u and 2 * np.arccos(min(1.0, abs(float(qu @ hap_map.quaternions[w])))) <= max_pivot_rad:
                rows.append(u), cols.append(w), costs.append(pivot_cost_m)
        for axis in range(3):  # the + neighbour; the graph is undirected
            p = P[u].copy()
            p[axis] = round(p[axis] + step, 9)
            w = lookup.get((tuple(p), key_q[u]))
            if w is not None:
                rows.append(u), cols.append(w), costs.append(step)
    n = len(hap_map.positions)
    return coo_matrix((costs, (rows, cols)), shape=(n, n)).tocsr()


def _orientation_key(q) -> tuple:
    q = np.asarray(q, float)
    q = q if q[0] >= 0 else -q
    return tuple(np.round(q, 6))
