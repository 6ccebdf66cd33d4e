"""Rigid-body radial Euclidean distances (thesis 5.11 to 5.14) and gradients.

The end-effector shape E is a superquadric rigidly attached to the tool frame
T that the CDMP moves: ``X_WE = X_WT X_TE`` (the TCP offset of Section 6.4,
e.g. ``p_TE = [0, 0, 0.25]``). For each scene shape i (fixed pose ``X_Wi``)
with centre vector ``c = p_WE - p_Wi``, ``L = |c|``, ``u = c / L`` and the
radii along the centre line ``r_E = 1/rho_E(R_WE^T u)``,
``r_i = 1/rho_i(R_Wi^T u)`` (``||r_s|| = beta ||c||``, NOTES erratum 1)::

    obstacle   d = L - r_E - r_i        (5.12)  > 0 outside
    workspace  d = r_i - r_E - L        (5.13)  > 0 while E is inside i
    goal       d = L - r_E + r_i        (5.14)  = L for equal shapes and
                                                 orientations, -> 0 there

Gradients are exact (analytic) with respect to the tool pose: the position
``p_WT`` (m) and a world-frame rotation increment ``theta`` of ``R_WT``
(``R_WT <- Exp(theta) R_WT``, rad); :mod:`lfdia_drake.fields.potential_fields`
maps the latter to the CDMP's rotational state ``e_q`` (NOTES erratum 8).
The scene shapes are fixed, so their pose derivatives are not needed
(thesis 5.25).

Relation to the exact distance: the radial distance is the distance between
two surface points (on the centre line), so for convex shapes it is *never
smaller* than the exact minimum distance when positive, equal for spheres;
a negative obstacle distance implies overlap. See
:mod:`lfdia_drake.fields.exact_distance` for the exact distance and the
report of the gap.

Degenerate input: when the two centres coincide (``L < L_MIN``) the centre
line is undefined; ``c`` is then replaced by ``L_MIN`` along world x so the
result stays finite (the gradient is large there: a genuine singularity of
5.12 to 5.14 for unequal shapes).
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.superquadric import GaugeParams, Superquadric, check_unit_quaternion, gauge
from lfdia_drake.common import rotations as rot

ROLES = ("obstacle", "workspace", "goal")
# (sign of L, sign of r_E, sign of r_i) per role
_SIGNS = {"obstacle": (1.0, -1.0, -1.0), "workspace": (-1.0, -1.0, 1.0), "goal": (1.0, -1.0, 1.0)}
L_MIN = 1e-9  # m


class EndEffectorShape:
    """Superquadric of the end-effector, fixed in the tool frame T.

    Parameters
    ----------
    shape : Superquadric whose pose is ``X_TE`` (relative to T, not world).
    """

    def __init__(self, shape: Superquadric):
        self.shape = shape
        self.p_TE = shape.p_WS.copy()
        self.R_TE = shape.R_WS
        self.params = shape.params

    @classmethod
    def make(cls, radii, eps, p_TE=(0.0, 0.0, 0.0), q_TE=(1.0, 0.0, 0.0, 0.0), *, name="end_effector"):
        return cls(Superquadric.make(radii, eps, p_TE, q_TE, name=name))

    def world_pose(self, p_WT, R_WT):
        """``(p_WE (3,), R_WE (3,3))`` of the shape for tool pose (p_WT, R_WT)."""
        return p_WT + R_WT @ self.p_TE, R_WT @ self.R_TE

    def in_world(self, p_WT, q_WT) -> Superquadric:
        """The end-effector shape as a world-posed Superquadric."""
        R_WT = rot.to_rotation_matrix(check_unit_quaternion(q_WT, name="q_WT"))
        p_WE, R_WE = self.world_pose(np.asarray(p_WT, float), R_WT)
        return Superquadric.make(self.shape.radii, self.shape.eps, p_WE, rot.from_rotation_matrix(R_WE),
                                 name=self.shape.name)


class RadialDistances:
    """Vectorised radial distances between an end-effector and n fixed shapes.

    Parameters
    ----------
    end_effector : EndEffectorShape.
    shapes : sequence of n Superquadric (world poses).
    roles : sequence of n strings in ``ROLES``.
    """

    def __init__(self, end_effector: EndEffectorShape, shapes, roles):
        shapes, roles = list(shapes), list(roles)
        if len(shapes) != len(roles):
            raise InputError(f"shapes and roles must have equal length; got {len(shapes)} and {len(roles)}")
        for i, role in enumerate(roles):
            if role not in ROLES:
                raise InputError(f"roles[{i}] must be one of {ROLES}; got {role!r}")
        self.end_effector = end_effector
        self.n = n = len(shapes)
        self.p_Wi = np.array([s.p_WS for s in shapes], float).reshape(n, 3)
        self.R_Wi = np.array([s.R_WS for s in shapes], float).reshape(n, 3, 3)
        self.R_iW = np.ascontiguousarray(self.R_Wi.transpose(0, 2, 1))
        ee = end_effector.shape
        radii = np.vstack([np.tile(ee.radii, (n, 1)), np.array([s.radii for s in shapes]).reshape(n, 3)])
        eps = np.vstack([np.tile(ee.eps, (n, 1)), np.array([s.eps for s in shapes]).reshape(n, 2)])
        self.params = GaugeParams(radii, eps) if n else None
        signs = np.array([_SIGNS[r] for r in roles], float).reshape(n, 3)
        self.sL, self.sE, self.si = signs[:, 0], signs[:, 1], signs[:, 2]
        self._offset = bool(np.any(end_effector.p_TE != 0.0))
        self._tilted = not np.array_equal(end_effector.R_TE, np.eye(3))
        self.s2 = np.concatenate([self.sE, self.si])

    def evaluate(self, p_WT, R_WT, *, with_gradient: bool = True):
        """Distances (and gradients) for tool pose ``p_WT`` (3,) m, ``R_WT`` (3, 3).

        Returns
        -------
        d : (n,) m, radial distances with the role's sign convention.
        L : (n,) m, centre distances ``|p_WE - p_Wi|``.
        grad_p : (n, 3) unitless, ``dd/dp_WT``  (only with_gradient).
        grad_theta : (n, 3) m/rad, ``dd/dtheta`` for ``R_WT <- Exp(theta) R_WT``.
        """
        n = self.n
        ee = self.end_effector
        if self._offset:
            o_W = R_WT @ ee.p_TE
            c = (p_WT + o_W) - self.p_Wi
        else:
            c = p_WT - self.p_Wi
        R_WE = R_WT @ ee.R_TE if self._tilted else R_WT
        L = np.sqrt(np.einsum("ij,ij->i", c, c))
        if L.min() < L_MIN:
            tiny = L < L_MIN
            c[tiny] = (L_MIN, 0.0, 0.0)
            L[tiny] = L_MIN
        x = np.empty((2 * n, 3))  # per call: the model is shared across contexts
        x[:n] = c @ R_WE
        x[n:] = (self.R_iW @ c[:, :, None])[:, :, 0]
        if not with_gradient:
            k = self.s2 / gauge(x, self.params)  # sign / rho
            return L * (self.sL + k[:n] + k[n:]), L
        rho, g = gauge(x, self.params, with_gradient=True)
        inv = 1.0 / rho
        k = self.s2 * inv  # sign / rho, EE rows then shape rows
        ksum = self.sL + k[:n] + k[n:]
        d = L * ksum
        # grad_c (s r) = s u / rho - s L R g / rho^2 ;  grad_theta (s r_E) = -(s L / rho_E^2) (R_WE g_E) x c
        g *= (k * inv)[:, None]
        g_E = g[:n] @ R_WE.T
        g_sum = g_E + (self.R_Wi @ g[n:, :, None])[:, :, 0]
        Lc = L[:, None]
        grad_p = (ksum / L)[:, None] * c - Lc * g_sum
        grad_theta = _cross(c, g_E)
        grad_theta *= Lc
        if self._offset:
            grad_theta += grad_p @ _skew(o_W).T
        return d, L, grad_p, grad_theta


def _cross(a, b):
    """Row-wise cross product of (n, 3) arrays (faster than np.cross for small n)."""
    return a.take(_I1, axis=1) * b.take(_I2, axis=1) - a.take(_I2, axis=1) * b.take(_I1, axis=1)


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def radial_distance(end_effector: EndEffectorShape, shape: Superquadric, role: str, p_WT, q_WT) -> float:
    """Radial distance (m) of one shape for tool pose (p_WT, q_WT): convenience wrapper."""
    model = RadialDistances(end_effector, [shape], [role])
    R_WT = rot.to_rotation_matrix(check_unit_quaternion(q_WT, name="q_WT"))
    d, _ = model.evaluate(np.asarray(p_WT, float), R_WT, with_gradient=False)
    return float(d[0])
