"""A simulated operator who demonstrates by looking at the guidance view (thesis Sections 3.4, 3.6).

The operator of the thesis' validation (Fig. 3.8) and user study sees the
scene, the blue arrow of the device and the red voxels the view activates
for the device's current orientation; where a route is red it pivots the
device (red voxels disappear for another tilt) or traces a path around
them. :class:`ViewGuidedOperator` does that and nothing more:

- its only input about the robot is a *view*: an object with one method,
  ``look(p_WD, q_WD) -> RenderedFrame`` (red box centres, which are
  faded, the box edge, the arrow's alert). It never sees HAP status, R*,
  IK branches or configurations (structurally: the operator calls nothing
  else on the view; ``tests/test_ch3_validation.py`` gives it a view that
  raises on any other attribute, and a map with scrambled configurations
  that renders the same gives the same demonstration);
- it raises the device above the task space and turns it through its
  repertoire of tilts (tool down and 45 deg towards +-x, +-y), which shows
  every layer's red voxels for each tilt (layers above the device are
  hidden, Section 3.4); the drawn boxes give the grid and its extent;
- it plans each leg of its intended route (start, via points, goal) as the
  cheapest chain of grid cells and tilts that are not red: moving costs
  the distance (m), pivoting ``pivot_cost_m``, and each red box touching
  the next cell ``proximity_cost_m`` (it keeps away from red, as people do);
  each intended point is held at the nearest cell and tilt that is not
  red (the users of Section 3.6.2 re-placed the weld box); a via point
  with nothing but red within ``via_reach`` box edges is dropped (the
  operator goes another way);
- it pivots between tool down and one tilt at a time, where both are
  not red (a pivot from one tilt to another sweeps through "down");
- it smooths the chain the way a hand does: straight strokes within one
  layer between pivots and height changes, as long as the stroke stays
  ``margin`` (fraction of a box edge) outside every red box, judged from
  frames along the stroke.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math

import numpy as np

from lfdia_drake.common.errors import GuidanceError
from lfdia_drake.common.rotations import from_axis_angle, multiply

_DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _tilt(axis, deg):
    return multiply(from_axis_angle(axis, math.radians(deg)), _DOWN)


#: The operator's repertoire of device orientations (w, x, y, z): tool down, then tilted 45 deg
#: towards +x, -x, +y, -y (rotations about W y and W x of the downward pose).
REPERTOIRE = np.array([_DOWN, _tilt([0, 1, 0], -45), _tilt([0, 1, 0], 45), _tilt([1, 0, 0], 45),
                       _tilt([1, 0, 0], -45)])
_NEIGHBOURS = [d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]
_STEPS = [(d, math.sqrt(sum(v * v for v in d))) for d in _NEIGHBOURS]


@dataclasses.dataclass(frozen=True)
class GuidedDemonstration:
    """Waypoints of the operator's demonstration: positions (m, 3), quaternions (m, 4) and what it did."""

    positions: np.ndarray
    quaternions: np.ndarray
    pivots: int
    moved_endpoints: int
    looks: int


