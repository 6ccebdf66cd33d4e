"""What a CDMP hands out: its state at one instant and a sampled rollout.

Kept apart from :mod:`lfdia_drake.cdmp.model` so that the rollout
integrators (:mod:`lfdia_drake.cdmp.rollout`) and the model import them
without a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from lfdia_drake.common import rotations as rot


class DmpState:
    """State of a CDMP at one instant, as handed to coupling terms.

    Attributes ``t`` (s), ``s`` (phase), ``y`` (6,) error coordinates,
    ``z`` (6,) tau-scaled velocities, ``tau`` (s), ``p_goal`` (3,),
    ``q_goal`` (4,). Derived on demand: ``x`` (3,) = position p (m),
    ``e_q`` (3,) rad, ``v_x``, ``w_q`` (3,) tau-scaled velocities, ``p``,
    ``q`` (4,), ``v`` (3,) m/s, ``omega`` (3,) rad/s world frame. The
    velocities are those of the uncoupled state ``z / tau``; the coupling
    being evaluated cannot see its own velocity term.
    """

    def __init__(self, t, s, y, z, tau, p_goal, q_goal):
        self.t, self.s, self.y, self.z, self.tau = t, s, y, z, tau
        self.p_goal, self.q_goal = p_goal, q_goal

    x = property(lambda self: self.y[:3] + self.p_goal)
    p = x
    e_q = property(lambda self: self.y[3:])
    v_x = property(lambda self: self.z[:3])
    w_q = property(lambda self: self.z[3:])

    @cached_property
    def dy(self) -> np.ndarray:
        """Time derivative of ``y`` (6,): m/s and rad/s of ``e_q``."""
        return self.z / self.tau

    @cached_property
    def q(self) -> np.ndarray:
        return rot.multiply(rot.rotation_vector_to_quaternion(-self.y[3:]), self.q_goal)

    @property
    def v(self) -> np.ndarray:
        return self.dy[:3]

    @cached_property
    def omega(self) -> np.ndarray:
        return angular_velocity(self.y[3:], self.dy[3:])


def angular_velocity(e_q, de_q) -> np.ndarray:
    """World angular velocity (..., 3) rad/s from ``e_q`` and its rate.

    ``q = Exp(-e_q) q_T`` with a constant goal, so ``omega = J_l(-e_q) (-de_q/dt)``.
    """
    e_q, de_q = np.asarray(e_q, float), np.asarray(de_q, float)
    if e_q.ndim == 1 and de_q.ndim == 1:  # one state (every control step): J_l(-e) v in floats
        return -np.array(left_jacobian_neg_apply(e_q.tolist(), de_q.tolist()))
    jl = rot.left_jacobian(-e_q)
    return -np.einsum("...ij,...j->...i", jl, de_q)


def left_jacobian_neg_apply(e, v) -> tuple:
    """``J_l(-e) v`` for one rotation vector ``e`` and vector ``v`` (3 floats each), as 3 floats:
    ``v - c1 e x v + c2 e x (e x v)`` with the coefficients of
    :func:`lfdia_drake.common.rotations.left_jacobian`."""
    ex, ey, ez = e
    vx, vy, vz = v
    c1, c2 = rot.left_jacobian_coefficients(ex * ex + ey * ey + ez * ez)
    cx, cy, cz = ey * vz - ez * vy, ez * vx - ex * vz, ex * vy - ey * vx  # e x v
    dx, dy, dz = ey * cz - ez * cy, ez * cx - ex * cz, ex * cy - ey * cx  # e x (e x v)
    return vx - c1 * cx + c2 * dx, vy - c1 * cy + c2 * dy, vz - c1 * cz + c2 * dz


@dataclass
class Rollout:
    """A reproduced trajectory, sampled every ``dt``.

    ``t`` (n,) s from 0; ``positions`` (n,3) m; ``quaternions`` (n,4);
    ``velocities`` (n,3) m/s; ``angular_velocities`` (n,3) rad/s (world);
    ``phase`` (n,); ``y``, ``z`` (n,6) internal state;
    ``coupling_acceleration``, ``coupling_velocity`` (n,6).
    """

    t: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray
    phase: np.ndarray
    y: np.ndarray
    z: np.ndarray
    coupling_acceleration: np.ndarray
    coupling_velocity: np.ndarray
    tau: float = 0.0
    method: str = ""
    extras: dict = field(default_factory=dict)
