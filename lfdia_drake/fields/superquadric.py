"""Superquadrics (superellipsoids): inside-outside function, gauge, radii.

A superquadric S has radii ``a, b, c`` (m) along its frame's x, y, z axes,
roundness ``eps1`` (north-south) and ``eps2`` (east-west), both in (0, 2]
(convex for every such value), and a pose ``X_WS`` (``p_WS`` m, ``q_WS``
unit quaternion (w, x, y, z)). Its inside-outside function at a point
``p_S`` in its own frame is (thesis 5.4, 5.10)::

    F(p_S) = (|x/a|^(2/eps2) + |y/b|^(2/eps2))^(eps2/eps1) + |z/c|^(2/eps1)

with absolute values inside the powers (NOTES erratum 7); ``p_S =
R_WS^T (p_W - p_WS)`` (erratum 7: the thesis' A(q) of 5.6 is R_WS^T).

``F`` is homogeneous of degree ``2/eps1``, so the surface scaling of a point
is ``beta = F^(-eps1/2)`` (NOTES erratum 1; the thesis' +eps1/2 in 5.5 is a
typo) and ``beta * p_S`` lies on the surface. This module works with the
*gauge* ``rho = F^(eps1/2) = 1/beta`` instead: it is homogeneous of degree
1 (a norm for these convex shapes), so it never overflows far away and
never raises 0 to a negative power. It is evaluated after dividing the
point by its largest scaled coordinate, which keeps every power's base in
[0, 1] and every exponent >= 0. ``F`` itself is returned saturated at
``F_MAX`` (it is ``rho^(2/eps1)``, which exceeds the float range far from
small-eps shapes).

The radius of S along a world direction ``u`` is ``r(u) = 1/rho(R_WS^T u)``:
the distance from the centre to the surface along ``u`` (by symmetry also
along ``-u``), i.e. ``||r_s||`` of thesis 5.11 to 5.14.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError, LfdiaWarning

F_MAX = 1e300  # saturation of the inside-outside function F
QUATERNION_TOL = rot.UNIT_NORM_TOL  # |norm - 1| accepted as unit without renormalising
_TINY = 1e-300


def check_radii(radii, *, name: str = "radii") -> np.ndarray:
    """``radii`` as a (..., 3) float array of finite values > 0, or InputError."""
    r = np.asarray(radii, dtype=float)
    if r.shape[-1:] != (3,):
        raise InputError(f"{name} must be (a, b, c) in m; got shape {r.shape}")
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise InputError(f"{name} must be finite and > 0 (m); got {r.tolist()}")
    return r


def check_eps(eps, *, name: str = "eps") -> np.ndarray:
    """``eps`` as a (..., 2) array of (eps1, eps2) in (0, 2], or InputError."""
    e = np.asarray(eps, dtype=float)
    if e.shape[-1:] != (2,):
        raise InputError(f"{name} must be (eps1, eps2); got shape {e.shape}")
    if not np.all(np.isfinite(e)) or np.any(e <= 0.0) or np.any(e > 2.0):
        raise InputError(f"{name} must lie in (0, 2] (convex superellipsoid); got {e.tolist()}")
    return e


def check_unit_quaternion(q, *, name: str = "q_WS", renormalize: bool = False) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of shape (4,).

    Raises InputError if ``|q|`` differs from 1 by more than
    ``QUATERNION_TOL``, unless ``renormalize`` is set: then ``q / |q|`` is
    returned with an :class:`~lfdia_drake.common.errors.LfdiaWarning` (the thesis'
    Table B.4 lists such quaternions). A zero quaternion always raises.
    """
    q = rot.as_quaternions(q, name=name)
    if q.shape != (4,):
        raise InputError(f"{name} must be one quaternion (w, x, y, z); got shape {q.shape}")
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise InputError(f"{name} has zero norm: {q.tolist()}")
    if abs(n - 1.0) > QUATERNION_TOL:
        if not renormalize:
            raise InputError(f"{name} must be a unit quaternion (w, x, y, z); got {q.tolist()} of norm {n:.6g}")
        warnings.warn(f"{name} = {q.tolist()} has norm {n:.6g}; renormalised", LfdiaWarning, stacklevel=3)
    return q / n