class _Eyes:
    """What the operator has seen: red cells per tilt on the lattice the boxes show.

    ``blocked[o][cell]`` red for tilt o, or the device's tip (``tool_length_m``
    along its forward axis) closer than ``floor_clearance_m`` to the bench top
    the operator sees at ``floor_z_m``; ``near[o][cell]`` red boxes among the
    cell's 26 neighbours.
    """

    def __init__(self, view, repertoire, height_m: float, *, tool_length_m: float, floor_z_m: float,
                 floor_clearance_m: float):
        self.view, self.looks = view, 0
        frames = [self._look(np.array([0.0, 0.0, height_m]), q) for q in repertoire]
        seen = [f.red_centres for f in frames if len(f.red_centres)]
        if not seen:
            raise GuidanceError("the guidance view shows no red voxel in any tilt: nothing to steer by")
        self.size = float(frames[0].voxel_size)
        allc = np.vstack(seen)
        self.origin = allc[0]
        every = self._cells(allc)
        self.lo, self.hi = every.min(axis=0), every.max(axis=0)
        shape = tuple(self.hi - self.lo + 1)
        self.blocked = np.zeros((len(repertoire),) + shape, bool)
        z = self.origin[2] + self.size * (self.lo[2] + np.arange(shape[2]))
        for o, (f, q) in enumerate(zip(frames, repertoire)):
            c = self._cells(f.red_centres) - self.lo
            self.blocked[o][tuple(c.T)] = True
            tip_z = z + tool_length_m * _forward_z(q)
            self.blocked[o][:, :, tip_z < floor_z_m + floor_clearance_m] = True
        red = np.zeros_like(self.blocked)
        for o, f in enumerate(frames):
            red[o][tuple((self._cells(f.red_centres) - self.lo).T)] = True
        padded = np.pad(red, ((0, 0), (1, 1), (1, 1), (1, 1)))
        self.near = sum(padded[:, 1 + dx:padded.shape[1] - 1 + dx, 1 + dy:padded.shape[2] - 1 + dy,
                               1 + dz:padded.shape[3] - 1 + dz] for dx, dy, dz in _NEIGHBOURS).astype(int)

    def _look(self, p, q):
        self.looks += 1
        return self.view.look(p, q)

    def _cells(self, centres):
        return np.round((np.asarray(centres, float) - self.origin) / self.size).astype(np.int64).reshape(-1, 3)

    def cell_of(self, p):
        """Lattice cell (index into the arrays) nearest to point p (m), clipped to the seen extent."""
        return tuple(int(v) for v in np.clip(self._cells(p)[0], self.lo, self.hi) - self.lo)

    def centre(self, c):
        return self.origin + self.size * (np.asarray(c, float) + self.lo)

    def free(self, c, o) -> bool:
        shape = self.blocked.shape[1:]
        return all(0 <= c[k] < shape[k] for k in range(3)) and not self.blocked[o][c]

    def stroke_clear(self, a, b, o, margin: float) -> bool:
        """The straight stroke a -> b (m) keeps ``margin`` box edges outside every red box of tilt o, as seen."""
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / (0.2 * self.size))) + 1)
        q = REPERTOIRE[o]
        reach = (0.5 + margin) * self.size
        for s in np.linspace(0.0, 1.0, n):
            p = a + s * (b - a)
            frame = self._look(p + np.array([0.0, 0.0, 0.5 * self.size]), q)  # the device's own layer is shown
            if len(frame.red_centres) and np.any(np.all(np.abs(frame.red_centres - p) < reach, axis=1)):
                return False
        return True


def _forward_z(q) -> float:
    """W z component of the unit forward (tool z) axis of quaternion q (w, x, y, z)."""
    w, x, y, _ = q
    return float(1.0 - 2.0 * (x * x + y * y))


