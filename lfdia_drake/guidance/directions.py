"""Guidance for several nominal directions with the device's history (thesis Section 7.2.3).

The thesis' view activates the poses whose forward axis is near the
device's (Section 3.4) and colours what lies outside the one R*; Section
7.2.3 notes that this is ambiguous away from a single nominal direction:
near a point, rotating the tool one way may be reproducible and rotating it
the other way may need a large joint change, and only a history of the
demonstration can tell the two apart. Here:

- :class:`DirectionSelector` chooses one of the scenario's task spaces by
  the angle between the device's forward axis and their nominal directions,
  with hysteresis: it leaves the current direction only when another is
  nearer by more than ``hysteresis_rad``, so an axis between two directions
  does not make the view flicker between them.
- :class:`BranchTracker` follows the configuration the robot would take
  along the device's path: at each device pose, the closed-form IK branch
  nearest (L-inf, wrapping joints unwrapped) to the previous configuration,
  kept inside the joint limits. A step whose nearest branch lies more than
  ``jump_rad`` away is a configuration change the demonstration itself
  required (a flip through a singularity region, a wrapped joint at its
  limit, or the branch blocked by the scene at this pose).
- :func:`branch_status` is the red rule: a pose of the chosen direction is
  reproducible from the branch the demonstration is on when one of its
  branches with that id (:func:`~lfdia_drake.robot.kinematics.configuration_branch`)
  is free; else it is unreachable (no IK), collision (no branch free) or a
  configuration change (free only on other branches).
- :class:`DirectionalGuidance` ties them to a
  :class:`~lfdia_drake.hap.directions.MultiDirectionMap` and gives the view
  the per-pose status to draw (poses of other directions count as
  reproducible: nothing of theirs is drawn).

Before the tracker has a configuration (no reachable device pose yet) the
view shows the chosen direction's R* classes, as the one-direction view does.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.rotations import to_rigid_transform, z_axis
from lfdia_drake.hap.ik_stage import joint_difference, wrapping_joints
from lfdia_drake.hap.map import COLLISION, CONFIGURATION_CHANGE, REPRODUCIBLE, UNREACHABLE
from lfdia_drake.robot.kinematics import configuration_branch

#: Default hysteresis between two directions, rad (10 deg).
HYSTERESIS_RAD = math.radians(10.0)
#: Default largest L-inf joint step between two device samples that is not a configuration change, rad.
JUMP_RAD = 1.0


class DirectionSelector:
    """Chooses a nominal direction for the device's forward axis, with hysteresis.

    ``directions`` (D, 3) nominal tool z axes in W (normalised here);
    ``hysteresis_rad`` >= 0. :meth:`choose` returns the index of the
    direction in use: the nearest at the first call; afterwards another
    direction j replaces the current one c only when
    ``angle(z, d_j) < angle(z, d_c) - hysteresis_rad``.
    """

    def __init__(self, directions, *, hysteresis_rad: float = HYSTERESIS_RAD):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        n = np.linalg.norm(d, axis=1)
        if len(d) == 0 or not np.all(n > 1e-9):
            raise InputError(f"DirectionSelector: directions {d.tolist()} must be one or more non-zero 3-vectors")
        if not hysteresis_rad >= 0.0:
            raise InputError(f"DirectionSelector: hysteresis_rad = {hysteresis_rad}: must be >= 0 rad")
        self.directions = d / n[:, None]
        self.hysteresis_rad = float(hysteresis_rad)
        self.current: int | None = None

    def angles(self, z_WD) -> np.ndarray:
        """Angles (D,) rad between the unit forward axis and every direction."""
        z = np.asarray(z_WD, dtype=float).reshape(3)
        n = np.linalg.norm(z)
        if not np.isfinite(n) or n < 1e-9:
            raise InputError(f"device forward axis {z} must be finite and non-zero")
        return np.arccos(np.clip(self.directions @ (z / n), -1.0, 1.0))

    def choose(self, z_WD) -> int:
        a = self.angles(z_WD)
        best = int(np.argmin(a))
        if self.current is None or a[best] < a[self.current] - self.hysteresis_rad:
            self.current = best
        return self.current

    def reset(self) -> None:
        self.current = None


def branch_status(free, branch_ids, n_ik, branch: int) -> np.ndarray:
    """Status (N,) int8 of poses seen from closed-form branch ``branch`` (0..7).

    ``free`` (N, 8) bool, ``branch_ids`` (N, 8) int (-1 missing) and
    ``n_ik`` (N,) of the map's per-pose stage. Reproducible where a free
    branch has id ``branch``; unreachable where there is no IK branch;
    collision where no branch is free; configuration change otherwise
    (free only on another branch).
    """
    free = np.asarray(free, dtype=bool)
    ids = np.asarray(branch_ids)
    if free.shape != ids.shape or free.ndim != 2 or len(np.asarray(n_ik)) != len(free):
        raise InputError(f"branch_status: free {free.shape}, branch_ids {ids.shape} and n_ik "
                         f"{np.shape(n_ik)} must be (N, 8), (N, 8) and (N,)")
    out = np.full(len(free), CONFIGURATION_CHANGE, dtype=np.int8)
    out[~free.any(axis=1)] = COLLISION
    out[np.asarray(n_ik) == 0] = UNREACHABLE
    out[np.any(free & (ids == int(branch)), axis=1)] = REPRODUCIBLE
    return out


@dataclasses.dataclass(frozen=True)
class TrackStep:
    """One step of :class:`BranchTracker`.

    ``q`` (6,) rad the tracked configuration (None before the first
    reachable pose), ``branch`` its id (-1: none yet), ``reachable`` the
    device pose has an IK branch, ``jump_rad`` the L-inf joint step taken,
    ``configuration_change`` the step exceeded ``jump_rad`` (the
    demonstration required a configuration change here).
    """

    q: np.ndarray | None
    branch: int
    reachable: bool
    jump_rad: float
    configuration_change: bool


class BranchTracker:
    """The configuration a robot following the device would be in (see the module docstring).

    Parameters
    ----------
    ik : callable ``ik(X_WT (4, 4), frame) -> (k, 6)`` rad (``RobotKinematics.ik``)
    lower, upper : (6,) rad joint limits
    frame : tool frame of the device poses
    jump_rad : the largest L-inf step that is not a configuration change, rad
    """

    def __init__(self, ik, lower, upper, *, frame: str = "flange", jump_rad: float = JUMP_RAD):
        if not jump_rad > 0.0:
            raise InputError(f"BranchTracker: jump_rad = {jump_rad}: must be > 0 rad")
        self.ik, self.frame, self.jump_rad = ik, frame, float(jump_rad)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.wraps = wrapping_joints(self.lower, self.upper)
        self.q: np.ndarray | None = None
        self.branch = -1

    def reset(self, q=None) -> None:
        """Forget the history (``q``: start from this configuration)."""
        self.q = None if q is None else np.asarray(q, float).copy()
        self.branch = -1 if q is None else int(configuration_branch(self.q))

    def candidates(self, X_WT) -> tuple[np.ndarray, np.ndarray]:
        """(k, 6) closed-form branches of X_WT, each shifted by 2 pi turns to continue the tracked
        configuration inside the limits, and their ids (k,)."""
        Q = np.asarray(self.ik(X_WT, self.frame), dtype=float).reshape(-1, 6)
        if self.q is None or not len(Q):
            return Q, configuration_branch(Q) if len(Q) else np.empty(0, dtype=np.int64)
        C = self.q + joint_difference(Q, self.q, self.wraps)
        two_pi = 2 * math.pi * self.wraps
        C = np.where(C > self.upper, C - two_pi, C)  # the continuing turn is past a limit:
        C = np.where(C < self.lower, C + two_pi, C)  # the branch is reached the other way round
        return C, configuration_branch(C)

    def update(self, X_WT, *, blocked=()) -> TrackStep:
        """Follow the device to X_WT (4, 4); ``blocked`` ids are not usable here (scene contact)."""
        Q, ids = self.candidates(X_WT)
        if not len(Q):
            return TrackStep(q=None if self.q is None else self.q.copy(), branch=self.branch, reachable=False,
                             jump_rad=0.0, configuration_change=False)
        usable = ~np.isin(ids, list(blocked))
        if usable.any():
            Q, ids = Q[usable], ids[usable]
        if self.q is None:  # no history: the caller's reset(q) chooses the start; else the first branch
            self.q, self.branch = Q[0].copy(), int(ids[0])
            return TrackStep(q=self.q.copy(), branch=self.branch, reachable=True, jump_rad=0.0,
                             configuration_change=False)
        step = np.max(np.abs(Q - self.q), axis=1)
        j = int(np.argmin(step))
        self.q, self.branch = Q[j].copy(), int(ids[j])
        return TrackStep(q=self.q.copy(), branch=self.branch, reachable=True, jump_rad=float(step[j]),
                         configuration_change=bool(step[j] > self.jump_rad))


@dataclasses.dataclass(frozen=True, eq=False)
class GuidanceFrame:
    """What :meth:`DirectionalGuidance.update` decided for one device pose.

    ``direction`` index and ``name``; ``status`` (N,) int8 for the view
    (concatenated poses of the map); ``status_changed`` since the last
    frame; ``track`` the :class:`TrackStep`; ``warning`` the text to show
    ('' none).
    """

    direction: int
    name: str
    status: np.ndarray
    status_changed: bool
    track: TrackStep
    warning: str


class DirectionalGuidance:
    """Direction choice and branch rule over a :class:`~lfdia_drake.hap.directions.MultiDirectionMap`.

    Parameters
    ----------
    hap_map : MultiDirectionMap (or an object with its attributes)
    ik, lower, upper, frame : as :class:`BranchTracker`
    hysteresis_rad, jump_rad : as :class:`DirectionSelector`, :class:`BranchTracker`
    """

    def __init__(self, hap_map, ik, lower, upper, *, frame: str = "flange", hysteresis_rad: float = HYSTERESIS_RAD,
                 jump_rad: float = JUMP_RAD):
        self.map = hap_map
        self.selector = DirectionSelector(hap_map.directions, hysteresis_rad=hysteresis_rad)
        self.tracker = BranchTracker(ik, lower, upper, frame=frame, jump_rad=jump_rad)
        self._key = None
        self.status = np.asarray(hap_map.status, dtype=np.int8).copy()
        self.changes = 0  # configuration changes the demonstration required so far
        self._half = [0.5 * _grid_step(hap_map.positions[hap_map.direction_poses(k)])
                      for k in range(len(hap_map.directions))]

    def reset(self) -> None:
        """Forget the device's history (a new demonstration)."""
        self.tracker.reset()
        self.selector.reset()
        self._key = None
        self.changes = 0

    def refresh(self) -> np.ndarray:
        """The status after a map update (dynamic objects), for the current direction and branch."""
        self._key = None
        if self.selector.current is not None:
            self._set_status(self.selector.current, self.tracker.branch)
        return self.status

    def update(self, p_WD, q_WD) -> GuidanceFrame:
        k = self.selector.choose(z_axis(np.asarray(q_WD, float)))
        X = to_rigid_transform(p_WD, q_WD).GetAsMatrix4()
        if self.tracker.q is None:
            self._start(k, p_WD, X)
        track = self.tracker.update(X, blocked=self._blocked(k, p_WD, q_WD))
        if track.configuration_change:
            self.changes += 1
        changed = self._set_status(k, track.branch)
        warning = ""
        if track.configuration_change:
            warning = (f"this motion needed a configuration change (a joint jump of {track.jump_rad:.1f} rad): "
                       f"the robot cannot follow it smoothly")
        elif not track.reachable:
            warning = "the device is out of the robot's reach"
        return GuidanceFrame(direction=k, name=self.map.names[k], status=self.status, status_changed=changed,
                             track=track, warning=warning)

    # -- internals -------------------------------------------------------------------
    def _start(self, k: int, p_WD, X) -> None:
        """Start on the branch of direction k's R* at the nearest R* pose (as the map would reproduce it)."""
        sl = self.map.direction_poses(k)
        idx = np.flatnonzero(self.map.in_r_star[sl]) + sl.start
        if not len(idx):
            return
        i = idx[np.argmin(np.linalg.norm(self.map.positions[idx] - np.asarray(p_WD, float), axis=1))]
        b = self.map.r_star_branch[i]
        want = int(self.map.branch_ids[i, b])
        Q = np.asarray(self.tracker.ik(X, self.tracker.frame), dtype=float).reshape(-1, 6)
        if len(Q):
            ids = configuration_branch(Q)
            same = np.flatnonzero(ids == want)
            self.tracker.reset(Q[same[0]] if len(same) else self.map.branches[i, b])

    def _blocked(self, k: int, p_WD, q_WD) -> set:
        """Branch ids not free at the map pose of direction k in the device's voxel (its centre within
        half a grid step on every axis) and within 30 deg of its axis: the scene blocks them there."""
        sl = self.map.direction_poses(k)
        P = self.map.positions[sl]
        offset = np.abs(P - np.asarray(p_WD, float))
        d = np.linalg.norm(offset, axis=1)
        z = z_axis(np.asarray(q_WD, float))
        inside = np.all(offset <= self._half[k] + 1e-9, axis=1)  # the device's voxel
        near = np.flatnonzero(inside & (self.map.forward_axes[sl] @ z >= math.cos(math.pi / 6)))
        if not len(near):
            return set()
        i = sl.start + near[np.argmin(d[near])]
        ids, free = self.map.branch_ids[i], self.map.free[i]
        return {int(b) for b in ids[(ids >= 0) & ~free]} - {int(b) for b in ids[(ids >= 0) & free]}

    def _set_status(self, k: int, branch: int) -> bool:
        key = (k, branch)
        if key == self._key:
            return False
        self._key = key
        status = np.full(len(self.map), REPRODUCIBLE, dtype=np.int8)
        sl = self.map.direction_poses(k)
        if branch < 0:
            status[sl] = self.map.status[sl]
        else:
            status[sl] = branch_status(self.map.free[sl], self.map.branch_ids[sl], self.map.n_ik[sl], branch)
        self.status = status
        return True


def _grid_step(P) -> float:
    """Smallest non-zero coordinate spacing of grid positions P (m)."""
    steps = [np.diff(np.unique(np.round(P[:, j], 9))) for j in range(3)]
    steps = [s[s > 1e-9].min() for s in steps if len(s) and np.any(s > 1e-9)]
    return float(min(steps)) if steps else 0.1
