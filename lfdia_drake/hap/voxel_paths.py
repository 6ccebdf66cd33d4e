"""Paths through R*'s voxels: what a guided demonstrator can trace (thesis Sections 3.4, 3.6.1).

A guided operator moves the tool only through voxels of R*: translating
between grid neighbours along one axis with the orientation held, or
pivoting the wrist in place between two orientations of R* (Fig. 3.8:
"by pivoting the wrist forward, several red voxels disappear"). Such moves
never enter another voxel on the way, so a demonstration along the path
stays in R*. :func:`r_star_voxel_path` finds the shortest such path.
"""

from __future__ import annotations

import heapq

import numpy as np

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
    members = np.flatnonzero(inside)
    by_pos: dict = {}
    for i in members:
        by_pos.setdefault(tuple(P[i]), []).append(i)
    key_q = {i: _orientation_key(hap_map.quaternions[i]) for i in members}
    lookup = {(tuple(P[i]), key_q[i]): i for i in members}
    dist = {start: 0.0}
    prev = {}
    heap = [(0.0, start)]
    while heap:
        c, u = heapq.heappop(heap)
        if u == goal:
            break
        if c > dist[u]:
            continue
        pu = P[u]
        qu = hap_map.quaternions[u]
        moves = [(w, pivot_cost_m) for w in by_pos[tuple(pu)]
                 if w != u and 2 * np.arccos(min(1.0, abs(float(qu @ hap_map.quaternions[w])))) <= max_pivot_rad]
        for axis in range(3):
            for sign in (-1.0, 1.0):
                p = pu.copy()
                p[axis] = round(p[axis] + sign * step, 9)
                w = lookup.get((tuple(p), key_q[u]))
                if w is not None:
                    moves.append((w, step))
        for w, dc in moves:
            if c + dc < dist.get(w, np.inf):
                dist[w] = c + dc
                prev[w] = u
                heapq.heappush(heap, (c + dc, w))
    if goal not in dist:
        raise InputError(f"no path through R* from pose {start} to pose {goal}")
    path = [goal]
    while path[-1] != start:
        path.append(prev[path[-1]])
    return path[::-1]


def _orientation_key(q) -> tuple:
    q = np.asarray(q, float)
    q = q if q[0] >= 0 else -q
    return tuple(np.round(q, 6))