@dataclasses.dataclass
class ViewGuidedOperator:
    """The simulated operator (module docstring). Costs in m; ``margin`` in box edges."""

    pivot_cost_m: float = 0.05
    proximity_cost_m: float = 0.02
    margin: float = 0.2
    overview_height_m: float = 2.0
    #: What the operator knows without the view: its own device (the RG6 mock-up reaches 0.25 m
    #: beyond the flange) and the bench top it sees (z = 0 m, kept 2 cm below the tip).
    tool_length_m: float = 0.25
    floor_z_m: float = 0.0
    floor_clearance_m: float = 0.02

    #: Moves between cells: the 6 faces (traced round what is red) or also edges and corners (26).
    diagonal_moves: bool = False
    #: A via point whose nearest cell that is not red lies farther than this (box edges) is dropped.
    via_reach: float = 1.0

    def _steps(self):
        return _STEPS if self.diagonal_moves else [(d, w) for d, w in _STEPS if w == 1.0]

    def demonstrate(self, view, route, orientation=_DOWN) -> GuidedDemonstration:
        """Demonstrate the intended ``route`` (points (k, 3) m, k >= 2) preferring ``orientation``."""
        eyes = _Eyes(view, REPERTOIRE, self.overview_height_m, tool_length_m=self.tool_length_m,
                     floor_z_m=self.floor_z_m, floor_clearance_m=self.floor_clearance_m)
        prefer = int(np.argmax(np.abs(REPERTOIRE @ np.asarray(orientation, float))))
        route = np.asarray(route, float)
        states, moved = [], 0
        for k, p in enumerate(route):
            s, dist = self._settle(eyes, p, prefer)
            if 0 < k < len(route) - 1 and dist > self.via_reach * eyes.size:
                continue  # a via point the view shows red all round: go another way
            states.append(s)
            moved += int(dist > 0.5 * eyes.size * math.sqrt(3))
        chain = [states[0]]
        for a, b in zip(states[:-1], states[1:]):
            chain += self._plan(eyes, a, b)[1:]
        P, Q, pivots = self._smooth(eyes, chain)
        return GuidedDemonstration(positions=P, quaternions=Q, pivots=pivots, moved_endpoints=moved, looks=eyes.looks)

    def _settle(self, eyes, p, prefer):
        """The state nearest to point p (m) that is not red, the preferred tilt on ties; (state, distance m)."""
        free = np.argwhere(~eyes.blocked)
        if not len(free):
            raise GuidanceError("every cell of the guidance view is red in every tilt")
        centres = eyes.centre(free[:, 1:])
        dist = np.linalg.norm(centres - np.asarray(p, float), axis=1)
        k = int(np.argmin(dist + 1e-3 * (free[:, 0] != prefer)))
        o, *c = (int(v) for v in free[k])
        return (tuple(c), o), float(dist[k])

    def _plan(self, eyes, start, goal):
        """Cheapest chain of (cell, tilt) states from start to goal that are not red (Dijkstra)."""
        size = eyes.size
        dist, back, heap = {start: 0.0}, {}, [(0.0, start)]
        while heap:
            d, s = heapq.heappop(heap)
            if s == goal:
                break
            if d > dist[s]:
                continue
            c, o = s
            steps = [(((c[0] + dc[0], c[1] + dc[1], c[2] + dc[2]), o), size * w) for dc, w in self._steps()]
            # pivots between tool down and one tilt (tilt to tilt passes through down anyway)
            steps += [((c, o2), self.pivot_cost_m) for o2 in (range(1, len(REPERTOIRE)) if o == 0 else (0,))]
            for t, w in steps:
                if not eyes.free(*t):
                    continue
                nd = d + w + self.proximity_cost_m * eyes.near[t[1]][t[0]]
                if nd < dist.get(t, math.inf):
                    dist[t], back[t] = nd, s
                    heapq.heappush(heap, (nd, t))
        if goal not in dist:
            raise GuidanceError(f"no route the guidance view shows free from cell {start[0]} to cell {goal[0]}")
        chain = [goal]
        while chain[-1] != start:
            chain.append(back[chain[-1]])
        return chain[::-1]

    def _smooth(self, eyes, chain):
        """Straight strokes between pivots while they stay clear of red (as seen); pivots in place."""
        P, Q, pivots, i = [eyes.centre(chain[0][0])], [REPERTOIRE[chain[0][1]]], 0, 0
        while i < len(chain) - 1:
            c, o = chain[i]
            if chain[i + 1][1] != o:  # a pivot: turn the device where it is
                P.append(eyes.centre(c))
                Q.append(REPERTOIRE[chain[i + 1][1]])
                pivots, i = pivots + 1, i + 1
                continue
            j = i + 1
            while (j + 1 < len(chain) and chain[j + 1][1] == o and chain[j + 1][0][2] == c[2]
                   and eyes.stroke_clear(eyes.centre(c), eyes.centre(chain[j + 1][0]), o, self.margin)):
                j += 1
            P.append(eyes.centre(chain[j][0]))
            Q.append(REPERTOIRE[o])
            i = j
        return np.array(P), np.array(Q), pivots
