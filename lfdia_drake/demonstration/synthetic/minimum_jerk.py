"""Minimum-jerk profiles and smooth pose segments for synthetic human motion.

The minimum-jerk profile (Flash and Hogan) ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``
takes a point from rest to rest in normalised time ``u`` in [0, 1] with zero
velocity and acceleration at both ends; human point-to-point reaches follow
it closely. Orientations are interpolated on the shorter great arc (slerp)
with the same timing, so angular velocity also vanishes at the ends.

A :func:`pose_segment` lets the horizontal, vertical and rotational parts run
in sub-windows of the segment (a hand lifts before it travels, aligns before
it sets down) and adds a vertical lift and a small tilt that are zero, with
zero velocity and acceleration, at both ends.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations


def min_jerk(u) -> np.ndarray:
    """Minimum-jerk progress ``s(u)`` in [0, 1]; ``u`` is clipped to [0, 1]."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def min_jerk_rate(u) -> np.ndarray:
    """``ds/du`` of :func:`min_jerk` (zero at u = 0 and u = 1, and outside)."""
    u = np.asarray(u, dtype=float)
    inside = (u > 0.0) & (u < 1.0)
    return np.where(inside, 30.0 * u**2 * (1.0 - u) ** 2, 0.0)


def bump(u) -> np.ndarray:
    """``64 u^3 (1 - u)^3``: 1 at u = 0.5, zero with zero slope and curvature at 0, 1."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return 64.0 * (u * (1.0 - u)) ** 3


def window(u, start: float, end: float) -> np.ndarray:
    """Map ``u`` in [start, end] (fractions of a segment) linearly onto [0, 1], clipped."""
    if not 0.0 <= start < end <= 1.0:
        raise ValueError(f"window needs 0 <= start < end <= 1; got ({start}, {end})")
    return np.clip((np.asarray(u, dtype=float) - start) / (end - start), 0.0, 1.0)


slerp = rotations.slerp  # q0 (s = 0) to q1 (s = 1) along the shorter arc


def pose_segment(u, p0, p1, q0, q1, *, lift: float = 0.0, tilt=(0.0, 0.0, 0.0),
                 xy_window=(0.0, 1.0), z_window=(0.0, 1.0), rot_window=(0.0, 1.0)):
    """Rest-to-rest pose motion sampled at normalised times ``u``.

    Parameters
    ----------
    u : array_like, shape (k,)
        Normalised time in [0, 1].
    p0, p1 : array_like, shape (3,)
        Start and end positions, m.
    q0, q1 : array_like, shape (4,)
        Start and end orientations (w, x, y, z).
    lift : float
        Peak extra height (m) added along world z mid-segment (a :func:`bump`).
    tilt : array_like, shape (3,)
        Peak extra rotation vector (rad, world frame) applied mid-segment.
    xy_window, z_window, rot_window : (float, float)
        Fractions of the segment in which the horizontal, vertical and
        rotational minimum-jerk progress happens.

    Returns
    -------
    positions : ndarray, shape (k, 3)
    quaternions : ndarray, shape (k, 4)
    """
    u = np.atleast_1d(np.asarray(u, dtype=float))
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    s_xy = min_jerk(window(u, *xy_window))[:, None]
    s_z = min_jerk(window(u, *z_window))
    pos = np.empty((len(u), 3))
    pos[:, :2] = p0[:2] + s_xy * (p1[:2] - p0[:2])
    pos[:, 2] = p0[2] + s_z * (p1[2] - p0[2]) + lift * bump(u)
    q = slerp(q0, q1, min_jerk(window(u, *rot_window)))
    tilt = np.asarray(tilt, dtype=float)
    if np.any(tilt):
        q = rotations.multiply(rotations.rotation_vector_to_quaternion(bump(u)[:, None] * tilt), q)
    return pos, q