class GaugeParams:
    """Per-row constants of the gauge for a stack of shapes (vectorised use).

    ``inv_radii`` (n, 3) 1/m; exponents ``p1 = 2/eps1``, ``p2 = 2/eps2``,
    ``r21 = eps2/eps1``, ``h1 = eps1/2``, each (n,); ``E = (p2, p2, p1)``
    and ``Em = E - 1``, (n, 3).
    """

    __slots__ = ("inv_radii", "p1", "p2", "r21", "h1", "E", "Em")

    def __init__(self, radii, eps):
        radii = np.atleast_2d(check_radii(radii))
        eps = np.atleast_2d(check_eps(eps))
        self.inv_radii = 1.0 / radii
        e1, e2 = eps[:, 0], eps[:, 1]
        self.p1, self.p2, self.r21, self.h1 = 2.0 / e1, 2.0 / e2, e2 / e1, e1 / 2.0
        self.E = np.stack([self.p2, self.p2, self.p1], axis=-1)  # exponents of (T_x, T_y, X_z)
        self.Em = self.E - 1.0

    def take(self, index) -> "GaugeParams":
        """The rows ``index`` as a new GaugeParams."""
        out = GaugeParams.__new__(GaugeParams)
        for k in GaugeParams.__slots__:
            setattr(out, k, getattr(self, k)[index])
        return out


def gauge(p_S, params: GaugeParams, *, with_gradient: bool = False):
    """Gauge ``rho = F^(eps1/2)`` of points in their shapes' frames.

    Parameters
    ----------
    p_S : (n, 3) m, point i in the frame of shape i (rows match ``params``;
        a single-row ``params`` broadcasts).
    params : GaugeParams of n shapes (or of one shape, broadcast).
    with_gradient : also return ``d rho / d p_S`` (n, 3) in 1/m.

    Returns
    -------
    rho : (n,) unitless, 0 at the centre, 1 on the surface, degree-1
        homogeneous in ``p_S`` (1e-300 at the centre). With
        ``with_gradient``, ``(rho, grad)``; the gradient of a point at the
        centre is 0 (rho is not differentiable there).

    Notes
    -----
    With ``X = |p_S| / radii / m`` (``m`` its largest entry, so max X = 1),
    ``n12 = max(X_x, X_y)``, ``T = (X_x, X_y) / n12`` and
    ``S = T_x^p2 + T_y^p2`` (>= 1), ``F(X) = n12^p1 S^(eps2/eps1) + X_z^p1``
    lies in [1, 1 + 2^(eps2/eps1)] and ``rho = m F(X)^(eps1/2)``. Every
    power has a base in [0, 2] and an exponent >= 0 except ``S`` (>= 1).
    """
    xs = np.abs(p_S) * params.inv_radii
    # Zero bases are floored at _TINY instead of branching: at the centre
    # this gives rho = 1e-300 (i.e. 0) and a zero gradient; on the z axis
    # (n12 = 0) the x-y terms vanish exactly as they should.
    x0, x1, x2 = xs[:, 0], xs[:, 1], xs[:, 2]
    n12 = np.maximum(x0, x1)
    m = np.maximum(np.maximum(n12, x2), _TINY)
    Y = xs / m[:, None]  # (X_x, X_y, X_z), max entry 1
    n12 = np.maximum(n12 / m, _TINY)
    Y[:, :2] /= n12[:, None]  # (T_x, T_y, X_z)
    A = Y**params.E
    S = np.maximum(A[:, 0] + A[:, 1], 1.0)  # exact unless n12 == 0 (then G12 = 0)
    G12 = n12**params.p1 * S**params.r21
    FX = np.maximum(G12 + A[:, 2], 1.0)  # exact except at the centre
    FXh = FX**params.h1
    rho = m * FXh
    if not with_gradient:
        return rho
    # dF/dX_x = p1 n12^(p1-1) S^(r21-1) T_x^(p2-1) and n12^(p1-1) S^(r21-1) = G12 / (n12 S)
    M = np.empty_like(xs)
    M[:, 0] = params.p1 * G12 / (n12 * S)
    M[:, 1] = M[:, 0]
    M[:, 2] = params.p1
    M *= Y**params.Em  # dF/dX
    M *= (params.h1 * FXh / FX)[:, None] * params.inv_radii
    M *= np.sign(p_S)
    return rho, M


