"""Can a 6-DoF arm follow a tool path without a configuration change?

A pose path can be followed without a configuration change when some
continuous choice of IK branch along it stays collision-free: a *lift* of
the path into joint space (thesis Section 3.2: a reproducible motion maps
to a short, smooth, collision-free joint path). This module decides it on a
densely sampled path, independently of any controller:

- at every sample all closed-form branches (up to 8) and whether each is
  collision-free (the scene and the arm itself);
- sample i's branch a connects to sample i+1's branch b when every joint
  moves by at most ``max_step_rad`` (joints with more than a turn of range
  compared modulo 2 pi, so the check is generous about where a branch's
  copy lies and never misses a lift that joint limits would allow);
- a lift exists when some chain of connected, collision-free branches runs
  from the first sample to the last (forward reachability, O(n 8 x 8)).

With samples a few millimetres apart a continuous branch moves by far less
than ``max_step_rad`` between them except at a singularity, where branches
meet; a path that needs more than that between two samples needs a
configuration change (or the arm would have to be infinitely fast).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lfdia_drake.common.rotations import slerp, to_rigid_transform
from lfdia_drake.robot.kinematics import JOINT_LOWER, JOINT_UPPER

MAX_BRANCHES = 8


@dataclasses.dataclass(frozen=True)
class Lift:
    """Result of :func:`continuous_lift`.

    ``exists`` a collision-free continuous branch chain covers the path;
    ``first_break`` the first sample no chain from the start reaches (None
    if ``exists``); ``free_branches`` (n,) number of collision-free IK
    branches per sample (0 = no configuration of the arm reaches that
    pose, a halt whatever the controller); ``breaks`` the samples where a
    greedy follower must change configuration (restarting the chain there,
    each a forced change; empty if ``exists``).
    """

    exists: bool
    first_break: int | None
    free_branches: np.ndarray
    breaks: tuple


def densify(positions, quaternions, *, step_m: float = 0.004, step_rad: float = 0.02):
    """Samples along a polyline of poses: at most ``step_m`` (m) and ``step_rad`` apart (linear, slerp)."""
    P = np.asarray(positions, float)
    Q = np.asarray(quaternions, float)
    out_p, out_q = [P[0]], [Q[0]]
    for a in range(len(P) - 1):
        length = float(np.linalg.norm(P[a + 1] - P[a]))
        angle = 2.0 * math.acos(min(1.0, abs(float(Q[a] @ Q[a + 1]))))
        n = max(1, int(math.ceil(max(length / step_m, angle / step_rad))))
        u = np.arange(1, n + 1) / n
        out_p.extend(P[a] + u[:, None] * (P[a + 1] - P[a]))
        out_q.extend(slerp(Q[a], Q[a + 1], u))
    return np.array(out_p), np.array(out_q)


def branch_table(collision_model, positions, quaternions, frame: str = "flange"):
    """IK branches (n, 8, 6) rad (NaN where fewer) and their collision-free mask (n, 8)."""
    kin = collision_model.kinematics
    n = len(positions)
    B = np.full((n, MAX_BRANCHES, 6), np.nan)
    free = np.zeros((n, MAX_BRANCHES), bool)
    for i, (p, q) in enumerate(zip(positions, quaternions)):
        b = kin.ik(to_rigid_transform(p, q), frame)[:MAX_BRANCHES]
        B[i, :len(b)] = b
        if len(b):
            free[i, :len(b)] = ~collision_model.in_collision_batch(b)
    return B, free


def _step(a, b, wraps):
    """(8, 8) largest joint change from branches a (8, 6) to b (8, 6), inf where either is missing."""
    d = b[None, :, :] - a[:, None, :]
    d = np.where(wraps, (d + math.pi) % (2 * math.pi) - math.pi, d)
    return np.nan_to_num(np.abs(d).max(axis=2), nan=np.inf)


def _reach(B, free, start, max_step_rad, wraps):
    """First sample after ``start`` that no chain from ``start`` reaches, or None."""
    reach = free[start].copy()
    if not reach.any():
        return start
    for i in range(start + 1, len(B)):
        reach = free[i] & (reach[:, None] & (_step(B[i - 1], B[i], wraps) <= max_step_rad)).any(axis=0)
        if not reach.any():
            return i
    return None


def continuous_lift(collision_model, positions, quaternions, *, frame: str = "flange",
                    max_step_rad: float = 0.3) -> Lift:
    """Decide whether the sampled tool path (positions (n, 3) m, quaternions (n, 4)) has a lift."""
    B, free = branch_table(collision_model, positions, quaternions, frame)
    wraps = (JOINT_UPPER - JOINT_LOWER) > 2 * math.pi + 1e-9
    breaks, start = [], 0
    while (k := _reach(B, free, start, max_step_rad, wraps)) is not None:
        breaks.append(int(k))
        if not free[k].any():  # no configuration reaches this pose: the follower halts here
            break
        start = k
    return Lift(exists=not breaks, first_break=breaks[0] if breaks else None,
                free_branches=free.sum(axis=1), breaks=tuple(breaks))
