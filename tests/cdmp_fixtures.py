"""Smooth synthetic pose trajectories for CDMP tests (at rest at both ends)."""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations as rot


def min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def wavy_demo(duration=30.0, rate=100.0):
    """A 3-D path with wiggles and a varying orientation; (t, p, q)."""
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    m = min_jerk(t / duration)
    p = np.stack([0.3 + 0.2 * m + 0.05 * np.sin(2 * np.pi * 3 * m),
                  0.1 * np.sin(2 * np.pi * m),
                  0.2 + 0.05 * m + 0.03 * np.sin(2 * np.pi * 5 * m)], axis=1)
    q = rot.from_rpy(np.pi + 0.3 * np.sin(np.pi * m), 0.2 * m, 0.5 * np.sin(2 * np.pi * m))
    return t, p, q


def fixed_axis_demo(axis, theta0, theta1, duration=5.0, rate=100.0):
    """Rotation about a fixed axis with a min-jerk-plus-wiggle angle profile."""
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    m = min_jerk(t / duration)
    theta = theta0 + (theta1 - theta0) * m + 0.2 * np.sin(2 * np.pi * m)
    q = rot.from_axis_angle(np.broadcast_to(axis, (len(t), 3)), theta)
    return t, theta, q