@dataclass(frozen=True)
class Superquadric:
    """A superellipsoid with radii (m), roundness and pose ``X_WS``.

    Build with :meth:`make` (validates; ``renormalize=True`` accepts a
    non-unit quaternion with a warning). Attributes: ``radii`` (3,) m,
    ``eps`` (2,) = (eps1, eps2), ``p_WS`` (3,) m, ``q_WS`` (4,) unit.
    """

    radii: np.ndarray
    eps: np.ndarray
    p_WS: np.ndarray
    q_WS: np.ndarray
    name: str = ""

    @classmethod
    def make(cls, radii, eps, p_WS=(0.0, 0.0, 0.0), q_WS=(1.0, 0.0, 0.0, 0.0), *, name: str = "",
             renormalize: bool = False) -> "Superquadric":
        label = f"shape '{name}' " if name else ""
        radii = check_radii(radii, name=f"{label}radii").reshape(3).copy()
        eps = check_eps(eps, name=f"{label}eps").reshape(2).copy()
        p = np.asarray(p_WS, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"{label}p_WS must be 3 finite values in m; got {np.asarray(p_WS).tolist()}")
        q = check_unit_quaternion(q_WS, name=f"{label}q_WS", renormalize=renormalize)
        return cls(radii=radii, eps=eps, p_WS=p.copy(), q_WS=q, name=name)

    @property
    def R_WS(self) -> np.ndarray:
        """Rotation matrix (3, 3) of the shape's frame in world."""
        return rot.to_rotation_matrix(self.q_WS)

    @property
    def params(self) -> GaugeParams:
        return GaugeParams(self.radii, self.eps)

    def moved(self, p_WS=None, q_WS=None) -> "Superquadric":
        """Same shape at another pose (unspecified parts kept)."""
        return Superquadric.make(self.radii, self.eps, self.p_WS if p_WS is None else p_WS,
                                 self.q_WS if q_WS is None else q_WS, name=self.name)

    def to_shape_frame(self, p_W) -> np.ndarray:
        """Points (..., 3) in world -> shape frame, ``R_WS^T (p_W - p_WS)``."""
        return (np.asarray(p_W, dtype=float) - self.p_WS) @ self.R_WS

    def gauge(self, p_W) -> np.ndarray:
        """Gauge ``rho`` (...,) of world points: 1 on the surface, <1 inside."""
        p_S = self.to_shape_frame(p_W)
        shape = p_S.shape[:-1]
        return gauge(p_S.reshape(-1, 3), self.params).reshape(shape)

    def inside_outside(self, p_W) -> np.ndarray:
        """Inside-outside function F (5.4) of world points, saturated at F_MAX."""
        rho = self.gauge(p_W)
        with np.errstate(divide="ignore"):
            logF = (2.0 / self.eps[0]) * np.log(rho)
        return np.exp(np.minimum(logF, np.log(F_MAX)))

    def beta(self, p_W) -> np.ndarray:
        """Surface scaling ``beta = F^(-eps1/2)`` (erratum 1); InputError at the centre."""
        rho = self.gauge(p_W)
        if np.any(rho <= 1e-250):
            raise InputError(f"beta is undefined at the centre of shape '{self.name}' p_WS = {self.p_WS.tolist()}")
        return 1.0 / rho

    def radius_along(self, u_W) -> np.ndarray:
        """Centre-to-surface distance (m) along world directions (..., 3)."""
        u = np.asarray(u_W, dtype=float)
        n = np.linalg.norm(u, axis=-1)
        if np.any(n <= 0.0):
            raise InputError("radius_along needs non-zero directions u_W")
        u_S = (u / n[..., None]) @ self.R_WS
        shape = u_S.shape[:-1]
        return 1.0 / gauge(u_S.reshape(-1, 3), self.params).reshape(shape)

    def surface_points(self, n_eta: int = 24, n_omega: int = 48) -> np.ndarray:
        """World surface points (n_eta, n_omega, 3) on a latitude-longitude grid (for plots)."""
        eta = np.linspace(-np.pi / 2, np.pi / 2, n_eta)[:, None]
        omega = np.linspace(-np.pi, np.pi, n_omega)[None, :]
        e1, e2 = self.eps

        def spow(v, e):
            return np.sign(v) * np.abs(v) ** e

        a, b, c = self.radii
        x = a * spow(np.cos(eta), e1) * spow(np.cos(omega), e2)
        y = b * spow(np.cos(eta), e1) * spow(np.sin(omega), e2)
        z = c * spow(np.sin(eta), e1) * np.ones_like(omega)
        p_S = np.stack([x, y, z], axis=-1)
        return p_S @ self.R_WS.T + self.p_WS
